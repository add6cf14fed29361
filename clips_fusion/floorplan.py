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

    Blank lines and lines starting with ``#`` are ignored; characters may be separated by
    whitespace (spaces, tabs, no-break spaces) or commas.  Short lines are padded with ``0`` (a
    warning).
    """
    from pdr.errors import warn

    rows, widths, first_line, n_comments = [], [], None, 0
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            n_comments += bool(line)
            continue
        cells = "".join(line.replace(",", " ").split())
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
        if n_comments:
            raise FloorplanError(f"no grid line: all {n_comments} lines start with # (a comment); a text floor plan "
                                 "uses 1 (accessible), 0 (inaccessible) and W (wall)", path)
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


def load_floorplan(path, cell_m: float = 2.0, **options) -> FloorPlan:
    """Read a floor plan: the paper's text grid, a floor-plan image or an ILC GeoJSON map.

    ``.txt`` / ``.grid`` (text, Fig. 4), ``.png`` / ``.jpg`` / ``.jpeg`` / ``.bmp`` / ``.gif``
    (dark lines are walls), ``.json`` / ``.geojson`` (ILC GeoJSON + ``floor_info.json`` beside it).
    ``options`` go to the format's loader (see :mod:`clips_fusion.floorplan_files`).  Bad files
    raise :class:`~pdr.errors.FloorplanError` (or ``InputNotFoundError``) naming the path.
    """
    from .floorplan_files import load_floorplan as _load

    return _load(path, cell_m=cell_m, **options)


def rooms_and_corridors(
    n_rows: int,
    n_cols: int,
    room_cells: int = 4,
    corridor_cells: int = 2,
    door_every: int = 1,
    seed: int = 0,
    cell_m: float = 2.0,
    name: str = "",
) -> FloorPlan:
    """A deterministic walled building for tests, benchmarks and simulations.

    Layout (rows from the north): an outer wall; bands of ``room | wall | corridor | wall | room | wall``
    repeated southwards; rooms of ``room_cells`` x ``room_cells`` cells separated by 1-cell walls;
    one vertical corridor near the middle joining all the corridors; leftover rows and columns
    make the last rooms larger.  Every room gets a 1-cell door into its corridor when its number
    along the corridor (from the west, from 0) is a multiple of ``door_every`` (1: every room),
    otherwise a door into its western neighbour (the first room east of the vertical corridor
    always opens onto the corridor); door positions are drawn from ``numpy.random.default_rng(seed)``.  Cells that cannot be
    reached from the corridors become walls, so every accessible cell is reachable.

    Parameters
    ----------
    n_rows, n_cols : int
        Grid size in cells (>= 2 * room_cells + corridor_cells + 4 and >= room_cells + 2).
    room_cells : int
        Inner size of a room, cells (>= 1).
    corridor_cells : int
        Corridor width, cells (>= 1).
    door_every : int
        Every how many rooms along a corridor open onto it (>= 1).
    seed : int
        Seed of the door positions.
    cell_m : float
        Cell size, metres.
    """
    for nm, val, lo in (("room_cells", room_cells, 1), ("corridor_cells", corridor_cells, 1), ("door_every", door_every, 1)):
        if int(val) != val or val < lo:
            raise ValueError(f"{nm} = {val!r} must be an integer >= {lo}")
    min_rows = 2 * room_cells + corridor_cells + 4
    if int(n_rows) != n_rows or n_rows < min_rows:
        raise ValueError(f"n_rows = {n_rows!r} must be an integer >= {min_rows} (2 rooms, a corridor and walls)")
    if int(n_cols) != n_cols or n_cols < room_cells + 2:
        raise ValueError(f"n_cols = {n_cols!r} must be an integer >= {room_cells + 2}")
    rng = np.random.default_rng(seed)
    s, w = int(room_cells), int(corridor_cells)
    g = np.full((n_rows, n_cols), WALL, dtype=np.uint8)
    # rows: [W] then bands (room s, W, corridor w, W, room s, W); leftovers stay wall
    room_rows: list[tuple[int, int, int]] = []  # (r0, r1, door_row) door_row: wall row toward the corridor
    corr_rows: list[tuple[int, int]] = []
    r = 1
    period = 2 * s + w + 3
    while r + period - 1 <= n_rows - 1:
        room_rows.append((r, r + s, r + s))  # north room block, its door in the wall below it
        c0 = r + s + 1
        corr_rows.append((c0, c0 + w))
        room_rows.append((c0 + w + 1, c0 + w + 1 + s, c0 + w))  # south block, door in the wall above it
        r = c0 + w + 1 + s + 1
    if room_rows and r < n_rows - 1:  # leftover rows: the southmost rooms grow taller
        r0, _, door_row = room_rows[-1]
        room_rows[-1] = (r0, n_rows - 1, door_row)
    # columns: rooms west and east of a vertical corridor in the middle; leftover columns widen
    # the last room of each side
    vc0 = max(1, (n_cols - w) // 2)
    vc1 = min(n_cols - 1, vc0 + w)

    def fit(c_start, c_stop):  # rooms of width >= s separated by one wall in [c_start, c_stop)
        out, c = [], c_start
        while c + s <= c_stop:
            out.append([c, c + s])
            c += s + 1
        if out:
            out[-1][1] = c_stop
        return [tuple(x) for x in out]

    col_blocks = fit(1, vc0 - 1) + fit(vc1 + 1, n_cols - 1)
    for r0, r1 in corr_rows:
        g[r0:r1, 1 : n_cols - 1] = ACCESSIBLE
    if corr_rows:
        g[corr_rows[0][0] : corr_rows[-1][1], vc0:vc1] = ACCESSIBLE
    for r0, r1, door_row in room_rows:
        for k, (c0, c1) in enumerate(col_blocks):
            g[r0:r1, c0:c1] = ACCESSIBLE
            if k % door_every == 0:
                g[door_row, int(rng.integers(c0, c1))] = ACCESSIBLE
            else:  # door to the western neighbour room
                prev_c1 = col_blocks[k - 1][1]
                if prev_c1 == c0 - 1:
                    g[int(rng.integers(r0, r1)), c0 - 1] = ACCESSIBLE
                else:
                    g[door_row, int(rng.integers(c0, c1))] = ACCESSIBLE
    # keep only what the corridors reach (4-connectivity)
    from scipy import ndimage

    lab, nlab = ndimage.label(g == ACCESSIBLE)
    if nlab > 1 and corr_rows:
        keep = lab[corr_rows[0][0], 1]
        g[(lab != keep) & (lab > 0)] = WALL
    return FloorPlan(g, cell_m=cell_m, name=name or f"rooms_and_corridors({n_rows}x{n_cols}, seed={seed})")
