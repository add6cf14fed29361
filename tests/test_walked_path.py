"""The dead-reckoned path between displacement events (pdr.displacement.WalkedPath) and the joint
engine's position between events (JointTeamLocalizer.walked_since)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clips_fusion.floorplan import parse_text_grid
from clips_fusion.joint import JointParams, JointTeamLocalizer
from clips_fusion.rssmap import PathLossModel, RssMap, model_pathloss_db
from pdr.displacement import Displacement, WalkedPath
from pdr.tracker import displacement_events

from conftest import SMALL_PLAN_TEXT


def at_reference(path: WalkedPath, t: float) -> np.ndarray:
    """P(t) of the class notes, one time, plain Python (at a row's time, the last row of that time)."""
    rows, xy = path.t_s, path.xy_m
    if t < rows[0] or len(rows) == 1:
        return xy[0].copy()
    if t >= rows[-1]:
        return xy[-1].copy()
    i = max(k for k in range(len(rows) - 1) if rows[k] <= t)
    tau = rows[i + 1] - rows[i]
    if path.max_step_s is not None:
        tau = min(tau, path.max_step_s)
    if tau <= 0:
        return xy[i + 1].copy()
    f = min(1.0, max(0.0, (t - (rows[i + 1] - tau)) / tau))
    return xy[i] + f * (xy[i + 1] - xy[i])


@settings(max_examples=80, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 3.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)), min_size=1, max_size=12),
       st.lists(st.floats(-2.0, 30.0), min_size=1, max_size=10), st.sampled_from([None, 0.5, 1.0]))
def test_path_agrees_with_the_reference(rows, times, max_step_s):
    t = np.cumsum([r[0] for r in rows])
    xy = np.cumsum([[r[1], r[2]] for r in rows], axis=0)
    p = WalkedPath(t, xy, max_step_s)
    got = p.at(np.array(times))
    want = np.array([at_reference(p, x) for x in times])
    assert np.allclose(got, want, atol=1e-9)
    assert np.allclose(p.at(times[0]), want[0])


def test_path_at_the_tracker_rows_is_where_the_events_put_the_walker():
    """Events are cut from the same rows (pdr.tracker.displacement_events): at each event's time the
    path is at the sum of the events so far, for steps of normal length."""
    rng = np.random.default_rng(3)
    n = 60
    t_rows = np.r_[0.0, np.cumsum(rng.uniform(0.45, 0.65, n))]
    u = np.column_stack([np.cos(np.linspace(0, 3, n)), np.sin(np.linspace(0, 3, n))]) * rng.uniform(0.6, 0.8, (n, 1))
    ev = displacement_events(t_rows, u, np.zeros((n, 2, 2)), cell_m=2.0)
    path = WalkedPath(t_rows, np.vstack([[0.0, 0.0], np.cumsum(u, axis=0)]))
    at_events = np.cumsum([[d.dx_m, d.dy_m] for d in ev], axis=0)
    assert len(ev) >= 10
    assert np.allclose(path.at([d.t_s for d in ev]), at_events, atol=1e-9)


def test_a_walker_standing_still_does_not_creep():
    p = WalkedPath([0.0, 0.5, 30.5], [[0.0, 0.0], [0.7, 0.0], [1.4, 0.0]])
    assert np.allclose(p.at([0.25, 0.5, 10.0, 29.5, 30.0, 30.5, 99.0]),
                       [[0.35, 0], [0.7, 0], [0.7, 0], [0.7, 0], [1.05, 0], [1.4, 0], [1.4, 0]])
    plain = WalkedPath([0.0, 0.5, 30.5], [[0.0, 0.0], [0.7, 0.0], [1.4, 0.0]], max_step_s=None)
    assert np.allclose(plain.at(15.5), [1.05, 0.0])


def test_path_is_validated():
    with pytest.raises(ValueError, match="shape"):
        WalkedPath([0.0, 1.0], [[0.0, 0.0]])
    with pytest.raises(ValueError, match="at least one row"):
        WalkedPath(np.zeros(0), np.zeros((0, 2)))
    with pytest.raises(ValueError, match="non-decreasing"):
        WalkedPath([1.0, 0.0], [[0.0, 0.0], [1.0, 0.0]])
    with pytest.raises(ValueError, match="finite"):
        WalkedPath([0.0, math.nan], [[0.0, 0.0], [1.0, 0.0]])
    with pytest.raises(ValueError, match="max_step_s"):
        WalkedPath([0.0], [[0.0, 0.0]], max_step_s=0.0)
    with pytest.raises(ValueError, match="at least one path"):
        WalkedPath.concatenate([])


def test_concatenated_paths_keep_their_frames():
    a = WalkedPath([0.0, 1.0], [[0.0, 0.0], [1.0, 0.0]])
    b = WalkedPath([5.0, 6.0], [[0.5, 0.0], [0.5, 1.0]])
    ab = WalkedPath.concatenate([a, b])
    assert np.allclose(ab.at([1.0, 3.0, 6.0]), [[1.0, 0.0], [1.0, 0.0], [0.5, 1.0]])


@pytest.mark.parametrize("delta_deg", [0.0, 20.0, -35.0])
def test_the_joint_engine_reports_a_member_where_it_is_between_events(delta_deg):
    """x_h(P + lead) = s_h + κ_h R(δ_h)(P + lead − P(t_h)): a member placed on a cell, with one heading
    offset δ, is reported at the cell plus the lead rotated clockwise by δ; the next event resets
    the lead, and a beacon round records the position with it (the smoothed track)."""
    plan = parse_text_grid(SMALL_PLAN_TEXT)
    rmap = RssMap.from_matrix(model_pathloss_db(plan, PathLossModel()))
    eng = JointTeamLocalizer(plan, rmap, JointParams(heading_offsets_deg=(delta_deg,), branch_every_m=None))
    eng.join("a", 0.0)
    xy = plan.cell_xy_m
    # a cell with an accessible neighbour one cell east: the walk goes there
    cell, east = next((i, j) for i in range(plan.n_accessible) for j in range(plan.n_accessible)
                      if np.allclose(xy[j] - xy[i], [plan.cell_m, 0.0]))
    start = xy[cell].copy()
    eng.set_position("a", cell)
    d = math.radians(delta_deg)
    rot = lambda v, a=d: np.array([math.cos(a) * v[0] + math.sin(a) * v[1], -math.sin(a) * v[0] + math.cos(a) * v[1]])  # noqa: E731
    step = rot([plan.cell_m, 0.0], -d)  # the dead-reckoned vector that δ turns east
    lead = 0.4 * step
    before = eng.state("a")
    eng.walked_since("a", *lead)
    now = eng.state("a")
    assert np.allclose(now.centre_xy_m, start + rot(lead), atol=1e-9)
    assert np.allclose(rot(lead), [0.4 * plan.cell_m, 0.0])
    assert now.radius_m == before.radius_m and np.array_equal(now.candidates, before.candidates)
    eng.beacon_round(1.0, {})
    # the part of a cell is kept as float16 (about 1 mm at 2 m)
    assert np.allclose(eng.smoothed_track("a").xy_m[-1], start + rot(lead), atol=2e-3)
    eng.displacement("a", Displacement(1.5, *step))
    assert np.allclose(eng.state("a").centre_xy_m, xy[east], atol=1e-9)
    eng.beacon_round(2.0, {})
    assert np.allclose(eng.smoothed_track("a").xy_m[-1], xy[east], atol=1e-5)  # the lead was reset
    with pytest.raises(ValueError, match="finite"):
        eng.walked_since("a", math.nan, 0.0)
    with pytest.raises(ValueError, match="not in one frame"):  # a path in other coordinates than the events
        eng.walked_since("a", 1.0e4, 0.0)
    with pytest.raises(KeyError):
        eng.walked_since("nobody", 0.0, 0.0)


@pytest.mark.parametrize("at_round", [True, False])
def test_a_rounds_beacons_are_scored_where_the_member_is_at_the_round(at_round):
    """With ``beacons_at_round`` the cell a round records (where its beacons are scored) is the one
    holding x_h(P + lead), falling back to the event's cell where that lies in a wall; without it,
    the event's cell."""
    plan = parse_text_grid(SMALL_PLAN_TEXT)
    rmap = RssMap.from_matrix(model_pathloss_db(plan, PathLossModel()))
    eng = JointTeamLocalizer(plan, rmap, JointParams(heading_offsets_deg=(0.0,), branch_every_m=None,
                                                      beacons_at_round=at_round))
    xy = plan.cell_xy_m
    cell, east = next((i, j) for i in range(plan.n_accessible) for j in range(plan.n_accessible)
                      if np.allclose(xy[j] - xy[i], [plan.cell_m, 0.0]))
    other = next(i for i in range(plan.n_accessible) if i not in (cell, east))
    for name, c in (("a", cell), ("b", other)):
        eng.join(name, 0.0)
        eng.set_position(name, c)
    eng.walked_since("a", 0.6 * plan.cell_m, 0.0)  # more than half a cell east: the next cell
    eng.beacon_round(1.0, {"b": {"a": 70.0}, "a": {"b": 70.0}})
    assert eng.members["a"].hyps.hist[:, -1].tolist() == [east if at_round else cell]
    assert eng.members["b"].hyps.hist[:, -1].tolist() == [other]
    # into a wall: the event's cell
    wall = next(v for v in ([0.0, 0.6], [0.0, -0.6], [-0.6, 0.0], [0.6, 0.0], [0.6, 0.6], [-0.6, -0.6], [0.6, -0.6], [-0.6, 0.6])
                if plan.cell_index_at_xy((xy[cell] + plan.cell_m * np.array(v))[None])[0] < 0)
    eng.walked_since("a", *(plan.cell_m * np.array(wall)))
    eng.beacon_round(2.0, {})
    assert eng.members["a"].hyps.hist[:, -1].tolist() == [cell]


def test_events_after_a_stop_are_timed_when_the_walker_crosses_the_mark():
    """A 4 s stop, then steps: the event that the first step after the stop completes happens in
    that step (the last second of the row interval), and the path is at the events' sum at every
    event's time (the tracker and WalkedPath share the stop-then-step model)."""
    t_rows = np.array([0.0, 0.5, 1.0, 5.0, 5.5, 6.0, 6.5, 7.0])
    u = np.tile([[0.7, 0.0]], (len(t_rows) - 1, 1))
    ev = displacement_events(t_rows, u, np.zeros((len(u), 2, 2)), cell_m=2.0)
    path = WalkedPath(t_rows, np.vstack([[0.0, 0.0], np.cumsum(u, axis=0)]))
    assert np.allclose(path.at([d.t_s for d in ev]), np.cumsum([[d.dx_m, d.dy_m] for d in ev], axis=0), atol=1e-9)
    # 2 m is crossed in the third step (1.4 -> 2.1 m), which ends at 5.0 s after standing from 1.0 s:
    # taken in 4.0-5.0 s, the mark 0.6 / 0.7 of the way (the old linear split put it at 4.43 s)
    assert math.isclose(ev[0].t_s, 4.0 + 0.6 / 0.7)
