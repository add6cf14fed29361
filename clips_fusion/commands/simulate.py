"""Monte-Carlo of a CLIPS team on a floor plan: the paper's simulation (Section V-B, V-C).

Each run drops a team at random accessible cells of FLOORPLAN and walks every member by random
room search mobility (RRSM: a random destination room, the shortest grid path there at 2.5 m/s,
then the next room).  Phones beacon each other: the measured path loss is the RSS map value plus
Gaussian error of standard deviation --sigma (default √5 ≈ 2.24 dB, the paper's "variance = 5 dB";
--sigma 5 is the harsher reading), α = 10 dB by default; a beacon round every --beacon-every metres
(default 2: every cell) or only at the start (--initial-scan-only); converged members broadcast
their cell (location sharing) and the others their feasible sets (the paper's future work, off
with --no-share-feasible).  Dead reckoning is exact (the paper) or noisy (--dr-noise), one
displacement event per 2 m cell.  Rooms are found from the floor plan (connected regions behind
doors); the RSS map is the ITU-R P.1238 multi-wall model unless --rssmap names one.

Engines (--engine): hard (default; tolerant hard candidate sets), paper (plain intersection),
bayes (grid filter, binary feasible sets), bayes-gaussian and bayes-pairwise (grid filter with a
soft RSS likelihood; pairwise is the one `clips locate` uses).  The paper's plain scheme is
--engine paper --cell-capacity 1 --no-share-feasible --initial-scan-only.  The positioning
error is the mean distance from the candidates to the truth, each weighted by the engine's
belief (plain mean for the hard engines, whose cells weigh the same); error_set_mean_m in the
CSV is the unweighted mean over the reported set.

Sweeps (--sweep, comma separated, or "all"):
  table    positioning error mean/std and FCR against distance, with and without RSS (Table III);
           the default.  --no-rss runs only the w/o RSS column.
  alpha    FCR and hit ratio of the initial scan against α for teams --teams (Figs. 15, 16)
  team     FCR against distance travelled for each team size in --teams (Fig. 17)
  anchors  FCR against distance for --anchor-counts known-position members (Fig. 18)

Outputs in --out DIR (written atomically): <sweep>.csv (one row per configuration and distance:
distance_m, fcr, hit_ratio, error_mean_m, error_std_m, converged, and the parameters), PNG figures
(fig15_fcr_vs_alpha.png, fig16_hit_vs_alpha.png, fig17_fcr_vs_distance.png,
table3_error_vs_distance.png, fig18_fcr_vs_anchors.png, fig18_fcr_vs_distance.png) and run.json
(version, arguments, the paper's numbers).  --json prints {"params": ..., "rows": [...]} on stdout.
The same --seed gives the same numbers whatever --jobs is.  A progress bar goes to stderr when it
is a terminal.

Examples:
  clips simulate --floorplan recordings/floorplans/building48.txt --team 10 --runs 50 --out sim48
  clips simulate --floorplan recordings/floorplans/building48.txt --sweep alpha,team --runs 20 --jobs 4 --out figs
  clips simulate --floorplan plan.txt --team 5 --anchors 1 --sigma 5 --dr-noise stride=0.1,heading=10 --json
  clips simulate --floorplan recordings/floorplans/building48.txt --team 5 --engine bayes-pairwise --runs 20
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
import time
from pathlib import Path

from pdr.atomic import atomic_output_dir, atomic_write_bytes, atomic_write_text
from pdr.errors import ClipsError, FloorplanError, InputNotFoundError

from . import check_number, check_output_dir, check_seed

HELP = "Monte-Carlo of a team walking a floor plan: the paper's Figs. 15-18 and Table III"


def _floats(text: str, name: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name}: expected comma-separated numbers, got {text!r}") from None
    if not vals:
        raise argparse.ArgumentTypeError(f"{name}: expected at least one number")
    return vals


def _ints(text: str, name: str) -> tuple[int, ...]:
    vals = _floats(text, name)
    if any(v != int(v) for v in vals):
        raise argparse.ArgumentTypeError(f"{name}: expected whole numbers, got {text!r}")
    return tuple(int(v) for v in vals)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..simulate import SIGMA_PAPER_DB

    parser.add_argument("--floorplan", required=True, metavar="FILE", help="floor plan (text grid of 1/0/W, PNG or ILC GeoJSON)")
    parser.add_argument("--cell", type=float, default=2.0, metavar="M", help="cell side in metres (default 2)")
    parser.add_argument("--pixel-m", type=float, default=None, help="image floor plans: metres per pixel")
    parser.add_argument("--width-m", type=float, default=None, help="image floor plans: width of the image in metres")
    parser.add_argument("--rssmap", metavar="MAP.npz", default=None, help="RSS map from `clips rssmap` (default: the model map)")
    parser.add_argument("--team", type=int, default=10, metavar="N", help="team size, anchors included (default 10)")
    parser.add_argument("--alpha", type=float, default=10.0, metavar="DB", help="slack α of the RSS matching, dB (default 10)")
    parser.add_argument(
        "--sigma", type=float, default=SIGMA_PAPER_DB, metavar="DB",
        help=f"standard deviation of the RSS error, dB (default √5 = {SIGMA_PAPER_DB:.2f}; the paper's 'variance 5 dB')",
    )
    parser.add_argument("--runs", type=int, default=50, metavar="R", help="Monte-Carlo runs per configuration (default 50)")
    parser.add_argument("--seed", type=int, default=0, metavar="K", help="random seed (default 0)")
    parser.add_argument("--no-rss", action="store_true", help="table sweep: only the w/o RSS column (dead reckoning alone)")
    parser.add_argument("--anchors", type=int, default=0, metavar="A", help="members that know their position (default 0)")
    parser.add_argument(
        "--dr-noise", default=None, metavar="SPEC",
        help="dead-reckoning error per 2 m event, e.g. stride=0.1,heading=10 (σ of relative length, σ of heading in °); default exact",
    )
    parser.add_argument("--distance", type=float, default=80.0, metavar="M", help="distance each member walks (default 80 m)")
    parser.add_argument("--every", type=float, default=10.0, metavar="M", help="report every this many metres (default 10)")
    parser.add_argument("--speed", type=float, default=2.5, metavar="MPS", help="walking speed (default 2.5 m/s)")
    parser.add_argument(
        "--beacon-every", type=float, default=2.0, metavar="M",
        help="a beacon round every this many metres walked (default 2 = every displacement event)",
    )
    parser.add_argument("--initial-scan-only", action="store_true", help="only one beacon round, at the start")
    parser.add_argument("--max-pathloss", type=float, default=None, metavar="DB", help="beacons above this true path loss are not heard")
    parser.add_argument(
        "--elimination", default="hard", choices=("hard", "paper", "bayes"),
        help="candidate elimination: hard (default: tolerant, one RSS miss allowed), paper (plain intersection), bayes (grid filter)",
    )
    parser.add_argument(
        "--engine", default=None, choices=("hard", "paper", "bayes", "bayes-gaussian", "bayes-pairwise"),
        help="engine preset, wins over --elimination: bayes-gaussian / bayes-pairwise = Bayes grid filter with the soft "
             "per-round / pairwise batch RSS likelihood (bayes-pairwise closes the 10-20 m gap of Table III)",
    )
    parser.add_argument("--rss-model-sigma", type=float, default=6.0, metavar="DB",
                        help="σ the soft likelihoods assume, dB (RSS noise plus map error; default 6)")
    parser.add_argument("--converge-hold", type=int, default=1, metavar="K",
                        help="events a member must meet the convergence criterion before it broadcasts its cell (default 1)")
    parser.add_argument("--no-share-locations", action="store_true", help="converged members do not act as mobile anchors")
    parser.add_argument("--cell-capacity", type=int, default=2, metavar="C",
                        help="members one cell may hold in the matching (1 = the paper's distinct points; default 2)")
    parser.add_argument(
        "--no-share-feasible", action="store_true",
        help="no feasible-set sharing (Section VI-A, the paper's future work, on by default); the paper's plain scheme",
    )
    parser.add_argument(
        "--converge-radius", type=float, default=None, metavar="M",
        help="converged (and broadcast as an anchor) when one cluster of at most this spread remains (default: the engine's)",
    )
    parser.add_argument("--sweep", default="table", metavar="LIST", help="table, alpha, team, anchors (comma separated) or all")
    parser.add_argument("--teams", default=None, metavar="LIST", help="team sizes of the alpha/team sweeps, e.g. 1,2,5,10,20,30")
    parser.add_argument("--alphas", default=None, metavar="LIST", help="α values of the alpha sweep, e.g. 2,4,6,8,10")
    parser.add_argument("--anchor-counts", default=None, metavar="LIST",
                        help="anchor counts of the anchors sweep (default 0,1,2,3, those below --team)")
    parser.add_argument("--jobs", type=int, default=None, metavar="J", help="worker processes (default: all cores; 1 = in this process)")
    parser.add_argument("--out", default=None, metavar="DIR", help="write CSVs, PNG plots and run.json here")
    parser.add_argument("--no-plots", action="store_true", help="CSVs only")
    parser.add_argument("--json", action="store_true", help="print the rows as JSON on stdout")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no table")


def _load_floorplan(path: str, cell_m: float, pixel_m: float | None = None, width_m: float | None = None):
    from .. import floorplan as fpmod
    from ..floorplan_files import IMAGE_SUFFIXES

    p = Path(path)
    if not p.exists():
        raise InputNotFoundError("no such floor plan file; give a text grid (1/0/W), a PNG or an ILC GeoJSON", p)
    loader = getattr(fpmod, "load_floorplan", None)
    if loader is not None:
        options = {}
        if p.suffix.lower() in IMAGE_SUFFIXES and (pixel_m is not None or width_m is not None):
            check_number(pixel_m, "--pixel-m", 0.0, 100.0, lo_open=True, unit="m per pixel")
            check_number(width_m, "--width-m", 0.0, 100_000.0, lo_open=True, unit="m")
            options = dict(pixel_m=pixel_m, width_m=width_m)
        return loader(p, cell_m=cell_m, **options)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise FloorplanError("not a text floor plan (1/0/W lines)", p) from None
    return fpmod.parse_text_grid(text, cell_m=cell_m, name=p.stem, path=p)


class _Progress:
    """A one-line progress bar on stderr (only when stderr is a terminal)."""

    def __init__(self, label: str, enabled: bool):
        self.label = label
        self.enabled = enabled and sys.stderr.isatty()
        self.t0 = time.monotonic()

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        width = 30
        fill = int(width * done / max(total, 1))
        el = time.monotonic() - self.t0
        eta = el / done * (total - done) if done else 0.0
        sys.stderr.write(f"\r{self.label:8s} [{'#' * fill}{'.' * (width - fill)}] {done}/{total} runs, {el:5.0f} s, eta {eta:4.0f} s")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _rows_csv(rows) -> str:
    buf = io.StringIO()
    dicts = [r.as_dict() for r in rows]
    if not dicts:
        return ""
    w = csv.DictWriter(buf, fieldnames=list(dicts[0].keys()), lineterminator="\n")
    w.writeheader()
    for d in dicts:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in d.items()})
    return buf.getvalue()


def _parse_sweeps(text: str) -> list[str]:
    from ..simulate import SWEEPS

    kinds = [k.strip().lower() for k in text.split(",") if k.strip()]
    if kinds == ["all"]:
        return list(SWEEPS)
    bad = [k for k in kinds if k not in SWEEPS]
    if bad or not kinds:
        raise ClipsError(f"--sweep {text!r}: unknown sweep {', '.join(bad) or '(empty)'}; choose from {', '.join(SWEEPS)} or all")
    return list(dict.fromkeys(kinds))


def _table(rows_by_sweep) -> str:
    from ..simulate import PAPER, TABLE3_DISTANCES_M

    lines = []
    for kind, groups in rows_by_sweep.items():
        lines.append(f"[{kind}]")
        lines.append(f"{'config':48s} {'dist_m':>6s} {'FCR_%':>7s} {'hit_%':>6s} {'err_m':>7s} {'std_m':>6s}  paper")
        for rows in groups:
            c = rows[0].config
            name = (f"{c.engine} N={c.n_members} a={c.alpha_db:g} σ={c.sigma_db:.2f} anc={c.n_anchors} "
                    f"{'RSS' if c.use_rss else 'noRSS'}")
            for r in rows:
                paper = ""
                if kind == "table" and r.distance_m in TABLE3_DISTANCES_M and c.n_anchors == 0:
                    k = TABLE3_DISTANCES_M.index(r.distance_m)
                    key = "with" if c.use_rss else "without"
                    paper = f"{PAPER[f'table3_{key}_rss_mean_m'][k]:.2f} ± {PAPER[f'table3_{key}_rss_std_m'][k]:.2f}"
                lines.append(
                    f"{name:48s} {r.distance_m:6.0f} {100 * r.fcr:7.2f} {100 * r.hit_ratio:6.1f} "
                    f"{r.error_mean_m:7.2f} {r.error_std_m:6.2f}  {paper}"
                )
    return "\n".join(lines)


# SimConfig field -> the option that sets it, so an error names what the user typed
_FLAGS = {
    "n_members": "--team", "alpha_db": "--alpha", "sigma_db": "--sigma", "n_anchors": "--anchors",
    "max_distance_m": "--distance", "report_every_m": "--every", "speed_mps": "--speed",
    "beacon_every_m": "--beacon-every", "max_pathloss_db": "--max-pathloss", "cell_capacity": "--cell-capacity",
    "converge_radius_m": "--converge-radius",
}


def _in_flag_terms(message: str) -> str:
    """``n_members = 0 must be >= 1`` -> ``--team 0: n_members = 0 must be >= 1``."""
    for field_name, flag in _FLAGS.items():
        if message.startswith(f"{field_name} = "):
            value = message[len(field_name) + 3 :].split(" ", 1)[0]
            return f"{flag} {value}: {message}"
    if message.startswith("anchor counts "):
        return f"--anchor-counts: {message}; give counts below --team"
    return message


def run(args) -> int:
    from .. import __version__
    from ..simulate import PAPER, DrNoise, MapSource, SimConfig, run_sweep, sweep_configs

    kinds = _parse_sweeps(args.sweep)
    try:
        teams = _ints(args.teams, "--teams") if args.teams else None
        alphas = _floats(args.alphas, "--alphas") if args.alphas else None
        anchor_counts = _ints(args.anchor_counts, "--anchor-counts") if args.anchor_counts else None
        if anchor_counts is None and "anchors" in kinds:  # the default 0,1,2,3, as far as the team allows
            anchor_counts = tuple(a for a in (0, 1, 2, 3) if a < args.team) or None
    except argparse.ArgumentTypeError as e:
        raise ClipsError(str(e)) from None
    if args.runs < 1:
        raise ClipsError(f"--runs {args.runs}: must be at least 1")
    check_seed(args.seed)
    check_number(args.cell, "--cell", 0.0, 50.0, lo_open=True, unit="m")
    if args.out is not None:
        check_output_dir(args.out)
    if args.jobs is not None and args.jobs < 1:
        raise ClipsError(f"--jobs {args.jobs}: must be at least 1")
    if args.rssmap is not None and not Path(args.rssmap).exists():
        raise InputNotFoundError("no such RSS map; build one with `clips rssmap FLOORPLAN --out MAP.npz`", args.rssmap)
    fp = _load_floorplan(args.floorplan, args.cell, getattr(args, "pixel_m", None), getattr(args, "width_m", None))
    from ..mobility import find_rooms, walkable_cells

    n_walk = walkable_cells(fp, find_rooms(fp)).size
    if n_walk == 0:
        raise FloorplanError(
            f"nobody can walk on this floor plan at --cell {args.cell:g}: none of its {fp.n_accessible} accessible "
            "cells is connected to a room of two or more cells; give a floor plan with rooms or corridors to walk",
            args.floorplan)
    if args.rssmap is None and not (args.no_rss and set(kinds) <= {"table"}):
        from ..rssmap import map_memory_problem

        why = map_memory_problem(fp.n_accessible)
        if why:
            raise FloorplanError(f"at --cell {args.cell:g}, {why}; give a larger --cell (the map shrinks with the "
                                 "fourth power of the cell size) or a smaller floor plan", args.floorplan)
    if args.rssmap is not None:
        from ..rssmap import RssMap

        from ..rssmap import map_floorplan_mismatch

        loaded = RssMap.load(args.rssmap)
        n_map = loaded.n
        if n_map != fp.n_accessible:
            raise ClipsError(
                f"the RSS map has {n_map} points but the floor plan has {fp.n_accessible} accessible cells; "
                "build the map from this floor plan (clips rssmap)", args.rssmap,
            )
        why = map_floorplan_mismatch(loaded.meta, loaded.cell_rc, fp)
        if why:  # (simulate's own option is --cell)
            raise ClipsError(why, args.rssmap)
    try:
        noise = DrNoise.parse(args.dr_noise)
        from ..simulate import ENGINES

        elimination, rss_likelihood = ENGINES[args.engine] if args.engine else (args.elimination, "binary")
        base = SimConfig(
            rss_likelihood=rss_likelihood,
            rss_model_sigma_db=args.rss_model_sigma,
            converge_hold=args.converge_hold,
            n_members=args.team,
            alpha_db=args.alpha,
            sigma_db=args.sigma,
            use_rss=not args.no_rss,
            n_anchors=args.anchors,
            max_distance_m=args.distance,
            report_every_m=args.every,
            speed_mps=args.speed,
            beacon_every_m=None if args.initial_scan_only else args.beacon_every,
            max_pathloss_db=args.max_pathloss,
            dr_noise=noise,
            elimination=elimination,
            share_locations=not args.no_share_locations,
            share_feasible_sets=not args.no_share_feasible,
            converge_radius_m=args.converge_radius,
            cell_capacity=args.cell_capacity,
        )
        from ..simulate import check_cell_grid

        plan = {}
        for kind in kinds:
            cfgs = sweep_configs(kind, base, teams=teams, alphas=alphas, anchor_counts=anchor_counts)
            if kind == "table" and args.no_rss:
                cfgs = [c for c in cfgs if not c.use_rss]
            for c in cfgs:
                check_cell_grid(c, fp.cell_m)
            plan[kind] = cfgs
    except ValueError as e:
        raise ClipsError(_in_flag_terms(str(e))) from None
    crowded = [c for cfgs in plan.values() for c in cfgs if c.n_members > n_walk * c.cell_capacity]
    if crowded:
        c = max(crowded, key=lambda c: c.n_members)
        raise FloorplanError(
            f"a team of {c.n_members} does not fit on this floor plan at --cell {args.cell:g}: {n_walk} walkable cells "
            f"x --cell-capacity {c.cell_capacity}; give a smaller --team / --teams or a larger floor plan", args.floorplan)

    source = MapSource(fp, None if args.rssmap is None else str(Path(args.rssmap).resolve()))
    results = {}
    for kind, cfgs in plan.items():
        results[kind] = run_sweep(
            source, cfgs, runs=args.runs, seed=args.seed, jobs=args.jobs,
            progress=_Progress(kind, not args.quiet),
        )

    params = {
        "version": __version__,
        "floorplan": str(args.floorplan),
        "n_accessible": fp.n_accessible,
        "rssmap": args.rssmap,
        "runs": args.runs,
        "seed": args.seed,
        "sweeps": kinds,
        "base": base.params(),
        "args": {k: v for k, v in vars(args).items() if not k.startswith("_")},
    }
    if args.out:
        # a sweep or figure of an earlier run this one does not make is removed (atomic_output_dir)
        stale = ("alpha.csv", "team.csv", "anchors.csv", "table.csv", "run.json", "fig1[5-8]_*.png", "table3_*.png")
        with atomic_output_dir(args.out, stale=stale) as tmp:
            for kind, groups in results.items():
                atomic_write_text(tmp / f"{kind}.csv", _rows_csv([r for rows in groups for r in rows]))
            atomic_write_text(tmp / "run.json", json.dumps({**params, "paper": PAPER}, indent=2, default=str) + "\n")
            if not args.no_plots:
                _write_plots(tmp, results)
    if args.json:
        rows = [{"sweep": kind, **r.as_dict()} for kind, groups in results.items() for rows_ in groups for r in rows_]
        print(json.dumps({"params": params, "rows": rows}, default=_json_default))
    elif not args.quiet:
        print(_table(results))
    return 0


def _json_default(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return str(v)


def _write_plots(tmp: Path, results) -> None:
    from ..plots_sim import figure_png, plot_alpha, plot_anchors, plot_fcr_vs_distance, plot_table3

    figs = {}
    if "alpha" in results:
        figs["fig15_fcr_vs_alpha.png"] = plot_alpha(results["alpha"], "fcr")
        figs["fig16_hit_vs_alpha.png"] = plot_alpha(results["alpha"], "hit_ratio")
    if "team" in results:
        figs["fig17_fcr_vs_distance.png"] = plot_fcr_vs_distance(results["team"], "team")
    if "table" in results:
        w = next((g for g in results["table"] if g[0].config.use_rss), None)
        wo = next((g for g in results["table"] if not g[0].config.use_rss), None)
        figs["table3_error_vs_distance.png"] = plot_table3(w, wo)
    if "anchors" in results:
        figs["fig18_fcr_vs_anchors.png"] = plot_anchors(results["anchors"])
        figs["fig18_fcr_vs_distance.png"] = plot_fcr_vs_distance(results["anchors"], "anchors")
    for name, fig in figs.items():
        atomic_write_bytes(tmp / name, figure_png(fig))
