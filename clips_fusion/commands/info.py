"""Describe a phone recording: its format, sensors, rates, gaps and ground truth.

Loads RECORDING (a file, a folder or a .zip export of any supported logger app; the format is
detected from the content) and prints:

  * the format and the device facts the file carries;
  * each sensor with its sample count, mean rate (Hz) and unit (SI: m/s², rad/s, µT, hPa);
  * the duration, and every gap longer than 0.5 s (2.5 sample intervals for sensors slower
    than 4 Hz);
  * which ground truth is present (waypoint count, true step count);
  * whether the magnetometer carries a hard-iron offset the walk shows (the phone's own
    magnetism, left by a phone nobody calibrated: its compass errs by up to tens of degrees,
    depending on the walking direction; `clips pdr` removes it, and says so).

Problems the loader can repair (a few bad lines, duplicate or out-of-order timestamps, gaps)
are `warning:` lines on stderr; unusable input is one `error:` line and exit status 2.

Formats: ilc, sensor_logger (its CSV folder or zip, or its one-file .json / .sqlite export),
phyphox, physics_toolbox, androsensor, getsensordata, oxford, csv (generic: a time column and
x, y, z columns named in the header).

Examples:
  clips info ../shared/data/ilc20/data/site2/F4/path_data_files/5dd3a32544333f00067aa5ab.txt
  clips info walk.zip --json
  clips info 2024-02-11_15-02-01.json   # Sensor Logger's JSON export
  clips info log.csv --format csv --columns time=ts,x=ax,y=ay,z=az --units time=ms,accelerometer=g
  clips info walk.csv --check      # also fail (exit 2) if steps cannot be detected in it
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from pdr.formats import FORMAT_NAMES, find_gaps, load_recording
from pdr.formats.generic_csv import parse_columns_arg, parse_units_arg
from pdr.quality import check_step_detectable, median_rate_hz
from pdr.recording import SENSOR_UNITS, Recording

HELP = "show a recording's format, sensors, rates, gaps and ground truth"


def add_recording_arguments(parser: argparse.ArgumentParser) -> None:
    """The recording options every command that reads a recording shares."""
    parser.add_argument("recording", metavar="RECORDING", help="a recording file, folder or .zip export")
    parser.add_argument(
        "--format",
        metavar="NAME",
        default=None,
        help=f"force the format instead of detecting it: {', '.join(FORMAT_NAMES)}",
    )
    parser.add_argument(
        "--columns",
        metavar="MAP",
        default=None,
        help="generic CSV column names, e.g. time=ts,x=ax,y=ay,z=az or "
        "time=t,accelerometer.x=ax,...,gyroscope.x=gx,...",
    )
    parser.add_argument(
        "--units",
        metavar="MAP",
        default=None,
        help="generic CSV units, e.g. time=ms,accelerometer=g,gyroscope=deg/s "
        "(time: s, ms, us, ns; acceleration: m/s2, g; rotation rate: rad/s, deg/s; "
        "magnetic field: uT, nT, mT, G; pressure: hPa, Pa, kPa)",
    )


def load_from_args(args) -> Recording:
    """Load the recording named by :func:`add_recording_arguments` options."""
    return load_recording(
        args.recording,
        format=args.format,
        columns=parse_columns_arg(args.columns) if args.columns else None,
        units=parse_units_arg(args.units) if args.units else None,
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_recording_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    parser.add_argument(
        "--check",
        action="store_true",
        help="also check the recording is long enough and sampled fast enough for step detection "
        "(exit 2 with the reason if not)",
    )


def _num(x: float | None, nd: int = 6):
    if x is None or not math.isfinite(x):
        return None
    return round(float(x), nd)


def describe(rec: Recording) -> dict:
    """The facts `clips info` prints, as a JSON-ready dict."""
    sensors = {}
    gaps = []
    for name, s in rec.sensors.items():
        sensors[name] = {
            "samples": len(s),
            "mean_rate_hz": _num(s.mean_rate_hz, 3),
            "median_rate_hz": _num(median_rate_hz(s), 3),
            "unit": SENSOR_UNITS.get(name, ""),
            "t_start_s": _num(float(s.t_s[0])) if len(s) else None,
            "t_end_s": _num(float(s.t_s[-1])) if len(s) else None,
        }
        for a, b in find_gaps(s):
            gaps.append({"sensor": name, "start_s": _num(a), "end_s": _num(b), "length_s": _num(b - a, 3)})
    truth = rec.truth
    n_wp = None if truth.waypoints_t_s is None else int(len(truth.waypoints_t_s))
    n_steps = truth.step_count if truth.step_count is not None else (
        None if truth.step_times_s is None else int(len(truth.step_times_s))
    )
    mag = None
    if rec.has("magnetometer"):
        import warnings

        from pdr.formats import longest_part
        from pdr.heading import hard_iron_of

        with warnings.catch_warnings():  # the part dead reckoning reads (a timestamp years off: not one walk)
            warnings.simplefilter("ignore")
            iron = hard_iron_of(longest_part(rec))
        norms = np.linalg.norm(rec.sensors["magnetometer"].values, axis=1)
        norms = norms[np.isfinite(norms)]
        mag = {"median_norm_ut": _num(float(np.median(norms)), 2) if norms.size else None,
               "hard_iron_offset_ut": None if iron is None or not iron.accepted else [_num(v, 2) for v in iron.offset_ut],
               "norm_spread_ut": None if iron is None else [_num(iron.spread_before_ut, 2), _num(iron.spread_after_ut, 2)],
               "why_no_offset": None if iron is None else (iron.reason or None)}
    return {
        "recording": rec.source,
        "format": rec.format,
        "duration_s": _num(rec.duration_s, 3),
        "t_start_s": _num(rec.t_start_s),
        "t_end_s": _num(rec.t_end_s),
        "sensors": sensors,
        "gaps": gaps,
        "truth": {"kinds": list(truth.kinds), "waypoints": n_wp, "steps": n_steps},
        "magnetometer": mag,
        "meta": {k: v for k, v in rec.meta.items() if k != "hw_step_times_s"},
    }


def _text(d: dict) -> str:
    out = []
    kv = lambda k, v: out.append(f"{k:<11} {v}")  # noqa: E731
    kv("recording", d["recording"])
    kv("format", d["format"])
    kv("duration", f"{d['duration_s']:.2f} s  (t = {d['t_start_s']:.3f} .. {d['t_end_s']:.3f} s)")
    rows = [("sensor", "samples", "rate Hz", "unit", "span s")]
    for name, s in d["sensors"].items():
        rate = "-" if s["mean_rate_hz"] is None else f"{s['mean_rate_hz']:.2f}"
        span = 0.0 if s["t_start_s"] is None else s["t_end_s"] - s["t_start_s"]
        rows.append((name, str(s["samples"]), rate, s["unit"], f"{span:.2f}"))
    w = [max(len(r[i]) for r in rows) for i in range(5)]
    for k, r in enumerate(rows):
        line = f"{r[0]:<{w[0]}}  {r[1]:>{w[1]}}  {r[2]:>{w[2]}}  {r[3]:<{w[3]}}  {r[4]:>{w[4]}}"
        kv("sensors" if k == 0 else "", line.rstrip())
    if not d["gaps"]:
        kv("gaps", "none longer than 0.5 s")
    else:
        kv("gaps", f"{len(d['gaps'])} longer than 0.5 s")
        shown = d["gaps"][:20]
        wn = max(len(g["sensor"]) for g in shown)
        for g in shown:
            kv("", f"{g['sensor']:<{wn}}  {g['start_s']:.3f} .. {g['end_s']:.3f} s  ({g['length_s']:.2f} s)")
        if len(d["gaps"]) > len(shown):
            kv("", f"... and {len(d['gaps']) - len(shown)} more (see --json)")
    t = d["truth"]
    parts = []
    if t["waypoints"]:
        parts.append(f"{t['waypoints']} waypoints")
    if t["steps"] is not None:
        parts.append(f"{t['steps']} true steps")
    kv("truth", ", ".join(parts) or "none")
    m = d.get("magnetometer")
    if m is not None:
        if m["hard_iron_offset_ut"] is not None:
            off = math.hypot(*m["hard_iron_offset_ut"])
            before, after = m["norm_spread_ut"]
            kv("compass", f"NOT CALIBRATED: a hard-iron offset of {off:.1f} µT (the field's spread {before:.1f} → "
                          f"{after:.1f} µT once it is removed); clips pdr removes it; calibrate the phone (a figure of "
                          "eight) before the next recording")
        else:
            kv("compass", f"no offset shown (|B| {m['median_norm_ut']} µT; {m['why_no_offset'] or 'none fitted'})")
    meta = {k: v for k, v in d["meta"].items() if len(str(v)) <= 60}
    if meta:
        kv("meta", ", ".join(f"{k}={v}" for k, v in meta.items()))
    return "\n".join(out)


def run(args) -> int:
    rec = load_from_args(args)
    if args.check:
        check_step_detectable(rec)
    d = describe(rec)
    if args.json:
        print(json.dumps(d, ensure_ascii=False, indent=1))
    else:
        print(_text(d))
    return 0
