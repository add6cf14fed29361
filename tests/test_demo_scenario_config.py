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
