"""Recorder: chosen topics into a standard rosbag2 bag (MCAP by default, sqlite3 on request).

Subscribes  every topic of ``topics`` (default: every dicycle topic, both IMUs, /clock) as raw
            CDR, best effort for the IMU topics (sensor data), reliable for the rest, deep queues
Writes      ``bag_path`` (a new folder), stamps = the stamps the data carry (plus the wall clock
            at start with ``wall_clock_stamps``, so viewers show a date), the experiment in
            the bag's metadata (``metadata_json``), the bag closed cleanly on SIGINT/SIGTERM

Each message is written as it arrives, so a stop loses nothing that was received; the per-
topic counts are logged when the bag is closed. Every ``flush_period`` the written data goes to
the operating system, so a recorder killed with SIGKILL loses at most that last stretch
(bags.salvage reads the rest).
"""

from __future__ import annotations

import json
import sys
import time
from collections import deque

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from dicycle_common.auth import SIGNED_TOPICS, loop_auth, strip
from dicycle_common.errors import ParameterError
from dicycle_common.node_main import node_main
from dicycle_common.output_gate import OutputGate, matched_writers
from dicycle_common.progress import counter as progress_counter
from dicycle_common.qos import OUTPUT_DEPTH
from dicycle_common.ros_params import declare_from_table, package_defaults, refuse_live_changes

from .bags import DICYCLE_TOPICS, PERIOD_TOPICS, BagError, BagWriter, header_stamp_ns
from .bags import message_class as get_message

DRAIN = 0.3  # after a stop signal, close once nothing arrived for this long [s]
DRAIN_MAX = 2.0  # ... or this long after the signal, whatever still arrives [s]
DRAIN_GONE = 0.05  # ... or this long once no recorded topic has a publisher left [s]

PARAMETERS = {
    "bag_path": (str, "", "folder of the new bag (must not exist)", None, None),
    "storage": (str, "", "'mcap' or 'sqlite3'", None, None),
    "topics": (
        str,
        "",
        "comma-separated absolute topic names, '' = every dicycle topic",
        None,
        None,
    ),
    "metadata_json": (
        str,
        "",
        "JSON object stored in the bag's custom_data (scenario, seed, ...)",
        None,
        None,
    ),
    "flush_period": (
        float,
        "s",
        "hand the written data to the OS this often (wall time): what a SIGKILL can lose",
        0.05,
        60.0,
    ),
    "wait_topics": (
        str,
        "",
        "comma-separated topics that must have a matched publisher before the recorder "
        "subscribes to /state (the plant's start gate then counts it): nothing from t = 0 is lost",
        None,
        None,
    ),
    "best_effort_topics": (
        str,
        "",
        "comma-separated topics recorded best effort (a sensor driver's "
        "best-effort publisher); every other topic is recorded reliably",
        None,
        None,
    ),
    "wall_clock_stamps": (
        bool,
        "",
        "bag timestamps = the wall clock at the recorder's start + sim time, so "
        "viewers show a date (header stamps stay sim time; dicycle's readers subtract it)",
        None,
        None,
    ),
}


class RecorderNode(Node):
    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)
        self.progress = progress_counter()
        self.auth = loop_auth()
        self.state_stamps, self._state_order = set(), deque()  # of the run's states [ns]
        self._early_clocks, self._write_clock = {}, None  # /clock before its state, by stamp
        v = declare_from_table(
            self, PARAMETERS, package_defaults("dicycle_analysis", "recorder.yaml")
        )
        refuse_live_changes(self, "recorder parameters {names} are fixed; restart the node")
        if not v["bag_path"]:
            raise ParameterError("bag_path must name the new bag's folder")
        try:
            metadata = json.loads(v["metadata_json"]) if v["metadata_json"] else {}
        except ValueError as err:
            raise ParameterError(f"metadata_json is not JSON: {err}") from err
        if not isinstance(metadata, dict):
            raise ParameterError("metadata_json must be a JSON object")
        wanted = [t.strip() for t in v["topics"].split(",") if t.strip()] or list(DICYCLE_TOPICS)
        unknown = [t for t in wanted if t not in DICYCLE_TOPICS]
        if unknown:
            raise ParameterError(
                f"topics {unknown} are not dicycle topics; known: {sorted(DICYCLE_TOPICS)}"
            )
        try:
            offset = time.time_ns() if v["wall_clock_stamps"] else 0
            self.bag = BagWriter(
                v["bag_path"], v["storage"], metadata, log_time_offset_ns=offset,
                track=PERIOD_TOPICS,
            )  # fmt: skip
        except BagError as err:
            raise ParameterError(str(err)) from err
        # the run's period, for the account of its grid (the launcher's metadata says it)
        plant = (metadata.get("parameters") or {}).get("plant") or {}
        rate = plant.get("control_rate") or package_defaults("dicycle_plant", "plant.yaml").get(
            "control_rate"
        )
        self.period_s = 1.0 / float(rate) if rate else None
        self.closed = False
        self.last_write = time.monotonic()
        self.wrote = False  # a message arrived: some publisher was matched
        best_effort = {t.strip() for t in v["best_effort_topics"].split(",") if t.strip()}
        self.wait_topics = [t.strip() for t in v["wait_topics"].split(",") if t.strip()]
        unknown = [t for t in self.wait_topics + sorted(best_effort) if t not in wanted]
        if unknown:
            raise ParameterError(
                f"wait_topics/best_effort_topics {unknown} are not recorded; recorded: {wanted}"
            )
        self.subscriptions_by_topic = {}
        self._deferred = []  # /state last: see wait_topics
        for topic in wanted:
            self.bag.add_topic(topic, DICYCLE_TOPICS[topic])
            reliability = (
                ReliabilityPolicy.BEST_EFFORT
                if topic in best_effort
                else ReliabilityPolicy.RELIABLE
            )
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=10_000, reliability=reliability
            )
            if topic == "/state" and self.wait_topics:
                self._deferred.append((topic, qos))
            else:
                self._subscribe(topic, qos)
        if self._deferred:
            # /state once every wait topic has a matched writer: the plant waits for this reader
            # before it publishes t = 0, so each topic's first message is recorded
            self.gate = OutputGate(
                self,
                dict.fromkeys(self.wait_topics, 1),
                self.subscriptions_by_topic,
                self._subscribe_state,
                count=matched_writers,
            )
        self.create_timer(
            v["flush_period"], self._flush, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.get_logger().info(
            f"recording {len(wanted)} topics to {v['bag_path']} ({v['storage']}), "
            f"flushed every {v['flush_period']:g} s"
        )

    def _subscribe(self, topic, qos):
        # relative names (all but /clock), so a namespace remap moves the recorder with its graph
        name = topic if topic == "/clock" else topic[1:]
        self.subscriptions_by_topic[topic] = self.create_subscription(
            get_message(DICYCLE_TOPICS[topic]), name, self._writer_for(topic), qos, raw=True
        )

    def _subscribe_state(self):
        for topic, qos in self._deferred:
            self._subscribe(topic, qos)
        self._deferred = []
        self.get_logger().info(
            f"every wait topic matched ({', '.join(self.wait_topics)}): recording /state"
        )

    def _clock_of_the_run(self, raw: bytes, write):
        """A /clock at the stamp of a state of this run it recorded (one that comes before its
        state waits for it: after a stop, as many as the writers hold), else None; a foreign
        /clock of 1e6 s made a bag claim 1,000,036 s. What never meets its state is refused
        and counted."""
        stamp = header_stamp_ns(raw)
        if stamp in self.state_stamps:
            return raw
        self._early_clocks[stamp] = raw
        if len(self._early_clocks) > OUTPUT_DEPTH:  # a woken recorder takes a whole history
            self._early_clocks.pop(next(iter(self._early_clocks)))
            self.auth.refuse("/clock", "no state of the run at its stamp")
        self._write_clock = write
        return None

    def _mark_state(self, raw: bytes) -> None:
        """On the progress board: 1 + the latest period index of a /state written (a lost state
        cannot hold the lockstep plant for ever, as a count of writes would)."""
        stamp = header_stamp_ns(raw)
        self.state_stamps.add(stamp)
        early = self._early_clocks.pop(stamp, None)
        if early is not None:
            self._write_clock(early)
        self._state_order.append(stamp)
        if len(self._state_order) > 5000:  # a /clock follows its state at once
            self.state_stamps.discard(self._state_order.popleft())
        if self.period_s is None:
            self.progress.tick()
            return
        k = round(stamp / (self.period_s * 1e9)) + 1
        if k > self.progress.count:
            self.progress.mark(k)

    def _flush(self):
        if not self.closed:
            self.bag.flush()

    def _writer_for(self, topic):
        signed = topic in SIGNED_TOPICS

        def write(raw: bytes):
            # the run's own messages only, without their code (dicycle_common.auth)
            raw = self.auth.check(topic, raw) if signed else strip(raw)
            if raw is not None and topic == "/clock" and self.auth.enabled:
                raw = self._clock_of_the_run(raw, write)
            if raw is not None and not self.closed:
                self.bag.write(topic, raw)
                if topic == "/state":  # the plant's flow control and liveness watch read it
                    self._mark_state(raw)
                self.last_write = time.monotonic()
                self.wrote = True

        return write

    def publishers_gone(self) -> bool:
        """Publishers were here (a message arrived) and no recorded topic has one left (and none
        waits to be subscribed). A recorder that got nothing yet may still be matching: not
        gone."""
        return (
            self.wrote
            and not self._deferred
            and all(sub.get_publisher_count() == 0 for sub in self.subscriptions_by_topic.values())
        )

    def close(self):
        if not self.closed:
            for _ in self._early_clocks:  # never met a state of the run
                self.auth.refuse("/clock", "no state of the run at its stamp")
            self._early_clocks.clear()
            self.closed = True
            if self.period_s:  # which stamps of the grid each period topic holds
                period_ns = round(self.period_s * 1e9)
                self.bag.set_custom_data(
                    "recorded_stamps",
                    {
                        "period_s": self.period_s,
                        "runs": {
                            topic: runs.runs(period_ns)
                            for topic, runs in self.bag.stamp_runs.items()
                            if runs.stamps
                        },
                    },
                )
            self.bag.close()
            counts = ", ".join(f"{t} {n}" for t, n in self.bag.counts.items())
            self.get_logger().info(f"bag {self.bag.path} closed: {counts}")


def drained(node: RecorderNode, stop) -> bool:
    """After SIGINT/SIGTERM the recorder goes on until nothing arrived for DRAIN s, then ends
    (and closes the bag); at most DRAIN_MAX s, for a graph that goes on publishing (Ctrl-C on
    `dicycle bag record` of a live graph). When every recorded topic has lost its publishers
    (the launcher stops the recorder after every other node has exited), nothing more can come:
    DRAIN_GONE s of quiet then do (0.3 s of each recorded run's shutdown before)."""
    if not stop:
        return False
    now = time.monotonic()
    quiet = now - max(stop.at, node.last_write)
    if quiet > DRAIN or now - stop.at > DRAIN_MAX:
        return True
    return quiet > DRAIN_GONE and node.publishers_gone()


main = node_main(
    RecorderNode,
    "recorder",
    until=drained,
    stop_at_once=False,
    close=RecorderNode.close,
    stop_limit=None,
)  # its bag is closed however long that takes (DRAIN_MAX, then close)


if __name__ == "__main__":
    sys.exit(main())
