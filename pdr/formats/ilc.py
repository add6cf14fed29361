"""Indoor Location Competition 2.0 path files (``*.txt``).

One record a line, tab separated: ``unix_ms  TYPE_...  values...``; ``#`` lines carry the header
(site, floor, phone, sensor list).  Read here:

=========================  =====================  ============================================
record type                sensor                 values used
=========================  =====================  ============================================
``TYPE_ACCELEROMETER``     ``accelerometer``      x, y, z m/s² (with gravity)
``TYPE_GYROSCOPE``         ``gyroscope``          x, y, z rad/s
``TYPE_MAGNETIC_FIELD``    ``magnetometer``       x, y, z µT
``TYPE_ROTATION_VECTOR``   ``rotation_vector``    x, y, z (w implicit, sqrt(1 - x² - y² - z²))
                                                  or x, y, z, w when five values are given
``TYPE_WAYPOINT``          ground truth           x east, y north, metres on the floor map
=========================  =====================  ============================================

Every other type (``*_UNCALIBRATED``, ``TYPE_WIFI``, ``TYPE_BEACON``, ``TYPE_BLUE``,
``TYPE_DIST1``...) is skipped.  The clock is the file's unix time in seconds.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

from ..errors import FormatError
from ..recording import ACCELEROMETER, GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR, GroundTruth, Recording
from . import _common as C

NAME = "ilc"
_TYPES = {
    "TYPE_ACCELEROMETER": ACCELEROMETER,
    "TYPE_GYROSCOPE": GYROSCOPE,
    "TYPE_MAGNETIC_FIELD": MAGNETOMETER,
    "TYPE_ROTATION_VECTOR": ROTATION_VECTOR,
}
_LINE = re.compile(r"^\s*\d{9,}\tTYPE_[A-Z0-9_]+", re.M)


def sniff(head: str) -> bool:
    """True when the text looks like an ILC path file."""
    return bool(_LINE.search(head)) or head.lstrip().startswith("#\tstartTime")


def load(path, **_opts) -> Recording:
    text = C.read_text(path)
    label = str(path)
    if not sniff(text[:65536]):
        raise FormatError("not an Indoor Location Competition path file (no 'unix_ms<TAB>TYPE_...' lines)", label)
    df = C.record_frame(text, "\t", 24)
    kind = df[1].to_numpy()
    line_no = np.arange(1, len(df) + 1)
    meta = {}
    for m in re.finditer(r"(\w+):([^\t\n]+)", "\n".join(ln for ln in text.split("\n", 40)[:40] if ln.startswith("#"))):
        meta.setdefault(m.group(1), m.group(2).strip())
    lines = text.split("\n")
    sensors = {}
    for rtype, sensor in _TYPES.items():
        sel = kind == rtype
        if not sel.any():
            continue
        sub = df.loc[sel, [0, 2, 3, 4, 5, 6]].apply(pd.to_numeric, errors="coerce").to_numpy(dtype=np.float64)
        t = sub[:, 0] / 1000.0
        ln = line_no[sel]
        if sensor == ROTATION_VECTOR:
            # values: x y z [w] [accuracy]; count the numeric fields of each row
            nvals = np.sum(np.isfinite(sub[:, 1:]), axis=1)
            xyz = sub[:, 1:4]
            w = np.where(nvals >= 5, sub[:, 4], np.nan)
            q = C.implicit_w(np.nan_to_num(xyz, nan=0.0))
            q[:, 3] = np.where(np.isfinite(w), w, q[:, 3])
            bad = ~np.all(np.isfinite(xyz), axis=1) | (np.sum(xyz**2, axis=1) > 1.05**2)
            vals = np.where(bad[:, None], np.nan, q)
            good = C.select_good_rows(t, vals, ln, label, sensor, lines, "\t", 5)
            vals = C.normalise_quat(vals[good])
        else:
            vals = sub[:, 1:4]
            good = C.select_good_rows(t, vals, ln, label, sensor, lines, "\t", 5)
            vals = vals[good]
        s = C.make_series(sensor, t[good], vals, label)
        if s is not None:
            sensors[sensor] = s
    truth = GroundTruth()
    sel = kind == "TYPE_WAYPOINT"
    if sel.any():
        wp = df.loc[sel, [0, 2, 3]].apply(pd.to_numeric, errors="coerce").to_numpy(dtype=np.float64)
        good = C.select_good_rows(wp[:, 0], wp[:, 1:3], line_no[sel], label, "waypoint", lines, "\t", 4)
        wp = wp[good]
        order = np.argsort(wp[:, 0], kind="stable")
        wp = wp[order]
        truth = GroundTruth(waypoints_t_s=wp[:, 0] / 1000.0, waypoints_xy_m=wp[:, 1:3])
    if not sensors:
        raise FormatError(
            "no accelerometer/gyroscope/magnetometer/rotation-vector records found; is this a complete path file?",
            label,
        )
    keep = {k: meta[k] for k in ("SiteID", "SiteName", "FloorName", "Brand", "Model", "startTime", "endTime") if k in meta}
    keep["wifi_records"] = str(int(np.count_nonzero(kind == "TYPE_WIFI")))
    return Recording(sensors, format=NAME, source=label, truth=truth, meta=keep)
