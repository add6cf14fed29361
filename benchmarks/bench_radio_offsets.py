"""Phones whose radios differ: `clips locate` with and without the phones' calibration (benchmark).

    python benchmarks/bench_radio_offsets.py                      # building48, corridors48, building100; seeds 1-3
    python benchmarks/bench_radio_offsets.py --floors hall --seeds 1,2 --phone-sigma-db 6 --jobs 2

Phone models transmit and report RSSI differently (the exposure-notification calibration tables list
per-model corrections of up to about ±10 dB); the RSS model reads a loud phone as a near one
(:mod:`clips_fusion.radio`).  Each case is a team of five on a floor plan, made by
:func:`clips_fusion.demo_scenario.build_demo_scenario` in a temporary folder (nothing from
../shared): 120 m room-to-room walks, phones in the hand, beacons from the path-loss model +
N(0, 5 dB), lost below -95 dBm at the phone's *reported* RSSI.  Every member's phone gets a transmit
offset T and a receive offset G drawn from N(0, ``--phone-sigma-db``²) (4 dB: links then read
N(0, 5.7 dB) off).  Floors: the bundled building48, corridors48 and building100, and ``hall`` /
``lwing`` generated as in benchmarks/bench_locate_synth.py.

Rows, on the same routes, gaits and beacon noise (only the phones and what the scenario says of
them differ):

* ``equal phones``: T = G = 0 (the baseline: what the team gets with one phone model);
* ``phones differ, not calibrated``: the offsets in the beacons, scenario.toml silent;
* ``phones differ, --fit-radios``: not calibrated, but ``clips locate --fit-radios`` fits the offsets
  at the first pass's smoothed positions and runs the job again with them (the table also gives that
  fit's error per link);
* ``calibrated on a rehearsal``: the same phones walked a rehearsal first (another seed's routes, with
  ground truth); ``clips locate`` on it fits every phone's offsets at the true positions
  (summary.json ``radio_offsets_from_truth``), and the mission's scenario.toml takes them
  (``tx_offset_db``, ``rx_offset_db``); the table also gives the fit's error per link (RMS over the
  links of |fitted − true| of T_j + G_i);
* ``calibration exact``: scenario.toml states the true offsets (the upper bound of calibration).

Per row: members converged / within 50 m / median error <= 3 m after converging / both goals of the
issue / wrong fixes (converged, median error after > 3 m), summed over the cases.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

ROWS = ("equal phones", "phones differ, not calibrated", "phones differ, --fit-radios", "calibrated on a rehearsal",
        "calibration exact")
N_MEMBERS = 5


def phones(seed: int, sigma_db: float) -> tuple[tuple[float, float], ...]:
    """Every member's (T, G), drawn from (seed, σ) only."""
    rng = np.random.default_rng([seed, 7919])
    return tuple((float(t), float(g)) for t, g in rng.normal(0.0, sigma_db, (N_MEMBERS, 2)))


def config(floor: str, seed: int, radio, in_toml: bool, generated: dict):
    from bench_locate_synth import floor_path

    from clips_fusion.demo_scenario import DemoConfig

    return DemoConfig(n_members=N_MEMBERS, seed=3000 + seed, floorplan=floor_path(floor, generated), walk_m=120.0,
                      speed_mps=(1.0, 1.4), sigma_db=5.0, radio_offsets_db=radio, radio_offsets_in_toml=in_toml)


def goals(summaries) -> np.ndarray:
    """(converged, within 50 m, median error <= 3 m after, both, wrong fixes) of a run's summaries."""
    out = np.zeros(5, int)
    for s in summaries.values():
        c, med = s.distance_to_converge_m, s.median_error_after_convergence_m
        out += [c is not None, c is not None and c <= 50.0, med is not None and med <= 3.0,
                c is not None and c <= 50.0 and med is not None and med <= 3.0, c is not None and med is not None and med > 3.0]
    return out


def locate(folder: Path, **settings):
    from clips_fusion.locate import LocateSettings, run_locate
    from clips_fusion.scenario import load_scenario

    return run_locate(load_scenario(folder), LocateSettings(**settings))


def link_rms_db(radio, true_tx, true_rx, names) -> float:
    """RMS over the links of |fitted − true| of ``T_j + G_i`` (the links between members the fit saw)."""
    seen = [n for n in names if n in radio.tx_offset_db]
    return float(np.sqrt(np.mean([(radio.link_db(i, j) - (true_tx[j] + true_rx[i])) ** 2
                                  for i in seen for j in seen if i != j]))) if len(seen) > 1 else float("nan")


def set_member_keys(folder: Path, keys_of, comment: str) -> None:
    """Rewrite ``folder``'s scenario.toml with ``keys_of(name) -> {key: value}`` added to each [[members]] table."""
    import tomllib

    from clips_fusion.scenario import scenario_toml_text

    doc = tomllib.loads((folder / "scenario.toml").read_text())
    members = [{**m, **keys_of(m["name"])} for m in doc.pop("members")]
    (folder / "scenario.toml").write_text(scenario_toml_text(doc, members, comment))


def set_offsets(folder: Path, tx: dict, rx: dict) -> None:
    """Write ``tx_offset_db`` / ``rx_offset_db`` into every [[members]] table of ``folder``'s scenario.toml
    (a phone the fit left out, with too few beacons, stays at 0 dB)."""
    set_member_keys(folder, lambda n: {"tx_offset_db": round(tx.get(n, 0.0), 3), "rx_offset_db": round(rx.get(n, 0.0), 3)},
                    "calibrated: tx_offset_db / rx_offset_db")


def run_case(job) -> dict:
    floor, seed, sigma, tmp, generated = job
    import warnings

    from clips_fusion.demo_scenario import DEMO_NAMES, build_demo_scenario

    warnings.simplefilter("ignore")
    radio = phones(seed, sigma)
    names = DEMO_NAMES[:N_MEMBERS]
    true_tx = {n: radio[k][0] for k, n in enumerate(names)}
    true_rx = {n: radio[k][1] for k, n in enumerate(names)}
    base = Path(tmp) / f"{floor}_s{seed}"
    out = {}
    t0 = time.perf_counter()
    out["equal phones"] = goals(locate(build_demo_scenario(base / "equal", config(floor, seed, None, False, generated))).summaries)
    differ = build_demo_scenario(base / "differ", config(floor, seed, radio, False, generated))
    out["phones differ, not calibrated"] = goals(locate(differ).summaries)
    fitted = locate(differ, engine="joint", fit_radios=True)
    out["phones differ, --fit-radios"] = goals(fitted.summaries)
    self_err = float("nan") if fitted.radio_fitted is None else link_rms_db(fitted.radio_fitted, true_tx, true_rx, names)
    out["calibration exact"] = goals(locate(build_demo_scenario(base / "exact", config(floor, seed, radio, True, generated))).summaries)
    rehearsal = locate(build_demo_scenario(base / "rehearsal", config(floor, seed + 500, radio, False, generated))).radio
    fit_err = float("nan")
    if rehearsal is not None:
        mission = build_demo_scenario(base / "calibrated", config(floor, seed, radio, False, generated))
        set_offsets(mission, rehearsal.tx_offset_db, rehearsal.rx_offset_db)
        out["calibrated on a rehearsal"] = goals(locate(mission).summaries)
        fit_err = link_rms_db(rehearsal, true_tx, true_rx, names)
    else:
        out["calibrated on a rehearsal"] = out["phones differ, not calibrated"]
    return {"floor": floor, "seed": seed, "rows": out, "fit_rms_db": fit_err, "self_rms_db": self_err,
            "seconds": time.perf_counter() - t0,
            "phones": {n: round(true_tx[n] + true_rx[n], 1) for n in names}}


def cell(v) -> str:
    return " / ".join(str(int(x)) for x in v)


def case_arguments(ap: argparse.ArgumentParser) -> None:
    """--floors, --seeds and --jobs of the benchmarks that run demo-generator teams case by case."""
    ap.add_argument("--floors", default="building48,corridors48,building100",
                    help="bundled plans or hall / lwing (default building48,corridors48,building100)")
    ap.add_argument("--seeds", default="1,2,3", help="comma-separated seeds (default 1,2,3)")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="worker processes (default 2)")


def floors_and_seeds(ap: argparse.ArgumentParser, args) -> tuple[list[str], list[int]]:
    """The checked --floors and --seeds (ap.error names what is wrong)."""
    from clips_fusion.demo_scenario import FLOORPLANS

    floors = [f.strip() for f in args.floors.split(",") if f.strip()]
    try:
        seeds = [int(s) for s in args.seeds.split(",")]
    except ValueError:
        ap.error(f"--seeds {args.seeds!r}: give comma-separated integers, e.g. 1,2,3")
    if args.jobs < 1:
        ap.error(f"--jobs {args.jobs!r} must be at least 1")
    known = {p.stem for p in FLOORPLANS.glob("*.txt")} | {"hall", "lwing", "hospital"}
    bad = [f for f in floors if f not in known]
    if bad:
        ap.error(f"unknown floors {bad}; choose from {', '.join(sorted(known))}")
    return floors, seeds


def run_cases(run_case, floors, seeds, extra, n_jobs: int, prefix: str, describe) -> list[dict]:
    """``run_case((floor, seed, extra, tmp, generated))`` for every floor and seed in ``n_jobs``
    worker processes (the generated floors written to a temporary folder first); ``describe(r)``
    is each case's line on stderr."""
    import multiprocessing as mp

    from bench_locate_synth import write_generated_floors

    results = []
    with tempfile.TemporaryDirectory(prefix=prefix) as tmp:
        generated = write_generated_floors(Path(tmp))
        jobs = [(f, s, extra, tmp, generated) for f in floors for s in seeds]
        with mp.get_context("fork").Pool(n_jobs, maxtasksperchild=1) as pool:
            for r in pool.imap(run_case, jobs):
                results.append(r)
                print(f"  {r['floor']}, seed {r['seed']} ({r['seconds']:.0f} s; {describe(r)}): "
                      + "; ".join(f"{k} {cell(v[[0, 3, 4]])}" for k, v in r["rows"].items()), file=sys.stderr, flush=True)
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    case_arguments(ap)
    ap.add_argument("--phone-sigma-db", type=float, default=4.0, help="σ of each phone's T and G, dB (default 4)")
    args = ap.parse_args(argv)
    floors, seeds = floors_and_seeds(ap, args)
    if not (0 <= args.phone_sigma_db <= 15):
        ap.error(f"--phone-sigma-db {args.phone_sigma_db!r} must be in [0, 15] dB")
    print(f"{len(floors) * len(seeds)} cases (teams of {N_MEMBERS}), phones' T and G ~ N(0, {args.phone_sigma_db:g} dB); "
          f"{args.jobs} job(s)", flush=True)
    results = run_cases(run_case, floors, seeds, args.phone_sigma_db, args.jobs, "clips-bench-radio-",
                        lambda r: f"phones T+G {r['phones']}; rehearsal fit {r['fit_rms_db']:.2f} dB, --fit-radios "
                                  f"{r['self_rms_db']:.2f} dB RMS per link")
    n = N_MEMBERS * len(results)
    print(f"\nmembers converged / within 50 m / median error <= 3 m after / both goals / wrong fixes, of {n} "
          f"({len(floors)} floors x {len(seeds)} seeds, teams of {N_MEMBERS})")
    print(f"{'row':34s} | {'conv / <=50 m / <=3 m / both / wrong':>36s}")
    print("-" * 74)
    for row in ROWS:
        tot = sum(r["rows"][row] for r in results)
        print(f"{row:34s} | {cell(tot):>36s}")
    for key, what in (("fit_rms_db", "rehearsal fit (at the true positions)"),
                      ("self_rms_db", "--fit-radios fit (at the smoothed positions)")):
        fits = [r[key] for r in results if np.isfinite(r[key])]
        if fits:
            print(f"{what}: RMS error per link (T_j + G_i) median {np.median(fits):.2f} dB, worst {max(fits):.2f} dB "
                  f"over {len(fits)} cases")
    print(f"the links' own spread: T_j + G_i ~ N(0, {np.sqrt(2) * args.phone_sigma_db:.1f} dB)")
    print(json.dumps({"rows": {row: sum(r["rows"][row] for r in results).tolist() for row in ROWS}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
