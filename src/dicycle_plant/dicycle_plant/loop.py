"""Control-period bookkeeping of the plant, free of ROS: stamps, input validation, hold, lockstep.

Period k covers sim time [t_k, t_k+1), t_k = k * period. In lockstep the plant publishes the
state stamped t_k and integrates period k only once the wheel torque stamped t_k arrived; a
command with another stamp is stale (a duplicate) or early and is not used for period k.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .config import PlantConfig
from .params import ParameterError
from .simulation import Simulator, initial_state

NS = 1_000_000_000


@dataclass
class InputCounters:
    rejected_wheel: int = 0      # NaN/Inf or out-of-range wheel torque commands
    rejected_rider: int = 0      # NaN/Inf or out-of-range rider torques
    stale_wheel: int = 0         # lockstep: commands stamped for another period
    wheel_timeouts: int = 0      # periods run with the wheel torque dropped to 0
    rider_timeouts: int = 0      # periods in which the rider input fell back to 0


class PlantLoop:
    """Owns the simulator and decides which inputs each control period integrates."""

    def __init__(self, cfg: PlantConfig):
        self.cfg = cfg
        self.params = cfg.model_params()
        x0 = initial_state(self.params, pitch=cfg.initial_pitch,
                           rider_angle=cfg.initial_rider_angle, speed=cfg.initial_speed)
        self.sim = Simulator(self.params, x0, physics_rate=cfg.physics_rate)
        self.steps_per_period = self.sim.steps_per(cfg.control_period)
        self.period_ns = round(cfg.control_period * NS)
        if abs(self.period_ns - cfg.control_period * NS) > 1e-3:
            raise ParameterError(f"control_rate {cfg.control_rate} Hz must give a whole number of ns")
        self.k = 0
        self.counters = InputCounters()
        self.wheel_torque = 0.0          # last valid command (realtime hold)
        self.rider = (0.0, 0.0)          # last valid (tau_human, tau_pedal)
        self._rider_stamp_ns = None

    @property
    def stamp_ns(self) -> int:
        """Stamp of the current state, t_k [ns]."""
        return self.k * self.period_ns

    @property
    def done(self) -> bool:
        return self.cfg.duration > 0.0 and self.stamp_ns >= round(self.cfg.duration * NS)

    def valid_wheel(self, torque: float) -> bool:
        ok = math.isfinite(torque) and abs(torque) <= self.cfg.max_wheel_torque
        if not ok:
            self.counters.rejected_wheel += 1
        return ok

    def offer_rider(self, stamp_ns: int, torque: float, pedal: float) -> bool:
        """Store a rider input; False (and counted) when NaN/Inf or out of range."""
        lim = self.cfg.max_rider_torque
        if not (math.isfinite(torque) and math.isfinite(pedal) and abs(torque) <= lim
                and abs(pedal) <= lim):
            self.counters.rejected_rider += 1
            return False
        self.rider = (torque, pedal)
        self._rider_stamp_ns = stamp_ns
        return True

    def classify_stamp(self, stamp_ns: int) -> str:
        """'current', 'stale' (older than t_k) or 'early' (newer) for a lockstep command."""
        if stamp_ns == self.stamp_ns:
            return "current"
        if stamp_ns < self.stamp_ns:
            self.counters.stale_wheel += 1
            return "stale"
        return "early"

    def _rider_inputs(self):
        if self._rider_stamp_ns is None:
            return 0.0, 0.0
        if self.stamp_ns - self._rider_stamp_ns > self.cfg.rider_timeout * NS:
            self.counters.rider_timeouts += 1
            self._rider_stamp_ns = None
            self.rider = (0.0, 0.0)
        return self.rider

    def step(self, wheel_torque: float) -> None:
        """Integrate period k with wheel torque [N·m] (already validated) held; k -> k + 1."""
        tau_h, tau_p = self._rider_inputs()
        self.sim.advance(self.steps_per_period, (wheel_torque, tau_h, tau_p))
        self.k += 1
