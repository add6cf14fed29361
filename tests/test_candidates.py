"""Candidate elimination by dead reckoning (Section IV-C, Fig. 1e): hard (paper + tolerances) and Bayes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clips_fusion.candidates import (
    CandidateState,
    EliminationParams,
    apply_scan,
    candidate_cells,
    find_cluster,
    propagate,
    propagate_reference,
    reseed_cells,
    seed_candidates,
    segment_cells,
)
from clips_fusion.floorplan import FloorPlan, parse_text_grid
from clips_fusion.metrics import is_hit
from pdr.displacement import Displacement

from conftest import SMALL_PLAN_TEXT

# Rooms, corridors and dead ends; 2 m cells.
PLAN = parse_text_grid(SMALL_PLAN_TEXT)

PAPER = EliminationParams.paper()
HARD = EliminationParams()
BAYES = EliminationParams.bayes()


def straight(start, legs):
    cells = [start]
    r, c = start
    for dr, dc, n in legs:
        for _ in range(n):
            r, c = r + dr, c + dc
            cells.append((r, c))
    return cells


# bottom corridor east, north through a door, east in a room, south
TRUTH = straight((11, 1), [(0, 1, 7), (-1, 0, 2), (0, 1, 2), (1, 0, 1)])


def dr_events(path, rng=None, kind="random", stride=0.10, head_deg=10.0, cell_m=2.0):
    """Dead-reckoning events along a cell path; stride x(1 ± stride), heading ± head_deg,
    either drawn per event ("random") or once per walk ("systematic"); covariance from the
    uniform error model (var = half-width² / 3)."""
    if rng is not None and kind == "systematic":
        scale, bias = 1 + rng.uniform(-stride, stride), np.radians(rng.uniform(-head_deg, head_deg))
    out = []
    for k in range(1, len(path)):
        dx = (path[k][1] - path[k - 1][1]) * cell_m
        dy = -(path[k][0] - path[k - 1][0]) * cell_m
        length, h = np.hypot(dx, dy), np.arctan2(dx, dy)
        if rng is not None:
            if kind == "random":
                length *= 1 + rng.uniform(-stride, stride)
                h += np.radians(rng.uniform(-head_deg, head_deg))
            else:
                length *= scale
                h += bias
        along, cross = (length * stride) ** 2 / 3, (length * np.radians(head_deg)) ** 2 / 3
        u, n = np.array([np.sin(h), np.cos(h)]), np.array([np.cos(h), -np.sin(h)])
        cov = along * np.outer(u, u) + cross * np.outer(n, n)
        out.append(Displacement(float(k), length * np.sin(h), length * np.cos(h), tuple(map(tuple, cov)),
                                float(np.degrees(h) % 360)))
    return out


def cell(fp, rc):
    return int(fp.index_grid[rc])


def walk(params, events, fp=PLAN, seed=None, scans=None):
    s = seed_candidates(fp, seed)
    for k, e in enumerate(events):
        s = propagate(s, fp, e, params)
        if scans and k in scans:
            s = apply_scan(s, fp, scans[k], params)
    return s


def truth_kept(state, params, rc, fp=PLAN):
    """The truth survived: no re-seed, and a reported candidate within one cell of it."""
    return state.n_reseeds == 0 and is_hit(candidate_cells(state, params), fp.rc_to_xy(np.array(rc)), fp, 1)


# ---------------------------------------------------------------------------- geometry
def test_segment_cells_straight_and_through_a_corner():
    assert segment_cells((0.5, 0.5), (0.5, 2.5)).tolist() == [[0, 0], [0, 1], [0, 2]]
    # exactly through the corner (1, 1): touches neither side cell
    assert segment_cells((0.5, 0.5), (1.5, 1.5)).tolist() == [[0, 0], [1, 1]]
    assert segment_cells((0.2, 0.3), (0.2, 0.3)).tolist() == [[0, 0]]


@pytest.mark.parametrize(
    "grid, survives",
    [([[1, 2], [2, 1]], False),  # a diagonal wall: both side cells block
     ([[1, 1], [2, 1]], True),  # one side open: the corner can be passed
     ([[1, 0], [0, 1]], False)],  # inaccessible cells block like walls
)
def test_diagonal_move_past_a_corner(grid, survives):
    fp = FloorPlan(np.array(grid, np.uint8))
    s = seed_candidates(fp, [0])
    s = propagate(s, fp, Displacement(1.0, 2.0, -2.0), PAPER)  # one cell south-east
    assert (not s.reseeded) == survives
    if survives:
        assert candidate_cells(s, PAPER).tolist() == [cell(fp, (1, 1))]


def test_paper_mode_eliminates_landing_on_wall_and_crossing_wall():
    fp = parse_text_grid("1W111\n")
    s = seed_candidates(fp, [0, 1, 2])  # cells (0,0), (0,2), (0,3)
    s = propagate(s, fp, Displacement(1.0, 4.0, 0.0), PAPER)  # 2 cells east
    # (0,0) -> (0,2) crosses the wall; (0,2) -> (0,4) fine; (0,3) -> (0,5) off the plan
    assert candidate_cells(s, PAPER).tolist() == [cell(fp, (0, 4))]
    assert not s.reseeded


def test_residual_keeps_diagonal_steps_exact():
    fp = FloorPlan(np.ones((12, 12), np.uint8))
    start = (11, 0)
    s = seed_candidates(fp, [cell(fp, start)])
    step = 2.0 / np.sqrt(2)  # 2 m north-east: 0.707 cell per axis, never a whole cell
    for k in range(10):
        s = propagate(s, fp, Displacement(float(k), step, step), PAPER)
    cl = find_cluster(s, fp, PAPER)
    x0, y0 = fp.rc_to_xy(np.array(start))
    assert cl.centre_xy_m == pytest.approx((x0 + 10 * step, y0 + 10 * step), abs=1e-9)
    assert candidate_cells(s, PAPER).tolist() == [cell(fp, (11 - 7, 7))]


def test_bayes_belief_mean_follows_displacement_in_open_room():
    fp = FloorPlan(np.ones((15, 15), np.uint8))
    s = seed_candidates(fp, [cell(fp, (7, 7))])
    cov = ((0.09, 0.0), (0.0, 0.04))
    for k in range(3):
        s = propagate(s, fp, Displacement(float(k), 1.0, -0.5, cov), BAYES)
    x0, y0 = fp.rc_to_xy(np.array((7, 7)))
    mean = s.points_xy_m(fp)[s.weights > 0].T @ s.weights[s.weights > 0]
    assert mean == pytest.approx((x0 + 3.0, y0 - 1.5), abs=0.05)
    assert s.weights.sum() == pytest.approx(1.0)


# ---------------------------------------------------------------------------- convergence
@pytest.mark.parametrize("params", [PAPER, HARD, BAYES], ids=["paper", "hard", "bayes"])
def test_exact_walk_converges_to_true_cell(params):
    s = walk(params, dr_events(TRUTH))
    if params.mode == "bayes":
        # the blur (σ_min) keeps a little mass on competitors: the truth holds most of it
        assert int(np.argmax(s.weights)) == cell(PLAN, TRUTH[-1]) and s.weights.max() > 0.9
        params = EliminationParams.bayes(credible_mass=0.9)
    cl = find_cluster(s, PLAN, params)
    assert candidate_cells(s, params).tolist() == [cell(PLAN, TRUTH[-1])]
    assert cl.converged and cl.n_components == 1
    assert cl.centre_xy_m == pytest.approx(tuple(PLAN.rc_to_xy(np.array(TRUTH[-1]))), abs=1e-6)


def test_dr_noise_random_per_event_keeps_truth_with_robust_modes():
    lost = {"paper": 0, "hard": 0, "bayes": 0}
    for seed in range(40):
        ev = dr_events(TRUTH, np.random.default_rng(seed), "random")
        for name, p in (("paper", PAPER), ("hard", HARD), ("bayes", BAYES)):
            lost[name] += not truth_kept(walk(p, ev), p, TRUTH[-1])
    assert lost["hard"] == 0 and lost["bayes"] == 0
    assert lost["paper"] >= 2  # the plain paper loses the true position now and then (3/40 measured)


def test_dr_noise_systematic_bias():
    """Stride scale and heading bias fixed per walk (a mis-profiled stride, a biased compass)."""
    lost = {"paper": 0, "hard": 0, "bayes": 0}
    n = 40
    for seed in range(n):
        ev = dr_events(TRUTH, np.random.default_rng(seed), "systematic")
        for name, p in (("paper", PAPER), ("hard", HARD), ("bayes", BAYES)):
            lost[name] += not truth_kept(walk(p, ev), p, TRUTH[-1])
    assert lost["bayes"] == 0
    assert lost["paper"] >= n // 2  # the paper loses most walks
    assert lost["hard"] <= n // 10  # the tolerance saves most of them (hard's cap is < half a cell)


@pytest.mark.parametrize("params, kept", [(PAPER, False), (HARD, True), (BAYES, True)], ids=["paper", "hard", "bayes"])
def test_one_outlier_scan_does_not_lose_truth_in_robust_modes(params, kept):
    ev = dr_events(TRUTH)
    k_bad = 4  # after event 4 the truth is at TRUTH[5]; the scan excludes exactly that cell
    bad = np.setdiff1d(np.arange(PLAN.n_accessible), [cell(PLAN, TRUTH[k_bad + 1])])
    s = walk(params, ev, scans={k_bad: bad})
    assert truth_kept(s, params, TRUTH[-1]) == kept
    if kept:  # and it is the best candidate again once the walk has ruled the others out
        assert int(np.argmax(s.weights)) == cell(PLAN, TRUTH[-1])
    if params is HARD:
        assert candidate_cells(s, params).tolist() == [cell(PLAN, TRUTH[-1])]


def test_hard_miss_budget_keeps_backups_out_of_the_reported_set():
    fp = parse_text_grid("11111\n")
    s = apply_scan(seed_candidates(fp), fp, [1, 2], HARD)
    assert candidate_cells(s, HARD).tolist() == [1, 2]  # the fewest misses
    assert s.support.tolist() == [0, 1, 2, 3, 4]  # the others kept as back-ups (budget 1)
    s = apply_scan(s, fp, [2], HARD)
    assert s.support.tolist() == [1, 2]  # two misses > budget: gone
    assert candidate_cells(s, HARD).tolist() == [2]
    s = apply_scan(s, fp, [4], PAPER)
    assert s.reseeded and candidate_cells(s, PAPER).tolist() == [4]  # emptied: re-seeded from the scan


def test_bayes_scan_likelihood_from_matched_counts():
    fp = parse_text_grid("1111\n")
    p = EliminationParams.bayes(rss_floor=0.1, prune_weight=0.0)
    s = apply_scan(seed_candidates(fp), fp, [3], p, counts=np.array([0, 1, 2, 3]))
    # λ = floor ** (max - count) = [1e-3, 1e-2, 1e-1, 1]
    lam = np.array([1e-3, 1e-2, 1e-1, 1.0])
    assert s.weights == pytest.approx(lam / lam.sum())
    s2 = apply_scan(seed_candidates(fp), fp, [3], p)
    assert s2.weights == pytest.approx(np.array([0.1, 0.1, 0.1, 1.0]) / 1.3)
    with pytest.raises(ValueError, match="counts has 3 entries"):
        apply_scan(s, fp, [3], p, counts=[1, 2, 3])


# ---------------------------------------------------------------------------- re-seeding
@pytest.mark.parametrize("params", [PAPER, HARD, BAYES], ids=["paper", "hard", "bayes"])
def test_reseed_when_every_candidate_hits_a_wall(params):
    fp = parse_text_grid("W1111111W\n")
    s = apply_scan(seed_candidates(fp), fp, [cell(fp, (0, 7))], params)  # the scan says: east end
    s = propagate(s, fp, Displacement(1.0, -2.0, 0.0), params)  # walks west (fine)
    assert not s.reseeded and s.n_reseeds == 0
    s = propagate(s, fp, Displacement(2.0, 0.0, 2.0), params)  # north into the wall: nothing survives
    assert s.reseeded and s.n_reseeds == 1
    # re-seeded from the scan, grown by the 4 m walked since: cells 5..7 (7 - 2 cells)
    assert sorted(candidate_cells(s, EliminationParams.bayes(credible_mass=1.0)).tolist()) == [
        cell(fp, (0, c)) for c in (5, 6, 7)
    ]
    s = propagate(s, fp, Displacement(3.0, -2.0, 0.0), params)
    assert not s.reseeded and s.n_reseeds == 1


def test_reseed_cells_without_a_scan_is_everything():
    assert reseed_cells(PLAN, None, 10.0).tolist() == list(range(PLAN.n_accessible))
    one = [cell(PLAN, (11, 1))]
    assert reseed_cells(PLAN, one, 0.0).tolist() == one
    grown = reseed_cells(PLAN, one, 2.0)  # one 8-connected step through accessible cells
    assert sorted(grown.tolist()) == sorted(cell(PLAN, rc) for rc in [(11, 1), (10, 1), (11, 2)])


# ---------------------------------------------------------------------------- clusters
def test_find_cluster_components_and_spread():
    fp = parse_text_grid("1111111\n")
    s = seed_candidates(fp, [0, 1])
    cl = find_cluster(s, fp, PAPER)
    assert cl.n_components == 1 and cl.spread_m == pytest.approx(1.0) and cl.converged
    assert cl.centre_xy_m == pytest.approx((2.0, 1.0))
    s = seed_candidates(fp, [0, 6])
    cl = find_cluster(s, fp, PAPER)
    assert cl.n_components == 2 and not cl.converged and cl.spread_m == pytest.approx(6.0)
    empty = CandidateState(weights=np.zeros(7), misses=np.zeros(7))
    assert find_cluster(empty, fp, PAPER).centre_xy_m is None


def test_credible_set():
    s = CandidateState(weights=np.array([0.05, 0.5, 0.15, 0.3]), misses=np.zeros(4))
    assert candidate_cells(s, EliminationParams.bayes(credible_mass=0.9)).tolist() == [1, 2, 3]
    assert candidate_cells(s, EliminationParams.bayes(credible_mass=0.5)).tolist() == [1]
    assert candidate_cells(s, EliminationParams.bayes(credible_mass=1.0)).tolist() == [0, 1, 2, 3]


# ---------------------------------------------------------------------------- vectorised == reference
@st.composite
def grid_case(draw):
    rows, cols = draw(st.integers(2, 7)), draw(st.integers(2, 7))
    g = np.array(draw(st.lists(st.sampled_from([0, 1, 1, 1, 2]), min_size=rows * cols, max_size=rows * cols)),
                 np.uint8).reshape(rows, cols)
    g[0, 0] = 1
    return g


@settings(max_examples=60, deadline=None)
@given(
    g=grid_case(),
    mode=st.sampled_from(["hard", "bayes"]),
    tol=st.floats(0.0, 5.0),
    inset=st.floats(0.0, 0.5),
    moves=st.lists(st.tuples(st.floats(-4.5, 4.5), st.floats(-4.5, 4.5), st.floats(0.0, 0.4)), min_size=1,
                   max_size=3),
)
def test_propagate_matches_reference(g, mode, tol, inset, moves):
    fp = FloorPlan(g)
    p = EliminationParams(mode=mode, tolerance_sigma=tol, snap_inset=inset)
    s = seed_candidates(fp)
    for k, (dx, dy, var) in enumerate(moves):
        d = Displacement(float(k), dx, dy, ((var, 0.3 * var), (0.3 * var, 0.5 * var)))
        a, b = propagate(s, fp, d, p), propagate_reference(s, fp, d, p)
        np.testing.assert_allclose(a.weights, b.weights, atol=1e-12)
        np.testing.assert_allclose(a.offsets_m, b.offsets_m, atol=1e-12)
        np.testing.assert_array_equal(a.misses, b.misses)
        assert a.n_reseeds == b.n_reseeds
        s = a


# ---------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "kw, match",
    [({"mode": "soft"}, "mode = 'soft'"), ({"rss_floor": 0.0}, "rss_floor"), ({"tolerance_sigma": -1.0}, "tolerance_sigma"),
     ({"rss_miss_budget": 1.5}, "rss_miss_budget"), ({"snap_inset": 0.7}, "snap_inset"),
     ({"credible_mass": 0.0}, "credible_mass")],
)
def test_params_validation(kw, match):
    with pytest.raises(ValueError, match=match):
        EliminationParams(**kw)


def test_bad_inputs():
    s = seed_candidates(PLAN)
    with pytest.raises(ValueError, match="not finite"):
        propagate(s, PLAN, Displacement(0.0, float("nan"), 0.0))
    with pytest.raises(ValueError, match="feasible_cells contains cell index"):
        apply_scan(s, PLAN, [PLAN.n_accessible])


def test_tolerance_is_capped_below_half_a_cell():
    p = EliminationParams(tolerance_sigma=3.0)
    assert p.tolerance_m(np.eye(2) * 4.0, 2.0) == pytest.approx(0.9)
    assert EliminationParams.paper().tolerance_m(np.eye(2), 2.0) == 0.0
    assert p.tolerance_m(np.zeros((2, 2)), 2.0) == pytest.approx(3.0 * 0.2)


def test_apply_likelihood_is_bayes_and_never_reseeds_on_disagreement():
    from clips_fusion.candidates import apply_likelihood

    fp = parse_text_grid("WWWWWW\nW1111W\nW1111W\nWWWWWW\n")
    n = fp.n_accessible
    st0 = seed_candidates(fp)
    lam = np.linspace(0.1, 1.0, n)
    p = EliminationParams.bayes()
    st1 = apply_likelihood(st0, fp, lam, p, t_s=2.0)
    np.testing.assert_allclose(st1.weights, lam / lam.sum())
    assert st1.t_s == 2.0 and not st1.reseeded
    # a likelihood that all but rules out the belief's cells moves the mass, no re-seed
    w = np.zeros(n)
    w[0] = 1.0
    lam2 = np.full(n, 1e-6)
    lam2[0] = 1e-9
    from dataclasses import replace

    st2 = apply_likelihood(replace(st0, weights=w), fp, lam2, p)
    assert not st2.reseeded and st2.weights[0] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="mode='bayes'"):
        apply_likelihood(st0, fp, lam, EliminationParams())
    with pytest.raises(ValueError, match="one per accessible cell"):
        apply_likelihood(st0, fp, lam[:-1], p)
