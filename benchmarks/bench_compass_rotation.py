"""A member whose compass is rotated far beyond the joint engine's −30..30° search: caught, corrected, and at what cost.

    python benchmarks/bench_compass_rotation.py                 # 4 floors x 5 rotations x seeds 1, 2 (~35 min, one core)
    python benchmarks/bench_compass_rotation.py --quick         # building48 and lwing, seed 1 (~7 min)
    python benchmarks/bench_compass_rotation.py --floors building48 --rotations 90 --seeds 1,2,3 --members

A phone carried sideways in a holster, a magnetised phone or a hard-iron offset left in rotates every
heading it gives by a constant far larger than the ±30° the joint engine learns
(``JointParams.heading_offsets_deg``).  An audit found a member 90° off converged ~18 m off with no
warning (``compass_offsets_at_the_edge`` only sees an offset that ends at the grid's edge, a 45° phone).
``LocateSettings.compass_check`` refits every member's track at every rotation against its team mates'
smoothed positions and the walls after the job (:mod:`clips_fusion.compass`).

Every scenario is made by :func:`clips_fusion.demo_scenario.build_demo_scenario` in a temporary folder
(nothing from ../shared): a team of five, 150 m room-to-room walks at 1.0-1.3 m/s, realistic phones
(placements hand / pocket / bag / swinging, a stride profile ±U(0, 5 %) off, a compass offset
±U(0, 30°) per member), beacons from the path-loss model + N(0, 5 dB) lost below −95 dBm; one member
(``seed mod 5``) has its compass offset replaced by the case's rotation (0 / 45 / 90 / 135 / 180°, the
sign alternating with the seed).  Floors: the bundled building48 and corridors48 and
benchmarks/bench_locate_synth.py's generated ``lwing`` and ``hall``.

Variants, on the same scenario, dead reckoning and beacons, ``clips locate --engine joint``:

* ``off``: ``compass_check="off"``, the code path before the twentieth session (the baseline);
* ``warn``: the same run with the check applied after it (flagged members warned of and reported not
  converged), exactly what ``compass_check="warn"`` returns (the engine is deterministic, so the
  engine pass is not repeated);
* ``correct``: ``compass_check="correct"`` (the default): a flagged member's track is turned by the
  angle found and the team located again.

Per rotation: of the rotated members, converged / converged with median error after <= 3 m / wrong
fixes (converged, median error after > 3 m); the median error after convergence; how many the check
flagged (``flag``) and the edge warning named (``edge``); and the false alarms: the other members
(small offsets) the check flagged, and the members of the 0° teams.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one BLAS thread per worker

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_locate_synth import REALISTIC_PLACEMENTS, floor_path, run_jobs, write_generated_floors  # noqa: E402

GOAL_ERROR_M = 3.0
FLOORS = ("building48", "corridors48", "lwing", "hall")
ROTATIONS = (0.0, 45.0, 90.0, 135.0, 180.0)
VARIANTS = ("off", "warn", "correct")
N_MEMBERS = 5
NAME_RE = re.compile(r"([A-Za-z0-9_]+) \([+-]?\d+ deg")


@dataclass(frozen=True)
class Case:
    floor: str
    rotation_deg: float
    seed: int

    @property
    def rotated(self) -> int:
        return self.seed % N_MEMBERS

    @property
    def signed_rotation_deg(self) -> float:
        return self.rotation_deg * (1.0 if self.seed % 2 else -1.0) if self.rotation_deg not in (0.0, 180.0) else self.rotation_deg

    @property
    def label(self) -> str:
        return f"{self.floor} {self.signed_rotation_deg:+.0f}° s{self.seed}"


def case_config(case: Case, generated: dict):
    """The DemoConfig of a case: the phones drawn from (seed, floor) only, so every rotation of a
    floor and seed is the same team with one compass replaced."""
    from clips_fusion.demo_scenario import DemoConfig

    rng = np.random.default_rng([case.seed, N_MEMBERS, 91, FLOORS.index(case.floor)])
    offsets = list(rng.uniform(0, 30, N_MEMBERS) * rng.choice((-1.0, 1.0), N_MEMBERS))
    strides = tuple(float(v) for v in rng.uniform(-0.05, 0.05, N_MEMBERS))
    offsets[case.rotated] = case.signed_rotation_deg
    return DemoConfig(n_members=N_MEMBERS, seed=5000 + case.seed, floorplan=floor_path(case.floor, generated),
                      walk_m=150.0, speed_mps=(1.0, 1.3), sigma_db=5.0, placements=REALISTIC_PLACEMENTS,
                      heading_offsets_deg=tuple(float(v) for v in offsets), stride_errors_frac=strides)


@dataclass(frozen=True)
class Row:
    case: Case
    variant: str
    member: str
    offset_deg: float
    rotated: bool
    conv_m: float | None
    med_err_m: float | None
    smooth_err_m: float | None
    flagged: bool
    edge: bool


def _names(messages, marker: str) -> set[str]:
    out = set()
    for msg in messages:
        if marker in msg:
            head = msg.split(": ", 1)[1] if msg.count(": ") >= 2 else msg  # "<toml>: names: text"
            out |= set(NAME_RE.findall(head.split(": ")[0]))
    return out


def run_case(args):
    case, generated, tmp, variants = args
    from clips_fusion.demo_scenario import build_demo_scenario
    from clips_fusion.joint import JointParams
    from clips_fusion.locate import LocateSettings, member_dead_reckoning, not_converged, rotated_compasses, run_locate
    from clips_fusion.rssmap import cached_rssmap
    from clips_fusion.scenario import group_rounds, load_scenario

    t0 = time.perf_counter()
    cfg = case_config(case, generated)
    folder = Path(tmp) / case.label.replace(" ", "_").replace("°", "")
    build_demo_scenario(folder, cfg)
    sc = load_scenario(folder)
    rssmap = cached_rssmap(sc.floorplan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        disp, paths = member_dead_reckoning(sc, map_entry=True)
    names = sc.spec.member_names
    rows = []
    results = {}
    for variant in ("off", "correct"):
        if variant not in variants and not (variant == "off" and "warn" in variants):
            continue
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = run_locate(sc, LocateSettings(n_snapshots=1, engine="joint", compass_check=variant),
                             displacements=disp, paths=paths, rssmap=rssmap)
        msgs = [str(w.message) for w in caught]
        flagged = set(res.compass_turned_deg) | _names(msgs, "reported not converged")
        results[variant] = (res, flagged, _names(msgs, "at the edge of"))
    if "warn" in variants:
        res, _, edge = results["off"]
        rounds = group_rounds(sc.beacons, sc.spec.tx_power_dbm, sc.spec.round_s)
        fl = rotated_compasses(JointParams(), sc.floorplan, rssmap, disp, paths, rounds, res.smoothed)
        results["warn"] = (not_converged(res, fl, sc.truth), set(fl), edge)
    for variant in variants:
        res, flagged, edge = results[variant]
        for k, m in enumerate(names):
            s = res.summaries[m]
            rows.append(Row(case, variant, m, cfg.heading_offsets_deg[k], k == case.rotated, s.distance_to_converge_m,
                            s.median_error_after_convergence_m, s.median_smoothed_error_m, m in flagged, m in edge))
    return rows, time.perf_counter() - t0


def fmt(v, nd=1):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{nd}f}"


def _conv(r: Row) -> bool:
    return r.conv_m is not None


def _good(r: Row) -> bool:
    return _conv(r) and r.med_err_m is not None and r.med_err_m <= GOAL_ERROR_M


def _wrong(r: Row) -> bool:
    return _conv(r) and r.med_err_m is not None and r.med_err_m > GOAL_ERROR_M


def block(rs: list[Row]) -> str:
    """conv / good / wrong, median error after, flag, edge (of n)."""
    errs = [r.med_err_m for r in rs if _conv(r) and r.med_err_m is not None]
    med = float(np.median(errs)) if errs else None
    return (f"{sum(map(_conv, rs)):>2}/{sum(map(_good, rs)):>2}/{sum(map(_wrong, rs)):>2} {fmt(med):>5} "
            f"{sum(r.flagged for r in rs):>2} {sum(r.edge for r in rs):>2} of {len(rs):<2}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="building48 and lwing, seed 1")
    ap.add_argument("--seeds", default=None, help="comma-separated seeds (default 1,2; --quick 1)")
    ap.add_argument("--floors", default=None, help=f"comma-separated subset of {','.join(FLOORS)}")
    ap.add_argument("--rotations", default=None, help="comma-separated compass rotations of the one member, degrees (default 0,45,90,135,180)")
    ap.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated subset of off,warn,correct")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (1: the machine is shared)")
    ap.add_argument("--members", action="store_true", help="also the per-member table")
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")] if args.seeds else ([1] if args.quick else [1, 2])
    floors = ([f.strip() for f in args.floors.split(",") if f.strip()] if args.floors
              else (["building48", "lwing"] if args.quick else list(FLOORS)))
    bad = [f for f in floors if f not in FLOORS]
    if bad:
        ap.error(f"unknown floors {bad}; choose from {', '.join(FLOORS)}")
    rotations = [float(v) for v in args.rotations.split(",")] if args.rotations else list(ROTATIONS)
    if any(not 0 <= v <= 180 for v in rotations):
        ap.error("--rotations: angles in [0, 180] degrees (the sign alternates with the seed)")
    variants = tuple(v.strip() for v in args.variants.split(",") if v.strip())
    if not variants or any(v not in VARIANTS for v in variants):
        ap.error(f"--variants: choose from {', '.join(VARIANTS)}")
    warnings.simplefilter("ignore")
    t_start = time.perf_counter()
    cases = [Case(f, r, s) for s in seeds for f in floors for r in rotations]
    print(f"{len(cases)} teams of {N_MEMBERS} on {', '.join(floors)}; rotations {rotations}; seeds {seeds}; "
          f"variants {', '.join(variants)}", flush=True)
    with tempfile.TemporaryDirectory(prefix="clips-bench-compass-") as tmp:
        generated = write_generated_floors(Path(tmp))
        jobs = [(c, generated, tmp, variants) for c in cases]
        out = run_jobs(run_case, jobs, args.jobs, lambda k: cases[k].label, lambda res: res[1])
    rows = [r for k in range(len(cases)) for r in out[k][0]]
    print("\ncell: converged / median error after <= 3 m / wrong fixes (converged, > 3 m), the median error after "
          "convergence (m), flagged by the compass check, named by the edge warning; of the member runs")
    head = f"{'rotated member':<26} | " + " | ".join(f"{v:^28}" for v in variants)
    print(head)
    print("-" * len(head))
    for rot in rotations:
        cells = [block([r for r in rows if r.variant == v and r.rotated and r.case.rotation_deg == rot]) for v in variants]
        label = f"{rot:g}°"
        print(f"{label:<26} | " + " | ".join(f"{x:>28}" for x in cells))
    print("\n== false alarms: members with a small offset (|offset| <= 30°)")
    print(head)
    print("-" * len(head))
    groups = {f"team mates, rotation {rot:g}°": [r for r in rows if not r.rotated and r.case.rotation_deg == rot] for rot in rotations}
    groups["0° teams, every member"] = [r for r in rows if r.case.rotation_deg == 0.0]
    groups["all small offsets"] = [r for r in rows if abs(r.offset_deg) <= 30.0]
    for label, rs in groups.items():
        cells = [block([r for r in rs if r.variant == v]) for v in variants]
        print(f"{label:<26} | " + " | ".join(f"{x:>28}" for x in cells))
    print("\n== per team: the rotated member, converged after (m) / median error after (m) / flagged; "
          "false alarms: other members flagged")
    head = f"{'team':<24} | " + " | ".join(f"{v:^20}" for v in variants)
    print(head)
    print("-" * len(head))
    for c in cases:
        cells = []
        for v in variants:
            rs = [r for r in rows if r.case == c and r.variant == v]
            rot = next(r for r in rs if r.rotated)
            fa = sum(r.flagged for r in rs if not r.rotated)
            cells.append(f"{fmt(rot.conv_m, 0):>4}/{fmt(rot.med_err_m):>5} {'F' if rot.flagged else '.'}{'E' if rot.edge else '.'} +{fa}")
        print(f"{c.label:<24} | " + " | ".join(f"{x:>20}" for x in cells))
    if args.members:
        print("\n== per member: offset, converged after (m) / median error after (m) / smoothed error (m) / flags")
        for c in cases:
            for r0 in [r for r in rows if r.case == c and r.variant == variants[0]]:
                cells = []
                for v in variants:
                    r = next(x for x in rows if x.case == c and x.variant == v and x.member == r0.member)
                    cells.append(f"{fmt(r.conv_m, 0):>4}/{fmt(r.med_err_m):>5}/{fmt(r.smooth_err_m):>5} "
                                 f"{'F' if r.flagged else '.'}{'E' if r.edge else '.'}")
                print(f"{c.label:<24} {r0.member:<6} {r0.offset_deg:+6.1f} | " + " | ".join(cells))
    print(f"\nF: flagged by the compass check; E: named by the edge warning; +k: other members flagged (false alarms). "
          f"{time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
