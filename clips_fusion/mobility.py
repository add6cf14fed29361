"""Random room search mobility (RRSM) on a floor-plan grid (Section V-B).

"Initially, each node is located at a randomly chosen position.  Each node chooses a destination
room randomly and moves to the destination through a passage.  When it reaches the destined room,
it again randomly picks and moves to the next destination room.  The nodal speed was set to
2.5 m/s."

This module holds the three pieces of that sentence, as pure functions over a
:class:`~clips_fusion.floorplan.FloorPlan`:

* :func:`find_rooms` — the rooms of a floor plan (connected regions of accessible cells behind
  doors), found by *narrow-passage removal* (see its Notes), or given as labels;
* :func:`shortest_path` — a shortest path between two cells on the grid graph (4-connected by
  default: one step = one cell = ``cell_m`` metres), with few turns; :func:`shortest_path_reference`
  is the plain breadth-first search it is tested against;
* :func:`rrsm_walk` / :func:`team_walks` — the RRSM cell sequence of one node / a team, one cell
  per tick, so every node has walked ``k · cell_m`` metres after ``k`` ticks and the tick lasts
  ``cell_m / speed_mps`` seconds.

Glossary: a *cell* is an accessible cell given by its cell index (row-major order of accessible
cells, the index of the RSS map); ``rc`` is (row, col); x east, y north.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from .floorplan import ACCESSIBLE, FloorPlan

_STEPS_4 = ((-1, 0), (0, 1), (1, 0), (0, -1))  # N, E, S, W in (d_row, d_col)
_STEPS_8 = _STEPS_4 + ((-1, 1), (1, 1), (1, -1), (-1, -1))


# --------------------------------------------------------------------------------------- rooms
@dataclass(frozen=True, eq=False)
class Rooms:
    """Rooms of a floor plan.

    Attributes
    ----------
    labels : ndarray of int, (n_rows, n_cols)
        Room id of each cell, -1 for cells that belong to no room (walls, doors, narrow corridors).
    cells : tuple of ndarray of int
        ``cells[k]`` are the cell indices of room ``k``, sorted.
    corridors : tuple of ndarray of int
        Regions left after narrow-passage removal that were classed as corridors (thin and long);
        they are walked through, never chosen as destinations.
    method : str
        ``"narrow-passage"``, ``"labels"`` or ``"all-cells"`` (fallback: no rooms found).
    """

    labels: np.ndarray
    cells: tuple
    corridors: tuple = ()
    method: str = "narrow-passage"

    @property
    def n_rooms(self) -> int:
        return len(self.cells)


def _blocked(floorplan: FloorPlan) -> np.ndarray:
    """(n_rows + 2, n_cols + 2) bool: True where a cell is not accessible (padded with True)."""
    acc = floorplan.grid == ACCESSIBLE
    return ~np.pad(acc, 1, constant_values=False)


def narrow_cells(floorplan: FloorPlan) -> np.ndarray:
    """Accessible cells squeezed between two blocked cells, (n_rows, n_cols) bool.

    A cell is *narrow* when its west and east neighbours are both blocked, or its north and south
    neighbours are (blocked = inaccessible, wall or off the grid).  Doors in a wall line and
    one-cell-wide corridors are narrow; the inside of a room is not.
    """
    b = _blocked(floorplan)
    acc = ~b[1:-1, 1:-1]
    west, east = b[1:-1, :-2], b[1:-1, 2:]
    north, south = b[:-2, 1:-1], b[2:, 1:-1]
    return acc & ((west & east) | (north & south))


def find_rooms(
    floorplan: FloorPlan,
    *,
    min_room_cells: int = 4,
    corridor_max_width_cells: int = 2,
    corridor_min_aspect: float = 4.0,
    labels: np.ndarray | None = None,
) -> Rooms:
    """Find the rooms of a floor plan: connected regions of accessible cells behind doors.

    Parameters
    ----------
    floorplan : FloorPlan
    min_room_cells : int, default 4
        Regions smaller than this are not rooms (alcoves, door recesses).
    corridor_max_width_cells : int, default 2
        A region at most this many cells thick ...
    corridor_min_aspect : float, default 4
        ... and at least this many times longer than thick is a corridor, not a room.
    labels : ndarray of int, optional
        Room labels given by the user, (n_rows, n_cols), ``k >= 0`` for room ``k``, negative for
        none.  Used as is (only accessible cells count); the narrow-passage search is skipped.

    Returns
    -------
    Rooms

    Notes
    -----
    Narrow-passage removal.  Doors are accessible cells in a wall line; one-cell corridors are
    accessible cells between two wall lines.  Both are *narrow* (:func:`narrow_cells`: blocked on
    both sides along one axis).  Removing the narrow cells cuts the accessible space at every door;
    the 4-connected components of what is left are the candidate regions.  A region of thickness
    ``w`` (twice the largest chessboard distance from a cell to the region's outside) and length
    ``ℓ`` (longest side of its bounding box) is a corridor when ``w <= corridor_max_width_cells``
    and ``ℓ >= corridor_min_aspect · w``; the other regions of at least ``min_room_cells`` cells
    are rooms.  When no room is found (an open hall), every accessible cell is its own
    destination (``method = "all-cells"``: random waypoint on the grid).
    """
    if int(min_room_cells) < 1:
        raise ValueError(f"min_room_cells = {min_room_cells!r} must be >= 1")
    if int(corridor_max_width_cells) < 0:
        raise ValueError(f"corridor_max_width_cells = {corridor_max_width_cells!r} must be >= 0")
    if not corridor_min_aspect > 0:
        raise ValueError(f"corridor_min_aspect = {corridor_min_aspect!r} must be > 0")
    acc = floorplan.grid == ACCESSIBLE
    index = floorplan.index_grid
    if labels is not None:
        labels = np.asarray(labels)
        if labels.shape != floorplan.shape:
            raise ValueError(f"labels has shape {labels.shape}, the floor plan {floorplan.shape}")
        ids = sorted(int(k) for k in np.unique(labels[acc]) if k >= 0)
        out = np.full(floorplan.shape, -1, dtype=np.int64)
        cells = []
        for new_id, k in enumerate(ids):
            mask = acc & (labels == k)
            out[mask] = new_id
            cells.append(np.sort(index[mask]))
        out.setflags(write=False)
        return Rooms(out, tuple(cells), (), "labels")

    free = acc & ~narrow_cells(floorplan)
    comp, n = ndimage.label(free)  # 4-connectivity
    depth = ndimage.distance_transform_cdt(np.pad(free, 1), metric="chessboard")[1:-1, 1:-1]
    out = np.full(floorplan.shape, -1, dtype=np.int64)
    rooms, corridors = [], []
    for k in range(1, n + 1):
        mask = comp == k
        size = int(mask.sum())
        if size < min_room_cells:
            continue
        rows, cols = np.nonzero(mask)
        length = max(rows.max() - rows.min(), cols.max() - cols.min()) + 1
        width = 2 * int(depth[mask].max())  # depth d <=> thickness 2d - 1 or 2d
        cells = np.sort(index[mask])
        if width <= corridor_max_width_cells and length >= corridor_min_aspect * width:
            corridors.append(cells)
        else:
            out[mask] = len(rooms)
            rooms.append(cells)
    method = "narrow-passage"
    if not rooms:
        method = "all-cells"
        out[acc] = index[acc]
        rooms = [np.array([i]) for i in range(floorplan.n_accessible)]
    out.setflags(write=False)
    return Rooms(out, tuple(rooms), tuple(corridors), method)


# ------------------------------------------------------------------------------- grid graph
def grid_graph(floorplan: FloorPlan, connectivity: int = 4) -> sparse.csr_matrix:
    """Adjacency of accessible cells, (N, N) CSR of ones, in cell-index order.

    ``connectivity=4`` links a cell to its N/E/S/W neighbours; ``8`` adds the diagonals, but only
    where both cells beside the diagonal are accessible (no corner cutting through a wall).
    """
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity = {connectivity!r} must be 4 or 8")
    idx = np.pad(floorplan.index_grid, 1, constant_values=-1)
    src_all, dst_all = [], []
    core = idx[1:-1, 1:-1]
    n_r, n_c = core.shape
    for dr, dc in _STEPS_8 if connectivity == 8 else _STEPS_4:
        nb = idx[1 + dr : 1 + dr + n_r, 1 + dc : 1 + dc + n_c]
        ok = (core >= 0) & (nb >= 0)
        if dr and dc:  # diagonal: both orthogonal cells accessible
            a = idx[1 + dr : 1 + dr + n_r, 1 : 1 + n_c]
            b = idx[1 : 1 + n_r, 1 + dc : 1 + dc + n_c]
            ok &= (a >= 0) & (b >= 0)
        src_all.append(core[ok])
        dst_all.append(nb[ok])
    src = np.concatenate(src_all)
    dst = np.concatenate(dst_all)
    n = floorplan.n_accessible
    return sparse.csr_matrix((np.ones(src.size, dtype=np.int8), (src, dst)), shape=(n, n))


def hop_distances(graph: sparse.csr_matrix, target: int) -> np.ndarray:
    """Number of grid steps from every cell to ``target`` (``inf`` where unreachable)."""
    return csgraph.shortest_path(graph, directed=False, unweighted=True, indices=int(target))


def _neighbours(floorplan: FloorPlan, connectivity: int):
    """(N, K) int array of neighbour cell indices (-1 = none), the order of the step table."""
    steps = _STEPS_8 if connectivity == 8 else _STEPS_4
    idx = np.pad(floorplan.index_grid, 1, constant_values=-1)
    rc = floorplan.accessible_rc + 1
    out = np.full((floorplan.n_accessible, len(steps)), -1, dtype=np.int64)
    for k, (dr, dc) in enumerate(steps):
        nb = idx[rc[:, 0] + dr, rc[:, 1] + dc]
        if dr and dc:
            ok = (idx[rc[:, 0] + dr, rc[:, 1]] >= 0) & (idx[rc[:, 0], rc[:, 1] + dc] >= 0)
            nb = np.where(ok, nb, -1)
        out[:, k] = nb
    return out


def shortest_path(
    floorplan: FloorPlan,
    start: int,
    goal: int,
    *,
    connectivity: int = 4,
    graph: sparse.csr_matrix | None = None,
    neighbours: np.ndarray | None = None,
    dist_to_goal: np.ndarray | None = None,
) -> np.ndarray:
    """A shortest grid path from cell ``start`` to cell ``goal`` that keeps straight when it can.

    Returns the cell indices ``start, ..., goal`` (length = hops + 1).  Among the shortest paths it
    follows the hop-distance field to the goal and, at each cell, keeps the current direction if
    that is still a shortest step (so a walker goes down a corridor rather than zig-zagging).
    Raises ``ValueError`` when the goal cannot be reached.  ``graph``, ``neighbours`` and
    ``dist_to_goal`` may be passed to reuse work across calls.
    """
    n = floorplan.n_accessible
    for name, v in (("start", start), ("goal", goal)):
        if not 0 <= int(v) < n:
            raise ValueError(f"{name} = {v!r} must be a cell index in [0, {n - 1}]")
    if neighbours is None:
        neighbours = _neighbours(floorplan, connectivity)
    if dist_to_goal is None:
        if graph is None:
            graph = grid_graph(floorplan, connectivity)
        dist_to_goal = hop_distances(graph, goal)
    if not np.isfinite(dist_to_goal[start]):
        raise ValueError(f"cell {goal} cannot be reached from cell {start}")
    path = [int(start)]
    cur, direction = int(start), -1
    while cur != goal:
        nbs = neighbours[cur]
        want = dist_to_goal[cur] - 1
        if direction >= 0 and nbs[direction] >= 0 and dist_to_goal[nbs[direction]] == want:
            nxt = int(nbs[direction])
        else:
            k = next(k for k in range(nbs.size) if nbs[k] >= 0 and dist_to_goal[nbs[k]] == want)
            direction, nxt = k, int(nbs[k])
        path.append(nxt)
        cur = nxt
    return np.asarray(path, dtype=np.int64)


def shortest_path_reference(floorplan: FloorPlan, start: int, goal: int, connectivity: int = 4) -> np.ndarray:
    """Plain breadth-first search on the grid (reference for :func:`shortest_path`)."""
    neighbours = _neighbours(floorplan, connectivity)
    prev = {int(start): -1}
    queue = deque([int(start)])
    while queue:
        cur = queue.popleft()
        if cur == goal:
            break
        for nb in neighbours[cur]:
            nb = int(nb)
            if nb >= 0 and nb not in prev:
                prev[nb] = cur
                queue.append(nb)
    if int(goal) not in prev:
        raise ValueError(f"cell {goal} cannot be reached from cell {start}")
    path = [int(goal)]
    while path[-1] != start:
        path.append(prev[path[-1]])
    return np.asarray(path[::-1], dtype=np.int64)


# ------------------------------------------------------------------------------------ RRSM
class PathPlanner:
    """Shortest paths on one floor plan, with the hop-distance field of each goal cached."""

    def __init__(self, floorplan: FloorPlan, connectivity: int = 4):
        self.floorplan = floorplan
        self.connectivity = connectivity
        self.graph = grid_graph(floorplan, connectivity)
        self.neighbours = _neighbours(floorplan, connectivity)
        self._dist: dict[int, np.ndarray] = {}

    def distances_to(self, goal: int) -> np.ndarray:
        d = self._dist.get(goal)
        if d is None:
            d = hop_distances(self.graph, goal)
            if len(self._dist) > 4096:
                self._dist.clear()
            self._dist[goal] = d
        return d

    def path(self, start: int, goal: int) -> np.ndarray:
        return shortest_path(
            self.floorplan,
            start,
            goal,
            neighbours=self.neighbours,
            dist_to_goal=self.distances_to(int(goal)),
        )


def walkable_cells(floorplan: FloorPlan, rooms: Rooms, planner: PathPlanner | None = None) -> np.ndarray:
    """Cells a walker can start from: those connected to at least two room cells (sorted indices).

    Islands of accessible cells that reach no room (or one room of one cell) are left out, so a
    floor plan with a stray pocket still simulates.
    """
    graph = planner.graph if planner is not None else grid_graph(floorplan)
    _, comp = csgraph.connected_components(graph, directed=False)
    room_cells = np.concatenate(rooms.cells) if rooms.n_rooms else np.empty(0, np.int64)
    per_comp = np.bincount(comp[room_cells], minlength=int(comp.max()) + 1)
    return np.flatnonzero(per_comp[comp] >= 2)


def rrsm_walk(
    floorplan: FloorPlan,
    rooms: Rooms,
    n_steps: int,
    rng: np.random.Generator,
    *,
    start: int | None = None,
    planner: PathPlanner | None = None,
) -> np.ndarray:
    """One node's random room search walk: ``n_steps + 1`` cell indices, one cell per tick.

    The node starts at ``start`` (default: a uniformly random :func:`walkable_cells` cell), picks a random
    destination room (different from the room it is in, among the rooms it can reach), a uniformly
    random cell of that room as the goal, and walks the :func:`shortest_path` there; on arrival it
    picks the next room.  The walk never stands still: every tick moves to a neighbouring cell,
    so after ``k`` ticks the node has walked ``k · cell_m`` metres (4-connectivity).

    Parameters
    ----------
    floorplan : FloorPlan
    rooms : Rooms
        From :func:`find_rooms`.
    n_steps : int
        Ticks to walk (>= 0).
    rng : numpy.random.Generator
    start : int, optional
    planner : PathPlanner, optional
        Reuse across walks on the same floor plan (it caches distance fields).
    """
    n_steps = int(n_steps)
    if n_steps < 0:
        raise ValueError(f"n_steps = {n_steps!r} must be >= 0")
    if rooms.n_rooms == 0:
        raise ValueError("the floor plan has no room to walk to")
    planner = planner or PathPlanner(floorplan)
    n = floorplan.n_accessible
    if start is None:
        ok = walkable_cells(floorplan, rooms, planner)
        if ok.size == 0:
            raise ValueError("no accessible cell is connected to a room: nobody can walk on this floor plan")
        cur = int(ok[rng.integers(ok.size)])
    else:
        cur = int(start)
    if not 0 <= cur < n:
        raise ValueError(f"start = {start!r} must be a cell index in [0, {n - 1}]")
    room_of = rooms.labels[floorplan.accessible_rc[:, 0], floorplan.accessible_rc[:, 1]]
    out = [cur]
    reach = np.isfinite(planner.distances_to(cur))
    choices = np.array([k for k, cells in enumerate(rooms.cells) if reach[cells[0]]], dtype=np.int64)
    if choices.size == 0 or (choices.size == 1 and room_of[cur] == choices[0] and rooms.cells[choices[0]].size == 1):
        raise ValueError(f"no room can be reached from cell {cur}: the node cannot move")
    while len(out) <= n_steps:
        here = room_of[cur]
        options = choices[choices != here] if choices.size > 1 else choices
        room = int(options[rng.integers(options.size)])
        cells = rooms.cells[room]
        goal = int(cells[rng.integers(cells.size)])
        if goal == cur:
            continue
        out.extend(int(c) for c in planner.path(cur, goal)[1:])
        cur = out[-1]
    return np.asarray(out[: n_steps + 1], dtype=np.int64)


def team_walks(
    floorplan: FloorPlan,
    rooms: Rooms,
    n_members: int,
    n_steps: int,
    rng: np.random.Generator,
    *,
    planner: PathPlanner | None = None,
) -> np.ndarray:
    """RRSM walks of a team, (n_members, n_steps + 1) cell indices (independent walkers).

    Members start at distinct random :func:`walkable_cells` cells when there are enough of them.
    """
    if int(n_members) < 1:
        raise ValueError(f"n_members = {n_members!r} must be >= 1")
    planner = planner or PathPlanner(floorplan)
    ok = walkable_cells(floorplan, rooms, planner)
    if ok.size == 0:
        raise ValueError("no accessible cell is connected to a room: nobody can walk on this floor plan")
    starts = ok[rng.choice(ok.size, size=int(n_members), replace=int(n_members) > ok.size)]
    return np.stack([rrsm_walk(floorplan, rooms, n_steps, rng, start=int(s), planner=planner) for s in starts])
