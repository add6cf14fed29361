"""Dead-reckon one phone recording: steps, stride, heading, turns and the walked trajectory.

Reads RECORDING (any format `clips info` reads), detects the steps from the accelerometer, gives
each step a stride (your stride profile at the step's cadence with --profile, else the paper's
statistical stride from --height-m/--sex), estimates the walking heading (gyroscope fused with the
rotation vector or the tilt-compensated compass, magnetic disturbances rejected), finds the turns
(the paper's Eq. (4)) and dead-reckons the trajectory.

Conventions: x east, y north, metres, starting at (0, 0); headings in degrees clockwise from
north; times t on the recording's own clock (ILC: unix seconds).  The phone is taken to point
where the walker goes (hand-held); give --placement-offset-deg for a fixed offset.

Outputs (with --out DIR, written atomically: nothing in DIR changes unless the run succeeds):
  DIR/steps.csv        t, stride_m, speed_mps            one row per step
  DIR/trajectory.csv   t, x_m, y_m, heading_deg          the start row, then one per step
  DIR/turns.csv        t, delta_deg                      positive = right (clockwise)
  DIR/trajectory.png   the track with steps and turns marked
  DIR/run.json         clips version, arguments and the summary
Without --out only the summary is printed; --json prints it as one object:
format, duration_s, steps, distance_m, turns, cadence_hz.

Examples:
  clips pdr ../shared/data/ilc20/data/site2/F4/path_data_files/5dd3a32544333f00067aa5ab.txt --out out/ilc1
  clips pdr walk.zip --profile me.json --json
  clips pdr walk.csv --height-m 1.80 --sex m --out out/walk --placement-offset-deg 90
"""

from __future__ import annotations

import argparse
import io
import json
import math
import sys

from pdr.atomic import atomic_output_dir
from pdr.heading import SOURCES
from pdr.pipeline import PdrResult, run_pdr
from pdr.stride import load_profile

from .info import add_recording_arguments, load_from_args

HELP = "dead-reckon a recording: steps, stride, heading, turns, trajectory (CSV + PNG)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_recording_arguments(parser)
    g = parser.add_mutually_exclusive_group()
    g.add_argument("--profile", metavar="P.json", default=None, help="stride profile (from `clips profile` or `clips calibrate`)")
    g.add_argument("--height-m", type=float, default=None, help="walker's height for the static stride (m)")
    parser.add_argument("--sex", choices=("m", "f"), default=None, help="walker's sex for the static stride")
    parser.add_argument("--out", metavar="DIR", default=None, help="write steps.csv, trajectory.csv, turns.csv, trajectory.png, run.json here")
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    parser.add_argument("--heading", choices=SOURCES, default="auto", help="heading source (default: auto = smoothed: the gyroscope anchored to the rotation vector or compass averaged over 60 s, zero phase, so it reads up to 30 s of sensor data ahead; fused = the causal Kalman filter; compass, rotation_vector, gyro = one sensor). Whatever the source, a phone not held flat (pocket, bag, arm band) gets the walking direction from the gait added to its heading (not when --placement-offset-deg is given), shown as '+gait' in the heading source")
    parser.add_argument("--placement-offset-deg", type=float, default=0.0,
                        help="walking direction minus the phone's top-edge direction, degrees clockwise (default 0: hand-held)")
    parser.add_argument("--declination-deg", type=float, default=0.0, help="magnetic declination, east positive (default 0)")
    parser.add_argument("--cell-m", type=float, default=2.0, help="path length between displacement events (default 2 m)")


def _csv(header: str, rows) -> str:
    buf = io.StringIO()
    buf.write(header + "\n")
    for r in rows:
        buf.write(",".join(r) + "\n")
    return buf.getvalue()


def _f(x: float, nd: int) -> str:
    return "" if not math.isfinite(x) else f"{x:.{nd}f}"


def summary(rec, res: PdrResult) -> dict:
    return {
        "format": rec.format,
        "duration_s": round(rec.duration_s, 3),
        "steps": int(len(res.steps.t_s)),
        "distance_m": round(res.distance_m, 3),
        "turns": int(len(res.turns)),
        "cadence_hz": None if res.cadence_hz is None else round(res.cadence_hz, 4),
    }


def write_outputs(out_dir, rec, res: PdrResult, args_dict: dict, summ: dict) -> None:
    from clips_fusion import __version__
    from clips_fusion.plots_pdr import trajectory_png

    tr = res.track
    with atomic_output_dir(out_dir) as tmp:
        (tmp / "steps.csv").write_text(_csv("t,stride_m,speed_mps", (
            (f"{t:.3f}", _f(s, 4), _f(v, 4)) for t, s, v in zip(res.steps.t_s, res.stride_m, res.speed_mps))), encoding="utf-8")
        (tmp / "trajectory.csv").write_text(_csv("t,x_m,y_m,heading_deg", (
            (f"{t:.3f}", f"{x:.3f}", f"{y:.3f}", f"{h:.2f}") for t, x, y, h in zip(tr.t_s, tr.x_m, tr.y_m, tr.heading_deg))),
            encoding="utf-8")
        (tmp / "turns.csv").write_text(_csv("t,delta_deg", (
            (f"{t:.3f}", f"{d:.2f}") for t, d in zip(res.turns.t_s, res.turns.delta_deg))), encoding="utf-8")
        (tmp / "trajectory.png").write_bytes(trajectory_png(res, title=rec.source.split("/")[-1] or rec.format))
        run = {"clips_version": __version__, "command": "pdr", "arguments": args_dict, "summary": summ,
               "stride_source": res.stride_source, "heading_source": None if res.heading is None else res.heading.source,
               "conventions": "x east, y north (m) from (0, 0); heading clockwise from north (deg); t on the recording clock (s)"}
        (tmp / "run.json").write_text(json.dumps(run, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")


def run(args) -> int:
    rec = load_from_args(args)
    profile = load_profile(args.profile) if args.profile else None
    res = run_pdr(rec, profile, height_m=args.height_m, sex=args.sex, cell_m=args.cell_m, heading_source=args.heading,
                  heading_options={"placement_offset_deg": args.placement_offset_deg,
                                   "declination_deg": args.declination_deg})
    summ = summary(rec, res)
    if args.out:
        args_dict = {k: v for k, v in vars(args).items() if not k.startswith("_") and k != "command"}
        write_outputs(args.out, rec, res, args_dict, summ)
    if args.json:
        print(json.dumps(summ))
    else:
        stride = "profile" if res.stride_source == "profile" else "static stride"
        cad = "-" if res.cadence_hz is None else f"{res.cadence_hz:.2f} Hz"
        tr = res.track
        print(f"{rec.source or rec.format}: {rec.format}, {rec.duration_s:.1f} s")
        print(f"  {summ['steps']} steps at {cad}, {res.distance_m:.1f} m walked ({stride})")
        print(f"  {summ['turns']} turns, heading from {'none' if res.heading is None else res.heading.source}")
        print(f"  end point ({tr.x_m[-1]:+.1f}, {tr.y_m[-1]:+.1f}) m from the start (x east, y north)")
        if args.out:
            print(f"  wrote steps.csv, trajectory.csv, turns.csv, trajectory.png, run.json to {args.out}")
    sys.stdout.flush()
    return 0
