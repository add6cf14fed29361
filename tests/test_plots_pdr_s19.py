"""The trajectory figure of `clips pdr` (clips_fusion.plots_pdr): ground truth drawn in the track's
frame, degenerate runs said on the figure, turn labels apart, legend outside the data, subtitle of
what was run, floor plan key and stairs.  Properties of the Figure object, not pixels."""

from __future__ import annotations

import dataclasses
import json
import warnings

import numpy as np
import pytest
from matplotlib.colors import to_rgba
from matplotlib.text import Text

from conftest import shared_path
from clips_fusion.commands import pdr as pdr_cmd
from clips_fusion.plots_pdr import trajectory_figure, trajectory_png, truth_in_track_frame
from pdr.map_matching import WalkableMask
from pdr.pipeline import run_pdr
from pdr.recording import GroundTruth
from pdr.synth import synthesize_standing, synthesize_walk
from pdr.turns import Turns

ZIG = [(0, 0), (0, 12), (4, 12), (4, 16), (0, 16), (0, 20), (8, 20), (8, 8)]
L = 1.5  # four turns within 6 m of a 50 m walk: the labels of a fixed offset pile up
CLOSE = [(0, 0), (0, 25), (L, 25), (L, 25 + L), (0, 25 + L), (0, 25 + 2 * L), (L, 25 + 2 * L), (L, 50)]


def _run(rec, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_pdr(rec, **kw)


@pytest.fixture(scope="module")
def zig():
    w = synthesize_walk(ZIG, 1.2, seed=3, t0_s=100.0, fs_hz=50)
    return w, _run(w.recording)


@pytest.fixture(scope="module")
def close_turns():
    w = synthesize_walk(CLOSE, 1.2, seed=3, t0_s=100.0, fs_hz=50)
    res = _run(w.recording)
    assert len(res.turns) >= 3
    return w, res


def _drawn(fig):
    fig.canvas.draw()
    return fig.canvas.get_renderer()


def _legend_labels(fig):
    return [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


def _texts(fig):
    ax = fig.axes[0]
    return [t.get_text() for t in ax.texts] + [ax.get_title()]


def _line(fig, gid):
    (line,) = [ln for ln in fig.axes[0].lines if ln.get_gid() == gid]
    return line


def _late_truth(w, first: int = 2):
    """The walk's waypoints from the ``first``-th on: the first is reached after some steps."""
    t = w.recording.truth
    return t.waypoints_t_s[first:], t.waypoints_xy_m[first:]


# ---- 1. ground truth ---------------------------------------------------------------------------

def test_truth_shifted_onto_the_track_at_the_first_waypoint_time(zig):
    w, res = zig
    tr = res.track
    wt, wxy = _late_truth(w)
    truth = truth_in_track_frame(tr.t_s, tr.x_m, tr.y_m, wt, wxy)
    at = np.array([np.interp(wt[0], tr.t_s, tr.x_m), np.interp(wt[0], tr.t_s, tr.y_m)])
    assert np.hypot(*at) > 5  # the track has moved from (0, 0) by then: the shift is not "first waypoint at 0"
    np.testing.assert_allclose(truth[0], at, atol=1e-9)
    np.testing.assert_allclose(np.diff(truth, axis=0), np.diff(wxy, axis=0), atol=1e-9)  # shifted, not bent
    fig = trajectory_figure(res, title="zig", truth_xy_m=truth)
    assert "ground truth (waypoints)" in _legend_labels(fig)
    line = _line(fig, "truth")
    np.testing.assert_allclose(line.get_xydata()[0], at, atol=1e-9)
    assert line.get_marker() == "o" and line.get_markersize() <= 3 and line.get_linewidth() <= 1


def test_truth_in_the_map_frame_is_left_as_it_is():
    wxy = np.array([[10.0, 5.0], [12.0, 9.0]])
    out = truth_in_track_frame([0.0, 1.0], [3.0, 4.0], [3.0, 4.0], [0.5, 1.0], wxy, map_frame=True)
    np.testing.assert_array_equal(out, wxy)
    assert truth_in_track_frame([0.0], [0.0], [0.0], None, None) is None


def test_write_outputs_passes_the_truth_in_the_track_frame(zig, tmp_path, monkeypatch):
    """`clips pdr --out` (write_outputs) draws the recording's waypoints, its first on the track."""
    import clips_fusion.plots_pdr as plots

    w, res = zig
    wt, wxy = _late_truth(w)
    rec = dataclasses.replace(w.recording, truth=GroundTruth(waypoints_t_s=wt, waypoints_xy_m=wxy))
    seen = {}
    real = plots.trajectory_png

    def spy(result, **kw):
        seen.update(kw)
        return real(result, **kw)

    monkeypatch.setattr(plots, "trajectory_png", spy)
    pdr_cmd.write_outputs(tmp_path / "out", rec, res, {"floorplan": None, "profile": None}, pdr_cmd.summary(rec, res))
    tr = res.track
    run = json.loads((tmp_path / "out" / "run.json").read_text())
    assert run["conventions"].startswith("x east, y north (m) from (0, 0)")
    traj = np.genfromtxt(tmp_path / "out" / "trajectory.csv", delimiter=",", names=True)
    assert traj["x_m"][0] == 0 and traj["y_m"][0] == 0
    at = [np.interp(wt[0], tr.t_s, tr.x_m), np.interp(wt[0], tr.t_s, tr.y_m)]
    np.testing.assert_allclose(seen["truth_xy_m"][0], at, atol=1e-9)
    assert seen["truth_label"] == "ground truth (waypoints)"
    assert seen["recording_note"].startswith(rec.format)


def test_real_ilc_walk_with_the_map_draws_the_waypoints_in_the_plans_frame(tmp_path, monkeypatch, run_clips):
    import clips_fusion.plots_pdr as plots

    path = shared_path("ilc20", "data", "site2", "F4", "path_data_files", "5dd5206850e04e0006f56460.txt")
    plan = shared_path("ilc20", "data", "site2", "F4", "geojson_map.json")
    figs = []
    real = plots.trajectory_figure
    monkeypatch.setattr(plots, "trajectory_figure", lambda *a, **k: figs.append((real(*a, **k), k)) or figs[-1][0])
    code, out, err = run_clips("pdr", path, "--floorplan", plan, "--start-xy", "157.4,76.4", "--particles", "300",
                               "--out", tmp_path / "o")
    assert code == 0, err
    fig, kw = figs[-1]
    from pdr.formats import load_recording

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = load_recording(path)
    np.testing.assert_allclose(_line(fig, "truth").get_xydata(), rec.truth.waypoints_xy_m)
    labels = _legend_labels(fig)
    assert "ground truth (waypoints)" in labels
    assert {"floor plan: walkable", "floor plan: not walkable"} <= set(labels)
    sub = [t.get_text() for t in fig.axes[0].texts if t.get_gid() == "subtitle"][0]
    assert "map-matched on geojson_map.json" in sub and "heading from" in sub and "static stride" in sub


# ---- 2. degenerate runs ------------------------------------------------------------------------

def test_zero_steps_says_so_and_keeps_a_sensible_extent():
    res = _run(synthesize_standing(20.0, seed=1, fs_hz=50))
    assert len(res.track) == 1
    fig = trajectory_figure(res, title="standing")
    _drawn(fig)
    assert any("no steps detected" in t for t in _texts(fig))
    ax = fig.axes[0]
    for lo, hi in (ax.get_xlim(), ax.get_ylim()):
        assert hi - lo >= 10 - 1e-9 and lo < 0 < hi


def test_no_heading_sensor_says_so_and_dashes_the_track_grey():
    w = synthesize_walk([(0, 0), (0, 15)], 1.2, seed=2, fs_hz=50, include=("accelerometer",))
    res = _run(w.recording)
    assert res.heading is None and len(res.track) > 5
    fig = trajectory_figure(res, title="acc only")
    assert any("no heading sensor: direction arbitrary, shown due north" in t for t in _texts(fig))
    line = _line(fig, "track")
    assert line.get_linestyle() == "--"
    r, g, b, _ = to_rgba(line.get_color())
    assert abs(r - g) < 0.05 and abs(g - b) < 0.05  # grey
    sub = [t.get_text() for t in fig.axes[0].texts if t.get_gid() == "subtitle"][0]
    assert "heading from none" in sub


def test_short_walk_is_not_a_zoomed_speck_and_the_start_is_inside(zig):
    w = synthesize_walk([(0, 0), (0, 3)], 1.2, seed=4, fs_hz=50)
    res = _run(w.recording)
    fig = trajectory_figure(res)
    _drawn(fig)
    ax = fig.axes[0]
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    assert x1 - x0 >= 10 - 1e-9 and y1 - y0 >= 10 - 1e-9
    _, res = zig
    fig = trajectory_figure(res)
    _drawn(fig)
    ax = fig.axes[0]
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    tr = res.track
    m = 0.5  # metres of margin at least around every track point (the start marker is not clipped)
    assert x0 < tr.x_m.min() - m and tr.x_m.max() + m < x1 and y0 < tr.y_m.min() - m and tr.y_m.max() + m < y1


# ---- 3. turn labels ----------------------------------------------------------------------------

def _turn_label_boxes(fig):
    r = _drawn(fig)
    anns = [t for t in fig.axes[0].texts if t.get_gid() == "turn-label"]
    return anns, [Text.get_window_extent(a, r) for a in anns]


def _assert_disjoint(boxes):
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            assert not boxes[i].overlaps(boxes[j]), (i, j, boxes[i], boxes[j])


def test_close_turn_labels_do_not_overlap(close_turns):
    _, res = close_turns
    fig = trajectory_figure(res, title="close turns")
    anns, boxes = _turn_label_boxes(fig)
    assert len(anns) == len(res.turns)
    assert [a.get_text() for a in anns] == [f"{d:+.0f}°" for d in res.turns.delta_deg]
    _assert_disjoint(boxes)
    ax_box = fig.axes[0].get_window_extent(fig.canvas.get_renderer())
    assert all(ax_box.x0 <= b.x0 and b.x1 <= ax_box.x1 and ax_box.y0 <= b.y0 and b.y1 <= ax_box.y1 for b in boxes)
    assert any("+ = right, clockwise" in t for t in _legend_labels(fig))


def test_many_turns_are_numbered_and_listed(close_turns):
    _, res = close_turns
    tr = res.track
    t = np.linspace(tr.t_s[3], tr.t_s[-3], 12)
    d = np.array([90, -45, 96, -133, 174, -90, 30, 44, -87, 60, -60, 120], float)
    many = dataclasses.replace(res, turns=Turns(t, d))
    fig = trajectory_figure(many)
    anns, boxes = _turn_label_boxes(fig)
    assert [a.get_text() for a in anns] == [str(i) for i in range(1, 13)]
    _assert_disjoint(boxes)
    (box,) = [x for x in fig.axes[0].texts if x.get_gid() == "turn-list"]
    s = box.get_text()
    assert "+ = right, clockwise" in s and "1: +90°" in s and "5: +174°" in s and "12: +120°" in s


# ---- 4. legend ---------------------------------------------------------------------------------

def test_legend_is_outside_the_axes_and_in_the_saved_png(zig):
    _, res = zig
    fig = trajectory_figure(res, title="zig")
    r = _drawn(fig)
    ax = fig.axes[0]
    lb, ab = ax.get_legend().get_window_extent(r), ax.get_window_extent(r)
    assert lb.x0 >= ab.x1  # right of the axes: covers no data
    tight = fig.get_tightbbox(r)  # what bbox_inches="tight" keeps (inches)
    assert lb.x1 / fig.dpi <= tight.x1 + 1e-6
    png = trajectory_png(res, title="zig")
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


# ---- 5. subtitle -------------------------------------------------------------------------------

def test_subtitle_says_what_was_run(zig):
    _, res = zig
    fig = trajectory_figure(res, title="walk.csv", recording_note="csv, 60.0 s")
    assert fig.axes[0].get_title() == "walk.csv"
    sub = [t.get_text() for t in fig.axes[0].texts if t.get_gid() == "subtitle"][0]
    assert f"heading from {res.heading.source}" in sub and "static stride" in sub and "csv, 60.0 s" in sub
    prof = dataclasses.replace(res, stride_source="profile")
    sub = [t.get_text() for t in trajectory_figure(prof, profile_name="me.json").axes[0].texts
           if t.get_gid() == "subtitle"][0]
    assert "stride from profile me.json" in sub
    # backward compatible: the old call still works
    assert trajectory_png(res, title="x", truth_xy_m=None, dpi=60, walkable=None)[:4] == b"\x89PNG"


# ---- 6. floor plan key, stairs -----------------------------------------------------------------

def test_map_key_and_stairs(zig):
    _, res = zig
    mask = WalkableMask(np.ones((20, 20), bool), cell_m=2.0, origin_x_m=-10.0, origin_y_m=-5.0)
    on = np.zeros(len(res.steps.t_s), bool)
    on[10:15] = True
    matched = dataclasses.replace(res, frame="floorplan", dead_reckoned=res.track, on_stairs=on)
    fig = trajectory_figure(matched, walkable=mask, floorplan_name="plan.txt")
    labels = _legend_labels(fig)
    assert "floor plan: walkable" in labels and "floor plan: not walkable" in labels
    assert "steps on stairs (5)" in labels
    sub = [t.get_text() for t in fig.axes[0].texts if t.get_gid() == "subtitle"][0]
    assert "map-matched on plan.txt" in sub
    stairs = [ln for ln in fig.axes[0].lines if ln.get_label() == "steps on stairs (5)"][0]
    np.testing.assert_allclose(stairs.get_xdata(), res.track.x_m[11:16])


def test_a_long_walks_turns_are_marked_not_labelled_one_by_one():
    from clips_fusion import plots_pdr as P
    from pdr.pipeline import run_pdr
    from pdr.synth import synthesize_walk

    zigzag = [(0, 0)] + [(10 * ((k + 1) % 2), 6 * (k + 1)) for k in range(60)]  # 60 turns
    res = run_pdr(synthesize_walk(zigzag, 1.3, seed=1).recording, None)
    assert len(res.turns.t_s) > P.LISTED_TURNS_MAX
    fig = P.trajectory_figure(res, title="zigzag")  # (the label search was quadratic: 14 s for a 2.4 h walk)
    texts = [t for ax in fig.axes for t in ax.texts if t.get_gid() == "turn-label"]
    listed = [t.get_text() for ax in fig.axes for t in ax.texts if t.get_gid() == "turn-list"]
    assert texts == [] and any("turns.csv" in t for t in listed)
