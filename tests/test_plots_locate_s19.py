"""The `clips locate` figures say what they show (a figure audit, nineteenth session): colours
that do not repeat in a team of 12, members without an estimate named, a spread band in metres,
a legend that names the truth, the run in the titles, legends off the tracks."""

from __future__ import annotations

from types import SimpleNamespace

import matplotlib.colors as mcolors
import numpy as np
import pytest

from clips_fusion import plots_locate as P
from clips_fusion.floorplan import parse_text_grid
from clips_fusion.locate import MemberTimeline, Snapshot
from clips_fusion.scenario import TruthLog

GRID = "\n".join(["W" * 22] + ["W" + "1" * 20 + "W"] * 10 + ["W" * 22])


@pytest.fixture
def floor():
    return parse_text_grid(GRID, cell_m=2.0, name="box")


@pytest.fixture
def figures(monkeypatch):
    """The figures the functions draw, instead of PNG files."""
    drawn = []
    monkeypatch.setattr(P, "_save", lambda fig, path: drawn.append(fig) or path)
    return drawn


def timeline(name, xy, converged_from=None):
    n = len(xy)
    conv = np.zeros(n, bool) if converged_from is None else np.arange(n) >= converged_from
    return MemberTimeline(name, np.arange(n, dtype=float), np.asarray(xy, float).reshape(n, 2), np.full(n, 5),
                          conv, np.arange(n, dtype=float) * 2.0, np.full(n, np.nan))


def result(members, timelines, smoothed=None, converge_m=None):
    summ = {m: SimpleNamespace(distance_to_converge_m=(converge_m or {}).get(m), median_smoothed_error_m=None)
            for m in members}
    return SimpleNamespace(members=tuple(members), timelines=timelines, summaries=summ, smoothed=smoothed or {},
                           n_cells=200, snapshots=())


def legend_texts(fig):
    return [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()] + \
           [t.get_text() for lg in fig.legends for t in lg.get_texts()]


def test_a_team_of_twelve_gets_twelve_colours_none_of_them_grey():
    cols = [mcolors.to_rgb(c) for c in P._colours(12)]
    assert len(set(cols)) == 12
    assert all(max(c) - min(c) > 0.1 for c in cols)  # no grey: the truth and the inaccessible cells are grey


def test_members_without_an_estimate_are_named_and_a_team_without_one_is_told(floor, figures):
    nan = [[np.nan, np.nan]] * 4
    walk = [[5.0, 5.0], [7.0, 5.0], [9.0, 5.0], [11.0, 5.0]]
    r = result(["ana", "ben"], {"ana": timeline("ana", walk, converged_from=2), "ben": timeline("ben", nan)})
    P.tracks_figure(r, floor, None, "t.png", label="rehearsal-3 · joint engine")
    fig = figures[-1]
    labels = legend_texts(fig)
    assert "ben (no estimate)" in labels and "ana" in labels
    assert "rehearsal-3 · joint engine" in fig.axes[0].get_title()
    assert any(t.get_text() == "ana" for t in fig.axes[0].texts)  # the track is named at its end
    r = result(["ana", "ben"], {"ana": timeline("ana", nan), "ben": timeline("ben", nan)})
    P.tracks_figure(r, floor, None, "t.png")
    assert any("no member had an estimate" in t.get_text() for t in figures[-1].axes[0].texts)


def test_the_last_estimate_is_joined_to_the_truth_at_that_time(floor, figures):
    walk = [[5.0, 5.0], [7.0, 5.0], [9.0, 5.0], [11.0, 5.0]]
    truth = TruthLog(np.array([0.0, 3.0]), np.array(["ana", "ana"]), np.array([[5.0, 9.0], [11.0, 9.0]]))
    P.tracks_figure(result(["ana"], {"ana": timeline("ana", walk, 1)}), floor, truth, "t.png")
    segs = [ln.get_xydata() for ln in figures[-1].axes[0].lines if len(ln.get_xydata()) == 2 and ln.get_color() == "k"]
    assert any(np.allclose(s, [[11.0, 5.0], [11.0, 9.0]]) for s in segs)


def test_the_smoothed_band_is_in_metres_and_a_track_off_the_floor_is_called_wrong(floor, figures):
    xy = np.column_stack([np.linspace(4, 30, 10), np.full(10, 10.0)])
    off = np.column_stack([np.linspace(-30, -4, 10), np.full(10, -8.0)])  # outside the floor plan
    sm = {"ana": SimpleNamespace(xy_m=xy, spread_m=np.full(10, 3.0)),
          "ben": SimpleNamespace(xy_m=off, spread_m=np.full(10, 40.0))}
    r = result(["ana", "ben"], {"ana": timeline("ana", xy[:4]), "ben": timeline("ben", off[:4])}, smoothed=sm)
    P.smoothed_figure(r, floor, None, "s.png")
    fig = figures[-1]
    from matplotlib.collections import EllipseCollection

    bands = [c for c in fig.axes[0].collections if isinstance(c, EllipseCollection)]
    assert np.allclose(bands[0].get_widths(), 6.0)  # ± 3 m: 6 m across, in metres on the floor
    assert np.allclose(bands[1].get_widths(), 2 * P.SPREAD_BAND_MAX_M)
    assert any(t.startswith("ben") and "off the floor: wrong" in t for t in legend_texts(fig))


def test_the_candidates_legend_names_the_truth_and_each_panel_says_whether_converged(floor, figures):
    snaps = (Snapshot(0.0, "ana", np.arange(50), None, (5.0, 5.0)),
             Snapshot(3.0, "ana", np.array([3]), (7.0, 3.0), None))  # the last panel has no truth
    P.candidates_figure(snaps, "ana", floor, "c.png", timeline=timeline("ana", [[1, 1]] * 4, converged_from=2))
    fig = figures[-1]
    assert "truth" in legend_texts(fig) and "candidate cells" in legend_texts(fig)
    titles = [ax.get_title() for ax in fig.axes]
    assert "converged" not in titles[0] and "converged" in titles[1]
    img = [im for im in fig.axes[0].images][-1].get_array()
    assert int(np.ma.count(img)) == 50  # one image pixel per candidate cell: drawn at the cell's size


def test_legends_sit_outside_the_tracks(floor, figures):
    walk = [[5.0, 5.0], [7.0, 5.0], [9.0, 5.0], [11.0, 5.0]]
    P.fcr_figure(result(["ana"], {"ana": timeline("ana", walk, 1)}, converge_m={"ana": 2.0}), "f.png")
    fig = figures[-1]
    fig.canvas.draw()
    ax = fig.axes[0]
    assert ax.get_legend().get_window_extent().x0 >= ax.get_window_extent().x1
    assert "ana (converged at 2 m)" in legend_texts(fig)


def test_the_run_label_says_what_was_left_out():
    assert P.run_label("r3", "clips", {"use_rss": False, "share_locations": False}) == \
        "r3 · clips engine · no beacons (--no-rss) · no sharing"
    assert P.run_label("r3", "joint", {"use_rss": True}) == "r3 · joint engine"


def test_a_long_member_name_is_cut_and_matplotlib_says_nothing(floor, figures):
    import warnings

    long = "Brandmeister " + "x" * 51  # 64 characters, the longest a scenario allows
    walk = [[5.0, 5.0], [7.0, 5.0], [9.0, 5.0], [11.0, 5.0]]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a "Tight layout not applied" would reach the user's terminal
        P.tracks_figure(result([long], {long: timeline(long, walk, 1)}), floor, None, "t.png")
    labels = legend_texts(figures[-1])
    assert all(len(t) <= P.LABEL_MAX_CHARS + 24 for t in labels) and any(t.startswith("Brandmeister x") for t in labels)
    assert all(len(t.get_text()) <= P.LABEL_MAX_CHARS for t in figures[-1].axes[0].texts)
