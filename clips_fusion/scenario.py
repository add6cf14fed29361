"""Scenario folders: what ``clips locate`` reads, validated before any work.

A scenario folder holds a ``scenario.toml`` and the files it names (paths relative to the folder)::

    name = "rehearsal-3"
    floorplan = "floorplan/geojson_map.json"  # ILC GeoJSON (floor_info.json beside it), text grid or PNG
    cell_m = 2.0
    tx_power_dbm = 20.0                       # path loss m(i, j) = tx_power_dbm - rssi_dbm
    alpha_db = 10.0                           # slack of the RSS matching (Algorithm 1)
    beacons = "beacons.csv"                   # t_s, receiver, sender, rssi_dbm
    truth = "truth.csv"                       # optional: t_s, member, x_m, y_m
    round_s = 1.0                             # optional (default 1): beacons grouped in rounds this long
    sensitivity_dbm = -95.0                   # optional (default -95): weaker beacons are not heard
    rssmap = "map.npz"                        # optional: a precomputed RSS map (else the model map)
    pixel_m = 0.05                            # optional, image floor plans: metres per pixel (or
                                              # width_m = 60.0, the image's width in metres)

    [[members]]
    name = "m1"
    recording = "members/m1.txt"              # any format pdr.formats reads
    offset_s = 0.0                            # optional: t_scenario = t_recording + offset_s
    profile = "profiles/m1.json"              # optional stride profile
    height_m = 1.75                           # optional, for the static stride when there is no profile
    sex = "m"                                 # optional, idem
    format = "csv"                            # optional: the logger app's format (else detected)
    columns = "time=ts,x=ax,y=ay,z=az"        # optional, a generic CSV: its columns and units, as
    units = "time=ms,accelerometer=g"         # clips pdr --columns / --units (or inline tables:
                                              # columns = {time = "ts", gyroscope = {x = "gx", ...}})
    start_xy_m = [12.0, 3.5]                  # optional: a known entry point (x east, y north, m) where
                                              # the recording starts; locate places the member there
    tx_offset_db = 3.0                        # optional: this phone transmits 3 dB above tx_power_dbm
    rx_offset_db = -4.0                       # optional: its receiver reads RSSI 4 dB low (both: a
                                              # calibration of the phone model, default 0)
    sensitivity_dbm = -90.0                   # optional: this phone reports no beacon below -90 dBm
                                              # (default: the scenario's sensitivity_dbm)

    [[members]]                               # a member with consecutive recordings (one mission
    name = "m2"                               # logged in several files): a list of recordings and
    recording = ["members/m2a.txt", "members/m2b.txt"]   # one offset_s per file (or one for all)
    offset_s = [0.0, 75.0]                    # the files must follow each other on the scenario clock

A member's consecutive recordings are dead-reckoned one by one and their displacement events
concatenated on the scenario clock; between two files the member stands still (no event), and the
part of a cell walked after a file's last event is one short event at that file's end
(:func:`clips_fusion.locate.remainder_event`), so the next file goes on from where it ended.

Everything is on one scenario clock (seconds).  ``beacons.csv`` logs the peer-to-peer Wi-Fi beacons
each member heard: beacons weaker than the receiver's sensitivity (about -95 dBm) are absent, and a
member may hear nobody for a while.  Ground truth is optional.

:func:`load_scenario` reads and checks everything and raises one :class:`pdr.errors.ScenarioError`
listing *every* problem found (``problems``), each formatted ``file[:line]: what is wrong, what to
do``, the problems of ``scenario.toml`` together with those of the files it names.  Recoverable
oddities (unknown keys, a truncated last CSV line, truth points just off the accessible cells,
members naming the same recording) are :func:`pdr.errors.warn` warnings; a key that looks like a
known one misspelt (``alpha_dB``) is a problem, since its value would be ignored.  The pure checks
(:func:`check_beacon_members`, :func:`check_clock_overlap`, :func:`check_truth_accessible`) work on
arrays and return problem strings, so they are tested without files.
"""

from __future__ import annotations

import contextlib
import csv
import difflib
import io
import math
import os
import re
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Callable, Mapping, Sequence

import numpy as np

from pdr.errors import ClipsError, ClipsWarning, ScenarioError, warn
from pdr.textfile import decode_text, looks_binary, read_text_file

from .radio import link_max_pathloss_db, pathloss_of_beacons_db

SCENARIO_FILE = "scenario.toml"
MAX_MEMBER_NAME = 64  # characters: a member's name is in file names (candidates_NAME.png) and legends
TOP_KEYS = ("name", "floorplan", "cell_m", "tx_power_dbm", "alpha_db", "beacons", "truth", "members", "round_s", "rssmap",
            "description", "sensitivity_dbm", "pixel_m", "width_m")
MEMBER_KEYS = ("name", "recording", "offset_s", "profile", "height_m", "sex", "format", "start_xy_m", "columns", "units",
               "tx_offset_db", "rx_offset_db", "sensitivity_dbm")
MAX_RADIO_OFFSET_DB = 30.0  # |tx_offset_db|, |rx_offset_db|: phone models differ by up to ~10-15 dB
BEACON_COLUMNS = ("t_s", "receiver", "sender", "rssi_dbm")
TRUTH_COLUMNS = ("t_s", "member", "x_m", "y_m")
RSSI_RANGE_DBM = (-150.0, 30.0)  # what a Wi-Fi receiver can plausibly report
MAX_ROW_PROBLEMS = 10  # per CSV file; the rest are counted
UNRECORDED_WARN_S = 10.0  # a member's consecutive recordings this far apart get a warning (stood still?)


# ----------------------------------------------------------------------------- data types


@dataclass(frozen=True)
class MemberSpec:
    """One team member as ``scenario.toml`` names it (paths resolved against the folder)."""

    name: str
    recording: Path
    offset_s: float = 0.0
    profile: Path | None = None
    height_m: float | None = None
    sex: str | None = None
    format: str | None = None
    parts: tuple[tuple[Path, float], ...] = ()  # (recording, offset_s) of each file when there are several
    start_xy_m: tuple[float, float] | None = None  # known entry point (x east, y north), m; None = unknown
    # the generic CSV's overrides (pdr.formats.generic_csv: clips pdr --columns / --units), or None
    columns: Mapping | None = field(default=None, hash=False)
    units: Mapping | None = field(default=None, hash=False)
    # the keys on how to read the recording (format, columns, units) whose value was refused; the
    # recording is then not read (a problem says why already)
    refused_keys: tuple[str, ...] = ()
    tx_offset_db: float = 0.0  # the phone transmits this many dB above the scenario's tx_power_dbm
    rx_offset_db: float = 0.0  # its receiver reports RSSI this many dB above what it received
    sensitivity_dbm: float | None = None  # the weakest RSSI its receiver reports (None: the scenario's)

    @property
    def segments(self) -> tuple[tuple[Path, float], ...]:
        """``(recording, offset_s)`` of each of the member's consecutive recordings, in order
        (one pair for the usual single recording)."""
        return self.parts if self.parts else ((self.recording, self.offset_s),)


@dataclass(frozen=True)
class ScenarioSpec:
    """The parsed ``scenario.toml`` (nothing else read yet)."""

    root: Path
    toml_path: Path
    name: str
    floorplan: Path
    cell_m: float
    tx_power_dbm: float
    alpha_db: float
    beacons: Path
    members: tuple[MemberSpec, ...]
    truth: Path | None = None
    round_s: float = 1.0
    rssmap: Path | None = None
    description: str = ""
    sensitivity_dbm: float = -95.0
    pixel_m: float | None = None  # image floor plans: metres per pixel
    width_m: float | None = None  # image floor plans: the image's width in metres

    @property
    def floorplan_options(self) -> dict:
        """Scale options of an image floor plan for :func:`clips_fusion.floorplan.load_floorplan` ({} if none)."""
        return {k: v for k, v in (("pixel_m", self.pixel_m), ("width_m", self.width_m)) if v is not None}

    def receiver_sensitivity_dbm(self, member: str) -> float:
        """The weakest RSSI ``member``'s receiver reports: its [[members]] ``sensitivity_dbm``, else the scenario's."""
        for m in self.members:
            if m.name == member and m.sensitivity_dbm is not None:
                return float(m.sensitivity_dbm)
        return float(self.sensitivity_dbm)

    @property
    def member_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.members)


@dataclass(frozen=True)
class BeaconLog:
    """Peer-to-peer beacons: row k is ``receiver[k]`` hearing ``sender[k]`` at ``rssi_dbm[k]`` at ``t_s[k]``.

    Rows are sorted by time.  ``receiver`` and ``sender`` are arrays of member names (``object``).
    """

    t_s: np.ndarray
    receiver: np.ndarray
    sender: np.ndarray
    rssi_dbm: np.ndarray

    def __post_init__(self):
        t = np.asarray(self.t_s, dtype=float).reshape(-1)
        order = np.argsort(t, kind="stable")
        for name, arr in (("t_s", t), ("receiver", self.receiver), ("sender", self.sender), ("rssi_dbm", self.rssi_dbm)):
            a = np.asarray(arr, dtype=float if name in ("t_s", "rssi_dbm") else object).reshape(-1)
            if a.shape[0] != t.shape[0]:
                raise ValueError(f"BeaconLog: {name} has {a.shape[0]} rows, t_s has {t.shape[0]}")
            a = a[order]
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def span_s(self) -> tuple[float, float] | None:
        return (float(self.t_s[0]), float(self.t_s[-1])) if len(self) else None

    @property
    def names(self) -> tuple[str, ...]:
        """Every member name that appears as a receiver or a sender, sorted."""
        return tuple(sorted(set(self.receiver.tolist()) | set(self.sender.tolist())))


@dataclass(frozen=True)
class BeaconRound:
    """One beacon round: ``pathloss_db[receiver][sender]`` = m(sender, receiver), dB, at ``t_s``."""

    t_s: float
    pathloss_db: Mapping[str, Mapping[str, float]]

    @property
    def n_links(self) -> int:
        return sum(len(v) for v in self.pathloss_db.values())


@dataclass(frozen=True)
class TruthLog:
    """Ground-truth positions: ``member[k]`` was at ``xy_m[k]`` (x east, y north) at ``t_s[k]``."""

    t_s: np.ndarray
    member: np.ndarray
    xy_m: np.ndarray
    line: np.ndarray | None = None  # each row's line in truth.csv (None: not from a file)

    def __post_init__(self):
        t = np.asarray(self.t_s, dtype=float).reshape(-1)
        xy = np.asarray(self.xy_m, dtype=float).reshape(-1, 2)
        mem = np.asarray(self.member, dtype=object).reshape(-1)
        if not (xy.shape[0] == mem.shape[0] == t.shape[0]):
            raise ValueError("TruthLog: t_s, member and xy_m must have the same number of rows")
        order = np.lexsort((t, mem.astype(str)))
        line = None if self.line is None or len(self.line) != len(t) else np.asarray(self.line, np.int64)[order]
        object.__setattr__(self, "line", line)
        for name, a in (("t_s", t[order]), ("member", mem[order]), ("xy_m", xy[order])):
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(sorted(set(self.member.tolist())))

    def track(self, member: str) -> tuple[np.ndarray, np.ndarray]:
        """(t_s (n,), xy_m (n, 2)) of one member, in time order (empty arrays when absent)."""
        sel = self.member == member
        return self.t_s[sel], self.xy_m[sel]

    def gaps(self, member: str) -> np.ndarray:
        """``(k, 2)`` the member's truth gaps: consecutive points more than :func:`truth_gap_s` apart
        (a straight line across one may cross walls: it is not truth)."""
        tt, _ = self.track(member)
        if tt.shape[0] < 3:
            return np.zeros((0, 2))
        d = np.diff(tt)
        k = np.flatnonzero(d > truth_gap_s(d))
        return np.column_stack([tt[k], tt[k + 1]])

    def at(self, member: str, t_s) -> np.ndarray:
        """Truth of ``member`` linearly interpolated at times ``t_s`` -> (..., 2); NaN outside its span
        and inside its :meth:`gaps`."""
        t = np.asarray(t_s, dtype=float)
        tt, xy = self.track(member)
        out = np.full(t.shape + (2,), np.nan)
        if tt.shape[0] == 0:
            return out
        inside = (t >= tt[0]) & (t <= tt[-1])
        for a, b in self.gaps(member):
            inside &= ~((t > a) & (t < b))
        for k in range(2):
            out[..., k] = np.where(inside, np.interp(t, tt, xy[:, k]), np.nan)
        return out


def truth_gap_s(intervals_s: np.ndarray) -> float:
    """The longest interval between a member's truth points that is still interpolated: 10 × their
    median interval, at least 5 s (waypoint truth, as ILC's, has points a median 5 s apart along
    straight legs, so up to 50 s; a track logged at 2 Hz with a hole of 25 s does not say where the
    walker went, and the straight line across it crossed a courtyard)."""
    d = np.asarray(intervals_s, float)
    return max(5.0, 10.0 * float(np.median(d))) if d.size else 5.0


@dataclass(frozen=True, eq=False)
class Scenario:
    """A scenario with every file loaded and checked (see :func:`load_scenario`)."""

    spec: ScenarioSpec
    floorplan: object  # clips_fusion.floorplan.FloorPlan
    recordings: Mapping[str, object]  # member -> pdr.recording.Recording
    profiles: Mapping[str, object | None]  # member -> pdr.stride.StrideProfile or None
    beacons: BeaconLog
    truth: TruthLog | None = None
    part_recordings: Mapping[str, tuple] | None = None  # member -> every Recording, when it has several

    @property
    def members(self) -> tuple[MemberSpec, ...]:
        return self.spec.members

    def member_recordings(self, name: str) -> tuple:
        """``(Recording, offset_s)`` of each of the member's consecutive recordings, in order."""
        m = next(m for m in self.spec.members if m.name == name)
        recs = (self.part_recordings or {}).get(name) or (self.recordings[name],)
        return tuple(zip(recs, (off for _, off in m.segments)))

    def member_span_s(self, name: str) -> tuple[float, float]:
        """Scenario-clock span of a member's recordings: (first t_start + offset_s, last t_end + offset_s)."""
        parts = self.member_recordings(name)
        return (parts[0][0].t_start_s + parts[0][1], parts[-1][0].t_end_s + parts[-1][1])


# ----------------------------------------------------------------------------- problems


class _Problems:
    """Collects ``file[:line]: message`` strings."""

    def __init__(self):
        self.items: list[str] = []

    def add(self, message: str, path=None, line: int | None = None) -> None:
        self.items.append(str(ClipsError(message, path, line)))

    def extend(self, items: Sequence[str]) -> None:
        self.items.extend(items)

    def __bool__(self) -> bool:
        return bool(self.items)


def _raise_if(problems: _Problems, path) -> None:
    if problems:
        n = len(problems.items)
        raise ScenarioError(
            f"the scenario has {n} problem{'s' if n > 1 else ''}; nothing was run (each is listed below)",
            path,
            problems=tuple(problems.items),
        )


def _line_of(text: str, key: str, occurrence: int = 0) -> int | None:
    """Best-effort 1-based line of the ``occurrence``-th ``key = ...`` (or ``[key]`` / ``[[key]]``
    table header) in a TOML text."""
    k = re.escape(key)
    pat = re.compile(rf"^[ \t]*(?:{k}[ \t]*=|\[\[?[ \t]*{k}[ \t]*\]\]?)", re.MULTILINE)  # not \s: it would swallow blank lines
    hits = list(pat.finditer(text))
    if occurrence < len(hits):
        return text.count("\n", 0, hits[occurrence].start()) + 1
    return None


def _member_table_lines(text: str) -> list[int]:
    return [text.count("\n", 0, m.start()) + 1 for m in re.finditer(r"^[ \t]*\[\[[ \t]*members[ \t]*\]\]", text, re.MULTILINE)]


# ----------------------------------------------------------------------------- scenario.toml


def resolve_scenario_path(path: str | os.PathLike) -> Path:
    """The ``scenario.toml`` for a folder or a file path; :class:`ScenarioError` when absent."""
    p = Path(path)
    if p.is_dir():
        p = p / SCENARIO_FILE
    if p.is_file() and p.suffix.lower() != ".toml":
        raise ScenarioError(f"not a scenario file: give a scenario folder (with {SCENARIO_FILE}) or its {SCENARIO_FILE}",
                            p, problems=())
    if not p.is_file():
        hint = (
            f"a scenario folder must contain {SCENARIO_FILE}"
            if p.name == SCENARIO_FILE or not p.suffix
            else f"give a scenario folder (with {SCENARIO_FILE}) or its {SCENARIO_FILE}"
        )
        raise ScenarioError(f"no such scenario: {hint}", p, problems=())
    return p


def _num(value, key: str, where: str, problems: _Problems, path, line, lo=None, hi=None, lo_open=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        problems.add(f"{where}{key} = {value!r} must be a number", path, line)
        return None
    v = float(value)
    if lo is not None and (v <= lo if lo_open else v < lo) or hi is not None and v > hi:
        rng = f"{'(' if lo_open else '['}{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}]"
        problems.add(f"{where}{key} = {value!r} is outside the allowed range {rng}", path, line)
        return None
    return v


_MEMBER_HINTS = (  # the loaders' advice names command-line options; in a scenario they are member keys
    # (pattern, replacement, whether the table's line follows it)
    (re.compile(r"--format csv --columns \.\.\."), 'format = "csv" and columns = "..."', True),
    (re.compile(r"pass --format NAME"), 'set format = "NAME"', True),
    (re.compile(r"drop --columns/--units"), "drop columns / units", True),
    (re.compile(r"give --format csv"), 'set format = "csv"', True),
    (re.compile(r"--(columns|units) ([^\s=]+=(?:\S*\.\.\.|\S*[^\s.,;)]))( \(or [^)]*\))?"), r'\1 = "\2"\3', True),
    (re.compile(r"--(columns|units|format)\b"), r"\1", False),
)


def member_key_wording(message: str, line: int | None = None) -> str:
    """``message`` (a loader's error or warning) with its command-line advice (``pass --format NAME``,
    ``say --units time=ms``) worded as the keys of the member's ``[[members]]`` table, where the
    scenario sets them: ``set format = "NAME" in its [[members]] table (line N)``,
    ``say units = "time=ms" in its [[members]] table (line N)``."""
    where = " in its [[members]] table" + (f" (line {line})" if line else "")
    placed = False
    for pattern, repl, locate in _MEMBER_HINTS:
        def sub(match, repl=repl, locate=locate):
            nonlocal placed
            out = match.expand(repl)
            if locate and not placed:
                placed = True
                out += where
            return out
        message = pattern.sub(sub, message)
    return message


@contextlib.contextmanager
def _member_key_warnings(line: int | None):
    """The loader's :class:`~pdr.errors.ClipsWarning` warnings, their advice worded as member keys
    (:func:`member_key_wording`); other warnings pass unchanged, all in their order, also when the
    loader raises."""
    caught: list = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            yield
    finally:
        for w in caught:
            if isinstance(w.message, ClipsWarning):
                warnings.warn(ClipsWarning(member_key_wording(w.message.message, line), w.message.path, w.message.line),
                              stacklevel=3)
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def _generic_csv_map(value, key: str, where: str, problems: _Problems, path, line) -> dict | None:
    """A member's ``columns`` or ``units`` (the generic CSV's overrides, :mod:`pdr.formats.generic_csv`):
    the command line's ``"time=ts,x=ax,y=ay,z=az"`` or an inline table (``{time = "ts", x = "ax", ...}``,
    per sensor ``{gyroscope = {x = "gx", ...}}``), checked as ``clips pdr --columns / --units`` checks
    it; None (with a problem when it is given but wrong)."""
    if value is None:
        return None
    from pdr.formats import generic_csv as G

    example = "time=ts,x=ax,y=ay,z=az" if key == "columns" else "time=ms,accelerometer=g"

    def text_or_table(v, depth):
        return isinstance(v, str) or (depth == 0 and key == "columns" and isinstance(v, dict) and v
                                      and all(text_or_table(w, 1) for w in v.values()))

    if isinstance(value, str):
        parse = G.parse_columns_arg if key == "columns" else G.parse_units_arg
    elif isinstance(value, dict) and value and all(text_or_table(v, 0) for v in value.values()):
        parse = dict
    else:
        table = '{time = "ts", x = "ax", y = "ay", z = "az"}' if key == "columns" else '{time = "ms", accelerometer = "g"}'
        problems.add(f'{where}{key} = {value!r} must be a string like "{example}" or an inline table of strings, '
                     f"{table}", path, line)
        return None
    try:
        out = parse(value)
        if not out:
            problems.add(f'{where}{key} = {value!r} is empty; give e.g. "{example}", or leave the key out',
                         path, line)
            return None
        (G.normalise_columns if key == "columns" else G.normalise_units)(out)
    except ClipsError as e:
        problems.add(f"{where}{key}: " + re.sub(rf"--{key}\b ?", "", e.message), path, line)
        return None
    return out


def _unknown_key(key: str, known: Sequence[str], where: str, problems: _Problems, path, line) -> None:
    """An unknown key: a problem when it looks like a known one misspelt (its value would be lost
    silently), else a warning."""
    import difflib

    near = difflib.get_close_matches(key, known, n=1, cutoff=0.8)
    what = f"{where}{key}: unknown key" if where else f"unknown key {key!r}"
    if near:
        problems.add(f"{what}: did you mean {near[0]!r}? (key names are case-sensitive; as written its value is "
                     "ignored)", path, line)
    else:
        warn(f"{what} ignored (known keys: {', '.join(known)})", path, line)


def parse_scenario_toml(text: str, path: str | os.PathLike, root: str | os.PathLike | None = None) -> ScenarioSpec:
    """Parse and check a ``scenario.toml`` text (types, required keys, ranges, duplicate members).

    File existence is *not* checked here (see :func:`load_scenario`).  Unknown keys are warnings,
    or problems when they look like a known key misspelt (``alpha_dB``).  Raises
    :class:`ScenarioError` listing every problem.
    """
    spec, problems, _ = _parse_scenario_toml(text, path, root)
    _raise_if(problems, Path(path))
    return spec


def _parse_scenario_toml(text: str, path, root=None) -> tuple[ScenarioSpec, _Problems, bool]:
    """(spec, problems, every member parsed) of a ``scenario.toml`` text; the spec's fields are None
    where their value is a problem.  A TOML syntax error raises :class:`ScenarioError` at once."""
    path = Path(path)
    root = Path(root) if root is not None else path.parent
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.search(r"\(at line (\d+), column (\d+)\)", str(e))
        line = int(m.group(1)) if m else None
        msg = re.sub(r"\s*\(at line \d+, column \d+\)", "", str(e))
        raise ScenarioError(f"TOML syntax error: {msg}; fix the line (see https://toml.io)", path, line, problems=()) from None

    problems = _Problems()
    for key in doc:
        if key not in TOP_KEYS:
            _unknown_key(key, TOP_KEYS, "", problems, path, _line_of(text, key))

    def req(key, kind):
        if key not in doc:
            problems.add(f"missing required key {key!r} ({kind})", path)
            return None
        return doc[key]

    def as_path(key, value, where="", line=None):
        if value is None:
            return None
        if not isinstance(value, str) or not value.strip():
            problems.add(f"{where}{key} = {value!r} must be a file path (a string, relative to the scenario folder)", path, line)
            return None
        if "\x00" in value:  # "\u0000" in TOML: no file system takes it
            problems.add(f"{where}{key} = {value!r} holds a NUL character; write the file's path", path, line)
            return None
        if any(ord(c) < 32 for c in value):  # "members\ben.txt": \b is a backspace in TOML's double quotes
            problems.add(f"{where}{key} = {value!r} holds a control character: in TOML's double quotes a backslash "
                         "starts an escape (\\b, \\n, \\t...); write the path with / (members/ben.txt) or in single "
                         "quotes ('members\\ben.txt')", path, line)
            return None
        p = (root / value).resolve() if not Path(value).is_absolute() else Path(value)
        if "\\" in value and os.sep == "/" and not p.exists():  # a scenario written on Windows
            q = (root / value.replace("\\", "/")).resolve()
            if q.exists():
                return q
        return p

    name = doc.get("name", root.resolve().name)
    if not isinstance(name, str):
        problems.add(f"name = {name!r} must be a string", path, _line_of(text, "name"))
        name = str(name)
    description = doc.get("description", "")
    if not isinstance(description, str):
        problems.add(f"description = {description!r} must be a string", path, _line_of(text, "description"))
        description = ""
    floorplan = as_path("floorplan", req("floorplan", "a floor-plan file: ILC GeoJSON, text grid or PNG"), line=_line_of(text, "floorplan"))
    beacons = as_path("beacons", req("beacons", "the beacon log CSV: t_s, receiver, sender, rssi_dbm"), line=_line_of(text, "beacons"))
    truth = as_path("truth", doc.get("truth"), line=_line_of(text, "truth"))
    rssmap = as_path("rssmap", doc.get("rssmap"), line=_line_of(text, "rssmap"))
    cell_m = _num(doc.get("cell_m", 2.0), "cell_m", "", problems, path, _line_of(text, "cell_m"), lo=0.0, hi=50.0, lo_open=True)
    tx = req("tx_power_dbm", "the beacon transmit power in dBm, e.g. 20.0")
    tx = None if tx is None else _num(tx, "tx_power_dbm", "", problems, path, _line_of(text, "tx_power_dbm"), lo=-30.0, hi=40.0)
    alpha = _num(doc.get("alpha_db", 10.0), "alpha_db", "", problems, path, _line_of(text, "alpha_db"), lo=0.0, hi=60.0, lo_open=True)
    round_s = _num(doc.get("round_s", 1.0), "round_s", "", problems, path, _line_of(text, "round_s"), lo=0.0, hi=600.0, lo_open=True)
    scale = {}
    for key, hi in (("pixel_m", 100.0), ("width_m", 100_000.0)):
        if key in doc:
            scale[key] = _num(doc[key], key, "", problems, path, _line_of(text, key), lo=0.0, hi=hi, lo_open=True)
    if len(scale) == 2:
        problems.add("give pixel_m or width_m, not both (the scale of an image floor plan)", path, _line_of(text, "width_m"))
    sensitivity = _num(doc.get("sensitivity_dbm", -95.0), "sensitivity_dbm", "", problems, path,
                       _line_of(text, "sensitivity_dbm"), lo=-150.0, hi=0.0)

    members: list[MemberSpec] = []
    raw_members = doc.get("members")
    table_lines = _member_table_lines(text)
    if raw_members is None:
        problems.add("no [[members]] table: add one [[members]] table (name, recording) per team member", path)
    elif not isinstance(raw_members, list) or not all(isinstance(m, dict) for m in raw_members):
        problems.add("members must be an array of tables: write each member as a [[members]] table", path, _line_of(text, "members"))
    elif not raw_members:
        problems.add("members is empty: add one [[members]] table per team member", path)
    else:
        seen: dict[str, int] = {}
        for i, m in enumerate(raw_members):
            line = table_lines[i] if i < len(table_lines) else None
            where = f"members[{i}]."
            for key in m:
                if key not in MEMBER_KEYS:
                    _unknown_key(key, MEMBER_KEYS, where, problems, path, line)
            mname = m.get("name")
            if isinstance(mname, str):
                mname = mname.strip()  # as the CSV files' names are read
            if not isinstance(mname, str) or not mname:
                problems.add(f"{where}name = {mname!r}: every member needs a non-empty name (a string)", path, line)
                mname = None
            elif len(mname) > MAX_MEMBER_NAME:
                problems.add(f"{where}name is {len(mname)} characters long; give at most {MAX_MEMBER_NAME} (it names "
                             "files and figure legends)", path, line)
                mname = None
            elif any(ch in mname for ch in ',"\n\r'):
                problems.add(f"{where}name = {mname!r} must not contain commas, quotes or newlines (it appears in CSV files)", path, line)
                mname = None
            elif mname in seen:
                problems.add(f"{where}name = {mname!r} is used twice (also members[{seen[mname]}]); names must be unique", path, line)
                mname = None
            else:
                seen[mname] = i
            if "recording" not in m:
                problems.add(f"{where}recording: missing required key (the member's sensor recording file)", path, line)
            raw_rec, raw_off = m.get("recording"), m.get("offset_s", 0.0)
            parts: tuple = ()
            if isinstance(raw_rec, list):  # consecutive recordings of one member
                recs = [as_path("recording", r, where, line) for r in raw_rec]
                offs = raw_off if isinstance(raw_off, list) else [raw_off] * len(raw_rec)
                if not raw_rec:
                    problems.add(f"{where}recording = []: name at least one recording file", path, line)
                elif len(offs) != len(raw_rec):
                    problems.add(f"{where}offset_s has {len(offs)} values but recording names {len(raw_rec)} files; "
                                 "give one offset_s per recording (or one number for all)", path, line)
                else:
                    offs = [_num(o, "offset_s", where, problems, path, line) for o in offs]
                    if all(r is not None for r in recs) and all(o is not None for o in offs):
                        parts = tuple(zip(recs, (float(o) for o in offs)))
                rec = parts[0][0] if parts else None
                offset = parts[0][1] if parts else None
                if len(parts) == 1:
                    parts = ()
            else:
                if isinstance(raw_off, list):
                    problems.add(f"{where}offset_s = {raw_off!r} is a list but recording names one file; "
                                 "give one number", path, line)
                    raw_off = 0.0
                rec = as_path("recording", raw_rec, where, line)
                offset = _num(raw_off, "offset_s", where, problems, path, line)
            profile = as_path("profile", m.get("profile"), where, line)
            height = m.get("height_m")
            if height is not None:
                height = _num(height, "height_m", where, problems, path, line, lo=0.5, hi=2.5)
            sex = m.get("sex")
            if sex is not None and (not isinstance(sex, str) or sex.lower() not in ("m", "f", "male", "female")):
                problems.add(f"{where}sex = {sex!r} must be 'm' or 'f'", path, line)
                sex = None
            fmt = m.get("format")
            if fmt is not None and not isinstance(fmt, str):
                problems.add(f"{where}format = {fmt!r} must be a format name (a string)", path, line)
                fmt = None
            columns = _generic_csv_map(m.get("columns"), "columns", where, problems, path, line)
            units = _generic_csv_map(m.get("units"), "units", where, problems, path, line)
            refused = tuple(k for k, v in (("format", fmt), ("columns", columns), ("units", units))
                            if m.get(k) is not None and v is None)
            radio = [_num(m.get(k, 0.0), k, where, problems, path, line, lo=-MAX_RADIO_OFFSET_DB, hi=MAX_RADIO_OFFSET_DB)
                     for k in ("tx_offset_db", "rx_offset_db")]
            radio = [0.0 if v is None else v for v in radio]
            sensitivity_m = m.get("sensitivity_dbm")
            if sensitivity_m is not None:
                sensitivity_m = _num(sensitivity_m, "sensitivity_dbm", where, problems, path, line, lo=-150.0, hi=0.0)
            start = m.get("start_xy_m")
            if start is not None:
                ok = (isinstance(start, list) and len(start) == 2
                      and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in start))
                if ok:
                    start = (float(start[0]), float(start[1]))
                else:
                    problems.add(f"{where}start_xy_m = {start!r} must be two numbers [x, y] in metres (x east, y north)", path, line)
                    start = None
            if mname is not None and rec is not None and offset is not None:
                members.append(MemberSpec(mname, rec, offset, profile, height, sex, fmt, parts, start, columns, units,
                                          refused, *radio, sensitivity_m))
        owners: dict[Path, list[str]] = {}
        for mem in members:
            for rpath, _ in mem.segments:
                owners.setdefault(rpath, []).append(mem.name)
        for rpath, names in owners.items():
            if len(set(names)) > 1:
                warn(f"members {', '.join(repr(n) for n in dict.fromkeys(names))} name the same recording {rpath}: each "
                     "member's phone logs its own; fix the path unless they really walked together", path)
    all_members = isinstance(raw_members, list) and len(members) == len(raw_members)
    return ScenarioSpec(
        root=root.resolve(),
        toml_path=path,
        name=name,
        floorplan=floorplan,
        cell_m=cell_m,
        tx_power_dbm=tx,
        alpha_db=alpha,
        beacons=beacons,
        members=tuple(members),
        truth=truth,
        round_s=round_s,
        rssmap=rssmap,
        description=description,
        sensitivity_dbm=-95.0 if sensitivity is None else sensitivity,
        pixel_m=scale.get("pixel_m"),
        width_m=scale.get("width_m"),
    ), problems, all_members


def _read_scenario_toml(path: str | os.PathLike) -> tuple[ScenarioSpec, _Problems, bool]:
    p = resolve_scenario_path(path)
    return _parse_scenario_toml(_toml_text(p), p, p.parent)


def _toml_text(p: Path) -> str:
    """The text of ``scenario.toml``: UTF-8 or UTF-16, a BOM (Windows editors) or none (pdr.textfile)."""
    return read_text_file(p, error=ScenarioError, what="scenario.toml is TOML text")


def read_scenario_spec(path: str | os.PathLike) -> ScenarioSpec:
    """Read ``scenario.toml`` from a folder (or the file itself) -> :class:`ScenarioSpec`."""
    spec, problems, _ = _read_scenario_toml(path)
    _raise_if(problems, spec.toml_path)
    return spec


# ----------------------------------------------------------------------------- CSV files


class _rows:
    """A ``csv.reader`` whose :class:`csv.Error` (a field over the module's size limit, a NUL) ends the
    file with a problem naming the line, instead of a traceback."""

    def __init__(self, reader, path, problems: _Problems):
        self.reader, self.path, self.problems = reader, path, problems
        self.failed = False

    @property
    def line_num(self) -> int:
        return self.reader.line_num

    def __iter__(self):
        return self

    def __next__(self):
        try:
            return next(self.reader)
        except csv.Error as e:
            self.problems.add(f"cannot split the line into fields ({e}); fix the line, or export the file again as CSV",
                              self.path, self.reader.line_num)
            self.failed = True
            raise StopIteration from None


def _parse_csv(text: str, path, columns: Sequence[str], problems: _Problems, kinds: Mapping[str, str]):
    """Rows of a CSV with a header naming ``columns`` (any order, extra columns ignored).

    ``kinds[col]`` is ``"float"`` or ``"name"``.  Returns a dict of lists.  Bad rows are problems,
    except a truncated *last* line (a logger that stopped mid-write), which is a warning.
    """
    out = {c: [] for c in columns}
    text = text[1:] if text.startswith("\ufeff") else text  # a BOM (Excel, Windows editors)
    if looks_binary(text):  # a zip, a spreadsheet, a gzip'd log: not rows the csv module can split
        problems.add(f"this is a binary file, not CSV text; export it as CSV with the header {','.join(columns)}", path)
        return None
    text = text.replace("\r\n", "\n").replace("\r", "\n")  # Windows and old Mac line ends
    lines = text.splitlines()
    first = next((ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")), "")
    # the delimiter is the header's: ',' (default), ';' or a tab (spreadsheets in decimal-comma locales)
    delimiter = max((",", ";", "\t"), key=lambda d: (first.count(d), d == ","))
    decimal_comma = delimiter != ","
    reader = _rows(csv.reader(io.StringIO(text), delimiter=delimiter), path, problems)
    header, header_line = None, 0
    for row in reader:
        header_line = reader.line_num
        if not row or (len(row) == 1 and not row[0].strip()) or row[0].lstrip().startswith("#"):
            continue
        header = [h.strip() for h in row]
        break
    if header is None:
        if not reader.failed:
            problems.add(f"empty file: expected a header line {','.join(columns)} and rows", path)
        return None
    folded = [h.lower() for h in header]  # column names in any case: T_S, Receiver, RSSI_dBm
    missing = [c for c in columns if c not in folded]
    if missing:
        problems.add(
            f"the header lacks column(s) {', '.join(missing)} (found {', '.join(header)}); the header must name {', '.join(columns)}",
            path,
            header_line,
        )
        return None
    idx = {c: folded.index(c) for c in columns}
    n_bad, n_rows = 0, 0
    last_data_line = len(lines)
    while last_data_line > 0 and not lines[last_data_line - 1].strip():
        last_data_line -= 1
    for row in reader:
        lineno = reader.line_num
        if not row or (len(row) == 1 and not row[0].strip()) or row[0].lstrip().startswith("#"):
            continue
        n_rows += 1
        why = None
        vals = {}
        if len(row) < len(header):
            why = f"{len(row)} field(s), the header has {len(header)}"
        else:
            for c in columns:
                s = row[idx[c]].strip()
                if kinds[c] == "float":
                    try:
                        v = float(s.replace(",", ".") if decimal_comma else s)
                    except ValueError:
                        why = f"{c} = {s!r} is not a number"
                        break
                    if not math.isfinite(v):
                        why = f"{c} = {s!r} is not a finite number"
                        break
                    vals[c] = v
                else:
                    if not s:
                        why = f"{c} is empty"
                        break
                    vals[c] = s
        if why is not None:
            if lineno == last_data_line and len(row) < len(header):
                warn(f"truncated last line ({why}) skipped", path, lineno)
                continue
            n_bad += 1
            if n_bad <= MAX_ROW_PROBLEMS:
                problems.add(f"bad row: {why}; expected {','.join(columns)}", path, lineno)
            continue
        for c in columns:
            out[c].append(vals[c])
        out.setdefault("_line", []).append(lineno)
    if n_bad > MAX_ROW_PROBLEMS:
        problems.add(f"... and {n_bad - MAX_ROW_PROBLEMS} more bad rows ({n_bad} of {n_rows})", path)
    return out


def parse_beacons_csv(text: str | None, path=None) -> tuple[BeaconLog | None, list[str]]:
    """Parse a beacon log (``t_s, receiver, sender, rssi_dbm``) -> (log or None, problems)."""
    if text is None:  # unreadable; the caller has the problem already
        return None, []
    problems = _Problems()
    cols = _parse_csv(text, path, BEACON_COLUMNS, problems, {"t_s": "float", "receiver": "name", "sender": "name", "rssi_dbm": "float"})
    if cols is None:
        return None, problems.items
    rssi = np.asarray(cols["rssi_dbm"], dtype=float)
    bad = np.flatnonzero((rssi < RSSI_RANGE_DBM[0]) | (rssi > RSSI_RANGE_DBM[1]))
    if bad.size:
        problems.add(
            f"{bad.size} rssi_dbm value(s) outside the plausible range {list(RSSI_RANGE_DBM)} dBm (first: {rssi[bad[0]]:g}); "
            "rssi_dbm is the received power in dBm, a negative number",
            path,
        )
    self_links = sum(r == s for r, s in zip(cols["receiver"], cols["sender"]))
    if self_links:
        problems.add(f"{self_links} row(s) where a member hears itself (receiver == sender); remove them", path)
    if not cols["t_s"] and not problems:
        warn("the beacon log has no rows: members are localized by dead reckoning alone", path)
    log = BeaconLog(cols["t_s"], np.array(cols["receiver"], dtype=object), np.array(cols["sender"], dtype=object), rssi)
    return log, problems.items


def parse_truth_csv(text: str | None, path=None) -> tuple[TruthLog | None, list[str]]:
    """Parse a truth file (``t_s, member, x_m, y_m``) -> (log or None, problems)."""
    if text is None:  # unreadable; the caller has the problem already
        return None, []
    problems = _Problems()
    cols = _parse_csv(text, path, TRUTH_COLUMNS, problems, {"t_s": "float", "member": "name", "x_m": "float", "y_m": "float"})
    if cols is None:
        return None, problems.items
    xy = np.column_stack([cols["x_m"], cols["y_m"]]) if cols["t_s"] else np.zeros((0, 2))
    log = TruthLog(cols["t_s"], np.array(cols["member"], dtype=object), xy, np.asarray(cols.get("_line", []), np.int64))
    return log, problems.items


# ----------------------------------------------------------------------------- pure checks


def check_beacon_members(beacons: BeaconLog, member_names: Sequence[str], path=None) -> list[str]:
    """Problems for beacon-log names that are not scenario members (the log and the TOML disagree)."""
    problems = _Problems()
    known = set(member_names)
    for role, arr in (("receiver", beacons.receiver), ("sender", beacons.sender)):
        names, counts = np.unique(arr.astype(str), return_counts=True) if len(arr) else ([], [])
        for n, c in zip(names, counts):
            n = str(n)
            if n not in known:
                near = [m for m in member_names if m.casefold() == n.casefold()] or \
                    difflib.get_close_matches(n, list(member_names), n=1, cutoff=0.75)
                problems.add(
                    f"{role} {n!r} ({c} row(s)) is not a member of the scenario"
                    + (f": did you mean {near[0]!r}? fix the name in the log or in scenario.toml" if near else
                       f"; add a [[members]] table named {n!r} to scenario.toml or remove its rows")
                    + f" (members: {', '.join(member_names)})",
                    path,
                )
    return problems.items


def check_beacons_below_sensitivity(beacons: BeaconLog, sensitivity_dbm: Mapping[str, float],
                                    tx_power_dbm: float, margin_db: float = 1.0) -> list[str]:
    """Warnings for receivers that report beacons weaker than their sensitivity (``sensitivity_dbm``:
    receiver -> dBm).  The engines read a beacon a receiver missed as a path loss above
    ``P_tx − S`` (:mod:`clips_fusion.radio`); a receiver that hears further than that makes that
    reading too weak, so say what to set.  Beacons less than ``margin_db`` below are let pass (RSSI is
    reported in whole dB)."""
    if len(beacons) == 0:
        return []
    items = []
    rcv = beacons.receiver.astype(str)
    for name in sorted(set(rcv.tolist())):
        if name not in sensitivity_dbm:
            continue
        s_i = float(sensitivity_dbm[name])
        v = beacons.rssi_dbm[rcv == name]
        below = v < s_i - margin_db
        if below.any():
            items.append((name, int(below.sum()), float(v.min()), s_i))
    if not items:
        return []
    each = ", ".join(f"{n} ({k} beacon(s) down to {lo:g} dBm, below its {s_i:g})" for n, k, lo, s_i in items)
    lowest = min(lo for _, _, lo, _ in items)
    return [f"receivers report beacons weaker than their sensitivity: {each}; a beacon a receiver missed is read as a path "
            f"loss above tx_power_dbm - sensitivity_dbm ({tx_power_dbm - items[0][3]:g} dB for {items[0][0]}), too near for "
            f"a phone that hears further; set sensitivity_dbm in their [[members]] tables to their weakest beacon (or the "
            f"scenario's sensitivity_dbm = {np.floor(lowest):g})"]


def drop_implausible_rssi(beacons: BeaconLog, tx_power_dbm: float) -> tuple[BeaconLog, str | None]:
    """The log without beacons whose RSSI no path could give: exactly 0 dBm (a logger's placeholder
    for "no value") or above ``tx_power_dbm`` (a negative path loss); and the warning saying so
    (None when there were none).  Read as real, three such rows in sixty kept two members of a
    small team from converging."""
    v = beacons.rssi_dbm
    bad = (v == 0.0) | (v > tx_power_dbm)
    if not bad.any():
        return beacons, None
    keep = ~bad
    kept = BeaconLog(beacons.t_s[keep], beacons.receiver[keep], beacons.sender[keep], v[keep])
    zero, above = int((v == 0.0).sum()), int((v > tx_power_dbm).sum() - ((v == 0.0) & (v > tx_power_dbm)).sum())
    what = " and ".join(x for x in (f"{zero} at exactly 0 dBm (a placeholder for no value)" if zero else "",
                                    f"{above} above tx_power_dbm = {tx_power_dbm:g} dBm (a negative path loss)" if above else "")
                        if x)
    first = float(beacons.t_s[bad][0])
    return kept, (f"dropped {int(bad.sum())} beacon(s) whose RSSI no path could give: {what}, the first at t = {_t(first)} s; "
                  "check the logger's export (or tx_power_dbm in scenario.toml)")


def _overlap(a: tuple[float, float], b: tuple[float, float]) -> float:
    return min(a[1], b[1]) - max(a[0], b[0])


def _coincidence(b: tuple[float, float], a: tuple[float, float]) -> float:
    """How well span ``b`` lies on span ``a``: their overlap over the longer of the two (at least 1 s);
    1 for equal spans, 0 for spans apart."""
    return max(0.0, _overlap(a, b)) / max(b[1] - b[0], a[1] - a[0], 1.0)


#: A span coincides with another "well" from this :func:`_coincidence` on (a unit hint needs every member's).
UNIT_COINCIDENCE = 0.25


def clock_unit_hint(
    member_spans_s: Mapping[str, tuple[float, float]],
    beacon_spans_s: Mapping[str, tuple[float, float]],
) -> float | None:
    """The factor (1e-3 or 1e3) that would put the beacon log on the members' clock, or None.

    A factor is returned when, for every member with beacons, the beacons' span times that factor
    coincides with the member's recording (:func:`_coincidence` >= :data:`UNIT_COINCIDENCE`) while
    the span as written does not: 1e-3 for a log in milliseconds (its times, and its span, ~1000
    times the recordings'), 1e3 for recordings in milliseconds against a log in seconds.  A hint,
    never applied to the data.
    """
    names = [n for n in beacon_spans_s if n in member_spans_s]
    if not names:
        return None
    for n in names:
        if _coincidence(beacon_spans_s[n], member_spans_s[n]) >= UNIT_COINCIDENCE:
            return None
    for factor in (1e-3, 1e3):
        if all(_coincidence((beacon_spans_s[n][0] * factor, beacon_spans_s[n][1] * factor), member_spans_s[n])
               >= UNIT_COINCIDENCE for n in names):
            return factor
    return None


def _t(value: float, fmt: str = ".1f") -> str:
    """A time or coordinate for messages: ``12.3`` (``fmt``), ``1e+300`` beyond what ``fmt`` prints readably."""
    return f"{value:{fmt}}" if abs(value) < 1e15 else f"{value:.6g}"


def _span_text(a: float, b: float) -> str:
    return f"{a:.4g}…{b:.4g} s"


def clock_unit_text(member_spans_s, beacon_spans_s, factor: float, verb: str = "do not overlap") -> str:
    """The message of a beacon log on another time unit than the recordings (``factor`` from
    :func:`clock_unit_hint`), e.g. ``beacon times 5368…2.749e+04 s do not overlap the members'
    recordings (2.387…28.01 s); they look like milliseconds: divide t_s by 1000``."""
    names = [n for n in beacon_spans_s if n in member_spans_s]
    b = _span_text(min(beacon_spans_s[n][0] for n in names), max(beacon_spans_s[n][1] for n in names))
    a = _span_text(min(member_spans_s[n][0] for n in names), max(member_spans_s[n][1] for n in names))
    if factor < 1:
        return f"beacon times {b} {verb} the members' recordings ({a}); they look like milliseconds: divide t_s by 1000"
    return (f"beacon times {b} {verb} the members' recordings ({a}), which run 1000 times larger: the recordings look "
            "like milliseconds read as seconds (state their time unit, e.g. a column named 'time (ms)'); if the "
            "beacons are the ones off, multiply t_s by 1000")


def check_clock_overlap(
    member_spans_s: Mapping[str, tuple[float, float]],
    beacon_spans_s: Mapping[str, tuple[float, float]] | None = None,
    path=None,
    *,
    beacons_path=None,
    offsets_s: Mapping[str, float] | None = None,
) -> list[str]:
    """Problems for clocks that do not overlap (scenario clock, seconds).

    A member's recording span must overlap at least one other member's span (when the team has
    more than one member), and the span of the beacons that member sent or received.  When the
    beacons' times look like another unit (:func:`clock_unit_hint`: milliseconds against seconds)
    that is one problem for the log (in ``beacons_path``) instead of one per member; otherwise a
    member's problem suggests the ``offset_s`` that would start its recording at its first beacon
    (``offsets_s``: the member's current one; without it, the amount to add).
    """
    problems = _Problems()
    names = list(member_spans_s)
    hint = "set offset_s in its [[members]] table so that t_scenario = t_recording + offset_s"
    bspans = beacon_spans_s or {}
    apart = [n for n in names if n in bspans and _overlap(member_spans_s[n], bspans[n]) < 0]
    factor = clock_unit_hint(member_spans_s, bspans) if apart else None
    if factor is not None:  # one problem for the log; the members' own would all say the same
        problems.add(clock_unit_text(member_spans_s, bspans, factor), beacons_path)
    for n in names:
        a = member_spans_s[n]
        if len(names) > 1 and all(_overlap(a, member_spans_s[o]) < 0 for o in names if o != n):
            others = ", ".join(f"{o} [{_t(member_spans_s[o][0])}, {_t(member_spans_s[o][1])}]" for o in names if o != n)
            problems.add(
                f"member {n!r}: its recording covers scenario time [{_t(a[0])}, {_t(a[1])}] s and overlaps no other member ({others}); {hint}",
                path,
            )
        if n in apart and factor is None:
            b = bspans[n]
            shift = b[0] - a[0]
            if offsets_s is not None and n in offsets_s:
                value = f"offset_s = {offsets_s[n] + shift:.3f} would start the recording at its first beacon"
            else:
                value = f"adding {shift:.3f} s to offset_s would start the recording at its first beacon"
            problems.add(
                f"member {n!r}: its recording covers scenario time [{_t(a[0])}, {_t(a[1])}] s but its beacons are at "
                f"[{_t(b[0])}, {_t(b[1])}] s: the clocks do not overlap; {hint}; {value}",
                path,
            )
    return problems.items


def beacon_spans(beacons: BeaconLog) -> dict[str, tuple[float, float]]:
    """For each name, the (first, last) time it appears in the log as receiver or sender."""
    out: dict[str, tuple[float, float]] = {}
    for n in beacons.names:
        sel = (beacons.receiver == n) | (beacons.sender == n)
        t = beacons.t_s[sel]
        out[n] = (float(t.min()), float(t.max()))
    return out


def check_truth_clock(member_spans_s: Mapping[str, tuple[float, float]], truth: TruthLog,
                      path=None) -> tuple[list[str], list[str]]:
    """``(problems, warnings)`` for truth on another clock and truth with holes.

    A member's truth that overlaps none of its recording (scenario clock) would score nothing: a
    problem, with the shift that would start the truth at the recording's start (or the
    milliseconds hint of :func:`clock_unit_hint`).  A gap in a member's truth (:meth:`TruthLog.gaps`)
    is not interpolated, so positions in it are not scored: a warning."""
    problems, warnings_ = _Problems(), []
    spans = {n: (float(truth.track(n)[0][0]), float(truth.track(n)[0][-1])) for n in truth.names if n in member_spans_s}
    apart = {n: s for n, s in spans.items() if _overlap(member_spans_s[n], s) < 0}
    shifts = [s[0] - member_spans_s[n][0] for n, s in apart.items()]
    if len(apart) > 1 and len(apart) == len(spans) and max(shifts) - min(shifts) < 2.0:  # one clock for the file
        problems.add(f"every member's truth is about {np.median(shifts):.3f} s off its recording (e.g. {next(iter(apart))!r}: "
                     f"truth [{_t(next(iter(apart.values()))[0])}, ...] s, recording [{_t(member_spans_s[next(iter(apart))][0])}, "
                     f"...] s): no position would be scored; put the truth on the scenario clock (subtract "
                     f"{np.median(shifts):.3f} s from its t_s)", path)
        apart = {}
    if apart:
        factor = clock_unit_hint({n: member_spans_s[n] for n in apart}, apart)
        for n, s in apart.items():
            a = member_spans_s[n]
            shift = s[0] - a[0]
            fix = (f"its times look {'1000 times too large' if factor < 1 else '1000 times too small'} (milliseconds "
                   "against seconds)" if factor is not None else
                   f"{'subtracting' if shift > 0 else 'adding'} {abs(shift):.3f} s {'from' if shift > 0 else 'to'} its "
                   "t_s would start it with the recording, or the recording's offset_s is off")
            problems.add(f"truth of {n!r} covers scenario time [{_t(s[0])}, {_t(s[1])}] s but its recording covers "
                         f"[{_t(a[0])}, {_t(a[1])}] s: no position would be scored; put the truth on the scenario clock "
                         f"({fix})", path)
    for n in spans:
        g = truth.gaps(n)
        if len(g):
            worst = g[np.argmax(g[:, 1] - g[:, 0])]
            warnings_.append(f"truth of {n!r} has {len(g)} gap(s) (the longest {worst[1] - worst[0]:.1f} s from t = "
                             f"{_t(worst[0])} s), far longer than its points' spacing: positions in them are not scored "
                             "(a straight line across one is not where the walker went)")
    return problems.items, warnings_


def check_truth_accessible(floorplan, truth: TruthLog, path=None) -> list[str]:
    """Problems for truth points the floor plan says nobody can stand on.

    A point in an accessible cell is fine.  A point in an inaccessible cell but within one cell
    (``cell_m``) of an accessible cell centre is a rasterisation effect at a wall and gets one
    warning; a point farther than that from every accessible cell is a problem: the floor plan,
    its ``cell_m`` or the truth coordinates are wrong.
    """
    problems = _Problems()
    if len(truth) == 0:
        return []
    idx = floorplan.cell_index_at_xy(truth.xy_m)
    off = np.flatnonzero(idx < 0)
    if off.size == 0:
        return []
    cells = floorplan.cell_xy_m
    d = np.full(off.size, np.inf)
    for k0 in range(0, off.size, 256):
        p = truth.xy_m[off[k0 : k0 + 256]]
        d[k0 : k0 + 256] = np.sqrt(((p[:, None, :] - cells[None, :, :]) ** 2).sum(-1)).min(axis=1)
    far = off[d > floorplan.cell_m]
    near = off.size - far.size
    if near:
        warn(
            f"{near} truth point(s) lie on inaccessible cells within one cell ({floorplan.cell_m:g} m) of an accessible one "
            "(rasterisation at walls); their errors are measured as given",
            path,
        )
    for k in far[:MAX_ROW_PROBLEMS]:
        x, y = truth.xy_m[k]
        problems.add(
            f"truth point of {truth.member[k]!r} at t = {_t(truth.t_s[k], '.2f')} s, (x, y) = ({_t(x, '.2f')}, {_t(y, '.2f')}) m lies on an "
            f"inaccessible cell of the floor plan, farther than {floorplan.cell_m:g} m from any accessible cell; "
            "check the floor plan, cell_m and the truth coordinates (x east, y north, metres)",
            path, None if truth.line is None else int(truth.line[k]),
        )
    if far.size > MAX_ROW_PROBLEMS:
        problems.add(f"... and {far.size - MAX_ROW_PROBLEMS} more inaccessible truth points ({far.size} in all)", path)
    return problems.items


# ----------------------------------------------------------------------------- beacon rounds


def round_starts(t_s: np.ndarray, round_s: float) -> np.ndarray:
    """Index of the first beacon of each round: a round opens at the first beacon not yet in a round
    and holds every beacon less than ``round_s`` after it (greedy windows).  A burst of beacons
    shorter than ``round_s`` is never split, whatever the phase of the clock.  Where ``t + round_s`` rounds
    to ``t`` itself (times beyond 2**53 * round_s, e.g. 1e300) each beacon is a round of its own."""
    t = np.asarray(t_s, dtype=float)
    starts, k = [], 0
    while k < t.size:
        starts.append(k)
        k = max(k + 1, int(np.searchsorted(t, t[k] + round_s, side="left")))
    return np.asarray(starts, dtype=np.int64)


def radio_calibration(spec: "ScenarioSpec") -> tuple[dict[str, float] | None, dict[str, float] | None, dict | None]:
    """The members' ``tx_offset_db`` and ``rx_offset_db`` and every link's censoring threshold
    (:func:`clips_fusion.radio.link_max_pathloss_db`, each receiver's ``m_max = P_tx − S_i`` from its
    own ``sensitivity_dbm``), or ``(None, None, None)`` when every phone is at 0 dB and hears to the
    scenario's sensitivity."""
    tx = {m.name: m.tx_offset_db for m in spec.members}
    rx = {m.name: m.rx_offset_db for m in spec.members}
    own = {m.name: m.sensitivity_dbm for m in spec.members
           if m.sensitivity_dbm is not None and m.sensitivity_dbm != spec.sensitivity_dbm}
    if not any(tx.values()) and not any(rx.values()) and not own:
        return None, None, None
    m_max = {n: spec.tx_power_dbm - spec.receiver_sensitivity_dbm(n) for n in spec.member_names}
    return (tx if any(tx.values()) else None, rx if any(rx.values()) else None,
            link_max_pathloss_db(m_max, spec.member_names, tx, rx))


def group_rounds(beacons: BeaconLog, tx_power_dbm: float, round_s: float = 1.0, *,
                 tx_offset_db: Mapping[str, float] | None = None,
                 rx_offset_db: Mapping[str, float] | None = None) -> list[BeaconRound]:
    """Group beacons into rounds of at most ``round_s`` seconds: m(i, j) = tx_power_dbm - rssi_dbm
    (with the phones' radio offsets: :func:`clips_fusion.radio.pathloss_of_beacons_db`).

    A round opens at the first beacon not yet in a round and holds the beacons less than
    ``round_s`` after it (:func:`round_starts`); it is stamped at the time of its last beacon, so a
    round never uses a beacon from its future.  When receiver j heard sender i several times in a
    round, the median path loss is used (robust to one fading outlier).  Choose ``round_s`` shorter
    than the beaconing period minus its burst (default 1 s for beacons every 2 s), so that one
    round never swallows the start of the next.
    """
    if not (math.isfinite(round_s) and round_s > 0):
        raise ValueError(f"round_s = {round_s!r} must be a positive number of seconds")
    if len(beacons) == 0:
        return []
    t = beacons.t_s
    pl = pathloss_of_beacons_db(beacons.rssi_dbm, beacons.sender, beacons.receiver, tx_power_dbm, tx_offset_db,
                                rx_offset_db)
    rounds: list[BeaconRound] = []
    starts = round_starts(t, round_s)
    for lo, hi in zip(starts, np.r_[starts[1:], len(t)]):
        links: dict[str, dict[str, list[float]]] = {}
        for r, s, v in zip(beacons.receiver[lo:hi], beacons.sender[lo:hi], pl[lo:hi]):
            links.setdefault(r, {}).setdefault(s, []).append(float(v))
        table = {r: MappingProxyType({s: float(np.median(v)) for s, v in sorted(d.items())}) for r, d in sorted(links.items())}
        rounds.append(BeaconRound(float(t[hi - 1]), MappingProxyType(table)))
    return rounds


# ----------------------------------------------------------------------------- loading


def check_rssmap_file(path: Path, n_accessible: int | None = None, floorplan=None) -> str | None:
    """Why ``path`` cannot be the scenario's RSS map (None when it can), read from the file's array
    headers only: an ``.npz`` of `clips rssmap` or a ray tracer's ``.npy`` / ``.npz`` (N, N) matrix,
    with ``n_accessible`` cells when given; with ``floorplan``, a map of `clips rssmap` must also be
    of its cell size, grid and cells (:func:`clips_fusion.rssmap.map_floorplan_mismatch`)."""
    import zipfile

    from numpy.lib import format as npf

    if path.is_dir():
        return "is a folder; name the RSS map file (.npz from `clips rssmap`, or a ray tracer's .npy/.npz)"
    if path.suffix.lower() not in (".npz", ".npy"):
        return f"unknown RSS map type {path.suffix or '(no suffix)'!r}: expected an .npz from `clips rssmap` or a .npy/.npz matrix"

    def shape_of(fh) -> tuple:
        version = npf.read_magic(fh)
        read = npf.read_array_header_1_0 if version == (1, 0) else npf.read_array_header_2_0
        return read(fh)[0]

    try:
        if path.suffix.lower() == ".npy":
            with open(path, "rb") as fh:
                if fh.read(2) == b"PK":
                    return "is an .npz archive (a zip) named .npy; rename it to .npz"
                fh.seek(0)
                shape = shape_of(fh)
            n = shape[0] if len(shape) == 2 and shape[0] == shape[1] else None
        else:
            with zipfile.ZipFile(path) as z:
                names = [nm[:-4] for nm in z.namelist() if nm.endswith(".npy")]
                if "sorted_db" in names and "diag_db" in names:  # clips rssmap
                    with z.open("diag_db.npy") as fh:
                        n = shape_of(fh)[0]
                    if floorplan is not None and n == floorplan.n_accessible:
                        from .rssmap import map_floorplan_mismatch

                        import io
                        import json

                        meta = json.loads(str(np.load(io.BytesIO(z.read("meta_json.npy"))))) if "meta_json" in names else {}
                        rc = np.load(io.BytesIO(z.read("cell_rc.npy"))) if "cell_rc" in names else None
                        why = map_floorplan_mismatch(meta, rc, floorplan)
                        if why:
                            return why
                else:
                    arrays = [nm for nm in names if nm != "cell_rc"]
                    key = "pathloss_db" if "pathloss_db" in names else (arrays[0] if len(arrays) == 1 else None)
                    if key is None:
                        return (f"not an RSS map: expected the .npz of `clips rssmap` or a matrix named 'pathloss_db', "
                                f"found {sorted(names)}")
                    with z.open(f"{key}.npy") as fh:
                        shape = shape_of(fh)
                    n = shape[0] if len(shape) == 2 and shape[0] == shape[1] else None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        return f"cannot read the RSS map ({e}); build one with `clips rssmap FLOORPLAN --out MAP.npz`"
    if n is None:
        return "the path-loss matrix is not square (N, N); give one row and column per accessible cell"
    if n_accessible is not None and n != n_accessible:
        return (f"the RSS map has {n} cells but the floor plan has {n_accessible} accessible cells; build it from this "
                "floor plan and cell_m (clips rssmap)")
    return None



def _step_problem(recording) -> str | None:
    """Why dead reckoning cannot run on ``recording`` (pdr.quality), or None."""
    try:
        from pdr.quality import check_step_detectable
    except ImportError:  # pragma: no cover
        return None
    try:
        check_step_detectable(recording)
    except ClipsError as e:
        return e.message
    return None


def _default_load_recording(path, fmt=None, columns=None, units=None):
    """The member's walk in the file: :func:`pdr.formats.longest_part` of it, as ``clips pdr``
    reads it (a timestamp far off would stretch dead reckoning's grid beyond any memory);
    ``columns`` / ``units``: the generic CSV's overrides."""
    from pdr.formats import load_recording, longest_part

    return longest_part(load_recording(path, format=fmt, columns=columns, units=units), path)


def _default_load_floorplan(path, cell_m, **options):
    try:
        from clips_fusion.floorplan import load_floorplan
    except ImportError:  # only the text format is available
        from clips_fusion.floorplan import parse_text_grid

        text = decode_text(Path(path).read_bytes(), path, errors="replace")
        return parse_text_grid(text, cell_m=cell_m, name=Path(path).stem, path=path)
    return load_floorplan(path, cell_m=cell_m, **options)


def _default_load_profile(path):
    from pdr.stride import load_profile

    return load_profile(path)


def _read_csv_text(p: Path, key: str, problems: _Problems, toml, line) -> str | None:
    """The text of a scenario CSV (UTF-8 or UTF-16, with a BOM or without: :mod:`pdr.textfile`; a BOM is
    dropped; bytes the encoding cannot decode become U+FFFD), or None with a problem when ``p`` is a
    folder or unreadable."""
    if p.is_dir():
        problems.add(f"{key} = {p} is a folder; name the CSV file (relative to the scenario folder)", toml, line)
        return None
    try:
        return decode_text(p.read_bytes(), p, errors="replace")  # a spreadsheet's "Unicode text" is UTF-16
    except OSError as e:
        problems.add(f"cannot read {key} {p}: {e.strerror or e}", toml, line)
        return None


def load_scenario(
    path: str | os.PathLike,
    *,
    load_recording: Callable | None = None,
    load_floorplan: Callable | None = None,
    load_profile: Callable | None = None,
) -> Scenario:
    """Read and check a whole scenario folder; raise one :class:`ScenarioError` with every problem.

    Checks, all reported together: ``scenario.toml`` syntax, keys, types and ranges; every named
    file exists and loads (floor plan, recordings, profiles, beacons, truth); beacon and truth
    names are members; the members' clocks overlap each other and their beacons; truth points lie on
    accessible cells.  ``load_*`` replace the project's loaders (tests).
    """
    # the problems of scenario.toml are listed with those of the files it names, all at once
    spec, problems, all_members = _read_scenario_toml(path)
    load_recording = load_recording or _default_load_recording
    load_floorplan = load_floorplan or _default_load_floorplan
    load_profile = load_profile or _default_load_profile
    toml = spec.toml_path
    text = _toml_text(toml)
    table_lines = _member_table_lines(text)

    def missing(p: Path, what: str, line=None):
        if not p.exists():
            problems.add(f"{what} {p} does not exist; fix the path (relative to the scenario folder {spec.root})", toml, line)
            return True
        return False

    floorplan = None
    if spec.floorplan is not None and spec.cell_m is not None and not missing(spec.floorplan, "floorplan",
                                                                              _line_of(text, "floorplan")):
        try:
            from .floorplan_files import IMAGE_SUFFIXES

            scale = spec.floorplan_options
            if scale and spec.floorplan.suffix.lower() in IMAGE_SUFFIXES:
                floorplan = load_floorplan(spec.floorplan, spec.cell_m, **scale)
            else:
                if scale:
                    warn("pixel_m / width_m ignored: they scale image floor plans only", toml,
                         _line_of(text, "pixel_m") or _line_of(text, "width_m"))
                floorplan = load_floorplan(spec.floorplan, spec.cell_m)
        except ClipsError as e:
            problems.add(str(e))
        except (OSError, ValueError) as e:
            problems.add(f"cannot read the floor plan: {e}", spec.floorplan)
    if floorplan is not None:
        from clips_fusion.rssmap import map_memory_problem

        why = map_memory_problem(floorplan.n_accessible)
        if why:
            problems.add(f"at cell_m = {spec.cell_m:g}, {why}; raise cell_m in scenario.toml (the map shrinks with the "
                         "fourth power of the cell size) or give a smaller floor plan", spec.floorplan)
    if spec.rssmap is not None and not missing(spec.rssmap, "rssmap", _line_of(text, "rssmap")):
        why = check_rssmap_file(spec.rssmap, floorplan.n_accessible if floorplan is not None else None, floorplan)
        if why:
            problems.add(why, spec.rssmap)

    recordings, profiles, parts = {}, {}, {}
    for i, m in enumerate(spec.members):
        line = table_lines[i] if i < len(table_lines) else None
        loaded = []
        for k, (rpath, _) in enumerate(m.segments):
            what = f"members[{i}] ({m.name}): recording" + (f" {k + 1} of {len(m.segments)}" if m.parts else "")
            if missing(rpath, what, line) or m.refused_keys:
                continue
            try:
                with _member_key_warnings(line):
                    if m.columns is None and m.units is None:
                        rec = load_recording(rpath, m.format)
                    else:  # only then: a replacement loader (tests) need not take them
                        rec = load_recording(rpath, m.format, columns=m.columns, units=m.units)
                if not rec.sensors or not any(len(s) for s in rec.sensors.values()):
                    problems.add(f"member {m.name!r}: the recording has no sensor samples", rpath)
                else:
                    loaded.append(rec)
                    why = _step_problem(rec)
                    if why:
                        problems.add(f"member {m.name!r}: {why}", rpath)
            except ClipsError as e:  # the loaders speak of the command line; here the option is a key
                problems.add(f"member {m.name!r}: " + member_key_wording(e.message, line), e.path or rpath, e.line)
            except (OSError, ValueError) as e:
                problems.add(f"member {m.name!r}: cannot read the recording: {e}", rpath)
        if len(loaded) == len(m.segments):
            recordings[m.name] = loaded[0]
            if m.parts:
                parts[m.name] = tuple(loaded)
                for k in range(1, len(loaded)):
                    end = loaded[k - 1].t_end_s + m.parts[k - 1][1]
                    start = loaded[k].t_start_s + m.parts[k][1]
                    if start < end:
                        problems.add(
                            f"member {m.name!r}: recording {k + 1} starts at scenario time {_t(start)} s, before recording {k} "
                            f"ends ({_t(end)} s); consecutive recordings must follow each other: fix their offset_s",
                            toml, line,
                        )
                    elif start - end > UNRECORDED_WARN_S:
                        warn(f"member {m.name!r}: {start - end:.0f} s pass between recording {k} and {k + 1} (scenario time "
                             f"{_t(end)} to {_t(start)} s); the member is taken to stand still then, and a walk in that "
                             "time is lost to its dead reckoning", toml, line)
        profiles[m.name] = None
        if m.profile is not None and not missing(m.profile, f"members[{i}] ({m.name}): profile", line):
            try:
                profiles[m.name] = load_profile(m.profile)
            except ClipsError as e:  # the file first, as every error line
                problems.add(f"member {m.name!r}: {e.message}", e.path or m.profile, e.line)

    beacons = None
    if spec.beacons is not None and not missing(spec.beacons, "beacons", _line_of(text, "beacons")):
        beacons, items = parse_beacons_csv(_read_csv_text(spec.beacons, "beacons", problems, toml, _line_of(text, "beacons")),
                                           spec.beacons)
        problems.extend(items)
        if beacons is not None and all_members:  # (a member table with a problem would make its rows look foreign)
            problems.extend(check_beacon_members(beacons, spec.member_names, spec.beacons))
            beacons, note = drop_implausible_rssi(beacons, spec.tx_power_dbm)
            if note:
                warn(note, spec.beacons)
            for text in check_beacons_below_sensitivity(
                    beacons, {n: spec.receiver_sensitivity_dbm(n) for n in spec.member_names}, spec.tx_power_dbm):
                warn(text, spec.beacons)
    truth = None
    if spec.truth is not None and not missing(spec.truth, "truth", _line_of(text, "truth")):
        truth, items = parse_truth_csv(_read_csv_text(spec.truth, "truth", problems, toml, _line_of(text, "truth")), spec.truth)
        problems.extend(items)
        if truth is not None and all_members:
            for n in truth.names:
                if n not in spec.member_names:
                    problems.add(f"member {n!r} is not a member of the scenario; fix its name or remove its rows", spec.truth)
            if floorplan is not None:
                problems.extend(check_truth_accessible(floorplan, truth, spec.truth))
    if floorplan is not None:
        for i, m in enumerate(spec.members):
            if m.start_xy_m is not None and int(floorplan.cell_index_at_xy(np.array([m.start_xy_m]))[0]) < 0:
                problems.add(f"members[{i}] ({m.name}): start_xy_m = [{m.start_xy_m[0]:g}, {m.start_xy_m[1]:g}] lies on no "
                             "accessible cell of the floor plan; fix the entry point (x east, y north, metres)",
                             toml, table_lines[i] if i < len(table_lines) else None)

    if all_members and len(recordings) == len(spec.members):
        spans = {}
        for m in spec.members:
            recs = parts.get(m.name) or (recordings[m.name],)
            spans[m.name] = (recs[0].t_start_s + m.segments[0][1], recs[-1].t_end_s + m.segments[-1][1])
        bspans = beacon_spans(beacons) if beacons is not None else None
        offsets = {m.name: m.offset_s for m in spec.members if not m.parts}
        problems.extend(check_clock_overlap(spans, bspans, toml, beacons_path=spec.beacons, offsets_s=offsets))
        if truth is not None:  # (a member whose recording misses its own beacons has its offset_s problem already)
            off_clock = {n for n, b in (bspans or {}).items() if n in spans and _overlap(spans[n], b) < 0}
            items, notes = check_truth_clock({n: s for n, s in spans.items() if n not in off_clock}, truth, spec.truth)
            problems.extend(items)
            for note in notes:
                warn(note, spec.truth)
            for i, m in enumerate(spec.members):  # an entry point the scenario's own truth contradicts
                if m.start_xy_m is None or m.name not in truth.names:
                    continue
                tt, xy = truth.track(m.name)
                at = xy[0] if spans[m.name][0] <= tt[0] else truth.at(m.name, np.array([spans[m.name][0]]))[0]
                off = float(np.hypot(at[0] - m.start_xy_m[0], at[1] - m.start_xy_m[1])) if np.isfinite(at).all() else 0.0
                if off > max(5.0, 2.0 * spec.cell_m):
                    warn(f"members[{i}] ({m.name}): start_xy_m = [{m.start_xy_m[0]:g}, {m.start_xy_m[1]:g}] is {off:.1f} m from "
                         f"where the truth has it when its recording starts ([{at[0]:.1f}, {at[1]:.1f}]); the member is "
                         "placed at start_xy_m: fix whichever is wrong", toml, table_lines[i] if i < len(table_lines) else None)
        if bspans is not None and all(_overlap(spans[n], b) >= 0 for n, b in bspans.items() if n in spans):
            beyond = {n: b for n, b in bspans.items()
                      if n in spans and (b[0] < spans[n][0] - 1.0 or b[1] > spans[n][1] + 1.0)}
            factor = clock_unit_hint(spans, bspans) if beyond else None
            if factor is not None:  # overlapping by chance (relative clocks from 0): one warning for the log
                warn(clock_unit_text(spans, bspans, factor, verb="lie far beyond"), spec.beacons)
            for n, b in (beyond.items() if factor is None else ()):
                warn(
                    f"member {n!r} has beacons at [{_t(b[0])}, {_t(b[1])}] s, beyond its recording "
                    f"[{_t(spans[n][0])}, {_t(spans[n][1])}] s; those beacons are used with its last known state",
                    spec.beacons,
                )
        if beacons is not None and not problems:  # (a member misnamed in the log is a problem already)
            for m in spec.members:
                if len(beacons) and m.name not in beacons.names:
                    warn(f"member {m.name!r} neither hears nor is heard by anyone: it is localized by dead reckoning alone", spec.beacons)
    _raise_if(problems, toml)
    return Scenario(spec, floorplan, MappingProxyType(recordings), MappingProxyType(profiles), beacons, truth,
                    MappingProxyType(parts))


# ----------------------------------------------------------------------------- writing


def beacons_csv_text(beacons: BeaconLog) -> str:
    """The beacon log as ``beacons.csv`` text (t_s, receiver, sender, rssi_dbm)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(BEACON_COLUMNS)
    for t, r, s, v in zip(beacons.t_s, beacons.receiver, beacons.sender, beacons.rssi_dbm):
        w.writerow([f"{t:.3f}", r, s, f"{v:.1f}"])
    return buf.getvalue()


def truth_csv_text(truth: TruthLog) -> str:
    """Ground truth as ``truth.csv`` text (t_s, member, x_m, y_m)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(TRUTH_COLUMNS)
    for t, m, (x, y) in zip(truth.t_s, truth.member, truth.xy_m):
        w.writerow([f"{t:.3f}", m, f"{x:.3f}", f"{y:.3f}"])
    return buf.getvalue()


def _toml_value(v) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    s = str(v).replace("\\", "\\\\").replace('"', '\\"')
    return f'"{s}"'


def scenario_toml_text(top: Mapping[str, object], members: Sequence[Mapping[str, object]], comment: str = "") -> str:
    """A ``scenario.toml`` text from top-level keys and one mapping per member (``None`` values are left out)."""
    lines = [f"# {ln}" for ln in comment.splitlines()] if comment else []
    for k, v in top.items():
        if v is not None:
            lines.append(f"{k} = {_toml_value(v)}")
    for m in members:
        lines += ["", "[[members]]"]
        for k, v in m.items():
            if v is not None:
                lines.append(f"{k} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"
