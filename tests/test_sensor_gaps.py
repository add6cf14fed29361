"""Recordings with holes and phones short of sensors: steps bridged across the accelerometer's gaps,
the heading re-anchored after the gyroscope's, the gyroscope-alone bias from the walk's stops, and
the compass bridged over its disturbed samples (synthetic walks with exact truth)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from pdr.heading import bridge_disturbed, smooth_by_segment, still_periods, still_yaw_bias
from pdr.pipeline import run_pdr
from pdr.recording import Recording, SensorSeries
from pdr.resample import segment_index, sensor_gaps
from pdr.steps import bridge_sensor_gaps
from pdr.synth import synthesize_walk

ROUTE = [(0, 0), (0, 40), (30, 40), (30, 10), (10, 10)]


def without(rec: Recording, drop) -> Recording:
    """``rec`` with every sensor's samples at times where ``drop(t)`` is True removed."""
    return Recording({k: SensorSeries(s.t_s[~drop(s.t_s)], s.values[~drop(s.t_s)]) for k, s in rec.sensors.items()},
                     format=rec.format, source=rec.source)


def quiet_pdr(rec, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_pdr(rec, **kw)


def test_sensor_gaps_and_segments():
    t = np.array([0.0, 0.1, 0.2, 1.5, 1.6, 3.0, 3.1])
    gaps = sensor_gaps(t, 0.5)
    assert np.allclose(gaps, [[0.2, 1.5], [1.6, 3.0]])
    assert segment_index(np.array([0.0, 0.2, 0.3, 1.5, 2.0, 3.0, 4.0]), gaps).tolist() == [0, 0, 1, 1, 2, 2, 2]
    assert sensor_gaps(t, 5.0).shape == (0, 2) and segment_index(t, np.zeros((0, 2))).tolist() == [0] * 7
    with pytest.raises(ValueError):
        sensor_gaps(t, 0.0)


def test_bridge_puts_the_lost_steps_at_the_mean_period_only_where_the_walk_went_on():
    t = np.r_[np.arange(0.0, 10.01, 0.5), np.arange(12.0, 20.01, 0.5)]  # 10.5, 11.0, 11.5 lost in a gap
    f = np.full(t.size, 2.0)
    tt, ff, mark = bridge_sensor_gaps(t, f, np.array([[10.2, 11.8]]))
    assert np.allclose(tt[mark], [10.5, 11.0, 11.5]) and np.allclose(ff[mark], 2.0)
    assert np.all(np.diff(tt) > 0) and mark.sum() == 3 and (~mark).sum() == t.size
    # a stop at the gap (no step within 2.5 periods of it), or another gait after it: nothing added
    for gaps, cad in (([[13.0, 14.0]], f), ([[10.2, 11.8]], np.where(t > 11, 1.2, 2.0)),
                      ([[20.5, 21.5]], f), ([[-2.0, -1.0]], f)):
        _, _, mark = bridge_sensor_gaps(t, cad, np.array(gaps))
        assert not mark.any(), gaps
    with pytest.raises(ValueError, match="one shape"):
        bridge_sensor_gaps(t, f[:-1], np.array([[10.2, 11.8]]))


@pytest.mark.parametrize("gap_s", [1.0, 2.0])
def test_steps_lost_in_gaps_are_bridged_and_said(gap_s):
    w = synthesize_walk([(0, 0), (0, 120)], 1.3, seed=1, jitter_s=0)
    holed = without(w.recording, lambda t: np.mod(t, 10.0) < gap_s)
    with pytest.warns(UserWarning, match=r"accelerometer has \d+ gap\(s\) of .* step\(s\) were bridged"):
        res = run_pdr(holed)
    bare = quiet_pdr(holed, step_params=__import__("pdr.steps", fromlist=["StepParams"]).StepParams(bridge_gap_s=None))
    assert res.steps.bridged.sum() >= 0.6 * (w.step_count - bare.steps.count)  # most of what the gaps took
    assert res.steps.count >= 0.94 * w.step_count > bare.steps.count  # before: 92 % / 81 % at 1 s / 2 s
    assert abs(res.distance_m - w.distance_m) < abs(bare.distance_m - w.distance_m)


def test_a_walk_without_gaps_bridges_nothing_and_says_nothing():
    w = synthesize_walk(ROUTE, 1.3, seed=2, jitter_s=0.001)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        res = run_pdr(w.recording)
    assert res.steps.bridged.size == 0 and not [m for m in seen if "gap" in str(m.message)]


@pytest.mark.parametrize("gap_s", [1.0, 2.0])
def test_a_turn_in_a_gyroscope_gap_is_not_lost_with_an_absolute_heading(gap_s):
    w = synthesize_walk(ROUTE, 1.3, seed=1, jitter_s=0, pause_s=3)
    holed = without(w.recording, lambda t: np.min(np.abs(t[:, None] - w.turn_t_s[None, :]), axis=1) < gap_s / 2)
    res = quiet_pdr(holed)
    end = np.hypot(res.track.x_m[-1] - 10.0, res.track.y_m[-1] - 10.0)
    assert len(res.turns.delta_deg) == 3 and np.all(np.abs(res.turns.delta_deg) > 60)  # before: one turn of 266°
    assert end < 3.0  # before: 9-11 m (the turns' rotation lost from the integrated yaw, for 60 s)


def test_smooth_by_segment_fits_each_stretch_alone_and_joins_one_without_a_heading():
    calls = []

    def smooth(psi, z, usable):
        calls.append(len(psi))
        off = np.nanmean(z - psi)
        return psi + off, np.zeros(len(psi)), np.ones(len(psi), bool)

    psi = np.zeros(9)
    z = np.array([1, 1, 1, np.nan, np.nan, np.nan, 2, 2, 2], float)
    h, _, _ = smooth_by_segment(smooth, psi, z, np.ones(9, bool), np.array([0, 0, 0, 1, 1, 1, 2, 2, 2]))
    assert calls == [6, 3] and np.allclose(h, [1, 1, 1, 1, 1, 1, 2, 2, 2])  # segment 1 joins 0
    calls.clear()
    h, _, _ = smooth_by_segment(smooth, psi, z, np.ones(9, bool), np.zeros(9, np.int64))
    assert calls == [9]


def test_the_gyroscope_alone_learns_its_bias_at_the_stops():
    route = [(0, 0), (0, 40), (25, 40), (25, 0), (0, 0)] * 6  # ~13 min of laps, stops at both ends
    w = synthesize_walk(route, 1.3, seed=1, pause_s=3, include=("accelerometer", "gyroscope"))
    res = quiet_pdr(w.recording)
    k = np.searchsorted(w.truth_t_s, res.steps.t_s).clip(0, len(w.truth_t_s) - 1)
    err = np.abs((np.degrees(res.step_heading_rad) - w.heading_deg[k] + 180.0) % 360.0 - 180.0)
    assert np.median(err) < 10.0  # without the stops' bias: 35-38° (seeds 1-3)


def test_still_periods_and_the_bias_between_them():
    fs = 50.0
    t = np.arange(0, 30, 1 / fs)
    rng = np.random.default_rng(0)
    moving = (t > 5) & (t < 25)
    acc = np.column_stack([np.zeros(t.size), np.zeros(t.size), 9.81 + np.where(moving, 2.0 * np.sin(2 * np.pi * 1.8 * t), 0.0)
                           + rng.normal(0, 0.02, t.size)])
    rate = np.where(t < 15, 0.01, 0.03) + np.where(moving, 0.3 * np.sin(0.5 * t), 0.0)
    runs = still_periods(t, acc, rate, fs)
    assert len(runs) == 2 and t[runs[0][0]] == 0.0 and t[runs[1][1] - 1] > 29.9
    b = still_yaw_bias(t, acc, rate, fs)
    assert b[0] == pytest.approx(0.01) and b[-1] == pytest.approx(0.03) and 0.01 < b[t.size // 2] < 0.03
    assert np.all(still_yaw_bias(t, acc, np.full(t.size, 0.5), fs) == 0)  # turning all along: never still, no bias


def test_bridge_disturbed_interpolates_the_compass_between_clean_samples():
    z = np.radians([170, 175, 179, -20, 40, -177, -172])  # wraps through ±180
    bad = np.array([0, 0, 0, 1, 1, 0, 0], bool)
    out = np.degrees(bridge_disturbed(z, bad))
    assert np.allclose(out[[0, 1, 2, 5, 6]], [170, 175, 179, -177, -172])
    assert np.allclose(out[3:5], [-179.67, -178.33], atol=0.01) or np.allclose(out[3:5], [180.33, 181.67], atol=0.01)
    assert np.array_equal(bridge_disturbed(z, np.ones(7, bool)), z)  # all disturbed: unchanged


def test_clips_pdr_marks_the_bridged_steps_and_warns(tmp_path):
    import subprocess
    import sys

    from pdr.formats.writers import ilc_text

    w = synthesize_walk([(0, 0), (0, 60)], 1.3, seed=4, jitter_s=0)
    rec = tmp_path / "holed.txt"
    rec.write_text(ilc_text(without(w.recording, lambda t: (t > 20.0) & (t < 21.5)), extra_records=False))
    out = subprocess.run([sys.executable, "-m", "clips_fusion", "pdr", str(rec), "--out", str(tmp_path / "o")],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "warning:" in out.stderr and "gap(s) of 1.5-1.5 s" in out.stderr and "Traceback" not in out.stderr
    rows = (tmp_path / "o" / "steps.csv").read_text().splitlines()
    assert rows[0] == "t,stride_m,speed_mps,bridged"
    bridged = [float(r.split(",")[0]) for r in rows[1:] if r.endswith(",1")]
    assert 2 <= len(bridged) <= 3 and all(20.0 < t < 21.5 for t in bridged)
