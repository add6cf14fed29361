"""Shared fixtures: where the real data lives, and a runner for the `clips` command line."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("CLIPS_SHARED_DATA", ROOT.parent / "shared" / "data"))


# A small walled floor plan (paper's text format, 2 m cells): rooms, corridors and dead ends.
SMALL_PLAN_TEXT = """
WWWWWWWWWWWWWWWW
W11111111111111W
W1WWW1WWWW1WWW1W
W1W11111W111W11W
W1W1W11WW1W1W11W
W111W11W11W1111W
W1WWWWW1WWWW1WWW
W11111111111111W
W1WW1WWW1WWWW11W
W1W0011W111W011W
W1W0011W1W1W011W
W11111111111111W
WWWWWWWWWWWWWWWW
"""


def shared_path(*parts: str) -> Path:
    """Path under ../shared/data, or skip the test with the reason when it is absent."""
    p = SHARED_DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"real data not available: {p} is absent (it lives in ../shared/data beside a checkout)")
    return p


@pytest.fixture
def run_clips(capsys):
    """Run ``clips ARGS...`` in-process; returns (exit_status, stdout, stderr)."""
    from clips_fusion.cli import main

    def _run(*args: str):
        code = main([str(a) for a in args])
        out = capsys.readouterr()
        return code, out.out, out.err

    return _run
