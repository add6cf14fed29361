"""Fit a stride profile automatically from walks whose length is known (the paper's Section IV-C.1).

With ground truth in the recordings (ILC TYPE_WAYPOINT, GetSensorData POSI): every straight
segment of at least --min-segment-m between consecutive waypoints is a lap of known length,
walked in the steps detected between the two waypoint times at their cadence; the laps are pooled
by cadence into at most --rows rows (stride = distance / steps, speed, cadence).
With GPS (a Sensor Logger export with Location.csv: the paper's outdoor auto-calibration), the
track is smoothed over 5 s and split at its corners; straight pieces of at least 25 m are the laps
(fixes worse than 10 m horizontal accuracy are dropped; --min-segment-m does not apply).
Without ground truth give --distance-m D: each RECORDING is then one walk of D metres (e.g. one
100 m lap per speed, as in the paper's profiling app).

The profile is written to --out P.json atomically (a temporary file renamed into place, so an
existing profile is never left half-written).  An existing file is not replaced unless --force
is given.  Use it with `clips pdr RECORDING --profile P.json`.

Examples:
  clips calibrate ../shared/data/ilc20/data/site2/F4/path_data_files/5dd3a3*.txt --out ilc.json
  clips calibrate slow.csv normal.csv fast.csv --distance-m 100 --name ana --height-m 1.68 --sex f --out ana.json
  clips calibrate walk.zip --distance-m 250 --out me.json --force
  clips calibrate log.csv --columns time=ts,x=ax,y=ay,z=az --units time=ms --distance-m 100 --out me.json
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from types import SimpleNamespace

from pdr.calibration import calibrate_profile
from pdr.errors import ProfileError, warn
from pdr.formats import FORMAT_NAMES, longest_part
from pdr.stride import save_profile

from . import check_number, check_output_file
from .info import load_from_args

HELP = "fit a stride profile from recordings with waypoints or of a known distance"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recordings", metavar="RECORDING", nargs="+", help="recording files, folders or .zip exports")
    parser.add_argument("--out", metavar="P.json", required=True, help="profile file to write")
    parser.add_argument("--distance-m", type=float, default=None, help="each recording is a walk of this many metres")
    parser.add_argument("--name", default="user", help="profile name (default: user)")
    parser.add_argument("--height-m", type=float, default=None, help="walker's height (m), kept in the profile")
    parser.add_argument("--sex", choices=("m", "f"), default=None, help="walker's sex, kept in the profile")
    parser.add_argument("--format", metavar="NAME", default=None, help=f"force the format: {', '.join(FORMAT_NAMES)}")
    parser.add_argument("--columns", metavar="MAP", default=None,
                        help="generic CSV column names, as for `clips pdr` (e.g. time=ts,x=ax,y=ay,z=az)")
    parser.add_argument("--units", metavar="MAP", default=None,
                        help="generic CSV units, as for `clips pdr` (e.g. time=ms,accelerometer=g)")
    parser.add_argument("--min-segment-m", type=float, default=3.0, help="shortest waypoint segment used (default 3 m)")
    parser.add_argument("--rows", type=int, default=3, help="at most this many profile rows (default 3)")
    parser.add_argument("--force", action="store_true", help="replace an existing --out file")
    parser.add_argument("--json", action="store_true", help="print the profile as JSON")


def run(args) -> int:
    out = check_output_file(args.out, example="profile.json")
    if any(Path(r).exists() and out.exists() and out.resolve() == Path(r).resolve() for r in args.recordings):
        raise ProfileError("--out names one of the input recordings; choose another file for the profile", out)
    if out.exists() and not args.force:
        raise ProfileError("already exists; pass --force to replace it or choose another --out", out)
    if args.distance_m is not None and not (math.isfinite(args.distance_m) and args.distance_m > 0):
        raise ProfileError(f"--distance-m {args.distance_m!r} must be a positive number of metres")
    if not 1 <= args.rows <= 20:
        raise ProfileError(f"--rows {args.rows} must be within 1..20")
    check_number(args.min_segment_m, "--min-segment-m", 0.0, 10_000.0, lo_open=True, unit="m")
    if not args.name.strip() or len(args.name) > 64 or not args.name.isprintable():
        raise ProfileError(f"--name {args.name!r}: give the walker's name, 1 to 64 printable characters (the profile "
                           "keeps it; the profiling app shows it)")
    check_number(args.height_m, "--height-m", 0.5, 2.5, unit="m (the walker's height in metres)")
    paths = []
    for p in args.recordings:  # the same file twice would count its laps twice
        if any(Path(p).exists() and Path(q).exists() and Path(p).resolve() == Path(q).resolve() for q in paths):
            warn("given more than once; calibrated on once", p)
        else:
            paths.append(p)
    recs = [longest_part(load_from_args(SimpleNamespace(recording=p, format=args.format, columns=args.columns,
                                                        units=args.units)))
            for p in paths]
    profile, report = calibrate_profile(recs, distance_m=args.distance_m, name=args.name, height_m=args.height_m,
                                        sex=args.sex, min_segment_m=args.min_segment_m, max_rows=args.rows)
    save_profile(profile, out)
    if args.json:
        print(json.dumps(profile.to_json()))
        return 0
    print(f"{out}: profile {profile.name!r} from {len(recs)} recording(s), {len(report.laps)} lap(s)"
          + ("" if args.distance_m is not None else
             f" (skipped {report.skipped_short} short, {report.skipped_curved} curved, "
             f"{report.skipped_few_steps} with too few steps)"))
    for r in profile.rows:
        print(f"  cadence {r.cadence_hz:.2f} Hz  speed {r.speed_mps:.2f} m/s  stride {r.stride_m:.3f} m  "
              f"({r.distance_m:.1f} m in {r.steps} steps)")
    return 0
