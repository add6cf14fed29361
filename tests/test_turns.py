"""Eq. (4) turn detector and corridor snapping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pdr.turns import Turns, detect_turns, detect_turns_reference, snap_heading


def walk(turns_deg, start_deg=0.0, straight_s=8.0, turn_s=1.5, fs=10.0, noise_deg=0.0, seed=0):
    """Heading (rad) of a walk: straight legs with turns of turns_deg in between (linear ramps)."""
    rng = np.random.default_rng(seed)
    segs_t, segs_h = [], []
    t0, h = 0.0, math.radians(start_deg)
    times = []
    for d in list(turns_deg) + [None]:
        ts = t0 + np.arange(0, straight_s, 1 / fs)
        segs_t.append(ts)
        segs_h.append(np.full(ts.size, h))
        t0 += straight_s
        if d is None:
            break
        tr = t0 + np.arange(0, turn_s, 1 / fs)
        segs_t.append(tr)
        segs_h.append(h + math.radians(d) * (tr - t0) / turn_s)
        times.append(t0 + turn_s / 2)
        t0 += turn_s
        h += math.radians(d)
    t = np.concatenate(segs_t)
    hh = np.concatenate(segs_h) + np.radians(rng.normal(0, noise_deg, t.size))
    return t, np.mod(hh, 2 * math.pi), np.array(times)


@pytest.mark.parametrize("turns", [[90, -90, 90], [45, 180, -135], [-90, -90, -90, -90]])
def test_turn_angles_within_a_few_degrees(turns):
    t, h, times = walk(turns, start_deg=350.0, noise_deg=3.0)
    res = detect_turns(t, h)
    assert len(res) == len(turns)
    np.testing.assert_allclose(res.delta_deg, turns, atol=4.0)
    np.testing.assert_allclose(res.t_s, times, atol=1.0)


def test_sign_positive_is_clockwise():
    t, h, _ = walk([90], start_deg=0.0)
    assert detect_turns(t, h).delta_deg[0] == pytest.approx(90.0, abs=1.0)
    t, h, _ = walk([-90], start_deg=0.0)
    assert detect_turns(t, h).delta_deg[0] == pytest.approx(-90.0, abs=1.0)


@pytest.mark.parametrize("start", [0.0, 359.0, 180.0])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_no_turns_straight_with_compass_noise(start, seed):
    # a raw compass while walking: σ = 10° of sway noise plus a slow 5° wander
    rng = np.random.default_rng(seed)
    t = np.arange(0, 300, 0.1)
    wander = 5.0 * np.sin(2 * math.pi * t / 60.0 + rng.uniform(0, 6))
    h = np.radians(start + wander + rng.normal(0, 10.0, t.size))
    assert len(detect_turns(t, np.mod(h, 2 * math.pi))) == 0


def test_s_bend_is_two_turns():
    # right 90°, 2 s east, left 90° (a jog around an obstacle): two turns, not one of 0°
    t = np.arange(0, 20, 0.1)
    h = np.radians(np.interp(t, [0, 6, 7.5, 9.5, 11, 20], [10, 10, 100, 100, 10, 10]))
    res = detect_turns(t, h)
    assert len(res) == 2
    np.testing.assert_allclose(res.delta_deg, [90, -90], atol=6)
    ref = detect_turns_reference(t, h)
    np.testing.assert_allclose(ref.delta_deg, res.delta_deg)


def test_wrap_around_north_is_not_a_turn():
    t = np.arange(0, 60, 0.1)
    h = np.radians(np.where(np.arange(t.size) % 2 == 0, 359.5, 0.5))  # flickers across north
    assert len(detect_turns(t, h)) == 0
    t, h, _ = walk([20, 20], start_deg=350.0)  # crosses north during a 40° turn
    res = detect_turns(t, h, min_turn_deg=10)
    assert np.all(np.abs(res.delta_deg) < 45)


def test_gaps_break_chains_and_errors():
    with pytest.raises(ValueError, match="guard must be in"):
        detect_turns([0, 1], [0, 0], guard=-1)
    with pytest.raises(ValueError, match="window_s must be in"):
        detect_turns([0, 1], [0, 0], window_s=0)
    with pytest.raises(ValueError, match="strictly increasing"):
        detect_turns([0, 0], [0, 0])
    assert len(detect_turns([0.0], [0.0])) == 0


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), turns=st.lists(st.sampled_from([-135, -90, -45, 45, 90, 180]), max_size=4),
       start=st.floats(0, 359), noise=st.floats(0, 8), window=st.sampled_from([0.5, 1.0, 2.0]),
       guard=st.floats(0.5, 4))
def test_vectorised_agrees_with_reference(seed, turns, start, noise, window, guard):
    t, h, _ = walk(turns, start_deg=start, noise_deg=noise, seed=seed)
    a = detect_turns(t, h, window, guard)
    b = detect_turns_reference(t, h, window, guard)
    np.testing.assert_allclose(a.t_s, b.t_s, atol=1e-9)
    np.testing.assert_allclose(a.delta_deg, b.delta_deg, atol=1e-9)


def test_snap_heading():
    h = np.radians([2.0, 93.0, 178.0, 268.0, 45.0, 359.0])
    s = np.degrees(snap_heading(h, [0, 90]))
    np.testing.assert_allclose(s, [0, 90, 180, 270, 45, 0], atol=1e-9)
    s = np.degrees(snap_heading(np.radians([30.0]), [0.0], max_snap_deg=20))
    assert s[0] == pytest.approx(30.0)
    with pytest.raises(ValueError, match="at least one direction"):
        snap_heading(h, [])
    assert isinstance(detect_turns(np.arange(10.0), np.zeros(10)), Turns)


@pytest.mark.parametrize("placement, tol_deg", [("hand", 1.0), ("bag", 1.5), ("armband", 2.5), ("pocket", 6.0)])
def test_a_turn_is_measured_to_its_ends(placement, tol_deg):
    """The settling pair: a turn's first and last degrees fall in the windows just outside the run
    of triggering pairs; without it synthetic 90° turns came out up to 5° short in the hand and 9°
    in a pocket (seeds 3-5, two routes)."""
    from pdr.pipeline import run_pdr
    from pdr.synth import synthesize_walk

    for seed in (3, 4, 5):
        for route in ([(0, 0), (0, 30), (25, 30), (25, 0), (5, 0)], [(0, 0), (0, 20), (20, 20), (20, 40), (0, 40), (0, 60)]):
            w = synthesize_walk(route, 1.3, placement=placement, seed=seed)
            res = run_pdr(w.recording, height_m=1.75, sex="m")
            assert len(res.turns) == len(w.turn_delta_deg), (seed, route)
            np.testing.assert_allclose(res.turns.delta_deg, w.turn_delta_deg, atol=tol_deg)
