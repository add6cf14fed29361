"""Sharing between team members: location sharing (Fig. 1f, V-C.4) and feasible-set sharing (VI-A).

Location sharing
    "Once one user locates himself/herself correctly, he/she can broadcast his/her position to
    other team members so that they may eliminate their invalid coordinates faster."  A converged
    member i becomes a *mobile anchor*: in the matching of a receiver j, peer i may only sit at its
    broadcast point ``u_i``, i.e. ``peer_candidates[i] = [u_i]`` in
    :func:`clips_fusion.matching.feasible_points`.  Fig. 18: the FCR drops from 51 % to 13 % with one
    anchor and to 2.3 % with two.

Feasible-set sharing (the paper's future work, Section VI-A)
    "If node A receives the feasible coordinate of another node B, node A can further eliminate the
    infeasible coordinates."  With ``F_B`` node B's candidate set and ``m(B, A)`` the path loss A
    measured from B's beacon, a candidate v of A survives iff

        ∃ u ∈ F_B, u ≠ v :  |m(B, A) − L(u, v)| ≤ α                                     (VI-A)

    (L[u, v]: path loss from B's point u to A's point v, as in Algorithm 1).  Inside one beacon
    round the same constraint enters the matching jointly: ``peer_candidates[B] = F_B``.

Symbols: ``L`` the (N, N) path-loss map (ndarray or :class:`clips_fusion.rssmap.RssMap`), ``α`` the
slack ``alpha_db``, ``m`` measured path losses in dB, cells are cell indices of the floor plan.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

__all__ = [
    "anchor_cell",
    "dilate_cells",
    "peer_constraints",
    "prune_with_peer_set",
    "prune_with_peer_set_reference",
]


def anchor_cell(cell_xy_m: np.ndarray, candidates, centre_xy_m) -> int:
    """The cell a converged member broadcasts: its candidate cell nearest its cluster centre.

    Parameters
    ----------
    cell_xy_m : (N, 2) ndarray
        Cell centres (``FloorPlan.cell_xy_m``).
    candidates : array_like of int
        The member's candidate cells (non-empty).
    centre_xy_m : (2,) array_like
        Its cluster centre, m.
    """
    cand = np.asarray(candidates, dtype=np.int64).ravel()
    if cand.size == 0:
        raise ValueError("candidates is empty: a member with no candidate cannot be an anchor")
    d2 = ((np.asarray(cell_xy_m)[cand] - np.asarray(centre_xy_m, float)) ** 2).sum(axis=1)
    return int(cand[np.argmin(d2)])


def dilate_cells(floorplan, cells, radius_cells: int) -> np.ndarray:
    """``cells`` plus every accessible cell within ``radius_cells`` (Chebyshev distance on the grid):
    a shared position or set widened by the dead-reckoning quantisation (sorted cell indices)."""
    cells = np.unique(np.asarray(cells, dtype=np.int64).ravel())
    if radius_cells <= 0 or cells.size == 0:
        return cells
    from scipy import ndimage

    g = np.zeros(floorplan.shape, bool)
    rc = floorplan.accessible_rc[cells]
    g[rc[:, 0], rc[:, 1]] = True
    g = ndimage.binary_dilation(g, structure=np.ones((3, 3), bool), iterations=int(radius_cells))
    idx = floorplan.index_grid[g]
    return np.sort(idx[idx >= 0])


def peer_constraints(
    peers: Sequence[str],
    anchors: Mapping[str, int] | None = None,
    shared_sets: Mapping[str, np.ndarray] | None = None,
) -> list[np.ndarray | None] | None:
    """``peer_candidates`` for :func:`~clips_fusion.matching.feasible_points`, in the order of ``peers``.

    A peer in ``anchors`` (location sharing) gets its one broadcast cell; otherwise a peer in
    ``shared_sets`` (feasible-set sharing) gets its set; otherwise None (anywhere).  Returns None
    when no peer is constrained, so the matching can take its unconstrained path.
    """
    anchors = anchors or {}
    shared_sets = shared_sets or {}
    out: list[np.ndarray | None] = []
    for p in peers:
        if p in anchors:
            out.append(np.array([int(anchors[p])], dtype=np.int64))
        elif p in shared_sets and shared_sets[p] is not None:
            out.append(np.unique(np.asarray(shared_sets[p], dtype=np.int64)))
        else:
            out.append(None)
    return out if any(c is not None for c in out) else None


def _lookup(pathloss):
    """``f(u, v) -> L[u, v]`` broadcast over index arrays, for an ndarray or an RssMap."""
    if hasattr(pathloss, "pathloss_db"):
        return pathloss.pathloss_db, int(pathloss.n)
    L = np.asarray(pathloss)
    if L.ndim != 2 or L.shape[0] != L.shape[1]:
        raise ValueError(f"pathloss must be an (N, N) array or an RssMap, got shape {L.shape}")
    return (lambda u, v: L[u, v]), L.shape[0]


def _check(cells, n, name):
    c = np.unique(np.asarray(cells, dtype=np.int64).ravel())
    if c.size and (c[0] < 0 or c[-1] >= n):
        raise ValueError(f"{name} holds cell index {c[0] if c[0] < 0 else c[-1]}; allowed: 0..{n - 1}")
    return c


def prune_with_peer_set(pathloss, candidates, peer_set, measured_db: float, alpha_db: float,
                        *, chunk_elems: int = 4_000_000) -> np.ndarray:
    """Keep the candidates v of node A that some point u ≠ v of node B's set explains (Eq. VI-A).

    Parameters
    ----------
    pathloss : (N, N) ndarray or RssMap
        ``L[u, v]``, dB.
    candidates : array_like of int
        Node A's candidate cells.
    peer_set : array_like of int
        Node B's candidate / feasible cells ``F_B``.
    measured_db : float
        ``m(B, A)``: path loss A measured from B's beacon, dB.
    alpha_db : float
        Slack α, dB (inclusive).
    chunk_elems : int
        Work in blocks of at most this many (u, v) pairs (memory bound).

    Returns
    -------
    ndarray of int
        The surviving candidates of A, sorted.  Vectorised: ``|F_B| x |candidates|`` lookups.
    """
    f, n = _lookup(pathloss)
    if not (np.isfinite(alpha_db) and alpha_db >= 0):
        raise ValueError(f"alpha_db = {alpha_db!r} must be a finite number >= 0")
    if not np.isfinite(measured_db):
        raise ValueError(f"measured_db = {measured_db!r} must be finite")
    V = _check(candidates, n, "candidates")
    U = _check(peer_set, n, "peer_set")
    keep = np.zeros(V.size, bool)
    if U.size == 0 or V.size == 0:
        return V[keep]
    step = max(1, chunk_elems // max(U.size, 1))
    for v0 in range(0, V.size, step):
        vv = V[v0 : v0 + step]
        block = np.asarray(f(U[:, None], vv[None, :]), dtype=float)  # (|U|, c): L[u, v]
        ok = (np.abs(measured_db - block) <= alpha_db) & (U[:, None] != vv[None, :])
        keep[v0 : v0 + step] = ok.any(axis=0)
    return V[keep]


def prune_with_peer_set_reference(pathloss, candidates, peer_set, measured_db: float, alpha_db: float) -> np.ndarray:
    """Plain double loop version of :func:`prune_with_peer_set`, for tests."""
    f, n = _lookup(pathloss)
    out = []
    for v in _check(candidates, n, "candidates"):
        for u in _check(peer_set, n, "peer_set"):
            if u != v and abs(measured_db - float(f(u, v))) <= alpha_db:
                out.append(int(v))
                break
    return np.asarray(out, dtype=np.int64)
