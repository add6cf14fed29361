"""Create, edit and try a per-user stride profile in a terminal app (paper Section IV-C.1, Fig. 5).

The app opens PROFILE (a JSON stride profile, the file `clips pdr --profile` reads); a file that
does not exist yet is created on the first save (^s).  On the Lap tab you give your name, height,
sex and the test distance (100 m by default), pick a speed (1-7 mph or a custom one), walk the lap
against the target lap time with the stopwatch (^t starts and stops it) and give the lap's step
count: type it, or let pdr count it in a recording of the lap.  Each lap adds a row: stride =
distance / steps, speed = distance / lap time.  Rows can be edited (e), redone (r) and deleted (d).
The Curve tab plots stride against speed with the curve pdr interpolates; the Preview tab applies
the profile to a recorded walk beside the static stride (the paper's Tables I-II, for you).

Input:  PROFILE.json (optional, created when absent); recordings in any format pdr reads.
Output: PROFILE.json, written atomically; an unreadable existing file is refused, never replaced.
Keys:   F1 help, ^t stopwatch, ^n add lap, ^s save, ^q quit (asks when there are unsaved
        changes), F2/F3/F4 tabs; mouse clicks work everywhere.  Made for 80x24; down to 60x20
        the rows wrap and the table's keys stand for its buttons.

Examples:
  clips profile ana.json                 # new profile (or continue an existing one)
  clips profile profiles/bob.json        # the folder must exist
  python -m profiler_app ana.json        # the same app without the clips command
"""

from __future__ import annotations

import argparse

HELP = "create or edit a stride profile (terminal app)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("profile", metavar="PROFILE.json", help="stride profile to open; created on first save if absent")


def run(args: argparse.Namespace) -> int:
    from profiler_app.app import check_profile_path, run as run_app

    path = check_profile_path(args.profile)
    return run_app(path)
