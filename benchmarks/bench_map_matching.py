"""Map-aided dead reckoning on synthetic walks through the project's own floor plans.

Shows that :func:`pdr.map_matching.map_match` generalises beyond the ILC files: nothing here comes
from ../shared, and nothing was tuned to these plans.

Protocol
--------
For each floor plan (``recordings/floorplans/*.txt``, 2 m cells; default building48 and
corridors48, whose corridors are one cell wide, and ``wide60``, generated here with 8 m corridors
and 16 m rooms, where the walls constrain much less) and each of ``--walks`` walks (seeded):

1. a route: two random accessible cells at least 40 m apart, the shortest 4-connected path between
   them through accessible cells, reduced to its corners (cell centres);
2. the sensor streams of a hand-held phone on that route (``pdr.synth.synthesize_walk``, 1.1–1.5
   m/s) and the dead reckoning of them (``pdr.pipeline.run_pdr``, static stride);
3. the errors seen indoors, applied to the dead reckoning's steps: a constant heading offset
   drawn uniformly in ±[0°, 40°], a heading drift (random walk of 0.3° per √step), a stride
   error drawn uniformly in ±10 %, the same for both rows;
4. **no map**: the perturbed steps summed from the true start; **map**: the same steps through
   ``map_match`` on the plan's walkable cells (start = the true start, no other position), with
   ``--runs`` independent runs averaged (``n_runs``; default ``pdr.pipeline.MAP_N_RUNS``, 4, what
   ``run_pdr`` uses; ``--runs 1`` is the single filter).

Metrics (as in bench_pdr_ilc): end-point error |p(t_end) − P_end| / L (L the route length); the
heading error per route leg (corner to corner, legs ≥ 2 m) between the estimated displacement
p(t_{k+1}) − p(t_k) and the leg; the table gives medians over walks (end point) and the plain and
length-weighted medians over legs (heading), the share of the matched track off the walkable
cells, and the time map matching took per walk; the ``|offset| ≥ 25°`` row is the map row over
the walks with the largest heading offsets.

Run:  python benchmarks/bench_map_matching.py [--walks 20] [--plans building48 corridors48 wide60] [--seed 0] [--runs 4]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from collections import deque
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clips_fusion.commands.pdr import walkable_from_floorplan  # noqa: E402
from clips_fusion.floorplan_files import load_floorplan  # noqa: E402
from pdr.heading import wrap_pi  # noqa: E402
from pdr.map_matching import map_match  # noqa: E402
from pdr.pipeline import MAP_N_RUNS, run_pdr  # noqa: E402
from pdr.synth import synthesize_walk  # noqa: E402

PLANS = ROOT / "recordings" / "floorplans"


def wide_plan():
    """A harder plan than the bundled ones: 60 x 60 cells of 2 m, corridors 4 cells (8 m) wide,
    rooms 8 x 8 cells (16 m) with one door each (``clips_fusion.floorplan.rooms_and_corridors``)."""
    from clips_fusion.floorplan import rooms_and_corridors

    return rooms_and_corridors(60, 60, room_cells=8, corridor_cells=4, seed=5, name="wide60")


def shortest_path(free: np.ndarray, a, b):
    """Cells (row, col) of a shortest 4-connected path from a to b through ``free`` (BFS), or None."""
    prev = {tuple(a): None}
    q = deque([tuple(a)])
    rows, cols = free.shape
    while q:
        c = q.popleft()
        if c == tuple(b):
            break
        for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            n = (c[0] + dr, c[1] + dc)
            if 0 <= n[0] < rows and 0 <= n[1] < cols and free[n] and n not in prev:
                prev[n] = c
                q.append(n)
    if tuple(b) not in prev:
        return None
    path, c = [], tuple(b)
    while c is not None:
        path.append(c)
        c = prev[c]
    return path[::-1]


def corners(cells):
    """Keep the first, the last and every cell where the path turns."""
    out = [cells[0]]
    for p, c, n in zip(cells, cells[1:], cells[2:]):
        if (c[0] - p[0], c[1] - p[1]) != (n[0] - c[0], n[1] - c[1]):
            out.append(c)
    out.append(cells[-1])
    return out


def random_route(fp, rng, min_m=40.0):
    free = fp.grid == 1
    rc = np.argwhere(free)
    for _ in range(200):
        a, b = rc[rng.integers(len(rc))], rc[rng.integers(len(rc))]
        if np.hypot(*(a - b)) * fp.cell_m < min_m:
            continue
        path = shortest_path(free, a, b)
        if path is not None and len(path) * fp.cell_m >= min_m:
            return fp.rc_to_xy(np.array(corners(path)))
    raise RuntimeError("no route found")


def leg_errors(track_t, x, y, corner_t, wxy, min_leg_m=2.0):
    px, py = np.interp(corner_t, track_t, x), np.interp(corner_t, track_t, y)
    err, length = [], []
    for k in range(len(corner_t) - 1):
        d = wxy[k + 1] - wxy[k]
        if np.hypot(*d) < min_leg_m:
            continue
        e = (px[k + 1] - px[k], py[k + 1] - py[k])
        err.append(abs(math.degrees(wrap_pi(math.atan2(e[0], e[1]) - math.atan2(d[0], d[1])))))
        length.append(float(np.hypot(*d)))
    return err, length


def weighted_median(v, w):
    v, w = np.asarray(v, float), np.asarray(w, float)
    o = np.argsort(v)
    c = np.cumsum(w[o])
    return float(v[o][np.searchsorted(c, 0.5 * c[-1])])


def one_walk(fp, mask, rng, seed, n_runs=MAP_N_RUNS):
    route = random_route(fp, rng)
    speed = float(rng.uniform(1.1, 1.5))
    w = synthesize_walk(route, speed, seed=seed)
    res = run_pdr(w.recording, height_m=1.75, sex="m")
    t, s, h = res.steps.t_s, res.stride_m, res.step_heading_rad
    # strides: scale them so that they sum to the route (the static stride's own error aside),
    # then the perturbation of the protocol
    s = s * (w.distance_m / max(np.sum(s), 1e-9))
    off = math.radians(rng.uniform(0, 40)) * rng.choice([-1.0, 1.0])
    drift = np.cumsum(math.radians(0.3) * rng.standard_normal(len(h)))
    scale = 1.0 + rng.uniform(-0.10, 0.10)
    hp, sp = h + off + drift, s * scale
    start = route[0]
    t_rows = np.concatenate([[w.recording.t_start_s], t])
    x_dr = start[0] + np.concatenate([[0.0], np.cumsum(sp * np.sin(hp))])
    y_dr = start[1] + np.concatenate([[0.0], np.cumsum(sp * np.cos(hp))])
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mt = map_match(t, sp, hp, mask, tuple(start), t0_s=t_rows[0], seed=seed, n_runs=n_runs)
    dt = time.perf_counter() - t0
    corner_t = np.concatenate([[w.truth_t_s[0]], w.turn_t_s, [w.truth_t_s[-1]]])
    out = {}
    for name, (tt, xx, yy) in {"no map": (t_rows, x_dr, y_dr), "map": (mt.t_s, mt.x_m, mt.y_m)}.items():
        end = np.array([np.interp(corner_t[-1], tt, xx), np.interp(corner_t[-1], tt, yy)])
        e, ln = leg_errors(tt, xx, yy, corner_t, route)
        out[name] = (float(np.hypot(*(end - route[-1]))) / w.distance_m, e, ln)
    off_map = float(np.mean(~mask.is_walkable(mt.x_m, mt.y_m)))
    return out, dt, w.distance_m, abs(math.degrees(off)), off_map


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--walks", type=int, default=20)
    ap.add_argument("--plans", nargs="+", default=["building48", "corridors48", "wide60"],
                    help="recordings/floorplans/NAME.txt, or wide60: a generated plan with 8 m corridors and "
                         "16 m rooms (open ground, where walls say less)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--runs", type=int, default=MAP_N_RUNS, help="map_match's n_runs: independent particle "
                    f"filters averaged (default {MAP_N_RUNS}, as run_pdr; 1: a single filter)")
    args = ap.parse_args(argv)
    print("synthetic hand-held walks on the project's floor plans (2 m cells); per walk: heading offset "
          "U±[0, 40]°, drift 0.3°/√step, stride error U±10 %; map = pdr.map_matching.map_match "
          f"(defaults, n_runs {args.runs}, start = true start)\n")
    hdr = (f"{'plan':12s} {'method':19s} {'walks':>5s} {'route m':>8s} {'end err':>8s} {'end p90':>8s} "
           f"{'head |e|':>9s} {'len-wtd':>8s} {'legs':>5s} {'off-map':>7s} {'ms/walk':>8s}")
    print(hdr)
    print("-" * len(hdr))
    for plan in args.plans:
        fp = wide_plan() if plan == "wide60" else load_floorplan(PLANS / f"{plan}.txt")
        mask = walkable_from_floorplan(fp)
        rng = np.random.default_rng(args.seed)
        rows = {"no map": [], "map": [], "map, |offset| ≥ 25°": []}
        times, dists, rec = [], [], []
        for i in range(args.walks):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                out, dt, dist, off_deg, off_map = one_walk(fp, mask, rng, args.seed * 1000 + i, args.runs)
            if off_deg >= 25.0:
                rows["map, |offset| ≥ 25°"].append(out["map"])
            times.append(dt)
            dists.append(dist)
            rec.append(off_map)
            for k, v in out.items():
                rows[k].append(v)  # "no map" and "map"
        for name, vals in rows.items():
            if not vals:
                continue
            end = np.array([v[0] for v in vals])
            e = np.concatenate([v[1] for v in vals])
            ln = np.concatenate([v[2] for v in vals])
            extra = (f"{100 * np.mean(rec):6.1f}% {1000 * np.mean(times):8.0f}" if name == "map" else f"{'':7s} {'':8s}")
            print(f"{plan:12s} {name:19s} {len(vals):5d} {np.median(dists):8.0f} {100 * np.median(end):7.1f}% "
                  f"{100 * np.percentile(end, 90):7.1f}% {np.median(e):8.1f}° {weighted_median(e, ln):7.1f}° "
                  f"{len(e):5d} {extra}")
    print("\nno map = the perturbed dead reckoning (the baseline, same steps); off-map = share of the matched "
          "track's rows outside the walkable cells (mean over walks); ms/walk = map matching only")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
