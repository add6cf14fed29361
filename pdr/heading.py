"""Walking heading from a phone's inertial sensors (Section IV-C; the paper's Fig. 11 failure).

Sources, all as headings **clockwise from (magnetic) north**, radians, of a device axis
("the forward axis", device ``y`` by default: the top edge of a phone held flat in front):

* **compass** — tilt-compensated magnetometer.  Gravity ``g`` is the low-passed accelerometer
  (specific force; it points *up*), ``up = g / |g|``; east ``E = B × up`` and north
  ``N = up × E`` (both normalised) are expressed in the device frame, and the heading of the
  forward axis ``f`` is ``h = atan2(E·f, N·f)`` (Android's ``getRotationMatrix`` construction).
  Before it, the phone's own hard-iron offset ``b`` is fitted from the walk and taken off the
  readings when the walk and the gyroscope show it (``hard_iron="auto"``, :func:`hard_iron_of`,
  :mod:`pdr.magnetometer`): an uncalibrated phone's compass errs by a sinusoid of the heading.
* **rotation vector** — Android's fused orientation, a unit quaternion ``q`` device -> ENU;
  ``v = R(q) f`` and ``h = atan2(v_E, v_N)``.
* **gyroscope** — the yaw rate is the angular rate about gravity, ``ω·up`` (counter-clockwise
  about up), so ``dh/dt = −ω·up``; integrated from the first absolute heading.
* **fused** — a 2-state Kalman filter, gyroscope as the process and compass (or rotation vector)
  as the measurement, with magnetic-disturbance rejection (below).  This is the answer to the
  paper's compass errors: the gyroscope carries the heading through disturbances and turns, the
  compass removes the gyroscope's drift.  It is causal (usable live).
* **smoothed** (the default for a recording) — a zero-phase complementary smoother: the shape
  from the gyroscope, the level from the absolute heading averaged over a long window,

      h(t) = ψ(t) + ō(t),   ō(t) = line fitted to { z(τ) − ψ(τ) : |τ − t| ≤ W/2, τ usable } at t

  with ``ψ`` the integrated gyroscope yaw, ``z`` the absolute heading (rotation vector or
  compass), ``W = anchor_window_s`` (60 s); in a full, level window ``ō`` is the circular mean of
  ``z − ψ``, the line follows a gyroscope drift where the window is one-sided. Indoor compass and
  rotation-vector errors are not white: they are local field distortions lasting seconds to tens
  of seconds (walking past steel), which the forward filter follows (its time constant is a few
  seconds); the gyroscope's drift over one window is a fraction of a degree to a few degrees, and
  a centred window removes a linear drift exactly. It uses sensor data up to ``W/2`` ahead, so it
  is for recordings, not live use (no ground truth is involved). On the ILC site2/F4 walks
  (leave-one-out) it lowers the length-weighted segment heading error from 10.5° (fused) to 9.4°, and the
  part of it left after each walk's constant offset from 9.2° to 7.6°
  (``benchmarks/bench_pdr_ilc.py``); on synthetic walks with a swinging phone and only a compass,
  from ~25° to ~4° (tests/test_pipeline.py). Compass samples flagged by the field checks or by
  :func:`gyro_inconsistent` are left out of the mean, the rotation vector is used as it is, and
  outliers of either beyond ``gate_sigma × compass_sigma_deg`` are dropped in a second pass
  (:func:`smooth_heading`).

  ``slope_prior=True``: where the window is one-sided (the ends of a recording, so most of a walk
  shorter than ``W``) the line's slope is fitted to a few seconds of those correlated errors and
  tilts the whole walk.  With the option the slope — the gyroscope's bias — gets the fusion
  filter's prior ``N(0, initial_bias_sigma_deg_s²)``, weighed against absolute errors of σ
  ``compass_sigma_deg`` correlated over ``ABS_CORRELATION_S`` (:func:`smooth_heading`), so the
  walk keeps the gyroscope's shape.  Map matching turns it on (:func:`pdr.pipeline.run_pdr`): the
  particle filter learns the walk's heading offset itself and models it as a slow random walk,
  which also absorbs the residual drift of a real gyroscope bias.  On the ILC site2/F4 walks
  (leave-one-out, with the floor plan) it lowers the length-weighted segment heading error from
  7.5° to 6.8° (8 particle-filter seeds: 8.0° → 7.1° on average; ``benchmarks/bench_pdr_ilc.py``).
  It stays off for a plain dead-reckoned walk, where no filter absorbs what the prior holds back:
  a real gyroscope drift under a compass swinging at the stride frequency (tests/test_pipeline.py:
  median error 7.7° with the prior, 3.2° without, on one synthetic walk), and on ILC walk 9, whose
  rotation vector is off by 30–45° for most of the walk, the plain line's tilt lands nearer (end
  point 4.9 m off with the prior, 3.2 m without).

Kalman filter glossary (filterpy's symbols)::

    x = [h, b]      heading (rad, unwrapped) and gyroscope yaw-rate bias (rad/s)
    u               measured clockwise yaw rate integrated over one fusion step (rad)
    F = [[1, -dt],  x' = F x + [u, 0]:  h' = h + u − b·dt,  b' = b
         [0,   1]]
    Q = diag(q_h dt, q_b dt)   q_h = gyro angle random walk² (rad²/s), q_b = bias walk² (rad²/s³)
    z = compass h,  H = [1, 0],  R = compass_sigma²
    y = wrap(z − H x)          the innovation, wrapped to (−π, π]: nothing jumps at 0/360°

A compass measurement is **skipped** when the field is disturbed:

* ``| |B| − B_ref | > norm_tol · B_ref`` or ``|dip − dip_ref| > dip_tol``, with ``B_ref`` and
  ``dip_ref`` the medians over the recording (the local Earth field; a running median would
  follow a long disturbance);
* or the compass turned by more than ``consistency_tol_deg`` relative to the gyroscope within
  ``consistency_window_s`` (:func:`gyro_inconsistent`: a disturbance that keeps |B| and the dip,
  e.g. the fading edge of a steel column).

Any measurement (compass or rotation vector) is skipped when its innovation fails the gate
``y² > gate² S``.  After ``reacquire_s`` of consecutive gate rejections the next measurement is
accepted again with ``P[0,0]`` widened by ``y²`` (the filter may be the one that is wrong, e.g.
after a gyroscope saturation).

The filter runs on a decimated grid (``fusion_hz``, 10 Hz by default): the yaw rate is integrated
at the full grid rate and summed per block; compass vectors are block-averaged.  An hour is then
36,000 scalar updates, written out as plain float arithmetic (:func:`fuse_heading`);
:func:`fuse_heading_filterpy` is the same filter with ``filterpy.kalman.KalmanFilter``, kept as the
reference the tests compare against.

Placement.  The sources above give the heading of a device axis: ``forward_axis="auto"`` (the
default) keeps device ``y`` while it is within ~45° of horizontal on average, else takes the more
horizontal of ``x`` and ``z``.  For a phone held flat in front (the ILC data) device ``y`` is the
walking direction.  In a trouser pocket, a bag or on an arm band the walking direction is a
slowly varying angle ``δ`` from that axis, which :mod:`pdr.walking_direction` estimates from
the gait (the horizontal acceleration coherent with the vertical one at the step frequency, its
180° ambiguity resolved by the gait phase or by continuity with the top edge).  With
``walking_direction="auto"`` (the default) ``δ`` is added unless the phone is held flat (gravity
along device z: there the device axis is the better estimate) or ``δ`` is typically below
``min_gait_offset_deg``; ``Heading.source`` then ends in ``"+gait"`` and ``Heading.placement``
says what was detected.  The gyroscope still gives the turns: ``δ`` varies only with the way the
phone is carried.  Giving ``forward_axis`` or ``placement_offset_deg`` (the walking heading minus
the axis' heading) says the offset is known: no gait offset is added then.
Synthetic walks (``tests/test_walking_direction.py``, every placement of :mod:`pdr.synth`, with
turns, rotation vector or compass only): median walking-heading error < 3°, 90th percentile
< 5°, against ~90° (pocket, arm band) and ~30° (bag) for the device axis.
The magnetic declination is a further constant (``declination_deg``, east positive) between
magnetic north and a map's true north.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial

import numpy as np
from scipy import signal

from .errors import DataError
from .recording import GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR, Recording, SensorSeries
from .resample import resample_linear, segment_index, sensor_gaps, uniform_grid
from . import walking_direction as wd
from .walking_direction import FLAT_MIN_UP

TWO_PI = 2.0 * math.pi
AUTO_Y_MAX_UP = 0.7  # forward_axis="auto" keeps device y while |mean up·y| is below this (tilt < ~45°)
SOURCES = ("auto", "smoothed", "fused", "compass", "rotation_vector", "gyro")
ABS_CORRELATION_S = 5.0  # assumed correlation time of indoor absolute-heading errors (smoothed σ)
_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0),
         "-x": (-1.0, 0.0, 0.0), "-y": (0.0, -1.0, 0.0), "-z": (0.0, 0.0, -1.0)}


# --- circular helpers ------------------------------------------------------------------------
def wrap_pi(angle_rad):
    """Wrap to (−π, π]."""
    a = np.asarray(angle_rad, dtype=float)
    w = np.mod(a + math.pi, TWO_PI) - math.pi
    w = np.where(w == -math.pi, math.pi, w)
    return float(w) if w.ndim == 0 else w


def wrap_2pi(angle_rad):
    """Wrap to [0, 2π)."""
    w = np.mod(np.asarray(angle_rad, dtype=float), TWO_PI)
    w = np.where(w >= TWO_PI, 0.0, w)
    return float(w) if w.ndim == 0 else w


def circular_mean(angle_rad, axis=None):
    """Circular mean ``atan2(Σ sin, Σ cos)`` (radians, (−π, π])."""
    a = np.asarray(angle_rad, dtype=float)
    return np.arctan2(np.sin(a).mean(axis=axis), np.cos(a).mean(axis=axis))


def circular_std(angle_rad, axis=None):
    """Circular standard deviation ``sqrt(−2 ln R)``, ``R`` the mean resultant length (radians)."""
    a = np.asarray(angle_rad, dtype=float)
    r = np.hypot(np.sin(a).mean(axis=axis), np.cos(a).mean(axis=axis))
    return np.sqrt(-2.0 * np.log(np.clip(r, 1e-12, 1.0)))


def interp_heading(t_s, t_grid_s, heading_rad):
    """Heading at times ``t_s`` by linear interpolation of the unwrapped ``heading_rad`` (wrapped
    to [0, 2π) on return; no jump at 0/360°)."""
    return wrap_2pi(np.interp(np.asarray(t_s, float), t_grid_s, np.unwrap(np.asarray(heading_rad, float))))


# --- result ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Heading:
    """A heading time series.

    Attributes
    ----------
    t_s : ndarray (n,)
        Times, recording clock.
    heading_rad : ndarray (n,)
        Walking heading, clockwise from north, wrapped to [0, 2π).
    sigma_rad : ndarray (n,)
        1-σ uncertainty (the filter's ``sqrt(P[0,0])`` for ``fused``; for ``smoothed`` the window's
        spread of ``z − ψ`` over √(usable seconds / ``ABS_CORRELATION_S``); the assumed sensor σ
        otherwise).
    source : str
        ``"smoothed"``, ``"fused"``, ``"compass"``, ``"rotation_vector"`` or ``"gyro"``, with
        ``"+gait"`` appended when the walking direction was taken from the gait
        (:mod:`pdr.walking_direction`) rather than the device axis.
    disturbed : ndarray of bool (n,) or None
        Samples where the magnetic field was flagged as disturbed.
    accepted : ndarray of bool (n,) or None
        Samples where the fusion used the measurement.
    placement : str or None
        How the phone was carried (:func:`pdr.walking_direction.classify_placement`), when it was
        looked at.
    walking_offset_rad : ndarray (n,) or None
        The walking direction minus the forward axis' heading that was added (source
        ``"…+gait"``), else ``None``.
    hard_iron : pdr.magnetometer.HardIron or None
        The magnetometer's hard-iron fit (``accepted``: its offset was removed before the compass
        and the field checks), when the recording has a magnetometer and it was looked at.
    """

    t_s: np.ndarray
    heading_rad: np.ndarray
    sigma_rad: np.ndarray
    source: str
    disturbed: np.ndarray | None = None
    accepted: np.ndarray | None = None
    placement: str | None = None
    walking_offset_rad: np.ndarray | None = None
    hard_iron: object | None = None

    @property
    def heading_deg(self) -> np.ndarray:
        return np.degrees(self.heading_rad)

    def at(self, t_s) -> np.ndarray:
        """Heading (rad, [0, 2π)) at times ``t_s``, interpolated without a jump at 0/360°."""
        return interp_heading(t_s, self.t_s, self.heading_rad)

    def sigma_at(self, t_s) -> np.ndarray:
        return np.interp(np.asarray(t_s, float), self.t_s, self.sigma_rad)


@dataclass(frozen=True)
class FusionParams:
    """Settings of the heading Kalman filter (all with units; ``None`` disables a check).

    Attributes
    ----------
    compass_sigma_deg : float
        Measurement σ of one fused-rate compass heading (sway, residual tilt, local fields), degrees.
    gyro_arw_deg_per_sqrt_s : float
        Process noise on the heading, degrees/√s (gyroscope angle random walk + model error).
    bias_walk_deg_per_s_sqrt_s : float
        Random walk of the gyroscope bias, (degrees/s)/√s.
    initial_bias_sigma_deg_s : float
        Prior σ of the gyroscope bias, degrees/s (the filter's initial bias state; also the prior
        of the ``smoothed`` source's slope with ``slope_prior``, :func:`smooth_heading`).
    norm_tol : float or None
        Relative tolerance of |B| about its median before the compass is ignored.
    dip_tol_deg : float or None
        Tolerance of the dip (inclination) angle about its median, degrees.
    gate_sigma : float or None
        Innovation gate in σ of the innovation.
    reacquire_s : float
        After this long rejecting by the gate, accept the next undisturbed measurement.
    consistency_tol_deg : float or None
        Skip compass measurements that turned by more than this relative to the gyroscope
        within ``consistency_window_s`` (see :func:`gyro_inconsistent`).
    consistency_window_s : float
    """

    compass_sigma_deg: float = 12.0
    gyro_arw_deg_per_sqrt_s: float = 2.0
    bias_walk_deg_per_s_sqrt_s: float = 0.01
    initial_bias_sigma_deg_s: float = 0.5
    norm_tol: float | None = 0.25
    dip_tol_deg: float | None = 12.0
    gate_sigma: float | None = 3.0
    reacquire_s: float = 5.0
    consistency_tol_deg: float | None = 15.0
    consistency_window_s: float = 2.0

    def __post_init__(self):
        for name in ("compass_sigma_deg", "gyro_arw_deg_per_sqrt_s", "bias_walk_deg_per_s_sqrt_s",
                     "initial_bias_sigma_deg_s", "reacquire_s", "consistency_window_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        for name in ("norm_tol", "dip_tol_deg", "gate_sigma", "consistency_tol_deg"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be None or a finite number > 0, got {v!r}")


# --- per-source pure functions ---------------------------------------------------------------
def gravity_up(t_s: np.ndarray, accel_mps2: np.ndarray, cutoff_hz: float = 0.5) -> np.ndarray:
    """Unit "up" vector in the device frame: the accelerometer low-passed (2nd-order Butterworth,
    zero phase) at ``cutoff_hz`` and normalised.  ``t_s`` must be a uniform grid."""
    t_s = np.asarray(t_s, float)
    a = np.asarray(accel_mps2, float)
    if len(t_s) < 2:
        g = a
    else:
        fs = (len(t_s) - 1) / (t_s[-1] - t_s[0])
        if not 0 < cutoff_hz < fs / 2:
            raise ValueError(f"cutoff_hz must be in (0, {fs / 2:g}) for this {fs:g} Hz grid, got {cutoff_hz!r}")
        sos = signal.butter(2, cutoff_hz, fs=fs, output="sos")
        g = signal.sosfiltfilt(sos, a, axis=0) if len(t_s) > 15 else np.repeat(a.mean(0, keepdims=True), len(a), 0)
    n = np.linalg.norm(g, axis=1, keepdims=True)
    return g / np.where(n > 0, n, 1.0)


def quat_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p ⊗ q`` of (…, 4) quaternions stored ``(x, y, z, w)``."""
    px, py, pz, pw = np.moveaxis(np.asarray(p, float), -1, 0)
    qx, qy, qz, qw = np.moveaxis(np.asarray(q, float), -1, 0)
    return np.stack([pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx,
                     pw * qz + px * qy - py * qx + pz * qw,
                     pw * qw - px * qx - py * qy - pz * qz], axis=-1)


def quat_prefix_product(q: np.ndarray) -> np.ndarray:
    """``Q_k = q_0 ⊗ q_1 ⊗ … ⊗ q_k`` for (n, 4) unit quaternions, by a Hillis–Steele scan
    (⌈log₂ n⌉ vectorised passes, renormalised after each)."""
    out = np.array(q, float, copy=True)
    s = 1
    while s < len(out):
        out[s:] = quat_multiply(out[:-s], out[s:])
        out /= np.linalg.norm(out, axis=1, keepdims=True)
        s *= 2
    return out


def quat_prefix_product_reference(q) -> np.ndarray:
    """Plain-loop reference of :func:`quat_prefix_product`."""
    q = np.asarray(q, float)
    out = np.empty_like(q)
    acc = np.array([0.0, 0.0, 0.0, 1.0])
    for k in range(len(q)):
        acc = quat_multiply(acc, q[k])
        out[k] = acc
    return out


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R(q) v`` row by row (q (n, 4) unit, xyzw; v (n, 3))."""
    qv, w = q[:, :3], q[:, 3:4]
    t = 2.0 * np.cross(qv, v)
    return v + w * t + np.cross(qv, t)


def gravity_up_gyro(t_s: np.ndarray, accel_mps2: np.ndarray, gyro_rad_s: np.ndarray,
                    cutoff_hz: float = 0.5) -> np.ndarray:
    """Unit "up" in the device frame that follows a swinging or turning phone: the accelerometer
    low-passed in a gyroscope-stabilised frame.

    With ``Q_k = q_1 ⊗ … ⊗ q_k``, ``q_k = exp(½ ω̄_k Δt)`` (``ω̄_k`` the mean rate over the
    sample interval), ``R(Q_k)`` maps device-frame vectors at sample ``k`` to the device frame
    at the first sample, a frame fixed in the world.  There gravity is constant, so
    ``up_k = R(Q_k)ᵀ LP{R(Q_k) a_k} / |…|`` (``LP`` the zero-phase Butterworth of
    :func:`gravity_up`).  Gyroscope drift only needs to be small over the low-pass' time
    constant (~1/cutoff_hz), not over the recording.  A plain low-pass (:func:`gravity_up`)
    lags a phone swinging ±35° at the stride frequency by tens of degrees, which wrecks the
    tilt compensation of the compass.  ``t_s`` must be a uniform grid.
    """
    t_s = np.asarray(t_s, float)
    a = np.asarray(accel_mps2, float)
    w = np.asarray(gyro_rad_s, float)
    if len(t_s) < 16:
        return gravity_up(t_s, a, cutoff_hz)
    dt = (t_s[-1] - t_s[0]) / (len(t_s) - 1)
    rot = np.vstack([np.zeros((1, 3)), 0.5 * (w[1:] + w[:-1]) * dt])  # rotation vector per interval
    ang = np.linalg.norm(rot, axis=1, keepdims=True)
    axis = rot / np.where(ang > 0, ang, 1.0)
    q = quat_prefix_product(np.hstack([axis * np.sin(0.5 * ang), np.cos(0.5 * ang)]))
    g0 = gravity_up(t_s, quat_rotate(q, a), cutoff_hz)  # low-passed, normalised, in the first frame
    qc = q * np.array([-1.0, -1.0, -1.0, 1.0])
    up = quat_rotate(qc, g0)
    return up / np.linalg.norm(up, axis=1, keepdims=True)


def compass_heading(up: np.ndarray, mag_ut: np.ndarray, forward=(0.0, 1.0, 0.0)) -> np.ndarray:
    """Tilt-compensated compass heading of the device axis ``forward`` (rad, clockwise from
    magnetic north, [0, 2π)).  ``E = B × up``, ``N = up × E``, ``h = atan2(E·f, N·f)``."""
    up = np.asarray(up, float)
    b = np.asarray(mag_ut, float)
    f = np.asarray(forward, float)
    east = np.cross(b, up)
    east /= np.maximum(np.linalg.norm(east, axis=-1, keepdims=True), 1e-12)
    north = np.cross(up, east)
    return wrap_2pi(np.arctan2(east @ f, north @ f))


def magnetic_norm_dip(up: np.ndarray, mag_ut: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """|B| (µT) and dip angle (rad, positive when B points below the horizon)."""
    b = np.asarray(mag_ut, float)
    vert = np.einsum("ij,ij->i", b, up)
    horiz = np.linalg.norm(b - vert[:, None] * up, axis=1)
    return np.linalg.norm(b, axis=1), np.arctan2(-vert, horiz)


def rotation_vector_heading(quat_xyzw: np.ndarray, forward=(0.0, 1.0, 0.0)) -> np.ndarray:
    """Heading (rad, [0, 2π)) of device axis ``forward`` under the quaternion device -> ENU."""
    q = np.asarray(quat_xyzw, float)
    q = q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-12)
    qv, w = q[:, :3], q[:, 3:4]
    f = np.broadcast_to(np.asarray(forward, float), qv.shape)
    t = 2.0 * np.cross(qv, f)
    v = f + w * t + np.cross(qv, t)  # v = R(q) f
    return wrap_2pi(np.arctan2(v[:, 0], v[:, 1]))


def rotation_vector_up(quat_xyzw: np.ndarray) -> np.ndarray:
    """ENU up (0, 0, 1) expressed in the device frame: ``R(q)ᵀ e_z``."""
    q = np.asarray(quat_xyzw, float)
    q = q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-12)
    x, y, z, w = q.T
    return np.column_stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])


def gyro_yaw_rate(up: np.ndarray, gyro_rad_s: np.ndarray) -> np.ndarray:
    """Clockwise yaw rate (rad/s): ``−ω·up``."""
    return -np.einsum("ij,ij->i", np.asarray(gyro_rad_s, float), np.asarray(up, float))


# --- fusion ----------------------------------------------------------------------------------
def gyro_inconsistent(z_rad: np.ndarray, gyro_cum_rad: np.ndarray, fs_hz: float, tol_deg: float = 15.0,
                      window_s: float = 2.0) -> np.ndarray:
    """Samples where the compass turned differently from the gyroscope (a field disturbance that
    keeps |B| and the dip, e.g. the fading edge of a steel column).

    ``d = unwrap(z − ψ_gyro)`` is constant up to the slow gyro drift while the field is clean; it
    is smoothed over ``window_s / 2`` and a sample is flagged when ``d`` changed by more than
    ``tol_deg`` over the ``window_s`` before or after it (flags are then widened by ``window_s / 2``
    on each side to cover the ramps).  NaN measurements are never flagged.
    """
    z = np.asarray(z_rad, float)
    n = z.size
    ok = np.isfinite(z)
    out = np.zeros(n, bool)
    if ok.sum() < 3:
        return out
    idx = np.flatnonzero(ok)
    d = np.unwrap(z[idx] - gyro_cum_rad[idx])
    d = np.interp(np.arange(n), idx, d)
    m = max(1, int(round(0.5 * window_s * fs_hz)))
    ker = np.ones(m) / m
    pad = np.pad(d, (m // 2, m - 1 - m // 2), mode="edge")
    ds = np.convolve(pad, ker, mode="valid")
    w = max(1, int(round(window_s * fs_hz)))
    tol = math.radians(tol_deg)
    back = np.zeros(n, bool)
    back[w:] = np.abs(ds[w:] - ds[:-w]) > tol
    fwd = np.zeros(n, bool)
    fwd[:-w] = back[w:]
    flag = back | fwd
    if flag.any():
        c = np.convolve(flag.astype(float), np.ones(2 * m + 1), mode="same") > 0
        flag = c
    return flag & ok


def _prep(params: FusionParams, dt: float):
    qh = math.radians(params.gyro_arw_deg_per_sqrt_s) ** 2 * dt
    qb = math.radians(params.bias_walk_deg_per_s_sqrt_s) ** 2 * dt
    r = math.radians(params.compass_sigma_deg) ** 2
    pb0 = math.radians(params.initial_bias_sigma_deg_s) ** 2
    return qh, qb, r, pb0


def fuse_heading(dt_s: float, dpsi_rad: np.ndarray, z_rad: np.ndarray, usable: np.ndarray,
                 params: FusionParams | None = None, h0_rad: float | None = None,
                 h0_sigma_rad: float = math.pi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gyro + compass Kalman filter on a uniform grid, scalar equations (fast path).

    Parameters
    ----------
    dt_s : float
        Grid step.
    dpsi_rad : ndarray (n,)
        Measured clockwise yaw increment over the step *ending* at sample k (``dpsi[0]`` unused).
    z_rad : ndarray (n,)
        Absolute heading measurement at k (NaN where absent).
    usable : ndarray of bool (n,)
        False where the field is disturbed (measurement skipped).
    params : FusionParams
    h0_rad, h0_sigma_rad : float
        Prior heading and its σ; default the first usable measurement with σ = π.

    Returns
    -------
    heading_rad (n,) unwrapped, sigma_rad (n,), accepted (n,) bool.
    """
    p = params or FusionParams()
    qh, qb, r, pb0 = _prep(p, dt_s)
    n = len(dpsi_rad)
    out_h = np.empty(n)
    out_s = np.empty(n)
    acc = np.zeros(n, dtype=bool)
    zs = np.asarray(z_rad, float).tolist()
    ok = (np.asarray(usable, bool) & np.isfinite(z_rad)).tolist()
    du = np.asarray(dpsi_rad, float).tolist()
    if h0_rad is None:
        first = next((zs[k] for k in range(n) if ok[k]), 0.0)
        h0_rad = first
    h, b = float(h0_rad), 0.0
    p00, p01, p11 = float(h0_sigma_rad) ** 2, 0.0, pb0
    gate2 = None if p.gate_sigma is None else p.gate_sigma ** 2
    reacq = int(round(p.reacquire_s / dt_s))
    rejected = 0
    pi, tau = math.pi, TWO_PI
    for k in range(n):
        if k:
            # x = F x + u ;  P = F P F' + Q
            h = h + du[k] - b * dt_s
            p00 = p00 - dt_s * 2.0 * p01 + dt_s * dt_s * p11 + qh
            p01 = p01 - dt_s * p11
            p11 = p11 + qb
        if ok[k]:
            y = (zs[k] - h + pi) % tau - pi  # y = wrap(z - Hx)
            s = p00 + r  # S = HPH' + R
            if gate2 is not None and y * y > gate2 * s and rejected < reacq:
                rejected += 1
            else:
                if gate2 is not None and y * y > gate2 * s:  # reacquire: widen P to cover the innovation
                    p00 += y * y
                    s = p00 + r
                rejected = 0
                k0, k1 = p00 / s, p01 / s  # K = PH'S^-1
                h += k0 * y
                b += k1 * y
                # P = (I - KH) P
                p11 = p11 - k1 * p01
                p01 = (1.0 - k0) * p01
                p00 = (1.0 - k0) * p00
                acc[k] = True
        out_h[k] = h
        out_s[k] = p00
    return out_h, np.sqrt(out_s), acc


def fuse_heading_filterpy(dt_s: float, dpsi_rad: np.ndarray, z_rad: np.ndarray, usable: np.ndarray,
                          params: FusionParams | None = None, h0_rad: float | None = None,
                          h0_sigma_rad: float = math.pi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference implementation of :func:`fuse_heading` with ``filterpy.kalman.KalmanFilter``."""
    from filterpy.kalman import KalmanFilter

    p = params or FusionParams()
    qh, qb, r, pb0 = _prep(p, dt_s)
    n = len(dpsi_rad)
    ok = np.asarray(usable, bool) & np.isfinite(z_rad)
    if h0_rad is None:
        idx = np.flatnonzero(ok)
        h0_rad = float(z_rad[idx[0]]) if len(idx) else 0.0
    kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
    kf.x = np.array([[h0_rad], [0.0]])
    kf.P = np.diag([h0_sigma_rad ** 2, pb0])
    kf.F = np.array([[1.0, -dt_s], [0.0, 1.0]])
    kf.B = np.array([[1.0], [0.0]])
    kf.Q = np.diag([qh, qb])
    kf.H = np.array([[1.0, 0.0]])
    kf.R = np.array([[r]])
    reacq = int(round(p.reacquire_s / dt_s))
    rejected = 0
    out_h, out_s, acc = np.empty(n), np.empty(n), np.zeros(n, bool)
    for k in range(n):
        if k:
            kf.predict(u=np.array([[dpsi_rad[k]]]))
        if ok[k]:
            y = wrap_pi(z_rad[k] - kf.x[0, 0])
            s = kf.P[0, 0] + r
            if p.gate_sigma is not None and y * y > p.gate_sigma ** 2 * s and rejected < reacq:
                rejected += 1
            else:
                if p.gate_sigma is not None and y * y > p.gate_sigma ** 2 * s:
                    kf.P[0, 0] += y * y
                rejected = 0
                # feed a z whose innovation is the wrapped one
                kf.update(np.array([[kf.x[0, 0] + y]]))
                acc[k] = True
        out_h[k] = kf.x[0, 0]
        out_s[k] = kf.P[0, 0]
    return out_h, np.sqrt(out_s), acc


# --- complementary smoother -----------------------------------------------------------------
def circular_moving_mean(angle_rad: np.ndarray, weight: np.ndarray, half_window: int
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Weighted circular mean over the centred window ``[k − half_window, k + half_window]``
    (clipped at the ends), by cumulative sums.

    Returns ``(mean_rad, resultant_rad)``: ``atan2(Σ w sin a, Σ w cos a)`` (NaN where the window
    holds no weight) and the mean resultant length ``R = |Σ w e^{ia}| / Σ w`` (0 there).
    NaN angles count with weight 0.
    """
    a = np.asarray(angle_rad, float)
    w = np.where(np.isfinite(a), np.asarray(weight, float), 0.0)
    a = np.where(np.isfinite(a), a, 0.0)
    n = a.size
    if not (isinstance(half_window, (int, np.integer)) and half_window >= 0):
        raise ValueError(f"half_window must be an integer >= 0, got {half_window!r}")
    cs = np.concatenate([[0.0], np.cumsum(w * np.sin(a))])
    cc = np.concatenate([[0.0], np.cumsum(w * np.cos(a))])
    cw = np.concatenate([[0.0], np.cumsum(w)])
    k = np.arange(n)
    lo, hi = np.maximum(k - half_window, 0), np.minimum(k + half_window + 1, n)
    ss, sc, sw = cs[hi] - cs[lo], cc[hi] - cc[lo], cw[hi] - cw[lo]
    has = sw > 0
    mean = np.where(has, np.arctan2(ss, sc), np.nan)
    res = np.where(has, np.hypot(ss, sc) / np.where(has, sw, 1.0), 0.0)
    return mean, np.clip(res, 0.0, 1.0)


def circular_moving_mean_reference(angle_rad, weight, half_window: int) -> tuple[np.ndarray, np.ndarray]:
    """Plain-loop reference of :func:`circular_moving_mean`."""
    a = np.asarray(angle_rad, float)
    w = np.asarray(weight, float)
    n = a.size
    mean, res = np.full(n, np.nan), np.zeros(n)
    for k in range(n):
        ss = sc = sw = 0.0
        for j in range(max(0, k - half_window), min(n, k + half_window + 1)):
            if math.isfinite(a[j]) and w[j] != 0:
                ss += w[j] * math.sin(a[j])
                sc += w[j] * math.cos(a[j])
                sw += w[j]
        if sw > 0:
            mean[k] = math.atan2(ss, sc)
            res[k] = min(1.0, math.hypot(ss, sc) / sw)
    return mean, res


def moving_linear_fit(y: np.ndarray, weight: np.ndarray, half_window: int, slope_penalty: float = 0.0
                      ) -> np.ndarray:
    """Weighted least-squares line through ``(j, y_j)`` over the centred window
    ``[k − half_window, k + half_window]`` (clipped at the ends), evaluated at ``k``, by cumulative
    sums.  With indices taken relative to ``k`` (so the sums stay small), ``S_p = Σ w j^p`` and
    ``Y_p = Σ w j^p y_j``, the line ``a + b j`` minimises

        Σ w_j (y_j − a − b j)² + λ b²,      λ = ``slope_penalty`` (≥ 0, per index²)

    (a ridge on the slope: the Gaussian prior ``b ~ N(0, σ²/λ)`` for measurements of variance
    ``σ²/w``), so ``b = (S_0 Y_1 − S_1 Y_0) / (S_0 (S_2 + λ) − S_1²)``, ``a = (Y_0 − b S_1) / S_0``
    and the value at ``k`` is ``a``.  λ = 0 is the plain fit; there a window whose samples span
    too little (``S_0 S_2 − S_1² ≤ 1e-9 S_0²``) gives the weighted mean.  A large λ tends to the
    weighted moving mean.  A window without weight gives NaN.

    Raises
    ------
    ValueError
        When ``slope_penalty`` is negative or not finite.
    """
    if not (isinstance(slope_penalty, (int, float, np.integer, np.floating)) and math.isfinite(slope_penalty)
            and slope_penalty >= 0):
        raise ValueError(f"slope_penalty must be a finite number >= 0, got {slope_penalty!r}")
    yv = np.asarray(y, float)
    w = np.where(np.isfinite(yv), np.asarray(weight, float), 0.0)
    yv = np.where(np.isfinite(yv), yv, 0.0)
    n = yv.size
    j = np.arange(n, dtype=float)
    c = [np.concatenate([[0.0], np.cumsum(v)]) for v in (w, w * j, w * j * j, w * yv, w * j * yv)]
    k = np.arange(n)
    lo, hi = np.maximum(k - half_window, 0), np.minimum(k + half_window + 1, n)
    s0, s1, s2, y0, y1 = (ci[hi] - ci[lo] for ci in c)
    # shift the origin to k:  S1' = S1 − k S0,  S2' = S2 − 2k S1 + k² S0,  Y1' = Y1 − k Y0
    s2 = s2 - 2 * k * s1 + k * k * s0
    s1 = s1 - k * s0
    y1 = y1 - k * y0
    det = s0 * (s2 + slope_penalty) - s1 * s1
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = y0 / s0
        b = (s0 * y1 - s1 * y0) / det
        a = (y0 - b * s1) / s0
    # without a penalty a degenerate window (one sample, or all at one index) gives its mean
    out = a if slope_penalty > 0 else np.where(det > 1e-9 * s0 * s0, a, mean)
    return np.where(s0 > 0, out, np.nan)


def moving_linear_fit_reference(y, weight, half_window: int, slope_penalty: float = 0.0) -> np.ndarray:
    """Plain-loop reference of :func:`moving_linear_fit` (``numpy.polyfit`` per window; with a
    slope penalty the 2×2 normal equations ``[[S_0, S_1], [S_1, S_2 + λ]] (a, b) = (Y_0, Y_1)``
    solved per window)."""
    yv = np.asarray(y, float)
    w = np.asarray(weight, float)
    n = yv.size
    out = np.full(n, np.nan)
    for k in range(n):
        idx = [j for j in range(max(0, k - half_window), min(n, k + half_window + 1))
               if math.isfinite(yv[j]) and w[j] > 0]
        if not idx:
            continue
        jj = np.array(idx, float) - k
        ww, yy = w[idx], yv[idx]
        s0, s1, s2 = ww.sum(), (ww * jj).sum(), (ww * jj * jj).sum()
        if slope_penalty > 0:
            a_b = np.linalg.solve([[s0, s1], [s1, s2 + slope_penalty]], [(ww * yy).sum(), (ww * jj * yy).sum()])
            out[k] = a_b[0]
        elif s0 * s2 - s1 * s1 > 1e-9 * s0 * s0:
            out[k] = np.polyfit(jj, yy, 1, w=np.sqrt(ww))[1]
        else:
            out[k] = (ww * yy).sum() / s0
    return out


def smooth_heading(psi_rad: np.ndarray, z_rad: np.ndarray, usable: np.ndarray, fs_hz: float,
                   window_s: float = 60.0, gate_rad: float | None = math.radians(36.0), passes: int = 2, *,
                   bias_sigma_rad_s: float | None = None, abs_sigma_rad: float = math.radians(12.0),
                   abs_correlation_s: float = ABS_CORRELATION_S) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Complementary smoother ``h = ψ + ō`` (module notes, source ``smoothed``).

    ``ō`` is found in two passes over ``d = z − ψ``: the circular moving mean ``m``
    (:func:`circular_moving_mean`, no wrap-around problem) makes ``d`` continuous,
    ``d_c = m + wrap(d − m)``; then ``ō`` is the moving straight-line fit of ``d_c``
    (:func:`moving_linear_fit`), so that a gyroscope drift (a ramp in ``d``) is followed also where
    the window is one-sided (the ends of the recording, gaps in the usable measurements).
    Outliers the field checks missed (a disturbance that keeps |B| for a moment) are then
    dropped like the filter's innovation gate does: a measurement with
    ``|wrap(d − ō)| > gate_rad`` leaves the mean and the fit is repeated (``passes`` fits in all).

    The slope of the line is the gyroscope's yaw-rate bias ``b`` (rad/s).  With
    ``bias_sigma_rad_s = σ_b`` it gets the prior ``b ~ N(0, σ_b²)`` (the line is then the
    maximum a posteriori one): the absolute errors (σ_z) are correlated over
    τ_c = ``abs_correlation_s``, so ``N`` samples at ``fs_hz`` weigh like ``N / (2 τ_c f_s)``
    independent ones, each of variance ``σ_z² · 2 τ_c f_s``; with the slope per sample
    ``β = b / f_s`` the fit minimises ``Σ (d_j − a − β j)² + λ β²`` with

        λ = 2 σ_z² τ_c f_s³ / σ_b²

    (:func:`moving_linear_fit`'s ``slope_penalty``; σ_z = ``abs_sigma_rad``).  A centred full
    window is unaffected (its level does not depend on the slope); where the window is one-sided
    — the ends of the recording, and so most of a walk shorter than ``W`` — a slope fitted to
    seconds of correlated compass or rotation-vector errors would tilt the whole walk, and the
    prior keeps it to what a gyroscope bias can be.  ``bias_sigma_rad_s=None``: no prior (the
    plain line).

    Parameters
    ----------
    psi_rad : ndarray (n,)
        Integrated clockwise gyroscope yaw (unwrapped, any origin), on a uniform ``fs_hz`` grid.
    z_rad : ndarray (n,)
        Absolute heading measurements (NaN where absent).
    usable : ndarray of bool (n,)
        Measurements allowed into the mean.  If none is usable, all finite ones are used.
    fs_hz : float
    window_s : float
        Window ``W`` (centred, clipped at the recording's ends).
    gate_rad : float or None
        Outlier gate on ``|wrap(d − ō)|`` (default 36° = 3 × the compass σ of :class:`FusionParams`);
        ``None`` keeps every usable measurement.
    passes : int
        Number of fits (1 = no outlier pass).
    bias_sigma_rad_s : float or None
        σ_b, the prior σ of the gyroscope's yaw-rate bias (the line's slope), rad/s, > 0;
        ``None`` fits the slope without a prior.
    abs_sigma_rad : float
        σ_z, the σ of one absolute heading measurement, rad, > 0 (used with ``bias_sigma_rad_s``).
    abs_correlation_s : float
        τ_c, the correlation time of the absolute heading's errors, s, > 0 (used with
        ``bias_sigma_rad_s``).

    Returns
    -------
    heading_rad (n,), unwrapped; sigma_rad (n,): the window's circular spread of ``z − ψ`` divided
    by ``sqrt(max(1, W_k / ABS_CORRELATION_S))`` with ``W_k`` the usable time in the window;
    used (n,) bool: the measurements in the final fit.
    """
    if not (math.isfinite(window_s) and window_s > 0):
        raise ValueError(f"window_s must be > 0 s, got {window_s!r}")
    if gate_rad is not None and not (math.isfinite(gate_rad) and gate_rad > 0):
        raise ValueError(f"gate_rad must be None or > 0, got {gate_rad!r}")
    if not (isinstance(passes, int) and 1 <= passes <= 10):
        raise ValueError(f"passes must be an integer in [1, 10], got {passes!r}")
    for name, v in (("bias_sigma_rad_s", bias_sigma_rad_s), ("abs_sigma_rad", abs_sigma_rad),
                    ("abs_correlation_s", abs_correlation_s)):
        if v is None and name == "bias_sigma_rad_s":
            continue
        if not (isinstance(v, (int, float, np.integer, np.floating)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0{' or None' if name == 'bias_sigma_rad_s' else ''}, "
                             f"got {v!r}")
    # λ = 2 σ_z² τ_c f_s³ / σ_b²  (docstring); 0 = the plain line
    penalty = 0.0 if bias_sigma_rad_s is None else \
        2.0 * abs_sigma_rad ** 2 * abs_correlation_s * fs_hz ** 3 / bias_sigma_rad_s ** 2
    psi = np.asarray(psi_rad, float)
    z = np.asarray(z_rad, float)
    ok = np.asarray(usable, bool) & np.isfinite(z)
    if not ok.any():
        ok = np.isfinite(z)
    if not ok.any():
        raise ValueError("smooth_heading needs at least one finite absolute heading")
    d = z - psi
    half = max(0, int(round(0.5 * window_s * fs_hz)))
    k = np.arange(psi.size)
    for it in range(passes):
        w = ok.astype(float)
        mean, res = circular_moving_mean(d, w, half)
        good = np.isfinite(mean)
        # windows without a usable measurement take the unwrapped offset of the nearest ones
        m = np.interp(k, k[good], np.unwrap(mean[good]))
        # d without 2π jumps: the continuous m plus the wrapped residual; then the local line
        off = moving_linear_fit(m + wrap_pi(np.where(ok, d - m, np.nan)), w, half, penalty)
        off = np.interp(k, k[good], off[good])
        if gate_rad is None or it == passes - 1:
            break
        keep = ok & (np.abs(wrap_pi(np.where(ok, d - off, 0.0))) <= gate_rad)
        if not keep.any() or keep.sum() == ok.sum():
            break
        ok = keep
    c = np.concatenate([[0.0], np.cumsum(ok)])
    cnt = (c[np.minimum(k + half + 1, k.size)] - c[np.maximum(k - half, 0)]) / fs_hz  # usable seconds
    spread = np.sqrt(-2.0 * np.log(np.clip(np.interp(k, k[good], res[good]), 1e-12, 1.0)))
    sigma = spread / np.sqrt(np.maximum(1.0, cnt / ABS_CORRELATION_S))
    return psi + off, sigma, ok


# --- composition over a recording ------------------------------------------------------------
HEADING_NEEDS = {  # what each heading source reads (estimate_heading's check, said in its error)
    "fused": "a gyroscope and a magnetometer or rotation vector", "smoothed": "a gyroscope and a magnetometer or rotation vector",
    "compass": "a magnetometer (and an accelerometer with gravity)", "rotation_vector": "a rotation vector",
    "gyro": "a gyroscope (and an accelerometer with gravity or a rotation vector)", "auto": "a gyroscope, magnetometer or rotation vector",
}
GYRO_GAP_S = 0.3  # a gyroscope gap longer than this breaks the integrated yaw (smooth_by_segment)
STILL_WINDOW_S = 1.0  # still_yaw_bias: windows this long ...
STILL_ACC_STD_MPS2 = 0.2  # ... whose |a| varies less than this (a walk: 1-3 m/s²) ...
STILL_MAX_RATE_RAD_S = 0.1  # ... and whose yaw rate stays below this are still
STILL_MIN_S = 1.5  # a still period shorter than this gives no bias


def bridge_disturbed(z_rad: np.ndarray, disturbed: np.ndarray, max_share: float = 0.5) -> np.ndarray:
    """The compass heading with its disturbed samples (the field checks' flags: steel, wiring,
    a fridge) replaced by the heading interpolated between the undisturbed ones either side
    (unwrapped, then wrapped back).  For the compass alone: with a gyroscope the smoother or the
    filter bridges them.  Unchanged when more than ``max_share`` is disturbed (then the flags say
    more about the field's checks than about the walk).  Near steel a synthetic compass-only walk
    had 8 false turns per 120 m without it."""
    z = np.asarray(z_rad, float)
    bad = np.asarray(disturbed, bool) | ~np.isfinite(z)
    good = ~bad
    if not bad.any() or good.sum() < 2 or bad.mean() > max_share:
        return z
    k = np.arange(z.size)
    out = z.copy()
    out[bad] = wrap_pi(np.interp(k[bad], k[good], np.unwrap(z[good])))
    return out


def still_periods(t_s: np.ndarray, accel_mps2: np.ndarray, yaw_rate_rad_s: np.ndarray, fs_hz: float) -> np.ndarray:
    """Still periods of a uniform grid: ``(k, 2)`` index ranges ``[i, j)`` at least
    :data:`STILL_MIN_S` long where the moving standard deviation of ``|a|`` over
    :data:`STILL_WINDOW_S` stays below :data:`STILL_ACC_STD_MPS2` and ``|ω_z|`` below
    :data:`STILL_MAX_RATE_RAD_S` (a walker standing, the phone in the hand or on a table)."""
    n = len(t_s)
    w = max(3, int(round(STILL_WINDOW_S * fs_hz)))
    if n < w:
        return np.zeros((0, 2), np.int64)
    m = np.linalg.norm(np.asarray(accel_mps2, float), axis=1)
    k = np.ones(w) / w

    def moving(x):  # centred moving mean, the ends held (no zero padding)
        return np.convolve(np.pad(x, (w // 2, w - 1 - w // 2), mode="edge"), k, mode="valid")

    mean = moving(m)
    var = np.maximum(moving(m * m) - mean ** 2, 0.0)
    rate_max = moving((np.abs(yaw_rate_rad_s) > STILL_MAX_RATE_RAD_S).astype(float))
    still = (np.sqrt(var) < STILL_ACC_STD_MPS2) & (rate_max == 0)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(np.int8), [0]])))
    runs = edges.reshape(-1, 2)
    return runs[(runs[:, 1] - runs[:, 0]) >= STILL_MIN_S * fs_hz].astype(np.int64)


def still_yaw_bias(t_s: np.ndarray, accel_mps2: np.ndarray, yaw_rate_rad_s: np.ndarray, fs_hz: float) -> np.ndarray:
    """The gyroscope's yaw-rate bias ``b(t)`` from the walk's stops (zero-velocity update of the rate).

    While the phone is still (:func:`still_periods`) the true yaw rate is 0, so the mean measured
    rate of each still period is the bias then; ``b(t)`` is linear between the periods' centres
    and constant beyond them (a bias that drifts with temperature is followed from stop to stop),
    0 without a still period.  Only the gyroscope-alone heading needs it: every other source
    learns the bias from the absolute heading.  A synthetic 0.002 rad/s bias turned a
    30-minute walk's heading 74° off on average (105° at worst) without it."""
    runs = still_periods(t_s, accel_mps2, yaw_rate_rad_s, fs_hz)
    if not len(runs):
        return np.zeros(len(t_s))
    rate = np.asarray(yaw_rate_rad_s, float)
    centres = np.array([0.5 * (t_s[i] + t_s[j - 1]) for i, j in runs])
    bias = np.array([float(np.mean(rate[i:j])) for i, j in runs])
    return np.interp(t_s, centres, bias)


def smooth_by_segment(smooth, psi_rad: np.ndarray, z_rad: np.ndarray, usable: np.ndarray, segment: np.ndarray):
    """:func:`smooth_heading` (``smooth(psi, z, usable)``) run on each stretch between the
    gyroscope's gaps on its own (``segment``: :func:`pdr.resample.segment_index`).

    Across a gap the integrated yaw ψ holds a linear interpolation of the rate, so a turn made
    while the phone logged nothing is lost from ψ, and one offset ``ō`` fitted across the gap would
    carry that error into the whole window.  Each segment gets its own ``ō`` from its own absolute
    headings; a segment with none joins the one before it (or after it, for the first), whose ψ
    then goes on across the gap as before."""
    seg = np.asarray(segment, np.int64)
    z = np.asarray(z_rad, float)
    labels = np.unique(seg)
    if labels.size <= 1:
        return smooth(psi_rad, z, usable)
    finite = {int(g): bool(np.isfinite(z[seg == g]).any()) for g in labels}
    merged = seg.copy()
    prev = None
    for g in labels:  # a segment without an absolute heading joins its neighbour
        g = int(g)
        if finite[g]:
            prev = g
        elif prev is not None:
            merged[seg == g] = prev
    first_ok = next((int(g) for g in labels if finite[int(g)]), None)
    if first_ok is None:
        return smooth(psi_rad, z, usable)
    merged[merged < first_ok] = first_ok
    h = np.empty(z.size)
    sigma = np.empty(z.size)
    used = np.zeros(z.size, bool)
    for g in np.unique(merged):
        k = merged == g
        h[k], sigma[k], used[k] = smooth(np.asarray(psi_rad, float)[k], z[k], np.asarray(usable, bool)[k])
    return h, sigma, used


def _block_mean(a: np.ndarray, m: int) -> np.ndarray:
    n = (len(a) // m) * m
    return a[:n].reshape(len(a) // m, m, *a.shape[1:]).mean(axis=1)


def _pick_axis(up: np.ndarray, forward_axis: str) -> np.ndarray:
    if forward_axis != "auto":
        return np.asarray(_AXES[forward_axis])
    mean_up = np.abs(up.mean(axis=0))
    if mean_up[1] < AUTO_Y_MAX_UP:  # the top edge is within ~45° of horizontal: hand-held, arm band
        return np.asarray(_AXES["y"])
    return np.asarray(_AXES["x" if mean_up[0] <= mean_up[2] else "z"])


def _walking_offset(recording, grid, up, up_tilt, acc_g, fwd, fs_hz, block, mode, lead_deg, window_s, min_deg,
                    cutoff_hz):
    """(placement, offset per output block or None): the walking-direction step of
    :func:`estimate_heading` (see :mod:`pdr.walking_direction`); ``acc_g`` is the specific force
    on ``grid``."""
    if mode == "device" or acc_g is None:
        return None, None
    if mode == "auto" and float(np.abs(up.mean(axis=0))[2]) >= wd.FLAT_MIN_UP:
        return "flat", None  # the common case, decided without filtering anything
    gyro = resample_linear(recording.sensors[GYROSCOPE], grid) if recording.has(GYROSCOPE) else None
    placement = wd.classify_placement(up, gyro, fs_hz)
    # an up that follows a swinging phone: the rotation vector's, else the gyroscope-stabilised one
    if recording.has(ROTATION_VECTOR):
        up_fast = rotation_vector_up(resample_linear(recording.sensors[ROTATION_VECTOR], grid))
    elif up_tilt is not up or gyro is None:
        up_fast = up_tilt
    else:
        up_fast = gravity_up_gyro(grid, acc_g, gyro, cutoff_hz)
    g = wd.gait_offset(up_fast, acc_g, fwd, fs_hz, window_s=window_s,
                       forward_lead_deg=lead_deg)
    if mode == "gait":
        d, _ = wd.walking_offset("tilted" if placement == "flat" else placement, fwd, g, min_offset_deg=0.0)
    else:
        d, _ = wd.walking_offset(placement, fwd, g, min_offset_deg=min_deg)
    if d is None:
        return placement, None
    return placement, np.arctan2(_block_mean(np.sin(d), block), _block_mean(np.cos(d), block))


HARD_IRON_MAX_POINTS = 4000  # estimate_heading fits the hard-iron offset on at most this many block means


def _cumulative_yaw_blocks(rate_rad_s: np.ndarray, fs_hz: float, block: int) -> np.ndarray:
    """The yaw rate integrated (trapezoid per fine step) and averaged per block, from 0 (rad), like
    the block-mean times and compass vectors; the filter's increment u_k is the difference between
    consecutive blocks."""
    dpsi_fine = np.concatenate([[0.0], 0.5 * (rate_rad_s[1:] + rate_rad_s[:-1]) / fs_hz])
    cum = _block_mean(np.cumsum(dpsi_fine), block)
    return cum - cum[0]


def hard_iron_of(recording: Recording, *, fs_hz: float = 50.0, fusion_hz: float = 10.0,
                 gravity_cutoff_hz: float = 0.5):
    """The magnetometer's hard-iron fit of a whole recording (:mod:`pdr.magnetometer`), checked
    against its gyroscope: a :class:`~pdr.magnetometer.HardIron`, or None without a magnetometer
    and an accelerometer (or with too little data).  The offset is the phone's: one for the whole
    recording, whatever parts it is cut into later (:func:`pdr.carry.estimate_heading_by_part`)."""
    acc = recording.specific_force()
    mag = recording.get(MAGNETOMETER)
    gyro = recording.get(GYROSCOPE)
    if acc is None or mag is None or not len(acc) or not len(mag):
        return None
    used = [s for s in (acc, mag, gyro) if s is not None and len(s)]
    t0, t1 = max(float(s.t_s[0]) for s in used), min(float(s.t_s[-1]) for s in used)
    block = int(round(fs_hz / fusion_hz))
    if not t1 > t0:
        return None
    grid = uniform_grid(t0, t1, fs_hz)
    if len(grid) < 2 * block:
        return None
    acc_g = resample_linear(acc, grid)
    up = gravity_up(grid, acc_g, gravity_cutoff_hz)
    up_tilt, cum = up, None
    if gyro is not None and len(gyro) > 1:
        gyro_g = resample_linear(gyro, grid)
        cum = _cumulative_yaw_blocks(gyro_yaw_rate(up, gyro_g), fs_hz, block)
        if float(np.abs(up.mean(axis=0))[2]) < FLAT_MIN_UP:  # as estimate_heading: an up that follows a swing
            up_tilt = gravity_up_gyro(grid, acc_g, gyro_g, gravity_cutoff_hz)
    return _checked_hard_iron(_block_mean(up_tilt, block), _block_mean(resample_linear(mag, grid), block),
                              _pick_axis(up, "auto"), cum, fusion_hz)


def without_hard_iron(recording: Recording, iron) -> Recording:
    """The recording with the fitted offset ``iron.offset_ut`` taken off every magnetometer reading."""
    from dataclasses import replace as _replace

    mag = recording.sensors[MAGNETOMETER]
    sensors = dict(recording.sensors)
    sensors[MAGNETOMETER] = SensorSeries(mag.t_s, mag.values - np.asarray(iron.offset_ut, float)[None, :])
    return _replace(recording, sensors=sensors)


def _checked_hard_iron(up_b: np.ndarray, mag_b: np.ndarray, fwd: np.ndarray, gyro_cum: np.ndarray | None,
                       rate_hz: float):
    """:func:`pdr.magnetometer.fit_hard_iron` on the block means, kept only when the gyroscope
    agrees (its turns closer to the corrected compass' by ``MAX_GYRO_RATIO``), or without a
    gyroscope when the field's spread dropped to ``MAX_SPREAD_RATIO_NO_GYRO`` (module notes there)."""
    from dataclasses import replace as _replace

    from . import magnetometer as mg

    ok = np.isfinite(up_b).all(axis=1) & np.isfinite(mag_b).all(axis=1)  # readings lost (NaN) are left out
    step = max(1, int(ok.sum()) // HARD_IRON_MAX_POINTS)  # an hour-long walk: a few thousand readings do
    iron = mg.fit_hard_iron(up_b[ok][::step], mag_b[ok][::step],
                            None if gyro_cum is None else gyro_cum[ok][::step])  # how far it turned: the gyroscope
    if not iron.accepted:
        return iron
    if gyro_cum is None:
        if iron.spread_after_ut <= mg.MAX_SPREAD_RATIO_NO_GYRO * iron.spread_before_ut:
            return iron
        why = (f"without a gyroscope to check it, the field's spread went from {iron.spread_before_ut:.1f} to "
               f"{iron.spread_after_ut:.1f} µT only")
    else:
        lag = max(1, int(round(mg.GYRO_LAG_S * rate_hz)))
        raw = mg.gyro_agreement_deg(compass_heading(up_b, mag_b, fwd), gyro_cum, lag)
        fixed = mg.gyro_agreement_deg(compass_heading(up_b, mag_b - np.asarray(iron.offset_ut), fwd), gyro_cum, lag)
        if fixed <= mg.MAX_GYRO_RATIO * raw:
            return iron
        why = (f"the gyroscope does not agree: the compass' turns are {fixed:.1f}° from its with the offset removed, "
               f"{raw:.1f}° without (a building's field, not the phone's)")
    return _replace(iron, offset_ut=(0.0, 0.0, 0.0), accepted=False, reason=why)


def estimate_heading(recording: Recording, source: str = "auto", *, measurement: str = "auto",
                     forward_axis: str = "auto", placement_offset_deg: float = 0.0,
                     declination_deg: float = 0.0, fs_hz: float = 50.0, fusion_hz: float = 10.0,
                     gravity_cutoff_hz: float = 0.5, params: FusionParams | None = None,
                     anchor_window_s: float = 60.0, walking_direction: str = "auto",
                     gait_lead_deg: float = 90.0, gait_window_s: float = 20.0,
                     min_gait_offset_deg: float = 15.0, gravity: str = "lowpass",
                     slope_prior: bool = False, still_bias: bool = True, gap_segments: bool = True,
                     hard_iron: str = "auto") -> Heading:
    """Walking heading of a recording (clockwise from north).

    Parameters
    ----------
    recording : Recording
    source : {"auto", "smoothed", "fused", "compass", "rotation_vector", "gyro"}
        ``auto``: ``smoothed`` (non-causal, see the module notes; ``fused`` is the causal filter)
        when a gyroscope and an absolute source exist, else the absolute source (rotation vector
        before compass), else the gyroscope alone from heading 0.
    measurement : {"auto", "compass", "rotation_vector"}
        The absolute heading the fusion corrects the gyroscope with; ``auto`` = the rotation vector
        when the recording has one (Android's own calibrated gyro/magnetometer fusion; on the ILC
        walks it beats the raw compass by ~1° per segment), else the tilt-compensated compass.
        The field checks (norm, dip) gate the compass; the innovation gate gates both.
    forward_axis : {"auto", "y", "x", "z", "-x", "-y", "-z"}
        Device axis taken as the walking direction (see the module notes on placement).
    placement_offset_deg : float
        Walking heading minus the forward axis' heading, degrees clockwise.
    declination_deg : float
        Magnetic declination (east positive) added to magnetic headings to give true north.
    fs_hz, fusion_hz : float
        Resampling grid and the (integer-divisor) rate of the output and of the filter.
    gravity_cutoff_hz : float
        Low-pass cut-off of the accelerometer for gravity.
    gravity : {"lowpass", "gyro", "auto"}
        The "up" of the compass' tilt compensation and dip check: ``lowpass`` = :func:`gravity_up`;
        ``gyro`` = :func:`gravity_up_gyro` (follows a swinging phone: on a synthetic compass-only
        walk with a phone swinging in the hand the walking heading's median error drops from 15°
        to 1.4°); ``auto`` = ``gyro`` when there is a gyroscope and the phone is not held flat
        (mean ``|up_z|`` below cos 25°), else ``lowpass``.  The yaw rate always uses the
        low-passed up (a swing about a device-fixed horizontal axis is perpendicular to its mean
        and adds no yaw); the gait offset uses the rotation vector's up, else the
        gyroscope-stabilised one.
    params : FusionParams, optional
    anchor_window_s : float
        Window ``W`` of the ``smoothed`` source, seconds (5–3600).
    walking_direction : {"auto", "device", "gait"}
        ``device``: the walking heading is the forward axis' heading (+ ``placement_offset_deg``).
        ``gait``: plus the gait offset ``δ`` of :func:`pdr.walking_direction.gait_offset`
        (signed by :func:`pdr.walking_direction.walking_offset`). ``auto``: ``gait`` unless the
        phone is held flat (gravity along device z) or ``|δ|`` is typically below
        ``min_gait_offset_deg``, or the caller gave ``forward_axis`` or a non-zero
        ``placement_offset_deg`` (then ``device``).  ``Heading.source`` gets ``"+gait"`` when ``δ`` was added and
        ``Heading.placement`` says what was detected.
    gait_lead_deg : float
        ``β_0``, the phase lead of the forward over the vertical step-band acceleration (+90° for
        real walkers; :mod:`pdr.synth` draws −107°).
    gait_window_s : float
        Window of the gait offset's coherent sums, seconds.
    min_gait_offset_deg : float
        ``auto`` keeps the device axis when the gait offset is typically smaller than this.
    slope_prior : bool
        ``smoothed`` source only: give the line's slope (the gyroscope bias) the fusion filter's
        prior ``N(0, initial_bias_sigma_deg_s²)`` against absolute errors of σ
        ``compass_sigma_deg`` correlated over ``ABS_CORRELATION_S`` (:func:`smooth_heading`,
        ``λ = 2 σ_z² τ_c f_s³ / σ_b²``): the walk's heading then keeps the gyroscope's shape where
        the window is one-sided instead of a slope fitted to seconds of correlated field errors.
        For a consumer of the heading that estimates a slowly varying offset itself
        (:func:`pdr.pipeline.run_pdr` turns it on for map matching); a plain dead-reckoned walk
        keeps the plain line, which follows a real gyroscope drift under a fast-swinging compass
        (module notes).

    still_bias : bool
        ``gyro`` source only: learn the gyroscope's yaw-rate bias at the walk's stops
        (:func:`still_yaw_bias`); False: integrate the raw rate.
    gap_segments : bool
        ``smoothed`` source only: fit each stretch between the gyroscope's gaps (longer than
        :data:`GYRO_GAP_S`) on its own (:func:`smooth_by_segment`); False: one fit across them.
    hard_iron : {"auto", "off"}
        ``auto``: fit the magnetometer's hard-iron offset from the walk
        (:func:`pdr.magnetometer.fit_hard_iron`) and remove it when the walk shows it, before the
        compass and the field checks; ``off``: use the readings as they are.

    Returns
    -------
    Heading on a ``fusion_hz`` grid.

    Raises
    ------
    DataError
        Without an accelerometer (for gravity), or with no heading sensor at all.
    ValueError
        For parameters outside their range.
    """
    if source not in SOURCES:
        raise ValueError(f"source must be one of {SOURCES}, got {source!r}")
    if measurement not in ("auto", "compass", "rotation_vector"):
        raise ValueError(f"measurement must be 'auto', 'compass' or 'rotation_vector', got {measurement!r}")
    if forward_axis not in _AXES and forward_axis != "auto":
        raise ValueError(f"forward_axis must be one of {sorted(_AXES) + ['auto']}, got {forward_axis!r}")
    for name, v in (("fs_hz", fs_hz), ("fusion_hz", fusion_hz)):
        if not (math.isfinite(v) and 0 < v <= 1000):
            raise ValueError(f"{name} must be in (0, 1000] Hz, got {v!r}")
    if gravity not in ("auto", "lowpass", "gyro"):
        raise ValueError(f"gravity must be 'auto', 'lowpass' or 'gyro', got {gravity!r}")
    if walking_direction not in ("auto", "device", "gait"):
        raise ValueError(f"walking_direction must be 'auto', 'device' or 'gait', got {walking_direction!r}")
    if not (isinstance(gait_lead_deg, (int, float)) and -180.0 <= gait_lead_deg <= 180.0):
        raise ValueError(f"gait_lead_deg must be in [-180, 180] degrees, got {gait_lead_deg!r}")
    if not (isinstance(gait_window_s, (int, float)) and 2.0 <= gait_window_s <= 600.0):
        raise ValueError(f"gait_window_s must be in [2, 600] s, got {gait_window_s!r}")
    if not (isinstance(min_gait_offset_deg, (int, float)) and 0.0 <= min_gait_offset_deg <= 180.0):
        raise ValueError(f"min_gait_offset_deg must be in [0, 180] degrees, got {min_gait_offset_deg!r}")
    if not (isinstance(anchor_window_s, (int, float)) and 5.0 <= anchor_window_s <= 3600.0):
        raise ValueError(f"anchor_window_s must be in [5, 3600] s, got {anchor_window_s!r}")
    if hard_iron not in ("auto", "off"):
        raise ValueError(f"hard_iron must be 'auto' or 'off', got {hard_iron!r}")
    for name, flag in (("slope_prior", slope_prior), ("still_bias", still_bias), ("gap_segments", gap_segments)):
        if not isinstance(flag, (bool, np.bool_)):
            raise ValueError(f"{name} must be True or False, got {flag!r}")
    block = int(round(fs_hz / fusion_hz))
    if block < 1 or abs(block * fusion_hz - fs_hz) > 1e-6 * fs_hz:
        raise ValueError(f"fusion_hz must divide fs_hz = {fs_hz:g} by an integer, got {fusion_hz!r}")
    p = params or FusionParams()

    iron = None
    if hard_iron == "auto":  # the phone's own magnetism, fitted from the walk and removed when it shows
        iron = hard_iron_of(recording, fs_hz=fs_hz, fusion_hz=fusion_hz, gravity_cutoff_hz=gravity_cutoff_hz)
        if iron is not None and iron.accepted:
            recording = without_hard_iron(recording, iron)
    acc = recording.specific_force()
    has_gyro = recording.has(GYROSCOPE)
    has_mag = recording.has(MAGNETOMETER) and acc is not None
    has_rv = recording.has(ROTATION_VECTOR)
    if acc is None and not has_rv:
        raise DataError("no accelerometer: gravity (and so the compass and the gyro yaw axis) is unknown",
                        recording.source or None)
    if not (has_gyro or has_mag or has_rv):
        raise DataError("no gyroscope, magnetometer or rotation vector: the heading cannot be estimated",
                        recording.source or None)
    if source == "auto":
        absolute = has_mag or has_rv
        source = "smoothed" if has_gyro and absolute else ("rotation_vector" if has_rv else ("compass" if has_mag else "gyro"))
    need = {"fused": has_gyro and (has_mag or has_rv), "smoothed": has_gyro and (has_mag or has_rv),
            "compass": has_mag, "rotation_vector": has_rv, "gyro": has_gyro and (acc is not None or has_rv)}[source]
    if not need:
        raise DataError(f"heading source {source!r} needs {HEADING_NEEDS[source]}; this recording has "
                        f"{', '.join(sorted(recording.sensors)) or 'no sensors'}; choose another source (auto uses what "
                        "the recording has)", recording.source or None)

    used = [s for s in (acc, recording.get(GYROSCOPE), recording.get(MAGNETOMETER), recording.get(ROTATION_VECTOR))
            if s is not None and len(s)]
    t0 = max(float(s.t_s[0]) for s in used)
    t1 = min(float(s.t_s[-1]) for s in used)
    if not t1 > t0:
        raise DataError("the sensors' time spans do not overlap", recording.source or None)
    grid = uniform_grid(t0, t1, fs_hz)
    if len(grid) < 2 * block:
        raise DataError(f"only {t1 - t0:.2f} s of overlapping sensor data; the heading needs at least "
                        f"{2 / fusion_hz:g} s", recording.source or None)
    if acc is not None:
        acc_g = resample_linear(acc, grid)
        up = gravity_up(grid, acc_g, gravity_cutoff_hz)
    else:
        up = rotation_vector_up(resample_linear(recording.sensors[ROTATION_VECTOR], grid))
    # "up" for the tilt compensation (compass, dip) and the gait: one that follows a swinging
    # phone; the yaw rate keeps the low-passed up (a swing about a device-fixed horizontal axis
    # is perpendicular to its mean, so it adds no yaw, where a small phase-locked error of the
    # gyro-stabilised up would rectify into a yaw drift)
    up_tilt = up
    if acc is not None and has_gyro and (
            gravity == "gyro" or (gravity == "auto" and float(np.abs(up.mean(axis=0))[2]) < FLAT_MIN_UP)):
        up_tilt = gravity_up_gyro(grid, acc_g, resample_linear(recording.sensors[GYROSCOPE], grid), gravity_cutoff_hz)
    fwd = _pick_axis(up, forward_axis)
    offset = math.radians(placement_offset_deg)
    decl = math.radians(declination_deg)
    t_out = _block_mean(grid, block)
    up_b = _block_mean(up_tilt, block)
    n_out = len(t_out)
    if walking_direction == "auto" and (forward_axis != "auto" or placement_offset_deg != 0.0):
        walking_direction = "device"  # the caller said which way the phone points
    placement, gait = _walking_offset(recording, grid, up, up_tilt, acc_g if acc is not None else None, fwd,
                                      fs_hz, block, walking_direction, gait_lead_deg, gait_window_s,
                                      min_gait_offset_deg, gravity_cutoff_hz)
    if gait is not None:
        offset = offset + gait

    def _out(h, sigma, name, dist, acc_flags):
        return Heading(t_out, wrap_2pi(h + offset), sigma, name + ("+gait" if gait is not None else ""), dist,
                       acc_flags, placement, gait, iron)

    z = np.full(n_out, np.nan)
    usable = np.ones(n_out, bool)
    disturbed = np.zeros(n_out, bool)
    sigma_abs = math.radians(p.compass_sigma_deg)
    if has_mag:
        mag_b = _block_mean(resample_linear(recording.sensors[MAGNETOMETER], grid), block)
        norm, dip = magnetic_norm_dip(up_b, mag_b)
        if p.norm_tol is not None:
            ref = float(np.median(norm))
            disturbed |= np.abs(norm - ref) > p.norm_tol * ref
        if p.dip_tol_deg is not None:
            disturbed |= np.abs(dip - float(np.median(dip))) > math.radians(p.dip_tol_deg)
    meas = measurement
    if meas == "auto":
        meas = "rotation_vector" if has_rv else "compass"
    if source in ("fused", "smoothed", "compass", "rotation_vector"):
        kind = source if source not in ("fused", "smoothed") else meas
        if kind == "compass":
            if not has_mag:
                raise DataError("measurement 'compass' needs a magnetometer", recording.source or None)
            z = compass_heading(up_b, mag_b, fwd) + decl
        else:
            if not has_rv:
                raise DataError("measurement 'rotation_vector' needs a rotation vector", recording.source or None)
            q = resample_linear(recording.sensors[ROTATION_VECTOR], grid)
            hv = rotation_vector_heading(q, fwd)
            z = np.arctan2(_block_mean(np.sin(hv), block), _block_mean(np.cos(hv), block)) + decl
        # Android's rotation vector rejects disturbances itself; the field checks gate the raw compass
        usable = ~disturbed if kind == "compass" else np.ones(n_out, bool)
    if source in ("compass", "rotation_vector"):
        if source == "compass":  # nothing to bridge a disturbance with but the compass either side of it
            z = bridge_disturbed(z, disturbed)
        return _out(z, np.full(n_out, sigma_abs), source, disturbed, None)

    rate = gyro_yaw_rate(up, resample_linear(recording.sensors[GYROSCOPE], grid))
    if source == "gyro" and acc is not None and still_bias:  # nothing absolute to learn the bias from: the stops tell it
        rate = rate - still_yaw_bias(grid, acc_g, rate, fs_hz)
    cum_b = _cumulative_yaw_blocks(rate, fs_hz, block)
    dpsi = np.concatenate([[0.0], np.diff(cum_b)])
    dt = block / fs_hz
    if source == "gyro":
        h0 = 0.0
        if has_mag or has_rv:  # start from the absolute heading of the first 2 s
            if has_mag:
                za = compass_heading(up_b, mag_b, fwd) + decl
            else:
                za = rotation_vector_heading(resample_linear(recording.sensors[ROTATION_VECTOR], t_out), fwd) + decl
            first = t_out < t_out[0] + 2.0
            h0 = float(circular_mean(za[first] - cum_b[first]))
        arw = math.radians(p.gyro_arw_deg_per_sqrt_s)
        return _out(h0 + cum_b, arw * np.sqrt(t_out - t_out[0]), "gyro", None, None)
    if meas == "compass" and p.consistency_tol_deg is not None:
        inconsistent = gyro_inconsistent(z, cum_b, fusion_hz, p.consistency_tol_deg, p.consistency_window_s)
        disturbed = disturbed | inconsistent
        usable = usable & ~inconsistent
    if source == "smoothed":
        gate = None if p.gate_sigma is None else p.gate_sigma * math.radians(p.compass_sigma_deg)
        # slope_prior: the line's slope is the gyroscope bias, with the filter's prior on it
        smooth = partial(smooth_heading, fs_hz=fusion_hz, window_s=anchor_window_s, gate_rad=gate,
                         bias_sigma_rad_s=math.radians(p.initial_bias_sigma_deg_s) if slope_prior else None,
                         abs_sigma_rad=math.radians(p.compass_sigma_deg))
        segment = (segment_index(t_out, sensor_gaps(recording.sensors[GYROSCOPE].t_s, GYRO_GAP_S)) if gap_segments
                   else np.zeros(len(t_out), np.int64))
        h, s, used = smooth_by_segment(smooth, cum_b, z, usable, segment)
        return _out(h, s, "smoothed", disturbed, used)
    h, s, accepted = fuse_heading(dt, dpsi, z, usable, p)
    return _out(h, s, "fused", disturbed, accepted)
