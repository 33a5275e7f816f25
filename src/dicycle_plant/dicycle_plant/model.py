"""Planar equations of motion of the dicycle, derived from the Lagrangian (docs/derivation.md).

Two models, both written as ``f(t, x, u, params) -> x_dot`` on 1-D arrays:

* ``full_dynamics``: wheel pair, frame, rider bar hinged at the seat (paper eqs 10-13, l_C3
  constant). Generalised coordinates q = [u, psi, Theta]: contact abscissa [m], frame pitch
  (paper psi') [rad], rider angle relative to the frame [rad].
* ``simplified_dynamics``: wheel pair and one inverted pendulum (paper eqs 17-18),
  q = [u, theta].

State x = [q, q_dot, phi] with phi the wheel angle [rad]; input u = [tau_wheel, tau_human,
tau_pedal] [N·m]. Pitch is positive about +y (REP-103: leaning forward).

For bodies with COM velocity v = J(q) q_dot and angular rate w = j(q) q_dot, Lagrange's
equations are  M q_ddot = Q - h - G  with  M = sum(m J^T J + I j^T j),
h = sum(m J^T Jdot q_dot + I j^T jdot q_dot),  G = sum(m g dz/dq)  (Kane's form; a sympy
Lagrangian derivation checks it in the tests).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .params import GRAVITY, LumpedPendulum, RiderParams, VehicleParams
from .terrain import FlatGround, wheel_path

INPUT_NAMES = ("tau_wheel", "tau_human", "tau_pedal")
FULL_STATE_NAMES = ("u", "psi", "Theta", "u_dot", "psi_dot", "Theta_dot", "phi")
SIMPLIFIED_STATE_NAMES = ("u", "theta", "u_dot", "theta_dot", "phi")


@dataclass(frozen=True)
class FullModelParams:
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    rider: RiderParams = field(default_factory=RiderParams)
    terrain: object = field(default_factory=FlatGround)
    gravity: float = GRAVITY


@dataclass(frozen=True)
class SimplifiedModelParams:
    pendulum: LumpedPendulum
    terrain: object = field(default_factory=FlatGround)
    gravity: float = GRAVITY

    @classmethod
    def from_full(cls, full: FullModelParams) -> "SimplifiedModelParams":
        return cls(LumpedPendulum.from_vehicle(full.vehicle, full.rider), full.terrain, full.gravity)


class _Assembly:
    """Accumulates M, h and G body by body (pure floats: this is the hot path)."""

    __slots__ = ("n", "mass", "bias", "grav")

    def __init__(self, n: int):
        self.n = n
        self.mass = [[0.0] * n for _ in range(n)]
        self.bias = [0.0] * n
        self.grav = [0.0] * n

    def add_point(self, m, jx, jz, ax, az, g):
        for i in range(self.n):
            mji, mzi = m * jx[i], m * jz[i]
            row = self.mass[i]
            for k in range(self.n):
                row[k] += mji * jx[k] + mzi * jz[k]
            self.bias[i] += mji * ax + mzi * az
            self.grav[i] += mzi * g

    def add_rotation(self, inertia, jw, alpha):
        for i in range(self.n):
            iji = inertia * jw[i]
            row = self.mass[i]
            for k in range(self.n):
                row[k] += iji * jw[k]
            self.bias[i] += iji * alpha


def _solve(a, b):
    """Solve the small symmetric positive-definite system a x = b (Gaussian elimination)."""
    n = len(b)
    a = [row[:] for row in a]
    b = list(b)
    for col in range(n):
        piv = a[col][col]
        for r in range(col + 1, n):
            f = a[r][col] / piv
            if f:
                ar, ac = a[r], a[col]
                for k in range(col, n):
                    ar[k] -= f * ac[k]
                b[r] -= f * b[col]
    x = [0.0] * n
    for r in range(n - 1, -1, -1):
        s = b[r]
        for k in range(r + 1, n):
            s -= a[r][k] * x[k]
        x[r] = s / a[r][r]
    return x


def _full_assembly(x, p: FullModelParams):
    veh, rid = p.vehicle, p.rider
    u, psi, th, du, dpsi, dth = x[0], x[1], x[2], x[3], x[4], x[5]
    r = veh.wheel_radius
    w = wheel_path(p.terrain, u, r)
    du2 = du * du
    asm = _Assembly(3)
    # wheel pair: translation of the centre, rotation rate roll*u_dot/r
    asm.add_point(veh.wheel_mass, (w.dcx, 0.0, 0.0), (w.dcz, 0.0, 0.0),
                  w.ddcx * du2, w.ddcz * du2, p.gravity)
    asm.add_rotation(veh.wheel_inertia, (w.roll / r, 0.0, 0.0), w.droll * du2 / r)
    # frame COM at angle psi + psi0 from the vertical
    lb, b2 = veh.frame_com_height, psi + veh.frame_com_angle
    s2, c2 = math.sin(b2), math.cos(b2)
    asm.add_point(veh.frame_mass, (w.dcx, lb * c2, 0.0), (w.dcz, -lb * s2, 0.0),
                  w.ddcx * du2 - lb * s2 * dpsi * dpsi, w.ddcz * du2 - lb * c2 * dpsi * dpsi,
                  p.gravity)
    asm.add_rotation(veh.frame_inertia, (0.0, 1.0, 0.0), 0.0)
    # rider COM: seat (angle psi - alpha) plus l_C3 at absolute angle psi + Theta
    ls, bs = veh.seat_height, psi - veh.seat_angle
    l3, b3 = rid.com_distance, psi + th
    ss, cs = math.sin(bs), math.cos(bs)
    s3, c3 = math.sin(b3), math.cos(b3)
    w3 = dpsi + dth
    asm.add_point(rid.mass,
                  (w.dcx, ls * cs + l3 * c3, l3 * c3), (w.dcz, -ls * ss - l3 * s3, -l3 * s3),
                  w.ddcx * du2 - ls * ss * dpsi * dpsi - l3 * s3 * w3 * w3,
                  w.ddcz * du2 - ls * cs * dpsi * dpsi - l3 * c3 * w3 * w3,
                  p.gravity)
    asm.add_rotation(rid.inertia, (0.0, 1.0, 1.0), 0.0)
    return asm, w


def _full_forces(x, u, p: FullModelParams, w):
    tau_w, tau_h, tau_p = u[0], u[1], u[2]
    rid = p.rider
    drive = tau_w + tau_p
    seat = tau_h - rid.seat_stiffness * x[2] - rid.seat_damping * x[5]
    r = p.vehicle.wheel_radius
    # motor and pedals act between frame and wheel: power = tau (omega_wheel - psi_dot)
    return (drive * w.roll / r, -drive, seat)


def full_accelerations(x, u, p: FullModelParams):
    """q_ddot = [u_ddot, psi_ddot, Theta_ddot] and the wheel path at state x."""
    asm, w = _full_assembly(x, p)
    q = _full_forces(x, u, p, w)
    rhs = [q[i] - asm.bias[i] - asm.grav[i] for i in range(3)]
    return _solve(asm.mass, rhs), w


def full_dynamics(t, x, u, params: FullModelParams):
    """x_dot of the full three-body model."""
    acc, w = full_accelerations(x, u, params)
    phi_dot = w.roll * x[3] / params.vehicle.wheel_radius
    return np.array([x[3], x[4], x[5], acc[0], acc[1], acc[2], phi_dot])


def _simplified_assembly(x, p: SimplifiedModelParams):
    pen = p.pendulum
    u, th, du, dth = x[0], x[1], x[2], x[3]
    r = pen.wheel_radius
    w = wheel_path(p.terrain, u, r)
    du2 = du * du
    asm = _Assembly(2)
    asm.add_point(pen.wheel_mass, (w.dcx, 0.0), (w.dcz, 0.0), w.ddcx * du2, w.ddcz * du2, p.gravity)
    asm.add_rotation(pen.wheel_inertia, (w.roll / r, 0.0), w.droll * du2 / r)
    lp = pen.com_height
    s, c = math.sin(th), math.cos(th)
    asm.add_point(pen.mass, (w.dcx, lp * c), (w.dcz, -lp * s),
                  w.ddcx * du2 - lp * s * dth * dth, w.ddcz * du2 - lp * c * dth * dth, p.gravity)
    asm.add_rotation(pen.inertia, (0.0, 1.0), 0.0)
    return asm, w


def simplified_accelerations(x, u, p: SimplifiedModelParams):
    """q_ddot = [u_ddot, theta_ddot]; tau_human enters as in eqs 17-18: (tau_wheel - tau_human)."""
    asm, w = _simplified_assembly(x, p)
    drive = u[0] + u[2] - u[1]
    q = (drive * w.roll / p.pendulum.wheel_radius, -drive)
    rhs = [q[i] - asm.bias[i] - asm.grav[i] for i in range(2)]
    return _solve(asm.mass, rhs), w


def simplified_dynamics(t, x, u, params: SimplifiedModelParams):
    """x_dot of the simplified wheel + pendulum model."""
    acc, w = simplified_accelerations(x, u, params)
    phi_dot = w.roll * x[2] / params.pendulum.wheel_radius
    return np.array([x[2], x[3], acc[0], acc[1], phi_dot])


def mass_matrix(x, params) -> np.ndarray:
    """Generalised mass matrix M(q) [kg, kg·m, kg·m^2 entries]."""
    asm = (_full_assembly if isinstance(params, FullModelParams) else _simplified_assembly)(x, params)[0]
    return np.array(asm.mass)


def _heights(x, params):
    """(mass, COM height) of every body plus the seat-spring energy."""
    if isinstance(params, FullModelParams):
        veh, rid = params.vehicle, params.rider
        w = wheel_path(params.terrain, x[0], veh.wheel_radius)
        z2 = w.cz + veh.frame_com_height * math.cos(x[1] + veh.frame_com_angle)
        z3 = (w.cz + veh.seat_height * math.cos(x[1] - veh.seat_angle)
              + rid.com_distance * math.cos(x[1] + x[2]))
        spring = 0.5 * rid.seat_stiffness * x[2] ** 2
        return [(veh.wheel_mass, w.cz), (veh.frame_mass, z2), (rid.mass, z3)], spring
    pen = params.pendulum
    w = wheel_path(params.terrain, x[0], pen.wheel_radius)
    return [(pen.wheel_mass, w.cz), (pen.mass, w.cz + pen.com_height * math.cos(x[1]))], 0.0


def energy(x, params) -> float:
    """Total mechanical energy T + V [J]; potential datum z = 0 on the flat ground level."""
    n = 3 if isinstance(params, FullModelParams) else 2
    qd = np.asarray(x[n:2 * n], dtype=float)
    kinetic = 0.5 * float(qd @ mass_matrix(x, params) @ qd)
    bodies, spring = _heights(x, params)
    return kinetic + sum(m * params.gravity * z for m, z in bodies) + spring


def dynamics_for(params):
    """The f(t, x, u, params) matching a parameter object."""
    return full_dynamics if isinstance(params, FullModelParams) else simplified_dynamics


def accelerations_for(params):
    return full_accelerations if isinstance(params, FullModelParams) else simplified_accelerations


def locked_rider_accelerations(x, u, p: FullModelParams):
    """[u_ddot, psi_ddot] of the full model with the rider locked to the frame (Theta = 0).

    x = [u, psi, u_dot, psi_dot, phi]; the constraint removes the Theta row and column, so
    this is the full model's own reduction, independent of the lumped pendulum parameters.
    """
    full_x = (x[0], x[1], 0.0, x[2], x[3], 0.0)
    asm, w = _full_assembly(full_x, p)
    q = _full_forces(full_x, (u[0], 0.0, u[2]), p, w)
    rhs = [q[i] - asm.bias[i] - asm.grav[i] for i in range(2)]
    return _solve([row[:2] for row in asm.mass[:2]], rhs)
