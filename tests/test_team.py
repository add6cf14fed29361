"""The time-ordered team engine: beacon rounds, displacements, sharing, robustness, determinism."""

from __future__ import annotations

import doctest
import warnings

import numpy as np
import pytest

import clips_fusion.team as team_module
from clips_fusion.candidates import EliminationParams
from clips_fusion.floorplan import parse_text_grid
from clips_fusion.metrics import is_hit
from clips_fusion.rssmap import PathLossModel, RssMap, model_pathloss_db
from clips_fusion.team import TeamLocalizer, jumped_from_fix
from pdr.displacement import Displacement
from pdr.errors import ClipsWarning

from conftest import SMALL_PLAN_TEXT

PLAN = parse_text_grid(SMALL_PLAN_TEXT)
L = model_pathloss_db(PLAN, PathLossModel())
RMAP = RssMap.from_matrix(L)


def random_path(rng, n_steps):
    """A walk along the grid that mostly keeps going straight and rarely turns back."""
    acc = PLAN.grid == 1
    path = [tuple(int(v) for v in PLAN.accessible_rc[rng.integers(PLAN.n_accessible)])]
    prev = None
    for _ in range(n_steps):
        r, c = path[-1]
        nb = [(r + dr, c + dc) for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0)) if acc[r + dr, c + dc]]
        if prev in nb and len(nb) > 1 and rng.random() < 0.9:
            nb.remove(prev)
        ahead = None if prev is None else (2 * r - prev[0], 2 * c - prev[1])
        nxt = ahead if (ahead in nb and rng.random() < 0.7) else nb[rng.integers(len(nb))]
        prev = (r, c)
        path.append(nxt)
    return path


def noisy_events(path, rng, stride=0.10, head_deg=10.0):
    """Per-event stride ±10 % and heading ±10° (uniform), with the matching covariance."""
    out = []
    for k in range(1, len(path)):
        dx, dy = (path[k][1] - path[k - 1][1]) * 2.0, -(path[k][0] - path[k - 1][0]) * 2.0
        length = np.hypot(dx, dy) * (1 + rng.uniform(-stride, stride))
        h = np.arctan2(dx, dy) + np.radians(rng.uniform(-head_deg, head_deg))
        along, cross = (length * stride) ** 2 / 3, (length * np.radians(head_deg)) ** 2 / 3
        u, n = np.array([np.sin(h), np.cos(h)]), np.array([np.cos(h), -np.sin(h)])
        cov = along * np.outer(u, u) + cross * np.outer(n, n)
        out.append(Displacement(float(k), length * np.sin(h), length * np.cos(h), tuple(map(tuple, cov))))
    return out


def run_team(seed, n_members=4, n_steps=15, noise_db=2.0, alpha_db=6.0, outlier_round=None, reverse=False, **kw):
    """Members walk; a beacon round after every event; path losses = map ± noise_db (uniform).
    ``outlier_round``: in that round one measurement is 25 dB off."""
    rng = np.random.default_rng(seed)
    names = [f"m{i}" for i in range(n_members)]
    paths = {n: random_path(rng, n_steps) for n in names}
    events = {n: noisy_events(paths[n], rng) for n in names}
    team = TeamLocalizer(PLAN, RMAP, alpha_db, **kw)
    fcr = []
    for k in range(n_steps + 1):
        if k:
            for n in names:
                team.displacement(n, events[n][k - 1])
        cell = {n: int(PLAN.index_grid[paths[n][k]]) for n in names}
        meas = {j: {i: float(L[cell[i], cell[j]] + rng.uniform(-noise_db, noise_db)) for i in names if i != j}
                for j in names}
        if k == outlier_round:
            meas["m0"]["m1"] += 25.0
        if reverse:
            meas = {j: dict(reversed(list(meas[j].items()))) for j in reversed(list(meas))}
        team.beacon_round(k + 0.5, meas)
        fcr.append(np.mean([team.state(n).n_candidates for n in names]) / PLAN.n_accessible)
    kept = [team.state(n).n_reseeds == 0 and is_hit(team.state(n).candidates, PLAN.rc_to_xy(np.array(paths[n][-1])),
                                                    PLAN, 1) for n in names]
    return team, float(np.mean(kept)), float(np.mean([team.state(n).converged for n in names])), fcr


# ---------------------------------------------------------------------------- example
def test_module_docstring_example_runs():
    with warnings.catch_warnings():
        warnings.simplefilter("error", ClipsWarning)
        res = doctest.testmod(team_module, optionflags=doctest.ELLIPSIS)
    assert res.attempted > 5 and res.failed == 0


# ---------------------------------------------------------------------------- robustness
def test_dr_noise_and_one_outlier_rss():
    """Stride ±10 %, heading ±10° per event, RSS ±2 dB and one 25 dB outlier: the robust modes keep
    the true position (within a cell); the plain paper mode loses it for many members."""
    seeds = range(6)
    kept = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ClipsWarning)
        for name, kw in (("paper", {"params": EliminationParams.paper()}), ("hard", {"mode": "hard"}),
                         ("bayes", {"mode": "bayes"})):
            kept[name] = np.mean([run_team(s, outlier_round=3, **kw)[1] for s in seeds])
    assert kept["bayes"] == 1.0
    # hard: 7 of 8 members here (0.94 over 12 seeds); a member whose true cell took the outlier
    # miss is a back-up until the walk rules out the cells that did not
    assert kept["hard"] >= 0.85
    assert kept["paper"] <= 0.75 and kept["paper"] < kept["hard"] - 0.2


@pytest.mark.filterwarnings("ignore::pdr.errors.ClipsWarning")  # a re-seed may happen; tested elsewhere
def test_sharing_lowers_fcr_and_speeds_convergence():
    seeds = range(6)
    out = {}
    for share in (False, True):
        res = [run_team(s, mode="hard", share_locations=share, share_feasible_sets=share) for s in seeds]
        out[share] = (np.mean([r[2] for r in res]), np.mean([r[3][-1] for r in res]), np.mean([r[3][5] for r in res]))
    conv_off, fcr_end_off, fcr5_off = out[False]
    conv_on, fcr_end_on, fcr5_on = out[True]
    assert conv_on > conv_off
    assert fcr_end_on < fcr_end_off and fcr5_on < fcr5_off


# ---------------------------------------------------------------------------- engine behaviour
def test_deterministic_and_independent_of_receiver_order():
    a = run_team(11, n_steps=6)[0].snapshot()
    b = run_team(11, n_steps=6)[0].snapshot()
    c = run_team(11, n_steps=6, reverse=True)[0].snapshot()
    for name in a:
        for other in (b, c):
            assert a[name].candidates.tolist() == other[name].candidates.tolist()
            np.testing.assert_array_equal(a[name].weights, other[name].weights)
            assert a[name].converged == other[name].converged


def test_member_who_hears_nobody_keeps_its_candidates():
    team = TeamLocalizer(PLAN, RMAP, 6.0)
    ci, cj = int(PLAN.index_grid[1, 1]), int(PLAN.index_grid[11, 14])
    team.beacon_round(0.0, {"a": {"b": float(L[cj, ci])}, "b": {}})
    assert team.members == ("a", "b")
    sa, sb = team.state("a"), team.state("b")
    assert sa.heard == 1 and sa.n_scans == 1 and sa.n_candidates < PLAN.n_accessible
    assert sb.heard == 0 and sb.n_scans == 0 and sb.n_candidates == PLAN.n_accessible and sb.t_s == 0.0


def test_converged_member_becomes_an_anchor_and_distance_is_recorded():
    fp = parse_text_grid("W1111W\n")
    Lm = model_pathloss_db(fp, PathLossModel())
    team = TeamLocalizer(fp, RssMap.from_matrix(Lm), 1.0, params=EliminationParams.paper(), converge_radius_m=0.5)
    team.join("x")
    # "x" walks 3 cells east from cell 0 of a 4-cell corridor: only cell 0 allows that
    for k in range(3):
        team.displacement("x", Displacement(float(k + 1), 2.0, 0.0))
    s = team.state("x")
    assert s.converged and s.candidates.tolist() == [3] and s.anchor == 3
    assert s.distance_walked_m == 6.0 and s.distance_at_convergence_m == 6.0
    # "y" hears x: with x as an anchor, only the cells at the measured path loss from cell 3 remain
    feas = team.beacon_round(4.0, {"y": {"x": float(Lm[3, 1])}})
    assert feas["y"].points.tolist() == [1]
    assert team.state("y").candidates.tolist() == [1]


def test_set_position_makes_a_known_member():
    team = TeamLocalizer(PLAN, RMAP, 6.0)
    team.displacement("k", Displacement(1.0, 2.0, 0.0))
    s = team.set_position("k", 5, t_s=2.0)
    assert s.candidates.tolist() == [5] and s.converged and s.anchor == 5 and s.distance_walked_m == 2.0
    with pytest.raises(ValueError, match="cell = 99999 must be a cell index"):
        team.set_position("k", 99999)
    # a set position is an exact anchor (not widened by share_radius_cells) until the member walks
    from clips_fusion.matching import feasible_points

    m = float(L[5, 40])
    exact = feasible_points(RMAP, [m], 6.0, [np.array([5])]).points
    assert team.beacon_round(3.0, {"y": {"k": m}})["y"].points.tolist() == exact.tolist()
    team.displacement("k", Displacement(4.0, 0.0, 0.0))
    widened = team.beacon_round(5.0, {"y2": {"k": m}})["y2"].points
    assert set(exact.tolist()) < set(widened.tolist())


def test_reseed_is_flagged_and_warned_once():
    fp = parse_text_grid("W111W\n")
    Lm = model_pathloss_db(fp, PathLossModel())
    team = TeamLocalizer(fp, RssMap.from_matrix(Lm), 3.0, mode="bayes")
    with pytest.warns(ClipsWarning, match="every candidate was eliminated") as rec:
        team.displacement("z", Displacement(1.0, 0.0, 2.0))  # into the wall
        team.displacement("z", Displacement(2.0, 0.0, 2.0))
    assert len([w for w in rec if issubclass(w.category, ClipsWarning)]) == 1
    s = team.state("z")
    assert s.n_reseeds == 2 and s.n_candidates > 0


def test_errors():
    team = TeamLocalizer(PLAN, RMAP, 6.0)
    team.displacement("a", Displacement(5.0, 2.0, 0.0))
    with pytest.raises(ValueError, match="older than its last event"):
        team.displacement("a", Displacement(4.0, 2.0, 0.0))
    with pytest.raises(ValueError, match="older than 'a'"):
        team.beacon_round(4.5, {"a": {"b": 70.0}})
    with pytest.raises(ValueError, match="names 'b' itself"):
        team.beacon_round(6.0, {"b": {"b": 70.0}})
    with pytest.raises(ValueError, match=r"pathloss_db\['b'\]\['a'\] = nan"):
        team.beacon_round(6.0, {"b": {"a": float("nan")}})
    with pytest.raises(KeyError, match="no member 'nobody'"):
        team.state("nobody")
    with pytest.raises(ValueError, match="the path-loss map has 3 points"):
        TeamLocalizer(PLAN, np.zeros((3, 3)), 6.0)
    with pytest.raises(ValueError, match="alpha_db = -2"):
        TeamLocalizer(PLAN, RMAP, -2.0)
    with pytest.raises(ValueError, match="mode = 'x'"):
        TeamLocalizer(PLAN, RMAP, 6.0, mode="x")
    with pytest.raises(ValueError, match="share_radius_cells = -1"):
        TeamLocalizer(PLAN, RMAP, 6.0, share_radius_cells=-1)


# ---------------------------------------------------------------------------- soft rounds, hysteresis
def test_gaussian_rounds_keep_the_truth_and_converge():
    kept_g, conv_g = [], []
    for seed in range(3):
        _, kept, conv, _ = run_team(seed, n_steps=15, mode="bayes", rss_likelihood="gaussian", rss_sigma_db=3.0)
        kept_g.append(kept)
        conv_g.append(conv)
    assert np.mean(kept_g) >= 0.75
    assert np.mean(conv_g) >= 0.5


def test_gaussian_needs_bayes_and_validates():
    with pytest.raises(ValueError, match="needs mode = 'bayes'"):
        TeamLocalizer(PLAN, RMAP, 6.0, rss_likelihood="gaussian")
    with pytest.raises(ValueError, match="rss_likelihood"):
        TeamLocalizer(PLAN, RMAP, 6.0, rss_likelihood="soft")
    with pytest.raises(ValueError, match="converge_hold"):
        TeamLocalizer(PLAN, RMAP, 6.0, converge_hold=0)
    with pytest.raises(ValueError, match="release_radius_m"):
        TeamLocalizer(PLAN, RMAP, 6.0, release_radius_m=0.1)


def test_converge_hold_delays_the_flag():
    t1, _, _, _ = run_team(0, n_steps=15, mode="bayes")
    t3, _, _, _ = run_team(0, n_steps=15, mode="bayes", converge_hold=3)
    d1 = [t1.state(n).distance_at_convergence_m for n in t1.members]
    d3 = [t3.state(n).distance_at_convergence_m for n in t3.members]
    assert any(d is not None for d in d1)
    for a, b in zip(d1, d3):  # same events: the held flag comes no earlier, and only after a first one
        assert b is None or (a is not None and b >= a)
    assert sum(d is None or d > a for a, d in zip(d1, d3) if a is not None) >= 1


def test_release_radius_keeps_a_known_member_converged_through_a_blurry_step():
    cell = int(PLAN.index_grid[1, 3])
    team = TeamLocalizer(PLAN, RMAP, 6.0, mode="bayes", converge_hold=3, release_radius_m=3.0)
    team.set_position("a", cell, t_s=0.0)
    assert team.state("a").converged
    team.displacement("a", Displacement(1.0, 2.0, 0.0, ((2.0, 0.0), (0.0, 2.0))))
    s = team.state("a")
    assert s.spread_m > team.params.converge_radius_m
    assert s.converged == (s.n_components == 1 and s.spread_m <= 3.0)


def test_tempered_and_full_soft_sharing_run_and_validate():
    _, kept_t, _, _ = run_team(1, n_steps=12, mode="bayes", rss_likelihood="gaussian", rss_sigma_db=3.0, rss_exponent=0.5)
    _, kept_f, _, _ = run_team(1, n_steps=12, mode="bayes", rss_likelihood="gaussian", rss_sigma_db=3.0,
                               soft_peer_spread_m=np.inf)
    assert kept_t >= 0.5 and kept_f >= 0.5
    with pytest.raises(ValueError, match="rss_exponent"):
        TeamLocalizer(PLAN, RMAP, 6.0, mode="bayes", rss_likelihood="gaussian", rss_exponent=0.0)
    with pytest.raises(ValueError, match="soft_peer_spread_m"):
        TeamLocalizer(PLAN, RMAP, 6.0, mode="bayes", rss_likelihood="gaussian", soft_peer_spread_m=-1.0)


@pytest.mark.filterwarnings("ignore::pdr.errors.ClipsWarning")  # the no-sharing runs may re-seed
def test_pairwise_history_keeps_the_truth_and_beats_no_sharing():
    kept, conv, conv_alone = [], [], []
    for seed in range(4):  # 4 steps: too short to converge alone
        _, k, c, _ = run_team(seed, n_steps=4, mode="bayes", rss_likelihood="pairwise", rss_sigma_db=3.0)
        _, _, c0, _ = run_team(seed, n_steps=4, mode="bayes", rss_likelihood="pairwise", rss_sigma_db=3.0,
                               share_locations=False, share_feasible_sets=False)
        kept.append(k)
        conv.append(c)
        conv_alone.append(c0)
    assert np.mean(kept) >= 0.75
    assert np.mean(conv) >= 0.9 and np.mean(conv) > np.mean(conv_alone)
    with pytest.raises(ValueError, match="needs mode = 'bayes'"):
        TeamLocalizer(PLAN, RMAP, 6.0, rss_likelihood="pairwise")
    with pytest.raises(ValueError, match="history_rounds"):
        TeamLocalizer(PLAN, RMAP, 6.0, mode="bayes", rss_likelihood="pairwise", history_rounds=0)
    with pytest.raises(ValueError, match="history_decay_m"):
        TeamLocalizer(PLAN, RMAP, 6.0, mode="bayes", rss_likelihood="pairwise", history_decay_m=0.0)


def test_pairwise_is_independent_of_receiver_order():
    a, _, _, _ = run_team(4, n_steps=8, mode="bayes", rss_likelihood="pairwise")
    b, _, _, _ = run_team(4, n_steps=8, mode="bayes", rss_likelihood="pairwise", reverse=True)
    for name in a.members:
        np.testing.assert_allclose(a.candidate_state(name).weights, b.candidate_state(name).weights, atol=1e-12)


@pytest.mark.parametrize("capacity", [1, 2])
def test_team_mates_in_one_cell_match_only_with_capacity_2(capacity):
    """Two members in the same 2 m cell: with the paper's distinct points (c = 1) the anchor's beacon
    matches nowhere (every cell ties at 0 matched); cell_capacity = 2 compares it with the diagonal
    L(v, v) and pins the receiver to the anchor's cell."""
    v = int(PLAN.index_grid[7, 5])
    eng = TeamLocalizer(PLAN, RMAP, alpha_db=3.0, mode="hard", cell_capacity=capacity)
    eng.join("a", 0.0)
    eng.join("b", 0.0)
    eng.set_position("a", v, t_s=0.0)
    feas = eng.beacon_round(1.0, {"b": {"a": float(RMAP.pathloss_db(v, v))}})
    if capacity == 1:
        assert feas["b"].matched == 0 and len(feas["b"].points) == PLAN.n_accessible
    else:
        assert feas["b"].matched == 1 and list(feas["b"].points) == [v]
    with pytest.raises(ValueError, match="cell_capacity = 0 must be an integer >= 1"):
        TeamLocalizer(PLAN, RMAP, cell_capacity=0)


def test_a_fix_jumps_only_farther_than_the_member_can_have_walked():
    """The release rule of both engines: the centre may move with the walk (x 1.5) plus a slack."""
    assert not jumped_from_fix((0.0, 0.0), 10.0, (6.0, 0.0), 10.0, 7.0)  # within the slack
    assert jumped_from_fix((0.0, 0.0), 10.0, (8.0, 0.0), 10.0, 7.0)  # beyond it, not walking
    assert not jumped_from_fix((0.0, 0.0), 10.0, (9.0, 0.0), 12.0, 7.0)  # 2 m walked: 10 m allowed
    assert jumped_from_fix((0.0, 0.0), 10.0, (100.0, 50.0), 14.0, 7.0)  # a re-seed 110 m away
    assert not jumped_from_fix(None, 0.0, (100.0, 0.0), 0.0, 7.0) and not jumped_from_fix((0.0, 0.0), 0.0, None, 0.0, 7.0)
