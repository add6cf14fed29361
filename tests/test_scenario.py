"""Scenario folders: parsing, validation (every problem at once), beacon rounds, truth interpolation."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from clips_fusion.floorplan import parse_text_grid
from clips_fusion.scenario import (
    BeaconLog,
    TruthLog,
    check_beacon_members,
    check_clock_overlap,
    check_truth_accessible,
    group_rounds,
    load_scenario,
    parse_beacons_csv,
    parse_scenario_toml,
    parse_truth_csv,
)
from pdr.errors import ClipsWarning, ScenarioError
from pdr.recording import ACCELEROMETER, Recording, SensorSeries

GRID = """\
1111111
1000001
1000001
1000001
1111111
"""

TOML = """\
name = "t"
floorplan = "plan.txt"
cell_m = 2.0
tx_power_dbm = 20.0
alpha_db = 10.0
beacons = "beacons.csv"
truth = "truth.csv"

[[members]]
name = "a"
recording = "a.rec"

[[members]]
name = "b"
recording = "b.rec"
offset_s = 5.0
"""


def fake_recording(path, fmt=None):
    """A 'recording' file holds two numbers: start and end time."""
    t0, t1 = (float(v) for v in open(path).read().split())
    t = np.linspace(t0, t1, int(round((t1 - t0) * 20)) + 1)  # 20 Hz
    acc = np.column_stack([np.zeros_like(t), np.zeros_like(t), 9.81 + np.sin(2 * np.pi * 1.8 * (t - t0))])
    return Recording({ACCELEROMETER: SensorSeries(t, acc)}, format="fake", source=str(path))


def fake_floorplan(path, cell_m):
    return parse_text_grid(open(path).read(), cell_m=cell_m)


LOADERS = dict(load_recording=fake_recording, load_floorplan=fake_floorplan)


def make_folder(tmp_path, toml=TOML, beacons=None, truth=None, recs=None):
    (tmp_path / "scenario.toml").write_text(toml)
    (tmp_path / "plan.txt").write_text(GRID)
    for name, span in (recs or {"a": (0, 100), "b": (-5, 95)}).items():
        (tmp_path / f"{name}.rec").write_text(f"{span[0]} {span[1]}")
    (tmp_path / "beacons.csv").write_text(
        beacons if beacons is not None else "t_s,receiver,sender,rssi_dbm\n1.0,a,b,-60\n1.5,b,a,-61\n3.0,a,b,-70\n"
    )
    (tmp_path / "truth.csv").write_text(truth if truth is not None else "t_s,member,x_m,y_m\n0,a,1,1\n10,a,9,1\n0,b,1,3\n")
    return tmp_path


def test_good_scenario_loads(tmp_path):
    sc = load_scenario(make_folder(tmp_path), **LOADERS)
    assert sc.spec.member_names == ("a", "b")
    assert sc.spec.members[1].offset_s == 5.0
    assert sc.member_span_s("b") == (0.0, 100.0)
    assert len(sc.beacons) == 3 and sc.beacons.names == ("a", "b")
    assert sc.truth.names == ("a", "b")
    assert sc.floorplan.n_accessible == 20


def test_folder_or_toml_path(tmp_path):
    folder = make_folder(tmp_path)
    assert load_scenario(folder / "scenario.toml", **LOADERS).spec.name == "t"
    with pytest.raises(ScenarioError, match="scenario folder must contain scenario.toml"):
        load_scenario(tmp_path / "nowhere", **LOADERS)


def test_toml_syntax_error_has_line(tmp_path):
    folder = make_folder(tmp_path, toml=TOML.replace('alpha_db = 10.0', 'alpha_db = = 10'))
    with pytest.raises(ScenarioError, match="TOML syntax error") as ei:
        load_scenario(folder, **LOADERS)
    assert ei.value.line == 5


def test_every_problem_reported_at_once(tmp_path):
    toml = TOML.replace('tx_power_dbm = 20.0\n', "").replace('cell_m = 2.0', 'cell_m = "two"')
    toml = toml.replace('recording = "b.rec"', 'recording = "missing.rec"')
    toml += '\n[[members]]\nrecording = "a.rec"\n'
    folder = make_folder(tmp_path, toml=toml)
    with pytest.raises(ScenarioError, match="problems") as ei:
        parse_scenario_toml((folder / "scenario.toml").read_text(), folder / "scenario.toml")
    text = "\n".join(ei.value.problems)
    assert "missing required key 'tx_power_dbm'" in text
    assert "cell_m = 'two' must be a number" in text
    assert "members[2].name = None" in text
    assert len(ei.value.problems) == 3


def test_unknown_keys_warn(tmp_path):
    folder = make_folder(tmp_path, toml=TOML.replace('name = "t"', 'name = "t"\ncolour = "red"') + 'speed = 1\n')
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        load_scenario(folder, **LOADERS)
    assert any("unknown key 'colour'" in str(w.message) and w.category is ClipsWarning for w in rec)
    assert any("speed: unknown key" in str(w.message) for w in rec)
    assert any(getattr(w.message, "line", None) == 2 for w in rec)


def test_missing_member_file_and_unknown_beacon_member_and_bad_rows(tmp_path):
    folder = make_folder(
        tmp_path,
        toml=TOML.replace('"b.rec"', '"gone.rec"'),
        beacons="t_s,receiver,sender,rssi_dbm\n1.0,a,b,-60\n2.0,a,zed,-70\n2.5,a,b,loud\n3.0,a,b,-60\n",
    )
    with pytest.raises(ScenarioError) as ei:
        load_scenario(folder, **LOADERS)
    text = "\n".join(ei.value.problems)
    assert "gone.rec does not exist" in text
    assert "sender 'zed' (1 row(s)) is not a member" in text
    assert "beacons.csv:4: bad row: rssi_dbm = 'loud' is not a number" in text
    assert len(ei.value.problems) == 3


def test_recording_too_short_for_steps(tmp_path):
    folder = make_folder(tmp_path, recs={"a": (0, 100), "b": (0, 2)})
    with pytest.raises(ScenarioError) as ei:
        load_scenario(folder, **LOADERS)
    assert any("member 'b'" in p and "b.rec" in p for p in ei.value.problems)


def test_truncated_last_line_is_a_warning(tmp_path):
    folder = make_folder(tmp_path, beacons="t_s,receiver,sender,rssi_dbm\n1.0,a,b,-60\n2.0,a,b\n")
    with pytest.warns(ClipsWarning, match="truncated last line"):
        sc = load_scenario(folder, **LOADERS)
    assert len(sc.beacons) == 1


def test_undetected_format_names_the_scenario_key_not_the_flag(tmp_path):
    """A recording whose logger app is not recognised: the advice is the member table's ``format``
    key (with the table's line), not the command line's ``--format``."""
    folder = make_folder(tmp_path)
    (folder / "a.rec").write_bytes(b"PK\x05\x06" + b"\x00" * 18)  # an empty zip archive
    with pytest.raises(ScenarioError) as ei:
        load_scenario(folder)
    text = "\n".join(ei.value.problems)
    assert 'set format = "NAME" in its [[members]] table (line 9)' in text
    assert "--format" not in text


def test_header_missing_column(tmp_path):
    log, problems = parse_beacons_csv("t,receiver,sender,rssi_dbm\n1,a,b,-50\n", "b.csv")
    assert log is None
    assert "b.csv:1: the header lacks column(s) t_s" in problems[0]


def test_rssi_range_and_self_links():
    log, problems = parse_beacons_csv("t_s,receiver,sender,rssi_dbm\n1,a,b,60\n2,a,a,-50\n", "b.csv")
    assert any("outside the plausible range" in p for p in problems)
    assert any("hears itself" in p for p in problems)


def test_clocks_that_do_not_overlap(tmp_path):
    # b's recording is on unix time: offset_s was forgotten
    folder = make_folder(tmp_path, recs={"a": (0, 100), "b": (1.7e9, 1.7e9 + 100)})
    with pytest.raises(ScenarioError) as ei:
        load_scenario(folder, **LOADERS)
    text = "\n".join(ei.value.problems)
    assert "member 'b': its recording covers scenario time" in text
    assert "overlaps no other member" in text
    assert "the clocks do not overlap; set offset_s" in text


def test_check_clock_overlap_pure():
    spans = {"a": (0.0, 10.0), "b": (5.0, 20.0), "c": (30.0, 40.0)}
    problems = check_clock_overlap(spans, {"a": (1.0, 2.0), "b": (100.0, 110.0)})
    assert len(problems) == 2
    assert "'b'" in problems[0] and "[100.0, 110.0]" in problems[0]
    assert "'c'" in problems[1] and "overlaps no other member" in problems[1]
    assert check_clock_overlap({"solo": (0.0, 1.0)}) == []


def test_truth_on_inaccessible_cell(tmp_path):
    # 2 m cells, 7 x 5 grid with a 5 x 3 hole: (7, 5) is the hole's centre, 4 m from any accessible centre;
    # (2.5, 3) is in the hole 1.6 m from the accessible centre (1, 3): a warning, not a problem
    folder = make_folder(tmp_path, truth="t_s,member,x_m,y_m\n0,a,1,1\n1,a,7,5\n2,b,2.5,3.0\n")
    with pytest.raises(ScenarioError) as ei, pytest.warns(ClipsWarning, match="1 truth point"):
        load_scenario(folder, **LOADERS)
    (p,) = ei.value.problems
    assert "truth point of 'a' at t = 1.00 s, (x, y) = (7.00, 5.00) m lies on an inaccessible cell" in p


def test_truth_near_wall_warns():
    fp = parse_text_grid(GRID)
    truth = TruthLog([0.0, 1.0], np.array(["a", "a"], dtype=object), [[1.0, 1.0], [2.5, 3.0]])
    with pytest.warns(ClipsWarning, match="1 truth point"):
        assert check_truth_accessible(fp, truth) == []


def test_truth_unknown_member(tmp_path):
    folder = make_folder(tmp_path, truth="t_s,member,x_m,y_m\n0,q,1,5\n")
    with pytest.raises(ScenarioError, match="problem") as ei:
        load_scenario(folder, **LOADERS)
    assert "member 'q' is not a member" in ei.value.problems[0]


def test_truth_interpolation():
    truth, problems = parse_truth_csv("t_s,member,x_m,y_m\n10,a,10,0\n0,a,0,0\n5,b,1,1\n")
    assert problems == []
    xy = truth.at("a", [0.0, 2.5, 10.0, 11.0])
    np.testing.assert_allclose(xy[:3], [[0, 0], [2.5, 0], [10, 0]])
    assert np.isnan(xy[3]).all()
    assert np.isnan(truth.at("nobody", [1.0])).all()


def test_group_rounds_median_and_no_future():
    log = BeaconLog(
        [0.0, 0.5, 0.9, 1.2, 5.0],
        np.array(["a", "a", "a", "b", "a"], dtype=object),
        np.array(["b", "b", "b", "a", "b"], dtype=object),
        [-50.0, -60.0, -90.0, -70.0, -55.0],
    )
    rounds = group_rounds(log, tx_power_dbm=20.0, round_s=1.0)
    assert [r.t_s for r in rounds] == [0.9, 1.2, 5.0]
    assert rounds[0].pathloss_db == {"a": {"b": 80.0}}  # median of 70, 80, 110
    assert rounds[1].pathloss_db == {"b": {"a": 90.0}}
    assert rounds[2].n_links == 1
    with pytest.raises(ValueError, match="round_s"):
        group_rounds(log, 20.0, round_s=0.0)


def test_check_beacon_members_pure():
    log = BeaconLog([0.0], np.array(["x"], dtype=object), np.array(["a"], dtype=object), [-50.0])
    (p,) = check_beacon_members(log, ["a", "b"], "beacons.csv")
    assert p.startswith("beacons.csv: receiver 'x' (1 row(s)) is not a member")


def test_cli_prints_each_problem(tmp_path, run_clips):
    pytest.importorskip("clips_fusion.commands.locate")
    folder = make_folder(tmp_path, toml=TOML.replace('"b.rec"', '"gone.rec"').replace('"a.rec"', '"gone2.rec"'))
    code, out, err = run_clips("locate", folder, "--out", tmp_path / "out")
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(lines) == 3  # the summary + two missing recordings
    assert "gone.rec does not exist" in err and "gone2.rec does not exist" in err
    assert not (tmp_path / "out").exists()
