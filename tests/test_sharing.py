"""Location sharing (mobile anchors, Fig. 18) and feasible-set sharing (Section VI-A)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clips_fusion.floorplan import parse_text_grid
from clips_fusion.matching import feasible_points
from clips_fusion.metrics import feasible_coordinate_ratio
from clips_fusion.rssmap import PathLossModel, RssMap, model_pathloss_db
from clips_fusion.sharing import (
    anchor_cell,
    dilate_cells,
    peer_constraints,
    prune_with_peer_set,
    prune_with_peer_set_reference,
)

from conftest import SMALL_PLAN_TEXT

PLAN = parse_text_grid(SMALL_PLAN_TEXT)
L = model_pathloss_db(PLAN, PathLossModel())
RMAP = RssMap.from_matrix(L)


# ---------------------------------------------------------------------------- feasible-set sharing
@settings(max_examples=80, deadline=None)
@given(
    n=st.integers(2, 12),
    data=st.data(),
    alpha=st.floats(0.0, 20.0),
    as_map=st.booleans(),
)
def test_prune_with_peer_set_matches_brute_force(n, data, alpha, as_map):
    vals = data.draw(st.lists(st.integers(40, 100), min_size=n * n, max_size=n * n))
    Lm = np.array(vals, float).reshape(n, n)  # integer dB: many exact ties at |m - L| = α
    cand = data.draw(st.lists(st.integers(0, n - 1), max_size=n))
    peer = data.draw(st.lists(st.integers(0, n - 1), max_size=n))
    m = float(data.draw(st.integers(30, 110)))
    alpha = float(round(alpha))
    pl = RssMap.from_matrix(Lm) if as_map else Lm
    fast = prune_with_peer_set(pl, cand, peer, m, alpha, chunk_elems=max(1, n))  # several chunks
    ref = prune_with_peer_set_reference(Lm, cand, peer, m, alpha)
    assert fast.tolist() == ref.tolist()


def test_prune_keeps_the_truth_and_removes_others():
    a_true, b_true = 10, 60
    m = float(L[b_true, a_true])  # exact measurement of B's beacon at A
    cand_a = np.arange(PLAN.n_accessible)
    b_set = np.array([b_true, 61, 62])
    kept = prune_with_peer_set(RMAP, cand_a, b_set, m, 2.0)
    assert a_true in kept
    assert kept.size < cand_a.size
    # a set that cannot explain the measurement removes everything
    assert prune_with_peer_set(RMAP, cand_a, [b_true], m + 500.0, 2.0).size == 0
    # the peer's own point is never a candidate of A (u != v)
    assert b_true not in prune_with_peer_set(RMAP, [b_true], [b_true], float(L[b_true, b_true]), 100.0)


def test_prune_validates():
    with pytest.raises(ValueError, match="alpha_db = -1"):
        prune_with_peer_set(L, [0], [1], 60.0, -1.0)
    with pytest.raises(ValueError, match="candidates holds cell index 999"):
        prune_with_peer_set(L, [999], [1], 60.0, 1.0)


# ---------------------------------------------------------------------------- location sharing
def test_peer_constraints_and_anchor_cell():
    assert peer_constraints(["a", "b"]) is None
    pc = peer_constraints(["a", "b", "c"], anchors={"b": 7}, shared_sets={"b": [1, 2], "c": [5, 3, 5]})
    assert pc[0] is None
    assert pc[1].tolist() == [7]  # an anchor wins over its set
    assert pc[2].tolist() == [3, 5]
    xy = PLAN.cell_xy_m
    assert anchor_cell(xy, [4, 5, 6], xy[5] + 0.3) == 5
    with pytest.raises(ValueError, match="candidates is empty"):
        anchor_cell(xy, [], (0.0, 0.0))


def test_dilate_cells():
    c = int(PLAN.index_grid[11, 5])
    got = sorted(dilate_cells(PLAN, [c], 1).tolist())
    want = sorted(int(PLAN.index_grid[r, cc]) for r in (10, 11, 12) for cc in (4, 5, 6) if PLAN.index_grid[r, cc] >= 0)
    assert got == want
    assert dilate_cells(PLAN, [c], 0).tolist() == [c]


def test_anchors_reduce_fcr_fig18_direction():
    """Fig. 18: the more members with known positions, the fewer feasible coordinates."""
    rng = np.random.default_rng(0)
    n_members, trials, alpha = 6, 30, 4.0
    fcr = np.zeros(3)
    for _ in range(trials):
        where = rng.choice(PLAN.n_accessible, n_members, replace=False)
        j, peers = where[0], where[1:]
        m = L[peers, j] + rng.uniform(-1.5, 1.5, peers.size)
        for n_anchor in range(3):
            pc = [np.array([u]) if k < n_anchor else None for k, u in enumerate(peers)]
            f = feasible_points(RMAP, m, alpha, pc if n_anchor else None)
            assert j in f.points  # the truth stays feasible (noise < α)
            fcr[n_anchor] += feasible_coordinate_ratio(f.points.size, PLAN) / trials
    assert fcr[0] > fcr[1] > fcr[2]
    assert fcr[2] < 0.5 * fcr[0]


def test_shared_sets_reduce_fcr_and_keep_truth():
    rng = np.random.default_rng(1)
    trials, alpha = 30, 4.0
    sizes = np.zeros(2)
    for _ in range(trials):
        where = rng.choice(PLAN.n_accessible, 4, replace=False)
        j, peers = where[0], where[1:]
        m = L[peers, j] + rng.uniform(-1.5, 1.5, peers.size)
        sets = [np.unique(np.r_[u, rng.choice(PLAN.n_accessible, 5)]) for u in peers]  # each holds its truth
        free = feasible_points(RMAP, m, alpha)
        shared = feasible_points(RMAP, m, alpha, sets)
        assert j in shared.points
        # the pairwise rule of Section VI-A is implied by the joint matching
        for u_set, mm in zip(sets, m):
            assert np.isin(shared.points, prune_with_peer_set(RMAP, shared.points, u_set, mm, alpha)).all()
        sizes += [free.points.size, shared.points.size]
    assert sizes[1] < 0.7 * sizes[0]


# ---------------------------------------------------------------------------- soft sharing (S)
from clips_fusion.sharing import belief_points, soft_rss_likelihood, soft_rss_likelihood_reference  # noqa: E402



@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.floats(40.0, 110.0), st.floats(1.0, 12.0), st.floats(0.0, 0.5))
def test_soft_likelihood_matches_reference(seed, m_db, sigma, eps):
    rng = np.random.default_rng(seed)
    cells = np.unique(rng.choice(PLAN.n_accessible, 4))
    q = rng.random(cells.size) + 0.1
    q /= q.sum()
    fast = soft_rss_likelihood(RMAP, m_db, cells, q, sigma, eps)
    ref = soft_rss_likelihood_reference(L, m_db, cells, q, sigma, eps)
    np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-12)
    assert (fast >= eps - 1e-12).all() and (fast <= 1 + 1e-12).all()


def test_soft_likelihood_peaks_at_the_truth_for_a_known_peer():
    u, v = 3, PLAN.n_accessible - 5
    lam = soft_rss_likelihood(RMAP, float(L[u, v]), [u], [1.0], 2.0, 0.0)
    assert lam[v] == pytest.approx(1.0)
    assert (lam > 0.99).mean() < 0.2  # the ring of equal path loss, not the whole floor
    with pytest.raises(ValueError, match="sigma_db"):
        soft_rss_likelihood(RMAP, 80.0, [u], [1.0], 0.0)
    with pytest.raises(ValueError, match="outlier"):
        soft_rss_likelihood(RMAP, 80.0, [u], [1.0], 3.0, 1.0)


def test_belief_points_exact_when_concentrated_resampled_when_broad():
    n = PLAN.n_accessible
    w = np.zeros(n)
    w[[4, 9]] = [0.75, 0.25]
    cells, q = belief_points(w, 8)
    assert cells.tolist() == [4, 9] and q.tolist() == [0.75, 0.25]
    cells, q = belief_points(np.ones(n), 16)
    assert cells.size == 16 and q.sum() == pytest.approx(1.0)
    assert np.diff(cells).min() >= n // 16 - 1  # evenly spread
    with pytest.raises(ValueError, match="weights"):
        belief_points(np.zeros(n))
