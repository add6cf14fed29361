"""The `clips locate` figures of a large team (twentieth session): errors.png and fcr.png as one
panel per member beyond ONE_PANEL_MAX_MEMBERS (16 members' lines in one panel were a tangle), the
names beside the tracks kept apart, a long legend in columns."""

from __future__ import annotations

import matplotlib.colors as mcolors
import numpy as np
import pytest
from test_plots_locate_s19 import figures, floor, legend_texts, result, timeline  # noqa: F401 (fixtures)

from clips_fusion import plots_locate as P
from clips_fusion.scenario import TruthLog

LONG = "Brandmeister " + "x" * 51  # 64 characters, the longest a scenario allows


def team(n: int, long_name: bool = True):
    """``n`` members walking east on their own rows, each converged after 3 of its 8 events (the
    third member never), with truth 1 m north of the estimate; the second member's name is long."""
    names = [f"m{k:02d}" for k in range(n)]
    if long_name and n > 1:
        names[1] = LONG
    tls, conv, rows = {}, {}, []
    for k, m in enumerate(names):
        xy = np.column_stack([np.linspace(5, 33, 8), np.full(8, 3.0 + k % 9 * 2)])
        tls[m] = timeline(m, xy, converged_from=None if k == 2 else 3)
        tls[m].candidate_error_m[:] = np.linspace(40, 1, 8)
        conv[m] = None if k == 2 else 6.0
        rows += [(t, m, x, y + 1.0) for t, (x, y) in zip(tls[m].t_s, xy)]
    t, who, x, y = zip(*rows)
    truth = TruthLog(np.array(t), np.array(who), np.column_stack([x, y]))
    return result(names, tls, converge_m=conv), truth


def panels(fig):
    return [ax for ax in fig.axes if ax.get_visible()]


@pytest.mark.parametrize("n", [1, 4, P.ONE_PANEL_MAX_MEMBERS, P.ONE_PANEL_MAX_MEMBERS + 1, 10, 16, 25])
def test_errors_of_a_large_team_get_one_panel_per_member_and_a_small_team_one_panel(figures, n):  # noqa: F811
    r, truth = team(n)
    P.errors_figure(r, truth, "e.png", label="r3 · clips engine")
    fig = figures[-1]
    axes = panels(fig)
    cols = [mcolors.to_rgb(c) for c in P._colours(n)]
    if n <= P.ONE_PANEL_MAX_MEMBERS:
        assert len(axes) == 1
        ax = axes[0]
        assert ax.get_yscale() == "symlog" and "r3 · clips engine" in ax.get_title()
        assert any(np.allclose(ln.get_ydata(), P.GOAL_ERROR_M) for ln in ax.lines)  # the 3 m goal
        assert f"m00 (converged at 6 m)" in legend_texts(fig)
        return
    assert len(axes) == n  # one per member, in team order, in the member's colour
    rows, ncols = P._panel_grid(n)
    assert rows * ncols >= n > (rows - 1) * ncols and ncols >= 4
    for k, (ax, m) in enumerate(zip(axes, r.members)):
        assert ax.get_title(loc="left") == P._short(m, P.PANEL_NAME_MAX_CHARS)
        assert mcolors.to_rgb(ax.lines[0].get_color()) == cols[k]
        assert ax.get_yscale() == "symlog"
        assert any(np.allclose(ln.get_ydata(), P.GOAL_ERROR_M) and ln.get_linestyle() == "--" for ln in ax.lines)
        dotted = [ln for ln in ax.lines if ln.get_linestyle() == ":"]
        if k == 2:
            assert ax.get_title(loc="right") == "not converged" and not dotted
        else:
            assert ax.get_title(loc="right") == "converged at 6 m"
            assert len(dotted) == 1 and np.allclose(dotted[0].get_xdata(), 6.0)  # where it converged
        assert ax.get_xlim() == axes[0].get_xlim() and ax.get_ylim() == axes[0].get_ylim()  # one scale
    assert axes[1].get_title(loc="left").startswith("Brandmeister x") and len(axes[1].get_title(loc="left")) <= 22
    assert "r3 · clips engine" in fig.get_suptitle() and str(n) in fig.get_suptitle()
    assert {"error of the estimate", "3 m", "converged (for good)"} <= set(legend_texts(fig))
    fig.canvas.draw()
    legend = fig.legends[0].get_window_extent()
    assert all(legend.x0 >= ax.get_window_extent().x1 for ax in axes)  # beside the panels, over none
    # tick labels on the outer edges only: the left column, and under each column's last panel
    left = [ax for k, ax in enumerate(axes) if k % ncols == 0]
    assert all(any(t.get_visible() and t.get_text() for t in ax.get_yticklabels()) == (ax in left) for ax in axes)
    last = {k % ncols: ax for k, ax in enumerate(axes)}
    assert all(any(t.get_visible() and t.get_text() for t in ax.get_xticklabels()) == (ax in last.values())
               for ax in axes)


def test_a_member_without_an_estimate_has_its_panel_say_so(figures):  # noqa: F811
    r, truth = team(9)
    r.timelines["m03"].xy_m[:] = np.nan
    P.errors_figure(r, truth, "e.png")
    assert panels(figures[-1])[3].get_title(loc="right") == "no estimate"


@pytest.mark.parametrize("n, expect", [(4, 1), (16, 16)])
def test_fcr_of_a_large_team_gets_one_panel_per_member(figures, n, expect):  # noqa: F811
    r, _ = team(n)
    P.fcr_figure(r, "f.png", label="r3")
    axes = panels(figures[-1])
    assert len(axes) == expect and all(ax.get_yscale() == "log" for ax in axes)
    if expect > 1:
        assert [ax.get_title(loc="left") for ax in axes] == [P._short(m, P.PANEL_NAME_MAX_CHARS) for m in r.members]
        assert axes[2].get_title(loc="right") == "not converged"


@pytest.mark.parametrize("n", [4, 16])
def test_the_figures_of_a_large_team_are_written(tmp_path, floor, n):  # noqa: F811
    import warnings

    r, truth = team(n)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing from matplotlib on the user's terminal
        paths = [P.errors_figure(r, truth, tmp_path / "errors.png"), P.fcr_figure(r, tmp_path / "fcr.png"),
                 P.tracks_figure(r, floor, truth, tmp_path / "tracks.png")]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [q for q in tmp_path.iterdir() if q.suffix != ".png"]  # no temporary file left behind


def test_names_of_members_ending_side_by_side_do_not_cover_each_other(floor, figures):  # noqa: F811
    ends = [(11.0, 5.0), (11.6, 5.4), (12.0, 4.6), (11.2, 5.9)]  # four members end in one corridor
    tls = {m: timeline(m, [[5.0, 5.0], [7.0, 5.0], [9.0, 5.0], list(e)], converged_from=1)
           for m, e in zip(["ana", "ben", "chloe", "dev"], ends)}
    P.tracks_figure(result(list(tls), tls), floor, None, "t.png")
    fig = figures[-1]
    fig.canvas.draw()
    boxes = [t.get_window_extent() for t in fig.axes[0].texts]
    assert len(boxes) == 4
    assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])
    assert [t.get_text() for t in fig.axes[0].texts] == ["ana", "ben", "chloe", "dev"]


def test_a_long_legend_goes_into_columns_beside_the_map(floor, figures):  # noqa: F811
    names = [f"m{k:02d}" for k in range(40)]
    tls = {m: timeline(m, [[5.0, 3.0 + k % 9 * 2], [9.0, 3.0 + k % 9 * 2]], converged_from=1) for k, m in enumerate(names)}
    P.tracks_figure(result(names, tls), floor, None, "t.png")
    fig = figures[-1]
    fig.canvas.draw()
    legend = fig.axes[0].get_legend().get_window_extent()
    assert legend.y0 >= 0 and legend.y1 <= fig.bbox.y1  # 44 rows in one column ran off the figure
