"""Regenerate recordings/demo/, the bundled scenario of `clips demo` (deterministic: same seed, same files).

    python recordings/make_demo.py            # writes recordings/demo/
    python recordings/make_demo.py --out DIR  # somewhere else

A team of five walks room-to-room routes through recordings/floorplans/building48.txt; their phones'
signals come from pdr.synth (the project's gait synthesizer), the beacons from the path-loss model plus
N(0, 4 dB) noise, lost below -95 dBm.  See clips_fusion/demo_scenario.py for the model.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clips_fusion.demo_scenario import DEMO_DIR, DemoConfig, build_demo_scenario  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=DEMO_DIR, help=f"scenario folder to write (default {DEMO_DIR})")
    ap.add_argument("--seed", type=int, default=DemoConfig.seed)
    ap.add_argument("--members", type=int, default=DemoConfig.n_members)
    args = ap.parse_args(argv)
    if args.out.exists():
        shutil.rmtree(args.out)
    folder = build_demo_scenario(args.out, DemoConfig(n_members=args.members, seed=args.seed), progress=lambda m: print(m))
    size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    print(f"wrote {folder} ({size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
