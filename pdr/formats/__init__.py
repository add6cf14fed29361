"""Recording loaders: one module per logger app, each returning a :class:`pdr.recording.Recording`.

=====================  ======================================================================
format name            what it reads
=====================  ======================================================================
``ilc``                Indoor Location Competition 2.0 path files (``*.txt``)
``sensor_logger``      Sensor Logger exports: a folder or ``.zip`` of CSVs (or one of its CSVs)
``phyphox``            phyphox CSV exports: a folder or ``.zip`` (``Raw Data.csv`` or one CSV
                       per sensor, ``meta/time.csv``), or one of its CSVs
``physics_toolbox``    Physics Toolbox Sensor Suite CSV (acceleration in g)
``androsensor``        AndroSensor CSV (first line ``sep=;``)
``getsensordata``      GetSensorData / IPIN competition logfiles (``ACCE;...`` records)
``oxford``             Oxford step-counter DataSet: a recording folder (``accelerometer.csv``
                       [+ ``stepcounter.csv``]), one such ``accelerometer.csv``, or a validation CSV
``csv``                a generic CSV: a time column plus x, y, z columns named in the header
=====================  ======================================================================

Every loader returns SI units (m/s², rad/s, µT, hPa; rotation as a unit quaternion qx, qy, qz, qw)
on one clock in seconds, the recording's own (unix seconds where the file has them).  Columns are
looked up by header name, never by position.  The format is detected from the content
(:func:`detect_format`); ``format=`` forces one.

Row validation, timing clean-up (sorting, duplicates, gaps) and the sane magnitude limits are
documented in :mod:`pdr.formats._common`; the generic CSV's ``columns`` and ``units`` overrides in
:mod:`pdr.formats.generic_csv`.
"""

from __future__ import annotations

import os
from typing import Callable, Mapping

from ..errors import DataError, FormatError, warn
from ..recording import Recording
from . import _common as C
from . import androsensor, generic_csv, getsensordata, ilc, oxford, phyphox, physics_toolbox, sensor_logger

_LOADERS: dict[str, Callable[..., Recording]] = {
    ilc.NAME: ilc.load,
    sensor_logger.NAME: sensor_logger.load,
    phyphox.NAME: phyphox.load,
    physics_toolbox.NAME: physics_toolbox.load,
    androsensor.NAME: androsensor.load,
    getsensordata.NAME: getsensordata.load,
    oxford.NAME: oxford.load,
    generic_csv.NAME: generic_csv.load,
}

#: Names accepted by ``format=`` / ``--format``, in detection order.
FORMAT_NAMES: tuple[str, ...] = tuple(_LOADERS)

find_gaps = C.find_gaps

__all__ = ["FORMAT_NAMES", "detect_format", "load_recording", "find_gaps"]


def _known() -> str:
    return ", ".join(FORMAT_NAMES)


def _detect_bundle(b: C.Bundle) -> str | None:
    if oxford.sniff_bundle(b):
        return oxford.NAME
    if sensor_logger.sniff_bundle(b):
        return sensor_logger.NAME
    if phyphox.sniff_bundle(b):
        return phyphox.NAME
    return None


def _detect_text(head: str) -> str | None:
    for mod in (ilc, getsensordata, androsensor, sensor_logger, phyphox, physics_toolbox, oxford, generic_csv):
        if mod.sniff(head):
            return mod.NAME
    return None


def detect_format(path: str | os.PathLike) -> str:
    """Name of the format of ``path``, found by sniffing the content (not the file name alone).

    Raises
    ------
    InputNotFoundError
        ``path`` does not exist.
    FormatError
        Empty, binary or unrecognised content; the message lists the format names.
    """
    p = C.check_exists(path)
    if p.is_dir():
        name = _detect_bundle(C.Bundle(p))
        if name is None:
            raise FormatError(
                "cannot tell which logger app wrote this folder (no Sensor Logger, phyphox or Oxford CSVs in it); "
                f"point at one recording's folder or file, or pass --format NAME, one of: {_known()}",
                p,
            )
        return name
    if C.looks_like_zip(p):
        name = _detect_bundle(C.Bundle(p))
        if name is None:
            raise FormatError(
                f"cannot tell which logger app wrote this zip archive; pass --format NAME, one of: {_known()}", p
            )
        return name
    head = C.head_text(p)
    name = _detect_text(head)
    if name is None:
        raise FormatError(
            "cannot tell the format of this file (no known header or record type); "
            f"pass --format NAME, one of: {_known()}",
            p,
        )
    return name


def load_recording(
    path: str | os.PathLike,
    format: str | None = None,
    columns: Mapping | None = None,
    units: Mapping | None = None,
) -> Recording:
    """Load a phone recording into a :class:`~pdr.recording.Recording` (SI units, one clock in s).

    Parameters
    ----------
    path : str or PathLike
        A file, a folder or a zip archive.
    format : str, optional
        One of :data:`FORMAT_NAMES`; default: detected from the content.
    columns, units : mapping, optional
        Column-name and unit overrides of the generic CSV (see :mod:`pdr.formats.generic_csv`);
        giving either without ``format`` selects ``"csv"``.

    Raises
    ------
    InputNotFoundError, FormatError, DataError
        With the path and, where known, the line.  Recoverable problems (a few bad lines,
        duplicate or out-of-order timestamps, gaps) are :class:`~pdr.errors.ClipsWarning` warnings.
    """
    p = C.check_exists(path)
    if format is None:
        format = generic_csv.NAME if (columns or units) and p.is_file() and not C.looks_like_zip(p) else detect_format(p)
    if format not in _LOADERS:
        raise FormatError(f"unknown format {format!r}; use one of: {_known()}", p)
    if (columns or units) and format != generic_csv.NAME:
        raise FormatError(f"column and unit overrides apply to the generic 'csv' format only, not {format!r}", p)
    rec = _LOADERS[format](p, columns=columns, units=units)
    if not any(len(s) for s in rec.sensors.values()):
        raise DataError("the recording holds no sensor samples", p)
    spans = [(n, float(s.t_s[0]), float(s.t_s[-1])) for n, s in rec.sensors.items() if len(s) > 1]
    if len(spans) > 1 and max(a for _, a, _ in spans) > min(b for _, _, b in spans):
        first = min(spans, key=lambda x: x[2])
        last = max(spans, key=lambda x: x[1])
        warn(
            f"the sensors do not overlap in time ({first[0]} ends at {first[2]:.3f} s, {last[0]} starts at "
            f"{last[1]:.3f} s); are these files from one recording?",
            p,
        )
    return rec
