"""Synthetic gait generator: exact ground truth, frames, determinism, placements."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pdr.recording import ACCELEROMETER, GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR
from pdr.stride import fit_profile
from pdr.synth import (
    EARTH_FIELD_UT,
    G_MPS2,
    INCLINATION_DEG,
    PLACEMENTS,
    MagDisturbance,
    _body_rate,
    _Orientation,
    cadence_for_speed,
    default_cadence_hz,
    rotation_to_quaternion,
    synthesize_shaking,
    synthesize_standing,
    synthesize_walk,
)

SQUARE = [(0, 0), (0, 30), (30, 30), (30, 0), (0, 0)]
QUIET = dict(accel_noise_mps2=0.0, gyro_noise_rads=0.0, gyro_bias_rads=0.0, mag_noise_ut=0.0, jitter_s=0.0)


def _rotate(q, v):
    """Rotate device vectors v (n, 3) by unit quaternions q (n, 4) = (x, y, z, w) into the world."""
    u, w = q[:, :3], q[:, 3:4]
    t = 2 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def test_truth_is_consistent_with_the_polyline():
    w = synthesize_walk(SQUARE, 1.3, seed=3, pause_s=2.0)
    assert w.distance_m == pytest.approx(120.0)
    assert w.stride_m.sum() == pytest.approx(w.distance_m, abs=1e-9)
    assert w.step_count == len(w.step_times_s) == w.recording.truth.step_count == len(w.stride_m)
    np.testing.assert_array_equal(w.recording.truth.step_times_s, w.step_times_s)
    assert np.all(np.diff(w.step_times_s) > 0)
    # walking starts after the pause and ends on the last step
    t_wp = w.recording.truth.waypoints_t_s
    assert t_wp[0] == pytest.approx(2.0)
    assert w.step_times_s[-1] == pytest.approx(t_wp[-1])
    assert t_wp[-1] - t_wp[0] == pytest.approx(120.0 / 1.3)
    np.testing.assert_array_equal(w.recording.truth.waypoints_xy_m, np.asarray(SQUARE, float))
    # the default cadence at 1.3 m/s is 1.8 Hz (± the 1.5 % rhythm variability)
    assert np.median(w.cadence_hz) == pytest.approx(1.8, rel=0.03)
    assert np.median(w.stride_m) == pytest.approx(1.3 / 1.8, rel=0.03)
    assert w.recording.format == "synthetic"


def test_positions_headings_and_turns():
    w = synthesize_walk(SQUARE, 1.0, seed=1)
    t, xy, h = w.truth_t_s, w.truth_xy_m, w.heading_deg
    t_wp = w.recording.truth.waypoints_t_s
    for k, expected in enumerate([0.0, 90.0, 180.0, 270.0]):  # north, east, south, west legs
        mid = (t > t_wp[k] + 1) & (t < t_wp[k + 1] - 1)
        assert np.all(np.abs(h[mid] - expected) < 1e-9)
    np.testing.assert_allclose(w.turn_delta_deg, [90.0, 90.0, 90.0])
    np.testing.assert_allclose(w.turn_t_s, t_wp[1:-1])
    # position at the waypoint times
    for tk, p in zip(t_wp, SQUARE):
        i = np.argmin(np.abs(t - tk))
        assert np.hypot(*(xy[i] - p)) < 1.0 * 0.011  # within one sample of walking at 1 m/s


def test_turn_angles_are_signed_and_wrap():
    # north-west (315°) to north-east (45°): +90 through north, not -270
    w = synthesize_walk([(0, 0), (-10, 10), (0, 20), (-10, 30)], 1.2)
    np.testing.assert_allclose(w.turn_delta_deg, [90.0, -90.0])
    assert np.all((w.heading_deg >= 0) & (w.heading_deg < 360))


def test_speed_per_leg_and_callable():
    w = synthesize_walk([(0, 0), (0, 10), (10, 10)], [1.0, 2.0])
    t_wp = w.recording.truth.waypoints_t_s
    np.testing.assert_allclose(np.diff(t_wp), [10.0, 5.0])
    w2 = synthesize_walk([(0, 0), (0, 20)], lambda t: 1.0 + 0.01 * t)
    # ∫(1 + 0.01 t) dt = 20  ->  t = 100 (sqrt(1 + 0.4) - 1) = 18.33 s
    assert w2.recording.truth.waypoints_t_s[-1] == pytest.approx(100 * (math.sqrt(1.4) - 1), abs=0.02)
    assert w2.stride_m.sum() == pytest.approx(20.0)


def test_stride_grows_with_speed_and_follows_a_profile():
    strides = [np.median(synthesize_walk([(0, 0), (0, 40)], v).stride_m) for v in (0.8, 1.3, 1.9)]
    assert strides[0] < strides[1] < strides[2]
    assert default_cadence_hz(1.3) == pytest.approx(1.8)
    prof = fit_profile([(100, 140, 90.0), (100, 100, 55.0)])  # 0.714 m at 1.56 Hz, 1.0 m at 1.82 Hz
    w = synthesize_walk([(0, 0), (0, 60)], 100 / 55.0, profile=prof, rhythm_variability=0.0)
    assert np.median(w.stride_m) == pytest.approx(1.0, rel=0.01)
    assert cadence_for_speed(100 / 90.0, prof) == pytest.approx(140 / 90.0)


def test_frames_gravity_field_and_rotation_vector():
    w = synthesize_walk(SQUARE, 1.3, placement="pocket", pause_s=3.0, **QUIET)
    rec = w.recording
    a = rec.sensors[ACCELEROMETER]
    rest = a.t_s < 2.5
    np.testing.assert_allclose(np.linalg.norm(a.values[rest], axis=1), G_MPS2, atol=1e-9)
    q = rec.sensors[ROTATION_VECTOR].values
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    # specific force in ENU averages to +g up over the walk
    a_w = _rotate(q, a.values)
    assert np.mean(a_w[:, 2]) == pytest.approx(G_MPS2, abs=0.05)
    assert abs(np.mean(a_w[:, 0])) < 0.05 and abs(np.mean(a_w[:, 1])) < 0.05
    # magnetometer: |B| = 45 µT; in ENU (0, B cos I, -B sin I)
    m = rec.sensors[MAGNETOMETER].values
    np.testing.assert_allclose(np.linalg.norm(m, axis=1), EARTH_FIELD_UT, atol=1e-9)
    inc = math.radians(INCLINATION_DEG)
    b_enu = [0.0, EARTH_FIELD_UT * math.cos(inc), -EARTH_FIELD_UT * math.sin(inc)]
    np.testing.assert_allclose(_rotate(q, m), np.tile(b_enu, (len(m), 1)), atol=1e-9)


def test_gyroscope_integrates_to_the_turns():
    w = synthesize_walk(SQUARE, 1.3, **QUIET)
    rec = w.recording
    g = rec.sensors[GYROSCOPE]
    q = rec.sensors[ROTATION_VECTOR].values
    yaw_rate_up = _rotate(q, g.values)[:, 2]  # counter-clockwise about up
    total_deg = np.degrees(np.trapezoid(yaw_rate_up, g.t_s))
    assert total_deg == pytest.approx(-270.0, abs=1.0)  # three clockwise 90° turns


@settings(max_examples=25, deadline=None)
@given(
    st.floats(-3.0, 3.0), st.floats(0.1, 6.0), st.floats(-2.0, 2.0), st.floats(-3.0, 3.0),
    st.floats(-0.8, 0.8), st.floats(0.1, 12.0), st.sampled_from(sorted(PLACEMENTS)),
)
def test_orientation_fast_path_matches_matrices(a_h, w_h, rate_h, h0, a_th, w_th, placement):
    """The closed-form device transforms, quaternion and body rate agree with the plain matrices.

    The body-rate reference is a central difference, whose error is about dt**2/6 times the third
    derivative of the rotation (up to 1e-3 rad/s at dt = 1 ms for the fastest motions drawn here),
    so it runs at dt = 0.1 ms."""
    t = np.linspace(0.0, 3.0, 30001)
    h = h0 + rate_h * t + a_h * np.sin(w_h * t)
    th = a_th * np.sin(w_th * t + 0.3)
    o = _Orientation(h, th, PLACEMENTS[placement].base)
    r = o.matrices()
    v = np.random.default_rng(0).normal(size=(len(t), 3))
    np.testing.assert_allclose(o.to_device(v), np.einsum("nji,nj->ni", r, v), atol=1e-12)
    c, s_ = np.cos(h), np.sin(h)  # body (right, forward, up) -> ENU
    v_world = np.column_stack([c * v[:, 0] + s_ * v[:, 1], -s_ * v[:, 0] + c * v[:, 1], v[:, 2]])
    np.testing.assert_allclose(o.body_to_device(v), o.to_device(v_world), atol=1e-12)
    q = o.quaternion()
    np.testing.assert_allclose(q, rotation_to_quaternion(r), atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    # analytic body rate = finite-difference rate [ω]x = Rᵀ dR/dt of the matrices
    np.testing.assert_allclose(o.body_rate(t)[1:-1], _body_rate(r, t)[1:-1], atol=1e-3)


def test_seed_determinism():
    a = synthesize_walk(SQUARE, 1.3, seed=7, placement="bag")
    b = synthesize_walk(SQUARE, 1.3, seed=7, placement="bag")
    c = synthesize_walk(SQUARE, 1.3, seed=8, placement="bag")
    for name in (ACCELEROMETER, GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR):
        np.testing.assert_array_equal(a.recording.sensors[name].values, b.recording.sensors[name].values)
        np.testing.assert_array_equal(a.recording.sensors[name].t_s, b.recording.sensors[name].t_s)
    np.testing.assert_array_equal(a.step_times_s, b.step_times_s)
    assert not np.array_equal(a.recording.sensors[ACCELEROMETER].values, c.recording.sensors[ACCELEROMETER].values)


@pytest.mark.parametrize(
    "placement, axis, sign",
    [("hand", 2, +1), ("pocket", 1, -1), ("armband", 1, +1), ("bag", 2, +1), ("swinging", 0, -1)],
)
def test_placement_mounting(placement, axis, sign):
    """Gravity shows on the device axis the placement says points up (hand: z, pocket: -y ...)."""
    w = synthesize_walk([(0, 0), (0, 30)], 1.3, placement=placement, **QUIET)
    mean = w.recording.sensors[ACCELEROMETER].values.mean(axis=0)
    assert sign * mean[axis] > 0.7 * G_MPS2
    if placement in ("swinging", "pocket"):
        # a swinging arm or thigh adds its centripetal acceleration r θ'² along the limb, positive on
        # average (pocket: r = 0.3 m, θ0 = 25°, stride 0.9 Hz -> up to r θ0² ω² / 2 ≈ 0.9 m/s²)
        assert G_MPS2 < np.linalg.norm(mean) < 1.5 * G_MPS2
    else:
        assert np.linalg.norm(mean) == pytest.approx(G_MPS2, rel=0.05)


def test_sample_times_jitter_rate_and_include():
    w = synthesize_walk([(0, 0), (0, 20)], 1.3, fs_hz=50, jitter_s=0.004, t0_s=1000.0, include=(ACCELEROMETER,))
    rec = w.recording
    assert set(rec.sensors) == {ACCELEROMETER}
    t = rec.sensors[ACCELEROMETER].t_s
    assert np.all(np.diff(t) > 0)
    assert np.std(np.diff(t)) > 0.002
    assert rec.sensors[ACCELEROMETER].mean_rate_hz == pytest.approx(50, rel=0.01)
    assert t[0] == pytest.approx(1000.0, abs=0.01)


def test_magnetic_disturbance_and_hard_iron():
    dist = MagDisturbance(0.0, 15.0, 3.0, (30.0, 0.0, 0.0))
    w = synthesize_walk([(0, 0), (0, 30)], 1.3, mag_disturbance=[dist], hard_iron_ut=(5.0, 0, 0), **QUIET)
    m = w.recording.sensors[MAGNETOMETER].values
    w2 = synthesize_walk([(0, 0), (0, 30)], 1.3, mag_disturbance=[(0.0, 15.0, 3.0, (30.0, 0.0, 0.0))], **QUIET)
    m2 = w2.recording.sensors[MAGNETOMETER].values
    np.testing.assert_allclose(m2 + [5.0, 0, 0], m, atol=1e-9)  # hard iron is a device-frame offset
    d = np.hypot(w2.truth_xy_m[:, 0], w2.truth_xy_m[:, 1] - 15.0)
    mag = np.linalg.norm(m2, axis=1)
    assert mag[d < 0.3].min() > 53.0  # |B + (30, 0, 0)| = 54.1 µT at the centre
    np.testing.assert_allclose(mag[d > 12.0], EARTH_FIELD_UT, atol=1e-3)


def test_standing_and_shaking_have_no_steps():
    st_ = synthesize_standing(20.0, seed=2, accel_noise_mps2=0.0, tremor_mps2=0.0)
    a = st_.sensors[ACCELEROMETER].values
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), G_MPS2, atol=1e-9)
    assert st_.truth.step_count == 0 and len(st_.truth.step_times_s) == 0
    sh = synthesize_shaking(10.0, seed=2)
    f = float(sh.meta["shake_hz"])
    assert 3.0 <= f <= 6.0 and sh.truth.step_count == 0
    mag = np.linalg.norm(sh.sensors[ACCELEROMETER].values, axis=1)
    assert np.percentile(mag, 99) > 3 * G_MPS2  # a vigorous shake
    assert np.max(np.abs(sh.sensors[ACCELEROMETER].values)) <= 78.5


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(waypoints_xy_m=[(0, 0)]), "waypoints_xy_m"),
        (dict(waypoints_xy_m=[(0, 0), (0, 0)]), "zero length"),
        (dict(waypoints_xy_m=SQUARE, placement="head"), "placement"),
        (dict(waypoints_xy_m=SQUARE, speed_mps=9.0), "speed_mps"),
        (dict(waypoints_xy_m=SQUARE, speed_mps=[1.0, 1.2]), "one per leg"),
        (dict(waypoints_xy_m=SQUARE, fs_hz=1.0), "fs_hz"),
        (dict(waypoints_xy_m=SQUARE, jitter_s=-1.0), "jitter_s"),
        (dict(waypoints_xy_m=SQUARE, include=("barometer",)), "unknown sensor"),
    ],
)
def test_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        synthesize_walk(**kwargs)


@pytest.mark.parametrize("fs_hz", [100.0, 400.0])
def test_a_noiseless_gyroscope_integrates_to_the_heading_with_a_jittered_clock(fs_hz):
    """The yaw is a function of time (smoothed on the nominal grid, read at the jittered sample
    times), so its derivative, the gyroscope, integrates back to it: before, a 1 ms jitter at
    400 Hz left the integrated heading 85 degrees off (100 Hz: 9 degrees)."""
    from pdr.heading import estimate_heading

    w = synthesize_walk([(0, 0), (0, 40), (30, 40), (30, 10), (10, 10)], 1.3, fs_hz=fs_hz, seed=1, jitter_s=0.001,
                        gyro_bias_rads=0.0, gyro_noise_rads=0.0, pause_s=3)
    h = estimate_heading(w.recording, "gyro")
    k = np.searchsorted(w.truth_t_s, h.t_s).clip(0, len(w.truth_t_s) - 1)
    err = (h.heading_deg - w.heading_deg[k] + 180.0) % 360.0 - 180.0
    assert abs(err[-1]) < 3.0 and np.median(np.abs(err)) < 3.0
