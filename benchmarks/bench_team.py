"""Speed of the team engine (TeamLocalizer) on a large floor: target one beacon round for 30
members (29 peers each) in at most 1 s on a 100 x 100 grid.

A team of ``--members`` walks random corridor paths on ``--floorplan`` (default
recordings/floorplans/building100.txt, 100 x 100 cells of 2 m) with dead-reckoning noise (stride
±10 %, heading ±10° per event); after every 2 m event of every member there is one beacon round in
which every member hears every other one (path loss = model map ± 2 dB).  Timed: each beacon round
(all members matched, sharing on), each member's displacement event, for the hard and the Bayes
modes.  Baselines in the same run: the same rounds without sharing (plain Algorithm 1 per member),
and the plain-loop propagate_reference on one full candidate set.  Memory: the map's arrays and the
peak Python allocation of a round (tracemalloc).

Run:  python benchmarks/bench_team.py [--members 30] [--rounds 6] [--floorplan FILE]
"""

from __future__ import annotations

import argparse
import sys
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clips_fusion.candidates import EliminationParams, propagate, propagate_reference, seed_candidates  # noqa: E402
from clips_fusion.floorplan import load_floorplan  # noqa: E402
from clips_fusion.rssmap import cached_rssmap  # noqa: E402
from clips_fusion.team import TeamLocalizer  # noqa: E402
from pdr.displacement import Displacement  # noqa: E402
from pdr.errors import ClipsWarning  # noqa: E402


def random_path(fp, rng, n_steps):
    acc = fp.grid == 1
    path = [tuple(int(v) for v in fp.accessible_rc[rng.integers(fp.n_accessible)])]
    prev = None
    for _ in range(n_steps):
        r, c = path[-1]
        nb = [(r + dr, c + dc) for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0))
              if 0 <= r + dr < fp.shape[0] and 0 <= c + dc < fp.shape[1] and acc[r + dr, c + dc]]
        if not nb:
            path.append((r, c))
            continue
        if prev in nb and len(nb) > 1:
            nb.remove(prev)
        ahead = None if prev is None else (2 * r - prev[0], 2 * c - prev[1])
        nxt = ahead if (ahead in nb and rng.random() < 0.8) else nb[rng.integers(len(nb))]
        prev = (r, c)
        path.append(nxt)
    return path


def events(path, rng, cell_m):
    out = []
    for k in range(1, len(path)):
        dx, dy = (path[k][1] - path[k - 1][1]) * cell_m, -(path[k][0] - path[k - 1][0]) * cell_m
        length = np.hypot(dx, dy) * (1 + rng.uniform(-0.1, 0.1))
        h = np.arctan2(dx, dy) + np.radians(rng.uniform(-10, 10))
        along, cross = (length * 0.1) ** 2 / 3, (length * np.radians(10)) ** 2 / 3
        u, n = np.array([np.sin(h), np.cos(h)]), np.array([np.cos(h), -np.sin(h)])
        cov = along * np.outer(u, u) + cross * np.outer(n, n)
        out.append(Displacement(float(k), length * np.sin(h), length * np.cos(h), tuple(map(tuple, cov))))
    return out


def run(fp, rmap, L_of, names, paths, evs, rounds, rng_seed, **kw):
    rng = np.random.default_rng(rng_seed)
    team = TeamLocalizer(fp, rmap, 6.0, **kw)
    t_round, t_disp, fcr, conv, peak = [], [], [], [], 0
    for k in range(rounds + 1):
        if k:
            for n in names:
                t = time.perf_counter()
                team.displacement(n, evs[n][k - 1])
                t_disp.append(time.perf_counter() - t)
        cell = {n: int(fp.index_grid[paths[n][k]]) for n in names}
        meas = {j: {i: float(L_of(cell[i], cell[j]) + rng.uniform(-2, 2)) for i in names if i != j} for j in names}
        tracemalloc.start()
        t = time.perf_counter()
        team.beacon_round(k + 0.5, meas)
        t_round.append(time.perf_counter() - t)
        peak = max(peak, tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
        snap = team.snapshot()
        fcr.append(np.mean([s.n_candidates for s in snap.values()]) / fp.n_accessible)
        conv.append(np.mean([s.converged for s in snap.values()]))
    return dict(t_round=np.array(t_round), t_disp=np.array(t_disp), fcr=fcr, conv=conv, peak=peak)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--floorplan", default=str(ROOT / "recordings" / "floorplans" / "building100.txt"))
    ap.add_argument("--members", type=int, default=30)
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    warnings.simplefilter("ignore", ClipsWarning)

    fp = load_floorplan(a.floorplan)
    t = time.perf_counter()
    rmap = cached_rssmap(fp)
    t_map = time.perf_counter() - t
    print(f"floor plan {Path(a.floorplan).name}: {fp.shape[0]} x {fp.shape[1]} cells, N = {fp.n_accessible} accessible")
    print(f"RSS map: {rmap.nbytes / 2**20:.0f} MiB ({rmap.dtype}), built or loaded in {t_map:.1f} s")

    rng = np.random.default_rng(a.seed)
    names = [f"m{i:02d}" for i in range(a.members)]
    paths = {n: random_path(fp, rng, a.rounds) for n in names}
    evs = {n: events(paths[n], rng, fp.cell_m) for n in names}
    L_of = lambda u, v: float(rmap.pathloss_db(u, v))  # noqa: E731

    rows = []
    for label, kw in (("hard, sharing", {"mode": "hard"}),
                      ("hard, no sharing (baseline)", {"mode": "hard", "share_locations": False, "share_feasible_sets": False}),
                      ("bayes, sharing", {"mode": "bayes"}),
                      ("paper, sharing", {"params": EliminationParams.paper()})):
        r = run(fp, rmap, L_of, names, paths, evs, a.rounds, a.seed + 1, **kw)
        rows.append((label, r))

    print(f"\n{a.members} members, {a.rounds} events each, a beacon round after every event (all hear all)")
    print(f"{'engine':30s} {'round mean':>10s} {'round max':>10s} {'event mean':>11s} {'event max':>10s} "
          f"{'FCR first':>9s} {'FCR last':>9s} {'conv last':>9s} {'peak MiB':>8s}")
    for label, r in rows:
        print(f"{label:30s} {r['t_round'].mean():9.3f}s {r['t_round'].max():9.3f}s {1e3 * r['t_disp'].mean():9.1f}ms "
              f"{1e3 * r['t_disp'].max():8.1f}ms {r['fcr'][0]:9.3f} {r['fcr'][-1]:9.3f} {r['conv'][-1]:9.2f} "
              f"{r['peak'] / 2**20:8.1f}")

    # vectorised vs plain-loop propagation on one full candidate set
    d = Displacement(1.0, 1.9, 0.4, ((0.02, 0.0), (0.0, 0.04)))
    for mode in ("hard", "bayes"):
        p = EliminationParams(mode=mode)
        s = seed_candidates(fp)
        t = time.perf_counter()
        propagate(s, fp, d, p)
        t_fast = time.perf_counter() - t
        t = time.perf_counter()
        propagate_reference(s, fp, d, p)
        t_ref = time.perf_counter() - t
        print(f"propagate ({mode}, all {fp.n_accessible} cells): vectorised {1e3 * t_fast:.1f} ms, "
              f"plain loops (baseline) {1e3 * t_ref:.0f} ms, x{t_ref / t_fast:.0f}")
    worst = max(r["t_round"].max() for label, r in rows if "baseline" not in label)
    print(f"\ntarget: one beacon round <= 1 s -> worst {worst:.3f} s: {'OK' if worst <= 1.0 else 'MISSED'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
