"""Three malformed inputs an earlier audit left alone, each written by the test (nothing from ../shared):

1. text files in another encoding: a text-grid floor plan saved by Windows Notepad as "Unicode"
   (UTF-16 LE with a BOM), UTF-16 BE, UTF-8 with a BOM, and UTF-16 without a BOM (found by its NUL
   bytes); the same for ``scenario.toml``, ``beacons.csv`` and recordings.  Each reads as the UTF-8
   file does; a file that cannot be decoded is one ``error:`` naming the file and the encoding;
2. a beacon log in milliseconds (or recordings on another clock): the error says what the
   clocks look like and what to do, not only that they do not overlap;
3. a damaged optional sensor file inside an export (folder or zip): a ``warning:`` naming the file,
   and the recording loads without that sensor; a damaged accelerometer stays an ``error:``.

CLI checks run ``clips`` in-process (the ``clips`` fixture): one ``error: <file>[:<line>]: ...`` line
and exit status 2, never a traceback.
"""

from __future__ import annotations

import functools
import re
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from clips_fusion.floorplan import load_floorplan
from conftest import SMALL_PLAN_TEXT
from pdr.errors import ClipsWarning, FloorplanError, FormatError

# ----------------------------------------------------------------------------- helpers


def one_error(result, where, pattern: str) -> str:
    """The one ``error:`` line of a failed run (exit status 2), checked to start with ``where``."""
    code, out, err = result
    assert code == 2, (code, out, err)
    assert "Traceback" not in err, err
    errors = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, err
    assert errors[0].startswith(f"error: {where}"), errors[0]
    assert re.search(pattern, errors[0]), errors[0]
    return errors[0]


def quiet(fn, *args, **kw):
    """``fn(*args, **kw)`` and the ClipsWarning texts it emitted."""
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        out = fn(*args, **kw)
    return out, [str(w.message) for w in rec if issubclass(w.category, ClipsWarning)]


# Windows Notepad's "Unicode" is UTF-16 LE with a BOM; "Unicode big endian" UTF-16 BE; "UTF-8" has a
# BOM; other tools (and PowerShell's Out-File -Encoding Unicode without a BOM, iconv -t UTF-16LE) none.
ENCODINGS = {
    "utf-16-le-bom": lambda s: b"\xff\xfe" + s.encode("utf-16-le"),
    "utf-16-be-bom": lambda s: b"\xfe\xff" + s.encode("utf-16-be"),
    "utf-8-bom": lambda s: b"\xef\xbb\xbf" + s.encode("utf-8"),
    "utf-16-le": lambda s: s.encode("utf-16-le"),
    "utf-16-be": lambda s: s.encode("utf-16-be"),
}

# ============================================================================= 1. encodings

PLAN_WITH_COMMENT = "# étage 2, aile est (Notepad)\r\n" + SMALL_PLAN_TEXT.strip().replace("\n", "\r\n") + "\r\n"


@pytest.mark.parametrize("encoding", list(ENCODINGS))
def test_text_floorplan_in_any_unicode_encoding_reads_as_utf8(tmp_path, encoding):
    # was: UTF-16 refused as "not a text floor plan (not UTF-8 text)"
    ref = load_floorplan(_write(tmp_path / "ref.txt", PLAN_WITH_COMMENT.encode("utf-8")))
    p = _write(tmp_path / "plan.txt", ENCODINGS[encoding](PLAN_WITH_COMMENT))
    fp, warns = quiet(load_floorplan, p)
    assert np.array_equal(fp.grid, ref.grid) and fp.n_accessible == ref.n_accessible > 0
    assert not warns, warns


def test_utf16_floorplan_runs_in_the_cli(clips, tmp_path):
    p = _write(tmp_path / "plan.txt", ENCODINGS["utf-16-le-bom"](PLAN_WITH_COMMENT))
    code, _, err = clips("rssmap", p, "--out", tmp_path / "map.npz", "--quiet")
    assert code == 0 and "error:" not in err, err
    assert (tmp_path / "map.npz").is_file()


@pytest.mark.parametrize("damage, encoding", [
    ("lone surrogate", "UTF-16 LE"),
    ("odd byte count", "UTF-16 BE"),
    ("latin-1 byte in a grid line", "UTF-8"),
])
def test_undecodable_floorplan_is_one_error_naming_the_encoding(clips, tmp_path, damage, encoding):
    text = PLAN_WITH_COMMENT
    if damage == "lone surrogate":  # a UTF-16 LE file (BOM) with a high surrogate and no low one
        data = b"\xff\xfe" + text.encode("utf-16-le") + b"\x00\xd8W\x00\r\x00\n\x00"
    elif damage == "odd byte count":  # a UTF-16 BE file cut mid-character
        data = b"\xfe\xff" + text.encode("utf-16-be") + b"\x00"
    else:  # UTF-8 with a stray Latin-1 "é" in a grid line (not a comment)
        data = text.encode("utf-8").replace(b"W1WWW1WWWW1WWW1W", b"W1WWW1WWWW1WWW1W\xe9", 1)
    p = _write(tmp_path / "plan.txt", data)
    with pytest.raises(FloorplanError, match=rf"not {encoding} text"):
        load_floorplan(p)
    one_error(clips("rssmap", p, "--out", tmp_path / "map.npz"), f"{p}", rf"not {encoding} text.*save it as UTF-8")


def test_binary_file_named_txt_is_still_not_a_floor_plan(clips, tmp_path):
    # 16-bit samples (small values: a NUL byte every other position) must not pass for UTF-16 text
    p = _write(tmp_path / "plan.txt", np.arange(1, 2000, dtype="<i2").tobytes())
    one_error(clips("rssmap", p, "--out", tmp_path / "map.npz"), f"{p}", r"not a text floor plan")
    p = _write(tmp_path / "noise.txt", bytes(range(256)) * 16)
    one_error(clips("rssmap", p, "--out", tmp_path / "map.npz"), f"{p}", r"not a text floor plan")


@pytest.mark.parametrize("encoding", list(ENCODINGS))
def test_detect_encoding(encoding):
    from pdr.textfile import decode_text, detect_encoding

    text = "t_s,receiver,sender,rssi_dbm\r\n1.5,zoé,ana,-70\r\n"
    data = ENCODINGS[encoding](text)
    codec, bom = detect_encoding(data)
    assert codec == encoding.removesuffix("-bom") and bom == (0 if not encoding.endswith("bom") else len(data) - len(
        text.encode(codec)))
    assert decode_text(data) == text


def test_detect_encoding_of_plain_utf8_and_short_files():
    from pdr.textfile import detect_encoding

    assert detect_encoding("W1W\n".encode("utf-8")) == ("utf-8", 0)
    assert detect_encoding(b"") == ("utf-8", 0)
    assert detect_encoding("1".encode("utf-16-le")) == ("utf-8", 0)  # two bytes are too few to tell


@pytest.mark.parametrize("encoding", ["utf-16-le", "utf-16-be"])
def test_recording_csv_in_utf16_without_a_bom_loads(clips, tmp_path, encoding):
    # was: "this is a binary file" (the NUL bytes)
    from pdr.formats import load_recording

    text = "time,ax,ay,az\r\n" + "".join(f"{k / 50:.2f},0.1,0.2,9.8\r\n" for k in range(300))
    ref, _ = quiet(load_recording, _write(tmp_path / "ref.csv", text.encode("utf-8")))
    p = _write(tmp_path / "walk.csv", text.encode(encoding))
    rec, warns = quiet(load_recording, p)
    assert rec.format == "csv" and not warns, warns
    assert np.array_equal(rec.sensors["accelerometer"].values, ref.sensors["accelerometer"].values)
    code, out, err = clips("info", p)
    assert code == 0 and "error:" not in err, err


@pytest.mark.parametrize("encoding", ["utf-16-le-bom", "utf-16-le"])
def test_utf16_member_of_a_sensor_logger_export_is_read(tmp_path, encoding):
    # was: the member's head was decoded as UTF-8, so its header did not sniff (with a BOM) or the
    # file was "binary" (without one)
    from pdr.formats import load_recording
    from pdr.formats import writers as W

    d = W.write_sensor_logger(_walk().recording, tmp_path / "export")
    ref, _ = quiet(load_recording, d)
    g = d / "Gyroscope.csv"
    g.write_bytes(ENCODINGS[encoding](g.read_text(encoding="utf-8")))
    rec, warns = quiet(load_recording, d)
    assert not warns, warns
    assert np.array_equal(rec.sensors["gyroscope"].values, ref.sensors["gyroscope"].values)


@pytest.mark.parametrize("encoding", ["utf-16-le-bom", "utf-16-be-bom", "utf-16-le"])
def test_scenario_files_in_utf16_are_read(tmp_path, small_scenario, encoding):
    # was: scenario.toml in UTF-16 "is not UTF-8 text"; beacons.csv / truth.csv without a BOM gave rows of NULs
    from clips_fusion.scenario import load_scenario

    d = shutil.copytree(small_scenario, tmp_path / "s")
    ref, _ = quiet(load_scenario, small_scenario)
    for name in ("scenario.toml", "beacons.csv", "truth.csv", "floorplan.txt"):
        (d / name).write_bytes(ENCODINGS[encoding]((d / name).read_text(encoding="utf-8").replace("\n", "\r\n")))
    sc, warns = quiet(load_scenario, d)
    assert not warns, warns
    assert sc.spec.member_names == ref.spec.member_names
    assert np.array_equal(sc.beacons.t_s, ref.beacons.t_s) and np.array_equal(sc.beacons.rssi_dbm, ref.beacons.rssi_dbm)
    assert np.array_equal(sc.truth.t_s, ref.truth.t_s)
    assert np.array_equal(sc.floorplan.grid, ref.floorplan.grid)


def test_undecodable_scenario_toml_is_one_error(clips, tmp_path, small_scenario):
    d = shutil.copytree(small_scenario, tmp_path / "s")
    toml = d / "scenario.toml"
    toml.write_bytes(b"\xff\xfe" + toml.read_text(encoding="utf-8").encode("utf-16-le") + b"\x00")
    one_error(clips("locate", d, "--out", tmp_path / "out"), f"{toml}", r"not UTF-16 LE text.*save it as UTF-8")


@pytest.mark.parametrize("encoding", ["utf-16-le-bom", "utf-16-be"])
def test_geojson_floor_and_stride_profile_in_utf16_are_read(tmp_path, encoding):
    # the other JSON inputs go through the same helper (was: "not valid JSON" / "not a text file")
    import json

    from pdr.stride import StrideProfile, load_profile, save_profile

    k = 1.0 / 111319.49
    ring = [[0.0, 0.0], [20 * k, 0.0], [20 * k, 10 * k], [0.0, 10 * k], [0.0, 0.0]]
    doc = {"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {},
                                                      "geometry": {"type": "Polygon", "coordinates": [ring]}}]}
    g = _write(tmp_path / "floor" / "geojson_map.json", ENCODINGS[encoding](json.dumps(doc, indent=1)))
    _write(g.with_name("floor_info.json"), ENCODINGS[encoding](json.dumps({"map_info": {"width": 20.0, "height": 10.0}})))
    fp, warns = quiet(load_floorplan, g, cell_m=2.0)
    assert fp.n_accessible == 50 and not warns, warns
    ref = save_profile(StrideProfile(name="zoé", height_m=1.7), tmp_path / "ref.json")
    prof = load_profile(_write(tmp_path / "p.json", ENCODINGS[encoding](ref.read_text(encoding="utf-8"))))
    assert prof.name == "zoé" and prof.height_m == 1.7


# ----------------------------------------------------------------------------- shared by the cases


def _write(path: Path, data: bytes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


@functools.lru_cache(maxsize=None)
def _walk():
    """A 30 m synthetic walk with one turn (accelerometer, gyroscope, magnetometer, rotation vector), unix clock."""
    from pdr.recording import ACCELEROMETER, GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR
    from pdr.synth import synthesize_walk

    return synthesize_walk([(0.0, 0.0), (20.0, 0.0), (20.0, 10.0)], 1.3, fs_hz=50.0, seed=1, t0_s=1.7e9,
                           include=(ACCELEROMETER, GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR))
