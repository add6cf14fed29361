"""A phone whose compass is rotated beyond the joint engine's search: found by refitting its track at every rotation.

The joint engine (:mod:`clips_fusion.joint`) learns each member's compass offset δ on a small grid
(``JointParams.heading_offsets_deg``, −30..30°).  A phone rotated further (carried sideways in a
holster, a magnetised phone, a hard-iron offset left in) fits no hypothesis, and the engine settles
on the nearest: an audit's member 90° off converged 18-60 m off with no warning
(:func:`clips_fusion.locate.compass_offsets_at_the_edge` only sees a δ that ends at the grid's edge).

This module asks, after the run, whether the member's dead-reckoned track fits the floor plan and the
beacons clearly better rotated by a large angle than by any δ the engine searches.  One member ``a`` at
a time, its team mates held where the engine put them (their smoothed tracks, only at rounds where
those are tight), the rigid track

    x_{s,δ}(t) = s + R(δ) P_a(t),        R(δ) the clockwise rotation (the engine's),

is scored for every start cell ``s`` and every δ on a 360° grid with the engine's own model:

* walls: ``log ε_w`` for every displacement event whose segment touches a point off the accessible
  cells (:func:`clips_fusion.joint.segment_hits_wall`'s rule, sampled every half cell);
* beacons: for every beacon between ``a`` and a team mate ``b`` held at ``y_b(t)``,
  ``log(ε + (1 − ε) exp(−(m − L(x, y_b))² / 2σ²))`` (heard beacons only); a round at which the
  rotated track stands off the plan scores ``log ε`` (the beacon is left unexplained).

The profile score ``S(δ) = max_s [walls + beacons]`` is compared in two sets: δ the engine can
represent (``|δ| ≤ grid + slack``) and large rotations (``|δ| ≥ min_rotation_deg``).  The margin
``S_out − S_in`` (nats) is the evidence that the compass is rotated beyond the search.

Pure functions over numpy arrays; :func:`clips_fusion.locate.run_locate` composes them and warns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np

__all__ = ["RotationParams", "RotationFit", "compass_rotations", "rotate_xy", "rotation_scores", "fit_member_rotation", "track_events_xy",
           "rotated_displacements"]


@dataclass(frozen=True)
class RotationParams:
    """Parameters of the rotation check (units in the names).

    step_deg : the 360° grid of δ tried (every this many degrees, from 0).
    grid_max_deg : the largest |δ| the engine searches (``max |heading_offsets_deg|``).
    in_slack_deg : δ within ``grid_max_deg + in_slack_deg`` counts as one the engine can represent
        (its branching moves δ by ±5° steps, and the grid's edge is warned of on its own).
    min_rotation_deg : δ with |δ| at least this is a large rotation.
    warn_nats, warn_nats_per_beacon : a member is flagged when the margin ``S_out − S_in`` is at least
        ``warn_nats`` and at least ``warn_nats_per_beacon`` times the beacons scored.  A compass turned
        60° or more moves a track walked over tens of metres by tens of metres, so against team mates
        placed right nearly every beacon says so: on the synthetic teams of
        benchmarks/bench_compass_rotation.py the rotated members flagged gained 0.40-2.3 nats a beacon
        (22 of 24 at 90-180°; those missed gained 0.05-0.18, their team mates placed wrongly too).  A
        track that drifts gains a little from some rotation: on the real ILC walks
        (benchmarks/bench_locate_ilc.py, seed 1) three members of ordinary phones gained 17-41 nats,
        0.12-0.23 a beacon, and no member of a small offset on the synthetic teams reached 0.2.
    wall_likelihood, sigma_db, outlier : ε_w, σ and ε of the engine's model (:class:`~clips_fusion.joint.JointParams`).
    min_beacons : fewer beacons with a team mate held tight than this: no verdict (walls alone
        say little of a rotation on a floor of right angles).
    max_starts : at most this many start cells (the best by walls, per δ) are scored on the beacons.
    start_nats : and only those within this many nats of the best start by walls.
    """

    step_deg: float = 10.0
    grid_max_deg: float = 30.0
    in_slack_deg: float = 10.0
    min_rotation_deg: float = 60.0
    warn_nats: float = 15.0
    warn_nats_per_beacon: float = 0.35
    wall_likelihood: float = 0.3
    sigma_db: float = 6.0
    outlier: float = 0.05
    min_beacons: int = 20
    max_starts: int = 600
    start_nats: float = 15.0

    def __post_init__(self):
        if not (math.isfinite(self.step_deg) and 1 <= self.step_deg <= 45 and (360 / self.step_deg).is_integer()):
            raise ValueError(f"step_deg = {self.step_deg!r} must divide 360 and lie in [1, 45]")
        if not (0 <= self.grid_max_deg < self.min_rotation_deg <= 180):
            raise ValueError(f"need 0 <= grid_max_deg ({self.grid_max_deg!r}) < min_rotation_deg ({self.min_rotation_deg!r}) <= 180")
        if not (0 < self.wall_likelihood < 1 and 0 < self.outlier < 1 and self.sigma_db > 0):
            raise ValueError("wall_likelihood and outlier must be in (0, 1), sigma_db > 0")
        if int(self.max_starts) != self.max_starts or self.max_starts < 1:
            raise ValueError(f"max_starts = {self.max_starts!r} must be an integer >= 1")

    def flags(self, fit: "RotationFit") -> bool:
        """Whether ``fit``'s margin is evidence enough of a compass rotated beyond the search."""
        return (fit.margin_nats is not None and fit.margin_nats >= self.warn_nats
                and fit.margin_nats >= self.warn_nats_per_beacon * fit.n_beacons)

    @property
    def offsets_deg(self) -> np.ndarray:
        """The δ grid, (−180, 180]."""
        d = np.arange(0.0, 360.0, self.step_deg)
        return np.where(d > 180.0, d - 360.0, d)

    def in_grid(self, delta_deg) -> np.ndarray:
        return np.abs(np.asarray(delta_deg, float)) <= self.grid_max_deg + self.in_slack_deg + 1e-9

    def large(self, delta_deg) -> np.ndarray:
        return np.abs(np.asarray(delta_deg, float)) >= self.min_rotation_deg - 1e-9


@dataclass(frozen=True)
class RotationFit:
    """One member's profile scores: ``score_nats[k]`` = max over start cells at ``offsets_deg[k]``.

    ``best_in_deg`` / ``best_out_deg``: the best δ the engine can represent and the best large
    rotation; ``margin_nats = S_out − S_in`` (> 0: a large rotation fits better); ``n_beacons``
    the beacons with a team mate held tight that were scored (None scores below ``min_beacons``)."""

    member: str
    offsets_deg: np.ndarray
    score_nats: np.ndarray | None
    n_beacons: int
    best_in_deg: float | None = None
    best_out_deg: float | None = None
    margin_nats: float | None = None


def rotate_xy(xy_m: np.ndarray, delta_deg: float) -> np.ndarray:
    """``R(δ) p`` for points (k, 2), x east, y north, δ clockwise (the engine's rotation)."""
    d = math.radians(float(delta_deg))
    c, s = math.cos(d), math.sin(d)
    xy = np.asarray(xy_m, float)
    return np.stack([c * xy[..., 0] + s * xy[..., 1], -s * xy[..., 0] + c * xy[..., 1]], axis=-1)


def _cell_offsets(floorplan, q_xy_m: np.ndarray) -> np.ndarray:
    """(k, 2) integer (row, col) offsets of the cells holding ``centre + q`` from a cell's own, the
    same for every cell centre (the grid is regular)."""
    c0 = floorplan.rc_to_xy(np.array([0, 0]))
    return floorplan.xy_to_rc(c0[None, :] + np.asarray(q_xy_m, float)) - np.array([0, 0])


def _cells_at(floorplan, starts_rc: np.ndarray, offsets_rc: np.ndarray) -> np.ndarray:
    """(S, k) cell index (−1 off the accessible cells) at ``starts_rc[i] + offsets_rc[j]``."""
    pad = int(np.abs(offsets_rc).max(initial=0)) + 1
    grid = np.pad(floorplan.index_grid, pad, constant_values=-1)
    r = starts_rc[:, 0:1] + offsets_rc[None, :, 0] + pad
    c = starts_rc[:, 1:2] + offsets_rc[None, :, 1] + pad
    return grid[r, c]


def rotation_scores(floorplan, pathloss_column: Callable[[int], np.ndarray], events_xy_m: np.ndarray,
                    beacon_xy_m: np.ndarray, beacon_peer_cell: np.ndarray, beacon_loss_db: np.ndarray,
                    params: RotationParams = RotationParams()) -> np.ndarray:
    """The profile score S(δ) (nats) of one member's rigid track at every δ of ``params.offsets_deg``.

    ``events_xy_m`` (E+1, 2): the member's dead-reckoned positions at its displacement events, from
    (0, 0) at the start; ``beacon_xy_m`` (B, 2): its dead-reckoned position at each beacon (same
    frame); ``beacon_peer_cell`` (B,): the cell of the team mate at that beacon; ``beacon_loss_db``
    (B,): the path loss measured.  ``pathloss_column(v)`` -> (N,) path loss from every cell to cell v.
    Returns (K,) ``max_s`` of the walls' and the beacons' log-likelihood (module notes)."""
    pr = params
    ev = np.asarray(events_xy_m, float).reshape(-1, 2)
    bxy = np.asarray(beacon_xy_m, float).reshape(-1, 2)
    peer = np.asarray(beacon_peer_cell, np.int64).reshape(-1)
    loss = np.asarray(beacon_loss_db, float).reshape(-1)
    starts = floorplan.accessible_rc
    # the wall samples: every half cell along each segment, both ends
    seg = np.diff(ev, axis=0)
    n_sub = max(1, int(math.ceil(float(np.hypot(*seg.T).max(initial=0.0)) / (floorplan.cell_m / 2.0))))
    f = np.linspace(0.0, 1.0, n_sub + 1)
    samples = (ev[:-1, None, :] + f[None, :, None] * seg[:, None, :]).reshape(-1, 2)
    log_w = math.log(pr.wall_likelihood)
    log_e = math.log(pr.outlier)
    uniq, pinv = np.unique(peer, return_inverse=True)
    cols = np.stack([np.asarray(pathloss_column(int(v)), np.float32) for v in uniq]) if uniq.size else np.zeros((0, 0), np.float32)
    out = np.full(pr.offsets_deg.size, -np.inf)
    for k, d in enumerate(pr.offsets_deg):
        if len(seg):
            cells = _cells_at(floorplan, starts, _cell_offsets(floorplan, rotate_xy(samples, d)))
            hits = (cells.reshape(len(starts), len(seg), n_sub + 1) < 0).any(axis=2)
            walls = log_w * hits.sum(axis=1)
        else:
            walls = np.zeros(len(starts))
        keep = np.flatnonzero(walls >= walls.max() - pr.start_nats)
        if keep.size > pr.max_starts:
            keep = keep[np.argsort(-walls[keep], kind="stable")[: pr.max_starts]]
        score = walls[keep]
        if len(loss):
            cb = _cells_at(floorplan, starts[keep], _cell_offsets(floorplan, rotate_xy(bxy, d)))  # (S, B)
            L = cols[pinv[None, :], np.maximum(cb, 0)]
            ll = np.log(pr.outlier + (1.0 - pr.outlier) * np.exp(-0.5 * ((loss[None, :] - L) / pr.sigma_db) ** 2))
            ll = np.where(cb >= 0, ll, log_e)
            score = score + ll.sum(axis=1)
        out[k] = float(score.max())
    return out


def fit_member_rotation(member: str, floorplan, pathloss_column, events_xy_m, path_at: Callable[[np.ndarray], np.ndarray],
                        rounds: Sequence, position_at: Callable[[str, np.ndarray], np.ndarray], team: Sequence[str],
                        params: RotationParams = RotationParams()) -> RotationFit:
    """:func:`rotation_scores` of ``member`` against its team mates held at ``position_at(mate, t)``
    (NaN where not held: those beacons are left out) over the beacon ``rounds``
    (``pathloss_db[receiver][sender]``); ``path_at(t)`` its dead-reckoned position (the events' frame)."""
    t_b, peer_xy, loss = [], [], []
    for r in rounds:
        for rx, row in r.pathloss_db.items():
            for tx, m_db in row.items():
                if rx == member and tx != member and tx in team:
                    mate = tx
                elif tx == member and rx != member and rx in team:
                    mate = rx
                else:
                    continue
                if m_db is None or not np.isfinite(m_db):
                    continue
                t_b.append(float(r.t_s))
                peer_xy.append((mate, float(m_db)))
    offsets = params.offsets_deg
    if not t_b:
        return RotationFit(member, offsets, None, 0)
    t_b = np.asarray(t_b)
    mates = np.array([p[0] for p in peer_xy])
    loss = np.array([p[1] for p in peer_xy])
    yb = np.full((len(t_b), 2), np.nan)
    for mate in np.unique(mates):
        sel = mates == mate
        yb[sel] = position_at(str(mate), t_b[sel])
    pc = floorplan.cell_index_at_xy(np.where(np.isfinite(yb), yb, -1e9))
    ok = np.isfinite(yb).all(axis=1) & (pc >= 0)
    if ok.sum() < params.min_beacons:
        return RotationFit(member, offsets, None, int(ok.sum()))
    s = rotation_scores(floorplan, pathloss_column, events_xy_m, path_at(t_b[ok]), pc[ok], loss[ok], params)
    inn, out = params.in_grid(offsets), params.large(offsets)
    ki = int(np.flatnonzero(inn)[np.argmax(s[inn])])
    ko = int(np.flatnonzero(out)[np.argmax(s[out])])
    return RotationFit(member, offsets, s, int(ok.sum()), float(offsets[ki]), float(offsets[ko]), float(s[ko] - s[ki]))


def rotated_displacements(events: Sequence, delta_deg: float) -> list:
    """The displacement events turned by δ (clockwise): ``dx, dy`` and the covariance rotated, the
    heading moved by δ."""
    from dataclasses import replace

    d = math.radians(float(delta_deg))
    R = np.array([[math.cos(d), math.sin(d)], [-math.sin(d), math.cos(d)]])
    out = []
    for e in events:
        dx, dy = R @ np.array([e.dx_m, e.dy_m])
        cov = R @ np.asarray(e.cov_m2, float) @ R.T
        out.append(replace(e, dx_m=float(dx), dy_m=float(dy),
                           cov_m2=((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1]))),
                           heading_deg=float(np.mod(e.heading_deg + float(delta_deg), 360.0))))
    return out


def track_events_xy(events: Sequence) -> np.ndarray:
    """(E+1, 2) positions at a member's displacement events, from (0, 0) (the engine's ``P_a``)."""
    if not len(events):
        return np.zeros((1, 2))
    return np.vstack([[0.0, 0.0], np.cumsum([[e.dx_m, e.dy_m] for e in events], axis=0)])


def compass_rotations(floorplan, pathloss_column, displacements: Mapping[str, Sequence], paths: Mapping[str, object],
                      rounds: Sequence, position_at: Callable[[str, np.ndarray], np.ndarray],
                      params: RotationParams = RotationParams()) -> tuple[dict[str, RotationFit], dict[str, RotationFit]]:
    """The members whose track fits clearly better turned by a large angle (:func:`fit_member_rotation`).

    A member whose compass is rotated is itself placed wrongly, and a team mate scored against it is
    held at wrong positions (a 90° phone's team mate fitted 22 nats better at 120° against it, 27
    worse without it), so the check is greedy: the member of the largest margin at or above
    ``warn_nats`` (and ``warn_nats_per_beacon``, :meth:`RotationParams.flags`) is flagged and left out of
    its team mates' scores, the rest scored again, until no member is flagged; then each flagged member
    is scored once more against the members not flagged and kept only if it is still flagged.  ``paths[m].at(t)`` is the member's
    dead-reckoned position (the frame of its events; a member without a path is held at its events).
    Returns ``(flagged, fits)``: member -> :class:`RotationFit`, the flagged ones and every member's last fit."""
    names = [m for m in displacements if len(displacements[m])]
    ev = {m: track_events_xy(displacements[m]) for m in names}

    def at(m):
        p = paths.get(m)
        if p is not None:
            return p.at
        t = np.r_[float(displacements[m][0].t_s), [float(e.t_s) for e in displacements[m]]]
        return lambda ts: np.stack([np.interp(ts, t, ev[m][:, 0]), np.interp(ts, t, ev[m][:, 1])], axis=-1)

    def fit(m, out):
        team = [n for n in names if n != m and n not in out]
        return fit_member_rotation(m, floorplan, pathloss_column, ev[m], at(m), rounds, position_at, team, params)

    flagged: dict[str, RotationFit] = {}
    fits: dict[str, RotationFit] = {}
    while True:
        fits.update({m: fit(m, flagged) for m in names if m not in flagged})
        open_ = [(f.margin_nats, m) for m, f in fits.items() if m not in flagged and params.flags(f)]
        if not open_:
            break
        flagged[max(open_)[1]] = fits[max(open_)[1]]
    for m in list(flagged):
        f = fit(m, flagged)
        fits[m] = f
        if not params.flags(f):
            del flagged[m]
        else:
            flagged[m] = f
    return flagged, fits
