"""Locate a team offline from the members' recordings and their peer-to-peer beacons (CLIPS).

Reads a scenario folder (scenario.toml: floor plan, cell size, transmit power, slack alpha_db,
beacons.csv, optional truth.csv, one [[members]] table per member with its recording, clock offset
and optional stride profile) and checks all of it first: every problem is listed at once and
nothing is run or written.  A member who logged one mission in several files lists them in order,
recording = ["a.txt", "b.txt"] with offset_s = [0.0, 75.0] (one offset per file; the member stands
still between two files).  start_xy_m = [x, y] in a member's table is a known entry point (x east,
y north, m): the member starts there instead of anywhere, and its dead reckoning is matched to the
floor plan from there (the walls correct its heading and stride, so it stays a good anchor for the
others).  A recording is read in the format its content shows (format = "NAME" forces one); a
generic CSV whose header the reader does not recognise takes columns = "time=ts,x=ax,y=ay,z=az" and
units = "time=ms,accelerometer=g" in the member's table, as clips pdr --columns / --units.
sensitivity_dbm (optional, default -95) is the receivers' sensitivity: a beacon a member
did not hear, in a round where it heard others and the sender was heard by someone, tells that the
two were far apart or walled off.  An image floor plan takes its scale from pixel_m (metres per
pixel) or width_m (the image's width in metres).  A member is converged when most of its belief
lies within 3 m of its estimate (the credible radius: 80 % with the joint engine, 90 % with the paper's),
held for 3 events; the joint engine also asks that no rigid shift of the whole team fits as well.

It dead-reckons each member (displacement events every cell_m walked), then runs a team engine over
the events in time order.  --engine auto (the default) picks the joint engine for a team of up to 12
members and the paper's beyond (its memory grows with the number of pairs of members), and the
paper's for a team of four or more that started together (every pair's first beacons within ~20 m:
there the joint engine fixed 13 of 35 members 25-60 m off; it now claims fewer fixes, the paper's
engine still places more members right):
  joint  keeps, per member, hypotheses of where the walk started and how the phone's compass is
         rotated (-30 to +30 degrees by 15, refined by +-5 degrees every 20 m walked), scores them
         against the walls and every beacon heard or missed so far, jointly for the whole team
         (fractional belief propagation), and reports the belief they give; a member converges only when
         no shift of the whole team fits as well (a floor of equal rooms cannot fake a fix).  A
         rotated compass does not break it.  From 7 members it re-forms its coarse start units
         on finer blocks as the walls prune them (--joint-option coarse_refine=false: not).
  clips  the paper's engine: matches the path losses of each beacon round against the simulated
         RSS map (Algorithm 1; here the pairwise likelihood of each pair's recent beacons, heard or
         not), eliminates grid candidates at each displacement event, and shares converged
         locations and feasible sets between the members.  Scales to large teams.

Outputs in DIR (written to a temporary folder and moved into place only when the job succeeded):
  positions.csv      t_s, member, x_m, y_m, n_candidates, converged (x_m, y_m empty without estimate):
                     the online estimate, what the team knew at each moment (a row at each of the
                     member's displacement events and at each beacon round it heard or was heard
                     in; between two events it is moved along its own dead reckoning to where it is
                     at that moment)
  smoothed.csv/.png  joint engine: t_s, member, x_m, y_m, spread_m at every beacon round, each track
                     given the whole mission (later walls and beacons place the start of a walk
                     too, long before the member converged): where the analyst should look first
  candidates_M.png   member M's candidate cells over the floor plan at a few moments
  tracks.png         every member's estimated (online) track (and the truth, when given)
  fcr.png            feasible coordinate ratio vs distance walked
  errors.csv/.png    with truth.csv: error of the estimate and mean candidate error
  summary.json       the --json summary;  run.json: version, arguments, timings

Phones of different models transmit and report RSSI several dB apart, which the RSS model reads as
distance.  With truth (a rehearsal), the job fits every phone's offsets at the true positions and
names phones that read apart (summary.json: radio_offsets_from_truth): put them in the members'
tables (tx_offset_db, rx_offset_db) for the missions with those phones.  Without a calibration,
--fit-radios fits them at the team's smoothed positions and runs the job again with them (joint
engine; about twice the time): on mixed phones not calibrated it met both goals for 34 of 75 member
runs against 25, but fixed 10 wrongly against 7 (benchmarks/bench_radio_offsets.py); a rehearsal's
calibration met 42 with 1 wrong fix.

--json prints, for each member, the distance walked to converge and, with truth, the final error,
the median error after convergence and the median error of the smoothed track over the whole walk.  Progress goes to stderr.

Examples:
  clips locate recordings/demo --out out/demo
  clips locate rehearsal-3/ --out out/r3 --json
  clips locate rehearsal-3/scenario.toml --out out/r3-dr --no-rss     # dead-reckoning-only baseline
  clips locate rehearsal-3/ --out out/r3-clips --engine clips          # the paper's engine
  clips locate mission-4/ --out out/m4 --fit-radios      # mixed phones, not calibrated: fit, then again
  clips locate rehearsal-3/ --out out/r3-j6 --joint-option start_spacing_m=6       # a JointParams field
  clips locate rehearsal-3/ --out out/r3-nc --joint-option shift_check=false       # fixes the floor's repetition
                                     # could fake too (a corridor of equal rooms): sooner, but not safe
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from pdr.errors import OutputError

HELP = "locate a team offline from its recordings and beacons (scenario folder -> positions, figures)"


def add_arguments(parser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO", help="scenario folder (or its scenario.toml)")
    parser.add_argument("--out", metavar="DIR", required=True, help="output folder (created; files in it are replaced)")
    parser.add_argument("--json", action="store_true", help="print the per-member summary as JSON on stdout")
    parser.add_argument("--round-s", type=float, default=None, metavar="S", help="beacon round length in seconds (default: the scenario's round_s, else 1)")
    parser.add_argument("--alpha-db", type=float, default=None, metavar="DB", help="RSS matching slack (default: the scenario's alpha_db)")
    parser.add_argument("--engine", choices=("auto", "clips", "joint"), default="auto",
                        help="auto (default): joint for a team of up to 12 members, clips beyond and for a team of 4+ that "
                             "started together; clips: the paper's "
                             "engine, candidate cells per member (scales to large teams); joint: track hypotheses "
                             "(start, compass offset) of the whole team scored with every beacon so far (survives "
                             "rotated compasses; a pair matrix of up to 16 MB per pair of members)")
    parser.add_argument("--joint-option", action="append", default=[], metavar="KEY=VALUE",
                        help="a parameter of the joint engine (clips_fusion.joint.JointParams), repeatable; VALUE in "
                             "JSON: start_spacing_m=6, coarse_pairs=true, heading_offsets_deg=[-20,0,20]")
    parser.add_argument("--no-rss", action="store_true", help="ignore the beacons: dead-reckoning-only elimination (baseline)")
    parser.add_argument("--no-share", action="store_true", help="no location / feasible-set sharing between members "
                        "(baseline of the paper's engine: with --engine clips)")
    parser.add_argument("--fit-radios", action="store_true",
                        help="phones of mixed models, not calibrated: fit each phone's transmit / receive offset at "
                             "the team's smoothed positions, then run the job again with them (joint engine)")
    parser.add_argument("--compass-check", choices=("correct", "warn", "off"), default="correct",
                        help="joint engine: after the job, refit every member's track at every rotation against the team "
                             "mates' smoothed positions; a phone whose compass reads 60 deg or more off (carried sideways, "
                             "magnetised) is warned of and, with correct (default), its track is turned back and the team "
                             "located again; warn: it is reported not converged; off: no check")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures (faster)")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")


def parse_joint_options(items, engine: str) -> dict:
    """``--joint-option KEY=VALUE`` items -> JointParams keywords, validated (ClipsError on the first bad one)."""
    import dataclasses

    from clips_fusion.joint import JointParams
    from pdr.errors import ClipsError

    if not items:
        return {}
    if engine == "clips":
        raise ClipsError("--joint-option sets a parameter of the joint engine; use --engine joint (or auto)")
    fields = {f.name: f for f in dataclasses.fields(JointParams)}
    opts = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ClipsError(f"--joint-option {item!r}: give KEY=VALUE, e.g. start_spacing_m=6")
        if key not in fields:
            raise ClipsError(f"--joint-option {key!r} is not a parameter of the joint engine; parameters: {', '.join(fields)}")
        try:
            value = json.loads(raw)
        except ValueError:
            raise ClipsError(f"--joint-option {key}={raw!r}: VALUE must be JSON: a number, true, false, null or a "
                             f"[list] of numbers") from None
        default = fields[key].default
        if isinstance(default, tuple) != isinstance(value, list):
            want = "a [list] of numbers" if isinstance(default, tuple) else "a single value, not a list"
            raise ClipsError(f"--joint-option {key}={raw!r}: {key} takes {want} (default {default!r})")
        opts[key] = tuple(value) if isinstance(value, list) else value
    try:
        JointParams(**opts)
    except (TypeError, ValueError) as e:
        raise ClipsError(f"--joint-option: {e}") from None
    return opts


def check_out_dir(out) -> Path:
    from pdr.errors import ClipsError

    from . import check_named_output

    check_named_output(out, "--out", "a folder name, e.g. out")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ClipsError("--out must be a folder, but a file of that name exists; choose another path", out)
    return out


class Progress:
    """Stage and percentage lines on stderr (at most one line per 25 % of the team pass)."""

    def __init__(self, quiet: bool = False, prefix: str = "locate"):
        self.quiet = quiet
        self.prefix = prefix
        self.t0 = time.perf_counter()
        self._next = 0.25

    def __call__(self, stage: str, fraction) -> None:
        if self.quiet:
            return
        el = time.perf_counter() - self.t0
        if stage == "team":
            if fraction is None or fraction + 1e-9 < self._next:
                return
            while self._next <= fraction + 1e-9:
                self._next += 0.25
            msg = f"team localization {100 * fraction:.0f} %"
        elif stage == "engine":
            msg = f"team engine: {fraction}"
        elif stage == "radios":
            self._next = 0.25  # the second pass counts again
            msg = (f"phones' radios fitted at the smoothed positions ({format_phones(fraction)}); "
                   "team localization again with them")
        elif stage == "pdr" and isinstance(fraction, tuple):
            name, k, n = fraction
            msg = f"dead reckoning of {name} ({k + 1}/{n})"
        else:
            msg = {"pdr": "dead reckoning", "rssmap": "RSS map of the floor plan (cached after the first run)"}.get(stage, stage)
        print(f"{self.prefix}: [{el:5.1f} s] {msg}", file=sys.stderr, flush=True)


def format_summary(result, out_dir: Path, truth: bool) -> str:
    """Human-readable lines: where each member is, when it converged, where the pictures are."""
    lines = []
    for m in result.members:
        s = result.summaries[m]
        where = "no estimate" if s.final_xy_m is None else f"at ({s.final_xy_m[0]:.1f}, {s.final_xy_m[1]:.1f}) m"
        if s.converged:
            conv = f"converged at t = {s.t_converged_s:.0f} s after {s.distance_to_converge_m:.0f} m walked"
        else:
            conv = f"not converged ({s.final_n_candidates} candidate cells left)"
        err = ""
        if truth and s.final_error_m is not None:
            err = f"; final error {s.final_error_m:.1f} m"
        if truth and s.median_error_after_convergence_m is not None:
            err += f"{',' if err else ';'} median {s.median_error_after_convergence_m:.1f} m after converging"
        if truth and s.median_smoothed_error_m is not None:
            err += f"; smoothed track median {s.median_smoothed_error_m:.1f} m"
        lines.append(f"{m}: {where}, {conv}; walked {s.distance_walked_m:.0f} m{err}")
    radio, fitted = getattr(result, "radio", None), getattr(result, "radio_fitted", None)
    if fitted is not None:
        lines.append(f"radios (fitted at the smoothed positions, --fit-radios): {format_phones(fitted, result.members)}; the positions "
                     "are the second pass's, with them (summary.json: radio_offsets_fitted)")
    turned = getattr(result, "compass_turned_deg", None) or {}
    if turned:
        lines.append("compass rotated beyond the search (--compass-check): " + ", ".join(
            f"{m}'s track turned {d:+.0f} deg" for m, d in turned.items()) + "; the positions are the pass with them turned")
    if radio is not None:
        lines.append(format_radio(radio, result.members))
    from clips_fusion.plots_locate import candidates_files

    smoothed = any(len(tr.t_s) for tr in (getattr(result, "smoothed", None) or {}).values())  # none without beacon rounds
    figs = (candidates_files(result.members) + ["tracks.png"] + (["smoothed.png"] if smoothed else [])
            + ["fcr.png"] + (["errors.png"] if truth else []))
    lines.append(f"positions: {out_dir / 'positions.csv'}" + (f" (online), {out_dir / 'smoothed.csv'} (whole mission)" if smoothed else ""))
    if (out_dir / "tracks.png").exists():
        lines.append(f"pictures:  {out_dir}/{{{','.join(figs)}}}")
    return "\n".join(lines)


def format_phones(radio, members=()) -> str:
    """``ana +3.1 dB, ben -2.0 dB``: each phone's transmit + receive offset (clips_fusion.radio), and
    the ``members`` the fit left out (too few beacons)."""
    text = ", ".join(f"{m} {radio.phone_db(m):+.1f} dB" for m in sorted(radio.tx_offset_db))
    left = [m for m in members if m not in radio.tx_offset_db]
    return text + (f"; not fitted, too few beacons well above the sensitivity: {', '.join(left)}" if left else "")


def format_radio(radio, members=()) -> str:
    """One line on the phones' radio offsets fitted at the true positions (clips_fusion.radio)."""
    from clips_fusion.radio import REPORT_LINK_DB

    set_ = radio.beyond_configured_db is not None  # scenario.toml sets offsets: judge what is left beyond them
    off = radio.beyond_configured_db if set_ else radio.largest_link_db()
    with_set = " with the offsets scenario.toml sets" if set_ else ""
    if off <= REPORT_LINK_DB:
        text = f"radios (from the truth): every link within {REPORT_LINK_DB:g} dB of the path-loss model{with_set}"
    else:
        text = (f"radios (from the truth): the phones read apart{with_set} ({format_phones(radio, members)}: transmit + "
                f"receive offset against the path-loss model; links up to {off:.1f} dB off read as nearer or farther); for "
                "missions with these phones, set tx_offset_db / rx_offset_db in their [[members]] tables to these "
                "(summary.json: radio_offsets_from_truth)")
    return text + format_receivers(radio)


def format_receivers(radio) -> str:
    """``; receivers: bo hears down to -88.6 dBm, not -95 (...)``: the receivers whose fitted
    sensitivity (clips_fusion.radio.estimate_sensitivity_dbm) is off the configured one ('' if none)."""
    from clips_fusion.radio import REPORT_SENSITIVITY_DB

    apart = radio.receivers_apart()
    if not apart:
        return ""
    each = ", ".join(f"{m} hears down to {s:.1f} dBm, not {radio.configured_sensitivity_dbm[m]:g}" for m, s in apart.items())
    return (f"; receivers more than {REPORT_SENSITIVITY_DB:g} dB off their sensitivity: {each} (a missed beacon is read "
            "as a team mate beyond the receiver's range: set sensitivity_dbm in their [[members]] tables to these)")


def locate_to(scenario, out: Path, args, settings, command: str, quiet: bool = False):
    """Run the job on a loaded scenario and write DIR atomically; returns the result."""
    from clips_fusion import __version__
    from clips_fusion.locate import run_locate, write_outputs
    from pdr.atomic import atomic_output_dir

    progress = Progress(quiet)
    run_info = {
        "program": "clips",
        "command": command,
        "version": __version__,
        "scenario": str(scenario.spec.toml_path),
        "scenario_name": scenario.spec.name,
        "arguments": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items() if not k.startswith("_")},
        "settings": {
            "round_s": settings.round_s or scenario.spec.round_s,
            "alpha_db": settings.alpha_db or scenario.spec.alpha_db,
            "use_rss": settings.use_rss,
            "share_locations": settings.share_locations,
            "share_feasible": settings.share_feasible,
            "engine": settings.engine,
            "engine_options": {k: list(v) if isinstance(v, tuple) else v for k, v in settings.engine_options.items()},
        },
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    for name in LOCATE_OUTPUTS:  # a folder where an output file goes: said before the work, not after it
        if "*" not in name and (out / name).is_dir():
            raise OutputError("is a folder where an output file goes; remove or rename it, or choose another --out",
                              out / name)
    check_inputs_kept(scenario, out)
    with atomic_output_dir(out, stale=LOCATE_OUTPUTS) as tmp:
        result = run_locate(scenario, settings, progress=progress)
        run_info["settings"]["engine_used"] = result.engine
        write_outputs(tmp, result, scenario, run_info, figures=not getattr(args, "no_figures", False))
    return result


# every file clips locate (and clips demo) may write in --out; one an earlier run wrote that this run
# does not is removed (pdr.atomic.atomic_output_dir), so --out holds one run's outputs
LOCATE_OUTPUTS = ("positions.csv", "smoothed.csv", "errors.csv", "summary.json", "run.json", "tracks.png",
                  "smoothed.png", "fcr.png", "errors.png", "candidates_*.png")


def check_inputs_kept(scenario, out: Path) -> None:
    """Refuse an --out whose outputs would replace one of the scenario's inputs (--out the scenario
    folder, with the truth saved as positions.csv), before any work."""
    spec = scenario.spec
    inputs = [getattr(spec, k, None) for k in ("toml_path", "floorplan", "beacons", "truth", "rssmap")]
    for m in getattr(spec, "members", ()):
        inputs += [r for r, _ in m.segments] + [m.profile]
    inputs = {Path(p).resolve() for p in inputs if p is not None}
    out = Path(out).resolve()
    for name in LOCATE_OUTPUTS:
        hits = [p for p in inputs if p.parent == out and (p.name == name or ("*" in name and p.match(name)))]
        if hits:
            raise OutputError(f"--out {out} would replace this scenario input with its {hits[0].name}; choose another "
                              "--out (a folder of its own)", hits[0])


def out_of_memory_advice(scenario, engine: str) -> str:
    """The one line for a job that ran out of memory (nothing was written: the outputs are atomic)."""
    where = f"{scenario.spec.toml_path}: out of memory with the {engine} engine for {len(scenario.members)} members; nothing was written"
    if engine == "joint":
        return (f"{where}; its memory grows with the pairs of members times the hypotheses squared: add "
                f"--joint-option max_hypotheses=1000 (default 2000), or --engine clips (the paper's engine, which scales)")
    return f"{where}; try a coarser cell_m in scenario.toml (fewer cells), or fewer members"


def run(args) -> int:
    from clips_fusion.locate import AUTO_JOINT_MAX_MEMBERS, LocateSettings, choose_engine, summary_json
    from clips_fusion.scenario import load_scenario
    from pdr.errors import ClipsError

    out = check_out_dir(args.out)
    joint_options = parse_joint_options(getattr(args, "joint_option", []), args.engine)
    scenario = load_scenario(args.scenario)
    if joint_options and choose_engine(args.engine, len(scenario.members)) != "joint":
        raise ClipsError(f"--joint-option: the team has {len(scenario.members)} members, so --engine auto runs the "
                         f"paper's engine (joint up to {AUTO_JOINT_MAX_MEMBERS}); add --engine joint to use the joint engine")
    if args.no_share and choose_engine(args.engine, len(scenario.members)) == "joint":
        # the joint engine scores the whole team together: it has no location / feasible-set sharing to
        # switch off, and would silently give the same result as without --no-share
        raise ClipsError(f"--no-share switches off the sharing of the paper's engine, which the joint engine (what "
                         f"--engine {args.engine} runs for this team of {len(scenario.members)}) does not have; "
                         f"add --engine clips for the no-sharing baseline")
    if args.fit_radios and (args.no_rss or choose_engine(args.engine, len(scenario.members)) != "joint"):
        why = "--no-rss ignores the beacons" if args.no_rss else (
            f"--engine {args.engine} runs the paper's engine for this team of {len(scenario.members)}, which has none; "
            "add --engine joint")
        raise ClipsError(f"--fit-radios fits the phones' radios at the joint engine's smoothed positions, but {why}")
    try:
        settings = LocateSettings(
            round_s=args.round_s,
            alpha_db=args.alpha_db,
            engine=args.engine,
            engine_options=joint_options,
            use_rss=not args.no_rss,
            share_locations=not args.no_share,
            share_feasible=not args.no_share,
            fit_radios=args.fit_radios,
            compass_check=getattr(args, "compass_check", "correct"),
        )
    except ValueError as e:  # name the option the user typed
        text = str(e).replace("round_s = ", "--round-s ", 1).replace("alpha_db = ", "--alpha-db ", 1)
        raise ClipsError(text) from None
    try:
        result = locate_to(scenario, out, args, settings, "locate", quiet=args.quiet)
    except MemoryError:
        raise ClipsError(out_of_memory_advice(scenario, choose_engine(args.engine, len(scenario.members)))) from None
    if args.json:
        print(json.dumps(summary_json(result, scenario.spec.name), indent=2))
    else:
        print(format_summary(result, out, scenario.truth is not None))
    return 0
