"""Recording loaders: one module per logger app, each returning a :class:`pdr.recording.Recording`.

=====================  ======================================================================
format name            what it reads
=====================  ======================================================================
``ilc``                Indoor Location Competition 2.0 path files (``*.txt``)
``sensor_logger``      Sensor Logger exports: a folder or ``.zip`` of CSVs (or one of its CSVs),
                       or its JSON or SQLite export (one file)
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
from dataclasses import replace
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from ..errors import ClipsError, DataError, FormatError, warn
from ..recording import ACCELEROMETER, LINEAR_ACCELERATION, Recording, SensorSeries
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

__all__ = ["FORMAT_NAMES", "detect_format", "load_recording", "longest_part", "find_gaps"]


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


def _lone_file(folder, forced: bool = False) -> Path | None:
    """The one file of a folder holding nothing else (hidden files aside) when its content is a
    recording format (any content when the format is ``forced``), else ``None``."""
    try:
        entries = [q for q in Path(folder).iterdir() if not q.name.startswith(".")]
    except OSError:
        return None
    if len(entries) != 1 or not entries[0].is_file() or C.looks_like_zip(entries[0]):
        return None
    if forced or sensor_logger.is_record_export(entries[0]):
        return entries[0]
    try:
        return entries[0] if _detect_text(C.head_text(entries[0])) is not None else None
    except ClipsError:
        return None


_BUNDLE_FORMATS = (oxford.NAME, sensor_logger.NAME, phyphox.NAME)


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
        lone = _lone_file(p) if name is None else None
        if lone is not None:
            return detect_format(lone)
        if name is None:
            raise FormatError(
                "cannot tell which logger app wrote this folder (no Sensor Logger, phyphox or Oxford CSVs in it); "
                f"point at one recording's folder or file, or pass --format NAME, one of: {_known()}",
                p,
            )
        return name
    C.check_not_spreadsheet(p)
    if C.looks_like_zip(p):
        b = C.Bundle(p)
        name = _detect_bundle(b)
        if name is None:
            files = [m for m in b.members if not m.rsplit("/", 1)[-1].startswith(".")]
            if sensor_logger.zipped_record_export(p):  # the app's JSON / SQLite export, zipped
                return sensor_logger.NAME
            if len(files) == 1:  # a file zipped for mailing or a cloud download: the loaders read files
                raise FormatError(
                    f"this zip archive holds one file, {files[0]}, not a Sensor Logger or phyphox export; "
                    f"unzip it and point at {files[0].rsplit('/', 1)[-1]}",
                    p,
                )
            raise FormatError(
                f"cannot tell which logger app wrote this zip archive; pass --format NAME, one of: {_known()}", p
            )
        return name
    if sensor_logger.is_record_export(p):
        return sensor_logger.NAME
    from .records import looks_like_sqlite, sqlite_table_names

    if looks_like_sqlite(p):
        tables = sqlite_table_names(p)
        raise FormatError(f"an SQLite database, but not a Sensor Logger export (tables: {', '.join(tables[:12]) or 'none'}"
                          f"{' ...' if len(tables) > 12 else ''}); export the recording as CSV, or pass --format NAME, "
                          f"one of: {_known()}", p)
    head = C.head_text(p)
    name = _detect_text(head)
    json_problem = sensor_logger.json_not_export(head, whole=p.stat().st_size < 65536) if name is None else None
    if json_problem:
        raise FormatError(json_problem, p)
    if name is None:
        raise FormatError(
            "cannot tell the format of this file (no known header or record type); "
            f"pass --format NAME, one of: {_known()}",
            p,
        )
    return name


def longest_part(rec: Recording, label=None, gap_s: float = C.SESSION_GAP_S) -> Recording:
    """``rec`` cut to its part with the most step-sensor samples when no sensor logs for more than
    ``gap_s`` somewhere (:func:`._common.session_spans`); ``rec`` itself when there is no such gap.

    What dead reckoning reads (``clips pdr``, ``clips calibrate``): a walk cannot be followed across
    such a gap, and one timestamp decades off would stretch the step detector's uniform grid beyond
    any memory.  :func:`load_recording` keeps the whole file (``clips info`` shows every part).

    Every sensor is cut to that part's time span (sensors left without samples are dropped); ground
    truth is kept from the middle of the gap before the part to the middle of the gap after it.
    One warning names the gap and the part read.
    """
    spans = C.session_spans([s.t_s for s in rec.sensors.values() if len(s)], gap_s)
    if len(spans) < 2:
        return rec
    counted = [n for n in (ACCELEROMETER, LINEAR_ACCELERATION) if rec.has(n)][:1] or list(rec.sensors)

    def samples(a: float, b: float) -> int:
        return sum(int(np.count_nonzero((rec.sensors[n].t_s >= a) & (rec.sensors[n].t_s <= b))) for n in counted)

    k = max(range(len(spans)), key=lambda i: (samples(*spans[i]), spans[i][1] - spans[i][0]))
    a, b = spans[k]
    sensors = {}
    for name, s in rec.sensors.items():
        keep = (s.t_s >= a) & (s.t_s <= b)
        if keep.any():
            sensors[name] = SensorSeries(s.t_s[keep], s.values[keep])
    lo = -np.inf if k == 0 else (spans[k - 1][1] + a) / 2
    hi = np.inf if k == len(spans) - 1 else (b + spans[k + 1][0]) / 2
    tr = rec.truth
    if tr.waypoints_t_s is not None:
        w = (tr.waypoints_t_s >= lo) & (tr.waypoints_t_s <= hi)
        tr = replace(tr, waypoints_t_s=tr.waypoints_t_s[w], waypoints_xy_m=tr.waypoints_xy_m[w])
    if tr.step_times_s is not None:
        st = tr.step_times_s[(tr.step_times_s >= lo) & (tr.step_times_s <= hi)]
        tr = replace(tr, step_times_s=st,
                     step_count=tr.step_count if len(st) == len(tr.step_times_s) else int(len(st)))
    gaps = [(spans[i][1], spans[i + 1][0]) for i in range(len(spans) - 1)]
    g0, g1 = max(gaps, key=lambda g: g[1] - g[0])
    dropped = {n for n in rec.sensors if n not in sensors}
    warn(
        f"no sensor logs anything for {C.duration_text(g1 - g0)} from t={g0:.3f} s to t={g1:.3f} s: the recording "
        f"has {len(spans)} parts; reading the one with the most samples, t={a:.3f} .. {b:.3f} s "
        f"({C.duration_text(b - a)})" + (f", without {', '.join(sorted(dropped))}" if dropped else "")
        + "; a timestamp far off is a glitch, long parts are separate recordings: split the file to read another",
        label if label is not None else rec.source,
    )
    return Recording(sensors, format=rec.format, source=rec.source, truth=tr, meta=rec.meta)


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
        A file, a folder or a zip archive; a folder holding one file and nothing else stands for
        that file.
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
        An hour or more without any sample stays in the recording (see :func:`longest_part`).
    """
    p = C.check_exists(path)
    if not (p.is_dir() or p.is_file()):  # a pipe, socket or device: reading it could wait for ever
        raise FormatError("is not a regular file or folder (a pipe, socket or device); save the recording to a file "
                          "and give that", p)
    if p.is_dir() and format not in _BUNDLE_FORMATS:
        # a folder holding one recording file (a cloud download, an unzipped mail attachment) stands for it
        lone = _lone_file(p, forced=format is not None)
        if lone is not None and (format is not None or _detect_bundle(C.Bundle(p)) is None):
            p = lone
    if format is None and (columns or units) and p.is_file() and not C.looks_like_zip(p):
        try:  # the overrides make it a generic CSV, unless it is plainly another logger's file
            seen = detect_format(p)
        except ClipsError:
            seen = generic_csv.NAME
        if seen != generic_csv.NAME:
            raise FormatError(f"this file is in the {seen!r} format, whose columns are known: drop --columns/--units "
                              "(they apply to the generic 'csv' format only), or give --format csv to read it as one anyway", p)
        format = generic_csv.NAME
    if format is None:
        format = detect_format(p)
    if format not in _LOADERS:
        raise FormatError(f"unknown format {format!r}; use one of: {_known()}", p)
    if p.is_file():
        C.check_not_spreadsheet(p)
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
