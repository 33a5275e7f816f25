"""rosbag2 bags of dicycle experiments, written and read with rosbags (no C++ rosbag2 here).

* Bags are standard rosbag2 (metadata.yaml version 9), MCAP by default or sqlite3. Every
  connection stores its full message definition (dicycle_msgs included, registered from the
  installed .msg files) as the .msg files write it, unit comments included (msgdefs.py), so
  any rosbags or MCAP reader decodes them without a build.
* The experiment (scenario, parameters, seed, code version) goes into the bag's metadata as
  ``custom_data`` (string -> string; values JSON-encoded).
* Messages are written as the CDR bytes received, with the stamp the data carry as the bag
  timestamp: every recorded type starts with a std_msgs/Header or (rosgraph_msgs/Clock) a
  builtin_interfaces/Time, i.e. int32 sec, uint32 nanosec right after the 4-byte CDR
  encapsulation header.
* Sim time starts at 0, which viewers show as 1970-01-01. ``BagWriter(log_time_offset_ns=T)``
  writes every bag timestamp T later (the recorder's ``wall_clock_stamps``: T = the wall clock
  at its start) and records T as custom_data ``log_time_offset_ns``; the messages' own header
  stamps stay sim time, and this module's readers subtract T again, so replay and analysis
  see the run's sim time either way.
"""

from __future__ import annotations

import functools
import json
import os
import sqlite3
import struct
from dataclasses import dataclass
from pathlib import Path

import yaml
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from .msgdefs import message_definition
from .record_account import StampRuns

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}

# topic -> message type of everything the dicycle graph publishes (relative names as recorded
# from the root namespace)
DICYCLE_TOPICS = {
    "/state": "dicycle_msgs/msg/PlantState",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/wheel_torque": "dicycle_msgs/msg/WheelTorque",
    "/rider_torque": "dicycle_msgs/msg/RiderTorque",
    "/imu/data_raw": "sensor_msgs/msg/Imu",
    "/rider/imu/data_raw": "sensor_msgs/msg/Imu",
    "/wheel_encoder": "sensor_msgs/msg/JointState",
    "/tilt": "dicycle_msgs/msg/TiltEstimate",
    "/imu/data": "sensor_msgs/msg/Imu",
    "/controller_status": "dicycle_msgs/msg/ControllerStatus",
    "/mat_pressed": "std_msgs/msg/Bool",
    "/mat_load": "std_msgs/msg/UInt8",
    "/swing_frequency": "dicycle_msgs/msg/SwingFrequency",
    "/resonance_margin": "dicycle_msgs/msg/ResonanceMargin",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
BEST_EFFORT_TOPICS = ("/imu/data_raw", "/rider/imu/data_raw")
# the loop's topics: one message per control period each (the critical path and its sensors)
LOOP_TOPICS = (
    "/state", "/clock", "/imu/data_raw", "/rider/imu/data_raw", "/wheel_encoder", "/tilt",
    "/wheel_torque",
)  # fmt: skip
# every topic the default lockstep graph publishes once per period: a complete recording holds
# each at every stamp of the period grid
PERIOD_TOPICS = (*LOOP_TOPICS, "/imu/data", "/controller_status")
LOG_TIME_OFFSET_KEY = "log_time_offset_ns"


class BagError(ValueError):
    """A bag cannot be written or read: missing, corrupt, truncated, or of the wrong types."""


def dicycle_msg_dir() -> str:
    from ament_index_python.packages import get_package_share_directory

    return os.path.join(get_package_share_directory("dicycle_msgs"), "msg")


def dicycle_typestore(msg_dir: str | None = None):
    """The ROS 2 Jazzy typestore with dicycle_msgs registered from their .msg files, built once
    per process and folder (30 ms each time, once per bag of a protocol before); shared, so
    read it only: a caller that registers more types builds its own store."""
    return _typestore(msg_dir or dicycle_msg_dir())


@functools.lru_cache(maxsize=None)
def _typestore(msg_dir: str):
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for fname in sorted(os.listdir(msg_dir)):
        if fname.endswith(".msg"):
            text = Path(msg_dir, fname).read_text(encoding="utf-8")
            types.update(get_types_from_msg(text, f"dicycle_msgs/msg/{fname[:-4]}"))
    store.register(types)
    return store


def message_class(msgtype: str):
    """The rclpy message class of 'pkg/msg/Name' (rosidl_runtime_py is not among the wheels)."""
    import importlib

    try:
        pkg, kind, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ValueError, ImportError, AttributeError) as err:
        raise BagError(f"no installed message type {msgtype!r}: {err}") from err


_STAMP = {True: struct.Struct("<iI"), False: struct.Struct(">iI")}


def header_stamp_ns(raw: bytes) -> int:
    """Stamp [ns] of a CDR message whose first field is a Header or a builtin Time."""
    if len(raw) < 12:
        raise BagError(f"message of {len(raw)} bytes is too short to hold a stamp")
    sec, nsec = _STAMP[raw[1] == 1].unpack_from(raw, 4)
    return sec * 1_000_000_000 + nsec


# an MCAP Message record: opcode 0x05, record length, channel id, sequence 0, log and publish time
_MCAP_MESSAGE = struct.Struct("<BQHIQQ")
_MCAP_MESSAGE_FIELDS = _MCAP_MESSAGE.size - 9


def _mcap_write(storage: McapWriter, channel: int, timestamp: int, data: bytes) -> None:
    """rosbags' McapWriter.write (rosbags 0.11.9, uncompressed messages) in one struct.pack:
    the same bytes, chunk index and statistics (test_bags.py writes both ways and compares the
    files), at about a third of the cost; the batch engine writes 10,809 messages a run."""
    storage.message_start_time = min(timestamp, storage.message_start_time)
    storage.message_end_time = max(timestamp, storage.message_end_time)
    storage.channel_stats[channel] += 1
    chunk = storage.chunk
    chunk.message_start_time = min(timestamp, chunk.message_start_time)
    chunk.message_end_time = max(timestamp, chunk.message_end_time)
    bio = chunk.bio
    chunk.msgs[channel].append((timestamp, bio.tell()))
    bio.write(
        _MCAP_MESSAGE.pack(
            0x05, _MCAP_MESSAGE_FIELDS + len(data), channel, 0, timestamp, timestamp
        )
    )
    bio.write(data)
    if bio.tell() > 2**20:
        storage.close_chunk()


class BagWriter:
    """A rosbag2 bag being written; close() (or the context manager) finishes it cleanly."""

    def __init__(
        self,
        path,
        storage: str = "mcap",
        metadata: dict | None = None,
        typestore=None,
        log_time_offset_ns: int = 0,
        fast: bool = True,
        track: tuple = (),
    ):
        if storage not in STORAGES:
            raise BagError(f"storage must be one of {sorted(STORAGES)}, got {storage!r}")
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"bag {self.path} already exists; choose a new path")
        self.typestore = typestore or dicycle_typestore()
        self._writer = Writer(self.path, version=9, storage_plugin=STORAGES[storage])
        self._writer.open()
        # rosbags' own write checks the connection against a list of dataclasses (by value) per
        # message; this writer only writes connections it added itself
        self._fast_mcap = (
            fast
            and type(self._writer.storage) is McapWriter
            and self._writer.compression_mode == CompressionMode.NONE
        )
        self.log_time_offset_ns = int(log_time_offset_ns)
        metadata = dict(metadata or {})
        if self.log_time_offset_ns:
            metadata[LOG_TIME_OFFSET_KEY] = self.log_time_offset_ns
        for key, value in metadata.items():
            self._writer.set_custom_data(
                str(key), value if isinstance(value, str) else json.dumps(value)
            )
        self._connections = {}
        self.counts = {}
        # the header stamps written on these topics (record_account.StampRuns)
        self.stamp_runs = {topic: StampRuns() for topic in track}

    def add_topic(self, topic: str, msgtype: str):
        if topic not in self._connections:
            try:
                self._connections[topic] = self._writer.add_connection(
                    topic,
                    msgtype,
                    msgdef=message_definition(msgtype, self.typestore),
                    rihs01=self.typestore.hash_rihs01(msgtype),
                )
            except Exception as err:  # rosbags raises several types for an unknown msgtype
                raise BagError(f"cannot record {topic} as {msgtype}: {err}") from err
            self.counts[topic] = 0
        return self._connections[topic]

    def write(self, topic: str, raw: bytes, stamp_ns: int | None = None) -> None:
        stamp = header_stamp_ns(raw) if stamp_ns is None else stamp_ns
        if topic in self.stamp_runs:
            self.stamp_runs[topic].add(stamp)
        stamp += self.log_time_offset_ns
        connection = self._connections[topic]
        if self._fast_mcap:
            w = self._writer  # what rosbags' Writer.write keeps for metadata.yaml
            _mcap_write(w.storage, connection.id, stamp, raw)
            w.counts[connection.id] += 1
            w.min_timestamp = min(stamp, w.min_timestamp)
            w.max_timestamp = max(stamp, w.max_timestamp)
        else:
            self._writer.write(connection, stamp, raw)
        self.counts[topic] += 1

    def flush(self) -> None:
        """Hand everything written so far to the operating system, so that a process killed
        with SIGKILL leaves it readable (salvage): MCAP closes its pending chunk (rosbags keeps
        up to 1 MiB in memory), sqlite3 commits (rosbags commits only at close)."""
        storage = self._writer.storage if self._writer is not None else None
        if isinstance(storage, McapWriter):
            if storage.chunk.msgs:  # a chunk holding messages, not only schemas
                storage.close_chunk()
            storage.bio.flush()
        elif isinstance(storage, Sqlite3Writer):
            storage.conn.commit()

    def set_custom_data(self, key: str, value) -> None:
        """Add one custom_data entry (JSON-encoded) to the bag's metadata, before close()."""
        text = value if isinstance(value, str) else json.dumps(value)
        self._writer.set_custom_data(str(key), text)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


@dataclass(frozen=True)
class BagMessage:
    topic: str
    msgtype: str
    stamp_ns: int
    raw: bytes


def open_reader(path, typestore=None) -> AnyReader:
    """An opened AnyReader, or BagError saying what is wrong with the bag."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"bag {path} does not exist")
    try:
        reader = AnyReader([path], default_typestore=typestore or dicycle_typestore())
        reader.open()
    except Exception as err:  # e.g. no metadata.yaml: a writer that died before closing
        raise BagError(f"cannot open bag {path}: {err}") from err
    return reader


def read_messages(path, topics=None, typestore=None):
    """Yield BagMessage in stamp order; raises BagError on a corrupt or truncated bag, after
    yielding what could be read."""
    reader = open_reader(path, typestore)
    offset = log_time_offset_ns(path)
    try:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        try:
            for conn, stamp, raw in reader.messages(connections=conns):
                yield BagMessage(conn.topic, conn.msgtype, stamp - offset, bytes(raw))
        except BagError:
            raise
        except Exception as err:
            raise BagError(f"bag {path} is corrupt or truncated: {err}") from err
    finally:
        reader.close()


def custom_data(path) -> dict:
    """The experiment metadata (rosbag2 custom_data, JSON-decoded) of a bag; {} if none."""
    meta = Path(path, "metadata.yaml")
    if not meta.exists():
        return {}
    try:
        loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
        info = yaml.load(meta.read_text(encoding="utf-8"), Loader=loader) or {}
    except yaml.YAMLError as err:
        raise BagError(f"{meta} is not valid YAML: {err}") from err
    custom = {}
    for key, value in (
        (info.get("rosbag2_bagfile_information") or {}).get("custom_data") or {}
    ).items():
        try:
            custom[key] = json.loads(value)
        except (TypeError, ValueError):
            custom[key] = value
    return custom


def log_time_offset_ns(path) -> int:
    """How much later than sim time the bag's timestamps are [ns] (0 unless it was recorded
    with wall-clock stamps)."""
    try:
        return int(custom_data(path).get(LOG_TIME_OFFSET_KEY, 0) or 0)
    except (TypeError, ValueError) as err:
        raise BagError(
            f"bag {path}: custom_data {LOG_TIME_OFFSET_KEY} is not an integer [ns]"
        ) from err


# libyaml's safe loader and dumper where PyYAML has them: the text of yaml.safe_dump (test_bags.py)
# at a tenth of the cost; every run's bag is annotated once
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_YAML_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def annotate(path, key: str, value) -> None:
    """Add (or replace) one custom_data entry (JSON-encoded) in a closed bag's metadata.yaml,
    e.g. the run's verdict once the run has ended; the message data are not touched."""
    meta = Path(path, "metadata.yaml")
    if not meta.exists():
        raise BagError(f"{path} has no metadata.yaml (not closed?); cannot annotate it")
    info = yaml.load(meta.read_text(encoding="utf-8"), Loader=_YAML_LOADER) or {}
    bag_info = info.setdefault("rosbag2_bagfile_information", {})
    custom = bag_info.get("custom_data") or {}
    custom[str(key)] = value if isinstance(value, str) else json.dumps(value)
    bag_info["custom_data"] = custom
    tmp = meta.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.dump(info, Dumper=_YAML_DUMPER, sort_keys=False), encoding="utf-8")
    os.replace(tmp, meta)


def bag_metadata(path, typestore=None) -> dict:
    """Topics with types and counts, duration, and the custom_data (JSON-decoded) of a bag."""
    reader = open_reader(path, typestore)
    try:
        custom = custom_data(path)
        return {
            "topics": {
                c.topic: {"type": c.msgtype, "count": c.msgcount} for c in reader.connections
            },
            "duration_ns": reader.duration,
            "message_count": reader.message_count,
            "custom_data": custom,
        }
    finally:
        reader.close()


def _records(buf: bytes, pos: int = 0):
    """(opcode, body, complete) of the MCAP records in buf from pos; the last one may be cut."""
    while pos + 9 <= len(buf):
        opcode = buf[pos]
        (length,) = struct.unpack_from("<Q", buf, pos + 1)
        if pos + 9 + length > len(buf):
            yield opcode, buf[pos + 9 :], False  # the cut record: its readable beginning
            return
        yield opcode, buf[pos + 9 : pos + 9 + length], True
        pos += 9 + length


def _string(body: bytes, pos: int):
    (n,) = struct.unpack_from("<I", body, pos)
    return body[pos + 4 : pos + 4 + n].decode("utf-8"), pos + 4 + n


def stopped_at(messages) -> str:
    """Where reading stopped, for a damage note: the last readable message's time from the
    bag's first [s], and its stamp [s]."""
    if not messages:
        return "nothing readable"
    stamps = [m.stamp_ns for m in messages]
    first, last = min(stamps), max(stamps)
    return (
        f"reading stopped at {(last - first) / 1e9:.3f} s from the first message "
        f"(stamp {last / 1e9:.3f} s)"
    )


def salvage_mcap(path) -> tuple[list, str]:
    """Read what a damaged MCAP file still holds, record by record (no summary, no index
    needed, the last uncompressed chunk read up to the cut): (messages as BagMessage, where it
    stopped). rosbags keeps up to 1 MiB in its pending chunk; the recorder flushes it every
    flush_period, so a recorder killed with SIGKILL loses at most that much time of data;
    SIGINT/SIGTERM close the bag completely."""
    files = sorted(Path(path).glob("*.mcap")) if Path(path).is_dir() else [Path(path)]
    if not files:
        raise BagError(f"no .mcap file in {path}")
    buf = files[0].read_bytes()
    if not buf:
        return [], "empty file: its writer died before handing anything to the OS"
    if not buf.startswith(b"\x89MCAP"):
        raise BagError(f"{files[0]} is not an MCAP file (bad magic)")
    schemas, channels, out = {}, {}, []
    why = "end of file"

    def visit(opcode, body, complete):
        if opcode == 0x03 and complete:  # Schema
            (sid,) = struct.unpack_from("<H", body, 0)
            schemas[sid], _ = _string(body, 2)
        elif opcode == 0x04 and complete:  # Channel
            cid, sid = struct.unpack_from("<HH", body, 0)
            topic, _ = _string(body, 4)
            channels[cid] = (topic, schemas.get(sid, ""))
        elif opcode == 0x05 and complete:  # Message
            cid, _seq, log_time = struct.unpack_from("<HIQ", body, 0)
            if cid in channels:
                out.append(
                    BagMessage(channels[cid][0], channels[cid][1], log_time, bytes(body[22:]))
                )

    for opcode, body, complete in _records(buf, 8):
        if opcode == 0x06:  # Chunk (a cut one is read up to the cut)
            try:
                _start, _end, _size, _crc = struct.unpack_from("<QQQI", body, 0)
                compression, pos = _string(body, 28)
                (rec_len,) = struct.unpack_from("<Q", body, pos)
            except (struct.error, UnicodeDecodeError):
                why = "stopped in a cut chunk header"
                break
            inner = body[pos + 8 : pos + 8 + rec_len]
            if compression:
                if len(inner) < rec_len:
                    why = f"stopped in a cut {compression} chunk"
                    break
                continue  # compressed chunks: not ours to decode here
            for op, b, whole in _records(inner):
                visit(op, b, whole)
            if len(inner) < rec_len:
                why = "stopped in a cut chunk"
                break
        elif complete:
            visit(opcode, body, True)
        else:
            why = "stopped in a cut record"
    return out, why


def salvage_sqlite3(path) -> tuple[list, str]:
    """The committed messages of a sqlite3 bag whose writer died before closing it (no
    metadata.yaml): (messages as BagMessage, note)."""
    files = sorted(Path(path).glob("*.db3")) if Path(path).is_dir() else [Path(path)]
    if not files:
        raise BagError(f"no .db3 file in {path}")
    try:
        # read-write: sqlite rolls back the journal of the transaction the dead writer left open
        with sqlite3.connect(files[0]) as conn:
            rows = conn.execute(
                "SELECT topics.name, topics.type, messages.timestamp, messages.data "
                "FROM messages JOIN topics ON messages.topic_id = topics.id "
                "ORDER BY messages.timestamp"
            ).fetchall()
    except sqlite3.Error as err:
        raise BagError(f"{files[0]} is not a readable rosbag2 sqlite3 file: {err}") from err
    return [
        BagMessage(topic, msgtype, stamp, bytes(data)) for topic, msgtype, stamp, data in rows
    ], "committed rows of the sqlite3 file"


WALL_CLOCK_NS = 10**17  # ~3 years: a log time this far past its header stamp is a wall-clock stamp


def salvage(path) -> tuple[list, str]:
    """What a bag that cannot be opened normally still holds (MCAP or sqlite3), stamps in sim
    time. A writer that died before closing left no metadata.yaml, so a wall-clock bag's
    offset is then taken from its first message (log time minus header stamp)."""
    folder = Path(path)
    if folder.is_dir() and any(folder.glob("*.db3")) or folder.suffix == ".db3":
        msgs, why = salvage_sqlite3(path)
    else:
        msgs, why = salvage_mcap(path)
    offset = log_time_offset_ns(folder if folder.is_dir() else folder.parent)
    if not offset and msgs and len(msgs[0].raw) >= 12:
        guess = msgs[0].stamp_ns - header_stamp_ns(msgs[0].raw)
        offset = guess if guess > WALL_CLOCK_NS else 0
    if offset:
        msgs = [BagMessage(m.topic, m.msgtype, m.stamp_ns - offset, m.raw) for m in msgs]
    return msgs, why
