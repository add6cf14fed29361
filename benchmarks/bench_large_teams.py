"""Large teams (the paper simulates teams of 1-15): the joint engine against the paper's, up to and beyond `--engine auto`'s 12.

    python benchmarks/bench_large_teams.py                          # building48 and building100, 8 / 12 / 16, seeds 1-2
    python benchmarks/bench_large_teams.py --floors building48 --sizes 16 --seeds 1
    python benchmarks/bench_large_teams.py --variants "CLIPS;joint ρ·d≤3" --jobs 2 [--joint-option KEY=VALUE ...]

Each scenario is made by :func:`clips_fusion.demo_scenario.build_demo_scenario` in a temporary
folder (nothing from ../shared): a team of n on a bundled floor plan, 150 m room-to-room walks at
1.0-1.3 m/s, *realistic* phones (placements cycling hand / pocket / bag / swinging, a constant
compass offset of ±U(0, 30°) per member, a stride profile ±U(0, 5 %) off), beacons from the
path-loss model + N(0, 5 dB) lost below -95 dBm; the draws depend on (seed, n) only.

Each variant is one ``clips locate SCENARIO --out DIR --json --no-figures`` in a fresh process
(its wall time and its own peak memory, ``ru_maxrss``, are the table's last columns):

* ``CLIPS``: ``--engine clips``, the paper's engine (what ``--engine auto`` runs beyond 12);
* ``joint``: ``--engine joint`` with its defaults (fractional BP, ρ = 0.6; every team here has
  at least seven members, so its start units are refined coarse to fine, ``coarse_refine``);
* ``joint, coarse units``: the same with ``coarse_refine=false``, the thirteenth session's engine;
* ``joint ρ·d≤3``: the defaults with ``bp_max_weighted_degree=3`` (ρ = min(0.6, 3 / d), d the
  members a member exchanged beacons with; an option of ``JointParams``).

Per variant: members converged / converged within 50 m and within 3 m (median) after (the issue's
two goals, "both") / wrong fixes (converged, median error after converging > 3 m), summed over the
seeds, and per run the wall time and peak memory.  Slow: a team of 16 on building100 takes ~25 min
and ~3.5 GB with the joint engine's coarse units (two jobs at a time on this 2-core machine); the
whole default design ~3.5 h (``--variants`` and ``--floors`` pick a part).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

PLACEMENTS = ("hand", "pocket", "bag", "swinging")
VARIANTS = {
    "CLIPS": ["--engine", "clips"],
    "joint": ["--engine", "joint"],
    "joint, coarse units": ["--engine", "joint", "--joint-option", "coarse_refine=false"],
    "joint ρ·d≤3": ["--engine", "joint", "--joint-option", "bp_max_weighted_degree=3"],
}


def team_config(n_members: int, floor: str, seed: int):
    """The DemoConfig of a team of ``n_members`` on ``floor`` (a bundled plan's name); draws from (seed, n)."""
    from clips_fusion.demo_scenario import DemoConfig

    rng = np.random.default_rng([seed, n_members])
    offsets = tuple(float(v) for v in rng.uniform(0, 30, n_members) * rng.choice((-1.0, 1.0), n_members))
    strides = tuple(float(v) for v in rng.uniform(-0.05, 0.05, n_members))
    return DemoConfig(n_members=n_members, seed=1000 + seed, floorplan=f"{floor}.txt", walk_m=150.0,
                      speed_mps=(1.0, 1.3), sigma_db=5.0, placements=PLACEMENTS,
                      heading_offsets_deg=offsets, stride_errors_frac=strides)


def goals(summary: dict) -> tuple[int, int, int, int]:
    """(converged, both goals, wrong fixes, members) of a ``clips locate --json`` summary."""
    conv = both = wrong = 0
    for m in summary["members"]:
        c, med = m.get("distance_to_converge_m"), m.get("median_error_after_convergence_m")
        conv += c is not None
        both += c is not None and c <= 50.0 and med is not None and med <= 3.0
        wrong += c is not None and med is not None and med > 3.0
    return conv, both, wrong, len(summary["members"])


def run_one(job) -> dict:
    """One ``clips locate`` in this (fresh) worker process; its wall time and peak memory."""
    folder, variant, out, extra = job
    from clips_fusion.cli import main

    t0 = time.perf_counter()
    with open(os.devnull, "w") as sink:
        stdout, sys.stdout = sys.stdout, sink
        try:
            main(["locate", str(folder), "--out", str(out), "--json", "--no-figures", "--quiet", *VARIANTS[variant], *extra])
        finally:
            sys.stdout = stdout
    summary = json.loads((Path(out) / "summary.json").read_text())
    return {"goals": goals(summary), "seconds": time.perf_counter() - t0,
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--floors", default="building48,building100", help="bundled floor plans (default building48,building100)")
    ap.add_argument("--sizes", default="8,12,16", help="team sizes, 2-16 (default 8,12,16)")
    ap.add_argument("--seeds", default="1,2", help="comma-separated seeds (default 1,2)")
    ap.add_argument("--variants", default=";".join(VARIANTS),
                    help=f"semicolon-separated subset of: {'; '.join(VARIANTS)} (default: all)")
    ap.add_argument("--joint-option", action="append", default=[], metavar="KEY=VALUE",
                    help="passed to every joint variant's clips locate (repeatable; experiments)")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="worker processes (default 2)")
    args = ap.parse_args(argv)
    floors = [f.strip() for f in args.floors.split(",") if f.strip()]
    sizes = [int(s) for s in args.sizes.split(",")]
    seeds = [int(s) for s in args.seeds.split(",")]
    variants = [v.strip() for v in args.variants.split(";") if v.strip()]
    bad = [v for v in variants if v not in VARIANTS]
    if bad:
        ap.error(f"unknown variants {bad}; choose from (separated by ';'): {'; '.join(VARIANTS)}")
    extra = [a for kv in args.joint_option for a in ("--joint-option", kv)]
    from clips_fusion.demo_scenario import FLOORPLANS, build_demo_scenario

    missing = [f for f in floors if not (FLOORPLANS / f"{f}.txt").exists()]
    if missing:
        ap.error(f"unknown floors {missing}; bundled: {', '.join(p.stem for p in sorted(FLOORPLANS.glob('*.txt')))}")
    import multiprocessing as mp

    with tempfile.TemporaryDirectory(prefix="clips-bench-large-") as tmp:
        jobs, keys = [], []
        for f in floors:
            for n in sizes:
                for s in seeds:
                    folder = Path(tmp) / f"{f}_{n}_s{s}"
                    build_demo_scenario(folder, team_config(n, f, s))
                    for i, v in enumerate(variants):
                        jobs.append((folder, v, Path(tmp) / f"out_{f}_{n}_s{s}_{i}", extra if "joint" in v else []))
                        keys.append((f, n, s, v))
        print(f"{len(jobs)} runs: floors {floors}, team sizes {sizes}, seeds {seeds}; {args.jobs} job(s)", flush=True)
        order = sorted(range(len(jobs)), key=lambda k: -keys[k][1])  # the largest teams first
        res = {}
        with mp.get_context("fork").Pool(args.jobs, maxtasksperchild=1) as pool:
            for k, r in zip(order, pool.imap(run_one, [jobs[k] for k in order])):
                res[keys[k]] = r
                print(f"  {keys[k][0]}, team of {keys[k][1]}, seed {keys[k][2]}, {keys[k][3]}: "
                      "converged %d / both %d / wrong %d of %d" % r["goals"]
                      + f"; {r['seconds']:.0f} s, {r['peak_mb']:.0f} MB", file=sys.stderr, flush=True)
    print("\nconverged / both goals (<= 50 m, <= 3 m after) / wrong fixes, summed over the seeds; per run: s, peak MB")
    head = f"{'floor':<12} {'team':>4} | " + " | ".join(f"{v:^34}" for v in variants)
    print(head)
    print("-" * len(head))
    for f in floors:
        for n in sizes:
            cells = []
            for v in variants:
                rs = [res[(f, n, s, v)] for s in seeds]
                tot = np.sum([r["goals"] for r in rs], axis=0)
                cost = ", ".join(f"{r['seconds']:.0f} s {r['peak_mb']:.0f} MB" for r in rs)
                cells.append(f"{tot[0]} / {tot[1]} / {tot[2]} of {tot[3]}; {cost}")
            print(f"{f:<12} {n:>4} | " + " | ".join(f"{c:>34}" for c in cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
