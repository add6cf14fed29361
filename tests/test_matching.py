"""Algorithm 1 (feasible coordinates): the fast exact matching against the plain reference.

``cell_capacity`` c: at most c members a cell, the receiver j included (c = 1: the paper).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clips_fusion.floorplan import rooms_and_corridors
from clips_fusion.matching import feasible_points, feasible_points_reference
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching
from clips_fusion.rssmap import RssMap, model_pathloss_db


CAPACITIES = (1, 2, 3)


def assert_same(fast, ref):
    np.testing.assert_array_equal(fast.points, ref.points)
    assert fast.matched == ref.matched
    np.testing.assert_array_equal(fast.counts, ref.counts)
    assert fast.counts.dtype == ref.counts.dtype == np.int16
    assert fast.n_peers == ref.n_peers


def distinct_points_counts(L, m, alpha, cands=None):
    """The paper's objective (3) written out independently: peers at distinct points u != v."""
    n, k = L.shape[0], len(m)
    out = np.zeros(n, dtype=np.int64)
    for v in range(n):
        e = np.abs(np.asarray(m, float)[:, None] - L[:, v].astype(float)[None, :]) <= alpha
        e[:, v] = False
        for i, c in enumerate(cands or [None] * k):
            if c is not None:
                keep = np.zeros(n, dtype=bool)
                keep[c] = True
                e[i] &= keep
        if k and e.any():
            out[v] = int((maximum_bipartite_matching(csr_matrix(e.astype(np.int8)), perm_type="column") >= 0).sum())
    return out


@st.composite
def problems(draw, max_n=9, max_k=6, restrict=True, n_values=7):
    """restrict: True (sometimes anchors and sets), "all" (always, sets of >= 2 points), False."""
    n = draw(st.integers(1, max_n))
    k = draw(st.integers(0, max_k))
    # few distinct integer values: many ties and many values exactly at m +- alpha
    vals = st.integers(0, n_values - 1)
    L = np.array(draw(st.lists(vals, min_size=n * n, max_size=n * n)), dtype=float).reshape(n, n)
    if draw(st.booleans()):
        L = np.minimum(L, L.T)  # symmetric maps read rows as columns
    m = np.array(draw(st.lists(vals, min_size=k, max_size=k)), dtype=float)
    alpha = draw(st.sampled_from([0.0, 0.5, 1.0, 2.0]))
    cands = None
    if restrict and k and (restrict == "all" or draw(st.booleans())):
        cands = []
        min_set = 2 if restrict == "all" and n >= 2 else 0
        for _ in range(k):
            kinds = ["free", "anchor", "set", "set"] if restrict == "all" else ["free", "anchor", "set"]
            kind = draw(st.sampled_from(kinds))
            if kind == "free":
                cands.append(None)
            elif kind == "anchor":
                cands.append(np.array([draw(st.integers(0, n - 1))]))
            else:
                pts = draw(st.sets(st.integers(0, n - 1), min_size=min_set, max_size=n))
                cands.append(np.array(sorted(pts), dtype=int))
    return L, m, alpha, cands


@settings(max_examples=300, deadline=None, derandomize=True)
@given(problems())
def test_fast_equals_reference_on_small_maps(problem):
    """Integer values: ties, values exactly at m +- alpha, the diagonal often matching too."""
    L, m, alpha, cands = problem
    rmap = RssMap.from_matrix(L)
    for c in CAPACITIES:
        ref = feasible_points_reference(L, m, alpha, cands, cell_capacity=c)
        assert_same(feasible_points(L, m, alpha, cands, cell_capacity=c), ref)
        assert_same(feasible_points(rmap, m, alpha, cands, cell_capacity=c), ref)
        if c == 1:  # the default is the paper's distinct points, unchanged
            assert_same(feasible_points(rmap, m, alpha, cands), ref)
            np.testing.assert_array_equal(ref.counts, distinct_points_counts(L, m, alpha, cands))


@settings(max_examples=200, deadline=None, derandomize=True)
@given(problems(max_n=6, max_k=6, restrict="all", n_values=4))
def test_fast_equals_reference_with_anchors_and_sets(problem):
    """Mostly restricted peers on few values: anchors sharing points (also j's), sets overlapping them."""
    L, m, alpha, cands = problem
    rmap = RssMap.from_matrix(L)
    for c in CAPACITIES:
        assert_same(feasible_points(rmap, m, alpha, cands, cell_capacity=c),
                    feasible_points_reference(L, m, alpha, cands, cell_capacity=c))


@settings(max_examples=60, deadline=None, derandomize=True)
@given(problems(max_n=6, max_k=7), st.integers(1, 9))
def test_capacity_is_monotone_and_saturates(problem, c):
    """More room per cell never lowers a count; c >= K + 1 is no constraint at all."""
    L, m, alpha, cands = problem
    rmap = RssMap.from_matrix(L)
    lower = feasible_points(rmap, m, alpha, cands, cell_capacity=c)
    upper = feasible_points(rmap, m, alpha, cands, cell_capacity=c + 1)
    assert (upper.counts >= lower.counts).all()
    free = feasible_points(rmap, m, alpha, cands, cell_capacity=len(m) + 1)
    assert_same(feasible_points(rmap, m, alpha, cands, cell_capacity=len(m) + 1 + c), free)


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
    if rng.random() < 0.3:
        L[np.diag_indices(n)] = np.round(rng.uniform(30, 60, size=n), 1)
    rmap = RssMap.from_matrix(L)
    for c in CAPACITIES:
        assert_same(feasible_points(rmap, m, alpha, cands, cell_capacity=c),
                    feasible_points_reference(L, m, alpha, cands, cell_capacity=c))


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


def test_peer_in_receivers_cell_is_matched_against_the_diagonal():
    # only the diagonal L(v, v) = 40 matches the measured 40 dB: with c = 1 nobody can explain it
    L = np.full((4, 4), 80.0)
    np.fill_diagonal(L, 40.0)
    f1 = feasible_points(L, [40.0], 1.0)
    np.testing.assert_array_equal(f1.counts, [0, 0, 0, 0])
    f2 = feasible_points(L, [40.0], 1.0, cell_capacity=2)
    np.testing.assert_array_equal(f2.counts, [1, 1, 1, 1])
    # the diagonal of column v only: L(v, v) at v = 2 alone
    L[2, 2] = 60.0
    f = feasible_points(RssMap.from_matrix(L), [60.0], 0.0, cell_capacity=2)
    np.testing.assert_array_equal(f.points, [2])
    assert f.matched == 1


def test_receiver_takes_one_slot_of_its_own_cell():
    # three peers all heard at the diagonal's value: c - 1 of them fit in j's cell
    L = np.full((3, 3), 90.0)
    np.fill_diagonal(L, 40.0)
    for c, expect in [(1, 0), (2, 1), (3, 2), (4, 3), (9, 3)]:
        f = feasible_points(L, [40.0, 40.0, 40.0], 0.5, cell_capacity=c)
        np.testing.assert_array_equal(f.counts, [expect] * 3)
        assert_same(f, feasible_points_reference(L, [40.0, 40.0, 40.0], 0.5, cell_capacity=c))


def test_other_cells_hold_c_members():
    # v = 0: three peers at 60 dB, only u = 1 has L(1, 0) = 60
    L = np.full((4, 4), 90.0)
    L[1, 0] = 60.0
    for c, expect in [(1, 1), (2, 2), (3, 3)]:
        assert feasible_points(L, [60.0, 60.0, 60.0], 1.0, cell_capacity=c).counts[0] == expect


def test_anchor_in_receivers_own_cell():
    # an anchor known to be at point 2 (its L(2, 2) = 40 matches): with c = 1 it cannot be at v = 2
    L = np.full((4, 4), 70.0)
    np.fill_diagonal(L, 40.0)
    pc = [np.array([2])]
    np.testing.assert_array_equal(feasible_points(L, [40.0], 1.0, pc).counts, [0, 0, 0, 0])
    f = feasible_points(L, [40.0], 1.0, pc, cell_capacity=2)
    np.testing.assert_array_equal(f.counts, [0, 0, 1, 0])
    np.testing.assert_array_equal(f.points, [2])
    # two anchors at point 1 matching everywhere (70 off the diagonal, 40 on it): c = 2 holds both
    # at v != 1 but only one beside j at v = 1
    L = np.full((4, 4), 70.0)
    np.fill_diagonal(L, 40.0)
    pc = [np.array([1]), np.array([1])]
    f = feasible_points(L, [70.0, 70.0], 1.0, pc, cell_capacity=2)
    np.testing.assert_array_equal(f.counts, [2, 0, 2, 2])
    L[1, 1] = 70.0
    f = feasible_points(L, [70.0, 70.0], 1.0, pc, cell_capacity=2)
    np.testing.assert_array_equal(f.counts, [2, 1, 2, 2])
    assert_same(f, feasible_points_reference(L, [70.0, 70.0], 1.0, pc, cell_capacity=2))


def test_anchor_leaves_its_other_slots_to_the_others():
    # v = 0: anchor A at u = 1 and a free peer B matching only u = 1; a set peer C = {1, 2}
    L = np.full((4, 4), 99.0)
    L[1, 0] = 60.0
    pc = [np.array([1]), None, np.array([1, 2])]
    m = [60.0, 60.0, 60.0]
    for c, expect in [(1, 1), (2, 2), (3, 3)]:
        f = feasible_points(L, m, 1.0, pc, cell_capacity=c)
        assert f.counts[0] == expect
        assert_same(f, feasible_points_reference(L, m, 1.0, pc, cell_capacity=c))


def test_non_finite_diagonal_never_matches():
    # a ray tracer's matrix may leave the diagonal NaN or inf: then nobody shares j's cell
    rng = np.random.default_rng(3)
    L = np.round(rng.uniform(40, 60, size=(12, 12)))
    L[np.diag_indices(12)] = [np.nan, np.inf, -np.inf] * 4
    rmap = RssMap.from_matrix(L)
    m = np.round(rng.uniform(40, 60, size=5))
    for c in CAPACITIES:
        assert_same(feasible_points(rmap, m, 2.0, cell_capacity=c),
                    feasible_points_reference(L, m, 2.0, cell_capacity=c))
    f = feasible_points(rmap, m, 2.0, cell_capacity=2)
    L2 = L.copy()
    L2[np.diag_indices(12)] = 1e9
    assert_same(f, feasible_points(L2, m, 2.0, cell_capacity=2))


def test_one_point_map():
    L = np.array([[40.0]])
    assert feasible_points(L, [40.0, 41.0], 1.0).matched == 0
    for c, expect in [(2, 1), (3, 2), (5, 2)]:
        f = feasible_points(L, [40.0, 41.0, 50.0], 1.0, cell_capacity=c)
        assert f.matched == expect
        assert_same(f, feasible_points_reference(L, [40.0, 41.0, 50.0], 1.0, cell_capacity=c))
    f = feasible_points(L, [40.0, 41.0], 1.0, [None, np.array([], dtype=int)], cell_capacity=3)
    assert f.matched == 1


def test_colocated_anchor_keeps_the_true_cell_with_capacity_two():
    """The simulator's case: a member standing in j's cell shares its position."""
    fp = rooms_and_corridors(24, 24, seed=3)
    L = model_pathloss_db(fp)
    rmap = RssMap.from_matrix(L)
    rng = np.random.default_rng(11)
    for _ in range(5):
        cells = rng.choice(fp.n_accessible, size=7, replace=False)
        j, peers = cells[0], np.concatenate([[cells[0]], cells[1:]])  # peer 0 stands in j's cell
        m = L[peers, j] + rng.uniform(-2, 2, size=len(peers))
        pc = [np.array([j])] + [None] * (len(peers) - 1)
        f1 = feasible_points(rmap, m, 6.0, pc)
        assert f1.counts[j] == len(peers) - 1  # distinct points: the anchor cannot be at v = j
        f2 = feasible_points(rmap, m, 6.0, pc, cell_capacity=2)
        assert j in f2.points and f2.matched == len(peers)
        assert_same(f2, feasible_points_reference(L, m, 6.0, pc, cell_capacity=2))


@pytest.mark.parametrize("bad", [0, -1, 1.5, 2.0, True, None, "2"])
def test_bad_cell_capacity_is_named(bad):
    L = np.full((4, 4), 60.0)
    for fn in (feasible_points, feasible_points_reference):
        with pytest.raises(ValueError, match=r"cell_capacity = .* must be an integer >= 1"):
            fn(L, [60.0], 3.0, cell_capacity=bad)


def test_numpy_integer_capacity_is_accepted():
    L = np.full((4, 4), 60.0)
    assert_same(feasible_points(L, [60.0], 3.0, cell_capacity=np.int64(2)),
                feasible_points(L, [60.0], 3.0, cell_capacity=2))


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
        for c in CAPACITIES:
            assert_same(feasible_points(rmap, m, 3.0, cell_capacity=c),
                        feasible_points_reference(L.astype(dt), m, 3.0, cell_capacity=c))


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
