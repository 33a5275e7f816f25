"""The plant's hot path compiled with numba: the same equations as model.py and terrain.py.

model.py is the readable reference (checked against a sympy Lagrangian in the tests); this
module is a line-by-line transcription of it into numba-compiled functions on float arrays,
checked against model.py to 1e-12 in the tests. In Python one control period of the full model
(10 RK4 steps, 40 right-hand sides) took 2.6 ms, more than a whole hop of the node graph; here
it takes microseconds. Why numba rather than hand-written C: the source stays Python next to
its reference, needs no compiler on the user's machine, and its compiled code is cached on
disk (scripts/setup.sh compiles it once after a build).

``kernel_for(params)`` returns a Kernel for the built-in models and terrains (FlatGround,
SpeedBump), or None for anything else (a user's own terrain class), which the Simulator then
integrates with model.py. NUMBA_DISABLE_JIT=1 runs the same functions as plain Python.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .model import FullModelParams, SimplifiedModelParams
from .terrain import FlatGround, Ground, SpeedBump, WheelPath

# ---- terrain: T = [kind (0 flat, 1 bump), height m, length m, start m, exponent] -------------


@njit(cache=True)
def _ground(terrain, u):
    if terrain[0] == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    s = u - terrain[3]
    length = terrain[2]
    if s <= 0.0 or s >= length:
        return 0.0, 0.0, 0.0, 0.0
    a = math.pi / length
    n = terrain[4]
    sn, cs = math.sin(a * s), math.cos(a * s)
    p3 = sn ** (n - 3.0)
    p1 = p3 * sn * sn
    big = terrain[1]
    return (big * p1 * sn,
            big * a * n * p1 * cs,
            big * a * a * n * (sn ** (n - 2.0) * ((n - 1.0) * cs * cs - sn * sn)),
            big * a ** 3 * n * ((n - 1.0) * (n - 2.0) * p3 * cs ** 3 - (3.0 * n - 2.0) * p1 * cs))


@njit(cache=True)
def _wheel_path(terrain, u, radius, out):
    """out[0:12] = cx, cz, dcx, dcz, ddcx, ddcz, roll, droll, h, h1, h2, h3 (terrain.wheel_path)."""
    h, h1, h2, h3 = _ground(terrain, u)
    w2 = 1.0 + h1 * h1
    w = math.sqrt(w2)
    w3 = w2 * w
    rho = 1.0 - radius * h2 / w3
    drho = -radius * (h3 / w3 - 3.0 * h1 * h2 * h2 / (w3 * w2))
    dw = h1 * h2 / w
    out[0] = u - radius * h1 / w
    out[1] = h + radius / w
    out[2] = rho
    out[3] = rho * h1
    out[4] = drho
    out[5] = drho * h1 + rho * h2
    out[6] = rho * w
    out[7] = drho * w + rho * dw
    out[8] = h
    out[9] = h1
    out[10] = h2
    out[11] = h3


# ---- Lagrange assembly: M q_ddot = Q - h - G (model._Assembly) ------------------------------


@njit(cache=True)
def _add_point(mass, bias, grav, m, jx, jz, ax, az, g):
    n = bias.shape[0]
    for i in range(n):
        mji, mzi = m * jx[i], m * jz[i]
        for k in range(n):
            mass[i, k] += mji * jx[k] + mzi * jz[k]
        bias[i] += mji * ax + mzi * az
        grav[i] += mzi * g


@njit(cache=True)
def _add_rotation(mass, bias, inertia, jw, alpha):
    n = bias.shape[0]
    for i in range(n):
        iji = inertia * jw[i]
        for k in range(n):
            mass[i, k] += iji * jw[k]
        bias[i] += iji * alpha


@njit(cache=True)
def _solve(a, b):
    """Gaussian elimination without pivoting (M is symmetric positive definite), model._solve."""
    n = b.shape[0]
    a = a.copy()
    b = b.copy()
    for col in range(n):
        piv = a[col, col]
        for r in range(col + 1, n):
            f = a[r, col] / piv
            if f != 0.0:
                for k in range(col, n):
                    a[r, k] -= f * a[col, k]
                b[r] -= f * b[col]
    x = np.zeros(n)
    for r in range(n - 1, -1, -1):
        s = b[r]
        for k in range(r + 1, n):
            s -= a[r, k] * x[k]
        x[r] = s / a[r, r]
    return x


@njit(cache=True)
def _kinetic(mass, qd):
    total = 0.0
    for i in range(qd.shape[0]):
        for k in range(qd.shape[0]):
            total += qd[i] * mass[i, k] * qd[k]
    return 0.5 * total


# ---- full model: P = [r, m1, I1, m2, l_bike, psi0, I2, l_seat, alpha, m3, l_C3, I3, k_s, c_s, g]


@njit(cache=True)
def _full_assembly(x, p, terrain, w):
    r, g = p[0], p[14]
    du, dpsi, dth = x[3], x[4], x[5]
    _wheel_path(terrain, x[0], r, w)
    dcx, dcz, ddcx, ddcz, roll, droll = w[2], w[3], w[4], w[5], w[6], w[7]
    du2 = du * du
    mass = np.zeros((3, 3))
    bias = np.zeros(3)
    grav = np.zeros(3)
    _add_point(mass, bias, grav, p[1], (dcx, 0.0, 0.0), (dcz, 0.0, 0.0),
               ddcx * du2, ddcz * du2, g)
    _add_rotation(mass, bias, p[2], (roll / r, 0.0, 0.0), droll * du2 / r)
    lb, b2 = p[4], x[1] + p[5]
    s2, c2 = math.sin(b2), math.cos(b2)
    _add_point(mass, bias, grav, p[3], (dcx, lb * c2, 0.0), (dcz, -lb * s2, 0.0),
               ddcx * du2 - lb * s2 * dpsi * dpsi, ddcz * du2 - lb * c2 * dpsi * dpsi, g)
    _add_rotation(mass, bias, p[6], (0.0, 1.0, 0.0), 0.0)
    ls, bs = p[7], x[1] - p[8]
    l3, b3 = p[10], x[1] + x[2]
    ss, cs = math.sin(bs), math.cos(bs)
    s3, c3 = math.sin(b3), math.cos(b3)
    w3 = dpsi + dth
    _add_point(mass, bias, grav, p[9],
               (dcx, ls * cs + l3 * c3, l3 * c3), (dcz, -ls * ss - l3 * s3, -l3 * s3),
               ddcx * du2 - ls * ss * dpsi * dpsi - l3 * s3 * w3 * w3,
               ddcz * du2 - ls * cs * dpsi * dpsi - l3 * c3 * w3 * w3, g)
    _add_rotation(mass, bias, p[11], (0.0, 1.0, 1.0), 0.0)
    return mass, bias, grav


@njit(cache=True)
def full_accelerations(x, u, p, terrain, w):
    """[u_ddot, psi_ddot, Theta_ddot]; fills w with the wheel path (model.full_accelerations)."""
    mass, bias, grav = _full_assembly(x, p, terrain, w)
    drive = u[0] + u[2]
    q = np.empty(3)
    q[0] = drive * w[6] / p[0]
    q[1] = -drive
    q[2] = u[1] - p[12] * x[2] - p[13] * x[5]
    return _solve(mass, q - bias - grav)


@njit(cache=True)
def full_dynamics(x, u, p, terrain):
    w = np.empty(12)
    acc = full_accelerations(x, u, p, terrain, w)
    out = np.empty(7)
    out[0], out[1], out[2] = x[3], x[4], x[5]
    out[3], out[4], out[5] = acc[0], acc[1], acc[2]
    out[6] = w[6] * x[3] / p[0]
    return out


@njit(cache=True)
def full_energy(x, p, terrain):
    w = np.empty(12)
    mass = _full_assembly(x, p, terrain, w)[0]
    kinetic = _kinetic(mass, x[3:6])
    g = p[14]
    z2 = w[1] + p[4] * math.cos(x[1] + p[5])
    z3 = w[1] + p[7] * math.cos(x[1] - p[8]) + p[10] * math.cos(x[1] + x[2])
    return kinetic + g * (p[1] * w[1] + p[3] * z2 + p[9] * z3) + 0.5 * p[12] * x[2] ** 2


# ---- simplified model: P = [r, m_w, I_w, m_p, l, I_p, g] ----------------------------------


@njit(cache=True)
def _simplified_assembly(x, p, terrain, w):
    r, g = p[0], p[6]
    th, du, dth = x[1], x[2], x[3]
    _wheel_path(terrain, x[0], r, w)
    dcx, dcz, ddcx, ddcz, roll, droll = w[2], w[3], w[4], w[5], w[6], w[7]
    du2 = du * du
    mass = np.zeros((2, 2))
    bias = np.zeros(2)
    grav = np.zeros(2)
    _add_point(mass, bias, grav, p[1], (dcx, 0.0), (dcz, 0.0), ddcx * du2, ddcz * du2, g)
    _add_rotation(mass, bias, p[2], (roll / r, 0.0), droll * du2 / r)
    lp = p[4]
    s, c = math.sin(th), math.cos(th)
    _add_point(mass, bias, grav, p[3], (dcx, lp * c), (dcz, -lp * s),
               ddcx * du2 - lp * s * dth * dth, ddcz * du2 - lp * c * dth * dth, g)
    _add_rotation(mass, bias, p[5], (0.0, 1.0), 0.0)
    return mass, bias, grav


@njit(cache=True)
def simplified_accelerations(x, u, p, terrain, w):
    mass, bias, grav = _simplified_assembly(x, p, terrain, w)
    drive = u[0] + u[2] - u[1]
    q = np.empty(2)
    q[0] = drive * w[6] / p[0]
    q[1] = -drive
    return _solve(mass, q - bias - grav)


@njit(cache=True)
def simplified_dynamics(x, u, p, terrain):
    w = np.empty(12)
    acc = simplified_accelerations(x, u, p, terrain, w)
    out = np.empty(5)
    out[0], out[1] = x[2], x[3]
    out[2], out[3] = acc[0], acc[1]
    out[4] = w[6] * x[2] / p[0]
    return out


@njit(cache=True)
def simplified_energy(x, p, terrain):
    w = np.empty(12)
    mass = _simplified_assembly(x, p, terrain, w)[0]
    kinetic = _kinetic(mass, x[2:4])
    return kinetic + p[6] * (p[1] * w[1] + p[3] * (w[1] + p[4] * math.cos(x[1])))


# ---- integration (simulation.rk4_step, n steps with the input held) ------------------------


@njit(cache=True)
def full_advance(x, u, p, terrain, dt, n_steps):
    for _ in range(n_steps):
        k1 = full_dynamics(x, u, p, terrain)
        k2 = full_dynamics(x + 0.5 * dt * k1, u, p, terrain)
        k3 = full_dynamics(x + 0.5 * dt * k2, u, p, terrain)
        k4 = full_dynamics(x + dt * k3, u, p, terrain)
        x = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


@njit(cache=True)
def simplified_advance(x, u, p, terrain, dt, n_steps):
    for _ in range(n_steps):
        k1 = simplified_dynamics(x, u, p, terrain)
        k2 = simplified_dynamics(x + 0.5 * dt * k1, u, p, terrain)
        k3 = simplified_dynamics(x + 0.5 * dt * k2, u, p, terrain)
        k4 = simplified_dynamics(x + dt * k3, u, p, terrain)
        x = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


# ---- Python side ----------------------------------------------------------------------------


def pack_terrain(terrain):
    """T array of a built-in terrain, or None for any other terrain object."""
    if type(terrain) is FlatGround:
        return np.zeros(5)
    if type(terrain) is SpeedBump:
        return np.array([1.0, terrain.height, terrain.length, terrain.start, float(terrain.exponent)])
    return None


def pack_params(params) -> np.ndarray:
    if isinstance(params, FullModelParams):
        v, r = params.vehicle, params.rider
        return np.array([v.wheel_radius, v.wheel_mass, v.wheel_inertia, v.frame_mass,
                         v.frame_com_height, v.frame_com_angle, v.frame_inertia, v.seat_height,
                         v.seat_angle, r.mass, r.com_distance, r.inertia, r.seat_stiffness,
                         r.seat_damping, params.gravity])
    pen = params.pendulum
    return np.array([pen.wheel_radius, pen.wheel_mass, pen.wheel_inertia, pen.mass,
                     pen.com_height, pen.inertia, params.gravity])


class Kernel:
    """Compiled advance / accelerations / energy for one parameter set."""

    def __init__(self, params, terrain_array):
        self.full = isinstance(params, FullModelParams)
        self.p = pack_params(params)
        self.terrain = terrain_array
        if self.full:
            self._advance, self._acc, self._energy = full_advance, full_accelerations, full_energy
        else:
            self._advance, self._acc = simplified_advance, simplified_accelerations
            self._energy = simplified_energy
        # load the machine code now (from the disk cache: about 0.5 s), not in the first period
        x = np.zeros(7 if self.full else 5)
        self.advance(x, np.zeros(3), 1e-3, 0)
        self.accelerations(x, np.zeros(3))
        self.energy(x)

    def advance(self, x, u, dt: float, n_steps: int) -> np.ndarray:
        return self._advance(x, u, self.p, self.terrain, dt, n_steps)

    def accelerations(self, x, u):
        """(q_ddot list, WheelPath) like model.full_accelerations / simplified_accelerations."""
        w = np.empty(12)
        acc = self._acc(x, u, self.p, self.terrain, w)
        path = WheelPath(*(float(v) for v in w[:8]), ground=Ground(*(float(v) for v in w[8:])))
        return [float(a) for a in acc], path

    def energy(self, x) -> float:
        return float(self._energy(x, self.p, self.terrain))


def kernel_for(params):
    """A Kernel for `params`, or None when its terrain is not a built-in one."""
    if not isinstance(params, (FullModelParams, SimplifiedModelParams)):
        return None
    terrain = pack_terrain(params.terrain)
    return None if terrain is None else Kernel(params, terrain)


def warm() -> None:
    """Compile (or load from the on-disk cache) every kernel once."""
    full = FullModelParams()
    for params in (full, SimplifiedModelParams.from_full(full)):
        for terrain in (np.zeros(5), np.array([1.0, 0.05, 1.2, 1.5, 8.0])):
            Kernel(params, terrain).advance(np.zeros(7 if params is full else 5), np.zeros(3), 1e-3, 1)


if __name__ == "__main__":
    warm()
