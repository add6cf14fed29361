"""Every shared real sample loads and `clips info` describes it (skips when ../shared/data is absent)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from pdr.formats import detect_format, load_recording
from pdr.formats.oxford import hardware_step_times
from pdr.recording import ACCELEROMETER, GYROSCOPE, LINEAR_ACCELERATION, MAGNETOMETER, PRESSURE, ROTATION_VECTOR

from conftest import shared_path


def _info(run_clips, path) -> dict:
    code, out, err = run_clips("info", path, "--json")
    assert code == 0, err
    assert "Traceback" not in err
    return json.loads(out)


FORMAT_SAMPLES = [
    ("androsensor/walking1_head400.csv", "androsensor", {ACCELEROMETER, GYROSCOPE, MAGNETOMETER, PRESSURE}),
    ("getsensordata_ipin2023/IPIN2023_T3_TrainingTrial01_repetition01_head1000.txt", "getsensordata",
     {ACCELEROMETER, GYROSCOPE, MAGNETOMETER, PRESSURE, ROTATION_VECTOR}),
    ("getsensordata_ipin2023/IPIN2023_T3_TrainingTrial01_repetition01_lines16600-16640_POSI.txt", "getsensordata",
     {ACCELEROMETER, GYROSCOPE}),
    ("indoor_location_competition_20/site1_B1_5dda14ab9191710006b57218_head400_tail5.txt", "ilc",
     {ACCELEROMETER, GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR}),
    ("phyphox/android_SM-A366B_v1.2.0_multi", "phyphox", {LINEAR_ACCELERATION}),
    ("phyphox/android_SM-A366B_v1.2.0_multi/Linear Acceleration.csv", "phyphox", {LINEAR_ACCELERATION}),
    ("phyphox/ios_iPhone13-4_v1.1.13_acceleration_without_g", "phyphox", {LINEAR_ACCELERATION}),
    ("phyphox/ios_iPhone14-2_v1.1.16_simple", "phyphox", {LINEAR_ACCELERATION}),
    ("physics_toolbox/multirecord_gforce_linacc_gyro_head300.csv", "physics_toolbox",
     {ACCELEROMETER, LINEAR_ACCELERATION, GYROSCOPE}),
    ("sensor_logger/android_SM-S926U1_v1.28", "sensor_logger", {ACCELEROMETER, LINEAR_ACCELERATION, ROTATION_VECTOR}),
    ("sensor_logger/ios_iPhone13_v1.11", "sensor_logger", {GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR, PRESSURE}),
]


@pytest.mark.parametrize("rel,fmt,sensors", FORMAT_SAMPLES, ids=[s[0].split("/")[0] + ":" + s[0].split("/")[-1][:24] for s in FORMAT_SAMPLES])
def test_format_samples_load_and_info(run_clips, rel, fmt, sensors):
    p = shared_path("formats", rel)
    assert detect_format(p) == fmt
    d = _info(run_clips, p)
    assert d["format"] == fmt
    assert sensors <= set(d["sensors"])
    for s in d["sensors"].values():
        assert s["samples"] > 0


def test_format_sample_values_are_si():
    ptss = load_recording(shared_path("formats", "physics_toolbox", "multirecord_gforce_linacc_gyro_head300.csv"))
    g = np.linalg.norm(ptss.sensors[ACCELEROMETER].values, axis=1)
    assert 6.0 < np.median(g) < 13.0  # g-force converted to m/s²
    posi = load_recording(shared_path("formats", "getsensordata_ipin2023",
                                      "IPIN2023_T3_TrainingTrial01_repetition01_lines16600-16640_POSI.txt"))
    assert posi.truth.kinds == ("waypoints",)
    np.testing.assert_allclose(posi.truth.waypoints_xy_m, [[0.0, 0.0]])
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        load_recording(shared_path("formats", "sensor_logger", "ios_iPhone13_v1.11"))
    assert any("do not overlap in time" in str(x.message) for x in w)  # files of two sessions


def test_sensorlogger_eth_full_export(run_clips):
    p = shared_path("sensorlogger-eth", "data", "2023-03-17_15-50-47")
    d = _info(run_clips, p)
    assert d["format"] == "sensor_logger"
    assert 690 < d["duration_s"] < 710  # 11.7 minutes
    acc = d["sensors"][ACCELEROMETER]
    assert acc["samples"] == 34667 and 48 < acc["mean_rate_hz"] < 51
    assert LINEAR_ACCELERATION in d["sensors"] and PRESSURE in d["sensors"]
    assert d["meta"]["location_samples"] == "1091"
    rec = load_recording(p)
    g = np.median(np.linalg.norm(rec.sensors[ACCELEROMETER].values, axis=1))
    lin = np.median(np.linalg.norm(rec.sensors[LINEAR_ACCELERATION].values, axis=1))
    assert 9.0 < g < 10.6 and lin < 3.0  # TotalAcceleration has gravity, Accelerometer does not


def test_all_ilc_paths_load_with_waypoints(run_clips):
    folder = shared_path("ilc20", "data", "site2", "F4", "path_data_files")
    files = sorted(folder.glob("*.txt"))
    assert len(files) == 26
    total_wp, total_s = 0, 0.0
    for f in files:
        d = _info(run_clips, f)
        assert d["format"] == "ilc"
        assert {ACCELEROMETER, GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR} <= set(d["sensors"])
        assert 45 < d["sensors"][ACCELEROMETER]["mean_rate_hz"] < 55
        total_wp += d["truth"]["waypoints"]
        total_s += d["duration_s"]
    assert total_wp == 193
    assert 900 < total_s < 940  # README: 920 s


def test_all_oxford_recordings_match_stats(run_clips):
    base = shared_path("oxford-steps")
    stats = {}
    for ln in (base / "optimisation" / "stats.csv").read_text().splitlines()[1:]:
        f = [x.strip() for x in ln.split(",")]
        stats[f[0]] = int(f[6])
    folders = sorted(p for p in (base / "optimisation" / "data").iterdir() if p.is_dir())
    assert len(folders) == 15
    for folder in folders:
        d = _info(run_clips, folder)
        assert d["format"] == "oxford"
        assert d["truth"]["steps"] == stats[folder.name]
        rec = load_recording(folder)
        assert len(rec.truth.step_times_s) == stats[folder.name]  # foot switches agree with the totals
    vals = sorted((base / "validation").glob("*.csv"))
    assert len(vals) == 12
    for f in vals:
        d = _info(run_clips, f)
        assert d["format"] == "oxford"
        assert 300 < d["truth"]["steps"] < 400
        assert 98 < d["sensors"][ACCELEROMETER]["mean_rate_hz"] < 104
        rec = load_recording(f)
        hw = hardware_step_times(rec)
        if f.name.startswith("user2"):
            assert hw is not None and abs(len(hw) - rec.truth.step_count) <= 0.05 * rec.truth.step_count
        else:
            assert hw is None


def test_sensor_logger_ios_gravity_points_up_after_loading():
    """iOS Sensor Logger negates accelerations (Core Motion convention); the loader restores +z up."""
    import numpy as np

    from pdr.formats import load_recording
    from pdr.recording import GRAVITY

    folder = shared_path("formats", "sensor_logger", "ios_iPhone13_v1.11")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = load_recording(folder)
    g = rec.sensors[GRAVITY].values
    assert np.median(g[:, 2]) > 8.0  # the phone lay roughly flat, face up: +9.5 m/s² on z
