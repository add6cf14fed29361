"""Robustness of the candidate elimination: does the true position survive dead-reckoning errors
and an outlier RSS?  Baseline in the same run: the plain paper elimination.

A team of ``--members`` walks random corridor paths on ``--floorplan`` (default
recordings/floorplans/building48.txt, the paper-like 48 x 48 building); a beacon round follows
every 2 m event (everybody hears everybody; path loss = model map ± 2 dB uniform, α = 6 dB).
Dead-reckoning error models: none; "random" (stride x(1 ± 10 %), heading ± 10°, drawn per event);
"systematic" (one stride scale in ±10 % and one heading bias in ±10° per walk).  "outlier": in
round 3 one member's measurement of one peer is 25 dB off.  Columns: kept = fraction of members
whose reported candidates hold a cell within one cell of the truth at the end without a re-seed;
conv = converged; FCR at the end (accessible-cell denominator); err = positioning error (mean
distance from the candidates to the truth, Table III); d_conv = mean distance walked to converge.

Run:  python benchmarks/bench_elimination.py [--seeds 8] [--members 8] [--events 25]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clips_fusion.candidates import EliminationParams  # noqa: E402
from clips_fusion.floorplan import load_floorplan  # noqa: E402
from clips_fusion.metrics import feasible_coordinate_ratio, is_hit, positioning_error_m  # noqa: E402
from clips_fusion.rssmap import cached_rssmap  # noqa: E402
from clips_fusion.team import TeamLocalizer  # noqa: E402
from pdr.displacement import Displacement  # noqa: E402
from pdr.errors import ClipsWarning  # noqa: E402

sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_team import random_path  # noqa: E402


def dr_events(path, rng, kind, cell_m):
    scale, bias = 1.0, 0.0
    if kind == "systematic":
        scale, bias = 1 + rng.uniform(-0.1, 0.1), np.radians(rng.uniform(-10, 10))
    out = []
    for k in range(1, len(path)):
        dx, dy = (path[k][1] - path[k - 1][1]) * cell_m, -(path[k][0] - path[k - 1][0]) * cell_m
        length, h = np.hypot(dx, dy) * scale, np.arctan2(dx, dy) + bias
        if kind == "random":
            length *= 1 + rng.uniform(-0.1, 0.1)
            h += np.radians(rng.uniform(-10, 10))
        along, cross = (length * 0.1) ** 2 / 3, (length * np.radians(10)) ** 2 / 3
        u, n = np.array([np.sin(h), np.cos(h)]), np.array([np.cos(h), -np.sin(h)])
        cov = along * np.outer(u, u) + cross * np.outer(n, n)
        out.append(Displacement(float(k), length * np.sin(h), length * np.cos(h), tuple(map(tuple, cov))))
    return out


def one_run(fp, rmap, seed, n_members, n_events, kind, outlier, engine_kw):
    rng = np.random.default_rng(seed)
    names = [f"m{i}" for i in range(n_members)]
    paths = {n: random_path(fp, rng, n_events) for n in names}
    evs = {n: dr_events(paths[n], rng, kind, fp.cell_m) for n in names}
    noise = np.random.default_rng(seed + 1000)
    team = TeamLocalizer(fp, rmap, 6.0, **engine_kw)
    for k in range(n_events + 1):
        if k:
            for n in names:
                team.displacement(n, evs[n][k - 1])
        cell = {n: int(fp.index_grid[paths[n][k]]) for n in names}
        meas = {j: {i: float(rmap.pathloss_db(cell[i], cell[j]) + noise.uniform(-2, 2)) for i in names if i != j}
                for j in names}
        if outlier and k == 3:
            meas[names[0]][names[1]] += 25.0
        team.beacon_round(k + 0.5, meas)
    out = []
    for n in names:
        s = team.state(n)
        truth = fp.rc_to_xy(np.array(paths[n][-1]))
        out.append((s.n_reseeds == 0 and is_hit(s.candidates, truth, fp, 1), s.converged,
                    feasible_coordinate_ratio(s.n_candidates, fp), positioning_error_m(s.candidates, truth, fp),
                    s.distance_at_convergence_m))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--floorplan", default=str(ROOT / "recordings" / "floorplans" / "building48.txt"))
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--members", type=int, default=8)
    ap.add_argument("--events", type=int, default=25)
    a = ap.parse_args(argv)
    warnings.simplefilter("ignore", ClipsWarning)
    fp = load_floorplan(a.floorplan)
    rmap = cached_rssmap(fp)
    print(f"{Path(a.floorplan).name}: N = {fp.n_accessible} accessible cells; {a.members} members, "
          f"{a.events} events of 2 m, {a.seeds} seeds")
    engines = (("paper (baseline)", {"params": EliminationParams.paper()}), ("hard", {"mode": "hard"}),
               ("bayes", {"mode": "bayes"}))
    print(f"{'DR errors':11s} {'outlier':7s} {'engine':17s} {'kept':>5s} {'conv':>5s} {'FCR':>6s} {'err m':>6s} "
          f"{'d_conv m':>8s} {'time s':>6s}")
    for kind in ("none", "random", "systematic"):
        for outlier in (False, True):
            for label, kw in engines:
                t = time.perf_counter()
                rows = [r for s in range(a.seeds) for r in one_run(fp, rmap, s, a.members, a.events, kind, outlier, kw)]
                kept, conv, fcr, err, dconv = zip(*rows)
                d = [x for x in dconv if x is not None]
                print(f"{kind:11s} {str(outlier):7s} {label:17s} {np.mean(kept):5.2f} {np.mean(conv):5.2f} "
                      f"{np.mean(fcr):6.3f} {np.nanmean(err):6.2f} {np.mean(d) if d else float('nan'):8.1f} "
                      f"{time.perf_counter() - t:6.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
