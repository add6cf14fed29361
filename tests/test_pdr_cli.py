"""`clips pdr` and `clips calibrate` end to end (synthetic CSV recordings; one real ILC file)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import shared_path
from pdr.synth import synthesize_walk

SQUARE = [(0, 0), (0, 20), (15, 20), (15, 0)]


def write_csv(path, walk):
    rec = walk.recording
    acc, gyr, mag = rec.sensors["accelerometer"], rec.sensors["gyroscope"], rec.sensors["magnetometer"]
    t = acc.t_s
    cols = [t]
    for s in (acc, gyr, mag):
        cols += [np.interp(t, s.t_s, s.values[:, k]) for k in range(3)]
    data = np.column_stack(cols)
    header = "time_s,acc_x,acc_y,acc_z,gyro_x,gyro_y,gyro_z,mag_x,mag_y,mag_z"
    np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.6f")
    return path


@pytest.fixture(scope="module")
def square_csv(tmp_path_factory):
    w = synthesize_walk(SQUARE, 1.3, seed=11, t0_s=1000.0)
    return write_csv(tmp_path_factory.mktemp("rec") / "square.csv", w), w


def test_pdr_json_summary(run_clips, square_csv):
    path, w = square_csv
    code, out, err = run_clips("pdr", path, "--height-m", "1.80", "--sex", "m", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert set(d) == {"format", "duration_s", "steps", "distance_m", "turns", "cadence_hz"}
    assert d["format"] == "csv"
    assert abs(d["steps"] - w.step_count) <= 1
    assert d["turns"] == 2
    assert d["distance_m"] == pytest.approx(d["steps"] * 0.737 * 1.80 / (5.83 * 0.3048), rel=1e-3)


def test_pdr_writes_outputs(run_clips, square_csv, tmp_path):
    path, w = square_csv
    out = tmp_path / "out"
    code, text, err = run_clips("pdr", path, "--out", out)
    assert code == 0, err
    assert "steps" in text and "turns" in text
    for name in ("steps.csv", "trajectory.csv", "turns.csv", "trajectory.png", "run.json"):
        assert (out / name).is_file()
    steps = np.genfromtxt(out / "steps.csv", delimiter=",", names=True)
    assert steps.dtype.names == ("t", "stride_m", "speed_mps", "bridged")
    traj = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    assert traj.dtype.names == ("t", "x_m", "y_m", "heading_deg")
    assert traj["x_m"][0] == 0 and traj["y_m"][0] == 0 and abs(traj["t"][0] - 1000.0) < 0.1
    assert len(traj) == len(steps) + 1
    # the square: north, east, south -> ends near (15, 0) scaled by the stride
    assert traj["x_m"][-1] > 10 and abs(traj["y_m"][-1]) < 3
    turns = np.genfromtxt(out / "turns.csv", delimiter=",", names=True)
    np.testing.assert_allclose(turns["delta_deg"], [90, 90], atol=5)
    assert (out / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    run = json.loads((out / "run.json").read_text())
    assert run["command"] == "pdr" and "clips_version" in run and run["summary"]["turns"] == 2


def test_calibrate_then_pdr_with_profile(run_clips, square_csv, tmp_path):
    path, w = square_csv
    prof = tmp_path / "me.json"
    code, out, err = run_clips("calibrate", path, "--distance-m", f"{w.distance_m}", "--out", prof, "--name", "me")
    assert code == 0, err
    p = json.loads(prof.read_text())
    assert p["format"] == "clips-stride-profile" and p["name"] == "me" and len(p["rows"]) == 1
    code, out, err = run_clips("calibrate", path, "--distance-m", "55", "--out", prof)
    assert code == 2 and "already exists; pass --force" in err
    assert json.loads(prof.read_text()) == p  # untouched
    code, out, err = run_clips("pdr", path, "--profile", prof, "--json")
    assert code == 0, err
    assert json.loads(out)["distance_m"] == pytest.approx(w.distance_m, rel=0.01)


def test_bad_inputs_are_one_error_line(run_clips, tmp_path):
    code, out, err = run_clips("pdr", tmp_path / "missing.csv")
    assert code == 2 and err.startswith("error: ") and "Traceback" not in err
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    good = tmp_path / "x.csv"
    write_csv(good, synthesize_walk([(0, 0), (0, 12)], 1.3, seed=1))
    code, out, err = run_clips("pdr", good, "--profile", bad)
    assert code == 2 and "bad.json:1" in err and "invalid JSON" in err
    code, out, err = run_clips("calibrate", good, "--out", tmp_path / "p.json")
    assert code == 2 and "no waypoint ground truth" in err and "--distance-m" in err
    code, out, err = run_clips("pdr", good, "--height-m", "7")
    assert code == 2 and "--height-m 7.0 is outside the allowed range [0.5, 2.5] m" in err


def test_pdr_and_calibrate_on_real_ilc(run_clips, tmp_path):
    p = shared_path("ilc20", "data", "site2", "F4", "path_data_files", "5dd3a32544333f00067aa5ab.txt")
    code, out, err = run_clips("pdr", p, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["format"] == "ilc" and 80 <= d["steps"] <= 120 and d["turns"] >= 2
    code, out, err = run_clips("calibrate", p, "--out", tmp_path / "ilc.json")
    assert code == 0, err
    rows = json.loads((tmp_path / "ilc.json").read_text())["rows"]
    assert all(0.5 < r["stride_m"] < 0.95 for r in rows)
