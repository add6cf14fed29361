"""Generate the bundled floor plans (text format of the paper's Fig. 4): ``python recordings/make_floorplans.py``.

Deterministic: the same script writes the same files, byte for byte.  Each building is a footprint
of wall (W) inside an inaccessible (0) margin, crossed by corridors (1) of given rows/columns and
widths; the blocks between corridors are walled and split recursively into rectangular rooms
(1) separated by one-cell walls (W); every room gets a door (a 1 in its wall) onto a corridor when
it touches one, and doors are added between neighbouring regions until the whole floor is
connected.  Some blocks are voids (courtyards, shafts: 0 inside their walls).

Files (2 m cells):

* ``floorplans/building48.txt`` — 48 × 48 cells (96 m × 96 m), paper-like (the UCLA grid of Figs. 4
  and 7 is 48 × 48): a ring of corridors round a courtyard, one 2-cell-wide main corridor.
* ``floorplans/building100.txt`` — 100 × 100 cells (200 m × 200 m), three corridors each way.
* ``floorplans/corridors48.txt`` — 48 × 48 cells, a second paper-like plan: three long east-west
  corridors crossed by two north-south ones, small rooms off them, no courtyard (checks that
  building48 is not unusually hard or easy).
* ``floorplans/small20.txt`` — 20 × 20 cells, four rooms on a corridor (fast tests and demos).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import ndimage

INACCESSIBLE, ACCESSIBLE, WALL = 0, 1, 2
_CHAR = {INACCESSIBLE: "0", ACCESSIBLE: "1", WALL: "W"}


def _split(rect, rng, max_room, min_room, out):
    r0, r1, c0, c1 = rect
    h, w = r1 - r0 + 1, c1 - c0 + 1
    if h <= max_room and w <= max_room:
        out.append(rect)
        return
    if h >= w:
        lo, hi = r0 + min_room, r1 - min_room
        if lo > hi:
            out.append(rect)
            return
        s = int(rng.integers(lo, hi + 1))
        _split((r0, s - 1, c0, c1), rng, max_room, min_room, out)
        _split((s + 1, r1, c0, c1), rng, max_room, min_room, out)
    else:
        lo, hi = c0 + min_room, c1 - min_room
        if lo > hi:
            out.append(rect)
            return
        s = int(rng.integers(lo, hi + 1))
        _split((r0, r1, c0, s - 1), rng, max_room, min_room, out)
        _split((r0, r1, s + 1, c1), rng, max_room, min_room, out)


def _intervals(n, corridors):
    """Block intervals [a, b] of the interior 2 .. n-3 between corridors (r, width)."""
    edges, start = [], 2
    for r, w in sorted(corridors):
        if r - 2 >= start:
            edges.append((start, r - 2))
        start = r + w + 1
    if n - 3 >= start:
        edges.append((start, n - 3))
    return edges


def building(
    n_rows: int,
    n_cols: int,
    h_corridors,
    v_corridors,
    *,
    voids=(),
    max_room: int = 7,
    min_room: int = 3,
    seed: int = 0,
) -> np.ndarray:
    """A walled building grid (codes 0/1/2), see the module docstring.

    ``h_corridors`` / ``v_corridors`` are (first row / column, width) pairs; ``voids`` are
    (block row number, block column number) of blocks left inaccessible.
    """
    rng = np.random.default_rng(seed)
    g = np.full((n_rows, n_cols), INACCESSIBLE, dtype=np.uint8)
    g[1 : n_rows - 1, 1 : n_cols - 1] = WALL
    for r, w in h_corridors:
        g[r : r + w, 2 : n_cols - 2] = ACCESSIBLE
    for c, w in v_corridors:
        g[2 : n_rows - 2, c : c + w] = ACCESSIBLE
    corridor = g == ACCESSIBLE
    rooms = []
    for bi, (r0, r1) in enumerate(_intervals(n_rows, h_corridors)):
        for bj, (c0, c1) in enumerate(_intervals(n_cols, v_corridors)):
            if (bi, bj) in voids:
                g[r0 : r1 + 1, c0 : c1 + 1] = INACCESSIBLE
                continue
            leaves = []
            _split((r0, r1, c0, c1), rng, max_room, min_room, leaves)
            for a0, a1, b0, b1 in leaves:
                g[a0 : a1 + 1, b0 : b1 + 1] = ACCESSIBLE
                rooms.append((a0, a1, b0, b1))
    # one door per room onto a corridor where it touches one
    for a0, a1, b0, b1 in rooms:
        options = []
        for c in range(b0, b1 + 1):
            if a0 - 2 >= 0 and corridor[a0 - 2, c]:
                options.append((a0 - 1, c))
            if a1 + 2 < n_rows and corridor[a1 + 2, c]:
                options.append((a1 + 1, c))
        for r in range(a0, a1 + 1):
            if b0 - 2 >= 0 and corridor[r, b0 - 2]:
                options.append((r, b0 - 1))
            if b1 + 2 < n_cols and corridor[r, b1 + 2]:
                options.append((r, b1 + 1))
        if options:
            r, c = options[int(rng.integers(len(options)))]
            g[r, c] = ACCESSIBLE
    # connect what is left: open a wall cell between two different regions until one region
    while True:
        lab, n = ndimage.label(g == ACCESSIBLE)
        if n <= 1:
            break
        sizes = np.bincount(lab.ravel())
        sizes[0] = 0
        main = int(np.argmax(sizes))
        opened = False
        walls = np.argwhere(g == WALL)
        order = rng.permutation(len(walls))
        for k in order:
            r, c = walls[k]
            for (r1, c1), (r2, c2) in (((r - 1, c), (r + 1, c)), ((r, c - 1), (r, c + 1))):
                if not (0 <= r1 < n_rows and 0 <= r2 < n_rows and 0 <= c1 < n_cols and 0 <= c2 < n_cols):
                    continue
                l1, l2 = lab[r1, c1], lab[r2, c2]
                if l1 and l2 and l1 != l2 and main in (l1, l2):
                    g[r, c] = ACCESSIBLE
                    opened = True
                    break
            if opened:
                break
        if not opened:  # pragma: no cover - the layouts above always connect
            raise RuntimeError("could not connect the floor plan")
    return g


def to_text(grid: np.ndarray, header: str) -> str:
    lines = [f"# {h}" for h in header.strip().splitlines()]
    lines += ["".join(_CHAR[int(v)] for v in row) for row in grid]
    return "\n".join(lines) + "\n"


PLANS = {
    "building48": dict(
        args=(48, 48, [(15, 1), (31, 2)], [(14, 1), (32, 1)]),
        kw=dict(voids={(1, 1)}, max_room=7, min_room=3, seed=48),
        header="building48: 48 x 48 cells of 2 m, paper-like test building (generated by recordings/make_floorplans.py)\n"
        "1 accessible, 0 inaccessible, W wall; corridor ring round a courtyard, rooms with doors",
    ),
    "building100": dict(
        args=(100, 100, [(20, 1), (48, 2), (76, 1)], [(22, 1), (50, 2), (77, 1)]),
        kw=dict(voids={(1, 1), (2, 2)}, max_room=8, min_room=3, seed=100),
        header="building100: 100 x 100 cells of 2 m (generated by recordings/make_floorplans.py)\n"
        "1 accessible, 0 inaccessible, W wall; three corridors each way, two courtyards",
    ),
    "corridors48": dict(
        args=(48, 48, [(9, 1), (23, 2), (38, 1)], [(12, 1), (35, 1)]),
        kw=dict(max_room=6, min_room=3, seed=4848),
        header="corridors48: 48 x 48 cells of 2 m, a second paper-like test building (generated by recordings/make_floorplans.py)\n"
        "1 accessible, 0 inaccessible, W wall; three long east-west corridors, two north-south ones, rooms off them, no courtyard",
    ),
    "small20": dict(
        args=(20, 20, [(9, 1)], []),
        kw=dict(max_room=8, min_room=3, seed=20),
        header="small20: 20 x 20 cells of 2 m, rooms on one corridor (generated by recordings/make_floorplans.py)",
    ),
}


def main() -> None:
    out = Path(__file__).resolve().parent / "floorplans"
    out.mkdir(parents=True, exist_ok=True)
    for name, spec in PLANS.items():
        grid = building(*spec["args"], **spec["kw"])
        path = out / f"{name}.txt"
        path.write_text(to_text(grid, spec["header"]), encoding="utf-8")
        print(f"{path}: {grid.shape[0]} x {grid.shape[1]} cells, {(grid == ACCESSIBLE).sum()} accessible")


if __name__ == "__main__":
    main()
