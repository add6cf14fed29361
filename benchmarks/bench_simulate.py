"""Benchmark: the paper's simulation results (Section V-C) beside ours, and the Monte-Carlo speed.

    python benchmarks/bench_simulate.py                 # building48, 50 runs (about 20 minutes on 2 cores)
    python benchmarks/bench_simulate.py --runs 10 --floorplan recordings/floorplans/corridors48.txt
    python benchmarks/bench_simulate.py --sections table --engines hard,bayes,bayes-gaussian,bayes-pairwise

Prints Markdown tables (paste them into the README as they are):
  * Table III: positioning error mean ± std [hit ratio] against distance, beside the paper's,
    for each engine of --engines (default: hard = the tolerant hard sets with Algorithm 1's binary
    feasible sets; bayes-pairwise = the Bayes grid filter with the soft pairwise RSS likelihood,
    as `clips locate` uses), at σ = √5 dB (the paper's "variance 5 dB") and σ = 5 dB, with and
    without RSS, and the paper's plain scheme (paper elimination, cell capacity 1, location sharing
    only, initial scan only).  The error of a weighted belief is the belief-weighted mean distance
    from the candidates to the truth (the paper's plain mean for equally weighted cells);
  * the 10-20 m gap: error at 10 and 20 m against team size (5, 10, 15) for both engines (the
    paper does not give Table III's team size; larger teams start with smaller feasible sets);
  * Fig. 18: FCR against the number of mobile anchors at 0, 10 and 20 m, beside 51 % / 13 % / 2.3 %
    (also divided by all grid cells, as the paper's testbed FCR is);
  * Fig. 17: FCR against distance per team size;
  * hit ratio of Algorithm 1's initial scan against α for one peer and eight peers and the
    smallest α reaching 99 %, beside the testbed's "100 % at α ≥ 9 dB for one peer, α ≥ 15 dB for
    8 peers" (Fig. 9);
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
    ENGINES,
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
    ap.add_argument("--engines", default="hard,bayes-pairwise", help="engines of Table III (comma separated, see --engine)")
    ap.add_argument("--fig-engine", default="bayes-pairwise", help="engine of Figs. 17/18, the hit ratio and the speed test")
    ap.add_argument("--gap-teams", default="5,10,15", help="team sizes of the 10-20 m gap section")
    ap.add_argument("--gap-runs", type=int, default=20, help="runs per configuration of the gap section (default 20)")
    ap.add_argument("--sections", default="table,gap,fig18,fig17,hit,speed", help="what to run (comma separated)")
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
    base = SimConfig.with_engine(args.fig_engine, n_members=args.team, max_distance_m=80.0, report_every_m=10.0)
    if "gap" in sections:
        gap(args, base, sweep)
    if "fig18" in sections:
        fig18(args, base, sweep)
    if "fig17" in sections:
        fig17(base, sweep)
    if "hit" in sections:
        hit_vs_alpha(base, sweep)
    if "speed" in sections:
        speed(args, base, src)
    return 0


def _row(rows, d):
    return next(r for r in rows if r.distance_m == d)


def table3(args, base, sweep):
    """Table III, paper beside ours, as a Markdown table the README can take as it is."""
    engines = [e.strip() for e in args.engines.split(",") if e.strip()]
    cfgs, labels = [], []
    for sigma in (SIGMA_PAPER_DB, 5.0):
        for e in engines:
            el, lik = ENGINES[e]
            cfgs.append(replace(base, sigma_db=sigma, elimination=el, rss_likelihood=lik, use_rss=True))
            labels.append(f"{e} σ={'√5' if sigma == SIGMA_PAPER_DB else '5'}")
    for e in engines:
        el, lik = ENGINES[e]
        cfgs.append(replace(base, elimination=el, rss_likelihood=lik, use_rss=False, n_anchors=0))
        labels.append(f"{e} w/o RSS")
    plain = replace(base, elimination="paper", cell_capacity=1, share_feasible_sets=False, beacon_every_m=None)
    cfgs.append(plain)
    labels.append("paper's plain scheme σ=√5")
    t0 = time.perf_counter()
    res = sweep(cfgs)
    t_table = time.perf_counter() - t0
    print(f"\n### Table III: positioning error, m (mean ± std over {args.runs} runs × {args.team - base.n_anchors} members; "
          f"team {args.team}, α = {base.alpha_db:g} dB, a beacon round every 2 m, location + feasible-set sharing, "
          f"cell capacity {base.cell_capacity}; [hit ratio %])\n")
    print("Error = mean distance from the candidate cells to the truth, each cell weighted by the engine's belief "
          "(the hard engines' cells weigh the same: the paper's plain mean over the feasible cells).\n")
    head = ["dist m", "paper w/ RSS"] + labels[: 2 * len(engines)] + ["paper w/o RSS"] + labels[2 * len(engines):]
    print("| " + " | ".join(head) + " |")
    print("|" + "|".join("---:" for _ in head) + "|")
    worse = {lab: [] for lab in labels}
    for k, d in enumerate(TABLE3_DISTANCES_M):
        pw, ps = PAPER["table3_with_rss_mean_m"][k], PAPER["table3_with_rss_std_m"][k]
        qw, qs = PAPER["table3_without_rss_mean_m"][k], PAPER["table3_without_rss_std_m"][k]
        cells = [f"{d}", f"{pw:.2f} ± {ps:.2f}"]
        for i, (lab, rows) in enumerate(zip(labels, res)):
            if i == 2 * len(engines):
                cells.append(f"{qw:.2f} ± {qs:.2f}")
            r = _row(rows, d)
            cells.append(f"{r.error_mean_m:.2f} ± {r.error_std_m:.2f} [{100 * r.hit_ratio:.0f}]")
            ref = pw if rows[0].config.use_rss else qw
            if r.error_mean_m > ref:
                worse[lab].append(d)
        print("| " + " | ".join(cells) + " |")
    print()
    for lab in labels:
        w = worse[lab]
        print(f"  {lab:28s}: " + ("at least as good as the paper at every distance" if not w
                                   else "worse than the paper at " + ", ".join(f"{d} m" for d in w)))
    wo10 = _row(res[2 * len(engines)], 10)
    print(f"std is over (run, member) samples; over runs of the team-mean error it is {wo10.error_std_runs_m:.2f} m "
          f"w/o RSS at 10 m (paper: {PAPER['table3_without_rss_std_m'][0]:.2f} m; the paper does not say which it is)")
    know_nothing = _row(res[2 * len(engines)], 0).error_set_mean_m
    print(f"error of knowing nothing (every accessible cell a candidate, 0 m): {know_nothing:.2f} m on this floor plan")
    print(f"Table III sweep ({len(cfgs) * args.runs} runs) took {t_table:.1f} s")


def gap(args, base, sweep):
    """What closes the 10-20 m gap: error at 10 and 20 m against team size, per engine."""
    teams = tuple(int(t) for t in args.gap_teams.split(","))
    engines = ("hard", "bayes-pairwise")
    cfgs = [replace(SimConfig.with_engine(e, n_members=n, report_every_m=10.0), max_distance_m=20.0)
            for e in engines for n in teams] + [SimConfig(n_members=n, use_rss=False, max_distance_m=20.0) for n in teams]
    res = run_sweep(base_source(args), cfgs, runs=args.gap_runs, seed=args.seed, jobs=args.jobs)
    print(f"\n### Table III at 10 and 20 m against team size ({args.gap_runs} runs; the paper does not give its team size)\n")
    head = ["team"] + [f"{e} {d} m" for e in engines for d in (10, 20)] + ["w/o RSS 10 m", "w/o RSS 20 m"]
    print("| " + " | ".join(head) + " |")
    print("|" + "|".join("---:" for _ in head) + "|")
    print(f"| paper | " + " | ".join(f"{PAPER['table3_with_rss_mean_m'][k]:.2f}" for _ in engines for k in (0, 1))
          + f" | {PAPER['table3_without_rss_mean_m'][0]:.2f} | {PAPER['table3_without_rss_mean_m'][1]:.2f} |")
    for i, n in enumerate(teams):
        cells = []
        for j in range(len(engines) + 1):
            rows = res[j * len(teams) + i]
            cells += [f"{_row(rows, d).error_mean_m:.2f} [{100 * _row(rows, d).hit_ratio:.0f}]" for d in (10, 20)]
        print(f"| {n} | " + " | ".join(cells) + " |")


def base_source(args):
    path = Path(args.floorplan)
    return MapSource(parse_text_grid(path.read_text(), name=path.stem))


def fig18(args, base, sweep):
    counts = tuple(range(min(3, args.anchor_team)))
    anc = sweep(sweep_configs("anchors", replace(base, n_members=args.anchor_team, max_distance_m=20.0), anchor_counts=counts))
    print(f"\n### Fig. 18: FCR against mobile anchors (team {args.anchor_team}, engine {base.engine}, σ = √5 dB)\n")
    print("FCR divides by the accessible cells; 'grid' by all rows × cols cells as the paper's testbed does.\n")
    head = ["anchors", "paper"] + [f"FCR {int(r.distance_m)} m (grid)" for r in anc[0]] + ["min hit %"]
    print("| " + " | ".join(head) + " |")
    print("|" + "|".join("---:" for _ in head) + "|")
    for rows, a in zip(anc, counts):
        p = PAPER["fig18_fcr"][a] if a < len(PAPER["fig18_fcr"]) else math.nan
        print(f"| {a} | {100 * p:.1f} % | " + " | ".join(f"{100 * r.fcr:.2f} % ({100 * r.fcr_grid:.2f} %)" for r in rows)
              + f" | {100 * min(r.hit_ratio for r in rows):.1f} |")


def fig17(base, sweep):
    teams = (1, 2, 5, 10, 15)
    t17 = sweep(sweep_configs("team", replace(base, max_distance_m=40.0), teams=teams))
    print(f"\n### Fig. 17: FCR (%) against distance travelled, per team size (engine {base.engine})\n")
    print("| team | " + " | ".join(f"{int(r.distance_m)} m" for r in t17[0]) + " |")
    print("|" + "|".join("---:" for _ in range(len(t17[0]) + 1)) + "|")
    for n, rows in zip(teams, t17):
        print(f"| {n} | " + " | ".join(f"{100 * r.fcr:.2f}" for r in rows) + " |")


def hit_vs_alpha(base, sweep):
    """Hit ratio of Algorithm 1's initial scan (binary feasible set, the hard engine) against α."""
    alphas = (2.0, 4.0, 6.0, 8.0, 9.0, 10.0, 12.0, 15.0, 18.0)
    base = replace(base, elimination="hard", rss_likelihood="binary")
    print("\n### Hit ratio of the initial scan against α (Algorithm 1, binary feasible set)\n")
    print("Testbed (Fig. 9): 100 % at α ≥ 9 dB for 1 peer, α ≥ 15 dB for 8 peers.\n")
    print("| σ dB | peers | " + " | ".join(f"α={a:g}" for a in alphas) + " | smallest α with hit ≥ 99 % | FCR % at that α |")
    print("|" + "|".join("---:" for _ in range(len(alphas) + 4)) + "|")
    for sigma in (SIGMA_PAPER_DB, 5.0):
        groups = sweep(sweep_configs("alpha", replace(base, sigma_db=sigma), teams=(2, 9), alphas=alphas))
        for n in (2, 9):
            g = [g[0] for g in groups if g[0].config.n_members == n]
            first = next((r for r in g if r.hit_ratio >= 0.99), None)
            thr = f"{first.config.alpha_db:g}" if first else f"> {alphas[-1]:g}"
            fcr = f"{100 * first.fcr:.1f}" if first else "-"
            print(f"| {sigma:.2f} | {n - 1} | " + " | ".join(f"{100 * r.hit_ratio:.1f}" for r in g) + f" | {thr} | {fcr} |")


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
