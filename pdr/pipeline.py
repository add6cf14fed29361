"""Dead reckoning of one recording, composed from the stages (Section IV-C); composition only.

    recording -> check_step_detectable -> steps (pdr.steps) -> stride per step (pdr.stride)
              -> heading (pdr.heading) -> turns (pdr.turns, Eq. 4) -> track + displacement
                 events every cell_m (pdr.tracker)
              [-> map matching on a walkable mask (pdr.map_matching), when one is given]

Conventions: x east, y north, metres, from (0, 0) at the recording's first sample; headings
clockwise from north; times on the recording's own clock.  With a walkable mask the track is in
the floor plan's frame, from ``start_xy_m`` (``PdrResult.frame == "floorplan"``).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from .errors import DataError, warn
from .carry import estimate_heading_by_part
from .stairs import STAIR_TREAD_M
from .heading import HEADING_NEEDS, Heading, estimate_heading
from .map_matching import MatchedTrack, WalkableMask, map_match
from .recording import GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR, Recording
from .steps import StepParams, Steps, detect_steps_in
from .stride import StrideProfile, static_stride_m
from .tracker import Track, _step_q, displacement_events, track_steps
from .turns import TurnParams, Turns, detect_turns, snap_heading

#: Independent map-matching runs averaged by :func:`run_pdr` (``map_match(..., n_runs=...)``):
#: ILC site2/F4 leave-one-out, length-weighted heading error per segment, means over base seeds:
#: 1 run 7.20° (48 seeds), 4 runs 6.90° (12), 8 runs 6.81° (6); time ∝ runs.
MAP_N_RUNS = 4


@dataclass(frozen=True)
class PdrResult:
    """Everything the dead reckoning of one recording produced.

    Attributes
    ----------
    steps : Steps
    stride_m, speed_mps : ndarray (n,)
        Stride and walking speed (stride × cadence) of each step.
    step_heading_rad : ndarray (n,)
        Walking heading used for each step (snapped when corridor directions were given).
    heading : Heading or None
        The heading series (``None`` when the recording has no heading sensor; then every step
        points north and only the distance is meaningful).
    turns : Turns
    track : Track
    displacements : list[pdr.displacement.Displacement]
    distance_m : float
        Path length walked, Σ stride.
    cadence_hz : float or None
        Median step frequency (``None`` without steps).
    stride_source : str
        ``"profile"`` or ``"static"``.
    frame : str
        ``"start"``: the track starts at (0, 0); ``"floorplan"``: it was map-matched and is in the
        floor plan's frame, starting at ``start_xy_m``.
    map_matched : MatchedTrack or None
        The particle filter's output when map-matched (heading offset, stride scale, recoveries).
        Then ``track``, ``displacements``, ``stride_m``, ``speed_mps``, ``step_heading_rad`` and
        ``distance_m`` are the matched ones.
    dead_reckoned : Track or None
        When map-matched: the plain dead-reckoned track (from (0, 0)) it started from.
    on_stairs : ndarray (n,) of bool or None
        Steps on stairs by the barometer (:mod:`pdr.stairs`; their stride is one tread,
        :data:`pdr.stairs.STAIR_TREAD_M`), None without a barometer.
    climb_m : tuple (up, down) or None
        Metres climbed and descended on those stairs (the barometer's altitude change over them).
    """

    steps: Steps
    stride_m: np.ndarray
    speed_mps: np.ndarray
    step_heading_rad: np.ndarray
    heading: Heading | None
    turns: Turns
    track: Track
    displacements: list = field(default_factory=list)
    distance_m: float = 0.0
    cadence_hz: float | None = None
    stride_source: str = "static"
    frame: str = "start"
    map_matched: MatchedTrack | None = None
    dead_reckoned: Track | None = None
    on_stairs: np.ndarray | None = None
    climb_m: tuple[float, float] | None = None


def smooth_cadence(cadence_hz: np.ndarray, n_steps: int = 9) -> np.ndarray:
    """Running median of the step cadence over ``n_steps`` steps (edges held; NaNs ignored)."""
    c = np.asarray(cadence_hz, float)
    if n_steps <= 1 or c.size < 3:
        return c
    half = n_steps // 2
    win = np.lib.stride_tricks.sliding_window_view(np.pad(c, half, mode="edge"), 2 * half + 1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN window stays NaN
        return np.nanmedian(win, axis=1)


def stride_per_step(cadence_hz: np.ndarray, profile: StrideProfile | None, height_m=None, sex=None, *,
                    smooth_steps: int = 9) -> tuple[np.ndarray, str]:
    """Stride of each step: the profile at the step's cadence (a running median over
    ``smooth_steps`` steps, since a steep profile would amplify step-to-step rhythm noise), else
    the static stride."""
    cadence_hz = np.asarray(cadence_hz, float)
    if profile is not None and profile.rows:
        f = smooth_cadence(cadence_hz, smooth_steps)
        s = np.asarray(profile.stride_at_cadence(f), float).reshape(cadence_hz.shape)
        # a step whose cadence is unknown gets the profile's stride at the median cadence
        bad = ~np.isfinite(s)
        if bad.any():
            med = np.nanmedian(cadence_hz) if np.isfinite(cadence_hz).any() else 1.8
            s[bad] = float(profile.stride_at_cadence(med))
        return s, "profile"
    if profile is not None:
        height_m = profile.height_m if height_m is None else height_m
        sex = profile.sex if sex is None else sex
    return np.full(cadence_hz.shape, static_stride_m(height_m, sex)), "static"


def run_pdr(recording: Recording, profile: StrideProfile | None = None, *, height_m: float | None = None,
            sex: str | None = None, cell_m: float = 2.0, step_params: StepParams | None = None,
            heading_source: str = "auto", heading_options: dict | None = None,
            turn_params: TurnParams | None = None, corridor_dirs_deg=None, max_snap_deg: float = 20.0,
            stride_sigma_frac: float = 0.05, walkable: WalkableMask | None = None,
            start_xy_m=None, map_options: dict | None = None, split_carry: bool = True,
            use_barometer: bool = True) -> PdrResult:
    """Dead-reckon a recording.

    Parameters
    ----------
    recording : Recording
    profile : StrideProfile, optional
        The walker's stride profile; without rows (or without a profile) the static stride of
        ``height_m``/``sex`` (the paper's statistical stride) is used.
    height_m, sex : optional
        For the static stride.
    cell_m : float
        Path length between displacement events (the grid spacing, 2 m in the paper).
    step_params : StepParams, optional
    heading_source : str
        See :func:`pdr.heading.estimate_heading`; ``"auto"`` is the zero-phase gyro/absolute
        smoother for a recording, ``"fused"`` the causal Kalman filter.
    split_carry : bool
        Estimate the heading of each part on its own where the phone's carry changed
        (:mod:`pdr.carry`); False: one heading for the whole recording.
    use_barometer : bool
        Take the steps on stairs by the barometer as treads (:mod:`pdr.stairs`); False: every step
        is a level one.
    heading_options : dict, optional
        Further keyword arguments of :func:`pdr.heading.estimate_heading` (``forward_axis``,
        ``placement_offset_deg``, ``declination_deg``, ``params`` ...).  With ``walkable`` and
        the ``smoothed`` source, the map matcher is given the heading with ``slope_prior=True``
        (the gyroscope's shape; it estimates the offset itself) unless these options set
        ``slope_prior``; ``heading`` and ``dead_reckoned`` are the plain ones.
    turn_params : TurnParams, optional
        Eq. (4) window, guard ...
    corridor_dirs_deg : sequence of float, optional
        Snap step headings within ``max_snap_deg`` of these corridor directions.
    stride_sigma_frac : float
        Stride 1-σ for the tracker covariance.
    walkable : WalkableMask, optional
        Map-aided dead reckoning: constrain the walk to this walkable area with
        :func:`pdr.map_matching.map_match` (particle filter; walls are the only measurement, no
        position fixes).  Needs ``start_xy_m``.
    start_xy_m : (float, float), optional
        Where the walk starts on the mask (x east, y north, metres), at the recording's start.
    map_options : dict, optional
        Further keyword arguments of :func:`pdr.map_matching.map_match` (``n_particles``,
        ``heading_offset_sigma_deg``, ``seed`` ...).  ``n_runs`` defaults to
        :data:`MAP_N_RUNS` (4) here, not map_match's 1: the track is the mean of four
        independent filters (map_match's notes, *Ensemble*; on the ILC walks 0.3° less heading
        error on average than one filter, at four times the matching time).

    Raises
    ------
    DataError
        When steps cannot be detected from this recording (too short, too slow, no accelerometer).
    ValueError
        When ``walkable`` is given without ``start_xy_m`` (or the other way round), or the start
        is not walkable.
    """
    if (walkable is None) != (start_xy_m is None):
        raise ValueError("walkable and start_xy_m go together: give both for map-aided dead reckoning, or neither")
    try:
        from .quality import check_step_detectable
    except ImportError:  # pragma: no cover - quality is part of the package
        check_step_detectable = None
    if check_step_detectable is not None:
        from .quality import MIN_DURATION_S, step_signal

        sig = step_signal(recording)
        if sig is not None and 0 < sig[1].duration_s < MIN_DURATION_S:
            # too short to hold a walk, but a valid recording: no steps, said so, the work goes on
            warn(f"the {sig[0]} spans only {sig[1].duration_s:.2f} s, too short to hold a walk "
                 f"(step detection wants {MIN_DURATION_S:g} s): steps may be missed", recording.source or None)
            check_step_detectable(recording, min_duration_s=sig[1].duration_s)
        else:
            check_step_detectable(recording)
    steps = detect_steps_in(recording, step_params)
    gap_text = sensor_gap_warning(recording, steps, step_params or StepParams())
    if gap_text:
        warn(gap_text, recording.source or None)
    stride, stride_source = stride_per_step(steps.cadence_hz, profile, height_m, sex)
    on_stairs, climb = stairs_of(recording, steps) if use_barometer else (None, None)
    if on_stairs is not None and on_stairs.any():  # the profile is for level walking: a step on stairs is a tread
        stride = np.where(on_stairs, np.minimum(stride, STAIR_TREAD_M), stride)
    speed = stride * np.asarray(steps.cadence_hz, float)

    heading: Heading | None = None
    from .quality import heading_sensors

    had_heading = any(recording.has(n) for n in (GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR))
    heading_rec, notes = heading_sensors(recording)
    for note in notes:
        warn(note, recording.source or None)
    cuts = carry_cuts(heading_rec, heading_source, heading_options) if split_carry else np.zeros(0)
    if len(cuts):
        warn(f"the phone's carry changed {len(cuts)} time(s) (gravity turned for good in the phone's frame at t = "
             f"{', '.join(f'{c - recording.t_start_s:.0f}' for c in cuts)} s into the recording): the heading is "
             "estimated for each part on its own", recording.source or None)
        heading = heading_of(heading_rec, cuts, heading_source, heading_options)
    elif any(heading_rec.has(n) for n in (GYROSCOPE, MAGNETOMETER, ROTATION_VECTOR)):
        heading = heading_of(heading_rec, cuts, heading_source, heading_options)
    elif heading_source != "auto":
        raise DataError(f"heading source {heading_source!r} needs {HEADING_NEEDS[heading_source]}; this recording has "
                        f"{', '.join(sorted(recording.sensors)) or 'no sensors'}; choose another source (auto uses what "
                        "the recording has)", recording.source or None)
    elif not had_heading:
        warn("no gyroscope, magnetometer or rotation vector: every step is drawn due north; "
             "the distance is still valid", recording.source or None)
    elif not notes or not any("drawn due north" in n for n in notes):
        warn("no heading sensor is left to use: every step is drawn due north; the distance is still valid",
             recording.source or None)
    t0 = recording.t_start_s
    if heading is not None:
        step_h = heading.at(steps.t_s)
        step_sigma = heading.sigma_at(steps.t_s)
        h0 = float(heading.heading_rad[0])
        tp = turn_params or TurnParams()
        turns = detect_turns(heading.t_s, heading.heading_rad, tp.window_s, tp.guard,
                             std_floor_deg=tp.std_floor_deg, min_turn_deg=tp.min_turn_deg)
    else:
        step_h = np.zeros(len(steps.t_s))
        step_sigma = np.full(len(steps.t_s), math.pi)
        h0 = 0.0
        turns = Turns(np.zeros(0), np.zeros(0))
    if corridor_dirs_deg is not None and len(step_h):
        step_h = snap_heading(step_h, corridor_dirs_deg, max_snap_deg)
    track, events = track_steps(steps.t_s, stride, step_h, step_sigma, t0_s=t0, h0_rad=h0,
                                stride_sigma_frac=stride_sigma_frac, cell_m=cell_m)
    cad = np.asarray(steps.cadence_hz, float)
    cadence = float(np.nanmedian(cad)) if len(cad) and np.isfinite(cad).any() else None
    if profile is not None and profile.rows and cadence is not None:
        lo, hi = min(r.cadence_hz for r in profile.rows), max(r.cadence_hz for r in profile.rows)
        if not (lo - PROFILE_CADENCE_MARGIN_HZ <= cadence <= hi + PROFILE_CADENCE_MARGIN_HZ):
            warn(f"the walk's cadence ({cadence:.2f} Hz) lies outside the stride profile's {lo:.2f}-{hi:.2f} Hz "
                 f"({profile.name!r}): its strides there are extrapolated; is it this walker's profile? calibrate laps "
                 "at this pace too", recording.source or None)
    if walkable is None:
        return PdrResult(steps=steps, stride_m=stride, speed_mps=speed, step_heading_rad=step_h, heading=heading,
                         turns=turns, track=track, displacements=events, distance_m=float(np.sum(stride)),
                         cadence_hz=cadence, stride_source=stride_source, on_stairs=on_stairs, climb_m=climb)
    map_h = step_h
    if heading is not None and heading.source.startswith("smoothed") and "slope_prior" not in (heading_options or {}):
        # the particle filter learns the heading offset (a slow random walk) itself: it is given the
        # gyroscope's shape, not a slope fitted to correlated field errors (pdr.heading notes,
        # slope_prior); heading, turns and the dead-reckoned track stay the plain ones
        map_opts = {**(heading_options or {}), "slope_prior": True}
        map_h = heading_of(heading_rec, cuts, heading_source, map_opts).at(steps.t_s)
        if corridor_dirs_deg is not None and len(map_h):
            map_h = snap_heading(map_h, corridor_dirs_deg, max_snap_deg)
    mt = map_match(steps.t_s, stride, map_h, walkable, start_xy_m, t0_s=t0,
                   **{"n_runs": MAP_N_RUNS, **(map_options or {})})
    m_track, m_events = matched_track_and_events(mt, step_sigma, stride_sigma_frac, cell_m)
    m_stride = np.asarray(mt.stride_m, float)
    return PdrResult(steps=steps, stride_m=m_stride, speed_mps=m_stride * cad,
                     step_heading_rad=np.radians(mt.heading_deg[1:]),
                     heading=heading, turns=turns, track=m_track, displacements=m_events,
                     distance_m=float(np.sum(m_stride)), cadence_hz=cadence, stride_source=stride_source,
                     frame="floorplan", map_matched=mt, dead_reckoned=track, on_stairs=on_stairs, climb_m=climb)


PROFILE_CADENCE_MARGIN_HZ = 0.15  # run_pdr warns of a walk this far outside its profile's cadences


def heading_of(recording: Recording, cuts: np.ndarray, heading_source: str, heading_options) -> Heading:
    """The recording's heading: part by part between the carry changes ``cuts`` (:mod:`pdr.carry`),
    else whole (:func:`pdr.heading.estimate_heading`)."""
    opts = heading_options or {}
    if len(cuts):
        return estimate_heading_by_part(recording, cuts, heading_source, **opts)
    return estimate_heading(recording, heading_source, **opts)


def stairs_of(recording: Recording, steps) -> tuple[np.ndarray | None, tuple[float, float] | None]:
    """The steps on stairs by the recording's barometer (:func:`pdr.stairs.stair_steps`) and the
    metres climbed and descended on them; ``(None, None)`` without a barometer."""
    from .recording import PRESSURE
    from .stairs import flight_climbs_m, stair_steps

    p = recording.get(PRESSURE)
    if p is None or len(p) < 3 or not len(steps.t_s):
        return None, None
    on, _ = stair_steps(steps.t_s, p.t_s, p.values[:, 0])
    c = flight_climbs_m(steps.t_s, on, p.t_s, p.values[:, 0])
    return on, (float(c[c > 0].sum()), float(-c[c < 0].sum()))


def carry_cuts(recording: Recording, heading_source: str = "auto", heading_options=None) -> np.ndarray:
    """Where the heading is estimated part by part (:mod:`pdr.carry`): the carry changes of the
    recording's accelerometer, when it has an absolute heading to anchor each part (magnetometer or
    rotation vector) and the caller did not fix the carrying (``forward_axis``,
    ``placement_offset_deg``) or ask for the gyroscope alone; else none."""
    from .carry import carry_changes

    opts = heading_options or {}
    acc = recording.specific_force()
    if (acc is None or heading_source == "gyro" or opts.get("forward_axis", "auto") != "auto"
            or opts.get("placement_offset_deg", 0.0) != 0.0
            or not (recording.has(MAGNETOMETER) or recording.has(ROTATION_VECTOR))):
        return np.zeros(0)
    return carry_changes(acc.t_s, acc.values)


def sensor_gap_warning(recording: Recording, steps, params: StepParams) -> str | None:
    """What the recording's gaps cost while the walker walked (None: no gap there): the
    accelerometer's gaps longer than ``params.max_gap_s`` between the first and the last step —
    bridged at the walker's cadence (:func:`pdr.steps.bridge_sensor_gaps`) or not — and the
    gyroscope's longer than :data:`pdr.heading.GYRO_GAP_S` (the heading is re-anchored after each
    when there is an absolute heading, :func:`pdr.heading.smooth_by_segment`)."""
    from .heading import GYRO_GAP_S
    from .quality import step_signal
    from .resample import sensor_gaps

    if len(steps.t_s) < 2:
        return None
    lo, hi = float(steps.t_s[0]), float(steps.t_s[-1])
    parts = []
    sig = step_signal(recording)
    if sig is not None:
        g = sensor_gaps(sig[1].t_s, params.max_gap_s)
        g = g[(g[:, 1] > lo) & (g[:, 0] < hi)]
        if len(g):
            d = g[:, 1] - g[:, 0]
            n_bridged = int(np.sum(steps.bridged)) if len(steps.bridged) else 0
            parts.append(f"the {sig[0]} has {len(g)} gap(s) of {d.min():.1f}-{d.max():.1f} s ({d.sum():.0f} s in all) while "
                         f"walking; {n_bridged} step(s) were bridged at the walker's cadence, and the steps of a gap "
                         f"longer than {params.bridge_gap_s or 0:g} s or at a stop are lost")
    if recording.has(GYROSCOPE):
        g = sensor_gaps(recording.sensors[GYROSCOPE].t_s, GYRO_GAP_S)
        g = g[(g[:, 1] > lo) & (g[:, 0] < hi)]
        if len(g):
            absolute = recording.has(MAGNETOMETER) or recording.has(ROTATION_VECTOR)
            parts.append(f"the gyroscope has {len(g)} gap(s) over {GYRO_GAP_S:g} s while walking"
                         + ("; the heading is re-anchored to the absolute heading after each" if absolute
                            else "; a turn made in one is lost (no compass or rotation vector to re-anchor the heading)"))
    return "; ".join(parts) + "; check the logger app's settings (keep it in the foreground)" if parts else None


def matched_track_and_events(mt: MatchedTrack, heading_sigma_rad, stride_sigma_frac: float = 0.05,
                             cell_m: float | None = 2.0, heading_sigma_floor_deg: float = 2.0):
    """A map-matched walk as a :class:`~pdr.tracker.Track` (covariance: the spread of the particle
    paths) and its displacement events every ``cell_m`` of the matched path (each event's
    covariance from the tracker's per-step model ``Q_k`` at the matched stride and heading)."""
    u = np.column_stack([np.diff(mt.x_m), np.diff(mt.y_m)])
    track = Track(t_s=mt.t_s, x_m=mt.x_m, y_m=mt.y_m, heading_deg=mt.heading_deg, cov_m2=mt.cov_m2)
    if cell_m is None or not len(u):
        return track, []
    sh = np.maximum(np.asarray(heading_sigma_rad, float), math.radians(heading_sigma_floor_deg))
    q = _step_q(np.hypot(u[:, 0], u[:, 1]), np.radians(mt.heading_deg[1:]), sh, stride_sigma_frac)
    return track, displacement_events(mt.t_s, u, q, cell_m)


__all__ = ["MAP_N_RUNS", "PdrResult", "matched_track_and_events", "run_pdr", "sensor_gap_warning", "stride_per_step"]
