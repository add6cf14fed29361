"""The one in-memory recording type: per-sensor time series on one clock.

A :class:`Recording` is what every loader in :mod:`pdr.formats` returns and what every algorithm
in :mod:`pdr` reads.  All series share one clock in seconds (``t_s``; the recording's own clock,
for ILC files unix seconds) and SI units in the phone's device frame:

=====================  ===========  =====================================================
sensor name            unit         columns
=====================  ===========  =====================================================
``accelerometer``      m/s²         x, y, z — specific force *including* gravity
``linear_acceleration`` m/s²        x, y, z — gravity removed (when that is all a file has)
``gravity``            m/s²         x, y, z
``gyroscope``          rad/s        x, y, z
``magnetometer``       µT           x, y, z
``rotation_vector``    1            qx, qy, qz, qw — unit quaternion, device -> East-North-Up
``pressure``           hPa          p
=====================  ===========  =====================================================

Ground truth is optional (:class:`GroundTruth`): waypoints (ILC ``TYPE_WAYPOINT``, GetSensorData
``POSI``) in metres, x east, y north; step times or a step total (Oxford step-counter DataSet).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np

ACCELEROMETER = "accelerometer"
LINEAR_ACCELERATION = "linear_acceleration"
GRAVITY = "gravity"
GYROSCOPE = "gyroscope"
MAGNETOMETER = "magnetometer"
ROTATION_VECTOR = "rotation_vector"
PRESSURE = "pressure"

SENSOR_UNITS: Mapping[str, str] = MappingProxyType(
    {
        ACCELEROMETER: "m/s²",
        LINEAR_ACCELERATION: "m/s²",
        GRAVITY: "m/s²",
        GYROSCOPE: "rad/s",
        MAGNETOMETER: "µT",
        ROTATION_VECTOR: "1",
        PRESSURE: "hPa",
    }
)
SENSOR_COLUMNS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        ACCELEROMETER: ("x", "y", "z"),
        LINEAR_ACCELERATION: ("x", "y", "z"),
        GRAVITY: ("x", "y", "z"),
        GYROSCOPE: ("x", "y", "z"),
        MAGNETOMETER: ("x", "y", "z"),
        ROTATION_VECTOR: ("qx", "qy", "qz", "qw"),
        PRESSURE: ("p",),
    }
)


@dataclass(frozen=True)
class SensorSeries:
    """One sensor's samples: ``t_s`` (n,) strictly increasing seconds, ``values`` (n, k) float64."""

    t_s: np.ndarray
    values: np.ndarray

    def __post_init__(self):
        t = np.asarray(self.t_s, dtype=np.float64).reshape(-1)
        v = np.asarray(self.values, dtype=np.float64)
        if v.ndim == 1:
            v = v[:, None]
        if v.shape[0] != t.shape[0]:
            raise ValueError(f"t_s has {t.shape[0]} samples but values has {v.shape[0]} rows")
        t.setflags(write=False)
        v.setflags(write=False)
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "values", v)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if len(self) > 1 else 0.0

    @property
    def mean_rate_hz(self) -> float | None:
        """Mean sample rate, (n - 1) / duration; ``None`` for fewer than two samples."""
        d = self.duration_s
        return (len(self) - 1) / d if d > 0 else None

    def gaps(self, min_gap_s: float = 0.5) -> list[tuple[float, float]]:
        """Intervals ``(start_s, end_s)`` between consecutive samples longer than ``min_gap_s``."""
        if len(self) < 2:
            return []
        dt = np.diff(self.t_s)
        idx = np.flatnonzero(dt > min_gap_s)
        return [(float(self.t_s[i]), float(self.t_s[i + 1])) for i in idx]


@dataclass(frozen=True)
class GroundTruth:
    """Optional ground truth carried by a recording.

    Attributes
    ----------
    waypoints_t_s, waypoints_xy_m : ndarray or None
        Waypoint times (n,) and positions (n, 2), metres, x east, y north.
    step_times_s : ndarray or None
        Time of every true step (Oxford foot switches / validation column 6).
    step_count : int or None
        True step total (from ``step_times_s`` or a stats table).
    """

    waypoints_t_s: np.ndarray | None = None
    waypoints_xy_m: np.ndarray | None = None
    step_times_s: np.ndarray | None = None
    step_count: int | None = None

    @property
    def kinds(self) -> tuple[str, ...]:
        """Names of the truth that is present, e.g. ``("waypoints", "steps")``."""
        out = []
        if self.waypoints_t_s is not None and len(self.waypoints_t_s):
            out.append("waypoints")
        if self.step_times_s is not None or self.step_count is not None:
            out.append("steps")
        return tuple(out)


@dataclass(frozen=True)
class Recording:
    """A phone recording: sensors on one clock, optional ground truth, where it came from.

    Attributes
    ----------
    sensors : Mapping[str, SensorSeries]
        Keyed by the sensor names of this module (``ACCELEROMETER`` ...).
    format : str
        Name of the loader that produced it (``"ilc"``, ``"sensor_logger"`` ...).
    source : str
        Path it was loaded from ("" for synthetic recordings).
    truth : GroundTruth
        Empty when the file carries none.
    meta : Mapping[str, str]
        Free-form device/app facts (model, app version ...).
    """

    sensors: Mapping[str, SensorSeries]
    format: str = "unknown"
    source: str = ""
    truth: GroundTruth = field(default_factory=GroundTruth)
    meta: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "sensors", MappingProxyType(dict(self.sensors)))
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    def has(self, name: str) -> bool:
        return name in self.sensors and len(self.sensors[name]) > 0

    def get(self, name: str) -> SensorSeries | None:
        return self.sensors.get(name)

    @property
    def t_start_s(self) -> float:
        return min(float(s.t_s[0]) for s in self.sensors.values() if len(s))

    @property
    def t_end_s(self) -> float:
        return max(float(s.t_s[-1]) for s in self.sensors.values() if len(s))

    @property
    def duration_s(self) -> float:
        return self.t_end_s - self.t_start_s

    def specific_force(self) -> SensorSeries | None:
        """Acceleration *with* gravity: the accelerometer, else linear acceleration + gravity
        (sampled on the linear-acceleration clock), else ``None``."""
        if self.has(ACCELEROMETER):
            return self.sensors[ACCELEROMETER]
        if self.has(LINEAR_ACCELERATION) and self.has(GRAVITY):
            lin, g = self.sensors[LINEAR_ACCELERATION], self.sensors[GRAVITY]
            gi = np.column_stack([np.interp(lin.t_s, g.t_s, g.values[:, k]) for k in range(3)])
            return SensorSeries(lin.t_s, lin.values + gi)
        return None
