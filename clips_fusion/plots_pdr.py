"""Trajectory figure of `clips pdr` (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

import io

import numpy as np


def trajectory_png(result, title: str = "", truth_xy_m=None, dpi: int = 110, walkable=None) -> bytes:
    """PNG bytes of a dead-reckoned trajectory: path, steps (dots), turns (triangles, labelled with
    their signed angle), start and end; x east, y north, equal axes.  ``truth_xy_m`` (k, 2), when
    given, is drawn as a dashed polyline (e.g. waypoints shifted to start at (0, 0)).

    Map-aided results (``result.frame == "floorplan"``): ``walkable`` (a
    :class:`pdr.map_matching.WalkableMask`) is drawn underneath (walkable ground light, the rest
    grey), and the dead reckoning before matching (``result.dead_reckoned``, moved to the same start)
    as a thin orange line, so the correction the walls made is visible."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    tr = result.track
    fig = Figure(figsize=(6.4, 6.0), dpi=dpi)
    ax = fig.add_subplot(1, 1, 1)
    matched = getattr(result, "frame", "start") == "floorplan"
    if walkable is not None:
        w = np.asarray(walkable.walkable, dtype=bool)
        n_rows, n_cols = w.shape
        extent = (walkable.origin_x_m, walkable.origin_x_m + n_cols * walkable.cell_m,
                  walkable.origin_y_m, walkable.origin_y_m + n_rows * walkable.cell_m)
        ax.imshow(np.where(w, 0.97, 0.72), cmap="gray", vmin=0.0, vmax=1.0, origin="upper", extent=extent,
                  interpolation="nearest", zorder=0)
    dr = getattr(result, "dead_reckoned", None)
    if matched and dr is not None and len(dr):
        ax.plot(dr.x_m - dr.x_m[0] + tr.x_m[0], dr.y_m - dr.y_m[0] + tr.y_m[0], "-", color="tab:orange", lw=0.8,
                alpha=0.8, label="dead reckoning before matching")
    label = "map-matched track" if matched else "track"
    ax.plot(tr.x_m, tr.y_m, "-", color="tab:blue", lw=1.5, label=f"{label} ({result.distance_m:.1f} m)")
    if len(tr) > 1:
        ax.plot(tr.x_m[1:], tr.y_m[1:], ".", color="tab:blue", ms=3, label=f"steps ({len(tr) - 1})")
    if len(result.turns):
        tx = np.interp(result.turns.t_s, tr.t_s, tr.x_m)
        ty = np.interp(result.turns.t_s, tr.t_s, tr.y_m)
        ax.plot(tx, ty, "v", color="tab:red", ms=8, label=f"turns ({len(result.turns)})")
        for x, y, d in zip(tx, ty, result.turns.delta_deg):
            ax.annotate(f"{d:+.0f}°", (x, y), textcoords="offset points", xytext=(5, 5), fontsize=8, color="tab:red")
    if truth_xy_m is not None:
        w = np.asarray(truth_xy_m, float)
        ax.plot(w[:, 0], w[:, 1], "--o", color="0.4", ms=3, lw=1, label="ground truth")
    ax.plot([tr.x_m[0]], [tr.y_m[0]], "o", color="tab:green", ms=8, label="start")
    ax.plot([tr.x_m[-1]], [tr.y_m[-1]], "s", color="black", ms=7, label="end")
    if walkable is not None:  # zoom on the walk, not the whole building
        xs = np.r_[tr.x_m, dr.x_m - dr.x_m[0] + tr.x_m[0]] if (matched and dr is not None and len(dr)) else tr.x_m
        ys = np.r_[tr.y_m, dr.y_m - dr.y_m[0] + tr.y_m[0]] if (matched and dr is not None and len(dr)) else tr.y_m
        pad = max(10.0, 0.1 * max(np.ptp(xs), np.ptp(ys)))
        ax.set_xlim(xs.min() - pad, xs.max() + pad)
        ax.set_ylim(ys.min() - pad, ys.max() + pad)
        ax.set_aspect("equal", adjustable="box")
    else:
        ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()
