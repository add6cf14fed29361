"""What a fuzz of the command line found in the sixteenth session (740 runs of mutated recordings,
profiles, floor plans, path-loss matrices and scenarios; every input here is written by the test):

1. ``--out`` naming a device, pipe or socket: the atomic rename replaced the device itself with a
   regular file (``clips calibrate ... --out /dev/null --force`` as root).  Now one ``error:``
   before any work, and a symbolic link is written through (the link is kept);
2. path losses too large for the map's storage type (``--dtype float16`` with 70,000 dB, a model
   with ``--pl0-db 1e308``): a traceback.  Now the model's terms are bounded and the cast is checked;
3. numpy's own overflow messages leaked as ``warning:`` lines without a file (a gyroscope sample
   of 1e308, a GeoJSON coordinate of 1e308), and an empty GeoJSON MultiPolygon gave numpy's
   "need at least one array to concatenate";
4. ``clips simulate --team 100000`` ran without end (now at most 100, and no more than the floor's
   walkable cells hold); a GeoJSON floor at 0.2 m cells spent minutes in the point-in-polygon test
   (each polygon now tests only the points in its bounding box; the plain test is kept as the
   reference the property test compares it with);
5. ``clips calibrate A A`` counted the laps of A twice (now a warning, and A is used once).

A second round (scenarios and map matching) found: a scenario member whose recording's clock jumps
by 1e9 s ran out of memory in dead reckoning, reported as the joint engine's (now the member's walk is
the file's longest part, as ``clips pdr`` reads it); a walk map-matched onto a plan it cannot fit
gave no warning; ``--start-xy -4,3`` gave argparse's bare "expected one argument".
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pdr.formats import writers as W
from pdr.recording import ACCELEROMETER, GYROSCOPE, MAGNETOMETER
from pdr.synth import synthesize_walk

ROOT = Path(__file__).resolve().parents[1]
SMALL20 = ROOT / "recordings" / "floorplans" / "small20.txt"
ROUTE = [(0.0, 0.0), (20.0, 0.0), (20.0, 10.0)]


def one_error(result, pattern: str) -> str:
    code, out, err = result
    assert code == 2, (code, out, err)
    assert "Traceback" not in err, err
    errors = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, err
    assert re.search(pattern, errors[0]), errors[0]
    return err


def no_bare_numpy_warning(err: str) -> None:
    """numpy's RuntimeWarning texts must not reach the user as ``warning:`` lines."""
    assert not re.search(r"^warning: (overflow|invalid value|divide by zero) encountered", err, re.M), err


@pytest.fixture(scope="module")
def walk_csv(tmp_path_factory) -> Path:
    walk = synthesize_walk(ROUTE, 1.3, fs_hz=50.0, seed=1, t0_s=1.7e9, include=(ACCELEROMETER, GYROSCOPE, MAGNETOMETER))
    return W.write_csv(walk.recording, tmp_path_factory.mktemp("walk") / "walk.csv")


# ----------------------------------------------------------------------------- 1. devices and links


def test_output_file_target_refuses_a_pipe_and_writes_through_a_link(tmp_path):
    from pdr.atomic import atomic_write_text, output_file_target
    from pdr.errors import OutputError

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(OutputError, match="is not a regular file"):
        atomic_write_text(fifo, "x")
    assert fifo.is_fifo() and sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]  # no temp file left
    real = tmp_path / "real.json"
    real.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(real.name)
    assert output_file_target(link) == real.resolve()
    atomic_write_text(link, "new")
    assert link.is_symlink() and real.read_text() == "new"
    with pytest.raises(IsADirectoryError):
        output_file_target(tmp_path)
    assert output_file_target(tmp_path / "absent.json") == tmp_path / "absent.json"


@pytest.mark.parametrize("command", ["calibrate", "rssmap"])
def test_out_naming_a_pipe_is_one_error_before_any_work(clips, tmp_path, walk_csv, command):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    argv = (["calibrate", walk_csv, "--distance-m", "30"] if command == "calibrate" else ["rssmap", SMALL20])
    code, out, err = clips(*argv, "--out", fifo, "--force")
    one_error((code, out, err), rf"^error: {re.escape(str(fifo))}: is not a regular file \(a device, pipe or socket\)")
    assert fifo.is_fifo() and "walls" not in err  # refused before the map was built
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]


# ----------------------------------------------------------------------------- 2. path losses too large


@pytest.mark.parametrize("options, pattern", [
    (["--wall-db", "1e5"], r"wall_loss_db = 100000\.0 must be in \[0, 10,000\] dB"),
    (["--pl0-db=1e308"], r"pl0_db = 1e\+308 must be a finite number of dB within ±10,000"),
    (["--exponent-db=-1e308"], r"exponent_db = -1e\+308 must be a finite number of dB within ±10,000"),
])
def test_a_model_far_off_any_floor_is_one_error(clips, tmp_path, options, pattern):
    one_error(clips("rssmap", SMALL20, "--out", tmp_path / "m.npz", "--quiet", *options), pattern)
    assert not (tmp_path / "m.npz").exists()


@pytest.mark.parametrize("value_db, dtype, pattern", [
    (7e4, "float16", r"70000 dB does not fit in float16 \(at most 65504\).*or store float32$"),
    (1e300, "float32", r"1e\+300 dB does not fit in float32 .*check the model or the matrix$"),
])
def test_a_matrix_too_large_for_its_storage_is_one_error_naming_the_matrix(clips, tmp_path, value_db, dtype, pattern):
    from clips_fusion.floorplan import load_floorplan

    n = load_floorplan(SMALL20).n_accessible
    L = np.full((n, n), value_db)
    np.fill_diagonal(L, 0.0)
    mat = tmp_path / "matrix.npy"
    np.save(mat, L)
    err = one_error(clips("rssmap", SMALL20, "--out", tmp_path / "m.npz", "--quiet", "--matrix", mat, "--dtype", dtype),
                    rf"^error: {re.escape(str(mat))}: pathloss_db\[\d+, \d+\] = {pattern}")
    no_bare_numpy_warning(err)
    assert not (tmp_path / "m.npz").exists()


# ----------------------------------------------------------------------------- 3. numpy's messages


def test_an_absurd_gyroscope_sample_is_our_warning_not_numpys(clips, tmp_path, walk_csv):
    lines = walk_csv.read_text().splitlines()
    header = lines[0].split(",")
    gx = next(k for k, h in enumerate(header) if h.lower().startswith("gx"))
    row = lines[20].split(",")
    row[gx] = "1e308"
    lines[20] = ",".join(row)
    bad = tmp_path / "gyro.csv"
    bad.write_text("\n".join(lines) + "\n")
    code, out, err = clips("pdr", bad, "--json")
    assert code == 0, err
    assert re.search(r"skipped 1 bad gyroscope row\(s\) .*absurd gyroscope magnitude 1e\+308 rad/s", err), err
    no_bare_numpy_warning(err)


def _geojson(tmp_path: Path, outline, shops=()) -> Path:
    def feature(coords, kind="Polygon"):
        return {"type": "Feature", "properties": {}, "geometry": {"type": kind, "coordinates": coords}}

    feats = [feature(outline, "MultiPolygon")] + [feature(s) for s in shops]
    p = tmp_path / "geojson_map.json"
    p.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    return p


SQUARE = [[[[120.0, 30.0], [120.0005, 30.0], [120.0005, 30.0004], [120.0, 30.0004], [120.0, 30.0]]]]  # ~48 x 44 m


def test_geojson_with_an_empty_outline_or_a_huge_coordinate_is_one_clear_error(clips, tmp_path):
    p = _geojson(tmp_path, [])
    one_error(clips("rssmap", p, "--out", tmp_path / "m.npz", "--quiet"),
              r"feature 0 \(the floor outline\) is not a polygon: its coordinates are empty \(a MultiPolygon with no polygon\)$")
    huge = [[[[0.0, 0.0], [1e308, 0.0], [1e308, 10.0], [0.0, 10.0], [0.0, 0.0]]]]
    p = _geojson(tmp_path, huge)
    err = one_error(clips("rssmap", p, "--out", tmp_path / "m.npz", "--quiet"), r"not the size of a floor")
    no_bare_numpy_warning(err)


def test_geojson_shop_with_empty_coordinates_is_skipped_with_a_warning(tmp_path):
    from clips_fusion.floorplan import load_floorplan

    shop = [[[120.0001, 30.0001], [120.0002, 30.0001], [120.0002, 30.0002], [120.0001, 30.0002], [120.0001, 30.0001]]]
    p = _geojson(tmp_path, SQUARE, shops=[shop, []])
    with pytest.warns(UserWarning, match=r"1 feature\(s\) skipped, not polygons \(first: feature 2: a polygon ring"):
        fp = load_floorplan(p, cell_m=2.0)
    assert 0 < fp.n_accessible < fp.grid.size


# ----------------------------------------------------------------------------- 4. bounded work


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 6))
def test_bounding_box_point_in_polygon_agrees_with_the_plain_test(seed, n_polys):
    from clips_fusion.floorplan_files import _inside, _inside_reference

    rng = np.random.default_rng(seed)
    polys = []
    for _ in range(n_polys):
        c = rng.uniform(0, 100, 2)
        k = int(rng.integers(3, 9))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        ring = c + rng.uniform(5, 30, (k, 1)) * np.column_stack([np.cos(ang), np.sin(ang)])
        rings = [np.vstack([ring, ring[:1]])]
        if rng.random() < 0.5:  # a hole
            rings.append(np.vstack([c + 0.3 * (ring - c), c + 0.3 * (ring[:1] - c)]))
        polys.append(rings)
    pts = np.vstack([rng.uniform(-20, 140, (500, 2)), np.vstack([r[0] for r in polys])])  # vertices: on the edges
    assert np.array_equal(_inside(polys, pts), _inside_reference(polys, pts))


@pytest.mark.parametrize("team, pattern", [
    ("101", r"^error: --team 101: n_members = 101 must be in \[1, 100\]"),
])
def test_simulate_team_size_is_bounded(clips, tmp_path, team, pattern):
    one_error(clips("simulate", "--floorplan", SMALL20, "--team", team, "--runs", "1", "--jobs", "1", "--quiet",
                    "--out", tmp_path / "sim"), pattern)
    assert not (tmp_path / "sim").exists()


def test_simulate_refuses_a_team_the_floor_cannot_hold(clips, tmp_path):
    plan = tmp_path / "tiny.txt"
    plan.write_text("WWWWWWW\nW11111W\nW11111W\nWWWWWWW\n")  # one room of 10 cells
    err = one_error(clips("simulate", "--floorplan", plan, "--team", "30", "--cell-capacity", "2", "--runs", "1",
                          "--jobs", "1", "--quiet", "--no-rss", "--out", tmp_path / "sim"),
                    rf"^error: {re.escape(str(plan))}: a team of 30 does not fit on this floor plan at --cell 2: "
                    r"10 walkable cells x --cell-capacity 2; give a smaller --team")
    assert "Traceback" not in err and not (tmp_path / "sim").exists()


# ----------------------------------------------------------------------------- 5. the same file twice


def test_calibrate_uses_a_file_given_twice_once(clips, tmp_path, walk_csv):
    once, twice = tmp_path / "once.json", tmp_path / "twice.json"
    code, _, err = clips("calibrate", walk_csv, "--distance-m", "30", "--out", once)
    assert code == 0, err
    code, _, err = clips("calibrate", walk_csv, str(walk_csv), "--distance-m", "30", "--out", twice)
    assert code == 0, err
    assert re.search(rf"^warning: {re.escape(str(walk_csv))}: given more than once; calibrated on once$", err, re.M), err
    a, b = json.loads(once.read_text()), json.loads(twice.read_text())
    assert a["rows"] == b["rows"]


# ----------------------------------------------------------------------------- a second round (scenarios, map matching)


def test_a_scenario_member_whose_clock_jumps_is_read_as_its_walk(small_scenario, tmp_path):
    """One timestamp 1e12 ms off in a member's ILC file: the scenario read the whole file, and dead
    reckoning's uniform grid over the gap ran out of memory (reported as the joint engine's).  Now the
    member's walk is its longest part, as ``clips pdr`` reads it, with one warning."""
    import shutil

    from clips_fusion.scenario import load_scenario

    d = tmp_path / "sc"
    shutil.copytree(small_scenario, d)
    ben = d / "members" / "ben.txt"
    lines = ben.read_text().splitlines()
    last = next(ln for ln in reversed(lines) if "TYPE_ACCELEROMETER" in ln).split("\t")
    last[0] = str(int(last[0]) + 10**12)
    ben.write_text("\n".join(lines + ["\t".join(last)]) + "\n")
    with pytest.warns(UserWarning, match=r"no sensor logs anything for .* the recording has 2 parts; reading the one"):
        sc = load_scenario(d)
    rec = sc.recordings["ben"]
    assert rec.t_end_s - rec.t_start_s < 120.0


def test_map_matching_a_walk_that_does_not_fit_the_plan_warns(clips, tmp_path, walk_csv):
    plan = tmp_path / "room.txt"
    plan.write_text("WWWWW\nW111W\nW111W\nW111W\nWWWWW\n")  # 6 x 6 m: a 30 m walk cannot fit
    code, out, err = clips("pdr", walk_csv, "--floorplan", plan, "--start-xy", "5,5", "--json")
    assert code == 0, err
    assert re.search(rf"^warning: {re.escape(str(plan))}: the walk does not fit this floor plan: at \d+ of \d+ steps "
                     r"most hypotheses met a wall", err, re.M), err


def test_a_negative_value_for_an_option_says_to_use_the_equals_sign(capsys, walk_csv):
    from clips_fusion.cli import main

    with pytest.raises(SystemExit) as e:  # argparse's own error, in the house's form
        main(["pdr", str(walk_csv), "--floorplan", str(SMALL20), "--start-xy", "-4,3"])
    one_error((e.value.code, "", capsys.readouterr().err),
              r"argument --start-xy: expected one argument \(a value that starts with '-' is written --start-xy=-VALUE\)")


@pytest.mark.parametrize("argv", [
    ["demo", "--out", ""],
    ["locate", "SCENARIO", "--out", " "],
    ["pdr", "WALK", "--out", ""],
    ["rssmap", str(SMALL20), "--out", ""],
    ["simulate", "--floorplan", str(SMALL20), "--runs", "1", "--out", ""],
])
def test_an_empty_out_is_refused_not_the_current_folder(clips, small_scenario, walk_csv, tmp_path, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)  # Path("") is here: nothing may land in it
    argv = [str(small_scenario) if a == "SCENARIO" else str(walk_csv) if a == "WALK" else a for a in argv]
    one_error(clips(*argv), r"^error: --out is empty; give a (folder|file) name, e\.g\. ")
    assert list(tmp_path.iterdir()) == []


def test_figure_file_names_of_members_stay_apart():
    from clips_fusion.plots_locate import candidates_files

    assert candidates_files(["a b", "a_b", "A_B", "Zoë", "Zoé", "ana"]) == [
        "candidates_a_b.png", "candidates_a_b-2.png", "candidates_A_B-3.png", "candidates_Zo_.png",
        "candidates_Zo_-2.png", "candidates_ana.png"]


def test_member_names_longer_than_file_names_allow_are_a_scenario_problem(small_scenario, tmp_path):
    import shutil

    from conftest import scenario_problems

    d = tmp_path / "sc"
    shutil.copytree(small_scenario, d)
    toml = d / "scenario.toml"
    toml.write_text(toml.read_text().replace('name = "ben"', 'name = "' + "b" * 65 + '"'))
    problems = scenario_problems(d)
    assert any(re.search(r"members\[1\]\.name is 65 characters long; give at most 64", p) for p in problems), problems


def test_a_member_file_that_cannot_be_read_is_named_first_in_its_error_line(small_scenario, tmp_path):
    import shutil

    from conftest import scenario_problems

    d = tmp_path / "sc"
    shutil.copytree(small_scenario, d)
    (d / "members" / "ben.txt").write_text("")
    (d / "bad.json").write_text("{bad")
    toml = d / "scenario.toml"
    toml.write_text(toml.read_text().replace('recording = "members/ana.zip"', 'recording = "members/ana.zip"\nprofile = "bad.json"'))
    problems = scenario_problems(d)
    assert any(p.startswith(f"{d / 'members' / 'ben.txt'}: member 'ben': the file is empty") for p in problems), problems
    assert any(p.startswith(f"{d / 'bad.json'}:1: member 'ana': invalid JSON") for p in problems), problems


def test_profile_app_refuses_a_path_below_a_file_or_a_pipe(tmp_path):
    from pdr.errors import ClipsError
    from profiler_app.app import check_profile_path

    f = tmp_path / "notes.json"
    f.write_text("{}")
    with pytest.raises(OSError):  # ENOTDIR: "a file is in the way where a folder is needed" on the command line
        check_profile_path(f / "ana.json")
    pipe = tmp_path / "p.json"
    os.mkfifo(pipe)
    with pytest.raises(ClipsError, match="is not a regular file"):
        check_profile_path(pipe)


def _box_png(path: Path, w_px: int = 200, h_px: int = 100) -> Path:
    from PIL import Image

    a = np.full((h_px, w_px), 255, np.uint8)
    a[0, :] = a[-1, :] = a[:, 0] = a[:, -1] = 0  # one room, walls round it
    Image.fromarray(a).save(path)
    return path


def test_an_image_scale_given_twice_must_agree(clips, tmp_path):
    png = _box_png(tmp_path / "plan.png")
    one_error(clips("rssmap", png, "--pixel-m", "0.1", "--width-m", "50", "--out", tmp_path / "m.npz", "--quiet"),
              rf"^error: {re.escape(str(png))}: the scale is given twice and the two disagree: the image is 200 pixels "
              r"wide, so 0\.1 m per pixel makes it 20 m, not 50 m; give only --pixel-m or --width-m")
    assert not (tmp_path / "m.npz").exists()
    code, _, err = clips("rssmap", png, "--pixel-m", "0.25", "--width-m", "50", "--out", tmp_path / "m.npz", "--quiet")
    assert code == 0 and (tmp_path / "m.npz").exists(), err


def test_an_image_scale_for_a_text_grid_is_a_warning(clips, walk_csv):
    code, _, err = clips("pdr", walk_csv, "--floorplan", SMALL20, "--start-xy", "5,5", "--pixel-m", "0.1", "--json")
    assert code == 0, err
    assert re.search(rf"^warning: {re.escape(str(SMALL20))}: --pixel-m is ignored: it gives the scale of an image", err, re.M), err
