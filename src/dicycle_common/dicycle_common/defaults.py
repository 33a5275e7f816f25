"""A package's parameter defaults: the ``ros__parameters`` of the first entry of
``share/<package>/config/<file>``, the one source of truth. Free of rclpy, so the analysis
core reads the same defaults the nodes declare."""
from __future__ import annotations

import os

import yaml
from ament_index_python.packages import get_package_share_directory


def package_defaults(package: str, filename: str) -> dict:
    path = os.path.join(get_package_share_directory(package), "config", filename)
    with open(path, encoding="utf-8") as fh:
        doc = yaml.safe_load(fh)
    return next(iter(doc.values()))["ros__parameters"]
