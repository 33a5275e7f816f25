"""The audit of live parameter changes: a node logs each accepted change as one line with a
fixed mark and a JSON body; the launcher reads those lines from the node's log as the run goes
(LogTail), prints them, and keeps them in the run's summary and bag. Free of rclpy."""

from __future__ import annotations

import json
import os

MARK = "live parameter change: "


def live_change_line(t: float, name: str, value, was) -> str:
    """The log line of one accepted change at sim time `t` [s]."""
    return MARK + json.dumps({"t": round(t, 6), "name": name, "value": value, "was": was})


def marked_json(line: str, mark: str):
    """The JSON object a log line holds after `mark`, or None (no mark, not a JSON object)."""
    at = line.find(mark)
    if at < 0:
        return None
    try:
        value = json.loads(line[at + len(mark) :])
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


def parse_change(line: str):
    """The change a log line holds ({t, name, value, was}), or None."""
    change = marked_json(line, MARK)
    return change if change is not None and "name" in change else None


def describe(node: str, change: dict) -> str:
    return (
        f"live change: {node}.{change['name']} = {change['value']!r} (was {change['was']!r}) "
        f"at t = {change['t']:.3f} s"
    )


class LogTail:
    """The complete lines a growing log file gained since the last read (none while it does
    not exist)."""

    def __init__(self, path):
        self.path = os.fspath(path)
        self.offset = 0
        self.partial = b""

    def new_lines(self) -> list:
        try:
            with open(self.path, "rb") as fh:
                fh.seek(self.offset)
                data = fh.read()
        except OSError:
            return []
        self.offset += len(data)
        data = self.partial + data
        lines = data.split(b"\n")
        self.partial = lines.pop()
        return [ln.decode("utf-8", "replace") for ln in lines]
