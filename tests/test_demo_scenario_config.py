"""The phone-trouble fields of DemoConfig (heading offsets, stride errors, entry points)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clips_fusion.demo_scenario import DemoConfig, build_demo_scenario, gait_profile, rotate_about_start
from clips_fusion.scenario import load_scenario

SMALL = dict(n_members=2, seed=5, floorplan="small20.txt", walk_m=40.0, start_spread_s=3.0)


def test_rotate_about_start_turns_headings_clockwise():
    route = np.array([[1.0, 2.0], [1.0, 12.0], [11.0, 12.0]])  # north 10 m, then east 10 m
    rot = rotate_about_start(route, 30.0)
    legs = np.diff(rot, axis=0)
    heading_deg = np.degrees(np.arctan2(legs[:, 0], legs[:, 1]))  # clockwise from north
    np.testing.assert_allclose(heading_deg, [30.0, 120.0], atol=1e-9)
    np.testing.assert_allclose(rot[0], route[0])
    np.testing.assert_allclose(np.hypot(*legs.T), [10.0, 10.0])


def test_gait_profile_scales_the_synthesizer_stride():
    from pdr.synth import default_cadence_hz

    f = float(default_cadence_hz(1.3))
    exact = 1.3 / f
    assert gait_profile(0.0).stride_at_cadence(f) == pytest.approx(exact, rel=2e-3)
    assert gait_profile(0.05).stride_at_cadence(f) == pytest.approx(1.05 * exact, rel=2e-3)
    assert gait_profile(-0.05).stride_at_cadence(f) == pytest.approx(0.95 * exact, rel=2e-3)
    with pytest.raises(ValueError, match="stride_error_frac"):
        gait_profile(0.9)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(heading_offsets_deg=(400.0,)), "heading_offsets_deg"),
        (dict(heading_offsets_deg=()), "heading_offsets_deg"),
        (dict(stride_errors_frac=(0.7,)), "stride_errors_frac"),
        (dict(entry_members=(5,)), r"entry_members .* \[0, 4\]"),
        (dict(n_members=17), r"n_members = 17 must be in \[2, 16\]"),
    ],
)
def test_config_rejects_bad_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DemoConfig(**kwargs)


def test_defaults_are_off():
    cfg = DemoConfig()
    assert cfg.heading_offsets_deg is None and cfg.stride_errors_frac is None and cfg.entry_members == ()
    DemoConfig(n_members=8)  # teams of up to eight


def test_phone_trouble_scenario(tmp_path):
    from pdr.pipeline import run_pdr

    plain = load_scenario(build_demo_scenario(tmp_path / "plain", DemoConfig(**SMALL)))
    cfg = DemoConfig(**SMALL, heading_offsets_deg=(25.0, 0.0), stride_errors_frac=(0.05, -0.05), entry_members=(0,))
    sc = load_scenario(build_demo_scenario(tmp_path / "trouble", cfg))
    a, b = sc.spec.member_names
    # the truth is the same route (same seed), not the rotated one the phone walked
    for m in (a, b):
        t0, xy0 = plain.truth.track(m)
        t1, xy1 = sc.truth.track(m)
        np.testing.assert_allclose(t1, t0, atol=1e-6)
        np.testing.assert_allclose(xy1, xy0, atol=2e-3)
    # member 0 has a known entry point at its true start, member 1 none
    specs = {m.name: m for m in sc.spec.members}
    np.testing.assert_allclose(specs[a].start_xy_m, sc.truth.track(a)[1][0], atol=1e-3)
    assert specs[b].start_xy_m is None
    # profiles with the stride errors
    assert sc.profiles[a] is not None and sc.profiles[b] is not None
    f = 1.8
    ratio = sc.profiles[a].stride_at_cadence(f) / sc.profiles[b].stride_at_cadence(f)
    assert ratio == pytest.approx(1.05 / 0.95, rel=2e-3)
    # the phone's dead reckoning of member 0 is turned clockwise by about 25 degrees against the truth
    (rec, _), = sc.member_recordings(a)
    tr = run_pdr(rec, profile=sc.profiles[a]).track
    p = np.column_stack([tr.x_m - tr.x_m[0], tr.y_m - tr.y_m[0]])
    txy = sc.truth.at(a, tr.t_s + specs[a].offset_s)
    t = txy - txy[0]
    # best rotation taking the dead-reckoned points onto the true ones at the same times
    ang = math.degrees(math.atan2(np.sum(p[:, 0] * t[:, 1] - p[:, 1] * t[:, 0]), np.sum(p[:, 0] * t[:, 0] + p[:, 1] * t[:, 1])))
    assert 15.0 <= ang <= 35.0  # clockwise offset: the estimate is the truth turned by +25 degrees


# ----------------------------------------------------------------------------- a team that enters together


@pytest.mark.parametrize("value", [-1.0, float("nan"), float("inf"), 2000.0, True, "4"])
def test_entry_together_rejects_bad_values(value):
    with pytest.raises(ValueError, match="entry_together_m"):
        DemoConfig(entry_together_m=value)


def test_together_starts_lie_within_the_walk_of_one_entry_cell():
    from clips_fusion.demo_scenario import FLOORPLANS, together_starts
    from clips_fusion.floorplan import parse_text_grid
    from clips_fusion.mobility import PathPlanner

    fp = parse_text_grid((FLOORPLANS / "building48.txt").read_text(encoding="utf-8"), cell_m=2.0)
    planner = PathPlanner(fp)
    for seed in range(5):
        starts = together_starts(fp, 6, 4.0, np.random.default_rng(seed), planner=planner)
        assert starts.shape == (6,) and len(set(starts.tolist())) == 6  # distinct while there are enough
        hops = np.asarray(planner.distances_to(int(starts[0])))[starts]
        assert (hops * fp.cell_m <= 4.0 + 1e-9).all()
    one = together_starts(fp, 3, 0.0, np.random.default_rng(1), planner=planner)
    assert len(set(one.tolist())) == 1  # radius 0: the whole team on the entry cell


def test_entry_together_scenario_starts_the_team_together_and_default_is_unchanged(tmp_path):
    from clips_fusion.demo_scenario import team_routes
    from clips_fusion.floorplan import parse_text_grid
    from clips_fusion.demo_scenario import FLOORPLANS

    cfg = DemoConfig(**{**SMALL, "n_members": 3, "entry_together_m": 4.0})
    sc = load_scenario(build_demo_scenario(tmp_path / "together", cfg))
    first = np.array([sc.truth.track(m)[1][0] for m in sc.spec.member_names])
    spread = max(float(np.hypot(*(a - b))) for a in first for b in first)
    assert spread <= 8.0 + 1e-6  # each within a 4 m walk of the entry cell
    # None keeps the draws of before (every benchmark's scenarios unchanged)
    fp = parse_text_grid((FLOORPLANS / "small20.txt").read_text(encoding="utf-8"), cell_m=2.0)
    a = team_routes(fp, 2, 40.0, np.random.default_rng(3))
    b = team_routes(fp, 2, 40.0, np.random.default_rng(3), entry_together_m=None)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_team_entry_benchmark_builds_together_teams():
    import importlib.util
    import sys
    from pathlib import Path

    bench = Path(__file__).resolve().parents[1] / "benchmarks"
    sys.path.insert(0, str(bench))
    try:
        spec = importlib.util.spec_from_file_location("_bench_team_entry_t", bench / "bench_team_entry.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(str(bench))
    cfg = mod.case_config(mod.Case("building48", 5, 1, 4.0), {})
    assert cfg.entry_together_m == 4.0 and cfg.n_members == 5 and cfg.heading_offsets_deg is not None
    row = mod.Row(mod.Case("building48", 5, 1, 4.0), "joint", "ana", 40.0, 25.0, 26.0, 24.0, 0.4)
    assert mod._wrong(row) and not mod._goal(row)
    assert mod.cell([row]).startswith(" 1/ 1/ 0/ 0/ 1 of 1")
