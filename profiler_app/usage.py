"""The app's bridge to :mod:`pdr`: counting a lap's steps and previewing a profile on a walk.

These run in a worker thread; pdr's warnings (``ClipsWarning``) are collected and returned so
that the app shows them instead of letting them write over the terminal.

Composition only; the maths is pdr's.  :mod:`pdr.formats`, :mod:`pdr.steps` and
:mod:`pdr.pipeline` are imported when first needed, so the app still runs (and says why
counting is unavailable) in a build where they are missing.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from pdr.errors import ClipsError
from pdr.stride import StrideProfile

Progress = Callable[[str, int], None]
"""``progress(stage_text, stage_done)`` with ``stage_done`` in 0..STAGES."""

STAGES = 3


class CountingUnavailable(RuntimeError):
    """pdr's recording loaders or step detector cannot be imported in this build."""


def _pdr_counting():
    try:
        from pdr.formats import load_recording
        from pdr.steps import detect_steps_in
    except ImportError as e:  # another part of pdr not built (yet)
        raise CountingUnavailable(
            f"counting steps from a recording needs pdr.formats and pdr.steps, which failed to import ({e}); "
            "type the step count in instead"
        ) from None
    return load_recording, detect_steps_in


def target_lap_time_s(distance_m: float, speed_mps: float) -> float:
    """T = D / v: the lap time that walks ``distance_m`` at ``speed_mps``."""
    return distance_m / speed_mps


def profile_curve(profile: StrideProfile, n: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """The usage-mode curve as (speed_mps, stride_m) samples, for plotting.

    pdr interpolates stride on cadence ``f`` (:meth:`StrideProfile.stride_at_cadence`); the curve
    is drawn against speed ``v = f · s(f)`` over 0.7-1.3 times the laps' cadence range.
    """
    if profile.rows:
        f = np.array([r.cadence_hz for r in profile.rows])
        f_lo, f_hi = 0.7 * f.min(), 1.3 * f.max()
    else:
        f_lo, f_hi = 0.8, 2.8
    f = np.linspace(f_lo, f_hi, n)
    s = np.asarray(profile.stride_at_cadence(f), dtype=float)
    return f * s, s


@dataclass(frozen=True)
class LapCount:
    """Steps pdr counted in a lap recording."""

    steps: int
    duration_s: float | None
    source: str
    warnings: tuple[str, ...] = ()


def _load(path, progress: Progress | None):
    load_recording, detect_steps_in = _pdr_counting()
    if progress:
        progress(f"loading {os.path.basename(os.fspath(path))}…", 0)
    recording = load_recording(path)
    if progress:
        progress("counting steps…", 1)
    steps = detect_steps_in(recording)
    return recording, steps


def _duration_s(recording) -> float | None:
    for series in getattr(recording, "sensors", {}).values():
        t = np.asarray(series.t_s)
        if t.size > 1:
            return float(t[-1] - t[0])
    return None


def count_lap_steps(path: str | os.PathLike, progress: Progress | None = None) -> LapCount:
    """Load the recording at ``path`` and count its steps with :func:`pdr.steps.detect_steps_in`.

    Raises :class:`pdr.errors.ClipsError` for an unreadable recording and
    :class:`CountingUnavailable` when pdr cannot count in this build.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        recording, steps = _load(path, progress)
    n = int(np.asarray(steps.t_s).size)
    if progress:
        progress(f"{n} steps counted", STAGES)
    return LapCount(steps=n, duration_s=_duration_s(recording), source=os.fspath(path), warnings=_texts(caught))


def _texts(caught) -> tuple[str, ...]:
    # the warning's own message, without the path the app already shows
    return tuple(dict.fromkeys(getattr(w.message, "message", str(w.message)) for w in caught))


@dataclass(frozen=True)
class UsagePreview:
    """A walk's distance by the profile beside the distance by the static stride (Tables I-II)."""

    source: str
    steps: int
    stride_profile_m: np.ndarray  # per step
    distance_profile_m: float
    stride_static_m: float
    distance_static_m: float
    via: str  # "pdr.pipeline.run_pdr" or "steps x stride_at_cadence"
    warnings: tuple[str, ...] = field(default=())

    @property
    def stride_mean_m(self) -> float | None:
        return float(np.mean(self.stride_profile_m)) if self.steps else None


def _per_step_strides(recording, steps, profile: StrideProfile) -> tuple[np.ndarray, str]:
    try:
        from pdr.pipeline import run_pdr
    except ImportError:
        run_pdr = None
    if run_pdr is not None:
        result = run_pdr(recording, profile)
        stride = getattr(result, "stride_m", None)
        if stride is None:
            stride = getattr(getattr(result, "steps", None), "stride_m", None)
        if stride is not None and np.ndim(stride) == 1:
            return np.asarray(stride, dtype=float), "pdr.pipeline.run_pdr"
    n = int(np.asarray(steps.t_s).size)
    cadence = np.broadcast_to(np.asarray(steps.cadence_hz, dtype=float), (n,))
    return np.asarray(profile.stride_at_cadence(cadence), dtype=float).reshape(n), "steps × stride_at_cadence"


def preview_recording(recording, profile: StrideProfile, source: str = "", progress: Progress | None = None,
                      steps=None) -> UsagePreview:
    """Per-step strides from ``profile`` on ``recording`` and the distances they give.

    ``distance = Σ s(f_k)`` over the detected steps beside ``n · s_static`` (the paper's
    "stride length × step count", Tables I-II).  Uses :func:`pdr.pipeline.run_pdr` when it can
    be imported, else ``stride_at_cadence`` of :func:`pdr.steps.detect_steps_in`'s cadence.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if steps is None:
            _, detect_steps_in = _pdr_counting()
            steps = detect_steps_in(recording)
        if progress:
            progress("applying the profile…", 2)
        stride, via = _per_step_strides(recording, steps, profile)
    static = profile.static_stride_m
    out = UsagePreview(
        source=source,
        steps=int(stride.size),
        stride_profile_m=stride,
        distance_profile_m=float(np.sum(stride)),
        stride_static_m=static,
        distance_static_m=static * int(stride.size),
        via=via,
        warnings=_texts(caught),
    )
    if progress:
        progress("done", STAGES)
    return out


def preview_usage(path: str | os.PathLike, profile: StrideProfile, progress: Progress | None = None) -> UsagePreview:
    """:func:`preview_recording` on the recording at ``path`` (raises ClipsError if unreadable)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        recording, steps = _load(path, progress)
    out = preview_recording(recording, profile, os.fspath(path), progress, steps=steps)
    return replace(out, warnings=_texts(caught) + out.warnings)


def error_text(exc: BaseException) -> str:
    """One line for the user, whatever went wrong while loading or counting."""
    if isinstance(exc, (ClipsError, CountingUnavailable)):
        return str(exc)
    if isinstance(exc, OSError):
        return f"{exc.filename or ''}: {exc.strerror or exc}; pick a readable recording file"
    return f"could not use this recording ({type(exc).__name__}: {exc}); pick another file"
