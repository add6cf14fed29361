"""Map-aided dead reckoning: a particle filter that keeps the walk on the walkable floor.

The dead-reckoned walk has the right shape but, indoors, often the wrong rotation (the absolute
heading is off by a constant per walk: the magnetic field where the walk starts, the phone held at
an angle) and the wrong scale (stride error).  Walls cannot be walked through, so only a few
rotations and scales of the walk fit the floor plan; this module finds them (the map-matching
idea of indoor PDR, e.g. Woodman & Harle 2008, on the CLIPS floor grid of Section IV-C).

Glossary (one particle ``p`` of ``N``; step ``k`` of ``n``)
----------------------------------------------------------
=================  ==========================================================================
``x_k, y_k``       position after step k, metres, x east, y north (the floor plan's frame)
``δ_k``            heading offset, radians: true walking heading − sensor heading
``κ_k``            stride scale (dimensionless): true stride / profile stride
``s_k, h_k``       the dead reckoning's stride (m) and heading (rad, clockwise from north)
``w_k``            particle weight
``M``              the walkable mask: cell → walkable or not (off the grid: not walkable)
=================  ==========================================================================

State and prior::

    X = (x, y, δ, κ)
    (x_0, y_0) ~ N(start_xy_m, start_sigma_m² I)   restricted to walkable cells
    δ_0 ~ N(0, σ_δ0²)                               heading_offset_sigma_deg (15°: offsets of
                                                    20–45° are common indoors and lie within
                                                    3σ; a flatter prior lets open areas, where
                                                    walls say little, pick wrong rotations)
    log κ_0 ~ N(0, σ_κ0²)                           stride_scale_sigma (5 %: ±10 % at 2σ; the
                                                    stride profile is calibrated, and a wider
                                                    prior lets the walls favour short strides:
                                                    a short step hits fewer walls)

Process (one step; ``ε`` independent standard normals)::

    δ_k = δ_{k-1} + σ_δ ε                           heading_offset_walk_deg per √step (drift)
    log κ_k = log κ_{k-1} + σ_κ ε                   stride_scale_walk per √step
    θ_k = h_k + δ_k + σ_h ε                         step_heading_sigma_deg (sway, not kept)
    ℓ_k = κ_k s_k (1 + σ_s ε)                       step_stride_sigma (step-to-step scatter)
    (x_k, y_k) = (x_{k-1}, y_{k-1}) + ℓ_k (sin θ_k, cos θ_k)

Measurement (the wall constraint)::

    w_k = w_{k-1} · (1 if every cell the segment (x_{k-1}, y_{k-1}) → (x_k, y_k) passes through
                     is walkable, else λ)                        λ = wall_likelihood

With λ = 0 a particle that walks through a wall dies.  The default λ = 0.3 is a soft wall: real
floor plans are not exact (shop outlines drawn approximately, doors and passages missing, the
raster closing a gap narrower than a cell), and the dead reckoning's first steps are the least
reliable, so a hypothesis that crosses a wall once or twice must stay alive beside those that do
not; one that keeps walking through walls loses a factor λ per step and is soon resampled away.
(Seen on the ILC site2/F4 walks when the default was chosen: with hard walls the right
hypothesis died in narrow corridors at the first steps of a walk and the track ended up in a
parallel corridor.)

All cells along the step are checked (:func:`segment_walkable`), not only its end, so no particle
slips through a wall between two steps.  Weights are normalised; when the effective sample size
``N_eff = 1 / Σ w²`` drops below ``resample_threshold · N`` the particles are resampled
(systematic resampling), each keeping the index of its ancestor.

When every particle dies (only with λ = 0; the walker's step does not fit the map: a wall missing
from the plan, a door narrower than a cell, an odd stride), the filter recovers instead of
stopping: the particles
whose end point is walkable are kept (they crossed a wall the map may have wrong); if there are
none, every particle takes its step anyway (the walker is where the map says nobody can be: the
plan is wrong or out of date there), and the walk is dead-reckoned without the map until
particles land on walkable ground again.  At the first step of such a run of recoveries the
heading offsets are widened by ``recovery_heading_sigma_deg``.  The steps are listed in
:attr:`MatchedTrack.recovered_steps` and one warning tells their number.

Output: the smoothed track.  Every surviving particle at the last step traces its ancestry back to
step 0 (the genealogy of the filter, a fixed-interval smoother of the particle paths); the track
at step k is the weighted mean of those ancestral paths at k.  So later *sensor* data (later steps
and their walls) shape the early track, never any position fix.  On long walks this is a
fixed-lag smoother: every L/2 steps the rows older than L steps (``smoother_lag_steps``, 500 by
default, about 350 m of walking) are traced from the particles of that moment and dropped, so
memory stays ≈ 22 · 1.5 L · N bytes (33 MB with the defaults) however long the walk.

Ensemble (``n_runs`` = K > 1).  Resampling makes the genealogy degenerate: after a few hundred
steps nearly every surviving particle descends from one early particle, so the smoothed track is
essentially one ancestral path, and the walk's heading offset one draw from the posterior; where
the walls allow two rotations of the walk, another seed picks the other one.  K independent
filters (seeds ``K · seed + r``, N particles each) are averaged, each run's smoothed rows with
weight 1/K::

    x̄_k = (1/K) Σ_r x_k^(r),  ȳ_k likewise,  κ̄_k = (1/K) Σ_r κ_k^(r)
    Σ̄_k = (1/K) Σ_r [Σ_k^(r) + (p_k^(r) − p̄_k)(p_k^(r) − p̄_k)ᵀ]        (the pooled spread)
    θ̄_k = atan2(Σ_r sin θ_k^(r), Σ_r cos θ_k^(r)),  δ̄_k likewise       (circular means)

that is the mean over the K runs' posteriors, closer to the posterior mean than one run's
ancestry.  (On the ILC site2/F4 walks, ``benchmarks/bench_pdr_ilc.py``, leave-one-out, K = 4
lowered the length-weighted heading error from 7.20° — the mean over 48 single seeds — to
6.90°, the mean over 12 ensembles; 8,000 particles in one filter did not help: 7.5–7.6°.)  A
mean of two modes can lie between them, inside a wall; ``alive_fraction`` is the mean over runs.

The mask: :class:`WalkableMask` has the geometry of ``clips_fusion.floorplan.FloorPlan`` (row 0
north, column 0 west, ``origin`` the south-west corner); ``clips_fusion`` builds one from a floor
plan (``grid == ACCESSIBLE``).  Use cells of 0.5–1 m for matching: a 2 m grid's walls are 2 m
thick.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .errors import warn


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class WalkableMask:
    """Where a person can walk.

    Attributes
    ----------
    walkable : ndarray of bool (rows, cols)
        True for walkable cells; row 0 is the northmost row, column 0 the westmost.
    cell_m : float
        Side of a square cell, metres.
    origin_x_m, origin_y_m : float
        South-west corner of the grid (x east, y north).  Cell (r, c) spans
        ``x ∈ origin_x + [c, c+1)·cell_m``, ``y ∈ origin_y + [rows-1-r, rows-r)·cell_m``.
    """

    walkable: np.ndarray
    cell_m: float = 1.0
    origin_x_m: float = 0.0
    origin_y_m: float = 0.0

    def __post_init__(self):
        w = np.asarray(self.walkable)
        if w.ndim != 2 or w.size == 0:
            raise ValueError(f"walkable must be a non-empty 2-D array, got shape {w.shape}")
        if not (isinstance(self.cell_m, (int, float, np.floating)) and math.isfinite(self.cell_m)
                and 0.01 <= self.cell_m <= 100):
            raise ValueError(f"cell_m must be in [0.01, 100] m, got {self.cell_m!r}")
        for name in ("origin_x_m", "origin_y_m"):
            if not math.isfinite(float(getattr(self, name))):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")
        w = w.astype(bool, copy=True)
        w.setflags(write=False)
        object.__setattr__(self, "walkable", w)
        object.__setattr__(self, "cell_m", float(self.cell_m))

    @property
    def shape(self) -> tuple[int, int]:
        return self.walkable.shape

    def xy_to_rc(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) int arrays of the cells holding the points (may lie off the grid)."""
        c = np.floor((np.asarray(x_m, float) - self.origin_x_m) / self.cell_m)
        r = self.walkable.shape[0] - 1 - np.floor((np.asarray(y_m, float) - self.origin_y_m) / self.cell_m)
        return r.astype(np.int64), c.astype(np.int64)

    def is_walkable(self, x_m, y_m) -> np.ndarray:
        """True where the point lies in a walkable cell (False off the grid and for NaN)."""
        x = np.asarray(x_m, float)
        y = np.asarray(y_m, float)
        ok = np.isfinite(x) & np.isfinite(y)
        r, c = self.xy_to_rc(np.where(ok, x, self.origin_x_m - 1), np.where(ok, y, self.origin_y_m - 1))
        rows, cols = self.walkable.shape
        inside = ok & (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        out = np.zeros(np.broadcast(r, c).shape, dtype=bool)
        out[inside] = self.walkable[r[inside], c[inside]]
        return out

    def nearest_walkable_xy(self, x_m: float, y_m: float) -> tuple[float, float] | None:
        """Centre of the walkable cell nearest to a point, or ``None`` when nothing is walkable."""
        rc = np.argwhere(self.walkable)
        if rc.size == 0:
            return None
        cx = self.origin_x_m + (rc[:, 1] + 0.5) * self.cell_m
        cy = self.origin_y_m + (self.walkable.shape[0] - rc[:, 0] - 0.5) * self.cell_m
        k = int(np.argmin((cx - x_m) ** 2 + (cy - y_m) ** 2))
        return float(cx[k]), float(cy[k])


# ---------------------------------------------------------------------------------------------
def segment_walkable(mask: WalkableMask, x0_m, y0_m, x1_m, y1_m) -> np.ndarray:
    """Whether each segment (x0, y0) → (x1, y1) passes through walkable cells only (vectorised).

    The cells a segment passes through are those between its crossings of the grid lines: the
    crossing parameters ``t ∈ (0, 1)`` of the vertical lines ``u = i`` and horizontal lines
    ``v = j`` (``u, v`` the position in cell units from the origin) are sorted, and the midpoint
    of every pair of consecutive parameters (with 0 and 1) lies inside one traversed cell.  For
    segments in general position (not through a grid vertex, not along a grid line) this is the
    exact set of :func:`segment_walkable_reference`.

    Parameters
    ----------
    mask : WalkableMask
    x0_m, y0_m, x1_m, y1_m : array_like (m,)
        Segment ends, metres.

    Returns
    -------
    ndarray of bool (m,)
    """
    x0 = np.atleast_1d(np.asarray(x0_m, float))
    y0 = np.atleast_1d(np.asarray(y0_m, float))
    x1 = np.atleast_1d(np.asarray(x1_m, float))
    y1 = np.atleast_1d(np.asarray(y1_m, float))
    cs = mask.cell_m
    u0, u1 = (x0 - mask.origin_x_m) / cs, (x1 - mask.origin_x_m) / cs
    v0, v1 = (y0 - mask.origin_y_m) / cs, (y1 - mask.origin_y_m) / cs
    finite = np.isfinite(u0) & np.isfinite(u1) & np.isfinite(v0) & np.isfinite(v1)
    u0, u1, v0, v1 = (np.where(finite, a, 0.0) for a in (u0, u1, v0, v1))
    ts = [np.zeros_like(u0), np.ones_like(u0)]
    for a0, a1 in ((u0, u1), (v0, v1)):
        f0, f1 = np.floor(a0), np.floor(a1)
        n_cross = np.abs(f1 - f0).astype(np.int64)
        kmax = int(n_cross.max()) if n_cross.size else 0
        if kmax == 0:
            continue
        j = np.arange(1, kmax + 1)[None, :]
        up = (a1 >= a0)[:, None]
        line = np.where(up, f0[:, None] + j, f0[:, None] - j + 1)
        da = (a1 - a0)[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (line - a0[:, None]) / da
        t = np.where(j <= n_cross[:, None], t, 1.0)
        ts.extend(t.T)
    t = np.sort(np.column_stack(ts), axis=1)
    tm = 0.5 * (t[:, :-1] + t[:, 1:])
    xm = x0[:, None] + tm * (x1 - x0)[:, None]
    ym = y0[:, None] + tm * (y1 - y0)[:, None]
    return mask.is_walkable(xm, ym).all(axis=1) & finite


def segment_cells_reference(mask: WalkableMask, x0_m: float, y0_m: float, x1_m: float, y1_m: float
                            ) -> list[tuple[int, int]]:
    """(row, col) of the cells a segment passes through, in order: a plain grid traversal
    (Amanatides & Woo, 1987), one cell at a time.  The reference of :func:`segment_walkable`."""
    cs = mask.cell_m
    u0, v0 = (x0_m - mask.origin_x_m) / cs, (y0_m - mask.origin_y_m) / cs
    u1, v1 = (x1_m - mask.origin_x_m) / cs, (y1_m - mask.origin_y_m) / cs
    i, j = math.floor(u0), math.floor(v0)
    i_end, j_end = math.floor(u1), math.floor(v1)
    du, dv = u1 - u0, v1 - v0
    step_i = 1 if du > 0 else -1
    step_j = 1 if dv > 0 else -1
    # parameter t of the next vertical / horizontal grid line, and the t between lines
    t_max_u = ((i + (du > 0)) - u0) / du if du != 0 else math.inf
    t_max_v = ((j + (dv > 0)) - v0) / dv if dv != 0 else math.inf
    t_delta_u = abs(1 / du) if du != 0 else math.inf
    t_delta_v = abs(1 / dv) if dv != 0 else math.inf
    rows = mask.walkable.shape[0]
    cells = [(rows - 1 - j, i)]
    n_total = abs(i_end - i) + abs(j_end - j)
    for _ in range(n_total):
        if t_max_u < t_max_v:
            i += step_i
            t_max_u += t_delta_u
        else:
            j += step_j
            t_max_v += t_delta_v
        cells.append((rows - 1 - j, i))
    return cells


def segment_walkable_reference(mask: WalkableMask, x0_m, y0_m, x1_m, y1_m) -> np.ndarray:
    """Loop version of :func:`segment_walkable` over :func:`segment_cells_reference`."""
    rows, cols = mask.walkable.shape
    out = []
    for a, b, c, d in zip(*(np.atleast_1d(np.asarray(v, float)) for v in (x0_m, y0_m, x1_m, y1_m))):
        ok = True
        for r, col in segment_cells_reference(mask, float(a), float(b), float(c), float(d)):
            if not (0 <= r < rows and 0 <= col < cols and mask.walkable[r, col]):
                ok = False
                break
        out.append(ok)
    return np.array(out, dtype=bool)


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MatchedTrack:
    """The map-matched walk: one row at the start, then one per step (like ``pdr.tracker.Track``).

    Attributes
    ----------
    t_s : ndarray (n+1,)
    x_m, y_m : ndarray (n+1,)
        Smoothed position, the floor plan's frame (x east, y north), from ``start_xy_m``.
    heading_deg : ndarray (n+1,)
        Walking heading of the step ending at the row (row 0: the first step's), clockwise from north.
    heading_offset_deg : ndarray (n+1,)
        Smoothed heading offset δ (true − sensor heading), degrees.
    stride_scale : ndarray (n+1,)
        Smoothed stride scale κ.
    stride_m : ndarray (n,)
        The matched stride of each step, κ_k s_k (κ_k smoothed).
    cov_m2 : ndarray (n+1, 2, 2)
        Weighted covariance of the ancestral paths at each row (their spread).
    alive_fraction : ndarray (n,)
        Share of the weight that survived each step's wall test (1 = no particle hit a wall).
    recovered_steps : tuple[int, ...]
        0-based steps at which every particle died and the filter recovered (in any run).
    n_particles : int
        Particles per run.
    n_runs : int
        Independent runs averaged into the track (1: a single filter; module notes, *Ensemble*).
    """

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    heading_deg: np.ndarray
    heading_offset_deg: np.ndarray
    stride_scale: np.ndarray
    stride_m: np.ndarray
    cov_m2: np.ndarray
    alive_fraction: np.ndarray
    recovered_steps: tuple = field(default_factory=tuple)
    n_particles: int = 0
    n_runs: int = 1

    def __len__(self) -> int:
        return int(len(self.t_s))

    @property
    def xy_m(self) -> np.ndarray:
        return np.column_stack([self.x_m, self.y_m])


def _check(name, value, lo, hi, lo_open=False):
    ok = isinstance(value, (int, float, np.integer, np.floating)) and math.isfinite(value)
    ok = ok and (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        left = "(" if lo_open else "["
        raise ValueError(f"{name} must be in {left}{lo}, {hi}], got {value!r}")


def systematic_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices of a systematic resampling of normalised ``weights``: one uniform draw ``u``,
    pointers ``(u + i) / N``, each picking the particle whose cumulative weight it falls in."""
    n = len(weights)
    c = np.cumsum(weights)
    c[-1] = 1.0
    return np.minimum(np.searchsorted(c, (rng.random() + np.arange(n)) / n), n - 1)


class _Rows:
    """The smoothed rows being filled in (position, offset, scale, heading, covariance)."""

    def __init__(self, n: int):
        self.x, self.y, self.dh, self.k, self.th = (np.empty(n + 1) for _ in range(5))
        self.cov = np.zeros((n + 1, 2, 2))


def _flush(buf: deque, w: np.ndarray, m: int, rows: _Rows) -> None:
    """Smooth the oldest ``m`` genealogy entries of ``buf`` and drop them: trace the ancestral
    paths of the current particles (weights ``w``) back through the buffer; the row of an entry
    is the weighted mean (circular for angles) of the paths at that step."""
    live = np.flatnonzero(w > 0)
    ww = w[live] / w[live].sum()
    lin = live.astype(np.int64)
    entries = list(buf)
    for j in range(len(entries) - 1, -1, -1):
        k, ex_, ey_, edh, elk, eth, par = entries[j]
        if j < m:
            ax, ay = ex_[lin].astype(float), ey_[lin].astype(float)
            mx, my = float(ww @ ax), float(ww @ ay)
            rows.x[k], rows.y[k] = mx, my
            dx, dy = ax - mx, ay - my
            cxy = float(ww @ (dx * dy))
            rows.cov[k] = [[float(ww @ (dx * dx)), cxy], [cxy, float(ww @ (dy * dy))]]
            d = edh[lin].astype(float)
            rows.dh[k] = math.atan2(ww @ np.sin(d), ww @ np.cos(d))
            rows.k[k] = float(ww @ np.exp(elk[lin].astype(float)))
            a = eth[lin].astype(float)
            rows.th[k] = math.atan2(ww @ np.sin(a), ww @ np.cos(a))
        lin = par[lin]  # the step's particles came from these parents (before the move)
    for _ in range(m):
        buf.popleft()


def map_match(step_t_s, stride_m, heading_rad, walkable: WalkableMask, start_xy_m, *,
              t0_s: float | None = None, start_sigma_m: float = 1.0, n_particles: int = 2000,
              heading_offset_sigma_deg: float = 15.0, heading_offset_walk_deg: float = 0.5,
              step_heading_sigma_deg: float = 3.0, stride_scale_sigma: float = 0.05,
              stride_scale_walk: float = 0.001, step_stride_sigma: float = 0.05,
              wall_likelihood: float = 0.3, resample_threshold: float = 0.5,
              recovery_heading_sigma_deg: float = 10.0, smoother_lag_steps: int | None = 500,
              seed: int = 0, n_runs: int = 1) -> MatchedTrack:
    """Constrain a dead-reckoned walk to the walkable area (particle filter; module notes).

    Parameters
    ----------
    step_t_s, stride_m, heading_rad : array_like (n,)
        Step times (s), strides ``s_k`` (m) and walking headings ``h_k`` (rad, clockwise from
        north) of the dead reckoning.
    walkable : WalkableMask
    start_xy_m : (float, float)
        Where the walk starts (x east, y north, the mask's frame); must be walkable.
    t0_s : float, optional
        Time of the start row (default: the first step's).
    start_sigma_m : float
        σ of the start position, [0, 50] m (1 m: a start point known to about a metre).
    n_particles : int
        N, [10, 100000].
    heading_offset_sigma_deg : float
        σ_δ0 of the prior heading offset, [0, 180]°.
    heading_offset_walk_deg : float
        σ_δ of the offset's random walk per step, [0, 30]°.
    step_heading_sigma_deg : float
        σ_h of each step's own heading noise, [0, 45]°.
    stride_scale_sigma : float
        σ_κ0 of log κ_0, [0, 1].
    stride_scale_walk : float
        σ_κ of log κ's random walk per step, [0, 0.2].
    step_stride_sigma : float
        σ_s, the stride scatter of one step, [0, 0.5].
    wall_likelihood : float
        λ, the weight factor of a step through a wall, [0, 1) (0: the particle dies; module notes).
    resample_threshold : float
        Resample when N_eff < resample_threshold · N, [0, 1].
    recovery_heading_sigma_deg : float
        Heading-offset widening when every particle died, [0, 180]°.
    smoother_lag_steps : int or None
        L: a row is smoothed with the sensor data of at least L later steps (between L and 1.5 L),
        [10, 100000]; ``None`` smooths the whole walk at its end (memory grows with the walk).
        Walks of fewer than 1.5 L steps are smoothed over the whole walk either way.
    seed : int
        Seeds every random draw: the same inputs and seed give the same track.  With ``n_runs``
        = K, run r (0 ≤ r < K) has seed ``K · seed + r`` (seeds 0 … K−1 for seed 0, K … 2K−1
        for seed 1: ensembles of different seeds share no run).
    n_runs : int
        K, [1, 64]: run K independent filters of ``n_particles`` each and average their smoothed
        tracks (module notes, *Ensemble*).  1 (the default) is the single filter; ``run_pdr``
        uses 4.  Costs K times the time of one run.

    Returns
    -------
    MatchedTrack

    Raises
    ------
    ValueError
        For a parameter out of range, arrays of unequal length, or a start point that is not
        walkable.
    """
    t = np.asarray(step_t_s, float).reshape(-1)
    s = np.asarray(stride_m, float).reshape(-1)
    h = np.asarray(heading_rad, float).reshape(-1)
    if not (t.shape == s.shape == h.shape):
        raise ValueError(f"step_t_s, stride_m and heading_rad must have equal lengths, "
                         f"got {t.size}, {s.size}, {h.size}")
    if np.any(~np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ValueError("step_t_s must be finite and non-decreasing")
    if np.any(~np.isfinite(s)) or np.any(s < 0) or np.any(s > 5):
        raise ValueError("stride_m must be finite and within [0, 5] m")
    if np.any(~np.isfinite(h)):
        raise ValueError("heading_rad must be finite")
    if not isinstance(walkable, WalkableMask):
        raise ValueError(f"walkable must be a WalkableMask, got {type(walkable).__name__}")
    if not (isinstance(n_particles, (int, np.integer)) and 10 <= n_particles <= 100_000):
        raise ValueError(f"n_particles must be an integer in [10, 100000], got {n_particles!r}")
    if not (isinstance(n_runs, (int, np.integer)) and 1 <= n_runs <= 64):
        raise ValueError(f"n_runs must be an integer in [1, 64], got {n_runs!r}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    _check("start_sigma_m", start_sigma_m, 0, 50)
    _check("heading_offset_sigma_deg", heading_offset_sigma_deg, 0, 180)
    _check("heading_offset_walk_deg", heading_offset_walk_deg, 0, 30)
    _check("step_heading_sigma_deg", step_heading_sigma_deg, 0, 45)
    _check("stride_scale_sigma", stride_scale_sigma, 0, 1)
    _check("stride_scale_walk", stride_scale_walk, 0, 0.2)
    _check("step_stride_sigma", step_stride_sigma, 0, 0.5)
    _check("resample_threshold", resample_threshold, 0, 1)
    _check("recovery_heading_sigma_deg", recovery_heading_sigma_deg, 0, 180)
    if smoother_lag_steps is not None and not (
            isinstance(smoother_lag_steps, (int, np.integer)) and 10 <= smoother_lag_steps <= 100_000):
        raise ValueError(f"smoother_lag_steps must be None or an integer in [10, 100000], got {smoother_lag_steps!r}")
    if not (isinstance(wall_likelihood, (int, float)) and 0 <= wall_likelihood < 1):
        raise ValueError(f"wall_likelihood must be in [0, 1), got {wall_likelihood!r}")
    try:
        sx, sy = (float(v) for v in start_xy_m)
    except (TypeError, ValueError):
        raise ValueError(f"start_xy_m must be a pair of numbers (x_m, y_m), got {start_xy_m!r}") from None
    if not (math.isfinite(sx) and math.isfinite(sy)):
        raise ValueError(f"start_xy_m must be finite, got {start_xy_m!r}")
    if not walkable.is_walkable(sx, sy):
        near = walkable.nearest_walkable_xy(sx, sy)
        hint = "the mask has no walkable cell" if near is None else \
            f"the nearest walkable cell centre is ({near[0]:.2f}, {near[1]:.2f}) m"
        raise ValueError(f"start_xy_m = ({sx:.2f}, {sy:.2f}) m is not in a walkable cell of the floor plan; {hint}")

    params = dict(start_sigma_m=start_sigma_m, n_particles=int(n_particles),
                  heading_offset_sigma_deg=heading_offset_sigma_deg, heading_offset_walk_deg=heading_offset_walk_deg,
                  step_heading_sigma_deg=step_heading_sigma_deg, stride_scale_sigma=stride_scale_sigma,
                  stride_scale_walk=stride_scale_walk, step_stride_sigma=step_stride_sigma,
                  wall_likelihood=wall_likelihood, resample_threshold=resample_threshold,
                  recovery_heading_sigma_deg=recovery_heading_sigma_deg, smoother_lag_steps=smoother_lag_steps)
    k_runs = int(n_runs)
    runs = [_run_filter(t, s, h, walkable, sx, sy, seed=k_runs * int(seed) + r, **params) for r in range(k_runs)]
    rows, alive_frac, recovered = _combine(runs) if k_runs > 1 else runs[0]
    n = len(t)
    if n:
        rows.th[0] = rows.th[1]
    if recovered:
        where = "" if k_runs == 1 else f" in at least one of {k_runs} runs"
        warn(f"map matching: the walk did not fit the floor plan at {len(recovered)} of {n} steps{where} "
             f"(first at step {recovered[0]}); the filter recovered there, check the start point and the plan")
    if t0_s is None:
        t0_s = float(t[0]) if n else 0.0
    return MatchedTrack(
        t_s=np.concatenate([[float(t0_s)], t]),
        x_m=rows.x, y_m=rows.y,
        heading_deg=np.mod(np.degrees(rows.th), 360.0),
        heading_offset_deg=np.degrees(rows.dh),
        stride_scale=rows.k,
        stride_m=rows.k[1:] * s,
        cov_m2=rows.cov,
        alive_fraction=alive_frac,
        recovered_steps=tuple(recovered),
        n_particles=int(n_particles),
        n_runs=k_runs,
    )


def _run_filter(t, s, h, walkable, sx, sy, *, seed, start_sigma_m, n_particles, heading_offset_sigma_deg,
                heading_offset_walk_deg, step_heading_sigma_deg, stride_scale_sigma, stride_scale_walk,
                step_stride_sigma, wall_likelihood, resample_threshold, recovery_heading_sigma_deg,
                smoother_lag_steps):
    """One particle filter over validated inputs (:func:`map_match`): its smoothed rows, the
    surviving weight share per step and the steps at which it recovered."""
    rng = np.random.default_rng(seed)
    n_p = int(n_particles)
    n = len(t)
    # --- prior: start positions restricted to walkable cells (rejection, then the start itself)
    px = sx + start_sigma_m * rng.standard_normal(n_p)
    py = sy + start_sigma_m * rng.standard_normal(n_p)
    for _ in range(20):
        bad = ~walkable.is_walkable(px, py) | ~segment_walkable(walkable, np.full(n_p, sx), np.full(n_p, sy), px, py)
        if not bad.any():
            break
        px[bad] = sx + start_sigma_m * rng.standard_normal(int(bad.sum()))
        py[bad] = sy + start_sigma_m * rng.standard_normal(int(bad.sum()))
    else:
        px[bad], py[bad] = sx, sy
    dh = math.radians(heading_offset_sigma_deg) * rng.standard_normal(n_p)
    logk = stride_scale_sigma * rng.standard_normal(n_p)
    w = np.full(n_p, 1.0 / n_p)

    # genealogy: per step the particles after the move and the index of their parent; rows
    # older than the lag are smoothed and dropped in blocks (module notes)
    rows = _Rows(n)
    buf: deque = deque()
    buf.append((0, px.astype(np.float32), py.astype(np.float32), dh.astype(np.float32), logk.astype(np.float32),
                ((h[0] if n else 0.0) + dh).astype(np.float32), np.arange(n_p, dtype=np.int32)))
    block = None if smoother_lag_steps is None else max(1, int(smoother_lag_steps) // 2)
    alive_frac = np.ones(n)
    recovered = []
    sig_dw = math.radians(heading_offset_walk_deg)
    sig_h = math.radians(step_heading_sigma_deg)
    sig_rec = math.radians(recovery_heading_sigma_deg)
    idx_all = np.arange(n_p, dtype=np.int32)
    for k in range(n):
        # resample when N_eff = 1 / Σ w² < threshold · N
        anc = idx_all
        if 1.0 / np.sum(w * w) < resample_threshold * n_p:
            anc = systematic_resample(w, rng).astype(np.int32)
            px, py, dh, logk = px[anc], py[anc], dh[anc], logk[anc]
            w = np.full(n_p, 1.0 / n_p)
        # process: δ_k = δ_{k-1} + σ_δ ε ; log κ_k = log κ_{k-1} + σ_κ ε
        dh = dh + sig_dw * rng.standard_normal(n_p)
        logk = logk + stride_scale_walk * rng.standard_normal(n_p)
        # θ_k = h_k + δ_k + σ_h ε ; ℓ_k = κ_k s_k (1 + σ_s ε)
        th = h[k] + dh + sig_h * rng.standard_normal(n_p)
        ell = np.exp(logk) * s[k] * np.maximum(1.0 + step_stride_sigma * rng.standard_normal(n_p), 0.0)
        nx = px + ell * np.sin(th)
        ny = py + ell * np.cos(th)
        # measurement: w_k = w_{k-1} · (1 | wall_likelihood)
        ok = segment_walkable(walkable, px, py, nx, ny)
        w_new = np.where(ok, w, w * wall_likelihood)
        total = float(w_new.sum())
        alive_frac[k] = total / float(w.sum())
        if total <= 0.0:  # every particle died: recover (module notes)
            land = walkable.is_walkable(nx, ny) & (w > 0)
            w_new = np.where(land, w, 0.0) if land.any() else w.copy()
            if not recovered or recovered[-1] != k - 1:  # widen once per run of recoveries
                dh = dh + sig_rec * rng.standard_normal(n_p)
            recovered.append(k)
            total = float(w_new.sum())
        w = w_new / total
        px, py = nx, ny
        buf.append((k + 1, px.astype(np.float32), py.astype(np.float32), dh.astype(np.float32),
                    logk.astype(np.float32), th.astype(np.float32), anc))
        if block is not None and len(buf) >= smoother_lag_steps + block:
            _flush(buf, w, block, rows)
    _flush(buf, w, len(buf), rows)
    return rows, alive_frac, recovered


def _combine(runs) -> tuple[_Rows, np.ndarray, list]:
    """The ensemble of K runs (module notes, *Ensemble*): mean positions, pooled covariance,
    circular means of the angles, mean stride scale and surviving weight, the union of the
    recovered steps."""
    rws = [r[0] for r in runs]
    out = _Rows(len(rws[0].x) - 1)
    xs, ys = np.array([r.x for r in rws]), np.array([r.y for r in rws])
    # x̄_k = (1/K) Σ_r x_k^(r)
    out.x, out.y = xs.mean(axis=0), ys.mean(axis=0)
    # Σ_k = (1/K) Σ_r [Σ_k^(r) + (p_k^(r) − p̄_k)(p_k^(r) − p̄_k)ᵀ]
    d = np.stack([xs - out.x, ys - out.y], axis=-1)  # (K, n+1, 2)
    out.cov = np.mean([r.cov for r in rws], axis=0) + np.einsum("rki,rkj->kij", d, d) / len(rws)
    for name in ("dh", "th"):  # circular means
        a = np.array([getattr(r, name) for r in rws])
        setattr(out, name, np.arctan2(np.sin(a).mean(axis=0), np.cos(a).mean(axis=0)))
    out.k = np.mean([r.k for r in rws], axis=0)
    alive = np.mean([r[1] for r in runs], axis=0)
    recovered = sorted(set().union(*(r[2] for r in runs)))
    return out, alive, recovered


__all__ = ["WalkableMask", "MatchedTrack", "map_match", "segment_walkable", "segment_walkable_reference",
           "segment_cells_reference", "systematic_resample"]
