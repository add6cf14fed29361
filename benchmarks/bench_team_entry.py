"""A team that enters together: synthetic teams whose walks all start within a few metres of one entry cell.

    python benchmarks/bench_team_entry.py                    # the full design (~15-20 min on 2 cores)
    python benchmarks/bench_team_entry.py --quick            # a subset (~3 min)
    python benchmarks/bench_team_entry.py --floors building48 --sizes 5 --seeds 1,2,3,4,5,6,7
    python benchmarks/bench_team_entry.py --quick --members  # + the per-member table
    python benchmarks/bench_team_entry.py --quick --joint-options '{"bp_edge_weight": 0.3}'   # experiments

First responders enter a building by one door: at the start every member hears every other at
40-70 dB, and the beacons say little more than "together" until the team spreads out.  The worst
known failure of the joint engine was such a team (an eighteenth-session audit: teams of five on
building48 starting within 4 m, the joint engine fixed 13 of 35 member runs 25-60 m off); this
makes the case reproducible.

Every scenario is made by :func:`clips_fusion.demo_scenario.build_demo_scenario` with
``DemoConfig.entry_together_m`` (every route starts within that walk of one random entry cell,
then its own room-to-room search) in a temporary folder; nothing from ../shared.  Phones are
benchmarks/bench_locate_synth.py's *realistic* ones (placements hand / pocket / bag / swinging, a
compass offset ±U(0, 30°) per member, a stride profile ±U(0, 5 %) off; ``--ideal``: in the hand,
no offset, exact profile), beacons N(0, σ² = 5²) lost below −95 dBm, walks 100-200 m at 0.9-1.6
m/s drawn per case.  Floors: the bundled building48 and corridors48 and bench_locate_synth's
generated ``lwing`` (look-alike office wing) and ``hall`` (open-plan hall with pillars).

Both engines run in the same process on the same scenario, dead reckoning and beacons:
``clips`` (the paper's) and ``joint`` (``clips locate --engine clips`` / ``--engine joint``; the
``--engine auto`` rule for such teams, :data:`clips_fusion.locate.TOGETHER_MIN_MEMBERS`, is not in
play).  Per engine, of the member runs: converged (for good), converged within 50 m walked, median
error <= 3 m after converging, both (the goal), and wrong fixes (converged, median error after
> 3 m); with the joint engine also members whose smoothed track is more than 20 % off the
accessible cells (:func:`clips_fusion.locate.smoothed_off_the_plan`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one BLAS thread per worker

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_locate_synth import REALISTIC_PLACEMENTS, floor_path, run_jobs, write_generated_floors  # noqa: E402

GOAL_ERROR_M = 3.0
GOAL_DISTANCE_M = 50.0
FLOORS = ("building48", "corridors48", "lwing", "hall")
ENGINES = ("clips", "joint")
OFF_PLAN_SHARE = 0.2


@dataclass(frozen=True)
class Case:
    floor: str
    n_members: int
    seed: int
    radius_m: float
    ideal: bool = False

    @property
    def label(self) -> str:
        return f"{self.floor} n={self.n_members} r={self.radius_m:g} s{self.seed}" + (" ideal" if self.ideal else "")


def case_config(case: Case, generated: dict):
    """The DemoConfig of a case: walk length, speeds and phone trouble drawn from its own seed."""
    from clips_fusion.demo_scenario import DemoConfig

    rng = np.random.default_rng([case.seed, case.n_members, 77, FLOORS.index(case.floor)])
    walk_m = float(rng.uniform(100.0, 200.0))
    lo = float(rng.uniform(0.9, 1.3))
    offsets = tuple(float(v) for v in rng.uniform(0, 30, case.n_members) * rng.choice((-1.0, 1.0), case.n_members))
    strides = tuple(float(v) for v in rng.uniform(-0.05, 0.05, case.n_members))
    return DemoConfig(n_members=case.n_members, seed=3000 + case.seed, floorplan=floor_path(case.floor, generated),
                      walk_m=walk_m, speed_mps=(lo, min(1.6, lo + 0.3)), sigma_db=5.0, entry_together_m=case.radius_m,
                      placements=("hand",) if case.ideal else REALISTIC_PLACEMENTS,
                      heading_offsets_deg=None if case.ideal else offsets,
                      stride_errors_frac=(0.0,) if case.ideal else strides)


JOINT_OPTIONS: dict = {}


@dataclass(frozen=True)
class Row:
    case: Case
    engine: str
    member: str
    conv_m: float | None
    med_err_m: float | None
    final_err_m: float | None
    smooth_err_m: float | None
    off_plan: float | None


def run_case(args):
    case, generated, tmp, engines = args
    warnings.simplefilter("ignore")
    from clips_fusion.demo_scenario import build_demo_scenario
    from clips_fusion.locate import LocateSettings, member_dead_reckoning, run_locate, smoothed_off_the_plan, team_started_together
    from clips_fusion.rssmap import cached_rssmap
    from clips_fusion.scenario import group_rounds, load_scenario

    t0 = time.perf_counter()
    cfg = case_config(case, generated)
    folder = Path(tmp) / case.label.replace(" ", "_").replace("=", "")
    build_demo_scenario(folder, cfg)
    sc = load_scenario(folder)
    rssmap = cached_rssmap(sc.floorplan)
    disp, paths = member_dead_reckoning(sc, map_entry=True)
    names = sc.spec.member_names
    rounds = group_rounds(sc.beacons, sc.spec.tx_power_dbm, sc.spec.round_s)
    first = [sc.truth.track(m)[1][0] for m in names]
    spread = max(float(np.hypot(*(a - b))) for a in first for b in first)
    facts = {"walk_m": cfg.walk_m, "together": team_started_together(rounds, names), "spread_m": spread,
             "cells": sc.floorplan.n_accessible}
    rows = []
    for eng in engines:
        opts = dict(JOINT_OPTIONS) if eng == "joint" else {}
        res = run_locate(sc, LocateSettings(n_snapshots=2, engine=eng, engine_options=opts), displacements=disp,
                         paths=paths, rssmap=rssmap)
        off = smoothed_off_the_plan(res.smoothed, sc.floorplan) if res.smoothed else {}
        for m in names:
            s = res.summaries[m]
            rows.append(Row(case, eng, m, s.distance_to_converge_m, s.median_error_after_convergence_m, s.final_error_m,
                            s.median_smoothed_error_m, off.get(m)))
    facts["seconds"] = time.perf_counter() - t0
    return rows, facts


def _goal(r: Row) -> bool:
    return r.conv_m is not None and r.conv_m <= GOAL_DISTANCE_M and r.med_err_m is not None and r.med_err_m <= GOAL_ERROR_M


def _wrong(r: Row) -> bool:
    return r.conv_m is not None and r.med_err_m is not None and r.med_err_m > GOAL_ERROR_M


def cell(rs: list[Row]) -> str:
    """converged / <= 50 m / med err <= 3 m / both / wrong, of n."""
    conv = sum(r.conv_m is not None for r in rs)
    fast = sum(r.conv_m is not None and r.conv_m <= GOAL_DISTANCE_M for r in rs)
    good = sum(r.conv_m is not None and r.med_err_m is not None and r.med_err_m <= GOAL_ERROR_M for r in rs)
    return f"{conv:>2}/{fast:>2}/{good:>2}/{sum(_goal(r) for r in rs):>2}/{sum(_wrong(r) for r in rs):>2} of {len(rs):<3}"


def fmt(v, nd=1):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{nd}f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="a subset: building48, corridors48, lwing; teams of 5; seeds 1, 2")
    ap.add_argument("--seeds", default=None, help="comma-separated seeds (default 1,2,3; --quick 1,2)")
    ap.add_argument("--floors", default=None, help=f"comma-separated subset of {','.join(FLOORS)}")
    ap.add_argument("--sizes", default=None, help="comma-separated team sizes (default 4,5,6; --quick 5)")
    ap.add_argument("--radius-m", type=float, default=4.0, help="every walk starts within this walk of the entry cell (4 m)")
    ap.add_argument("--ideal", action="store_true", help="ideal phones (hand, no compass offset, exact profile)")
    ap.add_argument("--engines", default=",".join(ENGINES), help="comma-separated subset of clips,joint")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--members", action="store_true", help="also the per-member table")
    ap.add_argument("--joint-options", default="{}", help="JSON: JointParams keywords of the joint engine (experiments)")
    args = ap.parse_args(argv)
    JOINT_OPTIONS.update(json.loads(args.joint_options))
    seeds = [int(s) for s in args.seeds.split(",")] if args.seeds else ([1, 2] if args.quick else [1, 2, 3])
    sizes = [int(s) for s in args.sizes.split(",")] if args.sizes else ([5] if args.quick else [4, 5, 6])
    floors = ([f.strip() for f in args.floors.split(",") if f.strip()] if args.floors
              else (["building48", "corridors48", "lwing"] if args.quick else list(FLOORS)))
    bad = [f for f in floors if f not in FLOORS]
    if bad:
        ap.error(f"unknown floors {bad}; choose from {', '.join(FLOORS)}")
    engines = tuple(e.strip() for e in args.engines.split(",") if e.strip())
    if not engines or any(e not in ENGINES for e in engines):
        ap.error(f"--engines: choose from {', '.join(ENGINES)}")
    if any(not 2 <= n <= 16 for n in sizes):
        ap.error("--sizes: teams of 2-16")
    warnings.simplefilter("ignore")
    t_start = time.perf_counter()
    cases = [Case(f, n, s, args.radius_m, args.ideal) for s in seeds for f in floors for n in sizes]
    print(f"{len(cases)} teams entering together (within {args.radius_m:g} m) on {', '.join(floors)}; sizes {sizes}; "
          f"seeds {seeds}; engines {', '.join(engines)}" + (f"; joint options {JOINT_OPTIONS}" if JOINT_OPTIONS else ""), flush=True)
    with tempfile.TemporaryDirectory(prefix="clips-bench-entry-") as tmp:
        generated = write_generated_floors(Path(tmp))
        jobs = [(c, generated, tmp, engines) for c in cases]
        out = run_jobs(run_case, jobs, args.jobs, lambda k: cases[k].label, lambda res: res[1]['seconds'])
    rows = [r for k in range(len(cases)) for r in out[k][0]]
    facts = {cases[k]: out[k][1] for k in range(len(cases))}
    print("\ncell: converged / converged <= 50 m / median error <= 3 m after / both (the goal) / wrong fixes "
          "(converged, median error after > 3 m), of the member runs")
    print("spread: largest distance between two members' first truth points; together: "
          "clips_fusion.locate.team_started_together (the --engine auto rule's test)")
    head = f"{'team':<34} {'walk':>5} {'spread':>6} {'tog':>3} | " + " | ".join(f"{e:^22}" for e in engines)
    print(head)
    print("-" * len(head))
    for c in cases:
        f = facts[c]
        cells = [cell([r for r in rows if r.case == c and r.engine == e]) for e in engines]
        print(f"{c.label:<34} {f['walk_m']:>5.0f} {f['spread_m']:>6.1f} {'yes' if f['together'] else 'no':>3} | "
              + " | ".join(f"{x:>22}" for x in cells))
    groups = {f"{f}": [c for c in cases if c.floor == f] for f in floors}
    groups.update({f"team of {n}": [c for c in cases if c.n_members == n] for n in sizes})
    groups["all"] = cases
    print("\n== totals per engine: converged / <= 50 m / med err <= 3 m / both / wrong, of the member runs; "
          "joint: smoothed median error <= 3 m, and smoothed tracks > 20 % off the plan")
    head = f"{'teams':<16} | " + " | ".join(f"{e:^22}" for e in engines) + (" | smoothed ok / off plan" if "joint" in engines else "")
    print(head)
    print("-" * len(head))
    for label, cs in groups.items():
        sel = set(cs)
        cells = [cell([r for r in rows if r.case in sel and r.engine == e]) for e in engines]
        extra = ""
        if "joint" in engines:
            js = [r for r in rows if r.case in sel and r.engine == "joint"]
            ok = sum(r.smooth_err_m is not None and r.smooth_err_m <= GOAL_ERROR_M for r in js)
            off = sum(r.off_plan is not None and r.off_plan > OFF_PLAN_SHARE for r in js)
            extra = f" | {ok:>3} / {off:>3} of {len(js)}"
        print(f"{label:<16} | " + " | ".join(f"{x:>22}" for x in cells) + extra)
    if args.members:
        print("\n== per member: converged after (m) / median error after (m) / final error (m); joint: smoothed error, off-plan share")
        for c in cases:
            for m in dict.fromkeys(r.member for r in rows if r.case == c):
                by = {r.engine: r for r in rows if r.case == c and r.member == m}
                cells = [f"{fmt(by[e].conv_m, 0):>5}/{fmt(by[e].med_err_m):>5}/{fmt(by[e].final_err_m):>5}" for e in engines]
                j = by.get("joint")
                tail = f" | {fmt(j.smooth_err_m)} m, {fmt(j.off_plan, 2)}" if j is not None else ""
                print(f"{c.label:<34} {m:<6} | " + " | ".join(cells) + tail)
    print(f"\ngoal: converged within {GOAL_DISTANCE_M:g} m walked and within {GOAL_ERROR_M:g} m (median) after; "
          f"total {time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
