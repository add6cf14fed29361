"""Figures of the ``clips locate`` job (matplotlib, Agg; PNG files).

* ``candidates_<member>.png`` — the member's candidate cells over the floor plan at a few moments
  (Fig. 1e of the paper, as the candidates shrink), with the estimate and, when known, the truth;
* ``tracks.png`` — every member's estimated track (solid once converged), named at its end, and the truth;
* ``fcr.png`` — feasible coordinate ratio FCR = |candidates| / N against distance walked (Figs. 14, 17);
* ``errors.png`` — with truth: error of the estimate and mean candidate error (Table III) against
  distance walked.
"""

from __future__ import annotations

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


def _short(name: str, n: int = LABEL_MAX_CHARS) -> str:
    return name if len(name) <= n else name[: n - 1] + "…"


def _outside_legend(ax, **kwargs) -> None:
    """The legend to the right of the axes, where it covers no track; long labels cut."""
    handles = kwargs.pop("handles", None)
    if handles is None:
        handles, _ = ax.get_legend_handles_labels()
    for h in handles:
        h.set_label(_short(h.get_label(), LABEL_MAX_CHARS + 24))  # a name and what is said of it
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=8,
              framealpha=0.9, **kwargs)


def _tight(fig, **kwargs) -> None:
    """``fig.tight_layout`` without matplotlib's "not applied" warning on the user's terminal (the
    figure is saved with ``bbox_inches="tight"`` either way)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        fig.tight_layout(**kwargs)


def _name_at(ax, xy, name: str, colour) -> None:
    """The member's name beside a point of its track (colours alone repeat in large teams)."""
    ax.annotate(_short(name), xy, xytext=(4, 4), textcoords="offset points", fontsize=7, color="k", zorder=7,
                bbox=dict(boxstyle="round,pad=0.15", facecolor="white", edgecolor=colour, alpha=0.85, lw=1.0))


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
    lines, n_estimates = [], 0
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
        _name_at(ax, end, m, col)
    if n_estimates == 0:
        _note(ax, "no member had an estimate: the candidates never formed one cluster\n"
                  "(walk further, or check the beacons and the floor plan)")
    ax.set_title("estimated tracks" + (f" — {label}" if label else ""), fontsize=10)
    _outside_legend(ax, handles=lines + _marker_handles(truth))
    _tight(fig)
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
    handles = []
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
        _name_at(ax, (xy[fin[-1], 0], xy[fin[-1], 1]), m, col)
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
    return _save(fig, path)


def fcr_figure(result, path: Path, label: str = "") -> Path:
    """FCR = |candidates| / N against distance walked, one line per member (log scale); each
    member's distance to converge (for good) is a dotted line and in its legend entry."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    for m, col in zip(result.members, _colours(len(result.members))):
        tl = result.timelines[m]
        s = result.summaries[m]
        conv = s.distance_to_converge_m
        name = f"{m} (converged at {conv:.0f} m)" if conv is not None else f"{m} (not converged)"
        if len(tl) == 0:
            ax.plot([], [], color=col, label=f"{m} (no event)")
            continue
        fcr = np.maximum(tl.n_candidates, 0.5) / max(result.n_cells, 1)
        ax.step(tl.distance_m, 100 * fcr, where="post", color=col, label=name)
        if conv is not None:
            ax.axvline(conv, color=col, lw=0.8, ls=":")
    ax.set_yscale("log")
    ax.set_xlabel("distance walked (m)")
    ax.set_ylabel(f"feasible coordinate ratio (% of {result.n_cells:,} cells)")
    ax.set_title("FCR vs distance walked (dotted: converged)" + (f" — {label}" if label else ""), fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    _outside_legend(ax)
    _tight(fig)
    return _save(fig, path)


def errors_figure(result, truth, path: Path, label: str = "") -> Path:
    """Error of the estimate (solid) and mean candidate error (thin) against distance walked; the
    error axis is linear to 5 m and logarithmic beyond (symlog), so metres after converging stay
    readable beside the tens of metres before."""
    from .locate import position_errors_m

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    for m, col in zip(result.members, _colours(len(result.members))):
        tl = result.timelines[m]
        if len(tl) == 0:
            continue
        err = position_errors_m(tl, truth)
        has = np.isfinite(err).any()
        ax.plot(tl.distance_m, err, color=col, lw=1.6, label=f"{m}" if has else f"{m} (no estimate)")
        ax.plot(tl.distance_m, tl.candidate_error_m, color=col, lw=0.7, alpha=0.6)
    ax.axhline(3.0, color="k", lw=0.8, ls="--")
    ax.set_yscale("symlog", linthresh=5.0, linscale=1.5)
    ax.set_ylim(bottom=0.0)
    from matplotlib.ticker import FixedLocator, ScalarFormatter

    ax.yaxis.set_major_locator(FixedLocator([0, 1, 2, 3, 4, 5, 10, 20, 50, 100, 200, 500]))
    ax.yaxis.set_major_formatter(ScalarFormatter())
    ax.set_xlabel("distance walked (m)")
    ax.set_ylabel("error (m; log above 5 m)")
    ax.set_title("positioning error (thick: estimate; thin: mean over candidates; dashed: 3 m)"
                 + (f"\n{label}" if label else ""), fontsize=10)
    ax.grid(True, alpha=0.3)
    _outside_legend(ax)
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
