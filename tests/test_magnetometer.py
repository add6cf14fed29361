"""Hard-iron calibration of the magnetometer from the walk (pdr.magnetometer), on synthetic
readings and walks with exact answers, and on the real walks where the phone was (not) calibrated."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from conftest import shared_path
from hypothesis import given, settings
from hypothesis import strategies as st

from pdr import magnetometer as M
from pdr.heading import estimate_heading
from pdr.synth import MagDisturbance, synthesize_walk

DIP_DEG, FIELD_UT = 64.0, 48.0  # a mid-latitude earth field (Zurich)


def readings(yaw_rad, offset_ut, tilt_deg=3.0, noise_ut=0.3, seed=0):
    """A phone held about flat, turned to ``yaw_rad``, swaying by ``tilt_deg``: (up, m) in the device frame."""
    rng = np.random.default_rng(seed)
    n = len(yaw_rad)
    b_world = FIELD_UT * np.array([0.0, math.cos(math.radians(DIP_DEG)), -math.sin(math.radians(DIP_DEG))])  # ENU
    ups, ms = [], []
    for k in range(n):
        ax, ay = np.radians(rng.normal(0, tilt_deg, 2))
        c, s = math.cos(yaw_rad[k]), math.sin(yaw_rad[k])
        rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])  # device yaw (world from device)
        rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
        ry = np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
        r = rz @ rx @ ry
        ups.append(r.T @ np.array([0.0, 0.0, 1.0]))
        ms.append(r.T @ b_world + offset_ut + rng.normal(0, noise_ut, 3))
    return np.array(ups), np.array(ms)


@settings(max_examples=15, deadline=None)
@given(bx=st.floats(-30, 30), by=st.floats(-30, 30), bz=st.floats(-60, 60), seed=st.integers(0, 1000))
def test_the_offset_of_a_walk_that_turns_all_round_is_found(bx, by, bz, seed):
    yaw = np.linspace(0, 4 * math.pi, 600)
    up, m = readings(yaw, np.array([bx, by, bz]), seed=seed)
    fit = M.fit_hard_iron(up, m)
    if math.hypot(bx, by) < 6.0:  # a small offset (beside a vertical one the sway mixes in) may be left alone
        assert not fit.accepted or np.allclose(fit.offset_ut[:2], (bx, by), atol=0.7)
        return
    assert fit.accepted, fit.reason
    assert np.allclose(fit.offset_ut[:2], (bx, by), atol=0.7)  # what moves the heading of a flat phone
    assert fit.spread_after_ut <= M.MAX_SPREAD_RATIO * fit.spread_before_ut


def test_a_calibrated_phone_and_a_straight_walk_are_left_alone():
    up, m = readings(np.linspace(0, 4 * math.pi, 600), np.zeros(3))
    fit = M.fit_hard_iron(up, m)
    assert not fit.accepted and "below" in fit.reason and fit.offset_ut == (0.0, 0.0, 0.0)
    up, m = readings(np.radians(np.linspace(10, 70, 600)), np.array([15.0, -10.0, 20.0]))  # turned through 60°
    fit = M.fit_hard_iron(up, m)
    assert not fit.accepted and "of the circle" in fit.reason


def test_bad_arrays_are_refused():
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        M.fit_hard_iron(np.zeros((5, 2)), np.zeros((5, 2)))
    with pytest.raises(ValueError, match="finite"):
        M.fit_hard_iron(np.full((60, 3), np.nan), np.ones((60, 3)))
    assert not M.fit_hard_iron(np.tile([0, 0, 1.0], (10, 1)), np.ones((10, 3))).accepted  # too few readings


def test_gyro_agreement_measures_the_compass_turns_against_the_gyroscope():
    g = np.linspace(0, 6 * math.pi, 2000)  # three turns round
    assert M.gyro_agreement_deg(g + 1.0, g, 50) == pytest.approx(0.0, abs=1e-9)  # a constant offset: agreed
    z = g + math.radians(30) * np.sin(g)  # a hard iron's error: a sinusoid of the heading
    assert M.gyro_agreement_deg(z, g, 150) > 15.0  # across turns of 81°
    assert math.isnan(M.gyro_agreement_deg(g[:10], g[:10], 50))


# --- in estimate_heading ------------------------------------------------------------------------
LOOP = np.array([[0, 0], [0, 40], [40, 40], [40, 0], [0, 0], [0, 40], [40, 40]], float)


def median_error_deg(h, w):
    e = np.angle(np.exp(1j * (h.at(w.truth_t_s) - np.radians(w.heading_deg))))
    return float(np.degrees(np.median(np.abs(e))))


def test_a_phone_with_a_hard_iron_walks_the_right_way_once_it_is_removed():
    w = synthesize_walk(LOOP, 1.3, hard_iron_ut=(12.0, -9.0, 20.0), seed=3)
    off = estimate_heading(w.recording, "compass", hard_iron="off")
    auto = estimate_heading(w.recording, "compass")
    assert median_error_deg(off, w) > 8.0  # the uncalibrated compass
    assert auto.hard_iron.accepted and median_error_deg(auto, w) < 3.0
    assert np.allclose(auto.hard_iron.offset_ut[:2], (12.0, -9.0), atol=1.5)
    assert median_error_deg(estimate_heading(w.recording), w) < 3.0  # the default smoothed heading too


def test_a_buildings_field_is_not_taken_for_the_phones():
    # steel columns along the corridors, no offset: the field's norm varies with the place, not the heading
    cols = [MagDisturbance(x, y, 3.0, (25.0 * math.cos(k), 25.0 * math.sin(k), 10.0))
            for k, (x, y) in enumerate([(0, 10), (0, 30), (15, 40), (30, 40), (40, 25), (40, 8), (20, 0)])]
    w = synthesize_walk(LOOP, 1.3, mag_disturbance=cols, seed=4)
    off = estimate_heading(w.recording, "smoothed", measurement="compass", hard_iron="off")
    auto = estimate_heading(w.recording, "smoothed", measurement="compass")
    assert median_error_deg(auto, w) <= median_error_deg(off, w) + 0.5
    if not auto.hard_iron.accepted:
        assert auto.hard_iron.reason


def test_hard_iron_option_is_validated():
    w = synthesize_walk(LOOP[:3], 1.3, seed=1)
    with pytest.raises(ValueError, match="hard_iron must be 'auto' or 'off'"):
        estimate_heading(w.recording, hard_iron="on")


# --- real phones ----------------------------------------------------------------------------------
def test_the_uncalibrated_samsung_outdoors_and_the_calibrated_ilc_phones():
    from pdr.formats import load_recording

    eth = shared_path("sensorlogger-eth", "data", "2023-03-17_15-50-47")
    ilc = shared_path("ilc20", "data", "site2", "F4", "path_data_files")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        h = estimate_heading(load_recording(eth))
        assert h.hard_iron.accepted and 5.0 < math.hypot(*h.hard_iron.offset_ut[:2]) < 15.0
        accepted = [estimate_heading(load_recording(f)).hard_iron.accepted for f in sorted(ilc.glob("*.txt"))[:8]]
    assert not any(accepted)  # Android had calibrated them; the building's field is not an offset


def test_clips_pdr_says_it_removed_a_hard_iron_and_records_it(tmp_path, clips):
    import json

    from pdr.formats.writers import write_sensor_logger

    w = synthesize_walk(LOOP, 1.3, hard_iron_ut=(12.0, -9.0, 20.0), seed=3)
    src = write_sensor_logger(w.recording, tmp_path / "walk")
    code, _, err = clips("pdr", src, "--out", tmp_path / "out")
    assert code == 0 and "hard-iron offset of 25." in err and "figure of eight" in err  # |(12, -9, 20)| = 25.6
    run = json.loads((tmp_path / "out" / "run.json").read_text(encoding="utf-8"))["magnetometer_hard_iron"]
    assert run["removed"] and abs(run["offset_ut"][0] - 12.0) < 1.5 and run["why_not"] is None
    w = synthesize_walk(LOOP, 1.3, seed=3)  # a calibrated phone: nothing said
    src = write_sensor_logger(w.recording, tmp_path / "walk2")
    code, _, err = clips("pdr", src, "--out", tmp_path / "out2")
    assert code == 0 and "hard-iron" not in err
    assert json.loads((tmp_path / "out2" / "run.json").read_text(encoding="utf-8"))["magnetometer_hard_iron"]["removed"] is False


def test_lost_magnetometer_readings_do_not_stop_the_fit():
    import dataclasses

    from pdr.recording import SensorSeries

    w = synthesize_walk(LOOP, 1.3, hard_iron_ut=(12.0, -9.0, 20.0), seed=3)
    mag = w.recording.sensors["magnetometer"]
    v = mag.values.copy()
    v[500:900] = np.nan  # a stretch of NaN readings (a logger's empty cells)
    rec = dataclasses.replace(w.recording, sensors={**w.recording.sensors, "magnetometer": SensorSeries(mag.t_s, v)})
    h = estimate_heading(rec, "compass")
    assert h.hard_iron.accepted and np.allclose(h.hard_iron.offset_ut[:2], (12.0, -9.0), atol=1.5)


def test_clips_info_tells_an_uncalibrated_compass_before_the_mission(tmp_path, run_clips):
    import json

    from pdr.formats.writers import write_sensor_logger

    src = write_sensor_logger(synthesize_walk(LOOP, 1.3, hard_iron_ut=(12.0, -9.0, 20.0), seed=3).recording,
                              tmp_path / "walk")
    code, out, _ = run_clips("info", src)
    assert code == 0 and "NOT CALIBRATED: a hard-iron offset of 25." in out and "figure of eight" in out
    code, out, _ = run_clips("info", src, "--json")
    assert json.loads(out)["magnetometer"]["hard_iron_offset_ut"][0] == pytest.approx(12.0, abs=1.5)
    src = write_sensor_logger(synthesize_walk(LOOP, 1.3, seed=3).recording, tmp_path / "ok")
    code, out, _ = run_clips("info", src)
    assert code == 0 and "compass     no offset shown" in out


def test_clips_locate_names_the_member_whose_compass_was_not_calibrated(tmp_path, monkeypatch):
    from types import SimpleNamespace

    import pdr.pipeline
    from clips_fusion.locate import member_dead_reckoning
    from clips_fusion.scenario import load_scenario
    from pdr.displacement import Displacement
    from pdr.errors import ClipsWarning
    from test_scenario import LOADERS, TOML, make_folder

    sc = load_scenario(make_folder(tmp_path, toml=TOML, recs={"a": (0, 100), "b": (-5, 95)}), **LOADERS)
    iron = M.HardIron((12.0, -9.0, 20.0), 45.0, -40.0, 6.0, 0.4, 360.0, True)

    def fake_pdr(rec, **kw):
        t0 = float(rec.t_start_s)
        track = SimpleNamespace(t_s=np.array([t0, t0 + 1.0]), xy_m=np.array([[0.0, 0.0], [2.0, 0.0]]))
        uncalibrated = rec.source and rec.source.endswith("b.rec")
        return SimpleNamespace(displacements=[Displacement(t0 + 1.0, 2.0, 0.0)], track=track,
                               heading=SimpleNamespace(hard_iron=iron if uncalibrated else None))

    monkeypatch.setattr(pdr.pipeline, "run_pdr", fake_pdr)
    with pytest.warns(ClipsWarning, match=r"member 'b': the magnetometer carries a hard-iron offset of 25\.0 µT") as got:
        member_dead_reckoning(sc)
    assert not any("member 'a'" in str(w.message) for w in got)


@pytest.mark.parametrize("offset", [(100.0, 100.0, 100.0), (0.0, 0.0, 150.0), (190.0, 190.0, 190.0), (-300.0, 50.0, 200.0)])
def test_a_large_offset_is_found_from_the_sphere_through_the_readings(offset):
    # an audit: from no offset the solver stopped at the edge of the earth's field; the algebraic
    # sphere's centre (and its along-up part for either hemisphere) starts it near the answer
    w = synthesize_walk(LOOP, 1.3, hard_iron_ut=offset, seed=3, include=("accelerometer", "gyroscope", "magnetometer"))
    h = estimate_heading(w.recording)
    assert h.hard_iron.accepted and np.allclose(h.hard_iron.offset_ut, offset, atol=2.0)
    assert median_error_deg(h, w) < 3.0


def test_a_straight_walk_with_a_swinging_phone_is_not_taken_for_a_turned_one():
    # an audit: the coverage was measured on the corrected field, which a spurious offset turns all
    # round; it is the gyroscope's yaw that tells how far the phone turned
    cols = [MagDisturbance(0.0, y, 2.0, (20.0, -15.0, 5.0)) for y in (2, 5, 8, 11, 14, 17)]
    w = synthesize_walk([(0, 0), (0, 19)], 1.3, placement="swinging", hard_iron_ut=(-15.3, 1.1, 3.1),
                        mag_disturbance=cols, seed=2, include=("accelerometer", "gyroscope", "magnetometer"))
    h = estimate_heading(w.recording)
    assert not h.hard_iron.accepted and "turned the phone through" in h.hard_iron.reason
