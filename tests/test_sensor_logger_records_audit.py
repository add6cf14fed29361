"""Audit of Sensor Logger's one-file exports (JSON, SQLite) against files as users have them: the
app's real quirks, JSON that is not the app's, zipped exports, empty and locked databases.  Each
test failed before its fix."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
import threading
import time
import zipfile

import numpy as np
import pytest

from pdr.errors import FormatError
from pdr.formats import detect_format, load_recording
from pdr.formats.writers import write_sensor_logger
from pdr.recording import ACCELEROMETER, GYROSCOPE, MAGNETOMETER, PRESSURE
from pdr.synth import synthesize_walk


@pytest.fixture(scope="module")
def walk():
    return synthesize_walk(np.array([[0.0, 0.0], [12.0, 0.0]]), seed=5, t0_s=1.7e9).recording


@pytest.fixture(scope="module")
def export_json(walk, tmp_path_factory):
    return write_sensor_logger(walk, tmp_path_factory.mktemp("sl") / "e.json")


@pytest.fixture(scope="module")
def export_sqlite(walk, tmp_path_factory):
    return write_sensor_logger(walk, tmp_path_factory.mktemp("sl") / "e.sqlite")


# ----------------------------------------------------------------- JSON that is not the app's


@pytest.mark.parametrize("text, what", [
    ("[]", r"JSON array is empty"),
    ("[ \n ]\n", r"JSON array is empty"),
    ("[", r"ends before its first record"),
    ('[{"sensor":"TotalAcceleration","time":"1699999999', r"ends before its first record"),
    ('{"sensor": "Metadata", "platform": "ios"}', r"not a JSON array of records"),
])
def test_json_given_as_sensor_logger_is_never_called_a_csv(tmp_path, text, what):
    """--format sensor_logger on a JSON the sniffer does not take: the JSON reader's own message,
    not 'a Sensor Logger CSV named x.json holds no sensor'."""
    p = tmp_path / "x.json"
    p.write_text(text)
    with pytest.raises(FormatError, match=what) as e:
        load_recording(p, format="sensor_logger")
    assert "CSV named" not in e.value.message


@pytest.mark.parametrize("text, what", [
    ("[]", r"JSON array is empty"),
    ("[", r"ends before its first record"),
    ('[{"sensor":"TotalAcceleration","time":"1699999999', r"ends before its first record"),
    ('[{"sensor": "temp", "value": 21.5}]', r"a JSON file, but not Sensor Logger's JSON export"),
    ('{"readings": [1, 2, 3]}', r"a JSON file, but not Sensor Logger's JSON export"),
])
def test_detecting_a_json_that_is_no_export_says_it_is_json(tmp_path, text, what):
    p = tmp_path / "x.json"
    p.write_text(text)
    with pytest.raises(FormatError, match=what):
        detect_format(p)


# ----------------------------------------------------------------- zipped one-file exports


@pytest.mark.parametrize("ext", ["json", "sqlite"])
def test_a_zip_holding_the_one_file_export_is_read(tmp_path, export_json, export_sqlite, ext):
    """A JSON / SQLite export zipped for mailing or by a cloud download reads as the file itself
    (it was: 'holds one file, not a Sensor Logger export')."""
    src = export_json if ext == "json" else export_sqlite
    z = tmp_path / "mailed.zip"
    with zipfile.ZipFile(z, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.write(src, f"2024-02-11_15-02-01/{src.name}")
    assert detect_format(z) == "sensor_logger"
    a, b = load_recording(src), load_recording(z)
    assert set(a.sensors) == set(b.sensors) and b.meta["export"] == ext
    np.testing.assert_array_equal(a.sensors[GYROSCOPE].values, b.sensors[GYROSCOPE].values)


def test_a_bad_value_in_a_zipped_json_names_the_member(tmp_path, export_json):
    recs = json.loads(export_json.read_text())
    k = next(i for i, r in enumerate(recs) if r["sensor"] == "Gyroscope")
    recs[k + 2]["x"] = "n/a"
    z = tmp_path / "m.zip"
    with zipfile.ZipFile(z, "w") as zf:
        zf.writestr("e.json", json.dumps(recs))
    with pytest.warns(UserWarning, match=r"m\.zip!e\.json!Gyroscope:3: skipped 1 bad gyroscope row"):
        load_recording(z)


# ----------------------------------------------------------------- SQLite


def test_sqlite_with_empty_sensor_tables_says_they_are_empty(tmp_path):
    db = tmp_path / "e.sqlite"
    con = sqlite3.connect(db)
    con.execute('CREATE TABLE "TotalAcceleration" (time, seconds_elapsed, z, y, x)')
    con.execute('CREATE TABLE "Metadata" (platform)')
    con.execute("INSERT INTO Metadata VALUES ('android')")
    con.commit()
    con.close()
    with pytest.raises(FormatError, match=r"TotalAcceleration holds no rows") as e:
        load_recording(db)
    assert "no sensor this loader reads" not in e.value.message


def test_only_metadata_names_it_as_the_app_does(tmp_path, export_json):
    p = tmp_path / "m.json"
    p.write_text(json.dumps([json.loads(export_json.read_text())[-1]]))
    with pytest.raises(FormatError, match=r"found Metadata\)"):
        load_recording(p)


def test_a_locked_database_is_named_as_locked_and_fails_fast(tmp_path, export_sqlite):
    db = tmp_path / "locked.sqlite"
    db.write_bytes(export_sqlite.read_bytes())
    con = sqlite3.connect(db, isolation_level=None, check_same_thread=False)
    con.execute("BEGIN EXCLUSIVE")
    con.execute('UPDATE "Gyroscope" SET x = x')
    try:
        t = time.monotonic()
        with pytest.raises(FormatError, match=r"locked by another program .*close it") as e:
            load_recording(db)
        assert time.monotonic() - t < 5.0  # it took 3 x sqlite3's 5 s busy wait
        assert "export again" not in e.value.message
    finally:
        con.execute("ROLLBACK")
        con.close()


# ----------------------------------------------------------------- the real file's quirks


def _real_quirks(export_json) -> list[dict]:
    """The public export mhaberler/sensorlogger-utils decode-ble/...9.7.2023_21-37-59.json, in
    small: Barometer starting at a negative seconds_elapsed, Bluetooth* groups with text fields and a
    non-ASCII name, a Magnetometer record three days early (zeros), MagnetometerUncalibrated in the
    thousands of µT, an Annotation with a comma, Location with a text provider, iOS Metadata last."""
    recs = [r for r in json.loads(export_json.read_text()) if r["sensor"] != "Metadata"]
    t0 = int(recs[0]["time"])
    out = [{"sensor": "Annotation", "time": str(t0 + 10**9), "seconds_elapsed": "1.0", "text": "door, left"}]
    out += [{"sensor": "Barometer", "time": str(t0 - 545085937 + k * 10**9), "seconds_elapsed": str(-0.545 + k),
             "relativeAltitude": "0", "pressure": "929.66"} for k in range(10)]
    out += [{"sensor": "BluetoothMopeka✔", "time": str(t0 + 105 * 10**6), "seconds_elapsed": "0.105",
             "id": "aa06218b", "rssi": "-86", "name": "Mopeka✔", "manufacturerData": "5900035f45"}]
    mags = [r for r in recs if r["sensor"] == "Magnetometer"]
    out += [r for r in recs if r["sensor"] != "Magnetometer"]
    out += [{"sensor": "Magnetometer", "time": str(t0 - 259211 * 10**9), "seconds_elapsed": "-259211.2",
             "z": "0", "y": "0", "x": "0"}] + mags
    out += [{"sensor": "MagnetometerUncalibrated", "time": str(t0 + k * 10**9), "seconds_elapsed": str(k),
             "z": "-285.3", "y": "4580.6", "x": "-4721.7"} for k in range(5)]
    out += [{"sensor": "Location", "time": str(t0 + k * 10**9), "seconds_elapsed": str(k), "horizontalAccuracy": "5",
             "altitude": "500", "longitude": str(8 + k * 1e-5), "latitude": "47", "provider": "gps"} for k in range(8)]
    out.append({"sensor": "Metadata", "version": "3", "device name": "iPhone 12 Pro Max", "platform": "android",
                "appVersion": "1.17", "sensors": "Magnetometer|Barometer|Bluetooth Mopeka✔|Annotation",
                "sampleRateMs": "1000|1000||"})
    return out


def test_the_real_files_quirks_read(tmp_path, export_json):
    p = tmp_path / "real.json"
    p.write_text(json.dumps(_real_quirks(export_json), separators=(",", ":"), ensure_ascii=False))
    with pytest.warns(UserWarning, match="gap"):
        rec = load_recording(p)
    assert {ACCELEROMETER, MAGNETOMETER, PRESSURE} <= set(rec.sensors)
    assert rec.meta["truth_source"] == "gps" and len(rec.truth.waypoints_t_s) == 8


def test_cli_on_json_problems_is_one_error_line(tmp_path):
    p = tmp_path / "x.json"
    p.write_text("[]")
    r = subprocess.run([sys.executable, "-m", "clips_fusion", "info", str(p), "--format", "sensor_logger"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {p}: ") and "JSON array is empty" in lines[0]


@pytest.mark.parametrize("name", ["walk #2.sqlite", "run?1.sqlite", "50%.sqlite"])
def test_sqlite_file_names_with_uri_characters(tmp_path, export_sqlite, name):
    """The read-only open goes through a file: URI; a '#' or '?' in the name cut it (it read
    'an SQLite database, but not a Sensor Logger export (tables: none)')."""
    db = tmp_path / name
    db.write_bytes(export_sqlite.read_bytes())
    assert detect_format(db) == "sensor_logger"
    assert len(load_recording(db).sensors[GYROSCOPE]) > 100


def test_a_key_the_groups_first_record_lacks_is_still_a_column(tmp_path, export_json):
    """The columns were the first record's keys: a first TotalAcceleration record without 'x'
    (a hand-merged or edited file) dropped x from all of them, 'missing accelerometer column(s) x'."""
    recs = json.loads(export_json.read_text())
    del recs[0]["x"]
    loc = [{"sensor": "Location", "time": str(int(recs[1]["time"]) + k * 10**9), "seconds_elapsed": str(k),
            "latitude": "47", "longitude": str(8 + k * 1e-5)} for k in range(6)]
    for r in loc[2:]:
        r["horizontalAccuracy"] = "50"  # the accuracy appears with the third fix: those coarse ones are dropped
    p = tmp_path / "e.json"
    p.write_text(json.dumps(recs[:-1] + loc + recs[-1:]))
    with pytest.warns(UserWarning, match=r"skipped 1 bad accelerometer row"):
        rec = load_recording(p)
    ref = load_recording(export_json)
    np.testing.assert_array_equal(rec.sensors[ACCELEROMETER].values, ref.sensors[ACCELEROMETER].values[1:])
    assert len(rec.truth.waypoints_t_s) == 2  # the 4 fixes worse than 10 m dropped (all 6 were kept)

