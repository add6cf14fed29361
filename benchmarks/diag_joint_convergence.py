"""Diagnostic: why a member of an ILC team does or does not converge (benchmark only).

    python benchmarks/diag_joint_convergence.py [--seed 1] [--teams round-robin|area|both]
                                                [--joint-options JSON] [--every-m 6]
    python benchmarks/diag_joint_convergence.py --demo building100:12 [--seed 1] ...

The same teams, floor plan, dead reckoning (the phones') and simulated beacons as
benchmarks/bench_locate_ilc.py's ``joint`` row with the same ``--seed`` and ``--teams``; ``clips locate``'s joint
engine with ``--joint-options`` (JointParams keywords).  At every displacement event it records
each member's state after the convergence rule ran (:meth:`JointTeamLocalizer._update_convergence`):

* ``r80``: the radius around the reported centre that holds ``converge_mass`` (80 %) of the
  belief (the rule converges a member at <= ``converge_radius_m`` for ``converge_hold`` events in a
  row and releases it above ``release_radius_m``);
* ``err``: the distance from the reported centre to the truth (read only to score);
* ``nearest``: the distance from the truth to the member's nearest hypothesis (did the search
  keep a hypothesis there?), and ``gap``: how far that hypothesis is below the best, in nats, by
  the score the pruning reads (the belief, or the walls alone before BP), and by the walls alone;
* ``H``: how many hypotheses the member holds, ``units`` while it is still on its coarse start
  units, ``unpaired`` before it enters the pair factors, ``CONV`` while converged.

Per member it prints a row every ``--every-m`` metres walked, every release (with the radius that
caused it, or "jump" for :func:`clips_fusion.team.jumped_from_fix`), and every rigid-shift check
(the unshifted placement's share of the probability, the best other shift, the margin in nats).
The twelfth session's breakdown of the misses (docs/measurements.md) came from this script.

``--demo FLOOR:N`` diagnoses instead the synthetic team of ``N`` on the bundled plan ``FLOOR`` that
benchmarks/bench_large_teams.py builds for the same ``--seed`` (realistic phones, 150 m walks,
σ 5 dB), run as ``clips locate --engine joint`` runs it (needs no ../shared).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_locate_ilc as ilc  # noqa: E402  (the benchmark's teams and scenario builder)


def _logging_engine(make_engine, log: list, engines: list):
    """``clips_fusion.locate.make_engine`` that wraps the joint engine's convergence update to append
    ``(member, walked m, t s, r80 m, centre, converged, H, on units, paired, released)`` to ``log``
    (and the engine to ``engines``)."""

    def make(*args, **kwargs):
        eng = make_engine(*args, **kwargs)
        update = getattr(eng, "_update_convergence", None)
        if update is None:  # the paper's engine: nothing to log
            return eng

        def logged(m):
            was = m.latched
            update(m)
            *_, centre, _, radius = eng._summary_of(m)
            log.append((m.name, m.walked_m, m.t_last_s, radius, centre, m.latched, len(m.hyps), m.unit is not None,
                        eng._in_pairs(m), was and not m.latched, np.array(m.hyps.xy, dtype=np.float32),
                        np.array(m.hyps.unary, dtype=np.float32), None if m.belief is None else np.array(m.belief, np.float32)))

        eng._update_convergence = logged
        engines.append(eng)
        return eng

    return make


def truth_error_m(truth, member: str, t_s: float, centre) -> float:
    tt, txy = truth.track(member)
    x, y = np.interp(t_s, tt, txy[:, 0]), np.interp(t_s, tt, txy[:, 1])
    return float(np.hypot(centre[0] - x, centre[1] - y))


def report(label: str, team, sc, res, log: list, eng, every_m: float) -> None:
    """Print each member's convergence log (rows every ``every_m`` m walked, releases, shift checks)."""
    for k, name in enumerate(sc.spec.member_names):
        s = res.summaries[name]
        conv = "never" if s.distance_to_converge_m is None else f"{s.distance_to_converge_m:.0f} m"
        length = f"{ilc.mission_length_m(team[k]):.0f} m walked, " if team is not None else ""
        fin = "" if s.final_error_m is None else f", final error {s.final_error_m:.1f} m"
        print(f"\n{label} {name}: {length}converged for good: {conv}{fin}")
        last = -np.inf
        for (n, walked, t_s, r80, centre, conv_now, n_h, units, paired, released, hyps_xy, unary, belief) in log:
            if n != name:
                continue
            err = truth_error_m(sc.truth, name, t_s, centre)
            near, i_near = nearest_hypothesis_m(sc.truth, name, t_s, hyps_xy)
            score = unary if belief is None else belief
            gaps = f"  gap {score.max() - score[i_near]:5.1f} nats (walls {unary.max() - unary[i_near]:5.1f})"
            if released:
                why = f"r80 {r80:.1f} m" if r80 > eng.params.release_radius_m else "jump"
                print(f"  {walked:6.1f} m  released ({why}), err {err:.1f} m")
            if walked - last >= every_m:
                last = walked
                state = " units" if units else ("" if paired else " unpaired")
                print(f"  {walked:6.1f} m  r80 {r80:6.1f} m  err {err:6.1f} m  nearest {near:6.1f} m{gaps}  H {n_h:5d}{state}"
                      f"{'  CONV' if conv_now else ''}")
        for (n, walked, mass, other, margin) in eng.shift_checks:
            if n == name:
                print(f"  {walked:6.1f} m  shift check: unshifted {mass:.3f}, best other shift {other}, "
                      f"margin {margin:.1f} nats")


def diagnose_demo(args) -> int:
    """``--demo FLOOR:N``: bench_large_teams.py's team, ``clips locate --engine joint``'s settings."""
    import bench_large_teams as large

    import clips_fusion.locate as L
    from clips_fusion.demo_scenario import build_demo_scenario
    from clips_fusion.scenario import load_scenario

    floor, _, n = args.demo.partition(":")
    warnings.simplefilter("ignore")
    settings = L.LocateSettings(engine="joint")
    extra = json.loads(args.joint_options)
    if extra:
        settings = replace(settings, engine_options={**settings.engine_options, **extra})
    make_engine = L.make_engine
    with tempfile.TemporaryDirectory(prefix="clips-diag-conv-") as tmp:
        folder = build_demo_scenario(Path(tmp) / "team", large.team_config(int(n), floor, args.seed))
        sc = load_scenario(folder)
        log: list = []
        engines: list = []
        L.make_engine = _logging_engine(make_engine, log, engines)
        try:
            res = L.run_locate(sc, settings)
        finally:
            L.make_engine = make_engine
        report(f"{floor} team of {n}, seed {args.seed}", None, sc, res, log, engines[0], args.every_m)
    return 0


def nearest_hypothesis_m(truth, member: str, t_s: float, hyps_xy: np.ndarray) -> tuple[float, int]:
    """How far the member's nearest hypothesis is from the truth at ``t_s`` (did the search keep
    it?), and its index."""
    tt, txy = truth.track(member)
    x, y = np.interp(t_s, tt, txy[:, 0]), np.interp(t_s, tt, txy[:, 1])
    d = np.hypot(hyps_xy[:, 0] - x, hyps_xy[:, 1] - y)
    k = int(np.argmin(d))
    return float(d[k]), k


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=1, help="beacon seed, as bench_locate_ilc.py's --seed")
    ap.add_argument("--teams", default="both", choices=("round-robin", "area", "both"))
    ap.add_argument("--joint-options", default="{}", help="JSON: JointParams keywords")
    ap.add_argument("--every-m", type=float, default=6.0, help="a row per member every this many metres walked")
    ap.add_argument("--demo", metavar="FLOOR:N", help="bench_large_teams.py's team of N on bundled plan FLOOR instead")
    ap.add_argument("--data", type=Path, default=None, help="an ILC 2.0 floor folder, as bench_locate_ilc.py's --data")
    args = ap.parse_args(argv)
    if args.demo:
        from clips_fusion.demo_scenario import FLOORPLANS

        floor, _, n = args.demo.partition(":")
        if not (FLOORPLANS / f"{floor}.txt").exists() or not n.isdigit() or not 2 <= int(n) <= 16:
            ap.error(f"--demo {args.demo}: give FLOOR:N, a bundled plan "
                     f"({', '.join(q.stem for q in sorted(FLOORPLANS.glob('*.txt')))}) and a team of 2-16")
        return diagnose_demo(args)
    if args.data is None:
        if not ilc.DATA.exists():
            print(f"skipped: {ilc.DATA} is absent (the real data lives in ../shared/data beside a checkout)")
            return 0
        args.data = ilc.DATA
    problem = ilc.check_floor_folder(args.data)
    if problem:
        print(f"error: {args.data}: {problem}; give --data an ILC 2.0 floor folder such as .../site2/F4", file=sys.stderr)
        return 2
    warnings.simplefilter("ignore")
    import clips_fusion.locate as L
    from clips_fusion.floorplan import load_floorplan
    from clips_fusion.rssmap import cached_rssmap
    from clips_fusion.scenario import load_scenario

    from pdr.errors import ClipsError

    walks = ilc.load_walks(args.data)
    try:
        fp = load_floorplan(args.data / "geojson_map.json", cell_m=2.0)
    except ClipsError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    rssmap = cached_rssmap(fp)
    sets = []
    if args.teams in ("round-robin", "both"):
        sets.append(("round-robin", ilc.round_robin_teams(walks, 40.0, 6)))
    if args.teams in ("area", "both"):
        sets.append(("area", ilc.area_teams(ilc.chain_walks(walks, 5.0), 60.0, 20.0, 6)))
    settings = ilc.make_variants("bayes", False)[ilc.JOINT]
    extra = json.loads(args.joint_options)
    if extra:
        settings = replace(settings, engine_options={**settings.engine_options, **extra})
    make_engine = L.make_engine
    with tempfile.TemporaryDirectory(prefix="clips-diag-conv-") as tmp:
        for k, (label, teams) in enumerate(sets):
            for ti, team in enumerate(teams):
                folder = ilc.build_team_scenario(Path(tmp) / f"{label}{ti}", team, 5.0, args.seed + 100 * k + ti, fp,
                                                 rssmap, 10.0, data=args.data)
                sc = load_scenario(folder)
                disp = L.member_dead_reckoning(sc)
                log: list = []
                engines: list = []
                L.make_engine = _logging_engine(make_engine, log, engines)
                try:
                    res = L.run_locate(sc, settings, displacements=disp[0], paths=disp[1], rssmap=rssmap)
                finally:
                    L.make_engine = make_engine
                report(f"{label} team {ti}", team, sc, res, log, engines[0], args.every_m)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
