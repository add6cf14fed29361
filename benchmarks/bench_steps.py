"""Step-counter accuracy on the Oxford step-counter recordings, against baselines run side by side.

For every Oxford recording (optimisation folders with foot-switch truth, validation CSVs with the
true cumulative count in column 6) this prints the true step total and, as
accuracy = 1 - |est - truth| / truth:

* ``pdr.steps``   — this project's detector (:func:`pdr.steps.detect_steps_in`, default params);
* ``lp3+peaks``   — a common baseline run in this script: |a| on a 100 Hz grid, 4th-order 3 Hz
  Butterworth low-pass (zero phase), ``scipy.signal.find_peaks`` with a height above the
  recording's mean, 0.3 s minimum distance and 0.5 m/s² prominence;
* ``hardware``    — the phone's own step counter (validation column 7; user2 files only).

then mean / median / worst of each column and the detector's speed (real-time ratio).

A second table counts the steps found in synthetic hand shaking (:func:`pdr.synth.synthesize_shaking`,
10 s at 50 Hz, seeds 0–39, at the generator's random 3–6 Hz and at fixed 2–6 Hz; the truth is 0
steps): recordings with any step and total steps, for ``pdr.steps`` (with the recording's
gyroscope, as :func:`~pdr.steps.detect_steps_in` runs it), ``pdr.steps`` on the accelerometer
alone (a recording without a gyroscope) and ``lp3+peaks``.  Target: no step anywhere.  A third
table does the same for gentle shakes (2–2.5 cm at 2–3 Hz, 50 and 100 Hz sampling), where the
wrist's tilt of gravity cancels part of the hand's acceleration and only the gyroscope tells
them from a phone carried in hand (``--gentle-seeds``, default 300 per frequency).
A fourth table counts synthetic walks with the phone in a hand swinging at the side
(:func:`pdr.synth.synthesize_walk`, ``placement="swinging"``, 160 m, 100 Hz, ``--swing-seeds``
seeds per speed) at 0.5–0.8 m/s, where the arm swings near its pendular frequency and its
acceleration is polarised like a shake: ``pdr.steps`` with the gyroscope (its swing index keeps
those windows), on the accelerometer alone, and ``lp3+peaks``; target ±1 % (issue 3).
A fifth table counts very slow synthetic walks (0.3–0.5 m/s, 0.86–1.12 Hz cadence: a first
responder searching a smoke-filled floor) at every placement (160 m, 100 Hz, ``--slow-seeds``
seeds per speed and placement), where the walk's sway at the stride frequency falls within one
spectral bin of the band of the gyroscope's shake test (the stride guard keeps it out): same
columns, target ±1 % (issue 3).
``--sweep`` also reruns the detector with each main parameter moved off its default (how much
the figures depend on the defaults: they were not fitted to these files).

Target (issue 3): mean >= 99 %, worst >= 95 %.  Peers on the full 48-recording set: Oxford
windowed peak detection 93.7 % mean, the ILC baseline 97.8 % mean / 89.3 % worst, hardware 99.0 %.

Usage::

    python benchmarks/bench_steps.py [--data ../shared/data/oxford-steps] [--sweep] [--no-shake] [--gentle-seeds N]
                                     [--swing-seeds N] [--slow-seeds N]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy import signal as sps

from pdr.formats import load_recording
from pdr.formats.oxford import hardware_step_times
from pdr.resample import uniform_grid
from pdr.recording import ACCELEROMETER
from pdr.steps import StepParams, detect_steps, detect_steps_in
from pdr.synth import synthesize_shaking, synthesize_walk

SWEEP = [
    {},
    {"fs_hz": 25.0}, {"fs_hz": 100.0},
    {"signal": "vertical"},
    {"band_hz": (0.3, 3.0)}, {"band_hz": (0.5, 4.0)}, {"filter_order": 4},
    {"window_s": 3.0}, {"window_s": 6.0},
    {"min_periodicity": 0.5}, {"min_periodicity": 0.7},
    {"threshold_factor": 0.15}, {"threshold_factor": 0.5},
    {"interval_fraction": 0.5}, {"interval_fraction": 0.7},
    {"stride_fold_min": -0.5}, {"stride_fold_min": -0.1},
    {"max_sinusoid_fraction": 0.88}, {"max_sinusoid_fraction": 1.0}, {"fill_gaps": False},
]

SWING_SPEEDS_MPS = [0.5, 0.55, 0.6, 0.65, 0.7, 0.8]
SLOW_SPEEDS_MPS = [0.3, 0.35, 0.4, 0.45, 0.5]
PLACEMENTS = ["hand", "pocket", "bag", "armband", "swinging"]
SWING_ROUTE = [(0, 0), (0, 50), (40, 50), (40, 10), (10, 10)]  # 160 m, three turns
SHAKE_HZ = [None, 2.0, 2.5, 3.0, 3.25, 3.5, 4.0, 5.0, 6.0]  # None: the generator's random 3–6 Hz
SHAKE_SEEDS = range(40)

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = ROOT.parent / "shared" / "data" / "oxford-steps"


def baseline_lowpass_peaks(t_s: np.ndarray, accel_mps2: np.ndarray, fs_hz: float = 100.0) -> int:
    """3 Hz low-pass + find_peaks on |a| (the usual textbook step counter)."""
    keep = ~np.all(accel_mps2 == 0, axis=1)
    t, a = t_s[keep], accel_mps2[keep]
    grid = uniform_grid(t[0], t[-1], fs_hz)
    mag = np.interp(grid, t, np.linalg.norm(a, axis=1))
    sos = sps.butter(4, 3.0, btype="lowpass", fs=fs_hz, output="sos")
    x = sps.sosfiltfilt(sos, mag)
    peaks, _ = sps.find_peaks(x, height=x.mean(), distance=int(0.3 * fs_hz), prominence=0.5)
    return int(len(peaks))


def accuracy(est: int | None, truth: int) -> float | None:
    return None if est is None else 1.0 - abs(est - truth) / truth


def recordings(data: Path) -> list[Path]:
    opt = sorted(p for p in (data / "optimisation" / "data").glob("*") if (p / "accelerometer.csv").is_file())
    val = sorted((data / "validation").glob("*.csv"))
    return opt + val


def _fmt(a: float | None) -> str:
    return "     —" if a is None else f"{100 * a:6.1f}"


def count_shake_steps(recordings) -> tuple[int, ...]:
    """(recordings with steps, steps) for pdr.steps with the gyroscope, on the accelerometer alone,
    and for the baseline, over shaking recordings."""
    out = [0] * 6
    for rec in recordings:
        acc = rec.sensors[ACCELEROMETER]
        counts = (detect_steps_in(rec).count, detect_steps(acc.t_s, acc.values).count,
                  baseline_lowpass_peaks(acc.t_s, acc.values))
        for i, c in enumerate(counts):
            out[2 * i] += c > 0
            out[2 * i + 1] += c
    return tuple(out)


SHAKE_HEAD = (f"{'ours: recs>0':>12s} {'steps':>6s} {'accel only: recs>0':>18s} {'steps':>6s} "
              f"{'lp3pk: recs>0':>14s} {'steps':>6s}")


def _shake_row(label: str, c) -> str:
    return f"{label:34s} {c[0]:12d} {c[1]:6d} {c[2]:18d} {c[3]:6d} {c[4]:14d} {c[5]:6d}"


def shaking_table(gentle_seeds: int = 300) -> None:
    """Steps found in synthetic hand shaking (truth 0), ours (with and without the gyroscope) vs
    the baseline, per shake frequency."""
    print(f"\n{'hand shaking, 10 s, 40 seeds':34s} {SHAKE_HEAD}")
    tot = [0] * 6
    for hz in SHAKE_HZ:
        counts = count_shake_steps(synthesize_shaking(10.0, shake_hz=hz, fs_hz=50.0, seed=seed) for seed in SHAKE_SEEDS)
        tot = [a + b for a, b in zip(tot, counts)]
        print(_shake_row("random 3–6 Hz" if hz is None else f"{hz:g} Hz", counts))
    print(_shake_row(f"all {len(SHAKE_HZ) * len(SHAKE_SEEDS)} recordings", tot) + "   (target: 0 steps)")
    # gentle shakes (2-2.5 cm, 5-10 cm above): the wrist's tilt of gravity can cancel most of the
    # hand's acceleration, leaving 0.5-0.8 m/s² RMS polarised like a phone carried in hand: the
    # hardest case for the accelerometer, decided by the gyroscope (one-axis rotation at f)
    print(f"\n{f'gentle shaking, 2-2.5 cm, {gentle_seeds} seeds':34s} {SHAKE_HEAD}")
    for hz in (2.0, 2.1, 2.25, 2.5, 3.0):
        # displacements spread over 2-2.5 cm (golden-ratio sequence), both sampling rates
        counts = count_shake_steps(
            synthesize_shaking(10.0, shake_hz=hz, displacement_m=0.02 + 0.005 * ((seed * 0.618034) % 1.0),
                               fs_hz=(50.0, 100.0)[seed % 2], seed=seed)
            for seed in range(gentle_seeds))
        print(_shake_row(f"{hz:g} Hz, 50 + 100 Hz sampling", counts))


def _walk_count_table(title: str, speeds_mps, placements, seeds: int, worst_of: str, target: str) -> None:
    """One row per speed: steps counted in synthetic walks (truth from the generator) over the given
    placements and seeds, ours with the gyroscope and on the accelerometer alone vs the baseline, with
    the worst walk's accuracy of each."""
    heads = ("truth", "ours", "acc%", "accel only", "acc%", "lp3pk", "acc%")
    print(f"\n{title:34s} " + " ".join(f"{h:>{max(6, len(h))}s}" for h in heads))
    for v in speeds_mps:
        truth = ours = acc_only = base = 0
        worst = [1.0, 1.0, 1.0]
        for placement in placements:
            for seed in range(seeds):
                w = synthesize_walk(SWING_ROUTE, v, placement=placement, seed=seed, pause_s=3.0)
                acc = w.recording.sensors[ACCELEROMETER]
                counts = (detect_steps_in(w.recording).count, detect_steps(acc.t_s, acc.values).count,
                          baseline_lowpass_peaks(acc.t_s, acc.values))
                worst = [min(a, accuracy(c, w.step_count)) for a, c in zip(worst, counts)]
                truth += w.step_count
                ours, acc_only, base = ours + counts[0], acc_only + counts[1], base + counts[2]
        print(f"{f'{v:g} m/s (worst {worst_of} %)':34s} {truth:6d} {ours:6d} {_fmt(worst[0])} {acc_only:10d} "
              f"{_fmt(worst[1])} {base:6d} {_fmt(worst[2])}")
    print(f"{'':34s} (target: {target})")


def swinging_table(seeds: int = 3) -> None:
    """Slow synthetic walks with a swinging hand, per speed (:func:`_walk_count_table`)."""
    _walk_count_table(f"swinging hand, 160 m, {seeds} seeds", SWING_SPEEDS_MPS, ("swinging",), seeds, "seed",
                      "every seed within ±1 %")


def slow_walk_table(seeds: int = 2) -> None:
    """Very slow synthetic walks at every placement, per speed (:func:`_walk_count_table`)."""
    _walk_count_table(f"slow walks, 5 placements x {seeds} seeds", SLOW_SPEEDS_MPS, PLACEMENTS, seeds, "walk",
                      "every walk within ±1 %")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="oxford-steps folder")
    ap.add_argument("--sweep", action="store_true", help="also rerun with each main parameter moved off its default")
    ap.add_argument("--no-shake", action="store_true", help="skip the synthetic hand-shaking tables")
    ap.add_argument("--gentle-seeds", type=int, default=300, help="seeds per frequency of the gentle-shake table")
    ap.add_argument("--swing-seeds", type=int, default=3, help="seeds per speed of the swinging-hand table (0: skip it)")
    ap.add_argument("--slow-seeds", type=int, default=2,
                    help="seeds per speed and placement of the slow-walk table (0: skip it)")
    args = ap.parse_args(argv)
    paths = recordings(args.data)
    if not paths:
        print(f"no Oxford recordings under {args.data}", file=sys.stderr)
        return 2

    cols = {"pdr.steps": [], "lp3+peaks": [], "hardware": []}
    loaded = []
    total_s = 0.0
    total_run_s = 0.0
    heads = ("fs_Hz", "truth", "ours", "acc%", "lp3pk", "acc%", "hw", "acc%")
    print(f"{'recording':40s} " + " ".join(f"{h:>6s}" for h in heads))
    for p in paths:
        rec = load_recording(p)
        truth = int(rec.truth.step_count)
        loaded.append((rec, truth))
        acc = rec.specific_force()
        t0 = time.perf_counter()
        steps = detect_steps_in(rec)
        total_run_s += time.perf_counter() - t0
        total_s += rec.duration_s
        ours = steps.count
        base = baseline_lowpass_peaks(acc.t_s, acc.values)
        hw_t = hardware_step_times(rec)
        hw = None if hw_t is None or len(hw_t) == 0 else int(len(hw_t))
        a_ours, a_base, a_hw = accuracy(ours, truth), accuracy(base, truth), accuracy(hw, truth)
        cols["pdr.steps"].append(a_ours)
        cols["lp3+peaks"].append(a_base)
        if a_hw is not None:
            cols["hardware"].append(a_hw)
        name = p.name if p.is_dir() else p.stem
        print(f"{name[:40]:40s} {acc.mean_rate_hz:6.0f} {truth:6d} {ours:6d} {_fmt(a_ours)} {base:6d} {_fmt(a_base)} "
              f"{'—' if hw is None else hw:>6} {_fmt(a_hw)}")

    print()
    title = f"accuracy over {len(paths)} recordings"
    print(f"{title:34s} {'mean%':>7s} {'median%':>8s} {'worst%':>7s} {'n':>4s}")
    for name, v in cols.items():
        if not v:
            continue
        a = np.array(v)
        print(f"{name:34s} {100 * a.mean():7.2f} {100 * np.median(a):8.2f} {100 * a.min():7.2f} {len(a):4d}")
    print(f"\ntarget: mean >= 99 %, worst >= 95 %   "
          f"speed: {total_s:.0f} s of recordings in {total_run_s:.2f} s = {total_s / total_run_s:,.0f}x real time")
    if not args.no_shake:
        shaking_table(args.gentle_seeds)
    if args.swing_seeds > 0:
        swinging_table(args.swing_seeds)
    if args.slow_seeds > 0:
        slow_walk_table(args.slow_seeds)
    if args.sweep:
        print(f"\n{'parameter change (pdr.steps)':34s} {'mean%':>7s} {'median%':>8s} {'worst%':>7s}")
        for change in SWEEP:
            params = StepParams(**change)
            a = np.array([accuracy(detect_steps_in(rec, params).count, truth) for rec, truth in loaded])
            label = ", ".join(f"{k}={v}" for k, v in change.items()) or "(defaults)"
            print(f"{label:34s} {100 * a.mean():7.2f} {100 * np.median(a):8.2f} {100 * a.min():7.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
