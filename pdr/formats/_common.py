"""Shared machinery of the loaders: opening files/folders/zips, sniffing, vectorised parsing,
row validation and the timing clean-up every real file needs.

Policy (documented once here, used by every loader)
---------------------------------------------------
Bad rows
    A row is *bad* when a field the loader needs is missing (truncated line), not a number,
    NaN/inf, or has an absurd magnitude (see :data:`MAGNITUDE_LIMITS`).  When at most
    :data:`BAD_ROW_FRACTION` (1 %) of a sensor's rows are bad they are skipped with one warning
    naming the count and the first line; otherwise the load fails on the first bad line with a
    :class:`~pdr.errors.FormatError` (truncated / non-numeric) or
    :class:`~pdr.errors.DataError` (NaN/inf, absurd magnitude).
Timing
    Samples are sorted by time (stable); exact duplicate timestamps keep the first sample.  Both
    are reported in one warning per sensor with counts.  Each sensor keeps its own times: nothing
    is resampled here and no rate is assumed.
Gaps
    A sensor interval longer than :func:`gap_threshold_s` (0.5 s, or 2.5 median sample intervals
    for sensors slower than 4 Hz) is a gap: one warning per sensor, and :func:`find_gaps` lists them.
Damaged files of an export
    In the formats of several files (Sensor Logger, phyphox: a folder or zip; Oxford: a folder) a
    sensor file that is damaged (a :class:`~pdr.errors.FormatError`: binary, truncated, wrong
    columns, too many truncated or non-numeric rows, an unreadable zip member) is skipped with one
    warning naming it and the reason (:func:`skip_damaged`) when the recording can do without it;
    the step sensor's file (the accelerometer; the linear acceleration when the export has no
    accelerometer file) is required and stays an error.  Values that parse but are unusable (a
    :class:`~pdr.errors.DataError`: NaN rows, absurd magnitudes from wrong units) stay errors in any
    sensor file; files that carry no sensor (metadata, GPS or foot-switch truth) are skipped for
    either.  Errors of the whole archive (a password, an unknown compression) stay errors.
Encodings
    UTF-8 or UTF-16, with a byte-order mark or without (:mod:`pdr.textfile`); Latin-1 when a file
    is not UTF-8.
"""

from __future__ import annotations

import codecs

import io
import re
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import ClipsError, DataError, FormatError, InputNotFoundError, warn
from ..textfile import decode_text, detect_encoding, looks_binary
from ..recording import (
    ACCELEROMETER,
    GRAVITY,
    GYROSCOPE,
    LINEAR_ACCELERATION,
    MAGNETOMETER,
    PRESSURE,
    ROTATION_VECTOR,
    SensorSeries,
)

G_MPS2 = 9.80665  # standard gravity, m/s² per g

#: Largest fraction of a sensor's rows that may be bad before the load fails.
BAD_ROW_FRACTION = 0.01

#: Sane limits of each sensor (norm over the axes; pressure is (min, max) hPa).
#: accelerometers 50 g = 490.3 m/s² (phone IMUs saturate at 8-16 g), gyroscope 50 rad/s
#: (~2900 °/s; phone gyros saturate at ~35 rad/s), magnetometer 5000 µT (Earth 25-65 µT,
#: phone sensors range to ~4900 µT), pressure 100-1200 hPa (sea level 1013, Everest 337),
#: rotation vector quaternion norm <= 1.05.
MAGNITUDE_LIMITS = {
    ACCELEROMETER: 50 * G_MPS2,
    LINEAR_ACCELERATION: 50 * G_MPS2,
    GRAVITY: 50 * G_MPS2,
    GYROSCOPE: 50.0,
    MAGNETOMETER: 5000.0,
    ROTATION_VECTOR: 1.05,
}
PRESSURE_RANGE_HPA = (100.0, 1200.0)
_UNIT = {
    ACCELEROMETER: "m/s²",
    LINEAR_ACCELERATION: "m/s²",
    GRAVITY: "m/s²",
    GYROSCOPE: "rad/s",
    MAGNETOMETER: "µT",
    ROTATION_VECTOR: "",
    PRESSURE: "hPa",
}

MIN_GAP_S = 0.5


# --------------------------------------------------------------------------- files


def check_exists(path) -> Path:
    p = Path(path)
    if not p.exists():
        raise InputNotFoundError("no such file or folder; check the path", p)
    return p


def check_text(text: str, label) -> None:
    """Raise for an empty or binary file, given its decoded text (:func:`pdr.textfile.decode_text`:
    UTF-16 text, with a byte-order mark or without, is text)."""
    if not text.strip():
        raise FormatError("the file is empty; record again or pick the right file", label)
    if looks_binary(text):
        if text.startswith("\x1f\x8b"):  # gzip's magic bytes (read as Latin-1): a log compressed for mailing
            raise FormatError("this is a gzip-compressed file, not a text sensor log; decompress it first (gunzip FILE, "
                              "or 7-Zip on Windows) and give the file inside", label)
        raise FormatError("this is a binary file, not a text sensor log; export the recording as CSV/text", label)


def decode(data: bytes, label) -> str:
    """The text of a sensor log in UTF-8 or UTF-16 (BOM or none; :mod:`pdr.textfile`), Latin-1 when it
    is not UTF-8, line ends made ``\\n``; empty and binary files raise :class:`FormatError`."""
    text = decode_text(data, label, errors="latin-1")
    check_text(text, label)
    return text.replace("\r\n", "\n").replace("\r", "\n")


def read_bytes(path, n_bytes: int | None = None) -> bytes:
    """Bytes of a file; unreadable files are a :class:`FormatError`, not a traceback."""
    p = check_exists(path)
    if p.is_dir():
        raise FormatError("this is a folder, expected a file", p)
    try:
        with open(p, "rb") as fh:
            return fh.read() if n_bytes is None else fh.read(n_bytes)
    except OSError as e:
        raise FormatError(f"cannot read the file ({e.strerror or e}); check its permissions", p) from None


def read_text(path) -> str:
    return decode(read_bytes(path), path)


def whole_characters(head: bytes) -> bytes:
    """The first bytes of a file without a character the byte limit cut in two (a UTF-16 byte, or
    the start of a multi-byte UTF-8 character: it must not turn the whole head into Latin-1)."""
    if detect_encoding(head)[0] != "utf-8":
        return head[:-1] if len(head) % 2 else head
    dec = codecs.getincrementaldecoder("utf-8")()
    try:
        dec.decode(head, final=False)
    except UnicodeDecodeError:  # not UTF-8 anyway: decode() reads it as Latin-1
        return head
    return head[:len(head) - len(dec.getstate()[0])]


def head_text(path, n_bytes: int = 65536) -> str:
    """First bytes of a file as text (for sniffing); checks empty/binary."""
    data = read_bytes(path, n_bytes)
    if n_bytes is not None and len(data) == n_bytes:
        data = whole_characters(data)
    elif detect_encoding(data)[0] != "utf-8" and len(data) % 2:  # a whole file of odd length
        data = data[:-1]
    return decode(data, path)


def looks_like_zip(path) -> bool:
    """A file that is (or claims to be) a zip archive: valid zip, ``.zip`` name or ``PK`` magic."""
    p = Path(path)
    if not p.is_file():
        return False
    if p.suffix.lower() == ".zip" or zipfile.is_zipfile(p):
        return True
    try:
        with open(p, "rb") as fh:
            return fh.read(4) == b"PK\x03\x04"
    except OSError:  # unreadable: read_bytes reports it with the path
        return False


_SPREADSHEET_ADVICE = ("export the recording as CSV instead (phyphox: export 'CSV (Comma, decimal point)'; a "
                       "spreadsheet program: 'Save as' CSV), or give the app's CSV files")


def spreadsheet_kind(path) -> str | None:
    """``"an Excel workbook (.xlsx)"`` / ``"an OpenDocument spreadsheet (.ods)"`` / ``"an Excel 97-2003
    workbook (.xls)"`` when the file is one (by content: a zip holding ``xl/workbook.xml`` or an
    OpenDocument ``mimetype``; the OLE2 compound-file header), else None.  A logger's Excel export
    (phyphox offers one) is no text log: the loaders read CSV."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            head = fh.read(8)
    except OSError:
        return None
    if head == b"\xd0\xcf\x11\xe0\xa1\xb1\x1a\xe1":
        return "an Excel 97-2003 workbook (.xls)"
    if head[:4] != b"PK\x03\x04" or not zipfile.is_zipfile(p):
        return None
    try:
        with zipfile.ZipFile(p) as z:
            names = set(z.namelist())
            if "xl/workbook.xml" in names:
                return "an Excel workbook (.xlsx)"
            if "mimetype" in names and b"spreadsheet" in z.read("mimetype")[:100]:
                return "an OpenDocument spreadsheet (.ods)"
    except (zipfile.BadZipFile, OSError, RuntimeError, NotImplementedError, EOFError, zlib.error):
        return None
    return None


def check_not_spreadsheet(path) -> None:
    """Raise :class:`FormatError` for a spreadsheet (:func:`spreadsheet_kind`), saying what to export."""
    kind = spreadsheet_kind(path)
    if kind:
        raise FormatError(f"this is {kind}, not a sensor log; {_SPREADSHEET_ADVICE}", path)


def _one_recording(names: list[str], path) -> list[str]:
    """The members of the first recording folder of a zip archive that holds several.

    A zip of an export folder holds one recording; a zip of several exports holds the same file
    names (``TotalAcceleration.csv``...) in several folders.  Mixing sensors from different folders
    would be silently wrong, so the shallowest, first-named folder (and its ``meta/``) is kept,
    with a warning naming the others.
    """

    def parent(n: str) -> str:
        parts = n.split("/")
        parents = parts[:-1]
        if parents and parents[-1].lower() == "meta":
            parents = parents[:-1]
        return "/".join(parents)

    by_folder: dict[str, set[str]] = {}
    for n in names:
        if n.lower().endswith(".csv"):
            by_folder.setdefault(parent(n), set()).add(n.rsplit("/", 1)[-1].lower())
    folders = sorted(by_folder, key=lambda f: (f.count("/") + (f != ""), f))
    if len(folders) < 2:
        return names
    first = folders[0]
    shared = [f for f in folders[1:] if by_folder[f] & by_folder[first]]
    if not shared:
        return names
    keep = [n for n in names if parent(n) == first]
    shown = ", ".join(f or "(top level)" for f in [first] + shared)
    warn(
        f"the zip archive holds {1 + len(shared)} recordings (folders {shown}); reading {first or 'the top level'} "
        "only; unzip it and point at one recording's folder to read another",
        path,
    )
    return keep


class DamagedMemberError(FormatError):
    """One member of a zip archive cannot be read (bad CRC, truncated data): that file is lost, not the archive."""


class ArchiveError(FormatError):
    """The zip archive as a whole cannot be read (a password, a compression method zipfile lacks):
    never skipped as one damaged file."""


def skip_damaged(e: ClipsError, name: str, lost: str, label) -> None:
    """Warn that the optional file ``name`` of an export cannot be used and is skipped (``lost``: what
    the recording goes without, e.g. ``"gyroscope"``); the load goes on.  An :class:`ArchiveError`
    is re-raised: every file of the archive has it.

    See "Damaged files of an export" in the module notes.
    """
    if isinstance(e, ArchiveError):
        raise e
    warn(f"{name} skipped, no {lost}: {e.message}", e.path if e.path is not None else label, e.line, stacklevel=3)


class Bundle:
    """A folder or a zip archive of CSV files, with members found by base name (case-insensitive)."""

    def __init__(self, path):
        self.path = check_exists(path)
        self.is_zip = self.path.is_file()
        if self.is_zip:
            try:
                self._zip = zipfile.ZipFile(self.path)
            except zipfile.BadZipFile:
                raise FormatError("not a valid zip archive (truncated download?); unzip it or export again", self.path)
            except OSError as e:
                msg = f"cannot read the file ({e.strerror or e}); check its permissions"
                raise FormatError(msg, self.path) from None
            names = _one_recording(
                [n for n in self._zip.namelist() if not n.endswith("/") and "__MACOSX" not in n], self.path
            )
        else:
            # an export folder: its own files and meta/ (not the recordings of sub-folders);
            # a folder holding just one sub-folder (an unzipped archive) stands for that sub-folder
            try:
                entries = [q for q in self.path.iterdir() if not q.name.startswith(".")]
                if len(entries) == 1 and entries[0].is_dir() and entries[0].name != "meta":
                    self.path = entries[0]
                names = [q.name for q in self.path.iterdir() if q.is_file()]
                meta = self.path / "meta"
                if meta.is_dir():
                    names += [f"meta/{q.name}" for q in meta.iterdir() if q.is_file()]
            except OSError as e:
                where = Path(e.filename) if e.filename else self.path
                raise FormatError(f"cannot list the folder ({e.strerror or e}); check its permissions", where) from None
        # prefer the shallowest copy of a name
        self.members = sorted(names, key=lambda n: (n.count("/"), n))

    def find(self, name: str, under: str | None = None) -> str | None:
        """Member whose base name is ``name`` (case-insensitive); ``under`` = parent folder name."""
        low = name.lower()
        for m in self.members:
            parts = m.lower().split("/")
            parent = parts[-2] if len(parts) > 1 else None
            if parts[-1] != low:
                continue
            if under is None and parent == "meta":
                continue
            if under is not None and parent != under.lower():
                continue
            return m
        return None

    def csv_members(self) -> list[str]:
        return [m for m in self.members if m.lower().endswith(".csv") and "/meta/" not in "/" + m.lower()]

    def label(self, member: str) -> str:
        return f"{self.path}!{member}" if self.is_zip else str(self.path / member)

    def read_bytes(self, member: str) -> bytes:
        if self.is_zip:
            try:
                return self._zip.read(member)
            except RuntimeError as e:  # zipfile: "File ... is encrypted, password required for extraction"
                if "encrypt" not in str(e).lower() and "password" not in str(e).lower():
                    raise
                raise ArchiveError("the zip archive is password-protected; unzip it with its password and point at "
                                   "the folder, or export again without a password", self.label(member)) from None
            except NotImplementedError as e:  # a compression method zipfile lacks (Deflate64, ...)
                raise ArchiveError(f"the zip archive uses a compression method this reader lacks ({e}); unzip it "
                                   "and point at the folder", self.label(member)) from None
            except (zipfile.BadZipFile, OSError, EOFError, zlib.error) as e:
                raise DamagedMemberError(f"cannot read this member of the zip archive ({e}); export again",
                                         self.label(member)) from None
        return read_bytes(self.path / member)

    def read_text(self, member: str) -> str:
        return decode(self.read_bytes(member), self.label(member))

    def head(self, member: str, n: int = 8192) -> str:
        """The first ``n`` bytes of a member as text (for sniffing; UTF-8 or UTF-16); ``""`` when it is
        empty or cannot be read (the loader reports that, naming the member)."""
        try:
            data = self.read_bytes(member)[:n] if self.is_zip else read_bytes(self.path / member, n)
        except DamagedMemberError:  # (a password or an unknown compression stays an error: the whole archive has it)
            return ""
        text = decode_text(whole_characters(data), errors="replace")
        return text if text.strip() else ""

    def size(self, member: str) -> int:
        if self.is_zip:
            return self._zip.getinfo(member).file_size
        return (self.path / member).stat().st_size


# --------------------------------------------------------------------------- CSV parsing

_NUM_COMMA = re.compile(r"\d,\d")
_FIELD_COMMA = re.compile(r"^[-+]?\d*,\d+(?:[eE][-+]?\d+)?$")  # one number written 1,5 / -0,25E-3
_FIELD_DOT = re.compile(r"^[-+]?\d*\.\d+(?:[eE][-+]?\d+)?$")


def record_frame(text: str, sep: str, width: int) -> pd.DataFrame:
    """Split a log of records (``TYPE<sep>v1<sep>v2...``, rows of varying length) into a string frame
    of ``width`` columns, one row per line, blank lines and quotes kept as they are (row i = line i + 1).

    The C parser does it fast; a line longer than ``width`` falls back to a plain split, cut at ``width``.
    """
    try:
        return pd.read_csv(
            io.StringIO(text),
            sep=sep,
            header=None,
            names=list(range(width)),
            dtype=str,
            na_filter=False,
            quoting=3,  # csv.QUOTE_NONE: SSIDs and names may hold quotes
            skip_blank_lines=False,
            engine="c",
            index_col=False,
            on_bad_lines="error",
        )
    except pd.errors.ParserError:
        rows = [ln.split(sep)[:width] for ln in text.split("\n")]
        if rows and rows[-1] == [""]:
            rows.pop()
        return pd.DataFrame(rows).reindex(columns=range(width)).fillna("")


def sniff_delimiter(header: str, sample_lines: list[str]) -> tuple[str, str]:
    """(delimiter, decimal) from a header line and a few data lines.

    The delimiter is the one of ``, ; TAB |`` that splits the header and the data lines into the
    same, largest number of fields; the decimal mark is ``,`` when the delimiter is not a comma
    and more fields are numbers written ``1,5`` than ``1.5`` (field by field, so the dots of a
    date such as ``14.11.2023 10:00:00,125`` do not count).
    """
    best, best_n = ",", 1
    for d in (",", ";", "\t", "|"):
        n = header.count(d)
        if n == 0:
            continue
        counts = [ln.count(d) for ln in sample_lines if ln.strip()]
        ok = sum(1 for c in counts if abs(c - n) <= 1)
        score = n + 1 if (not counts or ok >= 0.6 * len(counts)) else 0
        if score > best_n:
            best, best_n = d, score
    decimal = "."
    if best != ",":
        data = "\n".join(sample_lines)
        if _NUM_COMMA.search(data):
            fields = [f.strip().strip('"') for ln in sample_lines for f in ln.split(best)]
            n_comma = sum(1 for f in fields if _FIELD_COMMA.match(f))
            n_dot = sum(1 for f in fields if _FIELD_DOT.match(f))
            if n_comma > n_dot:  # fields, not the whole line: a date 14.11.2023 is not a decimal point
                decimal = ","
    return best, decimal


def split_header(header: str, sep: str) -> list[str]:
    import csv

    fields = next(csv.reader([header], delimiter=sep))
    return [f.strip().strip('"').strip() for f in fields]


@dataclass
class Table:
    """Rows of a delimited text file: ``df`` (columns by header name), 1-based ``line_no`` per row."""

    df: pd.DataFrame
    line_no: np.ndarray
    label: str
    lines: list[str]  # all lines of the file (for error diagnosis)
    sep: str
    n_header_fields: int

    def __len__(self) -> int:
        return len(self.df)

    def column(self, name: str) -> str | None:
        return name if name in self.df.columns else None

    def numeric(self, name: str) -> np.ndarray:
        s = self.df[name]
        if s.dtype.kind in "fiu":
            return s.to_numpy(dtype=np.float64)
        return pd.to_numeric(s, errors="coerce").to_numpy(dtype=np.float64)


def parse_table(
    text: str,
    label,
    header_index: int | None,
    names: list[str] | None = None,
    sep: str | None = None,
    decimal: str | None = None,
    comment_prefixes: tuple[str, ...] = (),
) -> Table:
    """Parse delimited numeric text with pandas (vectorised); keeps 1-based line numbers.

    ``header_index`` is the 0-based index of the header line (``None``: no header, ``names``
    given).  Blank lines and lines starting with ``comment_prefixes`` are skipped; a line equal
    to the header (a second record appended to the file) is skipped too.
    """
    lines = text.split("\n")
    start = 0 if header_index is None else header_index + 1
    header = None if header_index is None else lines[header_index]
    rest = lines[start:]
    while rest and not rest[-1].strip():
        rest = rest[:-1]
    joined = "\n" + "\n".join(rest) + "\n"
    clean_fast = (
        not re.search(r"\n[ \t]*\n", joined)
        and not (comment_prefixes and re.search(r"\n[ \t]*[" + re.escape("".join(comment_prefixes)) + "]", joined))
        and not (header is not None and ("\n" + header + "\n") in joined)
    )
    if clean_fast:  # vectorised path: every remaining line is a data row
        body_idx = np.arange(start, start + len(rest), dtype=np.int64)
    else:
        body_idx = []
        for i in range(start, len(lines)):
            ln = lines[i]
            s = ln.strip()
            if not s or (comment_prefixes and s.startswith(comment_prefixes)) or (header is not None and ln == header):
                continue
            body_idx.append(i)
    sample = [lines[i] for i in body_idx[:50]]
    if sep is None or decimal is None:
        s_sep, s_dec = sniff_delimiter(header if header is not None else (sample[0] if sample else ""), sample)
        sep = sep or s_sep
        decimal = decimal or s_dec
    if header is not None:
        names = split_header(header, sep)
    assert names is not None
    # de-duplicate / fill blank header names (trailing comma -> "")
    clean, seen = [], {}
    for k, n in enumerate(names):
        n = n or f"_unnamed{k}"
        if n in seen:
            seen[n] += 1
            n = f"{n}.{seen[n]}"
        else:
            seen[n] = 0
        clean.append(n)
    n_fields = len(clean)
    width = n_fields + 2  # room for a trailing separator or two
    all_names = clean + [f"_extra{k}" for k in range(width - n_fields)]
    body = joined[1:] if clean_fast else "\n".join(lines[i] for i in body_idx)
    if not body.strip():
        df = pd.DataFrame({n: pd.Series(dtype=np.float64) for n in clean})
    else:
        try:
            df = _read_body(body, sep, decimal, all_names)
        except (pd.errors.ParserError, ValueError) as e:  # a delimiter pandas cannot use (multi-byte)
            raise FormatError(f"cannot parse the table ({e}); check the delimiter", label)
        long = None
        if len(df) != len(body_idx) or df.attrs.get("extra_fields"):  # rows with more fields than `width`
            long = [int(i) + 1 for i in body_idx if lines[i].count(sep) + 1 > width]  # (1-based lines)
            what = (f"more fields than the header ({lines[long[0] - 1].count(sep) + 1} against {n_fields})"
                    if long else "more fields than the header")
        if len(df) != len(body_idx):  # pandas dropped them
            if long and len(long) <= BAD_ROW_FRACTION * len(body_idx):  # a few: bad rows like any other (module notes)
                keep = set(long)
                body_idx = np.asarray([i for i in body_idx if int(i) + 1 not in keep], dtype=np.int64)
                df = _read_body("\n".join(lines[i] for i in body_idx), sep, decimal, all_names)
                if len(df) == len(body_idx):
                    warn(f"skipped {len(long)} line(s) with {what}; check the delimiter", label, long[0])
                    return Table(df, body_idx.reshape(-1) + 1, str(label), lines, sep, n_fields)
            raise FormatError(f"a line has {what}; check the delimiter, or delete the line", label,
                              long[0] if long else None)
        if long is not None:  # pandas kept them, cut to `width` fields (and said so in its own words)
            warn(f"{len(long) or 'some'} line(s) with {what}: the extra fields are ignored; check the delimiter", label,
                 long[0] if long else None)
    return Table(df, np.asarray(body_idx, dtype=np.int64).reshape(-1) + 1, str(label), lines, sep, n_fields)


def _read_body(body: str, sep: str, decimal: str, names: list[str]) -> pd.DataFrame:
    """The rows of ``body`` (data lines only) as a frame of ``names`` (pandas' fast C parser).  Lines with more
    fields than ``names`` are dropped; pandas' own warning when it cuts them instead becomes
    ``df.attrs["extra_fields"]`` (the caller warns, naming the file and line)."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", pd.errors.ParserWarning)
        df = pd.read_csv(io.StringIO(body), sep=sep, decimal=decimal, header=None, names=names, index_col=False,
                         skip_blank_lines=False, engine="c", low_memory=False, on_bad_lines="skip", quotechar='"')
    for w in caught:
        if not issubclass(w.category, pd.errors.ParserWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    df.attrs["extra_fields"] = any(issubclass(w.category, pd.errors.ParserWarning) for w in caught)
    return df


def find_column(names, *candidates: str, contains: tuple[str, ...] = ()) -> str | None:
    """First header name equal (case-insensitive, spaces trimmed) to a candidate, else one that
    contains all words in ``contains``."""
    low = {str(n).strip().lower(): n for n in names}
    for c in candidates:
        if c.lower() in low:
            return low[c.lower()]
    if contains:
        for n in names:
            s = str(n).lower()
            if all(w in s for w in contains):
                return n
    return None


def require_columns(table: Table, wanted: dict[str, str | None], what: str) -> None:
    missing = [k for k, v in wanted.items() if v is None]
    if missing:
        raise FormatError(
            f"missing {what} column(s) {', '.join(missing)}; the header has "
            f"{', '.join(map(str, table.df.columns[: table.n_header_fields]))}",
            table.label,
            _header_line(table),
        )


def _header_line(table: Table) -> int | None:
    if len(table.line_no):
        return int(table.line_no[0]) - 1 or None
    return None


# --------------------------------------------------------------------------- row checks


def _diagnose(line: str, sep: str, n_needed: int, names: list[str], values_row: np.ndarray | None) -> tuple[str, type]:
    fields = line.rstrip(sep).split(sep) if sep else line.split()
    if len(fields) < n_needed:
        return (
            f"truncated line: {len(fields)} field(s), expected {n_needed}; delete the line or export again",
            FormatError,
        )
    low = line.lower()
    if re.search(r"(^|[^a-z])(nan|inf|infinity)([^a-z]|$)", low):
        return ("NaN or infinite value; the sensor gave no reading there, delete the line or export again", DataError)
    return (f"value that is not a number in '{line.strip()[:60]}'; fix or delete the line", FormatError)


def select_good_rows(
    t: np.ndarray,
    values: np.ndarray,
    line_no: np.ndarray,
    label,
    sensor: str,
    lines: list[str] | None = None,
    sep: str = ",",
    n_fields_needed: int | None = None,
    extra_bad: np.ndarray | None = None,
) -> np.ndarray:
    """Boolean mask of usable rows; warns for a few bad rows, raises for many (module policy)."""
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    n = len(t)
    nonfinite = ~np.isfinite(t) | ~np.all(np.isfinite(values), axis=1)
    if extra_bad is not None:
        nonfinite |= extra_bad
    with np.errstate(invalid="ignore", over="ignore"):  # a magnitude beyond 1e154 squares to inf: absurd either way
        absurd = np.zeros(n, dtype=bool)
        if sensor == PRESSURE:
            p = values[:, 0]
            absurd = (p < PRESSURE_RANGE_HPA[0]) | (p > PRESSURE_RANGE_HPA[1])
        elif sensor in MAGNITUDE_LIMITS:
            absurd = np.sqrt(np.sum(values**2, axis=1)) > MAGNITUDE_LIMITS[sensor]
        absurd &= ~nonfinite
    bad = nonfinite | absurd
    n_bad = int(bad.sum())
    if n_bad == 0:
        return ~bad
    first = int(np.flatnonzero(bad)[0])
    first_line = int(line_no[first]) if len(line_no) else None
    if absurd[first]:
        mag = float(np.hypot.reduce(values[first])) if sensor != PRESSURE else float(values[first, 0])  # no overflow
        if sensor == PRESSURE:
            msg = (
                f"absurd pressure {mag:.6g} hPa (sane range {PRESSURE_RANGE_HPA[0]:g}-{PRESSURE_RANGE_HPA[1]:g} hPa); "
                "check the units (Pa vs hPa)"
            )
        else:
            msg = (
                f"absurd {sensor} magnitude {mag:.6g} {_UNIT.get(sensor, '')} (limit {MAGNITUDE_LIMITS[sensor]:.6g}); "
                "check the units (--units) or the column mapping (--columns)"
            )
        err = DataError
    else:
        line = lines[first_line - 1] if (lines is not None and first_line and first_line <= len(lines)) else ""
        msg, err = _diagnose(line, sep, n_fields_needed or 0, [], None)
    if n_bad <= BAD_ROW_FRACTION * n:
        warn(f"skipped {n_bad} bad {sensor} row(s) of {n} (first: {msg.split(';')[0]})", label, first_line)
        return ~bad
    if n_bad > 1:
        msg += f" ({n_bad} of {n} {sensor} rows are bad)"
    raise err(msg, label, first_line)


def make_series(sensor: str, t_s: np.ndarray, values: np.ndarray, label) -> SensorSeries | None:
    """Sort by time, drop duplicate timestamps (warn with counts), warn about gaps."""
    t_s = np.asarray(t_s, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    if len(t_s) == 0:
        return None
    records = clock_restarts(t_s)
    if len(records) > 1:
        k = int(np.argmax([t_s[b - 1] - t_s[a] for a, b in records]))
        a, b = records[k]
        warn(
            f"{sensor}: the clock restarts {len(records) - 1} time(s): the file holds {len(records)} recordings; "
            f"reading recording {k + 1} of {len(records)} (the longest, {t_s[b - 1] - t_s[a]:.1f} s); "
            "split the file to read the others",
            label,
        )
        t_s, values = t_s[a:b], values[a:b]
    d = np.diff(t_s)
    n_back = int(np.count_nonzero(d < 0))
    jump_s = float(-d.min()) if n_back else 0.0
    if n_back:
        order = np.argsort(t_s, kind="stable")
        t_s, values = t_s[order], values[order]
    dup = np.concatenate([[False], np.diff(t_s) == 0])
    n_dup = int(dup.sum())
    if n_dup:
        t_s, values = t_s[~dup], values[~dup]
    if n_back or n_dup:
        parts = []
        if n_back:
            parts.append(f"{n_back} out-of-order timestamp(s) (sorted)")
        if n_dup:
            parts.append(f"{n_dup} duplicate timestamp(s) (kept the first sample of each)")
        hint = (
            f"; the clock jumps back {jump_s:.1f} s: does the file hold several recordings?" if jump_s > 1.0 else ""
        )
        warn(f"{sensor}: " + " and ".join(parts) + hint, label)
    series = SensorSeries(t_s, values)
    gaps = find_gaps(series)
    if gaps:
        longest = max(gaps, key=lambda g: g[1] - g[0])
        warn(
            f"{sensor}: {len(gaps)} gap(s) longer than {gap_threshold_s(series):.2g} s, longest "
            f"{longest[1] - longest[0]:.2f} s at t={longest[0]:.3f} s",
            label,
        )
    return series


RESTART_JUMP_S = 1.0
RESTART_MIN_ROWS = 10


def clock_restarts(t_s: np.ndarray) -> list[tuple[int, int]]:
    """Row spans ``[(a, b), ...]`` of the recordings a file holds, split where the clock restarts.

    A restart is a step back of more than ``RESTART_JUMP_S`` (1 s) whose next ``RESTART_MIN_ROWS``
    (10) rows all stay more than 1 s below the time before the step, landing no later than 1 s after
    the current recording's first time (a relative clock starting again: a second recording
    appended to the file), at least 10 rows after the previous restart.  A block of rows that is
    merely out of order lands inside the recording's span and is sorted instead.  A bad timestamp or two, after
    which the clock returns, is not a recording and stays in its record (the sort / duplicate
    clean-up deals with it).  One span ``[(0, n)]`` when none.
    """
    t = np.asarray(t_s, dtype=float)
    n = len(t)
    back = np.flatnonzero(np.diff(t) < -RESTART_JUMP_S) + 1
    cuts = []
    for c in back:
        after = t[c : c + RESTART_MIN_ROWS]
        start = t[cuts[-1] if cuts else 0]
        stays = (len(after) == RESTART_MIN_ROWS and bool(np.all(after < t[c - 1] - RESTART_JUMP_S))
                 and t[c] <= start + RESTART_JUMP_S)
        if stays and c - (cuts[-1] if cuts else 0) >= RESTART_MIN_ROWS:
            cuts.append(int(c))
    bounds = [0, *cuts, n]
    return [(bounds[i], bounds[i + 1]) for i in range(len(bounds) - 1)]


#: No sensor logging for longer than this (s) splits a recording into parts (see :func:`session_spans`).
SESSION_GAP_S = 3600.0


def session_spans(times, gap_s: float = SESSION_GAP_S) -> list[tuple[float, float]]:
    """Time spans ``[(start_s, end_s), ...]`` of a recording's parts: the union of every sensor's
    sample times ``times`` (a list of arrays) split wherever no sensor logs for more than ``gap_s``.

    One span when there is no such gap.  A phone logs continuously, so an hour without any sample
    is either a timestamp far off (a glitch: a part of a sample or two) or two recordings in one
    file (relative and unix clocks mixed, an export appended days later); dead reckoning across it
    is meaningless, and a step detector's uniform grid over a span of years would not fit in memory.
    """
    arrays = [np.asarray(t, dtype=np.float64).reshape(-1) for t in times]
    t = np.sort(np.concatenate(arrays)) if arrays else np.zeros(0)
    if len(t) == 0:
        return []
    cut = np.flatnonzero(np.diff(t) > gap_s)
    starts = np.concatenate([[t[0]], t[cut + 1]])
    ends = np.concatenate([t[cut], [t[-1]]])
    return [(float(a), float(b)) for a, b in zip(starts, ends)]


def duration_text(seconds: float) -> str:
    """``"3.2 days"``, ``"5.0 h"``, ``"40 s"``: a long duration people can read."""
    if seconds >= 2 * 86400:
        return f"{seconds / 86400:.1f} days"
    if seconds >= 3600:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds:.0f} s"


def gap_threshold_s(series: SensorSeries) -> float:
    """0.5 s, or 2.5 median sample intervals for a sensor slower than 4 Hz (barometer, 2 Hz logs)."""
    if len(series) < 3:
        return MIN_GAP_S
    med = float(np.median(np.diff(series.t_s)))
    return max(MIN_GAP_S, 2.5 * med) if med > 0.25 else MIN_GAP_S


def find_gaps(series: SensorSeries) -> list[tuple[float, float]]:
    """Sample intervals of ``series`` longer than :func:`gap_threshold_s`."""
    return series.gaps(gap_threshold_s(series))


def implicit_w(xyz: np.ndarray) -> np.ndarray:
    """Quaternion (qx, qy, qz, qw) from an Android rotation vector's x, y, z (w = sqrt(1-|xyz|²))."""
    s = np.sum(xyz**2, axis=1)
    w = np.sqrt(np.clip(1.0 - s, 0.0, None))
    return np.column_stack([xyz, w])


def normalise_quat(q: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(q, axis=1, keepdims=True)
    n[n == 0] = 1.0
    return q / n


def sensor_from_table(
    table: Table,
    sensor: str,
    t_s: np.ndarray,
    cols: list[str],
    scale: float = 1.0,
    row_mask: np.ndarray | None = None,
) -> SensorSeries | None:
    """Columns ``cols`` of ``table`` -> a cleaned series (bad-row policy + timing clean-up)."""
    vals = np.column_stack([table.numeric(c) for c in cols]) * scale
    t = np.asarray(t_s, dtype=np.float64)
    ln = table.line_no
    if row_mask is not None:
        t, vals, ln = t[row_mask], vals[row_mask], ln[row_mask]
    if len(t) == 0:
        return None
    needed = max(table.df.columns.get_loc(c) for c in cols) + 1
    good = select_good_rows(t, vals, ln, table.label, sensor, table.lines, table.sep, needed)
    t, vals = t[good], vals[good]
    if sensor == ROTATION_VECTOR:
        vals = normalise_quat(vals)
    return make_series(sensor, t, vals, table.label)


def unsampled_rows(table: Table, cols: list[str]) -> np.ndarray:
    """Rows (n,) where every cell of ``cols`` is empty although the line reaches them.

    A CSV holding several sensors at different rates (one row per event of any sensor) leaves the
    other sensors' cells empty: those rows are no sample of that sensor, not bad rows.  A line cut
    short before the columns (a truncated line) or a cell holding ``NaN`` text is not empty here,
    so the bad-row policy still reports it.  Only rows where every value of ``cols`` parsed as NaN
    are looked at (the raw line split at the delimiter).
    """
    vals = np.column_stack([table.numeric(c) for c in cols]) if cols else np.zeros((len(table), 0))
    out = np.zeros(len(table), dtype=bool)
    idx = [table.df.columns.get_loc(c) for c in cols]
    for r in np.flatnonzero(np.all(np.isnan(vals), axis=1)):
        ln = int(table.line_no[r])
        if not 0 < ln <= len(table.lines):
            continue
        fields = table.lines[ln - 1].split(table.sep)
        out[r] = len(fields) > max(idx) and all(not fields[k].strip().strip('"').strip() for k in idx)
    return out


def first_bad_time_line(table: Table, t: np.ndarray) -> None:
    """Raise if the time column is unusable as a whole (no finite value)."""
    if len(t) and not np.isfinite(t).any():
        line = int(table.line_no[0]) if len(table.line_no) else None
        first = ""
        if line is not None and 0 < line <= len(table.lines):
            first = f" (first row: {table.lines[line - 1].strip()[:60]!r})"
        raise FormatError(
            f"the time column holds no numbers{first}; the timestamps must be numbers (s, ms, us, ns) or "
            "date-times like 2024-01-01 10:00:00.125; check the header and the delimiter",
            table.label,
            line,
        )
