"""The account of a recording: which stamps of the period grid each loop topic holds, and which
are missing. The recorder keeps every header stamp it writes on the period topics and stores
them in the bag's metadata as runs of consecutive periods (``recorded_stamps``); the launcher,
which knows where the run ended, compares them with the grid 0, T, 2T, ... t_end and says what
is missing (``record_account``, the verdict line's "record incomplete: ..."). Free of rclpy.

In lockstep every period topic is published at every stamp of the grid (the plant waits for
the loop each period); in realtime only the plant's own topics are (/state, /clock): a period
whose answer the loop missed has no message to record, and counts among the missed deadlines.
"""

from __future__ import annotations

from array import array

NS = 1_000_000_000
PLANT_TOPICS = ("/state", "/clock")


class StampRuns:
    """The header stamps of one topic as they are written [ns]."""

    def __init__(self):
        self.stamps = array("q")

    def add(self, stamp_ns: int) -> None:
        self.stamps.append(stamp_ns)

    def runs(self, period_ns: int) -> list:
        """[[first, last], ...] grid indices (stamp / period) of consecutive stamps written."""
        ks = sorted({round(s / period_ns) for s in self.stamps})
        out = []
        for k in ks:
            if out and k == out[-1][1] + 1:
                out[-1][1] = k
            else:
                out.append([k, k])
        return out


def missing_of(runs: list, last_k: int) -> tuple:
    """(count, [[first, last], ...]) of the grid indices 0..last_k that `runs` lacks."""
    gaps, at = [], 0
    for first, last in runs:
        if first > last_k:
            break
        if first > at:
            gaps.append([at, first - 1])
        at = max(at, last + 1)
    if at <= last_k:
        gaps.append([at, last_k])
    return sum(b - a + 1 for a, b in gaps), gaps


def account(
    recorded: dict, period_s: float, t_end_s: float, lockstep: bool, answered: bool = True
) -> dict:
    """{topic: {"expected", "recorded", "missing", "missing_s": [[from, to], ...]}} for each
    topic of `recorded` ({topic: runs}, the recorder's metadata) that the mode judges. The
    plant's last state at `t_end_s` was published and `answered` by the loop unless the run
    was stopped from outside (a signal, a hung or dead node): then the grid ends one period
    before (measured: the last state of a Ctrl-C'd realtime run was not always out)."""
    period_ns = round(period_s * NS)
    last = round(t_end_s / period_s)
    out = {}
    for topic, runs in sorted(recorded.items()):
        if not lockstep and topic not in PLANT_TOPICS:
            continue
        last_k = last if answered else last - 1
        count, gaps = missing_of(runs, last_k)
        out[topic] = {
            "expected": last_k + 1,
            "recorded": last_k + 1 - count,
            "missing": count,
            "missing_s": [[a * period_ns / NS, b * period_ns / NS] for a, b in gaps],
        }
    return out


def incomplete_line(acc: dict) -> str:
    """'record incomplete: /state 1105 stamps missing (4.57-15.62 s), ...', or '' when none."""
    parts = []
    for topic, entry in acc.items():
        if entry["missing"]:
            spans = entry["missing_s"]
            where = f"{spans[0][0]:.2f}–{spans[-1][1]:.2f} s"
            more = f" in {len(spans)} gaps" if len(spans) > 1 else ""
            parts.append(f"{topic} {entry['missing']} stamps missing ({where}{more})")
    return "record incomplete: " + ", ".join(parts) if parts else ""
