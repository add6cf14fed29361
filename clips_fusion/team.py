"""The time-ordered CLIPS engine for a team (Fig. 1 c–f): beacon rounds, dead reckoning, sharing.

A :class:`TeamLocalizer` holds one candidate set per member (:mod:`clips_fusion.candidates`) and is
driven by two kinds of event, fed in time order:

``beacon_round(t_s, pathloss_db)``
    every receiver j matches the path losses ``m(i, j)`` it measured from the peers i it heard
    against the map (Algorithm 1, :func:`clips_fusion.matching.feasible_points`).  With
    ``share_locations`` a converged peer is a mobile anchor (its broadcast cell is the only point it
    may take); with ``share_feasible_sets`` an unconverged peer may only take a point of its own
    candidate set (Section VI-A).  All members match against the states from *before* the round,
    so the result does not depend on the order of the receivers.  The new feasible set is then
    intersected with (hard) or multiplied into (Bayes) the member's propagated candidates.
    A member who hears nobody learns nothing from the round.  That is the paper's binary
    objective (``rss_likelihood="binary"``, the default).  Bayes mode also offers soft rounds:
    ``"gaussian"`` multiplies in a Gaussian likelihood marginalised over each sender's belief
    (:func:`clips_fusion.sharing.soft_rss_likelihood`), ``"pairwise"`` the batch likelihood of each
    pair's recent path losses given both walks (:meth:`TeamLocalizer._pair_round`).
``displacement(member, Displacement)``
    moves that member's candidates by one dead-reckoning event (Fig. 1e) and eliminates the ones
    that hit a wall.

Members join by name (explicitly with :meth:`TeamLocalizer.join` or implicitly when first named);
a new member's candidates are every accessible cell; :meth:`TeamLocalizer.set_position` tells a
member where it is.  :meth:`TeamLocalizer.state` returns a read-only :class:`MemberState`
(candidates, weights, convergence, centre and spread, distances) and
:meth:`TeamLocalizer.snapshot` all of them.  Events must come in time order per member (a
``ValueError`` otherwise).  Everything is deterministic: the same events give the same states,
whatever the order of the receivers in a round.

Example
-------
A corridor with two side rooms; ann and bob stand still while cy walks east then south into a room.
The path losses come from the model map itself (no noise); cy, who walks, converges to its true cell:

>>> import numpy as np
>>> from clips_fusion.floorplan import parse_text_grid
>>> from clips_fusion.rssmap import PathLossModel, RssMap, model_pathloss_db
>>> from clips_fusion.team import TeamLocalizer
>>> from pdr.displacement import Displacement
>>> fp = parse_text_grid('''
... WWWWWWWWWW
... W11111111W
... W1WW1WW11W
... W1W01W011W
... WWWWWWWWWW
... ''')
>>> L = model_pathloss_db(fp, PathLossModel())
>>> team = TeamLocalizer(fp, RssMap.from_matrix(L), alpha_db=3.0)
>>> cell = lambda r, c: int(fp.index_grid[r, c])
>>> where = {"ann": cell(1, 1), "bob": cell(3, 8), "cy": cell(1, 2)}
>>> def measured():                         # receiver -> {sender: m(sender, receiver)}
...     return {j: {i: float(L[where[i], where[j]]) for i in where if i != j} for j in where}
>>> _ = team.beacon_round(0.0, measured())
>>> walk = [((2.0, 0.0), (1, 3)), ((2.0, 0.0), (1, 4)), ((0.0, -2.0), (2, 4)), ((0.0, -2.0), (3, 4))]
>>> for k, ((dx_m, dy_m), rc) in enumerate(walk):
...     _ = team.displacement("cy", Displacement(t_s=1.0 + k, dx_m=dx_m, dy_m=dy_m))
...     where["cy"] = cell(*rc)
...     _ = team.beacon_round(1.5 + k, measured())
>>> s = team.state("cy")
>>> bool(s.converged), s.candidates.tolist() == [where["cy"]], s.distance_walked_m
(True, True, 8.0)
>>> {name: (st.n_candidates, where[name] in st.candidates) for name, st in team.snapshot().items()}
{'ann': (5, True), 'bob': (5, True), 'cy': (1, True)}
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from collections.abc import Mapping

import numpy as np
from scipy.special import ndtr

from pdr.displacement import Displacement
from pdr.errors import warn

from . import candidates as cand
from .candidates import CandidateState, EliminationParams
from .floorplan import FloorPlan
from .matching import Feasible, feasible_points
from .radio import Unheard
from .sharing import anchor_cell, belief_points, dilate_cells, peer_constraints, soft_rss_likelihood

__all__ = ["MemberState", "TeamLocalizer"]


@dataclass(frozen=True)
class MemberState:
    """What one member knows about its position (read-only record).

    Attributes
    ----------
    name : str
    t_s : float
        Time of the last event applied to this member.
    candidates : ndarray of int
        Reported candidate cells (cell indices, sorted): hard mode the live cells with the fewest
        RSS misses, Bayes mode the ``credible_mass`` set.
    weights : ndarray of float
        Belief of each reported candidate (sums to <= 1).
    n_candidates : int
    converged : bool
        The convergence rule of ``params.converge_rule`` holds: one cluster remains with spread
        <= ``converge_radius_m`` (``"spread"``), or the credible radius is <= ``converge_radius_m``
        (``"radius"``); held for ``converge_hold`` events; once set, kept while the spread (or
        the radius) stays <= ``release_radius_m``.
    centre_xy_m : tuple[float, float] or None
        Weighted centre of the candidates (x east, y north), m; the joint engine's is moved by what
        the member walked since its last event (:meth:`clips_fusion.joint.JointTeamLocalizer.walked_since`),
        while ``t_s`` stays the last event's time.
    spread_m : float
        Weighted RMS distance of the candidates from the centre, m.
    n_components : int
        8-connected clusters among the candidates.
    distance_walked_m : float
    distance_at_convergence_m : float or None
        Distance walked when it converged for the first time (None until then).
    anchor : int or None
        Cell it broadcasts (location sharing) while converged, else None.
    heard : int
        Peers it heard in its last beacon round.
    matched : int
        Peers matched in that round (Algorithm 1's largest count).
    n_reseeds : int
        Times its candidate set emptied and was re-seeded from the latest scan.
    n_scans : int
        Beacon rounds in which it heard at least one peer.
    radius_m : float
        Credible radius: the smallest disc about the centre holding ``params.converge_mass`` of
        the belief, m (:func:`clips_fusion.candidates.credible_radius_m`).
    """

    name: str
    t_s: float
    candidates: np.ndarray
    weights: np.ndarray
    n_candidates: int
    converged: bool
    centre_xy_m: tuple[float, float] | None
    spread_m: float
    n_components: int
    distance_walked_m: float
    distance_at_convergence_m: float | None
    anchor: int | None
    heard: int
    matched: int
    n_reseeds: int
    n_scans: int
    radius_m: float = float("nan")


@dataclass(frozen=True)
class _Member:
    cands: CandidateState
    heard: int = 0
    matched: int = 0
    n_scans: int = 0
    distance_at_convergence_m: float | None = None
    warned_reseed: bool = False
    exact: bool = False  # position given by set_position and not walked since: an exact anchor
    streak: int = 0  # consecutive events meeting the convergence criterion
    latched: bool = False  # the converged flag (with hysteresis)
    dr: CandidateState | None = None  # pairwise mode: the walk-and-map-only belief
    dr_xy_m: tuple[float, float] = (0.0, 0.0)  # pairwise mode: dead-reckoned position, own frame
    acc: CandidateState | None = None  # pairwise + anchor_accumulate: walk, map and the known anchors' beacons
    known: bool = False  # placed by set_position and converged ever since: a trusted anchor
    fix_xy_m: tuple[float, float] | None = None  # while latched: the cluster centre at the last commit
    fix_walked_m: float = 0.0  # and the distance walked then


def jumped_from_fix(fix_xy_m, fix_walked_m: float, centre_xy_m, walked_m: float, slack_m: float,
                    speed_factor: float = 1.5) -> bool:
    """A converged member's estimate moved farther than it can have walked: ``|c − c_fix| >
    slack + speed_factor · (walked − walked_fix)`` (the belief left the fix, e.g. every candidate
    there died at a wall and the set was re-seeded elsewhere: a new place, which has to be earned
    again).  False when either centre is unknown."""
    if fix_xy_m is None or centre_xy_m is None:
        return False
    jump = math.hypot(centre_xy_m[0] - fix_xy_m[0], centre_xy_m[1] - fix_xy_m[1])
    return jump > slack_m + speed_factor * max(0.0, walked_m - fix_walked_m)


class TeamLocalizer:
    """Time-ordered CLIPS engine for a team.

    Parameters
    ----------
    floorplan : FloorPlan
    rssmap : RssMap or (N, N) ndarray
        Path-loss map ``L[u, v]`` over the floor plan's accessible cells, dB.  Pass an
        :class:`~clips_fusion.rssmap.RssMap` (index built once) for speed.
    alpha_db : float
        Slack α of the matching, dB (inclusive).
    mode : {"hard", "bayes"}
        Candidate elimination variant (see :mod:`clips_fusion.candidates`); ignored when
        ``params`` is given.
    share_locations : bool
        Converged members act as mobile anchors for the others (Fig. 1f, Section V-C.4).
    share_feasible_sets : bool
        Unconverged members' candidate sets constrain where they may sit in the others' matching
        (Section VI-A).
    params : EliminationParams, optional
        Full elimination settings (default: ``EliminationParams(mode=mode)``); use
        ``EliminationParams.paper()`` for the plain paper.
    converge_radius_m : float, optional
        Overrides ``params.converge_radius_m``.
    share_radius_cells : int, optional
        Shared positions and sets are widened by this many cells (Chebyshev) before they constrain
        the others' matching, so that a member whose dead-reckoned cell is one off does not
        mislead the team.  Default: 0 with ``EliminationParams.paper()`` (an anchor is exactly one
        point, as in the paper), 1 otherwise.  Members placed by :meth:`set_position` who have not
        walked since are exact anchors whatever this is.
    share_max_cells : int
        A member shares its candidate set only while it holds at most this many cells (the
        constraint costs |set| x N per receiver in the matching, and a large set says little).
    share_mass : float
        Bayes mode: a member shares the cells holding this much of its belief (hard mode: every
        live cell, back-ups included) — a shared set is a hard constraint for the others, so it is
        kept conservative.
    rss_likelihood : {"binary", "gaussian"}
        How a beacon round enters the belief.  ``"binary"`` (default, the paper): Algorithm 1's
        feasible set / matched counts (``|m − L| ≤ α``), anchors and shared sets as hard
        constraints.  ``"gaussian"`` (Bayes mode only): the soft likelihood (S) of
        :mod:`clips_fusion.sharing`, marginalised over each sender's belief — with
        ``share_locations`` a stably converged sender's belief (an anchor with a tolerance), with
        ``share_feasible_sets`` also a sender whose belief is one cluster of spread <=
        ``soft_peer_spread_m``; the other senders (anywhere) enter through Algorithm 1's matched
        counts as in binary mode.  Rounds multiply, so evidence accumulates as the members move.
        ``"pairwise"`` (Bayes mode only): per pair of members, the batch likelihood of their last
        ``history_rounds`` path losses given both walks (see :meth:`_pair_round`): the sender's
        one unknown position is marginalised over its walk-only belief once for the whole
        history, so a broad belief is shared without the echo and the per-round re-counting that
        make ``"gaussian"`` talk a team into wrong fixes; keeps a second (walk-only) grid filter
        per member.
    rss_sigma_db : float
        σ of (S), dB: RSS noise plus map error (gaussian and pairwise modes).
    rss_outlier : float
        ε of (S), in [0, 1): floor for a beacon the model cannot explain (gaussian mode).
    peer_points : int
        A sender's belief is reduced to at most this many weighted cells in (S)
        (:func:`clips_fusion.sharing.belief_points`).
    soft_peer_spread_m : float
        Gaussian mode: largest RMS spread, m, of a sender's one-cluster belief used in (S);
        ``inf``: every sender's belief, however broad (full soft feasible-set sharing).
    history_rounds : int
        Pairwise mode: rounds of a pair's history used (10 rounds of 2 s: about 25 m walked).
    history_decay_m : float, optional
        Pairwise mode: ``s0`` of the σ inflation of older rounds (None: no inflation).
    pair_window_s : float, optional
        Pairwise mode: a pair heard within this many seconds keeps entering the receiver's
        product in rounds where its beacon was lost (None: only the pairs heard in the round).
    pair_bp_iterations : int
        Pairwise mode: loopy belief-propagation passes per round (0: the senders enter with their
        walk-only beliefs; K > 0: K more passes with each sender's cavity belief, what the rest of
        the team told it without the receiver's own message).  Each pass costs one more round.
    anchor_accumulate : bool
        Pairwise mode: the beacons of *known* anchors — members placed by :meth:`set_position`
        (a known entry point) who have stayed converged since — are not forgotten after
        ``history_rounds``: each enters a third grid filter per member (walk + map + known
        anchors) as a per-round soft likelihood (S) that accumulates, like a fixed beacon's
        would; that filter replaces the walk-only belief as the base of the pairwise product (see
        :meth:`_pair_round`).  Members converged from the beacons alone are not trusted this far
        (a wrong fix would be accumulated for good); they stay ordinary pairwise anchors.
    max_pathloss_db : float, optional
        Pairwise mode: the largest path loss a receiver can hear, ``m_max = tx_power − sensitivity``
        (115 dB for 20 dBm and −95 dBm).  Then a beacon *not* heard is evidence too (a censored
        measurement): when receiver j heard somebody in a round and sender i was heard by someone
        else in it (so both were on air) but j did not hear i, the round enters the pair's history
        with the likelihood ``P(m > m_max) = Φ((L(u_t, v_t) − m_max) / σ_t)`` in place of the
        Gaussian of a heard beacon (see :meth:`_pair_round`): hypotheses that put the two close
        together with a clear path lose weight.  None (default): absence carries no information.
    cell_capacity : int
        Members one grid cell may hold in the matching (:func:`clips_fusion.matching.feasible_points`):
        1 is the paper's distinct points u ≠ v; 2 lets two team mates share a 2 m cell, which
        people walking together do (with c = 1 the receiver's true cell is then infeasible).
    dr_mass : float
        Pairwise mode: the receiver's hypotheses are the cells holding this mass of its walk-only
        belief.
    rss_exponent : float
        Gaussian mode: each round's likelihood is raised to this power β in (0, 1] (tempering):
        consecutive rounds between the same two members are strongly correlated, and a sender's
        belief already holds what the receiver told it, so multiplying them at full weight
        counts the same evidence many times (over-confident wrong fixes).
    converge_hold : int
        Hysteresis on the converged flag: a member becomes converged after its candidates met the
        criterion (one cluster, spread <= ``converge_radius_m``) at this many consecutive events
        (1 = at once, the paper); only then does it broadcast its location.
    release_radius_m : float, optional
        Once converged, a member stays converged while its candidates form one cluster with
        spread <= this (default: ``converge_radius_m``, no hysteresis).
    """

    def __init__(self, floorplan: FloorPlan, rssmap, alpha_db: float = 10.0, *, mode: str = "hard",
                 share_locations: bool = True, share_feasible_sets: bool = True,
                 params: EliminationParams | None = None, converge_radius_m: float | None = None,
                 share_radius_cells: int | None = None, share_max_cells: int = 64, share_mass: float = 0.999,
                 rss_likelihood: str = "binary", rss_sigma_db: float = 6.0, rss_outlier: float = 0.05,
                 peer_points: int = 64, converge_hold: int = 1, release_radius_m: float | None = None,
                 soft_peer_spread_m: float = 4.0, rss_exponent: float = 1.0,
                 history_rounds: int = 10, dr_mass: float = 0.99, history_decay_m: float | None = None,
                 cell_capacity: int = 1, pair_window_s: float | None = None, pair_bp_iterations: int = 0,
                 anchor_accumulate: bool = False, max_pathloss_db: float | None = None):
        if not isinstance(floorplan, FloorPlan):
            raise TypeError(f"floorplan must be a FloorPlan, got {type(floorplan).__name__}")
        if not (np.isfinite(alpha_db) and alpha_db >= 0):
            raise ValueError(f"alpha_db = {alpha_db!r} must be a finite number >= 0")
        n_map = int(rssmap.n) if hasattr(rssmap, "n") else int(np.shape(rssmap)[0])
        if n_map != floorplan.n_accessible:
            raise ValueError(
                f"the path-loss map has {n_map} points but the floor plan has {floorplan.n_accessible} accessible cells; "
                "build the map from this floor plan"
            )
        if params is None:
            params = EliminationParams(mode=mode)
        if converge_radius_m is not None:
            params = replace(params, converge_radius_m=float(converge_radius_m))
        if not hasattr(rssmap, "n"):
            from .rssmap import RssMap

            rssmap = RssMap.from_matrix(np.asarray(rssmap))
        self.floorplan = floorplan
        self.rssmap = rssmap
        self.alpha_db = float(alpha_db)
        self.params = params
        self.share_locations = bool(share_locations)
        self.share_feasible_sets = bool(share_feasible_sets)
        if share_radius_cells is None:
            share_radius_cells = 0 if (params.tolerance_sigma == 0 and params.rss_miss_budget == 0
                                       and params.mode == "hard") else 1
        if not (isinstance(share_radius_cells, (int, np.integer)) and 0 <= share_radius_cells <= 10):
            raise ValueError(f"share_radius_cells = {share_radius_cells!r} must be an integer in [0, 10]")
        if not (isinstance(share_max_cells, (int, np.integer)) and share_max_cells >= 1):
            raise ValueError(f"share_max_cells = {share_max_cells!r} must be an integer >= 1")
        self.share_radius_cells = int(share_radius_cells)
        self.share_max_cells = int(share_max_cells)
        if not (0.0 < share_mass <= 1.0):
            raise ValueError(f"share_mass = {share_mass!r} must be in (0, 1]")
        self.share_mass = float(share_mass)
        if rss_likelihood not in ("binary", "gaussian", "pairwise"):
            raise ValueError(f"rss_likelihood = {rss_likelihood!r}; allowed: binary, gaussian, pairwise")
        if rss_likelihood != "binary" and params.mode != "bayes":
            raise ValueError(f"rss_likelihood = {rss_likelihood!r} needs mode = 'bayes' (the hard set has no weights)")
        if not (np.isfinite(rss_sigma_db) and 0.1 <= rss_sigma_db <= 50.0):
            raise ValueError(f"rss_sigma_db = {rss_sigma_db!r} must be in [0.1, 50] dB")
        if not (0.0 <= rss_outlier < 1.0):
            raise ValueError(f"rss_outlier = {rss_outlier!r} must be in [0, 1)")
        if not (isinstance(peer_points, (int, np.integer)) and 1 <= peer_points <= 4096):
            raise ValueError(f"peer_points = {peer_points!r} must be an integer in [1, 4096]")
        if not (isinstance(converge_hold, (int, np.integer)) and 1 <= converge_hold <= 1000):
            raise ValueError(f"converge_hold = {converge_hold!r} must be an integer in [1, 1000]")
        if release_radius_m is not None and not (np.isfinite(release_radius_m)
                                                 and release_radius_m >= params.converge_radius_m):
            raise ValueError(f"release_radius_m = {release_radius_m!r} must be >= converge_radius_m "
                             f"({params.converge_radius_m})")
        self.rss_likelihood = rss_likelihood
        self.rss_sigma_db = float(rss_sigma_db)
        self.rss_outlier = float(rss_outlier)
        self.peer_points = int(peer_points)
        if not soft_peer_spread_m >= 0:
            raise ValueError(f"soft_peer_spread_m = {soft_peer_spread_m!r} must be >= 0 (inf: every sender's belief)")
        self.soft_peer_spread_m = float(soft_peer_spread_m)
        if not (np.isfinite(rss_exponent) and 0.0 < rss_exponent <= 1.0):
            raise ValueError(f"rss_exponent = {rss_exponent!r} must be in (0, 1]")
        self.rss_exponent = float(rss_exponent)
        if not (isinstance(history_rounds, (int, np.integer)) and 1 <= history_rounds <= 200):
            raise ValueError(f"history_rounds = {history_rounds!r} must be an integer in [1, 200]")
        if not (0.0 < dr_mass <= 1.0):
            raise ValueError(f"dr_mass = {dr_mass!r} must be in (0, 1]")
        self.history_rounds = int(history_rounds)
        self.dr_mass = float(dr_mass)
        if history_decay_m is not None and not (np.isfinite(history_decay_m) and history_decay_m > 0):
            raise ValueError(f"history_decay_m = {history_decay_m!r} must be a positive number of metres or None")
        self.history_decay_m = np.inf if history_decay_m is None else float(history_decay_m)
        self._pair_history: dict[tuple[str, str], list] = {}
        self._pair_last_t: dict[tuple[str, str], float] = {}
        if pair_window_s is not None and not (np.isfinite(pair_window_s) and pair_window_s >= 0):
            raise ValueError(f"pair_window_s = {pair_window_s!r} must be a number of seconds >= 0 or None")
        self.pair_window_s = None if pair_window_s is None else float(pair_window_s)
        if not (isinstance(pair_bp_iterations, (int, np.integer)) and 0 <= pair_bp_iterations <= 10):
            raise ValueError(f"pair_bp_iterations = {pair_bp_iterations!r} must be an integer in [0, 10]")
        self.pair_bp_iterations = int(pair_bp_iterations)
        self.anchor_accumulate = bool(anchor_accumulate)
        if max_pathloss_db is not None and not np.isfinite(max_pathloss_db):
            raise ValueError(f"max_pathloss_db = {max_pathloss_db!r} must be a finite path loss in dB or None")
        self.max_pathloss_db = None if max_pathloss_db is None else float(max_pathloss_db)
        # (receiver, sender) -> the link's censoring threshold where the phones' radios differ
        # (clips_fusion.radio.link_max_pathloss_db); other links: max_pathloss_db
        self.link_max_pathloss_db: dict[tuple[str, str], float] = {}
        if not (isinstance(cell_capacity, (int, np.integer)) and not isinstance(cell_capacity, bool) and cell_capacity >= 1):
            raise ValueError(f"cell_capacity = {cell_capacity!r} must be an integer >= 1 (members one cell may hold)")
        self.cell_capacity = int(cell_capacity)
        self.converge_hold = int(converge_hold)
        self.release_radius_m = params.converge_radius_m if release_radius_m is None else float(release_radius_m)
        self._rows_cache: dict[int, np.ndarray] = {}
        self._members: dict[str, _Member] = {}
        self._views: dict[str, MemberState] = {}

    # ------------------------------------------------------------------ membership
    @property
    def members(self) -> tuple[str, ...]:
        """Member names in the order they joined."""
        return tuple(self._members)

    def join(self, member: str, t_s: float = 0.0) -> None:
        """Add a member (no-op if present): its candidates are every accessible cell."""
        if not isinstance(member, str) or not member:
            raise ValueError(f"member = {member!r} must be a non-empty string")
        if member not in self._members:
            seed = cand.seed_candidates(self.floorplan, t_s=t_s)
            pair = self.rss_likelihood == "pairwise"
            self._commit(member, _Member(seed, dr=seed if pair else None,
                                         acc=seed if pair and self.anchor_accumulate else None), seed)

    def _get(self, member: str) -> _Member:
        self.join(member)
        return self._members[member]

    def _set(self, member: str, m: _Member) -> None:
        self._members[member] = m
        self._views.pop(member, None)

    def set_position(self, member: str, cell: int, *, t_s: float | None = None) -> MemberState:
        """Tell ``member`` where it is (a known start, a landmark, a scenario's mobile anchor of
        Fig. 18): its candidates become the one cell ``cell``; the distance walked is kept.  Until
        it walks again it is an exact anchor (never widened by ``share_radius_cells``)."""
        m = self._get(member)
        n = self.floorplan.n_accessible
        if not (isinstance(cell, (int, np.integer)) and 0 <= int(cell) < n):
            raise ValueError(f"cell = {cell!r} must be a cell index in 0..{n - 1}")
        t = m.cands.t_s if t_s is None else float(t_s)
        if t < m.cands.t_s:
            raise ValueError(f"set_position of {member!r} at t_s={t} is older than its last event (t_s={m.cands.t_s})")
        new = replace(cand.seed_candidates(self.floorplan, [int(cell)], t_s=t),
                      distance_walked_m=m.cands.distance_walked_m, n_reseeds=m.cands.n_reseeds)
        self._commit(member, replace(m, exact=True, known=True, dr=new if m.dr is not None else None,
                                     acc=new if m.acc is not None else None), new)
        return self.state(member)

    # ------------------------------------------------------------------ events
    def displacement(self, member: str, displacement: Displacement) -> MemberState:
        """Apply one dead-reckoning event of ``member`` (Fig. 1e); returns its new state."""
        m = self._get(member)
        t = float(displacement.t_s)
        if t < m.cands.t_s:
            raise ValueError(
                f"displacement of {member!r} at t_s={t} is older than its last event (t_s={m.cands.t_s}); "
                "feed events in time order"
            )
        new = cand.propagate(m.cands, self.floorplan, displacement, self.params)
        if m.dr is not None:
            m = replace(m, dr=cand.propagate(m.dr, self.floorplan, displacement, self.params),
                        dr_xy_m=(m.dr_xy_m[0] + float(displacement.dx_m), m.dr_xy_m[1] + float(displacement.dy_m)))
        if m.acc is not None:
            m = replace(m, acc=cand.propagate(m.acc, self.floorplan, displacement, self.params))
        self._commit(member, replace(m, exact=False), new)
        return self.state(member)

    def beacon_round(self, t_s: float, pathloss_db: Mapping[str, Mapping[str, float]]) -> dict[str, Feasible]:
        """One round of Wi-Fi beaconing (Fig. 1c–d, f).

        Parameters
        ----------
        t_s : float
            Time of the round; not before any participant's last event.
        pathloss_db : mapping receiver -> {sender: m(sender, receiver) in dB}
            What each receiver measured.  A receiver with an empty mapping heard nobody.

        Returns
        -------
        dict receiver -> Feasible
            Algorithm 1's result of every receiver that heard somebody (its ``points`` is the
            feasible set before it is combined with the candidates).
        """
        t_s = float(t_s)
        rounds: dict[str, tuple[list[str], np.ndarray]] = {}
        for j in sorted(pathloss_db):
            heard = pathloss_db[j] or {}
            peers = sorted(heard)
            if j in heard:
                raise ValueError(f"pathloss_db[{j!r}] names {j!r} itself; a member does not hear its own beacon")
            m_db = np.array([heard[i] for i in peers], dtype=float)
            if not np.isfinite(m_db).all():
                bad = peers[int(np.flatnonzero(~np.isfinite(m_db))[0])]
                raise ValueError(f"pathloss_db[{j!r}][{bad!r}] = {heard[bad]!r} must be a finite path loss in dB")
            for name in (j, *peers):
                self.join(name, t_s)
            if t_s < self._members[j].cands.t_s:
                raise ValueError(
                    f"beacon round at t_s={t_s} is older than {j!r}'s last event (t_s={self._members[j].cands.t_s}); "
                    "feed events in time order"
                )
            rounds[j] = (peers, m_db)

        # what the members broadcast, from the states before this round
        anchors: dict[str, int] = {}
        sets: dict[str, np.ndarray] = {}
        n = self.floorplan.n_accessible
        for name in self._members:
            s = self.state(name)
            if self.share_locations and s.anchor is not None:
                if self.share_radius_cells == 0 or self._members[name].exact:
                    anchors[name] = s.anchor
                else:
                    sets[name] = dilate_cells(self.floorplan, [s.anchor], self.share_radius_cells)
            elif self.share_feasible_sets:
                shared = self._shared_set(name)
                if 0 < shared.size <= self.share_max_cells and shared.size < n:
                    sets[name] = dilate_cells(self.floorplan, shared, self.share_radius_cells)

        if self.rss_likelihood == "gaussian":
            return self._soft_round(t_s, rounds)
        if self.rss_likelihood == "pairwise":
            return self._pair_round(t_s, rounds)
        results: dict[str, Feasible] = {}
        updates: dict[str, _Member] = {}
        for j, (peers, m_db) in rounds.items():
            m = self._members[j]
            if not peers:
                updates[j] = replace(m, cands=replace(m.cands, t_s=t_s), heard=0, matched=0)
                continue
            pc = peer_constraints(peers, anchors, sets)
            feas = feasible_points(self.rssmap, m_db, self.alpha_db, pc, cell_capacity=self.cell_capacity)
            results[j] = feas
            new = cand.apply_scan(m.cands, self.floorplan, feas.points, self.params, t_s=t_s, counts=feas.counts)
            updates[j] = replace(m, cands=new, heard=len(peers), matched=int(feas.matched), n_scans=m.n_scans + 1)
        for j, m in updates.items():
            self._commit(j, m, m.cands)
        return results

    def _peer_belief(self, member: str):
        """What the others assume about where ``member`` is, in the soft round: weighted cells, or
        None when the member's belief is too broad to be used (it then enters through Algorithm
        1's counts: re-using a broad belief round after round would count the same unknown
        position many times over)."""
        m = self._members[member]
        if m.exact:
            return np.array([int(cand.candidate_cells(m.cands, self.params)[0])]), np.ones(1)
        s = self.state(member)
        if self.share_locations and m.latched:
            return belief_points(m.cands.weights, self.peer_points)
        if self.share_feasible_sets and (self.soft_peer_spread_m == np.inf or (
                s.n_components == 1 and np.isfinite(s.spread_m) and s.spread_m <= self.soft_peer_spread_m)):
            return belief_points(m.cands.weights, self.peer_points)
        return None

    def _rows(self, cells: np.ndarray) -> np.ndarray:
        """``L[u, :]`` for the cells u (cached: the same few cells come back round after round)."""
        if len(self._rows_cache) > 4096:
            self._rows_cache.clear()
        out = []
        for u in cells:
            r = self._rows_cache.get(int(u))
            if r is None:
                r = np.asarray(self.rssmap.row(int(u)), dtype=np.float32)
                self._rows_cache[int(u)] = r
            out.append(r)
        return np.stack(out).astype(np.float64)

    def _soft_round(self, t_s: float, rounds) -> dict[str, Feasible]:
        """The ``rss_likelihood="gaussian"`` round: ``w⁺ ∝ w⁻ Π_i λ_i`` with λ_i of Eq. (S)."""
        n = self.floorplan.n_accessible
        beliefs: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        results: dict[str, Feasible] = {}
        updates: dict[str, _Member] = {}
        for j, (peers, m_db) in rounds.items():
            m = self._members[j]
            if not peers:
                updates[j] = replace(m, cands=replace(m.cands, t_s=t_s), heard=0, matched=0)
                continue
            lam = np.ones(n)
            broad = []
            for k, (i, mi) in enumerate(zip(peers, m_db)):
                if i not in beliefs:
                    beliefs[i] = self._peer_belief(i)
                if beliefs[i] is None:
                    broad.append(k)
                    continue
                cells, q = beliefs[i]
                lam *= soft_rss_likelihood(self.rssmap, float(mi), cells, q, self.rss_sigma_db,
                                           self.rss_outlier, rows=self._rows(cells))
                lam /= lam.max()
            if broad:  # peers that may be anywhere: Algorithm 1's matched counts, as in binary mode
                c = feasible_points(self.rssmap, m_db[broad], self.alpha_db, None,
                                    cell_capacity=self.cell_capacity).counts.astype(float)
                lam *= self.params.rss_floor ** (c.max() - c)
            if self.rss_exponent != 1.0:
                lam = lam**self.rss_exponent
            new = cand.apply_likelihood(m.cands, self.floorplan, lam, self.params, t_s=t_s)
            results[j] = Feasible(points=new.scan_cells, matched=len(peers), counts=np.zeros(n, np.int16),
                                  n_peers=len(peers))
            updates[j] = replace(m, cands=new, heard=len(peers), matched=len(peers), n_scans=m.n_scans + 1)
        for j, m in updates.items():
            self._commit(j, m, m.cands)
        return results

    def _pair_round(self, t_s: float, rounds) -> dict[str, Feasible]:
        """The ``rss_likelihood="pairwise"`` round: the batch likelihood of a pair's recent history.

        For receiver j and sender i with the last ``H`` rounds ``(m_t, P_j(t), P_i(t))`` (P the
        dead-reckoned positions in each member's own frame), hypothesis ``v`` for j now and ``u``
        for i now put them at ``v − (P_j(T) − P_j(t))`` and ``u − (P_i(T) − P_i(t))`` at round t:

            Λ_ij(v) = Σ_u q_i(u) Π_t [ε + (1 − ε) exp(−(m_t − L(u_t, v_t))² / 2σ_t²)]

        with ``σ_t = σ sqrt(1 + (s_t / s0)²)``, ``s_t`` the distance both walked since round t
        and ``s0 = history_decay_m`` (None: no decay, σ_t = σ): older rounds count less as the dead reckoning between then
        and now drifts,

        ``q_i`` i's walk-and-map-only belief (or its reported belief once it is a stable
        anchor): one unknown position of i for the whole history, not a fresh draw per round, and
        nothing of what j told i.  The reported belief is ``w_j^DR · Π_i Λ_ij`` (normalised) —
        recomputed each round from the walk-only belief, so no evidence is counted twice.

        With ``max_pathloss_db`` (m_max) set, a round in which j did not hear i although both
        were on air (:meth:`_unheard_pairs`) enters the history too, with the factor
        ``ε + (1 − ε) Φ((L(u_t, v_t) − m_max) / σ_t)`` (the probability that the path loss
        exceeded what j can hear) in place of the Gaussian: the censored likelihood, so the pair's
        history is the full record of what j heard of i *and* what it did not.

        Two opt-in extensions (defaults off, the behaviour above):

        * ``pair_window_s``: the pairs entering j's product are the ones heard within that many
          seconds (their history is still evidence; otherwise a pair drops out of the product in
          a round where its beacon was lost), and every member with such a pair is updated.
        * ``pair_bp_iterations`` = K > 0: loopy belief propagation over the team graph.  After a
          first pass with the walk-only ``q_i``, each pass uses i's *cavity* belief for receiver j,

              q_i^{\\j}(u) ∝ w_i^DR(u) · Π_{k ≠ j} Λ_ki(u)          (the previous pass's Λ),

          i.e. what the rest of the team told i, without what j told i (no echo of j's own
          evidence); K such passes per round.
        """
        n = self.floorplan.n_accessible
        results: dict[str, Feasible] = {}
        updates: dict[str, _Member] = {}
        pre = {name: self._members[name] for name in self._members}
        for j, (peers, m_db) in rounds.items():
            for i, mi in zip(peers, m_db):
                h = self._pair_history.setdefault((j, i), [])
                h.append((float(mi), pre[j].dr_xy_m, pre[i].dr_xy_m,
                          pre[j].cands.distance_walked_m + pre[i].cands.distance_walked_m))
                del h[: max(0, len(h) - self.history_rounds)]
                self._pair_last_t[(j, i)] = t_s
        unheard = self._unheard_pairs(rounds) if self.max_pathloss_db is not None else {}
        for j, senders in unheard.items():
            for i in senders:
                h = self._pair_history.setdefault((j, i), [])
                thr = self.link_max_pathloss_db.get((j, i))
                h.append((None if thr is None else Unheard(thr), pre[j].dr_xy_m, pre[i].dr_xy_m,
                          pre[j].cands.distance_walked_m + pre[i].cands.distance_walked_m))
                del h[: max(0, len(h) - self.history_rounds)]
        # the pairs (receiver j, senders) entering j's product this round
        pairs: dict[str, list[str]] = {}
        for j, (peers, _) in rounds.items():
            if peers:
                pairs[j] = sorted({*peers, *unheard.get(j, ())})
        if self.pair_window_s is not None:
            for (j, i), t_last in self._pair_last_t.items():
                if t_s - t_last <= self.pair_window_s and pre[j].cands.t_s <= t_s:
                    lst = pairs.setdefault(j, [])
                    if i not in lst:
                        lst.append(i)
            for j in pairs:
                pairs[j].sort()
        anchored = {name for name, mm in pre.items() if mm.exact or (mm.known and mm.latched)}
        base: dict[str, CandidateState] = {}
        for j in pairs:
            b = pre[j].acc if pre[j].acc is not None else pre[j].dr
            if pre[j].acc is not None:
                heard_anchors = [(i, mi) for i, mi in zip(*rounds.get(j, ((), ()))) if i in anchored]
                if heard_anchors:  # accumulate: w_acc ← w_acc · Π_anchors λ_i (Eq. S, one round)
                    lam_a = np.ones(n)
                    for i, mi in heard_anchors:
                        cells, q = belief_points(pre[i].cands.weights, self.peer_points)
                        lam_a *= soft_rss_likelihood(self.rssmap, float(mi), cells, q, self.rss_sigma_db,
                                                     self.rss_outlier, rows=self._rows(cells))
                        lam_a /= lam_a.max()
                    b = cand.apply_likelihood(b, self.floorplan, lam_a ** self.rss_exponent, self.params, t_s=t_s)
                pairs[j] = [i for i in pairs[j] if i not in anchored]  # their evidence is in w_acc now
            base[j] = b
        V = {j: cand.candidate_cells(base[j], replace(self.params, credible_mass=self.dr_mass)) for j in pairs}
        # lam[(j, i)]: log Λ_ij over V[j]
        lam: dict[tuple[str, str], np.ndarray] = {}
        for it in range(1 + self.pair_bp_iterations):
            new_lam = {}
            for j in sorted(pairs):
                for i in pairs[j]:
                    U, q = self._pair_sender_belief(i, j, pre, V, lam if it > 0 else None)
                    new_lam[(j, i)] = self._pair_loglik(pre[j], pre[i], self._pair_history[(j, i)], V[j], U, q)
            lam = new_lam
        for j, (peers, m_db) in rounds.items():
            if not peers and j not in pairs:
                m = pre[j]
                updates[j] = replace(m, cands=replace(m.cands, t_s=t_s), heard=0, matched=0)
        for j in pairs:
            m = pre[j]
            Vj = V[j]
            log_post = np.log(np.maximum(base[j].weights[Vj], 1e-300))
            for i in pairs[j]:
                log_post += self.rss_exponent * lam[(j, i)]
            w = np.zeros(n)
            w[Vj] = np.exp(log_post - log_post.max())
            new = replace(m.dr, weights=w / w.sum(), t_s=t_s, scan_cells=Vj, walked_since_scan_m=0.0, reseeded=False)
            heard = rounds.get(j, ((), None))[0]
            if heard:
                results[j] = Feasible(points=Vj, matched=len(heard), counts=np.zeros(n, np.int16), n_peers=len(heard))
                updates[j] = replace(m, cands=new, dr=replace(m.dr, t_s=t_s), heard=len(heard), matched=len(heard),
                                     n_scans=m.n_scans + 1)
            else:
                updates[j] = replace(m, cands=new, dr=replace(m.dr, t_s=t_s))
            if m.acc is not None:
                updates[j] = replace(updates[j], acc=replace(base[j], t_s=t_s))
        for j, m in updates.items():
            self._commit(j, m, m.cands)
        return results

    @staticmethod
    def _unheard_pairs(rounds) -> dict[str, list[str]]:
        """receiver j -> the senders it did not hear in this round although they were on air.

        Only evidence the log itself gives is used: j was listening (it heard somebody) and i was
        transmitting (somebody else heard it).  A member that heard nobody, or a sender nobody
        heard (its phone off, the walk over, or far from everyone), says nothing."""
        on_air = set()
        for peers, _ in rounds.values():
            on_air.update(peers)
        out: dict[str, list[str]] = {}
        for j, (peers, _) in rounds.items():
            if peers:
                missing = sorted(on_air - set(peers) - {j})
                if missing:
                    out[j] = missing
        return out

    def _pair_sender_belief(self, i: str, j: str, pre, V, lam):
        """``(U, q)``: what receiver j assumes about sender i in the pairwise round (see
        :meth:`_pair_round`): an anchor's belief, else i's walk-only belief (``lam`` None) or its
        cavity belief without j's message (``lam`` from the previous pass)."""
        n = self.floorplan.n_accessible
        pi = pre[i]
        if pi.exact or (self.share_locations and pi.latched):
            return belief_points(pi.cands.weights, self.peer_points)
        if not self.share_feasible_sets:  # nothing shared: the sender may be anywhere
            return belief_points(np.ones(n), self.peer_points)
        walk = pi.dr
        if pi.acc is not None and not (pre[j].exact or (self.share_locations and pre[j].latched)):
            walk = pi.acc  # what i knows from its walk and the anchors (j is not one of them)
        if lam is None or i not in V:
            return belief_points(walk.weights, self.peer_points)
        Vi = V[i]
        lp = np.log(np.maximum(walk.weights[Vi], 1e-300))
        for (r, k), ll in lam.items():
            if r == i and k != j:
                lp = lp + self.rss_exponent * ll
        w = np.zeros(n)
        w[Vi] = np.exp(lp - lp.max())
        return belief_points(w, self.peer_points)

    def _pair_loglik(self, mj: _Member, mi: _Member, history, Vj: np.ndarray, U: np.ndarray, q: np.ndarray) -> np.ndarray:
        """log Λ_ij(v) for v in ``Vj`` (see :meth:`_pair_round`)."""
        xy = self.floorplan.cell_xy_m
        ll = np.zeros((U.size, Vj.size))
        Pj, Pi = np.asarray(mj.dr_xy_m), np.asarray(mi.dr_xy_m)
        s_now = mj.cands.distance_walked_m + mi.cands.distance_walked_m
        for mt, pj_t, pi_t, s_t in history:
            sig = self.rss_sigma_db * np.hypot(1.0, (s_now - s_t) / self.history_decay_m)
            vt = self.floorplan.cell_index_at_xy(xy[Vj] - (Pj - np.asarray(pj_t)))
            ut = self.floorplan.cell_index_at_xy(xy[U] - (Pi - np.asarray(pi_t)))
            ok = (ut[:, None] >= 0) & (vt[None, :] >= 0)
            Lt = self.rssmap.pathloss_db(np.maximum(ut, 0)[:, None], np.maximum(vt, 0)[None, :])
            if mt is None or isinstance(mt, Unheard):  # not heard: P(m > m_max), the censored measurement
                thr = self.max_pathloss_db if mt is None else mt.max_pathloss_db
                term = self.rss_outlier + (1.0 - self.rss_outlier) * ndtr((Lt - thr) / sig)
            else:
                z = (mt - Lt) / sig
                term = self.rss_outlier + (1.0 - self.rss_outlier) * np.exp(-0.5 * z * z)
            ll += np.log(np.where(ok, term, self.rss_outlier))
        mx = ll.max(axis=0)
        return mx + np.log(q @ np.exp(ll - mx))

    def _shared_set(self, member: str) -> np.ndarray:
        """What a member shares as its feasible set: a conservative superset of its reported
        candidates, as it becomes a hard constraint on the others' matching — hard mode every live
        cell (back-ups included), Bayes mode the ``share_mass`` credible set."""
        st = self._members[member].cands
        if self.params.mode == "hard":
            return st.support
        return cand.candidate_cells(st, replace(self.params, credible_mass=self.share_mass))

    def _commit(self, member: str, m: _Member, new: CandidateState) -> None:
        if new.reseeded and not m.warned_reseed:
            warn(
                f"member {member!r}: every candidate was eliminated at t_s={new.t_s:g}; re-seeded from the latest "
                "RSS scan (dead-reckoning or RSS errors larger than the tolerances); see MemberState.n_reseeds"
            )
            m = replace(m, warned_reseed=True)
        m = replace(m, cands=new)
        cl = cand.find_cluster(new, self.floorplan, self.params)
        streak = m.streak + 1 if cl.converged else 0
        if m.exact:
            latched = cl.converged
        elif m.latched:
            if self.params.converge_rule == "radius":
                latched = bool(cl.radius_m <= self.release_radius_m)
            else:
                latched = bool(cl.n_components == 1 and cl.spread_m <= self.release_radius_m)
            if latched and jumped_from_fix(m.fix_xy_m, m.fix_walked_m, cl.centre_xy_m, new.distance_walked_m,
                                           self.release_radius_m + self.floorplan.cell_m):
                latched, streak = False, 0  # the candidates left the fix for a place it cannot have walked to
        else:
            latched = streak >= self.converge_hold
        fix = cl.centre_xy_m if latched else None
        m = replace(m, streak=streak, latched=latched, known=m.known and latched, fix_xy_m=fix,
                    fix_walked_m=new.distance_walked_m)
        self._set(member, m)
        s = self.state(member)
        if s.converged and m.distance_at_convergence_m is None:
            m = replace(m, distance_at_convergence_m=s.distance_walked_m)
            self._set(member, m)

    # ------------------------------------------------------------------ queries
    def state(self, member: str) -> MemberState:
        """The current :class:`MemberState` of ``member`` (KeyError if it never joined)."""
        if member not in self._members:
            raise KeyError(f"no member {member!r}; members: {', '.join(self._members) or '(none)'}")
        view = self._views.get(member)
        if view is not None:
            return view
        m = self._members[member]
        st = m.cands
        cells = cand.candidate_cells(st, self.params)
        cl = cand.find_cluster(st, self.floorplan, self.params)
        anchor = None
        if m.latched:
            anchor = anchor_cell(self.floorplan.cell_xy_m, cells, cl.centre_xy_m)
        cells_ro = cells.copy()
        cells_ro.setflags(write=False)
        w = st.weights[cells].copy()
        w.setflags(write=False)
        view = MemberState(
            name=member, t_s=st.t_s, candidates=cells_ro, weights=w, n_candidates=int(cells.size),
            converged=m.latched, centre_xy_m=cl.centre_xy_m, spread_m=cl.spread_m,
            n_components=cl.n_components, distance_walked_m=st.distance_walked_m,
            distance_at_convergence_m=m.distance_at_convergence_m, anchor=anchor, heard=m.heard,
            matched=m.matched, n_reseeds=st.n_reseeds, n_scans=m.n_scans, radius_m=cl.radius_m,
        )
        self._views[member] = view
        return view

    def candidate_state(self, member: str) -> CandidateState:
        """The full :class:`~clips_fusion.candidates.CandidateState` (belief over every cell)."""
        if member not in self._members:
            raise KeyError(f"no member {member!r}")
        return self._members[member].cands

    def snapshot(self) -> dict[str, MemberState]:
        """Every member's state, in join order."""
        return {name: self.state(name) for name in self._members}
