"""The account of a recording (issue 41, point 4): which stamps of the period grid each loop
topic's bag holds; a balanced run whose bag misses any ends "record incomplete" (exit code 9),
a run with another verdict keeps its code and says what is missing. Measured on cf5c450: a
recorder starved for 3-5 s lost 500-1105 /state stamps and the run said balanced, exit 0."""

import json

import pytest

from dicycle_analysis.record_account import StampRuns, account, incomplete_line, missing_of
from dicycle_common.exit_codes import EXIT_CODES
from dicycle_launch.graph import account_of_recording
from dicycle_launch.outcome import Outcome

P = 10_000_000  # 100 Hz [ns]


@pytest.mark.parametrize(
    "runs, last_k, count, gaps",
    [
        ([[0, 300]], 300, 0, []),
        ([[0, 100], [106, 300]], 300, 5, [[101, 105]]),
        ([[3, 300]], 300, 3, [[0, 2]]),
        ([[0, 250]], 300, 50, [[251, 300]]),
        ([], 10, 11, [[0, 10]]),
        ([[0, 5], [7, 7], [9, 20]], 10, 2, [[6, 6], [8, 8]]),
        ([[0, 400]], 300, 0, []),  # stamps past the end (a re-sent last state) are no gap
    ],
)
def test_missing_stamps_of_the_grid(runs, last_k, count, gaps):
    assert missing_of(runs, last_k) == (count, gaps)


def test_stamp_runs_group_consecutive_periods_and_ignore_repeats():
    runs = StampRuns()
    for k in [0, 1, 2, 2, 3, 7, 8, 5]:  # a re-sent state repeats its stamp; order may vary
        runs.add(k * P)
    assert runs.runs(P) == [[0, 3], [5, 5], [7, 8]]


def test_realtime_judges_only_the_plants_own_topics():
    recorded = {"/state": [[0, 99], [120, 300]], "/wheel_torque": [[0, 150]], "/clock": [[0, 300]]}
    lockstep = account(recorded, 0.01, 3.0, lockstep=True)
    realtime = account(recorded, 0.01, 3.0, lockstep=False)
    assert set(lockstep) == {"/state", "/wheel_torque", "/clock"}
    assert set(realtime) == {"/state", "/clock"}  # a missed deadline has no torque to record
    assert lockstep["/state"]["missing"] == 20 and lockstep["/wheel_torque"]["missing"] == 150
    assert lockstep["/state"]["missing_s"] == [[1.0, 1.19]]
    line = incomplete_line(lockstep)
    assert line == (
        "record incomplete: /state 20 stamps missing (1.00–1.19 s), "
        "/wheel_torque 150 stamps missing (1.51–3.00 s)"
    )
    assert incomplete_line(account({"/state": [[0, 300]]}, 0.01, 3.0, True)) == ""


def test_a_bag_that_misses_stamps_turns_balanced_into_record_incomplete(tmp_path):
    """The launcher's verdict from the recorder's account in the bag's metadata: here the
    metadata of a bag the recorder wrote while it lost 4.57-15.62 s of /state."""
    from dicycle_analysis.bags import BagWriter

    bag = tmp_path / "bag"
    runs = {"/state": [[0, 456], [1563, 2000]], "/tilt": [[0, 2000]]}
    with BagWriter(bag, metadata={"recorded_stamps": {"period_s": 0.01, "runs": runs}}):
        pass
    plant = {"t_end_s": 20.0, "mode": "lockstep", "exit_code": 0}
    balanced = Outcome("balanced", "balanced (t = 20.000 s)", plant)
    outcome, acc = account_of_recording(str(bag), balanced)
    assert outcome.kind == "record incomplete" and outcome.exit_code == EXIT_CODES[
        "record incomplete"] == 9  # fmt: skip
    assert outcome.line == (
        "balanced (t = 20.000 s); record incomplete: /state 1106 stamps missing (4.57–15.62 s)"
    )
    assert acc["/tilt"]["missing"] == 0 and acc["/state"]["recorded"] == 895
    fell = Outcome("fell", "fell at t = 20.000 s", dict(plant, exit_code=3))
    outcome, _ = account_of_recording(str(bag), fell)
    assert outcome.exit_code == 3 and "record incomplete: /state 1106" in outcome.line
    json.dumps(acc)  # goes into summary.json and the bag as it is
