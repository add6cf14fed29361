"""Real-data check of `clips locate`: teams of real ILC walks on site2/F4 (benchmark, not a unit test).

    python benchmarks/bench_locate_ilc.py [--team-size 6] [--min-walk-m 40] [--sigma-db 5] [--seed 1]

Scenario (built in a temporary folder; the shared data is only read, never copied):

* members: the real walks of ../shared/data/ilc20/data/site2/F4 whose waypoint polyline is at least
  ``--min-walk-m`` long, sorted by length and dealt round-robin into teams of ``--team-size``;
  each is time-shifted so that its first waypoint is at t = 0 (``offset_s``): the team starts together;
* truth: the waypoints (linearly interpolated between them by the job's error metric);
* floor plan: the GeoJSON (outline minus shops) at 2 m cells;
* beacons: simulated from the truth positions with the path-loss model of the floor plan plus
  N(0, σ²), σ = 5 dB, lost below -95 dBm, a round every 2 s (clips_fusion.demo_scenario.simulate_beacons).

Per member it reports the distance walked to converge and the median error after converging, for
CLIPS (Bayes elimination, RSS matching, location + feasible-set sharing) and, from the same run
(same dead reckoning, same beacons), two baselines: no sharing, and dead-reckoning-only
elimination (no RSS).  A reference column feeds the same job displacement events cut from the
truth (a perfect dead reckoning): the gap between it and CLIPS is the dead reckoning's share.  Goal: every member within 3 m (median) after converging, converged within
50 m walked.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clips_fusion.demo_scenario import simulate_beacons  # noqa: E402
from clips_fusion.locate import LocateSettings, member_displacements, run_locate  # noqa: E402
from clips_fusion.scenario import TruthLog, beacons_csv_text, load_scenario, scenario_toml_text, truth_csv_text  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "ilc20" / "data" / "site2" / "F4"
GOAL_ERROR_M = 3.0
GOAL_DISTANCE_M = 50.0
REFERENCE = "CLIPS, exact DR"  # reference: the same job fed displacements cut from the truth
ORACLE = "oracle peers"  # upper bound: every sender's true cell is known to the receivers (soft mode)


def run_oracle(sc, settings, displacements, rssmap):
    """Upper bound of the sharing: the soft round is told every sender's true cell (as if every
    peer were a perfect mobile anchor).  Diagnostic only: it reads the truth."""
    from clips_fusion.locate import inflate_dr_covariance, locate_team, make_engine
    from clips_fusion.scenario import group_rounds

    fp = sc.floorplan
    rounds = group_rounds(sc.beacons, sc.spec.tx_power_dbm, settings.round_s or sc.spec.round_s)
    eng = make_engine(fp, rssmap, sc.spec.alpha_db, sc.spec.member_names, settings, t0_s=0.0)
    base_round = eng.beacon_round
    clock = {"t": 0.0}

    def told(member):
        xy = sc.truth.at(member, [clock["t"]])[0]
        c = int(fp.cell_index_at_xy(xy[None])[0])
        if c < 0:
            c = int(np.argmin(np.hypot(*(fp.cell_xy_m - xy).T)))
        return np.array([c]), np.ones(1)

    def beacon_round(t_s, table):
        clock["t"] = t_s
        return base_round(t_s, table)

    eng._peer_belief = told  # noqa: SLF001 (benchmark diagnostic)
    eng.beacon_round = beacon_round
    disp = {m: inflate_dr_covariance(d, settings.heading_sigma_deg, settings.stride_sigma_frac)
            for m, d in displacements.items()}
    return locate_team(eng, fp, sc.spec.member_names, disp, rounds, truth=sc.truth, n_snapshots=1)


def select_walks(min_walk_m: float):
    """(path, waypoint times, waypoints, length) of every walk at least ``min_walk_m`` long, longest first."""
    from pdr.formats import load_recording

    out = []
    for p in sorted((DATA / "path_data_files").glob("*.txt")):
        rec = load_recording(p)
        t, xy = rec.truth.waypoints_t_s, rec.truth.waypoints_xy_m
        if t is None or len(t) < 2:
            continue
        length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
        if length >= min_walk_m:
            out.append((p, np.asarray(t, float), np.asarray(xy, float), length))
    out.sort(key=lambda w: -w[3])
    return out


def build_team_scenario(folder: Path, walks, sigma_db: float, seed: int, fp, rssmap, alpha_db: float = 10.0) -> Path:
    """Write scenario.toml, truth.csv and beacons.csv for one team (recordings referenced in place)."""
    folder.mkdir(parents=True, exist_ok=True)
    members, tracks, tt, mm, xx = [], {}, [], [], []
    for k, (path, t, xy, _) in enumerate(walks):
        name = f"w{k}_{path.stem[:8]}"
        offset = -float(t[0])
        members.append({"name": name, "recording": str(path), "offset_s": offset})
        tracks[name] = (t + offset, xy)
        tt.append(t + offset), mm.extend([name] * len(t)), xx.append(xy)
    rng = np.random.default_rng(seed)
    beacons = simulate_beacons(tracks, fp, rssmap, rng, tx_power_dbm=20.0, sigma_db=sigma_db, period_s=2.0)
    truth = TruthLog(np.concatenate(tt), np.array(mm, dtype=object), np.concatenate(xx))
    (folder / "beacons.csv").write_text(beacons_csv_text(beacons))
    (folder / "truth.csv").write_text(truth_csv_text(truth))
    top = {
        "name": folder.name,
        "floorplan": str(DATA / "geojson_map.json"),
        "cell_m": 2.0,
        "tx_power_dbm": 20.0,
        "alpha_db": float(alpha_db),
        "round_s": 1.0,
        "beacons": "beacons.csv",
        "truth": "truth.csv",
    }
    (folder / "scenario.toml").write_text(scenario_toml_text(top, members))
    return folder


def truth_displacements(t_s: np.ndarray, xy_m: np.ndarray, cell_m: float = 2.0):
    """Reference only: displacement events cut every ``cell_m`` from the interpolated waypoints
    (what a perfect dead reckoning would report), to separate the PDR's share of the error."""
    from pdr.displacement import Displacement

    seg = np.hypot(*np.diff(xy_m, axis=0).T)
    s = np.r_[0.0, np.cumsum(seg)]
    marks = np.arange(cell_m, s[-1] + 1e-9, cell_m)
    ts = np.interp(marks, s, t_s)
    pts = np.column_stack([np.interp(marks, s, xy_m[:, 0]), np.interp(marks, s, xy_m[:, 1])])
    prev, out = xy_m[0], []
    for t, p in zip(ts, pts):
        out.append(Displacement(float(t), float(p[0] - prev[0]), float(p[1] - prev[1]), ((0.04, 0.0), (0.0, 0.04))))
        prev = p
    return out


def fmt(v, nd=1):
    return "-" if v is None else f"{v:.{nd}f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--team-size", type=int, default=6)
    ap.add_argument("--min-walk-m", type=float, default=40.0)
    ap.add_argument("--sigma-db", type=float, default=5.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--mode", default="bayes", choices=("bayes", "hard"))
    ap.add_argument("--alpha-db", type=float, default=10.0, help="RSS matching slack (default 10 dB, the scenario's)")
    args = ap.parse_args(argv)
    if not DATA.exists():
        print(f"skipped: {DATA} is absent (the real data lives in ../shared/data beside a checkout)")
        return 0
    warnings.simplefilter("ignore")
    from clips_fusion.floorplan import load_floorplan
    from clips_fusion.rssmap import cached_rssmap

    t_start = time.perf_counter()
    walks = select_walks(args.min_walk_m)
    n_teams = max(1, len(walks) // args.team_size)
    teams = [walks[k::n_teams][: args.team_size] for k in range(n_teams)]
    fp = load_floorplan(DATA / "geojson_map.json", cell_m=2.0)
    rssmap = cached_rssmap(fp)
    print(f"ILC site2/F4: {len(walks)} walks >= {args.min_walk_m:g} m in {n_teams} team(s) of {args.team_size}; "
          f"floor plan {fp.shape[1]} x {fp.shape[0]} cells, {fp.n_accessible} accessible; beacons N(0, {args.sigma_db:g} dB)")
    variants = {
        "CLIPS": LocateSettings(mode=args.mode, n_snapshots=1),
        "no sharing": LocateSettings(mode=args.mode, share_locations=False, share_feasible=False, n_snapshots=1),
        "DR only": LocateSettings(mode=args.mode, use_rss=False, n_snapshots=1),
        "per-round soft": LocateSettings(mode=args.mode, rss_likelihood="gaussian", n_snapshots=1),
        "binary RSS": LocateSettings(mode=args.mode, rss_likelihood="binary", n_snapshots=1),
        REFERENCE: LocateSettings(mode=args.mode, n_snapshots=1),
    }
    if args.mode == "bayes":
        variants[ORACLE] = LocateSettings(mode=args.mode, rss_likelihood="gaussian", n_snapshots=1)
    rows = []
    with tempfile.TemporaryDirectory(prefix="clips-bench-ilc-") as tmp:
        for k, team in enumerate(teams):
            folder = build_team_scenario(Path(tmp) / f"team{k}", team, args.sigma_db, args.seed + k, fp, rssmap, args.alpha_db)
            sc = load_scenario(folder)
            disp = member_displacements(sc)
            exact = {m: truth_displacements(*sc.truth.track(m)) for m in sc.spec.member_names}
            for label, settings in variants.items():
                t0 = time.perf_counter()
                if label == ORACLE:
                    res = run_oracle(sc, settings, disp, rssmap)
                else:
                    res = run_locate(sc, settings, displacements=exact if label == REFERENCE else disp, rssmap=rssmap)
                dt = time.perf_counter() - t0
                for (path, _, _, length), m in zip(team, sc.spec.member_names):
                    s = res.summaries[m]
                    hit = res.timelines[m].truth_to_set_m
                    hit = hit[np.isfinite(hit)] if hit is not None else np.zeros(0)
                    kept = bool(hit[-1] <= 2.0) if hit.size else None
                    rows.append((k, label, m, length, s, dt, kept))
    print()
    print(f"{'team':>4} {'member':<14} {'walk m':>7} | " + " | ".join(f"{v:^27}" for v in variants))
    print(f"{'':>4} {'':<14} {'':>7} | " + " | ".join(f"{'conv. at m':>10} {'med err m':>9} {'final':>6}" for _ in variants))
    by = {(r[0], r[1], r[2]): r[4] for r in rows}
    for k, team in enumerate(teams):
        names = [r[2] for r in rows if r[0] == k and r[1] == "CLIPS"]
        for m, (_, _, _, length) in zip(names, team):
            cells = []
            for lab in variants:
                s = by[(k, lab, m)]
                cells.append(f"{fmt(s.distance_to_converge_m):>10} {fmt(s.median_error_after_convergence_m):>9} {fmt(s.final_error_m):>6}")
            print(f"{k:>4} {m:<14} {length:>7.1f} | " + " | ".join(cells))
    print()
    print(f"{'variant':<15} {'members':>7} {'converged':>9} {'conv<=50m':>9} {'med err<=3m':>11} {'both':>5} {'median conv. m':>14} "
          f"{'median err m':>12} {'end cells':>9} {'truth kept':>10} {'team pass s':>11}")
    for lab in variants:
        ss = [r[4] for r in rows if r[1] == lab]
        conv = [s for s in ss if s.converged]
        fast = [s for s in conv if s.distance_to_converge_m <= GOAL_DISTANCE_M]
        good = [s for s in conv if s.median_error_after_convergence_m is not None and s.median_error_after_convergence_m <= GOAL_ERROR_M]
        both = [s for s in fast if s in good]
        dconv = np.median([s.distance_to_converge_m for s in conv]) if conv else None
        derr = np.median([s.median_error_after_convergence_m for s in conv if s.median_error_after_convergence_m is not None]) if conv else None
        secs = sum({r[0]: r[5] for r in rows if r[1] == lab}.values())
        cells = np.median([s.final_n_candidates for s in ss])
        kept = [r[6] for r in rows if r[1] == lab and r[6] is not None]
        print(f"{lab:<15} {len(ss):>7} {len(conv):>9} {len(fast):>9} {len(good):>11} {len(both):>5} {fmt(dconv):>14} "
              f"{fmt(derr):>12} {cells:>9.0f} {f'{sum(kept)}/{len(kept)}':>10} {secs:>11.1f}")
    print("end cells: median candidate cells left at the end of the walks; truth kept: members whose final candidate set "
          "holds a cell within 2 m of the truth")
    print(f"\ngoal: every member converged within {GOAL_DISTANCE_M:g} m walked and within {GOAL_ERROR_M:g} m (median) after; "
          f"total {time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
