"""The batch engine: one lockstep run of the node graph, in one process, bit for bit.

It calls the cores the nodes use (PlantLoop and RunRecord, SensorHead, TiltTracker,
BalanceController, Profile) in the order the lockstep graph's messages impose. Period k:

    plant state t_k -> frame IMU (imu/data_raw, wheel_encoder) and rider IMU -> estimator (tilt)
    -> controller (wheel_torque) [+ rider_profile (rider_torque) for t_k] -> plant integrates k

Parameters come from the same effective-parameters document that scripts/graph.py writes as the
run's params.yaml. Each node's values are resolved as its declare_from_table resolves them
(dicycle_common.defaults.table_values) and built into the same frozen configs. Values cross
"messages" with the conversions the message fields make (float64 fields, float() where the node
calls it). With a recorder section the engine writes the recorder's bag: the same topics, types,
header stamps and fields. Two topics differ, because their content is wall time:
/diagnostics is not written, and controller_status.estimate_age is 0.0.

The engine keeps the graph's order in one place where the graph has a race, and documents it.
The controller takes the rider's pedal torque of the same stamp; in the graph it takes the
latest one to arrive, which only moves the pedal-power bookkeeping. The wall-time watchdogs
(estimate_timeout, stall and start timeouts) cannot fire in-process. A missing answer instead
ends the run at once, "stalled", as the plant's stall check would after stall_timeout.
"""

from __future__ import annotations

import time
from types import SimpleNamespace

from dicycle_common.atomic import write_json_atomic
from dicycle_common.defaults import package_defaults, table_values
from dicycle_common.errors import ParameterError
from dicycle_controller.controller import BalanceController
from dicycle_controller.controller_config import PARAMETERS as CONTROLLER_PARAMETERS
from dicycle_controller.controller_config import ControllerNodeConfig
from dicycle_controller.profiles import Profile, ProfileError, read_csv_table
from dicycle_estimator.config import (
    ESTIMATOR_PARAMETERS,
    IMU_PARAMETERS,
    SENSOR_PARAMETERS,
    EstimatorConfig,
    ImuNodeConfig,
)
from dicycle_estimator.defaults import node_defaults
from dicycle_estimator.imu import SensorHead
from dicycle_estimator.sensors import SensorError
from dicycle_estimator.tracker import TiltTracker
from dicycle_plant.config import PARAMETERS as PLANT_PARAMETERS
from dicycle_plant.config import PlantConfig
from dicycle_plant.loop import NS, PlantLoop
from dicycle_plant.simulation import SimulationError
from dicycle_plant.verdict import RunRecord

REQUIRED = ("plant", "frame_imu", "estimator", "controller")
SUPPORTED = REQUIRED + ("rider_imu", "rider_profile", "recorder")


def node_values(doc: dict, node: str) -> dict:
    """The parameter values `node` of the run declares (package defaults, then the document)."""
    given = (doc.get(node) or {}).get("ros__parameters", {})
    if node == "plant":
        return table_values(
            PLANT_PARAMETERS, package_defaults("dicycle_plant", "plant.yaml"), given
        )
    if node in ("frame_imu", "rider_imu"):
        return table_values(
            {**SENSOR_PARAMETERS, **IMU_PARAMETERS},
            node_defaults("sensors.yaml", "imu.yaml"),
            given,
        )
    if node == "estimator":
        return table_values(
            {**SENSOR_PARAMETERS, **ESTIMATOR_PARAMETERS},
            node_defaults("sensors.yaml", "estimator.yaml"),
            given,
        )
    if node == "controller":
        return table_values(
            CONTROLLER_PARAMETERS, package_defaults("dicycle_controller", "controller.yaml"), given
        )
    if node == "rider_profile":
        from dicycle_controller.rider_profile_node import PARAMETERS as PROFILE_PARAMETERS

        return table_values(
            PROFILE_PARAMETERS, package_defaults("dicycle_controller", "rider_profile.yaml"), given
        )
    if node == "recorder":
        from dicycle_analysis.recorder_node import PARAMETERS as RECORDER_PARAMETERS

        return table_values(
            RECORDER_PARAMETERS, package_defaults("dicycle_analysis", "recorder.yaml"), given
        )
    raise ParameterError(f"the batch engine runs the nodes {SUPPORTED}, not {node!r}")


def _in_node(node: str, build):
    """build() with a refused parameter named by its node, as the node's start-up refuses it."""
    try:
        return build()
    except ValueError as err:
        raise ParameterError(f"{node}: {err}") from err


class Sensor:
    """One imu node: a SensorHead and the last sample (the node answers a re-sent state with
    it)."""

    def __init__(self, values: dict):
        self.cfg = ImuNodeConfig.from_values(values)
        self.head = SensorHead(self.cfg.imu, self.cfg.mount, self.cfg.encoder)
        self.accel_var = self.cfg.imu.accel_variance()
        self.rate_var = self.cfg.imu.gyro_variance()

    def sample(self, state):
        """(accel tuple [m/s^2], gyro xyz [rad/s], wheel angle [rad], wheel speed [rad/s]) as
        the imu/data_raw and wheel_encoder fields carry them, or None (SensorError: the node
        warns and publishes nothing)."""
        try:
            accel, gyro, angle, speed = self.head.sample(state)
        except SensorError:
            return None
        return tuple(accel), (0.0, float(gyro), 0.0), angle, speed


class Estimator:
    """The estimator node's processing of one paired sample."""

    def __init__(self, values: dict):
        self.cfg = EstimatorConfig.from_values(values)
        self.tracker = TiltTracker(
            self.cfg.make_filter(aided=False), self.cfg.axes, self.cfg.max_gap
        )
        self.wants_encoder = self.cfg.odometry is not None and self.cfg.filter == "kalman"
        self.aided = False
        self.body_sensor = self.cfg.axes.quaternion()

    def process(self, stamp_ns: int, accel, gyro, encoder_speed):
        """The estimate of one IMU sample with its encoder sample's speed [rad/s] (None: no
        encoder in the run), or None when the tracker dropped it."""
        speed = None
        if self.wants_encoder and encoder_speed is not None:
            if not self.aided:
                self.aided = True
                self.tracker.replace_filter(self.cfg.make_filter(aided=True))
            speed = encoder_speed * self.cfg.wheel_radius
        return self.tracker.process(stamp_ns, accel, gyro, speed)


class Controller:
    """The controller node's answer to one estimate paired with its encoder sample."""

    def __init__(self, values: dict):
        self.cfg = ControllerNodeConfig.from_values(values)
        self.core = BalanceController(self.cfg.settings)
        self.mat = self.cfg.mat_default

    def answer(self, stamp_ns: int, est, encoder_speed, pedal_torque: float):
        """(Command, speed [m/s]) for the estimate; encoder_speed None: (0, 0) as the node's
        latest speed before any encoder sample."""
        if encoder_speed is None:
            speed, phi_dot = 0.0, 0.0
        else:
            phi_dot = encoder_speed
            speed = phi_dot * self.cfg.wheel_radius
        cmd, _ = self.core.answer_estimate(
            stamp_ns / NS,
            float(est.theta),
            float(est.theta_rate),
            speed,
            phi_dot,
            self.mat,
            pedal_torque,
            self.cfg.auto_power_on,
        )
        return cmd, speed


class RiderProfile:
    def __init__(self, values: dict):
        try:
            table = read_csv_table(values["csv_file"]) if values["profile"] == "csv" else ()
            self.profile = Profile(
                values["profile"],
                values["amplitude"],
                values["frequency"],
                values["f0"],
                values["f1"],
                values["sweep_time"],
                values["start"],
                table,
            )
        except ProfileError as err:
            raise ParameterError(str(err)) from err
        self.source = (
            f"csv:{values['csv_file']}"
            if values["profile"] == "csv"
            else f"profile:{values['profile']}"
        )

    def at(self, stamp_ns: int):
        """(tau_human, tau_pedal) [N·m] at the /clock tick stamp_ns, as the node computes t."""
        return self.profile.at(stamp_ns // NS + (stamp_ns % NS) * 1e-9)


class Graph:
    """The run's nodes as cores, built from the effective-parameters document."""

    def __init__(self, doc: dict):
        names = [n for n in doc if n != "analysis"]
        missing = [n for n in REQUIRED if n not in names]
        extra = [n for n in names if n not in SUPPORTED]
        if missing or extra:
            raise ParameterError(
                f"the batch engine runs {REQUIRED} (+ {SUPPORTED[len(REQUIRED) :]}); "
                f"missing {missing}, not supported {extra}"
            )
        self.plant_cfg = _in_node(
            "plant", lambda: PlantConfig.from_values(node_values(doc, "plant"))
        )
        if self.plant_cfg.mode != "lockstep":
            raise ParameterError(
                "plant.mode: the batch engine runs lockstep only (realtime is wall time)"
            )
        if self.plant_cfg.duration <= 0.0:
            raise ParameterError("plant.duration must be > 0 s for a batch run")
        self.loop = _in_node("plant", lambda: PlantLoop(self.plant_cfg))
        self.frame = _in_node("frame_imu", lambda: Sensor(node_values(doc, "frame_imu")))
        self.rider = (
            _in_node("rider_imu", lambda: Sensor(node_values(doc, "rider_imu")))
            if "rider_imu" in doc
            else None
        )
        self.estimator = _in_node("estimator", lambda: Estimator(node_values(doc, "estimator")))
        self.controller = _in_node(
            "controller", lambda: Controller(node_values(doc, "controller"))
        )
        self.profile = (
            _in_node("rider_profile", lambda: RiderProfile(node_values(doc, "rider_profile")))
            if "rider_profile" in doc
            else None
        )
        self.recorder = node_values(doc, "recorder") if "recorder" in doc else None


def run(doc: dict, bag_writer=None, on_period=None) -> dict:
    """Run the document's graph to its verdict; the plant's result (plant.json's content, also
    written to plant.result_json when set), with the engine's own wall time added.
    on_period(stamp_ns, outputs, estimate or None, command or None) sees every state t_k (the
    final one included) once the loop has answered it."""
    start = time.perf_counter()
    g = Graph(doc)
    out = None
    if g.recorder is not None or bag_writer is not None or g.plant_cfg.record_csv:
        from .bag import BagOut  # rclpy (serialisation) loads only for a bag or a CSV

        out = BagOut(g, bag_writer)
    loop, cfg = g.loop, g.plant_cfg
    outputs = loop.sim.outputs()
    record = RunRecord(x_range=(outputs["contact_x"], outputs["contact_x"]))
    failed = None
    try:
        while True:
            stamp = loop.stamp_ns
            state = SimpleNamespace(**outputs)
            if out:
                out.state(stamp, outputs)
            frame = g.frame.sample(state)
            if (
                g.rider is not None and out
            ):  # only a bag reads the rider's IMU (its own noise stream)
                rider = g.rider.sample(state)
                if rider is not None:
                    out.imu(stamp, "/rider/imu/data_raw", g.rider, rider)
            answer = est = None
            if frame is not None:
                accel, gyro, _angle, enc_speed = frame
                encoder = enc_speed if g.frame.cfg.publish_encoder else None
                if out:
                    raw = out.imu(stamp, "/imu/data_raw", g.frame, frame)
                est = g.estimator.process(stamp, accel, gyro, encoder)
                if est is not None:
                    pedal = g.profile.at(stamp)[1] if g.profile is not None else 0.0
                    cmd, speed = g.controller.answer(stamp, est, encoder, pedal)
                    answer = cmd
                    if out:
                        out.estimate(stamp, raw, est, g.estimator)
                        out.command(stamp, cmd, g.controller, speed)
            if on_period is not None:
                on_period(stamp, outputs, est, answer)
            if g.profile is not None:
                torque, pedal = g.profile.at(stamp)
                if out:
                    out.rider_torque(stamp, torque, pedal, g.profile)
            if record.verdict is not None:
                break  # the final state was answered; the plant takes no more
            if g.profile is not None:
                loop.offer_rider(
                    stamp if cfg.wait_for_rider else loop.stamp_ns, torque, pedal, g.profile.source
                )
            wheel = None
            if answer is not None:
                reason = loop.judge_wheel(
                    g.controller.cfg.command_token, stamp, answer.torque, lockstep=True
                )
                wheel = loop.lockstep_torque(reason, stamp, answer.torque)
                if reason is None:
                    record.command_accepted(answer.state)
            if wheel is None or (cfg.wait_for_rider and loop.rider_stamp_ns != stamp):
                record.end(
                    "stalled",
                    stamp / NS,
                    f"no accepted wheel torque for t = {stamp / NS:.3f} s "
                    "(batch engine: nothing answered this state); motor off",
                )
                break
            loop.step(wheel)
            outputs = loop.sim.outputs()
            record.judge_period(
                outputs, loop.params, cfg.fall_angle, loop.stamp_ns / NS, loop.done, cfg.duration
            )
    except SimulationError as err:
        failed = str(err)
    finally:
        if out:
            out.close()
    result = record.result(loop, cfg, failed, None, None)
    energy = g.controller.core.energy
    result["engine"] = {"name": "batch", "wall_time_s": time.perf_counter() - start}
    result["controller_energy_J"] = {
        "motor": energy.motor,
        "regenerated": energy.regenerated,
        "pedal": energy.pedal,
    }
    if cfg.result_json:
        write_json_atomic(cfg.result_json, result)
    return result
