"""Real data: a member whose mission is two consecutive ILC walks (site2/F4), end to end through the job."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from clips_fusion.locate import LocateSettings, member_displacements, run_locate
from clips_fusion.scenario import load_scenario, scenario_toml_text

from conftest import shared_path

F4 = ("ilc20", "data", "site2", "F4")


@pytest.fixture(scope="module")
def mission_scenario(tmp_path_factory):
    """m1 walks 5dd3bbcb then 5dd3bbcc (the second starts where the first ends); m2 walks 5dd3bbd1."""
    from pdr.formats import load_recording

    folder = tmp_path_factory.mktemp("ilc-mission")
    gj = shared_path(*F4, "geojson_map.json")
    walks = gj.parent / "path_data_files"
    found = [sorted(walks.glob(f"{k}*.txt")) for k in ("5dd3bbcb", "5dd3bbcc", "5dd3bbd1")]
    if not all(found):
        pytest.skip("real data not available: the ILC site2/F4 walks 5dd3bbcb, 5dd3bbcc, 5dd3bbd1 are absent")
    a, b, c = (f[0] for f in found)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ra, rb, rc = (load_recording(p) for p in (a, b, c))
    off_a = -float(ra.truth.waypoints_t_s[0])
    off_b = ra.t_end_s + off_a + 5.0 - rb.t_start_s  # b's recording starts 5 s after a's ends
    off_c = -float(rc.truth.waypoints_t_s[0])
    rows = ["t_s,member,x_m,y_m"]
    for name, recs in (("m1", ((ra, off_a), (rb, off_b))), ("m2", ((rc, off_c),))):
        for r, off in recs:
            for t, (x, y) in zip(r.truth.waypoints_t_s, r.truth.waypoints_xy_m):
                rows.append(f"{t + off:.3f},{name},{x:.3f},{y:.3f}")
    (folder / "truth.csv").write_text("\n".join(rows) + "\n")
    (folder / "beacons.csv").write_text("t_s,receiver,sender,rssi_dbm\n1.0,m1,m2,-80\n2.0,m2,m1,-81\n")
    (folder / "scenario.toml").write_text(scenario_toml_text(
        {"name": "mission", "floorplan": str(gj), "cell_m": 2.0, "tx_power_dbm": 20.0, "beacons": "beacons.csv",
         "truth": "truth.csv"},
        [{"name": "m1", "recording": [str(a), str(b)], "offset_s": [off_a, off_b]},
         {"name": "m2", "recording": str(c), "offset_s": off_c}]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = load_scenario(folder)
    return sc, (ra, rb), (off_a, off_b)


def test_two_walks_make_one_mission(mission_scenario):
    sc, (ra, rb), (off_a, off_b) = mission_scenario
    t0, t1 = sc.member_span_s("m1")
    assert t0 == pytest.approx(ra.t_start_s + off_a) and t1 == pytest.approx(rb.t_end_s + off_b)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = member_displacements(sc)
    t = np.array([e.t_s for e in d["m1"]])
    assert np.all(np.diff(t) >= 0)
    gap = (ra.t_end_s + off_a, rb.t_start_s + off_b)  # the member stands still between the files
    assert not np.any((t > gap[0]) & (t < gap[1]))
    first, second = t[t <= gap[0]], t[t >= gap[1]]
    assert first.size > 20 and second.size >= 3  # ~92 m then ~15 m in 2 m events
    walked = sum(e.length_m for e in d["m1"])
    assert 80.0 < walked < 140.0  # 107 m of waypoint polyline; the real dead reckoning within ±30 %


def test_dead_reckoning_only_run_of_the_mission(mission_scenario):
    sc, _, _ = mission_scenario
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run_locate(sc, LocateSettings(use_rss=False, n_snapshots=1))
    s = res.summaries["m1"]
    assert s.distance_walked_m > 80.0
    assert res.timelines["m1"].n_candidates[-1] < sc.floorplan.n_accessible / 4  # the walk and the map prune


def test_bench_team_scenario_gives_every_member_a_profile_fitted_outside_the_team(tmp_path, monkeypatch):
    """benchmarks/bench_locate_ilc.py's "team-out" variant: one stride profile fitted on the walks that
    are not in the team, written into the scenario folder and loaded for every member."""
    import importlib.util
    import sys
    from pathlib import Path

    import pdr.formats

    if not shared_path(*F4, "geojson_map.json").exists():
        pytest.skip("real data not available: ILC site2/F4 is absent")
    bench = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_locate_ilc.py"
    spec = importlib.util.spec_from_file_location("_bench_locate_ilc_profile", bench)
    B = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = B
    spec.loader.exec_module(B)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        walks = B.load_walks()
        team = [(w,) for w in B.select_walks(40.0, walks)[:2]]
        read = []
        real_load = pdr.formats.load_recording
        monkeypatch.setattr(pdr.formats, "load_recording", lambda p, *a, **k: read.append(Path(p)) or real_load(p, *a, **k))
        profile = B.team_out_profile(team, walks)
        monkeypatch.undo()
        assert read and not {w.path for (w,) in team} & set(read)  # calibrated without the team's own walks
        assert len(read) == len(walks) - len(team)
        from clips_fusion.floorplan import load_floorplan
        from clips_fusion.rssmap import cached_rssmap

        fp = load_floorplan(shared_path(*F4, "geojson_map.json"), cell_m=2.0)
        folder = B.build_team_scenario(tmp_path / "t", team, 5.0, 1, fp, cached_rssmap(fp), profile=profile)
        sc = load_scenario(folder)
        static = load_scenario(B.build_team_scenario(tmp_path / "s", team, 5.0, 1, fp, cached_rssmap(fp)))
        assert (folder / "beacons.csv").read_text() == (tmp_path / "s" / "beacons.csv").read_text()
        for name in sc.spec.member_names:
            assert sc.profiles[name].rows == profile.rows
        d_prof, d_static = member_displacements(sc), member_displacements(static)
    for name in sc.spec.member_names:
        walked = [sum(d.length_m for d in ds[name]) for ds in (d_prof, d_static)]
        assert walked[0] != pytest.approx(walked[1], rel=1e-3)  # the profile's strides, not the static ones
