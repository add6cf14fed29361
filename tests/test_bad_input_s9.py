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
from conftest import SMALL_PLAN_TEXT, scenario_problems
from pdr.errors import ClipsWarning, FloorplanError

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


# ============================================================================= 2. clocks


def _scale_beacons(d: Path, factor: float) -> None:
    lines = (d / "beacons.csv").read_text(encoding="utf-8").splitlines()
    rows = [ln.split(",", 1) for ln in lines[1:]]
    (d / "beacons.csv").write_text("\n".join([lines[0]] + [f"{float(t) * factor:.3f},{rest}" for t, rest in rows]) + "\n")


def _scenario_errors(result) -> list[str]:
    code, out, err = result
    assert code == 2 and "Traceback" not in err, (code, err)
    return [ln for ln in err.splitlines() if ln.startswith("error:")]


def test_beacons_in_milliseconds_are_named_as_such(clips, tmp_path, small_scenario):
    # was: one "the clocks do not overlap; set offset_s" per member, which would not have fixed it
    d = shutil.copytree(small_scenario, tmp_path / "s")
    _scale_beacons(d, 1000.0)
    problems = scenario_problems(d)
    assert len(problems) == 1, problems  # one for the log, not one per member
    assert problems[0].startswith(f"{d / 'beacons.csv'}: beacon times "), problems[0]
    assert re.search(r"beacon times [\d.e+]+…[\d.e+]+ s do not overlap the members' recordings \([-\d.e+]+…[\d.e+]+ s\); "
                     r"they look like milliseconds: divide t_s by 1000", problems[0]), problems[0]
    errors = _scenario_errors(clips("locate", d, "--out", tmp_path / "out", "--no-figures", "--quiet"))
    assert any(e.startswith(f"error: {d / 'beacons.csv'}: beacon times") and e.endswith("divide t_s by 1000")
               for e in errors), errors
    assert not (tmp_path / "out").exists()  # a suggestion: nothing converted, nothing run


def test_unix_millisecond_beacons_against_unix_second_recordings(tmp_path, small_scenario):
    # the same on a unix clock: the scenario clock made ana's phone's (her offset_s 0, the others' moved
    # with it), the beacons on it in unix milliseconds
    d = shutil.copytree(small_scenario, tmp_path / "s")
    toml = d / "scenario.toml"
    offsets = [float(x) for x in re.findall(r"offset_s = (\S+)", toml.read_text())]
    moved = iter(off - offsets[0] for off in offsets)
    toml.write_text(re.sub(r"offset_s = \S+", lambda m: f"offset_s = {next(moved)!r}", toml.read_text()))
    lines = (d / "beacons.csv").read_text().splitlines()
    t0 = -offsets[0]  # scenario time 0 on ana's unix clock
    (d / "beacons.csv").write_text("\n".join([lines[0]] + [f"{(float(ln.split(',')[0]) + t0) * 1000:.0f},"
                                                           + ln.split(",", 1)[1] for ln in lines[1:]]) + "\n")
    problems = scenario_problems(d)
    ms = [p for p in problems if "they look like milliseconds: divide t_s by 1000" in p]
    assert len(ms) == 1 and re.search(r"beacon times 1\.765e\+12…1\.765e\+12 s .* \(1\.765e\+09…1\.765e\+09 s\)", ms[0]), problems
    assert not any("the clocks do not overlap" in p for p in problems), problems


def test_beacons_in_seconds_against_recordings_in_milliseconds():
    from clips_fusion.scenario import check_clock_overlap

    spans = {"a": (1.7e12, 1.7e12 + 60e3), "b": (1.7e12 + 5e3, 1.7e12 + 70e3)}
    beacons = {"a": (1.7e9 + 6.0, 1.7e9 + 59.0), "b": (1.7e9 + 6.0, 1.7e9 + 59.0)}
    problems = check_clock_overlap(spans, beacons, "scenario.toml", beacons_path="beacons.csv")
    assert len(problems) == 1, problems
    assert problems[0].startswith("beacons.csv: beacon times 1.7e+09…1.7e+09 s do not overlap"), problems[0]
    assert "the recordings look like milliseconds" in problems[0] and "multiply t_s by 1000" in problems[0], problems[0]


def test_clocks_apart_by_other_factors_keep_the_offset_hint():
    from clips_fusion.scenario import check_clock_overlap

    spans = {"a": (0.0, 60.0), "b": (0.0, 60.0)}
    for beacons in ({"a": (600.0, 650.0), "b": (600.0, 650.0)},  # ten times: no unit
                    {"a": (6000.0, 55000.0), "b": (30.0, 50.0)}):  # a in ms, b in s: not the log's unit
        problems = check_clock_overlap(spans, beacons, "scenario.toml", beacons_path="beacons.csv")
        assert problems and not any("milliseconds" in p for p in problems), problems
        assert all("the clocks do not overlap; set offset_s" in p for p in problems), problems


def test_unix_beacons_against_a_relative_recording_suggest_the_offset(tmp_path, small_scenario):
    # recordings on unix time, beacons on the scenario clock, offset_s missing: the hint gives a value
    d = shutil.copytree(small_scenario, tmp_path / "s")
    toml = d / "scenario.toml"
    offsets = [float(x) for x in re.findall(r"offset_s = (\S+)", toml.read_text())]
    toml.write_text(re.sub(r"offset_s = \S+\n", "", toml.read_text()))
    problems = [p for p in scenario_problems(d) if "its beacons are at" in p]
    assert len(problems) == 3, problems
    for p, true in zip(problems, offsets):
        m = re.search(r"offset_s = (-?[\d.]+) would start the recording at its first beacon", p)
        assert m, p
        assert abs(float(m.group(1)) - true) < 15.0, (p, true)  # the first beacon is a few seconds in


def _fake_recording(path, fmt=None):
    """A 'recording' file holding its start and end time: a 20 Hz accelerometer stepping at 1.8 Hz."""
    from pdr.recording import ACCELEROMETER, Recording, SensorSeries

    t0, t1 = (float(v) for v in Path(path).read_text().split())
    t = np.linspace(t0, t1, int(round((t1 - t0) * 20)) + 1)
    acc = np.column_stack([np.zeros_like(t), np.zeros_like(t), 9.81 + np.sin(2 * np.pi * 1.8 * (t - t0))])
    return Recording({ACCELEROMETER: SensorSeries(t, acc)}, format="fake", source=str(path))


def _fake_scenario(d: Path, spans: dict, beacon_t_s) -> Path:
    d.mkdir()
    members = "".join(f'[[members]]\nname = "{n}"\nrecording = "{n}.rec"\n\n' for n in spans)
    (d / "scenario.toml").write_text('name = "t"\nfloorplan = "plan.txt"\ncell_m = 2.0\ntx_power_dbm = 20.0\n'
                                     f'alpha_db = 10.0\nbeacons = "beacons.csv"\n\n{members}')
    (d / "plan.txt").write_text("1111\n1001\n1111\n")
    for n, (a, b) in spans.items():
        (d / f"{n}.rec").write_text(f"{a} {b}")
    names = list(spans)
    rows = [f"{t:.3f},{names[k % 2]},{names[(k + 1) % 2]},-60" for k, t in enumerate(beacon_t_s)]
    (d / "beacons.csv").write_text("t_s,receiver,sender,rssi_dbm\n" + "\n".join(rows) + "\n")
    return d


def test_millisecond_beacons_that_overlap_by_chance_are_hinted_in_the_warning(tmp_path):
    # relative clocks from 0: beacons at 0.04 .. 59 s written in ms (40 .. 59,000) overlap the 60 s
    # recordings, so there is no error, only the warning that beacons lie beyond them; it says why
    from clips_fusion.scenario import load_scenario

    t = np.r_[0.04, np.arange(1.0, 60.0, 2.0)]
    loaders = dict(load_recording=_fake_recording)
    d = _fake_scenario(tmp_path / "ms", {"a": (0.0, 60.0), "b": (0.0, 60.0)}, t * 1000.0)
    _, warns = quiet(load_scenario, d, **loaders)
    beyond = [w for w in warns if "beyond" in w]
    assert len(beyond) == 1 and beyond[0].startswith(f"{d / 'beacons.csv'}: beacon times 40…5.9e+04 s"), warns
    assert "they look like milliseconds: divide t_s by 1000" in beyond[0], beyond
    _, warns = quiet(load_scenario, _fake_scenario(tmp_path / "s", {"a": (0.0, 60.0), "b": (0.0, 60.0)}, t), **loaders)
    assert not any("beyond" in w or "milliseconds" in w for w in warns), warns
    # beacons beyond a recording for another reason keep the plain per-member warning
    _, warns = quiet(load_scenario, _fake_scenario(tmp_path / "late", {"a": (0.0, 60.0), "b": (0.0, 60.0)},
                                                   np.r_[t, 90.0]), **loaders)
    assert any("beyond its recording" in w for w in warns) and not any("milliseconds" in w for w in warns), warns


# ============================================================================= 3. damaged files of exports

# format: (optional file, what the recording loses without it, the required accelerometer file)
EXPORTS = {
    "sensor_logger": ("Gyroscope.csv", "gyroscope", "TotalAcceleration.csv"),
    "phyphox": ("Gyroscope.csv", "gyroscope", "Accelerometer.csv"),
    "oxford": ("stepcounter.csv", "foot-switch step times", "accelerometer.csv"),
}
DAMAGES = {
    "binary": lambda data: bytes(range(256)) * 16,
    "cut in its header": lambda data: data[:7],
    "wrong columns": lambda data: b"foo,bar\n" + b"1,2\n" * 200,
    "half its rows garbled": lambda data: b"\n".join(ln if k % 2 or k == 0 else b"x,y,z,w,v"
                                                      for k, ln in enumerate(data.split(b"\n"))),
    "bad CRC": None,  # a zip member whose stored bytes no longer match their CRC-32
}
CASES = [(fmt, box, damage) for fmt in EXPORTS for box in (("folder", "zip") if fmt != "oxford" else ("folder",))
         for damage in DAMAGES if damage != "bad CRC" or box == "zip"]


def _export(fmt: str, tmp_path: Path, box: str) -> Path:
    from pdr.formats import writers as W

    rec = _walk().recording
    if fmt == "oxford":
        return W.write_oxford(rec, tmp_path / "Pixel_Test_Hard_InHand_1", step_times_s=_walk().step_times_s)
    write = W.write_sensor_logger if fmt == "sensor_logger" else W.write_phyphox
    return write(rec, tmp_path / (f"{fmt}.zip" if box == "zip" else fmt))


def _damage(path: Path, member: str, damage: str) -> str:
    """Damage ``member`` of a folder or zip export in place; returns the label messages give it."""
    import zipfile

    if path.is_dir():
        f = path / member
        f.write_bytes(DAMAGES[damage](f.read_bytes()))
        return str(f)
    with zipfile.ZipFile(path) as z:
        files = {i.filename: z.read(i) for i in z.infolist()}
    name = next(n for n in files if n.rsplit("/", 1)[-1] == member)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED) as z:
        for n, data in files.items():
            z.writestr(n, DAMAGES[damage](data) if n == name and damage != "bad CRC" else data)
    if damage == "bad CRC":
        raw = bytearray(path.read_bytes())
        with zipfile.ZipFile(path) as z:
            info = z.getinfo(name)
        k = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra) + info.compress_size // 2
        raw[k] ^= 0xFF
        path.write_bytes(bytes(raw))
    return f"{path}!{name}"


@pytest.mark.parametrize("fmt, box, damage", CASES)
def test_a_damaged_optional_file_of_an_export_is_a_warning(clips, tmp_path, fmt, box, damage):
    # was: an error (Sensor Logger, Oxford), or the sensor silently missing (phyphox)
    from pdr.formats import load_recording

    member, lost, _ = EXPORTS[fmt]
    path = _export(fmt, tmp_path, box)
    ref, _ = quiet(load_recording, path)
    label = _damage(path, member, damage)
    rec, warns = quiet(load_recording, path)
    skipped = [w for w in warns if f"{member} skipped, no {lost}: " in w]
    assert len(skipped) == 1 and re.match(rf"{re.escape(label)}(:\d+)?: ", skipped[0]), warns
    assert rec.format == ref.format
    if fmt == "oxford":
        assert rec.truth.step_times_s is None and ref.truth.step_times_s is not None
    else:
        assert lost not in rec.sensors and lost in ref.sensors
    for name in rec.sensors:  # everything else as before
        assert np.array_equal(rec.sensors[name].values, ref.sensors[name].values), name
    assert set(ref.sensors) - set(rec.sensors) == (set() if fmt == "oxford" else {lost})
    code, _, err = clips("info", path)
    assert code == 0 and "Traceback" not in err and "error:" not in err, err
    assert re.search(rf"^warning: {re.escape(label)}(:\d+)?: {re.escape(member)} skipped, no {lost}: ", err, re.M), err


@pytest.mark.parametrize("fmt, box, damage", CASES)
def test_a_damaged_accelerometer_file_of_an_export_is_an_error(clips, tmp_path, fmt, box, damage):
    _, _, member = EXPORTS[fmt]
    path = _export(fmt, tmp_path, box)
    label = _damage(path, member, damage)
    why = {"binary": r"binary file", "bad CRC": r"cannot read this member of the zip archive"}.get(damage, r".")
    one_error(clips("info", path), label, why)
    one_error(clips("pdr", path, "--out", tmp_path / "out"), label, why)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("box", ["folder", "zip"])
def test_sensor_logger_linear_acceleration_is_required_only_without_total_acceleration(clips, tmp_path, box):
    # Accelerometer.csv (gravity excluded) is the step sensor of an export without TotalAcceleration.csv
    import zipfile

    path = _export("sensor_logger", tmp_path, box)
    label = _damage(path, "Accelerometer.csv", "binary")
    code, _, err = clips("info", path)
    assert code == 0 and re.search(rf"^warning: {re.escape(label)}: Accelerometer.csv skipped, no linear_acceleration",
                                   err, re.M), err
    if box == "folder":
        (path / "TotalAcceleration.csv").unlink()
    else:
        with zipfile.ZipFile(path) as z:
            files = {n: z.read(n) for n in z.namelist() if not n.endswith("TotalAcceleration.csv")}
        with zipfile.ZipFile(path, "w") as z:
            for n, data in files.items():
                z.writestr(n, data)
    one_error(clips("info", path), label, r"binary file")


def test_one_encrypted_member_stays_an_error_of_the_archive(clips, tmp_path):
    # a password is the archive's problem, not one damaged file: never "skipped"
    import io
    import zipfile

    from pdr.formats import writers as W

    data = bytearray(W.sensor_logger_zip_bytes(_walk().recording))
    infos = {i.filename: i for i in zipfile.ZipFile(io.BytesIO(bytes(data))).infolist()}
    data[infos["Gyroscope.csv"].header_offset + 6] |= 0x1  # the local header's "encrypted" flag
    k = data.find(b"PK\x01\x02")
    while k >= 0:  # and the central directory's entry of Gyroscope.csv
        n = int.from_bytes(data[k + 28:k + 30], "little")
        if bytes(data[k + 46:k + 46 + n]) == b"Gyroscope.csv":
            data[k + 8] |= 0x1
        k = data.find(b"PK\x01\x02", k + 4)
    p = _write(tmp_path / "locked.zip", bytes(data))
    code, _, err = clips("info", p)
    assert "skipped" not in err, err
    one_error((code, "", err), f"{p}!Gyroscope.csv", r"the zip archive is password-protected")


@pytest.mark.parametrize("fmt", ["sensor_logger", "phyphox"])
def test_absurd_values_in_an_optional_file_stay_an_error(clips, tmp_path, fmt):
    # not damage but wrong units (9999 rad/s): the file parses, and the user has to know
    path = _export(fmt, tmp_path, "folder")
    g = path / "Gyroscope.csv"
    lines = g.read_text(encoding="utf-8").splitlines()
    n_time = 2 if fmt == "sensor_logger" else 1
    g.write_text("\n".join(lines[:1] + [",".join(ln.split(",")[:n_time] + ["9999"] * 3) for ln in lines[1:]]) + "\n")
    one_error(clips("info", path), f"{g}:2", r"absurd gyroscope magnitude")


def test_a_damaged_metadata_txt_of_an_oxford_folder_is_a_warning(clips, tmp_path):
    path = _export("oxford", tmp_path, "folder")
    label = _damage(path, "metadata.txt", "binary")
    code, out, err = clips("info", path, "--json")
    assert code == 0 and re.search(rf"^warning: {re.escape(label)}: metadata.txt skipped, no sensor name: this is a "
                                   "binary file", err, re.M), err
    assert "sensor" not in __import__("json").loads(out)["meta"]


def test_a_phyphox_csv_that_names_no_sensor_is_still_ignored(tmp_path):
    # notes or another app's CSV beside the sensors are not "damaged sensor files"
    from pdr.formats import load_recording

    path = _export("phyphox", tmp_path, "folder")
    (path / "notes.csv").write_text("where,when\nstairs,10:00\n")
    (path / "Location.header_only.csv").write_bytes(bytes(range(256)))
    _, warns = quiet(load_recording, path)
    assert not any("skipped" in w for w in warns), warns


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


def test_a_sniffed_head_cut_inside_a_utf8_character_stays_utf8(tmp_path):
    """The loaders sniff the first bytes of a file; a limit that cuts a multi-byte UTF-8 character
    (µ in a header) must not make the whole head Latin-1 ('x (ÂµT)')."""
    from pdr.formats import _common as C

    p = tmp_path / "a.csv"
    p.write_bytes(("x (µT),y\n" * 3).encode())
    heads = [C.head_text(p, n) for n in range(3, 12)]
    assert all("Â" not in h for h in heads)
    assert heads[2] == "x (µ" and heads[1] == "x ("
