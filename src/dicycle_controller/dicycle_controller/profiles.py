"""Rider-input profiles tau_human(t) [N·m]: step, sine, chirp and a CSV of time/torque.

step:   amplitude for t >= start (0 before)
sine:   amplitude sin(2 pi f (t - start)) for t >= start
chirp:  amplitude sin(2 pi (f0 (t - start) + (f1 - f0) (t - start)^2 / (2 T))) over
        [start, start + T] (linear sweep f0 -> f1, instantaneous frequency f0 + (f1 - f0) s / T), 0
        after
csv:    linear interpolation of a 'time,torque[,pedal_torque]' file (header row optional),
        held at its end values outside its time span
"""

from __future__ import annotations

import csv
import math
import os
import stat
from dataclasses import dataclass
from functools import cached_property

import numpy as np

PROFILES = ("step", "sine", "chirp", "csv")
MAX_CSV_BYTES = 16 * 1024 * 1024  # a rider CSV larger than this is refused [bytes]


class ProfileError(ValueError):
    """A rider profile's parameters or CSV file are not usable."""


@dataclass(frozen=True)
class Profile:
    kind: str = "sine"
    amplitude: float = 10.0  # [N·m]
    frequency: float = 1.0  # sine [Hz]
    f0: float = 0.2  # chirp start [Hz]
    f1: float = 3.0  # chirp end [Hz]
    sweep_time: float = 30.0  # chirp duration T [s]
    start: float = 0.0  # [s]
    table: tuple = ()  # csv rows (t, torque, pedal)

    def __post_init__(self):
        if self.kind not in PROFILES:
            raise ProfileError(f"profile must be one of {PROFILES}, got {self.kind!r}")
        for name, unit, low, high in (
            ("amplitude", "N·m", -1e4, 1e4),
            ("frequency", "Hz", 0.0, 1e3),
            ("f0", "Hz", 0.0, 1e3),
            ("f1", "Hz", 0.0, 1e3),
            ("sweep_time", "s", 1e-3, 1e6),
            ("start", "s", 0.0, 1e6),
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and low <= v <= high):
                raise ProfileError(f"{name} must be in [{low}, {high}] {unit}, got {v!r}")
        if self.kind == "csv" and not self.table:
            raise ProfileError("a csv profile needs rows of time,torque[,pedal_torque]")

    def at(self, t: float) -> tuple[float, float]:
        """(tau_human [N·m], pedal torque [N·m]) at time t [s]."""
        s = t - self.start
        if self.kind == "csv":
            times, torques, pedals = self._columns
            return float(np.interp(t, times, torques)), float(np.interp(t, times, pedals))
        if s < 0.0:
            return 0.0, 0.0
        if self.kind == "step":
            return self.amplitude, 0.0
        if self.kind == "sine":
            return self.amplitude * math.sin(2 * math.pi * self.frequency * s), 0.0
        if s > self.sweep_time:
            return 0.0, 0.0
        phase = self.f0 * s + (self.f1 - self.f0) * s * s / (2 * self.sweep_time)
        return self.amplitude * math.sin(2 * math.pi * phase), 0.0

    def first_beyond(self, limit: float):
        """(t [s], torque, pedal [N·m]) of the profile's first input beyond `limit` in magnitude
        (what the plant refuses: its max_rider_torque), or None. A CSV is interpolated
        linearly between its rows, so its rows hold its extremes; a step, sine or chirp
        reaches |amplitude|."""
        if self.kind == "csv":
            return next(
                ((t, tq, pd) for t, tq, pd in self.table if abs(tq) > limit or abs(pd) > limit),
                None,
            )
        return (self.start, self.amplitude, 0.0) if abs(self.amplitude) > limit else None

    @cached_property
    def _columns(self):
        """(times, torques, pedal torques) of the CSV rows, built once."""
        return tuple(np.array(col, dtype=float) for col in zip(*self.table))

    def instantaneous_frequency(self, t: float) -> float:
        """The chirp's (or sine's) frequency at t [Hz]."""
        if self.kind == "sine":
            return self.frequency
        s = min(max(t - self.start, 0.0), self.sweep_time)
        return self.f0 + (self.f1 - self.f0) * s / self.sweep_time


def read_csv_table(path: str) -> tuple:
    """Rows (t [s], torque [N·m], pedal [N·m]) of a time,torque[,pedal_torque] CSV file: a
    regular file of at most MAX_CSV_BYTES (a FIFO blocked the start-up, and /dev/zero was read
    into 2.9 GB in 7.8 s, issue 41)."""
    rows = []
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            raise ProfileError(
                f"rider profile {path} is not a regular file (a device, FIFO or folder)"
            )
        if info.st_size > MAX_CSV_BYTES:
            raise ProfileError(
                f"rider profile {path} is {info.st_size} bytes, more than {MAX_CSV_BYTES} "
                "(a rider's time,torque table is far smaller)"
            )
        with open(path, newline="", encoding="utf-8") as fh:
            for lineno, row in enumerate(csv.reader(fh), 1):
                if not row or row[0].strip().startswith("#"):
                    continue
                try:
                    vals = [float(v) for v in row]
                except ValueError:
                    if lineno == 1:
                        continue  # a header row
                    raise ProfileError(f"{path}:{lineno}: not numbers: {row}") from None
                if len(vals) not in (2, 3) or not all(math.isfinite(v) for v in vals):
                    raise ProfileError(
                        f"{path}:{lineno}: need finite time,torque[,pedal_torque], got {row}"
                    )
                rows.append((vals[0], vals[1], vals[2] if len(vals) == 3 else 0.0))
    except OSError as err:
        raise ProfileError(f"cannot read rider profile {path}: {err}") from err
    if not rows:
        raise ProfileError(f"{path} holds no time,torque rows")
    if any(b[0] <= a[0] for a, b in zip(rows, rows[1:])):
        raise ProfileError(f"{path}: times must increase strictly")
    return tuple(rows)
