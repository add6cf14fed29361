"""Figures of the ``clips locate`` job (matplotlib, Agg; PNG files).

* ``candidates_<member>.png`` — the member's candidate cells over the floor plan at a few moments
  (Fig. 1e of the paper, as the candidates shrink), with the estimate and, when known, the truth;
* ``tracks.png`` — every member's estimated track (solid once converged), named at its end, and the truth;
* ``fcr.png`` — feasible coordinate ratio FCR = |candidates| / N against distance walked (Figs. 14, 17);
* ``errors.png`` — with truth: error of the estimate and mean candidate error (Table III) against
  distance walked.

``fcr.png`` and ``errors.png`` draw a team of up to :data:`ONE_PANEL_MAX_MEMBERS` in one panel and
a larger one as small multiples: one panel per member, on shared axes.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


# tab10 without its grey (the truth and the inaccessible cells are grey), then tab20's light
# shades of the same hues: 18 colours before one repeats (and each track is named at its end)
_PALETTE = tuple(f"tab:{c}" for c in ("blue", "orange", "green", "red", "purple", "brown", "pink", "olive", "cyan")) + (
    "#aec7e8", "#ffbb78", "#98df8a", "#ff9896", "#c5b0d5", "#c49c94", "#f7b6d2", "#dbdb8d", "#9edae5")
DPI = 130


def _colours(n: int):
    return [_PALETTE[i % len(_PALETTE)] for i in range(n)]


LABEL_MAX_CHARS = 28  # a member's name in a legend or beside its track: longer ones are cut, "…"
LEGEND_MAX_ROWS = 28  # a legend beside a 7-inch map holds this many rows; more go into further columns


def _short(name: str, n: int = LABEL_MAX_CHARS) -> str:
    return name if len(name) <= n else name[: n - 1] + "…"


def _outside_legend(ax, **kwargs) -> None:
    """The legend to the right of the axes, where it covers no track; long labels cut."""
    handles = kwargs.pop("handles", None)
    if handles is None:
        handles, _ = ax.get_legend_handles_labels()
    for h in handles:
        h.set_label(_short(h.get_label(), LABEL_MAX_CHARS + 24))  # a name and what is said of it
    kwargs.setdefault("ncol", max(1, math.ceil(len(handles) / LEGEND_MAX_ROWS)))  # a large team's stays beside the axes
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=8,
              framealpha=0.9, **kwargs)


def _tight(fig, **kwargs) -> None:
    """``fig.tight_layout`` without matplotlib's "not applied" warning on the user's terminal (the
    figure is saved with ``bbox_inches="tight"`` either way)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        fig.tight_layout(**kwargs)


def _name_at(ax, xy, name: str, colour):
    """The member's name beside a point of its track (colours alone repeat in large teams)."""
    return ax.annotate(_short(name), xy, xytext=(4, 4), textcoords="offset points", fontsize=7, color="k", zorder=7,
                       ha="left", va="bottom",
                       bbox=dict(boxstyle="round,pad=0.15", facecolor="white", edgecolor=colour, alpha=0.85, lw=1.0))


# where a name may sit beside its point (offset in points, alignment): above right first, as before
_NAME_SPOTS = tuple(((dx, sign * dy), "left" if dx > 0 else "right", "bottom" if sign > 0 else "top")
                    for dy in (4, 14, 24) for dx in (4, -4) for sign in (1, -1))


def _keep_names_apart(fig, ax, names) -> None:
    """Move each name (:func:`_name_at`, in team order) to the first spot beside its point where it
    covers no name placed before it, no other member's end marker, nor the legend, and stays in the
    axes; where none is free, the spot that covers fewest (in a large team several members end in one
    corridor, and the names at their default spot were drawn over each other).  Call it after the
    layout (the figure's last ``tight_layout``): it measures the names on the canvas."""
    if len(names) < 2:
        return
    ax.apply_aspect()  # the map's equal aspect moves the axes at drawing time: measure where they will be
    renderer = fig.canvas.get_renderer()
    pad = 2.0 * fig.dpi / 72  # pixels between two boxes: the box's rounded pad and a little air
    ends = [ax.transData.transform(a.xy) for a in names]
    r = 4.0 * fig.dpi / 72  # an end marker's half size (markersize 6)
    legend = ax.get_legend()
    taken = [legend.get_window_extent(renderer)] if legend is not None else []
    inside = ax.get_window_extent(renderer)
    from matplotlib.transforms import Bbox

    for k, a in enumerate(names):
        markers = [Bbox([[x - r, y - r], [x + r, y + r]]) for j, (x, y) in enumerate(ends) if j != k]
        best = None
        for off, ha, va in _NAME_SPOTS:
            a.xyann = off
            a.set_ha(ha)
            a.set_va(va)
            bb = a.get_window_extent(renderer).padded(pad)
            cost = (sum(bb.overlaps(t) for t in taken) + sum(bb.overlaps(m) for m in markers)
                    + (0 if inside.contains(bb.x0, bb.y0) and inside.contains(bb.x1, bb.y1) else 0.5))
            if best is None or cost < best[0]:
                best = (cost, off, ha, va, bb)
            if cost == 0:
                break
        _, off, ha, va, bb = best
        a.xyann = off
        a.set_ha(ha)
        a.set_va(va)
        taken.append(bb)


def _note(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=9, wrap=True,
            bbox=dict(facecolor="white", alpha=0.9, edgecolor="0.6"))


def _truth_at(truth, member: str, t_s: float):
    """The member's true position at ``t_s`` (linear between truth points), or None."""
    if truth is None:
        return None
    tt, txy = truth.track(member)
    if tt.size == 0 or not tt[0] <= t_s <= tt[-1]:
        return None
    return np.interp(t_s, tt, txy[:, 0]), np.interp(t_s, tt, txy[:, 1])


def draw_floor(ax, floorplan) -> None:
    """The floor plan as the background of an axis (x east, y north, metres)."""
    try:
        from .plots_floor import draw_floorplan
    except ImportError:  # the shared floor drawing is not there: a plain grey-scale image
        draw_floorplan = None
    if draw_floorplan is not None:
        try:
            draw_floorplan(ax, floorplan)
            return
        except TypeError:
            pass
    from .floorplan import ACCESSIBLE, WALL

    g = floorplan.grid
    img = np.full(g.shape, 0.55)
    img[g == ACCESSIBLE] = 1.0
    img[g == WALL] = 0.15
    n_rows, n_cols = g.shape
    extent = (
        floorplan.origin_x_m,
        floorplan.origin_x_m + n_cols * floorplan.cell_m,
        floorplan.origin_y_m,
        floorplan.origin_y_m + n_rows * floorplan.cell_m,
    )
    ax.imshow(img, cmap="gray", vmin=0, vmax=1, extent=extent, origin="upper", interpolation="nearest")
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")


def _save(fig, path: Path) -> Path:
    from pdr.atomic import atomic_write_bytes
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
    _plt().close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def _cell_mask_image(floorplan, cells) -> np.ndarray:
    """An image of the floor plan's shape: 1 on the given accessible cells, NaN elsewhere."""
    img = np.full(floorplan.shape, np.nan)
    rc = floorplan.accessible_rc[np.asarray(cells, dtype=np.int64)]
    img[rc[:, 0], rc[:, 1]] = 1.0
    return img


def candidates_figure(snapshots, member: str, floorplan, path: Path, timeline=None, label: str = "") -> Path:
    """One panel per snapshot: the member's candidate cells (each drawn as its cell, in metres),
    estimate (x) and truth (star); ``timeline`` (the member's :class:`MemberTimeline`) tells each
    panel whether the member had converged then."""
    from matplotlib.colors import ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from .plots_floor import _extent

    plt = _plt()
    snaps = [s for s in snapshots if s.member == member]
    n = max(len(snaps), 1)
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 4.3), squeeze=False)
    orange = ListedColormap(["tab:orange"])
    for ax, s in zip(axes[0], snaps):
        draw_floor(ax, floorplan)
        if s.candidates.size:
            ax.imshow(np.ma.masked_invalid(_cell_mask_image(floorplan, s.candidates)), extent=_extent(floorplan),
                      origin="upper", interpolation="nearest", cmap=orange, alpha=0.75, zorder=3)
        if s.xy_m is not None:
            ax.plot(*s.xy_m, marker="x", color="tab:blue", markersize=9, mew=1.8, zorder=5)
        if s.truth_xy_m is not None:
            ax.plot(*s.truth_xy_m, marker="*", color="gold", markersize=10, markeredgecolor="k", zorder=6)
        fcr = s.candidates.size / max(floorplan.n_accessible, 1)
        state = ""
        if timeline is not None and len(timeline):
            k = int(np.searchsorted(timeline.t_s, s.t_s, side="right")) - 1
            state = ", converged" if k >= 0 and bool(timeline.converged[k]) else ""
        ax.set_title(f"t = {s.t_s:.0f} s: {s.candidates.size:,} of {floorplan.n_accessible:,} cells\n"
                     f"(FCR {100 * fcr:.2g} %{state})", fontsize=8)
        ax.tick_params(labelsize=7)
    if not snaps:
        _note(axes[0][0], f"{member} has no candidate snapshot (no event touched it)")
    handles = [Patch(facecolor="tab:orange", alpha=0.75, label="candidate cells"),
               Line2D([], [], ls="none", marker="x", color="tab:blue", mew=1.8, label="estimate")]
    if any(s.truth_xy_m is not None for s in snaps):
        handles.append(Line2D([], [], ls="none", marker="*", color="gold", markeredgecolor="k", markersize=10, label="truth"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.suptitle(f"{_short(member)}: candidate cells" + (f" — {label}" if label else ""), fontsize=10)
    _tight(fig, rect=(0, 0.06, 1, 1))
    return _save(fig, path)


def _marker_handles(truth, extra=()):
    """Legend proxies for what the markers and line styles mean."""
    from matplotlib.lines import Line2D

    h = [Line2D([], [], color="0.3", lw=0.8, ls=":", label="before converging"),
         Line2D([], [], color="0.3", lw=2.0, label="converged"),
         Line2D([], [], ls="none", marker="o", color="0.6", markeredgecolor="k", label="converged here"),
         Line2D([], [], ls="none", marker="s", color="0.6", markeredgecolor="k", label="last estimate")]
    if truth is not None:
        h += [Line2D([], [], color="0.3", lw=1.0, ls="--", alpha=0.6, label="truth"),
              Line2D([], [], color="k", lw=0.8, label="last estimate → truth then")]
    return h + list(extra)


def tracks_figure(result, floorplan, truth, path: Path, label: str = "") -> Path:
    """Every member's estimated track over the floor plan (dotted before convergence), truth dashed;
    with truth a thin black line joins each member's last estimate to where it truly was then."""
    from .locate import convergence_index

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 7.0))
    draw_floor(ax, floorplan)
    lines, n_estimates, names = [], 0, []
    for m, col in zip(result.members, _colours(len(result.members))):
        tl = result.timelines[m]
        if truth is not None:
            tt, txy = truth.track(m)
            if tt.size:
                ax.plot(txy[:, 0], txy[:, 1], color=col, lw=1.0, ls="--", alpha=0.55)
        xy = tl.xy_m if len(tl) else np.zeros((0, 2))
        fin = np.flatnonzero(np.isfinite(xy[:, 0])) if len(tl) else np.zeros(0, int)
        if fin.size == 0:
            lines.append(ax.plot([], [], color=col, lw=1.0, ls=":", label=f"{m} (no estimate)")[0])
            continue
        n_estimates += 1
        k = convergence_index(tl.converged)
        if k is None:
            lines.append(ax.plot(xy[:, 0], xy[:, 1], color=col, lw=1.0, ls=":", label=f"{m} (not converged)")[0])
        else:
            ax.plot(xy[: k + 1, 0], xy[: k + 1, 1], color=col, lw=0.8, ls=":")
            lines.append(ax.plot(xy[k:, 0], xy[k:, 1], color=col, lw=2.0, label=f"{m}")[0])
            ax.plot(xy[k, 0], xy[k, 1], marker="o", color=col, markeredgecolor="k")
        end = (xy[fin[-1], 0], xy[fin[-1], 1])
        ax.plot(*end, marker="s", color=col, markeredgecolor="k", zorder=6)
        then = _truth_at(truth, m, float(tl.t_s[fin[-1]]))
        if then is not None:
            ax.plot([end[0], then[0]], [end[1], then[1]], color="k", lw=0.8, zorder=5)
        names.append(_name_at(ax, end, m, col))
    if n_estimates == 0:
        _note(ax, "no member had an estimate: the candidates never formed one cluster\n"
                  "(walk further, or check the beacons and the floor plan)")
    ax.set_title("estimated tracks" + (f" — {label}" if label else ""), fontsize=10)
    _outside_legend(ax, handles=lines + _marker_handles(truth))
    _tight(fig)
    _keep_names_apart(fig, ax, names)
    return _save(fig, path)


SPREAD_BAND_MAX_M = 15.0  # the smoothed figure's band is drawn up to this radius (a wider one says: unknown)


def smoothed_figure(result, floorplan, truth, path: Path, label: str = "") -> Path:
    """Every member's smoothed track (the whole mission's evidence, :attr:`LocateResult.smoothed`)
    over the floor plan, with a band of ± its spread in metres (circles of radius spread, up to
    :data:`SPREAD_BAND_MAX_M`); truth dashed.  A track mostly off the accessible cells
    (:func:`clips_fusion.locate.smoothed_off_the_plan`) is named so in the legend and dotted."""
    from matplotlib.collections import EllipseCollection
    from matplotlib.lines import Line2D

    from .locate import smoothed_off_the_plan

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 7.0))
    draw_floor(ax, floorplan)
    off = smoothed_off_the_plan(result.smoothed, floorplan)
    handles, names = [], []
    for m, col in zip(result.members, _colours(len(result.members))):
        if truth is not None:
            tt, txy = truth.track(m)
            if tt.size:
                ax.plot(txy[:, 0], txy[:, 1], color=col, lw=1.0, ls="--", alpha=0.55)
        tr = result.smoothed.get(m)
        if tr is None or not np.isfinite(tr.xy_m[:, 0]).any():
            continue
        xy = np.asarray(tr.xy_m, float)
        fin = np.flatnonzero(np.isfinite(xy[:, 0]))
        r = np.clip(np.nan_to_num(np.asarray(tr.spread_m, float)[fin]), 0.0, SPREAD_BAND_MAX_M)
        ax.add_collection(EllipseCollection(2 * r, 2 * r, np.zeros_like(r), units="xy", offsets=xy[fin],
                                            offset_transform=ax.transData, facecolors=col, alpha=0.06, linewidths=0))
        s = result.summaries[m]
        err = "" if s.median_smoothed_error_m is None else f", median error {s.median_smoothed_error_m:.1f} m"
        doubt = f", {100 * off[m]:.0f} % off the floor: wrong" if m in off else ""
        handles.append(ax.plot(xy[:, 0], xy[:, 1], color=col, lw=1.6, ls=":" if m in off else "-",
                               label=f"{m}{err}{doubt}")[0])
        ax.plot(xy[fin[0], 0], xy[fin[0], 1], marker="^", color=col, markeredgecolor="k")
        ax.plot(xy[fin[-1], 0], xy[fin[-1], 1], marker="s", color=col, markeredgecolor="k")
        names.append(_name_at(ax, (xy[fin[-1], 0], xy[fin[-1], 1]), m, col))
    ax.set_title("smoothed tracks, given the whole mission" + (f" — {label}" if label else ""), fontsize=10)
    if handles:
        handles += [Line2D([], [], ls="none", marker="^", color="0.6", markeredgecolor="k", label="start"),
                    Line2D([], [], ls="none", marker="s", color="0.6", markeredgecolor="k", label="end"),
                    Line2D([], [], ls="none", marker="o", markersize=12, color="0.5", alpha=0.25,
                           label=f"± spread (m, up to {SPREAD_BAND_MAX_M:g})")]
        if truth is not None:
            handles.append(Line2D([], [], color="0.3", lw=1.0, ls="--", alpha=0.6, label="truth"))
        _outside_legend(ax, handles=handles)
    else:  # no beacon round (--no-rss, or no beacons): the smoothed tracks have no point
        _note(ax, "no smoothed track: it is placed at the beacon rounds, and there are none")
    _tight(fig)
    _keep_names_apart(fig, ax, names)
    return _save(fig, path)


ONE_PANEL_MAX_MEMBERS = 6  # fcr.png, errors.png: a team up to this size shares one panel; a larger one gets one per member
PANEL_IN = (2.7, 1.6)  # one member's panel (inches) in those small multiples
PANEL_GAP_IN = (0.15, 0.4)  # between two panels: across (inner y ticks unlabelled) and down (the panel's title)
_MARGIN_IN = dict(left=0.65, right=0.15, bottom=0.6, top=0.75)  # tick labels and the figure's axis labels, its title
_LEGEND_IN = 2.3  # room right of the panels for the figure's legend
PANEL_NAME_MAX_CHARS = 22  # a panel's title holds the name and "converged at 100 m" side by side


def _panel_grid(n: int) -> tuple[int, int]:
    """(rows, columns) of the small multiples for ``n`` members: four columns up to 16 members
    (4 x 4), about square beyond (5 x 5 for 25)."""
    ncols = max(4, math.ceil(math.sqrt(n)))
    return math.ceil(n / ncols), ncols


def _member_panels(n: int, title: str, ylabel: str, legend_handles=None):
    """A figure of one panel per member (small multiples, team order row by row) and the ``n``
    axes, the grid's unused panels removed; :func:`_same_axes` gives them one scale once drawn.
    The title, the axis labels and the legend (right of the panels) go on the figure.  The layout
    is fixed in inches, not measured (matplotlib's constrained layout took seconds for 16 panels;
    the saved PNG is cut to what is drawn either way)."""
    plt = _plt()
    nrows, ncols = _panel_grid(n)
    (aw, ah), (gw, gh), mg = PANEL_IN, PANEL_GAP_IN, _MARGIN_IN
    right = mg["right"] + (_LEGEND_IN if legend_handles else 0.0)
    w = mg["left"] + ncols * aw + (ncols - 1) * gw + right
    h = mg["top"] + nrows * ah + (nrows - 1) * gh + mg["bottom"]
    fig, grid = plt.subplots(nrows, ncols, figsize=(w, h), squeeze=False)
    fig.subplots_adjust(left=mg["left"] / w, right=1 - right / w, bottom=mg["bottom"] / h, top=1 - mg["top"] / h,
                        wspace=gw / aw, hspace=gh / ah)
    flat = list(grid.ravel())
    for ax in flat[n:]:
        ax.remove()
    fig.suptitle(title, x=(mg["left"] + (w - right - mg["left"]) / 2) / w, y=1 - 0.1 / h, va="top", fontsize=10)
    fig.supxlabel("distance walked (m)", x=(mg["left"] + (w - right - mg["left"]) / 2) / w, y=0.08 / h, va="bottom",
                  fontsize=9)
    fig.supylabel(ylabel, x=0.08 / w, y=(mg["bottom"] + (h - mg["top"] - mg["bottom"]) / 2) / h, ha="left", fontsize=9)
    if legend_handles:
        fig.legend(handles=legend_handles, loc="upper left", bbox_to_anchor=(1 - right / w + 0.15 / w, 1 - mg["top"] / h),
                   borderaxespad=0.0, fontsize=8, framealpha=0.9)
    return fig, flat[:n]


def _same_axes(axes) -> None:
    """The panels' common limits (the union of those with data), tick labels only on the grid's
    outer edges: the left column, and under each column's last panel.  (Not matplotlib's
    ``sharex``/``sharey``: with them every panel measured all its siblings' ticks, and 16 panels
    took 10 s to save.)  No minor ticks: a log axis's would be most of the time to draw, and a
    clutter at this size."""
    from matplotlib.ticker import NullLocator

    ncols = _panel_grid(len(axes))[1]
    drawn = [ax for ax in axes if ax.has_data()] or axes
    x0, x1 = min(ax.get_xlim()[0] for ax in drawn), max(ax.get_xlim()[1] for ax in drawn)
    y0, y1 = min(ax.get_ylim()[0] for ax in drawn), max(ax.get_ylim()[1] for ax in drawn)
    for k, ax in enumerate(axes):
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.yaxis.set_minor_locator(NullLocator())
        ax.tick_params(labelleft=k % ncols == 0, labelbottom=k + ncols >= len(axes), labelsize=7)


def _member_title(ax, member: str, colour, state: str) -> None:
    """A panel's title: the member's name (in its colour's box, as beside its track) and its state."""
    ax.set_title(_short(member, PANEL_NAME_MAX_CHARS), loc="left", fontsize=8, pad=5,
                 bbox=dict(boxstyle="round,pad=0.15", facecolor="white", edgecolor=colour, lw=1.0))
    ax.set_title(state, loc="right", fontsize=7, pad=5, color="0.25")


def _converged_state(summary) -> str:
    conv = summary.distance_to_converge_m
    return f"converged at {conv:.0f} m" if conv is not None else "not converged"


def _draw_fcr(ax, tl, n_cells: int, colour, label: str, conv) -> None:
    fcr = np.maximum(tl.n_candidates, 0.5) / max(n_cells, 1)
    ax.step(tl.distance_m, 100 * fcr, where="post", color=colour, label=label)
    if conv is not None:
        ax.axvline(conv, color=colour, lw=0.8, ls=":")


def fcr_figure(result, path: Path, label: str = "") -> Path:
    """FCR = |candidates| / N against distance walked, one line per member (log scale); each
    member's distance to converge (for good) is a dotted line and in its legend entry.  A team of
    more than :data:`ONE_PANEL_MAX_MEMBERS` gets one panel per member on shared axes."""
    members = result.members
    cols = _colours(len(members))
    ylabel = f"feasible coordinate ratio (% of {result.n_cells:,} cells)"
    run = f" — {label}" if label else ""
    if len(members) > ONE_PANEL_MAX_MEMBERS:
        fig, axes = _member_panels(len(members), f"FCR vs distance walked, one panel per member ({len(members)}; "
                                                 f"dotted: converged){run}", ylabel)
        for ax, m, col in zip(axes, members, cols):
            tl, s = result.timelines[m], result.summaries[m]
            if len(tl):
                _draw_fcr(ax, tl, result.n_cells, col, m, s.distance_to_converge_m)
            _member_title(ax, m, col, _converged_state(s) if len(tl) else "no event")
            ax.grid(True, which="both", alpha=0.3)
            ax.set_yscale("log")
        _same_axes(axes)
        return _save(fig, path)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    for m, col in zip(members, cols):
        tl = result.timelines[m]
        s = result.summaries[m]
        conv = s.distance_to_converge_m
        name = f"{m} (converged at {conv:.0f} m)" if conv is not None else f"{m} (not converged)"
        if len(tl) == 0:
            ax.plot([], [], color=col, label=f"{m} (no event)")
            continue
        _draw_fcr(ax, tl, result.n_cells, col, name, conv)
    ax.set_yscale("log")
    ax.set_xlabel("distance walked (m)")
    ax.set_ylabel(ylabel)
    ax.set_title(f"FCR vs distance walked (dotted: converged){run}", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    _outside_legend(ax)
    _tight(fig)
    return _save(fig, path)


GOAL_ERROR_M = 3.0  # errors.png: the dashed line


def _error_axis(ax) -> None:
    """Linear to 5 m and logarithmic beyond (symlog), from 0, metres on the ticks."""
    from matplotlib.ticker import FixedLocator, ScalarFormatter

    ax.set_yscale("symlog", linthresh=5.0, linscale=1.5)
    ax.set_ylim(bottom=0.0)
    ax.yaxis.set_major_locator(FixedLocator([0, 1, 2, 3, 4, 5, 10, 20, 50, 100, 200, 500]))
    ax.yaxis.set_major_formatter(ScalarFormatter())


def _draw_errors(ax, tl, truth, colour, conv):
    """The member's estimate error (thick), mean candidate error (thin) and, when it converged for
    good, a dotted line there; (the thick line, whether it had any estimate)."""
    from .locate import position_errors_m

    err = position_errors_m(tl, truth)
    line = ax.plot(tl.distance_m, err, color=colour, lw=1.6)[0]
    ax.plot(tl.distance_m, tl.candidate_error_m, color=colour, lw=0.7, alpha=0.6)
    if conv is not None:
        ax.axvline(conv, color=colour, lw=0.8, ls=":")
    return line, bool(np.isfinite(err).any())


def _error_style_handles():
    from matplotlib.lines import Line2D

    return [Line2D([], [], color="0.3", lw=1.6, label="error of the estimate"),
            Line2D([], [], color="0.3", lw=0.7, alpha=0.6, label="mean error over the candidates"),
            Line2D([], [], color="k", lw=0.8, ls="--", label=f"{GOAL_ERROR_M:g} m"),
            Line2D([], [], color="0.3", lw=0.8, ls=":", label="converged (for good)")]


def errors_figure(result, truth, path: Path, label: str = "") -> Path:
    """Error of the estimate (solid) and mean candidate error (thin) against distance walked, the
    distance each member converged at dotted; the error axis is linear to 5 m and logarithmic
    beyond (symlog), so metres after converging stay readable beside the tens of metres before.
    A team of more than :data:`ONE_PANEL_MAX_MEMBERS` gets one panel per member on shared axes
    (16 members' 32 lines in one panel were a tangle)."""
    members = result.members
    cols = _colours(len(members))
    ylabel = "error (m; log above 5 m)"
    if len(members) > ONE_PANEL_MAX_MEMBERS:
        fig, axes = _member_panels(len(members), f"positioning error, one panel per member ({len(members)})"
                                   + (f"\n{label}" if label else ""), ylabel, legend_handles=_error_style_handles())
        for ax, m, col in zip(axes, members, cols):
            tl, s = result.timelines[m], result.summaries[m]
            has = len(tl) > 0 and _draw_errors(ax, tl, truth, col, s.distance_to_converge_m)[1]
            ax.axhline(GOAL_ERROR_M, color="k", lw=0.8, ls="--")
            _member_title(ax, m, col, _converged_state(s) if has else ("no estimate" if len(tl) else "no event"))
            ax.grid(True, alpha=0.3)
            _error_axis(ax)
        _same_axes(axes)
        return _save(fig, path)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.8, 4.2))
    for m, col in zip(members, cols):
        tl, s = result.timelines[m], result.summaries[m]
        if len(tl) == 0:
            continue
        line, has = _draw_errors(ax, tl, truth, col, s.distance_to_converge_m)
        line.set_label(f"{m} ({_converged_state(s)})" if has else f"{m} (no estimate)")
    ax.axhline(GOAL_ERROR_M, color="k", lw=0.8, ls="--")
    _error_axis(ax)
    ax.set_xlabel("distance walked (m)")
    ax.set_ylabel(ylabel)
    ax.set_title("positioning error" + (f"\n{label}" if label else ""), fontsize=10)
    ax.grid(True, alpha=0.3)
    _outside_legend(ax, handles=ax.get_legend_handles_labels()[0] + _error_style_handles())
    _tight(fig)
    return _save(fig, path)


def candidates_files(members) -> list[str]:
    """File names of the members' candidate figures: each name made file-system safe, and kept
    apart where two names become the same (``a b`` and ``a_b``: ``candidates_a_b.png`` and
    ``candidates_a_b-2.png``; ``Zoë`` and ``Zoé``)."""
    out, used = [], set()
    for member in members:
        stem = "candidates_" + re.sub(r"[^A-Za-z0-9_.-]", "_", member)
        name, k = stem + ".png", 1
        while name.lower() in used:  # case too: a case-insensitive file system would merge them
            k += 1
            name = f"{stem}-{k}.png"
        used.add(name.lower())
        out.append(name)
    return out


def run_label(scenario_name: str = "", engine: str = "", settings=None) -> str:
    """What a figure shows, for its title: the scenario, the engine, what was left out."""
    parts = [p for p in (scenario_name, f"{engine} engine" if engine else "") if p]
    settings = settings or {}
    if settings.get("use_rss") is False:
        parts.append("no beacons (--no-rss)")
    if settings.get("share_locations") is False:
        parts.append("no sharing")
    return " · ".join(parts)


def write_figures(out_dir: Path, result, floorplan, truth=None, label: str = "") -> list[Path]:
    """All figures of the job into ``out_dir``; returns the paths.  ``label`` (:func:`run_label`)
    goes into every title."""
    out_dir = Path(out_dir)
    paths = [candidates_figure(result.snapshots, m, floorplan, out_dir / f, timeline=result.timelines[m], label=label)
             for m, f in zip(result.members, candidates_files(result.members))]
    paths.append(tracks_figure(result, floorplan, truth, out_dir / "tracks.png", label=label))
    if getattr(result, "smoothed", None):
        paths.append(smoothed_figure(result, floorplan, truth, out_dir / "smoothed.png", label=label))
    paths.append(fcr_figure(result, out_dir / "fcr.png", label=label))
    if truth is not None:
        paths.append(errors_figure(result, truth, out_dir / "errors.png", label=label))
    return paths
