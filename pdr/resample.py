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


def sensor_gaps(t_s: np.ndarray, min_gap_s: float) -> np.ndarray:
    """The gaps of a sensor stream: ``(k, 2)`` array of ``(t_before, t_after)``, the consecutive
    samples more than ``min_gap_s`` apart (a phone that stopped logging for a moment; a
    linear interpolation across one invents what happened there)."""
    if not min_gap_s > 0:
        raise ValueError(f"min_gap_s must be > 0 s, got {min_gap_s!r}")
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    if t.size < 2:
        return np.zeros((0, 2))
    k = np.flatnonzero(np.diff(t) > min_gap_s)
    return np.column_stack([t[k], t[k + 1]])


def segment_index(t_s: np.ndarray, gaps: np.ndarray) -> np.ndarray:
    """Segment number of each time ``t_s`` between the ``gaps`` of :func:`sensor_gaps` (0 before
    the first gap; a time inside a gap belongs to the segment after it)."""
    gaps = np.asarray(gaps, dtype=np.float64).reshape(-1, 2)
    return np.searchsorted(gaps[:, 0], np.asarray(t_s, dtype=np.float64), side="left").astype(np.int64) if len(gaps) else \
        np.zeros(np.shape(t_s), np.int64)
