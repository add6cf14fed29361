"""``python -m profiler_app PROFILE.json``: the same app as ``clips profile PROFILE.json``."""

import sys

from pdr.errors import ClipsError

from .app import check_profile_path, run

if len(sys.argv) != 2 or sys.argv[1].startswith("-"):
    print("usage: python -m profiler_app PROFILE.json   (see `clips profile --help`)", file=sys.stderr)
    sys.exit(2)
try:
    check_profile_path(sys.argv[1])
except ClipsError as e:
    print(f"error: {e}", file=sys.stderr)
    sys.exit(2)
sys.exit(run(sys.argv[1]))
