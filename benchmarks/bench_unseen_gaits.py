"""Walks the shared recordings do not show: phones that stop logging, change carry, climb stairs (benchmark).

    python benchmarks/bench_unseen_gaits.py               # 3 seeds per condition (~1 min)
    python benchmarks/bench_unseen_gaits.py --seeds 1,2,3,4,5

Synthetic walks (:func:`pdr.synth.synthesize_walk`, exact truth; nothing from ../shared) through
:func:`pdr.pipeline.run_pdr`, each condition against the same walk with the measure that handles it
switched off (the baseline, the same run):

* *logging gaps*: a 120 m straight walk with every sensor's samples missing for 1 s or 2 s every
  10 s; steps found of the true count and the distance error; baseline
  ``StepParams(bridge_gap_s=None)`` (the steps in a gap lost);
* *a gap on each turn*: 120 m with three right turns, every sensor missing for 1 s / 2 s around each
  turn; the end-point error; baseline ``heading_options={"gap_segments": False}`` (one fit of the
  smoothed heading across the gaps);
* *carry change*: 70 m with the phone in one place, then 50 m in another; the end-point error as a
  share of the walk; baseline ``split_carry=False``;
* *gyroscope alone*: six 130 m laps (~13 min) with stops at both ends, accelerometer + gyroscope
  only; the median heading error per step; baseline ``heading_options={"still_bias": False}``;
* *uncalibrated magnetometer*: two laps of a 40 × 25 m loop (260 m) with a hard-iron offset of
  10-25 µT in a random direction (the phone's own magnetism, never calibrated away) and no rotation
  vector (the Samsung of ../shared/data/sensorlogger-eth logs none), in the hand and in a pocket;
  the median heading error per step and the end-point error; baseline
  ``heading_options={"hard_iron": "off"}``; and a calibrated phone past six steel columns of
  25 µT (a building's field, not the phone's), where the fit must not be taken;
* *stairs*: 30 m level, a 6 m flight at 0.5 m/s rising 0.17 m a step, 20 m level, with a 10 Hz
  barometer (0.02 hPa noise); the steps taken as stairs of those on the flight, and the metres
  climbed against the truth; baseline ``use_barometer=False``.  (No distance here: the
  synthesizer's steps on the flight are 0.46 m, its gait model's stride at that speed, not treads.)
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pdr.pipeline import run_pdr  # noqa: E402
from pdr.recording import Recording, SensorSeries  # noqa: E402
from pdr.steps import StepParams  # noqa: E402
from pdr.synth import MagDisturbance, synthesize_walk  # noqa: E402

TURNS = [(0, 0), (0, 40), (30, 40), (30, 10), (10, 10)]


def pdr(rec, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_pdr(rec, **kw)


def without(rec: Recording, drop) -> Recording:
    return Recording({k: SensorSeries(s.t_s[~drop(s.t_s)], s.values[~drop(s.t_s)]) for k, s in rec.sensors.items()},
                     format=rec.format)


def end_m(res, xy) -> float:
    return float(np.hypot(res.track.x_m[-1] - xy[0], res.track.y_m[-1] - xy[1]))


def logging_gaps(seed: int, gap_s: float):
    w = synthesize_walk([(0, 0), (0, 120)], 1.3, seed=seed, jitter_s=0)
    rec = without(w.recording, lambda t: np.mod(t, 10.0) < gap_s)
    out = []
    for kw in ({}, {"step_params": StepParams(bridge_gap_s=None)}):
        r = pdr(rec, **kw)
        out.append(f"{r.steps.count}/{w.step_count} steps, {100 * (r.distance_m / w.distance_m - 1):+.1f} %")
    return out


def gap_on_turns(seed: int, gap_s: float):
    w = synthesize_walk(TURNS, 1.3, seed=seed, jitter_s=0, pause_s=3)
    rec = without(w.recording, lambda t: np.min(np.abs(t[:, None] - w.turn_t_s[None, :]), axis=1) < gap_s / 2)
    return [f"{end_m(pdr(rec, **kw), (10, 10)):.1f} m" for kw in ({}, {"heading_options": {"gap_segments": False}})]


def carry_change(seed: int, p1: str, p2: str):
    a = synthesize_walk([(0, 0), (0, 40), (30, 40)], 1.3, placement=p1, seed=seed, jitter_s=0)
    b = synthesize_walk([(30, 40), (30, 10), (10, 10)], 1.3, placement=p2, seed=seed + 10, jitter_s=0,
                        t0_s=a.recording.t_end_s + 0.01)
    rec = Recording({k: SensorSeries(np.concatenate([a.recording.sensors[k].t_s, b.recording.sensors[k].t_s]),
                                     np.vstack([a.recording.sensors[k].values, b.recording.sensors[k].values]))
                     for k in a.recording.sensors})
    total = a.distance_m + b.distance_m
    return [f"{100 * end_m(pdr(rec, split_carry=s), (10, 10)) / total:.1f} %" for s in (True, False)]


def gyro_alone(seed: int):
    w = synthesize_walk([(0, 0), (0, 40), (25, 40), (25, 0), (0, 0)] * 6, 1.3, seed=seed, pause_s=3,
                        include=("accelerometer", "gyroscope"))
    out = []
    for kw in ({}, {"heading_options": {"still_bias": False}}):
        r = pdr(w.recording, **kw)
        k = np.searchsorted(w.truth_t_s, r.steps.t_s).clip(0, len(w.truth_t_s) - 1)
        e = np.abs((np.degrees(r.step_heading_rad) - w.heading_deg[k] + 180.0) % 360.0 - 180.0)
        out.append(f"{np.median(e):.1f} deg")
    return out


LOOP = [(0, 0), (0, 40), (25, 40), (25, 0), (0, 0), (0, 40), (25, 40), (25, 0), (0, 0)]
NO_RV = ("accelerometer", "gyroscope", "magnetometer")


def heading_error_deg(r, w) -> float:
    k = np.searchsorted(w.truth_t_s, r.steps.t_s).clip(0, len(w.truth_t_s) - 1)
    return float(np.median(np.abs((np.degrees(r.step_heading_rad) - w.heading_deg[k] + 180.0) % 360.0 - 180.0)))


def hard_iron(seed: int, placement: str):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=3)
    b = rng.uniform(10.0, 25.0) * v / np.linalg.norm(v)
    w = synthesize_walk(LOOP, 1.3, placement=placement, hard_iron_ut=tuple(b), seed=seed, include=NO_RV)
    out = []
    for mode in ("auto", "off"):
        r = pdr(w.recording, heading_options={"hard_iron": mode})
        out.append(f"{heading_error_deg(r, w):.1f} deg, end {end_m(r, (0, 0)):.1f} m")
    return out


def steel_columns(seed: int):
    cols = [MagDisturbance(x, y, 3.0, (25.0 * np.cos(k + seed), 25.0 * np.sin(k + seed), 10.0))
            for k, (x, y) in enumerate([(0, 12), (0, 30), (12, 40), (25, 28), (25, 10), (12, 0)])]
    w = synthesize_walk(LOOP, 1.3, mag_disturbance=cols, seed=seed, include=NO_RV)
    return [f"{heading_error_deg(r, w):.1f} deg, end {end_m(r, (0, 0)):.1f} m"
            for r in (pdr(w.recording, heading_options={"hard_iron": m}) for m in ("auto", "off"))]


def stairs(seed: int):
    w = synthesize_walk([(0, 0), (0, 30), (0, 36), (0, 56)], [1.3, 0.5, 1.3], seed=seed, jitter_s=0)
    wp_t = w.recording.truth.waypoints_t_s
    st = np.asarray(w.step_times_s)
    flight = st[(st > wp_t[1]) & (st <= wp_t[2])]
    t = np.arange(w.recording.t_start_s, w.recording.t_end_s, 0.1)
    h = 0.17 * np.interp(t, flight, np.arange(1, flight.size + 1), left=0, right=flight.size)
    p = 1000.0 * (1 - h / 44330.8) ** (1 / 0.190263) + np.random.default_rng(seed).normal(0, 0.02, t.size)
    rec = Recording({**w.recording.sensors, "pressure": SensorSeries(t, p[:, None])}, format="synthetic")
    out = []
    for use in (True, False):
        r = pdr(rec, use_barometer=use)
        n = 0 if r.on_stairs is None else int(r.on_stairs.sum())
        up = 0.0 if r.climb_m is None else r.climb_m[0]
        out.append(f"{n}/{flight.size} on stairs, up {up:.1f} of {0.17 * flight.size:.1f} m")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="1,2,3", help="comma-separated seeds (default 1,2,3)")
    args = ap.parse_args(argv)
    try:
        seeds = [int(s) for s in args.seeds.split(",")]
    except ValueError:
        ap.error(f"--seeds {args.seeds!r}: give comma-separated integers, e.g. 1,2,3")
    t0 = time.perf_counter()
    cases = [("logging gaps 1 s every 10 s", lambda s: logging_gaps(s, 1.0)),
             ("logging gaps 2 s every 10 s", lambda s: logging_gaps(s, 2.0)),
             ("a 1 s gap on each of 3 turns: end error", lambda s: gap_on_turns(s, 1.0)),
             ("a 2 s gap on each of 3 turns: end error", lambda s: gap_on_turns(s, 2.0)),
             ("hand -> pocket: end error / walk", lambda s: carry_change(s, "hand", "pocket")),
             ("pocket -> hand", lambda s: carry_change(s, "pocket", "hand")),
             ("hand -> swinging", lambda s: carry_change(s, "hand", "swinging")),
             ("hand -> bag", lambda s: carry_change(s, "hand", "bag")),
             ("gyroscope alone, 13 min: median heading error", gyro_alone),
             ("hard iron 10-25 uT, hand: heading / end error", lambda s: hard_iron(s, "hand")),
             ("hard iron 10-25 uT, pocket", lambda s: hard_iron(s, "pocket")),
             ("calibrated phone, 6 steel columns (no offset)", steel_columns),
             ("a flight of stairs with a barometer", stairs)]
    print(f"{'condition':48s} {'seed':>4s}  {'clips':32s}  baseline (the measure off)")
    print("-" * 120)
    for name, fn in cases:
        for s in seeds:
            ours, base = fn(s)
            print(f"{name:48s} {s:4d}  {ours:32s}  {base}", flush=True)
    print(f"\n{len(cases)} conditions x {len(seeds)} seeds, {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
