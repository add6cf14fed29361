"""A scenario member logged as a generic CSV: ``columns`` / ``units`` in its ``[[members]]`` table
(``clips pdr --columns / --units`` in scenario.toml), and the loaders' advice worded as member keys."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from test_scenario import LOADERS, TOML, fake_recording, make_folder

from clips_fusion.scenario import _default_load_recording, load_scenario, member_key_wording
from pdr.errors import ClipsWarning, ScenarioError

COLUMNS = 'columns = "time=ms,accelerometer.x=A1,accelerometer.y=A2,accelerometer.z=A3"'


def odd_csv(path, t0_s=0.0, t1_s=100.0, rate_hz=50.0):
    """An accelerometer in g, a time column in ms, columns no reader would recognise (A1 A2 A3)."""
    t = np.arange(t0_s, t1_s, 1.0 / rate_hz)
    z = 1.0 + 0.2 * np.sin(2 * np.pi * 1.8 * t)  # stepping at 1.8 Hz
    rows = "\n".join(f"{ti * 1000:.1f},0.01,0.02,{zi:.5f}" for ti, zi in zip(t, z))
    path.write_text("ms,A1,A2,A3\n" + rows + "\n")


def real_or_fake(path, fmt=None, **overrides):
    """The project's loader for member a's real file, the two-number fake for b.rec."""
    return fake_recording(path) if path.suffix == ".rec" else _default_load_recording(path, fmt, **overrides)


LOAD = dict(load_recording=real_or_fake, load_floorplan=LOADERS["load_floorplan"])


def with_member_a(extra: str, recording="a.csv") -> str:
    """TOML with member a's table reading ``recording`` and the lines ``extra``."""
    return TOML.replace('recording = "a.rec"', f'recording = "{recording}"\n{extra}')


def problems_of(folder, **loaders) -> str:
    with pytest.raises(ScenarioError) as ei:
        load_scenario(folder, **loaders)
    return "\n".join(ei.value.problems)


@pytest.mark.parametrize("extra", [
    COLUMNS + '\nunits = "time=ms,accelerometer=g"',
    'columns = {time = "ms", accelerometer = {x = "A1", y = "A2", z = "A3"}}\nunits = {time = "ms", accelerometer = "g"}',
    'columns = {time = "ms", accelerometer.x = "A1", accelerometer.y = "A2", accelerometer.z = "A3"}\n'
    'units = {time = "ms", accelerometer = "g"}',
    'columns = {time = "ms", x = "A1", y = "A2", z = "A3"}\nunits = "time=ms,accelerometer=g"',
])
def test_a_generic_csv_member_is_read_with_its_columns_and_units(tmp_path, extra):
    folder = make_folder(tmp_path, toml=with_member_a(extra))
    odd_csv(folder / "a.csv")
    with warnings.catch_warnings():
        warnings.simplefilter("error", ClipsWarning)  # units stated: nothing guessed
        sc = load_scenario(folder, **LOAD)
    acc = sc.recordings["a"].sensors["accelerometer"]
    assert acc.t_s[0] == pytest.approx(0.0) and acc.t_s[-1] == pytest.approx(100.0 - 0.02)
    assert np.median(np.linalg.norm(acc.values, axis=1)) == pytest.approx(9.81, rel=0.02)  # g -> m/s²
    assert sc.spec.members[0].columns is not None and sc.spec.members[1].columns is None


def test_without_columns_the_advice_is_the_member_table_and_guessed_units_say_the_key(tmp_path):
    folder = make_folder(tmp_path, toml=with_member_a(""))
    odd_csv(folder / "a.csv")
    text = problems_of(folder, **LOAD)
    assert "--" not in text and 'format = "NAME" in its [[members]] table (line 9)' in text
    folder = make_folder(tmp_path, toml=with_member_a(COLUMNS))  # units not given: guessed, with a warning
    with pytest.warns(ClipsWarning) as rec:
        load_scenario(folder, **LOAD)
    said = [str(w.message) for w in rec if "a.csv" in str(w.message)]
    assert any('units = "time=ms" in its [[members]] table (line 9)' in m for m in said), said
    assert any('units = "accelerometer=g" (or m/s2) in its [[members]] table (line 9)' in m for m in said), said
    assert not any("--units" in m for m in said)


@pytest.mark.parametrize("extra, why", [
    ('columns = "time=ms,x=A1,y=A2"', "without axis z"),
    ('columns = "time=ms,velocity.x=A1"', "unknown sensor 'velocity'"),
    ('columns = "time ms"', "not KEY=VALUE"),
    ("columns = 5", 'must be a string like "time=ts,x=ax,y=ay,z=az"'),
    ("columns = {}", "must be a string like"),
    ('columns = " "', "is empty"),
    ('units = ""', "is empty"),
    ('units = "time=hours"', "time='hours' is not one of"),
    ("units = {time = 3}", 'must be a string like "time=ms,accelerometer=g"'),
    ('units = {time = "ms", accelerometer = {x = "g"}}', "must be a string like"),
])
def test_a_wrong_column_or_unit_map_is_one_problem_on_its_table_line(tmp_path, extra, why):
    """The map is checked with scenario.toml, before any file is read: one problem on the member's
    line, and no second one from reading the file without it."""
    folder = make_folder(tmp_path, toml=with_member_a(extra))
    odd_csv(folder / "a.csv")
    read = []
    text = problems_of(folder, load_recording=lambda p, f=None, **kw: read.append(p) or fake_recording(folder / "b.rec"),
                       load_floorplan=LOADERS["load_floorplan"])
    assert why in text and "scenario.toml:9: members[0]." in text
    assert len(text.splitlines()) == 1 and "--" not in text
    assert [p.name for p in read] == ["b.rec"]  # member a's file was not read without its map


def test_columns_for_a_known_format_say_to_drop_them(tmp_path):
    from pdr.formats.writers import write_recording
    from pdr.synth import synthesize_walk

    walk = synthesize_walk([(0.0, 0.0), (20.0, 0.0)], seed=1)
    write_recording(walk.recording, tmp_path / "a.txt", "ilc")
    folder = make_folder(tmp_path, toml=with_member_a(COLUMNS, recording="a.txt"))
    text = problems_of(folder, **LOAD)
    assert "drop columns / units in its [[members]] table (line 9)" in text
    assert 'set format = "csv"' in text and "--" not in text


def test_loaders_with_the_two_argument_signature_still_work(tmp_path):
    """A replacement loader (tests, tools) that takes (path, format) is called that way when no
    member gives a column or unit map, and with the maps as keywords when one does."""
    calls = []

    def loader(path, fmt=None, **kw):
        calls.append((path.name, fmt, kw))
        return fake_recording(path if path.suffix == ".rec" else path.with_name("b.rec"))

    load_scenario(make_folder(tmp_path), load_recording=lambda p, f=None: loader(p, f),
                  load_floorplan=LOADERS["load_floorplan"])
    folder = make_folder(tmp_path, toml=with_member_a(COLUMNS + '\nformat = "csv"'))
    (folder / "a.csv").write_text("")
    load_scenario(folder, load_recording=loader, load_floorplan=LOADERS["load_floorplan"])
    assert calls[-2][0] == "a.csv" and calls[-2][1] == "csv"
    assert calls[-2][2]["columns"]["accelerometer.x"] == "A1" and calls[-2][2]["units"] is None
    assert calls[-1] == ("b.rec", None, {})


@pytest.mark.parametrize("message, expected", [
    ("cannot tell the format; pass --format NAME, one of: a, b",
     'cannot tell the format; set format = "NAME" in its [[members]] table (line 4), one of: a, b'),
    ("taken as ms; say --units time=ms to be sure", 'taken as ms; say units = "time=ms" in its [[members]] table (line 4) to be sure'),
    ("pass --columns time=t,x=...,y=...,z=...", 'pass columns = "time=t,x=...,y=...,z=..." in its [[members]] table (line 4)'),
    ("check the units (--units) or the column mapping (--columns)", "check the units (units) or the column mapping (columns)"),
    ("read it as a generic CSV (--format csv --columns ...)",
     'read it as a generic CSV (format = "csv" and columns = "..." in its [[members]] table (line 4))'),
    ("no advice here", "no advice here"),
])
def test_member_key_wording(message, expected):
    assert member_key_wording(message, 4) == expected
