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

Soft sharing (Bayes engine, ``rss_likelihood="gaussian"``)
    The binary objective ``|m − L| ≤ α`` throws away how well a point explains a measurement, so on
    an open floor a round prunes little.  The soft form scores every point v of receiver A by the
    likelihood of the path loss it measured from peer B, marginalised over where B may be:

        λ_B(v) = ε + (1 − ε) Σ_u q_B(u) exp(−(m(B, A) − L(u, v))² / (2 σ²))                  (S)

    with ``q_B`` B's belief (a converged member's is concentrated: a mobile anchor with a
    tolerance; an unconverged member's is its soft feasible set; a member nobody knows anything
    about is uniform), σ the RSS noise ``sigma_db`` and ε the outlier floor.  Rounds multiply
    into the receiver's grid belief, so evidence accumulates as the members move.
    :func:`belief_points` reduces a belief to at most ``k`` weighted cells (the exact top cells
    when they hold the mass, else a deterministic systematic resample) so a round costs
    ``k x N`` per heard peer.

Symbols: ``L`` the (N, N) path-loss map (ndarray or :class:`clips_fusion.rssmap.RssMap`), ``α`` the
slack ``alpha_db``, ``m`` measured path losses in dB, cells are cell indices of the floor plan.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

__all__ = [
    "anchor_cell",
    "belief_points",
    "soft_rss_likelihood",
    "soft_rss_likelihood_reference",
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


def belief_points(weights, k: int = 64, mass: float = 0.999) -> tuple[np.ndarray, np.ndarray]:
    """A belief over the cells reduced to at most ``k`` weighted cells ``(cells, q)``, ``Σ q = 1``.

    When the heaviest cells holding ``mass`` of the belief are at most ``k``, they are returned with
    their renormalised weights (exact for a concentrated belief); otherwise a systematic resample
    of ``k`` points (offsets ``(i + 0.5) / k`` on the cumulative weights, deterministic) is merged
    into unique cells with weight = share of the points.  A uniform belief gives ``k`` evenly
    spaced cells.
    """
    w = np.asarray(weights, dtype=float).ravel()
    if not (isinstance(k, (int, np.integer)) and k >= 1):
        raise ValueError(f"k = {k!r} must be an integer >= 1")
    if not (0.0 < mass <= 1.0):
        raise ValueError(f"mass = {mass!r} must be in (0, 1]")
    total = w.sum()
    if not (np.isfinite(total) and total > 0 and (w >= 0).all()):
        raise ValueError("weights must be finite, >= 0 and not all 0")
    w = w / total
    order = np.lexsort((np.arange(w.size), -w))
    cum = np.cumsum(w[order])
    n_top = int(np.searchsorted(cum, mass - 1e-12)) + 1
    if n_top <= k:
        cells = order[:n_top]
        cells = cells[w[cells] > 0]
        q = w[cells] / w[cells].sum()
        srt = np.argsort(cells)
        return cells[srt].astype(np.int64), q[srt]
    c = np.cumsum(w)
    picks = np.searchsorted(c, (np.arange(k) + 0.5) / k * c[-1])
    picks = np.minimum(picks, w.size - 1)
    cells, counts = np.unique(picks, return_counts=True)
    return cells.astype(np.int64), counts / counts.sum()


def _rows(pathloss, cells):
    """(len(cells), N) rows ``L[u, :]`` of an ndarray or an RssMap (float64)."""
    if hasattr(pathloss, "row"):
        return np.stack([pathloss.row(int(u)) for u in cells]) if len(cells) else np.zeros((0, int(pathloss.n)))
    return np.asarray(pathloss, dtype=float)[np.asarray(cells, dtype=np.int64)]


def soft_rss_likelihood(pathloss, measured_db: float, peer_cells, peer_q, sigma_db: float,
                        outlier: float = 0.05, *, rows=None) -> np.ndarray:
    """Eq. (S): the likelihood of every point v of the receiver given one measured path loss.

    Parameters
    ----------
    pathloss : (N, N) ndarray or RssMap
        ``L[u, v]``, dB.
    measured_db : float
        ``m(B, A)``, dB.
    peer_cells, peer_q : array_like
        The sender's belief as weighted cells (:func:`belief_points`), ``Σ q = 1``.
    sigma_db : float
        σ of the RSS noise (measurement plus map error), dB, > 0.
    outlier : float
        ε in [0, 1): the floor for a beacon the model cannot explain (multipath, a body in the way).
    rows : (len(peer_cells), N) ndarray, optional
        ``L[peer_cells, :]`` if already at hand.

    Returns
    -------
    (N,) ndarray in [ε, 1]
    """
    if not (np.isfinite(sigma_db) and sigma_db > 0):
        raise ValueError(f"sigma_db = {sigma_db!r} must be a positive number of dB")
    if not (0.0 <= outlier < 1.0):
        raise ValueError(f"outlier = {outlier!r} must be in [0, 1)")
    if not np.isfinite(measured_db):
        raise ValueError(f"measured_db = {measured_db!r} must be finite")
    cells = np.asarray(peer_cells, dtype=np.int64).ravel()
    q = np.asarray(peer_q, dtype=float).ravel()
    if cells.shape != q.shape or cells.size == 0:
        raise ValueError("peer_cells and peer_q must be non-empty and of the same length")
    R = _rows(pathloss, cells) if rows is None else np.asarray(rows, dtype=float)
    z = (measured_db - R) / sigma_db
    like = q @ np.exp(-0.5 * z * z)
    return outlier + (1.0 - outlier) * like


def soft_rss_likelihood_reference(pathloss, measured_db, peer_cells, peer_q, sigma_db, outlier=0.05) -> np.ndarray:
    """Plain loop version of :func:`soft_rss_likelihood`, for tests."""
    f, n = _lookup(pathloss)
    out = np.zeros(n)
    for v in range(n):
        s = 0.0
        for u, qu in zip(np.asarray(peer_cells).ravel(), np.asarray(peer_q).ravel()):
            s += qu * float(np.exp(-0.5 * ((measured_db - float(f(int(u), v))) / sigma_db) ** 2))
        out[v] = outlier + (1.0 - outlier) * s
    return out
