"""Stride calibration from GPS (Section IV-C.1, end): calibrate on one half of an outdoor walk, evaluate the other.

Protocol
--------
The walk's GPS fixes (Sensor Logger ``Location.csv``, fixes with accuracy worse than 10 m dropped by
the loader) cover ``[t_0, t_1]``; that span is cut in two halves at its middle time.

* ``A→B``: :func:`pdr.calibration.calibrate_profile` sees only the fixes of the first half (its
  straight GPS pieces, :func:`pdr.calibration.straight_gps_segments`); the second half is evaluated;
* ``B→A``: the other way round.

Steps are detected on the whole recording, so the two halves share the detector's warm-up only.

Metrics of the evaluated half (PDR distance = Σ stride of the steps inside the time span):

* **vs fixes**: (PDR − L_fix) / L_fix with L_fix the polyline through the kept fixes — GPS jitter
  makes this reference somewhat long;
* **vs DP 3 m**: against the Douglas–Peucker (3 m) simplified track — cuts corners, a little short;
* **vs straight**: Σ PDR distance over the evaluated half's straight GPS pieces (≥ 25 m) against
  Σ their chords — the cleanest truth GPS gives (only end-fix errors).

Baseline: the static stride ``static_stride_m()`` (no height, no sex: the mean of the paper's
0.737 m and 0.673 m), in the same run, on the same steps.

Heading (second table): on each straight GPS piece of the whole walk (≥ 25 m,
:func:`pdr.calibration.straight_gps_segments`), the angle between the dead-reckoned displacement
over the piece's time span and the GPS chord; median and largest |error| over the pieces, for the
default heading (the magnetometer's hard-iron offset fitted from the walk and removed when the
walk and the gyroscope show it, :mod:`pdr.magnetometer`) against the same with the readings as
they are (``hard_iron="off"``, the baseline), for the smoothed heading and the compass alone.

Run:  python benchmarks/bench_pdr_gps.py [--data FOLDER]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pdr.calibration import calibrate_profile, douglas_peucker, straight_gps_segments  # noqa: E402
from pdr.formats import load_recording  # noqa: E402
from pdr.pipeline import run_pdr  # noqa: E402
from pdr.recording import GroundTruth  # noqa: E402
from pdr.stride import static_stride_m  # noqa: E402

DEFAULT_DATA = ROOT.parent / "shared" / "data" / "sensorlogger-eth" / "data" / "2023-03-17_15-50-47"


def polyline_m(xy) -> float:
    return float(np.sum(np.hypot(*np.diff(np.asarray(xy, float), axis=0).T)))


def half(rec, lo_s: float, hi_s: float):
    """The recording with only the GPS fixes in [lo_s, hi_s] as truth."""
    t, xy = rec.truth.waypoints_t_s, rec.truth.waypoints_xy_m
    m = (t >= lo_s) & (t <= hi_s)
    return dataclasses.replace(rec, truth=GroundTruth(waypoints_t_s=t[m], waypoints_xy_m=xy[m])), t[m], xy[m]


def distance_in(step_t, stride, lo_s, hi_s) -> float:
    m = (step_t >= lo_s) & (step_t < hi_s)
    return float(np.sum(stride[m]))


def evaluate(step_t, stride, t, xy):
    """(error vs fixes, vs DP 3 m, vs straight pieces) for the fixes ``t``, ``xy`` of one half."""
    l_fix = polyline_m(xy)
    l_dp = polyline_m(xy[douglas_peucker(xy, 3.0)])
    d = distance_in(step_t, stride, t[0], t[-1])
    ab, seg_m, _ = straight_gps_segments(t, xy)
    d_seg = sum(distance_in(step_t, stride, a, b) for a, b in ab)
    e_seg = (d_seg - seg_m.sum()) / seg_m.sum() if len(seg_m) else float("nan")
    return (d - l_fix) / l_fix, (d - l_dp) / l_dp, e_seg, l_fix, l_dp, float(seg_m.sum()), d


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(DEFAULT_DATA), help="a Sensor Logger export with Location.csv")
    args = ap.parse_args(argv)
    if not Path(args.data).exists():
        print(f"no data at {args.data}", file=sys.stderr)
        return 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = load_recording(args.data)
    if rec.meta.get("truth_source") != "gps":
        print(f"{args.data}: no GPS truth", file=sys.stderr)
        return 2
    t, xy = rec.truth.waypoints_t_s, rec.truth.waypoints_xy_m
    mid = 0.5 * (t[0] + t[-1])
    print(f"{args.data}\n{rec.duration_s / 60:.1f} min, {len(t)} GPS fixes kept over {t[-1] - t[0]:.0f} s, "
          f"{polyline_m(xy):.0f} m through the fixes; halves split at {mid - rec.t_start_s:.0f} s\n")
    halves = {"A": (t[0], mid), "B": (mid, t[-1])}
    static = run_pdr(rec, None)  # static stride: the paper's mean, no height
    rows = []
    for cal, ev in (("A", "B"), ("B", "A")):
        cal_rec, _, _ = half(rec, *halves[cal])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prof, rep = calibrate_profile([cal_rec], name="gps-" + cal)
        n_steps = sum(lp.steps for lp in rep.laps)
        cal_m = sum(lp.distance_m for lp in rep.laps)
        print(f"calibrated on {cal}: {len(rep.laps)} straight GPS pieces, {cal_m:.0f} m in {n_steps} steps "
              f"(mean {cal_m / n_steps:.3f} m/step; skipped {rep.skipped_short} short, "
              f"{rep.skipped_curved} back/curved, {rep.skipped_few_steps} few-step)")
        for row in prof.rows:
            print(f"   cadence {row.cadence_hz:.2f} Hz  stride {row.stride_m:.3f} m  ({row.distance_m:.0f} m, "
                  f"{row.steps} steps)")
        res = run_pdr(rec, prof)
        _, te, xye = half(rec, *halves[ev])
        rows.append((f"{cal}→{ev} clips GPS profile", evaluate(res.steps.t_s, res.stride_m, te, xye)))
        rows.append((f"{cal}→{ev} static {static_stride_m():.3f} m",
                     evaluate(static.steps.t_s, static.stride_m, te, xye)))
    print()
    hdr = (f"{'split / method':34s} {'PDR m':>7s} {'fixes m':>8s} {'vs fixes':>9s} {'DP m':>6s} {'vs DP':>7s} "
           f"{'straight m':>10s} {'vs straight':>11s}")
    print(hdr)
    print("-" * len(hdr))
    for name, (e_fix, e_dp, e_seg, l_fix, l_dp, l_seg, d) in rows:
        print(f"{name:34s} {d:7.0f} {l_fix:8.0f} {100 * e_fix:+8.1f}% {l_dp:6.0f} {100 * e_dp:+6.1f}% "
              f"{l_seg:10.0f} {100 * e_seg:+10.1f}%")
    heading_table(rec)
    return 0


def piece_heading_errors_deg(track, t, xy) -> np.ndarray:
    """The dead-reckoned direction minus the GPS chord's on each straight GPS piece (module notes)."""
    ab, _, _ = straight_gps_segments(t, xy)
    out = []
    for a, b in ab:
        g = np.array([np.interp(b, t, xy[:, k]) - np.interp(a, t, xy[:, k]) for k in (0, 1)])
        p = np.array([np.interp(b, track.t_s, v) - np.interp(a, track.t_s, v) for v in (track.x_m, track.y_m)])
        out.append(np.degrees(np.angle(np.exp(1j * (np.arctan2(*p) - np.arctan2(*g))))))
    return np.array(out)


def heading_table(rec) -> None:
    t, xy = rec.truth.waypoints_t_s, rec.truth.waypoints_xy_m
    print()
    hdr = f"{'heading (straight GPS pieces ≥ 25 m)':44s} {'pieces':>6s} {'median |e|':>10s} {'max |e|':>8s} {'mean e':>7s}"
    print(hdr)
    print("-" * len(hdr))
    for source in ("smoothed", "compass"):
        for hard_iron, name in (("auto", "clips (hard iron removed when shown)"), ("off", "readings as they are (baseline)")):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = run_pdr(rec, None, heading_source=source, heading_options={"hard_iron": hard_iron})
            e = piece_heading_errors_deg(res.track, t, xy)
            iron = res.heading.hard_iron
            note = f" b = {np.linalg.norm(iron.offset_ut):.1f} µT" if iron is not None and iron.accepted else ""
            print(f"{source + ': ' + name + note:44s} {len(e):6d} {np.median(np.abs(e)):9.1f}° {np.max(np.abs(e)):7.1f}° "
                  f"{np.mean(e):+6.1f}°")


if __name__ == "__main__":
    raise SystemExit(main())
