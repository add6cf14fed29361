"""Profile vs static stride at three speeds: the shape of the paper's Tables I-II (Section IV-C.1).

The walker follows the paper's Table I male profile (100 m laps: 127 steps in 74.5 s, 84 in 44.7 s,
71 in 31.9 s: moderate, fast, run).  Profile creation: one synthetic 100 m lap per speed, the
profile fitted from the *detected* steps with `calibrate_profile(distance_m=100)` (what
`clips calibrate --distance-m 100` does).  Usage: new synthetic walks with two 90° turns at the
same speeds (other seeds), dead-reckoned with the fitted profile and, as the baseline, with the
paper's statistical stride (0.737 m for a 5.83 ft man).  Distance error = (est − true) / true.

Two evaluation walks: 100 m (the lap length) and 110 m.  The synthetic walker ends on a whole
step, which shifts its cadence by up to half a step per walk; on the steep Table I profile
(0.4 m of stride per 0.18 Hz) that alone moves the 110 m walks' error by ~1-2 %.

Run:  python benchmarks/bench_stride.py [--seeds 3]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pdr.calibration import calibrate_profile  # noqa: E402
from pdr.pipeline import run_pdr  # noqa: E402
from pdr.stride import FT_M, fit_profile  # noqa: E402
from pdr.synth import synthesize_walk  # noqa: E402

TABLE1 = fit_profile([(100, 127, 74.5), (100, 84, 44.7), (100, 71, 31.9)], name="table1-male",
                     height_m=5.83 * FT_M, sex="m")
PATHS = {"100 m": [(0, 0), (0, 40), (30, 40), (30, 70)], "110 m": [(0, 0), (0, 40), (30, 40), (30, 80)]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args(argv)
    speeds = [r.speed_mps for r in TABLE1.rows]
    laps = [synthesize_walk([(0, 0), (0, 100)], v, profile=TABLE1, seed=10 + k).recording for k, v in enumerate(speeds)]
    prof, _ = calibrate_profile(laps, distance_m=100.0, name="fitted", height_m=TABLE1.height_m, sex="m")
    print("fitted profile (from detected steps on one 100 m lap per speed):")
    for r, t in zip(prof.rows, TABLE1.rows):
        print(f"   {r.cadence_hz:.3f} Hz  stride {r.stride_m:.3f} m   (true {t.cadence_hz:.3f} Hz, {t.stride_m:.3f} m)")
    print()
    hdr = (f"{'speed':>10s} {'walk':>6s} {'true steps':>11s} {'detected':>9s} {'profile err':>12s} {'max':>7s} "
           f"{'static err':>11s}  (static = 0.737 m, the paper's statistical stride)")
    print(hdr)
    print("-" * len(hdr))
    worst = 0.0
    for name, v in zip(("moderate", "fast", "run"), speeds):
        for pname, path in PATHS.items():
            ep, es, nt, nd = [], [], [], []
            for s in range(args.seeds):
                w = synthesize_walk(path, v, profile=TABLE1, seed=200 + 10 * s + speeds.index(v))
                rp = run_pdr(w.recording, prof)
                rs = run_pdr(w.recording, None, sex="m")
                ep.append(100 * (rp.distance_m - w.distance_m) / w.distance_m)
                es.append(100 * (rs.distance_m - w.distance_m) / w.distance_m)
                nt.append(w.step_count)
                nd.append(len(rp.steps.t_s))
            if pname == "100 m":
                worst = max(worst, max(abs(e) for e in ep))
            print(f"{name + f' {v:.2f}':>10s} {pname:>6s} {np.mean(nt):11.1f} {np.mean(nd):9.1f} "
                  f"{np.mean(ep):+11.2f}% {max(ep, key=abs):+6.2f}% {np.mean(es):+10.1f}%")
    print(f"\ntarget: profile error ≤ 2 % of distance (worst |error| on the 100 m walks: {worst:.2f} %); "
          "static stride off by tens of % at fast/run (paper: 6.4, 42.0, 49.9 %)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
