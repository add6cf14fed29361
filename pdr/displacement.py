"""Displacement events: what the dead-reckoning tracker hands to the CLIPS grid (Section IV-C).

"Every time a distance equal to the distance between two coordinates on the grid (2 m) is
traveled by the user, the path tracking module records the user's direction of movement."
One :class:`Displacement` is one such record: the walked vector since the previous event with its
uncertainty, in metres, x east, y north.
"""

from __future__ import annotations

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
