"""The rigid-shift check (clips_fusion.ambiguity): exact against loops, and what it is for — a
team on a floor of repeated rooms is ambiguous, the same team where the rooms differ is not."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clips_fusion.ambiguity import rigid_shift_mass, rigid_shift_scores_reference
from clips_fusion.floorplan import parse_text_grid

from conftest import SMALL_PLAN_TEXT

PLAN = parse_text_grid(SMALL_PLAN_TEXT)
LOG_WALL = float(np.log(0.3))


def _plan(room_cols):
    """A 2-cell corridor (rows 4-5) along a 40-cell floor; a 3-cell-wide room north of it at each
    of ``room_cols`` (its door in its middle column)."""
    g = np.full((8, 42), "W")
    g[4:6, 1:41] = "1"
    for c in room_cols:
        g[1:3, c:c + 3] = "1"
        g[3, c + 1] = "1"
    return parse_text_grid("\n".join("".join(r) for r in g) + "\n")


def _loglik_distance(fp, sigma_db=4.0):
    """A beacon model for the tests: path loss 40 + 20 log10(d), Gaussian."""
    def f(ca, cb, m_db):
        d = np.maximum(np.hypot(*(fp.cell_xy_m[ca] - fp.cell_xy_m[cb]).T), 1.0)
        L = 40 + 20 * np.log10(d)
        return np.zeros(len(ca)) if m_db is None else -0.5 * ((m_db - L) / sigma_db) ** 2
    return f


def _visits(fp, rc_list):
    """Positions (R, 2): the centres of the cells (row, column) in order."""
    return fp.cell_xy_m[np.array([fp.index_grid[r, c] for r, c in rc_list])]


def _team(fp, room_a, room_b):
    """Two members: a walks the corridor east into room ``room_a``'s door and in; b does the same
    into ``room_b``; a beacon each round at the true distance."""
    def walk(room):
        door = room + 1
        return [(5, c) for c in range(door - 6, door + 1)] + [(4, door), (3, door), (2, door), (1, door)]
    ta, tb = _visits(fp, walk(room_a)), _visits(fp, walk(room_b))
    f = _loglik_distance(fp)
    rounds = []
    for r in range(len(ta)):
        d = max(np.hypot(*(ta[r] - tb[r])), 1.0)
        rounds.append([("b", "a", 40 + 20 * np.log10(d))])
    return {"a": ta, "b": tb}, rounds, f


def test_a_team_in_repeated_rooms_is_ambiguous_and_in_distinct_rooms_is_not():
    periodic = _plan(range(3, 38, 6))  # a room every 6 cells (12 m): the corridor repeats
    tracks, rounds, f = _team(periodic, 9, 21)
    chk = rigid_shift_mass(periodic, tracks, rounds, f, log_wall=LOG_WALL, radius_m=3.0)
    assert chk.mass < 0.5
    assert chk.best_other_m is not None and abs(chk.best_other_m[0]) % 12.0 == 0.0 and chk.best_other_m[1] == 0.0
    distinct = _plan([9, 21])  # only the two rooms they walk into
    tracks, rounds, f = _team(distinct, 9, 21)
    chk = rigid_shift_mass(distinct, tracks, rounds, f, log_wall=LOG_WALL, radius_m=3.0)
    assert chk.mass > 0.9


def test_the_zero_shift_comes_first_and_scores_the_walls_as_fitting():
    fp = _plan([9, 21])
    tracks, rounds, f = _team(fp, 9, 21)
    chk = rigid_shift_mass(fp, tracks, rounds, f, log_wall=LOG_WALL, radius_m=0.0)
    assert np.array_equal(chk.shifts_m[0], [0.0, 0.0])
    ref = rigid_shift_scores_reference(fp, tracks, rounds, f, chk.shifts_m[:1], log_wall=LOG_WALL)
    assert chk.scores[0] == pytest.approx(ref[0])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.floats(2.0, 12.0))
def test_vectorised_scores_agree_with_the_loops(seed, max_shift_m):
    rng = np.random.default_rng(seed)
    R = 6
    tracks = {}
    for n in "abc":  # positions anywhere on the plan (some in walls: soft walls), NaN where absent
        xy = rng.uniform([0.0, 0.0], [32.0, 24.0], (R, 2))
        xy[rng.random(R) < 0.2] = np.nan
        tracks[n] = xy
    rounds = [[(j, i, float(rng.uniform(50, 90)) if rng.random() < 0.8 else None)
               for i in "abc" for j in "abc" if i != j and rng.random() < 0.5] for _ in range(R)]
    f = _loglik_distance(PLAN)
    chk = rigid_shift_mass(PLAN, tracks, rounds, f, log_wall=LOG_WALL, radius_m=2.0, max_shift_m=max_shift_m,
                           keep_nats=1e6)
    ref = rigid_shift_scores_reference(PLAN, tracks, rounds, f, chk.shifts_m, log_wall=LOG_WALL)
    np.testing.assert_allclose(chk.scores, ref, atol=1e-9)
    assert np.all(np.hypot(*chk.shifts_m.T) <= max_shift_m + 1e-9)


def test_bad_parameters_are_refused():
    fp = _plan([9])
    with pytest.raises(ValueError, match="radius_m"):
        rigid_shift_mass(fp, {}, [], _loglik_distance(fp), log_wall=LOG_WALL, radius_m=-1.0)
    with pytest.raises(ValueError, match="log_wall"):
        rigid_shift_mass(fp, {}, [], _loglik_distance(fp), log_wall=0.0, radius_m=1.0)


def test_the_point_prefilter_drops_only_shifts_that_cannot_matter():
    """Long tracks (more points than the prefilter samples): every shift left out fits the walls
    worse than ``keep_nats`` below the unmoved team, and the shifts kept score as the loops do."""
    from clips_fusion.ambiguity import _lattice_shifts

    rng = np.random.default_rng(5)
    cells = np.flatnonzero(PLAN.cell_xy_m[:, 1] > 20.0)  # the plan's north corridor
    R, keep = 260, 80.0
    tracks = {n: PLAN.cell_xy_m[rng.choice(cells, R)] + rng.uniform(-0.9, 0.9, (R, 2)) for n in "ab"}
    f = _loglik_distance(PLAN)
    chk = rigid_shift_mass(PLAN, tracks, [[] for _ in range(R)], f, log_wall=LOG_WALL, radius_m=2.0, max_shift_m=6.0,
                           keep_nats=keep)
    every = _lattice_shifts(PLAN, 6.0)
    ref = rigid_shift_scores_reference(PLAN, tracks, [[] for _ in range(R)], f, every, log_wall=LOG_WALL)
    kept = {tuple(s) for s in chk.shifts_m}
    for s, score in zip(every, ref):
        if tuple(s) in kept:
            assert chk.scores[[tuple(v) for v in chk.shifts_m].index(tuple(s))] == pytest.approx(score)
        else:
            assert score < -keep
    assert 1 < len(kept) < len(every)


def _two_corridors():
    """A short corridor (row 2, columns 1-8) and a long one (row 6, columns 1-30), walled between."""
    g = np.full((9, 32), "W")
    g[2, 1:9] = "1"
    g[6, 1:31] = "1"
    return parse_text_grid("\n".join("".join(r) for r in g) + "\n")


def test_absolute_walls_let_a_shift_out_of_the_walls_beat_a_team_placed_in_them():
    """A team placed in the short corridor whose tracks run on east into the wall: counting only
    the crossings a shift adds, no shift beats it (the nineteenth session's team that entered
    together, fixed off with its tracks through walls, passed every check); counting every crossing,
    the shift into the long corridor (8 m south) wins."""
    fp = _two_corridors()
    f = _loglik_distance(fp)
    ta = fp.rc_to_xy(np.array([[2, c] for c in range(2, 18)]))  # 7 cells in the corridor, 9 in the wall
    tb = ta + [2.0, 0.0]
    rounds = [[("b", "a", 40 + 20 * np.log10(2.0))] for _ in range(len(ta))]
    old = rigid_shift_mass(fp, {"a": ta, "b": tb}, rounds, f, log_wall=LOG_WALL, radius_m=3.0)
    new = rigid_shift_mass(fp, {"a": ta, "b": tb}, rounds, f, log_wall=LOG_WALL, radius_m=3.0, absolute_walls=True)
    assert old.margin_nats >= 0.0  # no shift fits better than where the team is
    assert new.mass < 0.1 and new.margin_nats < -5.0
    assert abs(new.best_other_m[1] + 8.0) < 1e-9
    ref = rigid_shift_scores_reference(fp, {"a": ta, "b": tb}, rounds, f, new.shifts_m[:40], log_wall=LOG_WALL,
                                       absolute_walls=True)
    np.testing.assert_allclose(new.scores[:40], ref, atol=1e-6)
