"""Is the team's absolute placement ambiguous?  The rigid-shift check behind a joint convergence.

The beacons between team mates fix where members are *relative to each other*; where the team is
on the floor comes from the walls alone (the multi-wall term of the RSS map, Section IV-A, adds a
little).  On a floor with repeated structure (a hospital corridor with equal rooms every 10 m, a
hall with pillars on a lattice) the whole team can be moved by one period and still fit every wall
and every beacon, and an approximate inference (loopy BP, pruning) then picks one of those
placements with a confidence it does not have (benchmarks/bench_locate_synth.py, ``hospital``).

This module asks the question exactly, for one family of alternatives: take each member's most
probable track (its positions at the beacon rounds, ``x_a(r)``), move the *whole team* by one shift
``s`` on the cell lattice, and score the moved team with the engine's own model::

    S(s) = Σ_a Σ_r log ε_w · [segment x_a(r) → x_a(r+1) moved by s touches a wall, unmoved not]
         + Σ_r Σ_{(j, i, m) heard or missed in round r} ℓ(x_i(r) + s, x_j(r) + s; m)

(``ε_w`` the wall likelihood, segments sampled every quarter cell, ``ℓ`` the beacon
log-likelihood of the engine at the cells holding the moved points, skipped where one is not
accessible); with a flat prior over shifts, ``P(s) ∝ exp S(s)``.  The team's placement
is *unambiguous* when the shifts within ``radius_m`` of zero hold at least ``shift_mass`` of
P.  The tracks were chosen to fit the walls where they are, so moved tracks fit worse than the
best placement of their own would: the check is lenient, and catches near-exact symmetries, which
are what it is for.  Positions, not cells: scored at 2 m cell centres, a true team's tracks on
building48 still looked ambiguous after 42 m walked; at their positions, from 32 m.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np

from .floorplan import FloorPlan

__all__ = ["ShiftCheck", "rigid_shift_mass", "rigid_shift_scores_reference"]

PairLoglik = Callable[[np.ndarray, np.ndarray, "float | None"], np.ndarray]  # elementwise over cells


@dataclass(frozen=True)
class ShiftCheck:
    """The result of :func:`rigid_shift_mass`.

    mass : P(|s| <= radius_m), the probability that the team is where the engine puts it
    shifts_m : (S, 2) the shifts scored (east, north), metres; row 0 is (0, 0)
    scores : (S,) S(s), log
    best_other_m : the shift beyond radius_m with the highest score (None: none scored)
    margin_nats : S(0) − S(best_other_m): how much better the team fits where the engine puts it
        than at the best placement beyond radius_m (inf: none scored)
    """

    mass: float
    shifts_m: np.ndarray
    scores: np.ndarray
    best_other_m: tuple[float, float] | None
    margin_nats: float


def _lattice_shifts(floorplan: FloorPlan, max_shift_m: float | None) -> np.ndarray:
    """Every shift of whole cells (S, 2) in metres with |s| <= max_shift_m (None: the plan's size),
    (0, 0) first."""
    nr, nc = floorplan.grid.shape
    dr, dc = np.meshgrid(np.arange(-nr + 1, nr), np.arange(-nc + 1, nc), indexing="ij")
    s = np.stack([dc.ravel(), -dr.ravel()], axis=1) * floorplan.cell_m  # column → east, row → south
    if max_shift_m is not None:
        s = s[np.hypot(*s.T) <= max_shift_m + 1e-9]
    zero = np.flatnonzero(~s.any(axis=1))
    return np.vstack([s[zero], np.delete(s, zero, axis=0)])


def _valid(xy: np.ndarray) -> np.ndarray:
    """A member's positions at the rounds it had one (rows without NaN), in order."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    return xy[np.isfinite(xy).all(axis=1)]


def _point_scores(floorplan: FloorPlan, paths, shifts: np.ndarray, log_wall: float, max_points: int = 240,
                  absolute: bool = False) -> np.ndarray:
    """log ε_w per moved point off the accessible cells that was on them unmoved, over at most
    ``max_points`` evenly spaced points per member: a cheap upper bound of the segment score (a
    point newly in a wall makes its segments newly hit one; points left out only raise it), so
    no shift it drops could have scored within ``keep_nats``."""
    out = np.zeros(len(shifts))
    for xy in paths:
        if len(xy) > max_points:
            xy = xy[:: -(-len(xy) // max_points)]
        if len(xy):
            own = floorplan.cell_index_at_xy(xy) >= 0
            block = max(1, 2_000_000 // len(xy))  # shifts per block: (block, R) arrays of bounded size
            for k in range(0, len(shifts), block):
                moved = floorplan.cell_index_at_xy(xy[None, :, :] + shifts[k:k + block, None, :])
                if absolute:  # every moved point off the plan, against the unmoved team's own
                    out[k:k + block] += log_wall * ((moved < 0).sum(axis=1) - int((~own).sum()))
                else:
                    out[k:k + block] += log_wall * ((moved < 0) & own[None, :]).sum(axis=1)
    return out


def _segment_scores(floorplan: FloorPlan, paths, shifts: np.ndarray, log_wall: float, step_m: float,
                    absolute: bool = False) -> np.ndarray:
    """log ε_w per moved segment between consecutive positions that touches a wall where the
    unmoved segment does not (the unmoved team scores 0: the engine's soft walls let a track
    cross a wall now and then, and only crossings the shift adds are evidence against it)."""
    from .joint import segment_hits_wall

    out = np.zeros(len(shifts))
    for xy in paths:
        if len(xy) == 0:
            continue
        a, b = (xy[:-1], xy[1:]) if len(xy) > 1 else (xy, xy)
        own = segment_hits_wall(floorplan, a, b, step_m)
        block = max(1, 500_000 // len(a))  # shifts per block: bounded memory however long the walk
        for k in range(0, len(shifts), block):
            sh = shifts[k:k + block]
            A = (a[None, :, :] + sh[:, None, :]).reshape(-1, 2)
            B = (b[None, :, :] + sh[:, None, :]).reshape(-1, 2)
            hit = segment_hits_wall(floorplan, A, B, step_m).reshape(len(sh), len(a))
            if absolute:  # every crossing of the moved team, against the unmoved team's own
                out[k:k + block] += log_wall * (hit.sum(axis=1) - int(own.sum()))
            else:
                out[k:k + block] += log_wall * (hit & ~own[None, :]).sum(axis=1)
    return out


def rigid_shift_mass(floorplan: FloorPlan, tracks: Mapping[str, np.ndarray], rounds: Sequence[Sequence[tuple]],
                     pair_loglik: PairLoglik, *, log_wall: float, radius_m: float, max_shift_m: float | None = None,
                     keep_nats: float = 20.0, prior_sigma_m: float | None = None, absolute_walls: bool = False,
                     absolute_min_off_share: float = 0.0) -> ShiftCheck:
    """P(the team's rigid shift is within ``radius_m`` of none), module notes.

    Parameters
    ----------
    floorplan : FloorPlan
    tracks : member -> (R, 2) float, the member's position (x east, y north, m) at every beacon
        round (NaN: no position then)
    rounds : R lists of ``(receiver j, sender i, path loss m_db or None for a beacon missed)``
    pair_loglik : ``(cells_i, cells_j, m_db) -> (n,)`` the beacon log-likelihood, elementwise
    log_wall : log ε_w (< 0) per wall crossing the shift adds
    radius_m : shifts this close to zero count as "where the engine puts it"
    max_shift_m : the largest shift scored (None: every shift that keeps a cell on the plan)
    keep_nats : only shifts whose moved *points* all but fit (point score within this of 0, the
        unmoved team's wall score) are scored in full: the segments through walls, then the beacons
    prior_sigma_m : a N(0, σ²) prior on s (a member of the team has a known entry point: the team
        cannot move far from it); None: flat
    absolute_walls : score every wall crossing (and point off the plan) of the moved team against the
        unmoved team's own, so a shift that takes the team's tracks out of the walls scores *above*
        the unmoved team, and leave out for every shift a beacon whose unmoved points are not both on
        the plan (False: only crossings the shift adds count, and such a beacon counts for the shifts
        that bring it onto the plan, below the unmoved team that skipped it).  Why (nineteenth
        session, benchmarks/bench_team_entry.py): a team that entered together was fixed 15-35 m off
        with its tracks through walls 20-80 % of the rounds, and every check passed with no other
        shift scored: a placement that does not fit the walls could only be compared with shifts
        that fit them worse still.
    absolute_min_off_share : with ``absolute_walls``, score so only when more than this share of the
        unmoved team's positions lie off the accessible cells (else as without it): a track through a
        door the plan omits crosses a wall but stays on the plan; a placement in the walls does not.

    Returns
    -------
    ShiftCheck
    """
    if not (radius_m >= 0 and keep_nats > 0 and log_wall < 0):
        raise ValueError(f"need radius_m >= 0, keep_nats > 0 and log_wall < 0 (got {radius_m!r}, {keep_nats!r}, {log_wall!r})")
    shifts = _lattice_shifts(floorplan, max_shift_m)
    tracks = {n: np.asarray(xy, dtype=float).reshape(-1, 2) for n, xy in tracks.items()}
    paths = [_valid(xy) for xy in tracks.values()]
    if absolute_walls and absolute_min_off_share > 0:
        pts = np.vstack([p for p in paths if len(p)]) if any(len(p) for p in paths) else np.zeros((0, 2))
        off = float(np.mean(floorplan.cell_index_at_xy(pts) < 0)) if len(pts) else 0.0
        absolute_walls = off > absolute_min_off_share
    live = np.union1d([0], np.flatnonzero(_point_scores(floorplan, paths, shifts, log_wall, absolute=absolute_walls)
                                          >= -keep_nats))
    sl = shifts[live]
    score = _segment_scores(floorplan, paths, sl, log_wall, floorplan.cell_m / 4.0, absolute=absolute_walls)
    if prior_sigma_m is not None:
        score -= 0.5 * (sl ** 2).sum(axis=1) / prior_sigma_m ** 2
    for r, obs in enumerate(rounds):
        for (j, i, m_db) in obs:
            if i not in tracks or j not in tracks:
                continue
            pi, pj = tracks[i][r], tracks[j][r]
            if not (np.isfinite(pi).all() and np.isfinite(pj).all()):
                continue
            if absolute_walls and (floorplan.cell_index_at_xy(np.stack([pi, pj])) < 0).any():
                continue  # not scored unmoved: not scored at all
            mi = floorplan.cell_index_at_xy(pi + sl)
            mj = floorplan.cell_index_at_xy(pj + sl)
            ok = (mi >= 0) & (mj >= 0)
            if ok.any():
                score[ok] += np.asarray(pair_loglik(mi[ok], mj[ok], m_db), float)
    w = np.exp(score - score.max())
    w /= w.sum()
    near = np.hypot(*sl.T) <= radius_m + 1e-9
    far = np.flatnonzero(~near)
    best_other = tuple(float(v) for v in sl[far[np.argmax(score[far])]]) if far.size else None
    margin = float(score[0] - score[far].max()) if far.size else float("inf")
    return ShiftCheck(float(w[near].sum()), sl, score, best_other, margin)


def rigid_shift_scores_reference(floorplan: FloorPlan, tracks: Mapping[str, np.ndarray], rounds, pair_loglik: PairLoglik,
                                 shifts_m: np.ndarray, *, log_wall: float, prior_sigma_m: float | None = None,
                                 absolute_walls: bool = False) -> np.ndarray:
    """Plain loops over shifts, members, segments and rounds: S(s) of the module notes (segments
    between a member's consecutive positions, by ``segment_hits_wall_reference``)."""
    from .joint import segment_hits_wall_reference

    step = floorplan.cell_m / 4.0
    out = []
    for s in np.asarray(shifts_m, float):
        total = 0.0 if prior_sigma_m is None else -0.5 * float(s @ s) / prior_sigma_m ** 2
        for xy in tracks.values():
            pts = [np.asarray(p, float) for p in np.asarray(xy, float).reshape(-1, 2) if np.isfinite(p).all()]
            segs = list(zip(pts[:-1], pts[1:])) if len(pts) > 1 else [(p, p) for p in pts]
            if segs:  # one call per path: the sampling follows its longest segment, as the vectorised one
                a0, b0 = np.array([a for a, _ in segs]), np.array([b for _, b in segs])
                own = segment_hits_wall_reference(floorplan, a0, b0, step)
                moved = segment_hits_wall_reference(floorplan, a0 + s, b0 + s, step)
                total += log_wall * (int(moved.sum()) - int(own.sum()) if absolute_walls else int((moved & ~own).sum()))
        for r, obs in enumerate(rounds):
            for (j, i, m_db) in obs:
                if i not in tracks or j not in tracks:
                    continue
                pi, pj = np.asarray(tracks[i][r], float), np.asarray(tracks[j][r], float)
                if not (np.isfinite(pi).all() and np.isfinite(pj).all()):
                    continue
                if absolute_walls and (floorplan.cell_index_at_xy(np.stack([pi, pj])) < 0).any():
                    continue
                ki = int(floorplan.cell_index_at_xy((pi + s)[None])[0])
                kj = int(floorplan.cell_index_at_xy((pj + s)[None])[0])
                if ki >= 0 and kj >= 0:
                    total += float(pair_loglik(np.array([ki]), np.array([kj]), m_db)[0])
        out.append(total)
    return np.array(out)
