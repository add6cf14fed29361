"""Step counter: accelerometer -> step times and cadence (Section IV-C, "step count").

The paper counts steps from the accelerometer "while it filters out the noise" and infers an
increment in step count from changes in the readings.  This module does that in a way that does
not depend on the sample rate, the phone's placement or its orientation:

1. **Uniform grid.**  The specific force ``a(t)`` (n, 3) is averaged onto a grid of rate
   ``f_s = fs_hz`` (default 50 Hz) with a box filter of width ``1/f_s`` (exact integral of the
   piecewise-linear signal, so a 405 Hz recording is anti-aliased and a jittered 50 Hz one is not
   distorted).  Grid points farther than ``max_gap_s`` from any sample are *invalid*; leading
   all-zero rows (some loggers write them) and non-finite rows are dropped.
2. **Gait signal** ``x[k]``: either the magnitude ``‖a‖`` (orientation-free, the default) or the
   vertical component ``a · ĝ`` with ``ĝ`` the unit low-passed (``gravity_hz``) specific force.
   Input without gravity (median norm of the 2 s moving mean < 3 m/s²) is projected on its
   local principal axis (the vertical while walking) instead.  Either way the signal is band-limited by a zero-phase Butterworth band-pass
   ``band_hz = (f_lo, f_hi)`` (``scipy.signal.sosfiltfilt``), which removes gravity and
   heel-strike harmonics.
3. **Gait periodicity.**  In windows of ``window_s`` every ``hop_s`` the unbiased normalised
   autocorrelation

   .. math:: r(\\tau) = \\frac{N}{N-\\tau}\\,\\frac{\\sum_k x_k x_{k+\\tau}}{\\sum_k x_k^2}

   is searched for its highest peak ``r*`` inside the step-period range ``[1/f_max, 1/f_min]``
   (``cadence_range_hz``); the period ``τ*`` is the shortest peak lag reaching
   ``multiple_ratio · r*`` (two steps can correlate as well as one).  ``τ*`` may still be a
   *stride* (one cycle of both feet: with the phone on one leg the two steps differ).  With the
   window's harmonic powers ``P_k`` of period ``τ*``, ``r(τ*/2) ∝ Σ (-1)^k P_k`` is near -1 for
   one event per period and near or above 0 when the second harmonic (the other foot) is as
   strong, so ``τ*`` is halved when ``r(τ*/2) ≥ stride_fold_min``.
   A window is *walking* when ``r* ≥ min_periodicity``, its RMS amplitude is within
   ``[min_rms_mps2, max_rms_mps2]`` (standing still is too weak) and at least
   ``min_band_fraction`` of the dynamic RMS of the unfiltered signal lies in the band (a phone
   shaken at 3–6 Hz puts nearly all of it above: its in-band residue is periodic too) and the
   window is not *shaking*: less than ``max_sinusoid_fraction`` of the 3-D dynamic acceleration
   (Hann-tapered spectrum ``X_f``, mean removed) is one linearly polarised sinusoid,

   .. math:: ρ = λ_{max}\\big(\\mathrm{Re}\\textstyle\\sum_{|f - f^*| ≤ b f^* + 0.3} X_f X_f^H\\big)
             \\big/ \\textstyle\\sum_{f ≥ f_{lo}} \\lVert X_f\\rVert^2

   (``f*`` the strongest frequency, ``b = sinusoid_band_frac``).  A hand shake at 2–3.5 Hz
   overlaps running cadences and the band, but it moves the phone along one axis at one
   frequency (ρ ≥ 0.97), while gait is elliptical — vertical bounce and forward surge in
   quadrature — and rich in heel-strike harmonics (ρ ≤ 0.85 on the Oxford and ILC walks).
   A gentle shake (2–2.5 cm at 2–2.25 Hz, where the wrist's tilt of gravity cancels part of the
   hand's acceleration) can fall to ρ ≈ 0.85, inside the range of hand-held walking.  When the
   recording has a gyroscope, its angular rate ``ω`` (box-averaged onto the same grid) decides
   those: a window is also *shaking* when the median over the same windows of

   .. math:: ρ_ω = λ_{max}\\big(\\mathrm{Re}\\textstyle\\sum_{f ∈ B} Ω_f Ω_f^H\\big)
             \\big/ \\textstyle\\sum_{f ≥ f_{lo}} \\lVert Ω_f\\rVert^2,
             \\qquad B = \\{f ≥ f_{lo} : |f - f_c| ≤ b f_c + 0.3\\} \\setminus S

   reaches ``max_rotation_fraction``, with ``Ω_f`` the Hann-tapered spectrum of ``ω`` (mean
   removed) and ``f_c`` the window's step frequency (``1/τ*`` after the harmonic check below,
   so a window locked onto a stride is judged at the step frequency its neighbours agree on,
   and ``S`` the stride guard below):
   a shaken wrist turns the phone about one axis at the frequency it is counted at (ρ_ω ≥ 0.96
   over 3-window medians of 2–3.5 Hz, 2–10 cm shakes), while a walking phone turns little and
   over several axes at that frequency (ρ_ω ≤ 0.86 on the ILC walks, ≤ 0.47 on the Sensor
   Logger walk), or mostly at the stride frequency ``f_c / 2`` (leg and arm swing: pocket,
   armband, swinging hand).  The band is centred on the step frequency, not on the
   acceleration's strongest frequency: a swinging hand's acceleration peaks at the stride
   frequency too.  The *stride guard* ``S`` is the bins below ``f_c / 2 + Δf`` (``Δf = 1 /
   window_s``, the bin spacing) when the rotation reverses from one step to the next
   (``r_ω(1/f_c) ≤ 0``, with ``r_ω`` the 3-axis autocorrelation of the swing index below), and
   empty when it repeats.  Below 1.57 Hz cadence (with the defaults) the band reaches the two
   bins around the stride frequency, which hold most of a rotation there: at 0.3 m/s (0.86 Hz
   cadence, sway at 0.43 Hz) 90 % of a walk's rotation above ``f_lo`` was in the 0.5 Hz bin,
   inside the band, and ρ_ω ≈ 1 dropped the walk at every placement.  A 4 s spectrum cannot
   split those bins between ``f_c`` and ``f_c / 2``; the sign of ``r_ω`` can (a limb's sway
   ``r_ω ≈ −1``, a wrist shaking the phone ``≈ +1``).  Windows where the gyroscope is absent,
   too slow (< ``2 (f_max (1 + b) + 0.3)`` Hz) or has gaps are judged as before, and so is all
   of a recording without one.
   One gait is polarised like a shake: a phone swung by the arm at a stride frequency near the
   arm's pendular frequency ``√(g/r) / 2π`` (0.64 Hz for ``r = 0.6`` m: slow walking).  A
   pendulum's tangential specific force ``(g − r ω²) θ`` vanishes there, and its tension
   ``g cos θ + r θ̇²``, along the arm (one device axis), peaks twice per swing, at the step
   frequency: ρ reaches 0.93 (``pdr.synth``'s swinging hand at 0.55–0.7 m/s, where most windows
   were dropped and up to 55 % of the steps lost).  The gyroscope shows the swing: a window is
   *not shaking* by ρ when the median over ``sinusoid_median_windows`` windows of
   the swing index

   .. math:: σ = \\min\\big(r_a(T), −r_ω(T)\\big)

   reaches ``min_swing_index``: ``r_a`` and ``r_ω`` are the normalised autocorrelations (as
   ``r`` above, summed over the three axes) of the specific force and of the angular rate at the
   window's step period ``T = τ*``.  A swinging limb turns the phone one way on one step and
   back on the next (``r_ω(T) ≈ −1``: rotation at the stride frequency) while its acceleration
   repeats every step (``r_a(T) ≈ +1``): σ ≥ 0.76 on those windows; a shaken phone translates
   and turns at one frequency, so ``r_a`` and ``r_ω`` share a sign, and a phone that does not
   turn has ``r_ω ≈ 0``: σ ≤ 0 (3-window medians over 2,420 synthetic shakes of 0.6–6 Hz,
   2–10 cm).  Without a gyroscope such a walk is still taken for a shake (a known limit: the
   accelerometer alone cannot tell a pendulum's tension from a phone shaken along one axis).
   A walking window's step period is ``T = τ*`` (parabolic refinement), divided by
   ``k ∈ {2, 3}`` when a walking window within ``window_s`` has a higher ``r*`` and a period
   ``T / k`` (±10 %): a window that straddles a start or a stop can lock onto a stride or a
   multiple of it, cadence does not change that fast.  A grid point is walking when any walking
   window covers it, unless the window centred nearest to it is periodic and shaking by the
   gyroscope (a walking window that reaches into a shake would otherwise carry up to
   ``window_s / 2`` of it).
4. **Peak picking.**  Candidate steps are the local maxima of ``x`` above the adaptive threshold
   ``θ[k] = threshold_factor · max(RMS_walk[k], M[k])``: ``RMS_walk`` is the RMS of the
   walking windows interpolated between their centres (so the noise of a still phone next to a
   walking bout stays below it), ``M`` the median of ``|x|`` in each window (the RMS of a
   sinusoid, but not raised by the transient of a start or a stop) likewise.  They are
   accepted greedily, highest first, when no accepted step lies closer than
   ``max(min_interval_s, interval_fraction · T[k])`` (the minimum step interval, relative to the
   local step period).  An interval of 1.6–2.4 ``T`` between accepted steps has missed one (the
   weaker foot of an asymmetric gait, below ``θ``): the highest local maximum within ``T/4`` of
   its midpoint above ``fill_threshold_factor · max(RMS_walk, M)`` is added (``fill_gaps``).
   Steps outside walking regions or in invalid data are dropped, and so are bouts of fewer than
   ``min_bout_steps`` steps.
5. **Cadence** at each step is ``1 / T`` with ``T`` the step period of the walking windows around
   it (linear interpolation between window centres).

Everything is vectorised except the greedy spacing pass, a loop over candidate peaks; an hour at
100 Hz runs in well under a second.

References
----------
.. [1] D. Salvi et al., "An optimised algorithm for accurate steps counting from smart-phone
   accelerometry", IEEE EMBC 2018 (the Oxford step-counter data set).
.. [2] A. Rai et al., "Zee: zero-effort crowdsourcing for indoor localization", MobiCom 2012
   (normalised autocorrelation for gait periodicity).
"""

from __future__ import annotations

import bisect
import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import fft as sp_fft
from scipy import signal as sps

from .errors import DataError, warn
from .recording import Recording
from .resample import sensor_gaps, uniform_grid

__all__ = [
    "StepParams",
    "Steps",
    "detect_steps",
    "detect_steps_in",
    "box_resample",
    "box_resample_reference",
    "window_periodicity",
    "window_periodicity_reference",
    "window_sinusoid_fraction",
    "window_sinusoid_fraction_reference",
    "window_rotation_fraction",
    "window_rotation_fraction_reference",
    "window_lag_correlation",
    "window_lag_correlation_reference",
    "window_swing_index",
]


@dataclass(frozen=True)
class StepParams:
    """Settings of the step counter (units in the names; see the module docstring for each step).

    Attributes
    ----------
    fs_hz : float
        Rate of the uniform grid the signal is resampled to (10–400 Hz).
    signal : {"magnitude", "vertical"}
        Gait signal: ``‖a‖`` or the gravity-projected ``a · ĝ``.
    band_hz : (float, float)
        Band-pass corner frequencies ``(f_lo, f_hi)`` in Hz, ``0 < f_lo < f_hi < fs_hz / 2``.
    filter_order : int
        Butterworth order of each band edge (1–8); zero-phase, so the effective order doubles.
    gravity_hz : float
        Low-pass corner of the gravity estimate for ``signal="vertical"``.
    cadence_range_hz : (float, float)
        Human step frequencies accepted as walking (default 0.5–3.5 Hz).
    window_s, hop_s : float
        Periodicity / threshold window length and its hop.
    min_periodicity : float
        Lowest normalised autocorrelation ``r*`` of a walking window (0–1).
    min_rms_mps2, max_rms_mps2 : float
        RMS amplitude range of the band-passed signal in a walking window.
    min_band_fraction : float
        Lowest share of a walking window's dynamic RMS inside ``band_hz`` (0–1): walking puts
        about half or more of it there (0.4–0.95 on the Oxford recordings), a shaken phone ~0.1.
    threshold_factor : float
        Adaptive peak threshold ``θ = threshold_factor · RMS`` (≥ 0).
    min_interval_s : float
        Absolute minimum step interval.
    interval_fraction : float
        Minimum step interval relative to the local step period ``T`` (0–1).
    max_gap_s : float
        Grid points farther than this from a sample are invalid (no steps there).
    min_bout_steps : int
        Walking bouts with fewer steps are discarded (≥ 1).
    bout_gap_periods : float
        A step interval longer than this many local step periods ends a bout (1.5–20).
    multiple_ratio : float
        The shortest autocorrelation peak reaching ``multiple_ratio · r*`` is the period (0–1].
    stride_fold_min : float
        A period ``T`` is halved (a stride folded to a step) when ``r(T/2) ≥ stride_fold_min``
        (-1–1).
    max_sinusoid_fraction : float
        A window is *shaking*, not walking, when at least this share of its 3-D dynamic
        acceleration is one linearly polarised sinusoid (one device axis, one frequency):
        ``ρ = λ_max(Re Σ_{f∈B} X_f X_fᴴ) / Σ_f ‖X_f‖²`` (0–1; 1 disables).  Gait is elliptical
        (vertical bounce and forward surge in quadrature) and rich in heel-strike harmonics:
        ρ ≤ 0.85 on the Oxford and ILC walks, ≥ 0.97 for a phone shaken by hand.
    sinusoid_band_frac : float
        Half-width of the band ``B`` around the dominant frequency ``f*``:
        ``|f − f*| ≤ sinusoid_band_frac · f* + 0.3 Hz`` (0–0.5); the gyroscope test uses the
        same half-width around the step frequency ``f_c``.
    max_rotation_fraction : float or None
        With a gyroscope stream, a window is also *shaking* when at least this share of its
        dynamic angular rate is one linearly polarised sinusoid at the window's step frequency
        ``f_c = 1/τ*``:
        ``ρ_ω = λ_max(Re Σ_{f∈B} Ω_f Ω_fᴴ) / Σ_{f ≥ f_lo} ‖Ω_f‖²``,
        ``B = {f ≥ f_lo : |f − f_c| ≤ b f_c + 0.3}`` less, when the rotation reverses over a
        step, the stride's bins ``f < f_c / 2 + Δf`` (``Δf`` the bin spacing; the stride guard,
        :func:`window_rotation_fraction`; ``b = sinusoid_band_frac``; median over
        ``sinusoid_median_windows`` windows; (0, 1], ``None``: the gyroscope is ignored).
        Medians of 3 windows: hand shaking at 2–3.5 Hz, 2–10 cm, ρ_ω ≥ 0.96 (≥ 0.98 in all but 9
        of 14,910 windows); walking, ρ_ω ≤ 0.86 on the ILC walks (hand-held) and ≤ 0.77 on
        synthetic walks and runs at every placement (their rotation is at the stride frequency
        ``f_c / 2``; ≤ 0.56 at 0.3–2 m/s: without the stride guard ≈ 1 at 0.3–0.36 m/s), so 0.93
        leaves 0.07 to walking and 0.03 to shaking.  A window locked onto a stride that the
        harmonic check cannot correct sees a leg's swing at ``f_c`` (ρ_ω ≈ 1) and is dropped: its
        neighbours carry the steps.
    min_swing_index : float or None
        With a gyroscope stream (and ``max_rotation_fraction`` not ``None``), a window the
        accelerometer calls shaking (``max_sinusoid_fraction``) is walking when the median over
        ``sinusoid_median_windows`` windows of its swing index ``σ = min(r_a(T), −r_ω(T))``
        (:func:`window_swing_index`) reaches this value ((0, 1]; ``None``: no swing test): the
        phone turns back and forth once per stride while its acceleration repeats every step, a
        limb's swing (the swinging hand near the arm's pendular frequency, ρ up to 0.93).
        3-window medians where ρ is at or above the bar: σ ≥ 0.76 on synthetic swinging-hand
        walks at 0.5–0.8 m/s (25–200 Hz), σ ≤ 0 on 2,420 synthetic shakes at 0.6–6 Hz,
        2–10 cm, so 0.5 leaves 0.26 to walking and 0.5 to shaking.  The gyroscope test
        ``max_rotation_fraction`` still applies.
    sinusoid_median_windows : int
        The shaking test compares ``max_sinusoid_fraction`` with the median ρ of this many
        consecutive windows (odd, 1–9; 1: each window alone), and likewise ``ρ_ω``.  One window's ρ is a noisy
        estimate: a weak shake (2 cm at 2 Hz, where the wrist's tilt of gravity cancels much of
        the hand's acceleration) scatters ρ over 0.91–0.95 and single windows slipped under
        the bar; gait does not change its polarisation from one window to the next.
    fill_gaps : bool
        Add the missed step of an interval of 1.6–2.4 local step periods between accepted steps:
        the highest local maximum within ``T/4`` of its midpoint above
        ``fill_threshold_factor · max(RMS_walk, M)``.
    fill_threshold_factor : float
        Lower threshold factor of the gap filling (0 – ``threshold_factor``).
    bridge_gap_s : float or None
        A gap in the accelerometer's samples (longer than ``max_gap_s``, at most this long) that
        the walk goes on through — steps within ``bout_gap_periods`` periods before and after it,
        at cadences within 30 % of each other — is bridged with steps at their mean period
        (:func:`bridge_sensor_gaps`; ``Steps.bridged`` marks them).  Phones stop logging for a
        moment (sensor batching, an app in the background); without the bridge a 1 s gap every
        10 s lost 8 % of the distance.  None: no bridging (the steps in a gap are lost).
    """

    fs_hz: float = 50.0
    signal: str = "magnitude"
    band_hz: tuple[float, float] = (0.5, 3.0)
    filter_order: int = 2
    gravity_hz: float = 0.3
    cadence_range_hz: tuple[float, float] = (0.5, 3.5)
    window_s: float = 4.0
    hop_s: float = 0.5
    min_periodicity: float = 0.6
    min_rms_mps2: float = 0.25
    max_rms_mps2: float = 12.0
    min_band_fraction: float = 0.25
    threshold_factor: float = 0.3
    min_interval_s: float = 0.25
    interval_fraction: float = 0.6
    max_gap_s: float = 0.5
    min_bout_steps: int = 4
    bout_gap_periods: float = 2.5
    multiple_ratio: float = 0.8
    stride_fold_min: float = -0.3
    max_sinusoid_fraction: float = 0.92
    sinusoid_band_frac: float = 0.15
    sinusoid_median_windows: int = 3
    max_rotation_fraction: float | None = 0.93
    min_swing_index: float | None = 0.5
    fill_gaps: bool = True
    fill_threshold_factor: float = 0.2
    bridge_gap_s: float | None = 5.0

    def __post_init__(self):
        object.__setattr__(self, "band_hz", tuple(float(v) for v in self.band_hz))
        object.__setattr__(self, "cadence_range_hz", tuple(float(v) for v in self.cadence_range_hz))

        def rng(name, value, lo, hi, lo_open=False):
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            ok = ok and (value > lo if lo_open else value >= lo) and value <= hi
            if not ok:
                br = "(" if lo_open else "["
                raise ValueError(f"StepParams.{name} = {value!r} is outside the allowed range {br}{lo}, {hi}]")

        rng("fs_hz", self.fs_hz, 10.0, 400.0)
        if self.signal not in ("magnitude", "vertical"):
            raise ValueError(f"StepParams.signal = {self.signal!r}; use 'magnitude' or 'vertical'")
        if len(self.band_hz) != 2:
            raise ValueError(f"StepParams.band_hz = {self.band_hz!r} must be a pair (f_lo, f_hi)")
        f_lo, f_hi = self.band_hz
        if not (0 < f_lo < f_hi < self.fs_hz / 2):
            raise ValueError(
                f"StepParams.band_hz = {self.band_hz!r} must satisfy 0 < f_lo < f_hi < fs_hz / 2 = {self.fs_hz / 2}"
            )
        fo = self.filter_order
        if isinstance(fo, bool) or not isinstance(fo, int) or not 1 <= fo <= 8:
            raise ValueError(f"StepParams.filter_order = {self.filter_order!r} is outside the allowed range [1, 8]")
        rng("gravity_hz", self.gravity_hz, 0.0, 5.0, lo_open=True)
        if len(self.cadence_range_hz) != 2:
            raise ValueError(f"StepParams.cadence_range_hz = {self.cadence_range_hz!r} must be a pair (f_min, f_max)")
        c_lo, c_hi = self.cadence_range_hz
        if not (0.2 <= c_lo < c_hi <= 6.0):
            raise ValueError(
                f"StepParams.cadence_range_hz = {self.cadence_range_hz!r} must satisfy 0.2 <= f_min < f_max <= 6.0 Hz"
            )
        rng("window_s", self.window_s, 1.0, 30.0)
        if not self.window_s * c_lo >= 1.0:
            raise ValueError(
                f"StepParams.window_s = {self.window_s!r} must hold at least one slowest step period "
                f"(>= 1 / cadence_range_hz[0] = {1 / c_lo:.3g} s)"
            )
        rng("hop_s", self.hop_s, 0.0, self.window_s, lo_open=True)
        rng("min_periodicity", self.min_periodicity, 0.0, 1.0)
        rng("min_rms_mps2", self.min_rms_mps2, 0.0, 100.0)
        rng("max_rms_mps2", self.max_rms_mps2, self.min_rms_mps2, 1000.0, lo_open=True)
        rng("min_band_fraction", self.min_band_fraction, 0.0, 1.0)
        rng("threshold_factor", self.threshold_factor, 0.0, 10.0)
        rng("min_interval_s", self.min_interval_s, 0.0, 5.0)
        rng("interval_fraction", self.interval_fraction, 0.0, 1.0)
        rng("max_gap_s", self.max_gap_s, 0.0, 60.0, lo_open=True)
        rng("multiple_ratio", self.multiple_ratio, 0.0, 1.0, lo_open=True)
        rng("bout_gap_periods", self.bout_gap_periods, 1.5, 20.0)
        rng("stride_fold_min", self.stride_fold_min, -1.0, 1.0)
        rng("max_sinusoid_fraction", self.max_sinusoid_fraction, 0.0, 1.0, lo_open=True)
        rng("sinusoid_band_frac", self.sinusoid_band_frac, 0.0, 0.5)
        if self.max_rotation_fraction is not None:
            rng("max_rotation_fraction", self.max_rotation_fraction, 0.0, 1.0, lo_open=True)
        if self.min_swing_index is not None:
            rng("min_swing_index", self.min_swing_index, 0.0, 1.0, lo_open=True)
        k = self.sinusoid_median_windows
        if not (isinstance(k, (int, np.integer)) and not isinstance(k, bool) and 1 <= k <= 9 and k % 2 == 1):
            raise ValueError(f"StepParams.sinusoid_median_windows = {k!r} must be an odd integer in 1..9")
        if not isinstance(self.fill_gaps, bool):
            raise ValueError(f"StepParams.fill_gaps = {self.fill_gaps!r} must be True or False")
        rng("fill_threshold_factor", self.fill_threshold_factor, 0.0, self.threshold_factor)
        if self.bridge_gap_s is not None:
            rng("bridge_gap_s", self.bridge_gap_s, 0.0, 60.0, lo_open=True)
        if isinstance(self.min_bout_steps, bool) or not isinstance(self.min_bout_steps, int) or self.min_bout_steps < 1:
            raise ValueError(f"StepParams.min_bout_steps = {self.min_bout_steps!r} must be an integer >= 1")


@dataclass(frozen=True)
class Steps:
    """Detected steps and the diagnostics of the detector (read-only arrays).

    Attributes
    ----------
    t_s : ndarray (n,)
        Step times on the input clock (the peak of the gait signal, heel strike).
    cadence_hz : ndarray (n,)
        Step frequency at each step, ``1 / T`` with ``T`` the local step period.
    grid_t_s : ndarray (m,)
        Uniform grid of the diagnostics (rate ``fs_hz``).
    gait_mps2 : ndarray (m,)
        Band-passed gait signal ``x`` on the grid.
    threshold_mps2 : ndarray (m,)
        Adaptive peak threshold ``θ`` on the grid.
    walking : ndarray (m,) of bool
        Grid points classified as walking.
    window_t_s, window_periodicity, window_cadence_hz, window_rms_mps2 : ndarray (w,)
        Centre, ``r*``, ``1/τ*`` and RMS of each periodicity window.
    window_band_fraction : ndarray (w,)
        Share of each window's dynamic RMS that lies in the gait band.
    fs_hz : float
        Grid rate.
    window_sinusoid_fraction : ndarray (w,)
        Share ``ρ`` of each window's 3-D dynamic power in one linear sinusoid (NaN for scalar
        input); windows with ``ρ ≥ max_sinusoid_fraction`` are shaking.
    window_rotation_fraction : ndarray (w,)
        Share ``ρ_ω`` of each window's dynamic angular rate in one linear sinusoid at its step
        frequency (NaN without a usable gyroscope, or without a step period); windows whose
        median ``ρ_ω`` reaches ``max_rotation_fraction`` are shaking.
    window_swing_index : ndarray (w,)
        Swing index ``σ = min(r_a(T), −r_ω(T))`` (:func:`window_swing_index`) of the windows
        that need it: those whose median ``ρ`` reaches ``max_sinusoid_fraction`` and their
        neighbours (NaN elsewhere, and without a usable gyroscope, a step period or 3-axis
        input); windows whose median ``σ`` reaches ``min_swing_index`` are not shaking.
    bridged : ndarray (n,) of bool
        Steps added across a gap in the samples (``StepParams.bridge_gap_s``), not detected;
        empty: none was added.
    """

    t_s: np.ndarray
    cadence_hz: np.ndarray
    grid_t_s: np.ndarray
    gait_mps2: np.ndarray
    threshold_mps2: np.ndarray
    walking: np.ndarray
    window_t_s: np.ndarray
    window_periodicity: np.ndarray
    window_cadence_hz: np.ndarray
    window_rms_mps2: np.ndarray
    window_band_fraction: np.ndarray
    fs_hz: float
    window_sinusoid_fraction: np.ndarray = field(default_factory=lambda: np.zeros(0))
    window_rotation_fraction: np.ndarray = field(default_factory=lambda: np.zeros(0))
    window_swing_index: np.ndarray = field(default_factory=lambda: np.zeros(0))
    bridged: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))

    def __post_init__(self):
        for name in ("t_s", "cadence_hz", "grid_t_s", "gait_mps2", "threshold_mps2", "walking", "window_t_s",
                     "window_periodicity", "window_cadence_hz", "window_rms_mps2", "window_band_fraction",
                     "window_sinusoid_fraction", "window_rotation_fraction", "window_swing_index", "bridged"):
            a = np.array(getattr(self, name))
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def count(self) -> int:
        """Number of steps."""
        return int(self.t_s.shape[0])

    def __len__(self) -> int:
        return self.count


# ---------------------------------------------------------------------------------------------
# 1. box-average resampling


def box_resample(t_s: np.ndarray, values: np.ndarray, grid_t_s: np.ndarray) -> np.ndarray:
    """Average the piecewise-linear signal ``(t_s, values)`` over ``[t_k - Δ/2, t_k + Δ/2]``.

    ``Δ`` is the grid spacing.  With the cumulative trapezoid integral ``C(t)`` (linearly
    interpolated between samples), ``y_k = (C(t_k + Δ/2) - C(t_k - Δ/2)) / Δ``.  Outside the
    span of ``t_s`` the end values are held.  ``values`` is (n,) or (n, k); returns (m, k) or (m,).
    """
    t = np.asarray(t_s, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    one = v.ndim == 1
    v2 = v[:, None] if one else v
    g = np.asarray(grid_t_s, dtype=np.float64)
    if len(g) < 2:
        out = np.zeros((len(g), v2.shape[1]))
        for j in range(v2.shape[1]):
            out[:, j] = np.interp(g, t, v2[:, j])
        return out[:, 0] if one else out
    dt = (g[-1] - g[0]) / (len(g) - 1)
    # pad with the end values held for one grid step so the edge bins integrate a constant
    tp = np.concatenate([[t[0] - dt], t, [t[-1] + dt]])
    vp = np.vstack([v2[:1], v2, v2[-1:]])
    h = np.diff(tp)
    c = np.vstack([np.zeros((1, v2.shape[1])), np.cumsum(0.5 * (vp[1:] + vp[:-1]) * h[:, None], axis=0)])
    edges = np.concatenate([g - dt / 2, [g[-1] + dt / 2]])
    e = np.clip(edges, tp[0], tp[-1])
    # exact integral of the piecewise-linear signal up to each edge:
    # C(e) = C_j + v_j δ + (v_{j+1} - v_j) δ² / (2 h_j),  δ = e - t_j
    j = np.clip(np.searchsorted(tp, e, side="right") - 1, 0, len(tp) - 2)
    d = (e - tp[j])[:, None]
    slope = (vp[j + 1] - vp[j]) / h[j][:, None]
    ce = c[j] + vp[j] * d + 0.5 * slope * d * d
    width = np.diff(e)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.diff(ce, axis=0) / width[:, None]
    hold = width < 1e-12 * max(dt, 1e-300)
    if hold.any():
        out[hold] = np.column_stack([np.interp(g[hold], t, v2[:, k]) for k in range(v2.shape[1])])
    return out[:, 0] if one else out


def box_resample_reference(t_s, values, grid_t_s) -> np.ndarray:
    """Plain reference of :func:`box_resample`: trapezoid integral of each bin, bin by bin."""
    t = np.asarray(t_s, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    one = v.ndim == 1
    v2 = v[:, None] if one else v
    g = np.asarray(grid_t_s, dtype=np.float64)
    dt = (g[-1] - g[0]) / (len(g) - 1)
    out = np.empty((len(g), v2.shape[1]))
    for i, tk in enumerate(g):
        a, b = tk - dt / 2, tk + dt / 2
        inner = t[(t > a) & (t < b)]
        knots = np.concatenate([[a], inner, [b]])
        for j in range(v2.shape[1]):
            y = np.interp(knots, t, v2[:, j])
            out[i, j] = np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(knots)) / (b - a)
    return out[:, 0] if one else out


# ---------------------------------------------------------------------------------------------
# 3. windowed periodicity


def _window_starts(n: int, win: int, hop: int) -> np.ndarray:
    if n <= win:
        return np.array([0])
    starts = np.arange(0, n - win + 1, hop)
    if starts[-1] != n - win:
        starts = np.append(starts, n - win)
    return starts


def _local_max(r: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """Lags k in [lo, hi] where r has a local maximum (r[k-1] <= r[k] > r[k+1])."""
    hi = min(hi, len(r) - 2)
    lo = max(lo, 1)
    if hi < lo:
        return np.zeros(0, dtype=int)
    seg = r[lo - 1 : hi + 2]
    inner = seg[1:-1]
    return np.flatnonzero((inner >= seg[:-2]) & (inner > seg[2:])) + lo


def _pick_period(r: np.ndarray, lag_lo: int, lag_hi: int, *, multiple_ratio: float = 0.8,
                 fold_min: float = -0.3) -> tuple[float, float]:
    """Step period in one window from its normalised autocorrelation ``r``; ``(r*, lag)`` or ``(0, nan)``.

    The highest local maximum ``r*`` in ``[lag_lo, lag_hi]`` measures periodicity.  Its lag can
    be a multiple of the step period, so the shortest lag whose peak reaches
    ``multiple_ratio · r*`` is taken.  That lag can still be a *stride* (one cycle of both feet:
    with the phone on one leg the two steps differ).  Writing the window as harmonics of the
    candidate period ``T`` with powers ``P_k``, ``r(T/2) ∝ Σ (-1)^k P_k``: close to -1 for a
    one-event-per-period signal (``P_1`` dominant) and near or above 0 when the second harmonic —
    the other foot — is as strong.  The lag is halved when ``r(T/2) ≥ fold_min`` and ``T/2`` is
    still a human step period (then the local maximum near ``T/2`` gives the refined lag).
    """
    pk = _local_max(r, lag_lo, lag_hi)
    if len(pk) == 0:
        return 0.0, math.nan
    r_best = float(np.max(r[pk]))
    best = int(pk[np.argmax(r[pk] >= multiple_ratio * r_best)])
    y0, y1, y2 = r[best - 1], r[best], r[best + 1]
    den = y0 - 2 * y1 + y2
    lag = best + (float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5)) if den < 0 else 0.0)
    half = lag / 2.0
    if half >= lag_lo and np.interp(half, np.arange(len(r)), r) >= fold_min:
        tol = max(1.5, 0.15 * half)
        near = _local_max(r, int(math.floor(half - tol)), int(math.ceil(half + tol)))
        near = near[np.abs(near - half) <= tol]
        if len(near):
            h = int(near[np.argmax(r[near])])
            y0, y1, y2 = r[h - 1], r[h], r[h + 1]
            den = y0 - 2 * y1 + y2
            half = h + (float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5)) if den < 0 else 0.0)
        lag = half
    return r_best, float(lag)


def _norm_autocorr(w: np.ndarray, max_lag: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Unbiased normalised autocorrelation of each row of ``w`` (mean removed) for lags
    ``0 … max_lag`` (default all), and the rows' RMS."""
    win = w.shape[1]
    n_lag = win if max_lag is None else min(win, max_lag + 1)
    w = w - w.mean(axis=1, keepdims=True)
    nfft = sp_fft.next_fast_len(win + n_lag, real=True)  # no circular wrap for lags < n_lag
    spec = sp_fft.rfft(w, nfft, axis=1)
    ac = sp_fft.irfft(spec * np.conj(spec), nfft, axis=1)[:, :n_lag]
    e0 = ac[:, :1]
    with np.errstate(invalid="ignore", divide="ignore"):
        r = ac / e0 * (win / (win - np.arange(n_lag)))[None, :]
    r[~np.isfinite(r)] = 0.0
    return r, np.sqrt(np.maximum(e0[:, 0], 0.0) / win)


def _pick_periods(r: np.ndarray, lag_lo: int, lag_hi: int, *, multiple_ratio: float = 0.8,
                  fold_min: float = -0.3) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_pick_period` for every row of ``r`` (w, L) at once; returns ``(r_star, lag)``."""
    w, L = r.shape
    r_star = np.zeros(w)
    lag = np.full(w, np.nan)
    if L < 3:
        return r_star, lag
    k = np.arange(L)
    lm = np.zeros((w, L), dtype=bool)
    lm[:, 1:-1] = (r[:, 1:-1] >= r[:, :-2]) & (r[:, 1:-1] > r[:, 2:])
    hi = min(lag_hi, L - 2)
    lo = max(lag_lo, 1)
    if hi < lo:
        return r_star, lag
    band = lm & (k >= lo)[None, :] & (k <= hi)[None, :]
    has = band.any(axis=1)
    rb = np.where(band, r, -np.inf).max(axis=1)
    rows = np.flatnonzero(has)
    if len(rows) == 0:
        return r_star, lag
    rr, band, lm, rb = r[rows], band[rows], lm[rows], rb[rows]
    ii = np.arange(len(rows))

    def refine(idx):
        y0, y1, y2 = rr[ii, idx - 1], rr[ii, idx], rr[ii, idx + 1]
        den = y0 - 2 * y1 + y2
        with np.errstate(invalid="ignore", divide="ignore"):
            off = np.where(den < 0, np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5), 0.0)
        return idx + off

    best = np.argmax(band & (rr >= multiple_ratio * rb[:, None]), axis=1)
    lg = refine(best)
    half = lg / 2.0
    i0 = np.clip(np.floor(half).astype(int), 0, L - 2)
    fr = half - i0
    r_half = rr[ii, i0] * (1 - fr) + rr[ii, i0 + 1] * fr
    fold = (half >= lag_lo) & (r_half >= fold_min)
    tol = np.maximum(1.5, 0.15 * half)
    near = lm & (np.abs(k[None, :] - half[:, None]) <= tol[:, None])
    has_near = near.any(axis=1)
    h = np.argmax(np.where(near, rr, -np.inf), axis=1)
    h_ref = refine(np.clip(h, 1, L - 2))
    lg = np.where(fold, np.where(has_near, h_ref, half), lg)
    r_star[rows] = rb
    lag[rows] = lg
    return r_star, lag


def _harmonic_consistency(lag: np.ndarray, r_star: np.ndarray, walk_w: np.ndarray, reach: int,
                          tol: float = 0.1) -> np.ndarray:
    """Divide a walking window's period by ``k`` (2 or 3) when a walking window within ``reach``
    windows has a higher periodicity ``r*`` and ``τ / τ_n`` within ``tol`` of ``k`` (a window
    straddling a start or stop can lock onto a stride or a multiple of it; cadence does not
    change that fast)."""
    lag = lag.copy()
    w = len(lag)
    best_k = np.ones(w)
    best_r = np.full(w, -np.inf)
    for off in range(-reach, reach + 1):
        if off == 0:
            continue
        i = np.arange(max(0, -off), min(w, w - off))
        j = i + off
        ok = walk_w[i] & walk_w[j] & (r_star[j] > r_star[i]) & np.isfinite(lag[i]) & np.isfinite(lag[j])
        ratio = np.where(ok, lag[i] / np.where(ok, lag[j], 1.0), 0.0)
        k = np.round(ratio)
        hit = ok & (k >= 2) & (k <= 3) & (np.abs(ratio - k) <= tol * k) & (r_star[j] > best_r[i])
        best_k[i[hit]] = k[hit]
        best_r[i[hit]] = r_star[j][hit]
    return lag / best_k


def window_periodicity(x: np.ndarray, win: int, hop: int, lag_lo: int, lag_hi: int, **pick):
    """Normalised unbiased autocorrelation peak per window (vectorised: FFT and array picking).

    Returns ``(starts, r_star, lag_star, rms)``, one entry per window of ``win`` samples every
    ``hop`` (the last window ends at the last sample); ``pick`` goes to the period picker.
    """
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    win = min(win, n)
    starts = _window_starts(n, win, hop)
    idx = starts[:, None] + np.arange(win)[None, :]
    # only lags up to lag_hi + 2 matter to the picker (the fold looks at half of them)
    r, rms = _norm_autocorr(x[idx], lag_hi + 2)
    r_star, lag = _pick_periods(r, lag_lo, lag_hi, **pick)
    return starts, r_star, lag, rms


def window_periodicity_reference(x, win, hop, lag_lo, lag_hi, **pick):
    """Plain reference of :func:`window_periodicity`: direct sums lag by lag."""
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    win = min(win, n)
    starts = _window_starts(n, win, hop)

    def acf(seg):
        w = seg - seg.mean()
        e0 = float(np.dot(w, w))
        r = np.zeros(win)
        if e0 > 0:
            for tau in range(win):
                r[tau] = np.dot(w[: win - tau], w[tau:]) / e0 * win / (win - tau)
        return r, math.sqrt(e0 / win)

    r_star, lag, rms = [], [], []
    for s in starts:
        r, e = acf(x[s : s + win])
        a, b = _pick_period(r, lag_lo, lag_hi, **pick)
        r_star.append(a)
        lag.append(b)
        rms.append(e)
    return starts, np.array(r_star), np.array(lag), np.array(rms)


def window_sinusoid_fraction(a: np.ndarray, starts: np.ndarray, win: int, fs_hz: float, f_lo_hz: float,
                             band_frac: float = 0.15) -> np.ndarray:
    """Share of each window's 3-D dynamic power in one linearly polarised sinusoid (vectorised).

    For the window ``a[s : s + win]`` (k axes, mean removed, Hann taper ``h``) with spectrum
    ``X_f = Σ_n h_n a_n e^{-2πi f n / f_s}`` (k-vectors), the power ``P_f = ‖X_f‖²`` above
    ``f_lo_hz`` has its maximum at ``f*``; with ``B = {f : |f − f*| ≤ band_frac · f* + 0.3 Hz}``

    .. math:: ρ = λ_{max}\\big(\\mathrm{Re} \\textstyle\\sum_{f∈B} X_f X_f^H\\big) \\big/ \\sum_{f ≥ f_{lo}} P_f

    The real part of the cross-spectral matrix splits an elliptical motion (components in
    quadrature, as the vertical and forward accelerations of gait) over two eigenvalues, so ρ
    near 1 means one axis, one frequency: a phone shaken by hand.  Returns (w,) values in [0, 1]
    (0 for a window without dynamic power).
    """
    x, f = _window_spectra(a, starts, win, fs_hz)
    pw = np.sum(x.real ** 2 + x.imag ** 2, axis=2) * (f >= f_lo_hz)[None, :]
    total = pw.sum(axis=1)
    f_star = f[np.argmax(pw, axis=1)]
    in_b = (np.abs(f[None, :] - f_star[:, None]) <= band_frac * f_star[:, None] + 0.3) & (f >= f_lo_hz)[None, :]
    return _in_band_share(x, in_b, total)


def _window_spectra(x: np.ndarray, starts: np.ndarray, win: int, fs_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Hann-tapered spectra of the windows ``x[s : s + win]`` (mean removed): X (w, nf, k), f (nf,) Hz."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    win = min(int(win), x.shape[0])
    seg = x[np.asarray(starts)[:, None] + np.arange(win)[None, :]]  # (w, win, k)
    seg = seg - seg.mean(axis=1, keepdims=True)
    return sp_fft.rfft(seg * np.hanning(win)[None, :, None], axis=1), sp_fft.rfftfreq(win, 1.0 / fs_hz)


def _in_band_share(x: np.ndarray, in_b: np.ndarray, total: np.ndarray) -> np.ndarray:
    """``λ_max(Re Σ_{f∈B} X_f X_fᴴ) / total`` per window, in [0, 1] (0 where ``total`` is 0)."""
    # Re Σ_B X Xᴴ = Σ_B (Re X Re Xᵀ + Im X Im Xᵀ): one batched matrix product over [Re, Im] bins
    xr = np.concatenate([x.real, x.imag], axis=1)  # (w, 2 nf, k)
    wb = np.concatenate([in_b, in_b], axis=1)[:, :, None]
    c = np.matmul(np.swapaxes(xr * wb, 1, 2), xr)
    lam = np.linalg.eigvalsh(c)[:, -1]
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = np.where(total > 0, lam / total, 0.0)
    return np.clip(rho, 0.0, 1.0)


def median_of_neighbours(x: np.ndarray, k: int) -> np.ndarray:
    """Running median of ``k`` (odd) consecutive values, the window shrinking at the ends
    (``scipy.ndimage.median_filter`` would repeat the end values instead)."""
    x = np.asarray(x, dtype=float)
    h = int(k) // 2
    if h == 0 or x.size == 0:
        return x.copy()
    pad = np.concatenate([np.full(h, np.nan), x, np.full(h, np.nan)])
    view = np.lib.stride_tricks.sliding_window_view(pad, 2 * h + 1)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN neighbourhoods give NaN
        return np.nanmedian(view, axis=1)


def _reference_hann(x, win):
    """(x as (n, k) float, window length, sample index, symmetric Hann taper) for the references."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    win = min(int(win), x.shape[0])
    n = np.arange(win)
    return x, win, n, (0.5 - 0.5 * np.cos(2 * np.pi * n / (win - 1)) if win > 1 else np.ones(1))


def window_sinusoid_fraction_reference(a, starts, win, fs_hz, f_lo_hz, band_frac=0.15) -> np.ndarray:
    """Plain reference of :func:`window_sinusoid_fraction`: a DFT sum and a loop per window and bin."""
    a, win, n, h = _reference_hann(a, win)
    out = []
    for s in starts:
        w = a[s : s + win] - a[s : s + win].mean(axis=0)
        freqs, spec = [], []
        for m in range(win // 2 + 1):
            freqs.append(m * fs_hz / win)
            spec.append(np.sum((h * np.exp(-2j * np.pi * m * n / win))[:, None] * w, axis=0))
        p = [float(np.sum(np.abs(v) ** 2)) if fr >= f_lo_hz else 0.0 for fr, v in zip(freqs, spec)]
        total = sum(p)
        if total <= 0:
            out.append(0.0)
            continue
        f_star = freqs[int(np.argmax(p))]
        c = np.zeros((a.shape[1], a.shape[1]))
        for fr, v in zip(freqs, spec):
            if fr >= f_lo_hz and abs(fr - f_star) <= band_frac * f_star + 0.3:
                c += np.real(np.outer(v, np.conj(v)))
        out.append(min(1.0, max(0.0, float(np.linalg.eigvalsh(c)[-1]) / total)))
    return np.array(out)


def window_rotation_fraction(w: np.ndarray, starts: np.ndarray, win: int, fs_hz: float, centre_hz: np.ndarray,
                             f_lo_hz: float, band_frac: float = 0.15) -> np.ndarray:
    """Share of each window's dynamic angular rate in one linearly polarised sinusoid at a given
    frequency (vectorised).

    For the window ``w[s : s + N]`` (k axes, mean removed, Hann taper) with spectrum ``Ω_f`` on
    bins ``Δf = f_s / N`` apart and its own centre frequency ``f_c`` (``centre_hz``, one per
    window: the step frequency),

    .. math:: ρ_ω = λ_{max}\\big(\\mathrm{Re} \\textstyle\\sum_{f∈B} Ω_f Ω_f^H\\big)
       \\big/ \\sum_{f ≥ f_{lo}} \\lVert Ω_f\\rVert^2,
       \\qquad B = \\{f ≥ f_{lo} : |f − f_c| ≤ b f_c + 0.3\\ \\mathrm{Hz}\\} \\setminus S,

    (``b = band_frac``) where ``S = {f < f_c/2 + Δf}`` when the rotation reverses from one step to
    the next, ``r_ω(1/f_c) ≤ 0`` (:func:`window_lag_correlation` of ``w`` at the step period),
    and ``S = ∅`` when it repeats.  As :func:`window_sinusoid_fraction`, but the band is placed at
    ``f_c`` rather than at the strongest frequency: a phone rotated back and forth at ``f_c``
    about one axis gives ρ_ω near 1, rotation at another frequency (a leg's swing at half the
    step frequency) or over several axes gives less.

    ``S`` is the stride guard.  A tone puts most of its Hann-window power in the two bins within
    ``Δf`` of it, so the bins below ``f_c/2 + Δf`` carry a rotation at the stride frequency
    ``f_c/2``, and below ``f_c ≈ 1.57`` Hz (4 s windows, ``b = 0.15``) the band reaches them: a
    limb's sway, which turns the phone about one axis, looked like a rotation at ``f_c`` (ρ_ω ≈ 1
    at cadences up to 0.94 Hz, where the 0.5 Hz bin enters the band).  The spectrum cannot tell
    the two frequencies apart there; the time domain can: a rotation at ``f_c`` repeats every
    step period (``r_ω ≈ +1``, a shaking wrist), one at ``f_c/2`` reverses (``r_ω ≈ −1``, a
    swinging limb).  ``r_ω`` is computed only for the windows where ``S`` meets the band.

    Returns (m,) values in [0, 1]; NaN where ``centre_hz`` is not finite, 0 for a window without
    dynamic rotation.
    """
    fc = np.asarray(centre_hz, dtype=np.float64).reshape(-1)
    starts = np.asarray(starts).reshape(-1)
    x, f = _window_spectra(w, starts, win, fs_hz)  # (m windows, nf, k)
    n_win = min(int(win), np.asarray(w).shape[0])
    above = f >= f_lo_hz
    total = np.sum((x.real ** 2 + x.imag ** 2) * above[None, :, None], axis=(1, 2))
    ok = np.isfinite(fc)
    fcz = np.where(ok, fc, 0.0)
    half_width = band_frac * fcz + 0.3
    # the stride guard: S = {f < f_c/2 + Δf} matters where the band starts below f_c/2 + Δf
    guard_hz = fcz / 2.0 + fs_hz / n_win
    guard = ok & (fcz > 0) & (np.maximum(fcz - half_width, f_lo_hz) < guard_hz)
    if guard.any():
        i = np.flatnonzero(guard)
        r_w = window_lag_correlation(w, starts[i], n_win, fs_hz / fcz[i])
        guard[i[r_w > 0]] = False  # NaN (no lag in the window) is no repetition
    in_b = (np.abs(f[None, :] - fcz[:, None]) <= half_width[:, None]) & above[None, :]
    in_b &= ~(guard[:, None] & (f[None, :] < guard_hz[:, None]))
    return np.where(ok, _in_band_share(x, in_b, total), np.nan)


def window_rotation_fraction_reference(w, starts, win, fs_hz, centre_hz, f_lo_hz, band_frac=0.15) -> np.ndarray:
    """Plain reference of :func:`window_rotation_fraction`: a DFT sum and a loop per window and bin,
    the stride guard decided by :func:`window_lag_correlation_reference` on every window."""
    w, win, n, h = _reference_hann(w, win)
    out = []
    for s, fc in zip(starts, centre_hz):
        if not math.isfinite(fc):
            out.append(math.nan)
            continue
        seg = w[s : s + win] - w[s : s + win].mean(axis=0)
        repeats = fc <= 0 or window_lag_correlation_reference(w, [s], win, [fs_hz / fc])[0] > 0
        total = 0.0
        c = np.zeros((w.shape[1], w.shape[1]))
        for m in range(win // 2 + 1):
            fr = m * fs_hz / win
            if fr < f_lo_hz:
                continue
            v = np.sum((h * np.exp(-2j * np.pi * m * n / win))[:, None] * seg, axis=0)
            total += float(np.sum(np.abs(v) ** 2))
            stride_bin = fr < fc / 2 + fs_hz / win
            if abs(fr - fc) <= band_frac * fc + 0.3 and (repeats or not stride_bin):
                c += np.real(np.outer(v, np.conj(v)))
        out.append(0.0 if total <= 0 else min(1.0, max(0.0, float(np.linalg.eigvalsh(c)[-1]) / total)))
    return np.array(out, dtype=float)


def window_lag_correlation(v: np.ndarray, starts: np.ndarray, win: int, lag_samples: np.ndarray) -> np.ndarray:
    """Normalised unbiased autocorrelation of each window of a multi-axis signal at the window's own
    lag (vectorised).

    For the window ``v[s : s + N]`` (k axes, mean removed: ``u_n``) and its lag ``τ``

    .. math:: r(τ) = \\frac{N}{N-τ}\\,\\frac{\\sum_n u_n \\cdot u_{n+τ}}{\\sum_n \\lVert u_n\\rVert^2}

    (the sum of the axes' lagged products: independent of the device's orientation), linearly
    interpolated between ``⌊τ⌋`` and ``⌊τ⌋ + 1`` for a fractional lag, as :func:`window_periodicity`
    defines ``r`` for one axis.  Returns (w,) values: NaN where ``lag_samples`` is not finite or
    outside ``[0, N - 2]``, 0 for a window without dynamic signal.
    """
    v = np.asarray(v, dtype=np.float64)
    if v.ndim == 1:
        v = v[:, None]
    win = min(int(win), v.shape[0])
    starts = np.asarray(starts, dtype=int).reshape(-1)
    lag = np.asarray(lag_samples, dtype=np.float64).reshape(-1)
    n = np.arange(win)
    seg = v[starts[:, None] + n[None, :]]  # (w, N, k)
    seg = seg - seg.mean(axis=1, keepdims=True)
    e0 = np.sum(seg * seg, axis=(1, 2))
    ok = np.isfinite(lag) & (lag >= 0) & (lag <= win - 2)
    lz = np.where(ok, lag, 0.0)
    i0 = np.floor(lz).astype(int)
    frac = lz - i0

    def lagged(i):  # N / (N - i) Σ_n u_n · u_{n+i} for the integer lags i (w,)
        j = np.minimum(n[None, :] + i[:, None], win - 1)
        prod = np.sum(seg * np.take_along_axis(seg, j[:, :, None], axis=1), axis=2)
        return np.sum(np.where(n[None, :] < win - i[:, None], prod, 0.0), axis=1) * win / (win - i)

    num = (1.0 - frac) * lagged(i0) + frac * lagged(i0 + 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(e0 > 0, num / np.where(e0 > 0, e0, 1.0), 0.0)
    return np.where(ok, r, np.nan)


def window_lag_correlation_reference(v, starts, win, lag_samples) -> np.ndarray:
    """Plain reference of :func:`window_lag_correlation`: a dot product per window, axis and lag."""
    v = np.asarray(v, dtype=np.float64)
    if v.ndim == 1:
        v = v[:, None]
    win = min(int(win), v.shape[0])
    out = []
    for s, tau in zip(starts, lag_samples):
        if not (math.isfinite(tau) and 0 <= tau <= win - 2):
            out.append(math.nan)
            continue
        u = v[s : s + win] - v[s : s + win].mean(axis=0)
        e0 = float(np.sum(u * u))
        if e0 <= 0:
            out.append(0.0)
            continue

        def r(i):
            return sum(float(np.dot(u[: win - i, k], u[i:, k])) for k in range(u.shape[1])) / e0 * win / (win - i)

        i0 = int(math.floor(tau))
        out.append((1.0 - (tau - i0)) * r(i0) + (tau - i0) * r(i0 + 1))
    return np.array(out, dtype=float)


def window_swing_index(accel_mps2: np.ndarray, gyro_rads: np.ndarray, starts: np.ndarray, win: int,
                       lag_samples: np.ndarray) -> np.ndarray:
    """How much each window looks like a limb swinging once per stride: ``σ = min(r_a(T), −r_ω(T))``.

    ``r_a`` and ``r_ω`` are the 3-D autocorrelations (:func:`window_lag_correlation`) of the
    specific force and of the angular rate at the window's step period ``T`` (``lag_samples``).
    A phone swung by an arm or a leg turns one way on one step and back on the next (``r_ω(T)``
    near -1: rotation at the stride frequency) while its acceleration repeats every step
    (``r_a(T)`` near +1: the pendulum's tension ``g cos θ + r θ̇²`` peaks twice per swing), so
    ``σ`` is near 1.  A shaken phone translates and turns at one frequency, so ``r_a`` and ``r_ω`` have
    the same sign and ``σ ≤ 0``; a phone that does not turn has ``r_ω ≈ 0``.  NaN where either
    correlation is (no lag).
    """
    r_a = window_lag_correlation(accel_mps2, starts, win, lag_samples)
    r_w = window_lag_correlation(gyro_rads, starts, win, lag_samples)
    return np.minimum(r_a, -r_w)


# ---------------------------------------------------------------------------------------------
# 4. peak picking


def _fill_gaps(keep: np.ndarray, low: np.ndarray, x: np.ndarray, period: np.ndarray, *,
               gap_periods: tuple[float, float] = (1.6, 2.4), tol_periods: float = 0.25) -> np.ndarray:
    """Add one step in each interval of about two local step periods between accepted steps.

    An interval ``k_{i+1} - k_i`` within ``gap_periods`` of the local period ``T`` (mean at its
    ends) misses one step: the highest peak of ``low`` (the local maxima above the lower fill
    threshold) within ``tol_periods · T`` of its midpoint is added.  ``keep`` and ``low`` are
    sorted sample indices; returns the sorted union.
    """
    if len(keep) < 2 or len(low) == 0:
        return keep
    d = np.diff(keep)
    T = 0.5 * (period[keep[:-1]] + period[keep[1:]])
    g = np.flatnonzero((d >= gap_periods[0] * T) & (d <= gap_periods[1] * T))
    if len(g) == 0:
        return keep
    mid = 0.5 * (keep[g] + keep[g + 1])
    a = np.searchsorted(low, mid - tol_periods * T[g], side="left")
    b = np.searchsorted(low, mid + tol_periods * T[g], side="right")
    add = [int(low[i + int(np.argmax(x[low[i:j]]))]) for i, j in zip(a, b) if j > i]
    if not add:
        return keep
    return np.union1d(keep, np.array(add, dtype=keep.dtype))


def _greedy_spacing(cand: np.ndarray, height: np.ndarray, spacing: np.ndarray) -> np.ndarray:
    """Accept candidates highest first unless an accepted one is closer than its spacing (samples)."""
    order = np.argsort(-height, kind="stable")
    accepted = np.zeros(len(cand), dtype=bool)
    acc_pos: list[int] = []
    for i in order:
        p = cand[i]
        d = spacing[i]
        j = bisect.bisect_left(acc_pos, p)
        if j < len(acc_pos) and acc_pos[j] - p < d:
            continue
        if j > 0 and p - acc_pos[j - 1] < d:
            continue
        acc_pos.insert(j, p)
        accepted[i] = True
    return np.flatnonzero(accepted)


# ---------------------------------------------------------------------------------------------
# public API


GRAVITY_FREE_MPS2 = 3.0  # median |2 s mean of a| below this: the input has no gravity


def _principal_component(a: np.ndarray, fs_hz: float, window_s: float) -> np.ndarray:
    """Gravity-free input: project on the local axis of largest variance (the vertical while walking).

    The 3x3 covariance is smoothed over ``window_s``; its principal eigenvector (a few vectorised
    power iterations) is kept sign-continuous from sample to sample.  The smoothing is never longer
    than the input (``np.convolve(..., mode="same")`` would return the kernel's length).
    """
    n = max(1, min(int(round(window_s * fs_hz)), len(a)))
    a = a - a.mean(axis=0)
    k = np.ones(n) / n
    cov = np.empty((len(a), 3, 3))
    for i in range(3):
        for j in range(i, 3):
            c = np.convolve(a[:, i] * a[:, j], k, mode="same")
            cov[:, i, j] = cov[:, j, i] = c
    e = np.tile(np.array([0.577, 0.577, 0.577]), (len(a), 1))
    for _ in range(12):
        e = np.einsum("nij,nj->ni", cov, e)
        e /= np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-12)
    flip = np.concatenate([[1.0], np.sign(np.sum(e[1:] * e[:-1], axis=1))])
    flip[flip == 0] = 1.0
    e *= np.cumprod(flip)[:, None]
    return np.sum(a * e, axis=1)


def _clean(t_s, accel_mps2, *, name="accel_mps2", zero_rows=True):
    """Finite, sorted, duplicate-free samples; all-zero rows dropped when ``zero_rows``."""
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    a = np.asarray(accel_mps2, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] != t.shape[0] or a.shape[1] not in (1, 3):
        what = "(n, 3) (or (n,) magnitude)" if name == "accel_mps2" else "(n, 3)"
        t_name = "t_s" if name == "accel_mps2" else "gyro_t_s"
        raise ValueError(f"{name} must be {what} with n = len({t_name}) = {t.shape[0]}, got {a.shape}")
    ok = np.isfinite(t) & np.all(np.isfinite(a), axis=1)
    if zero_rows:
        ok &= ~np.all(a == 0.0, axis=1)
    t, a = t[ok], a[ok]
    if len(t) > 1 and np.any(np.diff(t) <= 0):
        order = np.argsort(t, kind="stable")
        t, a = t[order], a[order]
        keep = np.concatenate([[True], np.diff(t) > 0])
        t, a = t[keep], a[keep]
    return t, a


def _gyro_on_grid(gyro_t_s, gyro_rads, grid: np.ndarray, p: StepParams):
    """The gyroscope box-averaged onto the step grid and the grid points it covers (a sample within
    ``max_gap_s``), or ``None`` when it is missing, too short or too slow to show a rotation at
    the fastest cadence's band edge (``2 (f_max (1 + b) + 0.3)`` Hz)."""
    t, w = _clean(gyro_t_s, gyro_rads, name="gyro_rads", zero_rows=False)
    if w.shape[1] != 3:
        raise ValueError(f"gyro_rads must be (n, 3) with n = len(gyro_t_s) = {len(t)}, got {w.shape}")
    if len(t) < 4:
        return None
    need_hz = 2.0 * (p.cadence_range_hz[1] * (1.0 + p.sinusoid_band_frac) + 0.3)
    if 1.0 / float(np.median(np.diff(t))) < need_hz:
        return None
    j = np.searchsorted(t, grid)
    gap = np.minimum(np.abs(grid - t[np.clip(j - 1, 0, len(t) - 1)]), np.abs(t[np.clip(j, 0, len(t) - 1)] - grid))
    return box_resample(t, w, grid), gap <= p.max_gap_s


def _empty(fs_hz: float) -> Steps:
    z = np.zeros(0)
    return Steps(z, z, z, z, z, np.zeros(0, bool), z, z, z, z, z, fs_hz)


def detect_steps(t_s, accel_mps2, params: StepParams | None = None, *, gyro_t_s=None, gyro_rads=None) -> Steps:
    """Detect steps in a tri-axial accelerometer stream (any rate, placement, orientation).

    Parameters
    ----------
    t_s : array_like (n,)
        Sample times, seconds (need not be uniform or sorted; duplicates are dropped).
    accel_mps2 : array_like (n, 3)
        Acceleration in the device frame, m/s², with or without gravity (the band-pass removes
        it).  A 1-D array is taken as a ready-made scalar gait signal.
    params : StepParams, optional
        Detector settings; defaults when omitted.
    gyro_t_s, gyro_rads : array_like (k,), (k, 3), optional
        The gyroscope of the same device on the same clock (rad/s, device frame; bias is
        harmless): with it, windows whose rotation is one sinusoid at the step frequency are
        shaking (``max_rotation_fraction``).  Give both or neither; without them (or where the
        gyroscope has gaps) the result is that of the accelerometer alone.

    Returns
    -------
    Steps
        Step times, cadence at each step and diagnostics.  Empty when the stream is shorter than
        one periodicity window or no walking is found.

    Notes
    -----
    See the module docstring for the five stages and their equations.
    """
    p = params or StepParams()
    if (gyro_t_s is None) != (gyro_rads is None):
        raise ValueError("gyro_t_s and gyro_rads go together: give both or neither")
    t, a = _clean(t_s, accel_mps2)
    fs = float(p.fs_hz)
    win = int(round(p.window_s * fs))
    if len(t) < 4 or (t[-1] - t[0]) * fs < win / 2:
        return _empty(fs)
    src_hz = 1.0 / float(np.median(np.diff(t)))
    if src_hz < 2.0 * p.band_hz[1]:
        warn(f"accelerometer sampled at {src_hz:.3g} Hz, too slowly to see steps (needs >= {2 * p.band_hz[1]:g} Hz); "
             "no steps detected")
        return _empty(fs)
    grid = uniform_grid(t[0], t[-1], fs)
    if len(grid) < 16:
        return _empty(fs)
    # validity: a grid point needs a sample within max_gap_s and no gap over 2 max_gap_s around it
    j = np.searchsorted(t, grid)
    prev = t[np.clip(j - 1, 0, len(t) - 1)]
    nxt = t[np.clip(j, 0, len(t) - 1)]
    gap = np.minimum(np.abs(grid - prev), np.abs(nxt - grid))
    span = nxt - prev
    valid = (gap <= p.max_gap_s) & (span <= 2 * p.max_gap_s)

    ag = box_resample(t, a, grid)
    gravity_free = False
    if ag.shape[1] == 3:  # the slow part of the specific force is gravity, ~9.8 m/s², unless removed
        kw = max(1, int(round(2.0 * fs)))
        slow = np.column_stack([np.convolve(ag[:, k], np.ones(kw) / kw, mode="same") for k in range(3)])
        gravity_free = float(np.median(np.linalg.norm(slow, axis=1))) < GRAVITY_FREE_MPS2
    if ag.shape[1] == 1:
        raw = ag[:, 0]
    elif gravity_free:
        raw = _principal_component(ag, fs, p.window_s)
    elif p.signal == "magnitude":
        raw = np.sqrt(np.sum(ag * ag, axis=1))
    else:
        sos_g = sps.butter(2, p.gravity_hz, btype="lowpass", fs=fs, output="sos")
        gl = sps.sosfiltfilt(sos_g, ag, axis=0, padtype="even")
        gn = gl / np.maximum(np.linalg.norm(gl, axis=1, keepdims=True), 1e-9)
        raw = np.sum(ag * gn, axis=1)
    sos = sps.butter(p.filter_order, p.band_hz, btype="bandpass", fs=fs, output="sos")
    pad = min(len(raw) - 1, int(3 * fs / p.band_hz[0]))
    x = sps.sosfiltfilt(sos, raw - np.median(raw), padtype="even", padlen=pad)
    x = np.where(valid, x, 0.0)

    # 3. periodicity windows
    hop = max(1, int(round(p.hop_s * fs)))
    lag_lo = max(2, int(math.floor(fs / p.cadence_range_hz[1])))
    lag_hi = int(math.ceil(fs / p.cadence_range_hz[0]))
    starts, r_star, lag, rms = window_periodicity(
        x, win, hop, lag_lo, lag_hi, multiple_ratio=p.multiple_ratio, fold_min=p.stride_fold_min
    )
    wlen = min(win, len(x))
    cv = np.concatenate([[0], np.cumsum(valid)])
    win_valid = (cv[starts + wlen] - cv[starts]) >= 0.9 * wlen
    cad = fs / lag
    # share of the signal's dynamic power inside the gait band (shaking puts it above the band)
    c1 = np.concatenate([[0.0], np.cumsum(raw - raw.mean())])
    c2 = np.concatenate([[0.0], np.cumsum((raw - raw.mean()) ** 2)])
    m1 = (c1[starts + wlen] - c1[starts]) / wlen
    var_total = np.maximum((c2[starts + wlen] - c2[starts]) / wlen - m1 * m1, 1e-12)
    band_fraction = np.minimum(rms / np.sqrt(var_total), 1.0)
    gyro = None
    if gyro_t_s is not None and p.max_rotation_fraction is not None:
        gyro = _gyro_on_grid(gyro_t_s, gyro_rads, grid, p)
    if gyro is not None:  # the gyroscope's samples on the grid, and the windows it covers
        wg, g_ok = gyro
        cg = np.concatenate([[0], np.cumsum(g_ok)])
        covered = (cg[starts + wlen] - cg[starts]) >= 0.9 * wlen
    swing = np.full(len(starts), np.nan)
    if ag.shape[1] == 3:
        sinus = window_sinusoid_fraction(ag, starts, wlen, fs, p.band_hz[0], p.sinusoid_band_frac)
        not_shaking = median_of_neighbours(sinus, p.sinusoid_median_windows) < p.max_sinusoid_fraction
        if gyro is not None and p.min_swing_index is not None and not not_shaking.all():
            # a limb swinging once per stride (the gyroscope shows it) puts its tension on one axis
            # at the step frequency: walking, whatever the polarisation of the acceleration.  Only
            # the windows called shaking and their neighbours (for the median) need the index.
            h = p.sinusoid_median_windows // 2
            near = np.pad(~not_shaking, h)
            near = np.lib.stride_tricks.sliding_window_view(near, 2 * h + 1).any(axis=1)
            need = np.flatnonzero(near & covered & np.isfinite(lag))
            swing[need] = window_swing_index(ag, wg, starts[need], wlen, lag[need])
            with np.errstate(invalid="ignore"):  # NaN (no gyroscope there, no period) is no swing
                not_shaking |= median_of_neighbours(swing, p.sinusoid_median_windows) >= p.min_swing_index
    else:  # a scalar signal cannot show polarisation; the band fraction alone rejects shaking
        sinus = np.full(len(starts), np.nan)
        not_shaking = np.ones(len(starts), dtype=bool)
    walk_w = (
        not_shaking
        & win_valid
        & (r_star >= p.min_periodicity)
        & (rms >= p.min_rms_mps2)
        & (rms <= p.max_rms_mps2)
        & (band_fraction >= p.min_band_fraction)
        & np.isfinite(cad)
        & (cad >= p.cadence_range_hz[0])
        & (cad <= p.cadence_range_hz[1])
    )
    reach = max(1, int(round(p.window_s / p.hop_s)))
    rot = np.full(len(starts), np.nan)
    if gyro is not None:
        # a wrist shaking the phone turns it about one axis at the frequency it is counted at; the
        # step frequency is the one the walking windows agree on (a window locked onto a stride
        # would see a leg's swing there)
        f_c = fs / _harmonic_consistency(lag, r_star, walk_w, reach)
        rot = window_rotation_fraction(wg, starts, wlen, fs, np.where(covered, f_c, np.nan), p.band_hz[0],
                                       p.sinusoid_band_frac)
        with np.errstate(invalid="ignore"):  # NaN (no gyroscope there, no period) is never shaking
            turned = median_of_neighbours(rot, p.sinusoid_median_windows) >= p.max_rotation_fraction
        # periodic windows the gyroscope calls shaking (not those without a step period to judge)
        turned &= (r_star >= p.min_periodicity) & (cad >= p.cadence_range_hz[0]) & (cad <= p.cadence_range_hz[1])
        walk_w &= ~turned
    else:
        turned = np.zeros(len(starts), dtype=bool)
    centres = starts + wlen / 2.0
    # walking mask: union of walking windows (difference array)
    d = np.zeros(len(x) + 1)
    np.add.at(d, starts[walk_w], 1)
    np.add.at(d, np.minimum(starts[walk_w] + wlen, len(x)), -1)
    walking = (np.cumsum(d)[:-1] > 0) & valid
    if turned.any():  # a walking window reaching into a shake does not carry its steps there
        nearest = np.searchsorted(0.5 * (centres[1:] + centres[:-1]), np.arange(len(x)))
        walking &= ~turned[nearest]

    # local step period (samples) from the walking windows (0.5 s when there are none)
    # a window straddling a start or a stop can lock onto a stride or a multiple of it
    lag = _harmonic_consistency(lag, r_star, walk_w, reach)
    cad = fs / lag
    if walk_w.any():
        period = np.interp(np.arange(len(x)), centres[walk_w], lag[walk_w])
    else:
        period = np.full(len(x), fs / 2.0)

    # 4. candidate peaks above the adaptive threshold: a fraction of the gait amplitude of the
    # walking windows around (the noise of a still phone next to a walking bout stays below it)
    kk = np.arange(len(x))
    # local amplitude: median |x| of each window (the RMS of a sinusoid, robust to transients),
    # between window centres
    local = np.interp(kk, centres, np.median(np.abs(x[starts[:, None] + np.arange(wlen)[None, :]]), axis=1))
    walk_rms = np.interp(kk, centres[walk_w], rms[walk_w]) if walk_w.any() else local
    scale = np.maximum(walk_rms, local)
    thr = p.threshold_factor * scale
    is_pk = np.zeros(len(x), dtype=bool)
    is_pk[1:-1] = (x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:])
    cand = np.flatnonzero(is_pk & walking & (x > thr))
    if len(cand) == 0:
        return Steps(np.zeros(0), np.zeros(0), grid, x, thr, walking, grid[0] + centres / fs, r_star, cad, rms,
                     band_fraction, fs, sinus, rot, swing)
    spacing = np.maximum(p.min_interval_s * fs, p.interval_fraction * period[cand])
    keep = cand[_greedy_spacing(cand, x[cand], spacing)]
    keep.sort()
    if p.fill_gaps:  # one step missed in a two-period interval (the weaker foot of an asymmetric gait)
        low = np.flatnonzero(is_pk & walking & (x > p.fill_threshold_factor * scale))
        keep = _fill_gaps(keep, low, x, period)

    # bouts: split where an interval exceeds bout_gap_periods local step periods
    if len(keep):
        brk = np.diff(keep) > p.bout_gap_periods * np.maximum(period[keep[1:]], period[keep[:-1]])
        seg = np.concatenate([[0], np.cumsum(brk)])
        sizes = np.bincount(seg)
        keep = keep[sizes[seg] >= p.min_bout_steps]

    # sub-sample peak refinement (parabola through the three samples)
    y0, y1, y2 = x[keep - 1], x[keep], x[keep + 1]
    den = y0 - 2 * y1 + y2
    with np.errstate(invalid="ignore", divide="ignore"):
        off = np.where(den < 0, 0.5 * (y0 - y2) / den, 0.0)
    t_steps = grid[0] + (keep + np.clip(off, -0.5, 0.5)) / fs
    cadence = fs / period[keep]
    bridged = np.zeros(0, bool)
    if p.bridge_gap_s is not None:
        gaps = sensor_gaps(t, p.max_gap_s)
        gaps = gaps[gaps[:, 1] - gaps[:, 0] <= p.bridge_gap_s]
        if len(gaps):
            t_steps, cadence, bridged = bridge_sensor_gaps(t_steps, cadence, gaps, reach_periods=p.bout_gap_periods)
            if not bridged.any():
                bridged = np.zeros(0, bool)
    return Steps(t_steps, cadence, grid, x, thr, walking, grid[0] + centres / fs, r_star, cad, rms, band_fraction, fs,
                 sinus, rot, swing, bridged)


def bridge_sensor_gaps(t_steps_s: np.ndarray, cadence_hz: np.ndarray, gaps: np.ndarray, *, reach_periods: float = 2.5,
                       max_cadence_change: float = 0.3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps across the gaps of a sensor stream that the walk went on through.

    For a gap ``(g_0, g_1)`` (:func:`pdr.resample.sensor_gaps`), with ``t_a`` the last step
    before it and ``t_b`` the first after it, periods ``T_a = 1/f_a`` and ``T_b = 1/f_b``: when
    ``g_0 − t_a ≤ reach · T_a``, ``t_b − g_1 ≤ reach · T_b`` and ``|T_a − T_b| ≤ c · T̄`` (the same
    gait on both sides, ``T̄ = (T_a + T_b) / 2``, ``c`` = ``max_cadence_change``), the
    ``n = round((t_b − t_a) / T̄) − 1`` steps the samples lost are put evenly between ``t_a`` and
    ``t_b``, at cadence ``1 / T̄``.

    Returns ``(t_s, cadence_hz, bridged)``, sorted by time; ``bridged`` marks the added steps.
    """
    t = np.asarray(t_steps_s, float).reshape(-1)
    f = np.asarray(cadence_hz, float).reshape(-1)
    if t.shape != f.shape:
        raise ValueError(f"t_steps_s and cadence_hz must have one shape, got {t.shape} and {f.shape}")
    new_t, new_f = [], []
    for g0, g1 in np.asarray(gaps, float).reshape(-1, 2):
        a = int(np.searchsorted(t, g0, side="right")) - 1
        b = int(np.searchsorted(t, g1, side="left"))
        if a < 0 or b >= t.size or not (f[a] > 0 and f[b] > 0):
            continue
        ta, tb = 1.0 / f[a], 1.0 / f[b]
        mean = 0.5 * (ta + tb)
        if g0 - t[a] > reach_periods * ta or t[b] - g1 > reach_periods * tb or abs(ta - tb) > max_cadence_change * mean:
            continue
        n = int(round((t[b] - t[a]) / mean)) - 1
        if n >= 1 and b == a + 1:
            new_t.append(t[a] + (t[b] - t[a]) * np.arange(1, n + 1) / (n + 1))
            new_f.append(np.full(n, 1.0 / mean))
    if not new_t:
        return t, f, np.zeros(t.size, bool)
    tt = np.concatenate([t, *new_t])
    ff = np.concatenate([f, *new_f])
    mark = np.concatenate([np.zeros(t.size, bool), np.ones(tt.size - t.size, bool)])
    order = np.argsort(tt, kind="stable")
    return tt[order], ff[order], mark[order]


def detect_steps_in(recording: Recording, params: StepParams | None = None) -> Steps:
    """:func:`detect_steps` on a recording's specific force (else its linear acceleration), with
    its gyroscope when it has one.

    Raises
    ------
    DataError
        When the recording has no accelerometer, linear acceleration or gravity stream.
    """
    from .recording import GYROSCOPE, LINEAR_ACCELERATION

    sf = recording.specific_force()
    if sf is None and recording.has(LINEAR_ACCELERATION):
        sf = recording.sensors[LINEAR_ACCELERATION]
    if sf is None:
        raise DataError(
            "the recording has no accelerometer (nor linear acceleration) data; steps need one",
            recording.source or None,
        )
    if recording.has(GYROSCOPE):
        g = recording.sensors[GYROSCOPE]
        return detect_steps(sf.t_s, sf.values, params, gyro_t_s=g.t_s, gyro_rads=g.values)
    return detect_steps(sf.t_s, sf.values, params)
