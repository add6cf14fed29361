"""Scenario members with several consecutive recordings, and a member's known entry point."""

from __future__ import annotations

import numpy as np
import pytest

from clips_fusion.scenario import load_scenario, parse_scenario_toml, scenario_toml_text
from pdr.errors import ScenarioError

from test_scenario import LOADERS, TOML, make_folder

PARTS = TOML.replace('recording = "b.rec"\noffset_s = 5.0', 'recording = ["b.rec", "c.rec"]\noffset_s = [5.0, 110.0]')


def test_member_with_two_recordings(tmp_path):
    folder = make_folder(tmp_path, toml=PARTS, recs={"a": (0, 100), "b": (-5, 95), "c": (0, 30)})
    sc = load_scenario(folder, **LOADERS)
    b = sc.spec.members[1]
    assert b.recording.name == "b.rec" and b.offset_s == 5.0
    assert [(p.name, o) for p, o in b.segments] == [("b.rec", 5.0), ("c.rec", 110.0)]
    assert [r.source.endswith(n) for (r, _), n in zip(sc.member_recordings("b"), ("b.rec", "c.rec"))] == [True, True]
    assert sc.member_span_s("b") == (0.0, 140.0)  # first file's start .. last file's end, scenario clock
    assert sc.spec.members[0].segments == ((sc.spec.members[0].recording, 0.0),)


def test_recordings_must_follow_each_other(tmp_path):
    toml = PARTS.replace("offset_s = [5.0, 110.0]", "offset_s = [5.0, 50.0]")
    folder = make_folder(tmp_path, toml=toml, recs={"a": (0, 100), "b": (-5, 95), "c": (0, 30)})
    with pytest.raises(ScenarioError) as ei:
        load_scenario(folder, **LOADERS)
    assert any("recording 2 starts at scenario time 50.0 s, before recording 1 ends (100.0 s)" in p
               for p in ei.value.problems), ei.value.problems


def test_missing_second_recording_is_reported(tmp_path):
    folder = make_folder(tmp_path, toml=PARTS, recs={"a": (0, 100), "b": (-5, 95)})
    with pytest.raises(ScenarioError) as ei:
        load_scenario(folder, **LOADERS)
    assert any("recording 2 of 2" in p and "c.rec does not exist" in p for p in ei.value.problems)


@pytest.mark.parametrize("rec, off, message", [
    ('["b.rec", "c.rec"]', "[1.0]", "offset_s has 1 values but recording names 2 files"),
    ('"b.rec"', "[1.0, 2.0]", "is a list but recording names one file"),
    ("[]", "0.0", "name at least one recording file"),
])
def test_bad_recording_lists(tmp_path, rec, off, message):
    toml = TOML.replace('recording = "b.rec"\noffset_s = 5.0', f"recording = {rec}\noffset_s = {off}")
    with pytest.raises(ScenarioError) as ei:
        parse_scenario_toml(toml, tmp_path / "scenario.toml")
    assert any(message in p for p in ei.value.problems), ei.value.problems


def test_one_offset_for_every_recording(tmp_path):
    toml = TOML.replace('recording = "b.rec"\noffset_s = 5.0', 'recording = ["b.rec", "c.rec"]\noffset_s = 5.0')
    spec = parse_scenario_toml(toml, tmp_path / "scenario.toml")
    assert [o for _, o in spec.members[1].segments] == [5.0, 5.0]


def test_toml_text_round_trip_of_lists(tmp_path):
    text = scenario_toml_text({"name": "x", "floorplan": "p.txt", "tx_power_dbm": 20.0, "beacons": "b.csv"},
                              [{"name": "m", "recording": ["a.rec", "b.rec"], "offset_s": [0.0, 60.5],
                                "start_xy_m": [3.0, 1.0]}])
    spec = parse_scenario_toml(text, tmp_path / "scenario.toml")
    m = spec.members[0]
    assert [(p.name, o) for p, o in m.segments] == [("a.rec", 0.0), ("b.rec", 60.5)]
    assert m.start_xy_m == (3.0, 1.0)


def test_entry_point_must_be_accessible(tmp_path):
    toml = TOML.replace('name = "a"\n', 'name = "a"\nstart_xy_m = [7.0, 5.0]\n')  # the grid's empty middle
    with pytest.raises(ScenarioError) as ei:
        load_scenario(make_folder(tmp_path, toml=toml), **LOADERS)
    assert any("start_xy_m = [7, 5] lies on no accessible cell" in p for p in ei.value.problems), ei.value.problems


@pytest.mark.parametrize("value", ['"here"', "[1.0]", "[1.0, true]", "[1.0, nan]"])
def test_entry_point_must_be_two_numbers(tmp_path, value):
    toml = TOML.replace('name = "a"\n', f'name = "a"\nstart_xy_m = {value}\n')
    with pytest.raises(ScenarioError, match="1 problem") as ei:
        parse_scenario_toml(toml, tmp_path / "scenario.toml")
    assert any("start_xy_m" in p and "must be two numbers [x, y]" in p for p in ei.value.problems)


def test_entry_point_loads(tmp_path):
    toml = TOML.replace('name = "a"\n', 'name = "a"\nstart_xy_m = [1.0, 1.0]\n')
    sc = load_scenario(make_folder(tmp_path, toml=toml), **LOADERS)
    assert sc.spec.members[0].start_xy_m == (1.0, 1.0) and sc.spec.members[1].start_xy_m is None
    assert np.isfinite(sc.spec.members[0].start_xy_m).all()
