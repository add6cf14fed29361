"""Run the whole CLIPS job on the bundled synthetic team: the first command to try.

A team of five walks room-to-room routes through the bundled 96 m x 96 m test building
(recordings/floorplans/building48.txt).  Their phones' sensor signals come from the project's
own gait synthesizer, their peer-to-peer beacons from the path-loss model plus 4 dB of noise, and
the scenario carries the exact truth.  The scenario folder is recordings/demo/ (made by
recordings/make_demo.py); when it is absent, with --regenerate, or with a --members or --seed
other than the bundled team's (5, 2026), it is generated into DIR/scenario/ first, in a few
seconds.  Then it runs `clips locate` on it: dead reckoning, then, in time order, the beacon
rounds and the walls scored by the team engine (the joint engine, which --engine auto picks for
a team of this size; --engine clips runs the paper's candidate cells with location and
feasible-set sharing).

It prints where each member is, when each converged and how far it had walked, the error
against the truth, and where the pictures are.  DIR holds the same files as `clips locate`
(positions.csv, smoothed.csv/.png with the joint engine, candidates_*.png, tracks.png, fcr.png,
errors.csv/.png, summary.json, run.json).

Examples:
  clips demo
  clips demo --out /tmp/clips-demo --json
  clips demo --engine clips                                  # the paper's engine (about 10 s)
  clips locate recordings/demo --out out/demo --engine clips --no-share   # the paper's engine without sharing
"""

from __future__ import annotations

import json
import shlex
import sys
import time

HELP = "run the whole job on the bundled synthetic team (start here)"


def add_arguments(parser) -> None:
    parser.add_argument("--out", metavar="DIR", default="clips-demo", help="output folder (default: ./clips-demo)")
    parser.add_argument("--regenerate", action="store_true", help="generate the scenario into DIR/scenario/ instead of using recordings/demo/")
    parser.add_argument("--members", type=int, default=5, metavar="N", help="team size (2-16, default 5); another size generates the scenario")
    parser.add_argument("--seed", type=int, default=2026, help="random seed (default 2026); another seed generates the scenario")
    parser.add_argument("--engine", choices=("auto", "clips", "joint"), default="auto",
                        help="team engine, as in clips locate (default auto: joint for teams of up to 12, which the "
                             "demo's are; clips: the paper's candidate cells)")
    parser.add_argument("--json", action="store_true", help="print the per-member summary as JSON on stdout")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")


def run(args) -> int:
    from clips_fusion.demo_scenario import DEMO_DIR, DemoConfig, build_demo_scenario
    from clips_fusion.locate import LocateSettings, summary_json
    from clips_fusion.scenario import SCENARIO_FILE, load_scenario
    from pdr.errors import ClipsError

    from pdr.atomic import atomic_output_dir

    from . import check_output_dir, check_seed
    from .locate import format_summary, locate_to

    out = check_output_dir(args.out)
    check_seed(args.seed)
    t0 = time.perf_counter()
    bundled = (DEMO_DIR / SCENARIO_FILE).is_file() and not args.regenerate and args.members == 5 and args.seed == 2026
    if bundled:
        folder = DEMO_DIR
    else:
        try:
            cfg = DemoConfig(n_members=args.members, seed=args.seed)
        except ValueError as e:
            raise ClipsError(f"--members {args.members}: {e}" if "n_members" in str(e) else str(e)) from None
        folder = out / "scenario"
        if not args.quiet:
            print(f"demo: generating the scenario into {folder}", file=sys.stderr, flush=True)
        with atomic_output_dir(folder) as tmp:  # a failed generation leaves no half-written scenario
            build_demo_scenario(tmp, cfg, progress=None if args.quiet else (lambda m: print(f"demo:   {m}", file=sys.stderr, flush=True)))
    scenario = load_scenario(folder)
    result = locate_to(scenario, out, args, LocateSettings(engine=args.engine), "demo", quiet=args.quiet)
    if args.json:
        print(json.dumps(summary_json(result, scenario.spec.name), indent=2))
        return 0
    n = len(scenario.members)
    print(f"CLIPS demo: {n} members on {scenario.floorplan.n_accessible} cells of {scenario.spec.cell_m:g} m "
          f"({scenario.spec.floorplan.name}), scenario {folder}, team engine {result.engine}")
    print(format_summary(result, out, scenario.truth is not None))
    engine = "" if args.engine == "auto" else f" --engine {args.engine}"
    print(f"done in {time.perf_counter() - t0:.1f} s; rerun with `clips locate {shlex.quote(str(folder))} --out DIR{engine}`")
    return 0
