"""Physics Toolbox Sensor Suite (Vieyra Software) CSV exports.

One table, often after a leading blank line, with a trailing separator on every line::

    time,gFx,gFy,gFz,ax,ay,az,wx,wy,wz,
    0.076920,-0.1438,0.4596,0.8090,0.0000,0.0000,0.0000,0.0000,0.0000,0.0000,

Columns (by name): ``time`` seconds; ``gFx gFy gFz`` g-force in **g** (x 9.80665 ->
``accelerometer``, with gravity); ``ax ay az`` linear acceleration m/s²; ``wx wy wz`` rad/s;
``Bx By Bz`` µT; ``p`` hPa.  Delimiter and decimal comma are sniffed.

"Multi record" files write every sensor on every row, holding a sensor's last value until it
updates (sample-and-hold).  Each sensor keeps only the rows where its value changes, and its
leading all-zero rows (before its first reading) are dropped; ``meta["held_rows_dropped"]``
counts them.  A repeated header line (a second record appended) is skipped; when the clock
restarts there, the longest recording is read, with a warning (:func:`._common.clock_restarts`).
"""

from __future__ import annotations

import re

import numpy as np

from ..errors import FormatError
from ..recording import ACCELEROMETER, GYROSCOPE, LINEAR_ACCELERATION, MAGNETOMETER, PRESSURE, Recording
from . import _common as C

NAME = "physics_toolbox"

_GROUPS = (
    (ACCELEROMETER, ("gfx", "gfy", "gfz"), C.G_MPS2),
    (LINEAR_ACCELERATION, ("ax", "ay", "az"), 1.0),
    (GYROSCOPE, ("wx", "wy", "wz"), 1.0),
    (MAGNETOMETER, ("bx", "by", "bz"), 1.0),
    (PRESSURE, ("p",), 1.0),
)


def _header(head: str) -> tuple[int, str] | None:
    for i, ln in enumerate(head.split("\n")):
        if ln.strip():
            return i, ln
    return None


def _norm(n: str) -> str:
    return re.sub(r"\s*\(.*\)\s*$", "", n).strip().lower()


def sniff(head: str) -> bool:
    h = _header(head)
    if h is None:
        return False
    sep, _ = C.sniff_delimiter(h[1], head.split("\n")[h[0] + 1 : h[0] + 10])
    names = [_norm(x) for x in C.split_header(h[1], sep)]
    if not names or names[0] != "time":
        return False
    # (its Linear Accelerometer export alone: time,ax,ay,az,aT: m/s² without gravity, with the total aT)
    return "gfx" in names or ("wx" in names and "ax" in names) or ("bx" in names and "time" in names) or \
        ("ax" in names and "at" in names)


def held_changes(values: np.ndarray) -> np.ndarray:
    """Mask of rows where a sample-and-hold sensor has a new value (first non-zero row onward)."""
    n = len(values)
    if n == 0:
        return np.zeros(0, dtype=bool)
    nz = np.flatnonzero(np.any(values != 0, axis=1))
    keep = np.zeros(n, dtype=bool)
    if len(nz) == 0:
        return keep
    first = nz[0]
    keep[first] = True
    same = np.all(values[first + 1 :] == values[first:-1], axis=1)
    keep[first + 1 :] = ~same
    return keep


def held_changes_reference(values) -> np.ndarray:
    """Plain loop version of :func:`held_changes` (kept for the agreement test)."""
    keep, started, last = [], False, None
    for row in np.asarray(values).tolist():
        if not started:
            started = any(v != 0 for v in row)
            keep.append(started)
        else:
            keep.append(row != last)
        last = row
    return np.array(keep, dtype=bool)


def load(path, **_opts) -> Recording:
    p = C.check_exists(path)
    text = C.read_text(p)
    h = _header(text[:65536])
    if h is None:
        raise FormatError("the file is empty", p)
    table = C.parse_table(text, p, h[0])
    names = {_norm(str(c)): str(c) for c in table.df.columns[: table.n_header_fields]}
    if "time" not in names:
        raise FormatError(f"no 'time' column in the header ({', '.join(names.values())})", p, h[0] + 1)
    t = table.numeric(names["time"])
    C.first_bad_time_line(table, t)
    sensors, held = {}, 0
    for sensor, cols, scale in _GROUPS:
        if not all(c in names for c in cols):
            continue
        real = [names[c] for c in cols]
        v = np.column_stack([table.numeric(c) for c in real])
        fin = np.all(np.isfinite(v), axis=1)
        keep = np.ones(len(v), dtype=bool)
        keep[fin] = held_changes(v[fin])
        held += int(np.count_nonzero(~keep))
        if not keep.any():
            continue
        s = C.sensor_from_table(table, sensor, t, real, scale=scale, row_mask=keep)
        if s is not None:
            sensors[sensor] = s
    if not sensors:
        raise FormatError(
            "no Physics Toolbox sensor columns (gFx/gFy/gFz, ax/ay/az, wx/wy/wz, Bx/By/Bz, p) with readings", p
        )
    return Recording(sensors, format=NAME, source=str(p), meta={"held_rows_dropped": str(held)})
