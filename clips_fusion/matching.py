"""Feasible coordinates of one node (Section IV-B, Algorithm 1, objective (3)).

Glossary (the paper's symbols)
------------------------------
j            the node being positioned; ``v`` a candidate point for j
M_j          the peers i whose beacons j heard (K = |M_j| of them; j itself is not counted)
m(i, j)      measured path loss from peer i to j, dB (``measured_db[i]``)
L(u, v)      simulated path loss from point u to point v, dB (:class:`clips_fusion.rssmap.RssMap`)
alpha        slack: m and L match when ``|m(i, j) - L(u, v)| <= alpha`` (inclusive)
z            the match indicator of (3)
c            cell capacity: at most c team members in one cell, j included (``cell_capacity``)

For a point v, peer i may sit at any point u with ``z(m(i, j), L(u, v)) = 1``; every point holds
at most c members and j already holds one slot of v.  With c = 1 (the default) this is the paper
exactly: u != v and the peers sit at distinct points (objective (3): an injective p).  With c >= 2
a peer may share j's cell, and is then compared with the map's diagonal ``L(v, v)`` (the model
clamps d >= 1 m: ``RssMap.diag_db``; a non-finite diagonal never matches, so then nobody shares
j's cell).  The matched count of v is the size of a maximum bipartite b-matching between peers and
points (point u has c slots, point v has c - 1); the *feasible points* are the v that reach the
largest count.

Fast exact algorithm
--------------------
Everything below runs on *slots*: point u is expanded into c consecutive copies (v into c, the
last of which is taken by j).  A b-matching (at most b peers on a point of capacity b) and a
matching on the copies map onto each other with the same size (give the peers on a point
distinct copies; merge the copies back), so the b-matching is a plain bipartite matching.  In
column v of the map sorted by value, the points a peer may take form one contiguous interval
(the values within [m - alpha, m + alpha]); the copies of a point are adjacent, so an interval of
points is an interval of slots.  The RssMap's sorted rows leave out the diagonal; for c >= 2 it is
put back at its sorted position ``dpos[v]`` (the number of entries of row v below L(v, v)), the
column stays sorted, so a peer's interval is still contiguous and its ends move by
``[L(v, v) < t]`` (a NaN diagonal goes last and is inside no interval).  Then:

1. binary search (:func:`clips_fusion.rssmap.first_at_or_above`) gives every peer's interval in
   every column at once: O(N K log N);
2. Hall short-cut on slots.  Let K be the number of peers still to place and P one of them
   with at least K free slots among its candidates.  A maximum matching of the other K - 1
   peers uses at most K - 1 slots, so one of P's slots is left and P can be added: the maximum
   for all K is the maximum for the others plus one (it cannot be more).  Removing P leaves
   K - 1 peers, for which every other such peer still has >= K > K - 1 free slots, so by
   induction all of them ("big") count 1 each and only the peers with 1..K-1 free slots
   ("small") need a matching -- and a single small peer is matched by any of its slots.  The
   test is on free slots, not points: a peer with ceil(K / c) candidate points with no slot
   taken qualifies, while a count of points would be wrong once anchors or j hold slots;
3. matching intervals to slots is solved exactly by the greedy pass by right endpoint (Glover's
   rule for convex bipartite graphs): take the intervals in order of right end and give each the
   leftmost free slot in it -- on points: the leftmost point with a slot left, each point taking
   up to c intervals, j's own point c - 1.  Vectorised over all v at once, one step per small peer.

Known positions (mobile anchors, location sharing) are handled exactly: an anchor a at u_a
matches at v when ``z(m(a, j), L(u_a, v)) = 1`` (and ``u_a != v`` when c = 1).  There is always a
maximum matching in which the anchors matching at u_a fill min(#those anchors, slots of u_a)
slots of u_a: an unmatched one takes a free slot of u_a (contradicting maximality) or replaces a
non-anchor there (same size); anchors have no other edge.  So those slots are counted and taken
away from the others, and the point keeps its other slots (an anchor at j's own point leaves
c - 2).  Peers restricted to a larger set (feasible-set sharing) break the interval structure;
the v where such a peer has fewer than K free slots get an exact matching of their small peers:
all those small graphs form one block-diagonal bipartite graph on slots, matched by one
Hopcroft-Karp call (scipy.sparse.csgraph.maximum_bipartite_matching).

With c = 1 there is no diagonal and no extra slot: the computation is the paper's, unchanged.

:func:`feasible_points_reference` is the plain Algorithm 1 (edge set E on c copies of every point,
c - 1 of v, maximum bipartite matching per v) that the tests check the fast version against.
"""

from __future__ import annotations

import math
import numbers
import struct
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching

from .rssmap import RssMap, bucket_range, refine_first_at_or_above

_BIG = np.int64(1) << 40  # sentinel slot position: never a real slot


@dataclass(frozen=True, eq=False)
class Feasible:
    """Result of positioning one node.

    Attributes
    ----------
    points : (P,) int64
        Sorted cell indices v reaching the largest matched count (all N when nothing matches).
    matched : int
        That largest count: peers matched (at most ``cell_capacity`` members a point, j
        counted at its own point), node j not counted.
    counts : (N,) int16
        The matched count of every point v (for soft scores).
    n_peers : int
        K = |M_j|, the number of peers heard.
    """

    points: np.ndarray
    matched: int
    counts: np.ndarray
    n_peers: int


# --------------------------------------------------------------------------------------------
# validation and the exact match predicate
# --------------------------------------------------------------------------------------------
def _check_capacity(cell_capacity) -> int:
    """c: an integer >= 1 (bools and floats refused, numpy integers accepted)."""
    integral = isinstance(cell_capacity, numbers.Integral) and not isinstance(cell_capacity, (bool, np.bool_))
    if not integral or cell_capacity < 1:
        raise ValueError(
            f"cell_capacity = {cell_capacity!r} must be an integer >= 1 (members per cell, the receiver "
            "included; 1 = the paper's distinct points)"
        )
    return int(cell_capacity)


def _check_inputs(n: int, measured_db, alpha_db, peer_candidates):
    m = np.asarray(measured_db, dtype=np.float64)
    if m.ndim != 1:
        raise ValueError(f"measured_db must be a 1-D array of path losses (dB), got shape {m.shape}")
    if not np.isfinite(m).all():
        raise ValueError("measured_db must be finite (dB); drop the peers not heard instead of passing NaN")
    a = float(alpha_db)
    if not (math.isfinite(a) and a >= 0):
        raise ValueError(f"alpha_db = {alpha_db!r} must be a finite number of dB >= 0")
    if peer_candidates is None:
        cands = [None] * len(m)
    else:
        cands = list(peer_candidates)
        if len(cands) != len(m):
            raise ValueError(
                f"peer_candidates has {len(cands)} entries but measured_db has {len(m)}: one entry (None or an index array) per peer"
            )
        for i, c in enumerate(cands):
            if c is None:
                continue
            c = np.unique(np.asarray(c).ravel())
            if c.size and (c.dtype.kind not in "iu" or c.min() < 0 or c.max() >= n):
                raise ValueError(f"peer_candidates[{i}] must hold integer point indices in 0..{n - 1}")
            cands[i] = c.astype(np.int64)
    return m, a, cands


def _within(m: float, alpha: float, x) -> np.ndarray:
    """z(m, x): ``|m - x| <= alpha`` evaluated in float64 -- the one predicate both versions use."""
    return np.abs(m - np.asarray(x, dtype=np.float64)) <= alpha


def _f2i(x: float) -> int:
    """Order-preserving map of a float64 to an integer (adjacent floats -> adjacent integers)."""
    i = struct.unpack("<q", struct.pack("<d", x))[0]
    return i if i >= 0 else -(i & 0x7FFFFFFFFFFFFFFF)


def _i2f(i: int) -> float:
    if i < 0:
        i = (-i) | -0x8000000000000000
    return struct.unpack("<d", struct.pack("<q", i))[0]


def _edge(m: float, alpha: float, start: float, outward: float) -> float:
    """The last float from m towards ``outward`` that still satisfies z(m, x) (exact)."""

    def ok(x):
        return abs(m - x) <= alpha

    x = start
    step_out = 1 if outward > m else -1
    for _ in range(4):  # the usual case: m -/+ alpha is within an ulp or two of the edge
        if ok(x):
            y = _i2f(_f2i(x) + step_out)
            if not ok(y):
                return x
            x = y
        else:
            x = _i2f(_f2i(x) - step_out)
            if ok(x):
                return x
    # general case: bisect between m (inside) and a point surely outside, in float order
    inside, outside = _f2i(m), _f2i(outward)
    while abs(outside - inside) > 1:
        mid = (inside + outside) // 2
        if ok(_i2f(mid)):
            inside = mid
        else:
            outside = mid
    return _i2f(inside)


def _bounds(m: float, alpha: float) -> tuple[float, float]:
    """(t_lo, t_up): float64 x satisfies z(m, x) exactly when t_lo <= x < t_up."""
    m, alpha = float(m), float(alpha)
    far = 2.0 * alpha + 1.0 + abs(m)
    lo = _edge(m, alpha, m - alpha, m - far)
    hi = _edge(m, alpha, m + alpha, m + far)
    return lo, _i2f(_f2i(hi) + 1)


# --------------------------------------------------------------------------------------------
# the fast exact version
# --------------------------------------------------------------------------------------------
def _greedy_intervals(lo: np.ndarray, hi: np.ndarray, blocked: np.ndarray) -> np.ndarray:
    """Maximum matching of intervals [lo, hi) to free integer slots, for many rows at once.

    lo, hi : (R, S) int64, an empty interval (lo >= hi) is skipped.  blocked : (R, A) int64 slots
    already taken (or the sentinel ``_BIG``).  Intervals are taken by increasing right end; each
    gets the leftmost free slot in it.  Returns (R,) matched counts.
    """
    r, s = lo.shape
    big = _BIG
    order = np.argsort(np.where(lo < hi, hi, big), axis=1, kind="stable")
    lo = np.take_along_axis(lo, order, axis=1)
    hi = np.take_along_axis(hi, order, axis=1)
    width = blocked.shape[1] + s
    used = np.empty((r, width), dtype=np.int64)
    used[:, : blocked.shape[1]] = blocked
    used[:, blocked.shape[1] :] = big
    used += np.where(used >= big, np.arange(width, dtype=np.int64), 0)  # distinct sentinels
    used.sort(axis=1)
    col = np.arange(width, dtype=np.int64)
    got = np.zeros(r, dtype=np.int64)
    rows = np.arange(r)
    for t in range(s):
        l, h = lo[:, t], hi[:, t]
        act = l < h
        if not act.any():
            break
        # leftmost free slot >= l: l plus the length of the run of used slots l, l+1, ...
        a = (used < l[:, None]).sum(axis=1)
        key = used - col
        run = ((col >= a[:, None]) & (key == (l - a)[:, None])).sum(axis=1)
        p = l + run
        ok = act & (p < h)
        got += ok
        if ok.any():
            used[rows[ok], width - 1] = p[ok]  # the last slot is always a sentinel
            used[ok] = np.sort(used[ok], axis=1)
    return got


class _Slots:
    """Slot coordinates of every column v: position ``x`` in column v's sorted order -> slots
    ``x c .. x c + c - 1``.

    c = 1: the RssMap's own positions (the diagonal is not a point).  c >= 2: the diagonal is
    inserted at ``dpos[v]`` (the number of entries of row v below L(v, v); a NaN diagonal goes
    last and matches nothing), the entries at or after it move one on.
    """

    def __init__(self, rmap: RssMap, c: int):
        self.c = c
        self.shared = c >= 2
        n = rmap.n
        self.v_all = np.arange(n)
        width = rmap.sorted_db.shape[1]
        self.width = (width + 1) * c if self.shared else width  # number of slot positions
        self.rank = rmap.rank
        if self.shared:
            diag = rmap.diag_db.astype(np.float64)
            edges, cum = rmap.bucket_edges, rmap.bucket_cum
            nb = len(edges) - 1
            b = np.searchsorted(edges, diag, side="right") - 1  # NaN sorts past the last edge
            bc = np.clip(b, 0, nb - 1)
            lo = cum[bc, self.v_all].astype(np.int64)
            hi = cum[bc + 1, self.v_all].astype(np.int64)
            lo[b < 0] = hi[b < 0] = 0
            lo[b >= nb] = hi[b >= nb] = width
            self.diag = diag
            self.dpos = refine_first_at_or_above(rmap, self.v_all, np.where(np.isnan(diag), np.inf, diag), lo, hi)

    def point_pos(self, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Position of point u in the (extended) sorted order of column v (broadcast)."""
        rk = self.rank[v, u].astype(np.int64)
        if not self.shared:
            return rk
        dp = self.dpos[v]
        return np.where(u == v, dp, rk + (rk >= dp))


def _batched_matching(rows, is_small, lo, hi, set_pos, blocked, slots: _Slots, n_free) -> np.ndarray:
    """Exact maximum matchings of the small peers of many points v at once.

    The graphs of all rows form one block-diagonal bipartite graph (peer (v, c) -> slot (v, s));
    one Hopcroft-Karp call (scipy) matches them all, and the matched peers are counted per row.
    """
    k_free = is_small.shape[1]
    c, width = slots.c, slots.width
    peer_ids, point_keys = [], []

    def drop_blocked(rr, pos, *others):
        if not blocked.shape[1]:
            return (rr, pos) + others
        keep = ~(blocked[rows[rr]] == pos[:, None]).any(axis=1)
        return (rr[keep], pos[keep]) + tuple(o[keep] for o in others)

    if n_free:
        sm = is_small[rows, :n_free]
        rv, cv = np.nonzero(sm)
        l = lo[rows[rv], cv]
        length = hi[rows[rv], cv] - l
        rep = np.repeat(np.arange(rv.size), length)
        offs = np.arange(rep.size) - np.repeat(np.cumsum(length) - length, length)
        pos = l[rep] + offs
        rr = rv[rep]
        rr, pos, rep = drop_blocked(rr, pos, rep)
        peer_ids.append(rr * k_free + cv[rep])
        point_keys.append(rr * (width + 1) + pos)
    for s, (a, ok) in enumerate(set_pos):
        small_c = is_small[rows, n_free + s]
        rv, kv = np.nonzero(ok[rows] & small_c[:, None])
        pos = slots.point_pos(rows[rv], a[kv])
        if c > 1:  # every slot of the point; anchors' and j's slots dropped
            pos = (pos[:, None] * c + np.arange(c)).ravel()
            rv = np.repeat(rv, c)
            rv, pos = drop_blocked(rv, pos)
        peer_ids.append(rv * k_free + n_free + s)
        point_keys.append(rv * (width + 1) + pos)
    peers = np.concatenate(peer_ids)
    keys = np.concatenate(point_keys)
    out = np.zeros(rows.size, dtype=np.int64)
    if peers.size == 0:
        return out
    uniq, cols = np.unique(keys, return_inverse=True)
    order = np.argsort(peers, kind="stable")
    peers, cols = peers[order], cols[order]
    n_peer_ids = rows.size * k_free
    indptr = np.concatenate([[0], np.cumsum(np.bincount(peers, minlength=n_peer_ids))])
    g = csr_matrix((np.ones(peers.size, dtype=np.int8), cols, indptr), shape=(n_peer_ids, uniq.size))
    match = maximum_bipartite_matching(g, perm_type="column")
    matched_peer = np.flatnonzero(match >= 0)
    np.add.at(out, matched_peer // k_free, 1)
    return out


def feasible_points(
    pathloss,
    measured_db,
    alpha_db: float,
    peer_candidates: Sequence[np.ndarray | None] | None = None,
    *,
    cell_capacity: int = 1,
) -> Feasible:
    """Feasible points of node j: the v maximising objective (3) (Algorithm 1, exact and fast).

    Parameters
    ----------
    pathloss : RssMap or (N, N) array_like
        L[u, v] in dB.  A plain matrix is indexed on every call; build an
        :class:`~clips_fusion.rssmap.RssMap` once (``RssMap.from_matrix(L)``) for repeated queries.
    measured_db : (K,) array_like
        m(i, j) for the K peers node j heard, dB.
    alpha_db : float
        Slack alpha >= 0; the match is inclusive, ``|m - L| <= alpha``.
    peer_candidates : sequence of K entries, optional
        None (the peer may be anywhere) or an int array of the points allowed for that peer: one
        point for a mobile anchor (location sharing), a set for feasible-set sharing.
    cell_capacity : int, keyword-only
        c >= 1: at most c team members in one cell, j counted at its own point v (which leaves
        c - 1 slots there).  1 (default) is the paper's objective (3): peers at distinct points
        u != v.  With c >= 2 a peer may share j's cell and is matched against the diagonal
        ``L(v, v)``.  Values above K + 1 are the same as K + 1 (no constraint).

    Returns
    -------
    Feasible
        ``points`` (sorted v with the largest matched count), ``matched`` (that count, j not
        counted), ``counts`` (per-v matched counts), ``n_peers``.

    Notes
    -----
    Exact: the result equals :func:`feasible_points_reference` (see the module docstring for the
    slot expansion, the Hall short-cut on slots and the anchors' exchange argument).  Cost per
    query on an RssMap is O(K N) bucket look-ups, binary search only where a bucket does not
    settle Hall's test, plus O(K^2 N') for the greedy on the N' points where two or more peers
    have fewer than K free slots (against the paper's O(K N^2)).
    """
    rmap = pathloss if isinstance(pathloss, RssMap) else RssMap.from_matrix(pathloss)
    n = rmap.n
    m, alpha, cands = _check_inputs(n, measured_db, alpha_db, peer_candidates)
    k_all = len(m)
    c = min(_check_capacity(cell_capacity), k_all + 1)  # K peers never need more than K slots a point
    counts = np.zeros(n, dtype=np.int64)
    if k_all == 0:
        return _result(counts, k_all)
    if n < 2:  # one point: the peers can only share j's cell
        if c >= 2:
            d = float(rmap.diag_db[0])
            fits = [bool(_within(m[i], alpha, d)) and (cand is None or 0 in cand) for i, cand in enumerate(cands)]
            counts[0] = min(c - 1, sum(fits))
        return _result(counts, k_all)
    slots = _Slots(rmap, c)
    v_all = slots.v_all
    big = _BIG

    anchors = [i for i, a in enumerate(cands) if a is not None and len(a) == 1]
    sets = [i for i, a in enumerate(cands) if a is not None and len(a) != 1]
    free = [i for i, a in enumerate(cands) if a is None]

    # ---- anchors: a fixed point each; at every v the anchors at u fill min(#, slots of u) slots
    blocked = np.empty((n, 0), dtype=np.int64)  # slots taken by anchors (and j), sentinel _BIG
    points_a = np.empty(0, dtype=np.int64)
    n_take = np.empty((n, 0), dtype=np.int64)
    if anchors:
        ua = np.array([cands[i][0] for i in anchors], dtype=np.int64)
        points_a = np.unique(ua)
        n_take = np.zeros((n, len(points_a)), dtype=np.int64)
        for i, u in zip(anchors, ua):
            p = int(np.searchsorted(points_a, u))
            hit = _within(m[i], alpha, rmap.row(u))  # z(m(a, j), L(u_a, v)); L(v, v) at v = u_a
            if c == 1:
                hit &= v_all != u
            n_take[:, p] += hit
        own = points_a[None, :] == v_all[:, None]  # the anchor point is j's own point v
        n_take = np.minimum(n_take, c - own)
        counts += n_take.sum(axis=1)
        pos = slots.point_pos(v_all[:, None], points_a[None, :])  # (n, P)
        sl = pos[:, :, None] * c + np.arange(c)
        blocked = np.where(np.arange(c) < n_take[:, :, None], sl, big).reshape(n, -1)
        blocked.sort(axis=1)
        blocked = blocked[:, : int((blocked < big).sum(axis=1).max())]
    if slots.shared:  # j's own slot: the last copy of v (anchors at v fill from the first)
        blocked = np.concatenate([blocked, (slots.dpos * c + (c - 1))[:, None]], axis=1)

    k_free = len(free) + len(sets)  # peers that still need a slot
    if k_free == 0:
        return _result(counts, k_all)

    # ---- unrestricted peers: one interval of slots per column
    n_blocked = (blocked < big).sum(axis=1)
    lo = hi = np.zeros((n, len(free)), dtype=np.int64)
    cnt_free = np.empty((n, 0), dtype=np.int64)
    if free:
        bounds = np.array([_bounds(m[i], alpha) for i in free])  # (F, 2): t_lo, t_up
        l0, l1 = bucket_range(rmap, bounds[:, 0])  # (F, N) brackets of the interval starts
        h0, h1 = bucket_range(rmap, bounds[:, 1])  # ... and of the interval ends
        # Hall: a peer with >= k_free free slots is always matched; decide that from the
        # brackets alone where possible (points >= h0 - l1, points <= h1 - l0 (+ j's point))
        sure_big = c * (h0 - l1) - n_blocked[None, :] >= k_free
        sure_zero = h1 <= l0
        if slots.shared:
            d_lo = slots.diag[None, :] < bounds[:, :1]  # L(v, v) before the interval: shift by one
            d_hi = slots.diag[None, :] < bounds[:, 1:]
            sure_zero &= ~(d_hi & ~d_lo)  # ... unless L(v, v) itself is within
        fi, vi = np.nonzero(~sure_big & ~sure_zero)
        lo_e = refine_first_at_or_above(rmap, vi, bounds[fi, 0], l0[fi, vi], l1[fi, vi])
        hi_e = refine_first_at_or_above(rmap, vi, bounds[fi, 1], h0[fi, vi], h1[fi, vi])
        if slots.shared:
            lo_e = (lo_e + d_lo[fi, vi]) * c
            hi_e = (hi_e + d_hi[fi, vi]) * c
        c_e = hi_e - lo_e
        if blocked.shape[1]:
            bl = blocked[vi]
            c_e = c_e - ((bl >= lo_e[:, None]) & (bl < hi_e[:, None])).sum(axis=1)
        cnt_free = np.where(sure_big.T, k_free, 0).astype(np.int64)
        cnt_free[vi, fi] = c_e
        lo = np.zeros((n, len(free)), dtype=np.int64)
        hi = np.zeros((n, len(free)), dtype=np.int64)
        lo[vi, fi] = lo_e
        hi[vi, fi] = hi_e
    # ---- restricted peers: explicit candidate points
    set_pos = []  # per restricted peer: (allowed points a, (n, |a|) mask: a point with a free slot at v)
    cnt_set = np.empty((n, 0), dtype=np.int64)
    if sets:
        cols = []
        for i in sets:
            a = cands[i]
            if a.size == 0:
                set_pos.append((a, np.zeros((n, 0), dtype=bool)))
                cols.append(np.zeros(n, dtype=np.int64))
                continue
            vals = np.stack([rmap.row(u) for u in a], axis=1)  # (n, |A|): L[a, v]
            own = a[None, :] == v_all[:, None]
            n_slots = c - own.astype(np.int64)  # slots of each allowed point ...
            if points_a.size:
                k = np.minimum(np.searchsorted(points_a, a), points_a.size - 1)
                at = points_a[k] == a
                n_slots[:, at] -= n_take[:, k[at]]  # ... less those the anchors took ...
            n_slots = np.where(_within(m[i], alpha, vals), n_slots, 0)  # ... where the peer matches
            set_pos.append((a, n_slots > 0))
            cols.append(n_slots.sum(axis=1))
        cnt_set = np.stack(cols, axis=1)

    cnt = np.concatenate([cnt_free, cnt_set], axis=1)  # (n, k_free) free slots
    is_big = cnt >= k_free
    is_small = (cnt > 0) & ~is_big
    counts += is_big.sum(axis=1)
    n_small = is_small.sum(axis=1)
    counts += n_small == 1  # one small peer with a free slot: always matched
    # ---- rows needing a real matching
    need = n_small >= 2
    if sets:
        set_small = is_small[:, len(free) :].any(axis=1)
        general = need & set_small
        interval_rows = np.flatnonzero(need & ~set_small)
    else:
        general = np.zeros(n, dtype=bool)
        interval_rows = np.flatnonzero(need)
    if interval_rows.size:
        sm = is_small[interval_rows, : len(free)]
        s_max = int(sm.sum(axis=1).max())
        # pack each row's small intervals to the left (s_max columns)
        key = np.argsort(~sm, axis=1, kind="stable")[:, :s_max]
        l_s = np.take_along_axis(lo[interval_rows], key, axis=1)
        h_s = np.take_along_axis(hi[interval_rows], key, axis=1)
        valid = np.take_along_axis(sm, key, axis=1)
        h_s = np.where(valid, h_s, l_s)
        counts[interval_rows] += _greedy_intervals(l_s, h_s, blocked[interval_rows])
    g_rows = np.flatnonzero(general)
    if g_rows.size:
        counts[g_rows] += _batched_matching(g_rows, is_small, lo, hi, set_pos, blocked, slots, len(free))
    return _result(counts, k_all)


def _result(counts: np.ndarray, k: int) -> Feasible:
    best = int(counts.max()) if counts.size else 0
    pts = np.flatnonzero(counts == best).astype(np.int64)
    c = counts.astype(np.int16)
    pts.setflags(write=False)
    c.setflags(write=False)
    return Feasible(points=pts, matched=best, counts=c, n_peers=k)


# --------------------------------------------------------------------------------------------
# the plain reference
# --------------------------------------------------------------------------------------------
def feasible_points_reference(
    pathloss,
    measured_db,
    alpha_db: float,
    peer_candidates: Sequence[np.ndarray | None] | None = None,
    *,
    cell_capacity: int = 1,
) -> Feasible:
    """Algorithm 1 as printed: for each v build E and take a maximum bipartite matching.

    ``E = {(i, u) : z(m(i, j), L(u, v)) = 1, u allowed for i}`` with every point u expanded into
    c copies and v into c - 1 (j holds one slot of its own point; c = 1: ``u != v``, the paper's
    E); the matched count of v is the size of a maximum matching of E (scipy's Hopcroft-Karp),
    O(c K N^2) overall.  Same parameters and result as :func:`feasible_points`; ``pathloss`` may
    also be an RssMap.
    """
    L = pathloss.matrix() if isinstance(pathloss, RssMap) else np.asarray(pathloss)
    if L.ndim != 2 or L.shape[0] != L.shape[1] or L.shape[0] == 0:
        raise ValueError(f"pathloss must be a non-empty square (N, N) array, got shape {L.shape}")
    n = L.shape[0]
    m, alpha, cands = _check_inputs(n, measured_db, alpha_db, peer_candidates)
    k = len(m)
    c = min(_check_capacity(cell_capacity), k + 1)  # a point never holds more than the K peers
    allowed = np.ones((k, n), dtype=bool)
    for i, a in enumerate(cands):
        if a is not None:
            allowed[i] = False
            allowed[i, a] = True
    counts = np.zeros(n, dtype=np.int64)
    if k == 0:
        return _result(counts, k)
    for v in range(n):
        e = np.abs(m[:, None] - L[:, v].astype(np.float64)[None, :]) <= alpha  # z(m(i,j), L(u,v))
        e &= allowed
        n_copies = np.full(n, c)
        n_copies[v] = c - 1  # one slot of v is taken by j
        e = np.repeat(e, n_copies, axis=1)
        if not e.any():
            continue
        match = maximum_bipartite_matching(csr_matrix(e.astype(np.int8)), perm_type="column")
        counts[v] = int((match >= 0).sum())
    return _result(counts, k)
