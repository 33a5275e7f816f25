"""The balance controller: the paper's law under the operating rules, free of ROS.

One call per control instant turns an estimate (theta, theta_dot), the wheel speed and the
rider's mat and pedal inputs into a wheel torque:

* BALANCING: tau = k (k1 theta + k2 theta^3 + k3 theta_dot + k4 phi_dot), current and torque
  limited (law.py); PUSHBACK adds the rules' push-back torque; both are slew-limited to
  ``max_torque_rate``.
* SAFE_STOP: the torque ramps linearly from its value at entry to 0 over ``safe_ramp_time``.
* OFF, STANDBY, FALLEN: 0 at once (torque off).

Operating modes (i-Bike, paper 1): ``electric`` - the motor balances and drives (the law as
configured); ``hybrid`` - the motor balances and the rider's pedals drive: k4 is not used, so
the motor does not fight the pedalled speed; ``manual`` - no motor torque at all (the states
are still tracked and published). Motor and pedal power are tau (phi_dot - theta_dot), the
power each delivers to the wheels relative to the frame; negative motor power is regeneration.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .law import BalanceGains, GainError, balance_torque
from .supervisor import ACTIVE, FALLEN, OFF, PUSHBACK, SAFE_STOP, STANDBY, Inputs, OperatingRules, Supervisor

MODES = ("electric", "hybrid", "manual")


@dataclass(frozen=True)
class ControllerSettings:
    gains: BalanceGains = BalanceGains()
    rules: OperatingRules = OperatingRules()
    mode: str = "electric"
    max_torque_rate: float = 3000.0    # slew limit of the commanded torque [N·m/s]

    def __post_init__(self):
        if self.mode not in MODES:
            raise GainError(f"mode must be one of {MODES}, got {self.mode!r}")
        if not (math.isfinite(self.max_torque_rate) and self.max_torque_rate > 0.0):
            raise GainError(f"max_torque_rate must be > 0 [N·m/s], got {self.max_torque_rate!r}")


@dataclass(frozen=True)
class Command:
    torque: float                # wheel torque [N·m], always finite
    current: float               # motor current behind it [A]
    state: int                   # supervisor state (ControllerStatus constants)
    state_name: str
    reason: str
    motor_power: float           # [W], negative when regenerating
    pedal_power: float           # [W]


@dataclass
class EnergyLedger:
    """Work of the held torques, period by period. Over [t_k-1, t_k] the motor holds the torque
    commanded at t_k-1 (zero-order hold), so its work is tau_k-1 times the integral of the
    relative rate phi_dot - theta_dot, taken by the trapezoid rule from the rates at both ends
    (within 0.1 % of the plant's exact tau (delta phi - delta psi): test_controller_core.py)."""

    motor: float = 0.0           # net energy the motor delivered [J]
    regenerated: float = 0.0     # energy returned by the motor (negative work) [J]
    pedal: float = 0.0           # energy the rider's pedals delivered [J]
    invalid_speed: int = 0       # instants with a non-finite wheel speed (taken as 0)
    _held: tuple = (0.0, 0.0, 0.0)   # (motor torque, pedal torque [N·m], relative rate [rad/s]) at t_k-1

    def account(self, dt: float, motor_torque: float, pedal_torque: float, relative_rate: float) -> None:
        """Close the period ending now (dt [s]) and hold this instant's torques for the next."""
        held_motor, held_pedal, held_rate = self._held
        mean_rate = 0.5 * (held_rate + relative_rate)
        motor = held_motor * mean_rate * dt
        self.motor += motor
        self.regenerated += max(0.0, -motor)
        self.pedal += held_pedal * mean_rate * dt
        self._held = (motor_torque, pedal_torque, relative_rate)


class BalanceController:
    def __init__(self, settings: ControllerSettings = ControllerSettings()):
        self.settings = settings
        self.supervisor = Supervisor(settings.rules)
        self.torque = 0.0
        self.energy = EnergyLedger()
        self._ramp_from = None
        self._last_t = None
        self._power_tried = False

    def reconfigure(self, settings: ControllerSettings) -> None:
        """Take new gains, rules or mode at run time (validated by the caller's constructors)."""
        self.settings = settings
        self.supervisor.rules = settings.rules

    def power(self, on: bool, theta: float, rider_present: bool):
        accepted, reason = self.supervisor.power(on, theta, rider_present)
        if accepted and not on:
            self.torque = 0.0
        return accepted, reason

    def answer_estimate(self, t: float, theta: float, theta_rate: float, speed: float, phi_dot: float,
                        rider_present: bool, pedal_torque: float, auto_power_on: bool):
        """(Command, power-on note or None) for a fresh tilt estimate at t [s]: with
        auto_power_on the power switch is pressed once, at the first estimate."""
        note = None
        if auto_power_on and not self._power_tried:
            self._power_tried = True
            note = self.power(True, theta, rider_present)
        return self.command(t, theta, theta_rate, True, speed, phi_dot, rider_present, pedal_torque), note

    def command(self, t: float, theta: float, theta_rate: float, estimate_fresh: bool, speed: float,
                phi_dot: float, rider_present: bool, pedal_torque: float = 0.0) -> Command:
        """Wheel torque for control instant t [s] (sim time; the slew and ramp use its steps)."""
        s = self.settings
        dt = 0.0 if self._last_t is None else max(0.0, t - self._last_t)
        self._last_t = t
        if not (math.isfinite(speed) and math.isfinite(phi_dot)):
            self.energy.invalid_speed += 1
            speed = phi_dot = 0.0
        valid = math.isfinite(theta) and math.isfinite(theta_rate)
        state = self.supervisor.step(Inputs(theta if valid else math.nan, estimate_fresh, rider_present,
                                            speed, abs(self.torque) < 1e-9))
        if state == SAFE_STOP:
            if self._ramp_from is None:
                self._ramp_from = self.torque
            ramp = s.rules.safe_ramp_time
            step = abs(self._ramp_from) * dt / ramp if ramp > 0.0 else math.inf
            self.torque = math.copysign(max(0.0, abs(self.torque) - step), self.torque)
        else:
            self._ramp_from = None
            if state in ACTIVE and s.mode != "manual":
                gains = s.gains if s.mode == "electric" else replace(s.gains, k4=0.0)
                target, _ = balance_torque(theta, theta_rate, phi_dot, gains)
                if state == PUSHBACK:
                    target += s.rules.pushback_torque(speed)
                target = max(-gains.max_torque, min(gains.max_torque, target))
                limit = s.max_torque_rate * dt
                self.torque += max(-limit, min(limit, target - self.torque))
            elif state in (OFF, STANDBY, FALLEN) or s.mode == "manual":
                self.torque = 0.0
        if not math.isfinite(self.torque):      # defensive: nothing non-finite reaches the motor
            self.torque = 0.0
        relative_rate = phi_dot - (theta_rate if valid else 0.0)
        pedal = pedal_torque if math.isfinite(pedal_torque) else 0.0
        motor_power = self.torque * relative_rate
        pedal_power = pedal * relative_rate
        self.energy.account(dt, self.torque, pedal, relative_rate)
        return Command(self.torque, self.torque / s.gains.torque_constant, state, self.supervisor.name,
                       self.supervisor.reason, motor_power, pedal_power)
