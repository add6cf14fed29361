"""Round trips: synthetic walks written by pdr.formats.writers in every logger format, loaded back.

Each case checks that the format is detected from the content, that times, units and axis order
come back within the format's precision, that the truth survives, and that the step counter on
the loaded recording finds the true step count within ±1 %.
"""

from __future__ import annotations

import functools
import warnings
import zipfile

import numpy as np
import pytest

from pdr.errors import ClipsWarning
from pdr.formats import detect_format, load_recording
from pdr.formats import writers as W
from pdr.formats.oxford import foot_switch_steps
from pdr.recording import (
    ACCELEROMETER,
    GRAVITY,
    GYROSCOPE,
    LINEAR_ACCELERATION,
    MAGNETOMETER,
    ROTATION_VECTOR,
)
from pdr.steps import detect_steps_in
from pdr.synth import synthesize_walk

G = 9.80665
ROUTE = [(0.0, 0.0), (35.0, 0.0), (35.0, 25.0), (5.0, 25.0), (5.0, 10.0)]  # 110 m, ~150 steps


@functools.lru_cache(maxsize=None)
def walk(fs_hz: float, placement: str, speed: float = 1.3, seed: int = 1, t0_s: float = 1.7e9 + 0.25):
    return synthesize_walk(ROUTE, speed, placement=placement, fs_hz=fs_hz, seed=seed, t0_s=t0_s)


def load_quiet(path, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = load_recording(path, **kw)
    return rec, [str(w.message) for w in caught if issubclass(w.category, ClipsWarning)]


def assert_steps(rec, true_n: int):
    n = detect_steps_in(rec).count
    assert abs(n - true_n) <= 0.01 * true_n, f"{n} steps detected, {true_n} true"


def same_quat(a: np.ndarray, b: np.ndarray, tol: float):
    """q and -q are the same rotation."""
    d = np.minimum(np.abs(a - b).max(axis=1), np.abs(a + b).max(axis=1))
    assert d.max() <= tol, d.max()


def same_rotation(a: np.ndarray, b: np.ndarray, tol_rad: float):
    """Angle between the rotations of unit quaternions a and b, 2 acos |a·b|, at most ``tol_rad``.

    Formats that write x, y, z only (w implicit, Android) lose w's precision where w ~ 0:
    8 significant digits of x, y, z leave |w| uncertain by ~1e-4, i.e. ~1e-4 rad.
    """
    dot = np.clip(np.abs(np.sum(a * b, axis=1)), 0.0, 1.0)
    ang = 2 * np.arccos(dot)
    assert ang.max() <= tol_rad, ang.max()


# format -> (file name, writer options, time tolerance s, keeps the absolute clock,
#            {sensor: value tolerance in the sensor's SI unit})
CASES = {
    "ilc": ("path.txt", {}, 5e-4 + 1e-6, True,
            {ACCELEROMETER: 2e-6, GYROSCOPE: 1e-6, MAGNETOMETER: 1e-5}),
    "sensor_logger": ("export.zip", {}, 1e-6, True,
                      {ACCELEROMETER: 1e-8, GYROSCOPE: 1e-8, MAGNETOMETER: 1e-7}),
    "phyphox": ("export.zip", {}, 5e-4 + 1e-6, True,
                {ACCELEROMETER: 1e-8, GYROSCOPE: 1e-8, MAGNETOMETER: 1e-7}),
    "physics_toolbox": ("pt.csv", {}, 1e-6, False,
                        {ACCELEROMETER: 0.5e-4 * G + 1e-9, GYROSCOPE: 0.5e-4 + 1e-9, MAGNETOMETER: 0.5e-4 + 1e-9}),
    "androsensor": ("andro.csv", {}, 5e-4 + 1e-6, False,
                    {ACCELEROMETER: 0.5e-4 + 1e-9, GYROSCOPE: 0.5e-4 + 1e-9, MAGNETOMETER: 0.5e-4 + 1e-9}),
    "getsensordata": ("gsd.txt", {}, 1e-4 + 1e-6, False,
                      {ACCELEROMETER: 0.5e-5 + 1e-9, GYROSCOPE: 0.5e-5 + 1e-9, MAGNETOMETER: 0.5e-5 + 1e-9}),
    "oxford": ("Phone_User_Hard_InHand_1", {}, 1e-6, False, {ACCELEROMETER: 1e-6}),
    "csv": ("rec.csv", {}, 1e-6, True,
            {ACCELEROMETER: 1e-7, GYROSCOPE: 1e-8, MAGNETOMETER: 1e-6}),
}

# (format, fs_hz, placement) — every format, rates 25–200 Hz, every placement somewhere
GRID = [
    ("ilc", 50.0, "hand"),
    ("ilc", 100.0, "swinging"),
    ("sensor_logger", 50.0, "pocket"),
    ("sensor_logger", 25.0, "hand"),
    ("phyphox", 100.0, "bag"),
    ("phyphox", 25.0, "armband"),
    ("physics_toolbox", 200.0, "armband"),
    ("androsensor", 50.0, "pocket"),
    ("getsensordata", 100.0, "swinging"),
    ("oxford", 200.0, "pocket"),
    ("oxford", 25.0, "bag"),
    ("csv", 200.0, "hand"),
]


@pytest.mark.parametrize("fmt,fs_hz,placement", GRID)
def test_roundtrip(tmp_path, fmt, fs_hz, placement):
    w = walk(fs_hz, placement)
    name, opts, tol_t, absolute, tol_v = CASES[fmt]
    path = tmp_path / name
    W.write_recording(w.recording, path, fmt, **opts)
    assert detect_format(path) == fmt
    rec, msgs = load_quiet(path)
    assert rec.format == fmt
    assert msgs == [], msgs  # a clean export loads without warnings
    for sensor, tol in tol_v.items():
        orig, got = w.recording.sensors[sensor], rec.sensors[sensor]
        assert len(got) == len(orig), sensor
        if absolute:
            assert np.abs(got.t_s - orig.t_s).max() <= tol_t + 1e-9 * abs(orig.t_s[0])
        rel_got, rel_orig = got.t_s - got.t_s[0], orig.t_s - orig.t_s[0]
        assert np.abs(rel_got - rel_orig).max() <= 2 * tol_t + 1e-9 * abs(orig.t_s[0]), sensor
        err = np.abs(got.values - orig.values).max(axis=0)  # per axis: a swapped axis fails at once
        assert err.max() <= tol, (sensor, err)
    assert_steps(rec, w.step_count)


def test_ilc_rotation_vector_and_waypoints(tmp_path):
    w = walk(50.0, "hand")
    p = W.write_ilc(w.recording, tmp_path / "p.txt")
    rec, _ = load_quiet(p)
    same_rotation(rec.sensors[ROTATION_VECTOR].values, w.recording.sensors[ROTATION_VECTOR].values, 3e-4)
    np.testing.assert_allclose(rec.truth.waypoints_xy_m, np.asarray(ROUTE), atol=1e-5)
    np.testing.assert_allclose(rec.truth.waypoints_t_s, w.recording.truth.waypoints_t_s, atol=5e-4 + 1e-6)
    text = p.read_text()
    assert text.startswith("#\tstartTime:") and "TYPE_WIFI" in text and "TYPE_GYROSCOPE_UNCALIBRATED" in text
    assert rec.meta["wifi_records"] == str(text.count("\tTYPE_WIFI\t"))
    # x, y, z, w (five numbers) and Windows line ends read the same
    p2 = W.write_ilc(w.recording, tmp_path / "p2.txt", rotation_w=True, crlf=True, waypoints=False)
    rec2, _ = load_quiet(p2)
    same_quat(rec2.sensors[ROTATION_VECTOR].values, w.recording.sensors[ROTATION_VECTOR].values, 1e-7)
    assert rec2.truth.waypoints_t_s is None


def test_ilc_text_is_a_superset_of_the_demo_writer(tmp_path):
    w = walk(50.0, "hand")
    text = W.ilc_text(w.recording)  # the demo's call: no waypoints
    assert "TYPE_WAYPOINT" not in text
    text = W.ilc_text(w.recording, w.recording.truth.waypoints_t_s, w.recording.truth.waypoints_xy_m)
    assert text.count("\tTYPE_WAYPOINT\t") == len(ROUTE)


def test_sensor_logger_layout_and_linear_acceleration(tmp_path):
    w = walk(50.0, "pocket")
    d = W.write_sensor_logger(w.recording, tmp_path / "folder", uncalibrated=True)
    names = sorted(q.name for q in d.iterdir())
    assert names == ["Accelerometer.csv", "AccelerometerUncalibrated.csv", "Annotation.csv", "Gravity.csv",
                     "Gyroscope.csv", "GyroscopeUncalibrated.csv", "Magnetometer.csv", "Metadata.csv",
                     "Orientation.csv", "TotalAcceleration.csv"]
    assert (d / "Annotation.csv").stat().st_size == 0
    assert (d / "TotalAcceleration.csv").read_text().startswith("time,seconds_elapsed,z,y,x\n")
    assert (d / "Orientation.csv").read_text().startswith("time,seconds_elapsed,qz,qy,qx,qw,roll,pitch,yaw\n")
    rec, msgs = load_quiet(d)
    assert msgs == []
    acc = w.recording.sensors[ACCELEROMETER].values
    lin, grav = rec.sensors[LINEAR_ACCELERATION].values, rec.sensors[GRAVITY].values
    np.testing.assert_allclose(lin + grav, acc, atol=1e-7)
    np.testing.assert_allclose(np.linalg.norm(grav, axis=1), G, rtol=1e-6)
    # gravity is the world's "up" seen in the device frame: R_wdᵀ (0, 0, g) of the rotation vector
    q = w.recording.sensors[ROTATION_VECTOR].values
    r = np.stack([np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * ww), 2 * (x * z + y * ww)],
                            [2 * (x * y + z * ww), 1 - 2 * (x * x + z * z), 2 * (y * z - x * ww)],
                            [2 * (x * z - y * ww), 2 * (y * z + x * ww), 1 - 2 * (x * x + y * y)]])
                  for x, y, z, ww in q[::50]])
    np.testing.assert_allclose(grav[::50], np.einsum("nji,j->ni", r, [0.0, 0.0, G]), atol=1e-6)
    same_quat(rec.sensors[ROTATION_VECTOR].values, w.recording.sensors[ROTATION_VECTOR].values, 1e-8)
    assert rec.meta["platform"] == "android" and rec.meta["app_version"] == "1.28"


def test_sensor_logger_zip_is_deterministic(tmp_path):
    w = walk(25.0, "hand")
    a, b = W.sensor_logger_zip_bytes(w.recording), W.sensor_logger_zip_bytes(w.recording)
    assert a == b
    (tmp_path / "x.zip").write_bytes(a)
    with zipfile.ZipFile(tmp_path / "x.zip") as z:
        assert "TotalAcceleration.csv" in z.namelist()


def test_sensor_logger_gravity_without_rotation_vector(tmp_path):
    w = synthesize_walk(ROUTE, 1.3, fs_hz=50.0, seed=4, include=(ACCELEROMETER, GYROSCOPE))
    rec, _ = load_quiet(W.write_sensor_logger(w.recording, tmp_path / "e.zip"))
    g = rec.sensors[GRAVITY].values
    assert np.abs(np.linalg.norm(g, axis=1)[100:-100] - G).max() < 1.0  # a 0.3 Hz low-pass of a walk
    np.testing.assert_allclose(rec.sensors[LINEAR_ACCELERATION].values + g, w.recording.sensors[ACCELEROMETER].values,
                               atol=1e-7)


def test_sensor_logger_ios_orientation_column_order(tmp_path):
    w = walk(50.0, "hand")
    d = W.write_sensor_logger(w.recording, tmp_path / "ios", platform="ios")
    assert (d / "Orientation.csv").read_text().startswith("time,seconds_elapsed,yaw,qx,qz,roll,qw,qy,pitch\n")
    rec, _ = load_quiet(d)
    same_quat(rec.sensors[ROTATION_VECTOR].values, w.recording.sensors[ROTATION_VECTOR].values, 1e-8)
    assert rec.meta["platform"] == "ios"
    assert_steps(rec, w.step_count)


def test_sensor_logger_ios_acceleration_sign(tmp_path):
    w = walk(50.0, "hand")
    rec, _ = load_quiet(W.write_sensor_logger(w.recording, tmp_path / "ios.zip", platform="ios"))
    np.testing.assert_allclose(rec.sensors[ACCELEROMETER].values, w.recording.sensors[ACCELEROMETER].values,
                               atol=1e-7)


def test_phyphox_pauses_map_back_to_the_one_clock(tmp_path):
    w = walk(50.0, "hand")
    t = w.recording.sensors[ACCELEROMETER].t_s
    t0 = w.recording.t_start_s
    d = W.write_phyphox(w.recording, tmp_path / "ph", pauses_s=[(20.0, 3.0), (50.0, 2.0)])
    te = np.loadtxt(d / "Accelerometer.csv", delimiter=",", skiprows=1)[:, 0]
    assert te[0] == pytest.approx(t[0] - t0, abs=1e-9) and np.all(np.diff(te) > 0)
    assert te[-1] == pytest.approx(t[-1] - t0 - 5.0, abs=0.02)  # experiment time stops while paused
    rec, msgs = load_quiet(d)
    assert any("paused 2 time(s) (5.0 s in all)" in m for m in msgs), msgs
    keep = ~(((t >= t0 + 20) & (t < t0 + 23)) | ((t >= t0 + 50) & (t < t0 + 52)))
    got = rec.sensors[ACCELEROMETER]
    assert len(got) == int(keep.sum())
    assert np.abs(got.t_s - t[keep]).max() <= 5e-4 + 1e-6
    np.testing.assert_allclose(got.values, w.recording.sensors[ACCELEROMETER].values[keep], atol=1e-8)


@pytest.mark.parametrize("opts", [
    {"layout": "raw_data"},
    {"style": "simple", "delimiter": ";", "decimal_comma": True},
    {"delimiter": "\t", "decimal_comma": True},
])
def test_phyphox_variants(tmp_path, opts):
    w = walk(50.0, "armband")
    d = W.write_phyphox(w.recording, tmp_path / "v.zip", **opts)
    assert detect_format(d) == "phyphox"
    rec, _ = load_quiet(d)
    np.testing.assert_allclose(rec.sensors[ACCELEROMETER].values, w.recording.sensors[ACCELEROMETER].values,
                               atol=1e-8)
    assert (GYROSCOPE in rec.sensors) == (opts.get("layout") != "raw_data")


@pytest.mark.parametrize("fmt,path", [("physics_toolbox", "pt.csv"), ("androsensor", "a.csv"), ("csv", "c.csv")])
def test_decimal_comma_variants(tmp_path, fmt, path):
    w = walk(50.0, "hand")
    opts = {"decimal_comma": True} if fmt != "csv" else {"decimal_comma": True, "delimiter": ";"}
    p = W.write_recording(w.recording, tmp_path / path, fmt, **opts)
    assert ";" in p.read_text().split("\n")[2] and "," in p.read_text().split("\n")[2]
    assert detect_format(p) == fmt
    rec, _ = load_quiet(p)
    np.testing.assert_allclose(rec.sensors[ACCELEROMETER].values, w.recording.sensors[ACCELEROMETER].values,
                               atol=0.5e-4 * G + 1e-9)


def test_androsensor_default_interval_is_too_slow_for_steps(tmp_path):
    w = walk(50.0, "hand")
    p = W.write_androsensor(w.recording, tmp_path / "a.csv", interval_ms=500)
    rec, _ = load_quiet(p)
    rate = rec.sensors[ACCELEROMETER].mean_rate_hz
    assert rate == pytest.approx(2.0, rel=0.01)
    from pdr.errors import DataError
    from pdr.quality import check_step_detectable

    with pytest.raises(DataError):
        check_step_detectable(rec)


def test_csv_units_and_time_bases(tmp_path):
    w = walk(50.0, "bag")
    for tu in ("ms", "ns"):
        p = W.write_csv(w.recording, tmp_path / f"{tu}.csv", time_unit=tu, accel_unit="g", delimiter="\t")
        rec, msgs = load_quiet(p)
        assert msgs == []
        np.testing.assert_allclose(rec.sensors[ACCELEROMETER].t_s, w.recording.sensors[ACCELEROMETER].t_s, atol=2e-6)
        np.testing.assert_allclose(rec.sensors[ACCELEROMETER].values, w.recording.sensors[ACCELEROMETER].values,
                                   rtol=1e-8, atol=1e-7)


def test_getsensordata_posi_truth_and_clock(tmp_path):
    w = walk(100.0, "swinging")
    p = W.write_getsensordata(w.recording, tmp_path / "g.txt")
    rec, _ = load_quiet(p)
    xy = np.asarray(ROUTE) - ROUTE[0]
    np.testing.assert_allclose(rec.truth.waypoints_xy_m, xy, atol=1e-3)
    # POSI and the sensors share the app clock: the waypoint times keep their place in the walk
    t_acc = rec.sensors[ACCELEROMETER].t_s
    orig_acc = w.recording.sensors[ACCELEROMETER].t_s
    offset = t_acc[0] - orig_acc[0]
    np.testing.assert_allclose(rec.truth.waypoints_t_s, w.recording.truth.waypoints_t_s + offset, atol=0.01)
    same_rotation(rec.sensors[ROTATION_VECTOR].values, w.recording.sensors[ROTATION_VECTOR].values, 3e-4)


def test_oxford_step_truth(tmp_path):
    w = walk(200.0, "pocket")
    d = W.write_oxford(w.recording, tmp_path / "Pixel_U_Hard_InHand_1")
    rec, _ = load_quiet(d)
    assert rec.truth.step_count == w.step_count
    t0 = w.recording.t_start_s
    got = rec.truth.step_times_s - rec.sensors[ACCELEROMETER].t_s[0]
    want = w.step_times_s - w.recording.sensors[ACCELEROMETER].t_s[0]
    assert np.abs(got - want).max() <= 1 / 10.3 + 0.01  # foot switches are sampled at ~10 Hz
    assert t0 < 1e10
    p = W.write_oxford(w.recording, tmp_path / "val.csv", kind="validation")
    assert detect_format(p) == "oxford"
    rec, _ = load_quiet(p)
    t = w.recording.sensors[ACCELEROMETER].t_s
    inside = (w.step_times_s > t[0]) & (w.step_times_s <= t[-1])  # a counter can only count between samples
    assert rec.truth.step_count == int(inside.sum()) >= w.step_count - 1
    assert rec.meta["kind"] == "validation"


def test_foot_switch_states_give_one_change_per_step():
    rng = np.random.default_rng(0)
    steps = np.cumsum(rng.uniform(0.45, 0.7, 80)) + 1.0
    t = np.arange(0.0, steps[-1] + 2.0, 0.005)
    feet = W.foot_switch_states(steps, t)
    got = foot_switch_steps(t, feet[:, 0], feet[:, 1])
    assert len(got) == len(steps)
    assert np.abs(got - steps).max() <= 0.005


def test_mess_is_reported_and_cleaned(tmp_path):
    w = walk(50.0, "hand")
    mess = W.Mess(jitter_s=0.002, duplicate_fraction=0.01, out_of_order_fraction=0.01, seed=3)
    for fmt, name in (("ilc", "m.txt"), ("sensor_logger", "m.zip"), ("csv", "m.csv"), ("getsensordata", "g.txt")):
        p = W.write_recording(w.recording, tmp_path / name, fmt, mess=mess)
        rec, msgs = load_quiet(p)
        assert any("duplicate timestamp" in m for m in msgs), (fmt, msgs)
        assert any("out-of-order" in m for m in msgs), (fmt, msgs)
        for s in rec.sensors.values():
            assert np.all(np.diff(s.t_s) > 0) and np.all(np.isfinite(s.values))
        assert_steps(rec, w.step_count)


def test_mess_gaps_are_warned(tmp_path):
    w = walk(50.0, "hand")
    p = W.write_ilc(w.recording, tmp_path / "gap.txt", mess=W.Mess(gaps_s=((30.0, 2.5),)))
    rec, msgs = load_quiet(p)
    assert any("1 gap(s)" in m and "longest 2.5" in m for m in msgs), msgs
    t = rec.sensors[ACCELEROMETER].t_s
    assert np.diff(t).max() == pytest.approx(2.5, abs=0.03)


def test_writer_parameters_are_validated(tmp_path):
    w = walk(25.0, "hand")
    with pytest.raises(ValueError, match="format = 'nope'"):
        W.write_recording(w.recording, tmp_path / "x", "nope")
    with pytest.raises(ValueError, match="decimal_comma needs delimiter"):
        W.write_phyphox(w.recording, tmp_path / "x", decimal_comma=True)
    with pytest.raises(ValueError, match=r"Mess.duplicate_fraction = 0.9 is outside the allowed range \[0, 0.5\]"):
        W.Mess(duplicate_fraction=0.9)
    with pytest.raises(ValueError, match="platform = 'symbian'"):
        W.write_sensor_logger(w.recording, tmp_path / "x.zip", platform="symbian")
    with pytest.raises(ValueError, match=r"interval_ms = 0.1 is outside"):
        W.write_androsensor(w.recording, tmp_path / "x.csv", interval_ms=0.1)
    with pytest.raises(ValueError, match="an Oxford recording is a folder"):
        W.write_oxford(w.recording, tmp_path / "o.zip")
    gyro_only = synthesize_walk(ROUTE, 1.3, fs_hz=25.0, include=(GYROSCOPE,)).recording
    with pytest.raises(ValueError, match="no accelerometer samples"):
        W.write_csv(gyro_only, tmp_path / "x.csv")
    assert not (tmp_path / "x.csv").exists()


@pytest.mark.parametrize("fmt", ["sensor_logger", "phyphox", "physics_toolbox", "getsensordata"])
def test_pressure_roundtrip(tmp_path, fmt):
    from pdr.recording import PRESSURE, Recording, SensorSeries

    w = synthesize_walk([(0.0, 0.0), (20.0, 0.0)], 1.3, fs_hz=50.0, seed=2, t0_s=1.7e9)
    t = w.recording.sensors[ACCELEROMETER].t_s[::25]
    pr = SensorSeries(t, 1013.25 - 0.01 * np.arange(len(t)))  # hPa, 2 Hz, falling as when climbing
    rec = Recording({**w.recording.sensors, PRESSURE: pr}, truth=w.recording.truth)
    got, _ = load_quiet(W.write_recording(rec, tmp_path / W.DEFAULT_NAMES[fmt], fmt))
    np.testing.assert_allclose(got.sensors[PRESSURE].values[:, 0], pr.values[:, 0], atol=0.5e-4)
    assert len(got.sensors[PRESSURE]) == len(pr)


def test_sensor_logger_zip_with_a_top_folder(tmp_path):
    w = walk(25.0, "hand")
    p = tmp_path / "export.zip"
    p.write_bytes(W._zip_bytes(W._sl_files(w.recording), folder="2026-01-01_00-00-00"))
    rec, _ = load_quiet(p)
    assert rec.format == "sensor_logger" and rec.has(ACCELEROMETER)
