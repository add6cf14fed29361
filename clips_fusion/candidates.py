"""Grid candidate elimination by dead reckoning (Section IV-C, Fig. 1e), hard and Bayesian.

After the first Wi-Fi scan a node lists its feasible grid points; "every time a distance equal to the
distance between two coordinates on the grid (2 m) is traveled by the user ... each coordinate in the
list is updated, and coordinates that fall on a 0 or W are eliminated".  This module keeps that
list, moved by :class:`pdr.displacement.Displacement` events, in two variants.  In both, a cell's
candidate is one dead-reckoned *point* (cell centre + ``offsets_m``), so a 1.41 m diagonal event is
not rounded to a whole cell, and every move is checked along its straight segment.

``mode="hard"`` (the paper, plus tolerances)
    a set of candidate cells.  A candidate whose segment ``P -> P + d`` ends on, or crosses, a cell
    that is not accessible (0, W or off the plan) is eliminated.  Robust extras:

    * wall tolerance: it survives if some accessible cell within ``r = k σ`` of its landing point
      is reachable by a free segment; it moves there, ``snap_inset`` cells inside the cell on the
      blocked axis (σ² is the largest eigenvalue of the event's covariance plus σ_min²; ``r`` is
      capped below half a cell, so a full 2 m step into a wall still eliminates);
    * RSS miss budget: a cell may be outside ``rss_miss_budget`` scans' feasible sets before it is
      dropped; the *reported* set is the live cells with the fewest misses, the others are kept as
      back-ups and come back when the walk rules the reported ones out.

    :meth:`EliminationParams.paper` switches both off (``k = 0``, budget 0): the plain paper.
``mode="bayes"`` (soft)
    a discrete Bayes grid filter in the manner of ``filterpy.discrete_bayes`` (predict = shift and
    blur, update = likelihood x prior), over a 2-D grid.  Predict: every candidate moves like a hard
    one (mass that cannot be placed is lost: the paper's elimination as a likelihood), then its
    weight is blurred over whole-cell shifts with a kernel of the event's variance; mass that the
    blur would push through a wall is lost too.  Update: the RSS feasible set is a likelihood with
    a floor ``rss_floor`` for outliers (per unexplained peer when the matched counts are given).
    The reported set is the ``credible_mass`` set of the belief.  :func:`apply_likelihood` takes
    any soft likelihood instead of a feasible set (the team engine's Gaussian RSS rounds).

Glossary (filterpy style; arrays are over the N accessible cells, in cell-index order)

==========  ==================================================================================
``w``        weights / belief, (N,), sums to 1; hard mode ∝ ``rss_floor ** misses`` on live cells
``P``        candidate points (row, col cell units; cell (r, c) covers [r, r+1) x [c, c+1))
``d``        the event's displacement in cells: (drow, dcol) = (-dy_m, dx_m) / cell_m
``Σ``        its covariance in cells² (the tracker's ``cov_m2`` rotated and scaled)
``r``        hard tolerance, cells: ``min(k sqrt(λmax(Σ) + σ_min²), r_max)``
``K[j]``     Bayes blur: weight of the whole-cell shift j; per axis mean 0, variance Σ_ii
``λ``        RSS likelihood: 1 on the feasible set F, ``rss_floor`` elsewhere (or
             ``rss_floor ** (max count - count[v])`` from the matched counts)
==========  ==================================================================================

Equations

* move (both):     ``P⁻ = P + d`` if the segment is free, else the nearest free point within ``r``,
  else eliminated;
* predict (Bayes): ``w⁻[c] = Σ_{s, j : cell(P⁻_s + j) = c, free} K[j] w[s]``, pruned below
  ``prune_weight · max w⁻``, normalised; merged points are weighted means;
* update (Bayes):  ``w⁺ = λ · w⁻ / Σ(λ · w⁻)``;
* update (hard):   ``misses += [s ∉ F]``, eliminated when ``misses > rss_miss_budget``.

When the set empties (Bayes: less than ``reseed_mass`` of the belief survives an event) it is
re-seeded from the latest RSS scan (its feasible set, grown through accessible cells by the
distance walked since the scan), and the state says so (``n_reseeds``, ``reseeded``): never
zero candidates silently.

Convergence: "one cluster remains" — the reported candidate cells form one 8-connected component
whose weighted RMS spread about its centre is at most ``converge_radius_m`` (default 1 m: one cell,
or two neighbours).

Every operation has a plain per-candidate reference (:func:`propagate_reference`) that the tests
check the vectorised one against.

References
----------
Noh, Yamaguchi, Lee, "Infrastructure-free collaborative indoor positioning scheme for
time-critical team operations", Section IV-C, Fig. 1(e) and Fig. 4.
R. Labbe, filterpy.discrete_bayes (predict = convolution with a kernel, update = likelihood x prior).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage

from pdr.displacement import Displacement

from .floorplan import ACCESSIBLE, FloorPlan

__all__ = [
    "EliminationParams",
    "CandidateState",
    "Cluster",
    "seed_candidates",
    "propagate",
    "propagate_reference",
    "apply_scan",
    "apply_likelihood",
    "candidate_cells",
    "find_cluster",
    "credible_radius_m",
    "credible_radius_reference",
    "reseed_cells",
    "segment_cells",
]

MODES = ("hard", "bayes")
CONVERGE_RULES = ("spread", "radius")
_EPS = 1e-6  # cells: keeps clamped points strictly inside a cell
_NUDGE = 1e-7  # cells: perpendicular nudge of a segment either side of a grid corner


# --------------------------------------------------------------------------------------------
# parameters and state
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EliminationParams:
    """Settings of the candidate elimination (defaults: robust hard mode).

    Attributes
    ----------
    mode : {"hard", "bayes"}
        Hard candidate set (the paper, with tolerances) or discrete Bayes grid filter.
    tolerance_sigma : float
        ``k`` in the hard-mode tolerance ``r = k σ`` (0 = the paper: only the landing cell).
    min_sigma_m : float
        ``σ_min``, m, added in quadrature to the event's σ (discretisation, unmodelled errors);
        also the floor of the Bayes blur.
    max_tolerance_m : float or None
        Cap on ``r``, m; None means 0.45 cell, so that a full 2 m step into a wall still eliminates.
    snap_inset : float
        Hard mode: a candidate the tolerance pushed back from a wall is placed at least this far
        (cells, in [0, 0.5]) inside its new cell on the blocked axis; 0.5 = the cell's centre line.
    rss_miss_budget : int
        Hard mode: RSS scans a cell may be outside the feasible set before it is dropped
        (0 = the paper's intersection).  Counts never decay.
    rss_floor : float
        Bayes mode: likelihood of a cell outside the feasible set, in (0, 1]; > 0 survives one
        outlier RSS.
    process_scale : float
        Bayes mode: the event covariance is multiplied by this (>= 1 inflates a too-confident tracker).
    n_sigma : float
        Bayes mode: kernel support, in standard deviations.
    prune_weight : float
        Bayes mode: weights below ``prune_weight * max(w)`` become exactly 0 (eliminated).
    reseed_mass : float
        Bayes mode: when an event or scan leaves less than this fraction of the belief (every
        hypothesis all but impossible), the set counts as emptied and is re-seeded.
    credible_mass : float
        Bayes mode: the candidate set reported is the smallest set of cells holding this mass.
    converge_radius_m : float
        Converged when one cluster remains with RMS spread <= this, m (``converge_rule="spread"``),
        or when the credible radius is <= this (``"radius"``).
    converge_rule : {"spread", "radius"}
        ``"spread"`` (default): the reported cells form one 8-connected cluster whose weighted RMS
        spread is <= ``converge_radius_m``.  ``"radius"``: the credible radius ``r_p`` — the
        radius of the smallest disc about the belief's centre holding ``converge_mass`` of the
        *whole* belief — is <= ``converge_radius_m`` (a statement about where the member is with
        probability p, whatever the grid: a belief split over two cells 2 m apart is not "two
        points", a belief with 10 % of its mass 50 m away is not converged).
    converge_mass : float
        ``p`` of the credible radius, in (0, 1].
    """

    mode: str = "hard"
    tolerance_sigma: float = 2.5
    min_sigma_m: float = 0.2
    max_tolerance_m: float | None = None
    snap_inset: float = 0.5
    rss_miss_budget: int = 1
    rss_floor: float = 0.05
    process_scale: float = 1.0
    n_sigma: float = 3.0
    prune_weight: float = 1e-9
    reseed_mass: float = 0.01
    credible_mass: float = 0.9
    converge_radius_m: float = 1.0
    converge_rule: str = "spread"
    converge_mass: float = 0.9

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"mode = {self.mode!r}; allowed: {', '.join(MODES)}")
        _check_range("tolerance_sigma", self.tolerance_sigma, 0.0, 10.0)
        _check_range("min_sigma_m", self.min_sigma_m, 0.0, 10.0)
        _check_range("snap_inset", self.snap_inset, 0.0, 0.5)
        if self.max_tolerance_m is not None:
            _check_range("max_tolerance_m", self.max_tolerance_m, 0.0, 100.0)
        if not (isinstance(self.rss_miss_budget, (int, np.integer)) and 0 <= self.rss_miss_budget <= 1000):
            raise ValueError(f"rss_miss_budget = {self.rss_miss_budget!r} must be an integer in [0, 1000]")
        if not (0.0 < self.rss_floor <= 1.0):
            raise ValueError(f"rss_floor = {self.rss_floor!r} must be in (0, 1]")
        _check_range("process_scale", self.process_scale, 1e-6, 1e6)
        _check_range("n_sigma", self.n_sigma, 0.5, 10.0)
        _check_range("prune_weight", self.prune_weight, 0.0, 0.5)
        _check_range("reseed_mass", self.reseed_mass, 0.0, 0.5)
        if not (0.0 < self.credible_mass <= 1.0):
            raise ValueError(f"credible_mass = {self.credible_mass!r} must be in (0, 1]")
        _check_range("converge_radius_m", self.converge_radius_m, 0.0, 1e4)
        if self.converge_rule not in CONVERGE_RULES:
            raise ValueError(f"converge_rule = {self.converge_rule!r}; allowed: {', '.join(CONVERGE_RULES)}")
        if not (0.0 < self.converge_mass <= 1.0):
            raise ValueError(f"converge_mass = {self.converge_mass!r} must be in (0, 1]")

    @classmethod
    def paper(cls, **kw) -> "EliminationParams":
        """The paper's plain elimination: hard, landing cell only, RSS intersection."""
        kw = {"mode": "hard", "tolerance_sigma": 0.0, "rss_miss_budget": 0, **kw}
        return cls(**kw)

    @classmethod
    def bayes(cls, **kw) -> "EliminationParams":
        """The soft variant (discrete Bayes grid filter)."""
        return cls(mode="bayes", **kw)

    def tolerance_m(self, cov_m2: np.ndarray, cell_m: float) -> float:
        """Hard-mode tolerance ``r = min(k sqrt(λmax(Σ) + σ_min²), r_max)``, m."""
        if self.tolerance_sigma == 0.0:
            return 0.0
        lam = float(np.linalg.eigvalsh(np.asarray(cov_m2, float)).max(initial=0.0))
        r = self.tolerance_sigma * np.sqrt(max(lam, 0.0) + self.min_sigma_m**2)
        cap = 0.45 * cell_m if self.max_tolerance_m is None else self.max_tolerance_m
        return float(min(r, cap))


def _check_range(name, value, lo, hi):
    if not (np.isfinite(value) and lo <= value <= hi):
        raise ValueError(f"{name} = {value!r} must be in [{lo}, {hi}]")


def _frozen(a) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class CandidateState:
    """One node's candidates.  Read-only; every operation returns a new state.

    Attributes
    ----------
    weights : ndarray, (N,) float
        ``w``: belief over the accessible cells, sums to 1.  Hard mode: ∝ ``rss_floor ** misses`` on live cells.
    misses : ndarray, (N,) int
        Hard mode: RSS scans each cell has been outside the feasible set (zeros in Bayes mode).
    t_s : float
        Time of the last event applied.
    distance_walked_m : float
        Sum of the displacement lengths applied.
    scan_cells : ndarray or None
        The feasible set of the latest RSS scan (cell indices), for re-seeding.
    walked_since_scan_m : float
        Distance walked since that scan.
    n_reseeds : int
        Times the set emptied and was re-seeded.
    reseeded : bool
        The operation that produced this state re-seeded it.
    offsets_m : ndarray, (N, 2) float
        Each candidate's point as (x east, y north) offset from its cell centre, m (hard mode:
        candidates are dead-reckoned as points; a candidate pushed back by the wall tolerance keeps
        its own offset); Bayes mode: the weighted mean point of the mass in the cell.
    """

    def points_xy_m(self, floorplan: FloorPlan) -> np.ndarray:
        """(N, 2) dead-reckoned point of every cell's candidate (cell centre + offset), m."""
        return floorplan.cell_xy_m + self.offsets_m

    weights: np.ndarray
    misses: np.ndarray
    t_s: float = 0.0
    distance_walked_m: float = 0.0
    scan_cells: np.ndarray | None = None
    walked_since_scan_m: float = 0.0
    n_reseeds: int = 0
    reseeded: bool = False
    offsets_m: np.ndarray | None = None

    def __post_init__(self):
        object.__setattr__(self, "weights", _frozen(np.asarray(self.weights, dtype=float)))
        object.__setattr__(self, "misses", _frozen(np.asarray(self.misses, dtype=np.int32)))
        off = np.zeros((self.weights.size, 2)) if self.offsets_m is None else np.asarray(self.offsets_m, float)
        if off.shape != (self.weights.size, 2):
            raise ValueError(f"offsets_m has shape {off.shape}; expected ({self.weights.size}, 2)")
        object.__setattr__(self, "offsets_m", _frozen(off))
        if self.scan_cells is not None:
            object.__setattr__(self, "scan_cells", _frozen(np.asarray(self.scan_cells, dtype=np.int64)))

    @property
    def support(self) -> np.ndarray:
        """Cell indices with non-zero weight (every cell the filter has not eliminated)."""
        return np.flatnonzero(self.weights > 0)


@dataclass(frozen=True)
class Cluster:
    """Where the candidates are.  ``centre_xy_m`` is None when there are no candidates."""

    centre_xy_m: tuple[float, float] | None
    spread_m: float
    n_components: int
    n_cells: int
    converged: bool
    radius_m: float = float("nan")  # credible radius r_p about the centre (converge_mass of the whole belief), m


# --------------------------------------------------------------------------------------------
# geometry helpers
# --------------------------------------------------------------------------------------------
def segment_cells(a, b) -> np.ndarray:
    """Cells whose interior the segment ``a -> b`` passes through, in order.

    ``a``, ``b`` are (row, col) points in cell units (cell (r, c) covers [r, r+1) x [c, c+1)).
    The segment is split at every grid-line crossing; the midpoint of each piece names one cell.
    A segment through a grid corner exactly touches neither side cell (see :func:`_path_options`).

    Returns
    -------
    ndarray, (K, 2) int
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    d = b - a
    ts = [0.0, 1.0]
    for k in range(2):
        if d[k] != 0.0:
            lo, hi = sorted((a[k], b[k]))
            ks = np.arange(np.floor(lo) + 1.0, np.ceil(hi))
            ts.extend(((ks - a[k]) / d[k]).tolist())
    t = np.unique(np.clip(ts, 0.0, 1.0))
    mids = 0.5 * (t[:-1] + t[1:])[np.diff(t) > 1e-12]
    pts = np.concatenate([a[None], a[None] + mids[:, None] * d[None], b[None]])
    cells = np.floor(pts).astype(np.int64)
    keep = np.ones(len(cells), bool)
    keep[1:] = np.any(cells[1:] != cells[:-1], axis=1)
    return cells[keep]


def _path_options(a, b) -> list[np.ndarray]:
    """Two cell sequences for ``a -> b`` nudged either side of the line: a path is free when either
    sequence is.  At an exact grid corner this means: passable unless both side cells block."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    d = b - a
    n = np.array([-d[1], d[0]])
    nn = np.hypot(*n)
    if nn == 0.0:
        return [segment_cells(a, b)]
    n = n / nn * _NUDGE
    return [segment_cells(a + n, b + n), segment_cells(a - n, b - n)]


def _to_cells(dx_m: float, dy_m: float, cell_m: float) -> np.ndarray:
    """(x east, y north) metres -> (row, col) cells."""
    return np.array([-dy_m, dx_m], float) / cell_m


def _cov_cells(cov_m2, cell_m: float) -> np.ndarray:
    """Σ of (dx, dy) in m² -> Σ of (drow, dcol) in cells²; (drow, dcol) = J (dx, dy), J = [[0,-1],[1,0]]."""
    J = np.array([[0.0, -1.0], [1.0, 0.0]])
    return J @ np.asarray(cov_m2, float) @ J.T / cell_m**2


def _square_distance(p, o) -> float:
    """Euclidean distance (cells) from point ``p`` to the square ``[o, o+1]²``."""
    p = np.asarray(p, float)
    o = np.asarray(o, float)
    gap = np.maximum(np.maximum(o - p, 0.0), p - (o + 1.0))
    return float(np.hypot(*gap))


def _kernel_1d(var: float, n_sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Integer offsets and weights with mean 0 and variance ``var`` (cells²).

    ``var <= 1/4``: the three-point kernel ``{-1: var/2, 0: 1 - var, +1: var/2}`` (exact mean and
    variance); larger: the Gaussian sampled at the integers within ``n_sigma`` σ.
    """
    if var <= 0.25:
        return np.array([-1, 0, 1]), np.array([var / 2, 1.0 - var, var / 2])
    J = int(np.ceil(n_sigma * np.sqrt(var)))
    j = np.arange(-J, J + 1)
    k = np.exp(-0.5 * j**2 / var)
    return j, k / k.sum()


def _bayes_kernel(cov_cells: np.ndarray, n_sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Integer offsets ``j`` (M, 2) and weights ``K[j] = k_r[j_r] k_c[j_c]`` of the Bayes blur.

    The walker lands at ``P + d + ε``, ε ~ N(0, Σ).  A cell's candidate is one point, so the blur is
    a kernel on whole-cell offsets: per axis, mean 0 and the variance of ε (:func:`_kernel_1d`);
    the correlation of Σ is dropped (its marginals kept).  The belief mean then moves by exactly
    the displacement and its spread grows by Σ per event.
    """
    jr, kr = _kernel_1d(float(cov_cells[0, 0]), n_sigma)
    jc, kc = _kernel_1d(float(cov_cells[1, 1]), n_sigma)
    K = np.outer(kr, kc)
    keep = K > 1e-9
    J = np.stack(np.meshgrid(jr, jc, indexing="ij"), axis=-1)[keep]
    return J.astype(float), K[keep] / K[keep].sum()


# --------------------------------------------------------------------------------------------
# grid <-> cell-index vectors
# --------------------------------------------------------------------------------------------
def _from_grid(fp: FloorPlan, g: np.ndarray) -> np.ndarray:
    rc = fp.accessible_rc
    return g[rc[:, 0], rc[:, 1]]


def _check_cells(fp: FloorPlan, cells, name="cells") -> np.ndarray:
    cells = np.unique(np.asarray(cells, dtype=np.int64).ravel())
    if cells.size and (cells[0] < 0 or cells[-1] >= fp.n_accessible):
        raise ValueError(
            f"{name} contains cell index {cells[0] if cells[0] < 0 else cells[-1]}; allowed: 0..{fp.n_accessible - 1}"
        )
    return cells


# --------------------------------------------------------------------------------------------
# public operations
# --------------------------------------------------------------------------------------------
def seed_candidates(floorplan: FloorPlan, cells=None, *, t_s: float = 0.0) -> CandidateState:
    """A new candidate set, uniform over ``cells`` (cell indices; None or empty = every accessible cell)."""
    n = floorplan.n_accessible
    w = np.zeros(n)
    cells = np.arange(n) if cells is None else _check_cells(floorplan, cells)
    if cells.size == 0:
        cells = np.arange(n)
    w[cells] = 1.0 / cells.size
    return CandidateState(weights=w, misses=np.zeros(n, np.int32), t_s=float(t_s))


def reseed_cells(floorplan: FloorPlan, scan_cells, radius_m: float) -> np.ndarray:
    """The feasible set of a scan grown through accessible cells by ``radius_m`` (geodesic dilation,
    8-connected, ``ceil(radius_m / cell_m)`` steps): where the node can be now if the scan was right.
    Empty or None ``scan_cells`` gives every accessible cell."""
    fp = floorplan
    if scan_cells is None or len(scan_cells) == 0:
        return np.arange(fp.n_accessible)
    acc = fp.grid == ACCESSIBLE
    g = np.zeros(fp.shape, bool)
    rc = fp.accessible_rc[np.asarray(scan_cells, np.int64)]
    g[rc[:, 0], rc[:, 1]] = True
    n_iter = int(np.ceil(max(radius_m, 0.0) / fp.cell_m - 1e-9))
    if n_iter > 0:
        g = ndimage.binary_dilation(g, structure=np.ones((3, 3), bool), iterations=n_iter, mask=acc)
    return np.flatnonzero(_from_grid(fp, g))


def _reseed(state: CandidateState, fp: FloorPlan, **changes) -> CandidateState:
    base = replace(state, **changes)
    cells = reseed_cells(fp, base.scan_cells, base.walked_since_scan_m)
    w = np.zeros(fp.n_accessible)
    w[cells] = 1.0 / cells.size
    return replace(base, weights=w, misses=np.zeros(fp.n_accessible, np.int32), n_reseeds=state.n_reseeds + 1,
                   reseeded=True, offsets_m=None)


# --------------------------------------------------------------------------------------------
# hard mode: candidates are dead-reckoned points, one per cell
# --------------------------------------------------------------------------------------------
def _lookup_acc(acc: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """``acc[cells]`` for (..., 2) int (row, col), False off the grid."""
    r, c = cells[..., 0], cells[..., 1]
    inside = (r >= 0) & (r < acc.shape[0]) & (c >= 0) & (c < acc.shape[1])
    out = np.zeros(r.shape, bool)
    out[inside] = acc[r[inside], c[inside]]
    return out


def _segments_free_once(acc: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Vectorised :func:`segment_cells` test: (K,) whether every cell segment k passes is accessible."""
    K = A.shape[0]
    d = B - A
    ts = [np.zeros(K), np.ones(K)]
    for k in range(2):
        lo = np.minimum(A[:, k], B[:, k])
        hi = np.maximum(A[:, k], B[:, k])
        base = np.floor(lo)
        m_max = int((np.ceil(hi) - base).max(initial=0.0))
        dk = np.where(d[:, k] == 0.0, 1.0, d[:, k])
        for m in range(1, m_max + 1):
            x = base + m
            ok = (x > lo) & (x < hi) & (d[:, k] != 0.0)
            ts.append(np.where(ok, (x - A[:, k]) / dk, np.nan))
    T = np.sort(np.clip(np.stack(ts, axis=1), 0.0, 1.0), axis=1)  # NaN sort last
    mids = 0.5 * (T[:, :-1] + T[:, 1:])
    valid = np.isfinite(mids) & ((T[:, 1:] - T[:, :-1]) > 1e-12)
    pts = A[:, None, :] + np.where(valid, mids, 0.0)[..., None] * d[:, None, :]
    ok = _lookup_acc(acc, np.floor(pts).astype(np.int64)) | ~valid
    ends = _lookup_acc(acc, np.floor(A).astype(np.int64)) & _lookup_acc(acc, np.floor(B).astype(np.int64))
    return ok.all(axis=1) & ends


def _segments_free(acc: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(K,) segment ``A[k] -> B[k]`` (cell units) is free: either side-nudged copy crosses only
    accessible cells (vectorised :func:`_path_options`)."""
    A = np.asarray(A, float).reshape(-1, 2)
    B = np.asarray(B, float).reshape(-1, 2)
    d = B - A
    n = np.stack([-d[:, 1], d[:, 0]], axis=1)
    ln = np.hypot(n[:, 0], n[:, 1])
    n = np.where(ln[:, None] > 0, n / np.where(ln == 0, 1.0, ln)[:, None] * _NUDGE, 0.0)
    end_ok = _lookup_acc(acc, np.floor(B).astype(np.int64))  # the un-nudged end point itself
    return end_ok & (_segments_free_once(acc, A + n, B + n) | _segments_free_once(acc, A - n, B - n))


def _square_distances(Q: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Distances (cells) from points Q (K, 2) to unit squares with corners S (K, M, 2)."""
    gap = np.maximum(np.maximum(S - Q[:, None, :], 0.0), Q[:, None, :] - (S + 1.0))
    return np.hypot(gap[..., 0], gap[..., 1])


def _ring_offsets(r_cells: float) -> np.ndarray:
    """Offsets (dr, dc) from the landing cell worth trying for tolerance ``r_cells``, by (dr, dc)."""
    R = int(np.ceil(r_cells))
    o = [(dr, dc) for dr in range(-R, R + 1) for dc in range(-R, R + 1) if (dr, dc) != (0, 0)]
    return np.asarray(o, dtype=np.int64).reshape(-1, 2)


def _snap_point(Q: np.ndarray, sq: np.ndarray, inset: float) -> np.ndarray:
    """Point of square ``sq`` (K, 2) a blocked candidate moves to: Q clamped into the square, and on
    every axis where the clamp acted, at least ``inset`` cells inside it (0.5 = the cell's centre
    line: the walker was on the accessible side of the wall, and in a one-cell corridor most
    likely near its middle rather than against the wall)."""
    p = np.clip(Q, sq + _EPS, sq + 1.0 - _EPS)
    lo = sq + max(inset, _EPS)
    hi = sq + 1.0 - max(inset, _EPS)
    return np.where(p != Q, np.clip(Q, lo, hi), p)


def _hard_moves(acc: np.ndarray, P: np.ndarray, d: np.ndarray, r_cells: float, inset: float = 0.5):
    """Move points P (K, 2) by d; returns (ok (K,), new points (K, 2)).

    Each point goes to its landing point ``Q = P + d`` if the segment is free; otherwise to the
    nearest point of the nearest accessible cell within ``r_cells`` of Q that it reaches by a free
    segment (cells tried in order of distance, ties by (drow, dcol)); otherwise it is eliminated.
    """
    Q = P + np.asarray(d, float).reshape(-1, 2)
    ok = _segments_free(acc, P, Q)
    new = Q.copy()
    todo = np.flatnonzero(~ok)
    if todo.size and r_cells > 0:
        offs = _ring_offsets(r_cells)
        Qt = Q[todo]
        S = np.floor(Qt)[:, None, :] + offs[None, :, :]              # (Kt, M, 2) squares
        dist = _square_distances(Qt, S)
        order = np.argsort(dist, axis=1, kind="stable")
        pending = np.ones(todo.size, bool)
        for rank in range(offs.shape[0]):
            col = order[:, rank]
            rows = np.flatnonzero(pending & (dist[np.arange(todo.size), col] <= r_cells))
            if rows.size == 0:
                continue
            p = _snap_point(Qt[rows], S[rows, col[rows]], inset)
            good = _segments_free(acc, P[todo[rows]], p)
            hit = rows[good]
            ok[todo[hit]] = True
            new[todo[hit]] = p[good]
            pending[hit] = False
    return ok, new


def _hard_moves_reference(fp: FloorPlan, P: np.ndarray, d: np.ndarray, r_cells: float, inset: float = 0.5):
    """Loop version of :func:`_hard_moves` built on :func:`segment_cells`."""

    def accessible(cell):
        r, c = int(cell[0]), int(cell[1])
        return 0 <= r < fp.shape[0] and 0 <= c < fp.shape[1] and fp.grid[r, c] == ACCESSIBLE

    def free(a, b):
        return accessible(np.floor(b)) and any(all(accessible(t) for t in cells) for cells in _path_options(a, b))

    ok = np.zeros(len(P), bool)
    d = np.broadcast_to(np.asarray(d, float).reshape(-1, 2), P.shape)
    new = P + d
    for k, p in enumerate(P):
        q = p + d[k]
        if free(p, q):
            ok[k] = True
            continue
        if r_cells <= 0:
            continue
        lc = np.floor(q)
        opts = []
        for o in _ring_offsets(r_cells):
            sq = lc + o
            dist = _square_distance(q, sq)
            if dist <= r_cells:
                opts.append((dist, len(opts), sq))
        for _, _, sq in sorted(opts, key=lambda x: (x[0], x[1])):
            target = _snap_point(q[None], sq[None], inset)[0]
            if free(p, target):
                ok[k], new[k] = True, target
                break
    return ok, new


def _blur_ok(acc: np.ndarray, Q: np.ndarray, J: np.ndarray) -> np.ndarray:
    """(K,) the blur may shift point Q[k] by the whole cells J[k]: the target cell is accessible
    and reached without crossing a wall (a neighbour: directly, or for a diagonal through one
    accessible side cell; farther: by a free straight segment)."""
    c0 = np.floor(Q).astype(np.int64)
    Ji = J.astype(np.int64)
    ok = _lookup_acc(acc, c0 + Ji)
    near = np.abs(Ji).max(axis=1) <= 1
    diag = near & (Ji[:, 0] != 0) & (Ji[:, 1] != 0)
    if diag.any():
        side = _lookup_acc(acc, c0 + Ji * [1, 0]) | _lookup_acc(acc, c0 + Ji * [0, 1])
        ok &= ~diag | side
    far = np.flatnonzero(~near & ok)
    if far.size:
        ok[far] = _segments_free(acc, Q[far], Q[far] + J[far])
    return ok


def _blur_ok_reference(acc: np.ndarray, Q: np.ndarray, J: np.ndarray) -> np.ndarray:
    """Loop version of :func:`_blur_ok`."""

    def a(cell):
        r, c = int(cell[0]), int(cell[1])
        return 0 <= r < acc.shape[0] and 0 <= c < acc.shape[1] and bool(acc[r, c])

    out = np.zeros(len(Q), bool)
    for k, (q, j) in enumerate(zip(Q, J)):
        c0, jr, jc = np.floor(q), int(j[0]), int(j[1])
        if not a(c0 + j):
            continue
        if max(abs(jr), abs(jc)) <= 1:
            out[k] = (jr == 0 or jc == 0) or a(c0 + (jr, 0)) or a(c0 + (0, jc))
        else:
            out[k] = any(all(a(t) for t in cells) for cells in _path_options(q, q + j))
    return out


def _propagate(state, fp, displacement, params, vectorised):
    """:func:`propagate` (vectorised) and :func:`propagate_reference` (loops): one code path."""
    if not (np.isfinite(displacement.dx_m) and np.isfinite(displacement.dy_m)):
        raise ValueError(f"displacement at t_s={displacement.t_s} is not finite: ({displacement.dx_m}, {displacement.dy_m})")
    common = dict(
        t_s=float(displacement.t_s),
        distance_walked_m=state.distance_walked_m + displacement.length_m,
        walked_since_scan_m=state.walked_since_scan_m + displacement.length_m,
        reseeded=False,
    )
    acc = fp.grid == ACCESSIBLE
    n = fp.n_accessible
    src = np.flatnonzero(state.weights > 0)
    P = _points_cells(state, fp)[src]
    d = _to_cells(displacement.dx_m, displacement.dy_m, fp.cell_m)
    r_cells = params.tolerance_m(displacement.cov, fp.cell_m) / fp.cell_m
    if params.mode == "hard":
        J, K = np.zeros((1, 2)), np.ones(1)
    else:
        cov = _cov_cells(displacement.cov, fp.cell_m) * params.process_scale
        J, K = _bayes_kernel(cov + np.eye(2) * (params.min_sigma_m / fp.cell_m) ** 2, params.n_sigma)
    # the dead-reckoned move of every candidate (eliminated when it cannot be placed)
    if vectorised:
        ok0, Q0 = _hard_moves(acc, P, d, r_cells, params.snap_inset)
    else:
        ok0, Q0 = _hard_moves_reference(fp, P, d, r_cells, params.snap_inset)
    i0 = np.flatnonzero(ok0)
    if i0.size == 0:
        return _reseed(state, fp, **common)
    # Bayes blur: the survivor's weight is split over whole-cell shifts j of its new point
    i_all = np.tile(i0, J.shape[0])
    Jr = np.repeat(J, i0.size, axis=0)
    pts_all = Q0[i_all] + Jr
    blur_ok = _blur_ok if vectorised else _blur_ok_reference
    ok = blur_ok(acc, Q0[i_all], Jr)
    i_src = i_all[ok]
    if i_src.size == 0:
        return _reseed(state, fp, **common)
    # the cell is floor(Q) + j, as _blur_ok checked it (floor(Q + j) may differ by one when Q is a
    # rounding error below a grid line); the point is kept inside that cell
    cell_rc = (np.floor(Q0[i_all]) + Jr)[ok].astype(np.int64)
    pts = np.clip(pts_all[ok], cell_rc + _EPS, cell_rc + 1.0 - _EPS)
    wts = state.weights[src[i_src]] * np.repeat(K, i0.size)[ok]
    dest = fp.index_grid[cell_rc[:, 0], cell_rc[:, 1]]
    points = np.zeros((n, 2))
    if params.mode == "hard":
        # one candidate per cell: the fewest RSS misses, then the lowest source cell index
        miss = state.misses[src[i_src]]
        if vectorised:
            order = np.lexsort((src[i_src], miss, dest))
            first = np.ones(order.size, bool)
            first[1:] = dest[order][1:] != dest[order][:-1]
            keep = order[first]
        else:
            best = {}
            for q in range(dest.size):
                key = (miss[q], src[i_src[q]])
                if dest[q] not in best or key < best[dest[q]][0]:
                    best[dest[q]] = (key, q)
            keep = np.array([q for _, q in best.values()], dtype=np.int64)
        alive = np.zeros(n, bool)
        alive[dest[keep]] = True
        misses = np.zeros(n, np.int32)
        misses[dest[keep]] = miss[keep]
        points[dest[keep]] = pts[keep]
        return replace(state, weights=_hard_weights(alive, misses, params), misses=misses,
                       offsets_m=_offsets_from_points(points, fp, alive), **common)
    # Bayes: w⁻[c] = Σ pieces landing in c;  point[c] = weighted mean of their points
    if vectorised:
        w = np.bincount(dest, weights=wts, minlength=n)
        for k in range(2):
            points[:, k] = np.bincount(dest, weights=wts * pts[:, k], minlength=n)
    else:
        w = np.zeros(n)
        for q in range(dest.size):
            w[dest[q]] += wts[q]
            points[dest[q]] += wts[q] * pts[q]
    live = w > 0
    points[live] /= w[live, None]
    return _normalise_bayes(state, fp, w, params, dict(common, offsets_m=_offsets_from_points(points, fp, live)))


def _points_cells(state: CandidateState, fp: FloorPlan) -> np.ndarray:
    """(N, 2) candidate points in (row, col) cell units: cell + ½ + offset."""
    off = state.offsets_m
    return fp.accessible_rc + 0.5 + np.stack([-off[:, 1], off[:, 0]], axis=1) / fp.cell_m


def _offsets_from_points(points: np.ndarray, fp: FloorPlan, live: np.ndarray) -> np.ndarray:
    """(N, 2) (x east, y north) offsets, m, of points (row, col cells) from their cell centres."""
    frac = np.where(live[:, None], points - (fp.accessible_rc + 0.5), 0.0)
    return np.stack([frac[:, 1], -frac[:, 0]], axis=1) * fp.cell_m


def propagate(state: CandidateState, floorplan: FloorPlan, displacement: Displacement,
              params: EliminationParams = EliminationParams()) -> CandidateState:
    """Move every candidate by one displacement event and eliminate the impossible ones.

    Every candidate is a point ``P`` (cell centre + offset).  Hard mode: it moves to ``Q = P + d``
    if the segment crosses only accessible cells, else to the nearest point of the nearest cell
    within ``r`` of Q that it reaches freely (:func:`_hard_moves`), else it is eliminated; two
    candidates meeting in a cell merge.  Bayes mode: the candidate's weight is split over
    ``Q + j`` with the kernel ``K[j]`` (:func:`_bayes_kernel`), each piece moved like a hard
    candidate and lost when it cannot be placed: ``w⁻[c] = Σ_{pieces in c} K[j] w[s]``, then
    prune and normalise.  An empty result (Bayes: less than ``reseed_mass`` left) is re-seeded
    from the latest scan (``reseeded`` is then True).

    Parameters
    ----------
    state : CandidateState
    floorplan : FloorPlan
    displacement : Displacement
        Walked vector (x east, y north) with its covariance, m².
    params : EliminationParams

    Returns
    -------
    CandidateState
    """
    return _propagate(state, floorplan, displacement, params, vectorised=True)


def propagate_reference(state: CandidateState, floorplan: FloorPlan, displacement: Displacement,
                        params: EliminationParams = EliminationParams()) -> CandidateState:
    """Plain per-candidate loop version of :func:`propagate` (same model), for tests."""
    return _propagate(state, floorplan, displacement, params, vectorised=False)


def _normalise_bayes(state, fp, w, params, common):
    total = w.sum()
    if not (total > params.reseed_mass * state.weights.sum() and np.isfinite(total)):
        return _reseed(state, fp, **common)
    w = w / total
    w[w < params.prune_weight * w.max()] = 0.0
    w = w / w.sum()
    return replace(state, weights=w, misses=np.zeros(fp.n_accessible, np.int32), **common)


def apply_scan(state: CandidateState | None, floorplan: FloorPlan, feasible_cells,
               params: EliminationParams = EliminationParams(), *, t_s: float | None = None,
               counts=None) -> CandidateState:
    """Combine the candidates with the feasible set ``F`` of a new RSS scan (Algorithm 1's output).

    Hard: ``misses += [s ∉ F]``; cells with ``misses > rss_miss_budget`` are dropped (budget 0 is the
    paper's intersection).  Bayes: ``w⁺ = λ w⁻ / Σ λ w⁻`` with ``λ = 1`` on ``F`` and ``rss_floor``
    elsewhere; when ``counts`` (the matched count of every cell, ``Feasible.counts``) is given,
    ``λ(v) = rss_floor ** (max(counts) - counts[v])``: one factor per peer that v cannot explain.
    ``state=None`` seeds a new set from ``F``.  An empty result is re-seeded from ``F``.
    """
    fp = floorplan
    F = _check_cells(fp, feasible_cells, "feasible_cells")
    if state is None:
        st = seed_candidates(fp, F, t_s=0.0 if t_s is None else t_s)
        return replace(st, scan_cells=F, walked_since_scan_m=0.0)
    t = state.t_s if t_s is None else float(t_s)
    common = dict(t_s=t, scan_cells=F, walked_since_scan_m=0.0, reseeded=False)
    inF = np.zeros(fp.n_accessible, bool)
    inF[F] = True
    if params.mode == "hard":
        alive = state.weights > 0
        misses = state.misses + (alive & ~inF)
        alive &= misses <= params.rss_miss_budget
        if not alive.any():
            return _reseed(state, fp, **common)
        misses = np.where(alive, misses, 0).astype(np.int32)
        return replace(state, weights=_hard_weights(alive, misses, params), misses=misses, **common)
    if counts is None:
        lam = np.where(inF, 1.0, params.rss_floor)
    else:
        c = np.asarray(counts, dtype=float).ravel()
        if c.shape != (fp.n_accessible,):
            raise ValueError(f"counts has {c.size} entries; expected one per accessible cell ({fp.n_accessible})")
        lam = params.rss_floor ** (c.max() - c)
    return _normalise_bayes(state, fp, state.weights * lam, params, common)


def apply_likelihood(state: CandidateState, floorplan: FloorPlan, likelihood,
                     params: EliminationParams = EliminationParams(mode="bayes"), *, t_s: float | None = None,
                     scan_fraction: float = 0.1) -> CandidateState:
    """Bayes update with a soft RSS likelihood: ``w⁺ = λ w⁻ / Σ λ w⁻`` (any λ ≥ 0 over the cells).

    Unlike :func:`apply_scan` a disagreeing round does not re-seed the set (only a belief that
    vanishes numerically does): the likelihood is soft, the posterior weighs it against the walk.
    ``λ`` is, e.g., the product over the heard peers of :func:`clips_fusion.sharing.soft_rss_likelihood`.
    The cells with ``λ ≥ scan_fraction · max λ`` are kept as the scan's set for re-seeding.
    Bayes mode only (the hard set has no weights to multiply).
    """
    if params.mode != "bayes":
        raise ValueError(f"apply_likelihood needs mode='bayes', got {params.mode!r}")
    fp = floorplan
    lam = np.asarray(likelihood, dtype=float).ravel()
    if lam.shape != (fp.n_accessible,):
        raise ValueError(f"likelihood has {lam.size} entries; expected one per accessible cell ({fp.n_accessible})")
    if not (np.isfinite(lam).all() and (lam >= 0).all() and lam.max() > 0):
        raise ValueError("likelihood must be finite, >= 0 and not all 0")
    lam = lam / lam.max()
    F = np.flatnonzero(lam >= scan_fraction)
    t = state.t_s if t_s is None else float(t_s)
    common = dict(t_s=t, scan_cells=F, walked_since_scan_m=0.0, reseeded=False)
    w = state.weights * lam
    total = w.sum()
    if not (np.isfinite(total) and total > 1e-300):
        return _reseed(state, fp, **common)
    # a soft likelihood never empties the belief: no re-seed on disagreement, Bayes decides
    w = w / total
    w[w < params.prune_weight * w.max()] = 0.0
    return replace(state, weights=w / w.sum(), misses=np.zeros(fp.n_accessible, np.int32), **common)


def _hard_weights(alive: np.ndarray, misses: np.ndarray, params: EliminationParams) -> np.ndarray:
    """Hard-mode weights ``w ∝ rss_floor ** misses`` on the live cells (the reported set is the
    live cells with the fewest misses; the others are kept as back-ups)."""
    w = np.where(alive, params.rss_floor ** (misses - misses[alive].min()), 0.0)
    return w / w.sum()


def candidate_cells(state: CandidateState, params: EliminationParams = EliminationParams()) -> np.ndarray:
    """The candidate set reported: hard mode, the live cells with the fewest RSS misses; Bayes, the smallest set of cells holding
    ``credible_mass`` of the belief (ties broken by cell index).  Sorted cell indices."""
    w = state.weights
    if params.mode == "hard":
        live = w > 0
        if not live.any():
            return np.flatnonzero(live)
        return np.flatnonzero(live & (state.misses == state.misses[live].min()))
    if params.credible_mass >= 1.0:
        return np.flatnonzero(w > 0)
    order = np.lexsort((np.arange(w.size), -w))
    cum = np.cumsum(w[order])
    k = int(np.searchsorted(cum, params.credible_mass * cum[-1] - 1e-12)) + 1
    return np.sort(order[:k][w[order[:k]] > 0])


def credible_radius_m(state: CandidateState, floorplan: FloorPlan, centre_xy_m, mass: float = 0.9) -> float:
    """``r_p``: radius of the smallest disc about ``centre_xy_m`` that holds ``mass`` of the whole
    belief (every live cell's dead-reckoned point, weighted), m:

        r_p = min { r : Σ_{i : |x_i − c| <= r} w_i >= p Σ_i w_i }
    """
    w = state.weights
    live = np.flatnonzero(w > 0)
    if live.size == 0:
        return float("nan")
    xy = state.points_xy_m(floorplan)[live]
    d = np.hypot(xy[:, 0] - centre_xy_m[0], xy[:, 1] - centre_xy_m[1])
    order = np.argsort(d, kind="stable")
    cum = np.cumsum(w[live][order])
    k = int(np.searchsorted(cum, mass * cum[-1] - 1e-12))
    return float(d[order][min(k, order.size - 1)])


def credible_radius_reference(state: CandidateState, floorplan: FloorPlan, centre_xy_m, mass: float = 0.9) -> float:
    """Plain version of :func:`credible_radius_m`: try the radii one by one."""
    pts = state.points_xy_m(floorplan)
    w = state.weights
    total = w.sum()
    radii = sorted(float(np.hypot(*(pts[i] - np.asarray(centre_xy_m)))) for i in range(w.size) if w[i] > 0)
    for r in radii:
        inside = sum(w[i] for i in range(w.size) if w[i] > 0 and np.hypot(*(pts[i] - np.asarray(centre_xy_m))) <= r)
        if inside >= mass * total - 1e-12:
            return r
    return radii[-1] if radii else float("nan")


def find_cluster(state: CandidateState, floorplan: FloorPlan,
                 params: EliminationParams = EliminationParams()) -> Cluster:
    """Centre, spread and number of 8-connected components of the candidate set.

    ``centre = Σ w_i x_i / Σ w_i`` (the candidates' dead-reckoned points), ``spread = sqrt(Σ w_i |x_i - centre|² / Σ w_i)``;
    ``converge_rule="spread"``: converged when there is one component and ``spread <= converge_radius_m``;
    ``"radius"``: converged when the credible radius (:func:`credible_radius_m`) is <= ``converge_radius_m``.
    """
    fp = floorplan
    cells = candidate_cells(state, params)
    if cells.size == 0:
        return Cluster(None, float("nan"), 0, 0, False)
    g = np.zeros(fp.shape, bool)
    rc = fp.accessible_rc[cells]
    g[rc[:, 0], rc[:, 1]] = True
    _, n_comp = ndimage.label(g, structure=np.ones((3, 3), bool))
    w = state.weights[cells]
    xy = state.points_xy_m(fp)[cells]
    centre = (w[:, None] * xy).sum(0) / w.sum()
    spread = float(np.sqrt((w * ((xy - centre) ** 2).sum(1)).sum() / w.sum()))
    radius = credible_radius_m(state, fp, centre, params.converge_mass)
    if params.converge_rule == "radius":
        converged = bool(radius <= params.converge_radius_m)
    else:
        converged = bool(n_comp == 1 and spread <= params.converge_radius_m)
    return Cluster((float(centre[0]), float(centre[1])), spread, int(n_comp), int(cells.size), converged, radius)
