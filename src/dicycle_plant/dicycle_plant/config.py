"""Plant configuration: parameter table (names, units, ranges) and the frozen config built from it.

The node declares exactly these parameters; the defaults live only in config/plant.yaml.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .model import FullModelParams, SimplifiedModelParams
from .params import ParameterError, VehicleParams, rider_preset
from .rider import RIDER_MODELS, PosturalParams
from .terrain import make_terrain

# name: (type, unit, description, low, high); low/high None for strings
PARAMETERS = {
    "model": (str, "", "plant model: 'full' or 'simplified'", None, None),
    "mode": (
        str,
        "",
        "'lockstep' (deterministic, waits for each torque) or 'realtime'",
        None,
        None,
    ),
    "physics_rate": (float, "Hz", "RK4 integration rate", 10.0, 100000.0),
    "control_rate": (float, "Hz", "input hold period and state/clock publish rate", 1.0, 10000.0),
    "duration": (float, "s", "simulated time after which the node exits, 0 = forever", 0.0, 1e7),
    "rider": (str, "", "Table 1 subject A-G", None, None),
    "seat_stiffness_ratio": (float, "-", "passive seat stiffness over m3 g l_C3", 0.0, 100.0),
    "seat_damping_ratio": (float, "s", "passive seat damping over m3 g l_C3", 0.0, 100.0),
    "wheel_radius": (float, "m", "wheel radius r", 0.05, 1.0),
    "wheel_mass": (float, "kg", "wheel pair mass m1", 0.01, 200.0),
    "wheel_inertia": (float, "kg·m^2", "wheel pair MOI about the axle I1", 1e-4, 50.0),
    "frame_mass": (float, "kg", "frame mass m2", 0.01, 500.0),
    "frame_com_height": (float, "m", "axle to frame COM l_bike", 0.0, 2.0),
    "frame_inertia": (float, "kg·m^2", "frame MOI about its COM I2", 1e-4, 100.0),
    "seat_height": (float, "m", "axle to seat hinge l_seat-axle", 0.0, 2.0),
    "terrain": (str, "", "'flat' or 'bump'", None, None),
    "bump_height": (float, "m", "speed bump height", 0.0, 0.3),
    "bump_length": (float, "m", "speed bump foot-to-foot length", 0.05, 20.0),
    "bump_start": (float, "m", "abscissa of the bump's first foot", -1e6, 1e6),
    "initial_pitch": (float, "rad", "frame pitch at t = 0", -1.5, 1.5),
    "initial_rider_angle": (float, "rad", "rider angle relative to the frame at t = 0", -1.5, 1.5),
    "initial_speed": (float, "m/s", "wheel-centre speed at t = 0", -20.0, 20.0),
    "max_wheel_torque": (float, "N·m", "wheel torque commands beyond this are rejected", 0.0, 1e4),
    "max_rider_torque": (float, "N·m", "rider torques beyond this are rejected", 0.0, 1e4),
    "input_timeout": (
        float,
        "s",
        "realtime: torque older than this (wall) is dropped to 0",
        0.001,
        60.0,
    ),
    "torque_timing": (
        str,
        "",
        "realtime: 'hold' (a period runs on the torque held at its tick) or 'arrival' "
        "(each torque acts from the physics step after it arrived: the latency is simulated)",
        None,
        None,
    ),
    "rider_timeout": (
        float,
        "s",
        "rider torque older than this (sim time) falls back to 0",
        0.001,
        1e6,
    ),
    "resend_period": (
        float,
        "s",
        "lockstep: republish the waiting state after this wall time",
        0.01,
        60.0,
    ),
    "frame_id": (str, "", "frame_id of published messages", None, None),
    "start_subscribers": (
        int,
        "count",
        "matched `state` subscriptions to wait for before t = 0 is "
        "published (so nothing the run publishes is lost to a late joiner)",
        0,
        1000,
    ),
    "start_timeout": (
        float,
        "s",
        "give up waiting for start_subscribers after this wall time",
        0.1,
        3600.0,
    ),
    "record_csv": (str, "", "CSV file with one row per published state, '' = none", None, None),
    "rider_model": (
        str,
        "",
        "built-in rider: 'passive' (seat joint only), 'postural' (Peterka, delayed) or "
        "'braced' (the seat joint about the voluntary set-point, postural loop on top)",
        None,
        None,
    ),
    "rider_stiffness_ratio": (float, "-", "postural stiffness K over m3 g l_C3", 0.0, 20.0),
    "rider_damping_ratio": (float, "s", "postural damping B over m3 g l_C3", 0.0, 20.0),
    "rider_delay": (float, "s", "postural neural delay", 0.0, 1.0),
    "rider_speed_gain": (float, "rad/(m/s)", "lean reference per speed error", 0.0, 2.0),
    "rider_max_lean": (float, "rad", "bound of the voluntary lean reference", 0.0, 0.8),
    "rider_schedule": (
        str,
        "",
        "speed set-points 't:v, t:v, ...' [s:m/s], piecewise linear",
        None,
        None,
    ),
    "rider_stop_time": (
        float,
        "s",
        "start of a rapid stop (lean back hard), < 0 = none",
        -1.0,
        1e6,
    ),
    "rider_stop_lean": (float, "rad", "lean-back reference during the stop", 0.0, 0.8),
    "rider_stop_hold": (float, "s", "how long the rider leans back", 0.0, 60.0),
    "rider_set_point_time": (
        float,
        "s",
        "braced rider: time constant with which the voluntary set-point follows its target",
        0.0,
        10.0,
    ),
    "rider_stop_set_point_time": (
        float,
        "s",
        "braced rider: the same for the rapid stop's lean-back (a quick voluntary movement)",
        0.0,
        10.0,
    ),
    "external_rider": (
        str,
        "",
        "an external rider_torque 'add's to the built-in rider or 'replace's it",
        None,
        None,
    ),
    "flow_window": (
        int,
        "periods",
        "lockstep: never run more than this many periods ahead of the recorder's /state writes "
        "(the writers keep 1000 messages; 0 = no flow control, graph.py sets it with --record)",
        0,
        1000,
    ),
    "wait_for_rider": (
        bool,
        "",
        "lockstep: also wait for a rider_torque stamped t_k (deterministic external rider)",
        None,
        None,
    ),
    "rider_sources": (
        str,
        "",
        "comma-separated patterns of the RiderTorque 'source' values accepted "
        "(fnmatch, e.g. 'profile:*'), '' = no external rider",
        None,
        None,
    ),
    "command_token": (
        int,
        "-",
        "the WheelTorque token the plant obeys; scripts/graph.py draws one per run",
        0,
        2**63 - 1,
    ),
    "fall_angle": (
        float,
        "rad",
        "frame or rider pitch beyond this ends the run: fell",
        0.05,
        1.57,
    ),
    "stall_timeout": (
        float,
        "s",
        "lockstep: no accepted wheel torque for this wall time ends the run "
        "in the safe state (motor off): stalled",
        0.05,
        3600.0,
    ),
    "result_json": (
        str,
        "",
        "file the plant writes its verdict, counters and deadlines to at exit, '' = none",
        None,
        None,
    ),
    "wait_readers": (
        str,
        "",
        "'/clock:N,diagnostics:M': matched readers these outputs need, besides "
        "start_subscribers of state, before t = 0 is published (output_gate), '' = none",
        None,
        None,
    ),
}

CHOICES = {
    "model": ("full", "simplified"),
    "mode": ("lockstep", "realtime"),
    "rider_model": RIDER_MODELS,
    "external_rider": ("add", "replace"),
    "terrain": ("flat", "bump"),
    "rider": tuple("ABCDEFG"),
    "torque_timing": ("hold", "arrival"),
}


@dataclass(frozen=True)
class PlantConfig:
    model: str
    mode: str
    physics_rate: float
    control_rate: float
    duration: float
    rider: str
    seat_stiffness_ratio: float
    seat_damping_ratio: float
    wheel_radius: float
    wheel_mass: float
    wheel_inertia: float
    frame_mass: float
    frame_com_height: float
    frame_inertia: float
    seat_height: float
    terrain: str
    bump_height: float
    bump_length: float
    bump_start: float
    initial_pitch: float
    initial_rider_angle: float
    initial_speed: float
    max_wheel_torque: float
    max_rider_torque: float
    input_timeout: float
    torque_timing: str
    rider_timeout: float
    resend_period: float
    frame_id: str
    start_subscribers: int
    start_timeout: float
    record_csv: str
    rider_model: str
    rider_stiffness_ratio: float
    rider_damping_ratio: float
    rider_delay: float
    rider_speed_gain: float
    rider_max_lean: float
    rider_schedule: str
    rider_stop_time: float
    rider_stop_lean: float
    rider_stop_hold: float
    rider_set_point_time: float
    rider_stop_set_point_time: float
    external_rider: str
    flow_window: int
    wait_for_rider: bool
    rider_sources: str
    command_token: int
    fall_angle: float
    stall_timeout: float
    result_json: str
    wait_readers: str

    @classmethod
    def from_values(cls, values: dict) -> "PlantConfig":
        """Validate raw parameter values; errors name the parameter and its unit."""
        missing = sorted(set(PARAMETERS) - set(values))
        if missing:
            raise ParameterError(f"missing plant parameters: {', '.join(missing)}")
        clean = {}
        for name in PARAMETERS:
            clean[name] = check_value(name, values[name])
        cfg = cls(**clean)
        if cfg.torque_timing == "arrival" and cfg.mode != "realtime":
            raise ParameterError(
                "torque_timing 'arrival' needs mode 'realtime': a lockstep period has no "
                "arrival instant (it waits for its torque)"
            )
        cfg.model_params()  # cross-parameter checks (e.g. bump against wheel radius)
        cfg.postural_params()
        return cfg

    def postural_params(self) -> PosturalParams:
        return PosturalParams(
            stiffness_ratio=self.rider_stiffness_ratio,
            damping_ratio=self.rider_damping_ratio,
            delay=self.rider_delay,
            speed_gain=self.rider_speed_gain,
            max_lean=self.rider_max_lean,
            schedule=parse_schedule(self.rider_schedule),
            stop_time=self.rider_stop_time,
            stop_lean=self.rider_stop_lean,
            stop_hold=self.rider_stop_hold,
            set_point_time=self.rider_set_point_time,
            stop_set_point_time=self.rider_stop_set_point_time,
        )

    @property
    def control_period(self) -> float:
        return 1.0 / self.control_rate

    def model_params(self):
        vehicle = VehicleParams(
            wheel_radius=self.wheel_radius,
            wheel_mass=self.wheel_mass,
            wheel_inertia=self.wheel_inertia,
            frame_mass=self.frame_mass,
            frame_com_height=self.frame_com_height,
            frame_inertia=self.frame_inertia,
            seat_height=self.seat_height,
        )
        rider = rider_preset(
            self.rider,
            seat_stiffness_ratio=self.seat_stiffness_ratio,
            seat_damping_ratio=self.seat_damping_ratio,
        )
        terrain = make_terrain(
            self.terrain,
            self.bump_height,
            self.bump_length,
            self.bump_start,
            wheel_radius=self.wheel_radius,
        )
        full = FullModelParams(vehicle, rider, terrain)
        return full if self.model == "full" else SimplifiedModelParams.from_full(full)


def parse_schedule(text: str) -> tuple:
    """'0:0, 2:1.0, 30:1.0' -> ((0.0, 0.0), (2.0, 1.0), (30.0, 1.0)) [s, m/s]."""
    try:
        pts = tuple(
            tuple(float(v) for v in item.split(":")) for item in text.split(",") if item.strip()
        )
    except ValueError as err:
        raise ParameterError(
            f"rider_schedule must be 't:v, t:v, ...' [s:m/s], got {text!r}"
        ) from err
    if not pts or any(len(p) != 2 for p in pts):
        raise ParameterError(f"rider_schedule must be 't:v, t:v, ...' [s:m/s], got {text!r}")
    return pts


def check_value(name: str, value):
    """One parameter value checked against its type, range or choices."""
    typ, unit, _desc, low, high = PARAMETERS[name]
    if typ is bool:
        if not isinstance(value, bool):
            raise ParameterError(f"{name} must be true or false, got {value!r}")
        return value
    if typ is str:
        if not isinstance(value, str):
            raise ParameterError(f"{name} must be a string, got {value!r}")
        if name in CHOICES and value not in CHOICES[name]:
            raise ParameterError(f"{name} must be one of {list(CHOICES[name])}, got {value!r}")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise ParameterError(
                f"{name} must be an integer in [{low}, {high}] {unit}, got {value!r}"
            )
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name} must be a number [{unit}], got {value!r}")
    value = float(value)
    if not math.isfinite(value) or not low <= value <= high:
        raise ParameterError(f"{name} = {value} {unit} is outside [{low}, {high}] {unit}")
    return value
