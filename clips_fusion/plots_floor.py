"""Matplotlib drawing of a floor plan, with optional per-cell values and candidate cells.

Reused by the other figure modules: :func:`draw_floorplan` draws onto a given ``Axes`` in metres
(x east, y north) and returns it; :func:`floorplan_figure` makes a figure and optionally saves it.
"""

from __future__ import annotations

import numpy as np

from .floorplan import ACCESSIBLE, INACCESSIBLE, WALL, FloorPlan

FLOOR_COLOURS = {INACCESSIBLE: (0.82, 0.82, 0.82), ACCESSIBLE: (1.0, 1.0, 1.0), WALL: (0.15, 0.15, 0.18)}


def _extent(fp: FloorPlan):
    n_rows, n_cols = fp.shape
    return (fp.origin_x_m, fp.origin_x_m + n_cols * fp.cell_m, fp.origin_y_m, fp.origin_y_m + n_rows * fp.cell_m)


def draw_floorplan(
    ax,
    floorplan: FloorPlan,
    cell_values=None,
    candidates=None,
    truth_xy_m=None,
    cmap: str = "viridis",
    value_label: str | None = None,
    candidate_colour: str = "tab:red",
    grid_lines: bool = False,
):
    """Draw ``floorplan`` on ``ax`` (metres), optionally colouring accessible cells.

    Parameters
    ----------
    ax : matplotlib Axes
    floorplan : FloorPlan
    cell_values : (N,) array_like, optional
        One value per accessible cell (cell-index order), e.g. a path-loss column or a belief;
        NaN cells stay white.  A colour bar is added when ``value_label`` is given.
    candidates : int array_like, optional
        Cell indices to mark (feasible points, candidate set).
    truth_xy_m : (2,) or (P, 2) array_like, optional
        True positions to mark with a star.
    grid_lines : bool
        Draw the cell boundaries.
    """
    fp = floorplan
    rgb = np.zeros(fp.shape + (3,))
    for code, colour in FLOOR_COLOURS.items():
        rgb[fp.grid == code] = colour
    ext = _extent(fp)
    ax.imshow(rgb, extent=ext, origin="upper", interpolation="nearest")
    if cell_values is not None:
        vals = np.asarray(cell_values, dtype=float)
        if vals.shape != (fp.n_accessible,):
            raise ValueError(f"cell_values must have one value per accessible cell ({fp.n_accessible}), got shape {vals.shape}")
        img = np.full(fp.shape, np.nan)
        rc = fp.accessible_rc
        img[rc[:, 0], rc[:, 1]] = vals
        im = ax.imshow(np.ma.masked_invalid(img), extent=ext, origin="upper", interpolation="nearest", cmap=cmap)
        if value_label:
            ax.figure.colorbar(im, ax=ax, label=value_label, shrink=0.8)
    if candidates is not None:
        idx = np.asarray(candidates, dtype=np.int64).ravel()
        if idx.size and (idx.min() < 0 or idx.max() >= fp.n_accessible):
            raise ValueError(f"candidates must be cell indices in 0..{fp.n_accessible - 1}")
        xy = fp.cell_xy_m[idx]
        ax.scatter(xy[:, 0], xy[:, 1], s=max(4.0, 60.0 / np.sqrt(max(len(idx), 1))), c=candidate_colour, marker="s",
                   linewidths=0, label="candidates", zorder=3)
    if truth_xy_m is not None:
        t = np.atleast_2d(np.asarray(truth_xy_m, dtype=float))
        ax.scatter(t[:, 0], t[:, 1], s=120, marker="*", c="gold", edgecolors="k", label="truth", zorder=4)
    if grid_lines:
        n_rows, n_cols = fp.shape
        xs = fp.origin_x_m + np.arange(n_cols + 1) * fp.cell_m
        ys = fp.origin_y_m + np.arange(n_rows + 1) * fp.cell_m
        ax.vlines(xs, ext[2], ext[3], colors="0.85", linewidths=0.3)
        ax.hlines(ys, ext[0], ext[1], colors="0.85", linewidths=0.3)
    ax.set_xlim(ext[0], ext[1])
    ax.set_ylim(ext[2], ext[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, east)")
    ax.set_ylabel("y (m, north)")
    if fp.name:
        ax.set_title(fp.name)
    return ax


def floorplan_figure(floorplan: FloorPlan, path=None, title: str | None = None, **kwargs):
    """A new figure with :func:`draw_floorplan` (``title`` in place of the plan's name); saved to
    ``path`` (atomically) when given."""
    import io

    from matplotlib.figure import Figure  # no pyplot: no global state, no GUI backend

    n_rows, n_cols = floorplan.shape
    w = 8.0
    fig = Figure(figsize=(w, max(3.0, w * n_rows / max(n_cols, 1))))
    ax = fig.subplots()
    draw_floorplan(ax, floorplan, **kwargs)
    if title is not None:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    if path is not None:
        from pdr.atomic import atomic_write_bytes

        buf = io.BytesIO()
        fmt = str(path).rsplit(".", 1)[-1].lower() if "." in str(path) else "png"
        fig.savefig(buf, format=fmt, dpi=120, bbox_inches="tight")
        atomic_write_bytes(path, buf.getvalue())
    return fig
