"""Reading what the user typed: numbers with units, checked against a plausible range.

Every problem becomes a :class:`FieldError` whose message says what is wrong and what to type
instead; the app shows it inline beside the field.  No arithmetic beyond unit conversion lives
here (the maths is in :mod:`pdr.stride`).
"""

from __future__ import annotations

import math
import re

from pdr.stride import FT_M, MPH_MPS


class FieldError(ValueError):
    """A field's text cannot be used.  ``field`` names it, ``message`` says what to fix."""

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")


_NUMBER = re.compile(r"^\s*([+-]?(?:\d+(?:[.,]\d*)?|[.,]\d+)(?:[eE][+-]?\d+)?)\s*([a-zA-Z/]*)\s*$")


def _split(text: str, field: str, hint: str) -> tuple[float, str]:
    m = _NUMBER.match(text or "")
    if not m:
        if not (text or "").strip():
            raise FieldError(field, f"is empty; {hint}")
        raise FieldError(field, f"{text.strip()!r} is not a number; {hint}")
    value = float(m.group(1).replace(",", "."))
    if not math.isfinite(value):
        raise FieldError(field, f"{text.strip()!r} is not a finite number")
    return value, m.group(2).lower()


def parse_number(text: str, field: str, unit: str, lo: float, hi: float) -> float:
    """A plain number in ``unit`` within ``[lo, hi]`` (a trailing ``unit`` is accepted)."""
    value, suffix = _split(text, field, f"type a number of {unit}")
    if suffix not in ("", unit.lower()):
        raise FieldError(field, f"{text.strip()!r} is not a number of {unit}; type digits only")
    if not lo <= value <= hi:
        raise FieldError(field, f"{value:g} {unit} is outside [{lo:g}, {hi:g}] {unit}")
    return value


def parse_steps(text: str, lo: int = 1, hi: int = 100_000) -> int:
    """A whole, positive step count."""
    value, suffix = _split(text, "steps", "type the number of steps, e.g. 127")
    if suffix not in ("", "steps", "step"):
        raise FieldError("steps", f"unknown unit {suffix!r}; type the number of steps")
    if not float(value).is_integer():
        raise FieldError("steps", f"{value:g} is not a whole number of steps")
    if value < lo:
        raise FieldError("steps", f"{value:g} steps: a lap needs at least {lo} step; count again")
    if value > hi:
        raise FieldError("steps", f"{value:g} steps is absurd for one lap (at most {hi}); count again")
    return int(value)


def parse_height_m(text: str) -> float | None:
    """Height in metres; ``"5.83 ft"`` and ``"170 cm"`` are converted; empty means unknown."""
    if not (text or "").strip():
        return None
    value, suffix = _split(text, "height", "type metres, e.g. 1.70 (or 5.83 ft, 170 cm)")
    if suffix in ("", "m"):
        height_m = value
    elif suffix in ("ft", "feet"):
        height_m = value * FT_M
    elif suffix == "cm":
        height_m = value / 100.0
    else:
        raise FieldError("height", f"unknown unit {suffix!r}; give metres (1.70), feet (5.83 ft) or cm")
    if not 0.5 <= height_m <= 2.5:
        raise FieldError("height", f"{height_m:.2f} m is not a walker's height; give metres, e.g. 1.70")
    return height_m


def parse_speed_mps(text: str) -> float:
    """A custom walking speed: mph by default, or with ``m/s`` / ``km/h``; 0.2-12 m/s."""
    value, suffix = _split(text, "speed", "type mph, e.g. 3.5 (or 1.5 m/s)")
    if suffix in ("", "mph"):
        speed_mps = value * MPH_MPS
    elif suffix in ("m/s", "mps"):
        speed_mps = value
    elif suffix in ("km/h", "kmh", "kph"):
        speed_mps = value / 3.6
    else:
        raise FieldError("speed", f"unknown unit {suffix!r}; give mph (3.5), m/s (1.5 m/s) or km/h")
    if not 0.2 <= speed_mps <= 12.0:
        raise FieldError("speed", f"{speed_mps:.2f} m/s is not a walking or running speed (0.2-12 m/s)")
    return speed_mps
