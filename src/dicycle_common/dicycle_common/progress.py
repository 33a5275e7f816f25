"""How far each node of a run has got, for the launcher's liveness watch: one 64-bit counter
per node in a small file of the run folder that the launcher creates and maps, and each node
maps and advances (the plant writes its period index, the others count their outputs: samples,
tilts, torques, bag writes). No message, no DDS: a stopped or hung process simply stops its
counter. A node started without the launcher's board (DICYCLE_PROGRESS unset) counts nothing.
Free of rclpy."""

from __future__ import annotations

import ctypes
import mmap
import os

ENV = "DICYCLE_PROGRESS"  # "<board file>:<slot>", set by the launcher for each node
NAMES_ENV = "DICYCLE_PROGRESS_NAMES"  # the board's nodes, slot by slot, comma-separated
FLOW_WINDOW = 500  # periods a lockstep plant may run ahead of the recorder (half its history)
SLOTS = 32
# one aligned 8-byte store per update and one load per read: struct.pack_into wrote the bytes one
# by one, and the launcher read 1066 torn (backward) values in 495,000 reads of a counting writer
_BOARD = ctypes.c_uint64 * SLOTS
_SIZE = ctypes.sizeof(_BOARD)


class Board:
    """The launcher's side: a zeroed board for `names` (slot i for names[i]) at `path`."""

    def __init__(self, path, names):
        if len(names) > SLOTS:
            raise ValueError(f"at most {SLOTS} nodes on a progress board, got {len(names)}")
        self.path = os.fspath(path)
        self.names = list(names)
        with open(self.path, "wb") as fh:
            fh.write(bytes(_SIZE))
        with open(self.path, "r+b") as fh:
            self._map = mmap.mmap(fh.fileno(), _SIZE)
        self._slots = _BOARD.from_buffer(self._map)

    def env_for(self, name: str) -> str:
        return f"{self.path}:{self.names.index(name)}"

    def read(self) -> dict:
        """{name: its counter now}."""
        slots = self._slots
        return {name: slots[i] for i, name in enumerate(self.names)}

    def close(self) -> None:
        del self._slots  # the map cannot close while a view of it lives
        self._map.close()


class _Counter:
    """A node's side: its slot of the board named in DICYCLE_PROGRESS."""

    def __init__(self, spec: str):
        path, _, slot = spec.rpartition(":")
        index = int(slot)
        if not 0 <= index < SLOTS:
            raise ValueError(f"progress slot {index} is not in [0, {SLOTS})")
        with open(path, "r+b") as fh:
            self._map = mmap.mmap(fh.fileno(), _SIZE)
        self._slots = _BOARD.from_buffer(self._map)
        self._index = index
        self.count = 0

    def tick(self) -> None:
        self.count += 1
        self._slots[self._index] = self.count

    def mark(self, value: int) -> None:
        self.count = value
        self._slots[self._index] = value


class _NoBoard:
    count = 0

    def tick(self) -> None:
        pass

    def mark(self, value: int) -> None:
        pass


def peer(name: str):
    """A function that reads node `name`'s counter on this process's board, or None (no board,
    or no such node on it)."""
    spec = os.environ.get(ENV, "")
    names = os.environ.get(NAMES_ENV, "").split(",")
    if not spec or name not in names:
        return None
    try:
        with open(spec.rpartition(":")[0], "r+b") as fh:
            view = mmap.mmap(fh.fileno(), _SIZE)
    except (OSError, ValueError):
        return None
    slots, index = _BOARD.from_buffer(view), names.index(name)
    return lambda: slots[index]


_counter = None


def counter():
    """This process's counter (made once, from DICYCLE_PROGRESS; a no-op without it or when its
    board cannot be opened: progress is only watched, never needed to run)."""
    global _counter
    if _counter is None:
        spec = os.environ.get(ENV, "")
        try:
            _counter = _Counter(spec) if spec else _NoBoard()
        except (OSError, ValueError):
            _counter = _NoBoard()
    return _counter
