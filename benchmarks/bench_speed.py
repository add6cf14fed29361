"""Speed of the whole dead-reckoning chain on a synthetic hour (target ≥ 1000× real time).

One hour of 100 Hz accelerometer + gyroscope + magnetometer (pdr.synth: a 50 m × 30 m loop
walked 29 times at 1.3 m/s, hand-held) goes through run_pdr (steps, heading fusion, Eq. (4)
turns, stride, filterpy tracker + displacement events).  Each stage is also timed alone; the
real-time ratio is (recording duration) / (wall time).  Baseline in the same run: the textbook
way, a filterpy KalmanFilter heading fusion predicted/updated at every 100 Hz sample (timed on
the first 5 minutes and scaled to the hour), and the plain-loop Eq. (4) reference.

Run:  python benchmarks/bench_speed.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pdr.heading import estimate_heading, fuse_heading_filterpy, gravity_up, gyro_yaw_rate, compass_heading  # noqa: E402
from pdr.pipeline import run_pdr, stride_per_step  # noqa: E402
from pdr.resample import resample_linear, uniform_grid  # noqa: E402
from pdr.steps import detect_steps_in  # noqa: E402
from pdr.synth import synthesize_walk  # noqa: E402
from pdr.tracker import track_steps  # noqa: E402
from pdr.turns import detect_turns, detect_turns_reference  # noqa: E402


def best(fn, repeat):
    ts = []
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return min(ts), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    t = time.perf_counter()
    wp = [(0, 0), (0, 50), (30, 50), (30, 0)] * 29 + [(0, 0)]
    w = synthesize_walk(wp, 1.3, seed=1, include=("accelerometer", "gyroscope", "magnetometer"))
    rec = w.recording
    dur = rec.duration_s
    print(f"synthetic recording: {dur:.0f} s at 100 Hz, {sum(len(s) for s in rec.sensors.values()):,} samples "
          f"({time.perf_counter() - t:.2f} s to synthesize, not counted)")
    rows = []
    t_steps, steps = best(lambda: detect_steps_in(rec), args.repeat)
    rows.append(("steps (pdr.steps)", t_steps))
    t_head, head = best(lambda: estimate_heading(rec), args.repeat)
    rows.append(("heading fusion (pdr.heading)", t_head))
    t_turn, turns = best(lambda: detect_turns(head.t_s, head.heading_rad), args.repeat)
    rows.append(("turns, Eq. (4) (pdr.turns)", t_turn))
    t_str, (stride, _) = best(lambda: stride_per_step(steps.cadence_hz, None, 1.75, "m"), args.repeat)
    rows.append(("stride per step", t_str))
    h_steps = head.at(steps.t_s)
    t_trk, _ = best(lambda: track_steps(steps.t_s, stride, h_steps, head.sigma_at(steps.t_s)), args.repeat)
    rows.append(("tracker + events (pdr.tracker)", t_trk))
    t_all, res = best(lambda: run_pdr(rec, height_m=1.75, sex="m"), args.repeat)
    rows.append(("whole run_pdr", t_all))

    # baselines
    five = 300.0
    acc, gyr, mag = rec.sensors["accelerometer"], rec.sensors["gyroscope"], rec.sensors["magnetometer"]
    grid = uniform_grid(acc.t_s[0], acc.t_s[0] + five, 100.0)

    def naive_kf():
        up = gravity_up(grid, resample_linear(acc, grid))
        rate = gyro_yaw_rate(up, resample_linear(gyr, grid))
        z = compass_heading(up, resample_linear(mag, grid))
        return fuse_heading_filterpy(0.01, rate * 0.01, z, np.ones(len(grid), bool))

    t_naive, _ = best(naive_kf, 1)
    t_naive_h = t_naive * dur / five
    t_ref, _ = best(lambda: detect_turns_reference(head.t_s, head.heading_rad), 1)

    print(f"{len(res.steps.t_s)} steps ({w.step_count} true), {res.distance_m:.0f} m ({w.distance_m:.0f} m true), "
          f"{len(res.turns)} turns ({len(w.turn_t_s)} true), {len(res.displacements)} displacement events\n")
    print(f"{'stage':44s} {'wall s':>8s} {'× real time':>12s}")
    print("-" * 66)
    for name, s in rows:
        print(f"{name:44s} {s:8.3f} {dur / s:12,.0f}")
    print(f"{'baseline: filterpy KF at every 100 Hz sample':44s} {t_naive_h:8.3f} {dur / t_naive_h:12,.0f}   (heading only; 5 min ×{dur / five:.0f})")
    print(f"{'baseline: plain-loop Eq. (4) reference':44s} {t_ref:8.3f} {dur / t_ref:12,.0f}")
    print(f"\ntarget: whole chain ≤ 3.6 s for the hour (≥ 1000× real time) on this machine: "
          f"{'met' if t_all <= 3.6 else 'NOT met'} ({t_all:.2f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
