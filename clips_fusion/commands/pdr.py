"""Dead-reckon one phone recording: steps, stride, heading, turns and the walked trajectory.

Reads RECORDING (any format `clips info` reads), detects the steps from the accelerometer, gives
each step a stride (your stride profile at the step's cadence with --profile, else the paper's
statistical stride from --height-m/--sex), estimates the walking heading (gyroscope fused with the
rotation vector or the tilt-compensated compass, magnetic disturbances rejected), finds the turns
(the paper's Eq. (4)) and dead-reckons the trajectory.

Conventions: x east, y north, metres, starting at (0, 0); headings in degrees clockwise from
north; times t on the recording's own clock (ILC: unix seconds).  The phone is taken to point
where the walker goes (hand-held); give --placement-offset-deg for a fixed offset.

Map-aided (--floorplan F --start-xy X,Y): the walk is matched to the walkable area of floor plan F
(any plan `clips rssmap` reads: text grid, image, ILC geojson_map.json) with a particle filter
that learns the walk's heading offset and stride scale from the walls it cannot cross (no position
fixes).  The track then starts at X,Y in the plan's frame (metres; ILC: the waypoints' frame; the
filter takes the start as known to about 1 m, so the matched track's first row may lie up to
about a metre from it), and
trajectory.csv, the displacement events and the distance are the matched ones.  GeoJSON and
images are rasterised at --map-cell-m (default 0.5 m; cell centres tested); a text grid keeps its
own cells (--map-cell-m is then its cell size, default 2 m).  Give an image's scale with --pixel-m
or --width-m (as for `clips rssmap`).

A recording where no sensor logs anything for an hour or more (a timestamp far off, two recordings
in one file) is dead-reckoned over its part with the most samples, with a warning; `clips calibrate`
does the same.

Outputs (with --out DIR, written atomically: nothing in DIR changes unless the run succeeds):
  DIR/steps.csv        t, stride_m, speed_mps, bridged   one row per step (bridged = 1: a step put
                                                         across a gap in the accelerometer's samples)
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
  clips pdr ../shared/data/ilc20/data/site2/F4/path_data_files/5dd3a32544333f00067aa5ab.txt --floorplan ../shared/data/ilc20/data/site2/F4/geojson_map.json --start-xy 179.2,98.2 --out out/ilc1-map
"""

from __future__ import annotations

import argparse
import io
import json
import math
import sys
from pathlib import Path

import numpy as np

from pdr.atomic import atomic_output_dir
from pdr.errors import DataError, warn
from pdr.formats import longest_part
from pdr.heading import SOURCES
from pdr.map_matching import WalkableMask
from pdr.pipeline import PdrResult, run_pdr
from pdr.stairs import STAIR_TREAD_M
from pdr.stride import load_profile

from . import check_number, check_output_dir, check_seed
from .info import add_recording_arguments, load_from_args

HELP = "dead-reckon a recording: steps, stride, heading, turns, trajectory (CSV + PNG)"



PDR_OUTPUTS = ("steps.csv", "trajectory.csv", "turns.csv", "trajectory.png", "run.json")  # an earlier run's are removed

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
    parser.add_argument("--floorplan", metavar="F", default=None,
                        help="map-aided dead reckoning on this floor plan (text grid, image, ILC geojson_map.json); needs --start-xy")
    parser.add_argument("--start-xy", metavar="X,Y", default=None,
                        help="where the walk starts on the floor plan, metres (x east, y north, the plan's frame; known to about 1 m; "
                             "a negative X is written --start-xy=-5,3)")
    parser.add_argument("--map-cell-m", type=float, default=None,
                        help="raster cell of the floor plan for matching (GeoJSON, image: default 0.5 m; text grid: its cell size, default 2 m)")
    parser.add_argument("--pixel-m", type=float, default=None, help="image floor plans: metres per pixel")
    parser.add_argument("--width-m", type=float, default=None, help="image floor plans: width of the image in metres")
    parser.add_argument("--particles", type=int, default=2000, help="particles of the map matching (default 2000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the map matching (default 0)")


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
        **({"steps_on_stairs": int(res.on_stairs.sum()), "climbed_m": round(res.climb_m[0], 1),
            "descended_m": round(res.climb_m[1], 1)} if res.on_stairs is not None else {}),
    }


def write_outputs(out_dir, rec, res: PdrResult, args_dict: dict, summ: dict, walkable=None) -> None:
    from clips_fusion import __version__
    from clips_fusion.plots_pdr import trajectory_png, truth_in_track_frame

    tr = res.track
    with atomic_output_dir(out_dir, stale=PDR_OUTPUTS) as tmp:
        bridged = res.steps.bridged if len(res.steps.bridged) else np.zeros(len(res.steps.t_s), bool)
        (tmp / "steps.csv").write_text(_csv("t,stride_m,speed_mps,bridged", (
            (f"{t:.3f}", _f(s, 4), _f(v, 4), str(int(b)))
            for t, s, v, b in zip(res.steps.t_s, res.stride_m, res.speed_mps, bridged))), encoding="utf-8")
        (tmp / "trajectory.csv").write_text(_csv("t,x_m,y_m,heading_deg", (
            (f"{t:.3f}", f"{x:.3f}", f"{y:.3f}", f"{h:.2f}") for t, x, y, h in zip(tr.t_s, tr.x_m, tr.y_m, tr.heading_deg))),
            encoding="utf-8")
        (tmp / "turns.csv").write_text(_csv("t,delta_deg", (
            (f"{t:.3f}", f"{d:.2f}") for t, d in zip(res.turns.t_s, res.turns.delta_deg))), encoding="utf-8")
        wp_t = rec.truth.waypoints_t_s if rec.truth is not None else None
        gps = rec.meta.get("truth_source") == "gps"  # GPS fixes: local metres about the first fix, never the plan's
        src = [p for p in str(rec.source or "").replace("\\", "/").split("/") if p]
        name = ("/".join(src[-2:]) if len(src) > 1 and src[-1].lower() in ("data", "export", "recording", "raw data.csv")
                else (src[-1] if src else rec.format))  # a generic folder name ("data") keeps its parent
        (tmp / "trajectory.png").write_bytes(trajectory_png(
            res, title=name, walkable=walkable,
            truth_xy_m=truth_in_track_frame(tr.t_s, tr.x_m, tr.y_m, wp_t, None if wp_t is None else rec.truth.waypoints_xy_m,
                                            map_frame=res.frame == "floorplan" and not gps),
            truth_label="ground truth (GPS fixes as waypoints)" if gps else "ground truth (waypoints)",
            floorplan_name=Path(args_dict["floorplan"]).name if args_dict.get("floorplan") else None,
            profile_name=Path(args_dict["profile"]).name if args_dict.get("profile") else None,
            recording_note=f"{rec.format}, {rec.duration_s:.1f} s"))
        run = {"clips_version": __version__, "command": "pdr", "arguments": args_dict, "summary": summ,
               "stride_source": res.stride_source, "heading_source": None if res.heading is None else res.heading.source,
               "conventions": "x east, y north (m) from (0, 0); heading clockwise from north (deg); t on the recording clock (s)"}
        iron = None if res.heading is None else res.heading.hard_iron
        if iron is not None:
            run["magnetometer_hard_iron"] = {"removed": iron.accepted, "offset_ut": [round(v, 2) for v in iron.offset_ut],
                                             "norm_spread_ut": [round(iron.spread_before_ut, 2), round(iron.spread_after_ut, 2)],
                                             "why_not": iron.reason or None}
        if res.map_matched is not None:
            mt = res.map_matched
            run["conventions"] = ("x east, y north (m) in the floor plan's frame from the start point; heading clockwise "
                                  "from north (deg); t on the recording clock (s)")
            run["map_matching"] = {"heading_offset_deg": round(float(mt.heading_offset_deg[-1]), 2),
                                   "stride_scale": round(float(mt.stride_scale[-1]), 4),
                                   "steps_mostly_in_walls": int(np.sum(mt.alive_fraction < 0.5)),
                                   "recovered_steps": len(mt.recovered_steps), "particles": mt.n_particles}
        (tmp / "run.json").write_text(json.dumps(run, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")


def parse_xy(text: str) -> tuple[float, float]:
    """``"X,Y"`` -> (x, y) metres; DataError naming the option when malformed."""
    try:
        x, y = (float(v) for v in str(text).split(","))
    except ValueError:
        raise DataError(f"--start-xy {text!r}: expected two numbers X,Y in metres, e.g. --start-xy 12.5,30") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise DataError(f"--start-xy {text!r}: X and Y must be finite numbers of metres")
    return x, y


def walkable_from_floorplan(fp) -> WalkableMask:
    """The walkable mask of a floor plan (:func:`clips_fusion.floorplan_files.walkable_mask`)."""
    from clips_fusion.floorplan_files import walkable_mask

    return walkable_mask(fp)


def load_walkable(path, map_cell_m: float | None = None, pixel_m: float | None = None,
                  width_m: float | None = None) -> WalkableMask:
    """Any floor plan as a walkable mask for map matching
    (:func:`clips_fusion.floorplan_files.load_walkable_mask`), with the CLI's error wording."""
    if map_cell_m is not None and not (math.isfinite(map_cell_m) and 0.05 <= map_cell_m <= 10):
        raise DataError(f"--map-cell-m {map_cell_m!r}: must be between 0.05 and 10 m")
    check_number(pixel_m, "--pixel-m", 0.0, 100.0, lo_open=True, unit="m per pixel")
    check_number(width_m, "--width-m", 0.0, 100_000.0, lo_open=True, unit="m")
    from clips_fusion.floorplan_files import IMAGE_SUFFIXES, load_walkable_mask

    if pixel_m is None and width_m is None:
        return load_walkable_mask(path, map_cell_m)
    if Path(path).suffix.lower() not in IMAGE_SUFFIXES:
        warn(f"{'--pixel-m' if pixel_m is not None else '--width-m'} is ignored: it gives the scale of an image, and "
             "this floor plan is not one (a text grid's scale is --map-cell-m, a GeoJSON's is in its coordinates)", path)
        return load_walkable_mask(path, map_cell_m)
    return load_walkable_mask(path, map_cell_m, pixel_m=pixel_m, width_m=width_m)


def map_arguments(args):
    """(walkable, start_xy_m) from --floorplan/--start-xy, or (None, None)."""
    if args.floorplan is None and args.start_xy is None:
        return None, None
    if args.floorplan is None or args.start_xy is None:
        raise DataError("map-aided dead reckoning needs both --floorplan F and --start-xy X,Y")
    if not 10 <= args.particles <= 100_000:
        raise DataError(f"--particles {args.particles}: must be between 10 and 100000")
    check_seed(args.seed)
    start = parse_xy(args.start_xy)
    mask = load_walkable(args.floorplan, args.map_cell_m, getattr(args, "pixel_m", None), getattr(args, "width_m", None))
    if not mask.is_walkable(*start):
        near = mask.nearest_walkable_xy(*start)
        hint = "" if near is None else f"; the nearest walkable cell centre is {near[0]:.2f},{near[1]:.2f}"
        raise DataError(f"--start-xy {start[0]:g},{start[1]:g} is not on walkable ground of this floor plan "
                        f"(x east, y north, metres in the plan's frame){hint}", args.floorplan)
    return mask, start


def check_options(args) -> None:
    """Numeric options in range and --out writable, before any work (ClipsError naming the option)."""
    check_number(args.cell_m, "--cell-m", 0.1, 100.0, unit="m")
    check_number(args.height_m, "--height-m", 0.5, 2.5, unit="m (the walker's height in metres)")
    check_number(args.placement_offset_deg, "--placement-offset-deg", -360.0, 360.0, unit="degrees")
    check_number(args.declination_deg, "--declination-deg", -180.0, 180.0, unit="degrees")
    if args.out is not None:
        check_output_dir(args.out)


def run(args) -> int:
    check_options(args)
    rec = longest_part(load_from_args(args))  # one timestamp far off or two recordings: not one walk
    profile = load_profile(args.profile) if args.profile else None
    if profile is not None and not profile.rows:
        warn("the stride profile has no laps yet: using the static stride of its height and sex; add laps with "
             "`clips profile` or `clips calibrate`", args.profile)
    walkable, start = map_arguments(args)
    res = run_pdr(rec, profile, height_m=args.height_m, sex=args.sex, cell_m=args.cell_m, heading_source=args.heading,
                  heading_options={"placement_offset_deg": args.placement_offset_deg,
                                   "declination_deg": args.declination_deg},
                  walkable=walkable, start_xy_m=start,
                  map_options=None if walkable is None else {"n_particles": args.particles, "seed": args.seed})
    summ = summary(rec, res)
    iron = None if res.heading is None else res.heading.hard_iron
    if iron is not None and iron.accepted:
        warn(f"the magnetometer carries a hard-iron offset of {math.hypot(*iron.offset_ut):.1f} µT (the phone's own "
             f"magnetism: it was not calibrated), removed before the compass: the walk shows it (the field's norm "
             f"spread {iron.spread_before_ut:.1f} µT → {iron.spread_after_ut:.1f} µT) and the gyroscope agrees; "
             "calibrate the phone (wave it in a figure of eight) before the next recording", args.recording)
    if res.map_matched is not None:
        in_walls = int(np.sum(res.map_matched.alive_fraction < 0.5))
        if in_walls > len(res.map_matched.alive_fraction) / 2:  # a walk that fits its floor: a few per cent
            warn(f"the walk does not fit this floor plan: at {in_walls} of {len(res.map_matched.alive_fraction)} steps "
                 "most hypotheses met a wall, so the map-matched track is mostly dead reckoning; check --start-xy, the "
                 "plan's scale (--map-cell-m / --pixel-m) and that this is the floor that was walked", args.floorplan)
    if args.out:
        args_dict = {k: v for k, v in vars(args).items() if not k.startswith("_") and k != "command"}
        write_outputs(args.out, rec, res, args_dict, summ, walkable)
    if args.json:
        print(json.dumps(summ))
    else:
        stride = "profile" if res.stride_source == "profile" else "static stride"
        cad = "-" if res.cadence_hz is None else f"{res.cadence_hz:.2f} Hz"
        tr = res.track
        print(f"{rec.source or rec.format}: {rec.format}, {rec.duration_s:.1f} s")
        print(f"  {summ['steps']} steps at {cad}, {res.distance_m:.1f} m walked ({stride})")
        if summ.get("steps_on_stairs"):
            print(f"  {summ['steps_on_stairs']} steps on stairs by the barometer (up {summ['climbed_m']:.1f} m, down "
                  f"{summ['descended_m']:.1f} m), each taken as one {STAIR_TREAD_M:g} m tread")
        print(f"  {summ['turns']} turn{'' if summ['turns'] == 1 else 's'}, heading from {'none' if res.heading is None else res.heading.source}")
        if res.map_matched is not None:
            mt = res.map_matched
            print(f"  map-matched on {args.floorplan}: heading offset {mt.heading_offset_deg[-1]:+.1f}°, stride scale "
                  f"{mt.stride_scale[-1]:.3f}; at {int(np.sum(mt.alive_fraction < 0.5))} of {len(mt.alive_fraction)} steps "
                  f"most hypotheses met a wall")
            print(f"  end point ({tr.x_m[-1]:.1f}, {tr.y_m[-1]:.1f}) m on the floor plan (x east, y north)")
        else:
            print(f"  end point ({tr.x_m[-1]:+.1f}, {tr.y_m[-1]:+.1f}) m from the start (x east, y north)")
        if args.out:
            print(f"  wrote steps.csv, trajectory.csv, turns.csv, trajectory.png, run.json to {args.out}")
    sys.stdout.flush()
    return 0
