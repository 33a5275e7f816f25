"""Authenticated loop messages: every message the loop's nodes exchange carries a code that only
holders of the run's secret can compute, so a foreign publisher in the run's domain (a fake
/tilt, a replayed bag, a copied wheel token) is refused and counted instead of acted on.

The CDR bytes are first padded with zeros to a multiple of 4, as Fast DDS pads what it sends (a
bare trailer after 315 bytes arrived one byte off); the code is keyed BLAKE2b (RFC 7693's MAC
mode) over the topic's name and those bytes (the stamp is in them), 16 bytes, and goes after
them: MAGIC, then the code. BLAKE2b rather than HMAC-SHA256 for the cost: 1.25 against 3.3 us a
300-byte message here, and a period signs or checks about 15. A reader that strips the code gets
the very bytes the unsigned message arrived as. Readers that deserialize (rclpy, the CLI, the
analysis node) ignore trailing bytes; the recorder and the Foxglove bridge strip it (rosbags
refuses a CDR message with bytes after it). The secret is 32 random bytes per run in
<run>/loop.key (mode 0600), named to each node by DICYCLE_LOOP_KEY_FILE; it never goes on the
bus. A node started without the variable (a replay of a vehicle's bag, a node of your own)
neither signs nor checks. Free of rclpy.

Measured before (cf5c450): a fake /tilt felled the vehicle in 0.36 s, a fake /state in 0.65 s, a
replayed bag in about 1 s, a copied token in 0.29 s. The PyPI Fast DDS (2.14.5) is built without
DDS Security (its library holds no PKI-DH or AES-GCM-GMAC plugin and logs "security is disabled"
for security tokens), so SROS2 cannot do this here.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import secrets
import stat

from .audit import marked_json

ENV = "DICYCLE_LOOP_KEY_FILE"
MAGIC = b"\xd1\xc7\xa0\x55"
TAG = 16  # bytes of the code
TRAILER = len(MAGIC) + TAG
KEY_BYTES = 32
REPORT_MARK = "refused loop messages: "
# the topics the loop's nodes sign (dicycle_common.wire, the IMU node): the recorder keeps only
# what carries the run's code there, and strips the code of the rest
SIGNED_TOPICS = (
    "/state", "/imu/data_raw", "/rider/imu/data_raw", "/wheel_encoder", "/tilt", "/imu/data",
    "/wheel_torque", "/controller_status",
)  # fmt: skip
# /clock cannot carry a code: rosgraph_msgs/Clock is a bounded type, and Fast DDS refuses to
# publish more bytes than its bound ("cannot publish data"). The recorder keeps a /clock only
# at the stamp of a state of the run it recorded; the controller reads /clock only while its
# estimate is stale, and the plant accepts a torque only for its own current stamp.


class AuthError(ValueError):
    """The run's secret cannot be used: missing, unreadable, readable by others, or too short."""


def new_key_file(path) -> str:
    """Write a new secret to `path` (mode 0600, created exclusively); its path."""
    path = os.fspath(path)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(secrets.token_bytes(KEY_BYTES))
    return path


def read_key(path) -> bytes:
    try:
        info = os.stat(path)
        with open(path, "rb") as fh:
            key = fh.read(KEY_BYTES + 1)
    except OSError as err:
        raise AuthError(f"cannot read the loop key {path}: {err}") from err
    if info.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise AuthError(f"the loop key {path} is readable by others (mode {info.st_mode:o})")
    if len(key) != KEY_BYTES:
        raise AuthError(f"the loop key {path} holds {len(key)} bytes, not {KEY_BYTES}")
    return key


def _split(data: bytes):
    """(CDR bytes, code) of a message with a trailer, or None."""
    if len(data) < TRAILER or data[-TRAILER:-TAG] != MAGIC:
        return None
    return data[:-TRAILER], data[-TAG:]


def strip(data: bytes) -> bytes:
    """The CDR bytes of a message, without its code if it carries one."""
    parts = _split(bytes(data))
    return data if parts is None else parts[0]


class LoopAuth:
    """One process's signing and checking, with its refusals counted by topic and reason."""

    def __init__(self, key: bytes | None):
        self.key = key
        self.path = ""
        self.refused = {}  # topic -> {"unsigned": n, "bad code": n}

    @property
    def enabled(self) -> bool:
        return self.key is not None

    def code(self, topic: str, payload: bytes) -> bytes:
        return hashlib.blake2b(topic.encode() + payload, key=self.key, digest_size=TAG).digest()

    def sign(self, topic: str, payload: bytes) -> bytes:
        if self.key is None:
            return payload
        payload += bytes(-len(payload) % 4)
        return payload + MAGIC + self.code(topic, payload)

    def check(self, topic: str, data: bytes):
        """The CDR bytes of a message of `topic` whose code is the run's, else None (counted).
        Without a key every message passes (its code, if any, stripped)."""
        if self.key is None:
            return strip(data)
        parts = _split(bytes(data))
        if parts is None:
            self.refuse(topic, "unsigned")
            return None
        payload, code = parts
        if not hmac.compare_digest(code, self.code(topic, payload)):
            self.refuse(topic, "bad code")
            return None
        return payload

    def refuse(self, topic: str, reason: str) -> None:
        counts = self.refused.setdefault(topic, {})
        counts[reason] = counts.get(reason, 0) + 1

    def report_line(self) -> str:
        """The log line of this process's refusals (parse_report reads it), or ''."""
        return REPORT_MARK + json.dumps(self.refused, sort_keys=True) if self.refused else ""


def parse_report(line: str):
    """The refusals a node's report line holds ({topic: {reason: count}}), or None."""
    return marked_json(line, REPORT_MARK)


_auth = None


def loop_auth() -> LoopAuth:
    """This process's LoopAuth, made once from DICYCLE_LOOP_KEY_FILE (none: nothing signed or
    checked); AuthError when the variable names a key that cannot be used."""
    global _auth
    if _auth is None:
        path = os.environ.get(ENV, "")
        _auth = LoopAuth(read_key(path) if path else None)
        _auth.path = path
    return _auth


def reset_loop_auth() -> None:
    """Forget this process's LoopAuth: a launcher that runs nodes in its own process (graph.py
    --single-process) calls it before each run, once the run's DICYCLE_LOOP_KEY_FILE is set."""
    global _auth
    _auth = None
