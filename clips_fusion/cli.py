"""The ``clips`` command line: the one place that imports everything.

Each subcommand lives in ``clips_fusion/commands/<name>.py`` and exposes

* ``HELP`` — one line for the command list;
* ``add_arguments(parser)`` — its options (the parser's description is the module docstring);
* ``run(args) -> int`` — the work; raises :class:`pdr.errors.ClipsError` for bad input.

Errors become ``error: <file>[:<line>]: <message>`` on stderr with exit status 2; warnings become
``warning: ...`` lines and the work goes on.  Nothing else prints a traceback to a user.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from pdr.errors import ClipsError, ClipsWarning, ScenarioError

from . import __version__

# Order = order in `clips --help`.
COMMANDS = ("demo", "info", "pdr", "calibrate", "profile", "rssmap", "simulate", "locate")


def _load_commands():
    mods = {}
    for name in COMMANDS:
        try:
            mods[name] = importlib.import_module(f"clips_fusion.commands.{name}")
        except ModuleNotFoundError as e:  # a command not built yet
            if e.name != f"clips_fusion.commands.{name}":
                raise
    return mods


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="clips",
        description=(
            "Infrastructure-free collaborative indoor positioning (CLIPS). A team's phones dead-reckon "
            "with their inertial sensors, hear each other's Wi-Fi beacons, match the path loss against a "
            "map simulated from the floor plan, and eliminate grid candidates as they walk."
        ),
        epilog="Run `clips COMMAND --help` for the details and examples of each command.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"clips {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, mod in _load_commands().items():
        p = sub.add_parser(
            name,
            help=mod.HELP,
            description=mod.__doc__,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def _format_warning(message, category, filename, lineno, file=None, line=None):
    if issubclass(category, ClipsWarning):
        return f"warning: {message}\n"
    return f"warning: {message}\n"


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``clips`` console script; returns the exit status."""
    warnings.formatwarning = _format_warning
    warnings.simplefilter("default", ClipsWarning)
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        for p in e.problems:
            print(f"error: {p}", file=sys.stderr)
        return 2
    except ClipsError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted; outputs already in place are unchanged", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
