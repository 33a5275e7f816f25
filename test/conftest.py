"""Shared test set-up: DDS on this machine only, one ROS domain per test process."""
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# Each pytest process gets its own domain (1-100 keeps Fast DDS ports in the Linux-safe range).
os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 100)
SHARED = os.path.join(os.path.dirname(ROOT), "shared")
