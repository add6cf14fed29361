"""Speed and memory of Algorithm 1 (feasible coordinates): fast exact matching vs the reference.

Targets (issue 5, Performance):
  * 48 x 48 grid of walled rooms, a team of 30 (29 peers): a feasible_points query on an RssMap
    is >= 50x faster than feasible_points_reference on the plain matrix, same run;
  * 100 x 100 grid (>= 5,000 accessible cells), 30 members: one beacon round (30 queries) <= 1 s;
  * the memory used;
  * the same figures with ``cell_capacity=2`` (two members may share a 2 m cell), and on a team
    where pairs of members stand in one cell: how often the true cell stays feasible with the
    paper's distinct points (c = 1) and with c = 2.

Run:  python benchmarks/bench_matching.py [--seed 0] [--alpha-db 10] [--capacity 2] [--big]
      (--big adds a >= 10,000-cell map build and its memory.)
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from functools import partial
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from clips_fusion.floorplan import rooms_and_corridors  # noqa: E402
from clips_fusion.matching import feasible_points, feasible_points_reference  # noqa: E402
from clips_fusion.rssmap import RssMap, build_rssmap, model_pathloss_db  # noqa: E402


def team_queries(L_or_map, n_cells, team, rng, noise_db, members=None):
    """(j, measured_db) for each member j of ``team`` (the others are its peers)."""
    pl = L_or_map.pathloss_db if isinstance(L_or_map, RssMap) else (lambda u, v: L_or_map[u, v])
    out = []
    for j in members if members is not None else range(len(team)):
        peers = np.delete(team, j)
        m = np.asarray(pl(peers, np.full(len(peers), team[j])), dtype=float) + rng.normal(0, noise_db, len(peers))
        out.append((team[j], m))
    return out


def timed(fn, *args, repeat=1):
    ts, res = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = fn(*args)
        ts.append(time.perf_counter() - t0)
    return res, ts


def race(fast, reference, rmap, L, queries, args):
    """Time ``fast`` on the RssMap (best of 3 per query) and ``reference`` on the plain matrix (first
    ``args.reference_queries`` queries); check they agree.  Returns (fast_s, ref_s, agree, hits)."""
    fast_t, ref_t, agree, hits = [], [], True, 0
    for q, (j, m) in enumerate(queries):
        f, ts = timed(fast, rmap, m, args.alpha_db, repeat=3)
        fast_t.append(min(ts))
        hits += int(j in f.points)
        if q < args.reference_queries:
            r, (tr,) = timed(reference, L, m, args.alpha_db)
            ref_t.append(tr)
            agree &= bool(np.array_equal(r.points, f.points) and r.matched == f.matched and np.array_equal(r.counts, f.counts))
    return fast_t, ref_t, agree, hits


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--alpha-db", type=float, default=10.0)
    ap.add_argument("--noise-db", type=float, default=3.0, help="std of the simulated RSS error, dB")
    ap.add_argument("--team", type=int, default=30)
    ap.add_argument("--reference-queries", type=int, default=3)
    ap.add_argument("--capacity", type=int, default=2, help="cell_capacity of the extra rows (default 2)")
    ap.add_argument("--pairs", type=int, default=10, help="co-located team: members placed in another member's cell")
    ap.add_argument("--big", action="store_true", help="also build a >= 10,000-cell map")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    rows = []

    # ---------------------------------------------------------------- 48 x 48: speed-up
    fp = rooms_and_corridors(48, 48, seed=args.seed)
    n = fp.n_accessible
    t0 = time.perf_counter()
    L = model_pathloss_db(fp, dtype=np.float64)
    t_model = time.perf_counter() - t0
    rmap, (t_index,) = timed(RssMap.from_matrix, L)
    team = rng.choice(n, size=args.team, replace=False)
    queries = team_queries(L, n, team, rng, args.noise_db)
    fast_t, ref_t, agree, hits = race(feasible_points, feasible_points_reference, rmap, L, queries, args)
    fast_med, ref_med = statistics.median(fast_t), statistics.median(ref_t)
    rows += [
        ("48x48 grid: accessible cells N", f"{n}", ""),
        ("  model map (P.1238 + walls) build", f"{t_model:.2f} s", ""),
        ("  RssMap index build (once per map)", f"{t_index * 1e3:.0f} ms", ""),
        ("  reference Algorithm 1 on the matrix (baseline)", f"{ref_med * 1e3:.0f} ms/query", f"median of {len(ref_t)}"),
        ("  feasible_points on the RssMap", f"{fast_med * 1e3:.2f} ms/query", f"median of {len(fast_t)}"),
        ("  speed-up", f"{ref_med / fast_med:.0f}x", "target >= 50x: " + ("PASS" if ref_med / fast_med >= 50 else "FAIL")),
        ("  fast == reference (points, matched, counts)", "yes" if agree else "NO", ""),
        ("  true cell among the feasible points", f"{hits}/{len(queries)}", f"alpha {args.alpha_db:g} dB, noise {args.noise_db:g} dB"),
        ("  RssMap memory", f"{rmap.nbytes / 1e6:.1f} MB", "float64 values"),
    ]

    # ---- the same queries with cell_capacity = c: up to c members a cell
    c = args.capacity
    fast_c = partial(feasible_points, cell_capacity=c)
    ref_c = partial(feasible_points_reference, cell_capacity=c)
    fast_t, ref_t, agree, hits = race(fast_c, ref_c, rmap, L, queries, args)
    fast_med, ref_med = statistics.median(fast_t), statistics.median(ref_t)
    rows += [
        (f"  cell_capacity={c}: reference (baseline)", f"{ref_med * 1e3:.0f} ms/query", f"median of {len(ref_t)}"),
        (f"  cell_capacity={c}: feasible_points", f"{fast_med * 1e3:.2f} ms/query", f"median of {len(fast_t)}"),
        (f"  cell_capacity={c}: speed-up", f"{ref_med / fast_med:.0f}x", "target >= 50x: " + ("PASS" if ref_med / fast_med >= 50 else "FAIL")),
        (f"  cell_capacity={c}: fast == reference", "yes" if agree else "NO", ""),
        (f"  cell_capacity={c}: true cell feasible", f"{hits}/{len(queries)}", "members in distinct cells"),
    ]

    # ---- a team with pairs of members in one cell, every other member sharing its position
    # (mobile anchors): with distinct points (c = 1) an anchor in j's own cell cannot match
    n_cells = args.team - args.pairs
    cells = rng.choice(n, size=n_cells, replace=False)
    team = np.concatenate([cells, rng.choice(cells, size=args.pairs, replace=False)])
    queries = team_queries(L, n, team, rng, args.noise_db)
    in_shared = np.bincount(team, minlength=n)[team] > 1
    for cap in (1, c):
        res, ts = [], []
        for q, (_, m) in enumerate(queries):
            others = np.delete(np.arange(len(team)), q)
            pc = [np.array([team[i]]) if i % 2 == 0 else None for i in others]
            f, (t,) = timed(partial(feasible_points, cell_capacity=cap), rmap, m, args.alpha_db, pc)
            res.append(f)
            ts.append(t)
        hits = np.array([j in f.points for (j, _), f in zip(queries, res)])
        fcr = statistics.mean(len(f.points) / n for f in res)
        rows.append((
            f"  {args.pairs} pairs share a cell, half anchors, c={cap}: true cell feasible",
            f"{int(hits.sum())}/{len(queries)}",
            f"in a shared cell {int(hits[in_shared].sum())}/{int(in_shared.sum())}, mean FCR {100 * fcr:.2f} %, "
            f"{statistics.median(ts) * 1e3:.2f} ms/query",
        ))
    del L, rmap

    # ---------------------------------------------------------------- 100 x 100: a beacon round
    fp = rooms_and_corridors(100, 100, seed=args.seed)
    n = fp.n_accessible
    rmap, (t_build,) = timed(build_rssmap, fp)
    team = rng.choice(n, size=args.team, replace=False)
    queries = team_queries(rmap, n, team, rng, args.noise_db)
    feasible_points(rmap, queries[0][1], args.alpha_db)  # warm-up
    rounds = []
    tracemalloc.start()
    for _ in range(3):
        t0 = time.perf_counter()
        results = [feasible_points(rmap, m, args.alpha_db) for _, m in queries]
        rounds.append(time.perf_counter() - t0)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    hits = sum(int(j in f.points) for (j, _), f in zip(queries, results))
    fcr = statistics.mean(len(f.points) / n for f in results)
    rnd = min(rounds)
    rounds_c = []
    for _ in range(3):
        t0 = time.perf_counter()
        results_c = [feasible_points(rmap, m, args.alpha_db, cell_capacity=c) for _, m in queries]
        rounds_c.append(time.perf_counter() - t0)
    rnd_c = min(rounds_c)
    hits_c = sum(int(j in f.points) for (j, _), f in zip(queries, results_c))
    rows += [
        ("100x100 grid: accessible cells N", f"{n}", ">= 5,000: " + ("yes" if n >= 5000 else "NO")),
        ("  model map + index build (float32)", f"{t_build:.1f} s", ""),
        (f"  one beacon round ({len(queries)} queries)", f"{rnd * 1e3:.0f} ms", "target <= 1 s: " + ("PASS" if rnd <= 1 else "FAIL")),
        ("  per query", f"{rnd / len(queries) * 1e3:.1f} ms", ""),
        ("  true cell among the feasible points", f"{hits}/{len(queries)}", f"mean FCR {100 * fcr:.1f} %"),
        (f"  one beacon round, cell_capacity={c}", f"{rnd_c * 1e3:.0f} ms", f"true cell feasible {hits_c}/{len(queries)}"),
        ("  RssMap memory (values + ranks + buckets)", f"{rmap.nbytes / 1e6:.0f} MB", f"values {rmap.sorted_db.nbytes / 1e6:.0f} MB, ranks {rmap.rank.nbytes / 1e6:.0f} MB"),
        ("  peak extra memory during the rounds", f"{peak / 1e6:.1f} MB", "tracemalloc"),
    ]
    del rmap

    # ---------------------------------------------------------------- >= 10,000 cells
    if args.big:
        fp = rooms_and_corridors(124, 124, seed=args.seed)
        for dt in (np.float32, np.float16):
            tracemalloc.start()
            t0 = time.perf_counter()
            rmap = build_rssmap(fp, dtype=dt)
            t_build = time.perf_counter() - t0
            _, peak = tracemalloc.get_traced_memory()
            tracemalloc.stop()
            team = rng.choice(rmap.n, size=args.team, replace=False)
            queries = team_queries(rmap, rmap.n, team, rng, args.noise_db)
            t0 = time.perf_counter()
            for _, m in queries:
                feasible_points(rmap, m, args.alpha_db)
            t_round = time.perf_counter() - t0
            rows += [
                (f"{fp.shape[0]}x{fp.shape[1]} grid, {np.dtype(dt).name}: N", f"{rmap.n}", ""),
                ("  build (model + index)", f"{t_build:.0f} s", ""),
                ("  RssMap memory", f"{rmap.nbytes / 1e6:.0f} MB", ""),
                ("  peak memory while building", f"{peak / 1e6:.0f} MB", "target <= 2 GB: " + ("PASS" if peak <= 2e9 else "FAIL")),
                ("  one beacon round", f"{t_round * 1e3:.0f} ms", f"{len(queries)} queries"),
            ]
            del rmap

    w = max(len(r[0]) for r in rows)
    print(f"{'measure':<{w}}  {'value':>16}  note")
    print("-" * (w + 40))
    for name, val, note in rows:
        print(f"{name:<{w}}  {val:>16}  {note}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
