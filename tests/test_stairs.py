"""Steps on stairs by the barometer (pdr.stairs): synthetic walks with a flight of stairs whose
pressure is made from the barometric formula, with phone-barometer noise."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from pdr.pipeline import run_pdr
from pdr.recording import Recording, SensorSeries
from pdr.stairs import STAIR_TREAD_M, altitude_m, stair_steps
from pdr.synth import synthesize_walk


def with_barometer(w, rise_per_step_m: float, noise_hpa: float = 0.02, seed: int = 0):
    """The walk's recording plus a 10 Hz barometer: the altitude changes by ``rise_per_step_m`` at
    each true step of the walk's second leg (the flight), level elsewhere."""
    wp_t = w.recording.truth.waypoints_t_s
    st = np.asarray(w.step_times_s)
    flight = (st > wp_t[1]) & (st <= wp_t[2])
    t = np.arange(w.recording.t_start_s, w.recording.t_end_s, 0.1)
    n = np.interp(t, st[flight], np.arange(1, flight.sum() + 1), left=0, right=flight.sum())
    h = rise_per_step_m * n
    p = 1000.0 * (1 - h / 44330.8) ** (1 / 0.190263) + np.random.default_rng(seed).normal(0, noise_hpa, t.size)
    return Recording({**w.recording.sensors, "pressure": SensorSeries(t, p[:, None])}, format="synthetic"), st[flight]


def quiet(rec):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_pdr(rec)


def test_altitude_follows_the_barometric_formula():
    assert altitude_m(np.array([1013.25, 1012.05]))[1] == pytest.approx(10.0, abs=0.1)  # ~8.3 m per hPa at sea level
    with pytest.raises(ValueError):
        altitude_m(np.array([1000.0]), reference_hpa=0.0)


@pytest.mark.parametrize("rise_m, seed", [(0.17, 3), (-0.17, 4), (0.15, 5)])
def test_a_flight_of_stairs_is_found_and_its_steps_are_treads(rise_m, seed):
    w = synthesize_walk([(0, 0), (0, 30), (0, 36), (0, 56)], [1.3, 0.5, 1.3], seed=seed, jitter_s=0)
    rec, flight = with_barometer(w, rise_m, seed=seed)
    res = quiet(rec)
    on = res.steps.t_s[res.on_stairs]
    assert on.size >= 0.7 * flight.size and on.min() > flight[0] - 1.5 and on.max() < flight[-1] + 1.5
    assert np.all(res.stride_m[res.on_stairs] <= STAIR_TREAD_M)
    up, down = res.climb_m
    moved = up if rise_m > 0 else down
    assert 0.6 * abs(rise_m) * flight.size <= moved <= 1.2 * abs(rise_m) * flight.size and min(up, down) == 0.0
    assert res.distance_m < quiet(w.recording).distance_m  # the flight is shorter than the level profile says


@pytest.mark.parametrize("rise_m", [0.0, 0.05])
def test_level_walks_and_ramps_are_not_stairs(rise_m):
    """A level walk with a noisy barometer, and a ramp climbing 5 cm a step (a 7 % slope at this stride)."""
    w = synthesize_walk([(0, 0), (0, 30), (0, 60), (0, 80)], [1.3, 1.1, 1.3], seed=6, jitter_s=0)
    rec, _ = with_barometer(w, rise_m, noise_hpa=0.03, seed=6)
    res = quiet(rec)
    assert res.on_stairs is not None and not res.on_stairs.any()
    assert quiet(w.recording).on_stairs is None  # no barometer: no opinion


def test_stair_steps_needs_a_run_of_steps_and_a_long_enough_barometer():
    t = np.arange(0.0, 20.0, 0.5)
    tp = np.arange(0.0, 20.0, 0.1)
    h = np.where((tp > 8) & (tp < 9), 3.0, 0.0)  # a 1 s pressure jump (a door slamming): not a flight
    p = 1000.0 * (1 - h / 44330.8) ** (1 / 0.190263)
    on, rise = stair_steps(t, tp, p)
    assert not on.any()
    on, rise = stair_steps(t, tp[:10], p[:10])  # 1 s of barometer
    assert not on.any() and np.isnan(rise).all()
