"""Generalisation benchmark: synthetic walks NOT from ../shared, through every real file format.

Each case synthesises a walk (:func:`pdr.synth.synthesize_walk`) on a random corridor route with a
walker's stride profile (each corridor at its own pace, ±15 % about the nominal speed; 3 s standing
before and after; accelerometer noise 0.1 m/s²; 3 % rhythm variability), writes it with
:mod:`pdr.formats.writers` in one logger app's format
(with mild real-file mess: timestamp jitter, a few duplicate and out-of-order rows), loads it back
with :func:`pdr.formats.load_recording` (format auto-detected) and measures

* step accuracy ``1 - |est - truth| / truth`` of ours (:func:`pdr.steps.detect_steps_in`) and of
  the baseline measured in the same run: a 3 Hz low-pass + ``scipy.signal.find_peaks`` on |a|
  (the one of ``benchmarks/bench_steps.py``);
* PDR distance error ``(Σ stride - polyline length) / polyline length`` of
  :func:`pdr.pipeline.run_pdr` with the walker's profile vs the static stride (the paper's
  ``k · height`` for the same walker).

``--shake-s S`` appends S seconds of the phone shaken in the hand (no steps) to every walk: the
phone handling that separates a step counter from a peak counter.

The default design crosses every format (the eight writers, and Sensor Logger's one-file JSON and
SQLite exports) with every placement (50 cases), cycling sample rates
25–200 Hz, speeds 0.9–1.7 m/s and two walkers; ``--full`` runs the whole grid
(formats × rates × placements × speeds, 600 cases).

Usage::

    python benchmarks/bench_generalization.py            # 50 cases, ~40 s
    python benchmarks/bench_generalization.py --full     # 600 cases
    python benchmarks/bench_generalization.py --shake-s 10  # + 10 s of phone shaking after each walk
    python benchmarks/bench_generalization.py --clean --formats ilc,csv --seed 3
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import scipy.signal as sps

from pdr.errors import ClipsError
from pdr.formats import detect_format, load_recording
from pdr.formats import writers as W
from pdr.pipeline import run_pdr
from pdr.recording import Recording, SensorSeries
from pdr.steps import detect_steps_in
from pdr.stride import fit_profile
from pdr.synth import PLACEMENTS, synthesize_shaking, synthesize_walk

# every writer, and Sensor Logger's one-file exports as formats of their own (the same loader, another container)
ONE_FILE = ("sensor_logger.json", "sensor_logger.sqlite")
FORMATS = tuple(W.WRITERS) + ONE_FILE
RATES_HZ = (25.0, 50.0, 100.0, 200.0)
SPEEDS_MPS = (0.9, 1.3, 1.7)

# Two walkers that are nobody in ../shared: (distance_m, steps, lap_time_s) laps at ~0.9/1.3/1.7 m/s.
WALKERS = {
    "tall-m": fit_profile([(50, 78, 55.6), (50, 68, 38.5), (50, 58, 29.4)], name="tall-m", height_m=1.85, sex="m"),
    "short-f": fit_profile([(50, 88, 55.6), (50, 76, 38.5), (50, 66, 29.4)], name="short-f", height_m=1.60, sex="f"),
}
MESS = W.Mess(jitter_s=0.001, duplicate_fraction=0.005, out_of_order_fraction=0.002)


def baseline_lowpass_peaks(t_s: np.ndarray, accel_mps2: np.ndarray, fs_hz: float = 100.0) -> int:
    """3 Hz low-pass (4th-order Butterworth, zero phase) + find_peaks on |a| resampled to ``fs_hz``;
    height above the mean, 0.3 s apart, prominence 0.5 m/s² (as benchmarks/bench_steps.py)."""
    grid = np.arange(t_s[0], t_s[-1], 1.0 / fs_hz)
    mag = np.interp(grid, t_s, np.linalg.norm(accel_mps2, axis=1))
    sos = sps.butter(4, 3.0, btype="lowpass", fs=fs_hz, output="sos")
    x = sps.sosfiltfilt(sos, mag)
    peaks, _ = sps.find_peaks(x, height=x.mean(), distance=int(0.3 * fs_hz), prominence=0.5)
    return int(len(peaks))


def corridor_route(rng: np.random.Generator, length_m: float = 110.0) -> np.ndarray:
    """A random corridor walk: legs of 8–30 m, turns of ±90° (sometimes ±45°), about ``length_m`` long."""
    pts = [np.zeros(2)]
    heading = rng.uniform(0, 2 * np.pi)
    total = 0.0
    while total < length_m:
        leg = min(rng.uniform(8.0, 30.0), length_m - total + 1e-6)
        pts.append(pts[-1] + leg * np.array([math.sin(heading), math.cos(heading)]))
        total += leg
        heading += rng.choice([-1, 1]) * (np.pi / 2 if rng.random() < 0.8 else np.pi / 4)
    return np.array(pts)


def name_for(fmt: str) -> str:
    return fmt if fmt in ONE_FILE else W.DEFAULT_NAMES[fmt]


def with_shaking(rec: Recording, shake_s: float, fs_hz: float, seed: int) -> Recording:
    """``rec`` followed, 0.5 s after its end, by ``shake_s`` of the phone shaken in the hand
    (:func:`pdr.synth.synthesize_shaking`, 3–6 Hz, zero true steps): phone handling a step counter
    must not count."""
    sh = synthesize_shaking(shake_s, fs_hz=fs_hz, seed=seed, t0_s=rec.t_end_s + 0.5)
    sensors = {}
    for name, s in rec.sensors.items():
        extra = sh.get(name)
        if extra is None:
            sensors[name] = s
        else:
            sensors[name] = SensorSeries(np.concatenate([s.t_s, extra.t_s]), np.vstack([s.values, extra.values]))
    return Recording(sensors, format=rec.format, source=rec.source, truth=rec.truth, meta=rec.meta)


def run_case(fmt, fs_hz, placement, speed, walker, seed, mess, work: Path, shake_s: float = 0.0) -> dict:
    rng = np.random.default_rng(seed)
    route = corridor_route(rng)
    prof = WALKERS[walker]
    legs = np.clip(speed * rng.uniform(0.85, 1.15, len(route) - 1), 0.5, 2.2)  # each corridor at its own pace
    w = synthesize_walk(route, legs.tolist(), profile=prof, placement=placement, fs_hz=fs_hz, seed=seed,
                        t0_s=1.75e9 + 1000.0 * seed, pause_s=3.0, accel_noise_mps2=0.1, rhythm_variability=0.03)
    rec_in = w.recording if shake_s <= 0 else with_shaking(w.recording, shake_s, fs_hz, seed)
    path = work / f"{seed}_{name_for(fmt)}"
    loader = fmt.split(".")[0]  # a one-file export is written (by its suffix) and read by the app's loader
    W.write_recording(rec_in, path, loader, mess=mess)
    row = {"format": fmt, "fs_hz": fs_hz, "placement": placement, "speed": speed, "walker": walker,
           "true_steps": w.step_count, "distance_m": w.distance_m}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        detected = detect_format(path)
        rec = load_recording(path)
        row["detected_ok"] = detected == loader
        row["ours"] = detect_steps_in(rec).count
        acc = rec.specific_force()
        row["base"] = baseline_lowpass_peaks(acc.t_s, acc.values)
        try:
            row["d_profile"] = run_pdr(rec, prof).distance_m
            row["d_static"] = run_pdr(rec, None, height_m=prof.height_m, sex=prof.sex).distance_m
        except ClipsError as e:
            row["d_profile"] = row["d_static"] = None
            row["error"] = str(e)
    return row


def _acc(est, truth):
    return 1.0 - abs(est - truth) / truth


def _pct(x):
    return "   -  " if x is None else f"{100 * x:+6.1f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--full", action="store_true", help="the whole grid (600 cases)")
    ap.add_argument("--clean", action="store_true", help="no timestamp mess in the files")
    ap.add_argument("--formats", default=",".join(FORMATS), help="comma-separated subset of formats")
    ap.add_argument("--seed", type=int, default=0, help="first seed (routes, noise)")
    ap.add_argument("--shake-s", type=float, default=0.0,
                    help="append this many seconds of phone shaking (no steps) to every walk")
    args = ap.parse_args(argv)
    formats = [f for f in args.formats.split(",") if f]
    bad = [f for f in formats if f not in FORMATS]
    if bad:
        ap.error(f"unknown format(s) {', '.join(bad)}; choose from {', '.join(FORMATS)}")
    placements = list(PLACEMENTS)
    walkers = list(WALKERS)
    if args.full:
        cases = [(f, r, p, s) for f, r, p, s in itertools.product(formats, RATES_HZ, placements, SPEEDS_MPS)]
    else:
        cases = [(f, RATES_HZ[(2 * i + j) % len(RATES_HZ)], p, SPEEDS_MPS[(i + j) % len(SPEEDS_MPS)])
                 for i, f in enumerate(formats) for j, p in enumerate(placements)]
    mess = None if args.clean else MESS
    rows = []
    t_start = time.perf_counter()
    hdr = (f"{'format':<21}{'fs':>5} {'placement':<9}{'v m/s':>6} {'walker':<8}{'true':>5}{'ours':>6}{'acc%':>7}"
           f"{'base':>6}{'acc%':>7}{'dist m':>8}{'prof%':>8}{'stat%':>8}")
    print(hdr)
    print("-" * len(hdr))
    with tempfile.TemporaryDirectory(prefix="clips-bench-gen-") as d:
        for k, (fmt, fs, pl, sp) in enumerate(cases):
            seed = args.seed + k
            r = run_case(fmt, fs, pl, sp, walkers[k % len(walkers)], seed, mess, Path(d), args.shake_s)
            r["acc_ours"] = _acc(r["ours"], r["true_steps"])
            r["acc_base"] = _acc(r["base"], r["true_steps"])
            r["e_prof"] = None if r["d_profile"] is None else r["d_profile"] / r["distance_m"] - 1
            r["e_stat"] = None if r["d_static"] is None else r["d_static"] / r["distance_m"] - 1
            rows.append(r)
            flag = "" if r["detected_ok"] else "  DETECTED WRONG FORMAT"
            print(f"{fmt:<21}{fs:>5.0f} {pl:<9}{sp:>6.1f} {r['walker']:<8}{r['true_steps']:>5}{r['ours']:>6}"
                  f"{100 * r['acc_ours']:>7.1f}{r['base']:>6}{100 * r['acc_base']:>7.1f}{r['distance_m']:>8.1f}"
                  f"{_pct(r['e_prof']):>8}{_pct(r['e_stat']):>8}{flag}", flush=True)
    el = time.perf_counter() - t_start
    ours = np.array([r["acc_ours"] for r in rows])
    base = np.array([r["acc_base"] for r in rows])
    ep = np.array([abs(r["e_prof"]) for r in rows if r["e_prof"] is not None])
    es = np.array([abs(r["e_stat"]) for r in rows if r["e_stat"] is not None])
    within = int(np.sum([abs(r["ours"] - r["true_steps"]) <= 0.01 * r["true_steps"] for r in rows]))
    print("-" * len(hdr))
    print("per format (steps ours mean/worst acc %, baseline mean/worst, |dist err| median profile / static):")
    for fmt in formats:
        rr = [r for r in rows if r["format"] == fmt]
        o = [r["acc_ours"] for r in rr]
        b = [r["acc_base"] for r in rr]
        p = [abs(r["e_prof"]) for r in rr if r["e_prof"] is not None]
        s = [abs(r["e_stat"]) for r in rr if r["e_stat"] is not None]
        print(f"  {fmt:<21} ours {100 * np.mean(o):5.1f}/{100 * np.min(o):5.1f}  base {100 * np.mean(b):5.1f}/"
              f"{100 * np.min(b):5.1f}  dist {100 * np.median(p) if p else float('nan'):4.1f}% / "
              f"{100 * np.median(s) if s else float('nan'):4.1f}%")
    print(
        f"SUMMARY {len(rows)} cases ({'clean' if mess is None else 'with mess'}, shaking {args.shake_s:g} s), "
        f"formats detected right "
        f"{sum(r['detected_ok'] for r in rows)}/{len(rows)}; steps within ±1 %: ours {within}/{len(rows)}; "
        f"step accuracy ours mean {100 * ours.mean():.2f} % (worst {100 * ours.min():.2f} %) vs baseline mean "
        f"{100 * base.mean():.2f} % (worst {100 * base.min():.2f} %); |distance error| median profile "
        f"{100 * np.median(ep):.1f} % (worst {100 * ep.max():.1f} %) vs static {100 * np.median(es):.1f} % "
        f"(worst {100 * es.max():.1f} %); {el:.0f} s"
    )
    failed = [r for r in rows if "error" in r]
    for r in failed:
        print(f"  run_pdr failed on {r['format']} {r['fs_hz']:.0f} Hz {r['placement']}: {r['error']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
