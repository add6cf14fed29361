"""Algorithm 1 (feasible coordinates): the fast exact matching against the plain reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clips_fusion.floorplan import rooms_and_corridors
from clips_fusion.matching import feasible_points, feasible_points_reference
from clips_fusion.rssmap import RssMap, model_pathloss_db


def assert_same(fast, ref):
    np.testing.assert_array_equal(fast.points, ref.points)
    assert fast.matched == ref.matched
    np.testing.assert_array_equal(fast.counts, ref.counts)
    assert fast.n_peers == ref.n_peers


@st.composite
def problems(draw, max_n=9, max_k=6, restrict=True):
    n = draw(st.integers(1, max_n))
    k = draw(st.integers(0, max_k))
    # few distinct integer values: many ties and many values exactly at m +- alpha
    L = np.array(draw(st.lists(st.integers(0, 6), min_size=n * n, max_size=n * n)), dtype=float).reshape(n, n)
    if draw(st.booleans()):
        L = np.minimum(L, L.T)  # symmetric maps read rows as columns
    m = np.array(draw(st.lists(st.integers(0, 6), min_size=k, max_size=k)), dtype=float)
    alpha = draw(st.sampled_from([0.0, 0.5, 1.0, 2.0]))
    cands = None
    if restrict and k and draw(st.booleans()):
        cands = []
        for _ in range(k):
            kind = draw(st.sampled_from(["free", "anchor", "set"]))
            if kind == "free":
                cands.append(None)
            elif kind == "anchor":
                cands.append(np.array([draw(st.integers(0, n - 1))]))
            else:
                cands.append(np.array(sorted(draw(st.sets(st.integers(0, n - 1), max_size=n))), dtype=int))
    return L, m, alpha, cands


@settings(max_examples=300, deadline=None, derandomize=True)
@given(problems())
def test_fast_equals_reference_on_small_maps(problem):
    L, m, alpha, cands = problem
    ref = feasible_points_reference(L, m, alpha, cands)
    assert_same(feasible_points(L, m, alpha, cands), ref)
    assert_same(feasible_points(RssMap.from_matrix(L), m, alpha, cands), ref)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.integers(0, 2**31 - 1), st.integers(1, 12), st.sampled_from([0.0, 1.5, 4.0, 10.0]))
def test_fast_equals_reference_on_larger_random_maps(seed, k, alpha):
    """Continuous values, more peers than candidates in places: Hall's shortcut and the greedy."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(20, 60))
    L = np.round(rng.uniform(40, 90, size=(n, n)), 1)
    if rng.random() < 0.5:
        L = np.minimum(L, L.T)
    m = np.round(rng.uniform(35, 95, size=k), 1)
    cands = None
    if rng.random() < 0.5:
        cands = [None] * k
        for i in rng.choice(k, size=int(rng.integers(0, k + 1)), replace=False):
            cands[i] = rng.choice(n, size=int(rng.choice([1, 1, 3, 10])), replace=False)
    assert_same(feasible_points(RssMap.from_matrix(L), m, alpha, cands), feasible_points_reference(L, m, alpha, cands))


def test_slack_is_inclusive_in_floating_point():
    # 0.1 + 0.2 != 0.3: the predicate is |m - L| <= alpha evaluated in float64, in both versions
    m, alpha = 0.1, 0.2
    vals = np.array([0.1 + 0.2, 0.30000000000000004, np.nextafter(0.3, 1), 0.3, -0.1, np.nextafter(-0.1, -1), 0.0])
    n = len(vals) + 1
    L = np.full((n, n), 50.0)
    L[1:, 0] = vals  # column 0: the candidate peers for v = 0
    ref = feasible_points_reference(L, [m], alpha)
    fast = feasible_points(RssMap.from_matrix(L), [m], alpha)
    assert_same(fast, ref)
    assert ref.counts[0] == 1
    within = np.abs(m - vals) <= alpha
    assert within.any() and not within.all()


def test_peers_must_sit_on_distinct_points():
    # v = 0 hears three peers at 60 dB, but only two points u != 0 have L(u, 0) = 60
    L = np.full((5, 5), 90.0)
    L[1, 0] = L[2, 0] = 60.0
    fast = feasible_points(L, [60.0, 60.0, 60.0], 1.0)
    assert fast.counts[0] == 2
    # no other v has any 60 dB entry
    np.testing.assert_array_equal(fast.counts[1:], 0)
    np.testing.assert_array_equal(fast.points, [0])
    assert fast.matched == 2


def test_point_of_j_is_not_a_candidate_for_peers():
    L = np.full((3, 3), 90.0)
    L[0, 0] = 60.0  # the diagonal must be ignored
    f = feasible_points(L, [60.0], 1.0)
    assert f.matched == 0
    np.testing.assert_array_equal(f.points, [0, 1, 2])


def test_no_peers_means_every_point_is_feasible():
    L = np.arange(16.0).reshape(4, 4)
    f = feasible_points(L, [], 3.0)
    np.testing.assert_array_equal(f.points, np.arange(4))
    assert f.matched == 0 and f.n_peers == 0


def test_anchor_at_own_point_or_shared_point():
    L = np.full((4, 4), 70.0)
    # an anchor known to be at point 2 that matches everywhere: it cannot match v = 2
    f = feasible_points(L, [70.0], 1.0, peer_candidates=[np.array([2])])
    np.testing.assert_array_equal(f.counts, [1, 1, 0, 1])
    # two anchors claiming the same point: only one of them can sit there
    f = feasible_points(L, [70.0, 70.0], 1.0, peer_candidates=[np.array([1]), np.array([1])])
    np.testing.assert_array_equal(f.counts, [1, 0, 1, 1])
    assert_same(f, feasible_points_reference(L, [70.0, 70.0], 1.0, [np.array([1]), np.array([1])]))


def test_anchor_takes_its_point_away_from_others():
    # v = 0: peer A is an anchor at u = 1; peer B (free) matches only u = 1 -> one of them
    L = np.full((4, 4), 99.0)
    L[1, 0] = 60.0
    f = feasible_points(L, [60.0, 60.0], 1.0, peer_candidates=[np.array([1]), None])
    assert f.counts[0] == 1
    assert_same(f, feasible_points_reference(L, [60.0, 60.0], 1.0, [np.array([1]), None]))


def test_true_position_is_feasible_on_a_model_map():
    fp = rooms_and_corridors(24, 24, seed=3)
    L = model_pathloss_db(fp)
    rmap = RssMap.from_matrix(L)
    rng = np.random.default_rng(7)
    for _ in range(5):
        cells = rng.choice(fp.n_accessible, size=8, replace=False)
        j, peers = cells[0], cells[1:]
        m = L[peers, j] + rng.uniform(-3, 3, size=len(peers))
        f = feasible_points(rmap, m, 4.0)
        assert j in f.points
        assert f.matched == len(peers)
        ref = feasible_points_reference(L, m, 4.0)
        assert_same(f, ref)
        # an anchor at the true peer position narrows the set, and j stays feasible
        fa = feasible_points(rmap, m, 4.0, peer_candidates=[np.array([peers[0]])] + [None] * (len(peers) - 1))
        assert j in fa.points and len(fa.points) <= len(f.points)


def test_reduced_precision_storage_is_matched_exactly_against_its_own_values():
    rng = np.random.default_rng(1)
    L = rng.uniform(40, 90, size=(30, 30))
    m = rng.uniform(40, 90, size=6)
    for dt in (np.float16, np.float32):
        rmap = RssMap.from_matrix(L, dtype=dt)
        assert_same(feasible_points(rmap, m, 3.0), feasible_points_reference(L.astype(dt), m, 3.0))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(measured_db=[[60.0]]), "measured_db must be a 1-D"),
        (dict(measured_db=[np.nan]), "measured_db must be finite"),
        (dict(alpha_db=-1.0), "alpha_db = -1.0 must be"),
        (dict(alpha_db=np.inf), "alpha_db = inf must be"),
        (dict(peer_candidates=[None, None]), "peer_candidates has 2 entries but measured_db has 1"),
        (dict(peer_candidates=[np.array([7])]), r"integer point indices in 0\.\.3"),
        (dict(peer_candidates=[np.array([0.5])]), "integer point indices"),
    ],
)
def test_bad_parameters_are_named(kwargs, match):
    args = dict(measured_db=[60.0], alpha_db=3.0, peer_candidates=None)
    args.update(kwargs)
    L = np.full((4, 4), 60.0)
    for fn in (feasible_points, feasible_points_reference):
        with pytest.raises(ValueError, match=match):
            fn(L, args["measured_db"], args["alpha_db"], args["peer_candidates"])


def test_bad_matrix_is_rejected():
    with pytest.raises(ValueError, match="square"):
        feasible_points(np.zeros((3, 4)), [1.0], 1.0)
    L = np.zeros((3, 3))
    L[0, 1] = np.nan
    with pytest.raises(ValueError, match=r"pathloss_db\[0, 1\] = nan"):
        feasible_points(L, [1.0], 1.0)
