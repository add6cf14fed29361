"""Floor-plan grid (Section IV-C, Fig. 4): cells that are accessible (1), inaccessible (0) or wall (W).

Geometry: the grid has ``n_rows`` x ``n_cols`` square cells of side ``cell_m`` metres.  Row 0 is
the *northmost* row (the top line of the paper's text format and of an image); column 0 the
westmost.  The centre of cell (r, c) is at

    x_m = origin_x_m + (c + 0.5) · cell_m            (east)
    y_m = origin_y_m + (n_rows - r - 0.5) · cell_m    (north)

so ``(origin_x_m, origin_y_m)`` is the south-west corner of the grid.  Accessible cells are
numbered 0 .. N-1 in row-major order: that *cell index* is the index of the RSS map (L is N x N)
and of every candidate set.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pdr.errors import FloorplanError

INACCESSIBLE = 0
ACCESSIBLE = 1
WALL = 2
_TEXT_CODES = {"1": ACCESSIBLE, "0": INACCESSIBLE, "W": WALL, "w": WALL}
_CODE_TEXT = {ACCESSIBLE: "1", INACCESSIBLE: "0", WALL: "W"}


@dataclass(frozen=True, eq=False)
class FloorPlan:
    """A floor-plan grid.  ``grid`` is (n_rows, n_cols) uint8 of INACCESSIBLE / ACCESSIBLE / WALL."""

    grid: np.ndarray
    cell_m: float = 2.0
    origin_x_m: float = 0.0
    origin_y_m: float = 0.0
    name: str = ""

    def __post_init__(self):
        g = np.asarray(self.grid)
        if g.ndim != 2 or g.size == 0:
            raise FloorplanError(f"a floor plan grid must be a non-empty 2-D array, got shape {g.shape}")
        if not np.isin(g, (INACCESSIBLE, ACCESSIBLE, WALL)).all():
            raise FloorplanError("grid values must be 0 (inaccessible), 1 (accessible) or 2 (wall)")
        if not (np.isfinite(self.cell_m) and self.cell_m > 0):
            raise FloorplanError(f"cell_m = {self.cell_m!r} must be a positive number of metres")
        g = g.astype(np.uint8, copy=True)
        g.setflags(write=False)
        object.__setattr__(self, "grid", g)

    @property
    def shape(self) -> tuple[int, int]:
        return self.grid.shape

    @cached_property
    def accessible_rc(self) -> np.ndarray:
        """(N, 2) int array of (row, col) of accessible cells, in cell-index order."""
        rc = np.argwhere(self.grid == ACCESSIBLE)
        rc.setflags(write=False)
        return rc

    @property
    def n_accessible(self) -> int:
        return int(self.accessible_rc.shape[0])

    @cached_property
    def index_grid(self) -> np.ndarray:
        """(n_rows, n_cols) int array: the cell index of each accessible cell, -1 elsewhere."""
        idx = np.full(self.grid.shape, -1, dtype=np.int64)
        rc = self.accessible_rc
        idx[rc[:, 0], rc[:, 1]] = np.arange(rc.shape[0])
        idx.setflags(write=False)
        return idx

    @cached_property
    def cell_xy_m(self) -> np.ndarray:
        """(N, 2) centres (x_m, y_m) of the accessible cells, in cell-index order."""
        return self.rc_to_xy(self.accessible_rc)

    def rc_to_xy(self, rc) -> np.ndarray:
        """Centres (x_m, y_m) of cells given as (..., 2) (row, col)."""
        rc = np.asarray(rc, dtype=float)
        x = self.origin_x_m + (rc[..., 1] + 0.5) * self.cell_m
        y = self.origin_y_m + (self.grid.shape[0] - rc[..., 0] - 0.5) * self.cell_m
        return np.stack([x, y], axis=-1)

    def xy_to_rc(self, xy) -> np.ndarray:
        """(row, col) int of the cells containing points (..., 2) (x_m, y_m); may be off the grid."""
        xy = np.asarray(xy, dtype=float)
        c = np.floor((xy[..., 0] - self.origin_x_m) / self.cell_m)
        r = self.grid.shape[0] - 1 - np.floor((xy[..., 1] - self.origin_y_m) / self.cell_m)
        return np.stack([r, c], axis=-1).astype(np.int64)

    def code_at_rc(self, rc) -> np.ndarray:
        """Cell codes at (..., 2) (row, col); INACCESSIBLE off the grid."""
        rc = np.asarray(rc, dtype=np.int64)
        r, c = rc[..., 0], rc[..., 1]
        inside = (r >= 0) & (r < self.grid.shape[0]) & (c >= 0) & (c < self.grid.shape[1])
        out = np.full(r.shape, INACCESSIBLE, dtype=np.uint8)
        out[inside] = self.grid[r[inside], c[inside]]
        return out

    def cell_index_at_xy(self, xy) -> np.ndarray:
        """Cell index of the cell containing each point, -1 where it is not accessible."""
        rc = self.xy_to_rc(xy)
        r, c = rc[..., 0], rc[..., 1]
        inside = (r >= 0) & (r < self.grid.shape[0]) & (c >= 0) & (c < self.grid.shape[1])
        out = np.full(r.shape, -1, dtype=np.int64)
        out[inside] = self.index_grid[r[inside], c[inside]]
        return out

    def to_text(self) -> str:
        """The paper's text format (Fig. 4): one character per cell, one line per row."""
        return "\n".join("".join(_CODE_TEXT[int(v)] for v in row) for row in self.grid) + "\n"


def parse_text_grid(text: str, cell_m: float = 2.0, name: str = "", path=None) -> FloorPlan:
    """Parse the paper's text format (Fig. 4): lines of ``1``, ``0`` and ``W``.

    Blank lines and lines starting with ``#`` are ignored; characters may be separated by spaces
    or commas.  Short lines are padded with ``0`` (a warning).
    """
    from pdr.errors import warn

    rows, widths, first_line = [], [], None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        cells = line.replace(",", "").replace(" ", "").replace("\t", "")
        bad = sorted({ch for ch in cells if ch not in _TEXT_CODES})
        if bad:
            raise FloorplanError(
                f"unexpected character(s) {''.join(bad)!r}; a text floor plan uses 1 (accessible), 0 (inaccessible) and W (wall)",
                path,
                lineno,
            )
        first_line = first_line or lineno
        rows.append([_TEXT_CODES[ch] for ch in cells])
        widths.append(len(cells))
    if not rows:
        raise FloorplanError("empty floor plan: expected lines of 1, 0 and W", path)
    width = max(widths)
    if min(widths) != width:
        warn(f"rows have different lengths ({min(widths)}..{width} cells); short rows are padded with 0", path)
    grid = np.zeros((len(rows), width), dtype=np.uint8)
    for i, row in enumerate(rows):
        grid[i, : len(row)] = row
    fp = FloorPlan(grid, cell_m=cell_m, name=name)
    if fp.n_accessible == 0:
        raise FloorplanError("the floor plan has no accessible (1) cell", path)
    return fp
