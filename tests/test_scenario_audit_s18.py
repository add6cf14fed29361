"""What a scenario audit of the eighteenth session found (a helper ran ~60 edits of the demo and
small scenarios through clips locate, simulate and rssmap): each test failed on the previous code."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from conftest import scenario_problems


def copy(small_scenario, tmp_path, name="s"):
    return shutil.copytree(small_scenario, tmp_path / name)


def test_an_earlier_runs_outputs_this_run_does_not_write_are_removed(clips, small_scenario, tmp_path):
    d = copy(small_scenario, tmp_path)
    out = tmp_path / "out"
    code, _, err = clips("locate", d, "--out", out, "--quiet")
    assert code == 0, err
    assert (out / "tracks.png").is_file() and (out / "smoothed.csv").is_file()
    (out / "notes.txt").write_text("mine")
    code, text, err = clips("locate", d, "--out", out, "--quiet", "--engine", "clips", "--no-figures")
    assert code == 0, err
    assert "removed" in err and "tracks.png" in err and "smoothed.csv" in err
    left = sorted(p.name for p in out.iterdir())
    assert left == ["errors.csv", "notes.txt", "positions.csv", "run.json", "summary.json"]  # the user's file kept
    assert "pictures:" not in text  # before: the old pictures were listed as this run's
    assert json.loads((out / "run.json").read_text())["settings"]["engine_used"] == "clips"


def test_an_out_that_would_replace_a_scenario_input_is_refused_before_any_work(clips, small_scenario, tmp_path):
    d = copy(small_scenario, tmp_path)
    (d / "truth.csv").rename(d / "positions.csv")
    toml = (d / "scenario.toml").read_text().replace('truth = "truth.csv"', 'truth = "positions.csv"')
    (d / "scenario.toml").write_text(toml)
    before = (d / "positions.csv").read_bytes()
    code, _, err = clips("locate", d, "--out", d, "--quiet")
    assert code == 2 and "would replace this scenario input" in err
    assert (d / "positions.csv").read_bytes() == before


def test_a_folder_where_an_output_goes_is_an_error_before_the_job(clips, small_scenario, tmp_path):
    d = copy(small_scenario, tmp_path)
    out = tmp_path / "out"
    (out / "smoothed.csv").mkdir(parents=True)
    code, _, err = clips("locate", d, "--out", out, "--quiet")
    assert code == 2 and "smoothed.csv: is a folder where an output file goes" in err
    assert sorted(p.name for p in out.iterdir()) == ["smoothed.csv"]
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_atomic_output_dir_checks_every_move_before_the_first(tmp_path):
    from pdr.atomic import atomic_output_dir
    from pdr.errors import OutputError

    out = tmp_path / "o"
    out.mkdir()
    (out / "a.csv").write_text("old")
    (out / "b.csv").mkdir()
    with pytest.raises(OutputError, match="is a folder where an output file goes"):
        with atomic_output_dir(out) as tmp:
            (tmp / "a.csv").write_text("new")
            (tmp / "b.csv").write_text("new")
    assert (out / "a.csv").read_text() == "old"  # nothing moved
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.parametrize("args, why", [
    (("--every", "1"), "is not a whole number of 2 m cells"),
    (("--every", "1e-6"), "is not a whole number of 2 m cells"),
    (("--distance", "1e7"), "cells walked, more than 100,000"),
    (("--beacon-every", "3"), "neither a whole number of 2 m cells nor a whole fraction"),
    (("--beacon-every", "0.001"), "rounds per cell, more than 100"),
])
def test_simulate_refuses_distances_off_the_cells_and_runs_without_end(clips, tmp_path, args, why):
    from clips_fusion.demo_scenario import FLOORPLANS

    code, _, err = clips("simulate", "--floorplan", FLOORPLANS / "small20.txt", "--team", "3", "--runs", "1", "--jobs", "1",
                         "--quiet", "--no-plots", "--out", tmp_path / "sim", *args)
    assert code == 2 and why in err and not (tmp_path / "sim").exists()


def test_simulate_reports_at_the_distances_it_says(tmp_path):
    """--every 4 on 2 m cells: every row is a real measurement (before, --every 1 gave rows of zeros)."""
    from clips_fusion.demo_scenario import FLOORPLANS
    from clips_fusion.floorplan import parse_text_grid
    from clips_fusion.simulate import SimConfig, check_cell_grid

    fp = parse_text_grid((FLOORPLANS / "small20.txt").read_text(), cell_m=2.0)
    check_cell_grid(SimConfig(n_members=3, max_distance_m=8.0, report_every_m=4.0, beacon_every_m=0.5), fp.cell_m)
    with pytest.raises(ValueError, match="report_every_m = 3 m is not a whole number"):
        check_cell_grid(SimConfig(n_members=3, max_distance_m=8.0, report_every_m=3.0), fp.cell_m)


def test_truth_on_another_clock_is_a_problem_with_the_shift(small_scenario, tmp_path):
    d = copy(small_scenario, tmp_path)
    lines = (d / "truth.csv").read_text().splitlines()
    shifted = [lines[0]] + [f"{float(ln.split(',')[0]) + 1.765e9:.3f}," + ln.split(",", 1)[1] for ln in lines[1:]]
    (d / "truth.csv").write_text("\n".join(shifted) + "\n")
    problems = scenario_problems(d)
    assert len(problems) == 1 and "every member's truth is about 1765000000.000 s off its recording" in problems[0]
    assert "subtract 1765000000.000 s from its t_s" in problems[0]


def test_a_gap_in_the_truth_is_not_scored_and_is_said(small_scenario, tmp_path):
    from clips_fusion.scenario import TruthLog, load_scenario

    t = np.r_[np.arange(0.0, 10.0, 0.5), np.arange(30.0, 40.0, 0.5)]
    log = TruthLog(t, np.array(["a"] * t.size, object), np.column_stack([t, np.zeros(t.size)]))
    assert np.allclose(log.gaps("a"), [[9.5, 30.0]])
    at = log.at("a", np.array([5.0, 20.0, 35.0]))
    assert np.isfinite(at[0]).all() and np.isnan(at[1]).all() and np.isfinite(at[2]).all()
    waypoints = TruthLog([0.0, 8.0, 15.0, 24.0], np.array(["a"] * 4, object), np.zeros((4, 2)))
    assert len(waypoints.gaps("a")) == 0  # sparse waypoint truth (ILC's) is interpolated as before
    d = copy(small_scenario, tmp_path)
    lines = (d / "truth.csv").read_text().splitlines()
    name = lines[1].split(",")[1]
    kept = [ln for ln in lines[1:] if not (ln.split(",")[1] == name and 8.0 < float(ln.split(",")[0]) < 20.0)]
    (d / "truth.csv").write_text("\n".join([lines[0]] + kept) + "\n")
    with pytest.warns(UserWarning, match=rf"truth of '{name}' has 1 gap\(s\)"):
        sc = load_scenario(d)
    assert np.isnan(sc.truth.at(name, np.array([14.0]))).all()


def test_beacons_no_path_could_give_are_dropped_with_a_warning(small_scenario, tmp_path):
    from clips_fusion.scenario import load_scenario

    d = copy(small_scenario, tmp_path)
    lines = (d / "beacons.csv").read_text().splitlines()
    n = len(lines) - 1
    for k, v in ((1, "0"), (2, "0.0"), (3, "25")):
        f = lines[k].split(",")
        lines[k] = ",".join(f[:3] + [v])
    (d / "beacons.csv").write_text("\n".join(lines) + "\n")
    with pytest.warns(UserWarning, match=r"dropped 3 beacon\(s\) whose RSSI no path could give: 2 at exactly 0 dBm .* 1 above"):
        sc = load_scenario(d)
    assert len(sc.beacons) == n - 3


def test_a_windows_path_in_toml_double_quotes_is_explained_and_in_single_quotes_read(small_scenario, tmp_path):
    from clips_fusion.scenario import load_scenario

    d = copy(small_scenario, tmp_path)
    toml = (d / "scenario.toml").read_text()
    rec = next(ln.split("=", 1)[1].strip().strip('"') for ln in toml.splitlines() if ln.startswith("recording"))
    folder, file = rec.split("/")
    bad = toml.replace(f'"{rec}"', f'"{folder}\\b{file[1:]}"' if file.startswith("b") else f'"{folder}\\n{file}"', 1)
    (d / "scenario.toml").write_text(bad)
    problems = scenario_problems(d)
    assert any("holds a control character: in TOML's double quotes a backslash starts an escape" in p for p in problems)
    (d / "scenario.toml").write_text(toml.replace(f'"{rec}"', f"'{folder}\\{file}'", 1))
    sc = load_scenario(d)  # a scenario written on Windows: read with / on this system
    assert sc.spec.members[0].recording.name == file


def test_a_grey_walled_image_says_the_walls_are_not_dark_enough(tmp_path):
    from PIL import Image

    from clips_fusion.floorplan_files import load_image_floorplan
    from pdr.errors import FloorplanError

    a = np.full((60, 80), 255, np.uint8)
    a[10, 10:70] = a[50, 10:70] = 160
    a[10:51, 10] = a[10:51, 69] = 160
    Image.fromarray(a).save(tmp_path / "grey.png")
    with pytest.raises(FloorplanError, match="no pixel is dark enough to be a wall"):
        load_image_floorplan(tmp_path / "grey.png", cell_m=2.0, pixel_m=0.2)


def test_a_huge_image_is_our_warning_not_pils(tmp_path, monkeypatch):
    from PIL import Image

    from clips_fusion.floorplan_files import load_image_floorplan

    a = np.full((60, 80), 255, np.uint8)
    a[5, 5:75] = a[55, 5:75] = 0
    a[5:56, 5] = a[5:56, 74] = 0
    Image.fromarray(a).save(tmp_path / "plan.png")
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 3000)  # 4,800 px: over PIL's limit, under twice it
    with pytest.warns(UserWarning, match=r"the image is 0 Mpx, large for a floor plan") as seen:
        load_image_floorplan(tmp_path / "plan.png", cell_m=2.0, pixel_m=0.2)
    assert not [w for w in seen if "decompression bomb" in str(w.message)]


def test_an_rss_map_of_another_cell_size_is_refused(clips, small_scenario, tmp_path):
    d = copy(small_scenario, tmp_path)
    code, _, err = clips("rssmap", d / "floorplan.txt", "--cell-m", "1", "--out", d / "map.npz", "--quiet")
    assert code == 0, err
    toml = (d / "scenario.toml").read_text()
    (d / "scenario.toml").write_text(toml.replace('beacons = "beacons.csv"', 'beacons = "beacons.csv"\nrssmap = "map.npz"'))
    assert any("the RSS map was built at 1 m cells, the floor plan is read at 2 m" in p for p in scenario_problems(d))
    code, _, err = clips("rssmap", d / "floorplan.txt", "--out", d / "map.npy", "--quiet")
    assert code == 2 and "not a .npy matrix" in err


def test_no_final_error_without_a_final_estimate():
    from clips_fusion.locate import MemberTimeline, summarize_member
    from clips_fusion.scenario import TruthLog

    t = np.arange(5.0)
    xy = np.array([[0, 0], [1, 0], [2, 0], [np.nan, np.nan], [np.nan, np.nan]], float)
    tl = MemberTimeline("m", t, xy, np.full(5, 3), np.zeros(5, bool), np.arange(5.0), np.full(5, np.nan))
    truth = TruthLog(t, np.array(["m"] * 5, object), np.column_stack([t, np.zeros(5)]))
    s = summarize_member(tl, truth)
    assert s.final_xy_m is None and s.final_error_m is None  # before: 0.0 m from an older row


def test_an_entry_point_the_truth_contradicts_is_a_warning(small_scenario, tmp_path):
    from clips_fusion.scenario import load_scenario

    d = copy(small_scenario, tmp_path)
    sc = load_scenario(d)
    m = sc.spec.members[0]
    far = sc.floorplan.cell_xy_m[int(np.argmax(np.hypot(*(sc.floorplan.cell_xy_m - sc.truth.track(m.name)[1][0]).T)))]
    toml = (d / "scenario.toml").read_text().replace(f'name = "{m.name}"', f'name = "{m.name}"\nstart_xy_m = [{far[0]}, {far[1]}]', 1)
    (d / "scenario.toml").write_text(toml)
    with pytest.warns(UserWarning, match=r"start_xy_m = .* m from where the truth has it"):
        load_scenario(d)


def test_a_misnamed_member_in_the_log_and_a_misspelt_table_get_their_hint_and_line(small_scenario, tmp_path):
    d = copy(small_scenario, tmp_path)
    lines = (d / "beacons.csv").read_text().splitlines()
    first = lines[1].split(",")[1]
    (d / "beacons.csv").write_text("\n".join([lines[0]] + [ln.replace(f",{first},", f",{first.title()},") for ln in lines[1:]]) + "\n")
    problems = scenario_problems(d)
    assert any(f"receiver '{first.title()}'" in p and f"did you mean '{first}'?" in p for p in problems), problems
    d2 = copy(small_scenario, tmp_path, "t")
    toml = (d2 / "scenario.toml").read_text()
    (d2 / "scenario.toml").write_text(toml + '\n[[member]]\nname = "zed"\nrecording = "x.txt"\n')
    n = len(toml.splitlines()) + 2
    assert any(p.startswith(f"{d2 / 'scenario.toml'}:{n}: unknown key 'member': did you mean 'members'?")
               for p in scenario_problems(d2))


def test_a_team_that_started_together_is_told_by_its_first_beacons():
    from types import MappingProxyType

    from clips_fusion.locate import team_started_together
    from clips_fusion.scenario import BeaconRound

    names = ("a", "b", "c", "d")

    def rounds(pl):
        return [BeaconRound(float(t), MappingProxyType({r: MappingProxyType({s: pl(r, s, t) for s in names if s != r})
                                                        for r in names})) for t in range(0, 40, 2)]

    assert team_started_together(rounds(lambda r, s, t: 50.0 + t), names)  # 50-54 dB: within a few metres
    assert not team_started_together(rounds(lambda r, s, t: 95.0), names)  # rooms apart (the demo's 90-115 dB)
    # spread 8 m through a wall or two (a team by one door, walking in): together since the nineteenth
    # session (78.6 dB at 20 m; 69.6 dB at 10 m before)
    assert team_started_together(rounds(lambda r, s, t: 74.0 + t), names)
    assert not team_started_together(rounds(lambda r, s, t: 80.0), names)
    far_pair = rounds(lambda r, s, t: 95.0 if {r, s} == {"a", "d"} else 50.0)
    assert not team_started_together(far_pair, names)  # every pair must be close
    assert not team_started_together([], names)


def test_auto_runs_the_papers_engine_for_a_team_that_started_together(small_scenario, monkeypatch):
    import clips_fusion.locate as L
    from clips_fusion.scenario import load_scenario

    sc = load_scenario(small_scenario)
    monkeypatch.setattr(L, "TOGETHER_MIN_MEMBERS", 3)
    monkeypatch.setattr(L, "team_started_together", lambda rounds, names, **kw: True)
    said = []
    res = L.run_locate(sc, L.LocateSettings(n_snapshots=1), progress=lambda stage, x: said.append((stage, x)))
    assert res.engine == "clips" and any(s == "engine" and "started together" in str(x) for s, x in said)
    res = L.run_locate(sc, L.LocateSettings(n_snapshots=1, engine="joint"))
    assert res.engine == "joint"  # asked for: kept


def test_a_compass_offset_at_the_edge_of_the_search_is_named():
    from types import SimpleNamespace as NS

    from clips_fusion.locate import compass_offsets_at_the_edge

    params = NS(heading_offsets_deg=(-30.0, -15.0, 0.0, 15.0, 30.0))
    members = {"ana": NS(hyps=NS(delta=np.radians([-40.0, -35.0, 10.0])), belief=np.array([0.0, -1.0, -30.0])),
               "ben": NS(hyps=NS(delta=np.radians([5.0, -5.0])), belief=None),
               "eli": NS(hyps=NS(delta=np.radians([28.0])), belief=np.array([0.0]))}
    edge = compass_offsets_at_the_edge(NS(members=members, params=params))
    assert set(edge) == {"ana", "eli"} and edge["ana"] == pytest.approx(-38.7, abs=0.5)
    assert compass_offsets_at_the_edge(NS(params=None)) == {}  # the paper's engine: nothing to say


def test_unrecorded_time_between_a_members_files_is_said(small_scenario, tmp_path):
    import tomllib

    from clips_fusion.scenario import load_scenario, scenario_toml_text

    d = copy(small_scenario, tmp_path)
    doc = tomllib.loads((d / "scenario.toml").read_text())
    m = doc["members"][0]
    sc = load_scenario(d)
    dur = sc.recordings[m["name"]].t_end_s - sc.recordings[m["name"]].t_start_s
    m["recording"] = [m["recording"], m["recording"]]
    m["offset_s"] = [m["offset_s"], m["offset_s"] + dur + 30.0]
    members = doc.pop("members")
    (d / "scenario.toml").write_text(scenario_toml_text(doc, members))
    with pytest.warns(UserWarning, match=r"3\d s pass between recording 1 and 2 .* taken to stand still"):
        load_scenario(d)


def test_a_recording_off_its_own_beacons_does_not_blame_the_truth(small_scenario, tmp_path):
    d = copy(small_scenario, tmp_path)
    toml = (d / "scenario.toml").read_text()
    first = next(ln for ln in toml.splitlines() if ln.startswith("offset_s"))
    (d / "scenario.toml").write_text(toml.replace(first, "offset_s = 0.0", 1))
    problems = scenario_problems(d)
    assert any("offset_s" in p for p in problems) and not [p for p in problems if "truth of" in p], problems


def test_a_smoothed_track_off_the_plan_is_named():
    from types import SimpleNamespace as NS

    from clips_fusion.floorplan import parse_text_grid
    from clips_fusion.locate import smoothed_off_the_plan

    fp = parse_text_grid("\n".join(["1" * 10] * 10), cell_m=2.0)  # 20 x 20 m
    inside = np.column_stack([np.linspace(1, 19, 20), np.full(20, 5.0)])
    outside = inside.copy()
    outside[:8, 1] = -30.0  # 40 % of the rounds out of the building
    off = smoothed_off_the_plan({"a": NS(xy_m=inside), "b": NS(xy_m=outside)}, fp)
    assert set(off) == {"b"} and off["b"] == pytest.approx(0.4)
    assert smoothed_off_the_plan(None, fp) == {}
