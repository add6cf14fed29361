"""AndroSensor (Fiv Asim) CSV exports.

The first line is ``sep=;`` (the delimiter; a decimal comma is sniffed), the second the header;
one row per logging interval (500 ms by default, so ~2 Hz: too slow for step detection, see
:mod:`pdr.quality`) with every sensor in its own columns, e.g.
``ACCELEROMETER X (m/s²)``, ``GRAVITY X (m/s²)``, ``LINEAR ACCELERATION X (m/s²)``,
``GYROSCOPE X (rad/s)``, ``MAGNETIC FIELD X (μT)``, ``ATMOSPHERIC PRESSURE (hPa)`` and
``Time since start in ms``.  Units in the header are honoured (g, °/s).  Orientation angles,
light, sound, location and the rest are skipped.  The clock is seconds since the start; the
wall-clock start is ``meta["start"]``.

Every row carries *every* sensor's latest value, so a sensor slower than the logging interval
(a 1 Hz barometer on 50 Hz rows, a 50 Hz magnetometer on 100 Hz rows) repeats its last sample.
Such held-over repeats are not samples: a row whose values equal the previous row's in every
axis is dropped for that sensor (the sample is dated by the row where its value first appeared),
so each series keeps its own rate.  The counts are in ``meta["held_rows"]``.
"""

from __future__ import annotations

import math
import re

import numpy as np

from ..errors import FormatError
from ..recording import (
    ACCELEROMETER,
    GRAVITY,
    GYROSCOPE,
    LINEAR_ACCELERATION,
    MAGNETOMETER,
    PRESSURE,
    Recording,
)
from . import _common as C

NAME = "androsensor"

_PREFIX = {
    "ACCELEROMETER": ACCELEROMETER,
    "GRAVITY": GRAVITY,
    "LINEAR ACCELERATION": LINEAR_ACCELERATION,
    "GYROSCOPE": GYROSCOPE,
    "MAGNETIC FIELD": MAGNETOMETER,
}
_SCALE = {"m/s²": 1.0, "m/s2": 1.0, "m/s^2": 1.0, "g": C.G_MPS2, "rad/s": 1.0, "°/s": np.pi / 180,
          "deg/s": np.pi / 180, "μt": 1.0, "µt": 1.0, "ut": 1.0, "hpa": 1.0, "mbar": 1.0}


def sniff(head: str) -> bool:
    first = next((ln for ln in head.split("\n") if ln.strip()), "")
    return first.strip().lower().startswith("sep=") or ("ACCELEROMETER X" in head and "Time since start" in head)


def fresh_rows(t_s: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Rows (n,) that are real samples of a sensor logged sample-and-hold, the rest held-over copies.

    Row ``i`` repeats when ``v[i, :] == v[i-1, :]`` in every column (NaN equal to NaN); the first
    row never does.  Let ``dt`` be the median interval between non-repeating rows (the sensor's own
    period).  A repeat is still kept when a time of ``t_start + 2 k dt`` (k = 1, 2, ...) has passed
    since the start ``t_start`` of its run of repeats, so a sensor that really reads a constant (a
    barometer while standing) keeps one sample every ``2 dt`` and shows no gap.  With fewer than two
    non-repeating rows there is no evidence of holding and every row is kept.
    """
    t = np.asarray(t_s, dtype=float)
    v = np.asarray(values, dtype=float)
    n = len(v)
    fresh = np.ones(n, dtype=bool)
    if n < 2:
        return fresh
    same = (v[1:] == v[:-1]) | (np.isnan(v[1:]) & np.isnan(v[:-1]))
    fresh[1:] = ~same.all(axis=1)
    if fresh.sum() < 2:
        return np.ones(n, dtype=bool)
    dt = float(np.median(np.diff(t[fresh])))
    if not dt > 0:
        return fresh
    run = np.cumsum(fresh) - 1  # index of the fresh row each row repeats
    k = np.floor((t - t[fresh][run]) / (2.0 * dt))
    tick = np.zeros(n, dtype=bool)
    tick[1:] = (k[1:] > k[:-1]) & (run[1:] == run[:-1])
    return fresh | tick


def fresh_rows_reference(t_s, values) -> np.ndarray:
    """Plain loop version of :func:`fresh_rows` (kept for the agreement test)."""
    t = [float(x) for x in t_s]
    rows = [tuple("nan" if x != x else x for x in r) for r in np.asarray(values, dtype=float).tolist()]
    fresh = [i == 0 or rows[i] != rows[i - 1] for i in range(len(rows))]
    times = [t[i] for i in range(len(t)) if fresh[i]]
    if len(times) < 2:
        return np.ones(len(rows), dtype=bool)
    dt = float(np.median(np.diff(times)))
    if not dt > 0:
        return np.array(fresh, dtype=bool)
    out, start, last_k = [], None, 0.0
    for i in range(len(rows)):
        if fresh[i]:
            start, last_k = t[i], 0.0
            out.append(True)
            continue
        k = math.floor((t[i] - start) / (2.0 * dt))
        out.append(k > last_k)
        last_k = k
    return np.array(out, dtype=bool)


def load(path, **_opts) -> Recording:
    p = C.check_exists(path)
    text = C.read_text(p)
    lines = text.split("\n")
    i = 0
    while i < len(lines) and not lines[i].strip():
        i += 1
    sep = None
    if i < len(lines) and lines[i].strip().lower().startswith("sep="):
        sep = lines[i].lstrip().rstrip("\r\n")[4:5] or ";"  # (sep=<TAB>: strip() would take the tab)
        i += 1
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines):
        raise FormatError("no header line after 'sep=': the file holds no sensor columns; export the recording again "
                          "from AndroSensor (CSV)", p)
    table = C.parse_table(text, p, i, sep=sep)
    names = [str(c) for c in table.df.columns[: table.n_header_fields]]
    tcol = C.find_column(names, contains=("time since start",))
    if tcol is None:
        raise FormatError(f"no 'Time since start in ms' column (header: {'; '.join(names[:8])}...); export the recording "
                          "again from AndroSensor, or read it as a generic CSV (--format csv --columns ...)", p, i + 1)
    t = table.numeric(tcol) / 1000.0
    C.first_bad_time_line(table, t)
    groups: dict[str, dict] = {}
    for n in names:
        m = re.match(r"^\s*([A-Z ]+?) ([XYZ])\s*\((.*)\)\s*$", n)
        if m and m.group(1) in _PREFIX:
            g = groups.setdefault(_PREFIX[m.group(1)], {"axes": {}, "unit": m.group(3).strip().lower()})
            g["axes"][m.group(2).lower()] = n
        elif n.upper().startswith("ATMOSPHERIC PRESSURE"):
            u = re.search(r"\((.*)\)", n)
            groups[PRESSURE] = {"axes": {"p": n}, "unit": (u.group(1) if u else "hPa").strip().lower()}
    sensors, held = {}, {}
    for sensor, g in groups.items():
        axes = ("p",) if sensor == PRESSURE else ("x", "y", "z")
        if not all(a in g["axes"] for a in axes):
            continue
        cols = [g["axes"][a] for a in axes]
        v = np.column_stack([table.numeric(c) for c in cols])
        present = np.any(np.isfinite(v), axis=1)  # a sensor the phone lacks is an empty column
        if not present.any():
            continue
        fresh = present.copy()
        fresh[present] = fresh_rows(t[present], v[present])
        if fresh.sum() < present.sum():
            held[sensor] = int(present.sum() - fresh.sum())
        s = C.sensor_from_table(table, sensor, t, cols, scale=_SCALE.get(g["unit"], 1.0), row_mask=fresh)
        if s is not None:
            sensors[sensor] = s
    if not sensors:
        raise FormatError("no accelerometer, gyroscope, magnetometer or pressure columns found", p, i + 1)
    meta = {"held_rows": held} if held else {}
    dcol = C.find_column(names, contains=("yyyy",))
    if dcol is not None and len(table):
        meta["start"] = str(table.df[dcol].iloc[0])
    return Recording(sensors, format=NAME, source=str(p), meta=meta)
