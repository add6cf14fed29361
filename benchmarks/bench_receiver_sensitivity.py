"""Receivers whose sensitivity differs: `clips locate` with and without each receiver's sensitivity (benchmark).

    python benchmarks/bench_receiver_sensitivity.py                 # building48, corridors48, building100; seeds 1-3
    python benchmarks/bench_receiver_sensitivity.py --floors hall,lwing --seeds 1,2 --spread-db 6 --jobs 2

A beacon is heard while the RSSI its receiver reports reaches the receiver's sensitivity, and the
engines read a beacon a receiver did not hear as a path loss above ``P_tx − S``
(:mod:`clips_fusion.radio`).  Phones differ there: some report beacons down to −100 dBm, some
nothing below −90.  A receiver deafer than the scenario assumes misses beacons whose path loss lay
below the assumed threshold, and each one pushes its team mates away.

Each case is a team of five on a floor plan, made by :func:`clips_fusion.demo_scenario.build_demo_scenario`
in a temporary folder (nothing from ../shared; the cases of benchmarks/bench_radio_offsets.py with
equal radio offsets): 120 m room-to-room walks, beacons from the path-loss model + N(0, 5 dB).
Every member's receiver gets a sensitivity ``S = −95 + U(−spread, +spread)`` dBm (``--spread-db``, 7).
Rows, on the same routes, gaits and beacon noise:

* ``every receiver at -95 dBm``: the baseline (what the scenario assumes is true);
* ``receivers differ, not calibrated``: the sensitivities in the beacons, scenario.toml silent;
* ``calibrated on a rehearsal``: the same phones walked a rehearsal first (another seed's routes,
  with ground truth); ``clips locate`` on it fits each receiver's sensitivity at the true positions
  (summary.json ``radio_offsets_from_truth``, :func:`clips_fusion.radio.estimate_sensitivity_dbm`),
  and the mission's scenario.toml takes the fitted ones (``sensitivity_dbm`` per member; a receiver
  the fit could not place keeps the scenario's); the table also gives the fit's error;
* ``calibration exact``: scenario.toml states the true sensitivities.

Per row: members converged / within 50 m / median error <= 3 m after converging / both goals of the
issue / wrong fixes (converged, median error after > 3 m), summed over the cases.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_radio_offsets import (  # noqa: E402
    N_MEMBERS, case_arguments, cell, config, floors_and_seeds, goals, locate, run_cases, set_member_keys,
)

ROWS = ("every receiver at -95 dBm", "receivers differ, not calibrated", "calibrated on a rehearsal", "calibration exact")


def sensitivities(seed: int, spread_db: float) -> tuple[float, ...]:
    """Every member's receiver sensitivity (dBm), drawn from (seed, spread) only."""
    rng = np.random.default_rng([seed, 104729])
    return tuple(round(float(v), 1) for v in -95.0 + rng.uniform(-spread_db, spread_db, N_MEMBERS))


def set_sensitivities(folder: Path, sens: dict) -> None:
    """Write ``sensitivity_dbm`` into the [[members]] tables of ``folder``'s scenario.toml for the members in ``sens``."""
    set_member_keys(folder, lambda n: {"sensitivity_dbm": round(sens[n], 1)} if n in sens else {},
                    "calibrated: sensitivity_dbm")


def run_case(job) -> dict:
    floor, seed, spread, tmp, generated = job
    import warnings

    from clips_fusion.demo_scenario import DEMO_NAMES, build_demo_scenario

    warnings.simplefilter("ignore")
    sens = sensitivities(seed, spread)
    names = DEMO_NAMES[:N_MEMBERS]
    truth = dict(zip(names, sens))
    base = Path(tmp) / f"{floor}_s{seed}"
    out = {}
    t0 = time.perf_counter()

    def cfg(s, in_toml, case_seed=seed):
        return replace(config(floor, case_seed, None, False, generated), sensitivities_dbm=s, radio_offsets_in_toml=in_toml)

    out["every receiver at -95 dBm"] = goals(locate(build_demo_scenario(base / "equal", cfg(None, False))).summaries)
    out["receivers differ, not calibrated"] = goals(locate(build_demo_scenario(base / "differ", cfg(sens, False))).summaries)
    out["calibration exact"] = goals(locate(build_demo_scenario(base / "exact", cfg(sens, True))).summaries)
    rehearsal = locate(build_demo_scenario(base / "rehearsal", cfg(sens, False, seed + 500))).radio
    fitted = {} if rehearsal is None else {m: f.sensitivity_dbm for m, f in rehearsal.sensitivity_dbm.items()}
    mission = build_demo_scenario(base / "calibrated", cfg(sens, False))
    set_sensitivities(mission, fitted)
    out["calibrated on a rehearsal"] = goals(locate(mission).summaries)
    errors = [abs(fitted[m] - truth[m]) for m in fitted]
    return {"floor": floor, "seed": seed, "rows": out, "seconds": time.perf_counter() - t0, "sensitivities": truth,
            "fitted": {m: round(v, 1) for m, v in fitted.items()}, "fit_errors_db": errors}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    case_arguments(ap)
    ap.add_argument("--spread-db", type=float, default=7.0,
                    help="each receiver's sensitivity is -95 dBm + U(-spread, +spread) (default 7)")
    args = ap.parse_args(argv)
    floors, seeds = floors_and_seeds(ap, args)
    if not (0 <= args.spread_db <= 20):
        ap.error(f"--spread-db {args.spread_db!r} must be in [0, 20] dB")
    print(f"{len(floors) * len(seeds)} cases (teams of {N_MEMBERS}), receivers' sensitivity -95 dBm + "
          f"U(-{args.spread_db:g}, +{args.spread_db:g}); {args.jobs} job(s)", flush=True)
    results = run_cases(run_case, floors, seeds, args.spread_db, args.jobs, "clips-bench-sensitivity-",
                        lambda r: f"sensitivities {r['sensitivities']}; fitted {r['fitted']}")
    n = N_MEMBERS * len(results)
    print(f"\nmembers converged / within 50 m / median error <= 3 m after / both goals / wrong fixes, of {n} "
          f"({len(floors)} floors x {len(seeds)} seeds, teams of {N_MEMBERS})")
    print(f"{'row':34s} | {'conv / <=50 m / <=3 m / both / wrong':>36s}")
    print("-" * 74)
    for row in ROWS:
        tot = sum(r["rows"][row] for r in results)
        print(f"{row:34s} | {cell(tot):>36s}")
    errs = [e for r in results for e in r["fit_errors_db"]]
    fitted = sum(len(r["fitted"]) for r in results)
    if errs:
        print(f"rehearsal fit: {fitted} of {n} receivers fitted; |fitted - true| median {np.median(errs):.2f} dB, "
              f"worst {max(errs):.2f} dB")
    else:
        print(f"rehearsal fit: none of the {n} receivers could be fitted")
    print(json.dumps({"rows": {row: sum(r["rows"][row] for r in results).tolist() for row in ROWS}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
