"""Dead-reckoning accuracy on the ILC 2.0 walks (site2/F4), against the ILC-style baseline.

Split: the 26 path files sorted by name; even positions (0, 2, ...) calibrate the stride profile
(and the baseline's Weinberg constant K), odd positions are evaluated; then the other way round.  Each evaluated walk starts at its first waypoint, uses the absolute heading (rotation
vector / compass, clockwise from north; the map is x east / y north) and gets no correction from
later waypoints.

Metrics (per evaluated walk, between the first and the last waypoint time):

* distance error = (Σ stride of the steps in that interval − waypoint polyline length) / polyline;
* end-point error = |start waypoint + PDR displacement − last waypoint| / polyline length;
* heading error per waypoint segment = angle between the PDR displacement over the segment's
  time interval and the segment's vector, for segments of ≥ ``--min-segment-m`` (2 m).

Baseline ("ILC baseline"): a simple peak detector (|a| low-passed at 3 Hz, peaks ≥ 0.3 s apart
above mean + 0.5·std), Weinberg stride ``K·(a_max − a_min)^(1/4)`` per step with K fitted on the
calibration half, the rotation-vector heading.

Run:  python benchmarks/bench_pdr_ilc.py [--data DIR] [--min-segment-m 2]
"""

from __future__ import annotations

import argparse
import glob
import math
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy import signal

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pdr.calibration import calibrate_profile  # noqa: E402
from pdr.formats import load_recording  # noqa: E402
from pdr.heading import estimate_heading, wrap_pi  # noqa: E402
from pdr.pipeline import run_pdr  # noqa: E402
from pdr.resample import uniform_grid  # noqa: E402

DEFAULT_DATA = ROOT.parent / "shared" / "data" / "ilc20" / "data" / "site2" / "F4" / "path_data_files"


# --- baseline -----------------------------------------------------------------------------------
def baseline_steps(rec):
    acc = rec.specific_force()
    t = uniform_grid(acc.t_s[0], acc.t_s[-1], 50.0)
    mag = np.linalg.norm(np.column_stack([np.interp(t, acc.t_s, acc.values[:, k]) for k in range(3)]), axis=1)
    sos = signal.butter(4, 3.0, fs=50.0, output="sos")
    x = signal.sosfiltfilt(sos, mag)
    pk, _ = signal.find_peaks(x, height=x.mean() + 0.5 * x.std(), distance=int(0.3 * 50))
    # Weinberg amplitude (a_max - a_min) between consecutive peaks
    amp = np.empty(len(pk))
    for i, p in enumerate(pk):
        lo = pk[i - 1] if i else max(0, p - 25)
        amp[i] = x[lo:p + 1].max() - x[lo:p + 1].min()
    return t[pk], amp


def baseline_fit_k(recs):
    num = den = 0.0
    for r in recs:
        ts, amp = baseline_steps(r)
        wt, wxy = r.truth.waypoints_t_s, r.truth.waypoints_xy_m
        m = (ts >= wt[0]) & (ts <= wt[-1])
        num += polyline_m(wxy)
        den += np.sum(amp[m] ** 0.25)
    return num / den


def baseline_track(r, k):
    ts, amp = baseline_steps(r)
    s = k * amp ** 0.25
    h = estimate_heading(r, "rotation_vector" if r.has("rotation_vector") else "compass").at(ts)
    x = np.concatenate([[0.0], np.cumsum(s * np.sin(h))])
    y = np.concatenate([[0.0], np.cumsum(s * np.cos(h))])
    tt = np.concatenate([[r.t_start_s], ts])
    return tt, x, y, ts, s


# --- metrics ------------------------------------------------------------------------------------
def polyline_m(xy):
    return float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))


def evaluate(r, track_t, x, y, step_t, stride, min_segment_m):
    wt, wxy = r.truth.waypoints_t_s, r.truth.waypoints_xy_m
    length = polyline_m(wxy)
    m = (step_t >= wt[0]) & (step_t <= wt[-1])
    dist = float(np.sum(stride[m]))
    px, py = np.interp(wt, track_t, x), np.interp(wt, track_t, y)
    end = wxy[0] + np.array([px[-1] - px[0], py[-1] - py[0]])
    end_err = float(np.hypot(*(end - wxy[-1])))
    seg, seg_len = [], []
    for k in range(len(wt) - 1):
        d = wxy[k + 1] - wxy[k]
        if np.hypot(*d) < min_segment_m:
            continue
        e = np.array([px[k + 1] - px[k], py[k + 1] - py[k]])
        seg_len.append(float(np.hypot(*d)))
        if np.hypot(*e) < 1e-6:
            seg.append(180.0)
            continue
        seg.append(math.degrees(wrap_pi(math.atan2(e[0], e[1]) - math.atan2(d[0], d[1]))))
    return (dist - length) / length, end_err / length, seg, length, seg_len


def run_split(recs, swap, min_segment_m):
    cal = [r for i, r in enumerate(recs) if (i % 2 == 0) != swap]
    ev = [r for i, r in enumerate(recs) if (i % 2 == 0) == swap]
    t0 = time.perf_counter()
    profile, report = calibrate_profile(cal, name="ilc-cal")
    t_cal = time.perf_counter() - t0
    k = baseline_fit_k(cal)
    variants = {
        "clips (profile, gyro+RV fusion)": (profile, "auto", {}),
        "clips (static stride 0.705 m)": (None, "auto", {}),
        "clips (profile, gyro+compass fusion)": (profile, "fused", {"measurement": "compass"}),
        "clips (profile, raw compass)": (profile, "compass", {}),
    }
    rows = {name: [] for name in variants}
    rows[f"ILC baseline (Weinberg K={k:.3f}, RV)"] = []
    for r in ev:
        for name in rows:
            if name in variants:
                prof, src, opts = variants[name]
                res = run_pdr(r, prof, heading_source=src, heading_options=opts)
                tr = res.track
                rows[name].append(evaluate(r, tr.t_s, tr.x_m, tr.y_m, res.steps.t_s, res.stride_m, min_segment_m))
            else:
                tt, x, y, ts, s = baseline_track(r, k)
                rows[name].append(evaluate(r, tt, x, y, ts, s, min_segment_m))
    total = sum(polyline_m(r.truth.waypoints_xy_m) for r in ev)
    print(f"== split: calibrate on the {len(cal)} walks at {'odd' if swap else 'even'} positions, evaluate on the "
          f"{len(ev)} at {'even' if swap else 'odd'} positions ({total:.0f} m of waypoint polyline)")
    print(f"profile: {len(profile.rows)} rows from {len(report.laps)} straight segments "
          f"(skipped {report.skipped_short} short, {report.skipped_curved} curved, {report.skipped_few_steps} "
          f"few-step); fitted in {t_cal:.2f} s")
    for row in profile.rows:
        print(f"   cadence {row.cadence_hz:.2f} Hz  stride {row.stride_m:.3f} m  ({row.distance_m:.0f} m, {row.steps} steps)")
    hdr = (f"{'method':40s} {'dist err':>9s} {'|dist err|':>11s} {'end err':>8s} {'heading |e|':>12s} "
           f"{'|e| ≥5 m':>9s} {'e (bias)':>9s} {'segs':>5s}")
    print(hdr)
    print("-" * len(hdr))
    out = {}
    for name, vals in rows.items():
        d = np.array([v[0] for v in vals])
        e = np.array([v[1] for v in vals])
        h = np.concatenate([v[2] for v in vals])
        sl = np.concatenate([v[4] for v in vals])
        print(f"{name:40s} {100 * np.median(d):+8.1f}% {100 * np.median(np.abs(d)):10.1f}% {100 * np.median(e):7.1f}% "
              f"{np.median(np.abs(h)):11.1f}° {np.median(np.abs(h[sl >= 5])):8.1f}° {np.median(h):+8.1f}° {len(h):5d}")
        out[name] = (d, e, h)
    print()
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(DEFAULT_DATA))
    ap.add_argument("--min-segment-m", type=float, default=2.0)
    args = ap.parse_args(argv)
    files = sorted(glob.glob(os.path.join(args.data, "*.txt")))
    if not files:
        print(f"no ILC path files in {args.data}", file=sys.stderr)
        return 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        recs = [load_recording(f) for f in files]
    print(f"ILC 2.0 site2/F4: {len(recs)} walks; medians over walks (distance, end point) and over waypoint segments "
          f"of ≥ {args.min_segment_m:g} m (heading)\n")
    for swap in (False, True):
        run_split(recs, swap, args.min_segment_m)
    print("targets: |distance error| median ≤ 5 %, end-point error median ≤ 10 % of distance, heading ≤ 6° per segment")
    print("peers' published ILC baseline: distance +24.9 %, end-point 18.8 %, heading 8.5–9.1°")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
