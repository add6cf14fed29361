"""Steps on stairs, from the barometer.

The stride profile is for level walking; on stairs a step covers one tread, about 0.29 m
horizontally (building codes ask 0.25-0.32 m), whatever the cadence: a synthetic flight walked
with the level profile came out 136 % too long.  A phone's barometer sees the climb: near the
ground the altitude follows the international barometric formula

    h = 44330.8 m · (1 − (p / p₀)^0.190263)        (p, p₀ in hPa; about −8.4 m per hPa),

and a step that rises or falls by more than :data:`STAIR_RISE_PER_STEP_M` is on stairs — a riser
is 0.15-0.19 m, while a 10 % ramp walked at a 0.7 m stride climbs 0.07 m per step.  The rise per
step at step ``k`` is ``(h(t_k + W/2) − h(t_k − W/2)) / n_W``, with ``h`` the pressure's altitude
averaged over :data:`PRESSURE_SMOOTH_S` (a phone barometer's noise is 0.1-0.4 m) and ``n_W`` the
steps in the window ``W``; a stretch of fewer than :data:`MIN_STAIR_STEPS` such steps in a row (a
door slamming, the air conditioning) is not stairs.
"""

from __future__ import annotations

import numpy as np

STAIR_RISE_PER_STEP_M = 0.10
STAIR_TREAD_M = 0.29
PRESSURE_SMOOTH_S = 2.0
STAIR_WINDOW_S = 4.0
MIN_STAIR_STEPS = 4

__all__ = ["STAIR_TREAD_M", "altitude_m", "flight_climbs_m", "stair_steps"]


def altitude_m(pressure_hpa: np.ndarray, reference_hpa: float | None = None) -> np.ndarray:
    """``h = 44330.8 (1 − (p / p₀)^0.190263)`` metres above the reference pressure (default: the first sample)."""
    p = np.asarray(pressure_hpa, float)
    p0 = float(p[0]) if reference_hpa is None else float(reference_hpa)
    if not (np.isfinite(p0) and p0 > 0):
        raise ValueError(f"reference pressure {p0!r} hPa must be a positive number")
    return 44330.8 * (1.0 - (np.maximum(p, 1e-9) / p0) ** 0.190263)


def _smoothed_altitude(pressure_t_s, pressure_hpa):
    tp = np.asarray(pressure_t_s, float).reshape(-1)
    p = np.asarray(pressure_hpa, float).reshape(-1)
    ok = np.isfinite(tp) & np.isfinite(p) & (p > 0)
    tp, p = tp[ok], p[ok]
    if tp.size < 3:
        return None, None
    grid = np.arange(tp[0], tp[-1], 0.1)
    h = np.interp(grid, tp, altitude_m(p))
    k = max(1, int(round(PRESSURE_SMOOTH_S / 0.1)))
    return grid, np.convolve(np.pad(h, (k // 2, k - 1 - k // 2), mode="edge"), np.ones(k) / k, mode="valid")


def flight_climbs_m(step_t_s: np.ndarray, on_stairs: np.ndarray, pressure_t_s: np.ndarray, pressure_hpa: np.ndarray,
                    window_s: float = STAIR_WINDOW_S) -> np.ndarray:
    """The altitude change (m, + up) over each flight: each run of steps on stairs, from half a
    window before its first step to half a window after its last (the rise per step of
    :func:`stair_steps` reads a window, so the flight's first and last steps are only partly in it)."""
    t = np.asarray(step_t_s, float).reshape(-1)
    on = np.asarray(on_stairs, bool).reshape(-1)
    grid, h = _smoothed_altitude(pressure_t_s, pressure_hpa)
    if grid is None or not on.any():
        return np.zeros(0)
    edges = np.flatnonzero(np.diff(np.r_[0, on.astype(np.int8), 0])).reshape(-1, 2)
    a = np.clip(t[edges[:, 0]] - window_s / 2, grid[0], grid[-1])
    b = np.clip(t[edges[:, 1] - 1] + window_s / 2, grid[0], grid[-1])
    return np.interp(b, grid, h) - np.interp(a, grid, h)


def stair_steps(step_t_s: np.ndarray, pressure_t_s: np.ndarray, pressure_hpa: np.ndarray, *,
                window_s: float = STAIR_WINDOW_S, min_rise_m: float = STAIR_RISE_PER_STEP_M,
                min_steps: int = MIN_STAIR_STEPS) -> tuple[np.ndarray, np.ndarray]:
    """Which steps are on stairs (module notes) and each step's rise (m, + up), from the barometer.

    Returns ``(on_stairs (n,) bool, rise_m (n,))``; steps outside the pressure's span are level
    (rise NaN).  ``pressure_t_s`` need not be uniform; at least 3 samples are needed (else all
    level)."""
    t = np.asarray(step_t_s, float).reshape(-1)
    tp = np.asarray(pressure_t_s, float).reshape(-1)
    p = np.asarray(pressure_hpa, float).reshape(-1)
    if not (window_s > 0 and min_rise_m > 0 and min_steps >= 1):
        raise ValueError(f"window_s = {window_s!r}, min_rise_m = {min_rise_m!r} must be > 0 and min_steps = "
                         f"{min_steps!r} >= 1")
    rise = np.full(t.size, np.nan)
    on = np.zeros(t.size, bool)
    grid, h = _smoothed_altitude(tp, p)
    if t.size == 0 or grid is None or grid[-1] - grid[0] < window_s:
        return on, rise
    lo, hi = t - window_s / 2, t + window_s / 2
    inside = (lo >= grid[0]) & (hi <= grid[-1])
    n_w = np.searchsorted(t, hi, side="right") - np.searchsorted(t, lo, side="left")
    dh = np.interp(hi, grid, h) - np.interp(lo, grid, h)
    rise[inside] = dh[inside] / np.maximum(n_w[inside], 1)
    cand = inside & (np.abs(np.nan_to_num(rise)) >= min_rise_m)
    # runs of at least min_steps candidate steps of one sign
    sign = np.sign(np.nan_to_num(rise)) * cand
    start = 0
    for j in range(1, t.size + 1):
        if j == t.size or sign[j] != sign[start]:
            if sign[start] != 0 and j - start >= min_steps:
                on[start:j] = True
            start = j
    return on, rise
