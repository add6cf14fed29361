"""A corpus of malformed recordings, written by the tests: each gets one clear `error:` line and
exit status 2 (never a traceback), or a `warning:` line and a finished load."""

from __future__ import annotations

import re
import sys
import warnings
import zipfile

import pytest


@pytest.fixture
def warnings_to_stderr():
    """Let warnings reach stderr as they do outside pytest (pytest records them otherwise)."""

    def show(message, category, filename, lineno, file=None, line=None):
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))

    with warnings.catch_warnings():
        warnings.showwarning = show
        yield


def _rows(n, fmt="{t:.2f},0.1,0.2,9.8", dt=0.01):
    return [fmt.format(t=k * dt, k=k) for k in range(n)]


def _csv(path, header, rows):
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    return path


def _sl_folder(d, name="TotalAcceleration.csv", header="time,seconds_elapsed,z,y,x", value="9.8,0.1,0.2", n=200):
    d.mkdir()
    rows = [f"{1700000000000000000 + k * 10_000_000},{k * 0.01:.2f},{value}" for k in range(n)]
    _csv(d / name, header, rows)
    return d


def _one_error(run_clips, path, *extra, where=None):
    code, out, err = run_clips("info", path, *extra)
    assert code == 2, (out, err)
    assert "Traceback" not in err
    errors = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, err
    if where is None:  # a command-line option, not a file, is wrong
        m = re.match(r"^error: (--\S+ .+)$", errors[0])
        assert m, errors[0]
        return errors[0], None, m.group(1)
    m = re.match(r"^error: (.+?)(?::(\d+))?: (.+)$", errors[0])
    assert m, errors[0]
    assert m.group(1) == str(where)
    return errors[0], (int(m.group(2)) if m.group(2) else None), m.group(3)


def _make(kind, tmp):
    """Build one malformed input; return (path, extra CLI args, expected file, expected line, message regex)."""
    if kind == "missing_path":
        p = tmp / "no_such_walk.csv"
        return p, (), p, None, r"no such file or folder; check the path"
    if kind == "empty_file":
        p = tmp / "empty.csv"
        p.write_text("")
        return p, (), p, None, r"the file is empty"
    if kind == "blank_only_file":
        p = tmp / "blank.txt"
        p.write_text("\n\n   \n")
        return p, (), p, None, r"the file is empty"
    if kind == "binary_file":
        p = tmp / "photo.csv"
        p.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256)) * 20)
        return p, (), p, None, r"binary file, not a text sensor log"
    if kind == "corrupt_zip":
        p = tmp / "walk.zip"
        good = tmp / "g.zip"
        with zipfile.ZipFile(good, "w") as zf:
            zf.writestr("TotalAcceleration.csv", "time,seconds_elapsed,z,y,x\n" * 200)
        p.write_bytes(good.read_bytes()[:60])
        return p, ("--format", "sensor_logger"), p, None, r"not a valid zip archive"
    if kind == "truncated_lines":
        rows = _rows(40)
        for k in (4, 9, 20):
            rows[k] = rows[k][:6]  # "0.04,0" -> cut mid-line
        p = _csv(tmp / "trunc.csv", "t,ax,ay,az", rows)
        return p, (), p, 6, r"truncated line: 2 field\(s\), expected 4.*\(3 of 40 accelerometer rows are bad\)"
    if kind == "nan_values":
        rows = _rows(40)
        rows[2] = "0.02,nan,0.2,9.8"
        rows[3] = "0.03,NaN,0.2,9.8"
        p = _csv(tmp / "nan.csv", "t,ax,ay,az", rows)
        return p, (), p, 4, r"NaN or infinite value"
    if kind == "inf_values":
        rows = _rows(40)
        rows[7] = "0.07,0.1,inf,9.8"
        rows[8] = "0.08,0.1,-inf,9.8"
        p = _csv(tmp / "inf.csv", "t,ax,ay,az", rows)
        return p, (), p, 9, r"NaN or infinite value"
    if kind == "non_numeric_values":
        rows = _rows(30)
        rows[0] = "0.00,abc,0.2,9.8"
        rows[1] = "0.01,abc,0.2,9.8"
        p = _csv(tmp / "text.csv", "t,ax,ay,az", rows)
        return p, (), p, 2, r"value that is not a number in '0.00,abc,0.2,9.8'"
    if kind == "missing_axis_column":
        p = _csv(tmp / "noz.csv", "t,ax,ay", [f"{k * 0.01:.2f},0.1,0.2" for k in range(50)])
        return p, ("--format", "csv"), p, 1, r"missing axis columns: found no complete x, y, z set"
    if kind == "missing_sensor_logger_axis":
        d = _sl_folder(tmp / "export", header="time,seconds_elapsed,z,y", value="9.8,0.1")
        f = d / "TotalAcceleration.csv"
        return d, (), f, 1, r"missing accelerometer column\(s\) x; the header has time, seconds_elapsed, z, y"
    if kind == "absurd_acceleration":
        rows = _rows(50, "{t:.2f},100,200,9810")  # milli-g written as m/s²
        p = _csv(tmp / "mg.csv", "t,ax,ay,az", rows)
        return p, (), p, 2, r"absurd accelerometer magnitude 9812.55 m/s² \(limit 490.332\); check the units"
    if kind == "absurd_rotation_rate":
        p = _csv(tmp / "dps.csv", "t,ax,ay,az,gx,gy,gz", _rows(50, "{t:.2f},0,0,9.8,0,0,300"))
        return p, (), p, 2, r"absurd gyroscope magnitude 300 rad/s \(limit 50\)"
    if kind == "absurd_magnetic_field":
        p = _csv(tmp / "nt.csv", "t,ax,ay,az,mx,my,mz", _rows(50, "{t:.2f},0,0,9.8,20000,5000,-40000"))
        return p, (), p, 2, r"absurd magnetometer magnitude .* µT \(limit 5000\)"
    if kind == "absurd_pressure":
        d = _sl_folder(tmp / "export")
        _csv(d / "Barometer.csv", "time,seconds_elapsed,relativeAltitude,pressure",
             [f"{1700000000000000000 + k * 10 ** 9},{k}.0,0,98880.5" for k in range(20)])
        return d, (), d / "Barometer.csv", 2, r"absurd pressure 98880.5 hPa \(sane range 100-1200 hPa\); check the units"
    if kind == "too_short":
        p = _csv(tmp / "short.csv", "t,ax,ay,az", _rows(150, "{t:.2f},0.1,{k},9.8"))
        return p, ("--check",), p, None, r"spans only 1.49 s, too short for step detection \(needs at least 5 s\)"
    if kind == "too_slow":
        p = _csv(tmp / "slow.csv", "t,ax,ay,az", _rows(60, "{t:.2f},0.1,{k},9.8", dt=0.5))
        return p, ("--check",), p, None, r"sampled at 2 Hz, too slowly for step detection \(needs at least 10 Hz\)"
    if kind == "no_accelerometer":
        p = _csv(tmp / "gyro.csv", "t,gx,gy,gz", _rows(600, "{t:.2f},0.1,0.2,0.3"))
        return p, ("--check",), p, None, r"no accelerometer in this recording"
    if kind == "unknown_format_name":
        p = _csv(tmp / "ok.csv", "t,ax,ay,az", _rows(20))
        return p, ("--format", "excel"), p, None, r"unknown format 'excel'; use one of: ilc, sensor_logger, phyphox"
    if kind == "unrecognised_content":
        p = tmp / "notes.txt"
        p.write_text("shopping list\neggs\nmilk\n")
        return p, (), p, None, r"cannot tell the format of this file .* pass --format NAME, one of: ilc,"
    if kind == "ilc_truncated_records":
        lines = ["#\tstartTime:1574149352216"]
        for k in range(30):
            t = 1574149352216 + 20 * k
            lines.append(f"{t}\tTYPE_ACCELEROMETER\t0.1\t0.2\t9.8\t3" if k % 3 else f"{t}\tTYPE_ACCELEROMETER\t0.1")
        p = tmp / "path.txt"
        p.write_text("\n".join(lines) + "\n")
        return p, (), p, 2, r"truncated line: 3 field\(s\), expected 5"
    if kind == "header_without_rows":
        p = _csv(tmp / "hdr.csv", "t,ax,ay,az", [])
        return p, (), p, 1, r"the file has a header but no data rows"
    if kind == "oxford_folder_without_accelerometer":
        d = tmp / "Pixel_X_Hard_InHand_1"
        d.mkdir()
        (d / "stepcounter.csv").write_text("579518833453425,1,0\n")
        return d, ("--format", "oxford"), d, None, r"needs accelerometer.csv; it is missing"
    if kind == "folder_of_recordings":
        d = tmp / "data"
        d.mkdir()
        for name in ("walk1", "walk2"):
            _sl_folder(d / name)
        return d, (), d, None, r"cannot tell which logger app wrote this folder .* point at one recording's folder"
    if kind == "bad_columns_option":
        p = _csv(tmp / "ok.csv", "ts,a,b,c", _rows(20))
        return p, ("--columns", "time=ts,x=a,y=b"), None, None, r"--columns gives accelerometer without axis z"
    if kind == "bad_units_option":
        p = _csv(tmp / "ok.csv", "t,ax,ay,az", _rows(20))
        return p, ("--units", "time=minutes"), None, None, r"--units time='minutes' is not one of s, sec, ms, us"
    raise AssertionError(kind)


KINDS = [
    "missing_path", "empty_file", "blank_only_file", "binary_file", "corrupt_zip", "truncated_lines",
    "nan_values", "inf_values", "non_numeric_values", "missing_axis_column", "missing_sensor_logger_axis",
    "absurd_acceleration", "absurd_rotation_rate", "absurd_magnetic_field", "absurd_pressure", "too_short",
    "too_slow", "no_accelerometer", "unknown_format_name", "unrecognised_content", "ilc_truncated_records",
    "header_without_rows", "oxford_folder_without_accelerometer", "folder_of_recordings", "bad_columns_option",
    "bad_units_option",
]


@pytest.mark.parametrize("kind", KINDS)
def test_malformed_input_gives_one_clear_error(run_clips, tmp_path, kind):
    path, extra, where, line, pattern = _make(kind, tmp_path)
    text, got_line, msg = _one_error(run_clips, path, *extra, where=where)
    assert got_line == line, text
    assert re.search(pattern, msg), text


def test_a_few_bad_lines_are_a_warning(run_clips, tmp_path, warnings_to_stderr):
    rows = _rows(500)
    rows[123] = "1.23,0.1"  # one truncated line in 500
    p = _csv(tmp_path / "mostly_good.csv", "t,ax,ay,az", rows)
    code, out, err = run_clips("info", p)
    assert code == 0, err
    assert re.search(rf"^warning: {re.escape(str(p))}:125: skipped 1 bad accelerometer row\(s\) of 500 "
                     r"\(first: truncated line: 2 field\(s\), expected 4\)$", err, re.M), err
    assert re.search(r"accelerometer\s+499\s+99\.80\s", out), out


def test_duplicates_out_of_order_and_gaps_are_warnings(run_clips, tmp_path, warnings_to_stderr):
    t = [k * 0.01 for k in range(200)] + [2.0 + k * 0.01 for k in range(200, 300)]  # a 2.01 s hole
    t[10], t[11] = t[11], t[10]
    t.insert(40, t[40])
    rows = [f"{x:.2f},0.1,0.2,9.8" for x in t]
    p = _csv(tmp_path / "messy.csv", "t,ax,ay,az", rows)
    code, out, err = run_clips("info", p)
    assert code == 0, err
    assert "accelerometer: 1 out-of-order timestamp(s) (sorted) and 1 duplicate timestamp(s)" in err
    assert "accelerometer: 1 gap(s) longer than 0.5 s, longest 2.01 s" in err
    assert re.search(r"^gaps\s+1 longer than 0\.5 s$", out, re.M), out


def test_corpus_has_at_least_twelve_kinds():
    assert len(set(KINDS)) >= 12
