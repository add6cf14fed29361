"""GPS (Sensor Logger ``Location.csv``) as noisy waypoint truth, and stride calibration from it."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import shared_path

from pdr.calibration import calibrate_profile, douglas_peucker, straight_gps_segments
from pdr.errors import ClipsWarning, DataError
from pdr.formats import load_recording
from pdr.formats import sensor_logger
from pdr.formats.sensor_logger import M_PER_DEG, gps_to_local_m
from pdr.formats.writers import write_sensor_logger
from pdr.pipeline import run_pdr
from pdr.stride import fit_profile
from pdr.synth import synthesize_walk

LAT0, LON0 = 47.4072629, 8.5104485


def to_latlon(xy_m):
    """Inverse of the loader's equirectangular projection about (LAT0, LON0)."""
    xy = np.asarray(xy_m, float)
    return LAT0 + xy[:, 1] / M_PER_DEG, LON0 + xy[:, 0] / (M_PER_DEG * np.cos(np.radians(LAT0)))


def gps_fixes(w, rate_hz=1.0, sigma_m=0.0, seed=0):
    """(n, 4) fixes (t, lat, lon, accuracy 4 m) sampled from a synthetic walk's true track."""
    t = np.arange(w.truth_t_s[0], w.truth_t_s[-1], 1.0 / rate_hz)
    xy = np.column_stack([np.interp(t, w.truth_t_s, w.truth_xy_m[:, k]) for k in range(2)])
    xy = xy + np.random.default_rng(seed).normal(0.0, sigma_m, xy.shape)
    lat, lon = to_latlon(xy)
    return np.column_stack([t, lat, lon, np.full(len(t), 4.0)]), xy


@pytest.fixture(scope="module")
def walk():
    true = fit_profile([(100.0, 140, 80.0)], name="true")  # 0.714 m at 1.75 Hz
    route = [(0, 0), (0, 80), (60, 80), (60, 0), (0, 0), (0, 80), (60, 80)]
    return synthesize_walk(route, 100 / 80.0, profile=true, seed=3, fs_hz=50.0, pause_s=5.0,
                           include=("accelerometer", "gyroscope", "magnetometer"))


def test_location_csv_becomes_waypoints_in_metres(walk, tmp_path):
    fixes, xy = gps_fixes(walk)
    fixes[[3, 40, 41], 3] = 25.0  # coarse fixes: dropped
    fixes[50, 1] = np.nan  # a NaN row: dropped
    folder = write_sensor_logger(walk.recording, tmp_path / "export", location=fixes)
    with pytest.warns(ClipsWarning, match=r"Location\.csv:5: dropped 4 of \d+ GPS fixes \(3 with horizontal "
                                          r"accuracy worse than 10 m, 1 with a NaN"):
        rec = load_recording(folder)
    keep = np.ones(len(fixes), bool)
    keep[[3, 40, 41, 50]] = False
    assert rec.meta["truth_source"] == "gps"
    assert rec.meta["location_samples"] == str(len(fixes))
    assert rec.truth.kinds == ("waypoints",)
    np.testing.assert_allclose(rec.truth.waypoints_t_s, fixes[keep, 0], atol=1e-6)
    # metres about the first kept fix, x east, y north (10 significant digits of a degree: ~1 mm)
    np.testing.assert_allclose(rec.truth.waypoints_xy_m, xy[keep] - xy[0], atol=0.01)
    # a looser accuracy threshold keeps the coarse fixes
    with pytest.warns(ClipsWarning, match=r"dropped 1 of"):
        rec2 = sensor_logger.load(folder, gps_max_accuracy_m=30.0)
    assert len(rec2.truth.waypoints_t_s) == len(fixes) - 1
    with pytest.raises(ValueError, match="gps_max_accuracy_m must be > 0 metres"):
        sensor_logger.load(folder, gps_max_accuracy_m=0.0)


def test_gps_to_local_m_equirectangular():
    xy = gps_to_local_m([LAT0, LAT0 + 1e-3, LAT0], [LON0, LON0, LON0 + 1e-3], LAT0, LON0)
    np.testing.assert_allclose(xy, [[0, 0], [0, 111.31949], [111.31949 * np.cos(np.radians(LAT0)), 0]], atol=1e-6)


def test_unreadable_location_csv_is_skipped_with_a_warning(walk, tmp_path):
    folder = write_sensor_logger(walk.recording, tmp_path / "export")
    (folder / "Location.csv").write_text("time,seconds_elapsed,speed\n1,0.1,0.5\n2,0.2,0.5\n")
    with pytest.warns(ClipsWarning, match="Location.csv skipped, no GPS truth: missing GPS column"):
        rec = load_recording(folder)
    assert rec.truth.kinds == () and "truth_source" not in rec.meta
    assert rec.meta["location_samples"] == "2"


def test_douglas_peucker_and_straight_segments():
    # an L of 40 m north then 30 m east, fixes every metre, plus 0.5 m of zig-zag
    y = np.arange(0.0, 41.0)
    x = np.arange(1.0, 31.0)
    xy = np.vstack([np.column_stack([0.5 * (np.arange(y.size) % 2), y]), np.column_stack([x, np.full(x.size, 40.0)])])
    t = np.arange(len(xy), dtype=float)
    v = douglas_peucker(xy, 2.0)
    assert list(v) == [0, 40, 70]
    ab, d, sk = straight_gps_segments(t, xy, tolerance_m=2.0, min_length_m=25.0, smooth_s=0.0)
    np.testing.assert_allclose(ab, [[0, 40], [40, 70]])
    np.testing.assert_allclose(d, [40.0, 30.0], atol=0.01)
    assert sk == {"short": 0, "back": 0}
    ab, d, sk = straight_gps_segments(t, xy, tolerance_m=2.0, min_length_m=35.0, smooth_s=0.0)
    assert len(d) == 1 and sk["short"] == 1
    # averaged over 4 s: measured 2 s inside each end, where the average is back on the line
    ab, d, sk = straight_gps_segments(t, xy, tolerance_m=2.0, min_length_m=20.0, smooth_s=4.0)
    np.testing.assert_allclose(ab, [[2, 38], [42, 68]])
    np.testing.assert_allclose(d, [36.0, 26.0], atol=0.3)
    # 30 m forward, 6 m back, 30 m forward on one line: within the tolerance of the chord, but not one lap
    u = np.concatenate([np.arange(0.0, 30.0), np.arange(30.0, 24.0, -1.0), np.arange(24.0, 55.0)])
    line = np.column_stack([np.zeros(u.size), u])
    ab, d, sk = straight_gps_segments(np.arange(u.size, dtype=float), line, tolerance_m=3.0)
    assert len(d) == 0 and sk["back"] == 1
    with pytest.raises(ValueError, match="tolerance_m must be > 0 metres, got 0"):
        straight_gps_segments(t, xy, tolerance_m=0.0)
    with pytest.raises(ValueError, match="t_s has 3 times but xy_m 71"):
        straight_gps_segments(t[:3], xy)


def test_calibrate_from_noisy_gps_recovers_stride(walk, tmp_path):
    fixes, _ = gps_fixes(walk, sigma_m=1.5, seed=11)
    folder = write_sensor_logger(walk.recording, tmp_path / "export", location=fixes)
    rec = load_recording(folder)
    prof, rep = calibrate_profile([rec], name="gps")
    assert 5 <= len(rep.laps) <= 7  # the six legs of ≥ 60 m (a corner may split one)
    stride = sum(r.distance_m for r in prof.rows) / sum(r.steps for r in prof.rows)
    true_stride = walk.distance_m / walk.step_count
    assert stride == pytest.approx(true_stride, rel=0.03)
    assert all(r.distance_m >= 100.0 for r in prof.rows)  # gps_min_row_m
    # treated as surveyed waypoints, the 1 Hz fixes (~1.25 m apart) give no segment at all
    with pytest.raises(DataError, match="no usable segment"):
        calibrate_profile([rec], gps=False)
    with pytest.raises(ValueError, match="gps_min_row_m must be >= 0"):
        calibrate_profile([rec], gps_min_row_m=-1.0)


def test_real_sensorlogger_eth_gps_calibration():
    p = shared_path("sensorlogger-eth", "data", "2023-03-17_15-50-47")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        rec = load_recording(p)
    assert any("dropped 125 of 1091 GPS fixes" in str(x.message) for x in w)
    assert rec.meta["truth_source"] == "gps" and len(rec.truth.waypoints_t_s) == 966
    xy = rec.truth.waypoints_xy_m
    assert 550 < np.sum(np.hypot(*np.diff(xy, axis=0).T)) < 720  # README: ~694 m by GPS (all fixes)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prof, rep = calibrate_profile([rec], name="eth")
        res = run_pdr(rec, prof)
    assert len(rep.laps) >= 6
    stride = sum(r.distance_m for r in prof.rows) / sum(r.steps for r in prof.rows)
    assert 0.6 < stride < 0.8
    # self-consistency at a loose bound: PDR distance over the straight pieces vs their chords
    ab, seg_m, _ = straight_gps_segments(rec.truth.waypoints_t_s, xy)
    d = sum(float(res.stride_m[(res.steps.t_s >= a) & (res.steps.t_s < b)].sum()) for a, b in ab)
    assert d == pytest.approx(seg_m.sum(), rel=0.05)
    # and over the whole GPS span vs the polyline of the kept fixes
    t = rec.truth.waypoints_t_s
    d_all = float(res.stride_m[(res.steps.t_s >= t[0]) & (res.steps.t_s <= t[-1])].sum())
    assert d_all == pytest.approx(np.sum(np.hypot(*np.diff(xy, axis=0).T)), rel=0.10)
