"""Sensor Logger (Kelvin Choi; Android and iOS) exports: a folder or ``.zip`` of CSVs, or the
app's one-file JSON or SQLite export.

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

iOS: the app writes Core Motion's signs by default (every acceleration axis negated), undone here
when the metadata says iOS — unless the acceleration already points along the orientation's up,
as it does with the app's "Standardise Units & Frames" setting (v1.29+): that export is read as it
is, ``meta["frames"] = "standardised"``.  Without an Orientation file it cannot be told, and the
metadata decides.

``Metadata.csv`` fills ``meta`` (device, platform, app version); one that cannot be read is
skipped with a warning.  So is any damaged sensor CSV (binary, truncated, wrong columns, a bad zip
member) but the step sensor's: ``TotalAcceleration.csv`` (``Accelerometer.csv`` in an export
without it) is required and a damaged one is an error.  Values that parse but are absurd (a
pressure in Pa) stay an error in any file: the units are wrong.  Uncalibrated sensors,
``Annotation.csv`` and unknown files are skipped.  The clock is unix seconds (``time`` / 1e9).

One-file exports (:mod:`pdr.formats.records`): the JSON export is an array of records, each with
a ``sensor`` (the CSV file's stem: ``TotalAcceleration``, ``Orientation``...) and the CSV's columns
as strings, and a last ``Metadata`` record with Metadata.csv's fields; the SQLite export a table
per sensor.  Both are read as the CSVs are (columns by name, the same row checks), and their rows
are named ``export.json!Gyroscope:5`` (the 5th Gyroscope record).  ``meta["export"]`` says which.  A
zip archive holding just that one file (zipped for mailing, or by a cloud download) reads as the
file, its rows named ``mail.zip!export.json!Gyroscope:5``.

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

import zipfile
import zlib
from pathlib import Path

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
    """``time,seconds_elapsed,...`` — also as a spreadsheet re-saves it (``;`` or a tab with decimal
    commas, European Excel / LibreOffice)."""
    for sep in (",", ";", "\t"):
        f = [x.strip().strip('"').lower() for x in line.split(sep)]
        if len(f) >= 2 and f[0] == "time" and "seconds_elapsed" in f:
            return True
    return False


def sniff(head: str) -> bool:
    """A CSV of the export (its header), or the app's JSON export (an array of records with a ``sensor``)."""
    first = next((ln for ln in head.split("\n") if ln.strip()), "")
    return _is_sl_header(first) or _looks_like_json_export(head)


def sniff_bundle(b: C.Bundle) -> bool:
    for name in FILES:
        m = b.find(name)
        if m is not None and sniff(b.head(m, 512)):
            return True
    return False


def _parse_table(text: str, label, sensor: str, axes: tuple[str, ...]):
    """``(table, time column, seconds_elapsed column, axis columns)`` of one sensor CSV (None: empty)."""
    return _columns(C.parse_table(text, label, 0), sensor, axes)


def _columns(table: C.Table, sensor: str, axes: tuple[str, ...]):
    """:func:`_parse_table` of a parsed table (a CSV's, or a JSON / SQLite export's group)."""
    names = list(table.df.columns)
    tcol = C.find_column(names, "time")
    ecol = C.find_column(names, "seconds_elapsed")
    cols = {a: C.find_column(names, a) for a in axes}
    if tcol is None and ecol is None:
        cols["time"] = None
    C.require_columns(table, cols, sensor)
    if len(table) == 0:
        return None
    return table, tcol, ecol, [cols[a] for a in axes]


def _time_rounded(parsed) -> bool:
    """The ``time`` column was rounded (a spreadsheet saved ``1.57415E+18``): it holds far fewer
    distinct values than ``seconds_elapsed``, whose clock is then read instead."""
    if parsed is None:
        return False
    table, tcol, ecol, _ = parsed
    if tcol is None or ecol is None or len(table) < 10:
        return False
    t, e = table.numeric(tcol), table.numeric(ecol)
    n_t, n_e = len(np.unique(t[np.isfinite(t)])), len(np.unique(e[np.isfinite(e)]))
    return n_t < 0.5 * n_e


def _series(parsed, sensor: str, elapsed_offset_s: float | None = None):
    """The sensor's series on the ``time`` clock (ns -> s), or on ``seconds_elapsed`` plus
    ``elapsed_offset_s`` when that is given (or when there is no ``time`` column)."""
    if parsed is None:
        return None
    table, tcol, ecol, cols = parsed
    if tcol is not None and (elapsed_offset_s is None or ecol is None):
        t = table.numeric(tcol) / 1e9
    else:
        t = table.numeric(ecol) + (elapsed_offset_s or 0.0)
    return C.sensor_from_table(table, sensor, t, cols)


def _load_table(text: str, label, sensor: str, axes: tuple[str, ...]):
    parsed = _parse_table(text, label, sensor, axes)
    if _time_rounded(parsed):
        warn("the time column holds rounded values (saved by a spreadsheet?); its seconds_elapsed clock is used, "
             "from 0 at the recording's start", label)
        return _series(parsed, sensor, 0.0)
    return _series(parsed, sensor)


def _platform_from_data(sensors, b) -> str | None:
    """"ios" / "android" from the data when Metadata.csv does not say: the mean of the
    acceleration (with gravity) against the orientation quaternion's up in the device frame,
    ``u = (2(xz − wy), 2(yz + wx), 1 − 2(x² + y²))``: the specific force points up (Android, +1),
    Core Motion's acceleration down (iOS, −1); None when it cannot tell (no orientation, or
    |mean cosine| < 0.5)."""
    acc = sensors.get(ACCELEROMETER) if ACCELEROMETER in sensors else sensors.get(GRAVITY)
    rv = sensors.get(ROTATION_VECTOR)
    if acc is None or rv is None or len(acc) < 10 or len(rv) < 10:
        return None
    q = np.column_stack([np.interp(acc.t_s, rv.t_s, rv.values[:, k]) for k in range(4)])
    x, y, z, w = q.T
    up = np.column_stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])
    a = acc.values / np.maximum(np.linalg.norm(acc.values, axis=1, keepdims=True), 1e-9)
    cos = np.nanmedian(np.sum(a * up, axis=1) / np.maximum(np.linalg.norm(up, axis=1), 1e-9))
    if not np.isfinite(cos) or abs(cos) < 0.5:
        return None
    return "android" if cos > 0 else "ios"


def _epoch_s(export) -> float | None:
    """The recording's start (unix s) from the metadata's ``recording epoch time`` (ms), or None."""
    try:
        ms = export.metadata().get("recording_epoch_ms")
        return float(ms) / 1000.0 if ms is not None and np.isfinite(float(ms)) else None
    except (ClipsError, ValueError):
        return None


def _metadata(text: str) -> dict[str, str]:
    lines = [ln for ln in text.split("\n") if ln.strip()]
    if len(lines) < 2:
        return {}
    import csv

    keys = next(csv.reader([lines[0]]))
    vals = next(csv.reader([lines[1]]))
    return _metadata_fields(dict(zip((k.strip() for k in keys), (v.strip() for v in vals))))


def _metadata_fields(meta: dict[str, str]) -> dict[str, str]:
    """The device facts kept from Metadata.csv's row (or the JSON export's ``Metadata`` object)."""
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


def _location_truth(table: C.Table, max_accuracy_m: float, elapsed_offset_s: float | None = None
                    ) -> tuple[GroundTruth | None, int]:
    """GPS fixes of ``Location.csv`` (a parsed table) as waypoints (see the module notes); returns (truth, rows)."""
    label = table.label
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
    if tcol is not None and (elapsed_offset_s is None or ecol is None):
        t = table.numeric(tcol) / 1e9
    else:  # no time column, or the sensors are read on seconds_elapsed (a rounded time column)
        t = table.numeric(ecol) + (elapsed_offset_s or 0.0)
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


class _CsvExport:
    """A folder or zip of the app's CSVs, as :func:`load` reads an export (see :class:`_RecordExport`)."""

    def __init__(self, path):
        self.path = path
        self._b = C.Bundle(path)
        self._m = {f: m for f in (*FILES, "location.csv") if (m := self._b.find(f)) is not None and self._b.size(m) > 0}
        self.members = {f: m.split("/")[-1] for f, m in self._m.items() if f in FILES}

    def table(self, fname: str) -> C.Table:
        return C.parse_table(self._b.read_text(self._m[fname]), self._b.label(self._m[fname]), 0)

    def label(self, fname: str) -> str:
        return self._b.label(self._m[fname])

    def metadata(self) -> dict[str, str]:
        m = self._b.find("metadata.csv")
        return _metadata(self._b.read_text(m)) if m is not None and self._b.size(m) else {}

    def location(self) -> C.Table | None:
        return self.table("location.csv") if "location.csv" in self._m else None


class _RecordExport:
    """The app's JSON or SQLite export (:mod:`pdr.formats.records`): each sensor a group of records
    named as the CSV file's stem (``TotalAcceleration``, ``Orientation``...), plus a ``Metadata``
    record / table."""

    def __init__(self, path, sqlite: bool, member: str | None = None):
        """``member``: the export is that file of the zip archive ``path`` (:func:`zipped_record_export`)."""
        from . import records

        self.path = path
        groups = [f[:-4] for f in FILES] + ["location"]
        names = None
        if member is not None:
            b = C.Bundle(path)
            label = b.label(member)
            if sqlite:  # sqlite3 reads files: the member is extracted to a temporary one
                import tempfile

                with tempfile.TemporaryDirectory(prefix="clips-sl-") as tmp:
                    db = Path(tmp) / "export.sqlite"
                    db.write_bytes(b.read_bytes(member))
                    tables, singles = records.sqlite_tables(db, groups, label)
                    names = records.sqlite_table_names(db, label)
            else:
                tables, singles, _ = records.json_record_tables(b.read_text(member), label, groups)
        elif sqlite:
            label = path
            tables, singles = records.sqlite_tables(path, groups)
        else:
            label = path
            tables, singles, _ = records.json_record_tables(C.read_text(path), path, groups)
        self._t = {g + ".csv": t for g, t in tables.items() if len(t)}
        self._meta = singles.get("metadata")
        self.members = {f: t.label.rsplit("!", 1)[-1] for f, t in self._t.items() if f in FILES}
        if not self.members:
            empty = sorted(t.label.rsplit("!", 1)[-1] for g, t in tables.items() if not len(t) and g + ".csv" in FILES)
            if empty:  # an SQLite table without rows (a JSON group has a record at least)
                raise FormatError(
                    f"the export's table{'s' if len(empty) > 1 else ''} {', '.join(empty)} "
                    f"{'hold' if len(empty) > 1 else 'holds'} no rows: the recording has no samples "
                    "(stopped at once?); record again, or export again", label)
            # the groups as the export names them (the Metadata record, a Location table...)
            named = ((names if names is not None else records.sqlite_table_names(path)) if sqlite
                     else [o.get("sensor") for o in singles.values() if isinstance(o.get("sensor"), str)])
            found = sorted({t.label.rsplit("!", 1)[-1] for t in tables.values()} | set(named))
            raise FormatError(
                "no sensor this loader reads in the export (expected TotalAcceleration, Accelerometer, Gyroscope...; "
                f"found {', '.join(found) if found else 'nothing'}); record with those sensors on, or export as zip",
                label,
            )

    def table(self, fname: str) -> C.Table:
        return self._t[fname]

    def label(self, fname: str) -> str:
        return self._t[fname].label

    def metadata(self) -> dict[str, str]:
        from .records import as_text_fields

        return _metadata_fields(as_text_fields(self._meta)) if self._meta else {}

    def location(self) -> C.Table | None:
        return self._t.get("location.csv")


def is_record_export(path, forced: bool = False) -> str | None:
    """``"json"`` / ``"sqlite"`` for a file holding the app's JSON or SQLite export, else None (by
    content: an SQLite database with a table named as a sensor file, e.g. ``TotalAcceleration``;
    with ``forced`` (the format was given) any SQLite database, and any file that starts as JSON
    does (``[`` or ``{``), so that its reader says what is wrong with it)."""
    from .records import looks_like_sqlite, sqlite_table_names

    p = C.check_exists(path)
    if not p.is_file() or C.looks_like_zip(p):
        return None
    if looks_like_sqlite(p):
        if forced:
            return "sqlite"
        try:
            tables = sqlite_table_names(p)
        except FormatError:
            return None
        return "sqlite" if any(t.lower() + ".csv" in FILES for t in tables) else None
    try:
        head = C.head_text(p, 4096)
    except ClipsError:
        return None
    return "json" if _looks_like_json_export(head) or (forced and _starts_as_json(head)) else None


def zipped_record_export(path) -> tuple[str, str] | None:
    """``(member, "json" | "sqlite")`` when the zip archive ``path`` holds one file (hidden files and
    ``__MACOSX`` aside) and it is the app's JSON or SQLite export (zipped for mailing, or by a cloud
    download), else None."""
    from .records import SQLITE_MAGIC

    try:
        b = C.Bundle(path)
        files = [m for m in b.members if not m.rsplit("/", 1)[-1].startswith(".")]
        if len(files) != 1:
            return None
        m = files[0]
        with b._zip.open(m) as fh:  # the head only: the member may be hundreds of MB
            data = fh.read(4096)
    except (ClipsError, RuntimeError, NotImplementedError, OSError, EOFError, zipfile.BadZipFile, zlib.error):
        return None  # an encrypted or damaged member: the CSV path reports it
    if data[:16] == SQLITE_MAGIC:
        return m, "sqlite"
    text = C.decode_text(C.whole_characters(data[:4096]), errors="replace")
    return (m, "json") if _looks_like_json_export(text) else None


def _starts_as_json(head: str) -> bool:
    return head.lstrip("\ufeff \t\r\n")[:1] in ("[", "{")


def json_not_export(head: str, whole: bool = False) -> str | None:
    """What to say of a file that starts as JSON (``head``: its first bytes as text, ``whole``: all
    of it) but is not the app's JSON export (no format took it); None when it does not start as JSON."""
    if not _starts_as_json(head):
        return None
    h = head.strip("\ufeff \t\r\n")
    if h.startswith("[") and h[1:].strip() == "]":
        return ("the JSON array is empty (no records): nothing was recorded or exported; record again, or "
                "export again")
    if whole and h.startswith("[") and not h.endswith("]") and (h == "[" or '"sensor"' in h):
        from .records import _CUT_BEFORE_FIRST

        return _CUT_BEFORE_FIRST
    return ("a JSON file, but not Sensor Logger's JSON export (an array of records with \"sensor\" and "
            "\"seconds_elapsed\" keys); export the recording as CSV (a folder or .zip), or pass --format NAME")


def _looks_like_json_export(head: str) -> bool:
    h = head.lstrip("\ufeff \t\r\n")
    return h.startswith("[") and '"sensor"' in h[:4096] and ('"seconds_elapsed"' in h or '"Metadata"' in h)


def load(path, *, gps_max_accuracy_m: float = GPS_MAX_ACCURACY_M, **_opts) -> Recording:
    p = C.check_exists(path)
    sensors, meta = {}, {}
    kind = is_record_export(p, forced=True) if p.is_file() else None
    if p.is_file() and not C.looks_like_zip(p) and kind is None:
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
    zipped = zipped_record_export(p) if kind is None and C.looks_like_zip(p) else None
    if zipped:
        export = _RecordExport(p, sqlite=zipped[1] == "sqlite", member=zipped[0])
        kind = zipped[1]
    else:
        export = _RecordExport(p, sqlite=kind == "sqlite") if kind else _CsvExport(p)
    found = []
    members = export.members
    # the step sensor's file is required (a damaged one is an error); any other damaged file is skipped
    required = "totalacceleration.csv" if "totalacceleration.csv" in members else "accelerometer.csv"
    parsed = {}
    for fname in members:
        sensor, axes = FILES[fname]
        try:
            parsed[fname] = _columns(export.table(fname), sensor, axes)
        except FormatError as e:  # damaged; values that parse but are absurd (units) stay a DataError
            if fname == required:
                raise
            C.skip_damaged(e, members[fname], sensor, export.label(fname))
    # one clock for every file: a time column a spreadsheet rounded puts them all on seconds_elapsed
    rounded = [members[f] for f, t in parsed.items() if _time_rounded(t)]
    offset = None
    if rounded:
        offset = _epoch_s(export)
        warn(f"the time column of {', '.join(rounded)} holds rounded values (saved by a spreadsheet?); every file's "
             "seconds_elapsed clock is used instead, "
             + ("from the recording's start in Metadata.csv" if offset else "from 0 at the recording's start"), p)
        offset = offset or 0.0
    for fname, t in parsed.items():
        sensor, _ = FILES[fname]
        try:
            s = _series(t, sensor, offset)
        except FormatError as e:  # as above: the step sensor's file is required, another damaged one skipped
            if fname == required:
                raise
            C.skip_damaged(e, members[fname], sensor, export.label(fname))
            continue
        if s is not None:
            sensors[sensor] = s
            found.append(members[fname])
    if not sensors:
        raise FormatError(
            "no Sensor Logger sensor CSV found (expected TotalAcceleration.csv, Accelerometer.csv, Gyroscope.csv...)",
            p,
        )
    try:  # device facts only: a damaged Metadata.csv costs them, not the recording
        meta.update(export.metadata())
    except ClipsError as e:
        C.skip_damaged(e, "Metadata.csv", "device facts", e.path if e.path is not None else p)
    if kind:
        meta["export"] = kind
    if not (isinstance(gps_max_accuracy_m, (int, float)) and gps_max_accuracy_m > 0):
        raise ValueError(f"gps_max_accuracy_m must be > 0 metres, got {gps_max_accuracy_m!r}")
    truth = GroundTruth()
    try:
        loc = export.location()
        gps = None
        if loc is not None:
            meta["location_samples"] = str(len(loc))
            gps, _ = _location_truth(loc, float(gps_max_accuracy_m), offset)
    except ClipsError as e:
        C.skip_damaged(e, "Location.csv", "GPS truth", e.path if e.path is not None else p)
        gps = None
    if gps is not None:
        truth = gps
        meta["truth_source"] = "gps"
    meta["files"] = ",".join(sorted(found))
    if not meta.get("platform", "").strip():
        guess = _platform_from_data(sensors, None)
        if guess == "ios":
            warn("no platform in the export (Metadata.csv missing): its acceleration points against the orientation's "
                 "up, as iOS writes it (Core Motion's sign), so it is negated; export Metadata.csv too to be sure", p)
            meta["platform"] = "iOS"
            meta["platform_source"] = "guessed"
    if meta.get("platform", "").strip().lower() == "ios" and meta.get("platform_source") != "guessed" \
            and _platform_from_data(sensors, None) == "android":
        # the app's "Standardise Units & Frames" (v1.29+, off by default) writes iOS data in Android's
        # signs: the acceleration already points along the orientation's up, and is read as it is
        meta["frames"] = "standardised"
    elif meta.get("platform", "").strip().lower() == "ios":
        # Sensor Logger on iOS writes Core Motion's sign convention by default (every acceleration axis
        # negated: gravity reads -z lying flat); Android's (and ours) is the specific force, +z up.
        for name in (ACCELEROMETER, LINEAR_ACCELERATION, GRAVITY):
            if name in sensors:
                sensors[name] = SensorSeries(sensors[name].t_s, -sensors[name].values)
    return Recording(sensors, format=NAME, source=str(p), truth=truth, meta=meta)
