"""Sensor Logger (Kelvin Choi; Android and iOS) exports: a folder or ``.zip`` of CSVs.

Each sensor is one CSV with ``time`` (unix ns), ``seconds_elapsed`` and the axes, written in
**z, y, x** order — looked up by name here, never by position:

========================  =======================  ==========================================
file                      sensor                   columns
========================  =======================  ==========================================
``TotalAcceleration.csv`` ``accelerometer``        x, y, z m/s², *with* gravity
``Accelerometer.csv``     ``linear_acceleration``  x, y, z m/s², gravity *excluded*
``Gravity.csv``           ``gravity``              x, y, z m/s²
``Gyroscope.csv``         ``gyroscope``            x, y, z rad/s
``Magnetometer.csv``      ``magnetometer``         x, y, z µT
``Orientation.csv``       ``rotation_vector``      qx, qy, qz, qw (iOS writes another column order)
``Barometer.csv``         ``pressure``             pressure hPa (``relativeAltitude`` is ignored)
========================  =======================  ==========================================

``Metadata.csv`` fills ``meta`` (device, platform, app version); ``Location.csv`` (GPS) is counted
in ``meta["location_samples"]`` but is not ground truth.  Uncalibrated sensors, ``Annotation.csv``
and unknown files are skipped.  The clock is unix seconds (``time`` / 1e9).
"""

from __future__ import annotations

from ..errors import FormatError
from ..recording import (
    ACCELEROMETER,
    GRAVITY,
    GYROSCOPE,
    LINEAR_ACCELERATION,
    MAGNETOMETER,
    PRESSURE,
    ROTATION_VECTOR,
    Recording,
    SensorSeries,
)
from . import _common as C

NAME = "sensor_logger"

FILES = {
    "totalacceleration.csv": (ACCELEROMETER, ("x", "y", "z")),
    "accelerometer.csv": (LINEAR_ACCELERATION, ("x", "y", "z")),
    "gravity.csv": (GRAVITY, ("x", "y", "z")),
    "gyroscope.csv": (GYROSCOPE, ("x", "y", "z")),
    "magnetometer.csv": (MAGNETOMETER, ("x", "y", "z")),
    "orientation.csv": (ROTATION_VECTOR, ("qx", "qy", "qz", "qw")),
    "barometer.csv": (PRESSURE, ("pressure",)),
}


def _is_sl_header(line: str) -> bool:
    f = [x.strip().strip('"').lower() for x in line.split(",")]
    return len(f) >= 2 and f[0] == "time" and "seconds_elapsed" in f


def sniff(head: str) -> bool:
    first = next((ln for ln in head.split("\n") if ln.strip()), "")
    return _is_sl_header(first)


def sniff_bundle(b: C.Bundle) -> bool:
    for name in FILES:
        m = b.find(name)
        if m is not None and sniff(b.head(m, 512)):
            return True
    return False


def _load_table(text: str, label, sensor: str, axes: tuple[str, ...]):
    table = C.parse_table(text, label, 0)
    names = list(table.df.columns)
    tcol = C.find_column(names, "time")
    ecol = C.find_column(names, "seconds_elapsed")
    cols = {a: C.find_column(names, a) for a in axes}
    if tcol is None and ecol is None:
        cols["time"] = None
    C.require_columns(table, cols, sensor)
    if len(table) == 0:
        return None
    t = table.numeric(tcol) / 1e9 if tcol is not None else table.numeric(ecol)
    return C.sensor_from_table(table, sensor, t, [cols[a] for a in axes])


def _metadata(text: str) -> dict[str, str]:
    lines = [ln for ln in text.split("\n") if ln.strip()]
    if len(lines) < 2:
        return {}
    import csv

    keys = next(csv.reader([lines[0]]))
    vals = next(csv.reader([lines[1]]))
    meta = dict(zip((k.strip() for k in keys), (v.strip() for v in vals)))
    out = {}
    for k_in, k_out in (("device name", "device"), ("platform", "platform"), ("appVersion", "app_version"),
                        ("recording time", "recording_time"), ("recording epoch time", "recording_epoch_ms"),
                        ("recording timezone", "timezone"), ("sampleRateMs", "sample_rate_ms")):
        if meta.get(k_in):
            out[k_out] = meta[k_in]
    return out


def load(path, **_opts) -> Recording:
    p = C.check_exists(path)
    sensors, meta = {}, {}
    if p.is_file() and not C.looks_like_zip(p):
        # a single CSV of an export
        key = p.name.lower()
        if key not in FILES:
            raise FormatError(
                f"a Sensor Logger CSV named {p.name!r} holds no sensor this loader reads; "
                f"load the export folder, or one of {', '.join(sorted(FILES))}",
                p,
            )
        sensor, axes = FILES[key]
        s = _load_table(C.read_text(p), p, sensor, axes)
        if s is not None:
            sensors[sensor] = s
        return Recording(sensors, format=NAME, source=str(p), meta={"files": p.name})
    b = C.Bundle(p)
    found = []
    for fname, (sensor, axes) in FILES.items():
        m = b.find(fname)
        if m is None or b.size(m) == 0:
            continue
        s = _load_table(b.read_text(m), b.label(m), sensor, axes)
        if s is not None:
            sensors[sensor] = s
            found.append(m.split("/")[-1])
    if not sensors:
        raise FormatError(
            "no Sensor Logger sensor CSV found (expected TotalAcceleration.csv, Accelerometer.csv, Gyroscope.csv...)",
            p,
        )
    m = b.find("metadata.csv")
    if m is not None and b.size(m):
        meta.update(_metadata(b.read_text(m)))
    m = b.find("location.csv")
    if m is not None and b.size(m):
        n = sum(1 for ln in b.read_text(m).split("\n")[1:] if ln.strip())
        meta["location_samples"] = str(n)
    meta["files"] = ",".join(sorted(found))
    if meta.get("platform", "").strip().lower() == "ios":
        # Sensor Logger on iOS writes Core Motion's sign convention by default (every acceleration axis
        # negated: gravity reads -z lying flat); Android's (and ours) is the specific force, +z up.
        for name in (ACCELEROMETER, LINEAR_ACCELERATION, GRAVITY):
            if name in sensors:
                sensors[name] = SensorSeries(sensors[name].t_s, -sensors[name].values)
    return Recording(sensors, format=NAME, source=str(p), meta=meta)
