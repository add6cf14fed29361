"""Diagnostic: is the information to localize an ILC team *there*?  A joint batch solver over the
members' start cells (benchmark only; it is not part of ``clips locate``).

    python benchmarks/diag_joint_start.py [--teams area|round-robin|both] [--dr exact|phone|both]

The online job (``clips locate``, benchmarks/bench_locate_ilc.py) converges no member on the ILC
site2/F4 teams, even with exact dead reckoning.  This script asks whether that is a lack of
information or the online engine's approximations.  It uses the same teams, floor plan and
simulated beacons (N(0, 5 dB), lost below -95 dBm) as bench_locate_ilc, and the *whole* mission
(offline, every round of the mission at once):

* each member ``a``'s hypotheses are ``h = (s, δ)``: a start cell ``s`` and, for phone dead
  reckoning, a heading offset ``δ ∈ {-40°, ..., +40°}`` (exact dead reckoning: δ = 0); its track
  is ``x_a(t) = s + R(δ) P_a(t)`` with ``P_a`` its dead-reckoned path from (0, 0);
* unary factor: ``log 0.3`` per second the track spends off accessible cells (soft walls; more
  than 10 % off: the hypothesis is dropped), and a N(0, 15°) prior on δ;
* pairwise factor of members a, b: over every round, the Gaussian likelihood of each beacon one
  heard from the other, ``N(m; L(x_a, x_b), 6 dB)``, and for each beacon not heard (the receiver
  heard somebody, the sender was heard by someone) ``Φ((L − 115 dB) / 6 dB)``, both with an
  outlier floor ε = 0.05 (the censored likelihood of clips_fusion.team);
* loopy belief propagation (sum-product, damped) over the fully connected team graph.

It prints, per member, the posterior mass within 3 m and 5 m of the truth at the end of its walk
and the error of the most probable hypothesis.  The truth is read only to score.  Exact dead
reckoning reads the waypoints (an upper bound, as in bench_locate_ilc's "exact DR" rows).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.special import ndtr

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

SIGMA_DB, EPS, MAX_PATHLOSS_DB, LOG_WALL = 6.0, 0.05, 115.0, float(np.log(0.3))


def dead_reckoned_paths(sc, exact: bool):
    """member -> (t_s, P (n, 2)): the path from (0, 0), from the truth (exact) or the phone."""
    from clips_fusion.locate import member_displacements

    if exact:
        return {m: (t, xy - xy[0]) for m, (t, xy) in ((m, sc.truth.track(m)) for m in sc.spec.member_names)}
    out = {}
    for m, ds in member_displacements(sc).items():
        t = np.r_[ds[0].t_s - 1.0, [d.t_s for d in ds]]
        out[m] = (t, np.vstack([[0.0, 0.0], np.cumsum([[d.dx_m, d.dy_m] for d in ds], axis=0)]))
    return out


def path_at(path, t_s, delta_rad: float) -> np.ndarray:
    """P(t) rotated clockwise by δ (the heading offset), (k, 2)."""
    tt, p = path
    t = np.clip(np.atleast_1d(np.asarray(t_s, float)), tt[0], tt[-1])
    q = np.column_stack([np.interp(t, tt, p[:, 0]), np.interp(t, tt, p[:, 1])])
    c, s = np.cos(delta_rad), np.sin(delta_rad)
    return np.column_stack([c * q[:, 0] + s * q[:, 1], -s * q[:, 0] + c * q[:, 1]])


def hypotheses(fp, path, deltas):
    """(H (k, 2) of (start cell, δ index), unary log factor (k,))."""
    xy = fp.cell_xy_m
    ts = np.arange(path[0][0], path[0][-1], 1.0)
    hs, lp = [], []
    for di, d in enumerate(deltas):
        off = np.zeros(fp.n_accessible)
        for dd in path_at(path, ts, d):
            off += fp.cell_index_at_xy(xy + dd) < 0
        keep = np.flatnonzero(off <= max(2, 0.1 * len(ts)))
        hs += [(c, di) for c in keep]
        lp += list(LOG_WALL * off[keep] - 0.5 * (np.degrees(d) / 15.0) ** 2)
    return np.array(hs, dtype=int).reshape(-1, 2), np.array(lp)


def positions(fp, H, path, t_s, deltas):
    shifts = np.vstack([path_at(path, t_s, d) for d in deltas])
    return fp.cell_xy_m[H[:, 0]] + shifts[H[:, 1]]


def pair_factor(fp, rssmap, rounds, a, b, H, paths, deltas):
    ll = np.zeros((len(H[a]), len(H[b])))
    for r in rounds:
        tab = r.pathloss_db
        on_air = set().union(*[set(d) for d in tab.values()]) if tab else set()
        for j, i in ((a, b), (b, a)):
            heard = tab.get(j, {})
            if i in heard:
                m_db = heard[i]
            elif heard and i in on_air:
                m_db = None
            else:
                continue
            ca = fp.cell_index_at_xy(positions(fp, H[a], paths[a], r.t_s, deltas))
            cb = fp.cell_index_at_xy(positions(fp, H[b], paths[b], r.t_s, deltas))
            L = rssmap.pathloss_db(np.maximum(ca, 0)[:, None], np.maximum(cb, 0)[None, :])
            like = ndtr((L - MAX_PATHLOSS_DB) / SIGMA_DB) if m_db is None else np.exp(-0.5 * ((m_db - L) / SIGMA_DB) ** 2)
            ll += np.log(EPS + (1.0 - EPS) * like)
    return ll


def loopy_bp(names, unary, pair, iterations: int = 30):
    msgs = {(a, b): np.zeros(unary[b].size) for a in names for b in names if a != b}

    def fac(a, b):
        return pair[(a, b)] if (a, b) in pair else pair[(b, a)].T

    for _ in range(iterations):
        new = {}
        for a in names:
            for b in names:
                if a == b:
                    continue
                inc = unary[a] + sum((msgs[(c, a)] for c in names if c not in (a, b)), np.zeros(unary[a].size))
                F = fac(a, b) + inc[:, None]
                mx = F.max(axis=0)
                mm = mx + np.log(np.exp(F - mx).sum(axis=0))
                new[(a, b)] = 0.5 * msgs[(a, b)] + 0.5 * (mm - mm.max())
        msgs = new
    post = {}
    for m in names:
        bel = unary[m] + sum((msgs[(c, m)] for c in names if c != m), np.zeros(unary[m].size))
        p = np.exp(bel - bel.max())
        post[m] = p / p.sum()
    return post


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--teams", default="both", choices=("area", "round-robin", "both"))
    ap.add_argument("--dr", default="both", choices=("exact", "phone", "both"))
    args = ap.parse_args(argv)
    import bench_locate_ilc as B

    if not B.DATA.exists():
        print(f"skipped: {B.DATA} is absent (the real data lives in ../shared/data beside a checkout)")
        return 0
    warnings.simplefilter("ignore")
    from clips_fusion.floorplan import load_floorplan
    from clips_fusion.rssmap import cached_rssmap
    from clips_fusion.scenario import group_rounds, load_scenario

    fp = load_floorplan(B.DATA / "geojson_map.json", cell_m=2.0)
    rssmap = cached_rssmap(fp)
    walks = B.load_walks()
    sets = []
    if args.teams in ("round-robin", "both"):
        sets.append(("round-robin", B.round_robin_teams(walks, 40.0, 6)))
    if args.teams in ("area", "both"):
        sets.append(("area", B.area_teams(B.chain_walks(walks, 5.0), 60.0, 20.0, 6)))
    modes = ["exact", "phone"] if args.dr == "both" else [args.dr]
    summary = []
    with tempfile.TemporaryDirectory(prefix="clips-joint-") as tmp:
        for label, teams in sets:
            for k, team in enumerate(teams):
                sc = load_scenario(B.build_team_scenario(Path(tmp) / f"{label}{k}", team, 5.0, 1 + k, fp, rssmap, 10.0))
                names = list(sc.spec.member_names)
                rounds = group_rounds(sc.beacons, sc.spec.tx_power_dbm, 1.0)
                for mode in modes:
                    t0 = time.perf_counter()
                    deltas = np.zeros(1) if mode == "exact" else np.radians(np.arange(-40, 41, 10))
                    paths = dead_reckoned_paths(sc, mode == "exact")
                    H, unary = {}, {}
                    for m in names:
                        H[m], unary[m] = hypotheses(fp, paths[m], deltas)
                    pair = {(a, b): pair_factor(fp, rssmap, rounds, a, b, H, paths, deltas)
                            for i, a in enumerate(names) for b in names[i + 1:]}
                    post = loopy_bp(names, unary, pair)
                    for m in names:
                        t_end = paths[m][0][-1]
                        err = np.hypot(*(positions(fp, H[m], paths[m], t_end, deltas) - sc.truth.at(m, [t_end])[0]).T)
                        p = post[m]
                        summary.append((label, mode, k, m, len(H[m]), p[err <= 3].sum(), p[err <= 5].sum(),
                                        float(err[np.argmax(p)]), time.perf_counter() - t0))
    print(f"{'teams':<12} {'DR':<6} {'team':>4} {'member':<16} {'hyp.':>6} {'P(≤3 m)':>8} {'P(≤5 m)':>8} {'MAP err m':>9}")
    for row in summary:
        print(f"{row[0]:<12} {row[1]:<6} {row[2]:>4} {row[3]:<16} {row[4]:>6} {row[5]:>8.3f} {row[6]:>8.3f} {row[7]:>9.1f}")
    print()
    print(f"{'teams':<12} {'DR':<6} {'members':>7} {'MAP ≤ 3 m':>9} {'MAP ≤ 5 m':>9} {'median P(≤3 m)':>14}")
    for label, _ in sets:
        for mode in modes:
            rows = [r for r in summary if r[0] == label and r[1] == mode]
            print(f"{label:<12} {mode:<6} {len(rows):>7} {sum(r[7] <= 3 for r in rows):>9} {sum(r[7] <= 5 for r in rows):>9} "
                  f"{np.median([r[5] for r in rows]):>14.3f}")
    print("\nscored at the end of each member's walk, from the whole mission's beacons (offline); the online job "
          "(bench_locate_ilc) must decide as the members walk")
    return 0


if __name__ == "__main__":
    sys.exit(main())
