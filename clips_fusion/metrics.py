"""Evaluation metrics of the paper (Sections V-A, V-C): FCR, hit ratio, positioning error, distance
walked to converge.

Feasible coordinate ratio (Figs. 8, 15, 17, 18)
    ``FCR = |F| / D``.  ``denominator="accessible"`` (default) uses ``D = N``, the accessible cells,
    so a node that knows nothing has FCR = 1 on any floor.  ``denominator="grid"`` uses every grid
    coordinate, as the paper's testbed does ("dividing the number of outcomes by all the
    coordinates in the floor-plan (48 x 48 coordinates)"); it is smaller by ``N / (rows x cols)``.
Hit ratio (Figs. 9, 16)
    "the probability that the matching outcomes contain the true positive position": the fraction
    of trials whose set holds the truth cell.  ``within_cells=1`` also counts a set holding a cell
    next to it (Chebyshev distance <= 1 on the grid: a dead-reckoned candidate a fraction of a
    cell off still counts); 0 is the paper's strict definition.
Positioning error (Table III)
    "the average distance error from the feasible coordinates to true coordinates":
    ``e = (1/|F|) Σ_{v ∈ F} ||x_v − x_true||`` over cell centres (optionally weighted).
Distance to converge (Figs. 10, 17)
    distance walked when a member converged (one cluster remains) and stayed converged.
"""

from __future__ import annotations

import numpy as np

from .floorplan import FloorPlan

__all__ = [
    "feasible_coordinate_ratio",
    "is_hit",
    "hit_ratio",
    "positioning_error_m",
    "distance_to_converge_m",
]

DENOMINATORS = ("accessible", "grid")


def feasible_coordinate_ratio(n_feasible, floorplan: FloorPlan, denominator: str = "accessible"):
    """``FCR = n_feasible / D`` with ``D = N`` (accessible cells) or ``rows x cols`` (``"grid"``).

    ``n_feasible`` may be an int, an array of counts, or a set of cells (its length is used).
    """
    if denominator not in DENOMINATORS:
        raise ValueError(f"denominator = {denominator!r}; allowed: {', '.join(DENOMINATORS)}")
    d = floorplan.n_accessible if denominator == "accessible" else int(np.prod(floorplan.shape))
    if isinstance(n_feasible, (list, tuple, set, frozenset)):
        n_feasible = len(n_feasible)
    n = np.asarray(n_feasible, dtype=float)
    if np.any(n < 0):
        raise ValueError("n_feasible must be >= 0")
    out = n / d
    return float(out) if out.ndim == 0 else out


def _truth_cell_rc(floorplan: FloorPlan, truth_xy_m) -> np.ndarray:
    return floorplan.xy_to_rc(np.asarray(truth_xy_m, float))


def is_hit(cells, truth_xy_m, floorplan: FloorPlan, within_cells: int = 0) -> bool:
    """Whether the set ``cells`` (cell indices) holds the cell containing ``truth_xy_m``, or one within
    ``within_cells`` cells of it (Chebyshev distance on the grid)."""
    if not (isinstance(within_cells, (int, np.integer)) and within_cells >= 0):
        raise ValueError(f"within_cells = {within_cells!r} must be an integer >= 0")
    cells = np.asarray(cells, dtype=np.int64).ravel()
    if cells.size == 0:
        return False
    rc = floorplan.accessible_rc[cells]
    t = _truth_cell_rc(floorplan, truth_xy_m)
    return bool((np.abs(rc - t).max(axis=1) <= within_cells).any())


def hit_ratio(cell_sets, truths_xy_m, floorplan: FloorPlan, within_cells: int = 0) -> float:
    """Fraction of trials whose set holds the truth (see :func:`is_hit`); NaN for no trial."""
    truths = np.asarray(truths_xy_m, float).reshape(-1, 2)
    if len(cell_sets) != len(truths):
        raise ValueError(f"{len(cell_sets)} cell sets but {len(truths)} truths")
    if len(truths) == 0:
        return float("nan")
    return float(np.mean([is_hit(c, t, floorplan, within_cells) for c, t in zip(cell_sets, truths)]))


def positioning_error_m(cells, truth_xy_m, floorplan: FloorPlan, weights=None) -> float:
    """Mean distance from the cells' centres to the truth, m (Table III); NaN for an empty set.

    ``e = Σ w_v ||x_v − x_true|| / Σ w_v`` (``w_v = 1`` unless ``weights`` is given, aligned with
    ``cells``).
    """
    cells = np.asarray(cells, dtype=np.int64).ravel()
    if cells.size == 0:
        return float("nan")
    d = np.hypot(*(floorplan.cell_xy_m[cells] - np.asarray(truth_xy_m, float)).T)
    if weights is None:
        return float(d.mean())
    w = np.asarray(weights, float).ravel()
    if w.shape != d.shape or np.any(w < 0) or w.sum() <= 0:
        raise ValueError("weights must be non-negative, one per cell, with a positive sum")
    return float((w * d).sum() / w.sum())


def distance_to_converge_m(distance_walked_m, converged, *, stay: bool = True) -> float | None:
    """Distance walked at convergence.

    Parameters
    ----------
    distance_walked_m : (T,) array_like
        Distance walked at each sample, non-decreasing.
    converged : (T,) array_like of bool
        Whether the member had converged at that sample.
    stay : bool
        True: the first sample from which it stays converged to the end; False: the first
        sample converged at all.

    Returns
    -------
    float or None
        None when it never (stably) converged.
    """
    d = np.asarray(distance_walked_m, float).ravel()
    c = np.asarray(converged, bool).ravel()
    if d.shape != c.shape:
        raise ValueError(f"distance_walked_m has {d.size} samples but converged has {c.size}")
    if not c.any():
        return None
    if not stay:
        return float(d[np.argmax(c)])
    if not c[-1]:
        return None
    last_false = np.flatnonzero(~c)
    i = 0 if last_false.size == 0 else last_false[-1] + 1
    return float(d[i])
