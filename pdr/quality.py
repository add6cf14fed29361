"""Is a recording usable for step detection?  (Checked at the edge, before the PDR runs.)

Step detection (Section IV-C of the CLIPS paper) finds one acceleration peak per step.  Walking
cadence reaches ~3 steps/s, so the accelerometer must be sampled well above the Nyquist rate of
the step rhythm (6 Hz); we ask for :data:`MIN_RATE_HZ` = 10 Hz, measured as 1 / median sample
interval so a few gaps do not count against a good sensor.  A recording must also span a few
steps: :data:`MIN_DURATION_S` = 5 s.  AndroSensor's typical 2 Hz log fails the rate test.
"""

from __future__ import annotations

import numpy as np

from .errors import DataError
from .recording import ACCELEROMETER, LINEAR_ACCELERATION, Recording, SensorSeries

MIN_DURATION_S = 5.0
MIN_RATE_HZ = 10.0


def step_signal(recording: Recording) -> tuple[str, SensorSeries] | None:
    """The series step detection reads: the accelerometer (with gravity), else linear acceleration."""
    for name in (ACCELEROMETER, LINEAR_ACCELERATION):
        if recording.has(name):
            return name, recording.sensors[name]
    return None


def median_rate_hz(series: SensorSeries) -> float | None:
    """1 / median sample interval (robust to gaps); ``None`` for fewer than two samples."""
    if len(series) < 2:
        return None
    dt = float(np.median(np.diff(series.t_s)))
    return 1.0 / dt if dt > 0 else None


def check_step_detectable(
    recording: Recording,
    min_duration_s: float = MIN_DURATION_S,
    min_rate_hz: float = MIN_RATE_HZ,
) -> None:
    """Raise :class:`~pdr.errors.DataError` when ``recording`` cannot feed step detection.

    Parameters
    ----------
    recording : Recording
    min_duration_s : float, default 5
        Shortest usable accelerometer span, seconds (> 0).
    min_rate_hz : float, default 10
        Lowest usable accelerometer rate, Hz (> 0), as 1 / median sample interval.

    Raises
    ------
    DataError
        No accelerometer, too short, too slowly sampled, or a flat (constant) signal.  The
        message names the measured value, the limit and what to do.
    ValueError
        A limit is not a positive number.
    """
    if not (np.isfinite(min_duration_s) and min_duration_s > 0):
        raise ValueError(f"min_duration_s must be > 0 s, got {min_duration_s!r}")
    if not (np.isfinite(min_rate_hz) and min_rate_hz > 0):
        raise ValueError(f"min_rate_hz must be > 0 Hz, got {min_rate_hz!r}")
    src = recording.source or None
    sig = step_signal(recording)
    if sig is None:
        raise DataError(
            "no accelerometer in this recording, so steps cannot be detected; record with the accelerometer on",
            src,
        )
    name, s = sig
    if s.duration_s < min_duration_s:
        raise DataError(
            f"the {name} spans only {s.duration_s:.2f} s, too short for step detection "
            f"(needs at least {min_duration_s:g} s); record a longer walk",
            src,
        )
    rate = median_rate_hz(s)
    if rate is None or rate < min_rate_hz:
        shown = "?" if rate is None else f"{rate:.3g}"
        raise DataError(
            f"the {name} is sampled at {shown} Hz, too slowly for step detection (needs at least "
            f"{min_rate_hz:g} Hz); set the logger app's rate to 50 Hz or more"
            + (f" (or its times are not in seconds: it spans {s.duration_s:.3g} s; for a CSV, state the time unit, "
               "e.g. --units time=ms)" if recording.format == "csv" else ""),
            src,
        )
    if float(np.max(np.ptp(s.values, axis=0))) < 1e-6:
        raise DataError(f"the {name} signal is constant (sensor off or stuck); record again", src)


HEADING_MIN_SAMPLES = 10  # a heading sensor with fewer samples failed to start
HEADING_MIN_COVER = 0.5  # ... or one that covers less of the walk than this, when another covers more
HEADING_HELD_COVER = 0.9  # the heading sensors cover less of the walk than this: the rest keeps the last heading


def heading_sensors(recording: Recording) -> tuple[Recording, list[str]]:
    """The recording with the heading sensors (gyroscope, magnetometer, rotation vector) that
    cannot help left out, and what to warn of.

    The heading is computed where all its sensors overlap (:func:`pdr.heading.estimate_heading`),
    so a sensor that failed to start (fewer than :data:`HEADING_MIN_SAMPLES` samples) or stopped
    early (covering less than :data:`HEADING_MIN_COVER` of the step signal's span while another
    covers more) would cut the heading short for the others: it is left out, named.  When what is
    left covers less than :data:`HEADING_HELD_COVER` of the walk, the steps beyond keep the last
    heading, and that is said too (when the sensors ended, how much of the walk).  Without gravity
    (only linear acceleration, no rotation vector) the gyroscope and the compass cannot be
    levelled: they are left out, and the warning says what to record."""
    from .recording import GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR

    sig = step_signal(recording)
    names = [n for n in (GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR) if recording.has(n)]
    if sig is None or not names:
        return recording, []
    lo, hi = float(sig[1].t_s[0]), float(sig[1].t_s[-1])
    span = max(hi - lo, 1e-9)
    t_rec = recording.t_start_s

    def rel(t) -> str:
        return f"{float(t) - t_rec:.1f}"

    def cover(n: str) -> float:
        s = recording.sensors[n]
        return 0.0 if len(s) < 2 else max(0.0, min(float(s.t_s[-1]), hi) - max(float(s.t_s[0]), lo)) / span

    notes, drop = [], set()
    few = [n for n in names if len(recording.sensors[n]) < HEADING_MIN_SAMPLES]
    for n in few:
        drop.add(n)
        notes.append(f"the {n} holds only {len(recording.sensors[n])} sample(s) (it failed to start?): left out of the heading")
    rest = [n for n in names if n not in drop]
    best = max((cover(n) for n in rest), default=0.0)
    for n in rest:
        c = cover(n)
        if c < HEADING_MIN_COVER and c < best:
            drop.add(n)
            notes.append(f"the {n} covers only {100 * c:.0f} % of the walk ({rel(recording.sensors[n].t_s[0])} .. "
                         f"{rel(recording.sensors[n].t_s[-1])} s into the recording): left out of the heading, which the "
                         "other heading sensors give")
    rest = [n for n in rest if n not in drop]
    if rest and recording.specific_force() is None and ROTATION_VECTOR not in rest:
        drop.update(rest)
        notes.append(f"only linear acceleration, no gravity: the {' and '.join(rest)} cannot be levelled without it, so "
                     "every step is drawn due north (the distance is still valid); record the total acceleration "
                     "(Sensor Logger: TotalAcceleration or Gravity) too")
        rest = []
    if rest:
        s0 = max(float(recording.sensors[n].t_s[0]) for n in rest)
        s1 = min(float(recording.sensors[n].t_s[-1]) for n in rest)
        c = max(0.0, min(s1, hi) - max(s0, lo)) / span
        if c < HEADING_HELD_COVER:
            notes.append(f"the heading sensors ({', '.join(rest)}) cover only {rel(s0)} .. {rel(s1)} s into the recording, "
                         f"{100 * c:.0f} % of the walk ({rel(lo)} .. {rel(hi)} s): the steps outside keep the nearest heading, "
                         "and their turns are not seen")
    if not drop:
        return recording, notes
    kept = {k: v for k, v in recording.sensors.items() if k not in drop}
    return Recording(kept, format=recording.format, source=recording.source, truth=recording.truth,
                     meta=recording.meta), notes
