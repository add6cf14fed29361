"""Benchmark: the paper's simulation results (Section V-C) beside ours, and the Monte-Carlo speed.

    python benchmarks/bench_simulate.py                 # building48, 50 runs (a few minutes on 2 cores)
    python benchmarks/bench_simulate.py --runs 10 --floorplan recordings/floorplans/building100.txt

Prints
  * Table III: positioning error mean / std against distance, with RSS and without RSS, beside the
    paper's numbers.  With RSS: location sharing only (the paper's scheme), then with feasible-set
    sharing (our default, the paper's future work), at σ = √5 dB (the paper's "variance 5 dB"),
    σ = 5 dB, and σ = 5 dB with α = 15 dB (3σ);
  * Fig. 18: FCR against the number of mobile anchors at 0, 10 and 20 m, beside 51 % / 13 % / 2.3 %
    (also divided by all grid cells, as the paper's testbed FCR is);
  * Fig. 17: FCR against distance per team size;
  * hit ratio of the initial scan against α for one peer and eight peers, beside the testbed's
    "100 % at α ≥ 9 dB for one peer, α ≥ 15 dB for 8 peers" (Fig. 9);
  * speed: runs per second with one process (the baseline, same run) and with --jobs processes.

The paper's ray-traced UCLA maps are not public; we use the bundled generated building and the
ITU-R P.1238 multi-wall model map, so the absolute numbers depend on that building (see the report).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clips_fusion.floorplan import parse_text_grid  # noqa: E402
from clips_fusion.simulate import (  # noqa: E402
    PAPER,
    SIGMA_PAPER_DB,
    TABLE3_DISTANCES_M,
    MapSource,
    SimConfig,
    resolve_map,
    run_sweep,
    sweep_configs,
)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--floorplan", default=str(ROOT / "recordings" / "floorplans" / "building48.txt"))
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--team", type=int, default=5, help="team size of Table III (default 5)")
    ap.add_argument("--anchor-team", type=int, default=3, help="team size of the Fig. 18 sweep (default 3)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sections", default="table,fig18,fig17,hit,speed", help="what to run (comma separated)")
    args = ap.parse_args()
    sections = set(args.sections.split(","))

    path = Path(args.floorplan)
    fp = parse_text_grid(path.read_text(), name=path.stem)
    src = MapSource(fp)
    t0 = time.perf_counter()
    resolve_map(src)
    t_map = time.perf_counter() - t0
    print(f"floor plan {path.name}: {fp.shape[0]}x{fp.shape[1]} cells, {fp.n_accessible} accessible; "
          f"model RSS map built in {t_map:.1f} s; {args.runs} runs per configuration, seed {args.seed}")

    def sweep(cfgs, jobs=args.jobs):
        return run_sweep(src, cfgs, runs=args.runs, seed=args.seed, jobs=jobs)

    # ---------------------------------------------------------------- Table III
    base = SimConfig(n_members=args.team, max_distance_m=80.0, report_every_m=10.0)  # feasible-set sharing on
    if "table" in sections:
        table3(args, base, sweep)
    if "fig18" in sections:
        fig18(args, base, sweep)
    if "fig17" in sections:
        fig17(base, sweep)
    if "hit" in sections:
        hit_vs_alpha(base, sweep)
    if "speed" in sections:
        speed(args, base, src)
    return 0


def table3(args, base, sweep):
    t0 = time.perf_counter()
    w_fs, wo = sweep(sweep_configs("table", base))
    t_table = time.perf_counter() - t0
    fs = base
    w_sqrt5, w_5, w_5a15 = sweep([replace(base, share_feasible_sets=False), replace(fs, sigma_db=5.0), replace(fs, sigma_db=5.0, alpha_db=15.0)])
    print(f"\nTable III (team {args.team}, α = {base.alpha_db:g} dB, a beacon round every 2 m, location sharing): "
          "positioning error mean ± std, m [hit ratio %]")
    cols = (("ours σ=√5 loc. only", w_sqrt5), ("+feasible sh.", w_fs), ("σ=5 +fs", w_5), ("σ=5 α=15 +fs", w_5a15))
    print(f"{'dist_m':>6} | {'paper w/ RSS':>13} | " + " | ".join(f"{c:>19}" for c, _ in cols)
          + f" | {'paper w/o RSS':>13} | {'ours w/o RSS':>13}")
    worse = []
    for k, d in enumerate(TABLE3_DISTANCES_M):
        pw, ps = PAPER["table3_with_rss_mean_m"][k], PAPER["table3_with_rss_std_m"][k]
        qw, qs = PAPER["table3_without_rss_mean_m"][k], PAPER["table3_without_rss_std_m"][k]
        cells = []
        for _, rows in cols:
            r = next(r for r in rows if r.distance_m == d)
            cells.append(f"{r.error_mean_m:6.2f} ± {r.error_std_m:5.2f} [{100 * r.hit_ratio:3.0f}]")
        r_best = min((next(r for r in rows if r.distance_m == d) for _, rows in cols[:2]), key=lambda r: r.error_mean_m)
        r3 = next(r for r in wo if r.distance_m == d)
        print(f"{d:6d} | {pw:6.2f} ± {ps:4.2f} | " + " | ".join(cells) + f" | {qw:6.2f} ± {qs:4.2f} | {r3.error_mean_m:6.2f} ± {r3.error_std_m:5.2f}")
        if r_best.error_mean_m > pw:
            worse.append(f"w/ RSS at {d} m: {r_best.error_mean_m:.2f} > {pw:.2f}")
        if r3.error_mean_m > qw:
            worse.append(f"w/o RSS at {d} m: {r3.error_mean_m:.2f} > {qw:.2f}")
    print("at least as good as the paper at every distance (σ = √5)" if not worse else "worse than the paper (σ = √5, best of the two sharing settings): " + "; ".join(worse))
    know_nothing = next(r for r in wo if r.distance_m == 0).error_mean_m
    print(f"error of knowing nothing (every accessible cell a candidate, 0 m): {know_nothing:.2f} m on this floor plan")
    print(f"Table III sweep ({2 * args.runs} runs) took {t_table:.1f} s")


def fig18(args, base, sweep):
    # ---------------------------------------------------------------- Fig. 18
    counts = tuple(range(min(3, args.anchor_team)))
    anc = sweep(sweep_configs("anchors", replace(base, n_members=args.anchor_team, max_distance_m=20.0), anchor_counts=counts))
    print(f"\nFig. 18 (team {args.anchor_team}): FCR against mobile anchors; 'grid' divides by all 48x48-style grid cells as the paper does")
    print(f"{'anchors':>7} | {'paper':>6} | " + " | ".join(f"{'FCR@' + str(int(r.distance_m)) + 'm':>10} {'grid':>6}" for r in anc[0]) + " | hit")
    for rows, a in zip(anc, counts):
        p = PAPER["fig18_fcr"][a] if a < len(PAPER["fig18_fcr"]) else math.nan
        print(f"{a:7d} | {100 * p:5.1f}% | " + " | ".join(f"{100 * r.fcr:9.2f}% {100 * r.fcr_grid:5.2f}%" for r in rows)
              + f" | {100 * min(r.hit_ratio for r in rows):5.1f} %")



def fig17(base, sweep):
    teams = (1, 2, 5, 10, 15)
    t17 = sweep(sweep_configs("team", replace(base, max_distance_m=40.0), teams=teams))
    print("\nFig. 17: FCR (%) against distance travelled, per team size")
    print(f"{'team':>5} | " + " ".join(f"{int(r.distance_m):>6}m" for r in t17[0]))
    for n, rows in zip(teams, t17):
        print(f"{n:5d} | " + " ".join(f"{100 * r.fcr:7.2f}" for r in rows))



def hit_vs_alpha(base, sweep):
    alphas = (2.0, 4.0, 6.0, 8.0, 9.0, 10.0, 12.0, 15.0)
    print("\nHit ratio of the initial scan against α (testbed, Fig. 9: 100 % at α ≥ 9 dB for 1 peer, ≥ 15 dB for 8 peers)")
    for sigma in (SIGMA_PAPER_DB, 5.0):
        groups = sweep(sweep_configs("alpha", replace(base, sigma_db=sigma), teams=(2, 9), alphas=alphas))
        for n in (2, 9):
            line = [f"{100 * g[0].hit_ratio:5.1f}" for g in groups if g[0].config.n_members == n]
            fcrs = [f"{100 * g[0].fcr:5.1f}" for g in groups if g[0].config.n_members == n]
            print(f"  σ={sigma:4.2f} {n - 1} peer{'s' if n > 2 else ' '}: α " + " ".join(f"{a:5g}" for a in alphas))
            print(f"  {'':17s}hit % " + " ".join(line))
            print(f"  {'':17s}FCR % " + " ".join(fcrs))



def speed(args, base, src):
    n_speed = min(args.runs, 10)
    cfg = [replace(base, use_rss=True)]
    t0 = time.perf_counter()
    run_sweep(src, cfg, runs=n_speed, seed=args.seed + 1, jobs=1)
    t_serial = time.perf_counter() - t0
    t0 = time.perf_counter()
    run_sweep(src, cfg, runs=n_speed, seed=args.seed + 1, jobs=args.jobs)
    t_par = time.perf_counter() - t0
    print(f"\nspeed: {n_speed} runs of {args.team} members x 80 m with RSS (a beacon round every 2 m): "
          f"1 process (baseline) {t_serial:.1f} s = {n_speed / t_serial:.2f} runs/s; "
          f"{args.jobs} processes {t_par:.1f} s = {n_speed / t_par:.2f} runs/s (x{t_serial / t_par:.2f})")


if __name__ == "__main__":
    sys.exit(main())
