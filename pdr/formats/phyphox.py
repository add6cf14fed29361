"""phyphox (RWTH Aachen) CSV exports: a folder or ``.zip``, or one of its CSVs.

An export holds ``Raw Data.csv`` (single-sensor experiments) or one CSV per sensor
(``Accelerometer.csv``, ``Linear Acceleration.csv``, ``Gyroscope.csv``, ``Magnetometer.csv``,
``Pressure.csv``...), and ``meta/time.csv`` / ``meta/device.csv``.  Headers look like
``"Time (s)","Linear Acceleration x (m/s^2)",...`` or, in "simple" exports,
``"Time (s)","X (m/s^2)",...`` (the sensor then comes from the file name).  The delimiter
(comma, tab, semicolon) and decimal comma are sniffed.

Sensors: "Acceleration" / "Accelerometer" (with g) -> ``accelerometer``; "Linear Acceleration",
"Acceleration without g", "Linear Accelerometer" -> ``linear_acceleration``; "Gyroscope" ->
``gyroscope``; "Magnetic field" / "Magnetometer" -> ``magnetometer``; "Pressure" / "Barometer" ->
``pressure``.  Each time column serves the sensor columns after it.

Damaged files: a CSV named for a sensor that cannot be used (binary, not a phyphox header, no
sensor columns, too many truncated or non-numeric rows, a bad zip member) is skipped with a
warning, except the step sensor's (``Accelerometer.csv``, or the linear acceleration's in an
export without one) and ``Raw Data.csv``: those are errors.  Values that parse but are absurd
(wrong units) are an error in any file.

Clock: phyphox's "experiment time" stops while an experiment is paused.  ``meta/time.csv`` lists
the START/PAUSE events with experiment and system (unix) times; each sample is mapped to unix
seconds through the START segment it belongs to, ``t = system_start + (t_exp - exp_start)``, so
every pause becomes a gap on the one clock (warned, and listed in ``meta["pauses_s"]``).  Without
``meta/time.csv`` (or when it cannot be read: a warning) the clock is the experiment time.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import ClipsError, FormatError, warn
from ..recording import ACCELEROMETER, GYROSCOPE, LINEAR_ACCELERATION, MAGNETOMETER, PRESSURE, Recording
from . import _common as C

NAME = "phyphox"

_COL = re.compile(r"^(.*?)\s*\b([xyzXYZ])\s*(\((.*)\))?$")


def _sensor_of(label: str) -> str | None:
    s = label.lower().strip()
    s = re.sub(r"\.csv$", "", s)
    if not s:
        return None
    if "linear" in s or "without g" in s:
        return LINEAR_ACCELERATION
    if s.startswith("acceleration") or s.startswith("accelerometer"):
        return ACCELEROMETER
    if "gyro" in s or "angular velocity" in s:
        return GYROSCOPE
    if "magnet" in s:
        return MAGNETOMETER
    if "pressure" in s or "barometer" in s:
        return PRESSURE
    return None


def _is_time(name: str) -> bool:
    return bool(re.match(r"^\s*time\b", name, re.I))


def sniff(head: str) -> bool:
    first = next((ln for ln in head.split("\n") if ln.strip()), "")
    return bool(re.match(r'^\s*"?Time \(s\)"?\s*[,;\t]', first))


def sniff_bundle(b: C.Bundle) -> bool:
    t = b.find("time.csv", under="meta")
    if t is not None and "event" in b.head(t, 200).lower():
        return True
    return any(sniff(b.head(m, 512)) for m in b.csv_members())


_SCALE = {
    "m/s^2": 1.0, "m/s²": 1.0, "m/s2": 1.0, "g": C.G_MPS2,
    "rad/s": 1.0, "deg/s": np.pi / 180, "°/s": np.pi / 180,
    "µt": 1.0, "μt": 1.0, "ut": 1.0,
    "hpa": 1.0, "mbar": 1.0, "pa": 0.01,
}


# a bare "X (unit)" column in a file whose name names no sensor ("Raw Data.csv" of a simple export)
_UNIT_SENSOR = {"m/s^2": ACCELEROMETER, "m/s²": ACCELEROMETER, "m/s2": ACCELEROMETER, "rad/s": GYROSCOPE,
                "deg/s": GYROSCOPE, "°/s": GYROSCOPE, "µt": MAGNETOMETER, "μt": MAGNETOMETER, "ut": MAGNETOMETER}


def _groups(names: list[str], file_sensor: str | None):
    """[(time column, sensor, [axis columns], scale)] in header order."""
    out = []
    time_col = None
    cur: dict[str, dict] = {}
    for n in names:
        if _is_time(n):
            time_col = n
            continue
        if time_col is None:
            continue
        m = _COL.match(n)
        if m and not n.lower().startswith("absolute"):
            prefix, axis, unit = m.group(1), m.group(2).lower(), (m.group(4) or "").strip().lower()
            sensor = _sensor_of(prefix) if prefix else file_sensor
            if sensor is None and not prefix:  # "X (m/s^2)" in "Raw Data.csv": the unit tells the sensor
                sensor = _UNIT_SENSOR.get(unit)
            if sensor is None or sensor == PRESSURE:
                continue
            g = cur.setdefault((time_col, sensor), {"axes": {}, "unit": unit})
            g["axes"][axis] = n
            continue
        low = n.lower()
        if low.startswith("pressure") or (file_sensor == PRESSURE and not low.startswith("absolute")):
            unit = (re.search(r"\((.*)\)", n) or [None, "hpa"])[1].strip().lower()
            cur.setdefault((time_col, PRESSURE), {"axes": {"p": n}, "unit": unit})
    for (tc, sensor), g in cur.items():
        axes = ("p",) if sensor == PRESSURE else ("x", "y", "z")
        if all(a in g["axes"] for a in axes):
            out.append((tc, sensor, [g["axes"][a] for a in axes], _SCALE.get(g["unit"], 1.0)))
    return out


_TIME_WHAT = "meta/time.csv (using experiment time)"


def _read_meta(read, label, what: str) -> str | None:
    """Text of an optional ``meta/`` file, or ``None`` with a warning when it cannot be read (empty,
    binary, unreadable): the sensors do not need it."""
    try:
        return read()
    except ClipsError as e:
        warn(f"{what} skipped: {e.message}", label)
        return None


def _time_map(text: str | None, label):
    """START segments [(exp_start, sys_start)] and pauses [(sys_pause, sys_resume)] from meta/time.csv."""
    if not text:
        return None, []
    try:
        table = C.parse_table(text, label, 0)
    except ClipsError as e:
        warn(f"meta/time.csv skipped, using experiment time: {e.message}", label)
        return None, []
    names = list(table.df.columns)
    ev = C.find_column(names, "event")
    ex = C.find_column(names, "experiment time")
    sy = C.find_column(names, "system time")
    if ev is None or ex is None or sy is None:
        warn("meta/time.csv lacks event/experiment time/system time columns; using experiment time", label)
        return None, []
    events = [str(x).strip().strip('"').upper() for x in table.df[ev]]
    e, s = table.numeric(ex), table.numeric(sy)
    starts, pauses, last_pause = [], [], None
    for k, name in enumerate(events):
        if not (np.isfinite(e[k]) and np.isfinite(s[k])):
            continue
        if name == "START":
            starts.append((e[k], s[k]))
            if last_pause is not None:
                pauses.append((last_pause, s[k]))
                last_pause = None
        elif name == "PAUSE":
            last_pause = s[k]
    return (starts or None), pauses


def _to_clock(t_exp: np.ndarray, starts) -> np.ndarray:
    if not starts:
        return t_exp
    e0 = np.array([a for a, _ in starts])
    s0 = np.array([b for _, b in starts])
    order = np.argsort(e0, kind="stable")
    e0, s0 = e0[order], s0[order]
    idx = np.clip(np.searchsorted(e0, t_exp, side="right") - 1, 0, len(e0) - 1)
    return s0[idx] + (t_exp - e0[idx])


def _load_csv(text: str, label, file_sensor: str | None, starts, sensors: dict) -> bool:
    table = C.parse_table(text, label, 0)
    names = [str(c) for c in table.df.columns[: table.n_header_fields]]
    groups = _groups(names, file_sensor)
    for tc, sensor, cols, scale in groups:
        if sensor in sensors:
            continue
        t = table.numeric(tc)
        # a row whose time and axis cells are all empty is no sample of this group (several time columns
        # in one file); text in them is a bad row, reported by the bad-row policy (was: dropped unsaid)
        mask = ~C.unsampled_rows(table, [tc] + cols)
        if sensor == ACCELEROMETER and file_sensor is None and not _sensor_of(cols[0].rsplit(" ", 2)[0]):
            # acceleration named by its unit only: with g (|a| ~ 9.8 m/s²) or without ("Acceleration without g")
            v = np.column_stack([table.numeric(c) for c in cols]) * scale
            if np.nanmedian(np.linalg.norm(v, axis=1)) < 5.0:
                sensor = LINEAR_ACCELERATION
                if sensor in sensors:
                    continue
        s = C.sensor_from_table(table, sensor, _to_clock(t, starts), cols, scale=scale, row_mask=mask)
        if s is not None:
            sensors[sensor] = s
    return bool(groups)


def _header_advice(first_line: str) -> str:
    """What to do about a CSV whose header is not phyphox's English one: a header in another
    language (``"Zeit (s)";"Beschleunigung x (m/s^2)"``, the app's language) is read by naming its
    columns; anything else needs a fresh export."""
    import re

    if re.match(r'^\W*[^\W\d_][^;,\t"]*\(s\)', first_line, flags=re.UNICODE) and not first_line.lstrip('"').lower().startswith("time"):
        return ("its columns seem named in another language: switch phyphox to English and export again, or read "
                "the file as a generic CSV naming its columns (clips pdr FILE --format csv --columns time=...,x=...,y=...,z=...)")
    return "export the experiment again"


def load(path, **_opts) -> Recording:
    p = C.check_exists(path)
    sensors: dict = {}
    meta: dict = {}
    if p.is_file() and not C.looks_like_zip(p):
        tm = p.parent / "meta" / "time.csv"
        text_tm = _read_meta(lambda: C.read_text(tm), tm, _TIME_WHAT) if tm.is_file() else None
        starts, pauses = _time_map(text_tm, tm)
        text = C.read_text(p)
        if not _load_csv(text, p, _sensor_of(p.name), starts, sensors):
            raise FormatError(
                "no sensor columns recognised in this phyphox CSV (expected e.g. 'Acceleration x (m/s^2)')", p, 1
            )
        source = p
    else:
        b = C.Bundle(p)
        tm = b.find("time.csv", under="meta")
        text_tm = _read_meta(lambda: b.read_text(tm), b.label(tm), _TIME_WHAT) if tm else None
        starts, pauses = _time_map(text_tm, b.label(tm) if tm else None)
        members = [m for m in b.csv_members() if b.size(m) > 0]
        raw = [m for m in members if m.split("/")[-1].lower() == "raw data.csv"]
        named = {m: _sensor_of(Path(m).name) for m in members}
        # the step sensor's file is required (a damaged one is an error); any other damaged file is skipped
        step = ACCELEROMETER if ACCELEROMETER in named.values() else LINEAR_ACCELERATION
        for m in raw + [m for m in members if m not in raw]:
            if named[m] is None and m not in raw and not sniff(b.head(m, 512)):
                continue  # a CSV that names no sensor and is not phyphox's (notes, another app's file)
            found: dict = {}
            try:
                text = b.read_text(m)
                if not sniff(text[:512]):
                    first = next((ln for ln in text.split("\n") if ln.strip()), "")[:60]
                    raise FormatError(f"not a phyphox CSV: its first line is {first!r}, expected a header starting "
                                      f'"Time (s)"; {_header_advice(first)}', b.label(m), 1)
                if not _load_csv(text, b.label(m), named[m], starts, found) and named[m] is not None:
                    raise FormatError(f"no {named[m]} columns recognised (expected e.g. 'Time (s)', 'X (m/s^2)'...); "
                                      "export the experiment again", b.label(m), 1)
            except FormatError as e:  # damaged; values that parse but are absurd (units) stay a DataError
                if m in raw or named[m] == step:
                    raise
                C.skip_damaged(e, m.split("/")[-1], named[m] or "sensor", b.label(m))
                continue
            for sensor, series in found.items():
                sensors.setdefault(sensor, series)
        dev = b.find("device.csv", under="meta")
        dev_text = _read_meta(lambda: b.read_text(dev), b.label(dev), "meta/device.csv") if dev else None
        if dev_text:
            for ln in dev_text.split("\n")[1:]:
                f = [x.strip().strip('"') for x in re.split(r"[,;\t]", ln, maxsplit=1)]
                if len(f) == 2 and f[0] in ("version", "deviceModel", "deviceBrand", "deviceRelease", "model"):
                    meta[f[0]] = f[1]
        source = p
        if not sensors:
            raise FormatError(
                "no phyphox sensor CSV found (expected 'Raw Data.csv' or per-sensor CSVs with a 'Time (s)' column)", p
            )
    if pauses:
        total = sum(b - a for a, b in pauses)
        warn(
            f"the experiment was paused {len(pauses)} time(s) ({total:.1f} s in all); the pauses are gaps on the clock",
            source,
        )
        meta["pauses_s"] = ";".join(f"{a:.3f}-{b:.3f}" for a, b in pauses)
    meta["clock"] = "unix (meta/time.csv)" if starts else "experiment time"
    return Recording(sensors, format=NAME, source=str(source), meta=meta)
