"""Metrics: FCR (both denominators), hit ratio, positioning error (Table III), distance to converge."""

from __future__ import annotations

import numpy as np
import pytest

from clips_fusion.floorplan import parse_text_grid
from clips_fusion.metrics import (
    distance_to_converge_m,
    feasible_coordinate_ratio,
    hit_ratio,
    is_hit,
    positioning_error_m,
)

FP = parse_text_grid("W1111\nW1W11\nW1111\n")  # 3 x 5 grid, 11 accessible cells


def test_fcr_denominators():
    assert FP.n_accessible == 11
    assert feasible_coordinate_ratio(11, FP) == 1.0
    assert feasible_coordinate_ratio(3, FP) == pytest.approx(3 / 11)
    assert feasible_coordinate_ratio(3, FP, "grid") == pytest.approx(3 / 15)
    assert feasible_coordinate_ratio([1, 2], FP) == pytest.approx(2 / 11)
    np.testing.assert_allclose(feasible_coordinate_ratio(np.array([0, 11]), FP), [0.0, 1.0])
    with pytest.raises(ValueError, match="denominator = 'all'"):
        feasible_coordinate_ratio(1, FP, "all")
    with pytest.raises(ValueError, match="n_feasible must be >= 0"):
        feasible_coordinate_ratio(-1, FP)


def test_hit_strict_and_within_one_cell():
    truth_xy = FP.rc_to_xy(np.array([0, 1]))  # cell (0, 1)
    c01, c02, c04 = (int(FP.index_grid[0, c]) for c in (1, 2, 4))
    assert is_hit([c01], truth_xy, FP)
    assert not is_hit([c02], truth_xy, FP)
    assert is_hit([c02], truth_xy, FP, within_cells=1)
    assert not is_hit([c04], truth_xy, FP, within_cells=1)
    assert not is_hit([], truth_xy, FP, within_cells=5)
    assert hit_ratio([[c01], [c02], [c04], [c01, c04]], [truth_xy] * 4, FP) == pytest.approx(0.5)
    assert hit_ratio([[c01], [c02], [c04], [c01, c04]], [truth_xy] * 4, FP, within_cells=1) == pytest.approx(0.75)
    with pytest.raises(ValueError, match="within_cells = -1"):
        is_hit([c01], truth_xy, FP, within_cells=-1)
    with pytest.raises(ValueError, match="2 cell sets but 1 truths"):
        hit_ratio([[c01], [c02]], [truth_xy], FP)


def test_positioning_error_is_mean_distance_to_truth():
    truth_xy = FP.rc_to_xy(np.array([0, 1]))
    cells = [int(FP.index_grid[0, 1]), int(FP.index_grid[0, 4]), int(FP.index_grid[2, 1])]
    # distances 0, 6 m (3 cells east), 4 m (2 cells south)
    assert positioning_error_m(cells, truth_xy, FP) == pytest.approx(10 / 3)
    assert positioning_error_m(cells, truth_xy, FP, weights=[2, 1, 1]) == pytest.approx(10 / 4)
    assert np.isnan(positioning_error_m([], truth_xy, FP))
    with pytest.raises(ValueError, match="weights must be non-negative"):
        positioning_error_m(cells, truth_xy, FP, weights=[1, 1])


def test_distance_to_converge():
    d = [0, 2, 4, 6, 8, 10]
    c = [False, True, False, True, True, True]
    assert distance_to_converge_m(d, c) == 6.0
    assert distance_to_converge_m(d, c, stay=False) == 2.0
    assert distance_to_converge_m(d, [False] * 6) is None
    assert distance_to_converge_m(d, [True] * 5 + [False]) is None
    assert distance_to_converge_m(d, [True] * 6) == 0.0
    with pytest.raises(ValueError, match="6 samples but converged has 2"):
        distance_to_converge_m(d, [True, False])
