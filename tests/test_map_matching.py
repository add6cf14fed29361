"""Map-aided dead reckoning (pdr.map_matching): synthetic corridors with exact ground truth."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import shared_path
from pdr.errors import ClipsWarning
from pdr.map_matching import (MatchedTrack, WalkableMask, map_match, segment_cells_reference, segment_walkable,
                              segment_walkable_reference, systematic_resample)

CELL = 0.5


def rect_mask(rects, size_m=(50.0, 50.0), cell_m=CELL, origin=(0.0, 0.0)):
    """A mask with the given (x0, x1, y0, y1) rectangles walkable (cell centres inside)."""
    cols, rows = int(size_m[0] / cell_m), int(size_m[1] / cell_m)
    cx = origin[0] + (np.arange(cols) + 0.5) * cell_m
    cy = origin[1] + (rows - np.arange(rows) - 0.5) * cell_m
    X, Y = np.meshgrid(cx, cy)
    w = np.zeros((rows, cols), bool)
    for x0, x1, y0, y1 in rects:
        w |= (X >= x0) & (X <= x1) & (Y >= y0) & (Y <= y1)
    return WalkableMask(w, cell_m, origin[0], origin[1])


# An L: 2 m wide corridor east from (5, 5) to (33, 5), then north to (33, 33)
L_MASK = rect_mask([(4, 34, 4, 6), (32, 34, 4, 34)])


def l_walk(n1=40, n2=40, stride=0.7):
    h = np.r_[np.full(n1, math.pi / 2), np.zeros(n2)]
    s = np.full(n1 + n2, stride)
    t = np.arange(n1 + n2) * 0.55
    return t, s, h


def test_l_corridor_corrects_a_30_degree_offset_and_stride_error():
    t, s, h = l_walk()
    off = math.radians(30.0)
    # the phone reads 30° anticlockwise of the walking direction, strides 8 % too long
    mt = map_match(t, s * 1.08, h - off, L_MASK, (5.0, 5.0), seed=1)
    assert isinstance(mt, MatchedTrack) and len(mt) == len(t) + 1
    # truth: corner (33, 5) after 40 steps, end (33, 33)
    assert math.hypot(mt.x_m[40] - 33.0, mt.y_m[40] - 5.0) < 1.0
    assert math.hypot(mt.x_m[-1] - 33.0, mt.y_m[-1] - 33.0) < 1.5
    assert abs(mt.heading_offset_deg[-1] - 30.0) < 4.0
    assert abs(mt.stride_scale[-1] - 1 / 1.08) < 0.04
    assert mt.recovered_steps == ()
    # every smoothed point is on walkable ground
    assert L_MASK.is_walkable(mt.x_m, mt.y_m).all()
    # without the map, the same walk ends far away
    dr_end = np.array([5.0, 5.0]) + np.sum(np.column_stack([np.sin(h - off), np.cos(h - off)]) * (s * 1.08)[:, None], 0)
    assert math.hypot(dr_end[0] - 33.0, dr_end[1] - 33.0) > 10.0


def test_same_seed_same_track_other_seed_differs():
    t, s, h = l_walk()
    a = map_match(t, s, h - 0.3, L_MASK, (5, 5), seed=7, n_particles=300)
    b = map_match(t, s, h - 0.3, L_MASK, (5, 5), seed=7, n_particles=300)
    c = map_match(t, s, h - 0.3, L_MASK, (5, 5), seed=8, n_particles=300)
    np.testing.assert_array_equal(a.x_m, b.x_m)
    np.testing.assert_array_equal(a.heading_deg, b.heading_deg)
    assert not np.array_equal(a.x_m, c.x_m)


def test_ensemble_is_the_mean_of_its_runs():
    """n_runs = K: run r has seed K·seed + r; positions, stride scale and stride are the means of
    the runs, angles their circular means, the covariance the pooled spread (module notes)."""
    t, s, h = l_walk()
    k, seed = 3, 2
    ens = map_match(t, s, h - 0.4, L_MASK, (5, 5), seed=seed, n_runs=k, n_particles=300)
    runs = [map_match(t, s, h - 0.4, L_MASK, (5, 5), seed=k * seed + r, n_particles=300) for r in range(k)]
    assert ens.n_runs == k and ens.n_particles == 300 and all(r.n_runs == 1 for r in runs)
    assert not np.allclose(runs[0].x_m, runs[1].x_m)  # the runs differ
    xs, ys = np.array([r.x_m for r in runs]), np.array([r.y_m for r in runs])
    np.testing.assert_allclose(ens.x_m, xs.mean(0), atol=1e-12)
    np.testing.assert_allclose(ens.y_m, ys.mean(0), atol=1e-12)
    np.testing.assert_allclose(ens.stride_scale, np.mean([r.stride_scale for r in runs], 0), atol=1e-12)
    np.testing.assert_allclose(ens.stride_m, np.mean([r.stride_m for r in runs], 0), atol=1e-12)
    np.testing.assert_allclose(ens.alive_fraction, np.mean([r.alive_fraction for r in runs], 0), atol=1e-12)
    for name in ("heading_deg", "heading_offset_deg"):
        a = np.radians([getattr(r, name) for r in runs])
        mean = np.degrees(np.arctan2(np.sin(a).mean(0), np.cos(a).mean(0)))
        np.testing.assert_allclose(np.mod(getattr(ens, name) - mean + 180, 360) - 180, 0, atol=1e-9)
    # pooled covariance at one row, written out: mean of the runs' covariances + spread of their means
    i = 50
    p = np.column_stack([xs[:, i], ys[:, i]])
    d = p - p.mean(0)
    cov = np.mean([r.cov_m2[i] for r in runs], 0) + d.T @ d / k
    np.testing.assert_allclose(ens.cov_m2[i], cov, atol=1e-12)
    # one run is the single filter itself
    one = map_match(t, s, h - 0.4, L_MASK, (5, 5), seed=5, n_runs=1, n_particles=300)
    np.testing.assert_array_equal(one.x_m, map_match(t, s, h - 0.4, L_MASK, (5, 5), seed=5, n_particles=300).x_m)


def test_ensemble_heading_is_closer_to_the_posterior_mean_than_one_run():
    """In an open room the walls hardly constrain a straight walk's rotation: each run's smoothed
    track is one draw from a wide posterior (centred on the truth here: the sensor is exact), and
    the mean of four runs is nearer the truth than the median run."""
    mask = rect_mask([(5, 25, 2, 34)])  # a room of 20 m × 32 m
    n = 40
    t, s, h = np.arange(n) * 0.55, np.full(n, 0.7), np.zeros(n)  # 28 m due north from (15, 4)

    def err_deg(mt):
        return abs(math.degrees(math.atan2(mt.x_m[-1] - mt.x_m[0], mt.y_m[-1] - mt.y_m[0])))

    k = 4
    ens, median_run = [], []
    for seed in range(6):
        ens.append(err_deg(map_match(t, s, h, mask, (15, 4), seed=seed, n_runs=k, n_particles=500)))
        runs = [err_deg(map_match(t, s, h, mask, (15, 4), seed=k * seed + r, n_particles=500)) for r in range(k)]
        median_run.append(float(np.median(runs)))
        # the ensemble's displacement is the mean of the runs': its angle is within their mean error
        assert ens[-1] <= np.mean(runs) + 0.05
    assert np.mean(ens) < 0.7 * np.mean(median_run)


def test_fixed_lag_smoother():
    t, s, h = l_walk()
    off = math.radians(30.0)
    full = map_match(t, s, h - off, L_MASK, (5.0, 5.0), seed=3, smoother_lag_steps=None)
    short = map_match(t, s, h - off, L_MASK, (5.0, 5.0), seed=3)  # 80 steps < 1.5 L: the whole walk
    np.testing.assert_array_equal(full.x_m, short.x_m)
    np.testing.assert_array_equal(full.heading_offset_deg, short.heading_offset_deg)
    lag = map_match(t, s, h - off, L_MASK, (5.0, 5.0), seed=3, smoother_lag_steps=10)
    assert lag.x_m.shape == full.x_m.shape and np.all(np.isfinite(lag.x_m))
    # same filter, so the same end (the last rows are smoothed with the final particles either way)
    assert lag.x_m[-1] == full.x_m[-1] and lag.y_m[-1] == full.y_m[-1]
    assert math.hypot(lag.x_m[40] - 33.0, lag.y_m[40] - 5.0) < 1.5
    assert L_MASK.is_walkable(lag.x_m, lag.y_m).mean() > 0.95
    with pytest.raises(ValueError, match=r"smoother_lag_steps must be None or an integer in \[10, 100000\], got 5"):
        map_match(t, s, h, L_MASK, (5, 5), smoother_lag_steps=5)


def test_start_outside_the_walkable_area_raises():
    t, s, h = l_walk()
    with pytest.raises(ValueError, match=r"start_xy_m = \(20.00, 20.00\) m is not in a walkable cell.*nearest walkable"):
        map_match(t, s, h, L_MASK, (20.0, 20.0))
    with pytest.raises(ValueError, match="start_xy_m must be a pair"):
        map_match(t, s, h, L_MASK, "here")


@pytest.mark.parametrize("kw, msg", [
    ({"n_particles": 5}, r"n_particles must be an integer in \[10, 100000\], got 5"),
    ({"start_sigma_m": -1.0}, r"start_sigma_m must be in \[0, 50\], got -1.0"),
    ({"heading_offset_sigma_deg": 400.0}, r"heading_offset_sigma_deg must be in \[0, 180\]"),
    ({"wall_likelihood": 1.0}, r"wall_likelihood must be in \[0, 1\)"),
    ({"resample_threshold": float("nan")}, r"resample_threshold must be in \[0, 1\]"),
    ({"n_runs": 0}, r"n_runs must be an integer in \[1, 64\], got 0"),
    ({"n_runs": 2.0}, r"n_runs must be an integer in \[1, 64\], got 2.0"),
    ({"seed": -1}, r"seed must be a non-negative integer, got -1"),
])
def test_parameters_are_validated(kw, msg):
    t, s, h = l_walk()
    with pytest.raises(ValueError, match=msg):
        map_match(t, s, h, L_MASK, (5, 5), **kw)


def test_array_checks():
    with pytest.raises(ValueError, match="equal lengths"):
        map_match([0, 1], [0.7], [0.0, 0.0], L_MASK, (5, 5))
    with pytest.raises(ValueError, match=r"stride_m must be finite and within \[0, 5\] m"):
        map_match([0, 1], [0.7, 9.0], [0.0, 0.0], L_MASK, (5, 5))
    with pytest.raises(ValueError, match="non-decreasing"):
        map_match([1, 0], [0.7, 0.7], [0.0, 0.0], L_MASK, (5, 5))
    with pytest.raises(ValueError, match="must be a non-empty 2-D array"):
        WalkableMask(np.zeros(3, bool))
    with pytest.raises(ValueError, match=r"cell_m must be in \[0.01, 100\] m"):
        WalkableMask(np.ones((2, 2), bool), cell_m=0.0)


def test_all_particles_die_recovers_and_warns():
    """A dead end: the corridor stops at x = 20 but the walk goes on east; the filter keeps going
    (dead reckoning without the map) and lands in the room that the walk reaches."""
    mask = rect_mask([(4, 20, 4, 6), (24, 40, 0, 10)])
    n = 40
    t = np.arange(n) * 0.5
    with pytest.warns(ClipsWarning, match=r"did not fit the floor plan at \d+ of 40 steps"):
        mt = map_match(t, np.full(n, 0.7), np.full(n, math.pi / 2), mask, (5, 5), seed=2, n_particles=200,
                       heading_offset_sigma_deg=5.0, wall_likelihood=0.0)
    assert 0 < len(mt.recovered_steps) < n
    assert np.all(np.isfinite(mt.x_m)) and np.all(np.isfinite(mt.y_m))
    # the walk (truth: x = 5 + 40 · 0.7 = 33) ends in the room, on walkable ground; the particles
    # that outlived the dead end are the short-stride ones, so it may fall short, not beyond
    assert mask.is_walkable(mt.x_m[-1], mt.y_m[-1])
    assert 24.0 < mt.x_m[-1] < 34.0


def test_soft_walls_carry_the_walk_past_a_dead_end_without_a_recovery():
    mask = rect_mask([(4, 20, 4, 6), (24, 40, 0, 10)])
    n = 40
    t = np.arange(n) * 0.5
    mt = map_match(t, np.full(n, 0.7), np.full(n, math.pi / 2), mask, (5, 5), seed=2, n_particles=200,
                   heading_offset_sigma_deg=5.0, wall_likelihood=0.3)
    assert mt.recovered_steps == ()
    assert mt.alive_fraction.min() < 0.31  # (nearly) every particle in the wall: weight factor λ = 0.3
    assert mask.is_walkable(mt.x_m[-1], mt.y_m[-1])


def test_empty_walk():
    mt = map_match([], [], [], L_MASK, (5, 5), t0_s=3.0)
    assert len(mt) == 1 and mt.t_s[0] == 3.0 and mt.x_m[0] == pytest.approx(5.0, abs=2.0)


def test_a_wall_between_two_steps_is_seen_even_when_both_ends_are_walkable():
    # two rooms separated by a 0.5 m wall at x in [10, 10.5)
    mask = rect_mask([(0, 9.9, 0, 20), (10.6, 20, 0, 20)], size_m=(20, 20))
    assert mask.is_walkable(9.8, 5) and mask.is_walkable(10.7, 5)
    assert not segment_walkable(mask, [9.8], [5.0], [10.7], [5.0])[0]
    assert segment_walkable(mask, [9.0], [5.0], [9.8], [5.3])[0]


def test_segment_cells_reference_walks_through_every_cell():
    mask = WalkableMask(np.ones((10, 10), bool), 1.0, 0.0, 0.0)
    cells = segment_cells_reference(mask, 0.3, 0.2, 3.7, 1.9)
    # from (row 9, col 0) to (row 8, col 3), 4-connected steps
    assert cells[0] == (9, 0) and cells[-1] == (8, 3)
    assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 for a, b in zip(cells, cells[1:]))
    assert len(cells) == 1 + 3 + 1


coord = st.floats(min_value=-1.0, max_value=13.0, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(coord, coord, coord, coord), min_size=1, max_size=20),
       st.integers(min_value=0, max_value=2**31 - 1))
def test_vectorised_wall_test_agrees_with_the_reference(segs, seed):
    rng = np.random.default_rng(seed)
    # odd origin so that no generated coordinate lies exactly on a grid line (general position)
    mask = WalkableMask(rng.random((12, 12)) < 0.7, 1.0, 0.0123456789, -0.0234567891)
    a = np.array(segs, float)
    fast = segment_walkable(mask, a[:, 0], a[:, 1], a[:, 2], a[:, 3])
    ref = segment_walkable_reference(mask, a[:, 0], a[:, 1], a[:, 2], a[:, 3])
    np.testing.assert_array_equal(fast, ref)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(min_value=0.0, max_value=1.0), min_size=1, max_size=50),
       st.integers(min_value=0, max_value=1000))
def test_systematic_resample_keeps_each_particle_about_n_w_times(raw, seed):
    w = np.asarray(raw, float) + 1e-9
    w /= w.sum()
    idx = systematic_resample(w, np.random.default_rng(seed))
    counts = np.bincount(idx, minlength=len(w))
    assert counts.sum() == len(w)
    assert np.all(np.abs(counts - len(w) * w) < 1.0 + 1e-9)



# --- pipeline and command line ----------------------------------------------------------------
L_ROUTE = [(5.0, 5.0), (33.0, 5.0), (33.0, 33.0)]


def l_text_plan() -> str:
    """The L of L_ROUTE as the paper's text grid: 20 x 20 cells of 2 m, one cell wide corridors."""
    g = [["0"] * 20 for _ in range(20)]
    for c in range(2, 17):
        g[17][c] = "1"  # y = 5
    for r in range(3, 18):
        g[r][16] = "1"  # x = 33
    for r in range(20):
        for c in range(20):
            if g[r][c] == "0" and any(0 <= r + a < 20 and 0 <= c + b < 20 and g[r + a][c + b] == "1"
                                      for a in (-1, 0, 1) for b in (-1, 0, 1)):
                g[r][c] = "W"
    return "\n".join("".join(row) for row in g) + "\n"


@pytest.fixture(scope="module")
def l_walk_synth():
    from pdr.synth import synthesize_walk

    return synthesize_walk(L_ROUTE, 1.3, seed=4, t0_s=100.0)


def test_run_pdr_with_a_map_corrects_a_placement_offset(l_walk_synth):
    from pdr.pipeline import run_pdr

    w = l_walk_synth
    opts = {"placement_offset_deg": -30.0}  # the phone is believed 30° off: every heading is wrong by 30°
    plain = run_pdr(w.recording, height_m=1.75, sex="m", heading_options=opts)
    res = run_pdr(w.recording, height_m=1.75, sex="m", heading_options=opts, walkable=L_MASK, start_xy_m=L_ROUTE[0])
    assert plain.frame == "start" and plain.map_matched is None and plain.dead_reckoned is None
    assert res.frame == "floorplan" and res.map_matched is not None
    np.testing.assert_array_equal(res.dead_reckoned.x_m, plain.track.x_m)
    end_plain = np.array(L_ROUTE[0]) + [plain.track.x_m[-1], plain.track.y_m[-1]]
    end_map = np.array([res.track.x_m[-1], res.track.y_m[-1]])
    assert np.hypot(*(end_plain - L_ROUTE[-1])) > 10.0
    assert np.hypot(*(end_map - L_ROUTE[-1])) < 2.0
    assert abs(res.map_matched.heading_offset_deg[-1] - 30.0) < 5.0
    # displacement events of the matched path, every 2 m of it
    assert len(res.displacements) == int(np.sum(np.hypot(np.diff(res.track.x_m), np.diff(res.track.y_m))) // 2.0)
    assert len(res.stride_m) == len(res.steps.t_s) and res.distance_m == pytest.approx(np.sum(res.stride_m))
    with pytest.raises(ValueError, match="walkable and start_xy_m go together"):
        run_pdr(w.recording, walkable=L_MASK)


def test_run_pdr_gives_the_map_matcher_the_slope_prior_heading(l_walk_synth):
    # with a map, the particle filter gets the smoothed heading with slope_prior=True (the gyro's
    # shape; it learns the offset itself); heading and dead_reckoned stay the plain ones
    from pdr.heading import estimate_heading
    from pdr.map_matching import map_match
    from pdr.pipeline import MAP_N_RUNS, run_pdr

    w = l_walk_synth
    opts = {"placement_offset_deg": -30.0}
    res = run_pdr(w.recording, height_m=1.75, sex="m", heading_options=opts, walkable=L_MASK, start_xy_m=L_ROUTE[0])
    t = res.steps.t_s
    plain_h = estimate_heading(w.recording, **opts)
    prior_h = estimate_heading(w.recording, slope_prior=True, **opts)
    assert np.max(np.abs(plain_h.heading_rad - prior_h.heading_rad)) > 1e-6  # the option matters on this walk
    np.testing.assert_array_equal(res.heading.heading_rad, plain_h.heading_rad)
    dr = res.dead_reckoned
    s = np.hypot(np.diff(dr.x_m), np.diff(dr.y_m))  # the plain strides, from the dead-reckoned rows
    # run_pdr averages MAP_N_RUNS runs of the matcher (map_match's n_runs)
    assert MAP_N_RUNS == 4 and res.map_matched.n_runs == MAP_N_RUNS
    expect = map_match(t, s, prior_h.at(t), L_MASK, L_ROUTE[0], t0_s=w.recording.t_start_s, n_runs=MAP_N_RUNS)
    np.testing.assert_allclose(res.map_matched.x_m, expect.x_m, atol=1e-6)
    one = run_pdr(w.recording, height_m=1.75, sex="m", heading_options=opts, walkable=L_MASK, start_xy_m=L_ROUTE[0],
                  map_options={"n_runs": 1})
    np.testing.assert_allclose(one.map_matched.x_m, map_match(t, s, prior_h.at(t), L_MASK, L_ROUTE[0],
                                                              t0_s=w.recording.t_start_s).x_m, atol=1e-6)
    # the caller's own slope_prior is used for both
    off = run_pdr(w.recording, height_m=1.75, sex="m", heading_options={**opts, "slope_prior": False},
                  walkable=L_MASK, start_xy_m=L_ROUTE[0])
    plain_mt = map_match(t, s, plain_h.at(t), L_MASK, L_ROUTE[0], t0_s=w.recording.t_start_s, n_runs=MAP_N_RUNS)
    np.testing.assert_allclose(off.map_matched.x_m, plain_mt.x_m, atol=1e-6)
    assert np.max(np.abs(off.map_matched.x_m - res.map_matched.x_m)) > 1e-6


def _write_csv(path, walk):
    from test_pdr_cli import write_csv

    return write_csv(path, walk)


def test_clips_pdr_floorplan(run_clips, tmp_path, l_walk_synth):
    import json

    rec = _write_csv(tmp_path / "l.csv", l_walk_synth)
    plan = tmp_path / "l.txt"
    plan.write_text(l_text_plan(), encoding="utf-8")
    out = tmp_path / "out"
    code, stdout, err = run_clips("pdr", rec, "--height-m", "1.75", "--sex", "m", "--floorplan", plan,
                                  "--start-xy", "5,5", "--placement-offset-deg", "-30", "--out", out)
    assert code == 0, err
    assert "map-matched on" in stdout and "heading offset +" in stdout
    run = json.loads((out / "run.json").read_text())
    assert abs(run["map_matching"]["heading_offset_deg"] - 30.0) < 6.0
    last = (out / "trajectory.csv").read_text().strip().splitlines()[-1].split(",")
    assert math.hypot(float(last[1]) - 33.0, float(last[2]) - 33.0) < 3.0


@pytest.mark.parametrize("extra, msg", [
    (["--start-xy", "20,20"], r"error: .*l.txt: --start-xy 20,20 is not on walkable ground .*nearest walkable cell centre is"),
    (["--start-xy", "5;5"], r"error: --start-xy '5;5': expected two numbers X,Y"),
    ([], r"error: map-aided dead reckoning needs both --floorplan F and --start-xy X,Y"),
])
def test_clips_pdr_floorplan_errors(run_clips, tmp_path, l_walk_synth, extra, msg):
    import re

    rec = _write_csv(tmp_path / "l.csv", l_walk_synth)
    plan = tmp_path / "l.txt"
    plan.write_text(l_text_plan(), encoding="utf-8")
    code, _, err = run_clips("pdr", rec, "--floorplan", plan, *extra)
    assert code == 2
    assert re.search(msg, err), err
    assert "Traceback" not in err


def test_real_ilc_walk_with_its_floor_plan():
    """One ILC site2/F4 walk: the map-matched end point is closer than the plain one (loose bound)."""
    from clips_fusion.commands.pdr import load_walkable
    from pdr.formats import load_recording
    from pdr.pipeline import run_pdr

    d = shared_path("ilc20", "data", "site2", "F4")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = load_recording(d / "path_data_files" / "5dd3a32544333f00067aa5ab.txt")
        mask = load_walkable(d / "geojson_map.json")
        wxy = rec.truth.waypoints_xy_m
        res = run_pdr(rec, walkable=mask, start_xy_m=tuple(wxy[0]))
    length = float(np.sum(np.hypot(*np.diff(wxy, axis=0).T)))
    wt = rec.truth.waypoints_t_s

    def end_err(tr, x0, y0):
        p = np.array([np.interp(wt[-1], tr.t_s, tr.x_m) + x0, np.interp(wt[-1], tr.t_s, tr.y_m) + y0])
        return float(np.hypot(*(p - wxy[-1]))) / length

    e_map = end_err(res.track, 0.0, 0.0)
    e_dr = end_err(res.dead_reckoned, *wxy[0])
    assert mask.is_walkable(res.track.x_m, res.track.y_m).mean() > 0.95
    assert e_map < 0.15 and e_map < e_dr
