"""Resampling onto a uniform time grid (algorithms that filter need one; files never give one)."""

from __future__ import annotations

import numpy as np

from .recording import SensorSeries


def uniform_grid(t_start_s: float, t_end_s: float, fs_hz: float) -> np.ndarray:
    """Times ``t_start_s + k / fs_hz`` for k = 0, 1, ... up to ``t_end_s`` inclusive."""
    if not fs_hz > 0:
        raise ValueError(f"fs_hz must be > 0, got {fs_hz!r}")
    n = int(np.floor((t_end_s - t_start_s) * fs_hz + 1e-9)) + 1
    return t_start_s + np.arange(max(n, 0)) / fs_hz


def resample_linear(series: SensorSeries, t_s: np.ndarray) -> np.ndarray:
    """Linear interpolation of every column of ``series`` at times ``t_s``; returns (len(t_s), k).

    Outside the series' span the end values are held.
    """
    t_s = np.asarray(t_s, dtype=np.float64)
    return np.column_stack([np.interp(t_s, series.t_s, series.values[:, k]) for k in range(series.values.shape[1])])
