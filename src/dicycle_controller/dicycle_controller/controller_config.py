"""Parameter table of the balance controller node and the settings built from it."""

from __future__ import annotations

from dataclasses import dataclass

from dicycle_common.errors import ParameterError

from .controller import ControllerSettings
from .law import BalanceGains, GainError
from .supervisor import OperatingRules, RuleError

# name: (type, unit, description, low, high)
PARAMETERS = {
    "mode": (
        str,
        "",
        "'electric', 'hybrid' (pedals set the speed the law tracks, the motor takes the pedal "
        "torque off the frame) or 'manual' (no motor torque)",
        None,
        None,
    ),
    "live_tuning": (
        bool,
        "",
        "accept live changes of the LIVE parameters (each one logged, printed by the launcher "
        "and kept in the run's summary and bag); false: every change is refused",
        None,
        None,
    ),
    "k1": (float, "A/rad", "current per tilt", -1e5, 1e5),
    "k2": (float, "A/rad^3", "current per tilt cubed", -1e5, 1e5),
    "k3": (float, "A·s/rad", "current per tilt rate", -1e5, 1e5),
    "k4": (float, "A·s/rad", "current per wheel rate", -1e5, 1e5),
    "torque_constant": (float, "N·m/A", "wheel torque per motor current k", 1e-6, 1e4),
    "max_current": (float, "A", "motor current limit", 1e-6, 1e4),
    "max_torque": (float, "N·m", "wheel torque limit", 1e-6, 1e4),
    "max_torque_rate": (float, "N·m/s", "torque slew limit", 1e-3, 1e7),
    "start_tilt_limit": (float, "rad", "power-up and engagement only within this tilt", 0.0, 1.5),
    "fall_tilt_limit": (float, "rad", "beyond this tilt: fall, torque off", 0.0, 1.55),
    "speed_limit": (float, "m/s", "push-back above this speed", 0.0, 100.0),
    "speed_hysteresis": (float, "m/s", "push-back ends below speed_limit minus this", 0.0, 10.0),
    "pushback_gain": (float, "N·m/(m/s)", "push-back torque per m/s over the limit", 0.0, 1e4),
    "pushback_max_torque": (float, "N·m", "push-back torque bound", 0.0, 1e4),
    "estimate_timeout": (
        float,
        "s",
        "an estimate older than this (wall) is stale: SAFE_STOP",
        1e-3,
        60.0,
    ),
    "safe_ramp_time": (
        float,
        "s",
        "SAFE_STOP ramps the torque to 0 over this sim time",
        0.0,
        60.0,
    ),
    "beginner": (bool, "", "beginner mode: the speed limit is beginner_speed_limit", None, None),
    "beginner_speed_limit": (
        float,
        "m/s",
        "speed limit in beginner mode (Segway beginner key: 6 mph)",
        0.0,
        100.0,
    ),
    "reduced_speed_limit": (
        float,
        "m/s",
        "speed limit in REDUCED (reduced performance)",
        0.0,
        100.0,
    ),
    "mat_sensor_count": (
        int,
        "-",
        "rider-detect sensors under the mat (paper 3.2.1: four)",
        1,
        16,
    ),
    "full_speed_sensors": (
        int,
        "-",
        "fewer loaded, but one or more: REDUCED (Segway: three)",
        1,
        16,
    ),
    "stop_deceleration": (
        float,
        "m/s^2",
        "STOPPING ramps the speed reference to 0 at this rate",
        0.05,
        20.0,
    ),
    "stop_window": (
        float,
        "s",
        "STOPPING lasts at least this sim time before STANDBY (Segway safety shutdown: 10 s)",
        0.0,
        600.0,
    ),
    "standstill_speed": (
        float,
        "m/s",
        "below this speed, the reference at 0, the vehicle stands",
        1e-3,
        5.0,
    ),
    "soc_low": (float, "-", "battery state of charge at or below this: REDUCED", 0.0, 1.0),
    "soc_full": (
        float,
        "-",
        "battery state of charge at or above this (no room to regenerate): REDUCED",
        0.0,
        1.0,
    ),
    "soc_empty": (float, "-", "battery state of charge at or below this: STOPPING", 0.0, 1.0),
    "speed_gain": (
        float,
        "A·s/rad",
        "current per wheel-rate error where a speed reference is tracked (hybrid, STOPPING)",
        0.0,
        1e5,
    ),
    "pedal_mass": (float, "kg", "hybrid: mass the pedal torque accelerates", 1.0, 1e4),
    "pedal_drag": (float, "N·s/m", "hybrid: generator drag on the pedalled speed", 0.0, 1e4),
    "pedal_brake_gain": (
        float,
        "-",
        "hybrid: a braking pedal torque counts this many times (the motor brakes "
        "harder and regenerates)",
        1.0,
        100.0,
    ),
    "battery_energy": (float, "J", "usable battery energy", 1.0, 1e10),
    "initial_soc": (float, "-", "battery state of charge at power-up", 0.0, 1.0),
    "stick_shake_reserve": (
        float,
        "-",
        "stick-shake warning when |torque| reaches this share of max_torque",
        0.0,
        1.0,
    ),
    "auto_power_on": (bool, "", "press the power switch at the first estimate", None, None),
    "mat_default": (
        bool,
        "",
        "rider mat state (all sensors loaded or none) until mat_pressed or mat_load arrives",
        None,
        None,
    ),
    "wheel_radius": (float, "m", "wheel radius for the speed, as in the plant", 0.05, 1.0),
    "encoder_wait": (
        float,
        "s",
        "wall time an estimate waits for the encoder sample of its stamp",
        0.0,
        10.0,
    ),
    "run_end": (
        float,
        "s",
        "sim time of the run's last state (scripts/graph.py sets the plant's duration): "
        "once it is answered the run is over and the watchdog stays quiet, 0 = not known",
        0.0,
        1e7,
    ),
    "command_token": (
        int,
        "-",
        "WheelTorque token the plant obeys (scripts/graph.py draws one per run)",
        0,
        2**63 - 1,
    ),
    "wait_readers": (
        str,
        "",
        "'wheel_torque:N,controller_status:M': matched readers each output needs before "
        "the node subscribes to tilt and wheel_encoder (dicycle_common.output_gate), '' = none",
        None,
        None,
    ),
}

LIVE = (
    "mode",
    "k1",
    "k2",
    "k3",
    "k4",
    "torque_constant",
    "max_current",
    "max_torque",
    "max_torque_rate",
    "start_tilt_limit",
    "fall_tilt_limit",
    "speed_limit",
    "speed_hysteresis",
    "pushback_gain",
    "pushback_max_torque",
    "estimate_timeout",
    "safe_ramp_time",
    "beginner",
    "beginner_speed_limit",
    "reduced_speed_limit",
    "full_speed_sensors",
    "stop_deceleration",
    "stop_window",
    "standstill_speed",
    "soc_low",
    "soc_full",
    "soc_empty",
    "speed_gain",
    "pedal_mass",
    "pedal_drag",
    "pedal_brake_gain",
    "stick_shake_reserve",
)
RULES = (
    "start_tilt_limit",
    "fall_tilt_limit",
    "speed_limit",
    "speed_hysteresis",
    "pushback_gain",
    "pushback_max_torque",
    "estimate_timeout",
    "safe_ramp_time",
    "beginner",
    "beginner_speed_limit",
    "reduced_speed_limit",
    "mat_sensor_count",
    "full_speed_sensors",
    "stop_deceleration",
    "stop_window",
    "standstill_speed",
    "soc_low",
    "soc_full",
    "soc_empty",
)
SETTINGS = (
    "max_torque_rate",
    "speed_gain",
    "pedal_mass",
    "pedal_drag",
    "pedal_brake_gain",
    "wheel_radius",
    "battery_energy",
    "initial_soc",
    "stick_shake_reserve",
)


@dataclass(frozen=True)
class ControllerNodeConfig:
    settings: ControllerSettings
    auto_power_on: bool
    mat_default: bool
    wheel_radius: float
    encoder_wait: float
    command_token: int
    run_end: float = 0.0
    live_tuning: bool = True

    @classmethod
    def from_values(cls, v: dict) -> "ControllerNodeConfig":
        return cls(
            settings=settings_from_values(v),
            auto_power_on=bool(v["auto_power_on"]),
            mat_default=bool(v["mat_default"]),
            wheel_radius=float(v["wheel_radius"]),
            encoder_wait=float(v["encoder_wait"]),
            command_token=int(v["command_token"]),
            run_end=float(v["run_end"]),
            live_tuning=bool(v["live_tuning"]),
        )


def settings_from_values(v: dict) -> ControllerSettings:
    """ControllerSettings from parameter values; ParameterError names the offending one."""
    try:
        gains = BalanceGains(
            v["k1"],
            v["k2"],
            v["k3"],
            v["k4"],
            v["torque_constant"],
            v["max_current"],
            v["max_torque"],
        )
        rules = OperatingRules(**{name: v[name] for name in RULES})
        return ControllerSettings(gains, rules, v["mode"], **{name: v[name] for name in SETTINGS})
    except (GainError, RuleError) as err:
        raise ParameterError(str(err)) from err
