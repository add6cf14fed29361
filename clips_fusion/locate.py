"""The ``clips locate`` job: offline CLIPS team localization from the members' recordings.

Composition only (the algorithms live in :mod:`pdr` and :mod:`clips_fusion.team`):

1. each member's dead reckoning, :func:`pdr.pipeline.run_pdr`, gives displacement events every
   ``cell_m`` walked (Section IV-C), shifted to the scenario clock (``t + offset_s``);
2. the beacon log is grouped into rounds (:func:`clips_fusion.scenario.group_rounds`): the path
   losses m(i, j) = P_tx − RSSI each receiver j measured from its peers i;
3. one time-ordered pass over the merged events drives the team engine
   (:class:`clips_fusion.team.TeamLocalizer`): a beacon round matches RSS against the simulated map
   (Algorithm 1) and shares locations / feasible sets, a displacement event moves and eliminates
   the member's grid candidates (Fig. 1e);
4. after every event the state of each member it touched is recorded: estimate, number of
   candidates (FCR = n / N), converged flag, distance walked.

:func:`locate_team` is the pure event loop; :func:`run_locate` composes it from a loaded
:class:`~clips_fusion.scenario.Scenario`; :func:`write_outputs` writes the files of the job.

Glossary: N accessible cells of the floor plan; a member's *candidates* are the cell indices it may
be on; FCR = |candidates| / N (Section V, Figs. 8, 14, 17); *distance to converge* = distance walked
(sum of the displacement events' lengths) when the member converged for the last time, i.e. from
which it stayed converged to the end of the scenario.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Callable, Mapping, Sequence

import numpy as np

from pdr.displacement import Displacement, WalkedPath

from .metrics import positioning_error_m
from .radio import RadioOffsets, estimate_radio_offsets, estimate_sensitivity_dbm, pathloss_of_beacons_db
from .scenario import BeaconRound, Scenario, TruthLog, group_rounds, radio_calibration, round_starts

EVENT_DISPLACEMENT = 0  # at equal times displacements are applied before the round
EVENT_ROUND = 1
#: the team engines of ``LocateSettings.engine`` (``"auto"``: :func:`choose_engine`)
ENGINES = ("auto", "clips", "joint")
#: ``engine="auto"`` runs the joint engine for teams of at most this many members
AUTO_JOINT_MAX_MEMBERS = 12
#: ``LocateSettings.compass_check``: refit every track at every rotation after the job (correct it / warn / not)
COMPASS_CHECKS = ("correct", "warn", "off")
#: the final error is taken at the last estimate with truth when it is at most this much older, s
FINAL_TRUTH_GAP_S = 2.0


# ----------------------------------------------------------------------------- results


@dataclass(frozen=True)
class LocateSettings:
    """Settings of one ``clips locate`` run (``None`` = take it from the scenario / the engine).

    Attributes
    ----------
    round_s : float or None
        Beacon round length, seconds (default: the scenario's ``round_s``).
    alpha_db : float or None
        RSS matching slack α, dB (default: the scenario's ``alpha_db``).
    use_rss : bool
        False = ignore the beacons: dead-reckoning-only elimination from every cell (baseline).
    share_locations, share_feasible : bool
        Location sharing (mobile anchors) and feasible-set sharing, passed to the team engine.
    engine : {"auto", "clips", "joint"}
        ``"auto"`` (default): :func:`choose_engine` — the joint engine for a team of at most
        :data:`AUTO_JOINT_MAX_MEMBERS` members, the paper's beyond.
        ``"clips"``: the paper's engine, per-member candidate cells coupled through the current
        beliefs (:class:`clips_fusion.team.TeamLocalizer`, configured by the fields below);
        ``"joint"``: joint track hypotheses (start, heading offset) of the whole team with the
        beacons' full pair histories (:class:`clips_fusion.joint.JointTeamLocalizer`; it reads
        ``rss_sigma_db``, ``use_unheard``, the convergence fields and ``engine_options``).
    mode : {"bayes", "hard"}
        Candidate elimination of the team engine: the discrete Bayes grid filter (default; robust
        to the drift of real dead reckoning) or the hard candidate set with tolerances.
    n_snapshots : int
        Moments at which every member's candidate set is kept for the figures (and, besides, the
        moment each member first converges).
    estimate_spread_m : float
        Before convergence, a position is reported only when the candidates form one cluster with
        at most this RMS spread, m.
    heading_sigma_deg : float or None
        Dead-reckoning uncertainty model applied at the edge (:func:`inflate_dr_covariance`):
        σ of the heading error of each displacement event, degrees (None = trust the tracker's
        covariance as it is).  Real phone headings drift 10–40° per segment while trackers
        report a few centimetres; the Bayes filter needs the realistic spread.
    stride_sigma_frac : float or None
        σ of the relative length error of each event (0.08 = 8 %), same model.
    rss_likelihood : {"pairwise", "gaussian", "binary"}
        Bayes mode: the pairwise batch likelihood of each pair's recent path losses (default),
        the per-round soft likelihood, or the paper's binary feasible set (see
        :class:`clips_fusion.team.TeamLocalizer`).
    rss_sigma_db : float
        σ of the soft likelihood, dB.
    converge_radius_m, converge_hold, release_radius_m :
        Convergence criterion and its hysteresis, passed to the engine.
    converge_rule : {"spread", "radius"}
        ``"spread"``: the 90 % credible cells form one cluster of RMS spread <= ``converge_radius_m``;
        ``"radius"``: the credible radius (the disc about the estimate holding ``converge_mass``
        of the belief) is <= ``converge_radius_m`` (:class:`clips_fusion.candidates.EliminationParams`).
    converge_mass : float or None
        ``p`` of the credible radius; None: the engine's own (0.9 for the paper's engine, 0.8 for
        the joint engine: :class:`clips_fusion.joint.JointParams`).
    pair_window_s, pair_bp_iterations, peer_points :
        Pairwise-likelihood options of the engine (:class:`clips_fusion.team.TeamLocalizer`).
        ``peer_points`` (256; the engine's default is 64): a sender's broad belief is reduced to
        this many weighted cells in the marginal over its position — with 64, on a large floor
        the sender's true cell is often not among them and the receiver's truth loses weight
        (ILC site2/F4 with exact dead reckoning: truth kept by 7/12 area-team members at 64,
        10/12 at 256).
    anchor_accumulate : bool
        Pairwise mode: the beacons of members placed at a known entry point (and converged since)
        accumulate in the others' beliefs instead of being forgotten after the pair history
        (:class:`clips_fusion.team.TeamLocalizer`); no effect without entry points.
    use_unheard : bool
        Pairwise mode: a beacon a member did not hear, in a round where it heard others and the
        sender was heard by someone, is evidence that the two were far apart or walled off (the
        censored likelihood of :class:`clips_fusion.team.TeamLocalizer`, ``max_pathloss_db`` =
        the scenario's ``tx_power_dbm − sensitivity_dbm``).  ILC site2/F4 with exact dead
        reckoning: truth kept 9 → 11 of 12 (round-robin teams), 10 → 11 (area teams).
    map_match_entry : bool
        A member with a known entry point is dead-reckoned on the floor plan from it (map matching:
        the walls correct its heading offset and stride), see :func:`member_dead_reckoning`.
    use_entry_points : bool
        Place the members whose ``start_xy_m`` (a known entry point) the scenario gives there at
        the start (False: ignore them, every member starts anywhere).
    between_events : bool
        Report each member where its dead reckoning has it *now* (default): at a beacon round
        between two displacement events the estimate is moved by the part of a cell walked since the
        last event (:class:`pdr.displacement.WalkedPath`; the joint engine moves each hypothesis by
        its own heading offset and stride scale, :meth:`clips_fusion.joint.JointTeamLocalizer.walked_since`).
        False: at the last event, up to a cell behind the walker (the job before the ninth session).
        The evidence (walls, beacons) is the same either way, unless the joint engine's
        ``beacons_at_round`` option is set (:class:`clips_fusion.joint.JointParams`).
    cell_capacity : int
        Members one 2 m cell may hold in the matching (1 = the paper's distinct points; 2 by
        default: team mates walk together).
    engine_options : Mapping
        Extra keyword arguments for :class:`clips_fusion.team.TeamLocalizer` (they win over the
        fields above).
    fit_radios : bool
        Phones whose radios differ and were not calibrated (:mod:`clips_fusion.radio`): after the
        job, fit every phone's transmit and receive offsets at the joint engine's smoothed
        positions (where they are tight: ``FIT_RADIOS_MAX_SPREAD_M``), then run the job again with
        them in place of what scenario.toml sets.  The second pass's online estimates then use
        offsets the whole mission showed (a calibration, not a position).  Joint engine only.
    """

    round_s: float | None = None
    alpha_db: float | None = None
    use_rss: bool = True
    share_locations: bool = True
    share_feasible: bool = True
    n_snapshots: int = 4
    engine: str = "auto"
    mode: str = "bayes"
    estimate_spread_m: float = 4.0
    heading_sigma_deg: float | None = 12.0
    stride_sigma_frac: float | None = 0.08
    rss_likelihood: str = "pairwise"
    rss_sigma_db: float = 6.0
    converge_radius_m: float | None = 3.0
    converge_hold: int = 3
    release_radius_m: float | None = 5.0
    cell_capacity: int = 2
    converge_rule: str = "radius"
    converge_mass: float | None = None
    pair_window_s: float | None = None
    pair_bp_iterations: int = 0
    peer_points: int = 256
    anchor_accumulate: bool = True
    use_entry_points: bool = True
    use_unheard: bool = True
    map_match_entry: bool = True
    between_events: bool = True
    engine_options: Mapping = field(default_factory=dict)
    fit_radios: bool = False
    compass_check: str = "correct"
    compass_turns: int = 2

    def __post_init__(self):
        if self.compass_check not in COMPASS_CHECKS:
            raise ValueError(f"compass_check = {self.compass_check!r}; allowed: {', '.join(COMPASS_CHECKS)}")
        if int(self.compass_turns) != self.compass_turns or not 0 <= self.compass_turns <= 5:
            raise ValueError(f"compass_turns = {self.compass_turns!r} must be an integer in [0, 5]")
        if self.round_s is not None and not (math.isfinite(self.round_s) and 0 < self.round_s <= 600):
            raise ValueError(f"round_s = {self.round_s!r} must be in (0, 600] seconds (as in scenario.toml)")
        if self.alpha_db is not None and not (math.isfinite(self.alpha_db) and 0 < self.alpha_db <= 60):
            raise ValueError(f"alpha_db = {self.alpha_db!r} must be in (0, 60] dB (as in scenario.toml)")
        if self.engine not in ENGINES:
            raise ValueError(f"engine = {self.engine!r}; allowed: {', '.join(ENGINES)}")
        if self.mode not in ("bayes", "hard"):
            raise ValueError(f"mode = {self.mode!r}; allowed: bayes, hard")
        if self.heading_sigma_deg is not None and not (math.isfinite(self.heading_sigma_deg)
                                                       and 0 <= self.heading_sigma_deg <= 90):
            raise ValueError(f"heading_sigma_deg = {self.heading_sigma_deg!r} must be in [0, 90] degrees")
        if self.stride_sigma_frac is not None and not (math.isfinite(self.stride_sigma_frac)
                                                       and 0 <= self.stride_sigma_frac <= 1):
            raise ValueError(f"stride_sigma_frac = {self.stride_sigma_frac!r} must be in [0, 1]")
        if self.rss_likelihood not in ("gaussian", "binary", "pairwise"):
            raise ValueError(f"rss_likelihood = {self.rss_likelihood!r}; allowed: gaussian, binary, pairwise")
        if not 1 <= int(self.n_snapshots) <= 12:
            raise ValueError(f"n_snapshots = {self.n_snapshots!r} must be in [1, 12]")


@dataclass(frozen=True)
class MemberState:
    """What the engine says about one member at one moment (the edge's view of it)."""

    candidates: np.ndarray  # cell indices
    xy_m: tuple[float, float] | None  # estimate, None while the member has none
    converged: bool


@dataclass(frozen=True)
class MemberTimeline:
    """One member's recorded states, one row per event that touched it (time order).

    ``xy_m`` rows are NaN while there is no estimate; ``distance_m`` is the distance walked so far
    (sum of the lengths of its displacement events); ``candidate_error_m`` is the paper's
    positioning error (mean distance of the candidates to the truth) and ``truth_to_set_m`` the
    distance from the truth to the nearest candidate (0 when the set holds the truth cell's centre,
    the hit of Fig. 9), both NaN without truth.
    """

    name: str
    t_s: np.ndarray
    xy_m: np.ndarray
    n_candidates: np.ndarray
    converged: np.ndarray
    distance_m: np.ndarray
    candidate_error_m: np.ndarray
    truth_to_set_m: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


@dataclass(frozen=True)
class Snapshot:
    """A member's candidate cells at one moment (for the figures)."""

    t_s: float
    member: str
    candidates: np.ndarray
    xy_m: tuple[float, float] | None
    truth_xy_m: tuple[float, float] | None = None


@dataclass(frozen=True)
class MemberSummary:
    """The figures ``clips locate --json`` prints for one member (``None`` = not available).

    ``distance_to_converge_m`` is measured where the member converged for good (stayed converged
    to the end); ``distance_to_first_convergence_m`` where it first converged at all.
    ``final_error_m`` is the error at the last estimate the truth covers, if that is at most
    :data:`FINAL_TRUTH_GAP_S` before the member's last row (truth logs often end a moment
    before the recording does); else None, and None when the member has no estimate at the end.
    ``median_smoothed_error_m``: the median error of the
    smoothed track (:attr:`LocateResult.smoothed`) over the rounds the truth covers, the whole walk
    (the joint engine only).
    """

    name: str
    distance_walked_m: float
    converged: bool
    t_converged_s: float | None
    distance_to_converge_m: float | None
    final_xy_m: tuple[float, float] | None
    final_n_candidates: int
    final_error_m: float | None = None
    median_error_after_convergence_m: float | None = None
    distance_to_first_convergence_m: float | None = None
    median_smoothed_error_m: float | None = None

    def to_json(self) -> dict:
        def r(v, nd=2):
            return None if v is None else round(float(v), nd)

        return {
            "member": self.name,
            "distance_walked_m": r(self.distance_walked_m),
            "converged": self.converged,
            "t_converged_s": r(self.t_converged_s),
            "distance_to_converge_m": r(self.distance_to_converge_m),
            "distance_to_first_convergence_m": r(self.distance_to_first_convergence_m),
            "final_x_m": None if self.final_xy_m is None else r(self.final_xy_m[0]),
            "final_y_m": None if self.final_xy_m is None else r(self.final_xy_m[1]),
            "final_n_candidates": int(self.final_n_candidates),
            "final_error_m": r(self.final_error_m),
            "median_error_after_convergence_m": r(self.median_error_after_convergence_m),
            "median_smoothed_error_m": r(self.median_smoothed_error_m),
        }


@dataclass(frozen=True)
class LocateResult:
    """Everything the job computed: timelines, snapshots, summaries."""

    members: tuple[str, ...]
    n_cells: int
    timelines: Mapping[str, MemberTimeline]
    snapshots: tuple[Snapshot, ...]
    summaries: Mapping[str, MemberSummary]
    n_rounds: int = 0
    n_displacements: int = 0
    timings_s: Mapping[str, float] = field(default_factory=dict)
    engine: str = ""
    smoothed: Mapping[str, object] = field(default_factory=dict)  # member -> clips_fusion.joint.SmoothedTrack
    radio: RadioOffsets | None = None  # with truth: the phones' radio offsets the beacons show (radio_offsets_from_truth)
    radio_fitted: RadioOffsets | None = None  # LocateSettings.fit_radios: the offsets of the first pass's smoothed tracks
    compass_turned_deg: Mapping[str, float] = field(default_factory=dict)  # compass_check "correct": member -> δ its track was turned by


# ----------------------------------------------------------------------------- engine edge


def _as_state(raw, estimate_spread_m: float = 4.0) -> MemberState:
    """Adapt the team engine's :class:`clips_fusion.team.MemberState` to the job's view.

    The estimate is the candidates' centre once the member converged, or once they form one
    cluster with an RMS spread of at most ``estimate_spread_m``; while they are scattered over the
    floor there is no estimate (empty x_m, y_m).
    """
    cand = np.asarray(raw.candidates, dtype=np.int64).reshape(-1)
    conv = bool(raw.converged)
    xy = raw.centre_xy_m
    tight = raw.n_components == 1 and raw.spread_m <= estimate_spread_m
    if xy is not None and (conv or tight) and cand.size:
        xy = (float(xy[0]), float(xy[1]))
    else:
        xy = None
    return MemberState(cand, xy, conv)


def choose_engine(engine: str, n_members: int) -> str:
    """The team engine a run uses: ``engine`` itself, or for ``"auto"`` ``"joint"`` when the team has
    at most :data:`AUTO_JOINT_MAX_MEMBERS` members and ``"clips"`` (the paper's) beyond.

    Why: the joint engine (fractional BP, rigid-shift check) converges more members and reports
    fewer wrong fixes than the paper's (benchmarks/bench_locate_synth.py, six floors, two seeds, 144
    member runs: 118 converged against 75, 4 wrong fixes against 11; benchmarks/bench_locate_ilc.py,
    ILC site2/F4, seed 1: 13 of 24 converged against 0), but it keeps a pair matrix of up to
    ``max_hypotheses``² float32 (16 MB) per pair of members: 28 pairs for 8 members, 435 for 30.
    Larger teams (the teams of benchmarks/bench_large_teams.py, realistic phones, seeds 1-2;
    README, "Large teams"): in the thirteenth session building100's two teams of 12 made 14 wrong
    fixes of 24 against the paper's 7 and the limit stayed 8.  The cause was the coarse start units
    (``JointParams.coarse_refine``, on from seven members since the fourteenth session); with it
    the joint engine meets both goals for 14 of 24 members of building48's teams of 12 against the
    paper's 5 (0 wrong fixes against 6) and 8 of 24 on building100 against 1 (10 wrong against 7),
    in 2-12 min at 0.9-2.1 GB, so the limit is 12.  Teams of 16 on building48 still lock onto
    wrong placements (15 wrong fixes of 32 against the paper's 9: ``JointParams.bp_max_weighted_degree``).
    """
    if engine not in ENGINES:
        raise ValueError(f"engine = {engine!r}; allowed: {', '.join(ENGINES)}")
    if engine != "auto":
        return engine
    return "joint" if n_members <= AUTO_JOINT_MAX_MEMBERS else "clips"


TOGETHER_MIN_MEMBERS = 4  # team_started_together: teams this large (a team of 3 together was fixed right)
TOGETHER_RADIUS_M = 20.0  # 78.6 dB in open space: a team that entered by one door and spread 8 m, through a wall or two
TOGETHER_WINDOW_S = 20.0


def team_started_together(rounds: Sequence[BeaconRound], names: Sequence[str], *, window_s: float = TOGETHER_WINDOW_S,
                          radius_m: float = TOGETHER_RADIUS_M) -> bool:
    """Whether every pair of members heard each other in the first ``window_s`` of beacon rounds, the
    median of each pair's first three path losses below the open-space loss at ``radius_m``
    (:class:`clips_fusion.rssmap.PathLossModel`, no walls: 78.6 dB at 20 m): the team entered
    together.  (The audit's teams that started within 4 m: first path losses 40-70 dB; the demo's,
    whose members start in rooms apart: 90-115 dB.)  At 10 m (the eighteenth session's radius) 5 of
    8 teams of five of ``benchmarks/bench_team_entry.py`` (building48, corridors48, seeds 1-4, within
    4 m of one entry cell, up to 8 m apart) were called together, at 20 m 7 (at 25 m all 8); no
    team of nine drawn apart (members 44-180 m apart at the start: building48, corridors48,
    building100, the demo) at any of these radii (nineteenth session).

    Why it matters (eighteenth session, an audit's teams of five on building48 whose walks start
    within 4 m, seven seeds): the joint engine's fractional BP counts the co-located members' same
    evidence around the team graph's loops, and it fixed 13 of 35 member runs 25-60 m off (none
    within 50 m and 3 m); the paper's engine on the same teams converged 34 with no wrong fix (on
    four of the seeds 14 of 20 met both goals).  A smaller edge weight (ρ = 0.3) fixed two of them
    but cost the ILC check 2 of 5 goals (seed 1), so ``clips locate --engine auto`` runs the paper's
    engine for such teams."""
    from .rssmap import PathLossModel

    if len(names) < 2 or not rounds:
        return False
    m = PathLossModel()
    limit = m.pl0_db + m.exponent_db * np.log10(radius_m)
    t0 = rounds[0].t_s
    seen: dict[frozenset, list[float]] = {}
    for r in rounds:
        if r.t_s - t0 > window_s:
            break
        for rcv, row in r.pathloss_db.items():
            for snd, v in row.items():
                if rcv != snd and rcv in names and snd in names:
                    seen.setdefault(frozenset((rcv, snd)), []).append(float(v))
    pairs = [frozenset((a, b)) for i, a in enumerate(names) for b in names[i + 1:]]
    return all(p in seen and float(np.median(seen[p][:3])) <= limit for p in pairs)


def make_engine(floorplan, rssmap, alpha_db: float, members: Sequence[str], settings: LocateSettings, t0_s: float = 0.0,
                max_pathloss_db: float | None = None):
    """Build the team engine (:func:`choose_engine`: :class:`clips_fusion.team.TeamLocalizer` or
    :class:`clips_fusion.joint.JointTeamLocalizer`) with every member joined at ``t0_s``.

    ``max_pathloss_db`` (tx power − receiver sensitivity): with ``settings.use_unheard`` in
    pairwise mode, beacons not heard count as evidence (None: they do not)."""
    if choose_engine(settings.engine, len(members)) == "joint":
        return make_joint_engine(floorplan, rssmap, members, settings, t0_s, max_pathloss_db)
    from .team import TeamLocalizer

    from .candidates import EliminationParams

    mass = {} if settings.converge_mass is None else {"converge_mass": settings.converge_mass}
    opts = {"params": EliminationParams(mode=settings.mode, converge_rule=settings.converge_rule, **mass),
            "converge_radius_m": settings.converge_radius_m,
            "cell_capacity": settings.cell_capacity,
            "converge_hold": settings.converge_hold,
            "peer_points": settings.peer_points}
    if settings.release_radius_m is not None:
        opts["release_radius_m"] = max(settings.release_radius_m, settings.converge_radius_m or 1.0)
    if settings.mode == "bayes":
        opts.update(rss_likelihood=settings.rss_likelihood, rss_sigma_db=settings.rss_sigma_db)
        if settings.rss_likelihood == "pairwise":
            opts.update(pair_window_s=settings.pair_window_s, pair_bp_iterations=settings.pair_bp_iterations,
                        anchor_accumulate=settings.anchor_accumulate)
            if settings.use_unheard and max_pathloss_db is not None:
                opts.update(max_pathloss_db=float(max_pathloss_db))
    opts.update(dict(settings.engine_options))
    engine = TeamLocalizer(
        floorplan,
        rssmap,
        alpha_db,
        share_locations=settings.share_locations,
        share_feasible_sets=settings.share_feasible,
        **opts,
    )
    for m in members:
        engine.join(m, t0_s)
    return engine


def make_joint_engine(floorplan, rssmap, members: Sequence[str], settings: LocateSettings, t0_s: float = 0.0,
                      max_pathloss_db: float | None = None):
    """Build :class:`clips_fusion.joint.JointTeamLocalizer` from the job's settings."""
    from .joint import JointParams, JointTeamLocalizer

    opts = {"sigma_db": settings.rss_sigma_db, "converge_hold": settings.converge_hold}
    if settings.converge_mass is not None:
        opts["converge_mass"] = settings.converge_mass
    if settings.converge_radius_m is not None:
        opts["converge_radius_m"] = settings.converge_radius_m
    if settings.release_radius_m is not None:
        opts["release_radius_m"] = max(settings.release_radius_m, opts.get("converge_radius_m", 3.0))
    if settings.use_unheard and max_pathloss_db is not None:
        opts["max_pathloss_db"] = float(max_pathloss_db)
    opts.update(dict(settings.engine_options))
    engine = JointTeamLocalizer(floorplan, rssmap, JointParams(**opts))
    for m in members:
        engine.join(m, t0_s)
    return engine


# ----------------------------------------------------------------------------- dead-reckoning uncertainty


def inflate_dr_covariance(displacements: Sequence[Displacement], heading_sigma_deg: float | None = 12.0,
                          stride_sigma_frac: float | None = 0.08) -> list[Displacement]:
    """Add a realistic dead-reckoning error model to each event's covariance.

    For an event of length ``ℓ`` along the unit vector ``e`` (normal ``n``):

        Σ' = Σ + (σ_s ℓ)² e eᵀ + (ℓ σ_h)² n nᵀ

    with ``σ_s = stride_sigma_frac`` (relative length error) and ``σ_h`` = ``heading_sigma_deg``
    in radians (small-angle lateral error).  Independent per event, so the spread of the walked
    position grows like sqrt(distance) — a model of the random part of the drift; the team
    engine's Bayes blur uses Σ'.  None (or 0) leaves that term out.
    """
    sh = math.radians(heading_sigma_deg or 0.0)
    ss = float(stride_sigma_frac or 0.0)
    if sh == 0.0 and ss == 0.0:
        return list(displacements)
    out = []
    for d in displacements:
        ell = d.length_m
        if ell <= 0:
            out.append(d)
            continue
        e = np.array([d.dx_m, d.dy_m]) / ell
        nrm = np.array([-e[1], e[0]])
        cov = d.cov + (ss * ell) ** 2 * np.outer(e, e) + (ell * sh) ** 2 * np.outer(nrm, nrm)
        out.append(replace(d, cov_m2=((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1])))))
    return out


# ----------------------------------------------------------------------------- the event loop


def snapshot_times(t_start_s: float, t_end_s: float, n: int) -> np.ndarray:
    """``n`` moments for the candidate figures: early (5 %), evenly spread, and the end."""
    if n == 1:
        return np.array([t_end_s])
    frac = np.r_[0.05, np.linspace(0.05, 1.0, n)[1:]]
    return t_start_s + frac * (t_end_s - t_start_s)


def merge_events(displacements: Mapping[str, Sequence[Displacement]], rounds: Sequence[BeaconRound]) -> list[tuple]:
    """All events in time order: (t_s, kind, member or None, payload); displacements first at ties."""
    events = [(float(d.t_s), EVENT_DISPLACEMENT, name, d) for name, ds in displacements.items() for d in ds]
    events += [(float(r.t_s), EVENT_ROUND, None, r) for r in rounds]
    events.sort(key=lambda e: (e[0], e[1], e[2] or ""))
    return events


def locate_team(
    engine,
    floorplan,
    members: Sequence[str],
    displacements: Mapping[str, Sequence[Displacement]],
    rounds: Sequence[BeaconRound],
    *,
    truth: TruthLog | None = None,
    n_snapshots: int = 4,
    estimate_spread_m: float = 4.0,
    progress: Callable[[float, float], None] | None = None,
    paths: Mapping[str, WalkedPath] | None = None,
) -> LocateResult:
    """Drive the team engine through the scenario in time order and record every member's state.

    Parameters
    ----------
    engine
        A :class:`clips_fusion.team.TeamLocalizer` (or anything with ``beacon_round(t_s, table)``,
        ``displacement(member, Displacement)`` and ``state(member)``).
    floorplan : FloorPlan
    members : sequence of str
    displacements : mapping member -> sequence of Displacement
        On the scenario clock.
    rounds : sequence of BeaconRound
        ``pathloss_db[receiver][sender]`` in dB.
    truth : TruthLog, optional
        Only for the error columns; the localization never sees it.
    n_snapshots : int
        Evenly spread moments (:func:`snapshot_times`) of every member's candidates for the figures;
        a member's first convergence adds one of its own (evenly spread panels showed the same
        converged spot three times and never the moment it narrowed).
    progress : callable(fraction, t_s), optional
        Called about every 5 % of the events.
    paths : mapping member -> WalkedPath, optional
        Each member's dead-reckoned path (scenario clock, the frame of its events).  Before every
        beacon round a member is told what it walked since its last event,
        ``lead = P(t) − Σ events so far`` (:meth:`clips_fusion.joint.JointTeamLocalizer.walked_since`; an
        engine without that method has its reported estimate moved by ``lead``), so it is reported
        where it is at the round, not where it was at its last event.
    """
    members = tuple(members)
    events = merge_events(displacements, rounds)
    n_cells = floorplan.n_accessible
    if events:
        snaps_t = list(snapshot_times(events[0][0], events[-1][0], n_snapshots))
    else:
        snaps_t = []
    rows = {m: {"t": [], "xy": [], "n": [], "conv": [], "dist": [], "cerr": [], "hit": []} for m in members}
    walked = {m: 0.0 for m in members}
    paths = {m: p for m, p in (paths or {}).items() if m in walked}
    # where each member's events put it (the sum of its events; the path is in that frame)
    at_event = {m: np.zeros(2) for m in paths}
    lead = {m: np.zeros(2) for m in paths}
    tells = hasattr(engine, "walked_since")
    snapshots: list[Snapshot] = []
    step = max(1, len(events) // 20)

    def truth_at(m, t):
        if truth is None:
            return None
        xy = truth.at(m, [t])[0]
        return (float(xy[0]), float(xy[1])) if np.isfinite(xy).all() else None

    def reported_xy(m, st):
        xy = st.xy_m
        if xy is not None and not tells and m in lead:  # an engine that only knows the events
            xy = (xy[0] + float(lead[m][0]), xy[1] + float(lead[m][1]))
        return xy

    first_converged: set[str] = set()

    def record(m, t):
        st = _as_state(engine.state(m), estimate_spread_m)
        if st.converged and m not in first_converged:  # the moment the figures should show
            first_converged.add(m)
            snapshots.append(Snapshot(t, m, st.candidates.copy(), reported_xy(m, st), truth_at(m, t)))
        r = rows[m]
        r["t"].append(t)
        xy = reported_xy(m, st)
        r["xy"].append(xy if xy is not None else (np.nan, np.nan))
        r["n"].append(int(st.candidates.size))
        r["conv"].append(st.converged)
        r["dist"].append(walked[m])
        txy = truth_at(m, t)
        if txy is not None and st.candidates.size:
            r["cerr"].append(positioning_error_m(st.candidates, txy, floorplan))
            c = floorplan.cell_xy_m[st.candidates]
            r["hit"].append(float(np.hypot(c[:, 0] - txy[0], c[:, 1] - txy[1]).min()))
        else:
            r["cerr"].append(np.nan)
            r["hit"].append(np.nan)
        return st

    for k, (t, kind, who, payload) in enumerate(events):
        if kind == EVENT_DISPLACEMENT:
            engine.displacement(who, payload)
            walked[who] += payload.length_m
            touched = (who,)
            if who in paths:
                at_event[who] = at_event[who] + (payload.dx_m, payload.dy_m)
                lead[who] = np.zeros(2)
        else:
            for m, p in paths.items():  # where each member is now, between its events
                lead[m] = p.at(t) - at_event[m]
                if tells:
                    engine.walked_since(m, float(lead[m][0]), float(lead[m][1]))
            engine.beacon_round(t, payload.pathloss_db)
            heard = set(payload.pathloss_db)
            for d in payload.pathloss_db.values():
                heard |= set(d)
            touched = tuple(m for m in members if m in heard)
        for m in touched:
            record(m, t)
        while snaps_t and t >= snaps_t[0]:
            snaps_t.pop(0)
            for m in members:
                st = _as_state(engine.state(m), estimate_spread_m)
                snapshots.append(Snapshot(t, m, st.candidates.copy(), reported_xy(m, st), truth_at(m, t)))
        if progress is not None and (k % step == 0 or k == len(events) - 1):
            progress((k + 1) / len(events), t)

    timelines = {}
    for m in members:
        r = rows[m]
        n = len(r["t"])
        timelines[m] = MemberTimeline(
            name=m,
            t_s=np.asarray(r["t"], dtype=float),
            xy_m=np.asarray(r["xy"], dtype=float).reshape(n, 2),
            n_candidates=np.asarray(r["n"], dtype=np.int64),
            converged=np.asarray(r["conv"], dtype=bool),
            distance_m=np.asarray(r["dist"], dtype=float),
            candidate_error_m=np.asarray(r["cerr"], dtype=float),
            truth_to_set_m=np.asarray(r["hit"], dtype=float),
        )
    smoothed = {}
    if hasattr(engine, "smoothed_track"):  # the joint engine: every track given the whole mission
        for m in members:
            tl = timelines[m]
            if len(tl):
                smoothed[m] = clip_track(engine.smoothed_track(m), float(tl.t_s[0]), float(tl.t_s[-1]))
    summaries = {m: summarize_member(timelines[m], truth, walked[m], smoothed.get(m)) for m in members}
    return LocateResult(
        members=members,
        n_cells=n_cells,
        timelines=MappingProxyType(timelines),
        snapshots=tuple(snapshots),
        summaries=MappingProxyType(summaries),
        n_rounds=len(rounds),
        n_displacements=sum(len(v) for v in displacements.values()),
        smoothed=MappingProxyType(smoothed),
    )


def clip_track(track, t0_s: float, t1_s: float):
    """The rows of a :class:`clips_fusion.joint.SmoothedTrack` between ``t0_s`` and ``t1_s`` (the
    member's own span: before its first event and after its last it was not in the mission)."""
    keep = (track.t_s >= t0_s) & (track.t_s <= t1_s)
    return replace(track, t_s=track.t_s[keep], xy_m=track.xy_m[keep], spread_m=track.spread_m[keep])


def smoothed_errors_m(track, truth: TruthLog | None) -> np.ndarray:
    """Distance from each row of a smoothed track to the interpolated truth; NaN without either."""
    if track is None:
        return np.zeros(0)
    return distance_to_truth_m(truth, track.member, track.t_s, track.xy_m)


def distance_to_truth_m(truth: TruthLog | None, member: str, t_s: np.ndarray, xy_m: np.ndarray) -> np.ndarray:
    """Distance from estimates ``xy_m`` (n, 2) at ``t_s`` (n,) to the interpolated truth; NaN without truth."""
    if truth is None or len(t_s) == 0:
        return np.full(len(t_s), np.nan)
    txy = truth.at(member, t_s)
    return np.hypot(xy_m[:, 0] - txy[:, 0], xy_m[:, 1] - txy[:, 1])


def convergence_index(converged: np.ndarray) -> int | None:
    """Index of the first row of the final run of ``True`` (the member stayed converged), or None."""
    c = np.asarray(converged, dtype=bool)
    if c.size == 0 or not c[-1]:
        return None
    not_conv = np.flatnonzero(~c)
    return int(not_conv[-1] + 1) if not_conv.size else 0


def position_errors_m(timeline: MemberTimeline, truth: TruthLog | None) -> np.ndarray:
    """Distance from each recorded estimate to the interpolated truth; NaN without either."""
    return distance_to_truth_m(truth, timeline.name, timeline.t_s, timeline.xy_m)


def summarize_member(timeline: MemberTimeline, truth: TruthLog | None, walked_m: float | None = None,
                     smoothed=None) -> MemberSummary:
    """Distance to converge (see the module glossary), final estimate, errors when there is truth
    (also of the ``smoothed`` track, a :class:`clips_fusion.joint.SmoothedTrack`, when given)."""
    n = len(timeline)
    k = convergence_index(timeline.converged)
    final_xy = None
    if n and np.isfinite(timeline.xy_m[-1]).all():
        final_xy = (float(timeline.xy_m[-1, 0]), float(timeline.xy_m[-1, 1]))
    err = position_errors_m(timeline, truth)
    final_err = med_after = None
    known = np.flatnonzero(np.isfinite(err))
    if final_xy is not None and known.size and timeline.t_s[-1] - timeline.t_s[known[-1]] <= FINAL_TRUTH_GAP_S:
        final_err = float(err[known[-1]])
    if k is not None:
        after = err[k:]
        after = after[np.isfinite(after)]
        if after.size:
            med_after = float(np.median(after))
    e_smooth = smoothed_errors_m(smoothed, truth)
    e_smooth = e_smooth[np.isfinite(e_smooth)]
    return MemberSummary(
        name=timeline.name,
        distance_walked_m=float(walked_m if walked_m is not None else (timeline.distance_m[-1] if n else 0.0)),
        converged=k is not None,
        t_converged_s=None if k is None else float(timeline.t_s[k]),
        distance_to_converge_m=None if k is None else float(timeline.distance_m[k]),
        final_xy_m=final_xy,
        final_n_candidates=int(timeline.n_candidates[-1]) if n else 0,
        final_error_m=final_err,
        median_error_after_convergence_m=med_after,
        distance_to_first_convergence_m=(
            float(timeline.distance_m[int(np.argmax(timeline.converged))]) if timeline.converged.any() else None
        ),
        median_smoothed_error_m=float(np.median(e_smooth)) if e_smooth.size else None,
    )


# ----------------------------------------------------------------------------- composition


def place_entry_points(engine, scenario: Scenario, t_s: float) -> list[str]:
    """Place every member with a known entry point (``start_xy_m`` in scenario.toml) on its cell
    at ``t_s`` (:meth:`clips_fusion.team.TeamLocalizer.set_position`); returns their names."""
    fp = scenario.floorplan
    placed = []
    for m in scenario.spec.members:
        xy = m.start_xy_m
        if xy is None:
            continue
        cell = int(fp.cell_index_at_xy(np.array([xy], dtype=float))[0])
        if cell >= 0:
            engine.set_position(m.name, cell, t_s=t_s)
            placed.append(m.name)
    return placed


def member_displacements(scenario: Scenario, cell_m: float | None = None, progress=None,
                         map_entry: bool = False) -> dict[str, list[Displacement]]:
    """Each member's displacement events on the scenario clock (:func:`member_dead_reckoning`
    without the paths)."""
    return member_dead_reckoning(scenario, cell_m, progress, map_entry)[0]


def member_dead_reckoning(scenario: Scenario, cell_m: float | None = None, progress=None,
                          map_entry: bool = False) -> tuple[dict[str, list[Displacement]], dict[str, WalkedPath]]:
    """Run each member's dead reckoning: its displacement events and its walked path
    (:class:`pdr.displacement.WalkedPath`, where it is between two events), both on the scenario clock.

    With ``map_entry``, a member whose known entry point the scenario gives (``start_xy_m``) is
    dead-reckoned *on the floor plan* from there (:func:`pdr.map_matching.map_match`, the plan
    rasterised for matching by :func:`clips_fusion.floorplan_files.load_walkable_mask`): the walls
    correct its heading offset and stride scale, so it stays a good mobile anchor for the others.
    Consecutive recordings start where the previous one's matched track ended.

    Raises one :class:`pdr.errors.ScenarioError` naming every member whose dead reckoning failed.
    ``progress(name, k, n)`` is called before each member.
    """
    from pdr.errors import ClipsError, ScenarioError
    from pdr.pipeline import run_pdr

    cell_m = scenario.spec.cell_m if cell_m is None else cell_m
    out, paths, problems = {}, {}, []
    mask = None
    if map_entry and any(m.start_xy_m is not None for m in scenario.members):
        from .floorplan_files import load_walkable_mask

        from .floorplan_files import TEXT_SUFFIXES

        text_grid = scenario.spec.floorplan.suffix.lower() in TEXT_SUFFIXES
        # a text grid is matched at the scenario's own cell size; images at their scale
        mask = load_walkable_mask(scenario.spec.floorplan, scenario.spec.cell_m if text_grid else None,
                                  **scenario.spec.floorplan_options)
    for k, m in enumerate(scenario.members):
        if progress is not None:
            progress(m.name, k, len(scenario.members))
        parts = scenario.member_recordings(m.name)
        events, part_paths, failed = [], [], False
        at = np.zeros(2)  # where the member's events so far end (the frame of its path)
        start = m.start_xy_m if mask is not None else None
        if start is not None and not mask.is_walkable(*start):
            start = mask.nearest_walkable_xy(*start)
        for j, (rec, offset_s) in enumerate(parts):
            try:
                if start is not None:
                    res = run_pdr(rec, profile=scenario.profiles.get(m.name), height_m=m.height_m, sex=m.sex,
                                  cell_m=cell_m, walkable=mask, start_xy_m=start)
                    start = (float(res.track.x_m[-1]), float(res.track.y_m[-1]))
                else:
                    res = run_pdr(rec, profile=scenario.profiles.get(m.name), height_m=m.height_m, sex=m.sex,
                                  cell_m=cell_m)
            except ClipsError as e:
                which = f" (recording {j + 1} of {len(parts)})" if len(parts) > 1 else ""
                problems.append(f"member {m.name!r}{which}: dead reckoning failed: {e}")
                failed = True
                continue
            iron = getattr(getattr(res, "heading", None), "hard_iron", None)
            if iron is not None and iron.accepted:  # said per member: the analyst calibrates that phone next time
                from pdr.errors import warn

                warn(f"member {m.name!r}: the magnetometer carries a hard-iron offset of "
                     f"{math.hypot(*iron.offset_ut):.1f} µT (the phone was not calibrated), removed before its compass; "
                     "calibrate the phone (a figure of eight) before the next mission", rec.source or None)
            # consecutive recordings: the events are concatenated on the scenario clock; the member
            # stands still between two files (no event), and each file's dead reckoning starts where the
            # previous one ended (displacements are relative, so nothing else is needed); the path is
            # in the frame of the events, each file's from where the events so far end
            part_paths.append(WalkedPath(res.track.t_s + offset_s, res.track.xy_m - res.track.xy_m[0] + at))
            new = [replace(d, t_s=float(d.t_s) + offset_s) for d in res.displacements]
            if j < len(parts) - 1:  # the part of a cell walked after this file's last event
                rest = remainder_event(res.track, res.displacements)
                if rest is not None:
                    new.append(replace(rest, t_s=float(rest.t_s) + offset_s))
            events += new
            at = at + np.sum([[d.dx_m, d.dy_m] for d in new], axis=0) if new else at
        if failed:
            continue
        out[m.name] = events
        paths[m.name] = WalkedPath.concatenate(part_paths)
        if not out[m.name]:
            from pdr.errors import warn

            warn(f"member {m.name!r}: the dead reckoning found no displacement (no walking detected); "
                 "it is localized by the beacons alone", m.recording)
    if problems:
        raise ScenarioError("dead reckoning failed; nothing was written (each member is listed below)",
                            scenario.spec.toml_path, problems=tuple(problems))
    return out, paths


def remainder_event(track, events: Sequence[Displacement]) -> Displacement | None:
    """The part of a cell walked after a recording's last displacement event, as one short event at
    the track's last row (None when it is negligible): the member's next recording goes on from
    there, so its dead reckoning does not lose up to a cell at every change of file.  Its
    covariance is the last event's scaled by the length ratio (the tracker's per-step model is not
    kept with the events)."""
    xy = np.asarray(track.xy_m, dtype=float)
    done = np.sum([[d.dx_m, d.dy_m] for d in events], axis=0) if len(events) else np.zeros(2)
    dx, dy = xy[-1] - xy[0] - done
    ell = math.hypot(dx, dy)
    if ell < 1e-6:
        return None
    cov = np.zeros((2, 2))
    if len(events) and events[-1].length_m > 0:
        cov = events[-1].cov * (ell / events[-1].length_m)
    return Displacement(float(track.t_s[-1]), float(dx), float(dy),
                        ((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1]))),
                        float(np.mod(np.degrees(np.arctan2(dx, dy)), 360.0)))


def build_rssmap(scenario: Scenario, progress=None):
    """The scenario's RSS map: its ``rssmap`` file when given (an :class:`RssMap` ``.npz`` or a ray
    tracer's ``.npy``/``.npz`` matrix), else the documented path-loss model map (cached)."""
    from pdr.errors import FormatError

    from . import rssmap as rm

    path = scenario.spec.rssmap
    if path is not None:
        try:
            m = rm.RssMap.load(path)
        except FormatError:
            L, _ = rm.load_pathloss_file(path, scenario.floorplan)
            m = rm.RssMap.from_matrix(L)
        if m.n != scenario.floorplan.n_accessible:
            raise FormatError(
                f"the RSS map has {m.n} cells but the floor plan has {scenario.floorplan.n_accessible} accessible cells; "
                "build it from this floor plan and cell_m (clips rssmap)",
                path,
            )
        return m
    return rm.cached_rssmap(scenario.floorplan)


def run_locate(
    scenario: Scenario,
    settings: LocateSettings | None = None,
    *,
    progress: Callable[[str, float | None], None] | None = None,
    displacements: Mapping[str, Sequence[Displacement]] | None = None,
    paths: Mapping[str, WalkedPath] | None = None,
    rssmap=None,
) -> LocateResult:
    """The whole job on a loaded scenario (dead reckoning, rounds, the team engine, summaries).

    ``displacements`` (with their ``paths``, :func:`member_dead_reckoning`) and ``rssmap`` may be
    passed to reuse them across runs (baselines); a member given events without a path is
    reported at its events (``between_events`` needs the path).
    ``progress(stage, fraction)`` is called with stage names ``"pdr"``, ``"rssmap"``, ``"engine"``
    (with the engine's name and why it was chosen), ``"team"``, and with ``fit_radios`` ``"radios"``
    (with the fitted :class:`~clips_fusion.radio.RadioOffsets`) before the second pass.
    """
    settings = settings or LocateSettings()
    spec = scenario.spec
    names = spec.member_names
    timings = {}
    say = progress or (lambda stage, frac: None)
    t0 = time.perf_counter()
    if displacements is None:
        displacements, paths = member_dead_reckoning(
            scenario, progress=lambda name, k, n: say("pdr", (name, k, n)),
            map_entry=settings.use_entry_points and settings.map_match_entry)
    timings["pdr_s"] = time.perf_counter() - t0
    raw_displacements = displacements
    displacements = {m: inflate_dr_covariance(ds, settings.heading_sigma_deg, settings.stride_sigma_frac)
                     for m, ds in displacements.items()}
    t0 = time.perf_counter()
    if rssmap is None:
        say("rssmap", None)
        rssmap = build_rssmap(scenario)
    timings["rssmap_s"] = time.perf_counter() - t0
    round_s = settings.round_s or spec.round_s
    alpha_db = settings.alpha_db or spec.alpha_db
    tx_offset_db, rx_offset_db, link_max_db = radio_calibration(spec)
    rounds = group_rounds(scenario.beacons, spec.tx_power_dbm, round_s, tx_offset_db=tx_offset_db,
                          rx_offset_db=rx_offset_db) if settings.use_rss else []
    starts = [float(ds[0].t_s) for ds in displacements.values() if len(ds)] + [r.t_s for r in rounds[:1]]
    t_first = min(starts) if starts else 0.0
    chosen = choose_engine(settings.engine, len(names))
    if settings.fit_radios and settings.use_rss and chosen != "joint":
        raise ValueError(f"fit_radios needs the joint engine's smoothed tracks; the {chosen} engine has none")
    together = (settings.engine == "auto" and chosen == "joint" and not settings.engine_options and not settings.fit_radios
                and len(names) >= TOGETHER_MIN_MEMBERS and team_started_together(rounds, names))
    if together:  # the joint engine fixes such a team wrongly (choose_engine's notes); the paper's does not
        chosen = "clips"
        settings = replace(settings, engine="clips")
        say("engine", f"clips (auto: the {len(names)} members started together, within ~{TOGETHER_RADIUS_M:g} m by their "
                      "first beacons, where the joint engine is known to fix the team wrongly)")
    elif settings.engine == "auto":
        rule = "at most" if chosen == "joint" else "more than"
        say("engine", f"{chosen} (auto: {len(names)} members, {rule} {AUTO_JOINT_MAX_MEMBERS})")
    else:
        say("engine", chosen)
    engine = make_engine(scenario.floorplan, rssmap, alpha_db, names, settings, t0_s=t_first,
                         max_pathloss_db=spec.tx_power_dbm - spec.sensitivity_dbm)
    if link_max_db is not None:  # phones whose radios differ: each link censored at its own threshold
        engine.link_max_pathloss_db = link_max_db
    if settings.use_entry_points:
        place_entry_points(engine, scenario, t_first)
    radio = _UNSET
    if chosen == "joint" and settings.use_rss and not settings.fit_radios and settings.compass_check == "off":
        # the joint engine scores every beacon from its quantised copy of the map, so the map itself can
        # go for the team run (208 MB of building100's 2.1 GB peak with a team of 12): what the summary
        # reads from it is read now (the same offsets), and the map is let go where this call made it.
        # Not when the compass check follows: it reads the map's path-loss columns after the run
        radio = radio_offsets_from_truth(scenario, rssmap)
        if engine.release_rssmap():
            rssmap = None
    t0 = time.perf_counter()
    res = locate_team(
        engine,
        scenario.floorplan,
        names,
        displacements,
        rounds,
        truth=scenario.truth,
        n_snapshots=settings.n_snapshots,
        estimate_spread_m=settings.estimate_spread_m,
        progress=(lambda f, t: say("team", f)),
        paths=paths if settings.between_events else None,
    )
    timings["team_s"] = time.perf_counter() - t0
    off = smoothed_off_the_plan(res.smoothed, scenario.floorplan)
    if off:
        from pdr.errors import warn

        warn(f"{', '.join(f'{m} ({100 * f:.0f} %)' for m, f in off.items())}: the smoothed track lies off the floor plan's "
             f"accessible cells for more than {100 * OFF_PLAN_WARN_SHARE:.0f} % of its rounds, so the engine placed the "
             "walk where nobody can walk: treat its fix as wrong (try --engine clips)", spec.toml_path)
    edge = compass_offsets_at_the_edge(engine)
    if edge:
        from pdr.errors import warn

        grid = getattr(engine.params, "heading_offsets_deg", ())
        warn(f"{', '.join(f'{m} ({d:+.0f} deg)' for m, d in edge.items())}: the compass offset the joint engine settled "
             f"on is at the edge of the {min(grid):g}..{max(grid):g} deg it searches, so the phone's compass may be rotated "
             "further and the fix may be wrong; check how the phone was carried, or widen the search (--joint-option "
             "heading_offsets_deg=[-90,-60,-30,0,30,60,90])", spec.toml_path)
    if chosen == "joint" and settings.use_rss and settings.compass_check != "off" and res.smoothed:
        t0 = time.perf_counter()
        flagged = rotated_compasses(engine.params, scenario.floorplan, rssmap, displacements, paths, rounds, res.smoothed)
        timings["compass_check_s"] = time.perf_counter() - t0
        if flagged and settings.compass_check == "correct" and settings.compass_turns > 0:
            from pdr.errors import warn

            from .compass import rotate_xy, rotated_displacements

            m, f = next(iter(flagged.items()))  # the largest margin: the others may only be held against it
            others = [n for n in flagged if n != m]
            warn(f"{m} ({f.best_out_deg:+.0f} deg, {f.margin_nats:.0f} nats): the dead-reckoned track fits the floor plan "
                 "and the team mates' beacons far better turned by that angle (clockwise) than by any compass offset the "
                 "joint engine searches, so the phone's compass reads about that much off (a phone carried sideways, a "
                 "magnetised phone); the team is located again with that track turned" +
                 (f" ({', '.join(others)} fit a turn too, perhaps only against it: checked again then)" if others else "") +
                 "; check how the phone was carried", spec.toml_path)
            turned = dict(raw_displacements)
            turned[m] = rotated_displacements(raw_displacements[m], f.best_out_deg)
            turned_paths = None
            if paths is not None:
                turned_paths = dict(paths)
                if m in turned_paths:
                    p = turned_paths[m]
                    turned_paths[m] = WalkedPath(p.t_s, rotate_xy(p.xy_m, f.best_out_deg), p.max_step_s)
            again = run_locate(scenario, replace(settings, compass_turns=settings.compass_turns - 1), progress=progress,
                               displacements=turned, paths=turned_paths, rssmap=rssmap)
            total = dict(again.compass_turned_deg)
            total[m] = float((total.get(m, 0.0) + f.best_out_deg + 180.0) % 360.0 - 180.0)
            timings["compass_pass_s"] = again.timings_s.get("team_s", 0.0) + again.timings_s.get("compass_pass_s", 0.0)
            return replace(again, timings_s=MappingProxyType({**again.timings_s, **timings}),
                           compass_turned_deg=MappingProxyType(total))
        if flagged:
            from pdr.errors import warn

            warn(f"{', '.join(f'{m} ({f.best_out_deg:+.0f} deg, {f.margin_nats:.0f} nats)' for m, f in flagged.items())}: the "
                 "dead-reckoned track fits the floor plan and the team mates' beacons far better turned by that angle "
                 "(clockwise) than by any compass offset the joint engine searches, so the phone's compass is rotated "
                 "beyond the search (or the team mates it was scored against are placed wrongly) and the fix is not "
                 "trusted: reported not converged; check how the phone was carried, or widen the search "
                 "(--joint-option heading_offsets_deg=[-90,-60,-30,0,30,60,90])", spec.toml_path)
            res = not_converged(res, flagged, scenario.truth)
    if settings.fit_radios and settings.use_rss:
        fitted = radio_offsets_at(scenario, rssmap, smoothed_positions(res.smoothed))
        if fitted is not None:
            say("radios", fitted)
            calibrated = with_radio_offsets(scenario, fitted)
            again = run_locate(calibrated, replace(settings, fit_radios=False), progress=progress,
                               displacements=displacements, paths=paths, rssmap=rssmap)
            timings["second_pass_s"] = again.timings_s.get("team_s", 0.0)
            return replace(again, timings_s=MappingProxyType(timings), radio_fitted=fitted)
        from pdr.errors import warn

        warn("fit_radios: too few beacons between tight smoothed positions to fit the phones' radios; "
             "the first pass is the result")
    if radio is _UNSET:
        radio = radio_offsets_from_truth(scenario, rssmap) if settings.use_rss else None
    return replace(res, timings_s=MappingProxyType(timings), engine=chosen, radio=radio)


_UNSET = object()  # run_locate: the radio offsets from the truth not read yet


OFF_PLAN_WARN_SHARE = 0.2  # smoothed_off_the_plan: a member's smoothed track off the accessible cells this often


def smoothed_off_the_plan(smoothed: Mapping[str, object] | None, floorplan) -> dict[str, float]:
    """Members whose smoothed track (the joint engine's) lies on no accessible cell at more than
    :data:`OFF_PLAN_WARN_SHARE` of its rounds: name -> share.  A track that walks through walls and
    out of the building is a wrong placement whatever its spread says (an audit's team that started
    together: 21-80 % of the rounds off the accessible cells at a spread of 0.0-0.4 m)."""
    out = {}
    for name, tr in (smoothed or {}).items():
        xy = np.asarray(getattr(tr, "xy_m", np.zeros((0, 2))), float)
        ok = np.isfinite(xy).all(axis=1)
        if ok.sum() < 5:
            continue
        share = float(np.mean(floorplan.cell_index_at_xy(xy[ok]) < 0))
        if share > OFF_PLAN_WARN_SHARE:
            out[name] = share
    return out


EDGE_OFFSET_MARGIN_DEG = 3.0  # compass_offsets_at_the_edge: this near the grid's edge, or beyond it


def compass_offsets_at_the_edge(engine) -> dict[str, float]:
    """Members of the joint engine whose compass offset δ (the belief-weighted circular mean over
    their hypotheses at the end) lies within :data:`EDGE_OFFSET_MARGIN_DEG` of the largest
    ``heading_offsets_deg`` or beyond it: a phone rotated further than the engine searches fits no
    hypothesis, and the engine settles on the nearest (audit: a 90° offset converged 18 m off).
    It catches a 45° phone; one rotated further often settles inside the grid, which
    :func:`rotated_compasses` (``LocateSettings.compass_check``) looks for.  Empty for the paper's engine."""
    members = getattr(engine, "members", None)
    params = getattr(engine, "params", None)
    grid = getattr(params, "heading_offsets_deg", None)
    if not isinstance(members, Mapping) or not grid or max(abs(g) for g in grid) == 0:
        return {}
    edge = max(abs(g) for g in grid) - EDGE_OFFSET_MARGIN_DEG
    out = {}
    for name, m in members.items():
        hyps = getattr(m, "hyps", None)
        if hyps is None or not len(getattr(hyps, "delta", ())):
            continue
        logw = np.asarray(m.belief if m.belief is not None and len(m.belief) == len(hyps.delta) else np.zeros(len(hyps.delta)),
                          float)
        w = np.exp(logw - np.max(logw))
        d = float(np.degrees(np.angle(np.sum(w * np.exp(1j * np.asarray(hyps.delta, float))))))
        if abs(d) >= edge:
            out[name] = d
    return out


def rotated_compasses(joint_params, floorplan, rssmap, displacements, paths, rounds, smoothed) -> dict:
    """The members of a joint engine run with ``joint_params`` (:class:`clips_fusion.joint.JointParams`)
    whose dead-reckoned track fits far better turned by a large angle than by any offset of its
    ``heading_offsets_deg`` (:func:`clips_fusion.compass.compass_rotations`, with the engine's σ, ε and
    ε_w; team mates held at their smoothed positions where tight, :func:`smoothed_positions`): member ->
    :class:`clips_fusion.compass.RotationFit`.  A large rotation starts 30° beyond the grid's edge, at
    60° or more (none is searched for when that passes 180°)."""
    from .compass import RotationParams, compass_rotations

    grid = getattr(joint_params, "heading_offsets_deg", None) or (0.0,)
    gmax = max(abs(float(g)) for g in grid)
    if gmax + 30.0 > 180.0:
        return {}
    params = RotationParams(grid_max_deg=gmax, min_rotation_deg=max(60.0, gmax + 30.0),
                            sigma_db=getattr(joint_params, "sigma_db", 6.0), outlier=getattr(joint_params, "outlier", 0.05),
                            wall_likelihood=getattr(joint_params, "wall_likelihood", 0.3))
    flagged, _ = compass_rotations(floorplan, rssmap.column, displacements, paths or {}, rounds,
                                   smoothed_positions(smoothed), params)
    return flagged


def not_converged(res: LocateResult, members, truth: TruthLog | None) -> LocateResult:
    """``res`` with ``members``' timelines and summaries marked not converged at any row (a fix the
    job found wrong after the fact)."""
    timelines = dict(res.timelines)
    summaries = dict(res.summaries)
    for m in members:
        tl = replace(timelines[m], converged=np.zeros(len(timelines[m]), dtype=bool))
        timelines[m] = tl
        old = summaries[m]
        summaries[m] = summarize_member(tl, truth, old.distance_walked_m, res.smoothed.get(m))
    return replace(res, timelines=MappingProxyType(timelines), summaries=MappingProxyType(summaries))


FIT_RADIOS_MAX_SPREAD_M = 3.0  # fit_radios: smoothed positions used only where the hypotheses agree this well


def smoothed_positions(smoothed: Mapping[str, object], max_spread_m: float = FIT_RADIOS_MAX_SPREAD_M):
    """``position_at(member, t_s) -> (n, 2)`` from the joint engine's smoothed tracks: linear between
    consecutive rounds whose spread is at most ``max_spread_m``, NaN elsewhere (across a gap of
    wider rounds, outside the track, or a member without one)."""
    def position_at(member: str, t_s) -> np.ndarray:
        t_s = np.asarray(t_s, float)
        out = np.full((len(t_s), 2), np.nan)
        tr = smoothed.get(member)
        if tr is None or len(tr.t_s) < 2:
            return out
        ok = np.isfinite(tr.xy_m).all(axis=1) & (np.asarray(tr.spread_m) <= max_spread_m)
        if ok.sum() < 2:
            return out
        tt, xy = tr.t_s[ok], tr.xy_m[ok]
        k = np.clip(np.searchsorted(tt, t_s), 1, len(tt) - 1)  # tt[k - 1] <= t <= tt[k]
        step_s = float(np.median(np.diff(tr.t_s)))
        use = (t_s >= tt[0]) & (t_s <= tt[-1]) & (tt[k] - tt[k - 1] <= 2.5 * step_s)
        for c in range(2):
            out[use, c] = np.interp(t_s[use], tt, xy[:, c])
        return out

    return position_at


def with_radio_offsets(scenario: Scenario, radio: RadioOffsets) -> Scenario:
    """``scenario`` with each member's ``tx_offset_db`` / ``rx_offset_db`` and ``sensitivity_dbm`` set
    to ``radio``'s (the members it has no fit for keep theirs)."""
    sens = {m: f.sensitivity_dbm for m, f in radio.sensitivity_dbm.items()}
    members = tuple(replace(m, tx_offset_db=radio.tx_offset_db.get(m.name, m.tx_offset_db),
                            rx_offset_db=radio.rx_offset_db.get(m.name, m.rx_offset_db),
                            sensitivity_dbm=sens.get(m.name, m.sensitivity_dbm)) for m in scenario.spec.members)
    return replace(scenario, spec=replace(scenario.spec, members=members))


def radio_offsets_from_truth(scenario: Scenario, rssmap) -> RadioOffsets | None:
    """With truth: every phone's ``tx_offset_db`` and ``rx_offset_db`` as the beacons show them at the
    true positions (:func:`radio_offsets_at`), or None without truth.  A rehearsal with ground truth
    so calibrates the phones for the missions without it."""
    if scenario.truth is None:
        return None
    return radio_offsets_at(scenario, rssmap, scenario.truth.at)


def radio_offsets_at(scenario: Scenario, rssmap, position_at) -> RadioOffsets | None:
    """Every phone's offsets as the beacons show them where ``position_at(member, t_s) -> (n, 2)``
    (NaN: unknown) puts their senders and receivers (:func:`clips_fusion.radio.estimate_radio_offsets`):
    the offsets scenario.toml sets plus what the fit finds on top of them; None with too few beacons."""
    b = scenario.beacons
    if b is None or len(b) == 0:
        return None
    spec, fp = scenario.spec, scenario.floorplan
    tx_cfg, rx_cfg, link_max_db = radio_calibration(spec)
    cells = {}
    for role, who in (("receiver", b.receiver), ("sender", b.sender)):
        c = np.full(len(b), -1, np.int64)
        for m in set(who.tolist()):
            sel = who == m
            xy = np.asarray(position_at(m, b.t_s[sel]), float)
            ok = np.isfinite(xy).all(axis=1)
            cm = np.full(int(sel.sum()), -1, np.int64)
            cm[ok] = fp.cell_index_at_xy(xy[ok])
            c[sel] = cm
        cells[role] = c
    known = (cells["receiver"] >= 0) & (cells["sender"] >= 0)
    L = np.full(len(b), np.nan)
    L[known] = rssmap.pathloss_db(cells["receiver"][known], cells["sender"][known])
    # the RSSI with the configured offsets taken out: rssi − T_j − G_i = P_tx − m(i ← j)
    rssi = spec.tx_power_dbm - pathloss_of_beacons_db(b.rssi_dbm, b.sender, b.receiver, spec.tx_power_dbm, tx_cfg, rx_cfg)
    # beacons near the sensitivity are left out of the fit (near their link's, where phones differ)
    m_max = (np.array([link_max_db.get((r, s), np.inf) for r, s in zip(b.receiver, b.sender)]) if link_max_db
             else spec.tx_power_dbm - spec.sensitivity_dbm)
    fit = estimate_radio_offsets(rssi, b.sender, b.receiver, L, spec.tx_power_dbm, max_pathloss_db=m_max)
    if fit is None:
        return None
    tx = {m: fit.tx_offset_db[m] + (tx_cfg or {}).get(m, 0.0) for m in fit.tx_offset_db}
    rx = {m: fit.rx_offset_db[m] + (rx_cfg or {}).get(m, 0.0) for m in fit.rx_offset_db}
    expected, heard, receiver = link_rounds(scenario, rssmap, position_at,
                                            {**(tx_cfg or {}), **tx}, {**(rx_cfg or {}), **rx})
    sigma_db = float(np.clip(fit.rms_residual_db, 2.0, 10.0))
    sens = estimate_sensitivity_dbm(expected, heard, receiver, sigma_db)
    return RadioOffsets(MappingProxyType(tx), MappingProxyType(rx), fit.n_beacons, fit.rms_residual_db,
                        fit.largest_link_db() if (tx_cfg or rx_cfg) else None, MappingProxyType(sens),
                        MappingProxyType({n: spec.receiver_sensitivity_dbm(n) for n in spec.member_names}))


def link_rounds(scenario: Scenario, rssmap, position_at, tx_offset_db: Mapping[str, float],
                rx_offset_db: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The link-rounds the engines read, with what each receiver would have reported at the known
    positions: ``(expected_rssi_dbm, heard, receiver)``, one row per round and pair (receiver ``i``
    listening, as it heard someone in the round; sender ``j`` sending, as someone heard it), with
    ``r̂ = P_tx + T_j + G_i − L(x_i, x_j)`` at the round's time (NaN where a position is unknown) and
    whether ``i`` heard ``j`` (:func:`clips_fusion.radio.estimate_sensitivity_dbm`)."""
    b, spec, fp = scenario.beacons, scenario.spec, scenario.floorplan
    if b is None or len(b) == 0:
        return np.zeros(0), np.zeros(0, bool), np.zeros(0, object)
    starts = round_starts(b.t_s, spec.round_s)
    ends = np.r_[starts[1:], len(b)]
    t_round = b.t_s[ends - 1]
    names = sorted(set(b.receiver.tolist()) | set(b.sender.tolist()))
    cell = {}
    for m in names:
        xy = np.asarray(position_at(m, t_round), float)
        c = np.full(len(t_round), -1, np.int64)
        ok = np.isfinite(xy).all(axis=1)
        c[ok] = fp.cell_index_at_xy(xy[ok])
        cell[m] = c
    rows_k, rows_i, rows_j, rows_h = [], [], [], []
    for k, (lo, hi) in enumerate(zip(starts, ends)):
        rr, ss = b.receiver[lo:hi], b.sender[lo:hi]
        pairs = set(zip(rr.tolist(), ss.tolist()))
        for i in sorted(set(rr.tolist())):
            for j in sorted(set(ss.tolist())):
                if i != j:
                    rows_k.append(k)
                    rows_i.append(i)
                    rows_j.append(j)
                    rows_h.append((i, j) in pairs)
    k = np.asarray(rows_k, np.int64)
    ci = np.array([cell[i][kk] for i, kk in zip(rows_i, rows_k)], np.int64).reshape(-1)
    cj = np.array([cell[j][kk] for j, kk in zip(rows_j, rows_k)], np.int64).reshape(-1)
    expected = np.full(k.size, np.nan)
    known = (ci >= 0) & (cj >= 0)
    if known.any():
        offset = np.array([float(tx_offset_db.get(j, 0.0)) + float(rx_offset_db.get(i, 0.0)) for i, j in zip(rows_i, rows_j)])
        expected[known] = spec.tx_power_dbm + offset[known] - np.asarray(rssmap.pathloss_db(ci[known], cj[known]), float)
    return expected, np.asarray(rows_h, bool), np.asarray(rows_i, object)


# ----------------------------------------------------------------------------- outputs


def _fmt(v: float, nd: int = 3) -> str:
    return "" if v is None or not np.isfinite(v) else f"{v:.{nd}f}"


def positions_csv(result: LocateResult) -> str:
    """``t_s, member, x_m, y_m, n_candidates, converged`` in time order (x, y empty without estimate)."""
    rows = []
    for m in result.members:
        tl = result.timelines[m]
        for i in range(len(tl)):
            rows.append((tl.t_s[i], result.members.index(m), m, tl.xy_m[i, 0], tl.xy_m[i, 1], tl.n_candidates[i], tl.converged[i]))
    rows.sort(key=lambda r: (r[0], r[1]))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["t_s", "member", "x_m", "y_m", "n_candidates", "converged"])
    for t, _, m, x, y, n, c in rows:
        w.writerow([f"{t:.3f}", m, _fmt(x), _fmt(y), int(n), int(bool(c))])
    return buf.getvalue()


def smoothed_csv(result: LocateResult) -> str:
    """``t_s, member, x_m, y_m, spread_m``: every member's smoothed track (one row per beacon round
    in its span, time order; x, y empty where no hypothesis has a position)."""
    rows = []
    for k, m in enumerate(result.members):
        tr = result.smoothed.get(m)
        if tr is not None:
            rows += [(tr.t_s[i], k, m, tr.xy_m[i, 0], tr.xy_m[i, 1], tr.spread_m[i]) for i in range(tr.t_s.size)]
    rows.sort(key=lambda r: (r[0], r[1]))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["t_s", "member", "x_m", "y_m", "spread_m"])
    for t, _, m, x, y, sp in rows:
        w.writerow([f"{t:.3f}", m, _fmt(x), _fmt(y), _fmt(sp, 2)])
    return buf.getvalue()


def errors_csv(result: LocateResult, truth: TruthLog) -> str:
    """``t_s, member, distance_m, error_m, candidate_error_m, truth_to_set_m, fcr``: error of the
    estimate, the paper's mean candidate error, the distance from the truth to the nearest candidate."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["t_s", "member", "distance_m", "error_m", "candidate_error_m", "truth_to_set_m", "fcr"])
    rows = []
    for m in result.members:
        tl = result.timelines[m]
        err = position_errors_m(tl, truth)
        for i in range(len(tl)):
            hit = np.nan if tl.truth_to_set_m is None else tl.truth_to_set_m[i]
            rows.append((tl.t_s[i], result.members.index(m), m, tl.distance_m[i], err[i], tl.candidate_error_m[i], hit,
                         tl.n_candidates[i] / max(result.n_cells, 1)))
    rows.sort(key=lambda r: (r[0], r[1]))
    for t, _, m, d, e, ce, h, f in rows:
        w.writerow([f"{t:.3f}", m, f"{d:.2f}", _fmt(e), _fmt(ce), _fmt(h), f"{f:.5f}"])
    return buf.getvalue()


def summary_json(result: LocateResult, scenario_name: str = "") -> dict:
    """The ``--json`` summary: one object per member plus the run's totals."""
    return {
        "scenario": scenario_name,
        "n_cells": result.n_cells,
        "n_rounds": result.n_rounds,
        "n_displacements": result.n_displacements,
        "members": [result.summaries[m].to_json() for m in result.members],
        **({"radio_offsets_from_truth": radio_json(result.radio)} if result.radio is not None else {}),
        **({"radio_offsets_fitted": radio_json(result.radio_fitted)} if result.radio_fitted is not None else {}),
        **({"compass_turned_deg": {m: round(float(d), 1) for m, d in result.compass_turned_deg.items()}}
           if result.compass_turned_deg else {}),
    }


def radio_json(radio: RadioOffsets) -> dict:
    """Fitted radio offsets for summary.json: per member ``tx_offset_db`` and ``rx_offset_db`` (the
    values for its [[members]] table; the data fix them up to one constant added to every T and
    taken from every G) and ``phone_db`` (their sum), with the beacons used and the RMS residual;
    where fitted, the receiver's ``sensitivity_dbm`` and ``lapse`` (:class:`~clips_fusion.radio.SensitivityFit`)."""
    return {
        "members": {m: {"tx_offset_db": round(radio.tx_offset_db[m], 2), "rx_offset_db": round(radio.rx_offset_db[m], 2),
                        "phone_db": round(radio.phone_db(m), 2), "n_beacons": radio.n_beacons[m],
                        **({"sensitivity_dbm": round(radio.sensitivity_dbm[m].sensitivity_dbm, 1),
                            "lapse": round(radio.sensitivity_dbm[m].lapse, 3)} if m in radio.sensitivity_dbm else {})}
                    for m in sorted(radio.tx_offset_db)},
        "rms_residual_db": round(radio.rms_residual_db, 2),
    }


def write_outputs(out_dir: Path, result: LocateResult, scenario: Scenario, run_info: Mapping, *, figures: bool = True) -> list[Path]:
    """Write the job's files into ``out_dir`` (a fresh temporary folder from
    :func:`pdr.atomic.atomic_output_dir`): positions.csv, smoothed.csv (joint engine), errors.csv (with truth), summary.json,
    run.json and the figures.  Returns the paths written."""
    from pdr.atomic import atomic_write_text

    out_dir = Path(out_dir)
    written = [atomic_write_text(out_dir / "positions.csv", positions_csv(result))]
    if result.smoothed:
        written.append(atomic_write_text(out_dir / "smoothed.csv", smoothed_csv(result)))
    if scenario.truth is not None:
        written.append(atomic_write_text(out_dir / "errors.csv", errors_csv(result, scenario.truth)))
    written.append(atomic_write_text(out_dir / "summary.json", json.dumps(summary_json(result, scenario.spec.name), indent=2) + "\n"))
    if figures:
        from . import plots_locate

        label = plots_locate.run_label(scenario.spec.name, result.engine, run_info.get("settings"))
        written += plots_locate.write_figures(out_dir, result, scenario.floorplan, scenario.truth, label=label)
    info = dict(run_info)
    info["timings_s"] = {k: round(v, 3) for k, v in result.timings_s.items()}
    info["files"] = sorted(p.name for p in written) + ["run.json"]
    written.append(atomic_write_text(out_dir / "run.json", json.dumps(info, indent=2, default=str) + "\n"))
    return written
