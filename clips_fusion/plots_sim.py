"""Figures of the simulation sweeps (Figs. 15–18 and Table III of the paper), with matplotlib.

Each function takes the summary rows of :func:`clips_fusion.simulate.run_sweep` (one list per
configuration) and returns a :class:`matplotlib.figure.Figure`; :func:`figure_png` renders one to
PNG bytes for :func:`pdr.atomic.atomic_write_bytes`.  No pyplot state is used (safe in workers and
tests).
"""

from __future__ import annotations

import io
from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from .simulate import PAPER, TABLE3_DISTANCES_M, SummaryRow


def figure_png(fig: Figure, dpi: int = 120) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    return buf.getvalue()


_MARKERS = ("o", "s", "^", "D", "v", "P", "X")
_STYLES = ("-", "--", "-.", ":")


def _new(title: str, xlabel: str, ylabel: str) -> tuple[Figure, object]:
    fig = Figure(figsize=(6.4, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return fig, ax


def plot_alpha(groups: Sequence[Sequence[SummaryRow]], metric: str = "fcr") -> Figure:
    """FCR (Fig. 15) or hit ratio (Fig. 16) of the initial scan against α, one line per team size."""
    if metric not in ("fcr", "hit_ratio"):
        raise ValueError(f"metric = {metric!r} must be 'fcr' or 'hit_ratio'")
    name = "Feasible coordinate ratio" if metric == "fcr" else "Hit ratio"
    fig, ax = _new(f"{name} against slack α (initial scan)", "α (dB)", name + " (%)")
    by_team: dict[int, list[tuple[float, float]]] = {}
    for rows in groups:
        r0 = rows[0]
        by_team.setdefault(r0.config.n_members, []).append((r0.config.alpha_db, getattr(r0, metric)))
    for k, (n, pts) in enumerate(sorted(by_team.items())):
        pts.sort()  # a marker and a line style of its own: equal curves (all at 100 %) stay apart
        ax.plot([a for a, _ in pts], [100 * v for _, v in pts], marker=_MARKERS[k % len(_MARKERS)],
                ls=_STYLES[k % len(_STYLES)], mfc="none", label=f"{n} node{'s' if n > 1 else ''}")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=8)
    return fig


def plot_fcr_vs_distance(groups: Sequence[Sequence[SummaryRow]], label: str = "team") -> Figure:
    """FCR against distance travelled, one line per team size (Fig. 17) or anchor count (Fig. 18)."""
    title = "FCR against distance travelled" + (" (team size)" if label == "team" else " (mobile anchors)")
    fig, ax = _new(title, "distance travelled (m)", "Feasible coordinate ratio (%)")
    for rows in groups:
        c = rows[0].config
        lab = f"{c.n_members} nodes" if label == "team" else f"{c.n_anchors} anchor{'s' if c.n_anchors != 1 else ''}"
        ax.plot([r.distance_m for r in rows], [100 * r.fcr for r in rows], marker=".", label=lab)
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    return fig


def plot_anchors(groups: Sequence[Sequence[SummaryRow]], distance_m: float | None = None) -> Figure:
    """FCR against the number of mobile anchors at one distance (Fig. 18), with the paper's points."""
    xs, ys, at = [], [], []
    for rows in groups:
        row = rows[0] if distance_m is None else min(rows, key=lambda r: abs(r.distance_m - distance_m))
        xs.append(row.config.n_anchors)
        ys.append(100 * row.fcr)
        at.append(row.distance_m)
    where = f" after {at[0]:g} m" if at and all(a == at[0] for a in at) else ""
    fig, ax = _new(f"FCR against known-position members (mobile anchors){where}", "anchors", "FCR (%)")
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # a count of members
    ax.plot(xs, ys, marker="o", label="clips")
    paper = PAPER["fig18_fcr"]
    ax.plot(range(len(paper)), [100 * v for v in paper], marker="s", ls="--", label="paper (Fig. 18)")
    ax.legend(fontsize=8)
    return fig


def plot_table3(with_rss: Sequence[SummaryRow] | None, without_rss: Sequence[SummaryRow] | None) -> Figure:
    """Positioning error mean ± std against distance, with and without RSS, beside Table III."""
    fig, ax = _new("Positioning error against distance (Table III)", "distance travelled (m)", "error (m)")
    for rows, lab in ((with_rss, "clips w/ RSS"), (without_rss, "clips w/o RSS")):
        if rows:
            d = np.array([r.distance_m for r in rows])
            m = np.array([r.error_mean_m for r in rows])
            s = np.array([r.error_std_m for r in rows])
            ax.errorbar(d, m, yerr=s, marker="o", capsize=3, label=lab)
    ax.plot(TABLE3_DISTANCES_M, PAPER["table3_with_rss_mean_m"], "k--", marker="s", mfc="none", label="paper w/ RSS")
    ax.plot(TABLE3_DISTANCES_M, PAPER["table3_without_rss_mean_m"], "k:", marker="^", mfc="none", label="paper w/o RSS")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8)
    return fig
