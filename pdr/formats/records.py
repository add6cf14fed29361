"""Tables from record-oriented exports: a JSON array of flat objects, or an SQLite database.

Some logger apps export one file holding every sensor instead of one CSV per sensor.  Sensor
Logger's JSON export is an array of flat objects, every value a string, grouped by a ``sensor`` key
and sorted by time within each group, with a last ``{"sensor": "Metadata", ...}`` object::

    [{"sensor":"Accelerometer","time":"1698501144401773000","seconds_elapsed":"0.2167","z":"-0.10",
      "y":"-0.0009","x":"0.061"}, ..., {"sensor":"Metadata","platform":"ios","appVersion":"1.17",...}]

and its SQLite export holds one table per sensor with the CSV's columns.  The functions here turn
either into the :class:`pdr.formats._common.Table` the CSV loaders read, one per group, so the row
checks, the bad-row policy and the timing clean-up are the CSV path's.

Where a problem is reported: a JSON export is usually one line of tens of megabytes, so a row is
named by its group and its number in the group, ``export.json!Accelerometer:17`` for the 17th
``Accelerometer`` object (as a zip member is ``export.zip!Accelerometer.csv``); an SQLite row the
same way, ``export.sqlite!Accelerometer:17``.

The JSON is read one object at a time (:meth:`json.JSONDecoder.raw_decode`), never as a whole list
of dicts: an hour at 100 Hz holds millions of objects.  Only the groups asked for are kept (their
values as float64; text that is not a number becomes NaN, and the bad-row check shows the object's
own text).  A file that ends inside an object (a download cut short) keeps the objects before it,
with a warning.
"""

from __future__ import annotations

import json
import re
import sqlite3
from array import array
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np
import pandas as pd

from ..errors import FormatError, warn
from ._common import Table

SQLITE_MAGIC = b"SQLite format 3\x00"
_BETWEEN = re.compile(r"[\s,]*")  # what separates two records of the array
_CUT_BEFORE_FIRST = ("the JSON ends before its first record is complete (a download cut short?): it holds no "
                     "record to read; download or export it again")


class _RecordText:
    """``lines`` of a record table: item ``k`` is the group's record ``k + 1`` as a CSV row would
    read (its values but the group key's, joined by commas: what the bad-row check quotes), cut
    from the source text only when asked for."""

    def __init__(self, text: str, spans: np.ndarray, group_key: str):
        self._text = text
        self._spans = spans
        self._key = group_key

    def __len__(self) -> int:
        return len(self._spans)

    def __getitem__(self, k: int) -> str:
        a, b = self._spans[k]
        obj = json.loads(self._text[int(a):int(b)])
        return ",".join("" if v is None else str(v) for key, v in obj.items() if key != self._key)


def _table(columns: dict[str, np.ndarray], lines, label: str) -> Table:
    n = len(next(iter(columns.values()))) if columns else 0
    df = pd.DataFrame({k: np.asarray(v, dtype=np.float64) for k, v in columns.items()})
    return Table(df, np.arange(1, n + 1, dtype=np.int64), label, lines, ",", len(columns))


_CHUNK_ROWS = 20000  # records of a group converted to float64 at a time (bounded memory, C-speed parsing)


def _numbers(values: np.ndarray) -> np.ndarray:
    """An object column (strings, numbers, None, nested values) as float64: NaN where not a number."""
    out = pd.to_numeric(pd.Series(values, dtype=object), errors="coerce")
    return out.to_numpy(dtype=np.float64, na_value=np.nan)


class _Group:
    """One group's records while the JSON is read: rows as tuples in the group's key order (the
    first object's, then any key a later object brings, appended: its column is NaN before), turned
    into float64 columns every :data:`_CHUNK_ROWS` rows.  The records' spans in the text are kept
    in an ``array('q')`` (16 bytes a record; a list of tuples took 120, 260 MB for an hour at 100 Hz)."""

    def __init__(self, name: str, keys: tuple, group_key: str):
        self.name = name
        self.keys = tuple(keys)
        self._known = set(self.keys)
        self.group_key = group_key
        self.cols = [j for j, k in enumerate(self.keys) if k != group_key]
        self.rows: list[tuple] = []
        self.chunks: list[np.ndarray] = []
        self.spans = array("q")

    def add(self, obj: dict, span: tuple[int, int]) -> None:
        if tuple(obj) == self.keys:
            self.rows.append(tuple(obj.values()))
        else:
            new = [k for k in obj if k not in self._known]
            if new:  # a key the group's first records lack: a new column, NaN in the rows before
                self.flush()
                self.keys += tuple(new)
                self._known.update(new)
                self.cols = [j for j, k in enumerate(self.keys) if k != self.group_key]
            self.rows.append(tuple(obj.get(k) for k in self.keys))
        self.spans.extend(span)
        if len(self.rows) >= _CHUNK_ROWS:
            self.flush()

    def flush(self) -> None:
        if self.rows:
            rows = self.rows
            self.chunks.append(np.column_stack([_numbers([r[j] for r in rows]) for j in self.cols]) if self.cols
                               else np.zeros((len(rows), 0)))
            self.rows = []

    def columns(self) -> dict[str, np.ndarray]:
        self.flush()
        width = len(self.cols)
        chunks = [c if c.shape[1] == width else np.hstack([c, np.full((len(c), width - c.shape[1]), np.nan)])
                  for c in self.chunks]
        vals = np.concatenate(chunks) if chunks else np.zeros((0, width))
        return {self.keys[j]: vals[:, k] for k, j in enumerate(self.cols)}

    def span_array(self) -> np.ndarray:
        if not len(self.spans):
            return np.zeros((0, 2), np.int64)
        return np.frombuffer(self.spans, dtype=np.int64).reshape(-1, 2)


def json_record_tables(text: str, label, wanted: Iterable[str], group_key: str = "sensor"
                       ) -> tuple[dict[str, Table], dict[str, dict], dict[str, int]]:
    """The groups ``wanted`` (names matched case-insensitively) of a JSON array of flat objects.

    Parameters
    ----------
    text : str
        The whole file.
    label : path-like
        The file, for messages; a group's rows are labelled ``f"{label}!{group}"``.
    wanted : iterable of str
        Group names (the ``group_key`` values) whose rows become tables; the others are counted.
    group_key : str

    Returns
    -------
    tables : dict
        Lower-case group name -> :class:`Table` (columns in the first object's key order, the group
        key left out; values float64, NaN where an object lacks a key or holds text).
    singles : dict
        Lower-case group name -> the *last* object of each group not wanted, as a dict (e.g. the
        ``Metadata`` object), its values as given.
    counts : dict
        Lower-case group name -> objects, for every group.

    Raises
    ------
    FormatError
        Not a JSON array of objects, or no object with a ``group_key``.
    """
    want = {w.lower() for w in wanted}
    dec = json.JSONDecoder()
    n = len(text)
    i = 0
    while i < n and text[i] in " \t\r\n\ufeff":
        i += 1
    if i >= n or text[i] != "[":
        raise FormatError(f"not a JSON array of records (it starts with {text[i:i + 20]!r}); export again as JSON, "
                          "or give the app's CSV export", label)
    i += 1
    if text[i:].strip() == "]":
        raise FormatError("the JSON array is empty (no records): nothing was recorded or exported; record again, "
                          "or export again", label)
    groups: dict[str, _Group] = {}
    singles: dict[str, dict] = {}
    counts: dict[str, int] = {}
    k = 0
    while True:
        i = _BETWEEN.match(text, i).end()
        if i >= n and not k:
            raise FormatError(_CUT_BEFORE_FIRST, label)
        if i >= n:
            warn(f"the JSON ends after {k} records without its closing ']' (a download cut short?); the records "
                 "before are read", label)
            break
        if text[i] == "]":
            break
        try:
            obj, end = dec.raw_decode(text, i)
        except json.JSONDecodeError as e:
            if not k and not text.rstrip().endswith("]"):
                raise FormatError(_CUT_BEFORE_FIRST, label) from None
            if k and not text.rstrip().endswith("]"):  # the file stops inside this record: cut short
                warn(f"the JSON ends inside record {k + 1} (a download cut short?); the {k} records before it are "
                     "read", label)
                break
            raise FormatError(f"record {k + 1} is not valid JSON ({e.msg} at line {e.lineno}, column {e.colno}); "
                              "export again", label) from None
        k += 1
        if not isinstance(obj, dict):
            raise FormatError(f"record {k} is a JSON {type(obj).__name__}, not an object of named values; "
                              "this is not a record export", label)
        g = obj.get(group_key)
        if isinstance(g, str):
            gl = g.lower()
            counts[gl] = counts.get(gl, 0) + 1
            if gl in want:
                grp = groups.get(gl)
                if grp is None:
                    grp = groups[gl] = _Group(g, tuple(obj), group_key)
                grp.add(obj, (i, end))
            else:
                singles[gl] = obj
        i = end
    if not counts:
        raise FormatError(f"no JSON object with a {group_key!r} key; this is not a Sensor Logger JSON export", label)
    tables = {gl: _table(grp.columns(), _RecordText(text, grp.span_array(), group_key), f"{label}!{grp.name}")
              for gl, grp in groups.items()}
    return tables, singles, counts


def looks_like_sqlite(path) -> bool:
    """A file that starts with SQLite's 16-byte header."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            return fh.read(16) == SQLITE_MAGIC
    except OSError:
        return False


#: Seconds to wait for a database another program holds locked (sqlite3's default, 5 s, was waited
#: at each of the three opens of one load).
SQLITE_BUSY_TIMEOUT_S = 1.0


def _connect(path) -> sqlite3.Connection:
    """``path`` opened read-only.  The name goes in a ``file:`` URI percent-encoded (``Path.as_uri``):
    a ``#`` or ``?`` in a file name (``walk #2.sqlite``) cut the URI there and opened another file."""
    return sqlite3.connect(f"{Path(path).resolve().as_uri()}?mode=ro", uri=True, timeout=SQLITE_BUSY_TIMEOUT_S)


def _sqlite_problem(e: sqlite3.Error, what: str) -> str:
    text = str(e)
    if "locked" in text.lower() or "busy" in text.lower():
        return (f"cannot {what} the SQLite database: it is locked by another program (the app, a database "
                "browser, a sync client?); close it and try again")
    return f"cannot {what} the SQLite database ({text}); export again"


def sqlite_table_names(path, label=None) -> list[str]:
    """The tables of an SQLite database; a damaged or locked one is a :class:`FormatError` (about
    ``label``, default ``path``)."""
    label = path if label is None else label
    try:
        con = _connect(path)
    except sqlite3.Error as e:
        raise FormatError(_sqlite_problem(e, "open"), label) from None
    try:
        rows = con.execute("SELECT name FROM sqlite_master WHERE type = 'table'").fetchall()
    except sqlite3.Error as e:
        raise FormatError(_sqlite_problem(e, "read"), label) from None
    finally:
        con.close()
    return [r[0] for r in rows]


class _RowText:
    """``lines`` of an SQLite table: item ``k`` is row ``k + 1``'s values joined by commas.  Only the
    rows holding a value that is not a number (what the bad-row check quotes) keep their own text;
    the others are written from their numbers (an hour's table would otherwise keep ~1 GB of text)."""

    def __init__(self, raw: pd.DataFrame, cols: dict[str, np.ndarray]):
        self._cols = list(cols.values())
        self._n = len(raw)
        odd = np.zeros(self._n, dtype=bool)
        for c in self._cols:
            odd |= ~np.isfinite(c)
        self._text = {int(k): ",".join("" if v is None else str(v) for v in raw.iloc[int(k)].tolist())
                      for k in np.flatnonzero(odd)}

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, k: int) -> str:
        k = int(k)
        if k in self._text:
            return self._text[k]
        return ",".join(f"{c[k]:.17g}" for c in self._cols)


def sqlite_tables(path, wanted: Iterable[str], label=None) -> tuple[dict[str, Table], dict[str, dict]]:
    """The tables ``wanted`` (case-insensitive) of an SQLite database as :class:`Table`, rows labelled
    ``f"{label}!{table}"`` (``label`` default ``path``: another for a database extracted from a zip);
    and the first row of every other table as a dict (e.g. ``Metadata``)."""
    label = path if label is None else label
    want = {w.lower() for w in wanted}
    names = sqlite_table_names(path, label)
    tables: dict[str, Table] = {}
    singles: dict[str, dict] = {}
    try:
        con = _connect(path)
    except sqlite3.Error as e:
        raise FormatError(_sqlite_problem(e, "open"), label) from None
    try:
        for name in names:
            quoted = '"' + name.replace('"', '""') + '"'
            try:
                if name.lower() in want:
                    raw = pd.read_sql_query(f"SELECT * FROM {quoted}", con)
                    cols = {c: pd.to_numeric(raw[c], errors="coerce").to_numpy(np.float64) for c in raw.columns}
                    tables[name.lower()] = _table(cols, _RowText(raw, cols), f"{label}!{name}")
                    del raw
                else:
                    cur = con.execute(f"SELECT * FROM {quoted} LIMIT 1")
                    row = cur.fetchone()
                    if row is not None:
                        singles[name.lower()] = {d[0]: v for d, v in zip(cur.description, row)}
            except (sqlite3.Error, pd.errors.DatabaseError) as e:
                raise FormatError(_sqlite_problem(e, f"read table {name!r} of"), label) from None
    finally:
        con.close()
    return tables, singles


def as_text_fields(obj: Mapping) -> dict[str, str]:
    """A record's values as stripped strings (a Metadata object or row)."""
    return {str(k).strip(): ("" if v is None else str(v)).strip() for k, v in obj.items()}
