"""Monte-Carlo of the paper's simulation (Section V-B, V-C; Figs. 15–18, Table III).

One *run* places a team on the floor plan, walks every member by random room search mobility
(:mod:`clips_fusion.mobility`) one cell per tick, and feeds the CLIPS team engine
(:class:`clips_fusion.team.TeamLocalizer`) what the phones would see:

* beacon rounds: the measured path loss from sender i to receiver j is the RSS map value plus
  Gaussian error, ``m(i, j) = L(p_i, p_j) + ε``, ``ε ~ N(0, σ²)`` (the paper: "N(0 dB, 5 dB), mean 0
  and variance = 5 dB"; default ``σ = √5 ≈ 2.24 dB``, the harsher reading is ``σ = 5 dB``); a
  round at the start and then every ``beacon_every_m`` metres walked (default every 2 m cell; the
  paper does not say how often its nodes beacon), or only the initial scan;
* displacement events (:class:`pdr.displacement.Displacement`) every cell walked (``cell_m``,
  2 m), exact as in the paper, or with stride and heading noise (our extension, :class:`DrNoise`);
* location sharing: ``n_anchors`` members know their position (mobile anchors, Fig. 18), and
  members that converge broadcast their cell (the engine's ``share_locations``, Fig. 1f); members
  also share their feasible sets (Section VI-A, the paper's future work; ``share_feasible_sets``).

At every ``report_every_m`` metres walked the run records, for each member that is not an anchor,
the feasible coordinate ratio (FCR), whether the true cell is among the candidates (hit), and the
positioning error — the metrics of :mod:`clips_fusion.metrics`.  The paper's error is "the average
distance error from the feasible coordinates to true coordinates", ``e = (1/|F|) Σ_v ||x_v − x||``;
for an engine that weighs its candidates (the Bayes grid filter) we use the belief-weighted mean
``e = Σ w_v ||x_v − x|| / Σ w_v`` over the reported cells, which is the paper's plain mean when
the cells weigh the same (the hard engines); the plain mean is kept too (``error_set_m``).
:func:`summarize` averages them over runs and members.

Engines (``SimConfig.elimination`` × ``rss_likelihood``, the presets of :data:`ENGINES`): ``hard``
(default), ``paper``, ``bayes`` with Algorithm 1's binary feasible sets, and ``bayes-gaussian``,
``bayes-pairwise`` with the soft RSS likelihoods of :class:`~clips_fusion.team.TeamLocalizer`
(pairwise is what ``clips locate`` uses; it uses the peers' broad beliefs from the first rounds
and closes most of the 10–20 m gap to the paper's Table III).  The paper's plain scheme is
``SimConfig(elimination="paper", cell_capacity=1, share_feasible_sets=False, beacon_every_m=None)``.

Runs are independent; :func:`run_sweep` spreads (configuration, run) tasks over any
``concurrent.futures.Executor`` (a ``ProcessPoolExecutor`` by default, Dask's ``Client.get_executor()``
plugs in unchanged).  Run ``r`` draws its random numbers from the ``r``-th child of
``numpy.random.SeedSequence(seed)`` (one child for the walks, one for the noise), so results depend on
the seed only — not on the executor, the job count or the order in which tasks finish — and all
configurations of a sweep see the same walks (common random numbers).
"""

from __future__ import annotations

import hashlib
import math
import os
import warnings
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from typing import Callable, Sequence

import numpy as np

from pdr.displacement import Displacement

from .floorplan import FloorPlan
from .mobility import PathPlanner, Rooms, find_rooms, team_walks

SIGMA_PAPER_DB = math.sqrt(5.0)  # "variance = 5 dB" read as written
TABLE3_DISTANCES_M = (10, 20, 30, 40, 50, 60, 70, 80)
ELIMINATIONS = ("hard", "paper", "bayes")
RSS_LIKELIHOODS = ("binary", "gaussian", "pairwise")
#: ``--engine`` presets: name -> (elimination, rss_likelihood)
ENGINES = {
    "hard": ("hard", "binary"),
    "paper": ("paper", "binary"),
    "bayes": ("bayes", "binary"),
    "bayes-gaussian": ("bayes", "gaussian"),
    "bayes-pairwise": ("bayes", "pairwise"),
}


# --------------------------------------------------------------------------- configuration
MAX_SIM_MEMBERS = 100  # SimConfig.n_members: at most this many (each round matches every pair)


@dataclass(frozen=True)
class DrNoise:
    """Dead-reckoning error per displacement event (our extension; the paper's DR is exact).

    Attributes
    ----------
    stride_frac : float
        Standard deviation of the relative length error of each event (0.1 = ±10 %).
    heading_deg : float
        Standard deviation of the heading error of each event, degrees.
    """

    stride_frac: float = 0.0
    heading_deg: float = 0.0

    def __post_init__(self):
        if not (math.isfinite(self.stride_frac) and 0.0 <= self.stride_frac < 1.0):
            raise ValueError(f"stride_frac = {self.stride_frac!r} must be in [0, 1)")
        if not (math.isfinite(self.heading_deg) and 0.0 <= self.heading_deg <= 90.0):
            raise ValueError(f"heading_deg = {self.heading_deg!r} must be in [0, 90] degrees")

    @property
    def exact(self) -> bool:
        return self.stride_frac == 0.0 and self.heading_deg == 0.0

    @classmethod
    def parse(cls, text: str | None) -> "DrNoise":
        """Parse ``"stride=0.1,heading=10"`` (either key may be left out; ``""``/``"none"`` = exact)."""
        if text is None or text.strip().lower() in ("", "none", "exact", "0"):
            return cls()
        kw = {}
        for part in text.split(","):
            key, sep, value = part.partition("=")
            key = key.strip().lower()
            names = {"stride": "stride_frac", "heading": "heading_deg"}
            if not sep or key not in names:
                raise ValueError(f"dr_noise = {text!r}: expected stride=FRACTION,heading=DEGREES, e.g. stride=0.1,heading=10")
            try:
                kw[names[key]] = float(value)
            except ValueError:
                raise ValueError(f"dr_noise = {text!r}: {value.strip()!r} is not a number") from None
        return cls(**kw)

    def __str__(self) -> str:
        return "exact" if self.exact else f"stride={self.stride_frac:g},heading={self.heading_deg:g}"


@dataclass(frozen=True)
class SimConfig:
    """One simulated setting (Section V-B defaults).

    Attributes
    ----------
    n_members : int
        Team size (anchors included).
    alpha_db : float
        Slack α of the RSS matching, |m − L| ≤ α.
    sigma_db : float
        Standard deviation σ of the Gaussian RSS error, dB (default √5: "variance = 5 dB").
    use_rss : bool
        False: no RSS matching, every accessible cell is a candidate at the start (the paper's
        "w/o RSS" column of Table III).
    n_anchors : int
        Members that know their position (mobile anchors, Fig. 18); they are not scored.
    max_distance_m : float
        Distance each member walks.
    report_every_m : float
        Metrics are recorded at 0, this, twice this, ... up to ``max_distance_m``.
    speed_mps : float
        Walking speed (2.5 m/s); sets the clock, ``cell_m / speed_mps`` seconds per cell.
    beacon_every_m : float or None
        A beacon round every this many metres walked (rounded to whole cells; default 2 m = one
        round per displacement event, 0.8 s at 2.5 m/s); below a cell, ``round(cell_m /
        beacon_every_m)`` rounds per cell walked (members stay at their cells, each round draws
        fresh noise; 0.25 m = 10 rounds/s at 2.5 m/s); None = only the initial scan at t = 0.
    max_pathloss_db : float or None
        Beacons with a larger true path loss are not heard (receiver sensitivity); None = all heard.
    dr_noise : DrNoise
    elimination : {"hard", "paper", "bayes"}
        Candidate elimination of the engine (:class:`~clips_fusion.candidates.EliminationParams`):
        ``hard`` (default: the engine's robust hard set, a tolerance from the event covariance and
        one RSS miss allowed), ``paper`` (only the landing cell survives, scans intersect),
        ``bayes`` (discrete Bayes grid filter).
    share_locations : bool
        Converged members broadcast their cell and act as mobile anchors (Fig. 1f; the paper).
    share_feasible_sets : bool
        Unconverged members' candidate sets constrain where they sit in the others' matching
        (Section VI-A, the paper's future work; default on: from 30 m on it cuts the error 3-4x).
    converge_radius_m : float or None
        A member has converged (and, with location sharing, broadcasts its cell) when one cluster
        of spread at most this remains; None = the engine's default.
    cell_capacity : int
        Members one cell may hold in the matching (1 = the paper's distinct points; default 2,
        since RRSM walkers share 2 m cells in corridors and doors).
    rss_likelihood : {"binary", "gaussian", "pairwise"}
        How a beacon round enters the belief (:class:`~clips_fusion.team.TeamLocalizer`):
        ``binary`` is Algorithm 1's feasible set (the paper); ``gaussian`` and ``pairwise`` are
        the soft likelihoods of the Bayes engine (need ``elimination="bayes"``).
    rss_model_sigma_db : float
        σ the soft likelihoods assume (RSS noise plus map error), dB; the engine's default 6.
    converge_hold : int
        Events a member must meet the convergence criterion before it counts as converged and
        broadcasts its cell (1 = at once, the paper).
    """

    n_members: int = 10
    alpha_db: float = 10.0
    sigma_db: float = SIGMA_PAPER_DB
    use_rss: bool = True
    n_anchors: int = 0
    max_distance_m: float = 80.0
    report_every_m: float = 10.0
    speed_mps: float = 2.5
    beacon_every_m: float | None = 2.0
    max_pathloss_db: float | None = None
    dr_noise: DrNoise = field(default_factory=DrNoise)
    elimination: str = "hard"
    share_locations: bool = True
    share_feasible_sets: bool = True
    converge_radius_m: float | None = None
    cell_capacity: int = 2
    rss_likelihood: str = "binary"
    rss_model_sigma_db: float = 6.0
    converge_hold: int = 1

    def __post_init__(self):
        if self.rss_likelihood not in RSS_LIKELIHOODS:
            raise ValueError(f"rss_likelihood = {self.rss_likelihood!r} must be one of {', '.join(RSS_LIKELIHOODS)}")
        if self.rss_likelihood != "binary" and self.elimination != "bayes":
            raise ValueError(f"rss_likelihood = {self.rss_likelihood!r} needs elimination = 'bayes' (the hard set has no weights)")
        if not (math.isfinite(self.rss_model_sigma_db) and 0.1 <= self.rss_model_sigma_db <= 50.0):
            raise ValueError(f"rss_model_sigma_db = {self.rss_model_sigma_db!r} must be in [0.1, 50] dB")
        if not (isinstance(self.converge_hold, int) and 1 <= self.converge_hold <= 1000):
            raise ValueError(f"converge_hold = {self.converge_hold!r} must be an integer in [1, 1000]")
        if not (isinstance(self.cell_capacity, int) and self.cell_capacity >= 1):
            raise ValueError(f"cell_capacity = {self.cell_capacity!r} must be an integer >= 1")
        if self.elimination not in ELIMINATIONS:
            raise ValueError(f"elimination = {self.elimination!r} must be one of {', '.join(ELIMINATIONS)}")
        if not 1 <= int(self.n_members) <= MAX_SIM_MEMBERS:
            raise ValueError(f"n_members = {self.n_members!r} must be in [1, {MAX_SIM_MEMBERS}] (the paper simulates 1-15)")
        if not 0 <= int(self.n_anchors) < int(self.n_members):
            raise ValueError(f"n_anchors = {self.n_anchors!r} must be in [0, n_members - 1 = {int(self.n_members) - 1}]")
        if not (math.isfinite(self.alpha_db) and self.alpha_db >= 0):
            raise ValueError(f"alpha_db = {self.alpha_db!r} must be >= 0 dB")
        if not (math.isfinite(self.sigma_db) and self.sigma_db >= 0):
            raise ValueError(f"sigma_db = {self.sigma_db!r} must be >= 0 dB")
        if not (math.isfinite(self.max_distance_m) and self.max_distance_m >= 0):
            raise ValueError(f"max_distance_m = {self.max_distance_m!r} must be >= 0 m")
        if not (math.isfinite(self.report_every_m) and self.report_every_m > 0):
            raise ValueError(f"report_every_m = {self.report_every_m!r} must be > 0 m")
        if not (math.isfinite(self.speed_mps) and self.speed_mps > 0):
            raise ValueError(f"speed_mps = {self.speed_mps!r} must be > 0 m/s")
        if self.beacon_every_m is not None and not self.beacon_every_m > 0:
            raise ValueError(f"beacon_every_m = {self.beacon_every_m!r} must be > 0 m or None")
        if self.converge_radius_m is not None and not (math.isfinite(self.converge_radius_m) and self.converge_radius_m >= 0):
            raise ValueError(f"converge_radius_m = {self.converge_radius_m!r} must be >= 0 m or None")
        if self.max_pathloss_db is not None and not math.isfinite(self.max_pathloss_db):
            raise ValueError(f"max_pathloss_db = {self.max_pathloss_db!r} must be a finite dB value or None")
        if not isinstance(self.dr_noise, DrNoise):
            raise ValueError(f"dr_noise = {self.dr_noise!r} must be a DrNoise")

    @property
    def engine(self) -> str:
        """The ``--engine`` preset name of (elimination, rss_likelihood)."""
        return next(k for k, v in ENGINES.items() if v == (self.elimination, self.rss_likelihood))

    @classmethod
    def with_engine(cls, name: str, **kw) -> "SimConfig":
        """A configuration with the ``--engine`` preset ``name`` (see :data:`ENGINES`)."""
        if name not in ENGINES:
            raise ValueError(f"engine = {name!r} must be one of {', '.join(ENGINES)}")
        elim, lik = ENGINES[name]
        return cls(elimination=elim, rss_likelihood=lik, **kw)

    def params(self) -> dict:
        """Plain dict of the parameters (for JSON / CSV)."""
        d = asdict(self)
        d["dr_noise"] = str(self.dr_noise)
        return d


# ------------------------------------------------------------------------------ the map
@dataclass(frozen=True, eq=False)
class MapSource:
    """Where a worker gets the RSS map: built from the floor plan by the path-loss model, or loaded.

    Only this small record travels to the workers; each worker process builds (or loads) the map
    once and keeps it (:func:`resolve_map`), so a cluster executor does not ship an N × N matrix
    with every task.

    Attributes
    ----------
    floorplan : FloorPlan
    rssmap_path : str or None
        An ``.npz`` written by ``clips rssmap`` (None: the model map).
    model_kwargs : tuple of (name, value)
        Parameters of :class:`clips_fusion.rssmap.PathLossModel` (empty: its defaults).
    """

    floorplan: FloorPlan
    rssmap_path: str | None = None
    model_kwargs: tuple = ()

    @property
    def key(self) -> str:
        h = hashlib.sha1(np.ascontiguousarray(self.floorplan.grid).tobytes())
        h.update(repr((self.floorplan.grid.shape, self.floorplan.cell_m, self.rssmap_path, self.model_kwargs)).encode())
        return h.hexdigest()


_MAP_CACHE: dict[str, object] = {}


def resolve_map(source: MapSource):
    """The :class:`clips_fusion.rssmap.RssMap` of ``source``, built once per process."""
    rm = _MAP_CACHE.get(source.key)
    if rm is None:
        from . import rssmap as _rssmap

        if source.rssmap_path is not None:
            rm = _rssmap.RssMap.load(source.rssmap_path)
        else:
            model = _rssmap.PathLossModel(**dict(source.model_kwargs))
            rm = _rssmap.build_rssmap(source.floorplan, model, dtype=np.float32)
        if len(_MAP_CACHE) >= 4:
            _MAP_CACHE.clear()
        _MAP_CACHE[source.key] = rm
    return rm


_ROOMS_CACHE: dict[str, tuple[Rooms, PathPlanner]] = {}


def _rooms_for(source: MapSource) -> tuple[Rooms, PathPlanner]:
    got = _ROOMS_CACHE.get(source.key)
    if got is None:
        got = (find_rooms(source.floorplan), PathPlanner(source.floorplan))
        if len(_ROOMS_CACHE) >= 4:
            _ROOMS_CACHE.clear()
        _ROOMS_CACHE[source.key] = got
    return got


# ------------------------------------------------------------------------------- one run
@dataclass(frozen=True)
class RunResult:
    """Metrics of one run at each report distance; columns are the scored (non-anchor) members.

    Attributes
    ----------
    distance_m : ndarray, (K,)
    fcr : ndarray, (K, M)
        Feasible coordinate ratio of each member: candidates / accessible cells.
    hit : ndarray of bool, (K, M)
        The member's true cell is among its candidates.
    error_m : ndarray, (K, M)
        Positioning error (Table III): the mean distance from the member's candidates to its true
        position, each candidate weighted by the engine's belief ``w_v`` (renormalised over the
        reported set), ``e = Σ w_v ||x_v − x|| / Σ w_v``.  The hard engines report equally
        weighted cells, so there it is the paper's plain mean over the feasible cells.
    converged : ndarray of bool, (K, M)
        The engine reports the member converged (one cluster left).
    grid_fraction : float
        Accessible cells / all grid cells (``fcr * grid_fraction`` is the paper's testbed FCR,
        "divided by all the coordinates in the floor-plan").
    reseeded : ndarray of bool, (K, M), optional
        The member's candidate set has emptied and been re-seeded at least once so far.
    collocated : ndarray of bool, (K, M), optional
        Another member stands in the same cell at that moment (Algorithm 1 puts the peers at
        points other than the receiver's, so a scan then cannot keep the true cell).
    error_set_m : ndarray, (K, M), optional
        The unweighted mean distance over the reported set (the Bayes engines report the cells
        holding ``credible_mass`` of the belief); equals ``error_m`` for the hard engines.
    """

    distance_m: np.ndarray
    fcr: np.ndarray
    hit: np.ndarray
    error_m: np.ndarray
    converged: np.ndarray
    grid_fraction: float = 1.0
    reseeded: np.ndarray | None = None
    collocated: np.ndarray | None = None
    error_set_m: np.ndarray | None = None


MAX_SIM_CELLS_WALKED = 100_000  # cells each member walks (--distance / --cell)
MAX_SIM_REPORTS = 10_000  # report distances (--distance / --every)
MAX_SIM_ROUNDS_PER_CELL = 100  # beacon rounds per cell walked (--cell / --beacon-every)


def check_cell_grid(cfg: SimConfig, cell_m: float) -> None:
    """The run's distances on the floor plan's cells: a member walks one cell per displacement
    event, so the metrics can only be read at whole cells (``report_every_m`` a multiple of
    ``cell_m``) and a beacon round comes every whole number of cells, or a whole number of rounds
    per cell; and the run must be finite in memory and time.  Raises ValueError naming what to give
    (before, ``report_every_m`` = 1 m on 2 m cells gave rows of zeros and values under the wrong
    distances)."""
    def whole(x: float) -> bool:
        return abs(x - round(x)) <= 1e-6 * max(1.0, abs(x)) and round(x) >= 1

    if not whole(cfg.report_every_m / cell_m):
        k = max(1, round(cfg.report_every_m / cell_m))
        raise ValueError(f"report_every_m = {cfg.report_every_m:g} m is not a whole number of {cell_m:g} m cells (a member "
                         f"moves a cell per event); give a multiple of {cell_m:g}, e.g. {k * cell_m:g}")
    if cfg.max_distance_m / cell_m > MAX_SIM_CELLS_WALKED:
        raise ValueError(f"max_distance_m = {cfg.max_distance_m:g} m is {cfg.max_distance_m / cell_m:.3g} cells walked, "
                         f"more than {MAX_SIM_CELLS_WALKED:,}; give at most {MAX_SIM_CELLS_WALKED * cell_m:g} m")
    if cfg.max_distance_m / cfg.report_every_m > MAX_SIM_REPORTS:
        raise ValueError(f"max_distance_m / report_every_m = {cfg.max_distance_m / cfg.report_every_m:.3g} reports, more than "
                         f"{MAX_SIM_REPORTS:,}; report less often")
    b = cfg.beacon_every_m
    if b is not None and not (whole(b / cell_m) or whole(cell_m / b)):
        raise ValueError(f"beacon_every_m = {b:g} m is neither a whole number of {cell_m:g} m cells nor a whole fraction "
                         f"of one; give e.g. {cell_m:g}, {2 * cell_m:g} or {cell_m / 2:g}")
    if b is not None and cell_m / b > MAX_SIM_ROUNDS_PER_CELL:
        raise ValueError(f"beacon_every_m = {b:g} m is {cell_m / b:.3g} rounds per cell, more than "
                         f"{MAX_SIM_ROUNDS_PER_CELL}; give at least {cell_m / MAX_SIM_ROUNDS_PER_CELL:g} m")


def _report_ticks(cfg: SimConfig, cell_m: float) -> tuple[np.ndarray, np.ndarray]:
    n_report = int(math.floor(cfg.max_distance_m / cfg.report_every_m + 1e-9))
    dist = np.arange(n_report + 1) * cfg.report_every_m
    ticks = np.rint(dist / cell_m).astype(np.int64)
    return dist, ticks


def noisy_displacement(
    d_xy_m: np.ndarray, t_s: float, noise: DrNoise, rng: np.random.Generator
) -> Displacement:
    """The displacement event a tracker would report for the true step ``d_xy_m`` (x east, y north).

    Length × (1 + N(0, stride_frac²)), heading + N(0, heading_deg²); the covariance is the one of
    that error model, along-track variance ``(stride_frac · ℓ)²`` and cross-track ``(ℓ · σ_θ)²``
    rotated to the heading.
    """
    dx, dy = float(d_xy_m[0]), float(d_xy_m[1])
    length = math.hypot(dx, dy)
    heading = math.atan2(dx, dy)  # clockwise from north
    if not noise.exact:
        length *= 1.0 + noise.stride_frac * rng.standard_normal()
        heading += math.radians(noise.heading_deg) * rng.standard_normal()
        dx, dy = length * math.sin(heading), length * math.cos(heading)
    s_along = noise.stride_frac * length
    s_cross = length * math.radians(noise.heading_deg)
    u = np.array([math.sin(heading), math.cos(heading)])  # along-track unit vector
    v = np.array([math.cos(heading), -math.sin(heading)])  # cross-track
    cov = s_along**2 * np.outer(u, u) + s_cross**2 * np.outer(v, v)
    return Displacement(
        t_s=float(t_s),
        dx_m=dx,
        dy_m=dy,
        cov_m2=((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1]))),
        heading_deg=math.degrees(heading) % 360.0,
    )


def measured_pathloss(
    pathloss_true_db: np.ndarray, sigma_db: float, rng: np.random.Generator, max_pathloss_db: float | None = None
) -> dict:
    """Beacon round ``{receiver: {sender: m(i, j)}}`` from the true (M, M) path loss ``L(p_i, p_j)``.

    ``m(i, j) = L(p_i, p_j) + ε``, ``ε ~ N(0, σ²)`` independently for each ordered pair; pairs whose
    true path loss exceeds ``max_pathloss_db`` are not heard.
    """
    m = pathloss_true_db.shape[0]
    noise = rng.standard_normal((m, m)) * sigma_db
    out = {}
    for j in range(m):
        heard = {}
        for i in range(m):
            if i == j:
                continue
            if max_pathloss_db is not None and pathloss_true_db[i, j] > max_pathloss_db:
                continue
            heard[i] = float(pathloss_true_db[i, j] + noise[i, j])
        out[j] = heard
    return out


def simulate_run(source: MapSource, cfg: SimConfig, seed: np.random.SeedSequence) -> RunResult:
    """One Monte-Carlo run (see the module docstring); pure given ``seed``.

    The engine's re-seed warnings are silenced here (a Monte-Carlo expects them); they are
    counted instead (``RunResult.reseeded``).
    """
    from pdr.errors import ClipsWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ClipsWarning)
        return _simulate_run(source, cfg, seed)


def _simulate_run(source: MapSource, cfg: SimConfig, seed: np.random.SeedSequence) -> RunResult:
    from . import metrics

    fp = source.floorplan
    rooms, planner = _rooms_for(source)
    # children 0 and 1 of ``seed``, derived without SeedSequence.spawn (which is stateful: a
    # second call on the same object would give other children)
    walk_seed, noise_seed = (
        np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, k), pool_size=seed.pool_size) for k in (0, 1)
    )
    rng_walk = np.random.default_rng(walk_seed)
    rng = np.random.default_rng(noise_seed)
    check_cell_grid(cfg, fp.cell_m)
    dist, ticks = _report_ticks(cfg, fp.cell_m)
    n_ticks = int(ticks[-1])
    walks = team_walks(fp, rooms, cfg.n_members, n_ticks, rng_walk, planner=planner)
    xy = fp.cell_xy_m[walks]  # (M, T+1, 2)
    dt_s = fp.cell_m / cfg.speed_mps
    rssmap = resolve_map(source) if cfg.use_rss else None

    members = list(range(cfg.n_members))
    anchors = members[: cfg.n_anchors]
    scored = members[cfg.n_anchors :]
    loc = _engine_new(fp, rssmap, cfg)
    beacon_ticks = set()
    per_tick = 1
    if cfg.use_rss:
        beacon_ticks.add(0)
        if cfg.beacon_every_m is not None:
            every = max(1, int(round(cfg.beacon_every_m / fp.cell_m)))
            beacon_ticks.update(range(0, n_ticks + 1, every))
            per_tick = max(1, int(round(fp.cell_m / cfg.beacon_every_m)))

    K, M = dist.size, len(scored)
    fcr = np.zeros((K, M))
    hit = np.zeros((K, M), dtype=bool)
    err = np.zeros((K, M))
    err_set = np.zeros((K, M))
    conv = np.zeros((K, M), dtype=bool)
    reseeded = np.zeros((K, M), dtype=bool)
    coloc = np.zeros((K, M), dtype=bool)
    report_at = {int(t): k for k, t in enumerate(ticks)}
    for t in range(n_ticks + 1):
        t_s = t * dt_s
        if t > 0:
            for mbr in members:
                d = noisy_displacement(xy[mbr, t] - xy[mbr, t - 1], t_s, cfg.dr_noise, rng)
                _engine_displacement(loc, mbr, d, anchor=mbr in anchors, truth_cell=int(walks[mbr, t]))
        if t in beacon_ticks:
            cells = walks[:, t]
            true_db = _true_pathloss(rssmap, cells)
            for a in anchors:
                _engine_anchor(loc, a, int(cells[a]), t_s)
            for i in range(per_tick):  # several rounds per cell: same positions, fresh noise
                _engine_beacons(loc, t_s + i * dt_s / per_tick,
                                measured_pathloss(true_db, cfg.sigma_db, rng, cfg.max_pathloss_db))
        k = report_at.get(t)
        if k is not None:
            for col, mbr in enumerate(scored):
                cand, w, is_conv, n_reseeds = _engine_candidates(loc, mbr)
                reseeded[k, col] = n_reseeds > 0
                coloc[k, col] = bool((walks[:, t] == walks[mbr, t]).sum() > 1)
                truth_xy = xy[mbr, t]
                fcr[k, col] = metrics.feasible_coordinate_ratio(cand.size, fp)
                hit[k, col] = metrics.is_hit(cand, truth_xy, fp)
                err_set[k, col] = metrics.positioning_error_m(cand, truth_xy, fp)
                ok = w is not None and cand.size and np.all(w >= 0) and w.sum() > 0
                err[k, col] = metrics.positioning_error_m(cand, truth_xy, fp, weights=w) if ok else err_set[k, col]
                conv[k, col] = is_conv
    return RunResult(dist, fcr, hit, err, conv, fp.n_accessible / float(np.prod(fp.shape)), reseeded, coloc, err_set)


# --------------------------------------------------------------- engine adapter (team.py)
def _true_pathloss(rssmap, cells: np.ndarray) -> np.ndarray:
    cells = np.asarray(cells, dtype=np.int64)
    return np.asarray(rssmap.pathloss_db(cells[:, None], cells[None, :]), dtype=float)


def _name(member: int) -> str:
    return f"m{member}"


def elimination_params(cfg: SimConfig):
    """The :class:`~clips_fusion.candidates.EliminationParams` of ``cfg.elimination``."""
    from .candidates import EliminationParams

    kind = cfg.elimination
    if kind == "paper":
        return EliminationParams.paper()
    if kind == "bayes":
        return EliminationParams.bayes()
    return EliminationParams()


def _engine_new(fp, rssmap, cfg):
    from .team import TeamLocalizer

    if rssmap is None:  # no RSS: the engine never sees a beacon round; any map of the right size
        rssmap = _NoMap(fp.n_accessible)
    loc = TeamLocalizer(
        fp,
        rssmap,
        cfg.alpha_db,
        share_locations=cfg.share_locations,
        share_feasible_sets=cfg.share_feasible_sets,
        params=elimination_params(cfg),
        converge_radius_m=cfg.converge_radius_m,
        cell_capacity=cfg.cell_capacity,
        converge_hold=cfg.converge_hold,
        **({} if cfg.rss_likelihood == "binary" else
           {"rss_likelihood": cfg.rss_likelihood, "rss_sigma_db": cfg.rss_model_sigma_db}),
    )
    for m in range(cfg.n_members):
        loc.join(_name(m), 0.0)
    return loc


class _NoMap:
    """Stands for the RSS map in runs without RSS (only its size is read)."""

    def __init__(self, n: int):
        self.n = n


def _engine_displacement(loc, member, d, anchor, truth_cell):
    loc.displacement(_name(member), d)


def _engine_anchor(loc, member, cell, t_s):
    """Make ``member`` know it is at ``cell`` (a mobile anchor of Fig. 18)."""
    loc.set_position(_name(member), int(cell), t_s=t_s)


def _engine_beacons(loc, t_s, rounds):
    loc.beacon_round(t_s, {_name(j): {_name(i): v for i, v in heard.items()} for j, heard in rounds.items()})


def _engine_candidates(loc, member):
    st = loc.state(_name(member))
    w = None if st.weights is None else np.asarray(st.weights, dtype=float)
    return np.asarray(st.candidates, dtype=np.int64), w, bool(st.converged), int(st.n_reseeds)


# ------------------------------------------------------------------------------- sweeps
@dataclass(frozen=True)
class SummaryRow:
    """Averages over runs and scored members at one distance of one configuration.

    ``fcr`` divides by the accessible cells (1 = nothing known), ``fcr_grid`` by all grid cells
    (the paper's testbed definition); ``error_mean_m`` / ``error_std_m`` are over the belief-weighted
    errors (:attr:`RunResult.error_m`) of every (run, member) sample, ``error_std_runs_m`` the
    standard deviation over runs of each run's team-mean error (smaller by about √members; which
    one the paper's Table III std is, it does not say), ``error_set_mean_m`` the mean of the
    unweighted errors;
    ``converged`` is the fraction of converged members,
    ``reseeded`` of members re-seeded at least once so far, ``collocated`` of members sharing their
    cell with another member at that moment.
    """

    config: SimConfig
    distance_m: float
    fcr: float
    hit_ratio: float
    error_mean_m: float
    error_std_m: float
    converged: float
    n_runs: int
    fcr_grid: float = math.nan
    reseeded: float = math.nan
    collocated: float = math.nan
    error_set_mean_m: float = math.nan
    error_std_runs_m: float = math.nan

    def as_dict(self) -> dict:
        d = {
            "distance_m": self.distance_m,
            "fcr": self.fcr,
            "fcr_grid": self.fcr_grid,
            "reseeded": self.reseeded,
            "collocated": self.collocated,
            "hit_ratio": self.hit_ratio,
            "error_mean_m": self.error_mean_m,
            "error_std_m": self.error_std_m,
            "error_set_mean_m": self.error_set_mean_m,
            "error_std_runs_m": self.error_std_runs_m,
            "converged": self.converged,
            "n_runs": self.n_runs,
        }
        d.update(self.config.params())
        return d


def summarize(cfg: SimConfig, results: Sequence[RunResult]) -> list[SummaryRow]:
    """Mean FCR, hit ratio, error mean and std at each distance over all runs × scored members.

    ``error_std_m`` is the standard deviation over the (run, member) samples (ddof 0).
    """
    if not results:
        return []
    fcr = np.concatenate([r.fcr for r in results], axis=1)
    hit = np.concatenate([r.hit for r in results], axis=1)
    err = np.concatenate([r.error_m for r in results], axis=1)
    conv = np.concatenate([r.converged for r in results], axis=1)
    shape = results[0].fcr.shape
    res = np.concatenate([r.reseeded if r.reseeded is not None else np.full(shape, np.nan) for r in results], axis=1)
    col = np.concatenate([r.collocated if r.collocated is not None else np.full(shape, np.nan) for r in results], axis=1)
    es = np.concatenate([r.error_set_m if r.error_set_m is not None else np.full(shape, np.nan) for r in results], axis=1)
    with warnings.catch_warnings():  # a run whose errors are all NaN (empty sets) gives a NaN mean
        warnings.simplefilter("ignore", RuntimeWarning)
        run_means = np.array([np.nanmean(r.error_m, axis=1) for r in results])  # (runs, K)
    rows = []
    for k, d in enumerate(results[0].distance_m):
        e = err[k][np.isfinite(err[k])]
        rm = run_means[:, k][np.isfinite(run_means[:, k])]
        rows.append(
            SummaryRow(
                cfg,
                float(d),
                float(fcr[k].mean()),
                float(hit[k].mean()),
                float(e.mean()) if e.size else math.nan,
                float(e.std()) if e.size else math.nan,
                float(conv[k].mean()),
                len(results),
                float(fcr[k].mean() * results[0].grid_fraction),
                float(np.mean(res[k])),
                float(np.mean(col[k])),
                float(np.nanmean(es[k])) if np.isfinite(es[k]).any() else math.nan,
                float(rm.std()) if rm.size else math.nan,
            )
        )
    return rows


class _SerialExecutor(Executor):
    """Runs tasks in the calling process, at submit time (jobs = 1)."""

    def submit(self, fn, /, *args, **kwargs):
        from concurrent.futures import Future

        f = Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except BaseException as e:  # noqa: BLE001 - handed to the caller through the future
            f.set_exception(e)
        return f


def default_executor(jobs: int | None = None) -> Executor:
    """``ProcessPoolExecutor(jobs)`` (all cores when None); a serial executor for ``jobs == 1``."""
    jobs = (os.cpu_count() or 1) if jobs is None else int(jobs)
    if jobs < 1:
        raise ValueError(f"jobs = {jobs!r} must be >= 1")
    return _SerialExecutor() if jobs == 1 else ProcessPoolExecutor(max_workers=jobs)


def run_sweep(
    source: MapSource,
    configs: Sequence[SimConfig],
    *,
    runs: int = 50,
    seed: int = 0,
    executor: Executor | None = None,
    jobs: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[list[SummaryRow]]:
    """Run ``runs`` Monte-Carlo runs of each configuration; one list of summary rows per config.

    Parameters
    ----------
    source : MapSource
    configs : sequence of SimConfig
    runs : int
        Runs per configuration (the paper averages 50).
    seed : int
        Run ``r`` of every configuration uses child ``r`` of ``SeedSequence(seed)``.
    executor : concurrent.futures.Executor, optional
        Any executor (``submit`` returning futures); default :func:`default_executor` (``jobs``),
        shut down at the end.  A given executor is left running.
    progress : callable(done, total), optional
        Called after each finished task.
    """
    runs = int(runs)
    if runs < 1:
        raise ValueError(f"runs = {runs!r} must be >= 1")
    if not configs:
        return []
    children = np.random.SeedSequence(int(seed)).spawn(runs)
    own = executor is None
    if own:
        # build the map and the rooms here once: forked workers inherit them instead of rebuilding
        _rooms_for(source)
        if any(c.use_rss for c in configs):
            resolve_map(source)
    ex = default_executor(jobs) if own else executor
    total = len(configs) * runs
    try:
        futures = {}
        for ci, cfg in enumerate(configs):
            for r in range(runs):
                futures[(ci, r)] = ex.submit(simulate_run, source, cfg, children[r])
        results: dict = {}
        from concurrent.futures import as_completed

        done = 0
        for fut in as_completed(list(futures.values())):
            fut.result()  # re-raise early
            done += 1
            if progress is not None:
                progress(done, total)
        results = {key: f.result() for key, f in futures.items()}
    finally:
        if own:
            ex.shutdown(wait=True, cancel_futures=True)
    return [summarize(cfg, [results[(ci, r)] for r in range(runs)]) for ci, cfg in enumerate(configs)]


# ----------------------------------------------------------------- the paper's sweeps
PAPER = {
    "table3_with_rss_mean_m": (19.85, 17.01, 14.31, 10.55, 6.82, 4.14, 3.31, 2.21),
    "table3_with_rss_std_m": (6.04, 6.61, 6.54, 5.73, 4.32, 2.54, 1.85, 1.40),
    "table3_without_rss_mean_m": (40.98, 36.42, 28.36, 24.95, 20.84, 12.35, 8.70, 4.55),
    "table3_without_rss_std_m": (1.05, 1.09, 1.29, 2.22, 1.70, 3.07, 3.28, 1.24),
    "fig18_fcr": (0.51, 0.13, 0.023),  # anchors 0, 1, 2
}
SWEEPS = ("table", "alpha", "team", "anchors")


def sweep_configs(kind: str, base: SimConfig, *, teams=None, alphas=None, anchor_counts=None) -> list[SimConfig]:
    """The configurations of one of the paper's sweeps, varying ``base``.

    * ``"table"`` (Table III): ``base`` with and without RSS (without RSS there are no anchors:
      a known position helps the others only through the RSS matching).
    * ``"alpha"`` (Figs. 15–16): every α in ``alphas`` × team size in ``teams``, initial scan only.
    * ``"team"`` (Fig. 17): every team size in ``teams``, FCR against distance.
    * ``"anchors"`` (Fig. 18): every anchor count in ``anchor_counts`` (< team size).
    """
    if kind == "table":
        return [replace(base, use_rss=True), replace(base, use_rss=False, n_anchors=0)]
    if kind == "alpha":
        teams = teams or (1, 2, 5, 10, 20, 30)
        alphas = alphas or (2.0, 4.0, 6.0, 8.0, 10.0)
        return [
            replace(base, n_members=int(n), alpha_db=float(a), n_anchors=0, use_rss=True, max_distance_m=0.0)
            for n in teams
            for a in alphas
        ]
    if kind == "team":
        teams = teams or (1, 2, 3, 5, 7, 10, 12, 15)
        return [replace(base, n_members=int(n), n_anchors=0, use_rss=True) for n in teams]
    if kind == "anchors":
        counts = anchor_counts or (0, 1, 2, 3)
        bad = [a for a in counts if not 0 <= int(a) < base.n_members]
        if bad:
            raise ValueError(f"anchor counts {bad} must be in [0, team size - 1 = {base.n_members - 1}]")
        return [replace(base, n_anchors=int(a), use_rss=True) for a in counts]
    raise ValueError(f"sweep = {kind!r} must be one of {', '.join(SWEEPS)}")
