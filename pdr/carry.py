"""Changes of carry: a phone moved from the hand to a pocket (or back) in the middle of a walk.

The heading's carrying decisions — which device axis points forward (:func:`pdr.heading._pick_axis`),
whether the walking direction comes from the gait and which gait offset
(:mod:`pdr.walking_direction`) — are made from the whole recording's mean "up" (gravity in the
device frame).  A recording whose first half is hand-held and second half in a pocket gets one
decision, wrong for one half: synthetic walks ended 36 % (hand → pocket) to 64 % (pocket → hand)
of their length off, against 0.5 % for either half alone.

A change of carry turns gravity in the device frame for good.  With ``u(t)`` the unit up vector
(the accelerometer averaged over ``smooth_s``), the change at ``t`` is the angle between the mean
of ``u`` over the ``window_s`` before ``t`` and over the ``window_s`` after it,

    θ(t) = ∠( ū[t − W, t), ū(t, t + W] ),

and a change is a local maximum of ``θ`` above ``min_angle_deg`` whose two windows are each steady
(the resultant length of ``u`` over each at least ``min_steadiness``: a phone swinging in the hand
turns gravity back and forth, not for good), at least ``min_part_s`` from the recording's ends and
from the previous change.  :func:`pdr.pipeline.run_pdr` then estimates the heading of each part
on its own (:func:`estimate_heading_by_part`).

``min_angle_deg`` is 20°: a phone moved from the hand into a bag turns gravity in its frame by
only 22° (and rotates 30° about it, which the heading of one part for both halves got wrong: 21 %
of the walk off); with 40° that change went unseen.  No real recording in ../shared (26 ILC walks,
the Sensor Logger walk, the Oxford recordings) is cut at 20°, and a walk in one carry all along
is not (tests/test_carry.py).
"""

from __future__ import annotations

import math

import numpy as np

from .recording import Recording, SensorSeries

__all__ = ["carry_changes", "estimate_heading_by_part", "split_recording"]


def carry_changes(t_s: np.ndarray, accel_mps2: np.ndarray, *, fs_hz: float = 10.0, smooth_s: float = 2.0,
                  window_s: float = 10.0, min_angle_deg: float = 20.0, min_steadiness: float = 0.9,
                  min_part_s: float = 20.0) -> np.ndarray:
    """Times (s) where the phone's carry changed (module notes), in order; empty when none.

    Parameters
    ----------
    t_s, accel_mps2 : (n,), (n, 3)
        The accelerometer with gravity (device frame), any rate.
    fs_hz : float
        Rate of the grid ``u`` is read on.
    smooth_s, window_s : float
        The moving mean that makes ``u`` (gravity), and ``W``, the windows either side.
    min_angle_deg, min_steadiness, min_part_s : float
        A change turns ``u`` by at least this angle between steady windows, and leaves parts at
        least this long.
    """
    for name, v, lo in (("fs_hz", fs_hz, 0.5), ("smooth_s", smooth_s, 0.1), ("window_s", window_s, 1.0),
                        ("min_part_s", min_part_s, 1.0)):
        if not (math.isfinite(v) and v >= lo):
            raise ValueError(f"{name} = {v!r} must be >= {lo}")
    if not (0.0 < min_angle_deg < 180.0 and 0.0 < min_steadiness <= 1.0):
        raise ValueError(f"min_angle_deg = {min_angle_deg!r} must be in (0, 180) and min_steadiness = "
                         f"{min_steadiness!r} in (0, 1]")
    t = np.asarray(t_s, float).reshape(-1)
    a = np.asarray(accel_mps2, float).reshape(-1, 3)
    if t.size < 4 or t[-1] - t[0] < 2 * min_part_s:
        return np.zeros(0)
    grid = np.arange(t[0], t[-1], 1.0 / fs_hz)
    g = np.column_stack([np.interp(grid, t, a[:, k]) for k in range(3)])
    k = max(1, int(round(smooth_s * fs_hz)))
    g = np.column_stack([np.convolve(np.pad(g[:, j], (k // 2, k - 1 - k // 2), mode="edge"), np.ones(k) / k, mode="valid")
                         for j in range(3)])
    u = g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-9)
    w = int(round(window_s * fs_hz))
    n = len(grid)
    c = np.vstack([np.zeros((1, 3)), np.cumsum(u, axis=0)])
    i = np.arange(w, n - w)
    if i.size == 0:
        return np.zeros(0)
    before = (c[i] - c[i - w]) / w  # mean of u[i - w : i]
    after = (c[i + 1 + w] - c[i + 1]) / w  # mean of u[i + 1 : i + 1 + w]
    r_b, r_a = np.linalg.norm(before, axis=1), np.linalg.norm(after, axis=1)
    cos = np.sum(before * after, axis=1) / np.maximum(r_b * r_a, 1e-12)
    theta = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    ok = (theta >= min_angle_deg) & (r_b >= min_steadiness) & (r_a >= min_steadiness)
    out: list[float] = []
    for j in np.argsort(-np.where(ok, theta, -1.0)):
        if not ok[j]:
            break
        tj = float(grid[i[j]])
        if tj - t[0] < min_part_s or t[-1] - tj < min_part_s or any(abs(tj - x) < min_part_s for x in out):
            continue
        out.append(tj)
    return np.array(sorted(out))


def split_recording(recording: Recording, t_cut_s: np.ndarray) -> list[Recording]:
    """The recording cut at the times ``t_cut_s`` into consecutive parts (each sensor's samples in
    ``[cut_k, cut_{k+1})``), with the recording's format, source and meta."""
    edges = np.r_[-np.inf, np.sort(np.asarray(t_cut_s, float)), np.inf]
    parts = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sensors = {}
        for name, s in recording.sensors.items():
            sel = (s.t_s >= lo) & (s.t_s < hi)
            if sel.any():
                sensors[name] = SensorSeries(s.t_s[sel], s.values[sel])
        parts.append(Recording(sensors, format=recording.format, source=recording.source, meta=recording.meta))
    return parts


def estimate_heading_by_part(recording: Recording, t_cut_s: np.ndarray, source: str = "auto", **options):
    """:func:`pdr.heading.estimate_heading` of each part of the recording between the carry
    changes ``t_cut_s`` on its own (its own forward axis, gait offset and anchoring), joined into
    one :class:`~pdr.heading.Heading` (``placement``: the parts', joined by ``→``).  Only with an
    absolute heading (magnetometer or rotation vector): the gyroscope alone would restart each part
    from north.  A part too short for a heading raises :class:`~pdr.errors.DataError`, as the whole
    would."""
    from .heading import Heading, estimate_heading, hard_iron_of, without_hard_iron

    iron = None
    if options.get("hard_iron", "auto") == "auto":  # the phone's offset: one fit over the whole walk
        iron = hard_iron_of(recording, **{k: options[k] for k in ("fs_hz", "fusion_hz", "gravity_cutoff_hz") if k in options})
        if iron is not None and iron.accepted:
            recording = without_hard_iron(recording, iron)
        options = {**options, "hard_iron": "off"}
    parts = [estimate_heading(r, source, **options) for r in split_recording(recording, t_cut_s)]
    cat = {}
    for name in ("t_s", "heading_rad", "sigma_rad"):
        cat[name] = np.concatenate([getattr(h, name) for h in parts])
    for name in ("disturbed", "accepted", "walking_offset_rad"):
        if all(getattr(h, name) is None for h in parts):
            cat[name] = None
        else:
            fill = np.nan if name == "walking_offset_rad" else False
            cat[name] = np.concatenate([getattr(h, name) if getattr(h, name) is not None else np.full(len(h.t_s), fill)
                                        for h in parts])
    sources = list(dict.fromkeys(h.source for h in parts))
    placements = [h.placement or "?" for h in parts]
    return Heading(cat["t_s"], cat["heading_rad"], cat["sigma_rad"], "/".join(sources), cat["disturbed"], cat["accepted"],
                   " → ".join(placements), cat["walking_offset_rad"], iron)
