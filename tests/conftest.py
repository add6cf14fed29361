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


@pytest.fixture
def clips(capsys):
    """``clips(*args) -> (status, stdout, stderr)`` like :func:`run_clips`, but warnings reach stderr as
    they do outside pytest (each shown once per place, as Python's default filter does)."""
    import sys
    import warnings

    from clips_fusion.cli import main

    def show(message, category, filename, lineno, file=None, line=None):
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))

    def run(*args):
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            warnings.showwarning = show
            code = main([str(a) for a in args])
        out = capsys.readouterr()
        return code, out.out, out.err

    return run


@pytest.fixture(scope="session")
def small_scenario(tmp_path_factory) -> Path:
    """A 3-member team on small20 (30 m walks at 25 Hz, beacons, truth): the demo generator, shrunk.
    Shared by the test files: copy it before changing anything in it."""
    import warnings

    from clips_fusion.demo_scenario import DemoConfig, build_demo_scenario

    d = tmp_path_factory.mktemp("scenario") / "small"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        build_demo_scenario(d, DemoConfig(n_members=3, floorplan="small20.txt", walk_m=30, fs_hz=25.0))
    return d


def scenario_problems(folder: Path) -> list[str]:
    """Every problem :func:`clips_fusion.scenario.load_scenario` reports for ``folder`` (it must
    refuse the scenario); warnings are silenced."""
    import warnings

    from clips_fusion.scenario import load_scenario
    from pdr.errors import ScenarioError

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ScenarioError) as e:
            load_scenario(folder)
    return list(e.value.problems)
