"""Per-user stride profile: step frequency / speed -> stride length (Section IV-C.1, Tables I-II).

Profile creation mode: the user walks laps of known distance ``D`` at several speeds; each lap
gives one row with stride ``s = D / n`` (``n`` steps), speed ``v = D / T`` (lap time ``T``) and
cadence ``f = n / T`` (so ``v = f s``).

Profile usage mode: the stride at the walker's current cadence ``f`` is the piecewise-linear
interpolation of the rows' ``(f_k, s_k)`` (sorted by cadence), continued beyond the end rows
along the end segments' slopes by at most ``EXTRAPOLATION_MAX`` (25 %) of the end stride, and
clipped to ``[STRIDE_MIN_M, STRIDE_MAX_M]``.  With one row the
stride is constant.

Static fallback (the paper's "statistical" stride, ref. [70]): ``s = k_sex · h`` with
``k_m = 0.737 / (5.83 ft)`` and ``k_f = 0.673 / (5.5 ft)``, so that a 5.83 ft man gets 0.737 m and
a 5.5 ft woman 0.673 m exactly, as in Tables I-II.

File format (JSON, UTF-8)::

    {"format": "clips-stride-profile", "version": 1, "name": "ana", "height_m": 1.70, "sex": "f",
     "rows": [{"distance_m": 100, "steps": 127, "lap_time_s": 74.5,
               "stride_m": 0.787, "speed_mps": 1.342, "cadence_hz": 1.705}]}

``stride_m``, ``speed_mps`` and ``cadence_hz`` are derived from the other three and checked on load.
Other top-level keys (a user's notes, a newer tool's fields) are kept as they are and written back
on save (``StrideProfile.extra``); a key that looks like a misspelt known one is a warning, and so
is an unknown key in a row (rows are rebuilt from their three measured values, so it is not kept).
"""

from __future__ import annotations

import difflib
import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Iterable

import numpy as np

from .atomic import atomic_write_text
from .errors import ProfileError, warn

PROFILE_FORMAT = "clips-stride-profile"
PROFILE_VERSION = 1
PROFILE_KEYS = ("format", "version", "name", "height_m", "sex", "rows")  # what to_json writes
ROW_KEYS = ("distance_m", "steps", "lap_time_s", "stride_m", "speed_mps", "cadence_hz")
FT_M = 0.3048
MPH_MPS = 0.44704
STRIDE_MIN_M = 0.2
STRIDE_MAX_M = 2.5
EXTRAPOLATION_MAX = 0.25  # fraction of the end row's stride the curve may extend beyond it
K_MALE = 0.737 / (5.83 * FT_M)  # stride / height, Table I
K_FEMALE = 0.673 / (5.5 * FT_M)  # stride / height, Table II
STATIC_STRIDE_MALE_M = 0.737
STATIC_STRIDE_FEMALE_M = 0.673

# What a row can plausibly be: a walker takes 0.3-4.5 steps/s with strides of 0.2-2.5 m (a row
# pools laps: days of calibration walks are 1,000 km at most).
_LIMITS = {
    "distance_m": (1.0, 1_000_000.0),
    "steps": (1, 10_000_000),
    "lap_time_s": (0.5, 3_600_000.0),
    "stride_m": (STRIDE_MIN_M, STRIDE_MAX_M),
    "cadence_hz": (0.3, 4.5),
}


def _check_range(name: str, value: float, where: str = "") -> None:
    lo, hi = _LIMITS[name]
    if not (isinstance(value, (int, float)) and math.isfinite(value) and lo <= value <= hi):
        shown = f"{value:.4g}" if isinstance(value, (int, float)) else repr(value)
        raise ProfileError(f"{where}{name} = {shown} is outside the plausible range [{lo:g}, {hi:g}]")


@dataclass(frozen=True)
class StrideRow:
    """One profiling lap: ``distance_m`` walked in ``steps`` steps in ``lap_time_s`` seconds."""

    distance_m: float
    steps: int
    lap_time_s: float

    def __post_init__(self):
        if isinstance(self.steps, bool) or not float(self.steps).is_integer():
            raise ProfileError(f"steps = {self.steps!r} must be a whole number of steps")
        object.__setattr__(self, "steps", int(self.steps))
        _check_range("distance_m", self.distance_m)
        _check_range("steps", self.steps)
        _check_range("lap_time_s", self.lap_time_s)
        _check_range("stride_m", self.stride_m, f"distance {self.distance_m} m / {self.steps} steps: ")
        _check_range("cadence_hz", self.cadence_hz, f"{self.steps} steps / {self.lap_time_s} s: ")

    @property
    def stride_m(self) -> float:
        """s = D / n."""
        return self.distance_m / self.steps

    @property
    def speed_mps(self) -> float:
        """v = D / T."""
        return self.distance_m / self.lap_time_s

    @property
    def cadence_hz(self) -> float:
        """f = n / T (steps per second)."""
        return self.steps / self.lap_time_s

    def to_json(self) -> dict:
        return {
            "distance_m": self.distance_m,
            "steps": self.steps,
            "lap_time_s": self.lap_time_s,
            "stride_m": round(self.stride_m, 6),
            "speed_mps": round(self.speed_mps, 6),
            "cadence_hz": round(self.cadence_hz, 6),
        }


def static_stride_m(height_m: float | None = None, sex: str | None = None) -> float:
    """The paper's statistical stride ``k_sex · h`` (0.737 m male 5.83 ft, 0.673 m female 5.5 ft).

    With no height, the paper's value for the sex; with neither, the mean of the two.
    """
    sex = None if sex is None else _norm_sex(sex)
    if height_m is None:
        if sex == "m":
            return STATIC_STRIDE_MALE_M
        if sex == "f":
            return STATIC_STRIDE_FEMALE_M
        return 0.5 * (STATIC_STRIDE_MALE_M + STATIC_STRIDE_FEMALE_M)
    if not (math.isfinite(height_m) and 0.5 <= height_m <= 2.5):
        raise ProfileError(f"height_m = {height_m!r} is outside [0.5, 2.5] m; give the walker's height in metres")
    k = {"m": K_MALE, "f": K_FEMALE, None: 0.5 * (K_MALE + K_FEMALE)}[sex]
    return k * height_m


def _norm_sex(sex: str) -> str:
    s = str(sex).strip().lower()
    if s in ("m", "male", "man"):
        return "m"
    if s in ("f", "female", "woman"):
        return "f"
    raise ProfileError(f"sex = {sex!r}: use 'm' or 'f'")


@dataclass(frozen=True)
class StrideProfile:
    """A user's stride profile: a name, optional height/sex, and the profiling laps."""

    name: str = "user"
    height_m: float | None = None
    sex: str | None = None
    rows: tuple[StrideRow, ...] = field(default_factory=tuple)
    # top-level JSON keys this version does not use, kept as read and written back: ((key, value), ...)
    extra: tuple[tuple[str, object], ...] = field(default=(), compare=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "rows", tuple(self.rows))
        object.__setattr__(self, "extra", tuple((str(k), v) for k, v in self.extra if k not in PROFILE_KEYS))
        if self.sex is not None:
            object.__setattr__(self, "sex", _norm_sex(self.sex))
        if self.height_m is not None:
            static_stride_m(self.height_m)  # validates

    # -- usage mode ---------------------------------------------------------------------------
    def _curve(self) -> tuple[np.ndarray, np.ndarray]:
        f = np.array([r.cadence_hz for r in self.rows])
        s = np.array([r.stride_m for r in self.rows])
        order = np.argsort(f, kind="stable")
        f, s = f[order], s[order]
        # average rows at (numerically) equal cadence so interpolation is well defined
        _, inv = np.unique(np.round(f, 6), return_inverse=True)
        count = np.bincount(inv)
        return np.bincount(inv, weights=f) / count, np.bincount(inv, weights=s) / count

    def stride_at_cadence(self, cadence_hz) -> np.ndarray | float:
        """Stride (m) at step frequency ``cadence_hz`` (scalar or array): profile curve, else static."""
        f = np.asarray(cadence_hz, dtype=float)
        if not self.rows:
            out = np.full(f.shape, static_stride_m(self.height_m, self.sex))
        else:
            fk, sk = self._curve()
            if len(fk) == 1:
                out = np.full(f.shape, sk[0])
            else:
                out = np.interp(f, fk, sk)
                lo_slope = (sk[1] - sk[0]) / (fk[1] - fk[0])
                hi_slope = (sk[-1] - sk[-2]) / (fk[-1] - fk[-2])
                lo = np.clip(sk[0] + lo_slope * (f - fk[0]), (1 - EXTRAPOLATION_MAX) * sk[0], sk[0])
                hi = np.clip(sk[-1] + hi_slope * (f - fk[-1]), sk[-1], (1 + EXTRAPOLATION_MAX) * sk[-1])
                out = np.where(f < fk[0], lo, out)
                out = np.where(f > fk[-1], hi, out)
            out = np.clip(out, STRIDE_MIN_M, STRIDE_MAX_M)
        out = np.where(np.isfinite(f), out, np.nan)
        return float(out) if out.ndim == 0 else out

    def stride_at_speed(self, speed_mps) -> np.ndarray | float:
        """Stride (m) at walking speed ``speed_mps``, interpolating the rows' ``(v_k, s_k)``."""
        v = np.asarray(speed_mps, dtype=float)
        if not self.rows:
            out = np.full(v.shape, static_stride_m(self.height_m, self.sex))
        else:
            vk = np.array([r.speed_mps for r in self.rows])
            sk = np.array([r.stride_m for r in self.rows])
            o = np.argsort(vk, kind="stable")
            out = np.clip(np.interp(v, vk[o], sk[o]), STRIDE_MIN_M, STRIDE_MAX_M)
        return float(out) if out.ndim == 0 else out

    def cadence_for_speed(self, speed_mps) -> np.ndarray | float:
        """Cadence f (Hz) at which the usage-mode curve walks at ``speed_mps``: solves ``f · s(f) = v``.

        ``s(f)`` is :meth:`stride_at_cadence`; ``f · s(f)`` is increasing wherever ``s`` does not fall
        faster than ``s / f``, so the root is found by bisection on [0.1, 5] Hz.  This is the inverse the
        synthetic walker uses, so that a walk generated from a profile is consistent with usage mode.
        """
        v = np.asarray(speed_mps, dtype=float)
        lo = np.full(v.shape, 0.1)
        hi = np.full(v.shape, 5.0)
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            fast = mid * np.asarray(self.stride_at_cadence(mid)) > v
            hi = np.where(fast, mid, hi)
            lo = np.where(fast, lo, mid)
        out = np.where(np.isfinite(v) & (v > 0), 0.5 * (lo + hi), np.nan)
        return float(out) if out.ndim == 0 else out

    def curve(self, n: int = 60, cadence_hz: tuple[float, float] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The usage-mode curve sampled for drawing: ``(cadence_hz, speed_mps, stride_m)`` arrays of ``n``.

        Spans the rows' cadences widened by 15 % (or ``cadence_hz = (lo, hi)``); speed v = f · s(f).
        """
        if n < 2:
            raise ValueError(f"n = {n} must be >= 2")
        if cadence_hz is None:
            if self.rows:
                f = [r.cadence_hz for r in self.rows]
                cadence_hz = (0.85 * min(f), 1.15 * max(f))
            else:
                cadence_hz = (1.0, 2.5)
        f = np.linspace(cadence_hz[0], cadence_hz[1], n)
        s = np.asarray(self.stride_at_cadence(f))
        return f, f * s, s

    @property
    def static_stride_m(self) -> float:
        return static_stride_m(self.height_m, self.sex)

    # -- editing (returns new profiles) -------------------------------------------------------
    def with_row(self, row: StrideRow) -> "StrideProfile":
        return replace(self, rows=self.rows + (row,))

    def without_row(self, index: int) -> "StrideProfile":
        if not 0 <= index < len(self.rows):
            raise IndexError(f"row {index} does not exist (profile has {len(self.rows)} rows)")
        return replace(self, rows=self.rows[:index] + self.rows[index + 1 :])

    def replace_row(self, index: int, row: StrideRow) -> "StrideProfile":
        if not 0 <= index < len(self.rows):
            raise IndexError(f"row {index} does not exist (profile has {len(self.rows)} rows)")
        return replace(self, rows=self.rows[:index] + (row,) + self.rows[index + 1 :])

    # -- JSON ---------------------------------------------------------------------------------
    def to_json(self) -> dict:
        return {
            "format": PROFILE_FORMAT,
            "version": PROFILE_VERSION,
            "name": self.name,
            "height_m": self.height_m,
            "sex": self.sex,
            "rows": [r.to_json() for r in self.rows],
            **{k: _strict_json(v) for k, v in self.extra},
        }


def _strict_json(value):
    """``value`` with every non-finite float (NaN, ±Infinity: not JSON, though Python reads them) as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _strict_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_strict_json(v) for v in value]
    return value


def profile_from_json(obj, path: str | os.PathLike | None = None) -> StrideProfile:
    """Validate a decoded JSON object and build a :class:`StrideProfile` (raises ProfileError)."""

    def bad(msg):
        return ProfileError(msg + "; fix the file or recreate it with `clips profile`", path)

    if not isinstance(obj, dict):
        raise bad("a stride profile must be a JSON object")
    if obj.get("format") != PROFILE_FORMAT:
        raise bad(f"not a stride profile (\"format\" must be \"{PROFILE_FORMAT}\", got {obj.get('format')!r})")
    version = obj.get("version")
    if version != PROFILE_VERSION or isinstance(version, bool):  # (true == 1 in Python)
        raise bad(f"unsupported profile version {version!r} (this clips reads version {PROFILE_VERSION})")
    rows_in = obj.get("rows", [])
    if not isinstance(rows_in, list):
        raise bad('"rows" must be a list')
    height = obj.get("height_m")
    if height is not None and (not isinstance(height, (int, float)) or isinstance(height, bool)):
        raise bad(f'"height_m" must be a number of metres or null, got {height!r}')
    name = obj.get("name", "user")
    if not isinstance(name, str):
        raise bad(f'"name" must be a string, got {name!r}')
    extra = tuple((k, v) for k, v in obj.items() if k not in PROFILE_KEYS)
    for key, _ in extra:
        near = [k for k in PROFILE_KEYS if k == key.lower()] or difflib.get_close_matches(key.lower(), PROFILE_KEYS, n=1,
                                                                                            cutoff=0.75)
        if near:
            warn(f"unknown key {key!r} (did you mean {near[0]!r}?); it is kept in the file but not used", path)
    rows = []
    for k, r in enumerate(rows_in):
        if not isinstance(r, dict):
            raise bad(f"row {k + 1} must be an object")
        unknown = [key for key in r if key not in ROW_KEYS]
        if unknown:
            warn(f"row {k + 1}: unknown key{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))} "
                 "not used, and not written back when the profile is saved again", path)
        try:
            row = StrideRow(float(r["distance_m"]), r["steps"], float(r["lap_time_s"]))
        except KeyError as e:
            raise bad(f"row {k + 1} lacks {e.args[0]!r}") from None
        except (TypeError, ValueError, OverflowError) as e:
            raise bad(f"row {k + 1}: {getattr(e, 'message', e)}") from None
        for key, derived in (("stride_m", row.stride_m), ("speed_mps", row.speed_mps), ("cadence_hz", row.cadence_hz)):
            if key in r and (not isinstance(r[key], (int, float)) or isinstance(r[key], bool)
                             or not -1e300 < r[key] < 1e300 or abs(float(r[key]) - derived) > 1e-3 * max(1.0, derived)):
                raise bad(f"row {k + 1}: {key} = {r[key]!r} disagrees with distance/steps/lap time ({derived:.4f})")
        rows.append(row)
    try:
        return StrideProfile(name=name, height_m=height, sex=obj.get("sex"), rows=tuple(rows), extra=extra)
    except ProfileError as e:
        raise bad(e.message) from None


def load_profile(path: str | os.PathLike) -> StrideProfile:
    """Read and validate a profile JSON file."""
    from .errors import InputNotFoundError

    p = Path(path)
    if not p.exists():
        raise InputNotFoundError("no such profile file; create one with `clips profile` or `clips calibrate`", p)
    if p.is_dir():
        raise ProfileError("is a folder, not a stride profile; give the profile's .json file", p)
    from .textfile import read_text_file

    # UTF-8 or UTF-16, a BOM (Windows editors) or none
    text = read_text_file(p, error=ProfileError, what="a stride profile is JSON")
    if not text.strip():
        raise ProfileError("the file is empty; a stride profile is JSON (recreate it with `clips profile`)", p)
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as e:
        raise ProfileError(f"invalid JSON ({e.msg}); fix the file or recreate it with `clips profile`", p, e.lineno) from None
    except RecursionError:
        raise ProfileError("invalid stride profile (JSON nested too deeply); fix the file or recreate it with "
                           "`clips profile`", p) from None
    except ValueError as e:  # e.g. an integer of more digits than Python converts (4,300)
        raise ProfileError(f"invalid stride profile ({e}); fix the file or recreate it with `clips profile`", p) from None
    return profile_from_json(obj, p)


def save_profile(profile: StrideProfile, path: str | os.PathLike) -> Path:
    """Write ``profile`` atomically (temp file + rename): an existing file is never half-overwritten."""
    return atomic_write_text(path, json.dumps(profile.to_json(), indent=2, ensure_ascii=False) + "\n")


def fit_profile(laps: Iterable[tuple[float, int, float]], name: str = "user", height_m=None, sex=None) -> StrideProfile:
    """Profile from ``(distance_m, steps, lap_time_s)`` laps (the profile-creation mode)."""
    return StrideProfile(name=name, height_m=height_m, sex=sex, rows=tuple(StrideRow(d, n, t) for d, n, t in laps))
