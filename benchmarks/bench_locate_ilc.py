"""Real-data check of `clips locate`: teams of real ILC walks on site2/F4 (benchmark, not a unit test).

    python benchmarks/bench_locate_ilc.py [--teams round-robin|area|both] [--team-size 6] [--sigma-db 5]
                                          [--seed 1] [--all-variants] [--diagnose] [--data FLOOR_DIR]

``--data`` runs the same check on any ILC 2.0 floor folder (``path_data_files/*.txt`` with
waypoints, ``geojson_map.json`` and ``floor_info.json``); the default is site2/F4 below.

Scenario (built in a temporary folder; the shared data is only read, never copied):

* members: real walks of ../shared/data/ilc20/data/site2/F4, each time-shifted so that its first
  waypoint is at t = 0 (``offset_s``): the team starts together.  Two team sets:

  - ``round-robin`` (the issue's first check): the walks >= ``--min-walk-m`` (40 m) long, longest
    first, dealt round-robin into teams of ``--team-size``: team-mates are often 50-150 m apart;
  - ``area`` (a team working in one area): walks that start within ``--join-m`` (5 m) of where
    another ends are one mission of one member (``recording = [..]`` with one ``offset_s`` per
    file, the member standing 5 s between two files); missions >= ``--min-mission-m`` (20 m) are
    grouped, longest first, into teams whose members' paths all come within
    ``--area-radius-m`` (60 m) of each other (complete linkage); teams of 4 to ``--team-size``;
* truth: the waypoints (linearly interpolated between them by the job's error metric);
* floor plan: the GeoJSON (outline minus shops) at 2 m cells;
* beacons: simulated from the truth positions with the path-loss model of the floor plan plus
  N(0, σ²), σ = 5 dB, lost below -95 dBm, a round every 2 s (clips_fusion.demo_scenario.simulate_beacons).

Variants, all on the same scenario, dead reckoning and beacons, none of them told where anybody
starts except the two "+ entry" rows:

* ``CLIPS``: the paper's engine as ``clips locate --engine clips`` runs it (Bayes grid filter, pairwise RSS likelihood
  with beacons not heard as censored evidence, location + feasible-set sharing; converged = 90 %
  of the belief within 3 m, held 3 events);
* ``CLIPS, absence ignored``: the same, but a beacon not heard says nothing (the previous job);
* ``CLIPS, old conv.``: the same with the previous criterion (the 90 % credible cells one
  cluster of RMS spread <= 1.5 m, held 3 events, released above 3 m);
* ``no sharing``, ``DR only``: baselines (no sharing; no RSS at all);
* ``CLIPS, exact DR``: displacements cut from the truth (a perfect dead reckoning): the gap to
  CLIPS is the dead reckoning's share;
* ``oracle peers`` / ``oracle, exact DR``: upper bounds of the sharing — every receiver is told
  each sender's true cell (per-round soft likelihood); diagnostic only, it reads the truth;
* ``joint`` / ``joint, exact DR``: the joint engine (``clips locate``'s default for teams of up to
  8) on the phones' dead reckoning / on displacements cut from the truth; ``joint, at events`` /
  ``joint, exact, at ev.``: the same reporting each member where its last displacement event put it
  (``between_events=False``, the job before the ninth session) instead of where its dead
  reckoning has it at the round (the exact paths are the truth, interpolated linearly);
* ``+ entry of w0`` / ``+ entry, map-matched`` / ``+ entry, exact DR``: extra rows, the team
  leader (member w0) enters at a known point (scenario ``start_xy_m``), with its plain dead
  reckoning, with its dead reckoning matched to the floor plan from the entry point (what
  ``clips locate`` does), or exact; never the headline.

Per member it reports the distance walked to converge (for good) and the median error after
converging.  Goal: every member within 3 m (median) after converging, converged within 50 m walked.
``--diagnose`` prints, with exact dead reckoning, whether the truth is reachable on the map, how
many pairs hear each other, the model's residuals, and how the truth's belief mass and the
credible set evolve with the distance walked.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, replace
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clips_fusion.demo_scenario import simulate_beacons  # noqa: E402
from clips_fusion.locate import LocateSettings, member_dead_reckoning, run_locate  # noqa: E402
from clips_fusion.scenario import TruthLog, beacons_csv_text, load_scenario, scenario_toml_text, truth_csv_text  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "ilc20" / "data" / "site2" / "F4"
GOAL_ERROR_M = 3.0
GOAL_DISTANCE_M = 50.0
REFERENCE = "CLIPS, exact DR"  # reference: the same job fed displacements cut from the truth
ORACLE = "oracle peers"  # upper bound: every sender's true cell is known to the receivers (soft mode)
ORACLE_EXACT = "oracle, exact DR"  # the same with displacements cut from the truth: the bound of RSS + map
OLD = "CLIPS, old conv."  # the job with the previous convergence criterion (spread <= 1.5 m held 3 events)
ENTRY = "+ entry of w0"  # extra: the team leader's entry point is known (scenario start_xy_m)
ENTRY_EXACT = "+ entry, exact DR"  # the same with displacements cut from the truth
JOINT = "joint"  # clips locate --engine joint: joint track hypotheses of the whole team
JOINT_EXACT = "joint, exact DR"  # the same fed displacements cut from the truth
JOINT_ENTRY = "joint + entry, map-m."  # the same with the leader's entry point, map-matched from it
JOINT_PROFILE = "joint, team-out prof."  # the joint engine, each member with a stride profile fitted on the walks outside its team
JOINT_AT_EVENTS = "joint, at events"  # the joint engine reporting each member at its last displacement event (before session 9)
JOINT_EXACT_AT_EVENTS = "joint, exact, at ev."  # the same with displacements cut from the truth


def run_oracle(sc, settings, displacements, rssmap, paths=None):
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
    return locate_team(eng, fp, sc.spec.member_names, disp, rounds, truth=sc.truth, n_snapshots=1, paths=paths)


@dataclass(frozen=True)
class Walk:
    """One real ILC walk: its file, waypoint times (recording clock) and positions, length, recording span."""

    path: Path
    t_s: np.ndarray
    xy_m: np.ndarray
    length_m: float
    rec_t0_s: float
    rec_t1_s: float

    @property
    def stem(self) -> str:
        return self.path.stem[:8]


def check_floor_folder(data: Path) -> str | None:
    """What is missing for ``data`` to be an ILC 2.0 floor folder (None: nothing)."""
    if not data.is_dir():
        return "not a folder"
    missing = [n for n in ("path_data_files", "geojson_map.json") if not (data / n).exists()]
    if missing:
        return f"not an ILC 2.0 floor folder: no {' and no '.join(missing)} in it"
    if not any((data / "path_data_files").glob("*.txt")):
        return "path_data_files/ holds no .txt walk"
    return None


def floor_label(data: Path) -> str:
    """``site2/F4`` for ``.../site2/F4``."""
    return f"{data.parent.name}/{data.name}"


def load_walks(data: Path = DATA) -> list[Walk]:
    """Every walk of the floor ``data`` with at least two waypoints, in file order (a walk that
    cannot be read is skipped with a warning on stderr)."""
    from pdr.errors import ClipsError
    from pdr.formats import load_recording

    out = []
    for p in sorted((Path(data) / "path_data_files").glob("*.txt")):
        try:
            rec = load_recording(p)
        except ClipsError as e:
            print(f"warning: {p}: skipped, it cannot be read ({e})", file=sys.stderr)
            continue
        t, xy = rec.truth.waypoints_t_s, rec.truth.waypoints_xy_m
        if t is None or len(t) < 2:
            continue
        xy = np.asarray(xy, float)
        out.append(Walk(p, np.asarray(t, float), xy, float(np.hypot(*np.diff(xy, axis=0).T).sum()),
                        float(rec.t_start_s), float(rec.t_end_s)))
    return out


def select_walks(min_walk_m: float, walks=None):
    """The walks at least ``min_walk_m`` long, longest first."""
    walks = load_walks() if walks is None else walks
    return sorted((w for w in walks if w.length_m >= min_walk_m), key=lambda w: -w.length_m)


def chain_walks(walks, join_m: float = 5.0) -> list[tuple[Walk, ...]]:
    """Consecutive walks of one surveyor joined into missions: walk b follows walk a when b starts
    within ``join_m`` of where a ends (the nearest such start; longest walks choose first; no
    cycles).  Every walk is in exactly one chain; a chain of one walk is a walk on its own."""
    order = sorted(range(len(walks)), key=lambda i: -walks[i].length_m)
    succ, taken = {}, set()
    for i in order:
        best = None
        for j, b in enumerate(walks):
            if j == i or j in taken:
                continue
            d = float(np.hypot(*(walks[i].xy_m[-1] - b.xy_m[0])))
            if d <= join_m and (best is None or d < best[0]):
                best = (d, j)
        if best is None:
            continue
        k = best[1]  # refuse a cycle: follow k's successors back to i
        while k in succ and k != i:
            k = succ[k]
        if k == i:
            continue
        succ[i] = best[1]
        taken.add(best[1])
    chains = []
    for h in (i for i in range(len(walks)) if i not in taken):
        c = [h]
        while c[-1] in succ:
            c.append(succ[c[-1]])
        chains.append(tuple(walks[i] for i in c))
    return chains


def _dense(xy: np.ndarray, step_m: float = 1.0) -> np.ndarray:
    pts = [xy[:1]]
    for a, b in zip(xy[:-1], xy[1:]):
        n = max(1, int(np.ceil(np.hypot(*(b - a)) / step_m)))
        pts.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.concatenate(pts)


def closest_approach_m(a: tuple[Walk, ...], b: tuple[Walk, ...]) -> float:
    """Smallest distance between the two missions' waypoint polylines (overlapping extent = 0)."""
    pa = _dense(np.concatenate([w.xy_m for w in a]))
    pb = _dense(np.concatenate([w.xy_m for w in b]))
    return float(np.sqrt(((pa[:, None, :] - pb[None, :, :]) ** 2).sum(-1)).min())


def area_teams(chains, radius_m: float, min_mission_m: float, team_size: int, min_team: int = 4):
    """Teams that work in one area: missions (chains) at least ``min_mission_m`` long, longest
    first; each team is seeded with the longest free mission and takes, longest first, every
    mission whose path comes within ``radius_m`` of every member's path (complete linkage), up to
    ``team_size``.  Teams of fewer than ``min_team`` are dropped."""
    free = sorted((c for c in chains if sum(w.length_m for w in c) >= min_mission_m),
                  key=lambda c: -sum(w.length_m for w in c))
    teams = []
    while free:
        team = [free.pop(0)]
        for c in list(free):
            if len(team) < team_size and all(closest_approach_m(c, t) <= radius_m for t in team):
                team.append(c)
                free.remove(c)
        if len(team) >= min_team:
            teams.append(team)
    return teams


def round_robin_teams(walks, min_walk_m: float, team_size: int):
    """The issue's first benchmark: single walks >= ``min_walk_m``, longest first, dealt round-robin."""
    ws = select_walks(min_walk_m, walks)
    n_teams = max(1, len(ws) // team_size)
    return [[(w,) for w in ws[k::n_teams][:team_size]] for k in range(n_teams)]


def mission_length_m(mission) -> float:
    return float(sum(w.length_m for w in mission))


def mission_name(k: int, mission) -> str:
    return f"w{k}_{mission[0].stem}" + (f"+{len(mission) - 1}" if len(mission) > 1 else "")


def build_team_scenario(folder: Path, team, sigma_db: float, seed: int, fp, rssmap, alpha_db: float = 10.0,
                        gap_s: float = 5.0, hold_end_s: float | None = None, profile=None, data: Path = DATA) -> Path:
    """Write scenario.toml, truth.csv and beacons.csv for one team (recordings referenced in place).

    ``team`` is a list of missions (tuples of consecutive walks).  A mission's first waypoint is at
    t = 0 (the team starts together); each further walk's recording starts ``gap_s`` after the
    previous one ends (its own ``offset_s``): the member stands still in between.  The truth is the
    waypoints on the scenario clock.  ``hold_end_s``: members whose mission ends earlier stand at
    their last waypoint (still beaconing) until this time; None = they leave when it ends.
    ``profile``: a :class:`pdr.stride.StrideProfile` written to ``profiles/team.json`` and given
    to every member (``profile = ...``); None = the static stride.
    """
    folder.mkdir(parents=True, exist_ok=True)
    members, tracks, tt, mm, xx = [], {}, [], [], []
    for k, mission in enumerate(team):
        name = mission_name(k, mission)
        recs, offs, t_parts, xy_parts = [], [], [], []
        rec_end = None  # scenario time at which the previous recording ended
        for w in mission:
            # the first walk's first waypoint at t = 0; a further walk's recording starts gap_s after the last one ended
            off = -float(w.t_s[0]) if rec_end is None else rec_end + gap_s - w.rec_t0_s
            recs.append(str(w.path))
            offs.append(off)
            t_parts.append(w.t_s + off)
            xy_parts.append(w.xy_m)
            rec_end = w.rec_t1_s + off
        t_all, xy_all = np.concatenate(t_parts), np.concatenate(xy_parts)
        if hold_end_s is not None and t_all[-1] < hold_end_s:
            t_all, xy_all = np.r_[t_all, hold_end_s], np.vstack([xy_all, xy_all[-1:]])
        members.append({"name": name, "recording": recs if len(recs) > 1 else recs[0],
                        "offset_s": offs if len(offs) > 1 else offs[0],
                        "profile": None if profile is None else "profiles/team.json",
                        # the team leader's known entry point (used only by the ENTRY variant)
                        "start_xy_m": [round(float(v), 3) for v in mission[0].xy_m[0]] if k == 0 else None})
        tracks[name] = (t_all, xy_all)
        tt.append(t_all), mm.extend([name] * len(t_all)), xx.append(xy_all)
    if profile is not None:
        from pdr.stride import save_profile

        save_profile(profile, folder / "profiles" / "team.json")
    rng = np.random.default_rng(seed)
    beacons = simulate_beacons(tracks, fp, rssmap, rng, tx_power_dbm=20.0, sigma_db=sigma_db, period_s=2.0)
    truth = TruthLog(np.concatenate(tt), np.array(mm, dtype=object), np.concatenate(xx))
    (folder / "beacons.csv").write_text(beacons_csv_text(beacons))
    (folder / "truth.csv").write_text(truth_csv_text(truth))
    top = {
        "name": folder.name,
        "floorplan": str(Path(data) / "geojson_map.json"),
        "cell_m": 2.0,
        "tx_power_dbm": 20.0,
        "alpha_db": float(alpha_db),
        "round_s": 1.0,
        "beacons": "beacons.csv",
        "truth": "truth.csv",
    }
    (folder / "scenario.toml").write_text(scenario_toml_text(top, members))
    return folder


def truth_path(t_s: np.ndarray, xy_m: np.ndarray):
    """Reference only: the truth as the dead-reckoned path of :func:`truth_displacements` (from
    (0, 0), linear between the waypoints)."""
    from pdr.displacement import WalkedPath

    return WalkedPath(np.asarray(t_s, float), np.asarray(xy_m, float) - np.asarray(xy_m, float)[0], max_step_s=None)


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


OLD_CRITERION = dict(converge_rule="spread", converge_radius_m=1.5, converge_hold=3, release_radius_m=3.0)


ENTRY_MAP = "+ entry, map-matched"  # the entry member dead-reckoned on the floor plan from its entry point
UNHEARD_OFF = "CLIPS, absence ignored"  # the job without the censored (not-heard) likelihood


def make_variants(mode: str, extra: bool) -> dict:
    """The job's settings and its baselines, all on the same scenario, dead reckoning and beacons.

    Every variant but ENTRY ignores the known entry point (``use_entry_points=False``): the
    headline figures never know where anybody starts."""
    base = dict(mode=mode, n_snapshots=1, use_entry_points=False, engine="clips")
    v = {
        "CLIPS": LocateSettings(**base),
        OLD: LocateSettings(**{**base, **OLD_CRITERION}),
        UNHEARD_OFF: LocateSettings(**base, use_unheard=False),
        "no sharing": LocateSettings(**base, share_locations=False, share_feasible=False),
        "DR only": LocateSettings(**base, use_rss=False),
    }
    if extra:
        v["per-round soft"] = LocateSettings(**base, rss_likelihood="gaussian")
        v["binary RSS"] = LocateSettings(**base, rss_likelihood="binary")
    v[REFERENCE] = LocateSettings(**base)
    if mode == "bayes":
        v[ORACLE] = LocateSettings(**base, rss_likelihood="gaussian")
        v[ORACLE_EXACT] = LocateSettings(**base, rss_likelihood="gaussian")
    v[ENTRY] = LocateSettings(**{**base, "use_entry_points": True})
    v[ENTRY_MAP] = LocateSettings(**{**base, "use_entry_points": True})
    v[ENTRY_EXACT] = LocateSettings(**{**base, "use_entry_points": True})
    v[JOINT] = LocateSettings(**{**base, "engine": "joint"})
    v[JOINT_EXACT] = LocateSettings(**{**base, "engine": "joint"})
    v[JOINT_ENTRY] = LocateSettings(**{**base, "use_entry_points": True, "engine": "joint"})
    v[JOINT_PROFILE] = LocateSettings(**{**base, "engine": "joint"})
    v[JOINT_AT_EVENTS] = LocateSettings(**{**base, "engine": "joint", "between_events": False})
    v[JOINT_EXACT_AT_EVENTS] = LocateSettings(**{**base, "engine": "joint", "between_events": False})
    return v


def team_out_profile(team, walks):
    """A stride profile fitted (:func:`pdr.calibration.calibrate_profile`, every waypoint segment) on
    the walks of the floor that are not in ``team``: what the team's members would have calibrated
    beforehand on other walks of the same phones and walkers, without the walks they are judged on."""
    from pdr.calibration import calibrate_profile
    from pdr.formats import load_recording

    used = {w.path for mission in team for w in mission}
    profile, _ = calibrate_profile([load_recording(w.path) for w in walks if w.path not in used], name="team-out")
    return profile


def smoothed_error_after_m(track, t_converged_s, truth):
    """Median error of a member's smoothed track (clips locate's smoothed.csv) from the moment it
    converged online; None without a track or a convergence.  The issue's goal read offline: the
    analyst looks at the smoothed track, and converging online says from when it is trusted."""
    from clips_fusion.locate import smoothed_errors_m

    if track is None or t_converged_s is None:
        return None
    e = smoothed_errors_m(track, truth)[track.t_s >= t_converged_s]
    e = e[np.isfinite(e)]
    return float(np.median(e)) if e.size else None


def run_team_set(label: str, teams, variants, args, fp, rssmap, tmp: Path, seed0: int):
    """Run every variant on every team; returns rows (team, variant, member, length, summary, seconds, kept)."""
    rows = []
    for k, team in enumerate(teams):
        folder = build_team_scenario(tmp / f"{label}{k}", team, args.sigma_db, seed0 + k, fp, rssmap, args.alpha_db,
                                     hold_end_s=args.hold_end_s, data=args.data)
        sc = load_scenario(folder)
        disp = member_dead_reckoning(sc)
        disp_prof = None
        if JOINT_PROFILE in variants:  # the same beacons (same seed), the members given a stride profile
            folder_p = build_team_scenario(tmp / f"{label}{k}p", team, args.sigma_db, seed0 + k, fp, rssmap, args.alpha_db,
                                           hold_end_s=args.hold_end_s, profile=team_out_profile(team, args.walks),
                                           data=args.data)
            disp_prof = member_dead_reckoning(load_scenario(folder_p))
        disp_map = member_dead_reckoning(sc, map_entry=True) if {ENTRY_MAP, JOINT_ENTRY} & set(variants) else None
        exact = ({m: truth_displacements(*sc.truth.track(m)) for m in sc.spec.member_names},
                 {m: truth_path(*sc.truth.track(m)) for m in sc.spec.member_names})
        for vlabel, settings in variants.items():
            t0 = time.perf_counter()
            if vlabel in (ORACLE, ORACLE_EXACT):
                use = exact if vlabel == ORACLE_EXACT else disp
                res = run_oracle(sc, settings, use[0], rssmap, paths=use[1])
            else:
                use = (exact if vlabel in (REFERENCE, ENTRY_EXACT, JOINT_EXACT, JOINT_EXACT_AT_EVENTS)
                       else disp_map if vlabel in (ENTRY_MAP, JOINT_ENTRY) else disp_prof if vlabel == JOINT_PROFILE else disp)
                res = run_locate(sc, settings, displacements=use[0], paths=use[1], rssmap=rssmap)
            dt = time.perf_counter() - t0
            for mission, m in zip(team, sc.spec.member_names):
                s = res.summaries[m]
                hit = res.timelines[m].truth_to_set_m
                hit = hit[np.isfinite(hit)] if hit is not None else np.zeros(0)
                kept = bool(hit[-1] <= 2.0) if hit.size else None
                rows.append((k, vlabel, m, mission_length_m(mission), s, dt, kept,
                             smoothed_error_after_m(res.smoothed.get(m), s.t_converged_s, sc.truth)))
    return rows


def print_tables(title: str, teams, variants, rows) -> None:
    print(f"\n== {title}")
    for k, team in enumerate(teams):
        print(f"team {k}: " + ", ".join(f"{mission_name(i, m)} {mission_length_m(m):.0f} m" for i, m in enumerate(team)))
    print()
    print("per member and variant: distance walked when it converged for good (m) / median error after (m) / final error (m)"
          " / median error of the smoothed track over the whole walk (m; joint engine)")
    print(f"{'team':>4} {'member':<16} {'walk m':>6} | " + " | ".join(f"{v[:23]:^23}" for v in variants))
    by = {(r[0], r[1], r[2]): r[4] for r in rows}
    for k, team in enumerate(teams):
        for i, mission in enumerate(team):
            m = mission_name(i, mission)
            cells = []
            for lab in variants:
                s = by[(k, lab, m)]
                cells.append(f"{fmt(s.distance_to_converge_m, 0):>5}/{fmt(s.median_error_after_convergence_m):>5}/"
                             f"{fmt(s.final_error_m):>5}/{fmt(s.median_smoothed_error_m):>5}")
            print(f"{k:>4} {m:<16} {mission_length_m(mission):>6.0f} | " + " | ".join(cells))
    print()
    print(f"{'variant':<23} {'members':>7} {'converged':>9} {'conv<=50m':>9} {'med err<=3m':>11} {'both':>5} {'median conv. m':>14} "
          f"{'median err m':>12} {'end cells':>9} {'truth kept':>10} {'team pass s':>11} {'smoothed<=3m':>12} {'smoothed m':>10} {'both, smoothed after':>20}")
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
        sm = [s.median_smoothed_error_m for s in ss if s.median_smoothed_error_m is not None]
        sm_good = f"{sum(e <= GOAL_ERROR_M for e in sm)}/{len(sm)}" if sm else "-"
        both_sm = sum(r[4].converged and r[4].distance_to_converge_m <= GOAL_DISTANCE_M and r[7] is not None
                      and r[7] <= GOAL_ERROR_M for r in rows if r[1] == lab)
        print(f"{lab:<23} {len(ss):>7} {len(conv):>9} {len(fast):>9} {len(good):>11} {len(both):>5} {fmt(dconv):>14} "
              f"{fmt(derr):>12} {cells:>9.0f} {f'{sum(kept)}/{len(kept)}':>10} {secs:>11.1f} {sm_good:>12} "
              f"{fmt(np.median(sm) if sm else None):>10} {both_sm:>20}")
    print("end cells: median candidate cells left at the end of the walks; truth kept: members whose final candidate set "
          "holds a cell within 2 m of the truth; smoothed: members whose smoothed track (clips locate's smoothed.csv, "
          "the whole mission's evidence) has a median error <= 3 m over the whole walk, and the median of those errors; "
          "both, smoothed after: converged within 50 m and the smoothed track's median error from then on <= 3 m")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=None,
                    help="an ILC 2.0 floor folder (path_data_files/*.txt, geojson_map.json, floor_info.json): "
                         "any site and floor (default: ../shared/data/ilc20/data/site2/F4 beside the checkout)")
    ap.add_argument("--teams", default="both", choices=("round-robin", "area", "both"),
                    help="round-robin: the issue's first teams (single walks >= --min-walk-m dealt round-robin); "
                         "area: teams of missions in one area (default: both)")
    ap.add_argument("--team-size", type=int, default=6)
    ap.add_argument("--min-walk-m", type=float, default=40.0, help="round-robin teams: shortest walk used")
    ap.add_argument("--join-m", type=float, default=5.0, help="area teams: walks that start within this of where "
                    "another ends are one mission")
    ap.add_argument("--area-radius-m", type=float, default=60.0, help="area teams: largest closest approach of two members' paths")
    ap.add_argument("--min-mission-m", type=float, default=20.0, help="area teams: shortest mission used")
    ap.add_argument("--hold-end-s", type=float, default=None,
                    help="members whose walk ends earlier stand at their last waypoint, beaconing, until then (default: they leave)")
    ap.add_argument("--sigma-db", type=float, default=5.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--mode", default="bayes", choices=("bayes", "hard"))
    ap.add_argument("--alpha-db", type=float, default=10.0, help="RSS matching slack (default 10 dB, the scenario's)")
    ap.add_argument("--all-variants", action="store_true", help="also the per-round soft and binary RSS variants")
    ap.add_argument("--diagnose", action="store_true", help="print the exact-DR diagnostics of every team instead")
    ap.add_argument("--engine-options", default="{}", help="JSON: extra TeamLocalizer keywords for every variant (experiments)")
    ap.add_argument("--joint-options", default="{}", help="JSON: JointParams keywords for the joint variants (experiments)")
    ap.add_argument("--variants", default=None, help="semicolon-separated subset of the variants to run")
    args = ap.parse_args(argv)
    if args.data is None:
        if not DATA.exists():
            print(f"skipped: {DATA} is absent (the real data lives in ../shared/data beside a checkout)")
            return 0
        args.data = DATA
    problem = check_floor_folder(args.data)
    if problem:
        print(f"error: {args.data}: {problem}; give --data an ILC 2.0 floor folder such as .../site2/F4", file=sys.stderr)
        return 2
    warnings.simplefilter("ignore")
    from clips_fusion.floorplan import load_floorplan
    from clips_fusion.rssmap import cached_rssmap

    t_start = time.perf_counter()
    from pdr.errors import ClipsError

    walks = load_walks(args.data)
    try:
        fp = load_floorplan(args.data / "geojson_map.json", cell_m=2.0)
    except ClipsError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    rssmap = cached_rssmap(fp)
    sets = []
    if args.teams in ("round-robin", "both"):
        sets.append(("round-robin", f"round-robin teams: the {len(select_walks(args.min_walk_m, walks))} single walks >= "
                     f"{args.min_walk_m:g} m dealt into teams of {args.team_size}",
                     round_robin_teams(walks, args.min_walk_m, args.team_size)))
    if args.teams in ("area", "both"):
        chains = chain_walks(walks, args.join_m)
        teams = area_teams(chains, args.area_radius_m, args.min_mission_m, args.team_size)
        sets.append(("area", f"area teams: missions (walks joined within {args.join_m:g} m) >= {args.min_mission_m:g} m whose "
                     f"paths come within {args.area_radius_m:g} m of each other, teams of 4..{args.team_size}", teams))
    kept_sets = []
    for label, title, teams in sets:  # a team needs two members; a small floor may give fewer
        kept = [t for t in teams if len(t) >= 2]
        notes = ([f"{len(teams) - len(kept)} team(s) of fewer than 2 members dropped"] if len(kept) < len(teams) else []) \
            + (["no team can be formed on this floor"] if not kept else [])
        if notes:
            print(f"note: {title}: {'; '.join(notes)}", file=sys.stderr)
        if kept:
            kept_sets.append((label, title, kept))
    sets = kept_sets
    if not sets:
        print(f"error: {args.data}: too few walks with waypoints for a team of two (round-robin: walks >= "
              f"{args.min_walk_m:g} m; area: missions >= {args.min_mission_m:g} m); lower --min-walk-m or --min-mission-m",
              file=sys.stderr)
        return 2
    print(f"ILC {floor_label(args.data)}: {len(walks)} walks; floor plan {fp.shape[1]} x {fp.shape[0]} cells, {fp.n_accessible} accessible; "
          f"beacons N(0, {args.sigma_db:g} dB)")
    variants = make_variants(args.mode, args.all_variants)
    extra = json.loads(args.engine_options)
    if extra:
        variants = {k: replace(v, engine_options={**v.engine_options, **extra}) if v.engine == "clips" else v
                    for k, v in variants.items()}
    joint_extra = json.loads(args.joint_options)
    if joint_extra:
        variants = {k: replace(v, engine_options={**v.engine_options, **joint_extra}) if v.engine == "joint" else v
                    for k, v in variants.items()}
    if args.variants:
        keep = [v.strip() for v in args.variants.split(";")]
        unknown = [v for v in keep if v not in make_variants(args.mode, True)]
        if unknown:
            ap.error(f"--variants: no variant named {', '.join(map(repr, unknown))}; the variants (separated by "
                     f"';'): {'; '.join(make_variants(args.mode, True))}")
        variants = {k: v for k, v in variants.items() if k in keep}
    args.extra_engine_options = extra
    args.walks = walks
    with tempfile.TemporaryDirectory(prefix="clips-bench-ilc-") as tmp:
        for k, (label, title, teams) in enumerate(sets):
            if args.diagnose:
                diagnose(label, title, teams, args, fp, rssmap, Path(tmp))
                continue
            rows = run_team_set(label, teams, variants, args, fp, rssmap, Path(tmp), args.seed + 100 * k)
            print_tables(title, teams, variants, rows)
    print(f"\ngoal: every member converged within {GOAL_DISTANCE_M:g} m walked and within {GOAL_ERROR_M:g} m (median) after; "
          f"total {time.perf_counter() - t_start:.0f} s")
    return 0


def _truth_path_blocked(fp, xy_m: np.ndarray) -> tuple[int, int]:
    """(waypoints on no accessible cell, waypoint legs whose straight line crosses a non-accessible cell)."""
    from clips_fusion.candidates import segment_cells
    from clips_fusion.floorplan import ACCESSIBLE

    off = int((fp.cell_index_at_xy(xy_m) < 0).sum())
    rc = fp.xy_to_rc(xy_m) if hasattr(fp, "xy_to_rc") else None
    blocked = 0
    for a, b in zip(rc[:-1], rc[1:]):
        cells = segment_cells(a, b)
        inside = (cells[:, 0] >= 0) & (cells[:, 0] < fp.shape[0]) & (cells[:, 1] >= 0) & (cells[:, 1] < fp.shape[1])
        if not inside.all() or (fp.grid[cells[:, 0], cells[:, 1]] != ACCESSIBLE).any():
            blocked += 1
    return off, blocked


def diagnose(label, title, teams, args, fp, rssmap, tmp: Path) -> None:
    """Exact-DR diagnostics: is the truth reachable on the map, how many pairs hear each other,
    how well the model explains the beacons, and how the truth's belief mass and the credible set
    evolve with the distance walked (walk-only belief and the job's belief)."""
    from clips_fusion.locate import inflate_dr_covariance, make_engine, merge_events
    from clips_fusion.scenario import group_rounds

    print(f"\n== diagnostics (displacements cut from the truth): {title}")
    xy = fp.cell_xy_m
    marks = (10, 20, 30, 50, 75, 100, 150, 200)
    for k, team in enumerate(teams):
        folder = build_team_scenario(tmp / f"diag-{label}{k}", team, args.sigma_db, args.seed + k, fp, rssmap,
                                     args.alpha_db, hold_end_s=args.hold_end_s, data=args.data)
        sc = load_scenario(folder)
        names = sc.spec.member_names
        settings = LocateSettings(engine="clips", mode=args.mode, n_snapshots=1, engine_options=args.extra_engine_options)
        exact = {m: inflate_dr_covariance(truth_displacements(*sc.truth.track(m)), settings.heading_sigma_deg,
                                          settings.stride_sigma_frac) for m in names}
        print(f"\nteam {k}")
        for m in names:
            off, blocked = _truth_path_blocked(fp, sc.truth.track(m)[1])
            print(f"  {m:<16} waypoints on no accessible cell: {off}; waypoint legs crossing a non-accessible cell: {blocked}")
        rounds = group_rounds(sc.beacons, sc.spec.tx_power_dbm, sc.spec.round_s)
        # links per round, link distances, and the model's residuals at the truth
        n_links, dist, res_now = [], [], []
        for r in rounds:
            n = 0
            for j, row in r.pathloss_db.items():
                for i, m_db in row.items():
                    a, b = sc.truth.at(i, [r.t_s])[0], sc.truth.at(j, [r.t_s])[0]
                    if not (np.isfinite(a).all() and np.isfinite(b).all()):
                        continue
                    n += 1
                    ca, cb = fp.cell_index_at_xy(np.array([a, b]))
                    if ca >= 0 and cb >= 0:
                        res_now.append(m_db - float(rssmap.pathloss_db(ca, cb)))
                    dist.append(float(np.hypot(*(a - b))))
            n_links.append(n)
        res_now, dist = np.asarray(res_now), np.asarray(dist)
        present = len(names) * (len(names) - 1)
        print(f"  {len(rounds)} rounds; links heard per round: median {np.median(n_links):.0f} of {present} "
              f"(q10 {np.quantile(n_links, 0.1):.0f}, q90 {np.quantile(n_links, 0.9):.0f}); link distance median "
              f"{np.median(dist):.0f} m (q10 {np.quantile(dist, 0.1):.0f}, q90 {np.quantile(dist, 0.9):.0f}); "
              f"model residual at the true cells: mean {res_now.mean():+.2f} dB, sd {res_now.std():.2f} dB "
              f"(heard beacons only: the censoring at -95 dBm biases the mean)")
        eng = make_engine(fp, rssmap, sc.spec.alpha_db, names, settings)
        logs = {m: [] for m in names}
        for t, kind, who, pay in merge_events(exact, rounds):
            if kind == 0:
                eng.displacement(who, pay)
                touched = [who]
            else:
                eng.beacon_round(t, pay.pathloss_db)
                touched = [m for m in names if m in pay.pathloss_db]
            for m in touched:
                p = sc.truth.at(m, [t])[0]
                if not np.isfinite(p).all():
                    continue
                near = np.hypot(*(xy - p).T) <= 1.5 * fp.cell_m
                st = eng.state(m)
                mem = eng._members[m]  # noqa: SLF001 (benchmark diagnostic)
                w = mem.cands.weights
                wdr = mem.dr.weights if mem.dr is not None else w
                logs[m].append((st.distance_walked_m, float(w[near].sum()), float(wdr[near].sum()), st.n_candidates,
                                st.n_components, st.spread_m, float(w.max())))
        print(f"  truth mass = belief within {1.5 * fp.cell_m:g} m of the truth (job / walk-only); set = 90 % credible cells, "
              "comp = its clusters, spread = its RMS spread m")
        for m in names:
            L = np.array(logs[m])
            parts = []
            for d in marks:
                sel = L[L[:, 0] <= d + 1e-9]
                if d > L[-1, 0] + 2.0 or not len(sel):
                    break
                r = sel[-1]
                parts.append(f"{d:>3} m: {r[1]:.2f}/{r[2]:.2f} set {r[3]:.0f} comp {r[4]:.0f} spr {r[5]:.1f}")
            r = L[-1]
            parts.append(f"end {r[0]:.0f} m: {r[1]:.2f}/{r[2]:.2f} set {r[3]:.0f} comp {r[4]:.0f} spr {r[5]:.1f}")
            print(f"  {m:<16} " + " | ".join(parts))
        low = [(m, float(np.array(logs[m])[:, 1].min())) for m in names]
        print("  lowest job truth mass over the walk: " + ", ".join(f"{m} {v:.1e}" for m, v in low))


if __name__ == "__main__":
    sys.exit(main())
