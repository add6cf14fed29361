"""Displacement events: what the dead-reckoning tracker hands to the CLIPS grid (Section IV-C).

"Every time a distance equal to the distance between two coordinates on the grid (2 m) is
traveled by the user, the path tracking module records the user's direction of movement."
One :class:`Displacement` is one such record: the walked vector since the previous event with its
uncertainty, in metres, x east, y north.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Displacement:
    """Walked vector between two events.

    Attributes
    ----------
    t_s : float
        Time of the event (end of the walked segment), recording clock.
    dx_m, dy_m : float
        Displacement east and north since the previous event.
    cov_m2 : tuple[tuple[float, float], tuple[float, float]]
        2x2 covariance of (dx_m, dy_m) for this segment alone, m².
    heading_deg : float
        Mean walking heading over the segment, clockwise from north.
    """

    t_s: float
    dx_m: float
    dy_m: float
    cov_m2: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 0.0), (0.0, 0.0))
    heading_deg: float = 0.0

    @property
    def length_m(self) -> float:
        return float(np.hypot(self.dx_m, self.dy_m))

    @property
    def cov(self) -> np.ndarray:
        return np.asarray(self.cov_m2, dtype=float)


MAX_STEP_S = 1.0  # a step takes at most this long (slower rows are a stop, then one step)


@dataclass(frozen=True, eq=False)
class WalkedPath:
    """The dead-reckoned position between (and within) displacement events.

    Displacement events come every cell of path length; a consumer that reports a position at any
    other moment (a beacon round between two events) needs the part of the cell walked so far.
    ``WalkedPath`` is the tracker's track as a function of time, in the same frame and origin as the
    sum of the events (``P(t)``, from (0, 0) at the start):

        P(t) = p_i + f (p_{i+1} − p_i),   f = clip((t − (t_{i+1} − τ)) / τ, 0, 1),   τ = min(t_{i+1} − t_i, τ_max)

    for ``t_i ≤ t < t_{i+1}`` (the rows of the track: the start, then one per step): within a step
    the walker moves linearly, and a row more than ``τ_max`` (``max_step_s``, :data:`MAX_STEP_S` =
    1 s) after the previous one is a stop followed by one step of at most ``τ_max``, so a walker
    standing still does not creep (``max_step_s=None``: plain linear interpolation, for rows that
    are not steps, e.g. waypoints).  Before the first row ``P = p_0``, after the last ``P = p_n``.

    Attributes
    ----------
    t_s : ndarray (n,)
        Row times, non-decreasing (the recording's or the scenario's clock).
    xy_m : ndarray (n, 2)
        Dead-reckoned positions at the rows, x east, y north.
    max_step_s : float or None
        ``τ_max``, s (> 0), or None.
    """

    t_s: np.ndarray
    xy_m: np.ndarray
    max_step_s: float | None = MAX_STEP_S

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=float).reshape(-1)
        xy = np.asarray(self.xy_m, dtype=float)
        if xy.shape != (t.size, 2):
            raise ValueError(f"WalkedPath: xy_m has shape {xy.shape}, expected ({t.size}, 2) for {t.size} times")
        if t.size == 0:
            raise ValueError("WalkedPath needs at least one row")
        if not (np.isfinite(t).all() and np.isfinite(xy).all()):
            raise ValueError("WalkedPath: t_s and xy_m must be finite")
        if np.any(np.diff(t) < 0):
            raise ValueError("WalkedPath: t_s must be non-decreasing")
        if self.max_step_s is not None and not (math.isfinite(self.max_step_s) and self.max_step_s > 0):
            raise ValueError(f"WalkedPath: max_step_s must be None or > 0 s, got {self.max_step_s!r}")
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "xy_m", xy)

    def at(self, t_s) -> np.ndarray:
        """``P(t)`` (class notes), (2,) for a scalar time, (k, 2) for an array of times."""
        t = np.asarray(t_s, dtype=float)
        scalar = t.ndim == 0
        t = t.reshape(-1)
        rows = self.t_s
        if rows.size == 1:
            out = np.repeat(self.xy_m, t.size, axis=0)
        else:
            i = np.clip(np.searchsorted(rows, t, side="right") - 1, 0, rows.size - 2)
            tau = rows[i + 1] - rows[i]
            if self.max_step_s is not None:
                tau = np.minimum(tau, self.max_step_s)
            f = np.where(tau > 0, (t - (rows[i + 1] - tau)) / np.where(tau > 0, tau, 1.0), 1.0)
            f = np.clip(f, 0.0, 1.0)
            f = np.where(t < rows[0], 0.0, f)
            out = self.xy_m[i] + f[:, None] * (self.xy_m[i + 1] - self.xy_m[i])
        return out[0] if scalar else out

    @staticmethod
    def concatenate(paths) -> "WalkedPath":
        """Consecutive paths (time order, each already in the common frame) as one path."""
        paths = list(paths)
        if not paths:
            raise ValueError("WalkedPath.concatenate needs at least one path")
        return WalkedPath(np.concatenate([p.t_s for p in paths]), np.vstack([p.xy_m for p in paths]),
                          paths[0].max_step_s)
