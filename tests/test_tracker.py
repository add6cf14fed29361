"""filterpy dead-reckoning tracker and its displacement events."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pdr.tracker import track_steps, track_steps_reference


def test_square_walk_closes_and_events_are_cell_long():
    # 4 legs of 10 steps × 0.7 m: N, E, S, W
    h = np.repeat(np.radians([0.0, 90.0, 180.0, 270.0]), 10)
    t = np.arange(40) * 0.5 + 100.0
    track, ev = track_steps(t, np.full(40, 0.7), h, cell_m=2.0)
    assert track.x_m[0] == 0 and track.y_m[0] == 0
    assert track.y_m[10] == pytest.approx(7.0)
    assert track.x_m[20] == pytest.approx(7.0)
    assert abs(track.x_m[-1]) < 1e-9 and abs(track.y_m[-1]) < 1e-9
    assert len(ev) == 14  # 28 m / 2 m
    np.testing.assert_allclose([e.length_m for e in ev[:3]], 2.0, atol=1e-9)  # within leg 1
    np.testing.assert_allclose(sum(e.dx_m for e in ev), track.x_m[-1] - 0.0, atol=1.0)
    assert ev[0].heading_deg == pytest.approx(0.0, abs=1e-9)
    assert ev[5].heading_deg == pytest.approx(90.0, abs=1e-9)
    assert all(np.all(np.linalg.eigvalsh(e.cov) >= 0) for e in ev)
    # event times: 2 m at 0.7 m/step -> 2/0.7 steps after the start
    assert ev[0].t_s == pytest.approx(100.0 + 0.5 * (2 / 0.7 - 1), abs=1e-9)


def test_covariance_grows_across_track():
    n = 50
    track, _ = track_steps(np.arange(n), np.full(n, 0.7), np.zeros(n), np.full(n, math.radians(5)))
    # heading north: heading error spreads across-track (x), stride error along-track (y)
    assert track.cov_m2[-1, 0, 0] == pytest.approx(n * (0.7 * math.radians(5)) ** 2)
    assert track.cov_m2[-1, 1, 1] == pytest.approx(n * (0.05 * 0.7) ** 2)
    assert np.all(np.diff(track.cov_m2[:, 0, 0]) > 0)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 60))
def test_filterpy_track_agrees_with_reference(seed, n):
    rng = np.random.default_rng(seed)
    s = rng.uniform(0.4, 1.2, n)
    h = rng.uniform(0, 2 * math.pi, n)
    sh = rng.uniform(0, 0.3, n)
    track, ev = track_steps(np.arange(n) * 0.5, s, h, sh, t0_s=-0.5, cell_m=1.0)
    x, y, p = track_steps_reference(s, h, sh)
    np.testing.assert_allclose(track.x_m, x, atol=1e-9)
    np.testing.assert_allclose(track.y_m, y, atol=1e-9)
    np.testing.assert_allclose(track.cov_m2, p, atol=1e-12)
    assert len(ev) == int(np.floor(s.sum() / 1.0 + 1e-9))
    if ev:  # events chain along the track
        ex = np.cumsum([e.dx_m for e in ev])
        ey = np.cumsum([e.dy_m for e in ev])
        assert np.all(np.hypot(ex - np.interp([e.t_s for e in ev], track.t_s, track.x_m), 0) < 1e-6)
        assert np.all(np.hypot(ey - np.interp([e.t_s for e in ev], track.t_s, track.y_m), 0) < 1e-6)


def test_bad_inputs():
    with pytest.raises(ValueError, match="equal lengths"):
        track_steps([0, 1], [0.7], [0, 0])
    with pytest.raises(ValueError, match="cell_m must be in"):
        track_steps([0], [0.7], [0], cell_m=0)
    with pytest.raises(ValueError, match="stride_m must be finite"):
        track_steps([0], [np.nan], [0])
    track, ev = track_steps([], [], [])
    assert len(track) == 1 and ev == []
