"""Real exports a loader audit found mis-read or refused (eighteenth session): each test builds the
export from a synthetic walk with the project's writers, and each one failed on the previous code."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from pdr.formats import load_recording
from pdr.formats import writers as W
from pdr.pipeline import run_pdr
from pdr.recording import ACCELEROMETER, GYROSCOPE, LINEAR_ACCELERATION, MAGNETOMETER, ROTATION_VECTOR
from pdr.synth import synthesize_walk

ROUTE = [(0, 0), (0, 30), (25, 30), (25, 5)]


@pytest.fixture(scope="module")
def walk():
    return synthesize_walk(ROUTE, 1.3, seed=11, fs_hz=50.0)


def quiet(fn, *a, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*a, **kw)


def clips(*args):
    return subprocess.run([sys.executable, "-m", "clips_fusion", *map(str, args)], capture_output=True, text=True)


def sl_folder(walk, tmp: Path, name: str, drop=(), **kw) -> Path:
    folder = W.write_sensor_logger(walk.recording, tmp / name, **kw)
    for f in drop:
        (folder / f).unlink()
    return folder


def test_physics_toolbox_linear_accelerometer_export_is_not_read_as_g(walk, tmp_path):
    lin = W.gravity_of(walk.recording)
    acc = walk.recording.sensors[ACCELEROMETER]
    g = np.column_stack([np.interp(acc.t_s, lin.t_s, lin.values[:, k]) for k in range(3)])
    v = acc.values - g  # m/s² without gravity; |a| near 1 m/s² while walking
    t = acc.t_s - acc.t_s[0]
    rows = "\n".join(f"{a:.4f},{x:.5f},{y:.5f},{z:.5f},{np.linalg.norm([x, y, z]):.5f}," for a, (x, y, z) in zip(t, v))
    p = tmp_path / "linear.csv"
    p.write_text("time,ax,ay,az,aT,\n" + rows + "\n")
    rec = quiet(load_recording, p)
    assert rec.format == "physics_toolbox" and rec.has(LINEAR_ACCELERATION)
    res = quiet(run_pdr, rec)
    assert abs(res.steps.count - walk.step_count) <= 2  # before: read as g, x 9.81, 17 % of the steps lost
    generic = tmp_path / "linear_generic.csv"  # the same samples under generic column names: not taken as g either
    generic.write_text("t,acc_x,acc_y,acc_z\n" + "\n".join(f"{a:.4f},{x:.5f},{y:.5f},{z:.5f}" for a, (x, y, z) in zip(t, v)) + "\n")
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        load_recording(generic)
    assert not [m for m in seen if "looks like g" in str(m.message)]


def test_gravity_level_reads_gravity_not_the_magnitude():
    from pdr.formats.generic_csv import gravity_level

    t = np.arange(0, 20, 0.02)
    swing = 1.2 * np.column_stack([np.sin(2 * np.pi * 1.8 * t), np.cos(2 * np.pi * 1.8 * t), np.zeros(t.size)])
    assert gravity_level(t, swing) < 0.2  # linear acceleration, |a| = 1.2
    assert gravity_level(t, swing / 9.81 + [0, 0, 1.0]) == pytest.approx(1.0, abs=0.05)  # in g


def test_heading_sensors_that_failed_to_start_are_left_out_with_a_warning(walk, tmp_path):
    full = sl_folder(walk, tmp_path, "full")
    for f in ("Gyroscope.csv", "Magnetometer.csv", "Orientation.csv"):
        lines = (full / f).read_text().splitlines()
        (full / f).write_text("\n".join(lines[:3]) + "\n")  # header + 2 rows
    with pytest.warns(UserWarning, match=r"the gyroscope holds only 2 sample\(s\)"):
        res = run_pdr(load_recording(full))
    assert abs(res.steps.count - walk.step_count) <= 2 and res.heading is None  # before: an error


def test_heading_sensors_that_stop_early_are_said(walk, tmp_path):
    folder = sl_folder(walk, tmp_path, "stops")
    for f in ("Gyroscope.csv", "Magnetometer.csv", "Orientation.csv"):
        lines = (folder / f).read_text().splitlines()
        (folder / f).write_text("\n".join(lines[: len(lines) // 3]) + "\n")
    with pytest.warns(UserWarning, match=r"the heading sensors \(.*\) cover only .* 3\d % of the walk"):
        run_pdr(load_recording(folder))
    # one sensor stopping early while the others go on: it is left out, the heading is the others'
    folder = sl_folder(walk, tmp_path, "mag_stops")
    lines = (folder / "Magnetometer.csv").read_text().splitlines()
    (folder / "Magnetometer.csv").write_text("\n".join(lines[: len(lines) // 4]) + "\n")
    with pytest.warns(UserWarning, match=r"the magnetometer covers only 2\d % of the walk"):
        res = run_pdr(load_recording(folder))
    assert res.heading.t_s[-1] > res.steps.t_s[-1] - 1.0  # the heading covers the walk


def test_sensor_logger_without_gravity_gives_the_steps_and_says_why_no_heading(walk, tmp_path):
    folder = sl_folder(walk, tmp_path, "lin", drop=("TotalAcceleration.csv", "Gravity.csv", "Orientation.csv"))
    rec = quiet(load_recording, folder)
    assert rec.has(LINEAR_ACCELERATION) and rec.has(GYROSCOPE) and not rec.has(ACCELEROMETER)
    with pytest.warns(UserWarning, match=r"only linear acceleration, no gravity: .* record the total acceleration"):
        res = run_pdr(rec)  # before: "no accelerometer: gravity ... is unknown", exit 2
    assert res.heading is None and abs(res.steps.count - walk.step_count) <= 3


def test_sensor_logger_saved_by_a_european_spreadsheet_is_recognised(walk, tmp_path):
    folder = sl_folder(walk, tmp_path, "semi")
    for f in folder.glob("*.csv"):
        text = f.read_text()
        f.write_text("\n".join(ln.replace(",", ";").replace(".", ",") for ln in text.splitlines()) + "\n")
    rec = quiet(load_recording, folder)
    assert rec.format == "sensor_logger" and rec.has(GYROSCOPE)
    ref = quiet(load_recording, sl_folder(walk, tmp_path, "plain"))
    assert quiet(run_pdr, rec).steps.count == quiet(run_pdr, ref).steps.count


def test_sensor_logger_time_rounded_by_a_spreadsheet_uses_seconds_elapsed(tmp_path):
    walk = synthesize_walk(ROUTE, 1.3, seed=11, fs_hz=50.0, t0_s=1.765e9)  # unix nanoseconds in the export
    folder = sl_folder(walk, tmp_path, "rounded")
    for f in folder.glob("*.csv"):
        lines = f.read_text().splitlines()
        if f.name == "Metadata.csv" or len(lines) < 2:
            continue
        out = [lines[0]]
        for ln in lines[1:]:
            first, rest = ln.split(",", 1)
            out.append(f"{float(first):.5E}," + rest)  # 1.76500E+18: six significant digits
        f.write_text("\n".join(out) + "\n")
    with pytest.warns(UserWarning, match=r"time column of .* holds rounded values .* seconds_elapsed"):
        rec = load_recording(folder)
    res = quiet(run_pdr, rec)
    assert abs(res.steps.count - walk.step_count) <= 2  # before: "spans only 0.00 s"


def test_ios_export_without_metadata_gets_its_acceleration_sign_from_the_orientation(walk, tmp_path):
    android = quiet(run_pdr, quiet(load_recording, sl_folder(walk, tmp_path, "android")))
    folder = sl_folder(walk, tmp_path, "ios", platform="ios", drop=("Metadata.csv",))
    with pytest.warns(UserWarning, match=r"no platform in the export .* as iOS writes it"):
        rec = load_recording(folder)
    res = quiet(run_pdr, rec)
    end = np.hypot(res.track.x_m[-1] - android.track.x_m[-1], res.track.y_m[-1] - android.track.y_m[-1])
    assert end < 2.0  # before: read with the sign flipped, tens of metres off


def test_androsensor_with_a_tab_separator_line(walk, tmp_path):
    p = W.write_androsensor(walk.recording, tmp_path / "andro.csv")
    text = p.read_text()
    first, rest = text.split("\n", 1)
    assert first.strip().lower().startswith("sep=")
    sep = first.strip()[4:5]
    p.write_text("sep=\t\n" + rest.replace(sep, "\t"))
    rec = quiet(load_recording, p)
    assert rec.format == "androsensor" and rec.has(ACCELEROMETER)  # before: "the time column holds no numbers"


def test_phyphox_headers_in_another_language_get_useful_advice(walk, tmp_path):
    folder = W.write_phyphox(walk.recording, tmp_path / "ph", layout="raw_data")
    raw = folder / "Raw Data.csv"
    lines = raw.read_text().splitlines()
    raw.write_text('"Zeit (s)","Beschleunigung x (m/s^2)","Beschleunigung y (m/s^2)","Beschleunigung z (m/s^2)",'
                   '"Absolute Beschleunigung (m/s^2)"\n' + "\n".join(lines[1:]) + "\n")
    out = clips("info", folder)
    assert out.returncode == 2 and "seem named in another language" in out.stderr and "Traceback" not in out.stderr


def test_a_forced_heading_source_without_its_sensor_is_refused_naming_what_is_there(walk, tmp_path):
    acc_only = sl_folder(walk, tmp_path, "acc", drop=("Gyroscope.csv", "Magnetometer.csv", "Orientation.csv"))
    out = clips("pdr", acc_only, "--heading", "compass", "--json")
    assert out.returncode == 2 and "heading source 'compass' needs a magnetometer" in out.stderr
    assert "this recording has accelerometer" in out.stderr and "auto" in out.stderr
    out = clips("pdr", acc_only, "--json")  # auto: north, with the warning, as before
    assert out.returncode == 0 and json.loads(out.stdout)["steps"] > 0


def test_calibrate_refuses_an_empty_profile_name(tmp_path):
    w = synthesize_walk([(0, 0), (0, 40)], 1.3, seed=2)
    rec = W.write_ilc(w.recording, tmp_path / "walk.txt")
    out = clips("calibrate", rec, "--distance-m", "40", "--out", tmp_path / "p.json", "--name", "  ")
    assert out.returncode == 2 and "--name" in out.stderr and not (tmp_path / "p.json").exists()
