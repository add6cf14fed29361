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
            f"{min_rate_hz:g} Hz); set the logger app's rate to 50 Hz or more",
            src,
        )
    if float(np.max(np.ptp(s.values, axis=0))) < 1e-6:
        raise DataError(f"the {name} signal is constant (sensor off or stuck); record again", src)
