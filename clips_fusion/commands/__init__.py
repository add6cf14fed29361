"""Subcommands of ``clips``: one module each (see :mod:`clips_fusion.cli`).

Shared edge helpers for the commands live here: :func:`check_output_dir` and
:func:`check_output_file` refuse an ``--out`` that cannot be written *before* any work is done,
and :func:`check_number` validates a numeric option with a message naming the option, its value
and the allowed range.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from pdr.atomic import output_file_target
from pdr.errors import ClipsError


def _blocking_file(path: Path) -> Path | None:
    """The first ancestor of ``path`` that exists and is not a folder (so ``path`` cannot be made)."""
    for parent in path.parents:
        if parent.exists():
            return None if parent.is_dir() else parent
    return None


def _first_existing(path: Path) -> Path:
    for parent in path.parents:
        if parent.exists():
            return parent
    return Path(".")


def check_named_output(path, option: str, what: str) -> None:
    """An empty (or blank) output name is refused: ``Path("")`` is the current folder."""
    if not str(path).strip():
        raise ClipsError(f"{option} is empty; give {what}")


def check_output_dir(path, option: str = "--out") -> Path:
    """``path`` as an output folder, or a :class:`ClipsError` when it cannot be one.

    Refuses an existing file of that name, a file where a parent folder should be, and a parent
    the user may not write to, and an empty name (which would write into the current folder).
    Nothing is created here.
    """
    check_named_output(path, option, "a folder name, e.g. out")
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ClipsError(f"{option} must be a folder, but a file of that name exists; choose another path", out)
    blocker = _blocking_file(out)
    if blocker is not None:
        raise ClipsError(f"{option}: {blocker} is a file, so the folder {out} cannot be created; choose another path", out)
    where = out if out.exists() else _first_existing(out)
    if not os.access(where, os.W_OK | os.X_OK):
        raise ClipsError(f"{option}: no permission to write in {where}; choose a folder you can write to", out)
    return out


def check_output_file(path, option: str = "--out", example: str = "out.json") -> Path:
    """``path`` as an output file, or a :class:`ClipsError` when it cannot be one (see
    :func:`check_output_dir`)."""
    check_named_output(path, option, f"a file name, e.g. {example}")
    out = Path(path)
    if out.is_dir():
        raise ClipsError(f"{option} is a folder; give a file name, e.g. {out / example}", out)
    blocker = _blocking_file(out)
    if blocker is not None:
        raise ClipsError(f"{option}: {blocker} is a file, not a folder, so {out} cannot be written; choose another path", out)
    output_file_target(out)  # a device, pipe or socket is refused before any work
    where = _first_existing(out)
    if not os.access(where, os.W_OK | os.X_OK):
        raise ClipsError(f"{option}: no permission to write in {where}; choose a folder you can write to", out)
    return out


def check_number(value, option: str, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
                 unit: str = "") -> float | None:
    """``value`` (None passes) when finite and within ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``),
    else a :class:`ClipsError` naming the option, the value and the allowed range."""
    if value is None:
        return None
    v = float(value)
    ok = math.isfinite(v) and (lo is None or (v > lo if lo_open else v >= lo)) and (hi is None or v <= hi)
    if not ok:
        rng = f"{'(' if lo_open else '['}{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]"
        raise ClipsError(f"{option} {value!r} is outside the allowed range {rng}{' ' + unit if unit else ''}")
    return v


def check_seed(seed: int, option: str = "--seed") -> int:
    """``seed`` when it is a seed numpy's generators take (0 or more), else a :class:`ClipsError`."""
    if seed < 0:
        raise ClipsError(f"{option} {seed}: must be 0 or a positive whole number")
    return seed
