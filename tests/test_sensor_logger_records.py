"""Sensor Logger's one-file exports: JSON (an array of records, every value a string, Metadata last)
and SQLite (a table per sensor), read exactly as its CSV export is."""

from __future__ import annotations

import json
import sqlite3

import numpy as np
import pytest

from pdr.errors import ClipsWarning, FormatError
from pdr.formats import detect_format, load_recording
from pdr.formats.records import json_record_tables
from pdr.formats.writers import write_sensor_logger
from pdr.recording import ACCELEROMETER, GYROSCOPE, ROTATION_VECTOR
from pdr.synth import synthesize_walk


@pytest.fixture(scope="module")
def walk():
    return synthesize_walk(np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 12.0]]), seed=3, t0_s=1.7e9).recording


def _same(a, b):
    assert set(a.sensors) == set(b.sensors)
    for k in a.sensors:
        np.testing.assert_array_equal(a.sensors[k].t_s, b.sensors[k].t_s, err_msg=k)
        np.testing.assert_array_equal(a.sensors[k].values, b.sensors[k].values, err_msg=k)


@pytest.mark.parametrize("platform", ["android", "ios"])
@pytest.mark.parametrize("ext", ["json", "sqlite"])
def test_one_file_exports_read_as_the_zip_export(tmp_path, walk, platform, ext):
    z = write_sensor_logger(walk, tmp_path / "e.zip", platform=platform)
    f = write_sensor_logger(walk, tmp_path / f"e.{ext}", platform=platform)
    assert detect_format(f) == "sensor_logger"
    a, b = load_recording(z), load_recording(f)
    _same(a, b)
    assert b.meta["platform"].lower() == platform and b.meta["export"] == ext
    # the iOS sign (Core Motion's acceleration points down) is undone from the Metadata record too
    assert np.median(b.sensors[ACCELEROMETER].values @ [0, 0, 1]) * np.median(
        a.sensors[ACCELEROMETER].values @ [0, 0, 1]) > 0


def test_json_export_is_the_apps_shape(tmp_path, walk):
    f = write_sensor_logger(walk, tmp_path / "e.json")
    text = f.read_text()
    assert "\n" not in text  # one line, as the app writes it
    recs = json.loads(text)
    assert recs[-1]["sensor"] == "Metadata"
    assert all(isinstance(v, str) for r in recs[:50] for v in r.values())


def test_a_folder_holding_the_json_stands_for_it(tmp_path, walk):
    write_sensor_logger(walk, tmp_path / "download" / "e.json")
    rec = load_recording(tmp_path / "download")
    assert rec.format == "sensor_logger" and len(rec.sensors[GYROSCOPE]) == len(walk.sensors[GYROSCOPE])


def test_records_of_other_sensors_and_extra_keys_are_ignored(tmp_path, walk):
    f = write_sensor_logger(walk, tmp_path / "e.json")
    recs = json.loads(f.read_text())
    ble = {"sensor": "BluetoothHOTAIRE54D", "time": "1689002042582000000", "seconds_elapsed": "13.5",
           "id": "54edede7", "rssi": "-73", "name": "HOTAIR E54D", "decoded": {"brand": "Ruuvi"}}
    recs.insert(3, ble)
    recs[5]["note"] = "an extra key"  # a key the first Accelerometer record lacks
    (tmp_path / "b.json").write_text(json.dumps(recs, indent=2))  # pretty-printed, too
    _same(load_recording(f), load_recording(tmp_path / "b.json"))


def test_a_json_cut_short_keeps_the_records_before_with_a_warning(tmp_path, walk):
    f = write_sensor_logger(walk, tmp_path / "e.json")
    text = f.read_text()
    cut = tmp_path / "cut.json"
    cut.write_text(text[: int(len(text) * 0.1)])  # inside the first group, TotalAcceleration
    with pytest.warns(ClipsWarning, match=r"ends inside record \d+ \(a download cut short\?\)"):
        rec = load_recording(cut)
    n = len(rec.sensors[ACCELEROMETER])
    assert 0.3 * len(walk.sensors[ACCELEROMETER]) < n < 0.9 * len(walk.sensors[ACCELEROMETER])


def test_a_bad_value_names_the_group_and_record(tmp_path, walk):
    f = write_sensor_logger(walk, tmp_path / "e.json")
    recs = json.loads(f.read_text())
    k = next(i for i, r in enumerate(recs) if r["sensor"] == "Gyroscope")
    recs[k + 4]["y"] = "n/a"
    (tmp_path / "b.json").write_text(json.dumps(recs))
    with pytest.warns(ClipsWarning, match=r"b\.json!Gyroscope:5: skipped 1 bad gyroscope row"):
        load_recording(tmp_path / "b.json")


def test_json_that_is_no_export_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('[{"sensor":"Accelerometer","time":"1","seconds_elapsed":"0","x":"1","y":"2","z":"3"}, {"sensor": ]')
    with pytest.raises(FormatError, match=r"record 2 is not valid JSON"):
        load_recording(bad)
    only = tmp_path / "only.json"
    only.write_text('[{"sensor":"Location","time":"1","seconds_elapsed":"0","latitude":"1","longitude":"2"}]')
    with pytest.raises(FormatError, match=r"no sensor this loader reads in the export .*found Location"):
        load_recording(only, format="sensor_logger")
    with pytest.raises(FormatError, match=r"not a JSON array of records"):
        json_record_tables('{"sensor": "x"}', "x.json", ["x"])


def test_an_sqlite_database_of_another_app_is_named_as_such(tmp_path):
    db = tmp_path / "other.sqlite"
    con = sqlite3.connect(db)
    con.execute("CREATE TABLE readings (t, v)")
    con.commit()
    con.close()
    with pytest.raises(FormatError, match=r"an SQLite database, but not a Sensor Logger export \(tables: readings\)"):
        detect_format(db)
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"SQLite format 3\x00" + bytes(200))
    with pytest.raises(FormatError, match="SQLite database"):
        load_recording(junk)


def test_sqlite_quaternion_columns_by_name(tmp_path, walk):
    """The iOS Orientation column order differs; columns are found by name in SQLite too."""
    f = write_sensor_logger(walk, tmp_path / "e.sqlite", platform="ios")
    con = sqlite3.connect(f)
    cols = [r[1] for r in con.execute('PRAGMA table_info("Orientation")')]
    con.close()
    assert cols[:4] == ["time", "seconds_elapsed", "yaw", "qx"]
    rv = load_recording(f).sensors[ROTATION_VECTOR].values
    np.testing.assert_allclose(rv, walk.sensors[ROTATION_VECTOR].values[: len(rv)], atol=1e-8)


@pytest.mark.parametrize("ext", ["json", "sqlite"])
def test_damaged_one_file_exports_never_give_a_traceback(tmp_path, walk, ext):
    import random
    import warnings

    from pdr.errors import ClipsError

    good = write_sensor_logger(walk, tmp_path / f"e.{ext}").read_bytes()
    rng = random.Random(7)
    for k in range(40):
        b = bytearray(good)
        for _ in range(rng.randint(1, 20)):
            b[rng.randrange(len(b))] = rng.randrange(256)
        if k % 3 == 0:
            b = b[: rng.randrange(1, len(b))]
        p = tmp_path / f"d{k}.{ext}"
        p.write_bytes(bytes(b))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                load_recording(p, format="sensor_logger" if k % 2 else None)
            except ClipsError:
                pass


def test_ios_export_with_standardised_frames_is_not_negated(tmp_path, walk):
    """'Standardise Units & Frames' (v1.29+) writes iOS data in Android's signs: the metadata still says
    iOS, but the acceleration points along the orientation's up; negating it would turn gravity over."""
    android = write_sensor_logger(walk, tmp_path / "a")
    ios = write_sensor_logger(walk, tmp_path / "i", platform="ios")
    std = tmp_path / "std"
    std.mkdir()
    for f in android.iterdir():
        (std / f.name).write_bytes(f.read_bytes())
    (std / "Metadata.csv").write_bytes((ios / "Metadata.csv").read_bytes())
    a, i, s = load_recording(android), load_recording(ios), load_recording(std)
    assert s.meta["platform"] == "ios" and s.meta["frames"] == "standardised"
    assert "frames" not in i.meta
    for r in (i, s):
        np.testing.assert_allclose(r.sensors[ACCELEROMETER].values, a.sensors[ACCELEROMETER].values)


@pytest.mark.parametrize("ext", ["json", "sqlite"])
def test_gps_fixes_of_a_one_file_export_are_its_truth(tmp_path, walk, ext):
    t = walk.t_start_s + np.arange(1.0, 20.0)
    loc = np.column_stack([t, 47.0 + (t - t[0]) * 1e-5, np.full(len(t), 8.0), np.full(len(t), 5.0)])
    loc[3, 3] = 25.0  # a coarse fix, dropped as from the CSV
    a = load_recording(write_sensor_logger(walk, tmp_path / "e.zip", location=loc))
    b = load_recording(write_sensor_logger(walk, tmp_path / f"e.{ext}", location=loc))
    assert b.meta["truth_source"] == "gps" and len(b.truth.waypoints_t_s) == len(t) - 1
    np.testing.assert_array_equal(a.truth.waypoints_xy_m, b.truth.waypoints_xy_m)
