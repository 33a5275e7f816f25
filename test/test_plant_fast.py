"""The numba kernels (dicycle_plant/fast.py) against the readable reference model.py."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from numpy.testing import assert_allclose

from dicycle_plant import fast
from dicycle_plant.model import (FullModelParams, SimplifiedModelParams, energy, full_accelerations,
                                 full_dynamics, simplified_accelerations, simplified_dynamics)
from dicycle_plant.params import VehicleParams, rider_preset
from dicycle_plant.simulation import Simulator, initial_state
from dicycle_plant.terrain import FlatGround, Ground, SpeedBump

BUMP = SpeedBump(height=0.05, length=1.2, start=1.5)
TERRAINS = {"flat": FlatGround(), "bump": BUMP}
# a vehicle with every angle offset non-zero, so no term can hide behind a zero
SKEWED = VehicleParams(frame_com_angle=0.07, seat_angle=0.12)


def full_params(terrain, vehicle=VehicleParams(), rider="A"):
    return FullModelParams(vehicle=vehicle, rider=rider_preset(rider), terrain=terrain)


def random_states(n_state, count, seed, on_bump):
    rng = np.random.default_rng(seed)
    x = rng.normal(scale=0.4, size=(count, n_state))
    x[:, 0] = rng.uniform(BUMP.start - 0.1, BUMP.start + BUMP.length + 0.1, count) if on_bump else x[:, 0]
    return x, rng.normal(scale=20.0, size=(count, 3))


@pytest.mark.parametrize("terrain", TERRAINS)
@pytest.mark.parametrize("vehicle", [VehicleParams(), SKEWED], ids=["default", "skewed"])
def test_full_dynamics_matches_the_reference(terrain, vehicle):
    params = full_params(TERRAINS[terrain], vehicle, rider="C")
    kernel = fast.kernel_for(params)
    states, inputs = random_states(7, 50, seed=11, on_bump=terrain == "bump")
    for x, u in zip(states, inputs):
        assert_allclose(fast.full_dynamics(x, u, kernel.p, kernel.terrain), full_dynamics(0.0, x, u, params),
                        rtol=1e-12, atol=1e-12)
        acc, path = kernel.accelerations(x, u)
        ref_acc, ref_path = full_accelerations(x, u, params)
        assert_allclose(acc, ref_acc, rtol=1e-12, atol=1e-12)
        assert_allclose(path[:8], ref_path[:8], rtol=1e-12, atol=1e-15)
        assert_allclose(path.ground, ref_path.ground, rtol=1e-12, atol=1e-15)
        assert kernel.energy(x) == pytest.approx(energy(x, params), rel=1e-12, abs=1e-9)


@pytest.mark.parametrize("terrain", TERRAINS)
def test_simplified_dynamics_matches_the_reference(terrain):
    params = SimplifiedModelParams.from_full(full_params(TERRAINS[terrain]))
    kernel = fast.kernel_for(params)
    states, inputs = random_states(5, 50, seed=12, on_bump=terrain == "bump")
    for x, u in zip(states, inputs):
        assert_allclose(fast.simplified_dynamics(x, u, kernel.p, kernel.terrain),
                        simplified_dynamics(0.0, x, u, params), rtol=1e-12, atol=1e-12)
        assert_allclose(kernel.accelerations(x, u)[0], simplified_accelerations(x, u, params)[0],
                        rtol=1e-12, atol=1e-12)
        assert kernel.energy(x) == pytest.approx(energy(x, params), rel=1e-12, abs=1e-9)


@pytest.mark.parametrize("model", ["full", "simplified"])
def test_a_bump_ride_integrates_the_same_compiled_and_in_python(model):
    params = full_params(BUMP)
    if model == "simplified":
        params = SimplifiedModelParams.from_full(params)
    x0 = initial_state(params, pitch=0.02, speed=1.2, x=1.0)
    runs = []
    for compiled in (True, False):
        sim = Simulator(params, x0, physics_rate=1000.0, compiled=compiled)
        assert (sim.kernel is not None) == compiled
        states = []
        for k in range(150):                    # 1.5 s: over the whole bump
            sim.advance(10, (5.0 * math.sin(0.1 * k), 2.0, 0.0))
            states.append(sim.x.copy())
        runs.append((np.array(states), sim.outputs()))
    assert_allclose(runs[0][0], runs[1][0], rtol=1e-10, atol=1e-12)
    assert runs[0][0][-1, 0] > BUMP.start + BUMP.length      # the ride did cross the bump
    for name, value in runs[1][1].items():
        if isinstance(value, float):
            assert runs[0][1][name] == pytest.approx(value, rel=1e-9, abs=1e-12), name
        else:
            assert runs[0][1][name] == value, name


@dataclass(frozen=True)
class Ramp:
    """A terrain the kernels do not know: the Simulator integrates it with model.py."""

    slope: float = 0.02

    def ground(self, u):
        return Ground(self.slope * u, self.slope, 0.0, 0.0)


def test_an_unknown_terrain_falls_back_to_the_python_model():
    params = full_params(Ramp())
    assert fast.kernel_for(params) is None
    sim = Simulator(params, initial_state(params, pitch=0.01))
    assert sim.kernel is None
    sim.advance(10, (1.0, 0.0, 0.0))
    reference = initial_state(params, pitch=0.01)
    from dicycle_plant.simulation import rk4_step
    for _ in range(10):
        reference = rk4_step(full_dynamics, 0.0, reference, np.array([1.0, 0.0, 0.0]), params, 1e-3)
    assert_allclose(sim.x, reference, rtol=0, atol=0)


def test_non_finite_inputs_are_refused_before_the_kernel():
    params = full_params(FlatGround())
    sim = Simulator(params, initial_state(params))
    with pytest.raises(ValueError, match="finite torques"):
        sim.advance(10, (math.nan, 0.0, 0.0))
    assert sim.steps == 0 and np.all(np.isfinite(sim.x))
