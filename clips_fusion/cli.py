"""The ``clips`` command line: the one place that imports everything.

Each subcommand lives in ``clips_fusion/commands/<name>.py`` and exposes

* ``HELP`` — one line for the command list;
* ``add_arguments(parser)`` — its options (the parser's description is the module docstring);
* ``run(args) -> int`` — the work; raises :class:`pdr.errors.ClipsError` for bad input.

Errors become ``error: <file>[:<line>]: <message>`` on stderr with exit status 2; so do the operating
system's refusals (permission denied, disk full, a file where a folder should be: :func:`os_error_text`).
Warnings become ``warning: ...`` lines and the work goes on.  Nothing else prints a traceback to a user.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import re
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


class CommandLineParser(argparse.ArgumentParser):
    """argparse with the house's error line: ``error: clips CMD: <what is wrong>; see `clips CMD --help```
    and exit status 2 (argparse's own form is a usage block and a ``clips CMD: error:`` line).
    The sub-command parsers are of this class too (``add_subparsers`` makes them of the parent's)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.commands: dict[str, argparse.ArgumentParser] = {}  # command name -> its parser (build_parser)

    def error(self, message: str):
        missing = re.search(r"argument (--[\w-]+): expected one argument", message)
        if missing:  # argparse takes "-5,3" for an option: the value has to follow an '='
            message += f" (a value that starts with '-' is written {missing.group(1)}=-VALUE)"
        self.exit(2, f"error: {self.prog}: {message}; see `{self.prog} --help`\n")

    def parse_args(self, args=None, namespace=None):
        """As argparse's, but arguments left over after a command are that command's error
        (``clips pdr a b``: "error: clips pdr: unrecognized arguments: b"), not the top parser's."""
        ns, extra = self.parse_known_args(args, namespace)
        if extra:
            self.commands.get(getattr(ns, "command", None), self).error(f"unrecognized arguments: {' '.join(extra)}")
        return ns


def build_parser() -> argparse.ArgumentParser:
    parser = CommandLineParser(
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
        parser.commands[name] = p
    return parser


def _format_warning(message, category, filename, lineno, file=None, line=None):
    if issubclass(category, ClipsWarning):
        return f"warning: {message}\n"
    return f"warning: {message}\n"


_OS_ADVICE = {
    errno.EACCES: "permission denied; choose a place you can write to or fix the permissions",
    errno.EPERM: "operation not permitted; choose a place you can write to or fix the permissions",
    errno.EROFS: "the file system is read-only; choose another place",
    errno.ENOSPC: "no space left on the device; free some space and run again (nothing was replaced)",
    errno.EEXIST: "a file is in the way where a folder is needed; move it or choose another path",
    errno.ENOTDIR: "a file is in the way where a folder is needed; move it or choose another path",
    errno.EISDIR: "is a folder where a file is needed; give a file name",
    errno.ENOENT: "no such file or folder; check the path",
    errno.ENAMETOOLONG: "the path is too long; choose a shorter one",
}


def os_error_text(e: OSError) -> str:
    """``<file>: <what is wrong, what to do>`` for an error the operating system raised."""
    where = e.filename if e.filename is not None else None
    if getattr(e, "filename2", None) is not None and e.errno in (errno.EISDIR, errno.ENOTDIR, errno.EEXIST):
        where = e.filename2  # os.replace(tmp, dst): the destination is the user's path
    what = _OS_ADVICE.get(e.errno, f"{e.strerror or e}")
    return f"{where}: {what}" if where is not None else what


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``clips`` console script; returns the exit status."""
    warnings.formatwarning = _format_warning
    warnings.simplefilter("default", ClipsWarning)
    # matplotlib's font fallback ("Glyph 26446 missing from font(s) DejaVu Sans", once per figure for a
    # member named in another script): the name is drawn as boxes, and it is in every CSV as written
    warnings.filterwarnings("ignore", message=r"Glyph \d+ .*missing from font")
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
    except BrokenPipeError:
        return 0
    except OSError as e:  # the file system refused (permissions, disk full, a file in the way)
        print(f"error: {os_error_text(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted; outputs already in place are unchanged", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
