"""The launcher's liveness watch: which node of a run has stopped making progress, from the
progress board (dicycle_common.progress) and each process's state (/proc: SIGSTOP, a debugger).
A node is hung when:

- its process has been stopped for `STOPPED_LOOP` s (a loop node: plant, IMU of the frame,
  estimator, controller; the loop waits for it) or `STOPPED_OFF_LOOP` s (the others);
- it made no output while the plant ran `HANG_PERIODS_LOOP` (loop node) or
  `HANG_PERIODS_OFF_LOOP` periods (the recorder, the rider's IMU: half the writers' history,
  dicycle_common.qos.OUTPUT_DEPTH, so nothing is lost yet);
- the plant: its period index has not moved for `plant_bound` s of wall time (in lockstep beyond
  its own stall_timeout, whose verdict should have come first).

Each node's clock starts at its first output, so start-up (the start gate) never counts.
Free of rclpy."""

from __future__ import annotations

from dataclasses import dataclass, field

STOPPED_LOOP = 0.5  # s: as the controller's stale-estimate watchdog
STOPPED_OFF_LOOP = 3.0  # s
# s: a stopped recorder a lockstep loop waits for (flow control). Within Fast DDS's lease
# (config/dds/local.xml: 5 s) nothing is lost; beyond it the writers drop the silent participant's
# readers and what they held for it (measured: a recorder stopped 10 s lost 2.11-7.11 s, 500
# stamps of every topic, though the loop waited for it)
STOPPED_RECORDER_HELD = 3.0
HANG_PERIODS_LOOP = 200  # plant periods (2 s at 100 Hz: a loaded host's lag is no hang)
HANG_PERIODS_OFF_LOOP = 500  # plant periods; half of the writers' 1000-message history
REALTIME_PLANT_BOUND = 3.0  # s of wall time without a period, in realtime
LOCKSTEP_PLANT_MARGIN = 1.0  # s beyond the plant's own stall_timeout, in lockstep


def process_stopped(pid: int) -> bool:
    """Whether process `pid` is stopped (state T, or t under a debugger) [Linux /proc]."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            stat = fh.read()
    except OSError:
        return False
    return stat[stat.rfind(b")") + 2 : stat.rfind(b")") + 3] in (b"T", b"t")


def plant_bound(mode: str, stall_timeout: float) -> float:
    """Wall seconds the plant may go without a period before it is called hung."""
    if mode == "realtime":
        return REALTIME_PLANT_BOUND
    return stall_timeout + LOCKSTEP_PLANT_MARGIN


@dataclass
class _Seen:
    count: int = 0
    since_wall: float | None = None  # when the count last moved
    since_period: int = 0  # the plant's period then
    stopped_since: float | None = None


@dataclass
class Watch:
    """Feed it `observe(now, counts, stopped)` at each poll; it returns the verdict's detail
    ("frame_imu (stopped, no output for 0.5 s)") once a node is hung, else None."""

    loop_nodes: tuple
    plant_wall_bound: float
    flow_window: int = 0  # the plant waits for the recorder this many periods behind (lockstep)
    seen: dict = field(default_factory=dict)
    held_since: float | None = None  # since when the plant waits for the recorder

    def observe(self, now: float, counts: dict, stopped: dict):
        period = counts.get("plant", 0)
        held = bool(self.flow_window) and period + 1 - counts.get("recorder", period) > (
            self.flow_window
        )  # the plant waits for the recorder: its stop is the recorder's, not its own
        self.held_since = (self.held_since or now) if held else None
        if held and now - self.held_since >= STOPPED_RECORDER_HELD:
            return f"recorder (the loop waited {now - self.held_since:.1f} s for it)"
        for name, count in counts.items():
            s = self.seen.setdefault(name, _Seen())
            if count > s.count:  # counters only grow: anything else is no progress
                s.count, s.since_wall, s.since_period = count, now, period
            s.stopped_since = (s.stopped_since or now) if stopped.get(name) else None
        for name, s in self.seen.items():
            loop = name in self.loop_nodes
            if s.stopped_since is not None:
                limit = STOPPED_LOOP if loop else STOPPED_OFF_LOOP
                if name == "recorder" and self.flow_window:
                    limit = STOPPED_RECORDER_HELD
                if now - s.stopped_since >= limit:
                    quiet = now - (s.since_wall if s.since_wall is not None else s.stopped_since)
                    return f"{name} (stopped, no output for {quiet:.1f} s)"
            if s.since_wall is None:
                continue  # no output yet: start-up
            if name == "plant":
                if held:
                    s.since_wall = now  # its clock runs from the recorder's catching up
                elif now - s.since_wall >= self.plant_wall_bound:
                    return f"plant (no period for {now - s.since_wall:.1f} s)"
                continue
            if name == "recorder" and self.flow_window:
                continue  # the plant waits for it (flow control): judged by the wait above
            periods = HANG_PERIODS_LOOP if loop else HANG_PERIODS_OFF_LOOP
            if period - s.since_period >= periods:
                return (
                    f"{name} (no output for {now - s.since_wall:.1f} s, while the plant ran "
                    f"{period - s.since_period} periods)"
                )
        return None
