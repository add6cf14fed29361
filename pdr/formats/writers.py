"""Writers: a :class:`~pdr.recording.Recording` as the files each logger app really exports.

The inverse of the loaders, for tests, benchmarks and demo scenarios: a synthetic walk
(:func:`pdr.synth.synthesize_walk`) written here is a recording *not* taken from ``../shared``
that still goes through the real parsing path.  Each writer copies the app's layout as seen in
real exports (headers, column order, delimiter, number style, time base):

=======================  ==========================================================================
writer                   what it writes
=======================  ==========================================================================
:func:`write_ilc`        ILC 2.0 path file: ``#`` header, ``unix_ms<TAB>TYPE_...<TAB>values<TAB>acc``,
                         Java-style floats (``9.3078613E-4``), rotation vector x, y, z (w implicit),
                         ``*_UNCALIBRATED`` and ``TYPE_WIFI`` records, ``TYPE_WAYPOINT`` truth
:func:`write_sensor_logger`  folder or ``.zip``: ``time`` (unix ns), ``seconds_elapsed``, axes in
                         **z, y, x** order; ``Accelerometer.csv`` *without* gravity,
                         ``TotalAcceleration.csv`` with, ``Gravity``, ``Gyroscope``, ``Magnetometer``,
                         ``Orientation`` (Android ``qz,qy,qx,qw,roll,pitch,yaw``; iOS
                         ``yaw,qx,qz,roll,qw,qy,pitch``), ``Barometer``, ``Metadata.csv``, empty
                         ``Annotation.csv``; iOS exports negate the accelerations (app default)
:func:`write_phyphox`    folder or ``.zip``: one CSV per sensor (``"Time (s)","Acceleration x
                         (m/s^2)",...``, numbers ``7.370882400E-2``) or ``Raw Data.csv``; experiment
                         time from 0, ``meta/time.csv`` (START/PAUSE events, unix system time),
                         ``meta/device.csv``; comma / tab / semicolon and decimal comma
:func:`write_physics_toolbox`  one CSV after a blank line, trailing separator, ``time`` s,
                         ``gFx,gFy,gFz`` in **g**, ``ax..`` m/s², ``wx..`` rad/s, ``Bx..`` µT,
                         multi-record sample-and-hold rows; ``;`` + decimal comma variant
:func:`write_androsensor`  ``sep=;`` line, the app's full header (units in brackets), one row per
                         logging interval with every sensor held, ``Time since start in ms``
:func:`write_getsensordata`  ``%`` header, ``ACCE/GYRO/MAGN/PRES/AHRS;AppTimestamp;SensorTimestamp;...``
                         interleaved by app time, ``POSI`` latitude/longitude truth
:func:`write_oxford`     recording folder: headerless ``accelerometer.csv`` (``ts_ns, accuracy, ax, ay,
                         az``) + ``stepcounter.csv`` foot-switch states at ~10 Hz; or the 7-column
                         validation CSV (``kind="validation"``)
:func:`write_csv`        a generic CSV ``t,ax,ay,az,gx,...`` with unit hints, any delimiter
=======================  ==========================================================================

Realistic mess (:class:`Mess`): timestamp jitter, duplicate rows, out-of-order rows, gaps, lost
samples; decimal commas / semicolons where the app writes them.  Every file is written atomically
(:mod:`pdr.atomic`); a folder appears complete or not at all.

Round-trip precision (what a loader can give back): ILC and AndroSensor times 1 ms; GetSensorData
0.1 ms (4 decimals) and a constant app-clock offset; Physics Toolbox 1 µs and 1e-4 g; AndroSensor
1e-4 units; phyphox 10 significant digits; Sensor Logger 1 ns and 10 digits.
"""

from __future__ import annotations

import io
import math
import os
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..atomic import atomic_output_dir, atomic_write_bytes, atomic_write_text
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

__all__ = [
    "Mess",
    "WRITERS",
    "DEFAULT_NAMES",
    "write_recording",
    "write_ilc",
    "write_sensor_logger",
    "write_phyphox",
    "write_physics_toolbox",
    "write_androsensor",
    "write_getsensordata",
    "write_oxford",
    "write_csv",
    "ilc_text",
    "sensor_logger_zip_bytes",
    "gravity_of",
    "foot_switch_states",
]

G_MPS2 = 9.80665
M_PER_DEG = 111319.49  # as pdr.formats.getsensordata
_ZIP_DATE = (2026, 1, 1, 0, 0, 0)


# ----------------------------------------------------------------------------- mess


@dataclass(frozen=True)
class Mess:
    """Imperfections real exports have, applied to every sensor stream before writing.

    Attributes
    ----------
    jitter_s : float
        Extra timestamp noise, normal σ in seconds (clipped to ±0.4 of the sample interval, so
        the order is kept).
    duplicate_fraction : float
        Share of rows written twice (same timestamp, same values), 0–0.5.
    out_of_order_fraction : float
        Share of rows swapped with their successor, 0–0.5.
    gaps_s : sequence of (start_s, length_s)
        Spans (seconds after the recording's start) where no sensor logged anything.
    drop_fraction : float
        Share of single samples lost at random, 0–0.5.
    seed : int
    """

    jitter_s: float = 0.0
    duplicate_fraction: float = 0.0
    out_of_order_fraction: float = 0.0
    gaps_s: tuple[tuple[float, float], ...] = ()
    drop_fraction: float = 0.0
    seed: int = 0

    def __post_init__(self):
        for name in ("duplicate_fraction", "out_of_order_fraction", "drop_fraction"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 0.5):
                raise ValueError(f"Mess.{name} = {v!r} is outside the allowed range [0, 0.5]")
        if not (isinstance(self.jitter_s, (int, float)) and 0.0 <= self.jitter_s <= 1.0):
            raise ValueError(f"Mess.jitter_s = {self.jitter_s!r} is outside the allowed range [0, 1] s")
        gaps = tuple((float(a), float(b)) for a, b in self.gaps_s)
        for a, b in gaps:
            if not (math.isfinite(a) and math.isfinite(b) and b > 0):
                raise ValueError(f"Mess.gaps_s entry ({a}, {b}) needs a finite start and a length > 0 s")
        object.__setattr__(self, "gaps_s", gaps)

    @property
    def is_clean(self) -> bool:
        return not (self.jitter_s or self.duplicate_fraction or self.out_of_order_fraction or self.gaps_s
                    or self.drop_fraction)


def _apply_mess(t_s: np.ndarray, values: np.ndarray, mess: Mess | None, t_ref_s: float, salt: int):
    """(written times, values, order key) of one stream; the key keeps swaps when streams are merged."""
    t = np.asarray(t_s, float).copy()
    v = np.asarray(values, float)
    if v.ndim == 1:
        v = v[:, None]
    if mess is None or mess.is_clean or len(t) < 3:
        return t, v, t.copy()
    rng = np.random.default_rng([mess.seed, salt])
    keep = np.ones(len(t), bool)
    for a, b in mess.gaps_s:
        keep &= ~((t >= t_ref_s + a) & (t < t_ref_s + a + b))
    if mess.drop_fraction:
        keep &= rng.random(len(t)) >= mess.drop_fraction
    t, v = t[keep], v[keep]
    key = t.copy()
    if mess.jitter_s and len(t) > 2:
        dt = float(np.median(np.diff(t)))
        t = t + np.clip(rng.normal(0.0, mess.jitter_s, len(t)), -0.4 * dt, 0.4 * dt)
    if mess.duplicate_fraction and len(t):
        rep = np.where(rng.random(len(t)) < mess.duplicate_fraction, 2, 1)
        t, v, key = np.repeat(t, rep), np.repeat(v, rep, axis=0), np.repeat(key, rep)
    if mess.out_of_order_fraction and len(t) > 2:
        idx = np.arange(len(t))
        swap = np.flatnonzero(rng.random(len(t) - 1) < mess.out_of_order_fraction)
        swap = swap[np.concatenate([[True], np.diff(swap) > 1])] if len(swap) else swap  # no overlapping swaps
        idx[swap], idx[swap + 1] = swap + 1, swap
        t, v = t[idx], v[idx]  # key stays: the file order is the original order
    return t, v, key


# ----------------------------------------------------------------------------- helpers


def gravity_of(recording: Recording) -> SensorSeries | None:
    """Gravity in the device frame on the accelerometer clock: the recording's gravity stream,
    else ``R_wdᵀ (0, 0, g)`` from the rotation vector (third row of ``R_wd``), else a 0.3 Hz
    low-pass of the accelerometer (as Android's gravity sensor does)."""
    acc = recording.get(ACCELEROMETER)
    if recording.has(GRAVITY):
        return recording.sensors[GRAVITY]
    if acc is None or len(acc) < 2:
        return None
    if recording.has(ROTATION_VECTOR):
        rv = recording.sensors[ROTATION_VECTOR]
        q = np.column_stack([np.interp(acc.t_s, rv.t_s, rv.values[:, k]) for k in range(4)])
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        x, y, z, w = q.T
        g = G_MPS2 * np.column_stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])
        return SensorSeries(acc.t_s, g)
    from scipy.signal import butter, sosfiltfilt

    fs = (len(acc) - 1) / max(acc.duration_s, 1e-9)
    sos = butter(2, min(0.3, 0.4 * fs) / (fs / 2), output="sos")
    pad = min(3 * 6, len(acc) - 1)
    return SensorSeries(acc.t_s, sosfiltfilt(sos, acc.values, axis=0, padlen=pad))


def _linear(recording: Recording) -> SensorSeries | None:
    if recording.has(LINEAR_ACCELERATION):
        return recording.sensors[LINEAR_ACCELERATION]
    acc, g = recording.get(ACCELEROMETER), gravity_of(recording)
    if acc is None or g is None:
        return None
    return SensorSeries(acc.t_s, acc.values - g.values)


def _euler(q: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) radians of quaternions (qx, qy, qz, qw), z-y-x convention."""
    x, y, z, w = q.T
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.column_stack([roll, pitch, yaw])


def _rows(fmt: str, cols: Sequence) -> str:
    """Lines ``fmt % row`` for the rows of ``cols`` (lists or arrays, one per column)."""
    cols = [c.tolist() if isinstance(c, np.ndarray) else list(c) for c in cols]
    return "".join(fmt % r for r in zip(*cols))


_EXP = re.compile(r"e([+-])0*(\d+)")


def _java(fmt_text: str) -> str:
    """``1.5e-04`` -> ``1.5E-4`` (Java's Float.toString style)."""
    return _EXP.sub(lambda m: "E" + ("-" if m.group(1) == "-" else "") + m.group(2), fmt_text)


_EXP_UP = re.compile(r"E([+-])0*(\d)")


def _phyphox_num(text: str) -> str:
    """``7.370882400E-02`` -> ``7.370882400E-2``, ``1.1E+00`` -> ``1.1E0`` (phyphox style)."""
    return _EXP_UP.sub(lambda m: "E" + ("-" if m.group(1) == "-" else "") + m.group(2), text)


def _decimal_comma(text: str) -> str:
    return text.replace(".", ",")


def _zip_bytes(files: dict[str, bytes | str], folder: str | None = None) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=6) as z:
        for name, data in files.items():
            info = zipfile.ZipInfo((folder + "/" if folder else "") + name, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, data if isinstance(data, bytes) else data.encode("utf-8"))
    return buf.getvalue()


def _write_bundle(files: dict[str, str | bytes], path, zip_folder: str | None = None) -> Path:
    """A folder (atomic) or, when ``path`` ends in ``.zip``, a zip archive (atomic, fixed dates)."""
    path = Path(path)
    if path.suffix.lower() == ".zip":
        return atomic_write_bytes(path, _zip_bytes(files, zip_folder))
    with atomic_output_dir(path) as tmp:
        for name, data in files.items():
            dst = tmp / name
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(data if isinstance(data, bytes) else data.encode("utf-8"))
    return path


def _streams(recording: Recording, mess: Mess | None, names: Sequence[str]):
    """{sensor: (t, values, key)} of the present sensors, mess applied."""
    out = {}
    t0 = recording.t_start_s
    for k, name in enumerate(names):
        s = recording.get(name)
        if s is None or len(s) == 0:
            continue
        out[name] = _apply_mess(s.t_s, s.values, mess, t0, k)
    return out


def _waypoints(recording: Recording, waypoints):
    if waypoints is False:
        return None
    if waypoints is None:
        tr = recording.truth
        if tr.waypoints_t_s is None or not len(tr.waypoints_t_s):
            return None
        return np.asarray(tr.waypoints_t_s, float), np.asarray(tr.waypoints_xy_m, float)
    t, xy = waypoints
    t, xy = np.asarray(t, float).reshape(-1), np.asarray(xy, float).reshape(-1, 2)
    if len(t) != len(xy):
        raise ValueError(f"waypoints: {len(t)} times but {len(xy)} positions")
    return t, xy


def _check_rec(recording: Recording, need=(ACCELEROMETER,)) -> None:
    if not isinstance(recording, Recording):
        raise TypeError(f"recording must be a pdr.recording.Recording, got {type(recording).__name__}")
    for n in need:
        if not recording.has(n):
            raise ValueError(f"recording has no {n} samples; this format needs them")


def _hold(t_src: np.ndarray, v_src: np.ndarray, t_dst: np.ndarray, fill=0.0) -> np.ndarray:
    """Sample-and-hold of ``v_src`` at ``t_dst`` (``fill`` before the first sample)."""
    order = np.argsort(t_src, kind="stable")
    t_src, v_src = t_src[order], v_src[order]
    idx = np.searchsorted(t_src, t_dst, side="right") - 1
    out = v_src[np.clip(idx, 0, None)].astype(float)
    out[idx < 0] = fill
    return out


# ----------------------------------------------------------------------------- ILC


_ILC_TYPES = (
    (ACCELEROMETER, "TYPE_ACCELEROMETER", 2),
    (MAGNETOMETER, "TYPE_MAGNETIC_FIELD", 3),
    (GYROSCOPE, "TYPE_GYROSCOPE", 3),
    (ROTATION_VECTOR, "TYPE_ROTATION_VECTOR", 3),
)


def ilc_text(recording: Recording, truth_t_s=None, truth_xy_m=None, *, mess: Mess | None = None,
             extra_records: bool = True, site: str = "clips-synthetic", floor: str = "F1",
             rotation_w: bool = False) -> str:
    """The text of an ILC 2.0 path file (see :func:`write_ilc`); ``truth_*`` are the waypoints."""
    _check_rec(recording, ())
    streams = _streams(recording, mess, [s for s, _, _ in _ILC_TYPES])
    if not streams:
        raise ValueError("recording has no accelerometer, gyroscope, magnetometer or rotation vector samples")
    keys, bodies = [], []
    for sensor, rtype, acc in _ILC_TYPES:
        if sensor not in streams:
            continue
        t, v, key = streams[sensor]
        ms = np.round(t * 1000.0).astype(np.int64)
        if sensor == ROTATION_VECTOR:
            q = v[:, :4] * np.where(v[:, 3:4] < 0, -1.0, 1.0)  # q and -q: Android writes w >= 0
            vals = q if rotation_w else q[:, :3]
        else:
            vals = v[:, :3]
        fmt = "%d\t" + rtype + "\t" + "\t".join(["%.8g"] * vals.shape[1]) + f"\t{acc}\n"
        keys.append(key)
        bodies.append([fmt % r for r in zip(ms.tolist(), *[vals[:, k].tolist() for k in range(vals.shape[1])])])
        if extra_records and sensor in (ACCELEROMETER, GYROSCOPE, MAGNETOMETER):
            name = {ACCELEROMETER: "TYPE_ACCELEROMETER_UNCALIBRATED", GYROSCOPE: "TYPE_GYROSCOPE_UNCALIBRATED",
                    MAGNETOMETER: "TYPE_MAGNETIC_FIELD_UNCALIBRATED"}[sensor]
            bias = {ACCELEROMETER: (0.0, 0.0, 0.0), GYROSCOPE: (0.0018310547, 0.0021514893, 9.3078613e-4),
                    MAGNETOMETER: (-60.99701, -17.739868, -346.28906)}[sensor]
            raw = vals[:, :3] + np.asarray(bias)
            f2 = "%d\t" + name + "\t" + "\t".join(["%.8g"] * 6) + "\t3\n"
            keys.append(key + 1e-7)
            bodies.append([f2 % r for r in zip(ms.tolist(), *[raw[:, k].tolist() for k in range(3)],
                                                *[[b] * len(ms) for b in bias])])
    wp = (None if truth_t_s is None else (np.asarray(truth_t_s, float), np.asarray(truth_xy_m, float)))
    if wp is not None and len(wp[0]):
        wt, wxy = wp
        keys.append(wt)
        bodies.append([f"{int(round(a * 1000))}\tTYPE_WAYPOINT\t{x:.5f}\t{y:.5f}\n" for a, (x, y) in zip(wt, wxy)])
    if extra_records:
        acc_t = streams[next(iter(streams))][0]
        wt = acc_t[:: max(1, int(len(acc_t) / max(1.0, (acc_t[-1] - acc_t[0]) / 2.0)))]  # a WiFi scan every ~2 s
        rows = []
        for k, a in enumerate(wt):
            ms = int(round(a * 1000))
            rows.append(f"{ms}\tTYPE_WIFI\tclips-ap-{k % 7}\t0a:1b:2c:3d:4e:{k % 7:02x}\t{-50 - (k * 7) % 40}"
                        f"\t2412\t{ms - 20}\n")
        keys.append(wt + 2e-7)
        bodies.append(rows)
    key = np.concatenate(keys)
    body = np.concatenate([np.asarray(b, dtype=object) for b in bodies])
    order = np.argsort(key, kind="stable")
    text = _java("".join(body[order].tolist()))
    t_first = min(float(s[0][0]) for s in streams.values())
    t_last = max(float(s[0][-1]) for s in streams.values())
    head = (
        f"#\tstartTime:{int(round(t_first * 1000)) - 5}\n"
        f"#\tSiteID:{site}\tSiteName:{site}\tFloorId:{site}-{floor}\tFloorName:{floor}\n"
        "#\tBrand:clips\tModel:synthetic\tAndroidName:8.1.0\tAPILevel:27\t\n"
        "#\ttype:1\tname:clips Accelerometer\tversion:1\tvendor:clips\tresolution:0.0023956299\tpower:0.18"
        "\tmaximumRange:39.22661\n"
        "#\ttype:4\tname:clips Gyroscope\tversion:1\tvendor:clips\tresolution:0.0010681152\tpower:0.9"
        "\tmaximumRange:34.906586\n"
        "#\ttype:2\tname:clips Magnetometer\tversion:1\tvendor:clips\tresolution:0.5996704\tpower:2.4"
        "\tmaximumRange:4911.9995\n"
        "#\tVersionName:clips-writer\tVersionCode:1\t\n"
    )
    return head + text + f"#\tendTime:{int(round(t_last * 1000)) + 5}\n"


def write_ilc(recording: Recording, path, waypoints=None, *, mess: Mess | None = None,
              extra_records: bool = True, rotation_w: bool = False, site: str = "clips-synthetic",
              floor: str = "F1", crlf: bool = False) -> Path:
    """Write an Indoor Location Competition 2.0 path file.

    Parameters
    ----------
    recording : Recording
        Its clock is written as unix milliseconds (integer, so times round to 1 ms).
    path : path
    waypoints : (t_s, xy_m), False or None
        Ground-truth waypoints (``TYPE_WAYPOINT`` x east, y north m); ``None``: the recording's
        truth waypoints when it has them; ``False``: none.
    mess : Mess, optional
    extra_records : bool
        Also write ``*_UNCALIBRATED`` and ``TYPE_WIFI`` records, which loaders must skip.
    rotation_w : bool
        Write the rotation vector as x, y, z, w (newer logger builds) instead of x, y, z.
    crlf : bool
        Windows line ends.
    """
    wp = _waypoints(recording, waypoints)
    text = ilc_text(recording, *(wp if wp is not None else (None, None)), mess=mess, extra_records=extra_records,
                    site=site, floor=floor, rotation_w=rotation_w)
    if crlf:
        text = text.replace("\n", "\r\n")
    return atomic_write_text(path, text)


# ----------------------------------------------------------------------------- Sensor Logger

_SL_PLATFORMS = ("android", "ios")


def _location_csv(location, t_ref: float) -> str:
    """Sensor Logger ``Location.csv`` (Android column order) from (n, 4) rows (t_s, lat°, lon°, accuracy m)."""
    loc = np.asarray(location, float)
    if loc.ndim != 2 or loc.shape[1] != 4:
        raise ValueError(f"location must be an (n, 4) array of (t_s, latitude_deg, longitude_deg, "
                         f"horizontal_accuracy_m), got shape {loc.shape}")
    t, lat, lon, acc = loc.T
    k = np.cos(np.radians(lat))
    dx = np.diff(lon, prepend=lon[:1]) * 111319.49 * k
    dy = np.diff(lat, prepend=lat[:1]) * 111319.49
    dt = np.diff(t, prepend=t[:1])
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.where(dt > 0, np.hypot(dx, dy) / np.where(dt > 0, dt, 1.0), 0.0)
    bearing = np.degrees(np.arctan2(dx, dy)) % 360.0
    ns = np.round(t * 1e9).astype(np.int64)
    return "time,seconds_elapsed,horizontalAccuracy,speed,bearing,altitude,longitude,latitude\n" + _rows(
        "%d,%.15g,%.10g,%.10g,%.10g,%.10g,%.10g,%.10g\n",
        [ns, t - t_ref, acc, speed, bearing, np.full(len(t), 500.0), lon, lat])


def _sl_files(recording: Recording, *, platform: str = "android", mess: Mess | None = None,
              uncalibrated: bool = False, location=None) -> dict[str, str]:
    if platform not in _SL_PLATFORMS:
        raise ValueError(f"platform = {platform!r}; choose from {_SL_PLATFORMS}")
    _check_rec(recording)
    acc = recording.sensors[ACCELEROMETER]
    lin = _linear(recording)
    grav = gravity_of(recording)
    sign = -1.0 if platform == "ios" else 1.0  # iOS (default settings) negates every acceleration axis
    series = {
        "TotalAcceleration.csv": (acc, sign),
        "Accelerometer.csv": (lin, sign),
        "Gravity.csv": (grav, sign),
        "Gyroscope.csv": (recording.get(GYROSCOPE), 1.0),
        "Magnetometer.csv": (recording.get(MAGNETOMETER), 1.0),
    }
    if uncalibrated:
        series["AccelerometerUncalibrated.csv"] = (acc, sign)
        series["GyroscopeUncalibrated.csv"] = (recording.get(GYROSCOPE), 1.0)
    t_ref = recording.t_start_s - 0.046  # Sensor Logger starts its clock a little before the first sample
    files: dict[str, str] = {}
    for k, (fname, (s, sg)) in enumerate(series.items()):
        if s is None or len(s) == 0:
            continue
        t, v, _ = _apply_mess(s.t_s, s.values * sg, mess, recording.t_start_s, k)
        ns = np.round(t * 1e9).astype(np.int64)
        body = _rows("%d,%.15g,%.10g,%.10g,%.10g\n", [ns, t - t_ref, v[:, 2], v[:, 1], v[:, 0]])
        files[fname] = "time,seconds_elapsed,z,y,x\n" + body
    rv = recording.get(ROTATION_VECTOR)
    if rv is not None and len(rv):
        t, q, _ = _apply_mess(rv.t_s, rv.values, mess, recording.t_start_s, 10)
        e = _euler(q)
        ns = np.round(t * 1e9).astype(np.int64)
        el = t - t_ref
        if platform == "android":
            head = "time,seconds_elapsed,qz,qy,qx,qw,roll,pitch,yaw\n"
            cols = [ns, el, q[:, 2], q[:, 1], q[:, 0], q[:, 3], e[:, 0], e[:, 1], e[:, 2]]
        else:
            head = "time,seconds_elapsed,yaw,qx,qz,roll,qw,qy,pitch\n"
            cols = [ns, el, e[:, 2], q[:, 0], q[:, 2], e[:, 0], q[:, 3], q[:, 1], e[:, 1]]
        files["Orientation.csv"] = head + _rows("%d,%.15g" + ",%.10g" * 7 + "\n", cols)
    pr = recording.get(PRESSURE)
    if pr is not None and len(pr):
        t, p, _ = _apply_mess(pr.t_s, pr.values, mess, recording.t_start_s, 11)
        alt = 44330.0 * (1 - (p[:, 0] / p[0, 0]) ** (1 / 5.255))
        files["Barometer.csv"] = "time,seconds_elapsed,relativeAltitude,pressure\n" + _rows(
            "%d,%.15g,%.10g,%.10g\n", [np.round(t * 1e9).astype(np.int64), t - t_ref, alt, p[:, 0]])
    fs = acc.mean_rate_hz or 100.0
    rate_ms = int(round(1000.0 / fs))
    names = [f[:-4] for f in files] + ["Annotation"]
    epoch_ms = int(round(t_ref * 1000))
    rates = "|".join([str(rate_ms)] * (len(names) - 1) + [""])  # Annotation has no rate
    if platform == "android":
        files["Metadata.csv"] = (
            "version,device name,recording epoch time,recording time,recording timezone,platform,appVersion,"
            "device id,sensors,sampleRateMs\n"
            f"3,clips-synthetic,{epoch_ms},2026-01-01_00-00-00,UTC,android,1.28,"
            f"00000000-0000-4000-8000-000000000000,{'|'.join(names)},{rates}\n"
        )
    else:
        files["Metadata.csv"] = (
            "version,device name,recording time,platform,appVersion,device id,sensors,sampleRateMs\n"
            f"3,iPhone clips,2026-01-01_00-00-00,ios,1.11,00000000-0000-4000-8000-000000000000,"
            f"{'|'.join(names)},{rates}\n"
        )
    if location is not None:
        files["Location.csv"] = _location_csv(location, t_ref)
    files["Annotation.csv"] = ""
    return files


def sensor_logger_zip_bytes(recording: Recording, **options) -> bytes:
    """A Sensor Logger export as zip bytes (fixed member dates: the same recording gives the same bytes);
    ``options`` as :func:`write_sensor_logger`."""
    return _zip_bytes(_sl_files(recording, **options))


def write_sensor_logger(recording: Recording, folder_or_zip, *, platform: str = "android",
                        mess: Mess | None = None, uncalibrated: bool = False, location=None) -> Path:
    """Write a Sensor Logger (Kelvin Choi) CSV export: a folder, or a zip when the name ends ``.zip``.

    Parameters
    ----------
    recording : Recording
        Needs an accelerometer (with gravity).  Gravity comes from its gravity stream, its rotation
        vector, or a low-pass (:func:`gravity_of`); ``Accelerometer.csv`` is the accelerometer minus
        gravity, as the app writes it.
    folder_or_zip : path
        A folder; a ``.zip`` archive; a ``.json`` file (the app's JSON export: one array of
        records, every value a string, ``Metadata`` last); a ``.sqlite`` / ``.db`` file (one table
        per sensor).
    platform : {"android", "ios"}
        iOS writes the iOS Orientation column order, the v1.11 Metadata schema, and every
        acceleration (total, linear, gravity) with the opposite sign, as the app does by default
        ("Standardise Units & Frames" off).
    mess : Mess, optional
    uncalibrated : bool
        Also write ``AccelerometerUncalibrated.csv`` / ``GyroscopeUncalibrated.csv`` (skipped by loaders).
    location : array (n, 4), optional
        GPS fixes ``(t_s unix, latitude_deg, longitude_deg, horizontal_accuracy_m)`` written as
        ``Location.csv`` (Android column order; speed and bearing from consecutive fixes, altitude
        500 m).  Not listed in ``Metadata.csv``'s sensors (the loaders do not read that list).
    """
    files = _sl_files(recording, platform=platform, mess=mess, uncalibrated=uncalibrated, location=location)
    suffix = Path(folder_or_zip).suffix.lower()
    if suffix == ".json":
        return atomic_write_bytes(folder_or_zip, _sl_json(files))
    if suffix in (".sqlite", ".db"):
        return atomic_write_bytes(folder_or_zip, _sl_sqlite(files))
    return _write_bundle(files, folder_or_zip)


def _sl_groups(files: dict[str, str]) -> list[tuple[str, list[str], list[list[str]]]]:
    """``[(sensor, header, rows of strings)]`` of the CSVs of an export, ``Metadata`` last (as the app
    orders its JSON export); empty files left out."""
    import csv

    out, meta = [], None
    for fname, text in files.items():
        rows = list(csv.reader(ln for ln in text.split("\n") if ln.strip()))
        if len(rows) < 2:
            continue
        group = (fname[:-4], rows[0], rows[1:])
        if fname.lower() == "metadata.csv":
            meta = group
        else:
            out.append(group)
    return out + ([meta] if meta else [])


def _sl_json(files: dict[str, str]) -> bytes:
    """Sensor Logger's JSON export: one line, an array of flat objects whose values are all strings,
    grouped by ``sensor`` in time order, the ``Metadata`` object last."""
    import json

    records = [{"sensor": name, **dict(zip(head, row))} for name, head, rows in _sl_groups(files) for row in rows]
    return json.dumps(records, separators=(",", ":"), ensure_ascii=False).encode("utf-8")


def _sl_sqlite(files: dict[str, str]) -> bytes:
    """Sensor Logger's SQLite export: one table per sensor with the CSV's columns (text, as in the CSV),
    and a ``Metadata`` table."""
    import sqlite3
    import tempfile

    with tempfile.TemporaryDirectory(prefix="clips-sl-") as tmp:
        db = Path(tmp) / "export.sqlite"
        con = sqlite3.connect(db)
        try:
            for name, head, rows in _sl_groups(files):
                cols = ", ".join('"' + h.replace('"', '""') + '"' for h in head)
                con.execute(f'CREATE TABLE "{name}" ({cols})')
                con.executemany(f'INSERT INTO "{name}" VALUES ({", ".join("?" * len(head))})', rows)
            con.commit()
        finally:
            con.close()
        return db.read_bytes()


# ----------------------------------------------------------------------------- phyphox

_PHYPHOX = {
    # sensor: (file name, header prefix, unit, simple-style file name)
    ACCELEROMETER: ("Accelerometer.csv", "Acceleration", "m/s^2", "Accelerometer.csv"),
    LINEAR_ACCELERATION: ("Linear Acceleration.csv", "Linear Acceleration", "m/s^2", "Linear Accelerometer.csv"),
    GYROSCOPE: ("Gyroscope.csv", "Gyroscope", "rad/s", "Gyroscope.csv"),
    MAGNETOMETER: ("Magnetometer.csv", "Magnetic field", "µT", "Magnetometer.csv"),
    PRESSURE: ("Pressure.csv", "Pressure", "hPa", "Barometer.csv"),
}


def _phyphox_segments(t0: float, t_end: float, pauses_s) -> list[tuple[float, float]]:
    """Running spans [(sys_start, sys_end)] of an experiment paused during ``pauses_s``."""
    segs, cur = [], t0
    for a, b in sorted((float(a), float(b)) for a, b in pauses_s):
        if b <= 0 or not (0 < a < t_end - t0):
            raise ValueError(f"pauses_s entry ({a}, {b}): the start must lie inside the recording "
                             "and the length be > 0 s")
        segs.append((cur, t0 + a))
        cur = t0 + a + b
    segs.append((cur, t_end + 1e-3))
    return segs


def write_phyphox(recording: Recording, folder_or_zip, *, layout: str = "per_sensor", style: str = "full",
                  delimiter: str = ",", decimal_comma: bool = False, pauses_s=(), system_start_s: float | None = None,
                  mess: Mess | None = None, linear: bool = True) -> Path:
    """Write a phyphox CSV export: a folder, or a zip when the name ends ``.zip``.

    Parameters
    ----------
    recording : Recording
    folder_or_zip : path
    layout : {"per_sensor", "raw_data"}
        One CSV per sensor (multi-sensor experiments), or ``Raw Data.csv`` holding the
        accelerometer only ("Acceleration with g" experiment, with the "Absolute acceleration" column).
    style : {"full", "simple"}
        Headers ``"Acceleration x (m/s^2)"`` or, as "simple experiment" exports, ``"X (m/s^2)"``
        (the sensor then comes from the file name).
    delimiter : {",", "\\t", ";"}
    decimal_comma : bool
        phyphox offers it with tab or semicolon only.
    pauses_s : sequence of (start_s, length_s)
        The experiment was paused there (seconds after the start): no samples, experiment time
        stops, ``meta/time.csv`` gets PAUSE/START events.
    system_start_s : float, optional
        Unix time of the first START; default the recording's first sample time, so a loader that
        honours ``meta/time.csv`` returns the recording's own clock.
    linear : bool
        Also write ``Linear Acceleration.csv`` (accelerometer minus gravity).
    """
    if layout not in ("per_sensor", "raw_data"):
        raise ValueError(f"layout = {layout!r}; choose from ('per_sensor', 'raw_data')")
    if style not in ("full", "simple"):
        raise ValueError(f"style = {style!r}; choose from ('full', 'simple')")
    if delimiter not in (",", "\t", ";"):
        raise ValueError(f"delimiter = {delimiter!r}; choose from ',', '\\t', ';'")
    if decimal_comma and delimiter == ",":
        raise ValueError("decimal_comma needs delimiter '\\t' or ';' (phyphox never mixes them with ',')")
    _check_rec(recording)
    t0 = recording.t_start_s
    sys0 = t0 if system_start_s is None else float(system_start_s)
    segs = _phyphox_segments(t0, recording.t_end_s, pauses_s)
    # experiment time of a unix time inside segment k: exp_start_k + (t - sys_start_k)
    exp_starts = np.concatenate([[0.0], np.cumsum([b - a for a, b in segs[:-1]])])

    def exp_time(t):
        k = np.searchsorted(np.array([a for a, _ in segs]), t, side="right") - 1
        k = np.clip(k, 0, len(segs) - 1)
        seg = np.array(segs)
        inside = (t >= seg[k, 0]) & (t < seg[k, 1])
        return exp_starts[k] + (t - seg[k, 0]), inside

    sensors = {ACCELEROMETER: recording.sensors[ACCELEROMETER]}
    if layout == "per_sensor":
        if linear:
            lin = _linear(recording)
            if lin is not None:
                sensors[LINEAR_ACCELERATION] = lin
        for s in (GYROSCOPE, MAGNETOMETER, PRESSURE):
            if recording.has(s):
                sensors[s] = recording.sensors[s]
    q = '"'
    files: dict[str, str] = {}
    for k, (sensor, s) in enumerate(sensors.items()):
        fname, prefix, unit, simple_name = _PHYPHOX[sensor]
        t, v, _ = _apply_mess(s.t_s, s.values, mess, t0, k)
        te, inside = exp_time(t)
        te, v = te[inside], v[inside]
        # phyphox timestamps are relative to (and written from) the experiment time, shifted to the sys clock
        if sensor == PRESSURE:
            cols = [f"{prefix} ({unit})"]
        elif style == "simple":
            cols = [f"{a} ({unit})" for a in "XYZ"]
        else:
            cols = [f"{prefix} {a} ({unit})" for a in "xyz"]
        data = [te] + [v[:, j] for j in range(v.shape[1])]
        if layout == "raw_data":
            cols.append(f"Absolute acceleration ({unit})")
            data.append(np.linalg.norm(v, axis=1))
        header = delimiter.join(q + c + q for c in ["Time (s)"] + cols) + "\n"
        body = _phyphox_num(_rows(delimiter.join(["%.9E"] * len(data)) + "\n", data))
        if decimal_comma:
            body = _decimal_comma(body)
        name = "Raw Data.csv" if layout == "raw_data" else (simple_name if style == "simple" else fname)
        files[name] = header + body
    sep = delimiter
    ev = [sep.join(f'"{c}"' for c in ("event", "experiment time", "system time", "system time text"))]
    for k, (a, b) in enumerate(segs):
        e = exp_starts[k]
        ev.append(sep.join([q + "START" + q, _phyphox_num("%.9E" % e), "%.3f" % (sys0 + (a - t0)),
                            q + "clips" + q]))
        e_end = e + (min(b, recording.t_end_s + 1e-3) - a)
        ev.append(sep.join([q + "PAUSE" + q, _phyphox_num("%.9E" % e_end), "%.3f" % (sys0 + (b - t0)),
                            q + "clips" + q]))
    time_text = "\n".join(ev) + "\n"
    if decimal_comma:
        head, _, rest = time_text.partition("\n")
        time_text = head + "\n" + _decimal_comma(rest)
    files["meta/time.csv"] = time_text
    files["meta/device.csv"] = sep.join(['"property"', '"value"']) + "\n" + "".join(
        sep.join([q + k + q, q + v + q]) + "\n"
        for k, v in (("version", "1.2.0"), ("build", "1020009"), ("fileFormat", "1.19"),
                     ("deviceModel", "clips-synthetic"), ("deviceBrand", "clips")))
    return _write_bundle(files, folder_or_zip)


# ----------------------------------------------------------------------------- Physics Toolbox


def write_physics_toolbox(recording: Recording, path, *, decimal_comma: bool = False, mess: Mess | None = None,
                          linear: bool = True, leading_blank: bool = True) -> Path:
    """Write a Physics Toolbox Sensor Suite "multi record" CSV.

    One row per sensor update on the union of the sensors' clocks, every other sensor held at
    its last value (zeros before its first reading), ``time`` in seconds since the start (6
    decimals), ``gFx gFy gFz`` in g, ``ax ay az`` m/s² (linear), ``wx wy wz`` rad/s, ``Bx By Bz``
    µT, ``p`` hPa (4 decimals), a trailing separator and a leading blank line.

    Parameters
    ----------
    decimal_comma : bool
        The locale variant: ``;`` separator and decimal commas.
    """
    _check_rec(recording)
    t0 = recording.t_start_s
    groups = [(ACCELEROMETER, ("gFx", "gFy", "gFz"), 1.0 / G_MPS2)]
    if linear:
        groups.append((LINEAR_ACCELERATION, ("ax", "ay", "az"), 1.0))
    groups += [(GYROSCOPE, ("wx", "wy", "wz"), 1.0), (MAGNETOMETER, ("Bx", "By", "Bz"), 1.0), (PRESSURE, ("p",), 1.0)]
    lin = _linear(recording) if linear else None
    streams = []
    for k, (sensor, cols, scale) in enumerate(groups):
        s = lin if sensor == LINEAR_ACCELERATION else recording.get(sensor)
        if s is None or len(s) == 0:
            continue
        t, v, key = _apply_mess(s.t_s, s.values * scale, mess, t0, k)
        streams.append((cols, t, np.round(v, 4), key))
    t_all = np.concatenate([t for _, t, _, _ in streams])
    key_all = np.concatenate([key for _, _, _, key in streams])
    order = np.argsort(key_all, kind="stable")
    key_rows = key_all[order]
    # one row per distinct sample time (sensors on one clock share a row); the row's time is the
    # written (messed) time of the sample that made it
    first = np.concatenate([[True], key_rows[1:] != key_rows[:-1]]) if len(key_rows) else np.zeros(0, bool)
    t_rows = t_all[order][first]
    key_rows = key_rows[first]
    header, data = ["time"], [np.round(t_rows - t0 + 0.07692, 6)]
    for cols, t, v, key in streams:
        held = _hold(key, v, key_rows)
        header += list(cols)
        data += [held[:, j] for j in range(held.shape[1])]
    sep = ";" if decimal_comma else ","
    fmt = sep.join(["%.6f"] + ["%.4f"] * (len(data) - 1)) + sep + "\n"
    body = _rows(fmt, data)
    if decimal_comma:
        body = _decimal_comma(body)
    text = ("\n" if leading_blank else "") + sep.join(header) + sep + "\n" + body
    return atomic_write_text(path, text)


# ----------------------------------------------------------------------------- AndroSensor

_TRAILING_ZEROS = re.compile(r"(\.\d)(\d*?)0+(?=;|\n)")
_ANDRO_HEADER = [
    ("ACCELEROMETER", ACCELEROMETER, "m/s²"),
    ("GRAVITY", GRAVITY, "m/s²"),
    ("LINEAR ACCELERATION", LINEAR_ACCELERATION, "m/s²"),
    ("GYROSCOPE", GYROSCOPE, "rad/s"),
]


def write_androsensor(recording: Recording, path, *, interval_ms: float | None = None, decimal_comma: bool = False,
                      mess: Mess | None = None, start_text: str = "2026-01-01 12:00:00:000") -> Path:
    """Write an AndroSensor CSV (``sep=;`` first line, the app's column set and units).

    Parameters
    ----------
    interval_ms : float, optional
        The app's logging interval: one row every ``interval_ms`` with each sensor's latest value
        (the app's default is 500 ms, 2 Hz).  Default: one row per accelerometer sample.
    decimal_comma : bool
        Decimal commas (phones in many European locales).
    start_text : str
        Wall-clock time of the first row for the ``YYYY-MO-DD HH-MI-SS_SSS`` column.
    """
    _check_rec(recording)
    t0 = recording.t_start_s
    acc = recording.sensors[ACCELEROMETER]
    if interval_ms is not None:
        if not (isinstance(interval_ms, (int, float)) and 1.0 <= interval_ms <= 60000.0):
            raise ValueError(f"interval_ms = {interval_ms!r} is outside the allowed range [1, 60000] ms")
        t_rows = np.arange(acc.t_s[0], acc.t_s[-1], interval_ms / 1000.0)
    else:
        t_rows = acc.t_s.copy()
    t_rows, _, key = _apply_mess(t_rows, np.zeros((len(t_rows), 1)), mess, t0, 0)
    streams = {ACCELEROMETER: acc, GRAVITY: gravity_of(recording), LINEAR_ACCELERATION: _linear(recording),
               GYROSCOPE: recording.get(GYROSCOPE), MAGNETOMETER: recording.get(MAGNETOMETER),
               PRESSURE: recording.get(PRESSURE)}
    header, data = [], []

    def add(name, s, k):
        header.append(name)
        if s is None or len(s) == 0:
            data.append(None)
        else:
            data.append(_hold(s.t_s, s.values[:, k], key, fill=np.nan))

    for label, sensor, unit in _ANDRO_HEADER:
        for k, a in enumerate("XYZ"):
            add(f"{label} {a} ({unit})", streams[sensor], k)
    header.append("LIGHT (lux)")
    data.append(np.full(len(key), 295.0))
    for k, a in enumerate("XYZ"):
        add(f"MAGNETIC FIELD {a} (μT)", streams[MAGNETOMETER], k)
    rv = recording.get(ROTATION_VECTOR)
    eul = None
    if rv is not None and len(rv):
        e = np.degrees(_euler(np.column_stack([_hold(rv.t_s, rv.values[:, k], key, np.nan) for k in range(4)])))
        eul = [np.mod(-e[:, 2], 360.0), e[:, 1], e[:, 0]]
    for k, name in enumerate(("ORIENTATION Z (azimuth °)", "ORIENTATION X (pitch °)", "ORIENTATION Y (roll °)")):
        header.append(name)
        data.append(None if eul is None else eul[k])
    header += ["PROXIMITY (i)"]
    data += [np.full(len(key), 5.0)]
    add("ATMOSPHERIC PRESSURE (hPa)", streams[PRESSURE], 0)
    header += ["SOUND LEVEL (dB)", "LOCATION Latitude : ", "LOCATION Longitude : ", "LOCATION Altitude ( m)",
               "LOCATION Altitude-google ( m)", "LOCATION Altitude-atmospheric pressure ( m)", "LOCATION Speed ( Kmh)",
               "LOCATION Accuracy ( m)", "LOCATION ORIENTATION (°)", "Satellites in range",
               "Time since start in ms ", "YYYY-MO-DD HH-MI-SS_SSS"]
    ms = np.round((t_rows - t0) * 1000.0).astype(np.int64) + 16
    import datetime as _dt

    base = _dt.datetime.strptime(start_text, "%Y-%m-%d %H:%M:%S:%f")
    stamps = [(base + _dt.timedelta(milliseconds=int(m))).strftime("%Y-%m-%d %H:%M:%S:%f")[:-3] for m in ms.tolist()]
    cols_txt = []
    for d in data:
        if d is None:
            cols_txt.append([""] * len(key))
        else:
            cols_txt.append(["NaN" if not math.isfinite(x) else "%.4f" % x for x in d.tolist()])
    fixed = ["55.65", "", "", "", "NaN", "", "0.0", "", "", "0 / 0"]
    lines = []
    for i in range(len(key)):
        row = [c[i] for c in cols_txt] + fixed + [str(int(ms[i])), stamps[i]]
        lines.append(";".join(row))
    body = "\n".join(lines) + "\n"
    body = _TRAILING_ZEROS.sub(r"\1\2", body)  # the app writes 3.431 and 295.0, not 3.4310 / 295.0000
    if decimal_comma:
        body = _decimal_comma(body)
    return atomic_write_text(path, "sep=;\n" + ";".join(header) + "\n" + body)


# ----------------------------------------------------------------------------- GetSensorData

_GSD_HEADER = (
    "% LogFile created by the 'GetSensorData' App for Android.\n"
    "% (written by clips, pdr.formats.writers, in the layout of GetSensorData 2.21)\n"
    "%\n"
    "% Phone used for this logfile:\n"
    "% Manufacturer:            \tclips\n"
    "% Model:                   \tsynthetic\n"
    "% Android version Release: \t8.0.0\n"
    "%\n"
    "% Records (AppTimestamp: the app's clock; SensorTimestamp: the sensor's own clock):\n"
    "%   ACCE;AppTimestamp(s);SensorTimestamp(s);Acc_X(m/s^2);Acc_Y(m/s^2);Acc_Z(m/s^2);Accuracy\n"
    "%   GYRO;AppTimestamp(s);SensorTimestamp(s);Gyr_X(rad/s);Gyr_Y(rad/s);Gyr_Z(rad/s);Accuracy\n"
    "%   MAGN;AppTimestamp(s);SensorTimestamp(s);Mag_X(uT);Mag_Y(uT);Mag_Z(uT);Accuracy\n"
    "%   PRES;AppTimestamp(s);SensorTimestamp(s);Pres(mbar);Accuracy\n"
    "%   AHRS;AppTimestamp(s);SensorTimestamp(s);Pitch(deg);Roll(deg);Yaw(deg);Quat(2);Quat(3);Quat(4);Accuracy\n"
    "%   SOUN;AppTimestamp(s);RMS;Pressure(Pa);SPL(dB)\n"
    "%   POSI;Timestamp(s);Counter;Latitude(deg);Longitude(deg);floorID;buildingID\n"
    "\n"
)


def write_getsensordata(recording: Recording, path, waypoints=None, *, origin_lat_lon=(40.313, -3.483),
                        floor_id: int = 0, building_id: int = 100, app_delay_s: float = 0.002,
                        boot_s: float = 65093.5, mess: Mess | None = None, extra_records: bool = True) -> Path:
    """Write a GetSensorData (IPIN competition) logfile.

    Clocks: ``AppTimestamp`` = seconds since the app started (0.05 s before the first sample) plus
    a random read delay (exponential, mean ``app_delay_s``); ``SensorTimestamp`` = seconds since
    boot (``boot_s`` at the first sample), the sample's true spacing.  Records interleave by app
    time.  ``POSI`` lines (from ``waypoints``, default the recording's truth) carry latitude /
    longitude about ``origin_lat_lon`` at the waypoint's app time; a loader that sets its origin
    at the first POSI gets ``xy - xy[0]`` back.
    """
    _check_rec(recording)
    t0 = recording.t_start_s
    rng = np.random.default_rng(17)
    types = [(ACCELEROMETER, "ACCE", "%.5f", 3), (GYROSCOPE, "GYRO", "%.5f", 3), (MAGNETOMETER, "MAGN", "%.5f", 0),
             (PRESSURE, "PRES", "%.4f", 0), (ROTATION_VECTOR, "AHRS", None, 3)]
    keys, lines = [], []
    for k, (sensor, rtype, fmt, acc) in enumerate(types):
        s = recording.get(sensor)
        if s is None or len(s) == 0:
            continue
        t, v, key = _apply_mess(s.t_s, s.values, mess, t0, k)
        sens = t - t0 + boot_s
        # the app reads events in order, late by a random delay: its clock never runs backwards
        app_key = np.maximum.accumulate(key - t0 + 0.05 + rng.exponential(app_delay_s, len(t)))
        app = app_key + (t - key)
        if sensor == ROTATION_VECTOR:
            q = v[:, :4] * np.where(v[:, 3:4] < 0, -1.0, 1.0)
            e = np.degrees(_euler(q))
            cols = [app, sens, e[:, 1], e[:, 0], e[:, 2], q[:, 0], q[:, 1], q[:, 2]]
            f = rtype + ";%.4f;%.4f;%.6f;%.6f;%.6f;%.8f;%.8f;%.8f;" + str(acc) + "\n"
        else:
            cols = [app, sens] + [v[:, j] for j in range(v.shape[1])]
            f = rtype + ";%.4f;%.4f;" + ";".join([fmt] * v.shape[1]) + f";{acc}\n"
        keys.append(app_key)  # file order: app time of the original order (keeps out-of-order swaps)
        lines.append([f % r for r in zip(*[np.asarray(c).tolist() for c in cols])])
    if extra_records:
        ts = np.arange(0.0, recording.duration_s, 0.5)
        keys.append(ts + 0.0676)
        lines.append([f"SOUN;{a + 0.0676:.4f};{3093.4 + a:.2f};0.09441;73.48\n" for a in ts.tolist()])
    wp = _waypoints(recording, waypoints)
    if wp is not None and len(wp[0]):
        lat0, lon0 = origin_lat_lon
        wt, xy = wp
        lat = lat0 + xy[:, 1] / M_PER_DEG
        lon = lon0 + xy[:, 0] / (M_PER_DEG * math.cos(math.radians(lat0)))
        app = wt - t0 + 0.05
        keys.append(app)
        lines.append([f"POSI;{a:.4f};{i + 1};{la:.12f};{lo:.12f};{floor_id};{building_id}\n"
                      for i, (a, la, lo) in enumerate(zip(app.tolist(), lat.tolist(), lon.tolist()))])
    key = np.concatenate(keys)
    body = np.concatenate([np.asarray(b, dtype=object) for b in lines])
    order = np.argsort(key, kind="stable")
    return atomic_write_text(path, _GSD_HEADER + "".join(body[order].tolist()))


# ----------------------------------------------------------------------------- Oxford


def foot_switch_states(step_times_s: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """Foot-switch states (n, 2) at times ``t_s`` for heel strikes ``step_times_s`` (alternating feet).

    Foot ``i % 2`` goes down (1) at strike ``i`` and lifts 60 % of a gait cycle later (never after
    its own next strike); before its first strike the first foot is up and the second down, so each
    strike is exactly one 0 -> 1 change.
    """
    st = np.sort(np.asarray(step_times_s, float))
    t = np.asarray(t_s, float)
    out = np.zeros((len(t), 2))
    if len(st) == 0:
        return out
    period = np.diff(st)
    med = float(np.median(period)) if len(period) else 0.55
    for foot in (0, 1):
        own = st[foot::2]
        if foot == 1:
            first_other = st[0]
            out[t < first_other + 0.2 * med, 1] = 1.0  # standing on foot 2 until the walk starts
        for j, a in enumerate(own):
            nxt = own[j + 1] if j + 1 < len(own) else np.inf
            lift = min(a + 1.2 * med, nxt - 0.25 * med) if math.isfinite(nxt) else np.inf
            out[(t >= a) & (t < lift), foot] = 1.0
    return out


def write_oxford(recording: Recording, folder_or_file, *, kind: str = "recording", boot_s: float = 263239.1,
                 switch_rate_hz: float = 10.3, mess: Mess | None = None, step_times_s=None) -> Path:
    """Write an Oxford step-counter DataSet recording folder, or a validation CSV.

    Parameters
    ----------
    kind : {"recording", "validation"}
        ``"recording"``: folder with headerless ``accelerometer.csv`` (``ts_ns, accuracy, ax, ay,
        az``) and ``stepcounter.csv`` (``ts_ns, foot1, foot2`` sampled at ``switch_rate_hz``, one true
        step per 0 -> 1 change; foot-switch times are quantised to that rate) and ``metadata.txt``.
        ``"validation"``: one headerless 7-column CSV ``ts_ns, ax, ay, az, algo_cum, truth_cum,
        hw_cum`` (the cumulative counters increment at the first sample after each true step, so
        a step before the first or after the last sample is not in the file).
    boot_s : float
        The phone's time since boot at the first sample (the files' clock is ns since boot).
    step_times_s : array, optional
        True step times; default the recording's truth.
    """
    if kind not in ("recording", "validation"):
        raise ValueError(f"kind = {kind!r}; choose from ('recording', 'validation')")
    _check_rec(recording)
    t0 = recording.t_start_s
    acc = recording.sensors[ACCELEROMETER]
    st = recording.truth.step_times_s if step_times_s is None else step_times_s
    st = np.zeros(0) if st is None else np.asarray(st, float)
    t, v, _ = _apply_mess(acc.t_s, acc.values, mess, t0, 0)
    ns = np.round((t - t0 + boot_s) * 1e9).astype(np.int64)
    if kind == "validation":
        cum = np.searchsorted(np.sort(st), t, side="right").astype(np.int64)
        text = _rows("%d,%.7g,%.7g,%.7g,%d,%d,%d\n", [ns, v[:, 0], v[:, 1], v[:, 2], cum, cum, np.zeros_like(cum)])
        return atomic_write_text(folder_or_file, text)
    if Path(folder_or_file).suffix.lower() == ".zip":
        raise ValueError("an Oxford recording is a folder (the DataSet has no zip exports); give a folder name")
    files = {"accelerometer.csv": _rows("%d,3,%.8g,%.8g,%.8g\n", [ns, v[:, 0], v[:, 1], v[:, 2]]),
             "metadata.txt": "accelerometer : clips synthetic accelerometer\n"}
    if len(st):
        ts = np.arange(acc.t_s[0] - 0.05, max(acc.t_s[-1], float(st.max()) + 0.3), 1.0 / switch_rate_hz)
        ts = ts + np.random.default_rng(3).uniform(-0.004, 0.004, len(ts))
        feet = foot_switch_states(st, ts)
        files["stepcounter.csv"] = _rows("%d,%d,%d\n", [np.round((ts - t0 + boot_s) * 1e9).astype(np.int64),
                                                         feet[:, 0].astype(int), feet[:, 1].astype(int)])
    return _write_bundle(files, folder_or_file)


# ----------------------------------------------------------------------------- generic CSV

_CSV_SENSORS = (
    (ACCELEROMETER, ("ax", "ay", "az")),
    (GYROSCOPE, ("gx", "gy", "gz")),
    (MAGNETOMETER, ("mx", "my", "mz")),
    (ROTATION_VECTOR, ("qx", "qy", "qz", "qw")),
    (PRESSURE, ("p",)),
)
_TIME_SCALE = {"s": 1.0, "ms": 1e3, "us": 1e6, "ns": 1e9}


def write_csv(recording: Recording, path, *, delimiter: str = ",", decimal_comma: bool = False,
              time_unit: str = "s", accel_unit: str = "m/s2", unit_hints: bool = True, comment: str | None = None,
              mess: Mess | None = None) -> Path:
    """Write a generic CSV: ``time``, ``ax ay az`` and ``gx gy gz``, ``mx my mz``, ``qx qy qz qw``, ``p``
    when present, every sensor on the accelerometer clock (others linearly interpolated).

    Parameters
    ----------
    delimiter : {",", ";", "\\t", "|"}
    decimal_comma : bool
        Not with ``","``.
    time_unit : {"s", "ms", "us", "ns"}
    accel_unit : {"m/s2", "g"}
    unit_hints : bool
        Write units in the header (``time (ms)``, ``ax (g)``); without them a reader must guess.
    comment : str, optional
        A leading ``# ...`` line.
    """
    if delimiter not in (",", ";", "\t", "|"):
        raise ValueError(f"delimiter = {delimiter!r}; choose from ',', ';', '\\t', '|'")
    if decimal_comma and delimiter == ",":
        raise ValueError("decimal_comma needs a delimiter other than ','")
    if time_unit not in _TIME_SCALE:
        raise ValueError(f"time_unit = {time_unit!r}; choose from {tuple(_TIME_SCALE)}")
    if accel_unit not in ("m/s2", "g"):
        raise ValueError(f"accel_unit = {accel_unit!r}; choose from ('m/s2', 'g')")
    _check_rec(recording)
    acc = recording.sensors[ACCELEROMETER]
    t, _, _ = _apply_mess(acc.t_s, acc.values, mess, recording.t_start_s, 0)
    units = {ACCELEROMETER: accel_unit, GYROSCOPE: "rad/s", MAGNETOMETER: "uT", ROTATION_VECTOR: None,
             PRESSURE: "hPa"}
    header = ["time" + (f" ({time_unit})" if unit_hints else "")]
    data = [t * _TIME_SCALE[time_unit]]
    fmts = ["%d" if time_unit == "ns" else "%.9f" if time_unit == "s" else "%.6f"]
    for sensor, cols in _CSV_SENSORS:
        s = recording.get(sensor)
        if s is None or len(s) == 0:
            continue
        v = np.column_stack([np.interp(t, s.t_s, s.values[:, k]) for k in range(s.values.shape[1])])
        if sensor == ROTATION_VECTOR:
            v /= np.linalg.norm(v, axis=1, keepdims=True)
        if sensor == ACCELEROMETER and accel_unit == "g":
            v = v / G_MPS2
        u = units[sensor]
        header += [c + (f" ({u})" if (unit_hints and u) else "") for c in cols]
        data += [v[:, k] for k in range(v.shape[1])]
        fmts += ["%.9g"] * v.shape[1]
    if time_unit == "ns":
        data[0] = np.round(data[0]).astype(np.int64)
    body = _rows(delimiter.join(fmts) + "\n", data)
    if decimal_comma:
        body = _decimal_comma(body)
    text = (f"# {comment}\n" if comment else "") + delimiter.join(header) + "\n" + body
    return atomic_write_text(path, text)


# ----------------------------------------------------------------------------- dispatch

WRITERS: dict[str, Callable[..., Path]] = {
    "ilc": write_ilc,
    "sensor_logger": write_sensor_logger,
    "phyphox": write_phyphox,
    "physics_toolbox": write_physics_toolbox,
    "androsensor": write_androsensor,
    "getsensordata": write_getsensordata,
    "oxford": write_oxford,
    "csv": write_csv,
}

#: A file/folder name that suits each format (a folder name for the bundle formats).
DEFAULT_NAMES = {
    "ilc": "path.txt",
    "sensor_logger": "sensor_logger.zip",
    "phyphox": "phyphox.zip",
    "physics_toolbox": "physics_toolbox.csv",
    "androsensor": "androsensor.csv",
    "getsensordata": "getsensordata.txt",
    "oxford": "oxford_recording",
    "csv": "recording.csv",
}


def write_recording(recording: Recording, path: str | os.PathLike, format: str, **options) -> Path:
    """Write ``recording`` in ``format`` (one of :data:`WRITERS`); ``options`` go to that writer."""
    if format not in WRITERS:
        raise ValueError(f"format = {format!r}; choose from {tuple(WRITERS)}")
    return WRITERS[format](recording, path, **options)
