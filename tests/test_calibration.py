"""Automatic stride-profile calibration from waypoints or a known distance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pdr.calibration import Lap, calibrate_profile, laps_from_waypoints, pool_laps
from pdr.errors import DataError
from pdr.stride import fit_profile
from pdr.synth import synthesize_walk


def test_laps_from_waypoints_exact():
    # 2 steps/s, 0.7 m per step, waypoints every 10 steps on a straight line, then a 1 m hop
    t = np.arange(0, 30, 0.5)
    wt = np.array([0.0, 5.0, 10.0, 15.0, 15.5])
    wxy = np.array([[0, 0], [0, 7], [0, 14], [7, 14], [7, 15]], float)
    h = np.where(t < 10, 0.0, math.pi / 2)
    laps, skipped = laps_from_waypoints(t, np.full(t.size, 2.0), wt, wxy, h)
    assert [lp.steps for lp in laps] == [10, 10, 10]
    np.testing.assert_allclose([lp.distance_m / lp.steps for lp in laps], 0.7)
    np.testing.assert_allclose([lp.walking_time_s for lp in laps], 5.0)
    assert skipped == {"short": 1, "curved": 0, "few_steps": 0}
    # a segment whose steps point all over the place is not straight
    h2 = h.copy()
    h2[(t >= 5) & (t < 10)] = np.linspace(0, 2, 10)
    laps, skipped = laps_from_waypoints(t, np.full(t.size, 2.0), wt, wxy, h2)
    assert skipped["curved"] == 1 and len(laps) == 2
    # without a straightness limit every long-enough segment is a lap
    laps, skipped = laps_from_waypoints(t, np.full(t.size, 2.0), wt, wxy, h2, max_heading_std_deg=None)
    assert skipped["curved"] == 0 and len(laps) == 3
    with pytest.raises(ValueError, match="max_heading_std_deg must be None or > 0"):
        laps_from_waypoints(t, np.full(t.size, 2.0), wt, wxy, h2, max_heading_std_deg=-1.0)


def test_pool_laps_rows_and_sums():
    laps = [Lap(10.0, 14, 1.7), Lap(10.0, 14, 1.72), Lap(12.0, 12, 2.2), Lap(12.0, 12, 2.25), Lap(11.0, 13, 1.95),
            Lap(11.0, 13, 1.9)]
    rows = pool_laps(laps, max_rows=3, min_row_m=20.0)
    assert len(rows) == 3
    assert [r.steps for r in rows] == [28, 26, 24]
    assert sum(r.distance_m for r in rows) == pytest.approx(66.0)
    assert rows[0].cadence_hz < rows[1].cadence_hz < rows[2].cadence_hz
    assert len(pool_laps(laps, max_rows=3, min_row_m=40.0)) == 1
    with pytest.raises(ValueError, match="max_rows must be"):
        pool_laps(laps, max_rows=0)


def test_calibrate_from_synthetic_waypoints_recovers_stride():
    true = fit_profile([(100, 140, 80.0)], name="true")  # 0.714 m at 1.75 Hz
    w = synthesize_walk([(0, 0), (0, 20), (15, 20), (15, 0), (0, 0)], 100 / 80.0, profile=true, seed=4)
    prof, rep = calibrate_profile([w.recording], name="cal")
    assert len(rep.laps) == 4
    stride = sum(r.distance_m for r in prof.rows) / sum(r.steps for r in prof.rows)
    assert stride == pytest.approx(100 / 140, rel=0.02)


def test_calibrate_known_distance_and_errors():
    w = synthesize_walk([(0, 0), (0, 50)], 1.3, seed=6, include=("accelerometer",))
    prof, _ = calibrate_profile([w.recording], distance_m=50.0, name="lap", height_m=1.7, sex="f")
    assert prof.height_m == 1.7 and prof.sex == "f" and len(prof.rows) == 1
    assert prof.rows[0].stride_m == pytest.approx(float(np.mean(w.stride_m)), rel=0.02)
    import dataclasses

    from pdr.recording import GroundTruth

    bare = dataclasses.replace(w.recording, truth=GroundTruth())
    with pytest.raises(DataError, match="no waypoint ground truth"):
        calibrate_profile([bare])
    with pytest.raises(ValueError, match="distance_m must be > 0"):
        calibrate_profile([w.recording], distance_m=-1.0)
    with pytest.raises(ValueError, match="smooth_steps must be an integer"):
        calibrate_profile([w.recording], smooth_steps=0)


def test_known_distance_that_does_not_fit_a_walk_names_it():
    """One lap per recording: a --distance-m far from a walk's length names that walk (not a pooled row)."""
    import dataclasses

    w = synthesize_walk([(0, 0), (0, 50)], 1.3, seed=6, include=("accelerometer",))
    short = synthesize_walk([(0, 0), (0, 12)], 1.3, seed=7, include=("accelerometer",))
    other = dataclasses.replace(short.recording, source="short_walk.txt")
    with pytest.raises(DataError, match=r"stride of \d+\.\d\d m, outside the plausible 0.2-2.5 m") as e:
        calibrate_profile([w.recording, other], distance_m=50.0)
    assert str(e.value).startswith("short_walk.txt: ") and "--distance-m" in str(e.value)


def test_calibration_cadence_is_the_smoothed_one_the_pipeline_uses():
    from pdr.pipeline import smooth_cadence
    from pdr.steps import detect_steps_in

    w = synthesize_walk([(0, 0), (0, 60)], 1.3, seed=9, rhythm_variability=0.05, include=("accelerometer",))
    steps = detect_steps_in(w.recording)
    for n in (1, 9):
        prof, _ = calibrate_profile([w.recording], distance_m=60.0, smooth_steps=n)
        want = float(np.nanmedian(smooth_cadence(steps.cadence_hz, n)))
        assert prof.rows[0].cadence_hz == pytest.approx(want, rel=1e-3)


def test_straight_only_calibration_skips_curved_segments():
    true = fit_profile([(100, 140, 80.0)], name="true")
    # a quarter circle between two waypoints: its steps turn by 90°, the chord is shorter than the walk
    arc = [(10 * math.sin(a), 10 * math.cos(a)) for a in np.linspace(0, math.pi / 2, 12)]
    path = [(0.0, -20.0), (0.0, 0.0)] + arc[1:]
    w = synthesize_walk(path, 1.25, profile=true, seed=5)
    wt = w.recording.truth.waypoints_t_s
    wxy = w.recording.truth.waypoints_xy_m
    import dataclasses

    from pdr.recording import GroundTruth

    keep = [0, 1, len(wt) - 1]  # one straight segment, one curved
    rec = dataclasses.replace(w.recording, truth=GroundTruth(waypoints_t_s=wt[keep], waypoints_xy_m=wxy[keep]))
    _, rep_all = calibrate_profile([rec])
    _, rep_str = calibrate_profile([rec], max_heading_std_deg=20.0)
    assert len(rep_all.laps) == 2 and rep_all.skipped_curved == 0
    assert len(rep_str.laps) == 1 and rep_str.skipped_curved == 1
