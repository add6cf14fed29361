"""Floor plans, scenarios and malformed inputs of kinds not in ../shared, as users bring them.

Every input is generated here, in tmp folders: images in modes and polarities the project's plans
are never saved in, GeoJSON in metres or with null geometries, text grids from other editors,
scenario files with typos, shared recordings and UTF-16 CSVs.  Each command must work (maybe with a
`warning:` line) or print `error: <file>[:<line>]: ...` and exit 2, never a traceback; a floor
plan given in two equivalent formats must give the same accessible cells.  Cases already covered
by test_floorplan.py, test_scenario*.py and test_cli_robustness.py are not repeated.
"""

from __future__ import annotations

import json
import re
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from clips_fusion.floorplan import load_floorplan
from pdr.errors import ClipsWarning, FloorplanError

from conftest import scenario_problems

ROOT = Path(__file__).resolve().parents[1]
SMALL20 = ROOT / "recordings" / "floorplans" / "small20.txt"
K_DEG = 1.0 / 111319.49  # degrees of latitude per metre (the loader's constant)


def one_error(result, where, pattern):
    code, out, err = result
    assert code == 2 and "Traceback" not in err, err
    errors = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, err
    assert errors[0].startswith(f"error: {where}: "), errors[0]
    assert re.search(pattern, errors[0]), errors[0]


def load(path, **kw):
    """load_floorplan, returning (plan, warning texts)."""
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        fp = load_floorplan(path, **kw)
    return fp, [str(w.message) for w in rec if issubclass(w.category, ClipsWarning)]


# ----------------------------------------------------------------------------- images


def _small20_pixels(px_per_cell: int = 10, outside: float = 1.0) -> np.ndarray:
    """small20 as a grey image, walls 0, floor 1 and its outside ``outside`` (float), ``px_per_cell``
    pixels per cell."""
    rows = [ln for ln in SMALL20.read_text().splitlines() if ln and not ln.startswith("#")]
    g = np.array([[0.0 if ch == "W" else outside if ch == "0" else 1.0 for ch in r] for r in rows])
    return np.kron(g, np.ones((px_per_cell, px_per_cell)))


def _save_variant(kind: str, path: Path) -> Path:
    img = _small20_pixels()
    if kind == "grey16_dark_grey_walls":  # walls 12 % grey, floor 92 %: PIL's 8-bit conversion clipped both to white
        Image.fromarray(np.where(img > 0, 60000, 8000).astype(np.uint16)).save(path)
    elif kind == "white_on_black":
        Image.fromarray(((1 - img) * 255).astype(np.uint8)).save(path)
    elif kind == "walls_on_transparent_canvas":  # a CAD export: black walls, nothing else drawn
        rgba = np.zeros(img.shape + (4,), np.uint8)
        rgba[img == 0] = (0, 0, 0, 255)
        Image.fromarray(rgba, "RGBA").save(path)
    elif kind == "grey_alpha_opaque":
        Image.fromarray((img * 255).astype(np.uint8)).convert("LA").save(path)
    elif kind == "float_tiff_0_to_1":
        Image.fromarray(img.astype(np.float32)).save(path)
    else:
        raise AssertionError(kind)
    return path


@pytest.mark.parametrize("kind, suffix, warning", [
    ("grey16_dark_grey_walls", ".png", None),
    ("white_on_black", ".png", r"mostly dark: read as light walls on a dark background"),
    ("walls_on_transparent_canvas", ".png", None),
    ("grey_alpha_opaque", ".png", None),
    ("float_tiff_0_to_1", ".tif", None),
])
def test_image_variants_give_the_text_grid(tmp_path, kind, suffix, warning):
    p = _save_variant(kind, tmp_path / f"plan{suffix}")
    fp, warns = load(p, cell_m=2.0, pixel_m=0.2)
    ref = load_floorplan(SMALL20, 2.0)
    np.testing.assert_array_equal(fp.cell_xy_m, ref.cell_xy_m)
    if warning is None:
        assert not warns, warns
    else:
        assert any(re.search(warning, w) for w in warns), warns


def test_dark_surroundings_are_not_read_as_an_inverted_plan(tmp_path):
    """A light building on a dark page is mostly dark but its walls are still the dark lines."""
    img = np.zeros((600, 600))
    img[100:300, 100:300] = _small20_pixels(outside=0.0)  # 200 x 200 px building (2 m cells at 0.2 m/px)
    Image.fromarray((img * 255).astype(np.uint8)).save(tmp_path / "page.png")
    fp, warns = load(tmp_path / "page.png", cell_m=2.0, pixel_m=0.2)
    assert fp.n_accessible == load_floorplan(SMALL20, 2.0).n_accessible
    assert not any("mostly dark" in w for w in warns)


def test_cell_counts_match_a_naive_reference():
    from clips_fusion.floorplan_files import _cell_counts

    rng = np.random.default_rng(3)
    for h, w, cell_px in [(57, 33, 3.3), (10, 10, 4.9), (40, 41, 1.0), (100, 7, 12.5)]:
        mask = rng.random((h, w)) < 0.1
        n_rows, n_cols = int(np.ceil(h / cell_px)), int(np.ceil(w / cell_px))
        ref = np.zeros((n_rows, n_cols), int)
        for i, j in zip(*np.nonzero(mask)):
            ref[min(int(i / cell_px), n_rows - 1), min(int(j / cell_px), n_cols - 1)] += 1
        np.testing.assert_array_equal(_cell_counts(mask, cell_px, n_rows, n_cols), ref)


def test_a_large_scan_is_read_in_a_few_bytes_per_pixel(tmp_path):
    """4000 x 4000 px: the loader used to hold the image as float64 RGBA (32 bytes a pixel, 512 MB)."""
    import tracemalloc

    a = np.full((4000, 4000), 255, np.uint8)
    a[::400, :] = a[:, ::400] = a[-1, :] = a[:, -1] = 0  # 10 x 10 rooms of 8 m
    Image.fromarray(a).convert("1").save(tmp_path / "scan.png")
    tracemalloc.start()
    try:
        fp, warns = load(tmp_path / "scan.png", cell_m=2.0, pixel_m=0.02)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    # 2 m cells of 100 px: rooms of 3 x 3 free cells, the last row and column of rooms 2 cells deep
    assert fp.shape == (40, 40) and fp.n_accessible == 9 * 9 * 9 + 2 * 9 * 6 + 4
    assert peak < 150e6, peak
    assert any("100 separate areas" in w for w in warns)  # no doors


# ----------------------------------------------------------------------------- GeoJSON


def _rect(x0, y0, x1, y1, scale=K_DEG):
    return [[x0 * scale, y0 * scale], [x1 * scale, y0 * scale], [x1 * scale, y1 * scale], [x0 * scale, y1 * scale],
            [x0 * scale, y0 * scale]]


def _write_geojson(folder: Path, doc, text: str | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / "geojson_map.json"
    p.write_text(text if text is not None else json.dumps(doc), encoding="utf-8")
    return p


def _poly(*rings):
    return {"type": "Polygon", "coordinates": list(rings)}


def _fc(*geometries):
    return {"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}, "geometry": g} for g in geometries]}


# a 20 x 10 m floor with a 4 x 4 m shop, on 2 m cells; the same plan as a text grid (origin one cell
# south-west of the outline, as the GeoJSON loader puts it)
SHOP_GRID = """\
WWWWWWWWWWWW
W1111111111W
W1111111111W
W1111WW1111W
W1111WW1111W
W1111111111W
WWWWWWWWWWWW
"""


@pytest.mark.parametrize("units", ["degrees", "metres", "utm_metres"])
def test_geojson_in_degrees_or_metres_gives_the_text_grid(tmp_path, units):
    scale, x0, y0 = {"degrees": (K_DEG, 0.0, 0.0), "metres": (1.0, 0.0, 0.0), "utm_metres": (1.0, 500000.0, 4e6)}[units]

    def rect(a, b, c, d):
        return _rect(a + x0, b + y0, c + x0, d + y0, scale) if scale == 1.0 else _rect(a, b, c, d, scale)

    p = _write_geojson(tmp_path / units, _fc(_poly(rect(0, 0, 20, 10)), _poly(rect(8, 2, 12, 6))))
    fp, warns = load(p, cell_m=2.0)
    (tmp_path / "shop.txt").write_text(SHOP_GRID)
    ref = load_floorplan(tmp_path / "shop.txt", 2.0, origin_x_m=-2.0, origin_y_m=-2.0)
    np.testing.assert_allclose(fp.cell_xy_m, ref.cell_xy_m, atol=1e-6)
    if units == "degrees":
        assert not warns, warns
    else:  # was: read as degrees, a 2,000 km floor, MemoryError
        assert any("read as metres, x east and y north" in w for w in warns), warns


def test_geojson_multipolygon_and_holes(tmp_path):
    wings = {"type": "MultiPolygon", "coordinates": [[_rect(0, 0, 10, 10)], [[*_rect(20, 0, 40, 20)], _rect(28, 8, 32, 12)]]}
    fp, warns = load(_write_geojson(tmp_path / "w", _fc(wings)), cell_m=2.0)
    assert fp.n_accessible == 25 + 100 - 4  # two wings, the second with a 4 x 4 m courtyard
    assert fp.cell_index_at_xy(np.array([[30.0, 10.0]]))[0] == -1 and fp.cell_index_at_xy(np.array([[5.0, 5.0]]))[0] >= 0
    assert any("2 separate areas" in w for w in warns)  # the wings are not connected on this floor


@pytest.mark.parametrize("kind", ["null_geometry", "no_geometry_key", "bom", "lone_feature", "lone_polygon"])
def test_geojson_variants_that_load(tmp_path, kind):
    outline, shop = _poly(_rect(0, 0, 20, 10)), _poly(_rect(8, 2, 12, 6))
    text = None
    if kind == "null_geometry":  # valid GeoJSON: a feature without a location (was: AttributeError)
        doc = _fc(outline, shop)
        doc["features"].append({"type": "Feature", "properties": {"name": "kiosk"}, "geometry": None})
    elif kind == "no_geometry_key":
        doc = _fc(outline, shop)
        doc["features"].append({"type": "Feature", "properties": {}})
    elif kind == "bom":
        doc, text = None, "\ufeff" + json.dumps(_fc(outline, shop))
    elif kind == "lone_feature":
        doc = {"type": "Feature", "properties": {}, "geometry": outline}
    else:
        doc = outline
    fp, warns = load(_write_geojson(tmp_path / kind, doc, text), cell_m=2.0)
    assert fp.n_accessible == (50 if kind.startswith("lone") else 46)
    if kind in ("null_geometry", "no_geometry_key"):
        assert any("1 feature(s) skipped, not polygons (first: feature 2: it has no geometry)" in w for w in warns), warns


@pytest.mark.parametrize("kind, where, pattern", [
    ("outline_without_geometry", "map", r"feature 0 \(the floor outline\) is not a polygon: it has no geometry"),
    ("nan_coordinate", "map", r"not a finite number \(NaN or infinity\)"),
    ("text_coordinates", "map", r"a ring's points must be \[x, y\] pairs of numbers"),
    ("millimetres", "map", r"spans .*20,000 x 10,000 m read as metres: not the size of a floor"),
    ("continent_in_degrees", "map", r"100\.0 x 100\.0 km read as degrees"),
    ("floor_info_is_a_folder", "info", r"is a folder, not the floor_info\.json file"),
    ("tiny_cell", "map", r"cells, more than 25,000,000; choose a larger cell_m"),
])
def test_bad_geojson_is_one_error_in_rssmap(clips, tmp_path, kind, where, pattern):
    folder = tmp_path / "site"
    outline = _poly(_rect(0, 0, 20, 10))
    text, cell = None, "2"
    if kind == "outline_without_geometry":
        doc = {"type": "FeatureCollection", "features": [{"type": "Feature", "geometry": None}, {"geometry": outline}]}
    elif kind == "nan_coordinate":
        doc, text = None, json.dumps(_fc(outline)).replace("0.0,", "NaN,", 1)
    elif kind == "text_coordinates":
        doc = _fc(_poly([["0", "a"], ["1", "b"], ["2", "c"], ["0", "a"]]))
    elif kind == "millimetres":
        doc = _fc(_poly(_rect(0, 0, 20000, 10000, 1.0)))
    elif kind == "continent_in_degrees":
        doc = _fc(_poly(_rect(0, 0, 1e5, 1e5)))
    elif kind == "floor_info_is_a_folder":
        doc = _fc(outline)
        (folder / "floor_info.json").mkdir(parents=True)
    else:
        doc = _fc(_poly(_rect(0, 0, 3000, 3000)))
        cell = "0.5"
    p = _write_geojson(folder, doc, text)
    out = tmp_path / "m.npz"
    one_error(clips("rssmap", p, "--cell-m", cell, "--out", out, "--quiet"),
              p if where == "map" else folder / "floor_info.json", pattern)
    assert not out.exists()


def test_floor_info_with_a_nonsense_size_is_ignored_with_a_warning(tmp_path):
    p = _write_geojson(tmp_path / "site", _fc(_poly(_rect(0, 0, 20, 10))))
    (tmp_path / "site" / "floor_info.json").write_text('{"map_info": {"width": 1e9, "height": 0}}')
    fp, warns = load(p, cell_m=2.0)  # was: a 500-million-cell grid (MemoryError)
    assert fp.n_accessible == 50
    assert any("map_info width = 1e+09, height = 0 ignored" in w for w in warns), warns


# ----------------------------------------------------------------------------- text grids


@pytest.mark.parametrize("edit", ["no_break_spaces", "latin1_comment", "tabs_crlf"])
def test_text_grids_from_other_editors(tmp_path, edit):
    rows = [ln for ln in SMALL20.read_text().splitlines() if ln and not ln.startswith("#")]
    p = tmp_path / "plan.txt"
    if edit == "no_break_spaces":  # copied from a web page or a word processor
        p.write_text("\n".join("\u00a0".join(r) for r in rows) + "\n", encoding="utf-8")
    elif edit == "latin1_comment":  # Windows-1252 in a comment line
        p.write_bytes("# plan du 2e \u00e9tage\n".encode("cp1252") + ("\n".join(rows) + "\n").encode())
    else:
        p.write_bytes(("\r\n".join("\t".join(r) for r in rows) + "\r\n").encode())
    fp, warns = load(p, cell_m=2.0)
    np.testing.assert_array_equal(fp.grid, load_floorplan(SMALL20, 2.0).grid)
    assert not warns


def test_text_grid_of_comments_only_says_so(tmp_path):
    p = tmp_path / "hash.txt"
    p.write_text("###\n#.#\n###\n")  # '#' for walls: every line is a comment
    with pytest.raises(FloorplanError, match=r"hash\.txt: no grid line: all 3 lines start with # \(a comment\)"):
        load_floorplan(p)


def test_two_disconnected_parts_warn_and_still_work(clips, tmp_path):
    p = tmp_path / "two wings.txt"
    p.write_text("\n".join(["W" * 21] + ["W" + "1" * 9 + "W" + "1" * 9 + "W"] * 6 + ["W" * 21]) + "\n")
    code, out, err = clips("rssmap", p, "--out", tmp_path / "m.npz", "--quiet")
    assert code == 0 and "Traceback" not in err, err
    assert re.search(r"warning: .*two wings\.txt: the accessible cells form 2 separate areas \(54, 54 cells\)", err), err
    assert out.startswith(f"{tmp_path / 'm.npz'}: 108 accessible cells")
    # a stray pocket of one cell is not worth a warning
    _, warns = load(SMALL20)
    assert not warns


# ----------------------------------------------------------------------------- simulate


def test_simulate_on_a_plan_nobody_can_walk_is_one_error(clips, tmp_path):
    p = tmp_path / "closet.txt"
    p.write_text("WWW\nW1W\nWWW\n")  # was: ValueError traceback from the mobility model
    one_error(clips("simulate", "--floorplan", p, "--team", "2", "--runs", "1", "--jobs", "1", "--quiet"), p,
              r"nobody can walk on this floor plan")


def test_simulate_anchor_sweep_of_a_small_team_uses_the_counts_it_allows(clips, tmp_path):
    argv = ["simulate", "--floorplan", SMALL20, "--team", "2", "--runs", "1", "--distance", "4", "--jobs", "1",
            "--quiet", "--json", "--sweep", "anchors"]
    code, out, err = clips(*argv)  # was: "anchor counts [2, 3] must be in [0, team size - 1 = 1]" for the defaults
    assert code == 0, err
    assert {r["n_anchors"] for r in json.loads(out)["rows"]} == {0, 1}
    one_error(clips(*argv, "--anchor-counts", "0,5"), "--anchor-counts", r"anchor counts \[5\] .*; give counts below --team")


# ----------------------------------------------------------------------------- scenarios


def _copy(small_scenario: Path, tmp_path: Path, name="s") -> Path:
    d = tmp_path / name
    shutil.copytree(small_scenario, d)
    return d


def _edit(p: Path, f) -> None:
    p.write_text(f(p.read_text(encoding="utf-8")), encoding="utf-8")


@pytest.mark.parametrize("edit, pattern", [
    (lambda s: s.replace("alpha_db = 10.0", "alpha_dB = 5.0"),
     r"scenario\.toml:\d+: unknown key 'alpha_dB': did you mean 'alpha_db'\? \(key names are case-sensitive"),
    (lambda s: s.replace('name = "ana"', 'name = "ana"\noffset = 3.0'),
     r"scenario\.toml:\d+: members\[0\]\.offset: unknown key: did you mean 'offset_s'\?"),
    (lambda s: s.replace("cell_m = 2.0", "Cell_m = 1.0"), r"unknown key 'Cell_m': did you mean 'cell_m'\?"),
])
def test_a_misspelt_key_is_a_problem_not_a_silent_default(tmp_path, small_scenario, edit, pattern):
    d = _copy(small_scenario, tmp_path)
    _edit(d / "scenario.toml", edit)
    problems = scenario_problems(d)
    assert len(problems) == 1 and re.search(pattern, problems[0]), problems


def test_toml_and_file_problems_are_listed_together(clips, tmp_path, small_scenario):
    d = _copy(small_scenario, tmp_path)
    _edit(d / "scenario.toml", lambda s: s.replace("cell_m = 2.0", 'cell_m = "2 m"'))
    _edit(d / "beacons.csv", lambda s: s + "9.0,zed,ana,-50\n9.5,ana,ben,loud\n")
    (d / "members" / "ben.txt").write_text("")
    code, _, err = clips("locate", d, "--out", tmp_path / "out", "--quiet", "--no-figures")
    assert code == 2 and "Traceback" not in err, err
    errors = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert errors[0].startswith(f"error: {d / 'scenario.toml'}: the scenario has 4 problems"), errors
    for pattern in (r"scenario\.toml:\d+: cell_m = '2 m' must be a number", r"beacons\.csv:\d+: bad row: rssi_dbm = 'loud'",
                    r"ben\.txt: member 'ben': ", r"beacons\.csv: receiver 'zed' \(1 row\(s\)\) is not a member"):
        assert any(re.search(pattern, e) for e in errors[1:]), (pattern, errors)
    assert not (tmp_path / "out").exists()


def test_rssmap_of_another_floor_or_a_folder_is_found_before_any_work(clips, tmp_path, small_scenario):
    d = _copy(small_scenario, tmp_path)
    other = tmp_path / "other.txt"
    other.write_text("WWWW\nW11W\nW11W\nWWWW\n")
    assert clips("rssmap", other, "--out", d / "other map.npz", "--quiet")[0] == 0
    np.save(d / "raytraced.npy", np.full((7, 7), 80.0))
    for value, pattern in [("other map.npz", r"the RSS map has 4 cells but the floor plan has 204 accessible cells"),
                           ("raytraced.npy", r"the RSS map has 7 cells but the floor plan has 204"),
                           ("members", r"members: is a folder; name the RSS map file"),
                           ("truth.csv", r"unknown RSS map type '\.csv'")]:
        shutil.copy(small_scenario / "scenario.toml", d / "scenario.toml")
        _edit(d / "scenario.toml", lambda s: s.replace('truth = "truth.csv"', f'truth = "truth.csv"\nrssmap = "{value}"'))
        problems = scenario_problems(d)  # was: found after dead reckoning (or "unknown path-loss file type ''")
        assert len(problems) == 1 and re.search(pattern, problems[0]), problems


def test_members_sharing_a_recording_warn(tmp_path, small_scenario):
    from clips_fusion.scenario import read_scenario_spec

    d = _copy(small_scenario, tmp_path)
    _edit(d / "scenario.toml", lambda s: s.replace("members/ben.txt", "members/ana.zip"))
    with pytest.warns(ClipsWarning, match=r"members 'ana', 'ben' name the same recording .*ana\.zip: each member's phone"):
        read_scenario_spec(d)


def test_member_names_are_read_as_the_csv_files_read_them(tmp_path, small_scenario):
    from clips_fusion.scenario import read_scenario_spec

    d = _copy(small_scenario, tmp_path)
    _edit(d / "scenario.toml", lambda s: s.replace('name = "ben"', 'name = " ben "'))
    assert read_scenario_spec(d).member_names == ("ana", "ben", "chloe")  # was: ' ben ', foreign to beacons.csv


def test_utf16_beacons_and_truth_from_a_spreadsheet_run(clips, tmp_path, small_scenario):
    d = _copy(small_scenario, tmp_path, "équipe 2")
    for name in ("beacons.csv", "truth.csv"):  # Excel's "Unicode text": UTF-16 with a BOM, tab-separated
        text = (d / name).read_text().replace(",", "\t")
        (d / name).write_bytes(text.encode("utf-16"))
    code, _, err = clips("locate", d, "--out", tmp_path / "out", "--quiet", "--no-figures")
    assert code == 0 and "warning:" not in err, err
    rows = (tmp_path / "out" / "positions.csv").read_text().splitlines()
    assert {r.split(",")[1] for r in rows[1:]} == {"ana", "ben", "chloe"}


# ----------------------------------------------------------------------------- interruption


@pytest.mark.parametrize("command", ["locate", "simulate", "rssmap"])
def test_interruption_leaves_no_half_written_output(clips, tmp_path, small_scenario, monkeypatch, command):
    """Ctrl-C while the outputs are being written: status 130, nothing at --out, no temporary left."""
    import clips_fusion.commands.simulate as simulate_cmd
    import clips_fusion.locate as locate_mod

    def interrupt_after(write):
        def wrapped(tmp, *a, **k):
            if write is not None:
                write(tmp, *a, **k)
            else:
                (Path(tmp) / "half.png").write_bytes(b"half")
            raise KeyboardInterrupt
        return wrapped

    if command == "locate":
        monkeypatch.setattr(locate_mod, "write_outputs", interrupt_after(locate_mod.write_outputs))
        argv = ["locate", small_scenario, "--out", tmp_path / "out", "--quiet", "--no-figures"]
    elif command == "simulate":
        monkeypatch.setattr(simulate_cmd, "_write_plots", interrupt_after(None))
        argv = ["simulate", "--floorplan", SMALL20, "--team", "2", "--runs", "1", "--distance", "4", "--jobs", "1",
                "--quiet", "--out", tmp_path / "out"]
    else:
        real = np.savez

        def savez(fh, **arrays):
            real(fh, **arrays)
            raise KeyboardInterrupt

        monkeypatch.setattr(np, "savez", savez)
        argv = ["rssmap", SMALL20, "--out", tmp_path / "out", "--quiet"]
    code, _, err = clips(*argv)
    assert code == 130 and "Traceback" not in err and "interrupted" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == [], list(tmp_path.iterdir())
