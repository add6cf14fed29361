"""Step counter: synthetic gait with exact truth, rejection of non-walking, fast vs reference, real data."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pdr.errors import DataError
from pdr.recording import ACCELEROMETER, GRAVITY, GYROSCOPE, LINEAR_ACCELERATION, Recording, SensorSeries
from pdr.steps import (
    StepParams,
    Steps,
    box_resample,
    box_resample_reference,
    detect_steps,
    detect_steps_in,
    median_of_neighbours,
    window_periodicity,
    window_periodicity_reference,
    window_lag_correlation,
    window_lag_correlation_reference,
    window_rotation_fraction,
    window_rotation_fraction_reference,
    window_sinusoid_fraction,
    window_sinusoid_fraction_reference,
    window_swing_index,
)
from pdr.synth import synthesize_shaking, synthesize_standing, synthesize_walk
from conftest import shared_path

ROUTE = [(0, 0), (0, 50), (40, 50), (40, 10), (10, 10)]  # 160 m, three turns


def _count_ok(est: int, truth: int) -> bool:
    """Within ±1 % of the truth (at least ±1 step)."""
    return abs(est - truth) <= max(1, int(0.01 * truth))


@pytest.mark.parametrize("placement", ["hand", "pocket", "bag", "armband", "swinging"])
@pytest.mark.parametrize("speed_mps", [0.8, 1.3, 1.9])
def test_counts_for_placements_and_speeds(placement, speed_mps):
    w = synthesize_walk(ROUTE, speed_mps, placement=placement, seed=11, pause_s=3.0)
    s = detect_steps_in(w.recording)
    assert _count_ok(s.count, w.step_count), (s.count, w.step_count)
    # cadence at each step matches the truth
    assert np.median(np.abs(s.cadence_hz / np.median(w.cadence_hz) - 1)) < 0.03


@pytest.mark.parametrize("fs_hz", [25.0, 50.0, 100.0, 200.0])
@pytest.mark.parametrize("placement", ["hand", "pocket"])
def test_counts_at_any_sample_rate_with_jitter(fs_hz, placement):
    w = synthesize_walk(ROUTE, 1.3, placement=placement, fs_hz=fs_hz, jitter_s=0.25 / fs_hz, seed=int(fs_hz))
    s = detect_steps_in(w.recording)
    assert _count_ok(s.count, w.step_count), (s.count, w.step_count)


def test_step_times_match_heel_strikes_and_stay_inside_the_walk():
    w = synthesize_walk(ROUTE, 1.3, seed=5, pause_s=8.0, t0_s=500.0)
    s = detect_steps_in(w.recording)
    # every detected step is next to a true one (one-to-one within 0.1 s)
    d = np.abs(s.t_s[:, None] - w.step_times_s[None, :]).min(axis=1)
    assert np.all(d < 0.1)
    assert len(np.unique(np.abs(s.t_s[:, None] - w.step_times_s[None, :]).argmin(axis=1))) == s.count
    t_wp = w.recording.truth.waypoints_t_s
    assert s.t_s.min() > t_wp[0] and s.t_s.max() < t_wp[-1] + 0.5
    assert isinstance(s, Steps) and len(s) == s.count
    assert s.grid_t_s.shape == s.gait_mps2.shape == s.threshold_mps2.shape == s.walking.shape
    assert not s.walking[s.grid_t_s < t_wp[0] - 4.5].any()  # the still phone is not walking


def test_varying_speed_and_stop_and_go():
    w = synthesize_walk([(0, 0), (0, 120)], lambda t: 1.3 + 0.5 * np.sin(2 * np.pi * t / 40.0), seed=3)
    s = detect_steps_in(w.recording)
    assert _count_ok(s.count, w.step_count)
    # two walks separated by standing
    a = synthesize_walk([(0, 0), (0, 40)], 1.2, seed=1, pause_s=5.0)
    b = synthesize_walk([(0, 40), (30, 40)], 1.6, seed=2, pause_s=5.0, t0_s=a.recording.t_end_s + 0.01)
    acc = [r.recording.sensors[ACCELEROMETER] for r in (a, b)]
    t = np.concatenate([x.t_s for x in acc])
    v = np.concatenate([x.values for x in acc])
    s = detect_steps(t, v)
    assert _count_ok(s.count, a.step_count + b.step_count)


@pytest.mark.parametrize("placement", ["hand", "bag", "armband"])
def test_gravity_free_input_and_linear_acceleration_recordings(placement):
    """Gravity removed: the local principal axis is the vertical (not so in a pocket, where the leg
    swing dominates; phones there report the accelerometer with gravity anyway)."""
    w = synthesize_walk(ROUTE, 1.3, placement=placement, seed=4)
    acc = w.recording.sensors[ACCELEROMETER]
    q = w.recording.sensors["rotation_vector"].values
    # gravity in the device frame: Rᵀ (0, 0, g)
    u, qw = q[:, :3], q[:, 3:4]
    gw = np.tile([0.0, 0.0, 9.80665], (len(q), 1))
    t2 = 2 * np.cross(-u, gw)
    g_dev = gw + qw * t2 + np.cross(-u, t2)
    lin = acc.values - g_dev
    s = detect_steps(acc.t_s, lin)
    assert _count_ok(s.count, w.step_count)
    rec = Recording({LINEAR_ACCELERATION: SensorSeries(acc.t_s, lin)}, format="test")
    assert _count_ok(detect_steps_in(rec).count, w.step_count)
    rec2 = Recording({LINEAR_ACCELERATION: SensorSeries(acc.t_s, lin), GRAVITY: SensorSeries(acc.t_s, g_dev)})
    assert _count_ok(detect_steps_in(rec2).count, w.step_count)


@pytest.mark.parametrize("signal", ["magnitude", "vertical"])
def test_both_gait_signals(signal):
    w = synthesize_walk(ROUTE, 1.1, placement="bag", seed=9)
    assert _count_ok(detect_steps_in(w.recording, StepParams(signal=signal)).count, w.step_count)


def test_gaps_lose_only_the_steps_inside_them():
    w = synthesize_walk([(0, 0), (0, 150)], 1.3, fs_hz=50.0, seed=6)
    acc = w.recording.sensors[ACCELEROMETER]
    gap = (acc.t_s > 40.0) & (acc.t_s < 46.0)
    s = detect_steps(acc.t_s[~gap], acc.values[~gap])
    assert not np.any((s.t_s > 40.2) & (s.t_s < 45.8))
    outside = np.sum((w.step_times_s < 40.0) | (w.step_times_s > 46.0))
    assert abs(s.count - outside) <= max(2, int(0.01 * outside))


def test_leading_zero_rows_and_unsorted_duplicates_are_cleaned():
    w = synthesize_walk(ROUTE, 1.3, seed=8)
    acc = w.recording.sensors[ACCELEROMETER]
    t = np.concatenate([acc.t_s[:1] - 0.5 + np.arange(20) * 0.01, acc.t_s, acc.t_s[100:110]])
    v = np.concatenate([np.zeros((20, 3)), acc.values, acc.values[100:110]])
    order = np.random.default_rng(0).permutation(len(t))
    s = detect_steps(t[order], v[order])
    assert _count_ok(s.count, w.step_count)


@pytest.mark.parametrize("placement", ["hand", "pocket", "bag", "armband"])
def test_standing_still_has_no_steps(placement):
    rec = synthesize_standing(60.0, placement=placement, seed=1)
    assert detect_steps_in(rec).count == 0


@pytest.mark.parametrize("seed", range(8))
def test_shaking_has_no_steps(seed):
    """Shaken at a random 3–6 Hz, 5–10 cm: rejected (its power lies above the gait band)."""
    assert detect_steps_in(synthesize_shaking(20.0, seed=seed)).count == 0


@pytest.mark.parametrize("shake_hz", [3.6, 4.5, 6.0])
def test_shaking_above_the_cadence_range_has_no_steps(shake_hz):
    for seed in (0, 1):
        rec = synthesize_shaking(20.0, seed=seed, shake_hz=shake_hz, displacement_m=0.04)
        assert detect_steps_in(rec).count == 0


@pytest.mark.parametrize("seed", [3, 34])
def test_shaking_inside_the_cadence_range_has_no_steps(seed):
    """Shaken at 3.26 Hz (seed 3) and 3.01 Hz (seed 34): running cadences, partly in band, but one
    axis, one frequency (the old detector counted 33 and 29 steps here)."""
    rec = synthesize_shaking(10.0, fs_hz=50.0, seed=seed)
    assert 3.0 <= float(rec.meta["shake_hz"]) <= 3.3
    s = detect_steps_in(rec)
    assert s.count == 0
    assert np.all(s.window_sinusoid_fraction > 0.95)


@settings(max_examples=15, deadline=None, derandomize=True)
@given(st.floats(2.0, 6.0), st.floats(0.02, 0.10), st.integers(0, 10_000), st.sampled_from([50.0, 100.0]))
def test_property_shaking_has_no_steps(shake_hz, displacement_m, seed, fs_hz):
    """Derandomized (the same examples every run, as CI's profile does anyway)."""
    rec = synthesize_shaking(10.0, shake_hz=shake_hz, displacement_m=displacement_m, fs_hz=fs_hz, seed=seed)
    assert detect_steps_in(rec).count == 0


def test_gentle_2hz_shake_is_rejected_by_the_gyroscope():
    """Found by the property test above (seed 427): a 2.3 cm shake at 2.0 Hz, where the ±15° wrist
    tilt of gravity cancels part of the hand's acceleration, is polarised like a phone held in hand
    while walking (ρ 0.89-0.93, 17 steps on the accelerometer alone).  The gyroscope sees the
    wrist turn the phone about one axis at the counted frequency: ρ_ω ≈ 1 in every window."""
    rec = synthesize_shaking(10.0, shake_hz=2.0, displacement_m=0.0234375, fs_hz=50.0, seed=427)
    s = detect_steps_in(rec)
    assert s.count == 0
    assert np.all(s.window_rotation_fraction > 0.98)
    assert np.all(s.window_sinusoid_fraction < 0.94)  # the accelerometer alone cannot tell


def test_shake_without_gyroscope_behaves_as_before():
    """The same shake recorded without a gyroscope (or with the test switched off) is judged by
    the accelerometer alone, exactly as before the gyroscope test: 17 steps (a known limit)."""
    kw = dict(shake_hz=2.0, displacement_m=0.0234375, fs_hz=50.0, seed=427)
    acc_only = synthesize_shaking(10.0, include=(ACCELEROMETER,), **kw)
    s = detect_steps_in(acc_only)
    assert s.count == 17
    assert np.all(np.isnan(s.window_rotation_fraction))
    rec = synthesize_shaking(10.0, **kw)
    acc = rec.sensors[ACCELEROMETER]
    assert detect_steps(acc.t_s, acc.values).count == 17
    assert detect_steps_in(rec, StepParams(max_rotation_fraction=None)).count == 17
    np.testing.assert_array_equal(detect_steps(acc.t_s, acc.values).t_s, s.t_s)


def test_unusable_gyroscope_is_ignored():
    """A gyroscope too slow to show the rotation (5 Hz) or absent over the shake is ignored."""
    rec = synthesize_shaking(10.0, shake_hz=2.0, displacement_m=0.0234375, fs_hz=50.0, seed=427)
    acc, gyr = rec.sensors[ACCELEROMETER], rec.sensors[GYROSCOPE]
    slow = detect_steps(acc.t_s, acc.values, gyro_t_s=gyr.t_s[::10], gyro_rads=gyr.values[::10])
    assert slow.count == 17 and np.all(np.isnan(slow.window_rotation_fraction))
    early = gyr.t_s < 1.0  # one second of gyroscope, then nothing
    s = detect_steps(acc.t_s, acc.values, gyro_t_s=gyr.t_s[early], gyro_rads=gyr.values[early])
    assert s.count == 17 and np.all(np.isnan(s.window_rotation_fraction))
    with pytest.raises(ValueError, match="gyro_t_s and gyro_rads go together"):
        detect_steps(acc.t_s, acc.values, gyro_t_s=gyr.t_s)
    with pytest.raises(ValueError, match=r"gyro_rads must be \(n, 3\)"):
        detect_steps(acc.t_s, acc.values, gyro_t_s=gyr.t_s, gyro_rads=gyr.values[:, :2])


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.sampled_from([2.0, 2.1, 2.25]), st.floats(0.02, 0.025), st.integers(0, 100_000),
       st.sampled_from([50.0, 100.0]))
def test_property_gentle_shaking_with_gyroscope_has_no_steps(shake_hz, displacement_m, seed, fs_hz):
    """The corner the accelerometer cannot decide (about 1 in 70 such recordings counts steps on
    it alone): 0 steps in 6,000 of them with the gyroscope (benchmarks/bench_steps.py)."""
    rec = synthesize_shaking(10.0, shake_hz=shake_hz, displacement_m=displacement_m, fs_hz=fs_hz, seed=seed)
    assert detect_steps_in(rec).count == 0


@pytest.mark.parametrize("placement", ["hand", "swinging"])
def test_walk_then_shaking_counts_only_the_walk(placement):
    w = synthesize_walk([(0, 0), (0, 40)], 1.3, placement=placement, seed=7, pause_s=2.0)
    acc = w.recording.sensors[ACCELEROMETER]
    sh = synthesize_shaking(10.0, shake_hz=2.2, seed=7, t0_s=acc.t_s[-1] + 0.5).sensors[ACCELEROMETER]
    s = detect_steps(np.concatenate([acc.t_s, sh.t_s]), np.concatenate([acc.values, sh.values]))
    assert _count_ok(s.count, w.step_count), (s.count, w.step_count)
    assert not np.any(s.t_s > acc.t_s[-1] + 0.5)


@pytest.mark.parametrize("placement, speed_mps", [("hand", 1.3), ("swinging", 1.3), ("swinging", 0.6), ("pocket", 0.3),
                                                  ("hand", 0.35)])
def test_walk_then_shaking_with_gyroscope_counts_only_the_walk(placement, speed_mps):
    """The gentle 2 Hz shake of seed 427 (counted on the accelerometer alone) after a walk, both
    with their gyroscopes on one clock (at 0.6 m/s the swinging hand's windows are kept by the
    swing index: the shake's are not; at 0.3-0.35 m/s the walk's sway is kept out of ρ_ω's band
    by the stride guard: the shake's rotation is not)."""
    _walk_then_gentle_shake_with_gyroscope(placement, speed_mps, pause_s=2.0)


@pytest.mark.xfail(strict=True, reason=(
    "known limit, pre-existing and at any speed: a shake that starts within about 2.5 step periods of a "
    "walk's last step (here 0.5 s of standing, then 0.5 s) gets 1-2 steps in its first 0.6 s.  The windows "
    "that straddle the walk's end and the shake's onset are walking (the walk's rhythm dominates them, "
    "rho_omega 0.55-0.8), those centred on the onset are not periodic (r* < 0.6) so they cannot veto it, "
    "and the steps join the walk's bout (bout_gap_periods)"))
@pytest.mark.parametrize("placement", ["hand", "pocket"])
def test_shaking_right_after_a_walk_with_gyroscope_counts_only_the_walk(placement):
    _walk_then_gentle_shake_with_gyroscope(placement, 1.3, pause_s=0.5)


def _walk_then_gentle_shake_with_gyroscope(placement, speed_mps, pause_s):
    w = synthesize_walk([(0, 0), (0, 40)], speed_mps, placement=placement, seed=7, pause_s=pause_s)
    t_end = w.recording.sensors[ACCELEROMETER].t_s[-1]
    sh = synthesize_shaking(10.0, shake_hz=2.0, displacement_m=0.0234375, fs_hz=50.0, seed=427, t0_s=t_end + 0.5)
    t, v = {}, {}
    for name in (ACCELEROMETER, GYROSCOPE):
        a, b = w.recording.sensors[name], sh.sensors[name]
        t[name], v[name] = np.concatenate([a.t_s, b.t_s]), np.concatenate([a.values, b.values])
    s = detect_steps(t[ACCELEROMETER], v[ACCELEROMETER], gyro_t_s=t[GYROSCOPE], gyro_rads=v[GYROSCOPE])
    assert _count_ok(s.count, w.step_count), (s.count, w.step_count)
    assert not np.any(s.t_s > t_end + 0.5)


@pytest.mark.parametrize("placement", ["hand", "pocket", "bag", "armband", "swinging"])
@pytest.mark.parametrize("speed_mps", [2.5, 3.0])
def test_running_counts(placement, speed_mps):
    """Runs up to 2.9 Hz cadence, all placements (the swinging arm needs the harmonic check of
    the window periods and the gap filling: its two steps differ a lot)."""
    w = synthesize_walk(ROUTE, speed_mps, placement=placement, seed=1, pause_s=3.0)
    s = detect_steps_in(w.recording)
    assert _count_ok(s.count, w.step_count), (s.count, w.step_count)


# --- a hand swinging at the side at slow walking speeds (issue 3) ------------------------------


@pytest.mark.parametrize("fs_hz", [25.0, 50.0, 100.0, 200.0])
@pytest.mark.parametrize("speed_mps", [0.5, 0.55, 0.6, 0.65, 0.7, 0.8])
def test_slow_swinging_hand_counts(speed_mps, fs_hz):
    """Near the arm's pendular frequency (0.55-0.7 m/s in pdr.synth) the swing's tension puts the
    acceleration on one axis at the step frequency, as a shake does: the accelerometer's ρ test
    dropped most windows (153 of 326 steps at 0.6 m/s).  The gyroscope's swing index keeps them."""
    w = synthesize_walk(ROUTE, speed_mps, placement="swinging", fs_hz=fs_hz, jitter_s=0.2 / fs_hz,
                        seed=int(fs_hz) + 3, pause_s=2.0)
    s = detect_steps_in(w.recording)
    assert _count_ok(s.count, w.step_count), (s.count, w.step_count)
    assert np.median(np.abs(s.cadence_hz / np.median(w.cadence_hz) - 1)) < 0.03


@settings(max_examples=15, deadline=None, derandomize=True)
@given(st.floats(0.5, 0.8), st.sampled_from([25.0, 50.0, 100.0, 200.0]), st.integers(0, 10_000))
def test_property_slow_swinging_hand_counts_within_one_percent(speed_mps, fs_hz, seed):
    w = synthesize_walk([(0, 0), (0, 60), (30, 60)], speed_mps, placement="swinging", fs_hz=fs_hz, seed=seed,
                        pause_s=2.0, jitter_s=0.2 / fs_hz)
    assert _count_ok(detect_steps_in(w.recording).count, w.step_count)


def test_slow_swinging_hand_is_polarised_like_a_shake_and_kept_by_its_swing():
    """The mechanism at 0.6 m/s: most periodic windows reach the accelerometer's shaking bar
    (median ρ ≥ max_sinusoid_fraction); their swing index (the phone turns back and forth once per
    stride while its acceleration repeats every step) is far above min_swing_index; without the
    swing test the walk loses more than 30 % of its steps again."""
    w = synthesize_walk(ROUTE, 0.6, placement="swinging", seed=0, pause_s=3.0)
    p = StepParams()
    s = detect_steps_in(w.recording)
    periodic = s.window_periodicity >= p.min_periodicity
    polarised = periodic & (median_of_neighbours(s.window_sinusoid_fraction, 3) >= p.max_sinusoid_fraction)
    assert polarised.sum() > 0.5 * periodic.sum()
    assert np.all(median_of_neighbours(s.window_swing_index, 3)[polarised] > 0.7)
    assert _count_ok(s.count, w.step_count), (s.count, w.step_count)
    off = detect_steps_in(w.recording, StepParams(min_swing_index=None))
    assert off.count < 0.7 * w.step_count
    assert np.all(np.isnan(off.window_swing_index))


@pytest.mark.xfail(strict=True, reason=(
    "known limit: without a gyroscope the swinging hand near the arm's pendular frequency is polarised "
    "like a shake (median rho about 0.92) and most of its windows are dropped (153 of 326 steps at "
    "0.6 m/s); the accelerometer alone cannot tell a pendulum's tension from a phone shaken along one axis"))
def test_slow_swinging_hand_without_gyroscope_counts():
    w = synthesize_walk(ROUTE, 0.6, placement="swinging", seed=0, pause_s=3.0, include=(ACCELEROMETER,))
    s = detect_steps_in(w.recording)
    assert _count_ok(s.count, w.step_count), (s.count, w.step_count)


@pytest.mark.parametrize("placement", ["hand", "pocket"])
def test_very_slow_walk_with_gyroscope_counts(placement):
    """Was a strict xfail (0 and 12 of 461 steps): at 0.3 m/s (0.86 Hz cadence) the band of ρ_ω
    reached the 0.5 Hz bin, which holds the sway's rotation at the stride frequency."""
    w = synthesize_walk(ROUTE, 0.3, placement=placement, seed=0, pause_s=2.0)
    s = detect_steps_in(w.recording)
    assert _count_ok(s.count, w.step_count), (s.count, w.step_count)


# --- very slow walking, 0.3-0.5 m/s (issue 3: a first responder searching a smoke-filled floor) --


@pytest.mark.parametrize("placement", ["hand", "pocket", "bag", "armband", "swinging"])
@pytest.mark.parametrize("speed_mps, fs_hz, seed", [(0.3, 100.0, 1), (0.33, 50.0, 2), (0.36, 25.0, 3),
                                                    (0.4, 200.0, 4), (0.45, 50.0, 5), (0.5, 100.0, 6)])
def test_slow_walks_count_with_the_gyroscope(placement, speed_mps, fs_hz, seed):
    """0.86-1.12 Hz cadence: the stride frequency (the sway's rotation) is 0.43-0.56 Hz, within
    one 0.25 Hz bin of the band of ρ_ω; the stride guard keeps those bins out of it."""
    w = synthesize_walk(ROUTE, speed_mps, placement=placement, fs_hz=fs_hz, jitter_s=0.2 / fs_hz, seed=seed,
                        pause_s=2.0)
    s = detect_steps_in(w.recording)
    assert _count_ok(s.count, w.step_count), (s.count, w.step_count)
    assert np.median(np.abs(s.cadence_hz / np.median(w.cadence_hz) - 1)) < 0.03
    periodic = s.window_periodicity >= StepParams().min_periodicity
    assert np.nanmax(median_of_neighbours(s.window_rotation_fraction, 3)[periodic]) < 0.7


@settings(max_examples=15, deadline=None, derandomize=True)
@given(st.floats(0.3, 0.5), st.sampled_from(["hand", "pocket", "bag", "armband", "swinging"]),
       st.sampled_from([25.0, 50.0, 100.0, 200.0]), st.integers(0, 10_000))
def test_property_slow_walks_count_within_one_percent(speed_mps, placement, fs_hz, seed):
    w = synthesize_walk([(0, 0), (0, 30), (20, 30)], speed_mps, placement=placement, fs_hz=fs_hz, seed=seed,
                        pause_s=2.0, jitter_s=0.2 / fs_hz)
    assert _count_ok(detect_steps_in(w.recording).count, w.step_count)


def test_slow_walk_sway_is_not_a_rotation_at_the_step_frequency():
    """The mechanism at 0.3 m/s (a pocket: the leg's 25° sway, once per stride): every periodic
    window's rotation reverses from one step to the next (r_ω(T) ≈ −1), and ρ_ω, which was ≈ 1
    (the 0.5 Hz bin nearest the 0.43 Hz stride frequency was in the band and held 90 % of the
    power above f_lo), stays far below the bar."""
    w = synthesize_walk(ROUTE, 0.3, placement="pocket", seed=0, pause_s=2.0)
    p = StepParams()
    s = detect_steps_in(w.recording)
    periodic = np.flatnonzero(s.window_periodicity >= p.min_periodicity)
    assert len(periodic) > 0.95 * len(s.window_t_s)
    assert np.all(np.abs(s.window_cadence_hz[periodic] - 0.86) < 0.05)
    gyr = w.recording.sensors[GYROSCOPE]
    wg = box_resample(gyr.t_s, gyr.values, s.grid_t_s)
    starts = np.round((s.window_t_s[periodic] - s.grid_t_s[0]) * p.fs_hz - 100).astype(int)
    r_w = window_lag_correlation(wg, starts, 200, p.fs_hz / s.window_cadence_hz[periodic])
    assert np.all(r_w < -0.5) and np.median(r_w) < -0.95
    assert np.all(median_of_neighbours(s.window_rotation_fraction, 3)[periodic] < 0.6)


@pytest.mark.parametrize("shake_hz", [0.6, 0.75, 0.9, 1.1, 1.3, 1.5])
def test_slow_shakes_keep_their_rotation_at_the_counted_frequency(shake_hz):
    """The stride guard leaves a shaken wrist alone: its rotation repeats every step period, so
    windows counted at the shake frequency keep ρ_ω near 1 (the band's bins near f_c / 2 hold
    part of a tone at f_c too: without the time-domain check, ρ_ω fell to 0.4 at these
    frequencies), and no step is counted."""
    for seed in (0, 1, 2):
        rec = synthesize_shaking(10.0, shake_hz=shake_hz, displacement_m=0.06, fs_hz=50.0, seed=seed)
        s = detect_steps_in(rec)
        assert s.count == 0
        at_f = (s.window_periodicity >= StepParams().min_periodicity) & (
            np.abs(s.window_cadence_hz / float(rec.meta["shake_hz"]) - 1) < 0.15)
        rho_w = median_of_neighbours(s.window_rotation_fraction, 3)[at_f]
        assert len(rho_w) and np.all(rho_w > 0.95), (seed, rho_w)


@settings(max_examples=15, deadline=None, derandomize=True)
@given(st.floats(0.6, 2.0), st.floats(0.02, 0.10), st.integers(0, 10_000), st.sampled_from([50.0, 100.0]))
def test_property_slow_shaking_has_no_steps(shake_hz, displacement_m, seed, fs_hz):
    """Below the generator's 2-6 Hz: a shaken phone turns at the frequency it moves at, so its
    swing index stays low whether it is counted at that frequency or, waved sideways (the
    magnitude then oscillates at twice it), at twice it."""
    rec = synthesize_shaking(10.0, shake_hz=shake_hz, displacement_m=displacement_m, fs_hz=fs_hz, seed=seed)
    assert detect_steps_in(rec).count == 0


def test_swing_index_exact_cases():
    """Acceleration at f on one axis and rotation at f/2 (a pendulum's tension and its swing): 1;
    rotation at f (a wrist shaking): -1; acceleration and rotation at f/2 (a phone waved at half
    the counted frequency): -1; no rotation: 0; no lag, or one longer than the window: NaN."""
    fs, f = 50.0, 1.25  # a 40-sample step period
    t = np.arange(600) / fs
    starts = np.array([0, 100, 200, 400])
    lag = np.full(4, fs / f)
    acc_f = np.outer(np.cos(2 * np.pi * f * t), [1.0, 0.0, 0.0]) + [-9.8, 0.0, 0.0]
    acc_half = np.outer(np.sin(np.pi * f * t), [0.0, 1.0, 0.0]) + [-9.8, 0.0, 0.0]
    rot_half = np.outer(np.cos(np.pi * f * t), [0.0, 0.0, 2.0]) + [0.01, 0.0, 0.0]  # a bias is harmless
    rot_f = np.outer(np.cos(2 * np.pi * f * t), [0.0, 0.6, 0.8])
    np.testing.assert_allclose(window_swing_index(acc_f, rot_half, starts, 200, lag), 1.0, atol=0.02)
    np.testing.assert_allclose(window_swing_index(acc_f, rot_f, starts, 200, lag), -1.0, atol=0.02)
    np.testing.assert_allclose(window_swing_index(acc_half, rot_half, starts, 200, lag), -1.0, atol=0.02)
    np.testing.assert_allclose(window_swing_index(acc_f, np.zeros((600, 3)), starts, 200, lag), 0.0, atol=1e-12)
    got = window_swing_index(acc_f, rot_half, starts, 200, np.array([40.0, np.nan, 40.0, 250.0]))
    assert np.isnan(got[1]) and np.isnan(got[3]) and np.all(got[[0, 2]] > 0.98)


@settings(max_examples=20, deadline=None)
@given(st.integers(40, 160), st.floats(0.5, 5.0), st.floats(0.0, 1.0), st.integers(0, 2**31 - 1))
def test_window_lag_correlation_matches_reference(win, f_hz, noise, seed):
    rng, fs, v, starts = _noisy_sinusoid_windows(win, f_hz, noise, seed)
    lag = rng.uniform(-2.0, win + 2.0, len(starts))
    lag = np.where(rng.uniform(size=len(starts)) < 0.3, np.round(lag), lag)  # integer lags too
    lag[rng.uniform(size=len(starts)) < 0.2] = np.nan
    for x in (v, v[:, 0]):  # three axes and one
        np.testing.assert_allclose(window_lag_correlation(x, starts, win, lag),
                                   window_lag_correlation_reference(x, starts, win, lag), atol=1e-9)


def test_sinusoid_fraction_separates_linear_from_elliptical_motion():
    fs = 50.0
    t = np.arange(400) / fs
    ph = 2 * np.pi * 2.0 * t
    starts = np.array([0, 100, 200])
    line = np.outer(np.sin(ph), [0.6, 0.0, 0.8]) + [0.0, 0.0, 9.8]
    circle = np.column_stack([np.sin(ph), np.cos(ph), np.zeros_like(ph)])
    gait = np.column_stack([0.45 * np.sin(ph - 0.3), np.zeros_like(ph), np.cos(ph) + 0.25 * np.cos(2 * ph - 0.6)])
    assert np.all(window_sinusoid_fraction(line, starts, 200, fs, 0.5) > 0.98)
    assert np.all(np.abs(window_sinusoid_fraction(circle, starts, 200, fs, 0.5) - 0.5) < 0.02)
    assert np.all(window_sinusoid_fraction(gait, starts, 200, fs, 0.5) < 0.85)
    assert np.all(window_sinusoid_fraction(np.zeros((400, 3)), starts, 200, fs, 0.5) == 0.0)


def _noisy_sinusoid_windows(win, f_hz, noise, seed, fs=50.0, n=300):
    """(rng, fs, a 3-axis sinusoid along a random axis plus noise, window starts a third of a window apart)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    x = np.outer(np.sin(2 * np.pi * f_hz * t), rng.normal(size=3)) + noise * rng.normal(size=(n, 3))
    return rng, fs, x, np.arange(0, n - win + 1, max(1, win // 3))


@settings(max_examples=15, deadline=None)
@given(st.integers(40, 160), st.floats(0.5, 5.0), st.floats(0.0, 0.3), st.floats(0.0, 1.0), st.integers(0, 2**31 - 1))
def test_window_sinusoid_fraction_matches_reference(win, f_hz, band_frac, noise, seed):
    rng, fs, a, starts = _noisy_sinusoid_windows(win, f_hz, noise, seed)
    np.testing.assert_allclose(
        window_sinusoid_fraction(a, starts, win, fs, 0.5, band_frac),
        window_sinusoid_fraction_reference(a, starts, win, fs, 0.5, band_frac),
        atol=1e-9,
    )


def test_rotation_fraction_exact_cases():
    """One axis at the centre frequency: 1; at half of it (a leg's swing, counted at the step
    frequency): 0; two axes in quadrature: 1/2; no rotation: 0; no centre: NaN."""
    fs = 50.0
    t = np.arange(400) / fs
    starts = np.array([0, 100, 200])
    c = np.full(3, 2.0)
    one = np.outer(np.sin(2 * np.pi * 2.0 * t), [0.6, 0.0, 0.8]) + [0.01, 0.02, 0.0]  # a bias is harmless
    half = np.outer(np.sin(2 * np.pi * 1.0 * t), [1.0, 0.0, 0.0])
    circle = np.column_stack([np.sin(2 * np.pi * 2.0 * t), np.cos(2 * np.pi * 2.0 * t), np.zeros_like(t)])
    assert np.all(window_rotation_fraction(one, starts, 200, fs, c, 0.5) > 0.99)
    assert np.all(window_rotation_fraction(half, starts, 200, fs, c, 0.5) < 0.01)
    assert np.all(window_rotation_fraction(half, starts, 200, fs, c / 2, 0.5) > 0.99)
    assert np.all(np.abs(window_rotation_fraction(circle, starts, 200, fs, c, 0.5) - 0.5) < 0.01)
    assert np.all(window_rotation_fraction(np.zeros((400, 3)), starts, 200, fs, c, 0.5) == 0.0)
    got = window_rotation_fraction(one, starts, 200, fs, np.array([2.0, np.nan, 2.0]), 0.5)
    assert np.isnan(got[1]) and np.all(got[[0, 2]] > 0.99)


@pytest.mark.parametrize("centre_hz", [0.6, 0.75, 0.86, 0.94, 1.2, 1.5])
def test_rotation_fraction_at_slow_cadences(centre_hz):
    """Below 1.57 Hz the band reaches the bins within one bin (0.25 Hz) of f_c / 2.  One axis at
    f_c / 2 (a limb's sway): the stride guard keeps those bins out, ρ_ω < 0.2 (it was ≈ 1 up to
    0.94 Hz, where the 0.5 Hz bin was in the band); one axis at f_c (a wrist shaking the phone):
    the rotation repeats every step period, the guard is off, ρ_ω ≈ 1."""
    fs = 50.0
    t = np.arange(600) / fs
    starts = np.array([0, 100, 200, 400])
    c = np.full(4, centre_hz)
    sway = np.outer(np.sin(np.pi * centre_hz * t + 0.3), [0.0, 1.0, 0.0])
    wrist = np.outer(np.sin(2 * np.pi * centre_hz * t + 0.3), [0.6, 0.0, 0.8])
    assert np.all(window_rotation_fraction(sway, starts, 200, fs, c, 0.5) < 0.2)
    assert np.all(window_rotation_fraction(wrist, starts, 200, fs, c, 0.5) > 0.98)


@settings(max_examples=15, deadline=None)
@given(st.integers(40, 160), st.floats(0.5, 5.0), st.floats(0.3, 4.0), st.floats(0.0, 0.3), st.floats(0.0, 1.0),
       st.integers(0, 2**31 - 1))
def test_window_rotation_fraction_matches_reference(win, f_hz, centre_hz, band_frac, noise, seed):
    rng, fs, w, starts = _noisy_sinusoid_windows(win, f_hz, noise, seed)
    centre = centre_hz * rng.uniform(0.8, 1.2, len(starts))
    centre[rng.uniform(size=len(starts)) < 0.2] = np.nan
    np.testing.assert_allclose(
        window_rotation_fraction(w, starts, win, fs, centre, 0.5, band_frac),
        window_rotation_fraction_reference(w, starts, win, fs, centre, 0.5, band_frac),
        atol=1e-9,
    )


def test_short_or_empty_input():
    s = detect_steps(np.arange(10) / 50.0, np.ones((10, 3)))
    assert s.count == 0 and s.cadence_hz.shape == (0,)
    with pytest.raises(ValueError, match="accel_mps2 must be"):
        detect_steps(np.arange(10), np.ones((9, 3)))
    with pytest.raises(DataError, match="no accelerometer"):
        detect_steps_in(Recording({"gyroscope": SensorSeries(np.arange(5.0), np.zeros((5, 3)))}))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(fs_hz=5.0), r"fs_hz = 5.0 is outside the allowed range \[10.0, 400.0\]"),
        (dict(signal="norm"), "signal"),
        (dict(band_hz=(3.0, 1.0)), "band_hz"),
        (dict(band_hz=(0.5, 30.0)), "fs_hz / 2"),
        (dict(filter_order=0), "filter_order"),
        (dict(cadence_range_hz=(0.1, 3.5)), "cadence_range_hz"),
        (dict(window_s=1.5), "window_s"),
        (dict(min_periodicity=1.5), "min_periodicity"),
        (dict(min_rms_mps2=2.0, max_rms_mps2=1.0), "max_rms_mps2"),
        (dict(interval_fraction=-0.1), "interval_fraction"),
        (dict(min_bout_steps=0), "min_bout_steps"),
        (dict(stride_fold_min=2.0), "stride_fold_min"),
        (dict(max_sinusoid_fraction=0.0), r"max_sinusoid_fraction = 0.0 is outside the allowed range \(0.0, 1.0\]"),
        (dict(sinusoid_band_frac=0.8), "sinusoid_band_frac"),
        (dict(max_rotation_fraction=0.0), r"max_rotation_fraction = 0.0 is outside the allowed range \(0.0, 1.0\]"),
        (dict(max_rotation_fraction=1.5), "max_rotation_fraction"),
        (dict(max_rotation_fraction="0.9"), "max_rotation_fraction"),
        (dict(min_swing_index=0.0), r"min_swing_index = 0.0 is outside the allowed range \(0.0, 1.0\]"),
        (dict(min_swing_index=1.5), "min_swing_index"),
        (dict(fill_gaps=1), "fill_gaps"),
        (dict(fill_threshold_factor=0.5), "fill_threshold_factor"),
    ],
)
def test_params_are_validated(kwargs, match):
    with pytest.raises(ValueError, match=match):
        StepParams(**kwargs)


@settings(max_examples=20, deadline=None)
@given(
    st.integers(20, 300),
    st.floats(0.002, 0.05),
    st.floats(10.0, 200.0),
    st.integers(0, 2**31 - 1),
)
def test_box_resample_matches_reference(n, dt_mean, fs_hz, seed):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.2, 1.8, n) * dt_mean)
    v = rng.normal(size=(n, 2))
    g = t[0] + np.arange(max(2, int((t[-1] - t[0]) * fs_hz))) / fs_hz
    np.testing.assert_allclose(box_resample(t, v, g), box_resample_reference(t, v, g), atol=1e-9)


@settings(max_examples=20, deadline=None)
@given(st.floats(0.6, 3.2), st.floats(0.0, 0.8), st.floats(0.0, 2.0), st.integers(0, 2**31 - 1))
def test_window_periodicity_matches_reference(cadence_hz, asym, noise, seed):
    rng = np.random.default_rng(seed)
    fs = 50.0
    t = np.arange(600) / fs
    ph = 2 * np.pi * cadence_hz * t
    x = np.cos(ph) + asym * np.cos(ph / 2) + noise * rng.normal(size=len(t))
    a = window_periodicity(x, 200, 25, 14, 100)
    b = window_periodicity_reference(x, 200, 25, 14, 100)
    for u, v in zip(a, b):
        np.testing.assert_allclose(u, v, atol=1e-9, equal_nan=True)


@settings(max_examples=12, deadline=None)
@given(
    st.sampled_from(["hand", "pocket", "bag", "armband", "swinging"]),
    st.floats(0.8, 1.9),
    st.sampled_from([25.0, 50.0, 100.0]),
    st.integers(0, 10_000),
)
def test_property_counts_within_one_percent(placement, speed_mps, fs_hz, seed):
    w = synthesize_walk([(0, 0), (0, 60), (30, 60)], speed_mps, placement=placement, fs_hz=fs_hz, seed=seed,
                        pause_s=2.0, jitter_s=0.2 / fs_hz)
    assert _count_ok(detect_steps_in(w.recording).count, w.step_count)


# --- real recordings (looser than the benchmark's targets) -----------------------------------


@pytest.mark.parametrize(
    "parts",
    [
        ("oxford-steps", "validation", "user2_backpocket_1506422483834.csv"),
        ("oxford-steps", "optimisation", "data", "Pixel_Jamie_Hard_InHand_1"),
    ],
)
def test_oxford_recordings(parts):
    from pdr.formats import load_recording

    rec = load_recording(shared_path(*parts))
    truth = rec.truth.step_count
    s = detect_steps_in(rec)
    assert abs(s.count - truth) / truth < 0.03
    assert 1.4 < np.median(s.cadence_hz) < 2.2


def test_ilc_walks_count_the_same_with_the_gyroscope():
    """Phones held in hand (they turn at the step frequency, ρ_ω up to 0.86): the gyroscope test
    changes no walk's count."""
    from pdr.formats import load_recording

    folder = shared_path("ilc20", "data", "site2", "F4", "path_data_files")
    for path in sorted(folder.glob("*.txt")):
        rec = load_recording(path)
        s = detect_steps_in(rec)
        assert np.isfinite(s.window_rotation_fraction).any()
        assert s.count == detect_steps_in(rec, StepParams(max_rotation_fraction=None)).count, path.name


def test_ilc_walk_cadence():
    from pdr.formats import load_recording

    folder = shared_path("ilc20", "data", "site2", "F4", "path_data_files")
    path = sorted(folder.glob("*.txt"))[0]
    rec = load_recording(path)
    s = detect_steps_in(rec)
    assert s.count > 10
    assert 1.4 < np.median(s.cadence_hz) < 2.2


def test_scalar_gait_signal_and_read_only_results():
    w = synthesize_walk(ROUTE, 1.3, seed=12)
    acc = w.recording.sensors[ACCELEROMETER]
    s = detect_steps(acc.t_s, np.linalg.norm(acc.values, axis=1))  # a ready-made magnitude
    assert _count_ok(s.count, w.step_count)
    with pytest.raises(ValueError):
        s.t_s[0] = 0.0  # read-only
    p = StepParams()
    with pytest.raises(AttributeError):
        p.fs_hz = 100.0  # frozen


def test_too_slow_sampling_warns_and_finds_nothing():
    from pdr.errors import ClipsWarning

    w = synthesize_walk(ROUTE, 1.3, fs_hz=5.0, seed=1)  # AndroSensor-like rates cannot show steps
    with pytest.warns(ClipsWarning, match="too slowly to see steps"):
        s = detect_steps_in(w.recording)
    assert s.count == 0


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=0, max_size=30), st.sampled_from([1, 3, 5, 7]))
def test_median_of_neighbours_agrees_with_a_loop(values, k):
    x = np.array(values, dtype=float)
    got = median_of_neighbours(x, k)
    h = k // 2
    ref = [float(np.median(x[max(0, i - h): i + h + 1])) for i in range(len(x))]
    np.testing.assert_allclose(got, ref)


def test_a_weak_shake_is_judged_over_neighbouring_windows():
    """2 cm at 2 Hz, seed 707: the wrist's tilt of gravity cancels most of the hand's acceleration
    and single windows' ρ scatter over 0.91–0.95 (8 steps counted, window by window); the median
    of three windows keeps every one of them above the bar (on the accelerometer alone: the
    gyroscope would reject them anyway)."""
    rec = synthesize_shaking(10.0, shake_hz=2.0, displacement_m=0.02, fs_hz=50.0, seed=707)
    acc_only = StepParams(max_rotation_fraction=None)
    s = detect_steps_in(rec, acc_only)
    assert s.window_sinusoid_fraction.min() < StepParams().max_sinusoid_fraction  # single windows do slip under
    assert s.count == 0
    assert detect_steps_in(rec, StepParams(sinusoid_median_windows=1, max_rotation_fraction=None)).count > 0
    assert detect_steps_in(rec, StepParams(sinusoid_median_windows=1)).count == 0
    with pytest.raises(ValueError, match="sinusoid_median_windows"):
        StepParams(sinusoid_median_windows=2)


def test_gravity_free_input_shorter_than_a_window():
    """Between half a window and one window of linear acceleration (a 3-4 s phyphox export): the
    principal-axis smoothing used to take the window's length and fail to broadcast."""
    w = synthesize_walk([(0, 0), (0, 10)], 1.3, fs_hz=50.0, seed=2)
    acc = w.recording.sensors[ACCELEROMETER]
    t = acc.t_s[:150]
    lin = acc.values[:150] - np.median(acc.values, axis=0)
    s = detect_steps(t, lin)
    assert s.grid_t_s.shape == s.gait_mps2.shape
    assert s.count <= 8
