"""Generalisation of `clips locate`: synthetic teams on floors, phones and team sizes that are NOT the demo.

    python benchmarks/bench_locate_synth.py                 # the full design (~15 min on 2 cores)
    python benchmarks/bench_locate_synth.py --quick         # a subset (~2 min)
    python benchmarks/bench_locate_synth.py --floors hall,lwing --seeds 1,2 --jobs 2
    python benchmarks/bench_locate_synth.py --quick --members   # + the per-member table
    python benchmarks/bench_locate_synth.py --quick --figures /tmp/synth_fail   # PNGs of failing cases
    python benchmarks/bench_locate_synth.py --quick --extra     # + heading σ 30° and exact-DR diagnostics
    python benchmarks/bench_locate_synth.py --quick --variants joint --joint-options '{"coarse_pairs": true}'
                                                            # one variant, with JointParams changed (experiments)

Every scenario is made by :func:`clips_fusion.demo_scenario.build_demo_scenario` (room-to-room
routes, the project's gait synthesizer, phone files written and read back, beacons from the
path-loss model + N(0, σ²) lost below -95 dBm) in a temporary folder; nothing from ../shared.

Floors (2 m cells): the bundled building48, corridors48 and building100, and three generated here
as text grids in the temporary folder (never bundled):

* ``hall``: an open-plan hall (96 x 52 m) with 1-cell pillars every 10 m and a row of meeting
  rooms on its north side: few walls to stop a wrong hypothesis;
* ``lwing``: an L-shaped office wing, a 2-cell corridor down each arm with equal 4 x 4-cell rooms
  on both sides, every door in the same place (look-alike, near-symmetric layout);
* ``hospital``: a 260 m corridor with equal rooms on both sides and two open bays (a 1-D floor).

Phones (``DemoConfig`` fields): *realistic* = placements cycling hand / pocket / bag / swinging,
a constant heading offset per member drawn from ±U(0, 30°) (the compass reads rotated), and a
stride profile ±U(0, 5 %) off (the profile of a different walker); *ideal* = in the hand, no
offset, exact profile (the same routes and beacons: only the phones differ).

Cases: per floor, a team of 4 (σ 5 dB) with realistic phones, the same team with ideal phones,
and the same with a known entry point of the first member (scenario ``start_xy_m``; ``clips
locate`` places it there and map-matches its dead reckoning); on building48 and lwing also team
sizes 3, 6, 8, σ 3 / 7 dB, and one phone trouble at a time (heading offsets only, placements
only, stride errors only).  Walk lengths 100-200 m, speeds 0.9-1.6 m/s, drawn per case; the
routes, speeds and beacons of a case depend on its floor, team size, σ and seed only, so the
phone variants of one case share them exactly.

Variants on every case (the same scenario, dead reckoning and beacons): ``CLIPS`` as
``clips locate --engine clips`` runs it (:class:`~clips_fusion.locate.LocateSettings`, entry points
used when the scenario has them), and the baselines ``no sharing`` (no location / feasible-set
sharing) and ``DR only`` (no RSS: dead-reckoning-only elimination on the map), as in
benchmarks/bench_locate_ilc.py.

``--extra`` adds diagnostics (not baselines): ``CLIPS, heading σ 30°`` (the dead-reckoning model
of the engine widened, settings only), ``CLIPS, snapped DR`` (every step heading snapped to the
plan's axes when within 35°, :func:`pdr.pipeline.run_pdr`'s ``corridor_dirs_deg``; the synthetic
routes are axis-aligned grid paths, which flatters snapping: check it on real walks too) and
``CLIPS, exact DR`` (displacements cut from the truth: what is left is the map's and the beacons').

Per member: distance walked when it converged for good (m), median error after converging (m),
final error (m).  Per case and variant: converged members, converged within 50 m, median error
<= 3 m after converging, both (the issue's goal), and the median final error.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one BLAS thread per worker: --jobs processes share the cores

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))  # bench_locate_ilc.truth_displacements for --extra

GOAL_ERROR_M = 3.0
GOAL_DISTANCE_M = 50.0
BUNDLED = ("building48", "corridors48", "building100")
GENERATED = ("hall", "lwing", "hospital")
ALL_FLOORS = BUNDLED + GENERATED
VARIANTS = ("CLIPS", "joint", "no sharing", "DR only")
EXTRA_VARIANTS = ("CLIPS, heading σ 30°", "CLIPS, snapped DR", "CLIPS, exact DR", "joint at events")  # --extra: diagnostics
SNAP_DIRS_DEG = (0.0, 90.0)  # the grid's axes: every bundled and generated plan is axis-aligned
SNAP_MAX_DEG = 35.0
REALISTIC_PLACEMENTS = ("hand", "pocket", "bag", "swinging")

# ----------------------------------------------------------------------------- generated floors

O, A, W = "0", "1", "W"


def _walled(n_rows: int, n_cols: int) -> np.ndarray:
    g = np.full((n_rows, n_cols), O, dtype="<U1")
    g[1:-1, 1:-1] = W
    return g


def hall_grid() -> np.ndarray:
    """Open-plan hall 48 x 26 cells inside the walls, 1-cell pillars every 5 cells, 6 meeting rooms north."""
    n_rows, n_cols = 30, 50
    g = _walled(n_rows, n_cols)
    g[9:n_rows - 2, 2:n_cols - 2] = A  # the hall (rows 9..27)
    for r in range(13, n_rows - 3, 5):
        for c in range(6, n_cols - 3, 5):
            g[r, c] = W  # pillars
    # meeting rooms rows 2..7, separated by walls, a door onto the hall (row 8 is their south wall)
    edges = np.linspace(2, n_cols - 2, 7).astype(int)
    for k, (c0, c1) in enumerate(zip(edges[:-1], edges[1:])):
        g[2:8, c0:c1 - 1] = A
        g[8, c0 + 2 + (k % 3)] = A  # door
    return g


def _double_loaded(g: np.ndarray, r_corr: int, c0: int, c1: int, room_w: int = 4, room_d: int = 4) -> None:
    """An east-west corridor (rows r_corr, r_corr + 1; cols c0..c1-1) with equal rooms on both sides,
    each with its door in the same place (the room's second column)."""
    g[r_corr:r_corr + 2, c0:c1] = A
    for c in range(c0, c1 - room_w + 1, room_w + 1):
        g[r_corr - 1 - room_d:r_corr - 1, c:c + room_w] = A  # north room
        g[r_corr - 1, c + 1] = A
        g[r_corr + 3:r_corr + 3 + room_d, c:c + room_w] = A  # south room
        g[r_corr + 2, c + 1] = A


def lwing_grid() -> np.ndarray:
    """L-shaped office: a 76-cell east-west arm and a 60-cell north-south arm, equal rooms both sides."""
    n_rows, n_cols = 72, 80
    g = np.full((n_rows, n_cols), O, dtype="<U1")
    # east-west arm along the south: rows 58..70
    g[57:71, 1:79] = W
    _double_loaded(g, 63, 2, 78)
    # north-south arm along the west: cols 1..14, built as the transposed east-west helper
    arm = np.full((14, 58), W, dtype="<U1")
    _double_loaded(arm, 6, 1, 57)
    g[1:59, 1:15] = np.where(arm.T[:58, :14] == A, A, np.where(g[1:59, 1:15] == A, A, W))
    g[57:63, 7:9] = A  # join the two corridors at the corner
    # cut anything not reachable from the corridors into walls
    from scipy import ndimage

    lab, _ = ndimage.label(g == A)
    main = lab[64, 40]
    g[(g == A) & (lab != main)] = W
    return g


def hospital_grid() -> np.ndarray:
    """A 130-cell (260 m) corridor, equal rooms both sides, two open bays (nurse stations)."""
    n_rows, n_cols = 16, 132
    g = _walled(n_rows, n_cols)
    _double_loaded(g, 7, 2, 130)
    for c0 in (40, 90):  # open bays: rooms merged with the corridor
        g[2:7, c0:c0 + 9] = A
    return g


GENERATORS = {"hall": hall_grid, "lwing": lwing_grid, "hospital": hospital_grid}


def run_jobs(fn, jobs, n_jobs: int, label_of, seconds_of) -> dict:
    """``{k: fn(jobs[k])}``, in ``n_jobs`` forked processes (or this one), printing each finished job's
    ``label_of(k)`` and ``seconds_of(result)`` on stderr (the team benchmarks' progress)."""
    out = {}
    if n_jobs > 1:
        import multiprocessing as mp

        with mp.get_context("fork").Pool(n_jobs) as pool:
            for k, res in enumerate(pool.imap(fn, jobs)):
                out[k] = res
                print(f"  {label_of(k)}: {seconds_of(res):.0f} s", file=sys.stderr, flush=True)
    else:
        for k, job in enumerate(jobs):
            out[k] = fn(job)
            print(f"  {label_of(k)}: {seconds_of(out[k]):.0f} s", file=sys.stderr, flush=True)
    return out


def write_generated_floors(folder: Path) -> dict[str, Path]:
    """Write the generated floors as text grids; returns name -> path."""
    from pdr.atomic import atomic_write_text

    out = {}
    for name, make in GENERATORS.items():
        g = make()
        text = f"# {name}: generated by benchmarks/bench_locate_synth.py (not bundled)\n" + "\n".join("".join(r) for r in g) + "\n"
        out[name] = atomic_write_text(folder / f"{name}.txt", text)
    return out


def floor_path(name: str, generated: dict[str, Path]) -> str:
    return str(generated[name]) if name in generated else f"{name}.txt"


# ----------------------------------------------------------------------------- cases


@dataclass(frozen=True)
class Case:
    """One scenario: floor, team, beacon noise, phones, entry point, seed."""

    floor: str
    n_members: int
    sigma_db: float
    phones: str  # "realistic", "ideal", or one trouble alone: "offset", "placement", "stride"
    entry: bool
    seed: int
    group: str = "floors"  # which table it belongs to

    @property
    def label(self) -> str:
        return (f"{self.floor} n={self.n_members} σ={self.sigma_db:g} {self.phones}"
                + (" +entry" if self.entry else "") + f" s{self.seed}")


def design(floors, seeds, quick: bool) -> list[Case]:
    """The case list (a design, not the product grid; see the module docstring)."""
    cases = []
    for s in seeds:
        for f in floors:
            cases.append(Case(f, 4, 5.0, "realistic", False, s))
            cases.append(Case(f, 4, 5.0, "ideal", False, s))
            cases.append(Case(f, 4, 5.0, "realistic", True, s))
        if quick:
            continue
        for f in ("building48", "lwing"):
            if f not in floors:
                continue
            for n in (3, 6, 8):
                cases.append(Case(f, n, 5.0, "realistic", False, s, group="team size"))
            for sig in (3.0, 7.0):
                cases.append(Case(f, 4, sig, "realistic", False, s, group="beacon noise"))
            for ph in ("offset", "placement", "stride"):
                cases.append(Case(f, 4, 5.0, ph, False, s, group="one phone trouble at a time"))
    return cases


def case_config(case: Case, generated: dict[str, Path]):
    """The DemoConfig of a case; walk length, speeds and phone trouble drawn from its own seed."""
    from clips_fusion.demo_scenario import DemoConfig

    rng = np.random.default_rng([case.seed, case.n_members, int(case.sigma_db * 10), ALL_FLOORS.index(case.floor)])
    walk_m = float(rng.uniform(100.0, 200.0))
    lo = float(rng.uniform(0.9, 1.3))
    speeds = (lo, min(1.6, lo + 0.3))
    offsets = tuple(float(v) for v in rng.uniform(0, 30, case.n_members) * rng.choice((-1.0, 1.0), case.n_members))
    strides = tuple(float(v) for v in rng.uniform(-0.05, 0.05, case.n_members))
    common = dict(n_members=case.n_members, seed=1000 + case.seed, floorplan=floor_path(case.floor, generated),
                  walk_m=walk_m, speed_mps=speeds, sigma_db=case.sigma_db,
                  entry_members=(0,) if case.entry else ())
    realistic = case.phones == "realistic"
    return DemoConfig(**common,
                      placements=REALISTIC_PLACEMENTS if realistic or case.phones == "placement" else ("hand",),
                      heading_offsets_deg=offsets if realistic or case.phones == "offset" else None,
                      stride_errors_frac=strides if realistic or case.phones == "stride" else (0.0,))


JOINT_OPTIONS: dict = {}  # --joint-options: JointParams keywords of the "joint" variant (experiments)


def variant_settings(names=VARIANTS):
    """The settings of each variant (``names`` picks them, in order)."""
    from clips_fusion.locate import LocateSettings

    base = dict(n_snapshots=4, engine="clips")
    all_ = {
        "CLIPS": LocateSettings(**base),
        # clips locate --engine joint: joint track hypotheses (start, compass offset) of the team
        "joint": LocateSettings(**{**base, "engine": "joint"}, engine_options=dict(JOINT_OPTIONS)),
        # the same reporting each member at its last displacement event (the job before session 9)
        "joint at events": LocateSettings(**{**base, "engine": "joint", "between_events": False},
                                          engine_options=dict(JOINT_OPTIONS)),
        "no sharing": LocateSettings(**base, share_locations=False, share_feasible=False),
        "DR only": LocateSettings(**base, use_rss=False),
        # the dead-reckoning model widened to cover a constant compass offset (settings only)
        "CLIPS, heading σ 30°": LocateSettings(**base, heading_sigma_deg=30.0),
        # dead reckoning with every step heading snapped to the plan's axes (pdr.pipeline.run_pdr's
        # corridor_dirs_deg, max_snap_deg = 35°): a PDR option `clips locate` does not use today
        "CLIPS, snapped DR": LocateSettings(**base),
        # displacements cut from the truth (a perfect dead reckoning): the phones' share of the error
        "CLIPS, exact DR": LocateSettings(**base),
    }
    return {k: all_[k] for k in names}


@dataclass(frozen=True)
class MemberRow:
    case: Case
    variant: str
    member: str
    placement: str
    heading_offset_deg: float
    stride_error_frac: float
    walked_m: float
    conv_m: float | None
    med_err_m: float | None
    final_err_m: float | None
    truth_kept: bool | None
    smooth_err_m: float | None = None  # median error of the smoothed track over the whole walk (joint engine)


def run_case(args) -> tuple[list[MemberRow], dict]:
    """Build one case's scenario, run every variant; returns member rows and case facts."""
    case, generated, tmp, fig_dir, variants = args
    warnings.simplefilter("ignore")
    from clips_fusion.demo_scenario import build_demo_scenario
    from clips_fusion.locate import member_dead_reckoning, run_locate
    from clips_fusion.rssmap import cached_rssmap
    from clips_fusion.scenario import group_rounds, load_scenario

    t0 = time.perf_counter()
    cfg = case_config(case, generated)
    folder = Path(tmp) / case.label.replace(" ", "_").replace("σ=", "s").replace("+", "")
    build_demo_scenario(folder, cfg)
    sc = load_scenario(folder)
    rssmap = cached_rssmap(sc.floorplan)
    disp, paths = member_dead_reckoning(sc, map_entry=True)
    rounds = group_rounds(sc.beacons, sc.spec.tx_power_dbm, sc.spec.round_s)
    names = sc.spec.member_names
    links = [sum(len(row) for row in r.pathloss_db.values()) for r in rounds]
    facts = {"case": case, "cells": sc.floorplan.n_accessible, "rounds": len(rounds),
             "links": float(np.median(links)) if links else 0.0, "pairs": len(names) * (len(names) - 1),
             "walk_m": cfg.walk_m, "speeds": cfg.speed_mps}
    rows = []
    results = {}
    exact = None
    for vlabel, settings in variant_settings(variants).items():
        use, use_paths = disp, paths
        if vlabel == "CLIPS, exact DR":
            from bench_locate_ilc import truth_displacements, truth_path

            exact = exact or ({m: truth_displacements(*sc.truth.track(m)) for m in names},
                              {m: truth_path(*sc.truth.track(m)) for m in names})
            use, use_paths = exact
        elif vlabel == "CLIPS, snapped DR":
            use, use_paths = snapped_displacements(sc), None  # reported at its events
        res = run_locate(sc, settings, displacements=use, paths=use_paths, rssmap=rssmap)
        results[vlabel] = res
        for k, m in enumerate(names):
            s = res.summaries[m]
            hit = res.timelines[m].truth_to_set_m
            hit = hit[np.isfinite(hit)] if hit is not None else np.zeros(0)
            rows.append(MemberRow(
                case, vlabel, m, cfg.placements[k % len(cfg.placements)],
                0.0 if cfg.heading_offsets_deg is None else cfg.heading_offsets_deg[k % len(cfg.heading_offsets_deg)],
                0.0 if cfg.stride_errors_frac is None else cfg.stride_errors_frac[k % len(cfg.stride_errors_frac)],
                s.distance_walked_m, s.distance_to_converge_m, s.median_error_after_convergence_m, s.final_error_m,
                bool(hit[-1] <= 2.0) if hit.size else None, s.median_smoothed_error_m))
    if fig_dir is not None:
        crow = [r for r in rows if r.variant == "CLIPS"]
        if not all(_goal(r) for r in crow):
            from clips_fusion import plots_locate

            out = Path(fig_dir)
            out.mkdir(parents=True, exist_ok=True)
            stem = folder.name
            plots_locate.tracks_figure(results["CLIPS"], sc.floorplan, sc.truth, out / f"{stem}_tracks.png")
            worst = max(crow, key=lambda r: (r.final_err_m or 0.0))
            plots_locate.candidates_figure(results["CLIPS"].snapshots, worst.member, sc.floorplan,
                                           out / f"{stem}_candidates_{worst.member}.png")
    facts["seconds"] = time.perf_counter() - t0
    return rows, facts


def snapped_displacements(sc) -> dict:
    """Each member's dead reckoning with step headings snapped to :data:`SNAP_DIRS_DEG` (within
    :data:`SNAP_MAX_DEG`), on the scenario clock; a member with a known entry point is map-matched
    from it as ``clips locate`` does (:func:`clips_fusion.locate.member_dead_reckoning`)."""
    from pdr.pipeline import run_pdr

    from clips_fusion.floorplan_files import load_walkable_mask

    mask = None
    out = {}
    for m in sc.members:
        events = []
        start = m.start_xy_m
        if start is not None and mask is None:
            mask = load_walkable_mask(sc.spec.floorplan)
        for rec, offset_s in sc.member_recordings(m.name):
            kw = dict(walkable=mask, start_xy_m=start) if start is not None else {}
            res = run_pdr(rec, profile=sc.profiles.get(m.name), height_m=m.height_m, sex=m.sex, cell_m=sc.spec.cell_m,
                          corridor_dirs_deg=SNAP_DIRS_DEG, max_snap_deg=SNAP_MAX_DEG, **kw)
            events += [replace(d, t_s=float(d.t_s) + offset_s) for d in res.displacements]
        out[m.name] = events
    return out


def _goal(r: MemberRow) -> bool:
    return (r.conv_m is not None and r.conv_m <= GOAL_DISTANCE_M and r.med_err_m is not None
            and r.med_err_m <= GOAL_ERROR_M)


# ----------------------------------------------------------------------------- tables


def fmt(v, nd=1):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{nd}f}"


def team_cell(rows: list[MemberRow]) -> str:
    """conv / conv<=50 m / med err<=3 m / both (of n), median final error."""
    n = len(rows)
    conv = [r for r in rows if r.conv_m is not None]
    fast = [r for r in conv if r.conv_m <= GOAL_DISTANCE_M]
    good = [r for r in conv if r.med_err_m is not None and r.med_err_m <= GOAL_ERROR_M]
    both = [r for r in rows if _goal(r)]
    fe = [r.final_err_m for r in rows if r.final_err_m is not None]
    return f"{len(conv)}/{len(fast)}/{len(good)}/{len(both)} of {n}, {fmt(float(np.median(fe)) if fe else None):>5}"


def print_case_table(title: str, cases: list[Case], rows: list[MemberRow], facts: dict, variants=VARIANTS) -> None:
    print(f"\n== {title}")
    print("cell: converged / converged <= 50 m / median error <= 3 m after / both (the goal), of the team; "
          "median final error m (members without an estimate at the end not counted)")
    head = f"{'case':<38} {'cells':>5} {'links':>9} {'walk m':>6} | " + " | ".join(f"{v:^24}" for v in variants)
    print(head)
    print("-" * len(head))
    for c in cases:
        f = facts[c]
        cells = [team_cell([r for r in rows if r.case == c and r.variant == v]) for v in variants]
        links = f"{f['links']:.0f}/{f['pairs']}"
        print(f"{c.label:<38} {f['cells']:>5} {links:>9} {f['walk_m']:>6.0f} | "
              + " | ".join(f"{x:>24}" for x in cells))


def _goal_cell(rs: list[MemberRow]) -> str:
    """converged / <= 50 m / median error <= 3 m / both, of the member rows."""
    conv = sum(r.conv_m is not None for r in rs)
    fast = sum(r.conv_m is not None and r.conv_m <= GOAL_DISTANCE_M for r in rs)
    good = sum(r.conv_m is not None and r.med_err_m is not None and r.med_err_m <= GOAL_ERROR_M for r in rs)
    return f"{conv:>3}/{fast:>3}/{good:>3}/{sum(_goal(r) for r in rs):>3} of {len(rs):<3}"


def _smoothed_cell(rs: list[MemberRow]) -> str:
    """Members whose smoothed track's median error over the whole walk is <= 3 m, and the median error."""
    es = [r.smooth_err_m for r in rs if r.smooth_err_m is not None]
    return f"{sum(e <= GOAL_ERROR_M for e in es):>3} of {len(es):<3}, {np.median(es):5.1f} m" if es else "-"


def _error_after_cell(rs: list[MemberRow]) -> str:
    """The median over the converged members of their median error after converging, and its quartiles."""
    es = [r.med_err_m for r in rs if r.conv_m is not None and r.med_err_m is not None]
    if not es:
        return "-"
    q1, q2, q3 = np.percentile(es, [25, 50, 75])
    return f"{q2:4.1f} m ({q1:.1f}–{q3:.1f}), {len(es):>3}"


def print_totals(groups: dict[str, list[Case]], rows: list[MemberRow], variants=VARIANTS) -> None:
    tables = (("totals (members over all cases of a row), per variant: converged / <= 50 m / med err <= 3 m / both", _goal_cell),
              ("error after converging: the median over the converged members of their median error after "
               "converging (quartiles), and how many", _error_after_cell),
              ("smoothed tracks (clips locate's smoothed.csv, joint engine): members whose median error over the whole "
               "walk is <= 3 m, and the median of those errors", _smoothed_cell))
    head = f"{'cases':<40} {'members':>7} | " + " | ".join(f"{v:^24}" for v in variants)
    for title, cell in tables:
        print(f"\n== {title}")
        print(head)
        print("-" * len(head))
        for label, cs in groups.items():
            sel = set(cs)
            if not sel:
                continue
            cells = [cell([r for r in rows if r.case in sel and r.variant == v]) for v in variants]
            n = len([r for r in rows if r.case in sel and r.variant == variants[0]])
            print(f"{label:<40} {n:>7} | " + " | ".join(f"{x:>24}" for x in cells))


def print_member_table(cases: list[Case], rows: list[MemberRow], variants=VARIANTS) -> None:
    print("\n== per member: distance walked when converged for good (m) / median error after (m) / final error (m); "
          "kept = truth within 2 m of the final candidates (CLIPS)")
    head = (f"{'case':<38} {'member':<6} {'phone':<8} {'head°':>6} {'strd%':>6} {'walk':>5} | "
            + " | ".join(f"{v[:17]:^17}" for v in variants) + " | kept")
    print(head)
    for c in cases:
        for m in dict.fromkeys(r.member for r in rows if r.case == c):
            by = {r.variant: r for r in rows if r.case == c and r.member == m}
            r0 = by.get("CLIPS", by[variants[0]])  # the phone's facts are the same in every variant
            kept = by["CLIPS"].truth_kept if "CLIPS" in by else None
            cells = [f"{fmt(by[v].conv_m, 0):>5}/{fmt(by[v].med_err_m):>5}/{fmt(by[v].final_err_m):>5}" for v in variants]
            print(f"{c.label:<38} {m:<6} {r0.placement:<8} {r0.heading_offset_deg:>+6.0f} {100 * r0.stride_error_frac:>+6.1f} "
                  f"{r0.walked_m:>5.0f} | " + " | ".join(cells) + f" | {'-' if kept is None else 'yes' if kept else 'no'}")


def print_phone_factors(rows: list[MemberRow]) -> None:
    """CLIPS members of the realistic-phone cases split by placement and by |heading offset|."""
    rs = [r for r in rows if r.variant == "CLIPS" and r.case.phones == "realistic" and not r.case.entry]
    if not rs:
        return
    print("\n== CLIPS, every realistic-phone case without an entry point (all tables): members by phone placement "
          "and by |heading offset|")
    print(f"{'group':<22} {'members':>7} {'converged':>9} {'goal':>5} {'median final err m':>18}")

    def line(label, sel):
        fe = [r.final_err_m for r in sel if r.final_err_m is not None]
        print(f"{label:<22} {len(sel):>7} {sum(r.conv_m is not None for r in sel):>9} {sum(_goal(r) for r in sel):>5} "
              f"{fmt(float(np.median(fe)) if fe else None):>18}")

    for p in REALISTIC_PLACEMENTS:
        line(f"placement {p}", [r for r in rs if r.placement == p])
    for lo, hi in ((0, 10), (10, 20), (20, 30.01)):
        line(f"|offset| {lo:g}-{hi:g}°", [r for r in rs if lo <= abs(r.heading_offset_deg) < hi])
    ideal = [r for r in rows if r.variant == "CLIPS" and r.case.phones == "ideal"]
    line("ideal phones (all cases)", ideal)


# ----------------------------------------------------------------------------- main


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="a ~2 min subset: building48, lwing, hall; one seed; no team-size / noise sweep")
    ap.add_argument("--seeds", default=None, help="comma-separated seeds (default 1,2; --quick: 1)")
    ap.add_argument("--floors", default=None, help=f"comma-separated subset of {','.join(ALL_FLOORS)}")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="worker processes (default 2)")
    ap.add_argument("--members", action="store_true", help="also print the per-member table")
    ap.add_argument("--extra", action="store_true", help="also the diagnostic variants: CLIPS with the heading σ of the "
                    "dead-reckoning model at 30° (default 12°), CLIPS with step headings snapped to the plan's axes, "
                    "and CLIPS with displacements cut from the truth")
    ap.add_argument("--figures", default=None, metavar="DIR", help="write tracks / candidates PNGs of every case CLIPS fails into DIR")
    ap.add_argument("--joint-options", default="{}", help="JSON: JointParams keywords of the joint variant (experiments)")
    ap.add_argument("--variants", default=None, help=f"comma-separated subset of {','.join(VARIANTS)} (default: all)")
    args = ap.parse_args(argv)
    JOINT_OPTIONS.update(json.loads(args.joint_options))
    seeds = [int(s) for s in args.seeds.split(",")] if args.seeds else ([1] if args.quick else [1, 2])
    if args.floors:
        floors = [f.strip() for f in args.floors.split(",") if f.strip()]
        bad = [f for f in floors if f not in ALL_FLOORS]
        if bad:
            ap.error(f"unknown floors {bad}; choose from {', '.join(ALL_FLOORS)}")
    else:
        floors = ["building48", "lwing", "hall"] if args.quick else list(ALL_FLOORS)
    warnings.simplefilter("ignore")
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="clips-bench-synth-") as tmp:
        generated = write_generated_floors(Path(tmp))
        cases = design(floors, seeds, args.quick)
        variants = VARIANTS + (EXTRA_VARIANTS if args.extra else ())
        if args.variants:
            keep = [v.strip() for v in args.variants.split(",")]
            bad = [v for v in keep if v not in variants]
            if bad:
                ap.error(f"unknown variants {bad}; choose from {', '.join(variants)}")
            variants = tuple(keep)
        jobs = [(c, generated, tmp, args.figures, variants) for c in cases]
        print(f"{len(cases)} cases on {', '.join(floors)}; seeds {seeds}; {args.jobs} job(s)", flush=True)
        # the slowest (big floors) first so the pool ends together
        order = sorted(range(len(jobs)), key=lambda k: -("building100" in cases[k].floor or "hospital" in cases[k].floor))
        out = {}
        if args.jobs > 1:
            import multiprocessing as mp

            with mp.get_context("fork").Pool(args.jobs) as pool:
                for k, res in zip(order, pool.imap(run_case, [jobs[k] for k in order])):
                    out[k] = res
                    print(f"  {cases[k].label}: {res[1]['seconds']:.0f} s", file=sys.stderr, flush=True)
        else:
            for k in order:
                out[k] = run_case(jobs[k])
                print(f"  {cases[k].label}: {out[k][1]['seconds']:.0f} s", file=sys.stderr, flush=True)
    rows = [r for k in range(len(cases)) for r in out[k][0]]
    facts = {cases[k]: out[k][1] for k in range(len(cases))}
    print("links: median beacon links heard per round / ordered pairs; walk: route length of each member")
    by_group = {}
    for c in cases:
        by_group.setdefault(c.group, []).append(c)
    for g, cs in by_group.items():
        print_case_table(f"cases: {g}", cs, rows, facts, variants)
    groups = {}
    for f in floors:
        groups[f"{f}, realistic phones"] = [c for c in cases if c.floor == f and c.phones == "realistic" and not c.entry and c.group == "floors"]
    groups["all floors, realistic phones"] = [c for c in cases if c.phones == "realistic" and not c.entry and c.group == "floors"]
    groups["all floors, ideal phones"] = [c for c in cases if c.phones == "ideal"]
    groups["all floors, realistic + entry of member 0"] = [c for c in cases if c.entry]
    for n in (3, 4, 6, 8):
        groups[f"team of {n} (building48, lwing)"] = [c for c in cases if c.n_members == n and c.phones == "realistic"
                                                      and not c.entry and c.sigma_db == 5.0 and c.floor in ("building48", "lwing")]
    for sig in (3.0, 5.0, 7.0):
        groups[f"σ {sig:g} dB (building48, lwing, team of 4)"] = [c for c in cases if c.sigma_db == sig and c.n_members == 4
                                                                  and c.phones == "realistic" and not c.entry
                                                                  and c.floor in ("building48", "lwing")]
    print_totals(groups, rows, variants)
    print_phone_factors(rows)
    if args.members:
        print_member_table(cases, rows, variants)
    print(f"\ngoal: every member converged within {GOAL_DISTANCE_M:g} m walked and within {GOAL_ERROR_M:g} m (median) after; "
          f"total {time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
