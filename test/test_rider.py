"""The rider: delayed postural control, manoeuvres, external input combination, input profiles."""

from dataclasses import replace

import pytest

from dicycle_common.ros_params import package_defaults
from dicycle_controller.ground_truth_run import ground_truth_run
from dicycle_controller.law import BalanceGains
from dicycle_controller.profiles import Profile, ProfileError, read_csv_table
from dicycle_plant.config import PARAMETERS, PlantConfig, parse_schedule
from dicycle_plant.loop import PlantLoop
from dicycle_plant.model import FullModelParams
from dicycle_plant.params import ParameterError, rider_preset
from dicycle_plant.rider import PosturalParams, PosturalRider
from dicycle_plant.simulation import initial_state

H = 0.01


def state(beta=0.0, rate=0.0, v=0.0):
    return {
        "pitch": beta,
        "rider_angle": 0.0,
        "pitch_rate": rate,
        "rider_angle_rate": 0.0,
        "x_dot": v,
    }


def test_postural_torque_is_peterka_pd_on_the_state_one_delay_ago():
    rider = rider_preset("A")
    r = PosturalRider(rider, PosturalParams(stiffness_ratio=1.3, damping_ratio=0.35, delay=0.15))
    mgl = rider.gravity_moment
    torques = [
        r.torque(k * H, state(0.0 if k < 10 else 0.02, 0.0 if k < 10 else 0.1)) for k in range(40)
    ]
    # the lean starts at t = 0.10 s; the rider reacts 0.15 s later, at t = 0.25 s
    assert all(t == 0.0 for t in torques[:25])
    assert torques[25] == pytest.approx(-(1.3 * mgl * 0.02 + 0.35 * mgl * 0.1))


@pytest.mark.parametrize(
    "v_ref, v, sign", [(1.0, 0.0, 1), (-0.8, 0.0, -1), (0.0, 0.0, 0), (0.5, 1.0, -1)]
)
def test_lean_reference_leans_towards_the_wanted_speed_and_is_bounded(v_ref, v, sign):
    p = PosturalParams(schedule=((0.0, v_ref),), speed_gain=0.2, max_lean=0.12)
    ref = PosturalRider(rider_preset("A"), p).lean_reference(1.0, v)
    assert ref == pytest.approx(sign * min(0.12, 0.2 * abs(v_ref - v)))


def test_rapid_stop_leans_back_hard_then_holds_zero_speed():
    r = PosturalRider(
        rider_preset("A"),
        PosturalParams(stop_time=5.0, stop_lean=0.15, stop_hold=1.0, schedule=((0.0, 2.0),)),
    )
    assert r.lean_reference(5.5, 2.0) == -0.15 and r.label == "stop"
    assert r.lean_reference(6.5, 0.5) == pytest.approx(-0.1)  # speed loop to 0 afterwards


@pytest.mark.parametrize(
    "schedule, stop, check",
    [
        (((0, 0), (2, 1.0), (30, 1.0)), -1.0, lambda r: abs(r[-1]["x_dot"] - 1.0) < 0.1),
        (((0, 0), (2, -0.8), (30, -0.8)), -1.0, lambda r: abs(r[-1]["x_dot"] + 0.8) < 0.1),
        (
            ((0, 0), (3, 2.0), (30, 2.0)),
            6.0,
            lambda r: max(x["x_dot"] for x in r) > 1.5 and abs(r[-1]["x_dot"]) < 0.2,
        ),
    ],
)
def test_manoeuvres_drive_the_closed_loop_where_the_rider_wants(schedule, stop, check):
    """Ground truth, paper's law (k4 = 0), passive seat 0.2/0.05 as in the scenarios: measured
    1.01 / -0.81 m/s at 12 s; the stop from 1.9 m/s ends at -0.04 m/s."""
    rider = rider_preset("A", seat_stiffness_ratio=0.2, seat_damping_ratio=0.05)
    p = FullModelParams(rider=rider)
    pr = PosturalRider(rider, PosturalParams(schedule=schedule, stop_time=stop))
    records = ground_truth_run(p, initial_state(p), 12.0, gains=BalanceGains(k4=0.0), rider=pr)
    assert check(records)


def test_bad_rider_parameters_are_refused_naming_them():
    with pytest.raises(ParameterError, match="delay"):
        PosturalParams(delay=2.0)
    with pytest.raises(ParameterError, match="increase"):
        PosturalParams(schedule=((1.0, 0.0), (1.0, 1.0)))
    with pytest.raises(ParameterError, match="rider_schedule"):
        parse_schedule("0:0, 2")
    assert parse_schedule("0:0, 2:1.5") == ((0.0, 0.0), (2.0, 1.5))


def loop_with(**overrides):
    values = dict(package_defaults("dicycle_plant", "plant.yaml"))
    values.update(overrides)
    values = {k: float(v) if PARAMETERS[k][0] is float else v for k, v in values.items()}
    return PlantLoop(PlantConfig.from_values(values))


@pytest.mark.parametrize("mode", ["add", "replace"])
def test_external_rider_adds_or_replaces_and_a_silent_publisher_falls_back(mode):
    loop = loop_with(
        rider_model="postural",
        initial_pitch=0.05,
        external_rider=mode,
        rider_timeout=0.05,
        rider_sources="test:*",
    )
    for _ in range(20):  # let the built-in rider react (delay 0.15 s)
        loop.step(0.0)
    builtin = loop.builtin_rider
    assert (
        loop.offer_rider(loop.stamp_ns, 9.0, 1.5, "intruder") == "foreign"
    )  # undeclared: refused
    assert loop.offer_rider(loop.stamp_ns, 7.0, 1.5, "test:unit") is None
    tau_h, tau_p = loop._rider_inputs()
    own = builtin.torque(loop.stamp_ns / 1e9, loop.sim.outputs())
    assert tau_p == 1.5
    assert tau_h == pytest.approx(7.0 + own if mode == "add" else 7.0)
    for _ in range(10):  # the publisher goes silent: 0.1 s > rider_timeout
        loop.step(0.0)
    tau_h, tau_p = loop._rider_inputs()
    assert tau_p == 0.0 and tau_h == pytest.approx(
        builtin.torque(loop.stamp_ns / 1e9, loop.sim.outputs())
    )
    assert loop.counters.rider_timeouts == 1


@pytest.mark.parametrize(
    "profile, t, expected",
    [
        (Profile("step", amplitude=5.0, start=1.0), 0.5, 0.0),
        (Profile("step", amplitude=5.0, start=1.0), 1.5, 5.0),
        (Profile("sine", amplitude=4.0, frequency=1.1), 0.25 / 1.1, 4.0),
        (Profile("chirp", amplitude=2.0, f0=0.5, f1=2.5, sweep_time=10.0), 40.0, 0.0),
    ],
)
def test_profiles_reference_values(profile, t, expected):
    assert profile.at(t)[0] == pytest.approx(expected)


def test_chirp_sweeps_linearly_and_its_phase_derivative_is_the_frequency():
    p = Profile("chirp", amplitude=1.0, f0=0.5, f1=2.5, sweep_time=10.0)
    assert p.instantaneous_frequency(5.0) == pytest.approx(1.5)
    # zero crossings of sin(2 pi phase) half a period apart at the instantaneous frequency
    ts = [k * 1e-4 for k in range(int(10.0 / 1e-4))]
    vals = [p.at(t)[0] for t in ts]
    crossings = [ts[i] for i in range(1, len(ts)) if vals[i - 1] < 0.0 <= vals[i]]
    mid = min(crossings, key=lambda c: abs(c - 5.0))
    nxt = crossings[crossings.index(mid) + 1]
    assert 1.0 / (nxt - mid) == pytest.approx(p.instantaneous_frequency((mid + nxt) / 2), rel=0.01)


def test_csv_profile_interpolates_and_bad_files_are_refused(tmp_path):
    good = tmp_path / "p.csv"
    good.write_text("time,torque,pedal_torque\n0,0,0\n1,10,2\n3,-10,0\n")
    p = Profile("csv", table=read_csv_table(str(good)))
    assert p.at(0.5) == pytest.approx((5.0, 1.0)) and p.at(2.0) == pytest.approx((0.0, 1.0))
    assert p.at(9.0) == (-10.0, 0.0)
    for text, words in (
        ("0,1\n0,2\n", "increase"),
        ("0,nan\n", "finite"),
        ("t,x\n", "no time"),
        ("0,1\nx,2\n", "not numbers"),
    ):
        bad = tmp_path / "bad.csv"
        bad.write_text(text)
        with pytest.raises(ProfileError, match=words):
            read_csv_table(str(bad))
    with pytest.raises(ProfileError, match="cannot read"):
        read_csv_table(str(tmp_path / "missing.csv"))
    with pytest.raises(ProfileError, match="profile"):
        replace(Profile(), kind="square")


# The braced rider: the seat joint about a constant set-point alpha_ref (the rapid stop's
# lean-back held for a minute), frame upright and at rest. Its rider angle balances where the
# seat spring, the postural layer and gravity cancel:
#   (K_s + K_p) (alpha_ref - alpha) + m3 g l_C3 sin(alpha) = 0 (the table: its roots),
# that is alpha = alpha_ref (K_s + K_p) / (K_s + K_p - m g l) to first order: gravity leans
# the rider further than the set-point by the share m g l / (K_s + K_p - m g l).
@pytest.mark.parametrize(
    "subject, seat_ratio, postural_ratio, set_point, alpha",
    [
        ("A", 8.0, 1.3, -0.10, -0.112020),  # m g l 217.5 N·m: K_s 1740, K_p 282.7 N·m/rad
        ("A", 4.2, 1.3, -0.10, -0.122155),
        ("G", 11.2, 1.5, -0.20, -0.216949),
        ("G", 8.0, 0.0, -0.05, -0.057138),
    ],
)
def test_a_braced_rider_holds_a_set_point_with_the_offset_its_stiffness_predicts(
    subject, seat_ratio, postural_ratio, set_point, alpha
):
    import numpy as np

    from dicycle_plant import equations
    from dicycle_plant.rider import BracedRider

    rider = rider_preset(subject, seat_stiffness_ratio=seat_ratio, seat_damping_ratio=0.13)
    params = PosturalParams(
        stiffness_ratio=postural_ratio, stop_time=0.0, stop_lean=-set_point, stop_hold=60.0
    )
    r = BracedRider(rider, params)
    at_rest = {
        "pitch": 0.0,
        "rider_angle": alpha,
        "pitch_rate": 0.0,
        "rider_angle_rate": 0.0,
        "x_dot": 0.0,
    }
    tau = [r.torque(k * H, at_rest) for k in range(40)][-1]  # past the delay: steady
    assert r.set_point == set_point
    from dicycle_plant.model import packed
    from dicycle_plant.terrain import packed_path

    model = FullModelParams(rider=rider)
    x = initial_state(model, pitch=0.0, rider_angle=alpha)
    p, w = packed(model), packed_path(model.terrain, 0.0, model.vehicle.wheel_radius)
    _, _, grav = equations.full_assembly(x, p, w)
    q = equations.full_forces(x, np.array([0.0, tau, 0.0]), p, w)
    # the rider joint's generalised force balances gravity there (to 1e-4 of m g l)
    assert abs(q[2] - grav[2]) < 1e-4 * rider.gravity_moment, (q[2], grav[2])


def test_a_rider_csv_must_be_a_regular_file_of_bounded_size(tmp_path, monkeypatch):
    """/dev/zero was read into 2.9 GB in 7.8 s and a FIFO blocked start-up (issue 41): both are
    refused at once, with the reason, as is a file beyond MAX_CSV_BYTES."""
    import os

    from dicycle_controller import profiles

    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    for path in ("/dev/zero", str(fifo), str(tmp_path)):
        with pytest.raises(ProfileError, match="not a regular file"):
            read_csv_table(path)
    big = tmp_path / "big.csv"
    big.write_text("0,1\n1,2\n" * 10)
    monkeypatch.setattr(profiles, "MAX_CSV_BYTES", 50)
    with pytest.raises(ProfileError, match="more than 50"):
        read_csv_table(str(big))


@pytest.mark.parametrize(
    "extra, reason",
    [
        (["-p", "plant.wait_for_rider:=true"], "no rider source is declared"),
        (["--with", "rider_profile", "-p", "rider_profile.profile:=csv", "-p",
          "rider_profile.csv_file:={csv}"], "beyond plant.max_rider_torque 400 N·m"),
        (["--with", "rider_profile", "-p", "rider_profile.profile:=sine", "-p",
          "rider_profile.amplitude:=450.0"], "rider_profile.amplitude: a rider input of 450"),
    ],
    ids=["wait-for-no-rider", "csv-beyond-the-limit", "sine-beyond-the-limit"],
)  # fmt: skip
def test_a_rider_no_node_can_meet_is_refused_before_t_0(tmp_path, extra, reason):
    """Measured on cf5c450: each stalled for 61.7-61.8 s and blamed 'no accepted wheel torque'
    (issue 41, point 5). Now: bad parameters (exit 2) at once, the reason named, nothing run."""
    import subprocess
    import sys
    import time

    from conftest import ROOT

    csv = tmp_path / "rider.csv"
    csv.write_text("time,torque\n0,0\n1,50\n2,500\n3,0\n")
    started = time.monotonic()
    out = subprocess.run(
        [sys.executable, f"{ROOT}/scripts/graph.py", "--duration", "5", "--run-dir",
         str(tmp_path / "run"), *[a.format(csv=csv) for a in extra]],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    text = out.stdout + out.stderr
    assert out.returncode == 2, text
    assert reason in text and "Traceback" not in text
    assert "[graph] verdict: bad parameters" in text
    assert not (tmp_path / "run" / "pids.json").exists()  # no node was started
    assert time.monotonic() - started < 30
    if "csv" in extra[-1]:
        assert "at t = 2 s" in text


def test_a_profile_names_its_first_input_beyond_a_limit():
    table = ((0.0, 0.0, 0.0), (1.0, 50.0, 0.0), (2.0, 10.0, -420.0), (3.0, 500.0, 0.0))
    assert Profile("csv", table=table).first_beyond(400.0) == (2.0, 10.0, -420.0)
    assert Profile("csv", table=table).first_beyond(600.0) is None
    assert Profile("sine", amplitude=-450.0, start=1.5).first_beyond(400.0) == (1.5, -450.0, 0.0)
    assert Profile("step", amplitude=400.0).first_beyond(400.0) is None  # the limit itself is in
