"""Trajectory figure of `clips pdr` (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

import io

import numpy as np


def trajectory_png(result, title: str = "", truth_xy_m=None, dpi: int = 110) -> bytes:
    """PNG bytes of a dead-reckoned trajectory: path, steps (dots), turns (triangles, labelled with
    their signed angle), start and end; x east, y north, equal axes.  ``truth_xy_m`` (k, 2), when
    given, is drawn as a dashed polyline (e.g. waypoints shifted to start at (0, 0))."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    tr = result.track
    fig = Figure(figsize=(6.4, 6.0), dpi=dpi)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(tr.x_m, tr.y_m, "-", color="tab:blue", lw=1.5, label=f"track ({result.distance_m:.1f} m)")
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
