"""Unit tests of the recording loaders on small files the tests write themselves."""

from __future__ import annotations

import warnings
import zipfile

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pdr.errors import ClipsWarning, DataError, FormatError, InputNotFoundError
from pdr.formats import FORMAT_NAMES, detect_format, load_recording
from pdr.formats import _common as C
from pdr.formats.generic_csv import normalise_columns, parse_columns_arg, parse_units_arg
from pdr.formats.oxford import foot_switch_steps, foot_switch_steps_reference, hardware_step_times
from pdr.formats.androsensor import fresh_rows, fresh_rows_reference
from pdr.formats.physics_toolbox import held_changes, held_changes_reference
from pdr.quality import check_step_detectable
from pdr.recording import (
    ACCELEROMETER,
    GRAVITY,
    GYROSCOPE,
    LINEAR_ACCELERATION,
    MAGNETOMETER,
    PRESSURE,
    ROTATION_VECTOR,
)

G = 9.80665


def _walk(n=500, fs=50.0, t0=0.0):
    t = t0 + np.arange(n) / fs
    a = np.column_stack([0.3 * np.sin(2 * np.pi * 2 * t), 0.2 * np.cos(t), 9.81 + np.sin(2 * np.pi * 2 * t)])
    return t, a


def _quiet_load(*args, **kw):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        rec = load_recording(*args, **kw)
    return rec, [str(x.message) for x in w if issubclass(x.category, ClipsWarning)]


# --------------------------------------------------------------------------- ILC


def write_ilc(path, n=200, waypoints=True, extra=""):
    t_ms = 1574149352216 + np.arange(n) * 20
    lines = ["#\tstartTime:1574149352216", "#\tSiteID:abc\tSiteName:test\tFloorId:f\tFloorName:F4"]
    if waypoints:
        lines.append(f"{t_ms[0]}\tTYPE_WAYPOINT\t10.5\t20.25")
    for k, t in enumerate(t_ms):
        lines.append(f"{t}\tTYPE_ACCELEROMETER\t0.1\t0.2\t{9.8 + 0.01 * k:.4f}\t3")
        lines.append(f"{t}\tTYPE_GYROSCOPE\t0.01\t-0.02\t0.03\t3")
        lines.append(f"{t}\tTYPE_MAGNETIC_FIELD\t20.0\t-5.0\t-40.0\t3")
        lines.append(f"{t}\tTYPE_ROTATION_VECTOR\t0.0\t0.0\t0.6\t3")
        lines.append(f"{t}\tTYPE_BLUE\tfoo\t00:11:22\t-70")
        if k % 50 == 0:
            lines.append(f"{t}\tTYPE_WIFI\tmy ssid\t0e:74:9c:a7:b2:e4\t-43\t5805\t{t}")
            lines.append(f"{t}\tTYPE_DIST1\t15.4\t0.2\t-1.3")
    if waypoints:
        lines.append(f"{t_ms[-1]}\tTYPE_WAYPOINT\t13.5\t24.25")
    lines.append(f"#\tendTime:{t_ms[-1]}")
    path.write_text("\n".join(lines) + "\n" + extra)
    return t_ms


def test_ilc_loads_sensors_waypoints_and_skips_unknown_types(tmp_path):
    f = tmp_path / "walk.txt"
    t_ms = write_ilc(f)
    assert detect_format(f) == "ilc"
    rec, w = _quiet_load(f)
    assert w == []
    assert rec.format == "ilc"
    assert set(rec.sensors) == {ACCELEROMETER, GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR}
    acc = rec.sensors[ACCELEROMETER]
    assert len(acc) == 200
    np.testing.assert_allclose(acc.t_s, t_ms / 1000.0)
    np.testing.assert_allclose(acc.values[5], [0.1, 0.2, 9.85])
    q = rec.sensors[ROTATION_VECTOR].values
    np.testing.assert_allclose(q[0], [0, 0, 0.6, 0.8])  # w implicit = sqrt(1 - 0.36)
    np.testing.assert_allclose(rec.truth.waypoints_xy_m, [[10.5, 20.25], [13.5, 24.25]])
    assert rec.truth.kinds == ("waypoints",)
    assert rec.meta["wifi_records"] == "4"


def test_ilc_without_waypoints_loads(tmp_path):
    f = tmp_path / "walk.txt"
    write_ilc(f, waypoints=False)
    rec, _ = _quiet_load(f)
    assert rec.truth.kinds == ()
    assert len(rec.sensors[ACCELEROMETER]) == 200


def test_ilc_rotation_vector_with_explicit_w(tmp_path):
    f = tmp_path / "walk.txt"
    lines = [f"{1000000000000 + 20 * k}\tTYPE_ROTATION_VECTOR\t0.0\t0.0\t0.6\t0.8\t3" for k in range(20)]
    lines += [f"{1000000000000 + 20 * k}\tTYPE_ACCELEROMETER\t0\t0\t9.8\t3" for k in range(20)]
    f.write_text("\n".join(lines) + "\n")
    rec, _ = _quiet_load(f)
    np.testing.assert_allclose(rec.sensors[ROTATION_VECTOR].values[0], [0, 0, 0.6, 0.8])


# --------------------------------------------------------------------------- Sensor Logger


def write_sensor_logger(folder, n=300, fs=100.0):
    folder.mkdir(parents=True, exist_ok=True)
    t, a = _walk(n, fs)
    ns = (1707663721334068000 + np.round(t * 1e9)).astype(np.int64)

    def w(name, header, cols):
        rows = [header] + [
            ",".join([str(ns[i]), f"{t[i]:.6f}"] + [f"{c[i]:.6f}" for c in cols]) for i in range(n)
        ]
        (folder / name).write_text("\n".join(rows) + "\n")

    w("TotalAcceleration.csv", "time,seconds_elapsed,z,y,x", [a[:, 2], a[:, 1], a[:, 0]])
    w("Accelerometer.csv", "time,seconds_elapsed,z,y,x", [a[:, 2] - 9.81, a[:, 1], a[:, 0]])
    w("Gravity.csv", "time,seconds_elapsed,z,y,x", [np.full(n, 9.81), np.zeros(n), np.zeros(n)])
    w("Gyroscope.csv", "time,seconds_elapsed,z,y,x", [np.full(n, 0.3), np.full(n, 0.2), np.full(n, 0.1)])
    w("Magnetometer.csv", "time,seconds_elapsed,z,y,x", [np.full(n, -40.0), np.full(n, 5.0), np.full(n, 20.0)])
    # iOS column order
    w("Orientation.csv", "time,seconds_elapsed,yaw,qx,qz,roll,qw,qy,pitch",
      [np.zeros(n), np.full(n, 0.1), np.full(n, 0.3), np.zeros(n), np.full(n, np.sqrt(1 - 0.14)), np.full(n, 0.2), np.zeros(n)])
    w("Barometer.csv", "time,seconds_elapsed,relativeAltitude,pressure", [np.zeros(n), np.full(n, 988.8)])
    (folder / "Metadata.csv").write_text(
        "version,device name,recording time,platform,appVersion\n3,Pixel 7,2024-01-01_10-00-00,android,1.28\n"
    )
    (folder / "Annotation.csv").write_text("")
    return t, a, ns


def test_sensor_logger_folder_zyx_by_name(tmp_path):
    d = tmp_path / "export"
    t, a, ns = write_sensor_logger(d)
    assert detect_format(d) == "sensor_logger"
    rec, w = _quiet_load(d)
    assert w == []
    acc = rec.sensors[ACCELEROMETER]
    np.testing.assert_allclose(acc.values, a, atol=1e-6)  # x, y, z although the file is z, y, x
    np.testing.assert_allclose(acc.t_s, ns / 1e9)
    np.testing.assert_allclose(rec.sensors[LINEAR_ACCELERATION].values[:, 2], a[:, 2] - 9.81, atol=1e-6)
    np.testing.assert_allclose(rec.sensors[GYROSCOPE].values[0], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(rec.sensors[MAGNETOMETER].values[0], [20, 5, -40])
    q = rec.sensors[ROTATION_VECTOR].values[0]
    np.testing.assert_allclose(q, [0.1, 0.2, 0.3, np.sqrt(1 - 0.14)], atol=1e-6)
    np.testing.assert_allclose(rec.sensors[PRESSURE].values[:, 0], 988.8)
    assert rec.has(GRAVITY)
    assert rec.meta["device"] == "Pixel 7"


def test_sensor_logger_zip_with_top_folder(tmp_path):
    d = tmp_path / "export"
    write_sensor_logger(d)
    z = tmp_path / "export.zip"
    with zipfile.ZipFile(z, "w") as zf:
        for f in d.iterdir():
            zf.write(f, f"2024-01-01_10-00-00/{f.name}")
    assert detect_format(z) == "sensor_logger"
    rec, _ = _quiet_load(z)
    assert len(rec.sensors[ACCELEROMETER]) == 300


def test_sensor_logger_single_csv(tmp_path):
    d = tmp_path / "export"
    _, a, _ = write_sensor_logger(d)
    rec, _ = _quiet_load(d / "TotalAcceleration.csv")
    assert rec.format == "sensor_logger"
    assert list(rec.sensors) == [ACCELEROMETER]


# --------------------------------------------------------------------------- phyphox


def test_phyphox_raw_data_with_pause_on_one_clock(tmp_path):
    d = tmp_path / "phy"
    (d / "meta").mkdir(parents=True)
    te = np.arange(0, 20, 0.01)  # experiment time, paused at 10 s for 30 s
    rows = ['"Time (s)","Acceleration x (m/s^2)","Acceleration y (m/s^2)","Acceleration z (m/s^2)","Absolute acceleration (m/s^2)"']
    rows += [f"{x:.9E},1.0E-1,2.0E-1,9.8E0,9.8E0" for x in te]
    (d / "Raw Data.csv").write_text("\n".join(rows) + "\n")
    (d / "meta" / "time.csv").write_text(
        '"event","experiment time","system time","system time text"\n'
        '"START",0.0E0,1700000000.0,"x"\n"PAUSE",1.0E1,1700000010.0,"x"\n'
        '"START",1.0E1,1700000040.0,"x"\n"PAUSE",2.0E1,1700000050.0,"x"\n'
    )
    assert detect_format(d) == "phyphox"
    rec, w = _quiet_load(d)
    acc = rec.sensors[ACCELEROMETER]
    assert len(acc) == 2000
    assert acc.t_s[0] == pytest.approx(1700000000.0)
    assert acc.t_s[-1] == pytest.approx(1700000040.0 + 9.99)
    gaps = acc.gaps(0.5)
    assert len(gaps) == 1 and gaps[0][1] - gaps[0][0] == pytest.approx(30.01, abs=1e-6)
    assert any("paused 1 time" in m for m in w)
    assert rec.meta["pauses_s"] == "1700000010.000-1700000040.000"


def test_phyphox_simple_export_semicolon_decimal_comma(tmp_path):
    d = tmp_path / "phy"
    d.mkdir()
    rows = ['"Time (s)";"X (m/s^2)";"Y (m/s^2)";"Z (m/s^2)"']
    rows += [f"{k / 100:.3f};0.5;-0.25;1.5".replace(".", ",") for k in range(300)]
    (d / "Linear Accelerometer.csv").write_text("\n".join(rows) + "\n")
    rec, _ = _quiet_load(d)
    lin = rec.sensors[LINEAR_ACCELERATION]
    np.testing.assert_allclose(lin.values[3], [0.5, -0.25, 1.5])
    assert lin.t_s[-1] == pytest.approx(2.99)
    assert rec.meta["clock"] == "experiment time"


def test_phyphox_per_sensor_files(tmp_path):
    d = tmp_path / "phy"
    d.mkdir()
    t = np.arange(200) / 100

    def w(name, header, val):
        (d / name).write_text(header + "\n" + "\n".join(f"{x:.4f},{val}" for x in t) + "\n")

    w("Gyroscope.csv", '"Time (s)","Gyroscope x (rad/s)","Gyroscope y (rad/s)","Gyroscope z (rad/s)"', "0.1,0.2,0.3")
    w("Magnetometer.csv", '"Time (s)","Magnetic field x (µT)","Magnetic field y (µT)","Magnetic field z (µT)"', "1,2,3")
    w("Pressure.csv", '"Time (s)","Pressure (hPa)"', "1000.5")
    w("Accelerometer.csv", '"Time (s)","Acceleration x (m/s^2)","Acceleration y (m/s^2)","Acceleration z (m/s^2)"', "0,0,9.8")
    rec, _ = _quiet_load(d)
    assert set(rec.sensors) == {ACCELEROMETER, GYROSCOPE, MAGNETOMETER, PRESSURE}
    np.testing.assert_allclose(rec.sensors[PRESSURE].values[0], [1000.5])


# --------------------------------------------------------------------------- Physics Toolbox


def test_physics_toolbox_g_units_trailing_comma_and_held_values(tmp_path):
    f = tmp_path / "ptss.csv"
    rows = ["", "time,gFx,gFy,gFz,ax,ay,az,wx,wy,wz,"]
    for k in range(120):
        g = k // 2  # each g-force value held for two rows
        rows.append(f"{k * 0.02:.6f},0.0{g % 10},0.5,{0.9 + 0.001 * g:.4f},0.0000,0.0000,0.0000,{0.001 * k:.4f},0.1,0.2,")
    f.write_text("\n".join(rows) + "\n")
    assert detect_format(f) == "physics_toolbox"
    rec, _ = _quiet_load(f)
    acc = rec.sensors[ACCELEROMETER]
    assert len(acc) == 60  # held repeats dropped
    np.testing.assert_allclose(acc.values[0], np.array([0.0, 0.5, 0.9]) * G)
    assert LINEAR_ACCELERATION not in rec.sensors  # never left zero: the sensor was off
    gyro = rec.sensors[GYROSCOPE]
    assert len(gyro) == 120


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.sampled_from([0.0, 1.0, 2.5]), min_size=3, max_size=3), min_size=0, max_size=30))
def test_held_changes_matches_reference(rows):
    v = np.array(rows, dtype=float).reshape(-1, 3)
    np.testing.assert_array_equal(held_changes(v), held_changes_reference(v))


def _pt_rows(n, amp, t0=0.0):
    return [f"{t0 + k * 0.01:.3f},{amp * np.sin(k / 5):.4f},{0.1 + 0.001 * np.cos(k / 3):.4f},0.98," for k in range(n)]


def test_physics_toolbox_two_recordings_in_one_file_reads_the_longest(tmp_path):
    f = tmp_path / "two.csv"
    head = "time,gFx,gFy,gFz,"
    f.write_text("\n".join([head, *_pt_rows(300, 0.1), head, *_pt_rows(700, 0.2)]) + "\n")
    rec, caught = _quiet_load(f)
    acc = rec.sensors[ACCELEROMETER]
    assert acc.t_s[0] == pytest.approx(0.0) and acc.t_s[-1] == pytest.approx(6.99)
    assert np.abs(acc.values[:, 0]).max() > 0.15 * 9.8  # the second (longer) recording's signal
    assert any("holds 2 recordings; reading recording 2 of 2" in w for w in caught)


def test_one_bad_timestamp_is_not_a_second_recording():
    t = np.arange(100) * 0.01 + 50.0
    t[40] = 3.0  # one corrupt row
    assert C.clock_restarts(t) == [(0, 100)]
    t2 = np.r_[np.arange(30) * 0.1 + 10.0, np.arange(30) * 0.1]
    assert C.clock_restarts(t2) == [(0, 30), (30, 60)]


# --------------------------------------------------------------------------- AndroSensor


def test_androsensor_sep_line_and_units(tmp_path):
    f = tmp_path / "andro.csv"
    header = (
        "ACCELEROMETER X (m/s²);ACCELEROMETER Y (m/s²);ACCELEROMETER Z (m/s²);GYROSCOPE X (rad/s);"
        "GYROSCOPE Y (rad/s);GYROSCOPE Z (rad/s);MAGNETIC FIELD X (μT);MAGNETIC FIELD Y (μT);MAGNETIC FIELD Z (μT);"
        "ATMOSPHERIC PRESSURE (hPa);LIGHT (lux);Time since start in ms ;YYYY-MO-DD HH-MI-SS_SSS"
    )
    rows = ["sep=;", header]
    for k in range(40):
        rows.append(f"0,5;1,5;9,75;0,1;0,2;0,3;20;5;-40;990,5;300;{16 + 500 * k};2022-10-02 18:09:00:359")
    f.write_text("\n".join(rows) + "\n", encoding="utf-8")
    assert detect_format(f) == "androsensor"
    rec, _ = _quiet_load(f)
    np.testing.assert_allclose(rec.sensors[ACCELEROMETER].values[0], [0.5, 1.5, 9.75])
    np.testing.assert_allclose(rec.sensors[PRESSURE].values[0], [990.5])
    assert rec.sensors[ACCELEROMETER].mean_rate_hz == pytest.approx(2.0)
    with pytest.raises(DataError, match=r"sampled at 2 Hz, too slowly for step detection"):
        check_step_detectable(rec)


def test_androsensor_held_over_values_are_not_samples(tmp_path):
    """A 50 Hz magnetometer and a 5 Hz barometer on 100 Hz rows keep their own rates; a barometer
    that reads a constant while the phone stands keeps a sample every two periods (no gap)."""
    header = ("ACCELEROMETER X (m/s²);ACCELEROMETER Y (m/s²);ACCELEROMETER Z (m/s²);MAGNETIC FIELD X (μT);"
              "MAGNETIC FIELD Y (μT);MAGNETIC FIELD Z (μT);ATMOSPHERIC PRESSURE (hPa);Time since start in ms ;"
              "YYYY-MO-DD HH-MI-SS_SSS")
    rows = ["sep=;", header]
    rng = np.random.default_rng(3)
    mag, baro = None, None
    for k in range(1000):  # 10 s at 100 Hz
        if k % 2 == 0:
            mag = 20 + rng.normal(0, 1, 3)
        if k % 20 == 0:
            baro = 990.0 + (0.01 * k if k < 500 else 5.0)  # constant for the last 5 s
        a = 9.8 + rng.normal(0, 0.3, 3)
        rows.append(f"{a[0]:.4f};{a[1]:.4f};{a[2]:.4f};{mag[0]:.4f};{mag[1]:.4f};{mag[2]:.4f};{baro:.2f};"
                    f"{10 * k};2022-10-02 18:09:00:359")
    f = tmp_path / "andro.csv"
    f.write_text("\n".join(rows) + "\n", encoding="utf-8")
    rec, caught = _quiet_load(f)
    assert rec.sensors[ACCELEROMETER].mean_rate_hz == pytest.approx(100.0, rel=0.01)
    assert rec.sensors[MAGNETOMETER].mean_rate_hz == pytest.approx(50.0, rel=0.02)
    p = rec.sensors[PRESSURE]
    assert np.diff(p.t_s[:25]).max() == pytest.approx(0.2)  # 5 Hz while the value changes
    assert np.diff(p.t_s).max() <= 0.4 + 0.01 + 1e-9  # held constant: a sample every 2 periods (+ one row)
    assert not any("gap" in w for w in caught)
    assert rec.meta["held_rows"][MAGNETOMETER] == 500


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(st.floats(0.001, 0.2), st.sampled_from([0.0, 1.0, 2.0, float("nan")])),
                min_size=0, max_size=60))
def test_fresh_rows_matches_reference(rows):
    t = np.cumsum([r[0] for r in rows]) if rows else np.zeros(0)
    v = np.array([[r[1], 1.0] for r in rows], dtype=float).reshape(-1, 2)
    np.testing.assert_array_equal(fresh_rows(t, v), fresh_rows_reference(t, v))


# --------------------------------------------------------------------------- GetSensorData


def test_getsensordata_records_posi_and_sensor_clock(tmp_path):
    f = tmp_path / "log.txt"
    rows = ["% LogFile created by the 'GetSensorData' App for Android.", "% Model: \tSM-A520F", ""]
    for k in range(100):
        app = 1.0 + 0.02 * k + (0.003 if k % 2 else 0.0)  # app timestamps jitter
        sens = 5000.0 + 0.02 * k
        rows.append(f"ACCE;{app:.4f};{sens:.4f};0.1;8.2;6.2;3")
        rows.append(f"GYRO;{app:.4f};{sens:.4f};0.01;0.02;0.03;3")
        rows.append(f"MAGN;{app:.4f};{sens:.4f};-2.1;-34.1;-45.4;0")
        rows.append(f"AHRS;{app:.4f};{sens:.4f};49.9;11.5;-16.5;0.0;0.0;0.6;3")
        if k % 10 == 0:
            rows.append(f"PRES;{app:.4f};{sens:.4f};950.5;0")
            rows.append(f"WIFI;{app:.4f};{sens:.4f};eduroam;00:11:22:33:44:55;2412;-60")
            rows.append(f"SOUN;{app:.4f};3093.40;0.09441;73.48")
    rows.insert(50, "POSI;1.5;1;49.461316433032;11.110964442580;0;100")
    rows.insert(150, "POSI;2.5;2;49.461406433032;11.110964442580;0;100")
    f.write_text("\n".join(rows) + "\n")
    assert detect_format(f) == "getsensordata"
    rec, _ = _quiet_load(f)
    acc = rec.sensors[ACCELEROMETER]
    assert len(acc) == 100
    np.testing.assert_allclose(np.diff(acc.t_s), 0.02, atol=1e-6)  # sensor spacing, not app jitter
    assert acc.t_s[0] == pytest.approx(1.0, abs=0.004)  # on the app clock
    np.testing.assert_allclose(rec.sensors[ROTATION_VECTOR].values[0], [0, 0, 0.6, 0.8], atol=1e-9)
    np.testing.assert_allclose(rec.sensors[PRESSURE].values[0], [950.5])
    xy = rec.truth.waypoints_xy_m
    np.testing.assert_allclose(xy[0], [0, 0])
    np.testing.assert_allclose(xy[1], [0, 0.00009 * 111319.49], rtol=1e-6)


# --------------------------------------------------------------------------- Oxford


def write_oxford(folder, n=2000, with_steps=True):
    folder.mkdir(parents=True)
    ts = 579518702739258 + np.arange(n) * 10_000_000
    (folder / "accelerometer.csv").write_text(
        "\n".join(f"{t},3,0.57,3.43,{9.9 + 0.1 * np.sin(k / 10):.5f}" for k, t in enumerate(ts)) + "\n"
    )
    if with_steps:
        rows = []
        f1 = f2 = 1  # a foot already down in the first row is not a step
        for k in range(40):
            rows.append(f"{ts[0] + k * 50_000_000},{f1},{f2}")
            if k % 4 == 1:
                f1 = 1 - f1
            if k % 4 == 3:
                f2 = 1 - f2
        (folder / "stepcounter.csv").write_text("\n".join(rows) + "\n")
    return ts


def test_oxford_folder_step_truth(tmp_path):
    d = tmp_path / "data" / "Pixel_Jamie_Hard_InHand_1"
    write_oxford(d)
    assert detect_format(d) == "oxford"
    rec, _ = _quiet_load(d)
    assert len(rec.sensors[ACCELEROMETER]) == 2000
    st_ = rec.truth.step_times_s
    assert rec.truth.step_count == len(st_) == 9  # foot1 rises 5 times, foot2 4 times (its last toggle is never written)
    assert np.all(np.diff(st_) >= 0)


def test_oxford_stats_total_and_accelerometer_only(tmp_path):
    d = tmp_path / "optimisation" / "data" / "Nexus_X_Hard_InHand_1"
    write_oxford(d, with_steps=False)
    (tmp_path / "optimisation" / "stats.csv").write_text(
        "#dir, user, phone, position, surface, duration(s), steps \nNexus_X_Hard_InHand_1, X, Nexus, InHand, Hard, 20, 31\n"
    )
    rec, _ = _quiet_load(d)
    assert rec.truth.step_count == 31 and rec.truth.step_times_s is None
    (tmp_path / "optimisation" / "stats.csv").unlink()
    rec, _ = _quiet_load(d / "accelerometer.csv")
    assert rec.truth.kinds == ()


def test_oxford_validation_csv(tmp_path):
    f = tmp_path / "user2_hand_1.csv"
    rows = []
    for k in range(1000):
        gt = max(0, (k - 100) // 50)
        hw = max(0, (k - 120) // 50)
        rows.append(f"{6408038877844 + k * 10_000_000},-1.16,4.93,10.03,{gt},{gt},{hw}")
    f.write_text("\n".join(rows) + "\n")
    rec, _ = _quiet_load(f)
    assert rec.truth.step_count == 17  # increments at rows 150, 200, ..., 950
    np.testing.assert_allclose(rec.truth.step_times_s[0], (6408038877844 + 150 * 10_000_000) / 1e9)
    hw = hardware_step_times(rec)
    assert len(hw) == 17


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 1), st.integers(0, 1)), min_size=1, max_size=40))
def test_foot_switch_steps_matches_reference(states):
    s = np.array(states, dtype=float)
    t = np.arange(len(s)) * 0.1
    np.testing.assert_allclose(foot_switch_steps(t, s[:, 0], s[:, 1]), foot_switch_steps_reference(t, s[:, 0], s[:, 1]))


# --------------------------------------------------------------------------- generic CSV


def test_generic_csv_auto_columns(tmp_path):
    f = tmp_path / "log.csv"
    t, a = _walk(300, 100)
    f.write_text("t,ax,ay,az,gx,gy,gz\n" + "\n".join(f"{t[i]:.3f},{a[i,0]:.5f},{a[i,1]:.5f},{a[i,2]:.5f},0.1,0.2,0.3" for i in range(300)) + "\n")
    assert detect_format(f) == "csv"
    rec, w = _quiet_load(f)
    assert w == []
    np.testing.assert_allclose(rec.sensors[ACCELEROMETER].values, a, atol=1e-5)
    np.testing.assert_allclose(rec.sensors[GYROSCOPE].values[0], [0.1, 0.2, 0.3])


def test_generic_csv_columns_and_units_override(tmp_path):
    f = tmp_path / "log.csv"
    f.write_text("ts;A;B;C;W1;W2;W3\n" + "\n".join(f"{k * 10};0;0;1;0;90;180" for k in range(200)) + "\n")
    cols = {"time": "ts", "x": "A", "y": "B", "z": "C", "gyroscope": {"x": "W1", "y": "W2", "z": "W3"}}
    rec, w = _quiet_load(f, columns=cols, units={"time": "ms", "accelerometer": "g", "gyroscope": "deg/s"})
    assert w == []
    acc = rec.sensors[ACCELEROMETER]
    assert acc.mean_rate_hz == pytest.approx(100.0)
    np.testing.assert_allclose(acc.values[0], [0, 0, G])
    np.testing.assert_allclose(rec.sensors[GYROSCOPE].values[0], [0, np.pi / 2, np.pi])


def test_generic_csv_cli_forms_and_unit_hints(tmp_path):
    assert parse_columns_arg("time=ts,gyroscope.x=gx,gyroscope.y=gy,gyroscope.z=gz") == {
        "time": "ts", "gyroscope.x": "gx", "gyroscope.y": "gy", "gyroscope.z": "gz"}
    assert normalise_columns(parse_columns_arg("time=t,sensor=mag,x=a,y=b,z=c"))[1] == {
        MAGNETOMETER: {"x": "a", "y": "b", "z": "c"}}
    assert parse_units_arg("time=ms,accelerometer=g") == {"time": "ms", "accelerometer": "g"}
    with pytest.raises(FormatError, match="unknown sensor 'foo'"):
        normalise_columns({"foo.x": "a"})
    with pytest.raises(FormatError, match="without axis z"):
        normalise_columns({"x": "a", "y": "b"})
    f = tmp_path / "hint.csv"
    f.write_text("time (ms),acc_x [g],acc_y [g],acc_z [g]\n" + "\n".join(f"{k * 20},0,0,1" for k in range(100)) + "\n")
    rec, w = _quiet_load(f)
    assert w == []
    assert rec.sensors[ACCELEROMETER].values[0, 2] == pytest.approx(G)
    assert rec.sensors[ACCELEROMETER].mean_rate_hz == pytest.approx(50.0)


def test_generic_csv_guesses_ns_time_and_g_with_warning(tmp_path):
    f = tmp_path / "guess.csv"
    f.write_text("timestamp,x,y,z\n" + "\n".join(f"{1_000_000_000 + k * 10_000_000},0.0,0.0,1.0" for k in range(100)) + "\n")
    rec, w = _quiet_load(f)
    assert rec.sensors[ACCELEROMETER].mean_rate_hz == pytest.approx(100.0)
    assert any("taken as ns" in m for m in w) and any("looks like g" in m for m in w)


# --------------------------------------------------------------------------- timing and policy


def test_duplicates_and_out_of_order_are_sorted_and_reported(tmp_path):
    f = tmp_path / "messy.csv"
    t = list(np.arange(100) * 0.01)
    t[10], t[11] = t[11], t[10]  # one swap
    t.insert(50, t[50])  # one duplicate
    f.write_text("t,ax,ay,az\n" + "\n".join(f"{x:.3f},0,0,9.8" for x in t) + "\n")
    rec, w = _quiet_load(f)
    acc = rec.sensors[ACCELEROMETER]
    assert len(acc) == 100 and np.all(np.diff(acc.t_s) > 0)
    assert any("1 out-of-order timestamp(s) (sorted) and 1 duplicate timestamp(s)" in m for m in w)


def test_gap_is_warned_and_mixed_rates_kept(tmp_path):
    d = tmp_path / "export"
    write_sensor_logger(d)
    lines = (d / "Gyroscope.csv").read_text().splitlines()
    (d / "Gyroscope.csv").write_text("\n".join(lines[:100] + lines[200:]) + "\n")  # 1 s hole
    lines = (d / "Magnetometer.csv").read_text().splitlines()
    (d / "Magnetometer.csv").write_text("\n".join(lines[:1] + lines[1::4]) + "\n")  # 25 Hz
    rec, w = _quiet_load(d)
    assert any("gyroscope: 1 gap(s) longer than 0.5 s, longest 1.01 s" in m for m in w)
    assert C.find_gaps(rec.sensors[GYROSCOPE])[0][1] - C.find_gaps(rec.sensors[GYROSCOPE])[0][0] == pytest.approx(1.01)
    assert rec.sensors[MAGNETOMETER].mean_rate_hz == pytest.approx(25.0, rel=1e-3)
    assert rec.sensors[ACCELEROMETER].mean_rate_hz == pytest.approx(100.0, rel=1e-3)


def test_fast_and_line_by_line_table_paths_agree():
    rows = [f"{k * 0.01:.2f},{k},{-k},1.5" for k in range(50)]
    fast = C.parse_table("t,ax,ay,az\n" + "\n".join(rows) + "\n", "x.csv", 0)
    slow_text = "t,ax,ay,az\n" + "\n".join(rows[:20]) + "\n\n" + "\n".join(rows[20:]) + "\n"
    slow = C.parse_table(slow_text, "x.csv", 0)
    np.testing.assert_array_equal(fast.df.to_numpy(), slow.df.to_numpy())
    np.testing.assert_array_equal(fast.line_no[:20], slow.line_no[:20])
    np.testing.assert_array_equal(fast.line_no[20:] + 1, slow.line_no[20:])


def test_format_forcing_and_unknown_names(tmp_path):
    f = tmp_path / "walk.txt"
    write_ilc(f)
    rec, _ = _quiet_load(f, format="ilc")
    assert rec.format == "ilc"
    with pytest.raises(FormatError, match=r"unknown format 'nope'; use one of: ilc, sensor_logger, phyphox"):
        load_recording(f, format="nope")
    with pytest.raises(FormatError, match="not a GetSensorData logfile"):
        load_recording(f, format="getsensordata")
    assert FORMAT_NAMES == ("ilc", "sensor_logger", "phyphox", "physics_toolbox", "androsensor",
                            "getsensordata", "oxford", "csv")


def test_missing_path_and_quality_limits(tmp_path):
    with pytest.raises(InputNotFoundError, match="no such file or folder"):
        load_recording(tmp_path / "nope.csv")
    f = tmp_path / "short.csv"
    f.write_text("t,ax,ay,az\n" + "\n".join(f"{k * 0.01:.2f},0,{k % 3},9.8" for k in range(200)) + "\n")
    rec, _ = _quiet_load(f)
    with pytest.raises(DataError, match=r"spans only 1.99 s, too short for step detection \(needs at least 5 s\)"):
        check_step_detectable(rec)
    check_step_detectable(rec, min_duration_s=1.0)
    with pytest.raises(ValueError, match="min_rate_hz must be > 0 Hz, got -1"):
        check_step_detectable(rec, min_rate_hz=-1)


def test_generic_and_ptss_semicolon_decimal_comma(tmp_path):
    f = tmp_path / "eu.csv"
    f.write_text("time_s;acc_x;acc_y;acc_z\n" + "\n".join(f"{k / 50:.2f};0,25;-1,5;9,75".replace(".", ",") for k in range(100)) + "\n")
    rec, _ = _quiet_load(f)
    np.testing.assert_allclose(rec.sensors[ACCELEROMETER].values[0], [0.25, -1.5, 9.75])
    assert rec.sensors[ACCELEROMETER].t_s[-1] == pytest.approx(1.98)
    f = tmp_path / "ptss_eu.csv"
    f.write_text("time;gFx;gFy;gFz;\n" + "\n".join(f"{k / 50:.3f};0,01;{k % 7 / 100:.2f};1,0;".replace(".", ",") for k in range(100)) + "\n")
    assert detect_format(f) == "physics_toolbox"
    rec, _ = _quiet_load(f)
    assert rec.sensors[ACCELEROMETER].values[0, 2] == pytest.approx(G)


def test_clock_jumping_back_hints_at_several_recordings(tmp_path):
    f = tmp_path / "two.csv"
    t = [k * 0.01 for k in range(300)] + [k * 0.01 for k in range(1000, 1100)] + [k * 0.01 for k in range(300, 400)]
    f.write_text("t,ax,ay,az\n" + "\n".join(f"{x:.2f},0,0,9.8" for x in t) + "\n")
    rec, w = _quiet_load(f)
    assert any("the clock jumps back 8.0 s: does the file hold several recordings?" in m for m in w), w


def test_generic_csv_iso_datetime_time_column(tmp_path):
    f = tmp_path / "dt.csv"
    f.write_text("time,ax,ay,az\n" + "\n".join(f"2024-01-01 10:00:{k / 100:06.3f},0,0,9.8" for k in range(0, 1000, 2)) + "\n")
    rec, _ = _quiet_load(f)
    acc = rec.sensors[ACCELEROMETER]
    assert acc.t_s[0] == pytest.approx(1704103200.0)
    assert acc.mean_rate_hz == pytest.approx(50.0)


def test_utf16_text_is_not_binary(tmp_path):
    f = tmp_path / "excel_unicode.csv"
    f.write_bytes(("t,ax,ay,az\r\n" + "".join(f"{k / 50:.2f},0,0,9.8\r\n" for k in range(100))).encode("utf-16"))
    assert detect_format(f) == "csv"
    rec, _ = _quiet_load(f)
    assert len(rec.sensors[ACCELEROMETER]) == 100


def test_unzipped_wrapper_folder_stands_for_its_one_export(tmp_path):
    write_sensor_logger(tmp_path / "download" / "2024-01-01_10-00-00")
    rec, _ = _quiet_load(tmp_path / "download")
    assert rec.format == "sensor_logger" and len(rec.sensors[ACCELEROMETER]) == 300
    write_oxford(tmp_path / "ox" / "Pixel_Jamie_Hard_InHand_1")
    rec, _ = _quiet_load(tmp_path / "ox")
    assert rec.format == "oxford" and rec.truth.step_count == 9


def test_column_overrides_on_another_loggers_file_name_its_format(tmp_path):
    """--columns/--units make a file a generic CSV; on an ILC file (whose columns are known) the error
    names its format and says what to do, instead of a generic CSV's 'more fields than the header'."""
    p = tmp_path / "walk.txt"
    write_ilc(p)
    with pytest.raises(FormatError, match="'ilc' format.*drop --columns/--units.*--format csv"):
        load_recording(p, columns={"time": "ts"})
    csv = tmp_path / "log.csv"
    csv.write_text("ts,ax,ay,az\n" + "".join(f"{k * 0.02:.2f},0,0,9.8\n" for k in range(50)))
    rec = load_recording(csv, columns={"time": "ts", "x": "ax", "y": "ay", "z": "az"})
    assert len(rec.sensors["accelerometer"]) == 50


@pytest.mark.parametrize("kind", ["xlsx", "ods", "xls"])
def test_a_spreadsheet_export_is_named_with_what_to_export(tmp_path, kind):
    """phyphox (and spreadsheet programs) write Excel / OpenDocument workbooks: say so, and ask for CSV."""
    import zipfile

    p = tmp_path / f"walk.{kind}"
    if kind == "xls":
        p.write_bytes(b"\xd0\xcf\x11\xe0\xa1\xb1\x1a\xe1" + bytes(512))
    else:
        with zipfile.ZipFile(p, "w") as z:
            if kind == "xlsx":
                z.writestr("[Content_Types].xml", "<Types/>")
                z.writestr("xl/workbook.xml", "<workbook/>")
            else:
                z.writestr("mimetype", "application/vnd.oasis.opendocument.spreadsheet")
                z.writestr("content.xml", "<office/>")
    for fmt in (None, "phyphox"):
        with pytest.raises(FormatError, match=rf"this is an? .*\(\.{kind}\), not a sensor log; export the recording as CSV"):
            load_recording(p, format=fmt)
