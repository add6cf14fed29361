"""Walking direction for any phone placement (pdr.walking_direction): synthetic walks with exact
answers for every placement, a closed-form gait with a real walker's phase, the real ILC walks."""

from __future__ import annotations

import glob
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pdr.heading import estimate_heading, gravity_up, rotation_vector_heading, rotation_vector_up, wrap_pi
from pdr.recording import ACCELEROMETER, GYROSCOPE, ROTATION_VECTOR
from pdr.resample import resample_linear, uniform_grid
from pdr.synth import synthesize_walk
from pdr.walking_direction import (
    GaitOffset,
    classify_placement,
    dominant_step_hz,
    gait_offset,
    walking_offset,
    window_sums,
    window_sums_reference,
)

from conftest import shared_path

PATH = [(0, 0), (0, 40), (30, 40), (30, 0), (0, 10)]  # three turns, 145 m
PLACEMENTS = ("hand", "pocket", "bag", "armband", "swinging")
NO_RV = ("accelerometer", "gyroscope", "magnetometer")
FS = 50.0


@pytest.fixture(scope="module")
def walks():
    return {pl: synthesize_walk(PATH, 1.3, placement=pl, seed=2) for pl in PLACEMENTS}


def _grid(rec):
    acc = rec.sensors[ACCELEROMETER]
    t = uniform_grid(acc.t_s[0], acc.t_s[-1], FS)
    return t, resample_linear(acc, t)


def _truth(w, t):
    return np.interp(t, w.truth_t_s, np.unwrap(np.radians(w.heading_deg)))


@pytest.fixture(scope="module")
def synth_lead_deg(walks):
    """pdr.synth's own phase of forward vs vertical acceleration, measured on its hand-held walk
    (device y = walking direction), as one would calibrate it on a walker: the synthetic gait
    lags where real walkers lead (module notes), so the full-heading tests below use it."""
    t, a = _grid(walks["hand"].recording)
    q = resample_linear(walks["hand"].recording.sensors[ROTATION_VECTOR], t)
    g = gait_offset(rotation_vector_up(q), a, (0.0, 1.0, 0.0), FS)
    # β is that of the direction gait_offset chose; seen from device y it is β + 180° if that was −y
    backwards = np.abs(g.offset_rad) > 0.5 * math.pi
    return math.degrees(float(np.nanmedian(wrap_pi(g.lead_rad + np.where(backwards, math.pi, 0.0)))))


# --- the circular/windowed helper against a plain reference -----------------------------------
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 70), half=st.integers(0, 30), cplx=st.booleans())
def test_window_sums_agree_with_reference(seed, n, half, cplx):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 2))
    if cplx:
        x = x + 1j * rng.normal(size=(n, 2))
    np.testing.assert_allclose(window_sums(x, half), window_sums_reference(x, half), atol=1e-9)


def test_window_sums_rejects_bad_half_window():
    with pytest.raises(ValueError, match="half_window must be an integer >= 0, got -1"):
        window_sums(np.ones(3), -1)


# --- placement ----------------------------------------------------------------------------------
def test_classify_placement_from_gravity_and_rotation(walks):
    got = {}
    for pl, w in walks.items():
        t, a = _grid(w.recording)
        got[pl] = classify_placement(gravity_up(t, a), resample_linear(w.recording.sensors[GYROSCOPE], t), FS)
    assert got["hand"] == "flat"
    assert got["pocket"] == "upright" and got["armband"] == "upright"
    assert got["bag"] == "tilted"
    assert got["swinging"] in ("upright", "swinging")


def test_dominant_step_hz_finds_the_cadence(walks):
    t, a = _grid(walks["pocket"].recording)
    f = dominant_step_hz(np.einsum("ij,ij->i", a, gravity_up(t, a)), FS)
    cad = float(np.median(walks["pocket"].cadence_hz[1:]))
    assert abs(f - cad) < 0.1  # Welch bins of 1/8 Hz


# --- the gait axis: exact for every placement (independent of the phase convention) ------------
@pytest.mark.parametrize("placement", PLACEMENTS)
def test_gait_axis_matches_true_offset(walks, placement):
    w = walks[placement]
    t, a = _grid(w.recording)
    q = resample_linear(w.recording.sensors[ROTATION_VECTOR], t)
    up = rotation_vector_up(q)
    fwd = (0.0, 0.0, 1.0) if placement in ("pocket", "armband") else (0.0, 1.0, 0.0)
    g = gait_offset(up, a, fwd, FS)
    true_off = wrap_pi(_truth(w, t) - rotation_vector_heading(q, fwd))
    walking = (t > t[0] + 10) & (t < t[-1] - 10)
    axis_err = np.degrees(np.abs(wrap_pi(2 * (g.offset_rad - true_off)) / 2))[walking]
    assert g.confident[walking].all()
    assert np.median(axis_err) < 2.0 and np.percentile(axis_err, 95) < 4.0


def test_real_walker_phase_resolves_the_sign():
    """A closed-form gait with a real walker's phase (forward acceleration leads the vertical by
    60°, ILC hand-held median ~50°), a stride-frequency lateral sway, the phone upright with its
    screen facing backwards: the default convention finds the walking direction behind device z."""
    rng = np.random.default_rng(1)
    t = np.arange(0, 60, 1 / FS)
    phi = 2 * math.pi * 1.8 * t
    up_d, walk_d, right_d = np.array([0, 1.0, 0]), np.array([0, 0, -1.0]), np.array([-1.0, 0, 0])
    for lead_deg, expect_deg in ((60.0, 180.0), (-120.0, 0.0)):
        av = 2.4 * np.cos(phi)
        af = 1.1 * np.cos(phi + math.radians(lead_deg))
        ar = 0.6 * np.sin(phi / 2)
        acc = (9.81 + av)[:, None] * up_d + af[:, None] * walk_d + ar[:, None] * right_d
        acc = acc + rng.normal(0, 0.1, acc.shape)
        g = gait_offset(np.tile(up_d, (t.size, 1)), acc, (0.0, 0.0, 1.0), FS)
        err = np.degrees(np.abs(wrap_pi(g.offset_rad - math.radians(expect_deg))))
        assert np.max(err) < 3.0, lead_deg
        # β of the direction chosen: +60° both times (−120° seen from the direction not chosen)
        assert abs(math.degrees(np.nanmedian(g.lead_rad)) - 60.0) < 5.0


def test_gait_offset_without_walking_is_not_confident():
    t = np.arange(0, 30, 1 / FS)
    acc = np.tile([0.0, 0.0, 9.81], (t.size, 1)) + np.random.default_rng(0).normal(0, 0.02, (t.size, 3))
    g = gait_offset(np.tile([0.0, 0.0, 1.0], (t.size, 1)), acc, (0.0, 1.0, 0.0), FS, step_hz=1.8)
    assert not g.any_confident
    assert walking_offset("upright", (0, 0, 1), g) == (None, "device")


@pytest.mark.parametrize("kw, msg", [
    ({"window_s": 1.0}, r"window_s must be in \[2, 600\] s, got 1.0"),
    ({"forward_lead_deg": 200.0}, r"forward_lead_deg must be in \[-180, 180\] degrees, got 200.0"),
    ({"min_coherence": 1.5}, r"min_coherence must be in \[0, 1\), got 1.5"),
    ({"sign_window_s": 5.0}, r"sign_window_s must be in \[window_s, 7200\] s, got 5.0"),
    ({"min_step_rms_mps2": -1.0}, r"min_step_rms_mps2 must be >= 0 m/s², got -1.0"),
])
def test_gait_offset_parameter_errors(kw, msg):
    z = np.zeros((100, 3))
    with pytest.raises(ValueError, match=msg):
        gait_offset(z, z, (0, 1, 0), FS, **kw)


# --- which sign: device-axis continuity for a horizontal top edge, gait phase otherwise ----------
def _const_offset(deg, n=50):
    return GaitOffset(np.full(n, math.radians(deg)), np.full(n, 0.9), np.ones(n, bool), 1.8)


def test_walking_offset_rules():
    back = _const_offset(-160.0)  # the phase says: 160° left of the forward axis
    d, how = walking_offset("tilted", (0, 1, 0), back)  # top edge forward: axis continuity
    assert how == "axis" and np.allclose(np.degrees(d), 20.0)
    d, how = walking_offset("upright", (0, 0, 1), back)  # top edge vertical: the phase decides
    assert how == "phase" and np.allclose(np.degrees(d), -160.0)
    d, how = walking_offset("tilted", (0, 1, 0), _const_offset(80.0))  # sideways: phase
    assert how == "phase" and np.allclose(np.degrees(d), 80.0)
    assert walking_offset("flat", (0, 1, 0), back) == (None, "device")
    assert walking_offset("upright", (0, 1, 0), _const_offset(8.0)) == (None, "device")  # < 15°
    with pytest.raises(ValueError, match="placement must be one of"):
        walking_offset("sofa", (0, 1, 0), back)
    with pytest.raises(ValueError, match=r"min_offset_deg must be in \[0, 180\] degrees, got -1"):
        walking_offset("upright", (0, 1, 0), back, min_offset_deg=-1)


# --- the walking heading of estimate_heading, every placement, with turns ------------------------
@pytest.mark.parametrize("placement", PLACEMENTS)
@pytest.mark.parametrize("include", [None, NO_RV], ids=["rv", "compass"])
def test_walking_heading_every_placement(walks, synth_lead_deg, placement, include):
    if include is None:
        w = walks[placement]
    else:
        w = synthesize_walk(PATH, 1.3, placement=placement, seed=2, include=include)
    # gravity="auto": the compass' tilt compensation with the gyroscope-stabilised up (a swinging
    # phone's compass is ~15° off with the default low-passed up; see estimate_heading)
    h = estimate_heading(w.recording, gravity="auto")  # default gait_lead_deg (+90°, textbook gait)
    e = np.degrees(np.abs(wrap_pi(h.at(w.truth_t_s) - np.radians(w.heading_deg))))
    assert np.median(e) < 3.0 and np.percentile(e, 90) < 5.0
    # the gait was added exactly where the device axis is off (pocket ~90°, bag 30°, arm band 90°)
    dev = estimate_heading(w.recording, walking_direction="device", gravity="auto")
    e_dev = np.degrees(np.abs(wrap_pi(dev.at(w.truth_t_s) - np.radians(w.heading_deg))))
    applied = bool(np.median(e_dev) > 15.0)
    assert applied == (placement in ("pocket", "bag", "armband"))
    assert h.source.endswith("+gait") == applied
    assert (h.walking_offset_rad is not None) == applied
    assert h.placement == {"hand": "flat", "bag": "tilted"}.get(placement, h.placement)


def test_hand_is_unchanged_by_auto(walks):
    rec = walks["hand"].recording
    a, b = estimate_heading(rec), estimate_heading(rec, walking_direction="device")
    np.testing.assert_array_equal(a.heading_rad, b.heading_rad)
    assert a.source == b.source == "smoothed" and a.placement == "flat" and a.walking_offset_rad is None


def test_device_axis_is_off_without_the_gait(walks):
    """What the gait fixes: the device-axis heading is ~90° off in a pocket, ~30° in a bag."""
    for pl, off in (("pocket", 90.0), ("bag", 30.0), ("armband", 90.0)):
        w = walks[pl]
        h = estimate_heading(w.recording, walking_direction="device")
        e = np.degrees(np.abs(wrap_pi(h.at(w.truth_t_s) - np.radians(w.heading_deg))))
        assert abs(np.median(e) - off) < 5.0


def test_explicit_axis_or_offset_means_device(walks):
    rec = walks["pocket"].recording
    assert estimate_heading(rec, forward_axis="z").source == "smoothed"
    assert estimate_heading(rec, placement_offset_deg=-90.0).source == "smoothed"


# --- real data: the phase convention on real walkers --------------------------------------------
def test_ilc_hand_held_phase_convention_and_flat_placement():
    """On the real hand-held ILC walks (device y = walking direction): every walk is "flat" (so
    ``auto`` keeps the device axis), and the default phase convention alone (no continuity) puts
    the gait direction within 90° of device y in most walks (24 of 26 when measured)."""
    from pdr.formats import load_recording

    paths = sorted(glob.glob(str(shared_path("ilc20", "data", "site2", "F4", "path_data_files") / "*.txt")))
    assert len(paths) >= 20
    right_sign, axis_dev = 0, []
    for p in paths:
        rec = load_recording(p)
        t, a = _grid(rec)
        up = gravity_up(t, a)
        assert classify_placement(up, None, FS) == "flat"
        q = resample_linear(rec.sensors[ROTATION_VECTOR], t)
        g = gait_offset(rotation_vector_up(q), a, (0.0, 1.0, 0.0), FS)
        d = np.degrees(float(np.median(np.unwrap(g.offset_rad[g.confident]))))
        d = (d + 180) % 360 - 180
        right_sign += abs(d) < 90
        axis_dev.append(min(abs(d), 180 - abs(d)))
    assert right_sign >= 0.85 * len(paths)
    # the gait axis of a hand-held phone sits ~20° off its top edge: why "flat" keeps the device axis
    assert 5.0 < np.median(axis_dev) < 35.0
