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

``Metadata.csv`` fills ``meta`` (device, platform, app version); one that cannot be read is
skipped with a warning.  So is any damaged sensor CSV (binary, truncated, wrong columns, a bad zip
member) but the step sensor's: ``TotalAcceleration.csv`` (``Accelerometer.csv`` in an export
without it) is required and a damaged one is an error.  Values that parse but are absurd (a
pressure in Pa) stay an error in any file: the units are wrong.  Uncalibrated sensors,
``Annotation.csv`` and unknown files are skipped.  The clock is unix seconds (``time`` / 1e9).

GPS as (noisy) ground truth.  ``Location.csv`` (``time``, ``latitude``, ``longitude``,
``horizontalAccuracy`` m, ``altitude``, ``speed``, ``bearing`` ...; by name) is counted in
``meta["location_samples"]`` and becomes the recording's waypoints, in local metres about the
first kept fix (φ₀, λ₀), x east and y north, by the equirectangular approximation

    x = (λ − λ₀) · R° · cos φ₀,   y = (φ − φ₀) · R°,   R° = 111 319.49 m per degree

(error < 0.1 % over a few km).  Fixes with a NaN, a position outside ±90°/±180°, or a horizontal
accuracy (the 68 % radius the phone reports) worse than ``gps_max_accuracy_m`` (default
:data:`GPS_MAX_ACCURACY_M` = 10 m) are dropped with a warning giving the counts; a file without an
accuracy column keeps every finite fix.  ``meta["truth_source"] = "gps"`` then tells users (and
:func:`pdr.calibration.calibrate_profile`) that the waypoints are 1 Hz GPS fixes with metres of
noise, not surveyed points.  A ``Location.csv`` that cannot be read is skipped with a warning (it
carries no sensor).
"""

from __future__ import annotations

import numpy as np

from ..errors import ClipsError, FormatError, warn
from ..recording import (
    ACCELEROMETER,
    GRAVITY,
    GYROSCOPE,
    LINEAR_ACCELERATION,
    MAGNETOMETER,
    PRESSURE,
    ROTATION_VECTOR,
    GroundTruth,
    Recording,
    SensorSeries,
)
from . import _common as C

NAME = "sensor_logger"

#: Fixes whose reported horizontal accuracy is worse (larger) than this many metres are dropped.
#: Phones report ~3-8 m walking in the open; 10 m keeps those and drops the start-up fixes
#: (20-25 m) and urban-canyon jumps.
GPS_MAX_ACCURACY_M = 10.0

#: Metres per degree of latitude (WGS-84 mean, equirectangular approximation).
M_PER_DEG = 111319.49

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


def gps_to_local_m(lat_deg, lon_deg, lat0_deg: float, lon0_deg: float) -> np.ndarray:
    """Equirectangular projection to local metres about (``lat0_deg``, ``lon0_deg``).

    ``x = (λ − λ₀)·111319.49·cos φ₀`` (east), ``y = (φ − φ₀)·111319.49`` (north); returns (n, 2).
    """
    lat = np.asarray(lat_deg, float)
    lon = np.asarray(lon_deg, float)
    x = (lon - lon0_deg) * M_PER_DEG * np.cos(np.radians(lat0_deg))
    y = (lat - lat0_deg) * M_PER_DEG
    return np.column_stack([x, y])


def _location_truth(text: str, label, max_accuracy_m: float) -> tuple[GroundTruth | None, int]:
    """GPS fixes of ``Location.csv`` as waypoints (see the module notes); returns (truth, rows)."""
    table = C.parse_table(text, label, 0)
    n = len(table)
    names = list(table.df.columns)
    tcol = C.find_column(names, "time")
    ecol = C.find_column(names, "seconds_elapsed")
    cols = {"latitude": C.find_column(names, "latitude", "lat"),
            "longitude": C.find_column(names, "longitude", "lon", "lng")}
    if tcol is None and ecol is None:
        cols["time"] = None
    C.require_columns(table, cols, "GPS")
    if n == 0:
        return None, 0
    t = table.numeric(tcol) / 1e9 if tcol is not None else table.numeric(ecol)
    lat = table.numeric(cols["latitude"])
    lon = table.numeric(cols["longitude"])
    acol = C.find_column(names, "horizontalAccuracy", "horizontal_accuracy", "accuracy",
                         contains=("horizontal", "accuracy"))
    acc = table.numeric(acol) if acol is not None else np.zeros(n)
    bad = ~(np.isfinite(t) & np.isfinite(lat) & np.isfinite(lon)) | (np.abs(lat) > 90) | (np.abs(lon) > 180)
    with np.errstate(invalid="ignore"):
        # an accuracy of NaN is unknown: not dropped for it; a negative one (Android: none) is kept too
        coarse = ~bad & np.isfinite(acc) & (acc > max_accuracy_m)
    keep = ~bad & ~coarse
    first_bad = int(np.flatnonzero(bad | coarse)[0]) if (bad | coarse).any() else None
    if first_bad is not None:
        parts = []
        if coarse.any():
            parts.append(f"{int(coarse.sum())} with horizontal accuracy worse than {max_accuracy_m:g} m")
        if bad.any():
            parts.append(f"{int(bad.sum())} with a NaN or impossible position/time")
        warn(f"dropped {int((bad | coarse).sum())} of {n} GPS fixes ({', '.join(parts)}); "
             f"{int(keep.sum())} kept as waypoints", label, int(table.line_no[first_bad]))
    if keep.sum() < 2:
        return None, n
    t, lat, lon = t[keep], lat[keep], lon[keep]
    order = np.argsort(t, kind="stable")
    t, lat, lon = t[order], lat[order], lon[order]
    uniq = np.concatenate([[True], np.diff(t) > 0])
    t, lat, lon = t[uniq], lat[uniq], lon[uniq]
    if len(t) < 2:
        return None, n
    xy = gps_to_local_m(lat, lon, float(lat[0]), float(lon[0]))
    return GroundTruth(waypoints_t_s=t, waypoints_xy_m=xy), n


def load(path, *, gps_max_accuracy_m: float = GPS_MAX_ACCURACY_M, **_opts) -> Recording:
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
    members = {fname: m for fname in FILES if (m := b.find(fname)) is not None and b.size(m) > 0}
    # the step sensor's file is required (a damaged one is an error); any other damaged file is skipped
    required = "totalacceleration.csv" if "totalacceleration.csv" in members else "accelerometer.csv"
    for fname, m in members.items():
        sensor, axes = FILES[fname]
        try:
            s = _load_table(b.read_text(m), b.label(m), sensor, axes)
        except FormatError as e:  # damaged; values that parse but are absurd (units) stay a DataError
            if fname == required:
                raise
            C.skip_damaged(e, m.split("/")[-1], sensor, b.label(m))
            continue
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
        try:  # device facts only: a damaged Metadata.csv costs them, not the recording
            meta.update(_metadata(b.read_text(m)))
        except ClipsError as e:
            C.skip_damaged(e, "Metadata.csv", "device facts", b.label(m))
    if not (isinstance(gps_max_accuracy_m, (int, float)) and gps_max_accuracy_m > 0):
        raise ValueError(f"gps_max_accuracy_m must be > 0 metres, got {gps_max_accuracy_m!r}")
    truth = GroundTruth()
    m = b.find("location.csv")
    if m is not None and b.size(m):
        try:
            text = b.read_text(m)
            meta["location_samples"] = str(sum(1 for ln in text.split("\n")[1:] if ln.strip()))
            gps, _ = _location_truth(text, b.label(m), float(gps_max_accuracy_m))
        except ClipsError as e:
            C.skip_damaged(e, "Location.csv", "GPS truth", b.label(m))
            gps = None
        if gps is not None:
            truth = gps
            meta["truth_source"] = "gps"
    meta["files"] = ",".join(sorted(found))
    if meta.get("platform", "").strip().lower() == "ios":
        # Sensor Logger on iOS writes Core Motion's sign convention by default (every acceleration axis
        # negated: gravity reads -z lying flat); Android's (and ours) is the specific force, +z up.
        for name in (ACCELEROMETER, LINEAR_ACCELERATION, GRAVITY):
            if name in sensors:
                sensors[name] = SensorSeries(sensors[name].t_s, -sensors[name].values)
    return Recording(sensors, format=NAME, source=str(p), truth=truth, meta=meta)
