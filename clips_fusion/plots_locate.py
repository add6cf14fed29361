"""Figures of the ``clips locate`` job (matplotlib, Agg; PNG files).

* ``candidates_<member>.png`` — the member's candidate cells over the floor plan at a few moments
  (Fig. 1e of the paper, as the candidates shrink), with the estimate and, when known, the truth;
* ``tracks.png`` — every member's estimated track (solid once converged) and the truth (grey);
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


def _colours(n: int):
    plt = _plt()
    cmap = plt.get_cmap("tab10")
    return [cmap(i % 10) for i in range(n)]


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
    fig.savefig(buf, format="png", dpi=110)
    _plt().close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def candidates_figure(snapshots, member: str, floorplan, path: Path) -> Path:
    """One panel per snapshot: the member's candidate cells, estimate (x) and truth (star)."""
    plt = _plt()
    snaps = [s for s in snapshots if s.member == member]
    n = max(len(snaps), 1)
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 4.1), squeeze=False)
    cells = floorplan.cell_xy_m
    for ax, s in zip(axes[0], snaps):
        draw_floor(ax, floorplan)
        if s.candidates.size:
            c = cells[s.candidates]
            ax.scatter(c[:, 0], c[:, 1], s=max(2.0, 30.0 * floorplan.cell_m / 2.0 * (48 / max(floorplan.shape))), marker="s",
                       color="tab:orange", alpha=0.7, linewidths=0, label="candidates")
        if s.xy_m is not None:
            ax.plot(*s.xy_m, marker="x", color="tab:red", markersize=10, mew=2.0, label="estimate", zorder=5)
        if s.truth_xy_m is not None:
            ax.plot(*s.truth_xy_m, marker="*", color="tab:green", markersize=9, markeredgecolor="k", label="truth", zorder=6)
        fcr = s.candidates.size / max(floorplan.n_accessible, 1)
        ax.set_title(f"t = {s.t_s:.0f} s: {s.candidates.size} cells (FCR {100 * fcr:.1f} %)", fontsize=9)
        ax.tick_params(labelsize=7)
    if snaps:
        axes[0][-1].legend(loc="lower left", fontsize=7, framealpha=0.8)
    fig.suptitle(f"{member}: candidate cells", fontsize=11)
    fig.tight_layout()
    return _save(fig, path)


def tracks_figure(result, floorplan, truth, path: Path) -> Path:
    """Every member's estimated track over the floor plan (dotted before convergence), truth dashed."""
    from .locate import convergence_index

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 7.0))
    draw_floor(ax, floorplan)
    for m, col in zip(result.members, _colours(len(result.members))):
        tl = result.timelines[m]
        if truth is not None:
            tt, txy = truth.track(m)
            if tt.size:
                ax.plot(txy[:, 0], txy[:, 1], color=col, lw=1.0, ls="--", alpha=0.55)
        if len(tl) == 0:
            continue
        k = convergence_index(tl.converged)
        xy = tl.xy_m
        if k is None:
            ax.plot(xy[:, 0], xy[:, 1], color=col, lw=1.0, ls=":", label=f"{m} (not converged)")
        else:
            ax.plot(xy[: k + 1, 0], xy[: k + 1, 1], color=col, lw=0.8, ls=":")
            ax.plot(xy[k:, 0], xy[k:, 1], color=col, lw=2.0, label=f"{m}")
            ax.plot(xy[k, 0], xy[k, 1], marker="o", color=col, markeredgecolor="k")
        fin = np.flatnonzero(np.isfinite(xy[:, 0]))
        if fin.size:
            ax.plot(xy[fin[-1], 0], xy[fin[-1], 1], marker="s", color=col, markeredgecolor="k")
    ax.set_title("estimated tracks (dotted before converging, o converged, ■ end" + ("; dashed: truth)" if truth is not None else ")"), fontsize=10)
    ax.legend(loc="best", fontsize=8, framealpha=0.85)
    fig.tight_layout()
    return _save(fig, path)


def smoothed_figure(result, floorplan, truth, path: Path) -> Path:
    """Every member's smoothed track (the whole mission's evidence, :attr:`LocateResult.smoothed`)
    over the floor plan, with a band of ± its spread; truth dashed."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 7.0))
    draw_floor(ax, floorplan)
    drawn = 0
    for m, col in zip(result.members, _colours(len(result.members))):
        if truth is not None:
            tt, txy = truth.track(m)
            if tt.size:
                ax.plot(txy[:, 0], txy[:, 1], color=col, lw=1.0, ls="--", alpha=0.55)
        tr = result.smoothed.get(m)
        if tr is None or not np.isfinite(tr.xy_m[:, 0]).any():
            continue
        xy = tr.xy_m
        ax.scatter(xy[:, 0], xy[:, 1], s=np.clip(np.nan_to_num(tr.spread_m), 0.0, 10.0) ** 2 * 6.0, color=col, alpha=0.08, lw=0)
        s = result.summaries[m]
        err = "" if s.median_smoothed_error_m is None else f", median error {s.median_smoothed_error_m:.1f} m"
        ax.plot(xy[:, 0], xy[:, 1], color=col, lw=1.6, label=f"{m}{err}")
        drawn += 1
        fin = np.flatnonzero(np.isfinite(xy[:, 0]))
        ax.plot(xy[fin[0], 0], xy[fin[0], 1], marker="^", color=col, markeredgecolor="k")
        ax.plot(xy[fin[-1], 0], xy[fin[-1], 1], marker="s", color=col, markeredgecolor="k")
    ax.set_title("smoothed tracks, given the whole mission (▲ start, ■ end, shading: spread"
                 + ("; dashed: truth)" if truth is not None else ")"), fontsize=10)
    if drawn:
        ax.legend(loc="best", fontsize=8, framealpha=0.85)
    else:  # no beacon round (--no-rss, or no beacons): the smoothed tracks have no point
        ax.text(0.5, 0.5, "no smoothed track: it is placed at the beacon rounds, and there are none",
                transform=ax.transAxes, ha="center", va="center", fontsize=9,
                bbox=dict(facecolor="white", alpha=0.85, edgecolor="none"))
    fig.tight_layout()
    return _save(fig, path)


def fcr_figure(result, path: Path) -> Path:
    """FCR = |candidates| / N against distance walked, one line per member (log scale)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    for m, col in zip(result.members, _colours(len(result.members))):
        tl = result.timelines[m]
        if len(tl) == 0:
            continue
        fcr = np.maximum(tl.n_candidates, 0.5) / max(result.n_cells, 1)
        ax.step(tl.distance_m, 100 * fcr, where="post", color=col, label=m)
        s = result.summaries[m]
        if s.distance_to_converge_m is not None:
            ax.axvline(s.distance_to_converge_m, color=col, lw=0.8, ls=":")
    ax.set_yscale("log")
    ax.set_xlabel("distance walked (m)")
    ax.set_ylabel("feasible coordinate ratio (%)")
    ax.set_title("FCR vs distance walked (dotted: converged)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def errors_figure(result, truth, path: Path) -> Path:
    """Error of the estimate (solid) and mean candidate error (thin) against distance walked."""
    from .locate import position_errors_m

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    for m, col in zip(result.members, _colours(len(result.members))):
        tl = result.timelines[m]
        if len(tl) == 0:
            continue
        ax.plot(tl.distance_m, position_errors_m(tl, truth), color=col, lw=1.6, label=f"{m} estimate")
        ax.plot(tl.distance_m, tl.candidate_error_m, color=col, lw=0.7, alpha=0.6)
    ax.axhline(3.0, color="k", lw=0.8, ls="--")
    ax.set_xlabel("distance walked (m)")
    ax.set_ylabel("error (m)")
    ax.set_title("positioning error (thin: mean over candidates; dashed: 3 m)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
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


def write_figures(out_dir: Path, result, floorplan, truth=None) -> list[Path]:
    """All figures of the job into ``out_dir``; returns the paths."""
    out_dir = Path(out_dir)
    paths = [candidates_figure(result.snapshots, m, floorplan, out_dir / f)
             for m, f in zip(result.members, candidates_files(result.members))]
    paths.append(tracks_figure(result, floorplan, truth, out_dir / "tracks.png"))
    if getattr(result, "smoothed", None):
        paths.append(smoothed_figure(result, floorplan, truth, out_dir / "smoothed.png"))
    paths.append(fcr_figure(result, out_dir / "fcr.png"))
    if truth is not None:
        paths.append(errors_figure(result, truth, out_dir / "errors.png"))
    return paths
