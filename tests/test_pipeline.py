"""run_pdr on synthetic walks with exact ground truth, and on one real ILC walk (loose bounds)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from pdr.errors import ClipsWarning, DataError
from pdr.pipeline import run_pdr, smooth_cadence, stride_per_step
from pdr.stride import fit_profile, static_stride_m
from pdr.synth import synthesize_walk

from conftest import shared_path

TABLE1_MALE = fit_profile([(100, 127, 74.5), (100, 84, 44.7), (100, 71, 31.9)], name="table1-male",
                          height_m=5.83 * 0.3048, sex="m")
SQUARE = [(0, 0), (0, 30), (25, 30), (25, 0), (5, 0)]


@pytest.mark.parametrize("placement", ["hand", "pocket", "bag", "armband"])
def test_square_walk_turns_and_shape(placement):
    w = synthesize_walk(SQUARE, 1.3, placement=placement, seed=3)
    res = run_pdr(w.recording, height_m=1.75, sex="m")
    assert abs(len(res.steps.t_s) - w.step_count) <= max(1, round(0.01 * w.step_count))
    # three right turns of 90°, each within a few degrees and near its true time
    assert len(res.turns) == 3
    np.testing.assert_allclose(res.turns.delta_deg, w.turn_delta_deg, atol=5.0)
    np.testing.assert_allclose(res.turns.t_s, w.turn_t_s, atol=1.5)
    assert res.track.x_m[0] == 0 and res.track.y_m[0] == 0
    # path length is cut every 2 m; on a straight leg the chord is 2 m up to the gait sway
    assert res.displacements and all(1.9 < d.length_m <= 2.0 + 1e-9 for d in res.displacements[:5])
    assert len(res.displacements) == int(res.distance_m // 2.0)
    if placement == "hand":  # phone top edge = walking direction: the shape is right in absolute terms
        scale = res.distance_m / w.distance_m
        end = np.array([res.track.x_m[-1], res.track.y_m[-1]]) / scale
        assert np.hypot(*(end - w.truth_xy_m[-1])) < 0.05 * w.distance_m
        assert abs((res.displacements[0].heading_deg + 180) % 360 - 180) < 5.0


def test_straight_walk_has_no_turns_and_static_stride():
    w = synthesize_walk([(0, 0), (60, 0)], 1.2, seed=5, mag_noise_ut=2.0)
    res = run_pdr(w.recording, sex="f")
    assert len(res.turns) == 0
    assert res.stride_source == "static"
    np.testing.assert_allclose(res.stride_m, static_stride_m(None, "f"))
    np.testing.assert_allclose(res.speed_mps, res.stride_m * res.steps.cadence_hz)
    h = np.degrees(res.step_heading_rad[5:-5])
    assert np.all(np.abs(((h - 90 + 180) % 360) - 180) < 6)


@pytest.mark.parametrize("i", [0, 1, 2])
def test_profile_beats_static_stride_at_three_speeds(i):
    """The shape of Tables I-II: profile error ≤ 2 % of distance, static stride tens of %."""
    from pdr.calibration import calibrate_profile

    speeds = [r.speed_mps for r in TABLE1_MALE.rows]
    laps = [synthesize_walk([(0, 0), (0, 100)], v, profile=TABLE1_MALE, seed=10 + k).recording
            for k, v in enumerate(speeds)]
    prof, _ = calibrate_profile(laps, distance_m=100.0, name="cal", sex="m")
    w = synthesize_walk([(0, 0), (0, 40), (30, 40), (30, 70)], speeds[i], profile=TABLE1_MALE, seed=200 + i)
    rp = run_pdr(w.recording, prof)
    rs = run_pdr(w.recording, None, height_m=TABLE1_MALE.height_m, sex="m")
    assert abs(rp.distance_m - w.distance_m) <= 0.02 * w.distance_m
    if i > 0:  # fast and run: the statistical stride is far too short
        assert (w.distance_m - rs.distance_m) >= 0.30 * w.distance_m


def test_magnetic_disturbance_does_not_bend_the_track():
    dist = [(0.0, 25.0, 3.0, (30.0, -20.0, 15.0))]
    w = synthesize_walk([(0, 0), (0, 50)], 1.3, seed=8, mag_disturbance=dist, include=("accelerometer", "gyroscope", "magnetometer"))
    res = run_pdr(w.recording, heading_options={"measurement": "compass"})
    assert len(res.turns) == 0
    assert abs(res.track.x_m[-1]) < 0.05 * res.distance_m


def test_smooth_cadence_and_stride_sources():
    c = np.array([1.8, 1.8, 3.0, 1.8, 1.8, np.nan, 1.8])
    np.testing.assert_allclose(smooth_cadence(c, 5), 1.8)
    s, src = stride_per_step(np.full(4, 1.7046), TABLE1_MALE)
    assert src == "profile" and s[0] == pytest.approx(100 / 127, rel=1e-3)
    s, src = stride_per_step(np.full(2, 1.8), None, 1.777, "m")
    assert src == "static" and s[0] == pytest.approx(0.737, abs=1e-3)


def test_accelerometer_only_warns_and_walks_north():
    w = synthesize_walk([(0, 0), (20, 0)], 1.3, seed=2, include=("accelerometer",))
    with pytest.warns(UserWarning, match="drawn due north"):
        res = run_pdr(w.recording)
    assert res.heading is None and np.allclose(res.track.x_m, 0)
    assert res.track.y_m[-1] == pytest.approx(res.distance_m)


def test_too_short_recording_is_a_warning_and_the_work_goes_on():
    """Under 5 s a recording is still valid (a member who barely moved): warned, not refused."""
    w = synthesize_walk([(0, 0), (3, 0)], 1.3, seed=2)
    with pytest.warns(ClipsWarning, match="too short to hold a walk"):
        res = run_pdr(w.recording)
    assert res.distance_m <= 3.0 * 1.25


def test_real_ilc_walk_loose():
    p = shared_path("ilc20", "data", "site2", "F4", "path_data_files", "5dd3bbcb44333f00067aa7fa.txt")
    from pdr.formats import load_recording

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = load_recording(p)
    res = run_pdr(rec)
    wxy = rec.truth.waypoints_xy_m
    length = float(np.sum(np.hypot(*np.diff(wxy, axis=0).T)))
    assert abs(res.distance_m - length) < 0.25 * length
    wt = rec.truth.waypoints_t_s
    dx = np.interp(wt[-1], res.track.t_s, res.track.x_m) - np.interp(wt[0], res.track.t_s, res.track.x_m)
    dy = np.interp(wt[-1], res.track.t_s, res.track.y_m) - np.interp(wt[0], res.track.t_s, res.track.y_m)
    truth = wxy[-1] - wxy[0]
    ang = math.degrees(abs((math.atan2(dx, dy) - math.atan2(*truth) + math.pi) % (2 * math.pi) - math.pi))
    assert ang < 15.0


def _end_error_frac(w, res):
    """End-point error of the estimated heading with the true strides, as a fraction of the path."""
    h = res.heading.at(w.step_times_s)
    wp = w.recording.truth.waypoints_xy_m
    x, y = np.sum(w.stride_m * np.sin(h)), np.sum(w.stride_m * np.cos(h))
    return math.hypot(x - (wp[-1, 0] - wp[0, 0]), y - (wp[-1, 1] - wp[0, 1])) / w.distance_m


def test_swinging_phone_compass_only_smoother_beats_causal_filter():
    # the phone swings ±35° in the hand: the compass swings with it, the gyroscope follows exactly
    path = [(0, 0), (0, 40), (30, 40), (30, 10), (60, 10)]
    w = synthesize_walk(path, 1.3, placement="swinging", seed=4, gyro_bias_rads=0.003,
                        include=("accelerometer", "gyroscope", "magnetometer"))
    sm = run_pdr(w.recording)
    fu = run_pdr(w.recording, heading_source="fused")
    assert sm.heading.source == "smoothed" and fu.heading.source == "fused"
    err_sm = np.degrees(np.abs(((sm.heading.at(w.truth_t_s) - np.radians(w.heading_deg)) + math.pi)
                               % (2 * math.pi) - math.pi))
    assert np.median(err_sm) < 6.0
    assert _end_error_frac(w, sm) < 0.08
    assert _end_error_frac(w, fu) > 2 * _end_error_frac(w, sm)


def test_real_ilc_smoother_not_worse_than_causal_filter():
    # walk 9 of site2/F4 (sorted): the rotation vector drifts by ~40° for half a minute mid-walk
    p = shared_path("ilc20", "data", "site2", "F4", "path_data_files")
    import glob
    import os

    from pdr.formats import load_recording

    files = sorted(glob.glob(os.path.join(p, "*.txt")))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = load_recording(files[9])
    wt, wxy = rec.truth.waypoints_t_s, rec.truth.waypoints_xy_m
    errs = {}
    for src in ("smoothed", "fused"):
        res = run_pdr(rec, heading_source=src)
        px = np.interp(wt, res.track.t_s, res.track.x_m)
        py = np.interp(wt, res.track.t_s, res.track.y_m)
        errs[src] = math.hypot(px[-1] - px[0] - (wxy[-1, 0] - wxy[0, 0]), py[-1] - py[0] - (wxy[-1, 1] - wxy[0, 1]))
    assert errs["smoothed"] <= errs["fused"]
