"""The credible radius (convergence rule ``"radius"``) and a rounding regression of the Bayes blur."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from clips_fusion.candidates import (
    CandidateState,
    EliminationParams,
    credible_radius_m,
    credible_radius_reference,
    find_cluster,
    propagate,
    propagate_reference,
    seed_candidates,
)
from clips_fusion.floorplan import FloorPlan, parse_text_grid
from pdr.displacement import Displacement

ROOM = parse_text_grid("WWWWWWW\nW11111W\nW11111W\nW11111W\nWWWWWWW\n")


def belief(fp, cells_w):
    w = np.zeros(fp.n_accessible)
    for c, v in cells_w.items():
        w[c] = v
    return CandidateState(weights=w / w.sum(), misses=np.zeros(fp.n_accessible, np.int32))


def test_radius_of_a_point_and_of_two_cells():
    xy = ROOM.cell_xy_m
    one = belief(ROOM, {7: 1.0})
    assert credible_radius_m(one, ROOM, xy[7]) == 0.0
    two = belief(ROOM, {7: 0.5, 8: 0.5})  # neighbours 2 m apart: each 1 m from the centre
    c = (xy[7] + xy[8]) / 2
    assert np.isclose(credible_radius_m(two, ROOM, c, 0.9), 1.0)
    cl = find_cluster(two, ROOM, EliminationParams.bayes(converge_rule="radius", converge_radius_m=1.0))
    assert cl.converged and np.isclose(cl.radius_m, 1.0)
    cl = find_cluster(two, ROOM, EliminationParams.bayes(converge_rule="radius", converge_radius_m=0.9))
    assert not cl.converged


def test_rules_on_a_three_by_three_block():
    """A uniform belief over a 3 x 3 block of 2 m cells: RMS spread 2.31 m (the 1.5 m spread rule
    says no), 90 % of it within 2.83 m of the centre (a 3 m credible radius says yes)."""
    room = parse_text_grid("WWWWW\nW111W\nW111W\nW111W\nWWWWW\n")
    b = belief(room, {c: 1.0 for c in range(9)})
    spread = find_cluster(b, room, EliminationParams.bayes(credible_mass=1.0, converge_radius_m=1.5))
    radius = find_cluster(b, room, EliminationParams.bayes(converge_rule="radius", converge_radius_m=3.0))
    assert np.isclose(spread.spread_m, np.sqrt(16 / 3)) and not spread.converged
    assert np.isclose(radius.radius_m, 2 * np.sqrt(2)) and radius.converged


@settings(max_examples=40, deadline=None)
@given(w=st.lists(st.floats(0.0, 1.0), min_size=15, max_size=15).filter(lambda v: sum(v) > 0),
       mass=st.floats(0.05, 1.0), cx=st.floats(0.0, 14.0), cy=st.floats(0.0, 10.0))
def test_radius_matches_reference(w, mass, cx, cy):
    st_ = CandidateState(weights=np.asarray(w) / sum(w), misses=np.zeros(15, np.int32))
    a = credible_radius_m(st_, ROOM, (cx, cy), mass)
    b = credible_radius_reference(st_, ROOM, (cx, cy), mass)
    assert np.isclose(a, b)


def test_blur_piece_on_a_grid_line_lands_in_the_checked_cell():
    """Regression (found by hypothesis): a point a rounding error below a grid line plus a
    whole-cell blur shift was binned one cell off, onto a non-accessible cell (index -1)."""
    g = np.array([[1, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0],
                  [0, 0, 0, 0, 0, 0], [0, 0, 0, 1, 1, 1], [1, 1, 1, 1, 1, 1]], np.uint8)
    fp = FloorPlan(g)
    p = EliminationParams(mode="bayes", tolerance_sigma=0.0, snap_inset=0.0)
    s = seed_candidates(fp)
    for k, (dx, dy, var) in enumerate([(0.0, 3.5, 0.203125), (0.0, -0.5, 0.0)]):
        d = Displacement(float(k), dx, dy, ((var, 0.3 * var), (0.3 * var, 0.5 * var)))
        a, b = propagate(s, fp, d, p), propagate_reference(s, fp, d, p)
        np.testing.assert_allclose(a.weights, b.weights, atol=1e-12)
        assert np.isclose(a.weights.sum(), 1.0)
        s = a
