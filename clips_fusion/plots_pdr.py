"""Trajectory figure of `clips pdr` (matplotlib, Agg backend: no display needed).

A pure plotting module over plain data: :func:`trajectory_figure` builds a
:class:`matplotlib.figure.Figure` (no pyplot, no global state), :func:`trajectory_png` renders it
to PNG bytes, and :func:`truth_in_track_frame` / :func:`run_description` prepare what the figure
shows from arrays and strings."""

from __future__ import annotations

import io

import numpy as np

MIN_HALF_EXTENT_M = 5.0  # the axes span at least ±5 m: a short walk is not a zoomed speck
DIRECT_TURN_LABELS_MAX = 6  # more turns than this: numbered on the plot, angles listed beside it
LISTED_TURNS_MAX = 40  # more than this (a long walk): the markers only, and turns.csv named for the angles
NO_STEPS_TEXT = "no steps detected — nothing walked"
NO_HEADING_TEXT = "no heading sensor: direction arbitrary, shown due north"
NO_HEADING_MATCHED_TEXT = "no heading sensor: direction from the floor plan's walls alone"
TRUTH_LABEL = "ground truth (waypoints)"
TURN_SIGN = "+ = right, clockwise"


def truth_in_track_frame(track_t_s, track_x_m, track_y_m, waypoints_t_s, waypoints_xy_m, map_frame: bool = False):
    """Waypoints (k, 2) ready to draw over a track, or None when there are none.

    ``map_frame``: the track was map-matched and the waypoints are in the floor plan's frame
    already (ILC): returned as they are.  Otherwise the track starts at (0, 0) at its own first
    row (the recording's start) and the waypoints are in some other local frame: they are shifted
    (not rotated: both are x east, y north) so that the first waypoint lies on the track's position
    at the first waypoint's time (linear between the track's rows, held before its first row and
    after its last)."""
    if waypoints_xy_m is None or waypoints_t_s is None:
        return None
    w = np.asarray(waypoints_xy_m, float).reshape(-1, 2)
    wt = np.asarray(waypoints_t_s, float).ravel()
    ok = np.all(np.isfinite(w), axis=1) & np.isfinite(wt)
    w, wt = w[ok], wt[ok]
    if not len(w):
        return None
    if map_frame:
        return w.copy()
    t = np.asarray(track_t_s, float)
    x0 = float(np.interp(wt[0], t, np.asarray(track_x_m, float)))
    y0 = float(np.interp(wt[0], t, np.asarray(track_y_m, float)))
    return w - w[0] + np.array([x0, y0])


def run_description(result, floorplan_name=None, profile_name=None, recording_note=None) -> str:
    """The subtitle: what was run (recording, heading source, stride source, map matching)."""
    heading = getattr(result, "heading", None)
    parts = [] if not recording_note else [str(recording_note)]
    parts.append("heading from none (no heading sensor)" if heading is None else f"heading from {heading.source}")
    if getattr(result, "stride_source", "static") == "profile":
        parts.append(f"stride from profile {profile_name}" if profile_name else "stride from profile")
    else:
        parts.append("static stride")
    lines = [" · ".join(parts)]
    mt = getattr(result, "map_matched", None)
    if getattr(result, "frame", "start") == "floorplan":
        line = f"map-matched on {floorplan_name}" if floorplan_name else "map-matched"
        if mt is not None and len(getattr(mt, "heading_offset_deg", ())):
            line += (f" (heading offset {float(mt.heading_offset_deg[-1]):+.1f}°, "
                     f"stride scale {float(mt.stride_scale[-1]):.3f})")
        lines.append(line)
    return "\n".join(lines)


def _overlap(a, b) -> float:
    """Overlap area of two boxes (x0, y0, x1, y1) (0 when disjoint or only touching)."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    return w * h if (w > 0 and h > 0) else 0.0


# offsets (points) tried for a turn label: diagonals, then sides, then further out
_DIRECTIONS = [(1, 1), (-1, 1), (1, -1), (-1, -1), (1, 0), (-1, 0), (0, 1), (0, -1)]
_RADII_PT = (7, 14, 24, 36, 50)
_LABEL_BOX = {"boxstyle": "square,pad=0.1", "facecolor": "white", "edgecolor": "none", "alpha": 0.75}


def _dense_px(ax, xy, step_px: float = 3.0) -> np.ndarray:
    """A polyline (k, 2) in data units as display points about ``step_px`` apart."""
    p = ax.transData.transform(np.asarray(xy, float).reshape(-1, 2))
    if len(p) < 2:
        return p
    out = [p[:1]]
    for a, b in zip(p[:-1], p[1:]):
        n = max(1, int(np.hypot(*(b - a)) // step_px))
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.concatenate(out)


def _place_labels(fig, ax, renderer, xs, ys, texts, markers_xy, lines_xy, color):
    """Annotate (xs, ys) with ``texts``, each at the offset (of :data:`_RADII_PT` × :data:`_DIRECTIONS`)
    that overlaps no label placed before, no marker of ``markers_xy`` and as little of the polylines
    ``lines_xy`` as it can, near its point and inside the axes.  Far labels get a leader line.
    Returns the annotations."""
    ax_box = ax.get_window_extent(renderer)
    pt = fig.dpi / 72.0
    half = 4.5 * pt  # a marker's half size in pixels
    markers = [(px - half, py - half, px + half, py + half)
               for px, py in ax.transData.transform(np.asarray(markers_xy, float).reshape(-1, 2))]
    line_pts = np.concatenate([_dense_px(ax, l) for l in lines_xy]) if lines_xy else np.zeros((0, 2))
    gap = 1.5 * pt  # labels keep this far apart
    placed, out = [], []
    for x, y, s in zip(xs, ys, texts):
        ann = ax.annotate(s, (x, y), textcoords="offset points", xytext=(0, 0), fontsize=8, color=color, ha="left",
                          va="bottom", annotation_clip=False, zorder=6, bbox=dict(_LABEL_BOX))
        bb = ann.get_window_extent(renderer)
        w, h = bb.width, bb.height
        px, py = ax.transData.transform((x, y))
        best = None
        for r in _RADII_PT:
            for dx, dy in _DIRECTIONS:
                ox, oy = px + dx * r * pt, py + dy * r * pt
                x0 = ox if dx > 0 else (ox - w if dx < 0 else ox - w / 2)
                y0 = oy if dy > 0 else (oy - h if dy < 0 else oy - h / 2)
                box = (x0, y0, x0 + w, y0 + h)
                grown = (x0 - gap, y0 - gap, x0 + w + gap, y0 + h + gap)
                cost = 1e4 * sum(_overlap(grown, p) for p in placed) / (w * h)
                cost += 1e2 * sum(_overlap(box, m) for m in markers) / (w * h)
                if len(line_pts):
                    cost += 3.0 * int(np.sum((line_pts[:, 0] > box[0]) & (line_pts[:, 0] < box[2])
                                             & (line_pts[:, 1] > box[1]) & (line_pts[:, 1] < box[3])))
                if not (ax_box.x0 <= box[0] and box[2] <= ax_box.x1 and ax_box.y0 <= box[1] and box[3] <= ax_box.y1):
                    cost += 1e6
                cost += 1.0 * r
                if best is None or cost < best[0]:
                    best = (cost, r, dx, dy, box)
        _, r, dx, dy, box = best
        ann.remove()
        ann = ax.annotate(s, (x, y), textcoords="offset points", xytext=(dx * r, dy * r), fontsize=8, color=color,
                          ha="left" if dx > 0 else ("right" if dx < 0 else "center"),
                          va="bottom" if dy > 0 else ("top" if dy < 0 else "center"), annotation_clip=False,
                          zorder=6, bbox=dict(_LABEL_BOX),
                          arrowprops=None if r <= _RADII_PT[0] else {  # far from its marker: a thin leader line
                              "arrowstyle": "-", "color": color, "lw": 0.5, "shrinkA": 0, "shrinkB": 4})
        ann.set_gid("turn-label")
        placed.append(box)
        out.append(ann)
    return out


def _limits(xs, ys, pad_frac: float, pad_min_m: float):
    """Axis limits over the data with a margin, each span at least 2 × MIN_HALF_EXTENT_M."""
    lims = []
    for v in (xs, ys):
        v = v[np.isfinite(v)]
        lo, hi = (float(v.min()), float(v.max())) if len(v) else (0.0, 0.0)
        span = hi - lo
        pad = max(pad_min_m, pad_frac * span)
        lo, hi = lo - pad, hi + pad
        if hi - lo < 2 * MIN_HALF_EXTENT_M:
            c = 0.5 * (lo + hi)
            lo, hi = c - MIN_HALF_EXTENT_M, c + MIN_HALF_EXTENT_M
        lims.append((lo, hi))
    return lims


def trajectory_figure(result, title: str = "", truth_xy_m=None, dpi: int = 110, walkable=None, *,
                      subtitle: str | None = None, floorplan_name=None, profile_name=None, recording_note=None,
                      truth_label: str = TRUTH_LABEL):
    """The figure of :func:`trajectory_png` (a :class:`matplotlib.figure.Figure` with an Agg canvas,
    laid out and ready to render); same arguments."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    tr = result.track
    n_steps = max(len(tr) - 1, 0)
    matched = getattr(result, "frame", "start") == "floorplan"
    no_heading = getattr(result, "heading", None) is None and n_steps > 0
    # axes of a fixed size in inches at the left; legend (and turn list) to its right; the saved
    # PNG is cropped to what is drawn (bbox_inches="tight")
    fig = Figure(figsize=(9.6, 6.6), dpi=dpi)
    FigureCanvasAgg(fig)
    W, H = fig.get_size_inches()
    ax = fig.add_axes((0.85 / W, 0.75 / H, 5.3 / W, 5.1 / H))  # inches: 5.3 wide, 5.1 tall
    handles = []
    if walkable is not None:
        w = np.asarray(walkable.walkable, dtype=bool)
        n_rows, n_cols = w.shape
        extent = (walkable.origin_x_m, walkable.origin_x_m + n_cols * walkable.cell_m,
                  walkable.origin_y_m, walkable.origin_y_m + n_rows * walkable.cell_m)
        ax.imshow(np.where(w, 0.97, 0.72), cmap="gray", vmin=0.0, vmax=1.0, origin="upper", extent=extent,
                  interpolation="nearest", zorder=0)
    xs_all, ys_all = [np.asarray(tr.x_m, float)], [np.asarray(tr.y_m, float)]
    dr = getattr(result, "dead_reckoned", None)
    if matched and dr is not None and len(dr):
        dx, dy = dr.x_m - dr.x_m[0] + tr.x_m[0], dr.y_m - dr.y_m[0] + tr.y_m[0]
        ax.plot(dx, dy, "-", color="tab:orange", lw=0.8, alpha=0.8, label="dead reckoning before matching")
        xs_all.append(dx)
        ys_all.append(dy)
    if truth_xy_m is not None and len(np.asarray(truth_xy_m).reshape(-1, 2)):
        tw = np.asarray(truth_xy_m, float).reshape(-1, 2)
        ax.plot(tw[:, 0], tw[:, 1], "-o", color="black", lw=0.7, ms=2.5 if len(tw) <= 100 else 1.0,
                mew=1.0 if len(tw) <= 100 else 0.0, alpha=0.85,
                zorder=3, label=truth_label,
                gid="truth")
        xs_all.append(tw[:, 0])
        ys_all.append(tw[:, 1])
    label = "map-matched track" if matched else "track"
    if no_heading:
        ax.plot(tr.x_m, tr.y_m, "--", color="0.55", lw=1.5, zorder=4, gid="track",
                label=f"{label} ({result.distance_m:.1f} m; direction unknown)")
    else:
        ax.plot(tr.x_m, tr.y_m, "-", color="tab:blue", lw=1.5, zorder=4, gid="track",
                label=f"{label} ({result.distance_m:.1f} m)")
    if n_steps:
        ax.plot(tr.x_m[1:], tr.y_m[1:], ".", color="0.55" if no_heading else "tab:blue", ms=3, zorder=4,
                label=f"steps ({n_steps})")
    on_stairs = getattr(result, "on_stairs", None)
    if on_stairs is not None and n_steps and np.any(on_stairs):
        st = np.flatnonzero(np.asarray(on_stairs, bool)[:n_steps]) + 1
        ax.plot(tr.x_m[st], tr.y_m[st], "D", color="tab:purple", ms=4, mfc="none", mew=1.0, zorder=5,
                label=f"steps on stairs ({len(st)})")
    turns = getattr(result, "turns", None)
    n_turns = 0 if turns is None else len(turns)
    tx = ty = np.zeros(0)
    if n_turns:
        tx = np.interp(turns.t_s, tr.t_s, tr.x_m)
        ty = np.interp(turns.t_s, tr.t_s, tr.y_m)
        ax.plot(tx, ty, "v", color="tab:red", ms=7, zorder=5, label=f"turns ({n_turns}; {TURN_SIGN})")
    ax.plot([tr.x_m[0]], [tr.y_m[0]], "o", color="tab:green", ms=8, zorder=7, label="start")
    ax.plot([tr.x_m[-1]], [tr.y_m[-1]], "s", color="black", ms=7, zorder=7, label="end")
    if walkable is not None:
        handles = [Patch(facecolor="0.97", edgecolor="0.6", lw=0.6, label="floor plan: walkable"),
                   Patch(facecolor="0.72", edgecolor="0.6", lw=0.6, label="floor plan: not walkable")]
    xs, ys = np.concatenate(xs_all), np.concatenate(ys_all)
    (x0, x1), (y0, y1) = (_limits(xs, ys, 0.1, 10.0) if walkable is not None else _limits(xs, ys, 0.05, 1.0))
    box_h_over_w = 5.1 / 5.3  # the axes' shape: the shorter span is widened to it (equal axes, never narrowed)
    if (y1 - y0) < (x1 - x0) * box_h_over_w:
        c, half = 0.5 * (y0 + y1), 0.5 * (x1 - x0) * box_h_over_w
        y0, y1 = c - half, c + half
    else:
        c, half = 0.5 * (x0 + x1), 0.5 * (y1 - y0) / box_h_over_w
        x0, x1 = c - half, c + half
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.grid(True, alpha=0.3)
    h, lab = ax.get_legend_handles_labels()
    leg = ax.legend(h + handles, lab + [p.get_label() for p in handles], loc="upper left",
                    bbox_to_anchor=(1.03, 1.0), borderaxespad=0.0, fontsize=8, framealpha=1.0)
    sub = run_description(result, floorplan_name, profile_name, recording_note) if subtitle is None else subtitle
    if title:
        ax.set_title(title, fontsize=10, pad=8 + (11 * (sub.count("\n") + 1) if sub else 0))
    if sub:
        ax.annotate(sub, (0.5, 1.0), xycoords="axes fraction", xytext=(0, 5), textcoords="offset points",
                    ha="center", va="bottom", fontsize=7.5, color="0.3", gid="subtitle")
    if n_steps == 0:
        ax.text(0.5, 0.7, NO_STEPS_TEXT, transform=ax.transAxes, ha="center", va="center", fontsize=12,
                color="tab:red", zorder=8, gid="message",
                bbox={"boxstyle": "round", "facecolor": "white", "edgecolor": "tab:red", "alpha": 0.9})
    elif getattr(result, "heading", None) is None:
        ax.text(0.5, 0.98, NO_HEADING_MATCHED_TEXT if matched else NO_HEADING_TEXT, transform=ax.transAxes,
                ha="center", va="top", fontsize=9, color="tab:red", zorder=8, gid="message",
                bbox={"boxstyle": "round", "facecolor": "white", "edgecolor": "tab:red", "alpha": 0.9})
    if n_turns > LISTED_TURNS_MAX:  # labels placed one by one against all the others: quadratic, and unreadable
        ax.annotate(f"{n_turns} turns ({TURN_SIGN}): their times and angles are in turns.csv", (0.0, 0.0), xycoords=leg,
                    xytext=(0, -8), textcoords="offset points", ha="left", va="top", fontsize=7.5, color="tab:red",
                    gid="turn-list", annotation_clip=False,
                    bbox={"boxstyle": "round", "facecolor": "white", "edgecolor": "0.8"})
    elif n_turns:
        renderer = fig.canvas.get_renderer()
        ax.apply_aspect()  # the final limits, so that label boxes are measured where they will be drawn
        deltas = np.asarray(turns.delta_deg, float)
        direct = n_turns <= DIRECT_TURN_LABELS_MAX
        texts = [f"{d:+.0f}°" for d in deltas] if direct else [str(i + 1) for i in range(n_turns)]
        lines = [np.column_stack([a, b]) for a, b in zip(xs_all, ys_all)]
        markers = np.column_stack([np.r_[tx, tr.x_m[0], tr.x_m[-1]], np.r_[ty, tr.y_m[0], tr.y_m[-1]]])
        _place_labels(fig, ax, renderer, tx, ty, texts, markers, lines, "tab:red")
        if not direct:
            items = [f"{i + 1}: {d:+.0f}°" for i, d in enumerate(deltas)]
            rows = ["   ".join(f"{s:<9}" for s in items[k:k + 4]).rstrip() for k in range(0, len(items), 4)]
            ax.annotate(f"turns ({TURN_SIGN}):\n" + "\n".join(rows), (0.0, 0.0), xycoords=leg, xytext=(0, -8),
                        textcoords="offset points", ha="left", va="top", fontsize=7.5, family="monospace",
                        color="tab:red", gid="turn-list", annotation_clip=False,
                        bbox={"boxstyle": "round", "facecolor": "white", "edgecolor": "0.8"})
    return fig


def trajectory_png(result, title: str = "", truth_xy_m=None, dpi: int = 110, walkable=None, **kwargs) -> bytes:
    """PNG bytes of a dead-reckoned trajectory: path, steps (dots), turns (triangles, labelled with
    their signed angle, + = right/clockwise; numbered and listed beside the plot when there are
    many), steps on stairs, start and end; x east, y north, equal axes spanning at least ±5 m; the
    legend outside the axes on the right.

    ``truth_xy_m`` (k, 2), when given, is drawn as small dots joined by a thin line, labelled
    ``truth_label`` (default "ground truth (waypoints)"); put it in the track's frame with
    :func:`truth_in_track_frame`.  The subtitle says what was run (:func:`run_description` of
    ``result`` with ``floorplan_name``, ``profile_name`` and ``recording_note``, or ``subtitle``
    verbatim).  A result without steps, or without a heading sensor, says so on the figure (the
    latter's track dashed grey: its direction is arbitrary).

    Map-aided results (``result.frame == "floorplan"``): ``walkable`` (a
    :class:`pdr.map_matching.WalkableMask`) is drawn underneath (walkable ground light, the rest
    grey, both in the legend), and the dead reckoning before matching (``result.dead_reckoned``,
    moved to the same start) as a thin orange line, so the correction the walls made is visible."""
    fig = trajectory_figure(result, title=title, truth_xy_m=truth_xy_m, dpi=dpi, walkable=walkable, **kwargs)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight", pad_inches=0.15)
    return buf.getvalue()
