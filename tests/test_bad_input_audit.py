"""Regression tests of a malformed-input audit of every `clips` command that reads files: each input
here once gave a traceback (or a message without its file or line); now it is one `error:` line naming
the file (and line) with exit status 2, or a `warning:` and the work goes on."""

from __future__ import annotations

import re

import numpy as np
import pytest

from pdr.errors import ClipsWarning
from pdr.formats import load_recording


def _oxford_validation(path, gt_at=None, gt_value=None):
    """A 10 s Oxford validation CSV at 100 Hz, a true step every 0.5 s; the ground-truth counter of row
    ``gt_at`` replaced by ``gt_value`` (a damaged value)."""
    rows = []
    for k in range(1000):
        gt = max(0, (k - 100) // 50)
        hw = 0 if k < 900 else 12  # the hardware counter reports its first 12 steps at once, late
        cum = gt_value if k == gt_at else str(gt)
        rows.append(f"{6408038877844 + k * 10_000_000},-1.16,4.93,10.03,{gt},{cum},{hw}")
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize("value", ["1e308", "99999999999", "-5"])
def test_a_damaged_oxford_step_counter_value_is_a_warning_naming_its_line(clips, tmp_path, value):
    """Was: 1e308 in the ground-truth column -> ValueError traceback (np.repeat of a negative count);
    99999999999 -> an array of 1e11 step times (memory)."""
    f = _oxford_validation(tmp_path / "user2_hand_1.csv", gt_at=500, gt_value=value)
    with pytest.warns(ClipsWarning) as w:
        rec = load_recording(f)
    assert rec.truth.step_count in (17, 16)  # the glitch's jump is not counted (a drop to -5 costs one step)
    msgs = [str(x.message) for x in w if "impossible jump" in str(x.message)]
    assert len(msgs) == 1 and msgs[0].startswith(f"{f}:"), [str(x.message) for x in w]
    assert re.search(r"ground-truth step count \(first: \+[\d.e+]+ steps in [\d.]+ s", msgs[0]), msgs[0]
    code, out, err = clips("info", f)
    assert code == 0 and "Traceback" not in err, err
    assert re.search(rf"^warning: {re.escape(str(f))}:\d+: skipped 1 impossible jump", err, re.M), err


def test_a_batched_hardware_step_count_is_kept(tmp_path):
    """The phone's hardware counter jumps by 12 after 9 s of walking (the real user2 files do): not damage."""
    f = _oxford_validation(tmp_path / "user2_hand_1.csv")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", ClipsWarning)
        rec = load_recording(f)
    assert rec.truth.step_count == 17
    assert len(rec.meta["hw_step_times_s"].split(",")) == 12


def test_beacon_rounds_end_on_times_where_one_round_is_below_float_resolution():
    """Was: a beacon at t_s = 1e300 (1e300 + 1 == 1e300) looped for ever in round_starts, filling memory;
    `clips locate` hung.  Run in a child process so that the old behaviour fails by timeout, not by hanging."""
    import subprocess
    import sys

    code = ("import numpy as np; from clips_fusion.scenario import round_starts; "
            "print(round_starts(np.array([5.0, 5.5, 7.0, 1e300, 1e300, 2e300]), 1.0).tolist())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[0, 2, 3, 4, 5]"


def test_locate_with_a_beacon_at_an_absurd_time_runs_and_says_so_readably(clips, tmp_path, small_scenario):
    import shutil

    d = shutil.copytree(small_scenario, tmp_path / "s")
    with open(d / "beacons.csv", "a") as fh:
        fh.write("1e300,ana,ben,-60\n")
    code, _, err = clips("locate", d, "--out", tmp_path / "out", "--no-figures", "--quiet")
    assert code == 0 and "Traceback" not in err, err
    assert re.search(rf"^warning: {re.escape(str(d / 'beacons.csv'))}: member 'ana' has beacons at \[[\d.]+, 1e\+300\] s, "
                     r"beyond its recording", err, re.M), err
    assert (tmp_path / "out" / "positions.csv").is_file()


def _locate_problem(clips, tmp_path, d):
    """`clips locate` on scenario ``d``: exit 2, no traceback, the summary line and one problem (returned)."""
    out = tmp_path / "out"
    out.mkdir(exist_ok=True)
    (out / "positions.csv").write_text("an earlier run's result\n")
    code, _, err = clips("locate", d, "--out", out, "--no-figures", "--quiet")
    assert code == 2 and "Traceback" not in err, err
    errors = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert errors[0].startswith(f"error: {d / 'scenario.toml'}: the scenario has 1 problem"), err
    assert len(errors) == 2, err
    assert sorted(p.name for p in out.iterdir()) == ["positions.csv"]
    assert (out / "positions.csv").read_text() == "an earlier run's result\n"
    return errors[1]


@pytest.mark.parametrize("what", ["zip", "random"])
def test_a_binary_beacon_log_is_one_problem(clips, tmp_path, small_scenario, what):
    """Was: _csv.Error 'new-line character seen in unquoted field' traceback (a zip named as beacons, or junk)."""
    import shutil

    d = shutil.copytree(small_scenario, tmp_path / "s")
    b = d / "beacons.csv"
    b.write_bytes((d / "members" / "ana.zip").read_bytes() if what == "zip" else bytes(range(256)) * 4)
    problem = _locate_problem(clips, tmp_path, d)
    assert problem == (f"error: {b}: this is a binary file, not CSV text; export it as CSV with the header "
                       "t_s,receiver,sender,rssi_dbm"), problem


@pytest.mark.parametrize("name", ["beacons.csv", "truth.csv"])
def test_a_field_over_the_csv_size_limit_is_one_problem_naming_its_line(clips, tmp_path, small_scenario, name):
    """Was: _csv.Error 'field larger than field limit (131072)' traceback."""
    import shutil

    d = shutil.copytree(small_scenario, tmp_path / "s")
    f = d / name
    n = len(f.read_text().splitlines())
    with open(f, "a") as fh:
        fh.write("9.0,ana," + "b" * 200_000 + ",-60\n")
    problem = _locate_problem(clips, tmp_path, d)
    assert problem.startswith(f"error: {f}:{n + 1}: cannot split the line into fields (field larger than field limit"), problem


def test_a_beacon_log_with_old_mac_line_ends_is_read(tmp_path, small_scenario):
    from clips_fusion.scenario import parse_beacons_csv

    text = (small_scenario / "beacons.csv").read_text()
    ref, _ = parse_beacons_csv(text, "b.csv")
    log, problems = parse_beacons_csv(text.replace("\n", "\r"), "b.csv")
    assert problems == [] and len(log) == len(ref) > 10
    np.testing.assert_array_equal(log.rssi_dbm, ref.rssi_dbm)


def test_a_nul_character_in_a_scenario_path_is_one_problem(clips, tmp_path, small_scenario):
    """Was: ValueError 'embedded null byte' traceback from Path.resolve."""
    import shutil

    d = shutil.copytree(small_scenario, tmp_path / "s")
    toml = d / "scenario.toml"
    toml.write_text(toml.read_text().replace('floorplan = "floorplan.txt"', 'floorplan = "floor\\u0000plan.txt"'))
    line = next(i for i, ln in enumerate(toml.read_text().splitlines(), 1) if ln.startswith("floorplan"))
    problem = _locate_problem(clips, tmp_path, d)
    assert problem == f"error: {toml}:{line}: floorplan = 'floor\\x00plan.txt' holds a NUL character; write the file's path"


# a floor plan whose RSS map cannot fit in memory: one row of 300,000 accessible cells (720 GB at float32)
_HUGE_CELLS = 300_000


def _huge_plan(tmp_path):
    from clips_fusion.rssmap import map_nbytes, physical_memory_bytes

    have = physical_memory_bytes()
    if have is not None and have > map_nbytes(_HUGE_CELLS):
        pytest.skip("this computer could hold the map; the test needs one that cannot")
    p = tmp_path / "plan.txt"
    p.write_text("1" * _HUGE_CELLS + "\n")
    return p


@pytest.mark.parametrize("command", ["rssmap", "simulate"])
def test_a_floor_plan_whose_rss_map_cannot_fit_in_memory_is_one_error(clips, tmp_path, command):
    """Was: numpy's _ArrayMemoryError traceback ('Unable to allocate 670 GiB ...') from wall_counts."""
    p = _huge_plan(tmp_path)
    out = tmp_path / ("map.npz" if command == "rssmap" else "sim")
    argv = (["rssmap", p, "--out", out, "--quiet"] if command == "rssmap"
            else ["simulate", "--floorplan", p, "--team", "3", "--runs", "1", "--out", out, "--quiet", "--no-plots"])
    code, _, err = clips(*argv)
    assert code == 2 and "Traceback" not in err, err
    option = "--cell-m" if command == "rssmap" else "--cell"
    assert re.fullmatch(rf"error: {re.escape(str(p))}: at {option} 2, the RSS map of its 300,000 accessible cells needs about "
                        rf"720\.0 GB of memory \(float32\), more than this computer's [\d.]+ GB; give a larger {option} .*\n",
                        err), err
    assert not out.exists()


def test_a_scenario_floor_plan_whose_rss_map_cannot_fit_is_a_problem(tmp_path, small_scenario):
    import shutil

    from conftest import scenario_problems

    d = shutil.copytree(small_scenario, tmp_path / "s")
    (d / "floorplan.txt").write_text(_huge_plan(tmp_path).read_text())
    problems = scenario_problems(d)
    assert any(re.match(rf"{re.escape(str(d / 'floorplan.txt'))}: at cell_m = 2, the RSS map of its 300,000 accessible cells "
                        r"needs about 720\.0 GB .*; raise cell_m in scenario\.toml", p) for p in problems), problems


def test_rssmap_out_of_memory_while_building_is_one_error(clips, tmp_path, monkeypatch):
    """The map fits but the build's temporaries do not: MemoryError becomes one error naming the floor plan."""
    from clips_fusion import rssmap as rm

    def no_memory(*a, **k):
        raise MemoryError

    monkeypatch.setattr(rm, "build_rssmap", no_memory)
    p = tmp_path / "plan.txt"
    p.write_text("WWWW\nW11W\nW11W\nWWWW\n")
    out = tmp_path / "map.npz"
    code, _, err = clips("rssmap", p, "--out", out, "--quiet")
    assert code == 2 and "Traceback" not in err, err
    assert err.startswith(f"error: {p}: out of memory building the RSS map of its 4 accessible cells"), err
    assert not out.exists()


_BOX = ('{"type": "FeatureCollection", "features": [{"type": "Feature", "geometry": {"type": "Polygon", "coordinates": '
        '[[[120.0, 30.0], [120.0003, 30.0], [120.0003, 30.0003], [120.0, 30.0003], [120.0, 30.0]]]}}]}')


@pytest.mark.parametrize("info, message", [
    ("{oops", r":1: not valid JSON \(Expecting property name enclosed in double quotes\); expected \{\"map_info\""),
    ("[1, 2]", r": no map_info object in the file; expected \{\"map_info\": \{\"height\": H, \"width\": W\}\} in metres"),
    ('{"map_info": "x"}', r": no map_info object in the file; expected"),
    ('{"map_info": {"height": 3}}', r": map_info has no 'width' key; expected"),
    ('{"map_info": {"height": "x", "width": null}}', r": map_info width = None, height = 'x': not numbers; expected"),
])
def test_a_malformed_floor_info_json_says_what_it_should_hold(clips, tmp_path, info, message):
    """Was: Python's own words in parentheses ('list indices must be integers or slices, not str', "('map_info')"),
    no line for a JSON syntax error, nothing on what the file should hold."""
    (tmp_path / "geojson_map.json").write_text(_BOX)
    fi = tmp_path / "floor_info.json"
    fi.write_text(info)
    code, _, err = clips("rssmap", tmp_path / "geojson_map.json", "--out", tmp_path / "m.npz", "--quiet")
    assert code == 2 and "Traceback" not in err, err
    assert re.match(rf"error: {re.escape(str(fi))}{message}", err), err
    assert "indices must be" not in err and not (tmp_path / "m.npz").exists()


@pytest.mark.parametrize("name, data, message", [
    ("m.npz", b"\x00\x01garbage" * 20, "the file is not a NumPy .npz file; save the (N, N) matrix of dB with numpy.save"),
    ("m.npy", b"1,2,3\n4,5,6\n", "the file is not a NumPy .npy file; save the (N, N) matrix of dB with numpy.save"),
    ("m.npy", b"", "the file is empty; save the (N, N) matrix of dB"),
])
def test_rssmap_matrix_that_is_not_numpy_says_how_to_save_one(clips, tmp_path, name, data, message):
    """Was: numpy's 'This file contains pickled (object) data. If you trust the file you can load it unsafely using
    the `allow_pickle=` keyword argument' (advice never to follow for a file of unknown origin), or 'No data left in
    file'."""
    plan = tmp_path / "plan.txt"
    plan.write_text("WWWW\nW11W\nW11W\nWWWW\n")
    m = tmp_path / name
    m.write_bytes(data)
    code, _, err = clips("rssmap", plan, "--matrix", m, "--out", tmp_path / "map.npz", "--quiet")
    assert code == 2 and "Traceback" not in err, err
    assert err.startswith(f"error: {m}: {message}"), err
    assert "allow_pickle" not in err and not (tmp_path / "map.npz").exists()


def test_an_rss_map_given_as_a_matrix_or_a_folder_as_the_map_says_what_to_give(clips, tmp_path):
    plan = tmp_path / "plan.txt"
    plan.write_text("WWWW\nW11W\nW11W\nWWWW\n")
    code, _, err = clips("rssmap", plan, "--out", tmp_path / "map.npz", "--quiet")
    assert code == 0, err
    code, _, err = clips("rssmap", plan, "--matrix", tmp_path / "map.npz", "--out", tmp_path / "again.npz", "--quiet")
    assert code == 2 and "Traceback" not in err, err
    assert "already an RSS map of `clips rssmap`, not a ray tracer's matrix: use it as it is" in err, err
    (tmp_path / "folder").mkdir()
    code, _, err = clips("simulate", "--floorplan", plan, "--rssmap", tmp_path / "folder", "--team", "2", "--runs", "1",
                         "--quiet")
    assert code == 2 and err == f"error: {tmp_path / 'folder'}: is a folder; give the RSS map's .npz file (written by `clips rssmap`)\n", err


def _generic_csv(path, n=500, long_every=None, long_at=None, extra=50):
    rows = []
    for k in range(n):
        row = f"{k * 0.02:.2f},0.1,0.2,9.8"
        if (long_every and k % long_every == 5) or k == long_at:
            row += ",4" * extra
        rows.append(row)
    path.write_text("t,ax,ay,az\n" + "\n".join(rows) + "\n")
    return path


def test_one_line_with_far_more_fields_than_the_header_is_a_warning_naming_it(clips, tmp_path):
    """Was: 'error: FILE: a line has more fields than the header; check the delimiter', no line, and the whole
    recording refused for one damaged line (other bad lines are skipped when they are at most 1 %)."""
    f = _generic_csv(tmp_path / "walk.csv", long_at=300)
    code, _, err = clips("info", f)
    assert code == 0 and "Traceback" not in err, err
    assert (f"warning: {f}:302: skipped 1 line(s) with more fields than the header (54 against 4); check the delimiter"
            in err), err
    with pytest.warns(ClipsWarning):
        rec = load_recording(f)
    assert len(rec.sensors["accelerometer"]) == 499


def test_many_lines_with_far_more_fields_are_an_error_naming_the_first(clips, tmp_path):
    f = _generic_csv(tmp_path / "walk.csv", long_every=20)
    code, _, err = clips("info", f)
    assert code == 2 and "Traceback" not in err, err
    assert err == (f"error: {f}:7: a line has more fields than the header (54 against 4); check the delimiter, "
                   "or delete the line\n"), err


def test_lines_with_a_few_fields_too_many_are_our_warning_not_pandas(clips, tmp_path):
    """Was: 'warning: Length of header or names does not match length of data. This leads to a loss of data with
    index_col=False.' (pandas' words, no file)."""
    f = _generic_csv(tmp_path / "walk.csv", long_at=0, extra=4)  # (pandas cuts the lines when the first one is long)
    code, _, err = clips("info", f)
    assert code == 0 and "Traceback" not in err, err
    assert "Length of header" not in err, err
    assert (f"warning: {f}:2: 1 line(s) with more fields than the header (8 against 4): the extra fields are ignored; "
            "check the delimiter") in err, err


@pytest.mark.parametrize("key, value, message", [
    ("height_m", True, r'"height_m" must be a number of metres or null, got True'),
    ("version", True, r"unsupported profile version True \(this clips reads version 1\)"),
])
def test_a_profile_with_true_for_a_number_is_refused(clips, tmp_path, key, value, message):
    """Was: accepted (JSON true is Python's 1): a walker 1 m tall, whose static stride the profile then gave."""
    import json

    from pdr.stride import fit_profile

    obj = fit_profile([(100.0, 150, 80.0), (100.0, 120, 45.0)], name="ana", height_m=1.7, sex="f").to_json()
    obj[key] = value
    p = tmp_path / "ana.json"
    p.write_text(json.dumps(obj))
    code, _, err = clips("pdr", _generic_csv(tmp_path / "walk.csv"), "--profile", p)
    assert code == 2 and "Traceback" not in err, err
    assert re.match(rf"error: {re.escape(str(p))}: {message}; fix the file or recreate it with `clips profile`", err), err


def test_a_truth_point_at_an_absurd_place_is_printed_readably(tmp_path, small_scenario):
    """Was: (x, y) = (1000000000000000052504760255204420248704468581108159154915854115...00.00, 1.00) m."""
    import shutil

    from conftest import scenario_problems

    d = shutil.copytree(small_scenario, tmp_path / "s")
    with open(d / "truth.csv", "a") as fh:
        fh.write("9.0,ana,1e300,1.0\n")
    problems = scenario_problems(d)
    n = len((d / "truth.csv").read_text().splitlines())  # the row's line (since the eighteenth session)
    assert any(p.startswith(f"{d / 'truth.csv'}:{n}: truth point of 'ana' at t = 9.00 s, (x, y) = (1e+300, 1.00) m lies "
                            "on an inaccessible cell") for p in problems), problems


@pytest.mark.parametrize("command", ["pdr", "simulate", "demo"])
def test_a_negative_seed_is_one_error(clips, tmp_path, command):
    """Was: ValueError tracebacks from numpy ('expected non-negative integer') or map_match."""
    from conftest import SMALL_PLAN_TEXT

    plan = tmp_path / "plan.txt"
    plan.write_text(SMALL_PLAN_TEXT)
    argv = {
        "pdr": ["pdr", _generic_csv(tmp_path / "walk.csv"), "--floorplan", plan, "--start-xy", "3,3", "--seed", "-1"],
        "simulate": ["simulate", "--floorplan", plan, "--team", "2", "--runs", "1", "--seed", "-1", "--quiet"],
        "demo": ["demo", "--out", tmp_path / "out", "--seed", "-1", "--quiet"],
    }[command]
    code, _, err = clips(*argv)
    assert code == 2 and "Traceback" not in err, err
    assert err.endswith("error: --seed -1: must be 0 or a positive whole number\n"), err
    assert not (tmp_path / "out").exists()


def test_a_gzip_compressed_recording_is_named_as_such(clips, tmp_path):
    """Was: 'this is a binary file, not a text sensor log; export the recording as CSV/text' (it is CSV, compressed)."""
    import gzip

    f = tmp_path / "walk.csv"
    f.write_bytes(gzip.compress(_generic_csv(tmp_path / "plain.csv").read_bytes()))
    code, _, err = clips("info", f)
    assert code == 2 and "Traceback" not in err, err
    assert err == (f"error: {f}: this is a gzip-compressed file, not a text sensor log; decompress it first (gunzip FILE, "
                   "or 7-Zip on Windows) and give the file inside\n"), err


@pytest.mark.parametrize("fmt, text, message", [
    ("androsensor", "sep=;\n\n", r"no header line after 'sep=': the file holds no sensor columns; export the recording "
                                 r"again from AndroSensor"),
    ("androsensor", "sep=;\nACCELEROMETER X (m/s²);ACCELEROMETER Y (m/s²);ACCELEROMETER Z (m/s²)\n1;2;3\n",
     r"no 'Time since start in ms' column \(header: .*\); export the recording again from AndroSensor, or read it as a "
     r"generic CSV"),
    ("getsensordata", "% GetSensorData\nWIFI;1.0;2.0;ssid;mac;-60\n",
     r"no ACCE/GYRO/MAGN/PRES/AHRS records found \(lines like 'ACCE;AppTimestamp;.*\); give the logfile as GetSensorData "
     r"wrote it"),
])
def test_recording_errors_say_what_to_do(clips, tmp_path, fmt, text, message):
    """Was: the problem alone ('no header line after 'sep='', 'no ACCE/GYRO/MAGN/PRES/AHRS records found')."""
    f = tmp_path / "log.txt"
    f.write_text(text, encoding="utf-8")
    code, _, err = clips("info", f, "--format", fmt)
    assert code == 2 and "Traceback" not in err, err
    assert re.match(rf"error: {re.escape(str(f))}(:\d+)?: {message}", err), err
