"""End-to-end robustness of every `clips` command on unusual-but-valid and malformed inputs.

The harness runs the real entry point in-process (``clips_fusion.cli.main``) and reads stderr.
Unusual but valid input must *work* (exit 0, maybe a `warning:` line) and give the right answer;
malformed input must give exactly one ``error: <file>[:<line>]: <what, what to do>`` line (a
scenario lists every problem, one `error:` line each), exit status 2, no traceback, and leave the
user's files and any existing output exactly as they were.

Inputs are tiny synthetic walks written by :mod:`pdr.formats.writers` (23 s, 40 true steps) plus
small edits, and a 3-member scenario on the small20 floor plan built once per session.  Loader-
level corruption (a NaN cell, a truncated line, absurd units...) is tested in test_malformed.py and
test_fuzz_loaders.py; this file covers the command layer across all subcommands.
"""

from __future__ import annotations

import errno
import functools
import io
import json
import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from pdr.formats import writers as W
from pdr.recording import ACCELEROMETER, GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR, Recording, SensorSeries
from pdr.synth import synthesize_walk

ROOT = Path(__file__).resolve().parents[1]
SMALL20 = ROOT / "recordings" / "floorplans" / "small20.txt"
ROUTE = [(0.0, 0.0), (20.0, 0.0), (20.0, 10.0)]  # 30 m, one right-angle turn
T0_S = 1.7e9


# ----------------------------------------------------------------------------- harness


def assert_works(result):
    code, out, err = result
    assert code == 0, err
    assert "Traceback" not in err and not re.search(r"^error:", err, re.M), err
    return out, err


def assert_one_error(result, where=None, line=None, pattern=""):
    """Exit 2 and exactly one ``error:`` line naming ``where`` (a path, or None for an option)."""
    code, out, err = result
    assert code == 2, (code, out, err)
    assert "Traceback" not in err
    errors = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, err
    text = errors[0]
    if where is not None:
        prefix = f"error: {where}" + (f":{line}" if line is not None else "") + ": "
        assert text.startswith(prefix), (prefix, text)
        msg = text[len(prefix):]
    else:
        msg = text[len("error: "):]
    assert re.search(pattern, msg), text
    return msg


def snapshot(folder: Path) -> dict:
    """Every file under ``folder`` with its bytes (to prove nothing changed)."""
    if not folder.exists():
        return {}
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


# ----------------------------------------------------------------------------- recordings


@functools.lru_cache(maxsize=None)
def walk(fs_hz: float = 50.0, include: tuple = (ACCELEROMETER, GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR), t0_s: float = T0_S):
    return synthesize_walk(ROUTE, 1.3, fs_hz=fs_hz, seed=1, t0_s=t0_s, include=include)


def _csv_lines(tmp: Path, **options):
    p = W.write_csv(walk().recording, tmp / "base.csv", **options)
    lines = p.read_text().splitlines()
    p.unlink()
    return lines[0], lines[1:]


def _write(path: Path, lines, encoding="utf-8", newline="\n", bom=b"") -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(bom + (newline.join(lines) + newline).encode(encoding))
    return path


def _steps_outside(gap_start_s: float, gap_len_s: float) -> int:
    st = np.asarray(walk().step_times_s) - T0_S
    return int(np.sum(~((st >= gap_start_s) & (st < gap_start_s + gap_len_s))))


def _still_recording(duration_s: float) -> Recording:
    """A phone lying still (gravity + noise): no step at all."""
    t = np.arange(0.0, duration_s, 0.02)
    rng = np.random.default_rng(0)
    acc = np.tile([0.0, 0.0, 9.81], (t.size, 1)) + rng.normal(0, 0.02, (t.size, 3))
    gyr = rng.normal(0, 0.002, (t.size, 3))
    return Recording({ACCELEROMETER: SensorSeries(t, acc), GYROSCOPE: SensorSeries(t, gyr)}, format="synthetic",
                     source="still", truth=None, meta={})


def _valid_recording(kind: str, tmp: Path):
    """(path, expected step count, expected warning regex or None)."""
    n = walk().step_count
    rec = walk().recording
    if kind == "accelerometer_only":
        return W.write_csv(walk(include=(ACCELEROMETER,)).recording, tmp / "acc.csv"), n, r"every step is drawn due north"
    if kind == "accel_gyro_no_magnetometer":
        return W.write_sensor_logger(walk(include=(ACCELEROMETER, GYROSCOPE)).recording, tmp / "ag.zip"), n, None
    if kind == "rotation_vector_only_heading":
        return W.write_ilc(walk(include=(ACCELEROMETER, ROTATION_VECTOR)).recording, tmp / "rv.txt"), n, None
    if kind == "10_hz":
        return W.write_csv(walk(fs_hz=10.0).recording, tmp / "10hz.csv"), n, None
    if kind == "400_hz":
        return W.write_sensor_logger(walk(fs_hz=400.0).recording, tmp / "400hz.zip"), n, None
    if kind == "long_gap_and_duplicates":
        p = W.write_csv(rec, tmp / "gap.csv", mess=W.Mess(gaps_s=((5.0, 4.0),), duplicate_fraction=0.05))
        # the walk goes on through the logging gap: its steps are bridged at the walker's cadence (pdr.steps)
        return p, n, r"1 gap\(s\) longer than 0\.5 s, longest 4\.\d\d s"
    if kind == "clock_restarts":
        hdr, body = _csv_lines(tmp)
        half = len(body) // 2
        t_half = float(body[half].split(",")[0])
        second = [",".join([f"{float(ln.split(',')[0]) - t_half:.6f}"] + ln.split(",")[1:]) for ln in body[half:]]
        st = np.asarray(walk().step_times_s)
        return _write(tmp / "restart.csv", [hdr] + body[:half] + second), int(np.sum(st >= t_half)), r"the clock restarts 1 time"
    if kind == "every_row_twice":
        hdr, body = _csv_lines(tmp)
        return _write(tmp / "twice.csv", [hdr] + [x for ln in body for x in (ln, ln)]), n, r"duplicate timestamp"
    if kind == "utf8_bom":
        hdr, body = _csv_lines(tmp)
        return _write(tmp / "bom.csv", [hdr] + body, bom=b"\xef\xbb\xbf"), n, None
    if kind == "crlf":
        hdr, body = _csv_lines(tmp)
        return _write(tmp / "crlf.csv", [hdr] + body, newline="\r\n"), n, None
    if kind == "latin1_header":
        hdr, body = _csv_lines(tmp)
        hdr = hdr.replace("(m/s2)", "(m/s²)").replace("(uT)", "(µT)")
        return _write(tmp / "latin1.csv", ["# Gerät: Müller's phone", hdr] + body, encoding="latin-1"), n, None
    if kind == "semicolon_decimal_comma":
        return W.write_csv(rec, tmp / "semi.csv", delimiter=";", decimal_comma=True), n, None
    if kind == "tabs":
        return W.write_csv(rec, tmp / "tabs.tsv", delimiter="\t"), n, None
    if kind == "extra_unknown_columns":
        hdr, body = _csv_lines(tmp)
        return _write(tmp / "extra.csv", [hdr + ",battery,label"] + [ln + ",0.5,walk" for ln in body]), n, None
    if kind == "upper_case_header":
        hdr, body = _csv_lines(tmp)
        return _write(tmp / "upper.csv", [hdr.upper()] + body), n, None
    if kind == "lower_case_header":
        hdr, body = _csv_lines(tmp)
        return _write(tmp / "lower.csv", [hdr.lower()] + body), n, None
    if kind == "rows_reversed":
        hdr, body = _csv_lines(tmp)
        return _write(tmp / "rev.csv", [hdr] + body[::-1]), n, r"out-of-order timestamp"
    if kind == "iso_date_times":
        hdr, body = _csv_lines(tmp)
        t = [float(ln.split(",")[0]) - T0_S for ln in body]
        rows = [",".join([f"2024-01-01 10:00:{x:06.3f}"] + ln.split(",")[1:]) for x, ln in zip(t, body)]
        return _write(tmp / "iso.csv", [",".join(["time"] + hdr.split(",")[1:])] + rows), n, None
    if kind == "sensor_logger_zip_nested_folder":
        raw = zipfile.ZipFile(io.BytesIO(W.sensor_logger_zip_bytes(rec)))
        p = tmp / "nested.zip"
        with zipfile.ZipFile(p, "w") as zf:
            for name in raw.namelist():
                zf.writestr("export/2024-01-01_10-00-00/" + name, raw.read(name))
        return p, n, None
    if kind == "zip_holding_two_recordings":  # was: sensors silently mixed from both folders when one lacked a file
        raw = zipfile.ZipFile(io.BytesIO(W.sensor_logger_zip_bytes(rec)))
        other = zipfile.ZipFile(io.BytesIO(W.sensor_logger_zip_bytes(walk(include=(ACCELEROMETER,)).recording)))
        p = tmp / "two walks.zip"
        with zipfile.ZipFile(p, "w") as zf:
            for name in other.namelist():  # the first folder: accelerometer only
                zf.writestr("a_walk/" + name, other.read(name))
                zf.writestr(f"__MACOSX/a_walk/._{name}", b"\x00\x05\x16\x07")
            for name in raw.namelist():  # the second: every sensor (its gyroscope must not be mixed in)
                zf.writestr("b_walk/" + name, raw.read(name))
        return p, n, (r"(?s)the zip archive holds 2 recordings \(folders a_walk, b_walk\); reading a_walk only.*"
                      r"no gyroscope, magnetometer or rotation vector: every step is drawn due north")
    if kind == "sensor_logger_bom_crlf_upper_case":
        d = W.write_sensor_logger(rec, tmp / "sl")
        for f in d.iterdir():
            text = f.read_text()
            head, _, rest = text.partition("\n")
            f.write_bytes(b"\xef\xbb\xbf" + (head.upper() + "\n" + rest).replace("\n", "\r\n").encode())
            f.rename(f.with_name(f.name.lower()))
        return d, n, None
    if kind == "ilc_bom_crlf":
        p = W.write_ilc(rec, tmp / "path.txt")
        p.write_bytes(b"\xef\xbb\xbf" + p.read_bytes().replace(b"\n", b"\r\n"))
        return p, n, None
    if kind == "phyphox_raw_data_simple_headers":  # was: "no phyphox sensor CSV found"
        return W.write_phyphox(walk(include=(ACCELEROMETER,)).recording, tmp / "raw.zip", layout="raw_data",
                               style="simple"), n, r"every step is drawn due north"
    if kind == "path_with_spaces_and_non_ascii":
        return W.write_csv(rec, tmp / "my walks" / "Café ünï" / "wälk 1.csv"), n, None
    if kind == "sensor_logger_folder_non_ascii":
        return W.write_sensor_logger(rec, tmp / "exports" / "Zoë's walk"), n, None
    if kind == "standing_still_30_s":
        return W.write_csv(_still_recording(30.0), tmp / "still.csv"), 0, None
    raise AssertionError(kind)


VALID_RECORDINGS = [
    "accelerometer_only", "accel_gyro_no_magnetometer", "rotation_vector_only_heading", "10_hz", "400_hz",
    "long_gap_and_duplicates", "clock_restarts", "every_row_twice", "utf8_bom", "crlf", "latin1_header",
    "semicolon_decimal_comma", "tabs", "extra_unknown_columns", "upper_case_header", "lower_case_header",
    "rows_reversed", "iso_date_times", "sensor_logger_zip_nested_folder", "zip_holding_two_recordings",
    "sensor_logger_bom_crlf_upper_case", "ilc_bom_crlf", "phyphox_raw_data_simple_headers",
    "path_with_spaces_and_non_ascii",
    "sensor_logger_folder_non_ascii", "standing_still_30_s",
]


@pytest.mark.parametrize("kind", VALID_RECORDINGS)
def test_unusual_but_valid_recording_works_in_info_and_pdr(clips, tmp_path, kind):
    path, n_steps, warning = _valid_recording(kind, tmp_path)
    _, err = assert_works(clips("info", path))
    out, err_pdr = assert_works(clips("pdr", path, "--json"))
    summary = json.loads(out)
    assert abs(summary["steps"] - n_steps) <= 1, (summary, n_steps)
    if n_steps == 0:
        assert summary["distance_m"] == 0.0
    if warning is not None:
        assert re.search(warning, err + err_pdr), err + err_pdr


def test_pdr_writes_outputs_under_a_non_ascii_path(clips, tmp_path):
    path, n, _ = _valid_recording("path_with_spaces_and_non_ascii", tmp_path)
    out = tmp_path / "résultats dü walk"
    assert_works(clips("pdr", path, "--out", out))
    assert sorted(p.name for p in out.iterdir()) == ["run.json", "steps.csv", "trajectory.csv", "trajectory.png",
                                                     "turns.csv"]
    assert len((out / "steps.csv").read_text(encoding="utf-8").splitlines()) == 1 + json.loads(
        (out / "run.json").read_text(encoding="utf-8"))["summary"]["steps"]


def test_calibrate_on_unusual_recordings(clips, tmp_path):
    """A semicolon/decimal-comma CSV and an accelerometer-only Sensor Logger zip, one known distance each."""
    a, _, _ = _valid_recording("semicolon_decimal_comma", tmp_path)
    b = W.write_sensor_logger(walk(include=(ACCELEROMETER,)).recording, tmp_path / "acc only.zip")
    out = tmp_path / "me.json"
    assert_works(clips("calibrate", a, b, "--distance-m", "30", "--out", out))
    prof = json.loads(out.read_text())
    strides = [r["stride_m"] for r in prof["rows"]]
    assert strides and all(abs(s - 30.0 / walk().step_count) < 0.03 for s in strides), strides


def test_phyphox_raw_data_named_by_units_tells_linear_from_total_acceleration(clips, tmp_path):
    """A simple export's ``Raw Data.csv`` with ``X (m/s^2)`` columns: |a| ~ 9.8 m/s² is the accelerometer
    with g, |a| ~ 1 m/s² the "Acceleration without g" experiment."""
    p = W.write_phyphox(walk(include=(ACCELEROMETER,)).recording, tmp_path / "g", layout="raw_data", style="simple")
    raw = p / "Raw Data.csv"
    lines = raw.read_text().splitlines()
    out, _ = assert_works(clips("info", p, "--json"))
    assert list(json.loads(out)["sensors"]) == ["accelerometer"]
    rows = [ln.split(",") for ln in lines[1:]]
    z = np.array([float(r[3]) for r in rows])
    lin = [",".join(r[:3] + [f"{v:.9E}", r[4]]) for r, v in zip(rows, z - np.median(z))]  # gravity removed
    raw.write_text("\n".join([lines[0]] + lin) + "\n")
    out, _ = assert_works(clips("info", p, "--json"))
    assert list(json.loads(out)["sensors"]) == ["linear_acceleration"]


def test_pdr_on_a_3_s_standstill_gives_no_steps(clips, tmp_path):
    path = W.write_csv(_still_recording(3.0), tmp_path / "still3.csv")
    out, err = assert_works(clips("pdr", path, "--json"))
    assert json.loads(out)["steps"] == 0
    assert "too short to hold a walk" in err


# ----------------------------------------------------------------------------- malformed recordings


def _bad_recording(kind: str, tmp: Path):
    """(path, line or None, message regex) for recordings `clips pdr` must refuse."""
    if kind == "empty_file":
        p = tmp / "empty.csv"
        p.write_text("")
        return p, p, None, r"the file is empty"
    if kind == "binary_garbage":
        p = tmp / "walk.csv"
        p.write_bytes(bytes(np.random.default_rng(3).integers(0, 256, 4000, dtype=np.uint8)))
        return p, p, None, r"binary file, not a text sensor log"
    if kind == "truncated_zip":
        p = tmp / "walk.zip"
        data = W.sensor_logger_zip_bytes(walk().recording)
        p.write_bytes(data[: len(data) // 2])
        return p, p, None, r"not a valid zip archive"
    if kind == "folder_without_sensor_files":
        d = tmp / "export"
        d.mkdir()
        (d / "notes.txt").write_text("walk to the lab\n")
        return d, d, None, r"cannot tell which logger app wrote this folder"
    if kind == "every_value_nan":
        hdr, body = _csv_lines(tmp)
        n = len(hdr.split(","))
        p = _write(tmp / "nan.csv", [hdr] + [",".join([ln.split(",")[0]] + ["nan"] * (n - 1)) for ln in body])
        return p, p, 2, r"NaN or infinite value.*\(1154 of 1154 accelerometer rows are bad\)"
    if kind == "all_text_column":
        hdr, body = _csv_lines(tmp)
        p = _write(tmp / "text.csv", [hdr] + [",".join(ln.split(",")[:1] + ["high"] + ln.split(",")[2:]) for ln in body])
        return p, p, 2, r"value that is not a number"
    if kind == "timestamps_not_numbers":  # was: 't1', 't2'... read as dates of year 1 (a nonsense 3e-8 Hz walk)
        hdr, body = _csv_lines(tmp)
        p = _write(tmp / "ttext.csv", [hdr] + [",".join([f"t{k}"] + ln.split(",")[1:]) for k, ln in enumerate(body)])
        return p, p, 2, r"the time column holds no numbers \(first row: 't0,.*\); the timestamps must be numbers"
    raise AssertionError(kind)


BAD_RECORDINGS = ["empty_file", "binary_garbage", "truncated_zip", "folder_without_sensor_files", "every_value_nan",
                  "all_text_column", "timestamps_not_numbers"]


@pytest.mark.parametrize("kind", BAD_RECORDINGS)
def test_malformed_recording_in_pdr_and_calibrate_is_one_error_and_writes_nothing(clips, tmp_path, kind):
    path, where, line, pattern = _bad_recording(kind, tmp_path)
    before = snapshot(tmp_path)
    out = tmp_path / "out"
    assert_one_error(clips("pdr", path, "--out", out), where, line, pattern)
    assert_one_error(clips("calibrate", path, "--distance-m", "30", "--out", tmp_path / "p.json"), where, line, pattern)
    assert snapshot(tmp_path) == before  # no output folder, no profile, no temporary files left


# ----------------------------------------------------------------------------- stride profiles

GOOD_PROFILE = {"format": "clips-stride-profile", "version": 1, "name": "ana", "height_m": 1.7, "sex": "f",
                "rows": [{"distance_m": 100, "steps": 127, "lap_time_s": 74.5}]}


def _profile(kind: str, tmp: Path):
    """(path, error regex or None when valid)."""
    p = tmp / f"{kind}.json"
    text = None
    obj = dict(GOOD_PROFILE)
    if kind == "utf8_bom":  # Windows Notepad: valid
        p.write_bytes(b"\xef\xbb\xbf" + json.dumps(obj).encode())
        return p, None
    if kind == "corrupt":
        text = '{"format": "clips-stride-profile", "version": 1, rows: []}'
        err = r"invalid JSON \(Expecting property name"
    elif kind == "empty":
        text = ""
        err = r"the file is empty; a stride profile is JSON"
    elif kind == "wrong_version":
        obj["version"] = 2
        err = r"unsupported profile version 2 \(this clips reads version 1\)"
    elif kind == "negative_steps":
        obj["rows"] = [{"distance_m": 100, "steps": -127, "lap_time_s": 74.5}]
        err = r"row 1: steps = -127 is outside the plausible range \[1, 1e\+07\]"
    elif kind == "negative_stride":
        obj["rows"] = [{"distance_m": 100, "steps": 127, "lap_time_s": 74.5, "stride_m": -0.787}]
        err = r"row 1: stride_m = -0\.787 disagrees with distance/steps/lap time \(0\.7874\)"
    elif kind == "steps_beyond_float":
        text = json.dumps(obj).replace("127", "1" + "0" * 400)
        err = r"row 1: int too large to convert to float"
    elif kind == "nested_too_deeply":
        text = "[" * 100_000 + "]" * 100_000
        err = r"JSON nested too deeply"
    elif kind == "name_is_a_list":
        obj["name"] = ["ana"]
        err = r'"name" must be a string, got \[\'ana\'\]'
    elif kind == "a_folder":
        p.mkdir()
        return p, r"is a folder, not a stride profile"
    else:
        raise AssertionError(kind)
    p.write_text(json.dumps(obj) if text is None else text)
    return p, err


PROFILES = ["utf8_bom", "corrupt", "empty", "wrong_version", "negative_steps", "negative_stride", "steps_beyond_float",
            "nested_too_deeply", "name_is_a_list", "a_folder"]


@pytest.mark.parametrize("kind", PROFILES)
def test_profile_files_in_pdr(clips, tmp_path, kind):
    rec, _, _ = _valid_recording("crlf", tmp_path)
    path, err = _profile(kind, tmp_path)
    result = clips("pdr", rec, "--profile", path, "--json")
    if err is None:
        out, _ = assert_works(result)
        summary = json.loads(out)  # a one-lap profile: every step is 100/127 m
        assert summary["distance_m"] == pytest.approx(summary["steps"] * 100 / 127, abs=0.01)
    else:
        assert_one_error(result, path, 1 if kind == "corrupt" else None, err)


def test_profile_without_laps_is_a_warning_and_uses_the_static_stride(clips, tmp_path):
    rec, _, _ = _valid_recording("crlf", tmp_path)
    p = tmp_path / "new.json"
    p.write_text(json.dumps({**GOOD_PROFILE, "rows": []}))
    out, err = assert_works(clips("pdr", rec, "--profile", p))
    assert f"warning: {p}: the stride profile has no laps yet: using the static stride" in err
    assert "(static stride)" in out


@pytest.mark.parametrize("kind", ["a_folder", "corrupt", "wrong_version", "missing_parent_folder"])
def test_profile_app_refuses_bad_paths_before_starting(clips, tmp_path, kind):
    if kind == "missing_parent_folder":
        p = tmp_path / "nope" / "ana.json"
        assert_one_error(clips("profile", p), p, None, r"folder .*nope does not exist; create it")
        return
    p, err = _profile(kind, tmp_path)
    before = snapshot(tmp_path)
    code, out, stderr = clips("profile", p)
    assert code == 2 and "Traceback" not in stderr and stderr.count("error:") == 1, stderr
    assert snapshot(tmp_path) == before  # an unreadable profile is never replaced


# ----------------------------------------------------------------------------- options and --out


def _option_case(kind: str, tmp: Path):
    """(argv, where or None, line, error regex)."""
    rec, _, _ = _valid_recording("crlf", tmp)
    afile = tmp / "notes.txt"
    afile.write_text("keep me\n")
    fp = SMALL20
    if kind == "pdr_negative_cell":
        return ["pdr", rec, "--cell-m", "-1"], None, None, r"^--cell-m -1\.0 is outside the allowed range \[0\.1, 100\] m$"
    if kind == "pdr_zero_cell":
        return ["pdr", rec, "--cell-m", "0"], None, None, r"^--cell-m 0\.0 is outside"
    if kind == "pdr_nan_cell":
        return ["pdr", rec, "--cell-m", "nan"], None, None, r"^--cell-m nan is outside"
    if kind == "pdr_nan_placement_offset":
        return ["pdr", rec, "--placement-offset-deg", "nan"], None, None, r"^--placement-offset-deg nan is outside .* degrees"
    if kind == "pdr_infinite_declination":
        return ["pdr", rec, "--declination-deg", "inf"], None, None, r"^--declination-deg inf is outside the allowed range \[-180, 180\]"
    if kind == "pdr_negative_height":
        return ["pdr", rec, "--height-m", "-1.7"], None, None, r"^--height-m -1\.7 is outside the allowed range \[0\.5, 2\.5\] m"
    if kind == "pdr_start_xy_one_number":
        return ["pdr", rec, "--floorplan", fp, "--start-xy", "5"], None, None, r"^--start-xy '5': expected two numbers X,Y"
    if kind == "pdr_zero_particles":
        return ["pdr", rec, "--floorplan", fp, "--start-xy", "11,21", "--particles", "0"], None, None, r"^--particles 0: must be between 10"
    if kind == "pdr_negative_pixel_size":
        png = _small20_png(tmp / "small20.png", "L")
        return (["pdr", rec, "--floorplan", png, "--start-xy", "11,21", "--pixel-m", "-0.2"], None, None,
                r"^--pixel-m -0\.2 is outside the allowed range \(0, 100\]")
    if kind == "pdr_out_is_a_file":
        return ["pdr", rec, "--out", afile], afile, None, r"^--out must be a folder, but a file of that name exists"
    if kind == "pdr_out_below_a_file":
        return ["pdr", rec, "--out", afile / "sub"], afile / "sub", None, rf"{re.escape(str(afile))} is a file, so the folder"
    if kind == "calibrate_out_is_a_folder":
        (tmp / "profiles").mkdir()
        return (["calibrate", rec, "--distance-m", "30", "--out", tmp / "profiles", "--force"], tmp / "profiles", None,
                r"^--out is a folder; give a file name, e.g. .*profile\.json")
    if kind == "calibrate_out_below_a_file":
        return (["calibrate", rec, "--distance-m", "30", "--out", afile / "p.json"], afile / "p.json", None,
                r"is a file, not a folder")
    if kind == "calibrate_negative_min_segment":
        return (["calibrate", rec, "--min-segment-m", "-3", "--out", tmp / "p.json"], None, None,
                r"^--min-segment-m -3\.0 is outside the allowed range \(0, 10000\] m$")
    if kind == "rssmap_out_is_a_folder":
        (tmp / "maps").mkdir()
        return ["rssmap", fp, "--out", tmp / "maps", "--quiet"], tmp / "maps", None, r"^--out is a folder; give a file name"
    if kind == "rssmap_out_below_a_file":
        return ["rssmap", fp, "--out", afile / "m.npz", "--quiet"], afile / "m.npz", None, r"is a file, not a folder"
    if kind == "rssmap_out_is_someone_elses_file":
        return (["rssmap", fp, "--out", afile, "--quiet"], afile, None,
                r"^already exists and is not an RSS map; pass --force to replace it")
    if kind == "rssmap_missing_matrix":
        return (["rssmap", fp, "--matrix", tmp / "raytraced.npy", "--out", tmp / "m.npz", "--quiet"], tmp / "raytraced.npy",
                None, r"no such path-loss matrix file")
    if kind == "rssmap_negative_cell":
        return ["rssmap", fp, "--cell-m", "-2", "--out", tmp / "m.npz", "--quiet"], fp, None, r"cell_m = -2\.0 must be a positive"
    if kind == "simulate_negative_cell":
        return (["simulate", "--floorplan", fp, "--cell", "-2", "--runs", "1", "--jobs", "1", "--quiet"], None, None,
                r"^--cell -2\.0 is outside the allowed range \(0, 50\] m$")
    if kind == "simulate_out_is_a_file":
        return (["simulate", "--floorplan", fp, "--team", "2", "--runs", "1", "--distance", "4", "--jobs", "1", "--quiet",
                 "--out", afile], afile, None, r"^--out must be a folder")
    if kind == "simulate_zero_team":
        return (["simulate", "--floorplan", fp, "--team", "0", "--runs", "1", "--jobs", "1", "--quiet"], None, None,
                r"^--team 0: n_members = 0 must be in \[1, 100\]")
    if kind == "calibrate_out_is_the_input_even_with_force":
        return (["calibrate", rec, "--distance-m", "30", "--out", rec, "--force"], rec, None,
                r"^--out names one of the input recordings")
    if kind == "rssmap_out_is_the_floorplan_even_with_force":
        plan = tmp / "plan.txt"
        plan.write_text(SMALL20.read_text())
        return ["rssmap", plan, "--out", plan, "--force", "--quiet"], plan, None, r"^--out is the FLOORPLAN file itself"
    if kind == "demo_out_is_a_file":
        return ["demo", "--out", afile, "--quiet"], afile, None, r"^--out must be a folder"
    if kind == "demo_one_member":
        return (["demo", "--out", tmp / "demo", "--regenerate", "--members", "1", "--quiet"], None, None,
                r"^--members 1: n_members = 1 must be in \[2, 16\]")
    raise AssertionError(kind)


OPTION_CASES = [
    "pdr_negative_cell", "pdr_zero_cell", "pdr_nan_cell", "pdr_nan_placement_offset", "pdr_infinite_declination",
    "pdr_negative_height", "pdr_start_xy_one_number", "pdr_zero_particles", "pdr_negative_pixel_size",
    "pdr_out_is_a_file", "pdr_out_below_a_file", "calibrate_out_is_a_folder", "calibrate_out_below_a_file",
    "calibrate_negative_min_segment", "rssmap_out_is_a_folder", "rssmap_out_below_a_file",
    "rssmap_out_is_someone_elses_file", "rssmap_missing_matrix", "rssmap_negative_cell", "simulate_negative_cell",
    "simulate_out_is_a_file", "simulate_zero_team", "calibrate_out_is_the_input_even_with_force",
    "rssmap_out_is_the_floorplan_even_with_force", "demo_out_is_a_file", "demo_one_member",
]


@pytest.mark.parametrize("kind", OPTION_CASES)
def test_bad_option_or_out_is_one_error_and_changes_nothing(clips, tmp_path, kind):
    argv, where, line, pattern = _option_case(kind, tmp_path)
    before = snapshot(tmp_path)
    assert_one_error(clips(*argv), where, line, pattern)
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("err_no, pattern", [
    (errno.EACCES, r"permission denied; choose a place you can write to"),
    (errno.ENOSPC, r"no space left on the device; free some space and run again"),
    (errno.EROFS, r"the file system is read-only; choose another place"),
])
def test_file_system_refusals_are_one_error(clips, tmp_path, monkeypatch, err_no, pattern):
    """A read-only folder, a full disk: the OS error becomes one `error:` line (tests run as root, so the
    refusal is injected where the output folder is made)."""
    import pdr.atomic

    rec, _, _ = _valid_recording("crlf", tmp_path)
    out = tmp_path / "out"

    def refuse(*a, **k):
        raise OSError(err_no, "refused", str(out))

    monkeypatch.setattr(pdr.atomic.tempfile, "mkdtemp", refuse)
    before = snapshot(tmp_path)
    assert_one_error(clips("pdr", rec, "--out", out), out, None, pattern)
    assert snapshot(tmp_path) == before


def test_unwritable_out_parent_is_refused_before_any_work(clips, tmp_path, monkeypatch):
    import clips_fusion.commands as commands

    rec, _, _ = _valid_recording("crlf", tmp_path)
    monkeypatch.setattr(commands.os, "access", lambda p, mode: Path(p) != tmp_path)
    assert_one_error(clips("pdr", rec, "--out", tmp_path / "out"), tmp_path / "out", None,
                     rf"^--out: no permission to write in {re.escape(str(tmp_path))}; choose a folder you can write to$")


# ----------------------------------------------------------------------------- floor plans


def _small20_png(path: Path, mode: str, px_per_cell: int = 10) -> Path:
    """small20 as an image of ``px_per_cell`` px per 2 m cell (walls black), saved in PIL mode ``mode``."""
    from PIL import Image

    lines = [ln for ln in SMALL20.read_text().splitlines() if ln and not ln.startswith("#")]
    img = np.array([[0 if ch == "W" else 255 for ch in row] for row in lines], dtype=np.uint8)
    im = Image.fromarray(np.kron(img, np.ones((px_per_cell, px_per_cell), dtype=np.uint8)))
    (im if mode == "L" else im.convert(mode)).save(path)
    return path


@pytest.mark.parametrize("mode", ["L", "RGBA", "P", "1"])
def test_image_floorplans_in_every_mode_give_the_text_grid(clips, tmp_path, mode):
    from clips_fusion.floorplan_files import load_floorplan

    png = _small20_png(tmp_path / f"plan {mode}.png", mode)
    assert np.array_equal(load_floorplan(png, 2.0, pixel_m=0.2).grid, load_floorplan(SMALL20, 2.0).grid)
    assert_works(clips("rssmap", png, "--pixel-m", "0.2", "--out", tmp_path / "m.npz", "--quiet"))
    assert_works(clips("simulate", "--floorplan", png, "--width-m", "40", "--team", "2", "--runs", "1", "--distance", "4",
                       "--jobs", "1", "--quiet", "--no-plots"))
    rec, _, _ = _valid_recording("crlf", tmp_path)
    out, _ = assert_works(clips("pdr", rec, "--floorplan", png, "--pixel-m", "0.2", "--start-xy", "11,21",
                                "--particles", "200", "--json"))
    assert abs(json.loads(out)["steps"] - walk().step_count) <= 1


def test_an_image_too_large_to_decode_is_one_error(clips, tmp_path, monkeypatch):
    from PIL import Image

    png = _small20_png(tmp_path / "scan.png", "L")
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 1000)  # 200 x 200 px > 2 x 1000: PIL's DecompressionBombError
    assert_one_error(clips("rssmap", png, "--pixel-m", "0.2", "--out", tmp_path / "m.npz", "--quiet"), png, None,
                     r"^the image is too large to read safely \(more than 2,000 pixels\); downscale it")


@pytest.mark.parametrize("edit", ["trailing_spaces_no_final_newline", "crlf", "utf8_bom"])
def test_text_grid_variants_load_the_same_plan(clips, tmp_path, edit):
    text = SMALL20.read_text()
    p = tmp_path / "plan.txt"
    if edit == "trailing_spaces_no_final_newline":
        p.write_text("\n".join(ln + "   " for ln in text.splitlines()))
    elif edit == "crlf":
        p.write_bytes(text.replace("\n", "\r\n").encode())
    else:
        p.write_bytes(b"\xef\xbb\xbf" + text.encode())
    out, _ = assert_works(clips("rssmap", p, "--out", tmp_path / "m.npz", "--quiet"))
    assert out.startswith(f"{tmp_path / 'm.npz'}: 204 accessible cells")


# ----------------------------------------------------------------------------- scenarios


def _edit(p: Path, f):
    p.write_bytes(f(p.read_bytes().decode("utf-8")).encode("utf-8"))


def _lines(f):
    return lambda s: "\n".join(f(s.splitlines())) + "\n"


def _valid_scenario_edit(kind: str, d: Path):
    """Edit the scenario copy ``d`` in place; return a warning regex or None."""
    b, t, toml = d / "beacons.csv", d / "truth.csv", d / "scenario.toml"
    if kind == "member_without_beacons":
        _edit(b, _lines(lambda ls: [ln for ln in ls if "chloe" not in ln]))
        return r"member 'chloe' neither hears nor is heard by anyone"
    if kind == "member_who_hears_nobody":
        _edit(b, _lines(lambda ls: [ln for ln in ls if ln.split(",")[1] != "chloe"]))
        return None
    if kind == "beacons_extra_columns":
        _edit(b, _lines(lambda ls: [ls[0] + ",channel,bssid"] + [ln + ",6,aa:bb:cc" for ln in ls[1:]]))
        return None
    if kind == "beacons_columns_reordered":
        _edit(b, _lines(lambda ls: [",".join(ln.split(",")[::-1]) for ln in ls]))
        return None
    if kind == "beacons_unsorted":
        _edit(b, _lines(lambda ls: [ls[0]] + ls[1:][::-1]))
        return None
    if kind == "beacons_crlf":
        b.write_bytes(b.read_bytes().replace(b"\n", b"\r\n"))
        return None
    if kind == "beacons_header_in_other_case":
        _edit(b, lambda s: s.replace("t_s,receiver,sender,rssi_dbm", "T_S,Receiver,SENDER,RSSI_dBm", 1))
        return None
    if kind == "beacons_utf8_bom":
        b.write_bytes(b"\xef\xbb\xbf" + b.read_bytes())
        return None
    if kind == "beacons_semicolon_decimal_comma":
        _edit(b, lambda s: s.replace(",", ";").replace(".", ","))
        return None
    if kind == "beacons_quoted_no_final_newline":
        _edit(b, lambda s: "\n".join(",".join(f'"{v}"' for v in ln.split(",")) for ln in s.splitlines()))
        return None
    if kind == "beacons_header_only":
        _edit(b, _lines(lambda ls: ls[:1]))
        return r"the beacon log has no rows"
    if kind == "truth_covers_part_of_the_mission":
        _edit(t, _lines(lambda ls: [ls[0]] + [ln for k, ln in enumerate(ls[1:]) if ln.split(",")[1] == "ana" and k % 3 == 0]))
        return None
    if kind == "truth_bom_crlf_and_header_case":
        t.write_bytes(b"\xef\xbb\xbf" + t.read_bytes().replace(b"t_s,member,x_m,y_m", b"T_S,Member,X_M,Y_M").replace(b"\n", b"\r\n"))
        return None
    if kind == "grid_trailing_spaces_no_final_newline":
        _edit(d / "floorplan.txt", lambda s: "\n".join(ln + "  " for ln in s.splitlines()))
        return None
    if kind == "grid_utf8_bom":
        (d / "floorplan.txt").write_bytes(b"\xef\xbb\xbf" + (d / "floorplan.txt").read_bytes())
        return None
    if kind == "toml_utf8_bom_crlf":
        toml.write_bytes(b"\xef\xbb\xbf" + toml.read_bytes().replace(b"\n", b"\r\n"))
        return None
    if kind == "toml_unknown_key":
        _edit(toml, lambda s: s.replace("cell_m = 2.0", "cell_m = 2.0\nbuilding = \"lab\""))
        return r"scenario\.toml:\d+: unknown key 'building' ignored"
    if kind == "member_standing_still":
        W.write_csv(_still_recording(40.0), d / "members" / "still.csv")
        _edit(toml, lambda s: re.sub(r'recording = "members/chloe\.zip"\noffset_s = [-\d.]+',
                                     'recording = "members/still.csv"\noffset_s = 0.0', s))
        return r"member 'chloe': the dead reckoning found no displacement"
    if kind in ("png_floorplan_pixel_m", "png_floorplan_width_m"):  # was: no way to give an image's scale
        _small20_png(d / "plan.png", "L", px_per_cell=4)
        key = "pixel_m = 0.5" if kind.endswith("pixel_m") else "width_m = 40.0"
        _edit(toml, lambda s: s.replace('floorplan = "floorplan.txt"', f'floorplan = "plan.png"\n{key}'))
        return None
    if kind.startswith("png_floorplan_"):
        _small20_png(d / "floorplan.png", kind.rsplit("_", 1)[1])
        _edit(toml, lambda s: s.replace('floorplan = "floorplan.txt"', 'floorplan = "floorplan.png"'))
        return r"no scale given: assuming a 2 m cell is 10 pixels"
    raise AssertionError(kind)


VALID_SCENARIOS = [
    "member_without_beacons", "member_who_hears_nobody", "beacons_extra_columns", "beacons_columns_reordered",
    "beacons_unsorted", "beacons_crlf", "beacons_header_in_other_case", "beacons_utf8_bom",
    "beacons_semicolon_decimal_comma", "beacons_quoted_no_final_newline", "beacons_header_only",
    "truth_covers_part_of_the_mission", "truth_bom_crlf_and_header_case", "grid_trailing_spaces_no_final_newline",
    "grid_utf8_bom", "toml_utf8_bom_crlf", "toml_unknown_key", "member_standing_still", "png_floorplan_L", "png_floorplan_RGBA",
    "png_floorplan_P", "png_floorplan_1", "png_floorplan_pixel_m", "png_floorplan_width_m",
]


@pytest.mark.parametrize("kind", VALID_SCENARIOS)
def test_unusual_but_valid_scenario_runs(clips, tmp_path, small_scenario, kind):
    d = tmp_path / "scénario à l'étage"
    shutil.copytree(small_scenario, d)
    warning = _valid_scenario_edit(kind, d)
    out = tmp_path / "sortie finale"
    _, err = assert_works(clips("locate", d, "--out", out, "--no-figures", "--quiet"))
    if warning is not None:
        assert re.search(warning, err), err
    else:
        assert "warning:" not in err, err
    rows = (out / "positions.csv").read_text(encoding="utf-8").splitlines()
    assert rows[0].startswith("t_s,member,x_m,y_m")
    assert {r.split(",")[1] for r in rows[1:]} == {"ana", "ben", "chloe"}


def _bad_scenario_edit(kind: str, d: Path):
    """Edit ``d``; return (file the problem is in, line or None, problem regex)."""
    b, t, toml = d / "beacons.csv", d / "truth.csv", d / "scenario.toml"
    if kind == "cell_m_is_a_string":
        _edit(toml, lambda s: s.replace("cell_m = 2.0", 'cell_m = "2"'))
        return toml, 6, r"cell_m = '2' must be a number"
    if kind == "name_is_a_list":
        _edit(toml, lambda s: s.replace('name = "demo"', 'name = ["demo"]'))
        return toml, 3, r"name = \['demo'\] must be a string"
    if kind == "missing_floorplan_key":
        _edit(toml, lambda s: s.replace('floorplan = "floorplan.txt"\n', ""))
        return toml, None, r"missing required key 'floorplan'"
    if kind == "negative_alpha_db":
        _edit(toml, lambda s: s.replace("alpha_db = 10.0", "alpha_db = -10.0"))
        return toml, 8, r"alpha_db = -10\.0 is outside the allowed range \(0\.0, 60\.0\]"
    if kind == "member_listed_twice":
        _edit(toml, lambda s: s + '\n[[members]]\nname = "ana"\nrecording = "members/ana.zip"\n')
        ls = toml.read_text().splitlines()
        line = len(ls) - ls[::-1].index("[[members]]")  # the last [[members]] table
        return toml, line, r"members\[3\]\.name = 'ana' is used twice \(also members\[0\]\)"
    if kind == "recording_is_a_folder":
        (d / "empty").mkdir()
        _edit(toml, lambda s: s.replace('recording = "members/ben.txt"', 'recording = "empty"'))
        return None, None, r"empty: member 'ben': cannot tell which logger app wrote this folder"
    if kind == "beacons_is_a_folder":
        _edit(toml, lambda s: s.replace('beacons = "beacons.csv"', 'beacons = "members"'))
        return toml, 10, r"beacons = .*members is a folder; name the CSV file"
    if kind == "truth_is_a_folder":
        _edit(toml, lambda s: s.replace('truth = "truth.csv"', 'truth = "members"'))
        return toml, 11, r"truth = .*members is a folder; name the CSV file"
    if kind == "profile_is_a_folder":
        _edit(toml, lambda s: s.replace('name = "ana"', 'name = "ana"\nprofile = "members"'))
        return None, None, r"members: member 'ana': is a folder, not a stride profile"
    if kind == "beacons_nan_rssi":
        _edit(b, _lines(lambda ls: ls[:3] + [",".join(ls[3].split(",")[:3] + ["nan"])] + ls[4:]))
        return b, 4, r"bad row: rssi_dbm = 'nan' is not a finite number"
    if kind == "beacons_receiver_is_sender":
        _edit(b, lambda s: s + "9.0,ana,ana,-40\n")
        return b, None, r"1 row\(s\) where a member hears itself \(receiver == sender\)"
    if kind == "beacons_missing_column":
        _edit(b, _lines(lambda ls: [",".join(ln.split(",")[:3]) for ln in ls]))
        return b, 1, r"the header lacks column\(s\) rssi_dbm"
    if kind == "beacons_empty_file":
        b.write_text("")
        return b, None, r"empty file: expected a header line t_s,receiver,sender,rssi_dbm"
    if kind == "truth_nan_coordinate":
        _edit(t, lambda s: s + "9.0,ana,nan,1.0\n")
        return t, len(t.read_text().splitlines()), r"bad row: x_m = 'nan' is not a finite number"
    if kind == "negative_pixel_m":
        _edit(toml, lambda s: s.replace("cell_m = 2.0", "cell_m = 2.0\npixel_m = -0.2"))
        return toml, 7, r"pixel_m = -0\.2 is outside the allowed range \(0\.0, 100\.0\]"
    if kind == "recording_empty_file":
        (d / "members" / "ben.txt").write_text("")
        return None, None, r"ben\.txt: member 'ben': the file is empty"
    raise AssertionError(kind)


BAD_SCENARIOS = [
    "cell_m_is_a_string", "name_is_a_list", "missing_floorplan_key", "negative_alpha_db", "member_listed_twice",
    "recording_is_a_folder", "beacons_is_a_folder", "truth_is_a_folder", "profile_is_a_folder", "beacons_nan_rssi",
    "beacons_receiver_is_sender", "beacons_missing_column", "beacons_empty_file", "recording_empty_file",
    "truth_nan_coordinate", "negative_pixel_m",
]


@pytest.mark.parametrize("kind", BAD_SCENARIOS)
def test_malformed_scenario_lists_the_problem_and_leaves_the_old_output(clips, tmp_path, small_scenario, kind):
    d = tmp_path / "scenario"
    shutil.copytree(small_scenario, d)
    where, line, pattern = _bad_scenario_edit(kind, d)
    out = tmp_path / "out"
    out.mkdir()
    (out / "positions.csv").write_text("an earlier run's result\n")
    before = snapshot(tmp_path)
    code, stdout, err = clips("locate", d, "--out", out, "--no-figures", "--quiet")
    assert code == 2 and "Traceback" not in err, err
    lines = err.splitlines()
    errors = [ln for ln in lines if ln.startswith("error:")]
    assert errors[0].startswith(f"error: {d / 'scenario.toml'}: "), err
    assert len(errors) == 2, err  # the summary, then the one problem
    if where is not None:
        assert errors[1].startswith(f"error: {where}" + (f":{line}" if line else "") + ": "), errors[1]
    assert re.search(pattern, errors[1]), errors[1]
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("argv, pattern", [
    (["--round-s", "0"], r"^--round-s 0\.0 must be in \(0, 600\] seconds \(as in scenario\.toml\)$"),
    (["--round-s", "1e9"], r"^--round-s 1000000000\.0 must be in \(0, 600\] seconds"),
    (["--alpha-db", "-3"], r"^--alpha-db -3\.0 must be in \(0, 60\] dB"),
    (["--alpha-db", "100"], r"^--alpha-db 100\.0 must be in \(0, 60\] dB"),
])
def test_locate_option_out_of_range(clips, tmp_path, small_scenario, argv, pattern):
    assert_one_error(clips("locate", small_scenario, "--out", tmp_path / "out", "--quiet", *argv), None, None, pattern)
    assert not (tmp_path / "out").exists()


def test_locate_out_is_a_file(clips, tmp_path, small_scenario):
    f = tmp_path / "result"
    f.write_text("keep me\n")
    assert_one_error(clips("locate", small_scenario, "--out", f, "--quiet"), f, None, r"--out must be a folder")
    assert f.read_text() == "keep me\n"


def test_locate_out_below_a_file_is_one_os_error(clips, tmp_path, small_scenario):
    """commands/locate.py only checks that --out is not a file; the OS error of the folder below a file is
    turned into one `error:` line by the CLI."""
    f = tmp_path / "result"
    f.write_text("keep me\n")
    assert_one_error(clips("locate", small_scenario, "--out", f / "run1", "--no-figures", "--quiet"), f, None,
                     r"^a file is in the way where a folder is needed; move it or choose another path$")
    assert f.read_text() == "keep me\n"


def test_locate_given_a_csv_instead_of_the_scenario(clips, tmp_path, small_scenario):
    b = small_scenario / "beacons.csv"
    assert_one_error(clips("locate", b, "--out", tmp_path / "out"), b, None,
                     r"^not a scenario file: give a scenario folder \(with scenario\.toml\) or its scenario\.toml$")


# ----------------------------------------------------------------------------- mutation fuzz of scenario files

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_TOKENS = [b"nan", b"", b"abc", b"-1e400", b"1e308", b"\xff\xfe", b'"', b"ana", b"[", b"=", b"-200", b"0"]
_SCENARIO_OPS = st.lists(st.one_of(
    st.tuples(st.just("truncate"), st.floats(0, 1)),
    st.tuples(st.just("delete_line"), st.floats(0, 1)),
    st.tuples(st.just("dup_line"), st.floats(0, 1)),
    st.tuples(st.just("swap_lines"), st.floats(0, 1), st.floats(0, 1)),
    st.tuples(st.just("field"), st.floats(0, 1), st.integers(0, 3), st.sampled_from(_TOKENS)),
    st.tuples(st.just("garbage"), st.floats(0, 1), st.binary(min_size=1, max_size=12)),
), min_size=1, max_size=3)


def _mutate(data: bytes, ops) -> bytes:
    for op in ops:
        lines = data.split(b"\n")
        k = min(len(lines) - 1, int(op[1] * len(lines)))
        if op[0] == "truncate":
            data = data[: int(op[1] * len(data))]
        elif op[0] == "delete_line":
            data = b"\n".join(lines[:k] + lines[k + 1:])
        elif op[0] == "dup_line":
            data = b"\n".join(lines[: k + 1] + lines[k:])
        elif op[0] == "swap_lines":
            j = min(len(lines) - 1, int(op[2] * len(lines)))
            lines[k], lines[j] = lines[j], lines[k]
            data = b"\n".join(lines)
        elif op[0] == "field":
            sep = b"=" if b" = " in lines[k] else b","
            fields = lines[k].split(sep)
            fields[min(op[2], len(fields) - 1)] = op[3]
            lines[k] = sep.join(fields)
            data = b"\n".join(lines)
        else:
            at = int(op[1] * len(data))
            data = data[:at] + op[2] + data[at:]
    return data


@settings(max_examples=24, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(target=st.sampled_from(["beacons.csv", "truth.csv", "scenario.toml", "floorplan.txt"]), ops=_SCENARIO_OPS)
def test_mutated_scenario_files_run_or_fail_cleanly(clips, small_scenario, target, ops):
    """Property: `clips locate` on a scenario with one mutated file exits 0 (with positions.csv) or 2 (with
    `error:` lines, nothing in --out) -- never a traceback."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / "s"
        shutil.copytree(small_scenario, d)
        (d / target).write_bytes(_mutate((d / target).read_bytes(), ops))
        out = Path(tmp) / "out"
        code, _, err = clips("locate", d, "--out", out, "--no-figures", "--quiet")
        assert code in (0, 2) and "Traceback" not in err, err
        if code == 0:
            assert (out / "positions.csv").is_file()
        else:
            assert err.startswith("error: ") or re.search(r"^error: ", err, re.M), err
            assert not out.exists()


@pytest.mark.parametrize("argv, pattern", [
    (["locate"], r"^clips locate: the following arguments are required: SCENARIO, --out; see `clips locate --help`$"),
    (["locate", "s", "--out", "o", "--engine", "fast"], r"^clips locate: argument --engine: invalid choice: 'fast'"),
    (["pdr", "walk.txt", "extra"], r"^clips pdr: unrecognized arguments: extra; see `clips pdr --help`$"),
    (["rssmap", "plan.txt", "--out", "m.npz", "--bogus"], r"^clips rssmap: unrecognized arguments: --bogus"),
    (["frobnicate"], r"^clips: argument COMMAND: invalid choice: 'frobnicate'"),
    (["pdr", "walk.txt", "--cell-m", "two"], r"^clips pdr: argument --cell-m: invalid float value: 'two'"),
])
def test_command_line_mistakes_are_one_error_line_naming_the_command(argv, pattern, capsys, tmp_path):
    """argparse's own errors in the house's form: one ``error:`` line (no usage block), exit status 2,
    pointing at the command's --help; nothing is read or written."""
    from clips_fusion.cli import main

    before = snapshot(tmp_path)
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and not err.startswith("usage"), err
    assert_one_error((2, "", err), None, None, pattern)
    assert snapshot(tmp_path) == before
