"""Kalman tilt filter, state x = [theta, gyro bias], predict with the gyro, update with the accelerometer.

    predict:  theta_k+1 = theta_k + (omega_k - b_k) dt,   b_k+1 = b_k + w_b        (filterpy)
    update:   z = atan2(-f_x, f_z) = theta + v                                         (H = [1, 0])

Q and R come from the sensor models, not from tuning (docs/sensors.md):

* Q_theta = S_gyro dt with S_gyro the per-sample gyro variance as seen by an integrator
  (AR(1) correction of the low-passed noise, plus quantisation) times the sample period;
  the bias is a random walk of density K (the sensor's ``bias_walk``), giving the usual
  [[S dt + K^2 dt^3/3, -K^2 dt^2/2], [-K^2 dt^2/2, K^2 dt]].
* R = (sigma_x^2 cos^2 z + sigma_z^2 sin^2 z) / |f|^2 from the per-sample accelerometer
  variances, plus ((|e| - 3 sigma_n) / g)^2 when positive, where e = |f| - g and sigma_n
  the noise std of |f|: what of e the noise does not explain is a non-gravitational
  acceleration, which can tilt the measured gravity direction by up to e/g.

On a ridden vehicle the accelerometer also sees the vehicle's own acceleration, which no
sensor datasheet bounds and which, being mostly horizontal, hardly changes |f|. With
``adaptive_window`` > 0 the filter measures it: innovation-based adaptive estimation (Mehra
1970; Mohamed & Schwarz 1999), R_k = max(R_sensor, C_nu - P_theta) with C_nu an exponentially
weighted mean of the squared innovations over that time constant. R_sensor stays the floor,
so on a quiet vehicle the filter is the sensor-model filter.

With ``lever_arm`` l > 0 (the accelerometer's height above the pitch pivot, the axle, along
z_b) the filter removes what the frame's own rotation adds at the sensor: the tangential
l·theta_ddot on x_b (theta_ddot from successive bias-corrected gyro rates) and the centripetal
-l·theta_dot^2 on z_b (docs/sensors.md, from mount.body_kinematics). R grows by the variance
l^2·var(theta_ddot) that the differentiated gyro noise brings.

Two gates reject accelerometer updates: |f| - g beyond ``norm_gate``, and
an innovation whose normalised square exceeds ``nis_gate`` (chi-square, 1 dof). A gated sample
is a predict-only step; the covariance keeps growing, so the gate re-opens by itself.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dicycle_plant.params import GRAVITY

from .sensors import DEG, SensorError, quantisation_variance, sampled_rate_variance


@dataclass(frozen=True)
class KalmanNoise:
    """Noise model of the filter, derived from an ImuConfig by :func:`noise_from_imu`."""

    gyro_psd: float            # S_gyro, white rate noise as integrated [(rad/s)^2·s]
    gyro_var: float            # per-sample variance of one gyro reading [(rad/s)^2]
    bias_walk: float           # K, bias random-walk density [(rad/s)/sqrt(s)]
    accel_var_x: float         # per-sample variance along x_b [(m/s^2)^2]
    accel_var_z: float         # per-sample variance along z_b [(m/s^2)^2]
    initial_bias_std: float    # std of the turn-on gyro bias [rad/s]

    def __post_init__(self):
        for name in ("gyro_psd", "gyro_var", "bias_walk", "accel_var_x", "accel_var_z", "initial_bias_std"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise SensorError(f"kalman {name} must be finite and >= 0, got {v!r}")
        if self.accel_var_x <= 0.0 or self.accel_var_z <= 0.0 or self.gyro_psd <= 0.0:
            raise SensorError("kalman gyro_psd and accelerometer variances must be > 0")


@dataclass(frozen=True)
class Gates:
    norm_gate: float = 1.0     # skip the update when ||f| - g| exceeds this [m/s^2]
    nis_gate: float = 9.0      # skip the update when the NIS exceeds this (chi2, 1 dof; 9 = 3 sigma) [-]
    adaptive_window: float = 2.0   # time constant of the innovation-variance estimate, 0 = off [s]

    def __post_init__(self):
        if not (math.isfinite(self.norm_gate) and self.norm_gate > 0.0):
            raise SensorError(f"norm_gate must be > 0 [m/s^2], got {self.norm_gate!r}")
        if not (math.isfinite(self.nis_gate) and self.nis_gate > 0.0):
            raise SensorError(f"nis_gate must be > 0 [-], got {self.nis_gate!r}")
        if not (math.isfinite(self.adaptive_window) and self.adaptive_window >= 0.0):
            raise SensorError(f"adaptive_window must be >= 0 [s], got {self.adaptive_window!r}")


def accel_tilt(f) -> float:
    """Tilt [rad] of the measured gravity direction: atan2(-f_x, f_z) (REP-103 pitch)."""
    return math.atan2(-f[0], f[2])


def accel_tilt_variance(f, noise: KalmanNoise) -> float:
    """R for one accelerometer sample [rad^2] (see module docstring)."""
    norm2 = f[0] * f[0] + f[2] * f[2]
    z = accel_tilt(f)
    c2, s2 = math.cos(z) ** 2, math.sin(z) ** 2
    sensor = (noise.accel_var_x * c2 + noise.accel_var_z * s2) / norm2
    # |f| - g beyond 3 sigma of the sensor noise along f is acceleration of the vehicle
    e = abs(math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]) - GRAVITY)
    excess = max(0.0, e - 3.0 * math.sqrt(noise.accel_var_x * s2 + noise.accel_var_z * c2))
    return sensor + (excess / GRAVITY) ** 2


@dataclass(frozen=True)
class UpdateResult:
    used: bool
    innovation: float          # [rad], NaN if the update could not be formed
    nis: float                 # [-]
    norm_error: float          # ||f| - g| [m/s^2]
    reason: str                # "", "norm", "nis"


@dataclass(frozen=True)
class Odometry:
    """Wheel-encoder aiding: adds [v, a] (axle speed, axle acceleration) to the state.

    The accelerometer's tilt then reads z = theta - a / g (small-angle form of
    atan2(-(a cos theta - g sin theta), a sin theta + g cos theta)), so the vehicle's own
    acceleration, observed through the encoder, is no longer mistaken for tilt.
    """

    speed_var: float           # variance of one encoder speed reading [(m/s)^2]
    jerk_psd: float = 4.0      # white-jerk density of the axle acceleration model [(m/s^3)^2·s]

    def __post_init__(self):
        for name in ("speed_var", "jerk_psd"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise SensorError(f"odometry {name} must be finite and > 0, got {v!r}")


class TiltKalman:
    name = "kalman"

    def __init__(self, noise: KalmanNoise, gates: Gates = Gates(), odometry: Odometry | None = None,
                 lever_arm: float = 0.0):
        if not (math.isfinite(lever_arm) and abs(lever_arm) <= 5.0):
            raise SensorError(f"lever_arm must be finite and within +-5 m, got {lever_arm!r}")
        self.lever_arm = lever_arm
        self.noise = noise
        self.gates = gates
        self.odometry = odometry
        self.state_names = ("theta", "gyro_bias") + (("speed", "accel") if odometry else ())
        n = len(self.state_names)
        from filterpy.kalman import KalmanFilter   # 0.7 s of imports (scipy.stats): only where a filter runs
        self.kf = KalmanFilter(dim_x=n, dim_z=1, dim_u=1)
        self.kf.inv = np.reciprocal       # filterpy's inverse hook: S is 1x1 for every update here
        self.h_accel = np.zeros((1, n))
        self.h_accel[0, 0] = 1.0
        if odometry:
            self.h_accel[0, 3] = -1.0 / GRAVITY
            self.h_speed = np.array([[0.0, 0.0, 1.0, 0.0]])
        self.initialised = False
        self.rate = 0.0
        self.innovation_var = None
        self._dt = 0.0
        self._transition_dt = None          # dt [s] that kf.F, kf.B, kf.Q were built for
        self._angular_accel = 0.0
        self._previous_rate = None

    def reset(self):
        self.initialised = False
        self.innovation_var = None
        self._previous_rate = None
        self._angular_accel = 0.0

    def initialise(self, f, speed: float | None = None):
        """Start from the accelerometer's tilt, an unknown bias, and (aided) the measured speed at rest-like acceleration."""
        n = len(self.state_names)
        x = np.zeros((n, 1))
        x[0, 0] = accel_tilt(f)
        p = [accel_tilt_variance(f, self.noise), self.noise.initial_bias_std ** 2]
        if self.odometry:
            x[2, 0] = speed if speed is not None else 0.0
            p += [self.odometry.speed_var if speed is not None else 100.0, 1.0]
        self.kf.x, self.kf.P = x, np.diag(p)
        self.initialised = True

    def adopt(self, other: "TiltKalman"):
        """Take over another Kalman filter's tilt and bias (and their covariance), e.g. when an
        IMU-only filter becomes encoder-aided mid-run; the speed states start from the encoder."""
        if not other.initialised:
            return
        n = len(self.state_names)
        x, p = np.zeros((n, 1)), np.eye(n)
        x[:2], p[:2, :2] = other.kf.x[:2], other.kf.P[:2, :2]
        if self.odometry:
            p[2, 2], p[3, 3] = 100.0, 1.0
        self.kf.x, self.kf.P = x, p
        self.initialised = True
        self._previous_rate = other._previous_rate
        self.rate = other.rate

    def transition(self, dt: float):
        """F, B, Q of the predict over dt [s] (see module docstring)."""
        n = self.noise
        k2 = n.bias_walk ** 2
        dim = len(self.state_names)
        F, B, Q = np.eye(dim), np.zeros((dim, 1)), np.zeros((dim, dim))
        F[0, 1] = -dt
        B[0, 0] = dt
        Q[:2, :2] = [[n.gyro_psd * dt + k2 * dt ** 3 / 3.0, -k2 * dt ** 2 / 2.0],
                     [-k2 * dt ** 2 / 2.0, k2 * dt]]
        if self.odometry:
            F[2, 3] = dt
            qj = self.odometry.jerk_psd
            Q[2:, 2:] = [[qj * dt ** 3 / 3.0, qj * dt ** 2 / 2.0], [qj * dt ** 2 / 2.0, qj * dt]]
        return F, B, Q

    def predict(self, gyro_rate: float, dt: float):
        if dt != self._transition_dt:        # a fixed sample period builds them once
            self.kf.F, self.kf.B, self.kf.Q = self.transition(dt)
            self._transition_dt = dt
        self.kf.predict(u=np.array([[gyro_rate]]))
        self.rate = gyro_rate - self.bias
        self._dt = dt
        # the bias cancels in the difference; a gap (several periods) gives its mean instead
        self._angular_accel = 0.0 if self._previous_rate is None else (gyro_rate - self._previous_rate) / dt
        self._previous_rate = gyro_rate

    def lever_compensated(self, f):
        """The specific force at the pivot [m/s^2]: f minus the frame rotation's lever-arm terms."""
        if self.lever_arm == 0.0:
            return f
        arm = self.lever_arm
        return np.array([f[0] - arm * self._angular_accel, f[1], f[2] + arm * self.rate * self.rate])

    def lever_variance(self, f) -> float:
        """Extra R [rad^2] from the differentiated gyro noise in the tangential term."""
        if self.lever_arm == 0.0 or self._dt <= 0.0:
            return 0.0
        var_alpha = 2.0 * self.noise.gyro_var / (self._dt * self._dt)
        return self.lever_arm ** 2 * var_alpha / (f[0] * f[0] + f[2] * f[2])

    def update(self, f) -> UpdateResult:
        """Accelerometer update, gated; the result says whether it was used and why not."""
        f = self.lever_compensated(np.asarray(f, dtype=float))
        e = abs(math.sqrt(float(np.dot(f, f))) - GRAVITY)
        z = accel_tilt(f)
        r = accel_tilt_variance(f, self.noise) + self.lever_variance(f)
        H = self.h_accel
        hph = float((H @ self.kf.P @ H.T)[0, 0])
        innovation = z - float((H @ self.kf.x)[0, 0])
        window = self.gates.adaptive_window
        if window > 0.0:
            if self.innovation_var is None:
                self.innovation_var = r + hph
            lam = min(1.0, self._dt / window)
            self.innovation_var += lam * (innovation * innovation - self.innovation_var)
            r = max(r, self.innovation_var - hph)
        nis = innovation * innovation / (hph + r)
        if e > self.gates.norm_gate:
            return UpdateResult(False, innovation, nis, e, "norm")
        if nis > self.gates.nis_gate:
            return UpdateResult(False, innovation, nis, e, "nis")
        self.kf.update(np.array([[z]]), R=np.array([[r]]), H=H)
        return UpdateResult(True, innovation, nis, e, "")

    def update_speed(self, speed: float):
        """Encoder update with the axle speed [m/s] (aided filter only)."""
        if self.odometry:
            self.kf.update(np.array([[speed]]), R=np.array([[self.odometry.speed_var]]), H=self.h_speed)

    @property
    def theta(self) -> float:
        return float(self.kf.x[0, 0])

    @property
    def bias(self) -> float:
        return float(self.kf.x[1, 0])

    @property
    def covariance(self) -> np.ndarray:
        return np.array(self.kf.P, dtype=float)

    @property
    def rate_variance(self) -> float:
        """Variance of the bias-corrected rate omega - b [(rad/s)^2]: gyro sample noise + bias."""
        return self.noise.gyro_var + float(self.kf.P[1, 1])


def noise_from_imu(cfg) -> KalmanNoise:
    """The filter's noise model from the simulated sensors' datasheet model (an ImuConfig)."""
    h = cfg.period
    lsb_var = quantisation_variance(cfg.gyro_lsb)
    per_sample = sampled_rate_variance(cfg.gyro_sigma, cfg.gyro.bandwidth, h) + lsb_var
    accel_var = cfg.accel_variance()
    return KalmanNoise(gyro_psd=per_sample * h, gyro_var=cfg.gyro_variance(),
                       bias_walk=cfg.gyro.bias_walk * DEG,
                       accel_var_x=float(accel_var[0]), accel_var_z=float(accel_var[2]),
                       initial_bias_std=cfg.gyro.bias_bound * DEG / math.sqrt(3.0))
