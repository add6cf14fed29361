"""Synthetic gait: phone sensor streams of a walker on a polyline, with exact ground truth.

Used by the unit tests of every stage and by the demo scenario.  All signals are closed-form
functions of time evaluated at (jittered) sample times, so one hour at 100 Hz takes a fraction of
a second and a seed fixes every random draw.

Model
-----
Frames: world = ENU (x east, y north, z up); walker body ``b`` = (right, forward, up); device
axes as Android (x right, y top, z out of the screen).  Heading ``h`` is clockwise from north.

*Path.*  The walker follows the polyline ``P_0 … P_{k-1}`` at speed ``v(t)`` (a constant, one
value per leg, or a callable of time), after and before ``pause_s`` of standing.  Arc length
``s(t) = ∫ v dt`` gives the position ``p(t) = P(s(t))`` and the leg heading
``h(t) = atan2(Δx, Δy)``; the device yaw follows ``h`` smoothed over ``turn_s`` (a person turns
in about a second).

*Cadence and stride.*  The step frequency is ``f = F(v)``: with a :class:`~pdr.stride.StrideProfile`
the profile's rows ``(v_k = f_k s_k, f_k)`` are inverted by interpolation (constant stride beyond
the rows); without one ``F(v) = 1.8 Hz · (v / 1.3 m/s)^0.5`` (so the stride ``s = v / f``
grows with speed, 0.72 m at 1.3 m/s, as in Fig. 6).  A random ``ε(t)`` (σ = ``rhythm_variability``,
1.5 %, a new value every 0.5 s) varies the step rhythm from step to step.  The step phase
``φ(t) = 2π ∫ f (1 + ε) dt`` is scaled so that the walk ends on
a whole step: step ``i`` is the heel strike at ``φ = 2π i`` and its stride is
``s(t_i) − s(t_{i−1})``, so the strides add up to the polyline length exactly.

*Specific force* (accelerometer, world frame) ``a_w = g ẑ + R_wb (a_gait + a_swing)`` with
``g = 9.80665`` and gait accelerations in the body frame

.. math::

    a_{up} &= A_v\\, m_i \\big[\\cos φ + 0.25 \\cos(2φ - 0.6) + H\\,\\mathrm{pulse}(φ)\\big]\\\\
    a_{fwd} &= -0.45\\, A_v\\, m_i \\sin(φ - 0.3),\\qquad
    a_{right} = 0.25\\, A_v \\sin(φ / 2)

with ``A_v = 2.4 (f/1.8)^2`` m/s², a zero-mean heel-strike pulse ``exp(-(wrap(φ)/0.35)^2) - mean``
of height ``H = 0.8``; the forward component leads the vertical one by about 73° (the
body decelerates at heel strike and is pushed forward in mid-stance, as in measured gait: the
ILC walkers' forward acceleration leads by a median of about 50°), per-step amplitude ``m_i`` (±8 % random, and left/right asymmetry per
placement).  Each heel strike also rings: ``I A_v m_i e^{-t'/25 ms} sin(2π 18 Hz t')`` (``t'``
since the strike) up, and half of it forward, with the placement's impact ``I``.
The device frame is ``R_wd = R_wb(h) R_x(θ(t)) R_bp`` with the placement's fixed mounting
``R_bp`` and its sway ``θ(t) = θ_0 sin(φ/2 + 0.5)`` (leg or arm swing, once per stride):

=========  =========================================  ======  =========  =========  ======
placement  mounting (device axes in the body frame)   θ_0     amplitude  asymmetry  impact
=========  =========================================  ======  =========  =========  ======
hand       flat, screen up, top forward, 15° pitch    2°      1.0        0.05       1.5
pocket     upright, top down, screen sideways         25°     1.3        0.35       6.0
bag        tilted 40°, rotated 30°, damped            4°      0.6        0.10       1.0
armband    upright, top up, screen outward            10°     0.9        0.15       3.0
swinging   in the hand at the side, top forward,      35°     1.0        0.10       3.0
           screen outward (arm swinging)
=========  =========================================  ======  =========  =========  ======

A swinging mount is a pendulum about a pivot above it (hip 0.3 m for the pocket, shoulder 0.25 m
for the armband, 0.6 m for the swinging hand): ``x = r sin θ``, ``z = -r cos θ`` add
``a_fwd += r (θ̈ cos θ − θ̇² sin θ)`` and ``a_up += r (θ̈ sin θ + θ̇² cos θ)``.
The accelerometer reads ``R_wdᵀ a_w`` plus white noise ``accel_noise_mps2``.

*Gyroscope*: the body rate from the orientation, ``[ω]_× = R_wdᵀ dR_wd/dt`` (central
differences), plus a constant bias (normal, σ = ``gyro_bias_rads`` per axis) and white noise.

*Magnetometer*: Earth's field ``B = B_0 (0, cos I, −sin I)`` µT in ENU (``B_0 = 45 µT``,
inclination ``I = 60°``, no declination), plus optional disturbances — each a world-frame field
vector ``b`` fading as ``exp(−(d/r)^2)`` with the distance ``d`` to a centre ``(x, y)`` — rotated
into the device, plus a hard-iron bias and white noise.

*Rotation vector*: the unit quaternion of ``R_wd`` (device -> ENU, ``qx, qy, qz, qw`` with
``qw ≥ 0``), as :mod:`pdr.recording` defines it.

*Clock*: nominal sample times ``t0 + k / fs`` plus jitter (normal, σ = ``jitter_s``, clipped to a
third of the period so the order is kept); the values are exact at the jittered times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np

from .recording import (
    ACCELEROMETER,
    GYROSCOPE,
    MAGNETOMETER,
    ROTATION_VECTOR,
    GroundTruth,
    Recording,
    SensorSeries,
)
from .stride import StrideProfile

__all__ = [
    "G_MPS2",
    "PLACEMENTS",
    "SyntheticWalk",
    "MagDisturbance",
    "default_cadence_hz",
    "cadence_for_speed",
    "synthesize_walk",
    "synthesize_standing",
    "synthesize_shaking",
    "rotation_to_quaternion",
]

G_MPS2 = 9.80665
EARTH_FIELD_UT = 45.0
INCLINATION_DEG = 60.0
_PULSE_MEAN = 0.35 * math.sqrt(math.pi) / (2 * math.pi)  # cycle mean of the heel-strike pulse
SENSORS_ALL = (ACCELEROMETER, GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR)


@dataclass(frozen=True)
class _Placement:
    base: np.ndarray  # (3, 3) device axes (columns) in the body frame (right, forward, up)
    sway_deg: float
    gain: float
    asymmetry: float
    swing_radius_m: float
    impact: float  # heel-strike ringing, relative to A_v


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _axes(y, z) -> np.ndarray:
    y, z = np.asarray(y, float), np.asarray(z, float)
    return np.column_stack([np.cross(y, z), y, z])


PLACEMENTS = {
    "hand": _Placement(_rx(math.radians(15)) @ np.eye(3), 2.0, 1.0, 0.05, 0.0, 1.5),
    "pocket": _Placement(_axes((0, 0, -1), (1, 0, 0)), 25.0, 1.3, 0.35, 0.3, 6.0),
    "bag": _Placement(_rz(math.radians(30)) @ _rx(math.radians(40)), 4.0, 0.6, 0.10, 0.0, 1.0),
    "armband": _Placement(_axes((0, 0, 1), (1, 0, 0)), 10.0, 0.9, 0.15, 0.25, 3.0),
    "swinging": _Placement(_axes((0, 1, 0), (1, 0, 0)), 35.0, 1.0, 0.10, 0.6, 3.0),
}


@dataclass(frozen=True)
class MagDisturbance:
    """A local magnetic disturbance: world-frame field ``field_ut`` (3,) fading as exp(-(d/r)²)."""

    x_m: float
    y_m: float
    radius_m: float
    field_ut: tuple[float, float, float]


@dataclass(frozen=True)
class SyntheticWalk:
    """A synthetic walk and its exact ground truth.

    Attributes
    ----------
    recording : Recording
        format ``"synthetic"``; truth = step times, step count, waypoints at their times.
    step_times_s : ndarray (n,)
        Heel-strike times.
    stride_m : ndarray (n,)
        Distance covered by each step (sums to ``distance_m``).
    truth_t_s, truth_xy_m, heading_deg : ndarray (m,), (m, 2), (m,)
        True position (x east, y north) and walking heading (clockwise from north) at the
        sample times of the accelerometer.
    turn_t_s, turn_delta_deg : ndarray (k-2,)
        Times of the interior waypoints and the signed heading change there (clockwise +,
        in (-180, 180]).
    distance_m : float
        Polyline length.
    cadence_hz : ndarray (n,)
        Step frequency at each step, ``1 / (t_i - t_{i-1})``.
    """

    recording: Recording
    step_times_s: np.ndarray
    stride_m: np.ndarray
    truth_t_s: np.ndarray
    truth_xy_m: np.ndarray
    heading_deg: np.ndarray
    turn_t_s: np.ndarray
    turn_delta_deg: np.ndarray
    distance_m: float
    cadence_hz: np.ndarray

    @property
    def step_count(self) -> int:
        return int(len(self.step_times_s))


# ---------------------------------------------------------------------------------------------
# helpers


def default_cadence_hz(speed_mps):
    """Default human step frequency ``1.8 Hz · (v / 1.3)^0.5``, clipped to 0.6–3.3 Hz."""
    v = np.maximum(np.asarray(speed_mps, dtype=float), 0.05)
    return np.clip(1.8 * np.sqrt(v / 1.3), 0.6, 3.3)


def cadence_for_speed(speed_mps, profile: StrideProfile | None = None):
    """Step frequency for a walking speed: the profile's curve ``v = f s`` inverted, else the default."""
    if profile is None or not profile.rows:
        if profile is not None:  # static stride only: f = v / s
            return np.clip(np.asarray(speed_mps, float) / profile.static_stride_m, 0.3, 4.5)
        return default_cadence_hz(speed_mps)
    # the exact inverse of usage mode (f · s(f) = v), so a walk made from a profile is consistent with it
    f = np.asarray(profile.cadence_for_speed(speed_mps), dtype=float)
    return np.clip(f, 0.3, 4.5)


def rotation_to_quaternion(r: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(qx, qy, qz, qw)``, ``qw ≥ 0``, of rotation matrices ``r`` (n, 3, 3)."""
    r = np.asarray(r, dtype=float)
    tr = r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2]
    q = np.empty((len(r), 4))
    # Shepperd: pick the largest of 4 candidates for numerical safety
    cand = np.stack([tr, r[:, 0, 0], r[:, 1, 1], r[:, 2, 2]], axis=1)
    k = np.argmax(cand, axis=1)
    for case in range(4):
        m = k == case
        if not m.any():
            continue
        rr = r[m]
        if case == 0:
            s = np.sqrt(1.0 + tr[m]) * 2
            q[m] = np.column_stack([(rr[:, 2, 1] - rr[:, 1, 2]) / s, (rr[:, 0, 2] - rr[:, 2, 0]) / s,
                                    (rr[:, 1, 0] - rr[:, 0, 1]) / s, 0.25 * s])
        elif case == 1:
            s = np.sqrt(1.0 + rr[:, 0, 0] - rr[:, 1, 1] - rr[:, 2, 2]) * 2
            q[m] = np.column_stack([0.25 * s, (rr[:, 0, 1] + rr[:, 1, 0]) / s, (rr[:, 0, 2] + rr[:, 2, 0]) / s,
                                    (rr[:, 2, 1] - rr[:, 1, 2]) / s])
        elif case == 2:
            s = np.sqrt(1.0 + rr[:, 1, 1] - rr[:, 0, 0] - rr[:, 2, 2]) * 2
            q[m] = np.column_stack([(rr[:, 0, 1] + rr[:, 1, 0]) / s, 0.25 * s, (rr[:, 1, 2] + rr[:, 2, 1]) / s,
                                    (rr[:, 0, 2] - rr[:, 2, 0]) / s])
        else:
            s = np.sqrt(1.0 + rr[:, 2, 2] - rr[:, 0, 0] - rr[:, 1, 1]) * 2
            q[m] = np.column_stack([(rr[:, 0, 2] + rr[:, 2, 0]) / s, (rr[:, 1, 2] + rr[:, 2, 1]) / s, 0.25 * s,
                                    (rr[:, 1, 0] - rr[:, 0, 1]) / s])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1
    return q


def _body_rate(r: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Angular velocity in the device frame from ``[ω]_× = Rᵀ dR/dt`` (central differences of the
    matrices ``r`` (n, 3, 3)); the plain reference of :meth:`_Orientation.body_rate`."""
    n = len(t)
    if n < 2:
        return np.zeros((n, 3))
    dr = np.empty_like(r)
    dr[1:-1] = (r[2:] - r[:-2]) / (t[2:] - t[:-2])[:, None, None]
    dr[0] = (r[1] - r[0]) / (t[1] - t[0])
    dr[-1] = (r[-1] - r[-2]) / (t[-1] - t[-2])
    # only the skew part of Rᵀ dR is needed: S_ik = Σ_j R_ji dR_jk
    def sk(i, k):
        return r[:, 0, i] * dr[:, 0, k] + r[:, 1, i] * dr[:, 1, k] + r[:, 2, i] * dr[:, 2, k]

    return 0.5 * np.column_stack([sk(2, 1) - sk(1, 2), sk(0, 2) - sk(2, 0), sk(1, 0) - sk(0, 1)])


def _earth_field_enu() -> np.ndarray:
    inc = math.radians(INCLINATION_DEG)
    return EARTH_FIELD_UT * np.array([0.0, math.cos(inc), -math.sin(inc)])


def _disturbances(mag_disturbance) -> list[MagDisturbance]:
    if mag_disturbance is None:
        return []
    if isinstance(mag_disturbance, MagDisturbance):
        return [mag_disturbance]
    out = []
    for d in mag_disturbance:
        if isinstance(d, MagDisturbance):
            out.append(d)
        elif isinstance(d, dict):
            out.append(MagDisturbance(float(d["x_m"]), float(d["y_m"]), float(d["radius_m"]), tuple(d["field_ut"])))
        else:
            x, y, rad, f = d
            out.append(MagDisturbance(float(x), float(y), float(rad), tuple(float(v) for v in f)))
    for d in out:
        if not d.radius_m > 0:
            raise ValueError(f"mag_disturbance radius_m = {d.radius_m!r} must be > 0")
    return out


def _sample_times(rng, t0_s, duration_s, fs_hz, jitter_s):
    n = int(math.floor(duration_s * fs_hz + 1e-9)) + 1
    t = t0_s + np.arange(n) / fs_hz
    if jitter_s > 0:
        t = t + np.clip(rng.normal(0.0, jitter_s, n), -0.33 / fs_hz, 0.33 / fs_hz)
    return t


def _check(name, value, lo, hi, lo_open=False):
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        raise ValueError(f"{name} = {value!r} is outside the allowed range {'(' if lo_open else '['}{lo}, {hi}]")


def _series(include, t, acc, gyro, mag, quat) -> dict:
    out = {}
    for name in include:
        if name == ACCELEROMETER:
            out[name] = SensorSeries(t, acc)
        elif name == GYROSCOPE:
            out[name] = SensorSeries(t, gyro)
        elif name == MAGNETOMETER:
            out[name] = SensorSeries(t, mag)
        elif name == ROTATION_VECTOR:
            out[name] = SensorSeries(t, quat)
        else:
            raise ValueError(f"include: unknown sensor {name!r}; choose from {SENSORS_ALL}")
    return out


@dataclass(frozen=True)
class _Orientation:
    """Device attitude ``R_wd = R_wb(h) R_x(θ) B``: heading ``h`` (rad, cw from north), sway ``θ`` (rad)
    about the body's right axis, fixed mounting ``B`` (device axes in the body frame)."""

    h: np.ndarray
    theta: np.ndarray
    base: np.ndarray

    def to_device(self, v_world: np.ndarray) -> np.ndarray:
        """``R_wdᵀ v`` for world vectors (n, 3)."""
        c, s = np.cos(self.h), np.sin(self.h)
        vx, vy = v_world[:, 0], v_world[:, 1]
        return self._mount(*self._unsway(c * vx - s * vy, s * vx + c * vy, np.ascontiguousarray(v_world[:, 2])))

    def body_to_device(self, v_body: np.ndarray) -> np.ndarray:
        """``(R_x(θ) B)ᵀ v`` for body-frame vectors (n, 3) (right, forward, up)."""
        return self._mount(*self._unsway(*(np.ascontiguousarray(v_body[:, k]) for k in range(3))))

    def _unsway(self, u0, u1, u2):
        ct, st = np.cos(self.theta), np.sin(self.theta)
        return u0, ct * u1 + st * u2, ct * u2 - st * u1

    def _mount(self, w0, w1, w2) -> np.ndarray:
        # Bᵀ w, column by column (faster than a (n, 3) @ (3, 3) product)
        b = self.base
        out = np.empty((len(w0), 3))
        for j in range(3):
            out[:, j] = w0 * b[0, j] + w1 * b[1, j] + w2 * b[2, j]
        return out

    def body_rate(self, t: np.ndarray) -> np.ndarray:
        """Device-frame angular velocity: ``ω_s = (θ', -h' sin θ, -h' cos θ)``, ``ω_d = Bᵀ ω_s``."""
        if len(t) < 2:
            return np.zeros((len(t), 3))
        dh = np.gradient(self.h, t)
        dth = np.gradient(self.theta, t)
        return self._mount(dth, -dh * np.sin(self.theta), -dh * np.cos(self.theta))

    def quaternion(self) -> np.ndarray:
        """``q = q_z(-h) ⊗ q_x(θ) ⊗ q_B`` as ``(qx, qy, qz, qw)``, ``qw ≥ 0``."""
        qh = np.column_stack([np.zeros_like(self.h), np.zeros_like(self.h), np.sin(-self.h / 2), np.cos(-self.h / 2)])
        qt = np.column_stack([np.sin(self.theta / 2), np.zeros_like(self.theta), np.zeros_like(self.theta),
                              np.cos(self.theta / 2)])
        qb = rotation_to_quaternion(self.base[None])[0]
        q = _qmul(_qmul(qh, qt), np.broadcast_to(qb, qh.shape))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        q[q[:, 3] < 0] *= -1
        return q

    def matrices(self) -> np.ndarray:
        """``R_wd`` (n, 3, 3) by plain matrix products (the reference of the methods above)."""
        n = len(self.h)
        c, s = np.cos(self.h), np.sin(self.h)
        rwb = np.zeros((n, 3, 3))
        rwb[:, 0, 0], rwb[:, 1, 0], rwb[:, 0, 1], rwb[:, 1, 1], rwb[:, 2, 2] = c, -s, s, c, 1.0
        ct, st = np.cos(self.theta), np.sin(self.theta)
        rx = np.zeros((n, 3, 3))
        rx[:, 0, 0], rx[:, 1, 1], rx[:, 1, 2], rx[:, 2, 1], rx[:, 2, 2] = 1.0, ct, -st, st, ct
        return np.matmul(np.matmul(rwb, rx), self.base)


def _qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product of (n, 4) quaternions stored ``(x, y, z, w)``."""
    px, py, pz, pw = p.T
    qx, qy, qz, qw = q.T
    return np.column_stack([
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
        pw * qw - px * qx - py * qy - pz * qz,
    ])


def _device_signals(rng, t, orient: _Orientation, f_body, xy, *, accel_noise_mps2, gyro_noise_rads, gyro_bias_rads,
                    mag_noise_ut, hard_iron_ut, disturbances, include):
    """Device-frame streams; ``f_body`` is the specific force in the (unswayed) body frame."""
    n = len(t)
    acc = orient.body_to_device(f_body)
    if accel_noise_mps2 > 0:
        acc = acc + rng.normal(0.0, accel_noise_mps2, (n, 3))
    gyro = mag = quat = None
    if GYROSCOPE in include:
        bias = rng.normal(0.0, gyro_bias_rads, 3) if gyro_bias_rads > 0 else np.zeros(3)
        gyro = orient.body_rate(t) + bias + (rng.normal(0.0, gyro_noise_rads, (n, 3)) if gyro_noise_rads > 0 else 0.0)
    if MAGNETOMETER in include:
        b = np.broadcast_to(_earth_field_enu(), (n, 3)).copy()
        for d in disturbances:
            w = np.exp(-(((xy[:, 0] - d.x_m) ** 2 + (xy[:, 1] - d.y_m) ** 2) / d.radius_m**2))
            b += w[:, None] * np.asarray(d.field_ut, float)[None, :]
        mag = orient.to_device(b) + np.asarray(hard_iron_ut, float)[None, :]
        if mag_noise_ut > 0:
            mag = mag + rng.normal(0.0, mag_noise_ut, (n, 3))
    if ROTATION_VECTOR in include:
        quat = orient.quaternion()
    return acc, gyro, mag, quat


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    if n <= 1:
        return x
    k = np.ones(n) / n
    xp = np.concatenate([np.full(n, x[0]), x, np.full(n, x[-1])])
    return np.convolve(xp, k, mode="same")[n:-n]


# ---------------------------------------------------------------------------------------------
# the walk


def synthesize_walk(
    waypoints_xy_m,
    speed_mps: float | Sequence[float] | Callable[[np.ndarray], np.ndarray] = 1.3,
    *,
    profile: StrideProfile | None = None,
    placement: str = "hand",
    fs_hz: float = 100.0,
    seed: int = 0,
    accel_noise_mps2: float = 0.05,
    gyro_noise_rads: float = 0.005,
    gyro_bias_rads: float = 0.002,
    mag_noise_ut: float = 0.5,
    mag_disturbance=None,
    hard_iron_ut: Sequence[float] = (0.0, 0.0, 0.0),
    jitter_s: float = 0.001,
    t0_s: float = 0.0,
    pause_s: float = 0.0,
    turn_s: float = 1.0,
    rhythm_variability: float = 0.015,
    include: Iterable[str] = SENSORS_ALL,
) -> SyntheticWalk:
    """Sensor streams of a walker following ``waypoints_xy_m`` (see the module docstring for the model).

    Parameters
    ----------
    waypoints_xy_m : array_like (k, 2)
        Polyline, metres, x east, y north (k ≥ 2, total length > 0).
    speed_mps : float, sequence of k-1 floats, or callable
        Walking speed: constant, per leg, or a function of time since the walk started (s -> m/s,
        vectorised).  0.2–4 m/s.
    profile : StrideProfile, optional
        Cadence/stride relation (``v = f s``); default ``f = 1.8 (v/1.3)^0.5`` Hz.
    placement : {"hand", "pocket", "bag", "armband", "swinging"}
    fs_hz : float
        Sample rate of all sensors (5–1000 Hz).
    seed : int
        Seed of every random draw (noise, bias, rhythm, amplitudes, jitter).
    accel_noise_mps2, gyro_noise_rads, gyro_bias_rads, mag_noise_ut : float
        White-noise standard deviations and the gyro bias σ (per axis).
    mag_disturbance : MagDisturbance, sequence of them / of ``(x_m, y_m, radius_m, (bx, by, bz))``, optional
        Local world-frame field perturbations (µT).
    hard_iron_ut : (3,)
        Constant device-frame magnetometer offset.
    jitter_s : float
        Timestamp jitter σ (clipped to a third of the sample period).
    t0_s : float
        Time of the first sample.
    pause_s : float
        Standing time before the walk starts and after it ends.
    turn_s : float
        Time the walker takes to turn at a waypoint (smoothing of the device yaw).
    rhythm_variability : float
        Relative σ of the slow step-rhythm fluctuation ``ε``.
    include : iterable of sensor names
        Which streams the recording carries.

    Returns
    -------
    SyntheticWalk
    """
    wp = np.asarray(waypoints_xy_m, dtype=float)
    if wp.ndim != 2 or wp.shape[1] != 2 or len(wp) < 2 or not np.all(np.isfinite(wp)):
        raise ValueError(f"waypoints_xy_m must be a finite (k, 2) array with k >= 2, got shape {wp.shape}")
    if placement not in PLACEMENTS:
        raise ValueError(f"placement = {placement!r}; choose from {tuple(PLACEMENTS)}")
    _check("fs_hz", fs_hz, 5.0, 1000.0)
    for name, v in (("accel_noise_mps2", accel_noise_mps2), ("gyro_noise_rads", gyro_noise_rads),
                    ("gyro_bias_rads", gyro_bias_rads), ("mag_noise_ut", mag_noise_ut), ("jitter_s", jitter_s),
                    ("pause_s", pause_s), ("rhythm_variability", rhythm_variability)):
        _check(name, v, 0.0, 1e6)
    _check("turn_s", turn_s, 0.0, 10.0)
    include = tuple(include)
    disturbances = _disturbances(mag_disturbance)
    rng = np.random.default_rng(seed)
    pl = PLACEMENTS[placement]

    seg = np.diff(wp, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    keep = seg_len > 1e-9
    if not keep.any():
        raise ValueError("waypoints_xy_m: the polyline has zero length")
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    total = float(cum[-1])
    leg_heading = np.arctan2(seg[:, 0], seg[:, 1])

    # --- arc length s(τ) on a fine grid of walking time τ ---------------------------------------
    dt_f = 1.0 / max(fs_hz, 50.0)
    if callable(speed_mps):
        # integrate until the polyline is covered
        tau_list, s_list, tau0, s0, v0 = [], [], 0.0, 0.0, None
        while True:
            tau = tau0 + np.arange(0, 20001) * dt_f
            v = np.asarray(speed_mps(tau), dtype=float) * np.ones_like(tau)
            if not np.all(np.isfinite(v)) or np.any(v < 0.2) or np.any(v > 4.0):
                raise ValueError("speed_mps(t) must return finite speeds within [0.2, 4.0] m/s")
            s = s0 + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt_f)])
            tau_list.append(tau[:-1])
            s_list.append(s[:-1])
            tau0, s0 = tau[-1], s[-1]
            if s0 >= total:
                break
        tau = np.concatenate(tau_list + [[tau0]])
        s = np.concatenate(s_list + [[s0]])
        walk_s = float(np.interp(total, s, tau))
        inside = s < total
        tau = np.concatenate([tau[inside], [walk_s]])
        s = np.concatenate([s[inside], [total]])
    else:
        sp = np.asarray(speed_mps, dtype=float).reshape(-1)
        if sp.size == 1:
            sp = np.full(len(seg_len), float(sp[0]))
        if sp.size != len(seg_len):
            raise ValueError(f"speed_mps has {sp.size} values; give one, or one per leg ({len(seg_len)})")
        if not np.all(np.isfinite(sp)) or np.any(sp < 0.2) or np.any(sp > 4.0):
            raise ValueError(f"speed_mps = {sp.tolist()!r} must lie within [0.2, 4.0] m/s")
        leg_t = np.concatenate([[0.0], np.cumsum(seg_len / sp)])
        walk_s = float(leg_t[-1])
        tau = np.arange(0.0, walk_s + dt_f, dt_f)
        s = np.interp(tau, leg_t, cum)
    s = np.minimum(s, total)
    v_f = np.gradient(s, tau)
    v_f = np.maximum(v_f, 0.2)

    # --- step phase ------------------------------------------------------------------------------
    f_nom = cadence_for_speed(v_f, profile)
    n_knots = max(4, int(walk_s / 0.5) + 2)  # a new rhythm value about every step
    eps = np.interp(tau, np.linspace(0, tau[-1], n_knots), rng.normal(0.0, rhythm_variability, n_knots))
    f_eff = f_nom * (1.0 + eps)
    cyc = np.concatenate([[0.0], np.cumsum(0.5 * (f_eff[1:] + f_eff[:-1]) * np.diff(tau))])
    cyc_end = float(np.interp(walk_s, tau, cyc))
    n_steps = max(1, int(round(cyc_end)))
    cyc *= n_steps / cyc_end
    step_tau = np.interp(np.arange(1, n_steps + 1), cyc, tau)
    step_tau[-1] = walk_s
    step_s = np.interp(step_tau, tau, s)
    step_s[-1] = total
    stride = np.diff(np.concatenate([[0.0], step_s]))

    # --- samples ---------------------------------------------------------------------------------
    duration = walk_s + 2 * pause_s
    t = _sample_times(rng, t0_s, duration, fs_hz, jitter_s)
    tw = t - t0_s - pause_s  # walking time
    # the body moves from the start of the first swing (τ = 0, envelope rising over the first
    # step) to half a step after the last heel strike (envelope falling)
    t_first = float(step_tau[0])
    f_last = float(np.interp(walk_s, tau, f_eff)) * n_steps / cyc_end
    t_stop = 0.5 / f_last
    walking = (tw > 0) & (tw < walk_s + t_stop)
    env = np.where(tw < t_first, np.sin(0.5 * math.pi * np.clip(tw / t_first, 0, 1)) ** 2, 1.0)
    env = np.where(tw > walk_s, np.cos(0.5 * math.pi * np.clip((tw - walk_s) / t_stop, 0, 1)) ** 2, env) * walking
    tw_c = np.clip(tw, 0.0, walk_s)
    s_t = np.interp(tw_c, tau, s)
    cyc_t = np.interp(tw_c, tau, cyc) + np.clip(tw - walk_s, 0.0, t_stop) * f_last
    f_t = np.interp(tw_c, tau, f_nom) * walking
    xy = np.column_stack([np.interp(s_t, cum, wp[:, 0]), np.interp(s_t, cum, wp[:, 1])])
    leg = np.clip(np.searchsorted(cum, s_t, side="right") - 1, 0, len(seg_len) - 1)
    # skip zero-length legs for the heading
    lh = leg_heading.copy()
    for i in range(len(lh)):
        if not keep[i]:
            lh[i] = lh[i - 1] if i > 0 else lh[np.argmax(keep)]
    lh_unwrapped = np.unwrap(lh)
    heading_path = lh_unwrapped[leg]
    # device yaw: the path heading smoothed over turn_s on the nominal grid t0 + k / fs, then read at
    # the jittered sample times, so the yaw is a function of time and the gyroscope below (its
    # derivative in time) integrates to it.  (Smoothed by sample index and stamped with the
    # jittered times, a 1 ms jitter at 400 Hz made a noiseless gyroscope integrate 85 deg off.)
    t_nom = t0_s + np.arange(t.size) / fs_hz
    s_nom = np.interp(np.clip(t_nom - t0_s - pause_s, 0.0, walk_s), tau, s)
    leg_nom = np.clip(np.searchsorted(cum, s_nom, side="right") - 1, 0, len(seg_len) - 1)
    yaw = np.interp(t, t_nom, _smooth(lh_unwrapped[leg_nom], int(round(turn_s * fs_hz))))

    phase = 2 * math.pi * cyc_t
    # per-step amplitude: random ±8 % and left/right asymmetry
    k_step = np.clip(np.floor(cyc_t).astype(int), 0, n_steps)
    m_step = 1.0 + 0.08 * rng.standard_normal(n_steps + 1)
    m_step *= 1.0 + pl.asymmetry * np.where(np.arange(n_steps + 1) % 2 == 0, 0.5, -0.5)
    m = m_step[k_step]
    amp = 2.4 * (f_t / 1.8) ** 2 * pl.gain * env
    wrapped = np.mod(phase + math.pi, 2 * math.pi) - math.pi
    pulse = np.exp(-((wrapped / 0.35) ** 2)) - _PULSE_MEAN
    a_up = amp * m * (np.cos(phase) + 0.25 * np.cos(2 * phase - 0.6) + 0.8 * pulse)
    # heel-strike ringing: a damped 18 Hz oscillation after each strike (broadband, above the gait band)
    since = np.mod(cyc_t, 1.0) / np.maximum(f_t, 0.3)
    w_ring, tau_ring = 2 * math.pi * 18.0, 0.025
    ring = np.exp(-since / tau_ring) * np.sin(w_ring * since)
    ring -= f_t * w_ring * tau_ring**2 / (1 + (w_ring * tau_ring) ** 2)  # its mean over a step
    a_fwd = -0.45 * amp * m * np.sin(phase - 0.3)  # leads a_up by ~73°, as real gait does
    a_up = a_up + pl.impact * amp * m * ring
    a_fwd = a_fwd + 0.5 * pl.impact * amp * m * ring
    a_right = 0.25 * amp * np.sin(phase / 2)
    theta0 = math.radians(pl.sway_deg)
    theta = theta0 * np.sin(phase / 2 + 0.5) * env
    if pl.swing_radius_m > 0:
        # a pendulum of length r about a pivot above: x = r sin θ, z = -r cos θ, so
        # a_fwd = r (θ'' cos θ - θ'^2 sin θ), a_up = r (θ'' sin θ + θ'^2 cos θ) (zero mean per stride)
        w_stride = math.pi * f_t  # d(phase/2)/dt
        th_d = theta0 * w_stride * np.cos(phase / 2 + 0.5) * env
        th_dd = -theta0 * w_stride**2 * np.sin(phase / 2 + 0.5) * env
        r_sw = pl.swing_radius_m
        a_fwd = a_fwd + r_sw * (th_dd * np.cos(theta) - th_d**2 * np.sin(theta))
        a_up = a_up + r_sw * (th_dd * np.sin(theta) + th_d**2 * np.cos(theta))
    if placement == "bag":  # damped: the bag smooths the heel strike
        a_up = _smooth(a_up, max(1, int(round(0.06 * fs_hz))))

    orient = _Orientation(yaw, theta, pl.base)
    f_body = np.column_stack([a_right, a_fwd, a_up + G_MPS2])
    acc, gyro, mag, quat = _device_signals(
        rng, t, orient, f_body, xy, accel_noise_mps2=accel_noise_mps2, gyro_noise_rads=gyro_noise_rads,
        gyro_bias_rads=gyro_bias_rads, mag_noise_ut=mag_noise_ut, hard_iron_ut=hard_iron_ut,
        disturbances=disturbances, include=include,
    )

    # --- truth -----------------------------------------------------------------------------------
    step_times = t0_s + pause_s + step_tau
    wp_tau = np.interp(cum, s, tau) if callable(speed_mps) else leg_t
    wp_t = t0_s + pause_s + wp_tau
    d = np.diff(lh_unwrapped)
    turn_delta = np.degrees(np.angle(np.exp(1j * d)))
    turn_delta = np.where(turn_delta <= -180.0, 180.0, turn_delta)
    heading_deg = np.degrees(np.mod(heading_path, 2 * math.pi))
    cad = 1.0 / np.diff(np.concatenate([[t0_s + pause_s], step_times]))
    truth = GroundTruth(waypoints_t_s=wp_t, waypoints_xy_m=wp.copy(), step_times_s=step_times, step_count=n_steps)
    rec = Recording(
        sensors=_series(include, t, acc, gyro, mag, quat),
        format="synthetic",
        source="",
        truth=truth,
        meta={"placement": placement, "fs_hz": f"{fs_hz:g}", "seed": str(seed), "generator": "pdr.synth"},
    )
    return SyntheticWalk(
        recording=rec,
        step_times_s=step_times,
        stride_m=stride,
        truth_t_s=t,
        truth_xy_m=xy,
        heading_deg=heading_deg,
        turn_t_s=wp_t[1:-1],
        turn_delta_deg=turn_delta,
        distance_m=total,
        cadence_hz=cad,
    )


# ---------------------------------------------------------------------------------------------
# non-walking


def synthesize_standing(
    duration_s: float,
    *,
    placement: str = "hand",
    heading_deg: float = 0.0,
    fs_hz: float = 100.0,
    seed: int = 0,
    accel_noise_mps2: float = 0.05,
    tremor_mps2: float = 0.03,
    gyro_noise_rads: float = 0.005,
    gyro_bias_rads: float = 0.002,
    mag_noise_ut: float = 0.5,
    jitter_s: float = 0.001,
    t0_s: float = 0.0,
    include: Iterable[str] = SENSORS_ALL,
) -> Recording:
    """A phone held still (``placement``'s mounting, facing ``heading_deg``): gravity, an 8–12 Hz
    hand tremor of ``tremor_mps2`` and a slow body sway; zero true steps."""
    _check("duration_s", duration_s, 0.0, 1e6, lo_open=True)
    _check("fs_hz", fs_hz, 5.0, 1000.0)
    if placement not in PLACEMENTS:
        raise ValueError(f"placement = {placement!r}; choose from {tuple(PLACEMENTS)}")
    include = tuple(include)
    rng = np.random.default_rng(seed)
    t = _sample_times(rng, t0_s, duration_s, fs_hz, jitter_s)
    n = len(t)
    pl = PLACEMENTS[placement]
    f_tremor = rng.uniform(8.0, 12.0)
    sway = math.radians(1.0) * np.sin(2 * math.pi * 0.2 * (t - t0_s) + rng.uniform(0, 6.3))
    orient = _Orientation(np.full(n, math.radians(heading_deg)), sway, pl.base)
    f_body = np.zeros((n, 3))
    f_body[:, 2] = G_MPS2
    f_body += tremor_mps2 * np.sin(2 * math.pi * f_tremor * (t - t0_s))[:, None] * rng.normal(0, 1, 3)[None, :]
    acc, gyro, mag, quat = _device_signals(
        rng, t, orient, f_body, np.zeros((n, 2)), accel_noise_mps2=accel_noise_mps2, gyro_noise_rads=gyro_noise_rads,
        gyro_bias_rads=gyro_bias_rads, mag_noise_ut=mag_noise_ut, hard_iron_ut=(0.0, 0.0, 0.0), disturbances=[],
        include=include,
    )
    return Recording(
        sensors=_series(include, t, acc, gyro, mag, quat),
        format="synthetic",
        truth=GroundTruth(step_times_s=np.zeros(0), step_count=0),
        meta={"placement": placement, "activity": "standing", "seed": str(seed), "generator": "pdr.synth"},
    )


def synthesize_shaking(
    duration_s: float = 30.0,
    *,
    shake_hz: float | None = None,
    displacement_m: float | None = None,
    fs_hz: float = 100.0,
    seed: int = 0,
    accel_noise_mps2: float = 0.05,
    gyro_noise_rads: float = 0.005,
    mag_noise_ut: float = 0.5,
    saturation_mps2: float = 78.5,
    jitter_s: float = 0.001,
    t0_s: float = 0.0,
    include: Iterable[str] = SENSORS_ALL,
) -> Recording:
    """A phone shaken by hand: a sinusoidal displacement of ``displacement_m`` (default drawn in
    5–10 cm) at ``shake_hz`` (default drawn in 3–6 Hz, wandering ±5 %) along a random axis, with a
    wrist rotation of ±15° in phase, clipped at the accelerometer's ``saturation_mps2`` (8 g);
    zero true steps."""
    _check("duration_s", duration_s, 0.0, 1e6, lo_open=True)
    _check("fs_hz", fs_hz, 5.0, 1000.0)
    include = tuple(include)
    rng = np.random.default_rng(seed)
    f0 = rng.uniform(3.0, 6.0) if shake_hz is None else float(shake_hz)
    d0 = rng.uniform(0.05, 0.10) if displacement_m is None else float(displacement_m)
    _check("shake_hz", f0, 0.5, 20.0)
    _check("displacement_m", d0, 0.0, 1.0, lo_open=True)
    t = _sample_times(rng, t0_s, duration_s, fs_hz, jitter_s)
    n = len(t)
    tt = t - t0_s
    knots = np.linspace(0, tt[-1] if n > 1 else 1.0, max(4, int(duration_s) + 2))
    f = f0 * (1 + np.interp(tt, knots, rng.normal(0.0, 0.05, len(knots))))
    phase = 2 * math.pi * np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(tt))])
    axis = rng.normal(0, 1, 3)
    axis /= np.linalg.norm(axis)
    a_lin = -d0 * (2 * math.pi * f) ** 2 * np.sin(phase)
    yaw0 = rng.uniform(0, 2 * math.pi)
    # the shake axis is drawn in the walker-free body frame of a phone held in front
    f_body = a_lin[:, None] * axis[None, :]
    f_body[:, 2] += G_MPS2
    orient = _Orientation(np.full(n, yaw0), math.radians(15.0) * np.sin(phase), PLACEMENTS["hand"].base)
    acc, gyro, mag, quat = _device_signals(
        rng, t, orient, f_body, np.zeros((n, 2)), accel_noise_mps2=accel_noise_mps2, gyro_noise_rads=gyro_noise_rads,
        gyro_bias_rads=0.0, mag_noise_ut=mag_noise_ut, hard_iron_ut=(0.0, 0.0, 0.0), disturbances=[], include=include,
    )
    if acc is not None:
        acc = np.clip(acc, -saturation_mps2, saturation_mps2)
    return Recording(
        sensors=_series(include, t, acc, gyro, mag, quat),
        format="synthetic",
        truth=GroundTruth(step_times_s=np.zeros(0), step_count=0),
        meta={"activity": "shaking", "shake_hz": f"{f0:.3f}", "displacement_m": f"{d0:.3f}", "seed": str(seed),
              "generator": "pdr.synth"},
    )
