"""GetSensorData (LOPSI, CAR-CSIC) logfiles, as used by the IPIN competitions.

One record a line, ``;`` separated, ``%`` comment lines::

    ACCE;AppTimestamp(s);SensorTimestamp(s);Acc_X;Acc_Y;Acc_Z;Accuracy
    GYRO;...;Gyr_X;Gyr_Y;Gyr_Z;Accuracy        MAGN;...;Mag_X;Mag_Y;Mag_Z;Accuracy (µT)
    PRES;...;Pres(mbar);Accuracy               AHRS;...;Pitch;Roll;Yaw;Quat(2);Quat(3);Quat(4);Accuracy
    POSI;Timestamp(s);Counter;Latitude;Longitude;floorID;buildingID

Read: ACCE -> ``accelerometer``, GYRO -> ``gyroscope``, MAGN -> ``magnetometer``, PRES ->
``pressure`` (mbar = hPa), AHRS quaternion x, y, z (w implicit) -> ``rotation_vector``, POSI ->
ground-truth waypoints; every other record type (WIFI, GNSS, LIGH, SOUN, BLE4 ...) is skipped.

Clock: the AppTimestamp (seconds since the app started), the clock POSI uses.  Sensor samples
keep the spacing of their SensorTimestamp (the accurate one): ``t = SensorTimestamp + median(
AppTimestamp - SensorTimestamp)`` per sensor.  POSI latitude/longitude become local metres about
the first POSI, ``x = (lon - lon0) · 111319.49 · cos(lat0)`` east, ``y = (lat - lat0) · 111319.49``
north; floor and building IDs go to ``meta``.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

from ..errors import FormatError
from ..recording import ACCELEROMETER, GYROSCOPE, MAGNETOMETER, PRESSURE, ROTATION_VECTOR, GroundTruth, Recording
from . import _common as C

NAME = "getsensordata"
M_PER_DEG = 111319.49
_RECORD = re.compile(r"^(ACCE|GYRO|MAGN|PRES|AHRS|POSI|WIFI|GNSS|LIGH|SOUN|PROX|BLE4|BLUE|HUMI|TEMP);", re.M)
_TYPES = {
    "ACCE": (ACCELEROMETER, [3, 4, 5], 7),
    "GYRO": (GYROSCOPE, [3, 4, 5], 7),
    "MAGN": (MAGNETOMETER, [3, 4, 5], 7),
    "PRES": (PRESSURE, [3], 5),
    "AHRS": (ROTATION_VECTOR, [6, 7, 8], 10),
}


def sniff(head: str) -> bool:
    return "GetSensorData" in head[:2000] or len(_RECORD.findall(head)) >= 3


def load(path, **_opts) -> Recording:
    p = C.check_exists(path)
    text = C.read_text(p)
    label = str(p)
    if not sniff(text[:65536]):
        raise FormatError("not a GetSensorData logfile (no 'ACCE;...' style records)", p)
    df = C.record_frame(text, ";", 32)
    kind = df[0].str.strip().to_numpy()
    line_no = np.arange(1, len(df) + 1)
    lines = text.split("\n")
    sensors = {}
    for rtype, (sensor, cols, nfields) in _TYPES.items():
        sel = kind == rtype
        if not sel.any():
            continue
        sub = df.loc[sel, [1, 2] + cols].apply(pd.to_numeric, errors="coerce").to_numpy(dtype=np.float64)
        app, sens, vals = sub[:, 0], sub[:, 1], sub[:, 2:]
        ln = line_no[sel]
        if sensor == ROTATION_VECTOR:
            bad = ~np.all(np.isfinite(vals), axis=1)
            vals = C.implicit_w(np.nan_to_num(vals))
            vals[bad] = np.nan
        ok = np.isfinite(app) & np.isfinite(sens)
        if ok.sum() >= 2:
            t = sens + float(np.median(app[ok] - sens[ok]))
            t = np.where(np.isfinite(sens), t, app)
        else:
            t = app
        good = C.select_good_rows(t, vals, ln, label, sensor, lines, ";", nfields - 1)
        v = vals[good]
        if sensor == ROTATION_VECTOR:
            v = C.normalise_quat(v)
        s = C.make_series(sensor, t[good], v, label)
        if s is not None:
            sensors[sensor] = s
    truth = GroundTruth()
    meta = {}
    sel = kind == "POSI"
    if sel.any():
        sub = df.loc[sel, [1, 3, 4, 5, 6]].apply(pd.to_numeric, errors="coerce").to_numpy(dtype=np.float64)
        good = C.select_good_rows(sub[:, 0], sub[:, 1:3], line_no[sel], label, "POSI", lines, ";", 5)
        sub = sub[good]
        sub = sub[np.argsort(sub[:, 0], kind="stable")]
        if len(sub):
            lat0, lon0 = sub[0, 1], sub[0, 2]
            x = (sub[:, 2] - lon0) * M_PER_DEG * np.cos(np.radians(lat0))
            y = (sub[:, 1] - lat0) * M_PER_DEG
            truth = GroundTruth(waypoints_t_s=sub[:, 0], waypoints_xy_m=np.column_stack([x, y]))
            meta["posi_origin_lat_lon"] = f"{lat0:.9f},{lon0:.9f}"
            floors = sorted({int(f) for f in sub[:, 3] if np.isfinite(f)})
            meta["posi_floors"] = ",".join(map(str, floors))
    for ln in lines[:40]:
        m = re.match(r"%\s*(Model|Manufacturer|Version|Android version Release):\s*(.*)", ln)
        if m:
            meta[m.group(1).lower().replace(" ", "_")] = m.group(2).strip()
    if not sensors:
        raise FormatError("no ACCE/GYRO/MAGN/PRES/AHRS records found (lines like 'ACCE;AppTimestamp;SensorTimestamp;x;y;z;"
                          "acc', separated by ';'); give the logfile as GetSensorData wrote it", p)
    return Recording(sensors, format=NAME, source=label, truth=truth, meta=meta)
