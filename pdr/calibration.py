"""Automatic stride-profile calibration from recordings with ground truth (Section IV-C.1).

The paper's profile-creation mode has the walker cover laps of known distance ``D`` at several
speeds; each lap gives a row ``s = D / n``.  Any walk whose length is known gives such rows, so a
profile can be fitted from recordings that already carry ground truth:

* **Waypoints** (ILC ``TYPE_WAYPOINT``, GetSensorData ``POSI``): every segment between
  consecutive waypoints is a lap of length ``D_k = |P_{k+1} − P_k|`` walked in the ``n_k`` steps
  detected between the two waypoint times, at the mean detected cadence ``f_k`` of those steps;
  its walking time is ``T_k = n_k / f_k`` (standing time is not walking time).
  A segment is used when ``D_k ≥ min_segment_m`` and ``n_k ≥ min_steps``; with
  ``max_heading_std_deg`` given, only when the walker also went straight (the circular std of the
  step headings ≤ ``max_heading_std_deg``; a curved walk is longer than its chord).
* **GPS tracks** (Sensor Logger ``Location.csv``, ``meta["truth_source"] == "gps"``; the end of
  Section IV-C.1: "find a set of straight line segments from the GPS traces"): the fixes are
  ~1 Hz and carry metres of noise, so consecutive fixes (~1.3 m apart) are no laps, and summing
  them would add the jitter to the length.  :func:`straight_gps_segments` averages the track over
  ``gps_smooth_s`` (5 s), splits it with Douglas–Peucker at ``gps_tolerance_m`` (every fix of a piece within that distance of its chord:
  the walker went straight, corners become split points), drops pieces along which the walker
  went back more than ``gps_tolerance_m`` (out and back, or jitter while standing), and keeps
  those with a chord ≥ ``gps_min_segment_m``, measured half a window inside the piece's ends
  (the average cuts corners).  Each kept piece is a lap of its *chord* length —
  only the two end fixes' errors enter it, which average out over the pool, where the path
  length of noisy fixes is biased long.  Steps outside the kept pieces (corners, the start
  before the first good fix) are not used.
* **A walk of known length** (``distance_m``): the whole recording is one lap.

Laps are then pooled by cadence into at most ``max_rows`` rows (3, like the paper's three speeds)
of about equal distance, each at least ``min_row_m`` long, summing ``D``, ``n`` and ``T``: one
short segment is ±1 step (±15 % for 5 m), a pool of them is not.

Which segments.  By default every segment is used (``max_heading_std_deg=None``): the profile
then measures metres *of waypoint polyline* per step, the same quantity the path is later judged
by, including the corners and the wandering between waypoints.  Keeping only straight segments
gives longer strides than the whole walks show (on the ILC site2/F4 walks +4.7 %, +10.0 % and
+7.1 % median distance error over the held-out polylines of the two halves and leave-one-out,
against +1.1 %, +7.3 % and +4.7 % with every segment; ``benchmarks/bench_pdr_ilc.py``).
The waypoint polyline is a lower bound of the distance walked when the walker wandered between
waypoints, so a profile fitted from it is slightly short of the true stride in that case.

Cadence.  Each lap's cadence ``f_k`` is the mean of the steps' cadence after the same running
median over ``smooth_steps`` steps that :func:`pdr.pipeline.stride_per_step` applies before it
looks the stride up, so the profile is fitted and used at the same cadence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from .errors import DataError, ProfileError, warn
from .recording import Recording
from .stride import STRIDE_MAX_M, STRIDE_MIN_M, StrideProfile, StrideRow, static_stride_m


@dataclass(frozen=True)
class Lap:
    """One calibration lap before pooling: ``distance_m`` in ``steps`` at ``cadence_hz``."""

    distance_m: float
    steps: int
    cadence_hz: float
    source: str = ""

    @property
    def walking_time_s(self) -> float:
        return self.steps / self.cadence_hz


@dataclass(frozen=True)
class CalibrationReport:
    """What the calibration used and skipped."""

    laps: tuple[Lap, ...]
    skipped_short: int = 0
    skipped_curved: int = 0
    skipped_few_steps: int = 0


def laps_from_waypoints(step_t_s, cadence_hz, waypoints_t_s, waypoints_xy_m, step_heading_rad=None, *,
                        min_segment_m: float = 3.0, min_steps: int = 3, max_heading_std_deg: float | None = 20.0,
                        source: str = "") -> tuple[list[Lap], dict]:
    """Laps from the segments between consecutive waypoints (see the module notes).

    ``max_heading_std_deg=None`` (or no ``step_heading_rad``) keeps curved segments too.
    Returns the laps and counts of skipped segments (``short``, ``curved``, ``few_steps``).
    """
    if max_heading_std_deg is not None and not (math.isfinite(max_heading_std_deg) and max_heading_std_deg > 0):
        raise ValueError(f"max_heading_std_deg must be None or > 0 degrees, got {max_heading_std_deg!r}")
    t = np.asarray(step_t_s, float)
    f = np.asarray(cadence_hz, float)
    wt = np.asarray(waypoints_t_s, float)
    wxy = np.asarray(waypoints_xy_m, float).reshape(-1, 2)
    h = None if step_heading_rad is None else np.asarray(step_heading_rad, float)
    skipped = {"short": 0, "curved": 0, "few_steps": 0}
    laps = []
    for k in range(len(wt) - 1):
        d = float(np.hypot(*(wxy[k + 1] - wxy[k])))
        if d < min_segment_m:
            skipped["short"] += 1
            continue
        m = (t >= wt[k]) & (t < wt[k + 1])
        n = int(m.sum())
        if n < min_steps or not np.isfinite(f[m]).any():
            skipped["few_steps"] += 1
            continue
        if h is not None and max_heading_std_deg is not None:
            r = np.hypot(np.sin(h[m]).mean(), np.cos(h[m]).mean())
            if math.degrees(math.sqrt(-2 * math.log(max(min(r, 1.0), 1e-12)))) > max_heading_std_deg:
                skipped["curved"] += 1
                continue
        laps.append(Lap(d, n, float(np.nanmean(f[m])), source))
    return laps, skipped


def douglas_peucker(xy_m, tolerance_m: float) -> np.ndarray:
    """Indices of the vertices Douglas–Peucker keeps of the polyline ``xy_m`` (n, 2).

    Every dropped point lies within ``tolerance_m`` of the segment between the kept vertices
    around it (distance to the segment, not the infinite line).  Iterative (no recursion limit).
    """
    xy = np.asarray(xy_m, float).reshape(-1, 2)
    n = len(xy)
    if n <= 2:
        return np.arange(n)
    keep = np.zeros(n, bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, ab, p = xy[i], xy[j] - xy[i], xy[i + 1:j]
        l2 = float(ab @ ab)
        u = np.clip((p - a) @ ab / l2, 0.0, 1.0) if l2 > 0 else np.zeros(len(p))
        d = np.hypot(*(p - (a + u[:, None] * ab)).T)
        k = int(np.argmax(d))
        if d[k] > tolerance_m:
            m = i + 1 + k
            keep[m] = True
            stack += [(i, m), (m, j)]
    return np.flatnonzero(keep)


def smooth_track(t_s, xy_m, window_s: float) -> np.ndarray:
    """Centred moving average of positions over ``±window_s / 2`` seconds (irregular times)."""
    t = np.asarray(t_s, float)
    xy = np.asarray(xy_m, float).reshape(-1, 2)
    if window_s <= 0 or len(t) < 3:
        return xy.copy()
    c = np.vstack([np.zeros((1, 2)), np.cumsum(xy, axis=0)])
    lo = np.searchsorted(t, t - 0.5 * window_s, side="left")
    hi = np.searchsorted(t, t + 0.5 * window_s, side="right")
    return (c[hi] - c[lo]) / (hi - lo)[:, None]


def straight_gps_segments(t_s, xy_m, *, tolerance_m: float = 3.0, min_length_m: float = 25.0,
                          smooth_s: float = 5.0) -> tuple[np.ndarray, np.ndarray, dict]:
    """Straight pieces of a GPS track: ``(t_ab_s (k, 2), length_m (k,), skipped)``.

    The track (times ``t_s``, positions ``xy_m`` in metres) is first averaged over ``smooth_s``
    seconds (:func:`smooth_track`; fix-to-fix jitter would otherwise exceed the tolerance and
    split straight lines; on a straight line the average is unbiased), then split at the Douglas–Peucker
    vertices of tolerance ``tolerance_m``; a piece is kept when its chord
    ``D = |P_b − P_a| ≥ min_length_m`` and no fix in it falls back along the chord by more than
    ``tolerance_m`` (``max(cummax(u) − u) ≤ tolerance_m`` with ``u`` the projection on the chord).
    ``skipped`` counts pieces dropped as ``short`` and ``back`` (went back).
    """
    if not (math.isfinite(tolerance_m) and tolerance_m > 0):
        raise ValueError(f"tolerance_m must be > 0 metres, got {tolerance_m!r}")
    if not (math.isfinite(min_length_m) and min_length_m > 0):
        raise ValueError(f"min_length_m must be > 0 metres, got {min_length_m!r}")
    t = np.asarray(t_s, float)
    xy = np.asarray(xy_m, float).reshape(-1, 2)
    if len(t) != len(xy):
        raise ValueError(f"t_s has {len(t)} times but xy_m {len(xy)} positions")
    if not (math.isfinite(smooth_s) and 0 <= smooth_s <= 60):
        raise ValueError(f"smooth_s must be in [0, 60] seconds, got {smooth_s!r}")
    xy = smooth_track(t, xy, smooth_s)
    v = douglas_peucker(xy, tolerance_m)
    ab, lengths, skipped = [], [], {"short": 0, "back": 0}
    half_s = 0.5 * smooth_s
    for i, j in zip(v[:-1], v[1:]):
        # the average cuts the corners at the piece's ends: measure between the smoothed positions
        # half a window inside them (on the straight, where the average is unbiased)
        ta, tb = t[i] + half_s, t[j] - half_s
        if tb <= ta:
            skipped["short"] += 1
            continue
        pa = np.array([np.interp(ta, t, xy[:, k]) for k in range(2)])
        pb = np.array([np.interp(tb, t, xy[:, k]) for k in range(2)])
        chord = pb - pa
        d = float(np.hypot(*chord))
        if d < min_length_m:
            skipped["short"] += 1
            continue
        u = (xy[i:j + 1] - pa) @ (chord / d)
        if float(np.max(np.maximum.accumulate(u) - u)) > tolerance_m:
            skipped["back"] += 1
            continue
        ab.append((ta, tb))
        lengths.append(d)
    return np.asarray(ab, float).reshape(-1, 2), np.asarray(lengths, float), skipped


MIN_ROW_CADENCE_GAP_HZ = 0.1  # pool_laps: rows nearer in cadence than this are one row


def pool_laps(laps, max_rows: int = 3, min_row_m: float = 20.0,
              min_cadence_gap_hz: float = MIN_ROW_CADENCE_GAP_HZ) -> list[StrideRow]:
    """Pool laps into at most ``max_rows`` profile rows of increasing cadence.

    The laps, sorted by cadence, are cut into groups of about equal total distance (so each row
    rests on as much walking as the others); a group shorter than ``min_row_m`` is merged into its
    neighbour, and so are neighbours whose cadences (Σ steps / Σ time) are less than
    ``min_cadence_gap_hz`` apart: the slope between two rows of one pace is the strides' noise, and
    the profile extends it beyond them (an audit's 200 m walk at one pace made rows at 1.79 / 1.79
    / 1.80 Hz and a curve from 0.54 m at 1.65 Hz to 0.91 m at 1.90 Hz, for a walker of 0.725 m).
    A row is (Σ distance, Σ steps, Σ walking time).
    """
    if not (isinstance(max_rows, int) and 1 <= max_rows <= 20):
        raise ValueError(f"max_rows must be an integer in [1, 20], got {max_rows!r}")
    if not (math.isfinite(min_row_m) and min_row_m >= 0):
        raise ValueError(f"min_row_m must be >= 0, got {min_row_m!r}")
    laps = sorted(laps, key=lambda lp: lp.cadence_hz)
    if not laps:
        return []
    total = sum(lp.distance_m for lp in laps)
    n_rows = max(1, min(max_rows, int(total // max(min_row_m, 1e-9)) if min_row_m > 0 else max_rows, len(laps)))
    groups: list[list[Lap]] = [[] for _ in range(n_rows)]
    acc = 0.0
    for lp in laps:
        k = min(int((acc + 0.5 * lp.distance_m) / total * n_rows), n_rows - 1)
        groups[k].append(lp)
        acc += lp.distance_m
    groups = [g for g in groups if g]
    # merge short groups into a neighbour
    merged = True
    while merged and len(groups) > 1:
        merged = False
        for i, g in enumerate(groups):
            if sum(lp.distance_m for lp in g) < min_row_m:
                j = i - 1 if i == len(groups) - 1 else i + 1
                groups[j] = sorted(groups[j] + g, key=lambda lp: lp.cadence_hz)
                del groups[i]
                merged = True
                break

    def cadence(g):
        return sum(lp.steps for lp in g) / max(sum(lp.walking_time_s for lp in g), 1e-9)

    merged = True
    while merged and len(groups) > 1:  # one pace is one row
        merged = False
        for i in range(len(groups) - 1):
            if cadence(groups[i + 1]) - cadence(groups[i]) < min_cadence_gap_hz:
                groups[i] = sorted(groups[i] + groups[i + 1], key=lambda lp: lp.cadence_hz)
                del groups[i + 1]
                merged = True
                break
    return [StrideRow(round(sum(lp.distance_m for lp in g), 4), sum(lp.steps for lp in g),
                      round(sum(lp.walking_time_s for lp in g), 4)) for g in groups]


MIN_CALIBRATION_STEPS = 20  # profile_doubts: fewer steps in all than this make a stride of +-10 %
MAX_STATIC_RATIO = 1.4  # profile_doubts: a stride this far from the static stride of the walker's height


def profile_doubts(profile: StrideProfile, laps) -> list[str]:
    """What to warn of in a fitted profile (an audit of the calibration workflow found each made
    and used silently): too few steps in all (a 5 m walk: 6 steps, a stride 17 % long); laps of
    one pace only (one stride at every cadence); strides that fall as the cadence rises (no walker's
    do: walks of two people pooled); strides far from the static stride of the stored height (a
    known distance given wrong)."""
    out = []
    steps = sum(lp.steps for lp in laps)
    metres = sum(lp.distance_m for lp in laps)
    if steps < MIN_CALIBRATION_STEPS or metres < 20.0:
        out.append(f"the calibration rests on {steps} steps over {metres:.0f} m: a step more or less is a stride "
                   f"{100 / max(steps, 1):.0f} % off; walk at least {MIN_CALIBRATION_STEPS} steps (20 m) per pace")
    rows = sorted(profile.rows, key=lambda r: r.cadence_hz)
    if len(rows) == 1 and len(laps) > 1:
        out.append(f"the laps are of one pace ({rows[0].cadence_hz:.2f} Hz): the profile gives one stride, "
                   f"{rows[0].stride_m:.3f} m, at every cadence; walk laps at a slow and a fast pace too")
    for a, b in zip(rows, rows[1:]):
        if b.stride_m < 0.97 * a.stride_m:
            out.append(f"the stride falls from {a.stride_m:.3f} m at {a.cadence_hz:.2f} Hz to {b.stride_m:.3f} m at "
                       f"{b.cadence_hz:.2f} Hz, which no walker's does: are these walks of more than one person? "
                       "calibrate each walker on their own walks")
            break
    if profile.height_m is not None:
        ref = static_stride_m(profile.height_m, profile.sex)
        worst = max(rows, key=lambda r: abs(np.log(r.stride_m / ref)), default=None)
        if worst is not None and not (1 / MAX_STATIC_RATIO <= worst.stride_m / ref <= MAX_STATIC_RATIO):
            out.append(f"a stride of {worst.stride_m:.3f} m at {worst.cadence_hz:.2f} Hz is {worst.stride_m / ref:.1f} "
                       f"times the static stride of a {profile.height_m:g} m walker ({ref:.3f} m); check the "
                       "distances given (--distance-m) and the height")
    return out


def calibrate_profile(recordings: Iterable[Recording], *, distance_m: float | None = None, name: str = "user",
                      height_m=None, sex=None,
                      min_segment_m: float = 3.0, max_rows: int = 3, min_row_m: float = 20.0,
                      max_heading_std_deg: float | None = None, step_params=None,
                      smooth_steps: int = 9, gps: bool | None = None, gps_tolerance_m: float = 3.0,
                      gps_min_segment_m: float = 25.0, gps_min_row_m: float = 100.0,
                      gps_smooth_s: float = 5.0) -> tuple[StrideProfile, CalibrationReport]:
    """Fit a :class:`StrideProfile` from recordings (waypoint truth, or a known ``distance_m`` each).

    Parameters
    ----------
    recordings : iterable of Recording
    distance_m : float, optional
        Length of each walk when the recordings carry no waypoints (one lap per recording).
    name, height_m, sex :
        Stored in the profile.
    min_segment_m, max_rows, min_row_m :
        See :func:`laps_from_waypoints` and :func:`pool_laps`.
    max_heading_std_deg : float or None
        Keep only straight waypoint segments (circular std of the step headings at most this);
        ``None`` (default) keeps every segment, see the module notes.
    step_params : pdr.steps.StepParams, optional
    smooth_steps : int
        Running-median length (steps) of the cadence, as in :func:`pdr.pipeline.stride_per_step`.
    gps : bool or None
        Treat the waypoints as a GPS track (laps are its straight pieces, see the module notes);
        ``None`` (default): when ``rec.meta["truth_source"] == "gps"``.
    gps_tolerance_m, gps_min_segment_m, gps_smooth_s :
        ``tolerance_m``, ``min_length_m`` and ``smooth_s`` of :func:`straight_gps_segments`.  3 m is about the
        accuracy of a good fix (a drift slower than that stays inside a piece); 25 m makes one
        end-fix error of ~3 m worth ≈ 10 % of a piece, averaged down by the pooling.
    gps_min_row_m : float
        ``min_row_m`` when a recording's truth is GPS (the larger of the two is used): a row of
        ``k`` pieces totalling ``D`` metres carries ≈ σ·√(2k)/D of end-fix error (σ ≈ 3 m), ≈ 6 % at
        100 m in 4 pieces; rows of 20 m would give the profile a slope made of GPS noise.  On
        the sensorlogger-eth walk (held-out half, PDR vs its straight GPS pieces) 20 m rows gave
        +0.2 % / −10.9 % (A→B / B→A; B's two-row slope extrapolated to A's slower cadence),
        100 m rows −4.8 % / +6.6 % (``benchmarks/bench_pdr_gps.py``).

    Raises
    ------
    DataError
        A recording has neither waypoints nor a given distance, ``distance_m`` in its detected steps is
        not a plausible stride, or no usable segment was found.
    ProfileError
        A pooled row is implausible (e.g. a stride beyond 2.5 m).
    """
    from .heading import estimate_heading
    from .recording import GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR
    from .pipeline import smooth_cadence
    from .steps import detect_steps_in

    if not (isinstance(smooth_steps, int) and 1 <= smooth_steps <= 101):
        raise ValueError(f"smooth_steps must be an integer in [1, 101], got {smooth_steps!r}")
    if not (math.isfinite(gps_min_row_m) and gps_min_row_m >= 0):
        raise ValueError(f"gps_min_row_m must be >= 0 metres, got {gps_min_row_m!r}")
    all_laps: list[Lap] = []
    any_gps = False
    skipped = {"short": 0, "curved": 0, "few_steps": 0}
    for rec in recordings:
        src = rec.source or None
        steps = detect_steps_in(rec, step_params)
        if len(steps.t_s) == 0:
            raise DataError("no steps detected; calibration needs a walk", src)
        if distance_m is not None:
            if not (math.isfinite(distance_m) and distance_m > 0):
                raise ValueError(f"distance_m must be > 0, got {distance_m!r}")
            stride = float(distance_m) / len(steps.t_s)
            if not STRIDE_MIN_M <= stride <= STRIDE_MAX_M:
                # one lap per recording: say which walk does not fit the distance (a pooled row would not)
                raise DataError(f"{distance_m:g} m in the {len(steps.t_s)} steps detected here is a stride of "
                                f"{stride:.2f} m, outside the plausible {STRIDE_MIN_M:g}-{STRIDE_MAX_M:g} m; "
                                f"--distance-m must be the length of each walk given (calibrate walks of other "
                                f"lengths separately)", src)
            cad = float(np.nanmedian(smooth_cadence(steps.cadence_hz, smooth_steps)))
            all_laps.append(Lap(float(distance_m), len(steps.t_s), cad, rec.source))
            continue
        tr = rec.truth
        if tr.waypoints_t_s is None or len(tr.waypoints_t_s) < 2:
            raise DataError("the recording has no waypoint ground truth; give the walked distance with "
                            "--distance-m D", src)
        h = None
        if max_heading_std_deg is not None and any(rec.has(n) for n in (GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR)):
            h = estimate_heading(rec).at(steps.t_s)
        cad = smooth_cadence(steps.cadence_hz, smooth_steps)
        is_gps = (rec.meta.get("truth_source") == "gps") if gps is None else bool(gps)
        if is_gps:
            any_gps = True
            ab, seg_m, sk_gps = straight_gps_segments(tr.waypoints_t_s, tr.waypoints_xy_m,
                                                      tolerance_m=gps_tolerance_m, min_length_m=gps_min_segment_m,
                                                      smooth_s=gps_smooth_s)
            skipped["short"] += sk_gps["short"]
            skipped["curved"] += sk_gps["back"]
            for (ta, tb), d in zip(ab, seg_m):
                laps, sk = laps_from_waypoints(steps.t_s, cad, [ta, tb], [[0.0, 0.0], [d, 0.0]], h,
                                               min_segment_m=min(min_segment_m, gps_min_segment_m),
                                               max_heading_std_deg=max_heading_std_deg, source=rec.source)
                all_laps.extend(laps)
                for k in skipped:
                    skipped[k] += sk[k]
            continue
        laps, sk = laps_from_waypoints(steps.t_s, cad, tr.waypoints_t_s, tr.waypoints_xy_m, h,
                                       min_segment_m=min_segment_m, max_heading_std_deg=max_heading_std_deg,
                                       source=rec.source)
        all_laps.extend(laps)
        for k in skipped:
            skipped[k] += sk[k]
    if not all_laps:
        raise DataError(f"no usable segment of ≥ {min_segment_m:g} m between waypoints (GPS: straight pieces "
                        f"of ≥ {gps_min_segment_m:g} m) "
                        f"({skipped['short']} short, {skipped['curved']} curved, {skipped['few_steps']} with "
                        "too few steps); record longer straight walks or use --distance-m")
    try:
        rows = pool_laps(all_laps, max_rows, max(min_row_m, gps_min_row_m) if any_gps else min_row_m)
    except ProfileError as e:
        raise ProfileError(f"the calibration gives an implausible profile row: {e.message}") from None
    profile = StrideProfile(name=name, height_m=height_m, sex=sex, rows=tuple(rows))
    for text in profile_doubts(profile, all_laps):
        warn(text)
    return profile, CalibrationReport(tuple(all_laps), skipped["short"], skipped["curved"], skipped["few_steps"])
