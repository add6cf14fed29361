"""Dead-reckoning accuracy on the ILC 2.0 walks (site2/F4), against an ILC-style baseline.

Protocol
--------
The 26 path files are sorted by name.  Three calibration/evaluation splits, each evaluating every
walk only with a profile fitted on *other* walks:

* ``even→odd``: the walks at even positions (0, 2, ...) calibrate the stride profile (and the
  baseline's Weinberg constant K), the walks at odd positions are evaluated;
* ``odd→even``: the other way round;
* ``leave-one-out``: 26 folds, each calibrating on 25 walks and evaluating the one left out.

Each evaluated walk starts at its first waypoint, uses the absolute heading only (rotation vector
/ compass, clockwise from north; the map is x east / y north) and gets no correction from later
waypoints.

Metrics (per evaluated walk, between the first and the last waypoint time ``t_0 … t_m``)
---------------------------------------------------------------------------------------
* **distance error** = (Σ stride of the steps in [t_0, t_m] − L) / L, with L the length of the
  waypoint polyline; the table gives the median of the signed error over walks and the median of
  its absolute value;
* **end-point error** = |P_0 + (p(t_m) − p(t_0)) − P_m| / L, ``p`` the PDR track interpolated at
  the waypoint times, ``P_k`` the waypoints (the distance walked is taken as L);
* **heading error per waypoint segment** (the usual ILC definition) = the angle between the PDR
  displacement ``p(t_{k+1}) − p(t_k)`` and the segment ``P_{k+1} − P_k``, wrapped to (−180°, 180°],
  for segments of at least ``--min-segment-m`` (2 m).  A waypoint placed ε off the walked line
  tilts a segment of length ℓ by about ε/ℓ rad, so short segments are mostly waypoint noise; the
  table gives the plain median of |e| over segments, the **length-weighted median** (each segment
  counts by its length, the headline figure), and the median over segments of ≥ 5 m.
* **diagnostic**: the median |e| of the walks' first segments against the others' (in about a
  third of the site2/F4 walks the first segment is walked 20–46° off the waypoint line, at a
  steady phone heading that every sensor shares);
* **diagnostic, not a result**: ``|e| − walk offset``: the same per-segment errors after removing
  each walk's own length-weighted circular-mean error (which uses all its waypoints).  It splits
  the heading error into a per-walk constant (absolute heading: magnetic field at the start,
  phone held at an angle) and what is left per segment (waypoint placement, sway, drift).

Variants: ``smoothed gyro+RV`` is the default heading (``estimate_heading`` source ``auto``: the
gyroscope's shape anchored to the rotation vector averaged over 60 s, zero phase, so it looks up
to 30 s of *sensor* data ahead but never at a waypoint); ``causal gyro+RV fusion`` is the
forward Kalman filter; the profile is fitted from every waypoint segment unless the name says
``straight-segment``.

Map-aided variants (``+ map``): the same dead reckoning, then matched to the floor plan
(``pdr.map_matching.map_match`` with its defaults: a particle filter whose only measurement is
that steps do not cross walls, a soft wall of weight 0.3; it learns the walk's heading offset
and stride scale), as ``run_pdr`` does it: the mean track of ``--map-runs`` independent filters
(default ``pdr.pipeline.MAP_N_RUNS``, 4; ``n_runs``).  "particle-filter seed s" rows: the
ensemble of seed s, i.e. runs with seeds 4s … 4s+3 (``--map-runs 1``: the single filter of
seed s).  The floor plan is the site's own
``geojson_map.json`` (walkable = outline minus shops), rasterised at 0.5 m with each cell tested
at its centre (``clips pdr --floorplan`` does the same; ``--mask-supersample k``: walkable when any
of k x k points is); the walk starts at its first waypoint
(moved to the nearest walkable cell centre when that cell is not walkable, counted in the table
title), and no later waypoint is used.  The track is smoothed over the whole walk (the particle
genealogy: later *sensor* data shape earlier positions), and the distance is the matched
stride Σ κ_k s_k.  These rows use the map; the others do not.

Baseline ("ILC baseline"): a simple peak detector (|a| low-passed at 3 Hz, peaks ≥ 0.3 s apart
above mean + 0.5·std), Weinberg stride ``K·(a_max − a_min)^(1/4)`` per step with K fitted on the
calibration walks (Σ polyline / Σ (a_max − a_min)^(1/4)), the rotation-vector heading.

Run:  python benchmarks/bench_pdr_ilc.py [--data DIR] [--min-segment-m 2] [--no-loo] [--no-map] [--map-seeds 1,2]
      [--map-runs 4]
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

from clips_fusion.floorplan_files import MAP_SUPERSAMPLE, load_walkable_mask  # noqa: E402
from pdr.calibration import calibrate_profile  # noqa: E402
from pdr.errors import ClipsError  # noqa: E402
from pdr.formats import load_recording  # noqa: E402
from pdr.heading import estimate_heading, wrap_pi  # noqa: E402
from pdr.pipeline import MAP_N_RUNS, run_pdr  # noqa: E402
from pdr.resample import uniform_grid  # noqa: E402

DEFAULT_DATA = ROOT.parent / "shared" / "data" / "ilc20" / "data" / "site2" / "F4" / "path_data_files"
BASELINE = "ILC baseline (Weinberg, RV)"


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
    """Per-walk metrics (module notes): (distance error, end-point error, segment heading errors in
    degrees, polyline length, segment lengths)."""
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
    return (dist - length) / length, end_err / length, np.array(seg), length, np.array(seg_len)


def weighted_median(values, weights):
    """The value at half of the total weight, values sorted (lower median)."""
    v, w = np.asarray(values, float), np.asarray(weights, float)
    if v.size == 0:
        return float("nan")
    o = np.argsort(v)
    c = np.cumsum(w[o])
    return float(v[o][np.searchsorted(c, 0.5 * c[-1])])


def offset_removed(seg_deg, seg_len):
    """Segment errors minus the walk's length-weighted circular-mean error (the diagnostic)."""
    if seg_deg.size == 0:
        return seg_deg
    a = np.radians(seg_deg)
    mu = math.atan2(np.sum(seg_len * np.sin(a)), np.sum(seg_len * np.cos(a)))
    return np.degrees(wrap_pi(a - mu))


def summarize(vals):
    d = np.array([v[0] for v in vals])
    e = np.array([v[1] for v in vals])
    h = np.concatenate([v[2] for v in vals])
    sl = np.concatenate([v[4] for v in vals])
    h0 = np.concatenate([offset_removed(v[2], v[4]) for v in vals])
    first = np.array([v[2][0] for v in vals if v[2].size])
    rest = np.concatenate([v[2][1:] for v in vals])
    return {"first": np.median(np.abs(first)), "rest": np.median(np.abs(rest)) if rest.size else float("nan"),
            "dist": np.median(d), "absdist": np.median(np.abs(d)), "end": np.median(e),
            "head": np.median(np.abs(h)), "whead": weighted_median(np.abs(h), sl),
            "head5": np.median(np.abs(h[sl >= 5])) if np.any(sl >= 5) else float("nan"),
            "bias": np.median(h), "floor": weighted_median(np.abs(h0), sl), "segs": len(h)}


# --- runs ---------------------------------------------------------------------------------------
VARIANTS = {
    # name: (calibration keyword arguments or None for the static stride, heading source, options)
    "clips (profile, smoothed gyro+RV)": ({}, "auto", {}),
    "clips (profile, causal gyro+RV fusion)": ({}, "fused", {}),
    "clips (straight-segment profile)": ({"max_heading_std_deg": 20.0}, "auto", {}),
    "clips (static stride 0.705 m)": (None, "auto", {}),
    "clips (profile, gyro+compass fusion)": ({}, "fused", {"measurement": "compass"}),
    "clips (profile, raw compass)": ({}, "compass", {}),
}


MAP_VARIANTS = {
    # name: (calibration keyword arguments or None, heading source, options); all with the floor plan
    "clips + map (profile, smoothed gyro+RV)": ({}, "auto", {}),
    "clips + map (static stride 0.705 m)": (None, "auto", {}),
    "clips + map (profile, causal gyro+RV)": ({}, "fused", {}),
}

HEADLINE_MAP = "clips + map (profile, smoothed gyro+RV)"
# the particle filter is random: the headline map row again with other seeds (its default is seed 0)
SEED_VARIANTS: dict[str, dict] = {}
# map_match options of every map row (--map-runs sets n_runs)
MAP_OPTIONS: dict = {"n_runs": MAP_N_RUNS}


def load_mask(data_dir, supersample: int = MAP_SUPERSAMPLE):
    """The site's walkable mask for map matching from geojson_map.json beside the path files, or
    None when it is absent: :func:`clips_fusion.floorplan_files.load_walkable_mask`, as ``clips pdr
    --floorplan`` builds it (0.5 m cells; ``supersample`` 1, the default: each tested at its
    centre; k > 1: walkable when any of its k x k points is)."""
    geo = Path(data_dir).parent / "geojson_map.json"
    if not geo.exists():
        return None
    return load_walkable_mask(geo, supersample=supersample)


def map_start(mask, r):
    """The first waypoint, or the nearest walkable cell centre when its cell is not walkable."""
    x, y = (float(v) for v in r.truth.waypoints_xy_m[0])
    if mask.is_walkable(x, y):
        return (x, y), False
    return mask.nearest_walkable_xy(x, y), True


def run_folds(recs, folds, min_segment_m, mask=None):
    variants = dict(VARIANTS)
    if mask is not None:
        variants.update(MAP_VARIANTS)
        variants.update({name: MAP_VARIANTS[HEADLINE_MAP] for name in SEED_VARIANTS})
    rows = {name: [] for name in [*variants, BASELINE]}
    profiles = []
    for cal_idx, ev_idx in folds:
        cal = [recs[i] for i in cal_idx]
        prof = {}
        for name, (kw, _, _) in variants.items():
            if kw is None:
                continue
            key = tuple(sorted(kw.items()))
            if key not in prof:
                prof[key] = calibrate_profile(cal, name="ilc-cal", **kw)
        profiles.append(prof[()])
        k = baseline_fit_k(cal)
        for i in ev_idx:
            r = recs[i]
            for name, (kw, src, opts) in variants.items():
                p = None if kw is None else prof[tuple(sorted(kw.items()))][0]
                if name in MAP_VARIANTS or name in SEED_VARIANTS:
                    res = run_pdr(r, p, heading_source=src, heading_options=opts, walkable=mask,
                                  start_xy_m=map_start(mask, r)[0],
                                  map_options={**MAP_OPTIONS, **SEED_VARIANTS.get(name, {})})
                else:
                    res = run_pdr(r, p, heading_source=src, heading_options=opts)
                tr = res.track
                rows[name].append(evaluate(r, tr.t_s, tr.x_m, tr.y_m, res.steps.t_s, res.stride_m, min_segment_m))
            tt, x, y, ts, s = baseline_track(r, k)
            rows[BASELINE].append(evaluate(r, tt, x, y, ts, s, min_segment_m))
    return rows, profiles


def print_table(rows):
    hdr = (f"{'method':38s} {'dist err':>9s} {'|dist|':>7s} {'end err':>8s} {'head |e|':>9s} {'len-wtd':>8s} "
           f"{'≥5 m':>6s} {'bias':>6s} {'segs':>5s} {'|e|−walk offset':>16s}")
    print(hdr)
    print("-" * len(hdr))
    out = {}
    for name, vals in rows.items():
        s = summarize(vals)
        out[name] = s
        print(f"{name:38s} {100 * s['dist']:+8.1f}% {100 * s['absdist']:6.1f}% {100 * s['end']:7.1f}% "
              f"{s['head']:8.1f}° {s['whead']:7.1f}° {s['head5']:5.1f}° {s['bias']:+5.1f}° {s['segs']:5d} "
              f"{s['floor']:15.1f}°")
    s = out[next(iter(rows))]
    print(f"diagnostic ({next(iter(rows))}): median |e| of each walk's first segment {s['first']:.1f}°, "
          f"of the other segments {s['rest']:.1f}°")
    for name in (next(iter(rows)), HEADLINE_MAP):
        if name in rows:
            h = np.abs(np.concatenate([v[2] for v in rows[name]]))
            sl = np.concatenate([v[4] for v in rows[name]])
            bands = [(2, 4), (4, 6), (6, 10), (10, math.inf)]
            txt = ", ".join(f"{lo:g}–{hi:g} m: {np.median(h[(sl >= lo) & (sl < hi)]):.1f}° ({int(np.sum((sl >= lo) & (sl < hi)))})"
                            for lo, hi in bands if np.any((sl >= lo) & (sl < hi)))
            print(f"diagnostic ({name}): median |e| by segment length (segments): {txt}".replace("–inf m", "+ m"))
    print()
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=None, help="an ILC 2.0 floor's path_data_files folder (or the floor folder holding "
                    "it and geojson_map.json): any site and floor (default: site2/F4 in ../shared/data beside the checkout)")
    ap.add_argument("--min-segment-m", type=float, default=2.0)
    ap.add_argument("--no-loo", action="store_true", help="skip the leave-one-out split (26 calibrations)")
    ap.add_argument("--no-map", action="store_true", help="skip the map-aided rows")
    ap.add_argument("--map-seeds", default="1,2", help="extra particle-filter seeds for the headline map row "
                    "(comma-separated; '' for none; default 1,2)")
    ap.add_argument("--map-runs", type=int, default=MAP_N_RUNS, help="independent particle filters averaged per "
                    f"walk (map_match's n_runs; default {MAP_N_RUNS}, as run_pdr; 1: a single filter)")
    ap.add_argument("--mask-supersample", type=int, default=MAP_SUPERSAMPLE, help="sample points per cell side of the "
                    f"0.5 m walkable mask, a cell walkable when any is (default {MAP_SUPERSAMPLE}, as clips pdr: the "
                    "cell centre only)")
    args = ap.parse_args(argv)
    if not 1 <= args.mask_supersample <= 16:
        ap.error(f"--mask-supersample {args.mask_supersample}: must be an integer in [1, 16]")
    if args.data is None:
        if not DEFAULT_DATA.exists():
            print(f"skipped: {DEFAULT_DATA} is absent (the real data lives in ../shared/data beside a checkout)")
            return 0
        args.data = str(DEFAULT_DATA)
    if (Path(args.data) / "path_data_files").is_dir():
        args.data = str(Path(args.data) / "path_data_files")
    files = sorted(glob.glob(os.path.join(args.data, "*.txt")))
    if not files:
        print(f"error: {args.data}: no ILC path files (*.txt) in it; give --data a floor's path_data_files folder",
              file=sys.stderr)
        return 2
    recs = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for f in files:
            try:
                r = load_recording(f)
            except ClipsError as e:
                print(f"warning: {f}: skipped, it cannot be read ({e})", file=sys.stderr)
                continue
            if r.truth is None or r.truth.waypoints_t_s is None or len(r.truth.waypoints_t_s) < 2:
                print(f"warning: {f}: skipped, fewer than two waypoints", file=sys.stderr)
                continue
            recs.append(r)
    n = len(recs)
    if n < 3:
        print(f"error: {args.data}: {n} walk(s) with waypoints; the splits need at least 3", file=sys.stderr)
        return 2
    floor = Path(args.data).resolve().parent
    print(f"ILC 2.0 {floor.parent.name}/{floor.name}: {n} walks, {sum(polyline_m(r.truth.waypoints_xy_m) for r in recs):.0f} m of waypoint "
          f"polyline; medians over evaluated walks (distance, end point) and over waypoint segments of "
          f"≥ {args.min_segment_m:g} m (heading; see the module docstring for the definitions)\n")
    mask = None if args.no_map else load_mask(args.data, args.mask_supersample)
    MAP_OPTIONS["n_runs"] = args.map_runs
    for seed in (int(x) for x in args.map_seeds.split(",") if x.strip()):
        SEED_VARIANTS[f"  the same, particle-filter seed {seed}"] = {"seed": seed}
    if mask is not None:
        moved = sum(map_start(mask, r)[1] for r in recs)
        print(f"map-aided rows (+ map): floor plan {Path(args.data).parent / 'geojson_map.json'} at {mask.cell_m:g} m "
              f"cells, {args.mask_supersample}x{args.mask_supersample} point(s) each ({int(mask.walkable.sum())} walkable); "
              f"start = first waypoint ({moved} moved to the nearest walkable cell); track = mean of {args.map_runs} "
              "particle filter(s) (n_runs); the other rows use no map\n")
    even = [i for i in range(n) if i % 2 == 0]
    odd = [i for i in range(n) if i % 2 == 1]
    splits = [("even→odd: calibrate on the walks at even positions, evaluate the odd ones", [(even, odd)]),
              ("odd→even: calibrate on the walks at odd positions, evaluate the even ones", [(odd, even)])]
    if not args.no_loo:
        splits.append((f"leave-one-out: {n} folds, calibrate on {n - 1} walks, evaluate the one left out",
                       [([j for j in range(n) if j != i], [i]) for i in range(n)]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for title, folds in splits:
            t0 = time.perf_counter()
            rows, profiles = run_folds(recs, folds, args.min_segment_m, mask)
            print(f"== {title} ({time.perf_counter() - t0:.1f} s)")
            if len(profiles) == 1:
                profile, report = profiles[0]
                print(f"profile: {len(profile.rows)} rows from {len(report.laps)} waypoint segments (skipped "
                      f"{report.skipped_short} short, {report.skipped_curved} curved, {report.skipped_few_steps} "
                      f"few-step)")
                for row in profile.rows:
                    print(f"   cadence {row.cadence_hz:.2f} Hz  stride {row.stride_m:.3f} m  "
                          f"({row.distance_m:.0f} m, {row.steps} steps)")
            else:
                mean_s = [sum(r.distance_m for r in p.rows) / sum(r.steps for r in p.rows) for p, _ in profiles]
                print(f"profiles: mean stride {min(mean_s):.3f}–{max(mean_s):.3f} m over the {len(profiles)} folds")
            print_table(rows)
    print("targets: distance error median ≤ 5 %, end-point error median ≤ 10 % of distance, heading ≤ 6° per segment")
    print("peers' published ILC baseline: distance +24.9 %, end-point 18.8 %, heading 8.5–9.1°")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
