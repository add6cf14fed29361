"""Floor plans: loaders (text, image, ILC GeoJSON), the test building, drawing."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

from clips_fusion.floorplan import (
    ACCESSIBLE,
    INACCESSIBLE,
    WALL,
    load_floorplan,
    parse_text_grid,
    rooms_and_corridors,
)
from clips_fusion.floorplan_files import MAP_SUPERSAMPLE, close_diagonal_gaps, load_walkable_mask
from pdr.errors import ClipsWarning, FloorplanError, InputNotFoundError

from conftest import shared_path


# ------------------------------------------------------------------ text
def test_text_file_round_trip(tmp_path):
    fp = rooms_and_corridors(20, 24, seed=2)
    p = tmp_path / "b.txt"
    p.write_text(fp.to_text())
    back = load_floorplan(p, cell_m=1.5)
    np.testing.assert_array_equal(back.grid, fp.grid)
    assert back.cell_m == 1.5 and back.name == "b"
    g = tmp_path / "b.grid"
    g.write_text("# comment\n1 1 W\n1,0,W\n")
    np.testing.assert_array_equal(load_floorplan(g).grid, [[1, 1, 2], [1, 0, 2]])


def test_text_errors_name_file_and_line(tmp_path):
    p = tmp_path / "bad.txt"
    p.write_text("111\n1X1\n")
    with pytest.raises(FloorplanError, match=r"bad.txt:2: unexpected character"):
        load_floorplan(p)
    p.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(FloorplanError, match="bad.txt: not a text floor plan"):
        load_floorplan(p)
    with pytest.raises(InputNotFoundError, match="no such floor-plan file"):
        load_floorplan(tmp_path / "missing.txt")
    (tmp_path / "plan.dwg").write_text("x")
    with pytest.raises(FloorplanError, match="unknown floor-plan type '.dwg'"):
        load_floorplan(tmp_path / "plan.dwg")
    with pytest.raises(ValueError, match="cell_m = 0 must be a positive"):
        load_floorplan(tmp_path / "bad.txt", cell_m=0)


# ------------------------------------------------------------------ the test building
def test_rooms_and_corridors_is_deterministic_connected_and_walled():
    a = rooms_and_corridors(48, 48, seed=5)
    b = rooms_and_corridors(48, 48, seed=5)
    c = rooms_and_corridors(48, 48, seed=6)
    np.testing.assert_array_equal(a.grid, b.grid)
    assert not np.array_equal(a.grid, c.grid)  # doors move with the seed
    _, n_parts = ndimage.label(a.grid == ACCESSIBLE)
    assert n_parts == 1
    g = a.grid
    assert (g[0] == WALL).all() and (g[-1] == WALL).all() and (g[:, 0] == WALL).all() and (g[:, -1] == WALL).all()
    assert 0.5 < a.n_accessible / g.size < 0.8
    assert (g == WALL).sum() > 0.2 * g.size  # really walled rooms, not an open hall
    assert rooms_and_corridors(100, 100).n_accessible >= 5000


def test_rooms_and_corridors_door_every_and_validation():
    few = rooms_and_corridors(30, 40, door_every=3, seed=0)
    _, n_parts = ndimage.label(few.grid == ACCESSIBLE)
    assert n_parts == 1
    with pytest.raises(ValueError, match="n_rows = 5 must be an integer >= 14"):
        rooms_and_corridors(5, 40)
    with pytest.raises(ValueError, match="door_every = 0 must be an integer >= 1"):
        rooms_and_corridors(30, 40, door_every=0)


# ------------------------------------------------------------------ images
def _draw_two_rooms(scale=10, gap=False):
    """A white image 30 x 60 px at 10 px per 2 m cell: an outer wall and one 1-px wall inside."""
    img = np.full((30 * scale // 10, 60 * scale // 10), 255, dtype=np.uint8)
    t = 1
    img[0:t, :] = img[-t:, :] = 0
    img[:, 0:t] = img[:, -t:] = 0
    img[:, 34] = 0  # a thin wall, inside cell column 3
    if gap:
        img[10:20, -t:] = 255  # openings in the outer wall of both rooms
        img[10:20, 0:t] = 255
    return img


def test_image_thin_wall_keeps_rooms_apart(tmp_path):
    p = tmp_path / "plan.png"
    Image.fromarray(_draw_two_rooms()).save(p)
    fp = load_floorplan(p, cell_m=2.0, pixel_m=0.2)  # 10 px a cell
    assert fp.shape == (3, 6)
    assert (fp.grid[:, 3] == WALL).all()
    lab, n_parts = ndimage.label(fp.grid == ACCESSIBLE)
    assert n_parts == 2  # the 1-px wall became a wall cell between the two rooms
    np.testing.assert_array_equal(fp.grid[1], [WALL, ACCESSIBLE, ACCESSIBLE, WALL, ACCESSIBLE, WALL])
    fp2 = load_floorplan(p, cell_m=1.0, pixel_m=0.2)  # 5 px a cell: room interiors appear
    lab, n_parts = ndimage.label(fp2.grid == ACCESSIBLE)
    assert n_parts == 2  # the thin wall separates the two rooms
    assert (fp2.grid[0] == WALL).all() and (fp2.grid[:, 0] == WALL).all()


def test_image_outside_is_inaccessible_and_transparent_is_outside(tmp_path):
    img = np.full((60, 80), 255, dtype=np.uint8)
    img[10:50, 10] = img[10:50, 69] = 0
    img[10, 10:70] = img[49, 10:70] = 0  # a building inside a white margin
    p = tmp_path / "b.png"
    Image.fromarray(img).save(p)
    fp = load_floorplan(p, cell_m=1.0, pixel_m=0.2)
    assert fp.grid[0, 0] == INACCESSIBLE and fp.grid[6, 8] == ACCESSIBLE
    assert (fp.grid[2, 2:14] == WALL).all()
    # RGBA with transparent surroundings
    rgba = np.zeros((60, 80, 4), dtype=np.uint8)
    rgba[12:48, 12:68] = (200, 230, 255, 255)
    Image.fromarray(rgba, "RGBA").save(tmp_path / "t.png")
    ft = load_floorplan(tmp_path / "t.png", cell_m=1.0, pixel_m=0.2)
    assert ft.grid[0, 0] == INACCESSIBLE and ft.grid[6, 8] == ACCESSIBLE


def test_image_errors_and_scale_warning(tmp_path):
    p = tmp_path / "open.png"
    Image.fromarray(_draw_two_rooms(gap=True)).save(p)
    with pytest.raises(FloorplanError, match="open.png: no enclosed free space"):
        load_floorplan(p, cell_m=2.0, pixel_m=0.4)
    (tmp_path / "fake.png").write_text("hello")
    with pytest.raises(FloorplanError, match="fake.png: cannot read the image"):
        load_floorplan(tmp_path / "fake.png")
    Image.fromarray(_draw_two_rooms()).save(tmp_path / "ok.png")
    with pytest.warns(ClipsWarning, match="no scale given"):
        load_floorplan(tmp_path / "ok.png", cell_m=1.0)
    with pytest.raises(ValueError, match="pixel_m = -1 must be a positive"):
        load_floorplan(tmp_path / "ok.png", pixel_m=-1)


def test_close_diagonal_gaps():
    w = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=bool)
    out = close_diagonal_gaps(w)
    # no 2 x 2 block holds exactly a diagonal pair any more
    a, b, c, d = out[:-1, :-1], out[:-1, 1:], out[1:, :-1], out[1:, 1:]
    assert not ((a & d & ~b & ~c) | (b & c & ~a & ~d)).any()
    assert out[w].all()


# ------------------------------------------------------------------ ILC GeoJSON
def _waypoints(folder):
    """TYPE_WAYPOINT (x, y) metres of the ILC path files (pdr.formats when available)."""
    pts = []
    files = sorted(folder.glob("*.txt"))
    try:
        from pdr.formats import load_recording

        for f in files:
            rec = load_recording(f)
            pts.append(np.asarray(rec.truth.waypoints_xy_m, dtype=float))
        return np.concatenate(pts)
    except Exception:  # pdr.formats not ready: a tiny private reader
        pts = []
        for f in files:
            for line in f.read_text(encoding="utf-8", errors="replace").splitlines():
                parts = line.split("\t")
                if len(parts) >= 4 and parts[1] == "TYPE_WAYPOINT":
                    pts.append((float(parts[2]), float(parts[3])))
        return np.array(pts)


def test_ilc_geojson_waypoints_lie_on_or_next_to_accessible_cells():
    gj = shared_path("ilc20", "data", "site2", "F4", "geojson_map.json")
    wps = _waypoints(gj.parent / "path_data_files")
    assert len(wps) == 193
    fp = load_floorplan(gj, cell_m=2.0)
    assert fp.cell_m == 2.0
    # the grid covers floor_info's 236.7 x 219.7 m
    assert fp.shape[1] * 2.0 >= 236.7 and fp.shape[0] * 2.0 >= 219.7
    rc = fp.xy_to_rc(wps)
    assert (fp.code_at_rc(rc) != INACCESSIBLE).mean() > 0.95
    near = ndimage.binary_dilation(fp.grid == ACCESSIBLE, structure=np.ones((3, 3), dtype=bool))
    assert near[rc[:, 0], rc[:, 1]].all()
    assert (fp.grid[rc[:, 0], rc[:, 1]] == ACCESSIBLE).mean() > 0.85
    # walls separate accessible space from the outside everywhere
    outside = fp.grid == INACCESSIBLE
    acc = fp.grid == ACCESSIBLE
    touching = acc & (ndimage.binary_dilation(outside) & ~outside)
    assert not touching.any()


def test_geojson_errors(tmp_path):
    p = tmp_path / "geojson_map.json"
    p.write_text("{\n  \"features\": [\n")
    with pytest.raises(FloorplanError, match=r"geojson_map.json:3: not valid JSON"):
        load_floorplan(p)
    p.write_text(json.dumps({"features": [{"geometry": {"type": "Point", "coordinates": [0, 0]}}]}))
    with pytest.raises(FloorplanError, match="feature 0 .* is not a polygon"):
        load_floorplan(p)
    square = [[[0, 0], [0.001, 0], [0.001, 0.001], [0, 0.001], [0, 0]]]
    shop = [[[0.0002, 0.0002], [0.0008, 0.0002], [0.0008, 0.0008], [0.0002, 0.0008], [0.0002, 0.0002]]]
    p.write_text(json.dumps({"features": [{"geometry": {"type": "Polygon", "coordinates": square}},
                                          {"geometry": {"type": "Polygon", "coordinates": shop}}]}))
    fp = load_floorplan(p, cell_m=4.0)  # 111 m square with an inner 67 m shop
    c = fp.cell_index_at_xy([[10.0, 10.0], [55.0, 55.0]])
    assert c[0] >= 0 and c[1] == -1
    assert fp.grid[tuple(fp.xy_to_rc([55.0, 55.0]))] == INACCESSIBLE


# ------------------------------------------------------------------ drawing
def test_draw_floorplan(tmp_path):
    from clips_fusion.plots_floor import floorplan_figure

    fp = parse_text_grid("WWWW\nW11W\nW11W\nWWWW\n")
    out = tmp_path / "fp.png"
    fig = floorplan_figure(fp, out, cell_values=np.arange(4.0), candidates=[0, 3], truth_xy_m=fp.cell_xy_m[0],
                           value_label="dB")
    assert out.stat().st_size > 1000
    assert len(fig.axes) == 2  # the plan and its colour bar
    with pytest.raises(ValueError, match="one value per accessible cell"):
        floorplan_figure(fp, cell_values=np.arange(3.0))


def _geojson(tmp_path, shops):
    """A 20 x 10 m outline (around lon/lat 0) with rectangular shops given in metres."""
    k = 1.0 / 111319.49

    def rect(x0, y0, x1, y1):
        return {"type": "Polygon", "coordinates": [[[x0 * k, y0 * k], [x1 * k, y0 * k], [x1 * k, y1 * k], [x0 * k, y1 * k], [x0 * k, y0 * k]]]}

    feats = [{"geometry": rect(0, 0, 20, 10)}] + [{"geometry": rect(*s)} for s in shops]
    p = tmp_path / "geojson_map.json"
    p.write_text(json.dumps({"features": feats}))
    return p


def test_geojson_supersampling_keeps_a_corridor_narrower_than_a_cell(tmp_path):
    # two shops leave a 1.2 m corridor (y 5.4 .. 6.6) that no cell centre (y = 5, 7) falls in at 2 m cells
    p = _geojson(tmp_path, [(2, 0, 18, 5.4), (2, 6.6, 18, 10)])
    coarse = load_floorplan(p, cell_m=2.0, supersample=1)
    fine = load_floorplan(p, cell_m=2.0)
    line = np.column_stack([np.linspace(0.5, 19.5, 60), np.full(60, 6.0)])
    assert (coarse.cell_index_at_xy(line) < 0).any()
    assert (fine.cell_index_at_xy(line) >= 0).all()
    lab, n = ndimage.label(fine.grid == ACCESSIBLE)
    assert n == 1
    half = load_floorplan(p, cell_m=2.0, min_walkable_fraction=0.5)
    assert half.n_accessible < fine.n_accessible
    with pytest.raises(ValueError, match="supersample"):
        load_floorplan(p, supersample=0)
    with pytest.raises(ValueError, match="min_walkable_fraction"):
        load_floorplan(p, min_walkable_fraction=0.0)


def test_walkable_mask_supersampling_opens_a_passage_between_cell_centres(tmp_path):
    """The map-matching mask's ``supersample``: a 0.4 m passage (y 4.8 .. 5.2) through a 4 m thick
    block lies between the 0.5 m cells' centres (y 4.75, 5.25): shut when only centres are tested
    (the default), open with 4 x 4 points; wider elsewhere, never narrower."""
    p = _geojson(tmp_path, [(8, 0, 12, 4.8), (8, 5.2, 12, 10)])
    from pdr.map_matching import segment_walkable

    with pytest.warns(ClipsWarning, match="2 separate areas"):  # the loader says the passage is shut
        centre = load_walkable_mask(p)
    assert MAP_SUPERSAMPLE == 1
    with pytest.warns(ClipsWarning, match="2 separate areas"):
        assert np.array_equal(centre.walkable, load_walkable_mask(p, supersample=1).walkable)
    four = load_walkable_mask(p, supersample=4)
    assert centre.cell_m == four.cell_m == 0.5
    assert not segment_walkable(centre, 2.0, 5.0, 18.0, 5.0)[0]
    assert segment_walkable(four, 2.0, 5.0, 18.0, 5.0)[0]
    assert (four.walkable >= centre.walkable).all()
    for bad in (0, 17, 2.0, True, None):
        with pytest.raises(ValueError, match="supersample"):
            load_walkable_mask(p, supersample=bad)


def test_ilc_geojson_walk_polylines_lie_on_accessible_cells():
    gj = shared_path("ilc20", "data", "site2", "F4", "geojson_map.json")
    from pdr.formats import load_recording

    fp = load_floorplan(gj, cell_m=2.0)
    off = []
    for f in sorted((gj.parent / "path_data_files").glob("*.txt")):
        xy = np.asarray(load_recording(f).truth.waypoints_xy_m, float)
        assert (fp.cell_index_at_xy(xy) >= 0).all(), f.name  # every waypoint
        pts = np.concatenate([a + np.linspace(0, 1, 40)[:, None] * (b - a) for a, b in zip(xy[:-1], xy[1:])])
        off.append((fp.cell_index_at_xy(pts) < 0).mean())
    assert max(off) < 0.01  # (centre-only raster: up to 23 % of a walk's polyline off)
