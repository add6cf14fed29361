"""A compass rotated beyond the joint engine's search (clips_fusion.compass; clips_fusion.locate's compass_check)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from clips_fusion.compass import (RotationParams, compass_rotations, rotate_xy, rotated_displacements,
                                  track_events_xy)
from clips_fusion.demo_scenario import FLOORPLANS, simulate_beacons, team_routes
from clips_fusion.floorplan import load_floorplan
from clips_fusion.rssmap import PathLossModel, RssMap, model_pathloss_db
from clips_fusion.scenario import group_rounds
from pdr.displacement import Displacement, WalkedPath


def _walk(route_xy, speed_mps, dt_s=0.5):
    seg = np.hypot(*np.diff(route_xy, axis=0).T)
    s = np.r_[0.0, np.cumsum(seg)]
    t = np.arange(0.0, s[-1] / speed_mps, dt_s)
    d = t * speed_mps
    return t, np.column_stack([np.interp(d, s, route_xy[:, 0]), np.interp(d, s, route_xy[:, 1])])


def _events(t_s, xy_m, theta_deg, cell_m=2.0):
    """Displacement events every cell of the true track as a phone whose headings read θ off gives them
    (the walk turned clockwise by θ about its start)."""
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy_m, axis=0).T))]
    marks = np.arange(cell_m, s[-1], cell_m)
    ts = np.interp(marks, s, t_s)
    pts = np.column_stack([np.interp(marks, s, xy_m[:, 0]), np.interp(marks, s, xy_m[:, 1])])
    d = rotate_xy(np.diff(np.vstack([xy_m[:1], pts]), axis=0), theta_deg)
    return [Displacement(float(t), float(v[0]), float(v[1]), ((0.04, 0.0), (0.0, 0.04))) for t, v in zip(ts, d)]


@pytest.fixture(scope="module")
def team():
    """Four members on building48 walking 90 m, exact dead reckoning, beacons N(0, 4 dB)."""
    fp = load_floorplan(FLOORPLANS / "building48.txt")
    rmap = RssMap.from_matrix(model_pathloss_db(fp, PathLossModel()))
    rng = np.random.default_rng(7)
    names = ["a", "b", "c", "d"]
    tracks = {n: _walk(r, 1.3) for n, r in zip(names, team_routes(fp, len(names), 90.0, rng))}
    rounds = group_rounds(simulate_beacons(tracks, fp, rmap, rng, sigma_db=4.0), 20.0, 1.0)
    return fp, rmap, tracks, rounds, names


def _check(team, offsets_deg, held=None):
    """compass_rotations with the team mates held at their true positions (``held``: only these)."""
    fp, rmap, tracks, rounds, names = team
    disp = {n: _events(*tracks[n], th) for n, th in zip(names, offsets_deg)}
    paths = {}
    for n in names:
        ev = track_events_xy(disp[n])
        paths[n] = WalkedPath(np.r_[tracks[n][0][0], [e.t_s for e in disp[n]]], ev)

    def position_at(m, t):
        if held is not None and m not in held:
            return np.full((np.size(t), 2), np.nan)
        tt, xy = tracks[m]
        return np.column_stack([np.interp(t, tt, xy[:, 0]), np.interp(t, tt, xy[:, 1])])

    return compass_rotations(fp, rmap.column, disp, paths, rounds, position_at, RotationParams())


@pytest.mark.parametrize("theta_deg", [90.0, -90.0, 180.0, 120.0])
def test_a_member_rotated_far_beyond_the_search_is_flagged_with_its_rotation(team, theta_deg):
    flagged, fits = _check(team, (theta_deg, 20.0, -25.0, 10.0))
    assert list(flagged) == ["a"]
    f = flagged["a"]
    assert abs((f.best_out_deg + theta_deg + 180.0) % 360.0 - 180.0) <= 10.0  # the track turned back by -θ
    assert f.margin_nats >= 50.0 and f.margin_nats >= 0.4 * f.n_beacons


def test_no_false_alarm_on_a_team_of_small_offsets(team):
    flagged, fits = _check(team, (0.0, 20.0, -30.0, 10.0))
    assert flagged == {}
    assert all(f.margin_nats < 0 for f in fits.values())  # every track fits best within the search
    for n, th in zip(team[4], (0.0, 20.0, -30.0, 10.0)):
        assert abs(fits[n].best_in_deg + th) <= 10.0


def test_a_team_mate_held_against_the_rotated_member_alone_is_not_flagged(team):
    """Scored against a member placed wrongly, a team mate may seem rotated; the check flags the
    member of the largest margin first and scores the others without it."""
    flagged, _ = _check(team, (90.0, 0.0, 15.0, -10.0))
    assert set(flagged) == {"a"}


def test_without_team_mates_held_there_is_no_verdict(team):
    flagged, fits = _check(team, (90.0, 0.0, 0.0, 0.0), held=())
    assert flagged == {} and all(f.score_nats is None and f.n_beacons == 0 for f in fits.values())


def test_rotated_displacements_turn_the_track_and_its_covariance():
    ev = [Displacement(1.0, 0.0, 2.0, ((0.01, 0.0), (0.0, 0.09)), 0.0), Displacement(2.0, 2.0, 0.0, ((0.09, 0.0), (0.0, 0.01)), 90.0)]
    out = rotated_displacements(ev, 90.0)
    assert np.allclose([out[0].dx_m, out[0].dy_m], [2.0, 0.0]) and np.allclose([out[1].dx_m, out[1].dy_m], [0.0, -2.0])
    assert np.allclose(out[0].cov_m2, ((0.09, 0.0), (0.0, 0.01))) and out[1].heading_deg == pytest.approx(180.0)
    assert np.allclose(track_events_xy(out)[-1], [2.0, -2.0])


def test_params_are_validated():
    with pytest.raises(ValueError, match="step_deg"):
        RotationParams(step_deg=7.0)
    with pytest.raises(ValueError, match="grid_max_deg"):
        RotationParams(grid_max_deg=90.0, min_rotation_deg=60.0)
    from clips_fusion.locate import LocateSettings

    with pytest.raises(ValueError, match="compass_check"):
        LocateSettings(compass_check="maybe")
    with pytest.raises(ValueError, match="compass_turns"):
        LocateSettings(compass_turns=-1)


def test_locate_turns_back_a_member_whose_compass_reads_90_degrees_off(tmp_path):
    """clips locate on a team of four (building48, 100 m walks) whose first phone reads every heading 90°
    off: before the twentieth session nothing was said and ana ended 34 m off (smoothed); now the job
    names her and the rotation, turns her track back and locates the team again."""
    from clips_fusion.demo_scenario import DemoConfig, build_demo_scenario
    from clips_fusion.locate import LocateSettings, run_locate
    from clips_fusion.scenario import load_scenario

    build_demo_scenario(tmp_path, DemoConfig(n_members=4, seed=2, walk_m=100.0, heading_offsets_deg=(90.0, 10.0, -15.0, 5.0)))
    sc = load_scenario(tmp_path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = run_locate(sc, LocateSettings(n_snapshots=1, engine="joint"))
    said = [str(w.message) for w in caught if "far better turned" in str(w.message)]
    assert len(said) == 1 and "ana (-90 deg" in said[0] and "located again" in said[0]
    assert dict(res.compass_turned_deg) == {"ana": -90.0}
    s = res.summaries["ana"]
    assert s.converged and s.median_error_after_convergence_m <= 3.0 and s.median_smoothed_error_m <= 3.0
