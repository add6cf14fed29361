"""A generic CSV: one time column plus x, y, z columns named in the header.

Delimiter (``,`` ``;`` TAB ``|``) and decimal comma are sniffed; leading ``#``/``%`` comment lines
are skipped.  A sensor whose cells are all empty in a row has no sample there (a CSV of sensors
logged at different rates, one row per event); a cell holding ``NaN`` or a line cut short is a bad row.

Without overrides the columns are found by name (case-insensitive; a unit in ``(...)``/``[...]`` is
ignored for matching but read as a unit hint):

* time: ``t``, ``time``, ``timestamp``, ``ts``, ``seconds``, ``seconds_elapsed``, ``epoch`` ... (any
  name starting ``time``, ``elapsed``, ``epoch`` or ``unix_time``), numbers or ISO date-times (read as
  unix seconds; ``14.11.2023 10:00:00,125`` day first);
* a sensor axis is ``<prefix><sep?><x|y|z>`` where the prefix names the sensor:
  ``""``/``a``/``acc``/``accel``/``acceleration``/``accelerometer`` -> accelerometer (with gravity);
  ``lin``/``linacc``/``linear_acc``/``linear_acceleration``/``user_acc`` -> linear_acceleration;
  ``grav``/``gravity`` -> gravity; ``g``/``w``/``gyr``/``gyro``/``gyroscope``/``omega`` -> gyroscope;
  ``m``/``b``/``mag``/``magn``/``magnetometer``/``magnetic_field`` -> magnetometer;
  ``q`` (x, y, z, w) -> rotation_vector; a column ``p``/``pressure``/``baro`` -> pressure.  The
  sensor may follow the axis instead (``x_acc``, ``y_gyro``, ``z_mag``: an alias of 3 letters or more).

``columns`` (``--columns``) overrides the mapping.  Forms (may be mixed):

* flat: ``{"time": "ts", "x": "ax", "y": "ay", "z": "az"}`` — x, y, z of the accelerometer,
  or of ``"sensor": "gyroscope"`` when that key is given;
* per sensor: ``{"time": "ts", "gyroscope": {"x": "gx", "y": "gy", "z": "gz"}}`` or the dotted
  ``{"gyroscope.x": "gx", ...}``; pressure takes ``"p"``, rotation_vector ``qx qy qz qw``
  (``qw`` optional: implicit as for Android).
* on the command line: ``time=ts,x=ax,y=ay,z=az`` or ``time=t,gyroscope.x=gx,gyroscope.y=gy,...``.

When ``columns`` is given only the sensors it names are read.

``units`` (``--units``) overrides units, e.g. ``{"time": "ms", "accelerometer": "g"}``
(``time=ms,accelerometer=g``).  Accepted: time ``s ms us ns``; acceleration ``m/s2 g``;
rotation rate ``rad/s deg/s``; magnetic field ``uT nT mT G``; pressure ``hPa mbar Pa kPa``.
Without it, a unit in the header is used (``time (ms)``, ``ax [g]``); otherwise time units are
guessed from the median sample interval, and an accelerometer whose gravity level (the median
norm of its 2 s moving mean, :func:`gravity_level`) is near 1 is taken as g — both with a warning
telling how to state the unit.
"""

from __future__ import annotations

import re

import numpy as np

from ..errors import FormatError, warn
from ..recording import (
    ACCELEROMETER,
    GRAVITY,
    GYROSCOPE,
    LINEAR_ACCELERATION,
    MAGNETOMETER,
    PRESSURE,
    ROTATION_VECTOR,
    Recording,
)
from . import _common as C

NAME = "csv"

SENSOR_ALIASES = {
    "accelerometer": ACCELEROMETER, "acc": ACCELEROMETER, "accel": ACCELEROMETER, "a": ACCELEROMETER,
    "acceleration": ACCELEROMETER,
    "linear_acceleration": LINEAR_ACCELERATION, "linacc": LINEAR_ACCELERATION, "lin": LINEAR_ACCELERATION,
    "linear_acc": LINEAR_ACCELERATION, "user_acc": LINEAR_ACCELERATION, "linear": LINEAR_ACCELERATION,
    "gravity": GRAVITY, "grav": GRAVITY,
    "gyroscope": GYROSCOPE, "gyro": GYROSCOPE, "gyr": GYROSCOPE, "g": GYROSCOPE, "w": GYROSCOPE,
    "omega": GYROSCOPE, "rotation_rate": GYROSCOPE,
    "magnetometer": MAGNETOMETER, "mag": MAGNETOMETER, "magn": MAGNETOMETER, "m": MAGNETOMETER,
    "b": MAGNETOMETER, "magnetic_field": MAGNETOMETER, "magnetic": MAGNETOMETER,
    "rotation_vector": ROTATION_VECTOR, "quaternion": ROTATION_VECTOR, "quat": ROTATION_VECTOR,
    "pressure": PRESSURE, "baro": PRESSURE, "barometer": PRESSURE, "pres": PRESSURE,
}
_AXES = {
    ACCELEROMETER: ("x", "y", "z"), LINEAR_ACCELERATION: ("x", "y", "z"), GRAVITY: ("x", "y", "z"),
    GYROSCOPE: ("x", "y", "z"), MAGNETOMETER: ("x", "y", "z"), ROTATION_VECTOR: ("qx", "qy", "qz", "qw"),
    PRESSURE: ("p",),
}
# what a date-time text starts with: 2024-01-01..., 01/02/2024..., 10:00:00...
_DATETIME_TEXT = r"^\s*(?:\d{4}-\d{1,2}-\d{1,2}|\d{1,2}[/.]\d{1,2}[/.]\d{2,4}|\d{1,2}:\d{2})"
_TIME_NAMES = ("t", "time", "timestamp", "ts", "seconds", "sec", "t_s", "elapsed", "time_s", "datetime",
               "seconds_elapsed", "elapsed_time", "epoch", "unix_time", "unixtime", "date_time")
# prefixes of a time column's name (``elapsed_s``, ``epoch_ms``, ``unix_timestamp_ns``, ``time_since_start``)
_TIME_PREFIXES = ("time", "timestamp", "elapsed", "epoch", "unix_time", "unixtime", "unix_ts", "seconds_elapsed")
TIME_UNITS = {"s": 1.0, "sec": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "ns": 1e-9}
SENSOR_UNITS_SCALE = {
    ACCELEROMETER: {"m/s2": 1.0, "m/s^2": 1.0, "m/s²": 1.0, "mps2": 1.0, "g": C.G_MPS2},
    GYROSCOPE: {"rad/s": 1.0, "deg/s": np.pi / 180.0, "°/s": np.pi / 180.0, "dps": np.pi / 180.0},
    MAGNETOMETER: {"ut": 1.0, "µt": 1.0, "μt": 1.0, "nt": 1e-3, "mt": 1e3, "g": 100.0, "gauss": 100.0},
    PRESSURE: {"hpa": 1.0, "mbar": 1.0, "pa": 0.01, "kpa": 10.0},
    ROTATION_VECTOR: {"1": 1.0, "": 1.0},
}
for _s in (LINEAR_ACCELERATION, GRAVITY):
    SENSOR_UNITS_SCALE[_s] = SENSOR_UNITS_SCALE[ACCELEROMETER]


# ----------------------------------------------------------------------------- argument parsing


def _sensor_key(name: str, what: str) -> str:
    k = name.strip().lower()
    if k in SENSOR_ALIASES:
        return SENSOR_ALIASES[k]
    raise FormatError(
        f"unknown sensor {name!r} in {what}; use one of accelerometer, linear_acceleration, gravity, "
        "gyroscope, magnetometer, rotation_vector, pressure"
    )


def _pairs(text: str, what: str) -> list[tuple[str, str]]:
    out = []
    for item in (x for x in re.split(r"[,\s]+", text.strip()) if x):
        if "=" not in item:
            raise FormatError(f"{what} entry {item!r} is not KEY=VALUE (example: time=ts,x=ax,y=ay,z=az)")
        k, v = item.split("=", 1)
        if not k or not v:
            raise FormatError(f"{what} entry {item!r} is not KEY=VALUE")
        out.append((k.strip(), v.strip()))
    return out


def parse_columns_arg(text: str) -> dict:
    """``"time=ts,x=ax,gyroscope.x=gx"`` -> ``{"time": "ts", "x": "ax", "gyroscope.x": "gx"}``."""
    return dict(_pairs(text, "--columns"))


def parse_units_arg(text: str) -> dict:
    """``"time=ms,accelerometer=g"`` -> ``{"time": "ms", "accelerometer": "g"}``."""
    return dict(_pairs(text, "--units"))


def normalise_columns(columns) -> tuple[str | None, dict[str, dict[str, str]]]:
    """Any accepted ``columns`` form -> (time column, {sensor: {axis: column}})."""
    if columns is None:
        return None, {}
    time_col = None
    flat_sensor = ACCELEROMETER
    if "sensor" in columns:
        flat_sensor = _sensor_key(str(columns["sensor"]), "--columns")
    out: dict[str, dict[str, str]] = {}
    for k, v in columns.items():
        key = str(k).strip()
        low = key.lower()
        if low == "sensor":
            continue
        if low in ("time", "t"):
            time_col = str(v)
        elif isinstance(v, dict):
            s = _sensor_key(key, "--columns")
            out.setdefault(s, {}).update({str(a).lower(): str(c) for a, c in v.items()})
        elif "." in key:
            s, axis = key.split(".", 1)
            out.setdefault(_sensor_key(s, "--columns"), {})[axis.lower()] = str(v)
        elif low in ("x", "y", "z", "qx", "qy", "qz", "qw", "p"):
            sensor = PRESSURE if low == "p" else (ROTATION_VECTOR if low.startswith("q") else flat_sensor)
            out.setdefault(sensor, {})[low] = str(v)
        else:
            raise FormatError(
                f"--columns key {key!r} is not time, x, y, z or SENSOR.AXIS (example: time=ts,x=ax,y=ay,z=az)"
            )
    for s, axes in out.items():
        need = [a for a in _AXES[s] if a != "qw"]
        miss = [a for a in need if a not in axes]
        if miss:
            raise FormatError(f"--columns gives {s} without axis {', '.join(miss)}; name all of {', '.join(need)}")
        bad = [a for a in axes if a not in _AXES[s]]
        if bad:
            raise FormatError(f"--columns: {s} has no axis {', '.join(bad)}; its axes are {', '.join(_AXES[s])}")
    return time_col, out


def normalise_units(units) -> tuple[str | None, dict[str, float]]:
    """``units`` -> (time unit or None, {sensor: scale to SI})."""
    if not units:
        return None, {}
    tu, scales = None, {}
    for k, v in units.items():
        key, val = str(k).strip().lower(), str(v).strip()
        if key in ("time", "t"):
            if val.lower() not in TIME_UNITS:
                raise FormatError(f"--units time={val!r} is not one of {', '.join(TIME_UNITS)}")
            tu = val.lower()
            continue
        s = _sensor_key(key, "--units")
        table = SENSOR_UNITS_SCALE[s]
        lv = val.lower().replace(" ", "")
        if lv not in table:
            raise FormatError(f"--units {key}={val!r}: {s} units are {', '.join(sorted(set(table)))}")
        scales[s] = table[lv]
    return tu, scales


# ----------------------------------------------------------------------------- auto mapping

_UNIT_IN_NAME = re.compile(r"[\(\[]([^\)\]]*)[\)\]]")


def _norm(name: str) -> str:
    n = _UNIT_IN_NAME.sub("", str(name)).strip().lower()
    return re.sub(r"[^a-z0-9]+", "_", n).strip("_")


def _unit_hint(name: str) -> str | None:
    m = _UNIT_IN_NAME.search(str(name))
    return m.group(1).strip().lower().replace(" ", "") if m else None


def auto_columns(names: list[str]) -> tuple[str | None, dict[str, dict[str, str]]]:
    """Find the time column and the sensor axes by header name."""
    norm = {n: _norm(n) for n in names}
    time_col = None
    for n in names:
        if norm[n] in _TIME_NAMES:
            time_col = n
            break
    if time_col is None:
        for n in names:
            if norm[n].startswith(_TIME_PREFIXES) or norm[n] in ("t_ms", "t_ns", "t_us", "ts_ns", "ts_ms"):
                time_col = n
                break
    found: dict[str, dict[str, str]] = {}
    for n in names:
        if n == time_col:
            continue
        v = norm[n]
        if v in ("p", "pressure", "baro", "pres", "barometer", "pressure_hpa"):
            found.setdefault(PRESSURE, {}).setdefault("p", n)
            continue
        m = re.fullmatch(r"([a-z_]*?)_?([xyzw])(?:_([a-z0-9]+))?", v)
        if not m:
            continue
        prefix, axis = m.group(1).strip("_"), m.group(2)
        if prefix == "" and len(m.group(3) or "") >= 3 and m.group(3) in SENSOR_ALIASES:  # x_acc, y_gyro
            prefix = m.group(3)
        if prefix in ("q", "quat", "quaternion", "rotation_vector", "rot"):
            found.setdefault(ROTATION_VECTOR, {}).setdefault("q" + axis, n)
            continue
        if axis == "w":
            continue
        sensor = ACCELEROMETER if prefix == "" else SENSOR_ALIASES.get(prefix)
        if sensor is None or sensor in (PRESSURE, ROTATION_VECTOR):
            continue
        found.setdefault(sensor, {}).setdefault(axis, n)
    complete = {s: ax for s, ax in found.items() if all(a in ax for a in _AXES[s] if a != "qw")}
    return time_col, complete


def _header_index(lines: list[str]) -> int:
    for i, ln in enumerate(lines):
        s = ln.strip()
        if s and not s.startswith(("#", "%")):
            return i
    return 0


def sniff(head: str) -> bool:
    lines = head.split("\n")
    i = _header_index(lines)
    header = lines[i] if lines else ""
    sep, _ = C.sniff_delimiter(header, lines[i + 1 : i + 20])
    names = C.split_header(header, sep)
    if any(re.fullmatch(r"[-+0-9.,eE]+", n or "x") for n in names):
        return False
    t, found = auto_columns(names)
    return t is not None and bool(found)


def gravity_level(t_s: np.ndarray, accel: np.ndarray, window_s: float = 2.0) -> float:
    """The median norm of the accelerometer's moving mean over ``window_s``: gravity, in the file's
    unit (≈ 1 in g, ≈ 9.8 in m/s²), wherever the phone points; ≈ 0 for a linear acceleration (gravity
    removed), whose own magnitude may well be near 1 m/s² (so the median of |a| would read it as g)."""
    v = np.asarray(accel, float)
    ok = np.all(np.isfinite(v), axis=1)
    v, t = v[ok], np.asarray(t_s, float)[ok]
    if len(v) < 2:
        return float(np.linalg.norm(v[0])) if len(v) else 0.0
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    w = int(min(len(v), max(1, round(window_s / dt)) if dt > 0 else 1))
    k = np.ones(w) / w
    slow = np.column_stack([np.convolve(v[:, j], k, mode="valid") for j in range(v.shape[1])])
    return float(np.median(np.linalg.norm(slow, axis=1)))


def _guess_time_unit(t: np.ndarray) -> str:
    dt = np.diff(t[np.isfinite(t)])
    dt = dt[dt > 0]
    med = float(np.median(dt)) if len(dt) else 1.0
    if med < 2.0:
        return "s"
    if med < 2000.0:
        return "ms"
    if med < 2e5:
        return "us"
    return "ns"


def load(path, columns=None, units=None, **_opts) -> Recording:
    p = C.check_exists(path)
    text = C.read_text(p)
    label = str(p)
    lines = text.split("\n")
    hi = _header_index(lines)
    table = C.parse_table(text, label, hi, comment_prefixes=("#", "%"))
    names = [str(c) for c in table.df.columns[: table.n_header_fields]]
    time_over, sensors_over = normalise_columns(columns)
    tu_over, scale_over = normalise_units(units)
    a_time, a_sensors = auto_columns(names)
    time_col = time_over or a_time
    mapping = sensors_over if sensors_over else a_sensors
    header_line = hi + 1
    if time_col is None:
        raise FormatError(
            f"no time column found (header: {', '.join(names)}); name it t/time/timestamp or pass "
            "--columns time=NAME,...",
            label,
            header_line,
        )
    missing = [c for c in [time_col] + [c for ax in mapping.values() for c in ax.values()] if c not in names]
    if missing:
        raise FormatError(
            f"missing column(s) {', '.join(missing)}; the header has {', '.join(names)}", label, header_line
        )
    if not mapping:
        raise FormatError(
            f"missing axis columns: found no complete x, y, z set (header: {', '.join(names)}); name them "
            "like ax,ay,az / acc_x,acc_y,acc_z or pass --columns time=t,x=...,y=...,z=...",
            label,
            header_line,
        )
    if len(table) == 0:
        raise FormatError("the file has a header but no data rows", label, header_line)
    t_raw = table.numeric(time_col)
    if len(t_raw) and not np.isfinite(t_raw).any() and tu_over is None:
        # ISO date-times ("2024-01-01 10:00:00.125") -> unix seconds
        import pandas as pd

        texts = table.df[time_col].astype(str)
        looks = texts.str.match(_DATETIME_TEXT).to_numpy(dtype=bool)
        dayfirst = bool(texts.str.match(r"^\s*\d{1,2}\.\d{1,2}\.\d{2,4}").mean() > 0.5)  # 14.11.2023: European
        dt = pd.to_datetime(texts.where(looks), errors="coerce", format="mixed", dayfirst=dayfirst)
        if looks.mean() > 0.99 and dt.notna().mean() > 0.99:
            if getattr(dt.dt, "tz", None) is not None:
                dt = dt.dt.tz_convert("UTC").dt.tz_localize(None)
            t_raw = (dt - pd.Timestamp("1970-01-01")).dt.total_seconds().to_numpy(dtype=np.float64)
            tu_over = "s"
    C.first_bad_time_line(table, t_raw)
    tu = tu_over or {"sec": "s", "s": "s", "ms": "ms", "us": "us", "µs": "us", "ns": "ns"}.get(_unit_hint(time_col) or "")
    if tu is None:
        nt = _norm(time_col)
        for suf in ("ms", "us", "ns"):
            if nt.endswith("_" + suf) or nt == "t" + suf:
                tu = suf
    if tu is None:
        tu = _guess_time_unit(t_raw)
        if tu != "s":
            warn(f"time column {time_col!r} taken as {tu} from its sample spacing; say --units time={tu} to be sure", label)
    t_s = t_raw * TIME_UNITS[tu]
    out = {}
    for sensor, axes in mapping.items():
        cols = [axes[a] for a in _AXES[sensor] if a in axes]
        scale = scale_over.get(sensor)
        if scale is None:
            hints = {_unit_hint(c) for c in cols} - {None}
            table_u = SENSOR_UNITS_SCALE[sensor]
            known = [table_u[h] for h in hints if h in table_u]
            scale = known[0] if known else None
        if scale is None and sensor == ACCELEROMETER:
            v = np.column_stack([table.numeric(c) for c in cols])
            med = gravity_level(t_s, v)
            if 0.5 < med < 2.0:
                scale = C.G_MPS2
                warn(
                    f"accelerometer gravity level {med:.2f} (its moving mean) looks like g, converted to m/s²; "
                    "say --units accelerometer=g (or m/s2) to be sure",
                    label,
                )
        scale = 1.0 if scale is None else scale
        if sensor == ROTATION_VECTOR:
            sampled = ~C.unsampled_rows(table, cols)
            q = np.column_stack([table.numeric(c) for c in cols])[sampled]
            if q.shape[1] == 3:
                bad = ~np.all(np.isfinite(q), axis=1)
                q = C.implicit_w(np.nan_to_num(q))
                q[bad] = np.nan
            tq = t_s[sampled]
            good = C.select_good_rows(tq, q, table.line_no[sampled], label, sensor, table.lines, table.sep,
                                      len(cols) + 1)
            s = C.make_series(sensor, tq[good], C.normalise_quat(q[good]), label) if len(tq) else None
        else:
            # a CSV of sensors at different rates leaves a sensor's cells empty where it has no sample
            sampled = ~C.unsampled_rows(table, cols)
            s = C.sensor_from_table(table, sensor, t_s, cols, scale=scale, row_mask=sampled)
        if s is not None:
            out[sensor] = s
    return Recording(out, format=NAME, source=label, meta={"time_unit": tu})
