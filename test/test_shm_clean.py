"""The shared-memory transport of the local profile (config/dds/local.xml): it carries the data,
and what a killed participant leaves in /dev/shm is found and removed (dicycle_common.shm_clean)."""
import fcntl
import os
import signal
import subprocess
import sys
import textwrap
import time

from dicycle_common import shm_clean

PEER = textwrap.dedent("""
    import sys, time
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import UInt32
    role, count = sys.argv[1], int(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("shm_" + role)
    qos = QoSProfile(depth=count, reliability=ReliabilityPolicy.RELIABLE)
    end = time.monotonic() + 60.0
    if role == "sub":
        got = []
        node.create_subscription(UInt32, "shm_probe", got.append, qos)
        while len(got) < count and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.1)
        print(len(got), flush=True)
    elif role == "pub":
        pub = node.create_publisher(UInt32, "shm_probe", qos)
        while pub.get_subscription_count() < 1 and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        for k in range(count):
            pub.publish(UInt32(data=k))
        print(pub.wait_for_all_acked(rclpy.duration.Duration(seconds=30)), flush=True)
    else:                                   # idle: lives until killed
        print("up", flush=True)
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.1)
""")


def udp_datagrams_in() -> int:
    with open("/proc/net/snmp", encoding="ascii") as fh:
        lines = [line.split() for line in fh if line.startswith("Udp:")]
    return int(lines[1][lines[0].index("InDatagrams")])


def peer(tmp_path, role, count=0):
    script = tmp_path / "peer.py"
    script.write_text(PEER)
    return subprocess.Popen([sys.executable, str(script), role, str(count)], stdout=subprocess.PIPE, text=True)


def lock_files() -> set:
    return {name for name in os.listdir(shm_clean.SHM_DIR) if shm_clean.LOCK_FILE.match(name)}


def new_lock_file(before: set, timeout: float = 30.0) -> str:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        new = lock_files() - before
        if new:
            assert len(new) == 1, new
            return new.pop()
        time.sleep(0.05)
    raise AssertionError("no Fast DDS segment appeared in /dev/shm")


def test_two_processes_exchange_their_messages_over_shared_memory_not_udp(tmp_path):
    count = 2000
    before = udp_datagrams_in()
    sub = peer(tmp_path, "sub", count)
    pub = peer(tmp_path, "pub", count)
    acked = pub.communicate(timeout=90)[0].strip()
    received = sub.communicate(timeout=90)[0].strip()
    datagrams = udp_datagrams_in() - before
    assert (acked, received) == ("True", str(count))
    # over UDP each message is a datagram at least; discovery alone takes a few dozen
    assert datagrams < count / 4, f"{datagrams} UDP datagrams for {count} messages: shared memory carried nothing"


def test_a_killed_participants_segment_is_removed_and_a_live_ones_is_kept(tmp_path):
    before = lock_files()
    live = peer(tmp_path, "idle")
    assert live.stdout.readline().strip() == "up"
    live_lock = new_lock_file(before)
    killed = peer(tmp_path, "idle")
    assert killed.stdout.readline().strip() == "up"
    killed_lock = new_lock_file(before | {live_lock})
    killed.send_signal(signal.SIGKILL)
    killed.wait(timeout=10)
    try:
        assert shm_clean.is_locked(os.path.join(shm_clean.SHM_DIR, live_lock))
        assert not shm_clean.is_locked(os.path.join(shm_clean.SHM_DIR, killed_lock))
        assert killed_lock[:-3] in shm_clean.remove_zombie_segments(min_age=0.0)
        left = set(os.listdir(shm_clean.SHM_DIR))
        assert killed_lock not in left and killed_lock[:-3] not in left
        assert live_lock in left and live_lock[:-3] in left
    finally:
        live.send_signal(signal.SIGINT)
        live.wait(timeout=30)


def test_only_old_unlocked_segments_count_as_zombies(tmp_path):
    now = time.time()
    for name, age in (("fastrtps_aaaaaaaaaaaaaaaa", 60), ("fastrtps_bbbbbbbbbbbbbbbb", 60),
                      ("fastrtps_cccccccccccccccc", 1), ("fastrtps_port7000", 60)):
        for path in (tmp_path / name, tmp_path / (name + "_el")):
            path.write_bytes(b"")
            os.utime(path, (now - age, now - age))
    (tmp_path / "fastrtps_dddddddddddddddd").write_bytes(b"")        # a segment without its lock file
    with open(tmp_path / "fastrtps_bbbbbbbbbbbbbbbb_el", "rb") as held:
        fcntl.flock(held, fcntl.LOCK_SH)                              # as a live participant holds it
        assert shm_clean.zombie_segments(str(tmp_path), now=now) == ["fastrtps_aaaaaaaaaaaaaaaa"]
        assert shm_clean.remove_zombie_segments(str(tmp_path)) == ["fastrtps_aaaaaaaaaaaaaaaa"]
    assert sorted(os.listdir(tmp_path)) == sorted(
        [f"fastrtps_{c * 16}{end}" for c in "bc" for end in ("", "_el")]
        + ["fastrtps_port7000", "fastrtps_port7000_el", "fastrtps_dddddddddddddddd"])
    assert shm_clean.zombie_segments(str(tmp_path / "missing")) == []
