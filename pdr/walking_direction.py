"""Walking direction relative to the phone, from the gait's acceleration (issue 3: "in hand, in a pocket
or bag, or on an arm band").

A heading source gives the heading of a *device axis* ``f`` (:mod:`pdr.heading`).  The walker's
direction is that heading plus an **offset** ``δ`` (clockwise) that is 0 for a phone held flat in
front and anything for a phone in a pocket, a bag or on an arm band.  ``δ`` is fixed by how the
phone is carried, so it varies slowly; it is estimated here from the accelerometer alone, in the
phone's own horizontal frame, and added to the device-axis heading (the gyroscope still gives the
turns).

Model
-----
Frames: ``up`` is the unit up vector in the device frame (gravity); the phone's horizontal frame
is ``f_h = (f − (f·up) up) / |…|`` ("forward") and ``r_h = f_h × up`` ("right", clockwise from
``f_h`` seen from above).  With the specific force ``a`` (device frame)

    a_f = a·f_h,   a_r = a·r_h,   a_v = a·up

are band-passed to the step band ``[0.6 F, 1.6 F]`` (``F`` the dominant step frequency of
``a_v``; 2nd-order Butterworth, zero phase), which keeps the once-per-step gait and drops the
once-per-stride lateral sway and leg/arm swing.

*Gait-coherent direction.*  Walking moves the trunk forward and up once per step with a fixed
phase: in an inverted-pendulum gait the forward acceleration leads the vertical one by about a
quarter step (the body decelerates after the heel strike, when ``a_v`` peaks, and is pushed
forward before the next).  Lateral sway is at half that frequency and incoherent with ``a_v``.
With ``v = H{a_v}`` the analytic signal of ``a_v`` (Hilbert transform), the window sums

    C_f = Σ a_f v*,   C_r = Σ a_r v*          (complex; the cross-spectrum at the step frequency)

form ``M = [[Re C_f, Im C_f], [Re C_r, Im C_r]]``; the walking axis ``u = (u_f, u_r)`` is the
principal left singular vector of ``M`` (the horizontal direction whose acceleration is coherent
with ``a_v``), from the 2×2 ``A = M Mᵀ``: ``angle = ½ atan2(2 A_fr, A_ff − A_rr)`` (unwrapped in
2×angle, so the axis is continuous).  The phase of ``z = u_f C_f + u_r C_r`` is the lead ``β`` of
the forward acceleration over ``a_v``; the 180° ambiguity of ``u`` is resolved by a vote over a
longer window (``sign_window_s``, 120 s): the sign for which ``Re Σ z e^{−iβ_0} ≥ 0``, i.e.
``β`` within 90° of ``β_0 = forward_lead_deg`` (+90°).  Then ``δ = atan2(u_r, u_f)``.  Because ``δ`` is constant while the
phone is carried the same way, the sums run over a long centred window (``window_s``, 20 s): no
further smoothing is needed, turns do not blur it (the frame turns with the phone), and standing
still adds almost nothing (no step-band power).

The coherence ``κ = |z| / sqrt(Σ(a_f² + a_r²) · Σ|v|² / 2)`` ∈ [0, 1] measures how much of the
horizontal step-band acceleration is gait along one axis; a window with ``κ < min_coherence``
or a step-band vertical RMS below ``min_step_rms_mps2`` (not walking) holds the nearest
confident ``δ``.

Evidence for ``β_0 = +90°`` on real walkers: on the ILC site2/F4 hand-held walks (device ``y`` is
the walking direction), ``corr(a_y, d a_v/dt) > 0`` in 9 of the first 10 walks (median +0.5), i.e.
``a_y`` leads ``a_v`` by a quarter step, as the inverted-pendulum model and trunk-accelerometry
studies (Zijlstra & Hof 2003: heel strike follows the forward-acceleration peak) say.
The per-walk ``β`` there ranges from about −7° to +160° (median ~50°), so ``β_0 = 90°`` resolves
24 of the 26 walks, the two others sitting at the boundary (tests/test_walking_direction.py).
Not verified on real pocket or arm-band recordings (none with a known walking direction is in
../shared/data): a thigh's step-band phase may differ from the trunk's.
``pdr.synth`` draws ``a_fwd ∝ sin(φ − 0.3)`` against ``a_up ∝ cos φ``, a lag of ≈107° (β ≈ −107°),
the opposite sign of real walkers; pass ``forward_lead_deg=-107`` for its walks (with the sign of
its ``a_fwd`` flipped, the default finds every placement's direction).

*Placement* (:func:`classify_placement`) from the gravity direction in the device frame and the
rotation: ``"flat"`` (``|up_z| ≥ cos 25°`` on average: screen up or down, in hand), ``"swinging"``
(step-band angular rate above ``swing_rate_rad_s``: a phone in a swinging hand), ``"upright"``
(``|up_x|`` or ``|up_y|`` ≥ cos 45°: trouser pocket, arm band, upright in a bag) and ``"tilted"``
otherwise.  The composition (:func:`pdr.heading.estimate_heading`, ``walking_direction="auto"``)
keeps the device axis for ``"flat"`` — there the device axis is the better estimate (on the ILC
walks the principal axis of horizontal acceleration sits ~20° off it) — and adds ``δ`` otherwise.

References
----------
W. Zijlstra, A. L. Hof, "Assessment of spatio-temporal gait parameters from trunk accelerations
during human walking", Gait & Posture 18 (2003).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

__all__ = ["GaitOffset", "PLACEMENT_KINDS", "classify_placement", "dominant_step_hz", "gait_offset",
           "walking_offset", "window_sums", "window_sums_reference"]

PLACEMENT_KINDS = ("flat", "tilted", "upright", "swinging")
FLAT_MIN_UP = math.cos(math.radians(25.0))     # |mean up_z| at or above: flat in hand
UPRIGHT_MIN_UP = math.cos(math.radians(45.0))  # |mean up_x| or |mean up_y| at or above: upright
STEP_BAND_HZ = (1.2, 2.8)                      # where the dominant step frequency is looked for


@dataclass(frozen=True)
class GaitOffset:
    """Walking direction relative to the phone's forward axis.

    Attributes
    ----------
    offset_rad : ndarray (n,)
        ``δ``: walking heading minus the heading of the forward axis, clockwise, (−π, π].
    coherence : ndarray (n,)
        ``κ`` of the window (0 where it held no step-band power).
    confident : ndarray of bool (n,)
        Windows whose own ``δ`` was used (the others hold the nearest confident value).
    step_hz : float
        The dominant step frequency ``F`` the band was centred on.
    lead_rad : ndarray (n,) or None
        ``β``: the phase lead of the (signed) forward over the vertical step-band acceleration in
        the window (NaN where not confident); with a phone whose walking direction is known it
        measures the walker's own ``β_0``.
    """

    offset_rad: np.ndarray
    coherence: np.ndarray
    confident: np.ndarray
    step_hz: float
    lead_rad: np.ndarray | None = None

    @property
    def any_confident(self) -> bool:
        return bool(np.any(self.confident))


def window_sums(x: np.ndarray, half_window: int) -> np.ndarray:
    """Sums of ``x`` (real or complex, along axis 0) over the centred windows
    ``[k − half_window, k + half_window]`` clipped at the ends, by cumulative sums."""
    if not (isinstance(half_window, (int, np.integer)) and half_window >= 0):
        raise ValueError(f"half_window must be an integer >= 0, got {half_window!r}")
    x = np.asarray(x)
    n = x.shape[0]
    c = np.concatenate([np.zeros((1,) + x.shape[1:], dtype=x.dtype), np.cumsum(x, axis=0)])
    k = np.arange(n)
    return c[np.minimum(k + half_window + 1, n)] - c[np.maximum(k - half_window, 0)]


def window_sums_reference(x, half_window: int) -> np.ndarray:
    """Plain-loop reference of :func:`window_sums`."""
    x = np.asarray(x)
    n = x.shape[0]
    out = np.zeros_like(x)
    for k in range(n):
        acc = 0
        for j in range(max(0, k - half_window), min(n, k + half_window + 1)):
            acc = acc + x[j]
        out[k] = acc
    return out


def dominant_step_hz(a_v: np.ndarray, fs_hz: float, band_hz=STEP_BAND_HZ) -> float | None:
    """Step frequency ``F``: the peak of the Welch spectrum of the vertical acceleration within
    ``band_hz`` (``None`` when the signal is too short or flat)."""
    a = np.asarray(a_v, float)
    nper = int(min(a.size, round(8.0 * fs_hz)))
    if nper < round(2.0 * fs_hz) or not np.any(np.abs(a - a.mean()) > 0):
        return None
    f, p = signal.welch(a - a.mean(), fs=fs_hz, nperseg=nper)
    sel = (f >= band_hz[0]) & (f <= band_hz[1])
    if not sel.any() or not np.any(p[sel] > 0):
        return None
    return float(f[sel][np.argmax(p[sel])])


def _band(fs_hz: float, step_hz: float):
    lo, hi = 0.6 * step_hz, min(1.6 * step_hz, 0.45 * fs_hz)
    return signal.butter(2, [lo, hi], btype="band", fs=fs_hz, output="sos")


def classify_placement(up: np.ndarray, gyro_rad_s: np.ndarray | None, fs_hz: float, *,
                       swing_rate_rad_s: float = 1.5, step_hz: float | None = None) -> str:
    """How the phone is carried: ``"flat"``, ``"tilted"``, ``"upright"`` or ``"swinging"`` (module notes).

    Parameters
    ----------
    up : ndarray (n, 3)
        Unit up vector in the device frame (uniform ``fs_hz`` grid).
    gyro_rad_s : ndarray (n, 3) or None
        Angular rate on the same grid (``None``: no swing test).
    swing_rate_rad_s : float
        RMS of the angular rate (high-passed at half the step frequency) above which the phone swings.
    step_hz : float, optional
        Step frequency (only sets the high-pass; 1.8 Hz when absent).
    """
    if not (math.isfinite(swing_rate_rad_s) and swing_rate_rad_s > 0):
        raise ValueError(f"swing_rate_rad_s must be > 0 rad/s, got {swing_rate_rad_s!r}")
    m = np.abs(np.asarray(up, float).mean(axis=0))
    if m[2] >= FLAT_MIN_UP:  # screen up (or down): held flat, whatever the hand does
        return "flat"
    if gyro_rad_s is not None and len(gyro_rad_s) > 15:
        fc = min(0.5 * (step_hz or 1.8), 0.4 * fs_hz)
        sos = signal.butter(2, fc, btype="high", fs=fs_hz, output="sos")
        w = signal.sosfiltfilt(sos, np.asarray(gyro_rad_s, float), axis=0)
        if math.sqrt(float(np.mean(np.sum(w * w, axis=1)))) > swing_rate_rad_s:
            return "swinging"
    if max(m[0], m[1]) >= UPRIGHT_MIN_UP:
        return "upright"
    return "tilted"


def gait_offset(up: np.ndarray, accel_mps2: np.ndarray, forward, fs_hz: float, *, window_s: float = 20.0,
                forward_lead_deg: float = 90.0, min_coherence: float = 0.2,
                step_hz: float | None = None, sign_window_s: float = 120.0,
                min_step_rms_mps2: float = 0.2) -> GaitOffset:
    """Walking direction minus the forward axis' direction, per sample (module notes, ``δ``).

    Parameters
    ----------
    up : ndarray (n, 3)
        Unit up vector in the device frame, uniform ``fs_hz`` grid (from a rotation vector when
        there is one: a low-passed gravity lags a swinging phone).
    accel_mps2 : ndarray (n, 3)
        Specific force (accelerometer with gravity), device frame, same grid.
    forward : array_like (3,)
        The device axis whose heading the heading source gives.
    fs_hz : float
    window_s : float
        Centred window of the coherent sums, seconds (2–600).
    forward_lead_deg : float
        ``β_0``: phase lead of the forward over the vertical step-band acceleration, degrees
        (+90 for real walkers; see the module notes).
    min_coherence : float
        ``κ`` below which a window keeps the nearest confident offset (0–1).
    step_hz : float, optional
        Step frequency; estimated by :func:`dominant_step_hz` when absent.
    sign_window_s : float
        Centred window over which the phase relation votes for the sign of the axis, seconds
        (≥ ``window_s``): one decision per way of carrying the phone, not one per window.
    min_step_rms_mps2 : float
        RMS of the step-band vertical acceleration below which a window is not walking (walking
        gives 0.5–3 m/s²; a phone at rest, sensor noise, a few hundredths).

    Returns
    -------
    GaitOffset (offset 0 and nothing confident when no step frequency is found).
    """
    if not (math.isfinite(window_s) and 2.0 <= window_s <= 600.0):
        raise ValueError(f"window_s must be in [2, 600] s, got {window_s!r}")
    if not (math.isfinite(forward_lead_deg) and -180.0 <= forward_lead_deg <= 180.0):
        raise ValueError(f"forward_lead_deg must be in [-180, 180] degrees, got {forward_lead_deg!r}")
    if not (math.isfinite(sign_window_s) and window_s <= sign_window_s <= 7200.0):
        raise ValueError(f"sign_window_s must be in [window_s, 7200] s, got {sign_window_s!r}")
    if not (math.isfinite(min_coherence) and 0.0 <= min_coherence < 1.0):
        raise ValueError(f"min_coherence must be in [0, 1), got {min_coherence!r}")
    if not (math.isfinite(min_step_rms_mps2) and min_step_rms_mps2 >= 0.0):
        raise ValueError(f"min_step_rms_mps2 must be >= 0 m/s², got {min_step_rms_mps2!r}")
    up = np.asarray(up, float)
    a = np.asarray(accel_mps2, float)
    n = len(a)
    f = np.asarray(forward, float)
    av = np.einsum("ij,ij->i", a, up)
    if step_hz is None:
        step_hz = dominant_step_hz(av, fs_hz)
    none = GaitOffset(np.zeros(n), np.zeros(n), np.zeros(n, bool), float("nan") if step_hz is None else step_hz)
    if step_hz is None or n < 4 * fs_hz / step_hz or 1.6 * step_hz >= 0.5 * fs_hz:
        return none
    fh = f[None, :] - (up @ f)[:, None] * up
    fh /= np.maximum(np.linalg.norm(fh, axis=1, keepdims=True), 1e-9)
    rh = np.cross(fh, up)
    sos = _band(fs_hz, step_hz)
    x = signal.sosfiltfilt(sos, np.column_stack([np.einsum("ij,ij->i", a, fh), np.einsum("ij,ij->i", a, rh), av]),
                           axis=0)
    v = signal.hilbert(x[:, 2])
    half = int(round(0.5 * window_s * fs_hz))
    s = window_sums(np.column_stack([x[:, 0] * np.conj(v), x[:, 1] * np.conj(v)]), half)
    p = window_sums(np.column_stack([x[:, 0] ** 2 + x[:, 1] ** 2, np.abs(v) ** 2]), half)
    cf, cr = s[:, 0], s[:, 1]
    # A = M Mᵀ with M's rows (Re C, Im C): principal axis of the coherent horizontal acceleration
    a_ff = cf.real ** 2 + cf.imag ** 2
    a_rr = cr.real ** 2 + cr.imag ** 2
    a_fr = cf.real * cr.real + cf.imag * cr.imag
    axis2 = np.arctan2(2.0 * a_fr, a_ff - a_rr)  # 2 × the axis angle: no 180° ambiguity
    u0f, u0r = np.cos(0.5 * axis2), np.sin(0.5 * axis2)
    with np.errstate(invalid="ignore", divide="ignore"):
        kappa = np.abs(u0f * cf + u0r * cr) / np.sqrt(p[:, 0] * p[:, 1] / 2.0)
    kappa = np.where(np.isfinite(kappa), np.clip(kappa, 0.0, 1.0), 0.0)
    cnt = window_sums(np.ones(n), half)
    # Σ|v|² = 2 Σ a_v² for the analytic signal: the window's step-band RMS is sqrt(Σ|v|² / 2n)
    walking = np.sqrt(p[:, 1] / (2.0 * cnt)) >= min_step_rms_mps2
    ok = (kappa >= max(min_coherence, 1e-9)) & walking
    if not ok.any():
        return GaitOffset(np.zeros(n), kappa, ok, float(step_hz), np.full(n, np.nan))
    k = np.arange(n)
    # a continuous axis (unwrapped in 2×angle), held through windows that are not confident
    ax = 0.5 * np.interp(k, k[ok], np.unwrap(axis2[ok]))
    uf, ur = np.cos(ax), np.sin(ax)
    z = uf * cf + ur * cr  # (forward acceleration along +u) × conj(vertical): phase β
    # one sign per long window: the power-weighted phase relation, β within 90° of β_0
    rot = np.exp(-1j * math.radians(forward_lead_deg))
    hs = int(round(0.5 * sign_window_s * fs_hz))
    votes = window_sums(np.where(ok, z * rot, 0.0), hs).real
    flip = votes < 0
    delta = np.where(flip, ax + math.pi, ax)
    beta = np.where(ok, np.angle(np.where(flip, -z, z)), np.nan)
    delta = np.mod(delta + math.pi, 2 * math.pi) - math.pi
    return GaitOffset(delta, kappa, ok, float(step_hz), beta)


def walking_offset(placement: str, forward, gait: GaitOffset, *, min_offset_deg: float = 15.0
                   ) -> tuple[np.ndarray | None, str]:
    """The offset to add to the forward axis' heading, or ``None`` to keep the device axis.

    * ``"flat"``, or no confident window: ``None`` (the device axis; see the module notes).
    * The forward axis is the top edge (``±y``, i.e. the top edge is within ~45° of horizontal)
      and the walking axis is within 45° of it: people hold and stow a phone top edge forward,
      so the 180° ambiguity is resolved by continuity with the device axis: ``δ`` is taken
      within ±90° of the typical axis (``how = "axis"``).
    * Otherwise (top edge vertical: trouser pocket, arm band; or the phone carried sideways):
      nothing in the phone says which way is forward, the gait phase decides (``δ`` of
      :func:`gait_offset` as it is, ``how = "phase"``).
    * The κ-weighted circular mean of ``|δ|`` below ``min_offset_deg`` — within the method's own
      bias (~20° on the hand-held ILC walks) of the device axis: ``None``.

    Returns ``(offset_rad or None, how)`` with ``how`` in ``{"device", "axis", "phase"}``.
    """
    if placement not in PLACEMENT_KINDS:
        raise ValueError(f"placement must be one of {PLACEMENT_KINDS}, got {placement!r}")
    if not (math.isfinite(min_offset_deg) and 0.0 <= min_offset_deg <= 180.0):
        raise ValueError(f"min_offset_deg must be in [0, 180] degrees, got {min_offset_deg!r}")
    if placement == "flat" or not gait.any_confident:
        return None, "device"
    f = np.abs(np.asarray(forward, float))
    top_edge = f[1] > 0.5
    d = np.asarray(gait.offset_rad, float)
    w = np.where(gait.confident, gait.coherence, 0.0)
    # the typical axis (mod 180°) by the circular mean of 2δ
    axis = 0.5 * math.atan2(float(np.sum(w * np.sin(2 * d))), float(np.sum(w * np.cos(2 * d))))
    if top_edge and abs(axis) <= 0.25 * math.pi:
        d = axis + np.mod(d - axis + 0.5 * math.pi, math.pi) - 0.5 * math.pi  # within ±90° of the axis
        how = "axis"
    else:
        how = "phase"
    w = np.where(gait.confident, gait.coherence, 0.0)
    typical = math.atan2(float(np.sum(w * np.sin(d))), float(np.sum(w * np.cos(d))))
    if abs(typical) < math.radians(min_offset_deg):
        return None, "device"
    return d, how
