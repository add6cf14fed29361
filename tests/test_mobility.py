"""Rooms, shortest paths and RRSM walks (clips_fusion.mobility)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clips_fusion.floorplan import FloorPlan, parse_text_grid
from clips_fusion.mobility import (
    PathPlanner,
    find_rooms,
    grid_graph,
    narrow_cells,
    rrsm_walk,
    shortest_path,
    shortest_path_reference,
    team_walks,
)

ROOT = Path(__file__).resolve().parents[1]
PLANS = ROOT / "recordings" / "floorplans"

# Two rooms (3x3 and 3x4) joined by doors onto a one-cell corridor (row 5).
TWO_ROOMS = """
WWWWWWWWWW
W111W1111W
W111W1111W
W111W1111W
WW1WWWW1WW
W11111111W
WWWWWWWWWW
"""


def _plan(text=TWO_ROOMS):
    return parse_text_grid(text)


def _load(name):
    return parse_text_grid((PLANS / name).read_text(), name=name)


def test_narrow_cells_are_doors_and_one_cell_corridors():
    fp = _plan()
    nar = narrow_cells(fp)
    assert nar[4, 2] and nar[4, 7]  # doors in the wall line
    assert nar[5, [1, 3, 4, 5, 6, 8]].all()  # the corridor, except where the doors join it
    assert not nar[5, 2] and not nar[5, 7]
    assert not nar[1:4, 1:4].any() and not nar[1:4, 5:9].any()  # room interiors


def test_find_rooms_two_rooms_behind_doors():
    fp = _plan()
    rooms = find_rooms(fp)
    assert rooms.method == "narrow-passage"
    assert sorted(c.size for c in rooms.cells) == [9, 12]
    idx = fp.index_grid
    assert set(rooms.cells[0]) == set(idx[1:4, 1:4].ravel())
    assert set(rooms.cells[1]) == set(idx[1:4, 5:9].ravel())
    assert rooms.labels[5, 3] == -1 and rooms.labels[4, 2] == -1


def test_wide_corridor_is_not_a_room():
    text = "\n".join(["W" * 14, "W" + "1" * 12 + "W", "W" + "1" * 12 + "W", "WWW1WWWWWWWWWW", "W111WWWWWWWWWW", "W111WWWWWWWWWW", "W" * 14])
    rooms = find_rooms(parse_text_grid(text))
    assert rooms.n_rooms == 1 and rooms.cells[0].size == 6
    assert len(rooms.corridors) == 1 and rooms.corridors[0].size == 24


def test_open_hall_falls_back_to_all_cells():
    fp = parse_text_grid("111\n111\n")
    rooms = find_rooms(fp, min_room_cells=10)
    assert rooms.method == "all-cells" and rooms.n_rooms == fp.n_accessible


def test_labelled_rooms():
    fp = _plan()
    labels = np.full(fp.shape, -1)
    labels[1:4, 1:4] = 7
    rooms = find_rooms(fp, labels=labels)
    assert rooms.method == "labels" and rooms.n_rooms == 1 and rooms.cells[0].size == 9


def test_find_rooms_rejects_bad_parameters():
    with pytest.raises(ValueError, match="min_room_cells"):
        find_rooms(_plan(), min_room_cells=0)
    with pytest.raises(ValueError, match="labels has shape"):
        find_rooms(_plan(), labels=np.zeros((2, 2)))


def test_grid_graph_8_connectivity_does_not_cut_wall_corners():
    fp = parse_text_grid("1W\n11\n")
    g4, g8 = grid_graph(fp, 4), grid_graph(fp, 8)
    assert g4.nnz == 4  # 0-2, 1-2 both ways (cells: (0,0)=0, (1,0)=1, (1,1)=2)
    assert g8.nnz == 4  # the diagonal (0,0)-(1,1) passes the wall corner: not linked
    with pytest.raises(ValueError, match="connectivity"):
        grid_graph(fp, 6)


def test_shortest_path_through_door_and_keeps_straight():
    fp = _plan()
    idx = fp.index_grid
    path = shortest_path(fp, int(idx[1, 1]), int(idx[1, 8]))
    ref = shortest_path_reference(fp, int(idx[1, 1]), int(idx[1, 8]))
    assert path.size == ref.size == 16  # 15 hops: down to the corridor and up the other door
    rc = fp.accessible_rc[path]
    assert (np.abs(np.diff(rc, axis=0)).sum(axis=1) == 1).all()
    turns = (np.diff(np.diff(rc, axis=0), axis=0) != 0).any(axis=1).sum()
    assert turns <= 6


def test_shortest_path_unreachable():
    fp = parse_text_grid("1W1\n")
    with pytest.raises(ValueError, match="cannot be reached"):
        shortest_path(fp, 0, 1)
    with pytest.raises(ValueError, match="cannot be reached"):
        shortest_path_reference(fp, 0, 1)
    with pytest.raises(ValueError, match="start"):
        shortest_path(fp, 5, 1)


@st.composite
def _grids(draw):
    n_r = draw(st.integers(2, 9))
    n_c = draw(st.integers(2, 9))
    cells = draw(st.lists(st.sampled_from([0, 1, 1, 1, 2]), min_size=n_r * n_c, max_size=n_r * n_c))
    g = np.array(cells, dtype=np.uint8).reshape(n_r, n_c)
    g[0, 0] = 1
    return g


@settings(max_examples=60, deadline=None)
@given(_grids(), st.integers(0, 10_000), st.sampled_from([4, 8]))
def test_shortest_path_matches_reference_bfs(grid, pick, conn):
    fp = FloorPlan(grid)
    n = fp.n_accessible
    start, goal = 0, pick % n
    try:
        ref = shortest_path_reference(fp, start, goal, connectivity=conn)
    except ValueError:
        with pytest.raises(ValueError, match="cannot be reached"):
            shortest_path(fp, start, goal, connectivity=conn)
        return
    path = shortest_path(fp, start, goal, connectivity=conn)
    assert path.size == ref.size
    assert path[0] == start and path[-1] == goal
    adj = grid_graph(fp, conn).tocsr()
    assert all(adj[a, b] for a, b in zip(path[:-1], path[1:]))


def test_rrsm_walk_moves_one_cell_per_tick_and_visits_rooms():
    fp = _load("small20.txt")
    rooms = find_rooms(fp)
    rng = np.random.default_rng(3)
    walk = rrsm_walk(fp, rooms, 300, rng)
    assert walk.shape == (301,)
    rc = fp.accessible_rc[walk]
    assert (np.abs(np.diff(rc, axis=0)).sum(axis=1) == 1).all()  # 4-connected, never stands still
    visited = {int(rooms.labels[r, c]) for r, c in rc if rooms.labels[r, c] >= 0}
    assert len(visited) >= 4  # it searches rooms, not one spot
    assert (rrsm_walk(fp, rooms, 300, np.random.default_rng(3)) == walk).all()


def test_team_walks_shape_distinct_starts_and_validation():
    fp = _load("small20.txt")
    rooms = find_rooms(fp)
    planner = PathPlanner(fp)
    w = team_walks(fp, rooms, 5, 12, np.random.default_rng(0), planner=planner)
    assert w.shape == (5, 13) and len(set(w[:, 0])) == 5
    with pytest.raises(ValueError, match="n_members"):
        team_walks(fp, rooms, 0, 3, np.random.default_rng(0))
    with pytest.raises(ValueError, match="n_steps"):
        rrsm_walk(fp, rooms, -1, np.random.default_rng(0))


@pytest.mark.parametrize("name, min_rooms", [("small20.txt", 5), ("building48.txt", 40), ("building100.txt", 150)])
def test_bundled_floorplans_are_connected_and_have_rooms(name, min_rooms):
    from scipy.sparse import csgraph

    fp = _load(name)
    n_comp, _ = csgraph.connected_components(grid_graph(fp), directed=False)
    assert n_comp == 1
    rooms = find_rooms(fp)
    assert rooms.method == "narrow-passage" and rooms.n_rooms >= min_rooms


def test_generator_is_deterministic(tmp_path):
    sys.path.insert(0, str(ROOT / "recordings"))
    try:
        import make_floorplans as mk
    finally:
        sys.path.pop(0)
    for name, spec in mk.PLANS.items():
        text = mk.to_text(mk.building(*spec["args"], **spec["kw"]), spec["header"])
        assert text == (PLANS / f"{name}.txt").read_text(), f"{name}.txt is not what the generator writes"


def test_walkers_never_start_on_an_island_without_rooms():
    from clips_fusion.mobility import walkable_cells

    text = TWO_ROOMS.strip().splitlines()
    text += ["W1WWWWWWWW", "W1WWWWWWWW", "WWWWWWWWWW"]  # a stray pocket below the corridor wall
    fp = parse_text_grid("\n".join(text))
    rooms = find_rooms(fp)
    ok = walkable_cells(fp, rooms)
    island = {int(fp.index_grid[7, 1]), int(fp.index_grid[8, 1])}
    assert ok.size == fp.n_accessible - 2 and not island & set(ok.tolist())
    w = team_walks(fp, rooms, 20, 5, np.random.default_rng(0))
    assert not island & set(w.ravel().tolist())
