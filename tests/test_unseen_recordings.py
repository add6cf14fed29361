"""Recordings real users feed the loaders that ../shared does not hold: each variant is written by
the test from a synthetic walk (:mod:`pdr.synth`) and must either load to the same walk as the
canonical file (same steps, same distance in `clips pdr`) with at most a `warning:`, or give one
``error: <file>[:<line>]: ...`` line and exit status 2, never a traceback.

Covered here (each found by an audit, each failing before its fix): European date-times with a
decimal comma; a CSV of sensors logged at different rates (empty cells where a sensor has no
sample); sensor-after-axis headers (``x_acc``) and more time-column names (``elapsed_s``,
``epoch``...); damaged optional files (Sensor Logger ``Metadata.csv`` / ``Location.csv``, phyphox
``meta/``); a password-protected zip; unreadable files, folders and zips; one timestamp far off
(the pipeline's uniform grid over decades ran out of memory) and a month-long gap; a folder or zip
holding one file; ``clips calibrate --columns/--units``.  Variants the other test files already
cover (BOM, CRLF, column order, semicolons, ISO times, missing sensors, header only, empty and
binary files, truncated lines, duplicates, disorder) are not repeated.
"""

from __future__ import annotations

import datetime as dt
import errno
import functools
import json
import re
import sys
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from pdr.errors import ClipsWarning, FormatError
from pdr.formats import _common as C
from pdr.formats import load_recording
from pdr.formats import writers as W
from pdr.recording import ACCELEROMETER, GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR, GroundTruth, Recording, SensorSeries
from pdr.synth import synthesize_walk

ROUTE = [(0.0, 0.0), (20.0, 0.0), (20.0, 10.0)]  # 30 m, one right-angle turn
T0_S = 1.7e9


@functools.lru_cache(maxsize=None)
def walk(include=(ACCELEROMETER, GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR)):
    return synthesize_walk(ROUTE, 1.3, fs_hz=50.0, seed=1, t0_s=T0_S, include=include)


def works(result) -> tuple[str, str]:
    code, out, err = result
    assert code == 0, err
    assert "Traceback" not in err and not re.search(r"^error:", err, re.M), err
    return out, err


def one_error(result, where, pattern: str) -> str:
    code, out, err = result
    assert code == 2, (code, out, err)
    assert "Traceback" not in err
    errors = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, err
    assert errors[0].startswith(f"error: {where}: "), errors[0]
    assert re.search(pattern, errors[0]), errors[0]
    return errors[0]


def pdr_summary(clips, path, *extra) -> dict:
    out, _ = works(clips("pdr", path, "--json", *extra))
    return json.loads(out)


@pytest.fixture(scope="module")
def canonical(tmp_path_factory):
    """`clips pdr` summary of the walk in the canonical generic CSV (the reference of every variant)."""
    from clips_fusion.cli import main

    p = W.write_csv(walk().recording, tmp_path_factory.mktemp("canon") / "walk.csv")
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["pdr", str(p), "--json"]) == 0
    summ = json.loads(out.getvalue())
    assert abs(summ["steps"] - walk().step_count) <= 1
    return summ


def same_walk(summ: dict, ref: dict) -> None:
    assert summ["steps"] == ref["steps"], (summ, ref)
    assert summ["distance_m"] == pytest.approx(ref["distance_m"], rel=0.01), (summ, ref)


def csv_rows(tmp: Path, rec=None):
    p = W.write_csv(rec or walk().recording, tmp / "_base.csv", unit_hints=False)
    lines = p.read_text().splitlines()
    p.unlink()
    return lines[0].split(","), [ln.split(",") for ln in lines[1:]]


def write_lines(path: Path, lines) -> Path:
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


# ----------------------------------------------------------------------------- generic CSV variants


def test_european_date_times_with_a_decimal_comma_are_read(clips, tmp_path, canonical):
    # was: the dots of "14.11.2023" hid the decimal comma, so every value was "not a number"
    cols, rows = csv_rows(tmp_path)
    stamp = [dt.datetime.fromtimestamp(float(r[0]), dt.timezone.utc).strftime("%d.%m.%Y %H:%M:%S,%f")[:-3]
             for r in rows]
    lines = [";".join(["Zeit"] + cols[1:])] + [";".join([s] + [v.replace(".", ",") for v in r[1:]])
                                              for s, r in zip(stamp, rows)]
    p = write_lines(tmp_path / "messung.csv", [";".join(["time"] + cols[1:])] + lines[1:])
    rec = load_recording(p)
    assert rec.format == "csv" and set(rec.sensors) == {ACCELEROMETER, GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR}
    assert rec.sensors[ACCELEROMETER].t_s[0] == pytest.approx(float(rows[0][0]), abs=1e-3)
    same_walk(pdr_summary(clips, p), canonical)


def test_dotted_dates_are_read_day_first():
    # 01.02.2024 is the 1st of February; month-first made a walk over midnight jump back a month
    text = "time;ax;ay;az\n" + "\n".join(
        f"{'31.01.2024' if k < 50 else '01.02.2024'} {'23:59:59' if k < 50 else '00:00:00'},{(k % 50) * 20:03d};0,1;0,2;9,8"
        for k in range(100))
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "midnight.csv"
        p.write_text(text + "\n")
        t = load_recording(p).sensors[ACCELEROMETER].t_s
    assert np.all(np.diff(t) > 0) and t[-1] - t[0] == pytest.approx(1.98, abs=1e-6)


def test_sniffed_decimal_mark_counts_fields_not_characters():
    assert C.sniff_delimiter("t;ax", ["14.11.2023 10:00:00,125;0,5", "14.11.2023 10:00:00,145;0,7"]) == (";", ",")
    assert C.sniff_delimiter("t;ax", ["1.5;2.25", "1.6;2,5"]) == (";", ".")


def test_a_csv_of_sensors_at_different_rates_keeps_each_rate(clips, tmp_path, canonical):
    # was: "truncated line ... (577 of 1154 gyroscope rows are bad)": the empty cells of the slower
    # sensors, in a file with one row per event, counted as bad rows
    cols, rows = csv_rows(tmp_path)
    slow = [k for k, c in enumerate(cols) if c[0] in "gmq"]
    merged = [[("" if (k % 2 and j in slow) else v) for j, v in enumerate(r)] for k, r in enumerate(rows)]
    p = write_lines(tmp_path / "events.csv", [",".join(cols)] + [",".join(r) for r in merged])
    with warnings.catch_warnings():
        warnings.simplefilter("error", ClipsWarning)  # nothing to warn about
        rec = load_recording(p)
    assert len(rec.sensors[ACCELEROMETER]) == len(rows)
    for s in (GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR):
        assert len(rec.sensors[s]) == (len(rows) + 1) // 2, s
    assert rec.sensors[GYROSCOPE].mean_rate_hz == pytest.approx(rec.sensors[ACCELEROMETER].mean_rate_hz / 2, rel=0.02)
    same_walk(pdr_summary(clips, p), canonical)


def test_empty_cells_of_one_axis_and_nan_text_are_still_bad_rows(tmp_path):
    cols, rows = csv_rows(tmp_path, walk(include=(ACCELEROMETER, GYROSCOPE)).recording)
    part = [list(r) for r in rows]
    for k in range(1, len(part), 2):
        part[k][5] = ""  # gy empty, gx and gz present: a damaged row, not a missing sample
    p = write_lines(tmp_path / "part.csv", [",".join(cols)] + [",".join(r) for r in part])
    with pytest.raises(FormatError, match=r"gyroscope rows are bad"):
        load_recording(p)
    nan = [r[:4] + ["NaN"] * 3 for r in rows]
    p = write_lines(tmp_path / "nan.csv", [",".join(cols)] + [",".join(r) for r in nan])
    with pytest.raises(ValueError, match=r"NaN or infinite value"):
        load_recording(p)


def test_a_sensor_with_every_cell_empty_is_absent(tmp_path):
    cols, rows = csv_rows(tmp_path, walk(include=(ACCELEROMETER, GYROSCOPE)).recording)
    p = write_lines(tmp_path / "no_gyro_values.csv", [",".join(cols)] + [",".join(r[:4] + [""] * 3) for r in rows])
    assert set(load_recording(p).sensors) == {ACCELEROMETER}


@pytest.mark.parametrize("time_name, names", [
    ("elapsed_s", "ax,ay,az,gx,gy,gz"),
    ("seconds_elapsed", "ax,ay,az,gx,gy,gz"),
    ("epoch", "ax,ay,az,gx,gy,gz"),
    ("unix_time", "ax,ay,az,gx,gy,gz"),
    ("Time", "x_acc,y_acc,z_acc,x_gyro,y_gyro,z_gyro"),
    ("t", "X_Accel,Y_Accel,Z_Accel,X_Gyroscope,Y_Gyroscope,Z_Gyroscope"),
])
def test_more_header_spellings_are_recognised(tmp_path, time_name, names):
    # was: "cannot tell the format" (time names), or the gyroscope silently dropped (x_gyro read as
    # a second accelerometer)
    cols, rows = csv_rows(tmp_path, walk(include=(ACCELEROMETER, GYROSCOPE)).recording)
    p = write_lines(tmp_path / "h.csv", [",".join([time_name] + names.split(","))] + [",".join(r) for r in rows])
    rec = load_recording(p)
    assert set(rec.sensors) == {ACCELEROMETER, GYROSCOPE}
    ref = walk(include=(ACCELEROMETER, GYROSCOPE)).recording
    assert np.allclose(rec.sensors[GYROSCOPE].values[:5], ref.sensors[GYROSCOPE].values[:5], atol=1e-6)


def test_axis_before_a_unit_like_suffix_stays_the_accelerometer(tmp_path):
    # "x_g" may be g units: only sensor names of three letters or more count after the axis
    p = write_lines(tmp_path / "g.csv", ["t,x_g,y_g,z_g"] + [f"{k * 0.02:.2f},0.01,0.02,1.0" for k in range(300)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert set(load_recording(p).sensors) == {ACCELEROMETER}


# ----------------------------------------------------------------------------- optional files of bundles


@pytest.mark.parametrize("damage", ["Metadata.csv binary", "Location.csv binary", "Metadata.csv unreadable"])
def test_damaged_optional_sensor_logger_files_are_a_warning(clips, tmp_path, canonical, damage, monkeypatch):
    # was: error (the recording refused) although these files carry no sensor
    d = W.write_sensor_logger(walk().recording, tmp_path / "export")
    name = damage.split()[0]
    (d / name).write_bytes(b"\x00\x01PK\x03" * 64)
    if damage.endswith("unreadable"):
        real = C.read_bytes

        def refuse(path, n_bytes=None):
            if Path(path).name == name:
                raise FormatError("cannot read the file (Permission denied); check its permissions", path)
            return real(path, n_bytes)

        monkeypatch.setattr(C, "read_bytes", refuse)
    summ = pdr_summary(clips, d)
    same_walk(summ, canonical)
    _, err = works(clips("info", d))
    assert re.search(rf"^warning: {re.escape(str(d / name))}: {name} skipped", err, re.M), err


@pytest.mark.parametrize("damage", ["time.csv empty", "time.csv binary", "device.csv binary"])
def test_damaged_phyphox_meta_files_are_a_warning(clips, tmp_path, canonical, damage):
    # was: error; meta/ only maps the clock to unix time (pauses) and names the device
    d = W.write_phyphox(walk().recording, tmp_path / "phyphox")
    name, how = damage.split()
    (d / "meta" / name).write_bytes(b"" if how == "empty" else bytes(range(256)) * 4)
    code, out, err = clips("info", d, "--json")
    assert code == 0, err
    assert re.search(rf"^warning: {re.escape(str(d / 'meta' / name))}: meta/{name}.* skipped", err, re.M), err
    info = json.loads(out)
    assert info["meta"]["clock"] == ("experiment time" if name == "time.csv" else "unix (meta/time.csv)")
    same_walk(pdr_summary(clips, d), canonical)
    z = W.write_phyphox(walk().recording, tmp_path / "phyphox.zip")
    data = {n: zipfile.ZipFile(z).read(n) for n in zipfile.ZipFile(z).namelist()}
    with zipfile.ZipFile(z, "w") as zf:
        for n, b in data.items():
            zf.writestr(n, (d / "meta" / name).read_bytes() if n.endswith(f"meta/{name}") else b)
    same_walk(pdr_summary(clips, z), canonical)


# ----------------------------------------------------------------------------- zips, folders, permissions


def test_a_password_protected_zip_is_one_error(clips, tmp_path):
    # was: a traceback (RuntimeError: File 'Accelerometer.csv' is encrypted, password required)
    data = bytearray(W.sensor_logger_zip_bytes(walk().recording))
    for info in zipfile.ZipFile(__import__("io").BytesIO(bytes(data))).infolist():
        data[info.header_offset + 6] |= 0x1  # the local header's "encrypted" flag
    k = data.find(b"PK\x01\x02")
    while k >= 0:  # and every central-directory entry's: reading now asks for a password
        data[k + 8] |= 0x1
        k = data.find(b"PK\x01\x02", k + 4)
    p = tmp_path / "locked.zip"
    p.write_bytes(bytes(data))
    for cmd in (("info", p), ("pdr", p, "--json"), ("calibrate", p, "--distance-m", "30", "--out", tmp_path / "p.json")):
        code, _, err = clips(*cmd)
        assert code == 2 and "Traceback" not in err, err
        assert re.match(rf"^error: {re.escape(str(p))}!\S+\.csv: the zip archive is password-protected; unzip it", err), err
    assert not (tmp_path / "p.json").exists()


def _refuse(path: Path):
    def raise_eacces(*_a, **_k):
        raise PermissionError(errno.EACCES, "Permission denied", str(path))

    return raise_eacces


def test_an_unreadable_file_says_it_cannot_be_read(clips, tmp_path, monkeypatch):
    # was: "permission denied; choose a place you can write to" (the output advice) for an input file
    p = W.write_csv(walk().recording, tmp_path / "walk.csv")
    real_open = open

    def guarded(file, *a, **k):
        if Path(file) == p:
            _refuse(p)()
        return real_open(file, *a, **k)

    monkeypatch.setattr(C, "open", guarded, raising=False)
    for cmd in ("info", "pdr"):
        one_error(clips(cmd, p), p, r"cannot read the file \(Permission denied\); check its permissions")


def test_an_unreadable_folder_or_zip_says_it_cannot_be_read(clips, tmp_path, monkeypatch):
    d = W.write_sensor_logger(walk().recording, tmp_path / "export")
    z = W.write_sensor_logger(walk().recording, tmp_path / "export.zip")
    real_iterdir, real_zip = Path.iterdir, zipfile.ZipFile

    def iterdir(self):
        if self == d:
            _refuse(d)()
        return real_iterdir(self)

    def zip_file(file, *a, **k):
        if Path(file) == z:
            _refuse(z)()
        return real_zip(file, *a, **k)

    monkeypatch.setattr(Path, "iterdir", iterdir)
    monkeypatch.setattr(C.zipfile, "ZipFile", zip_file)
    one_error(clips("info", d), d, r"cannot list the folder \(Permission denied\); check its permissions")
    one_error(clips("pdr", z), z, r"cannot read the file \(Permission denied\); check its permissions")


@pytest.mark.skipif(sys.platform == "win32" or not hasattr(__import__("os"), "geteuid")
                    or __import__("os").geteuid() == 0, reason="root reads any file: permissions cannot be tested")
def test_a_file_without_read_permission(clips, tmp_path):
    p = W.write_csv(walk().recording, tmp_path / "walk.csv")
    p.chmod(0)
    try:
        one_error(clips("info", p), p, r"cannot read the file \(Permission denied\)")
    finally:
        p.chmod(0o644)


def test_a_folder_holding_one_recording_file_stands_for_it(clips, tmp_path, canonical):
    # was: "cannot tell which logger app wrote this folder" (an unzipped cloud download)
    for fmt, name in (("csv", "walk.csv"), ("ilc", "path.txt"), ("getsensordata", "log.txt")):
        d = tmp_path / f"download-{fmt}"
        d.mkdir()
        W.write_recording(walk().recording, d / name, fmt)
        (d / ".DS_Store").write_bytes(b"\x00\x00\x00\x01Bud1")
        assert load_recording(d).format == fmt
        summ = pdr_summary(clips, d)
        assert summ["steps"] == canonical["steps"], (fmt, summ)


def test_a_zip_holding_one_file_tells_to_unzip_it(clips, tmp_path):
    p = tmp_path / "drive-download.zip"
    with zipfile.ZipFile(p, "w") as zf:
        zf.writestr("walks/walk.csv", W.write_csv(walk().recording, tmp_path / "w.csv").read_text())
    one_error(clips("info", p), p, r"this zip archive holds one file, walks/walk\.csv, not a Sensor Logger or "
                                   r"phyphox export; unzip it and point at walk\.csv")


# ----------------------------------------------------------------------------- timestamps far off, long gaps


@pytest.mark.parametrize("bad_t", ["0", "-1", "1e10", "1e12"])
def test_one_timestamp_far_off_is_dropped_not_a_memory_error(clips, tmp_path, canonical, bad_t):
    # was: a traceback, "Unable to allocate 633. GiB" (the step detector's grid from 1970 to 2023)
    cols, rows = csv_rows(tmp_path)
    rows[600][0] = bad_t
    p = write_lines(tmp_path / "glitch.csv", [",".join(cols)] + [",".join(r) for r in rows])
    out, err = works(clips("pdr", p, "--json"))
    same_walk(json.loads(out), canonical)
    assert re.search(r"no sensor logs anything for [\d.]+ days from t=.*: the recording has 2 parts; reading the one "
                     r"with the most samples", err), err
    works(clips("info", p, "--check"))  # info shows the whole file


def test_a_month_long_gap_reads_the_longer_part(clips, tmp_path):
    cols, rows = csv_rows(tmp_path)
    for r in rows[400:]:
        r[0] = f"{float(r[0]) + 30 * 86400:.9f}"
    p = write_lines(tmp_path / "month.csv", [",".join(cols)] + [",".join(r) for r in rows])
    out, err = works(clips("info", p, "--json"))
    assert json.loads(out)["sensors"]["accelerometer"]["samples"] == len(rows)  # info describes the whole file
    assert "no sensor logs anything" not in err
    out, err = works(clips("pdr", p, "--json"))
    assert "no sensor logs anything for 30.0 days" in err and "reading the one with the most samples" in err
    st = np.asarray(walk().step_times_s)
    assert abs(json.loads(out)["steps"] - int(np.sum(st >= float(rows[400][0]) - 30 * 86400))) <= 2


def test_longest_part_cuts_truth_at_the_middle_of_the_gaps():
    from pdr.formats import longest_part

    t1 = np.arange(0.0, 10.0, 0.02)
    t2 = 1e6 + np.arange(0.0, 30.0, 0.02)
    acc = SensorSeries(np.r_[t1, t2], np.tile([0.0, 0.0, 9.81], (len(t1) + len(t2), 1)))
    gyr = SensorSeries(t1, np.zeros((len(t1), 3)))  # only in the first part: dropped
    truth = GroundTruth(waypoints_t_s=np.array([0.0, 9.0, 1e6 - 10.0, 1e6 + 29.0]),
                        waypoints_xy_m=np.arange(8.0).reshape(4, 2), step_times_s=np.array([1.0, 1e6 + 1.0]),
                        step_count=2)
    rec = Recording({ACCELEROMETER: acc, GYROSCOPE: gyr}, format="csv", source="r.csv", truth=truth)
    with pytest.warns(ClipsWarning, match=r"has 2 parts; reading the one with the most samples, t=1000000\.000 "
                                          r"\.\. 1000029\.980 s \(30 s\), without gyroscope"):
        out = longest_part(rec)
    assert set(out.sensors) == {ACCELEROMETER} and len(out.sensors[ACCELEROMETER]) == len(t2)
    assert out.truth.waypoints_t_s.tolist() == [1e6 - 10.0, 1e6 + 29.0]
    assert out.truth.waypoints_xy_m.tolist() == [[4.0, 5.0], [6.0, 7.0]]
    assert out.truth.step_times_s.tolist() == [1e6 + 1.0] and out.truth.step_count == 1
    assert longest_part(out) is out  # one part: unchanged, no warning


def test_a_pause_shorter_than_an_hour_is_kept_whole(tmp_path):
    cols, rows = csv_rows(tmp_path)
    for r in rows[400:]:
        r[0] = f"{float(r[0]) + 1800:.9f}"
    p = write_lines(tmp_path / "pause.csv", [",".join(cols)] + [",".join(r) for r in rows])
    with pytest.warns(ClipsWarning, match=r"1 gap\(s\) longer than 0\.5 s"):
        rec = load_recording(p)
    assert len(rec.sensors[ACCELEROMETER]) == len(rows)


# ----------------------------------------------------------------------------- calibrate


def test_calibrate_takes_columns_and_units(clips, tmp_path):
    # was: "unrecognized arguments: --columns" although `clips pdr` reads such a CSV
    cols, rows = csv_rows(tmp_path, walk(include=(ACCELEROMETER, GYROSCOPE)).recording)
    names = ["stamp", "a1", "a2", "a3", "r1", "r2", "r3"]
    lines = [",".join(names)] + [",".join([f"{float(r[0]) * 1000:.3f}"] + r[1:]) for r in rows]
    p = write_lines(tmp_path / "log.csv", lines)
    out = tmp_path / "me.json"
    works(clips("calibrate", p, "--columns", "time=stamp,x=a1,y=a2,z=a3,gyroscope.x=r1,gyroscope.y=r2,gyroscope.z=r3",
                "--units", "time=ms", "--distance-m", "30", "--out", out))
    strides = [r["stride_m"] for r in json.loads(out.read_text())["rows"]]
    assert strides and all(abs(s - 30.0 / walk().step_count) < 0.03 for s in strides), strides
