"""The demo scenario generator, the beacon simulator, and `clips locate` / `clips demo` end to end."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from clips_fusion.demo_scenario import DEMO_DIR, DemoConfig, build_demo_scenario, corner_points, nearest_cells, simulate_beacons
from clips_fusion.floorplan import parse_text_grid
from clips_fusion.rssmap import build_rssmap
from clips_fusion.scenario import load_scenario, parse_beacons_csv

SMALL = DemoConfig(n_members=3, seed=5, floorplan="small20.txt", walk_m=40.0, start_spread_s=3.0)


@pytest.fixture(scope="module")
def small_scenario(tmp_path_factory):
    folder = tmp_path_factory.mktemp("demo") / "scenario"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        build_demo_scenario(folder, SMALL)
    return folder


def test_corner_points():
    xy = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [2, 2], [1, 2]], dtype=float)
    assert corner_points(xy).tolist() == [[0, 0], [2, 0], [2, 2], [1, 2]]
    back = np.array([[0, 0], [2, 0], [1, 0]], dtype=float)  # a U-turn is a corner
    assert corner_points(back).tolist() == back.tolist()


def test_simulate_beacons_exact_without_noise():
    fp = parse_text_grid("1111111111\n")
    rm = build_rssmap(fp)
    t = np.array([0.0, 10.0])
    tracks = {"a": (t, np.array([[1.0, 1.0], [1.0, 1.0]])), "b": (t, np.array([[9.0, 1.0], [9.0, 1.0]]))}
    log = simulate_beacons(tracks, fp, rm, np.random.default_rng(0), tx_power_dbm=20.0, sigma_db=0.0, period_s=2.0)
    L = float(rm.pathloss_db(0, 4))
    assert len(log) == 10 and set(log.names) == {"a", "b"}
    np.testing.assert_allclose(log.rssi_dbm, np.round(20.0 - L, 1))
    quiet = simulate_beacons(tracks, fp, rm, np.random.default_rng(0), tx_power_dbm=-60.0, sigma_db=0.0)
    assert len(quiet) == 0  # every beacon is below the -95 dBm sensitivity
    with pytest.raises(ValueError, match="burst_s"):
        simulate_beacons(tracks, fp, rm, np.random.default_rng(0), period_s=1.0, burst_s=2.0)


def test_nearest_cells_off_grid():
    fp = parse_text_grid("011\n")
    assert nearest_cells(fp, [[1.0, 1.0], [3.0, 1.0], [-5.0, 1.0]]).tolist() == [0, 0, 0]


def test_demo_config_is_validated():
    with pytest.raises(ValueError, match="n_members"):
        DemoConfig(n_members=1)


def test_small_scenario_is_valid_and_deterministic(small_scenario, tmp_path):
    sc = load_scenario(small_scenario)
    assert sc.spec.member_names == ("ana", "ben", "chloe")
    assert sc.recordings["ben"].format == "ilc" and sc.recordings["ana"].format == "sensor_logger"
    assert (sc.beacons.rssi_dbm >= -95.0).all() and len(sc.beacons) > 20
    for m in sc.members:  # the recording clocks are unix time; offsets bring them to the scenario clock
        t0, t1 = sc.member_span_s(m.name)
        assert sc.recordings[m.name].t_start_s > 1e9 and -1.0 < t0 < SMALL.start_spread_s + 1.0 and t1 > t0 + 20
    again = tmp_path / "again"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        build_demo_scenario(again, SMALL)
    for p in sorted(small_scenario.rglob("*")):
        if p.is_file():
            assert p.read_bytes() == (again / p.relative_to(small_scenario)).read_bytes(), p.name


def test_clips_locate_end_to_end(small_scenario, tmp_path, run_clips):
    out = tmp_path / "out"
    code, stdout, stderr = run_clips("locate", small_scenario, "--out", out, "--json")
    assert code == 0, stderr
    summary = json.loads(stdout)
    assert [m["member"] for m in summary["members"]] == ["ana", "ben", "chloe"]
    for m in summary["members"]:
        assert m["distance_walked_m"] > 25.0
        assert set(m) >= {"distance_to_converge_m", "final_error_m", "median_error_after_convergence_m",
                          "median_smoothed_error_m"}
        assert m["median_smoothed_error_m"] is not None  # three members: the joint engine, which smooths
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(
        ["positions.csv", "smoothed.csv", "errors.csv", "summary.json", "run.json", "tracks.png", "smoothed.png", "fcr.png",
         "errors.png"]
        + [f"candidates_{m}.png" for m in ("ana", "ben", "chloe")]
    )
    head = (out / "positions.csv").read_text().splitlines()
    assert head[0] == "t_s,member,x_m,y_m,n_candidates,converged" and len(head) > 30
    smooth = (out / "smoothed.csv").read_text().splitlines()
    assert smooth[0] == "t_s,member,x_m,y_m,spread_m" and len(smooth) > 30
    t = [float(r.split(",")[0]) for r in smooth[1:]]
    assert t == sorted(t) and {r.split(",")[1] for r in smooth[1:]} == {"ana", "ben", "chloe"}
    run = json.loads((out / "run.json").read_text())
    assert run["version"] and run["arguments"]["json"] is True and run["command"] == "locate"
    assert "team localization 100 %" in stderr


def test_the_papers_engine_writes_no_smoothed_track(small_scenario, tmp_path, run_clips):
    """Only the joint engine keeps the hypotheses' pasts a smoothed track is made of."""
    out = tmp_path / "out"
    code, stdout, stderr = run_clips("locate", small_scenario, "--out", out, "--json", "--engine", "clips", "--no-figures")
    assert code == 0, stderr
    assert not (out / "smoothed.csv").exists()
    assert all(m["median_smoothed_error_m"] is None for m in json.loads(stdout)["members"])


def test_clips_locate_bad_out(small_scenario, tmp_path, run_clips):
    f = tmp_path / "file"
    f.write_text("x")
    code, _, err = run_clips("locate", small_scenario, "--out", f)
    assert code == 2 and "--out must be a folder" in err


def test_bundled_demo_scenario_is_valid():
    if not (DEMO_DIR / "scenario.toml").exists():
        pytest.skip("recordings/demo/ is not generated (python recordings/make_demo.py)")
    sc = load_scenario(DEMO_DIR)
    assert 4 <= len(sc.members) <= 6 and sc.truth is not None
    log, problems = parse_beacons_csv((DEMO_DIR / "beacons.csv").read_text())
    assert problems == [] and len(log) > 500


def test_no_share_with_the_joint_engine_is_an_error(small_scenario, tmp_path, run_clips):
    """The joint engine has no sharing to switch off: --no-share must not silently change nothing."""
    out = tmp_path / "out"
    code, _, err = run_clips("locate", small_scenario, "--out", out, "--no-share", "--no-figures", "--quiet")
    assert code == 2 and err.startswith("error: ") and "--engine clips" in err and "Traceback" not in err
    assert not out.exists()
    code, _, err = run_clips("locate", small_scenario, "--out", out, "--engine", "clips", "--no-share",
                             "--no-figures", "--quiet")
    assert code == 0, err


def test_demo_help_examples_and_outputs():
    from clips_fusion.commands import demo

    text = demo.__doc__ or ""
    assert "smoothed.csv" in text
    assert "with a --members or --seed" in " ".join(text.split())  # they generate a scenario, not only --regenerate
    for line in text.splitlines():
        if line.strip().startswith("clips locate") and "--no-share" in line:
            assert "--engine clips" in line, line


def test_no_rss_figures_give_no_matplotlib_warning(small_scenario, tmp_path, clips):
    """Without beacons there is no smoothed track: smoothed.png says so, no 'No artists ... legend' warning."""
    out = tmp_path / "out"
    code, _, err = clips("locate", small_scenario, "--out", out, "--no-rss", "--quiet")
    assert code == 0, err
    assert (out / "smoothed.png").exists()
    assert "legend" not in err, err
    code, text, err = clips("locate", small_scenario, "--out", tmp_path / "out2", "--no-rss", "--no-figures")
    assert code == 0 and "positions:" in text, err
    assert "smoothed.csv" not in text  # the summary does not point at a header-only file
