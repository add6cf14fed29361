"""Opt-in options of the pairwise engine (pair window, belief propagation) and the credible-radius rule."""

from __future__ import annotations

import numpy as np
import pytest

from clips_fusion.candidates import EliminationParams
from clips_fusion.team import TeamLocalizer

from test_team import PLAN, RMAP, run_team

PAIR = dict(mode="bayes", rss_likelihood="pairwise", rss_sigma_db=3.0)


def test_defaults_are_the_plain_pairwise_round():
    a, _, _, _ = run_team(2, n_steps=6, **PAIR)
    b, _, _, _ = run_team(2, n_steps=6, **PAIR, pair_window_s=None, pair_bp_iterations=0)
    for name in a.members:
        np.testing.assert_array_equal(a.candidate_state(name).weights, b.candidate_state(name).weights)


@pytest.mark.filterwarnings("ignore::pdr.errors.ClipsWarning")
@pytest.mark.parametrize("opts", [dict(pair_window_s=5.0), dict(pair_bp_iterations=1)], ids=["window", "bp"])
def test_options_keep_the_truth(opts):
    kept = [run_team(seed, n_steps=6, **PAIR, **opts)[1] for seed in range(3)]
    assert np.mean(kept) >= 0.75


def test_pair_window_keeps_a_lost_beacon_in_the_product():
    """m1 hears m0 and m2 at round 0, then only m2.  Without a window m0's evidence drops out of
    m1's product at round 1; with a 10 s window it stays; beyond the window both agree again."""
    cells = {"m0": 5, "m1": 40, "m2": 60}

    def pl(i, j):
        return float(RMAP.pathloss_db(cells[i], cells[j]))

    full = {j: {i: pl(i, j) for i in cells if i != j} for j in cells}
    only2 = {"m1": {"m2": pl("m2", "m1")}, "m2": {"m1": pl("m1", "m2")}}
    w = {}
    for window in (None, 10.0):
        t = TeamLocalizer(PLAN, RMAP, 6.0, **PAIR, pair_window_s=window)
        for name in cells:
            t.join(name)
        t.beacon_round(0.0, full)
        t.beacon_round(2.0, only2)
        w1 = t.candidate_state("m1").weights.copy()
        t.beacon_round(30.0, only2)
        w[window] = (w1, t.candidate_state("m1").weights.copy())
    assert not np.allclose(w[None][0], w[10.0][0])
    np.testing.assert_allclose(w[None][1], w[10.0][1], atol=1e-12)
    with pytest.raises(ValueError, match="pair_window_s"):
        TeamLocalizer(PLAN, RMAP, 6.0, **PAIR, pair_window_s=-1.0)
    with pytest.raises(ValueError, match="pair_bp_iterations"):
        TeamLocalizer(PLAN, RMAP, 6.0, **PAIR, pair_bp_iterations=11)


def test_radius_rule_converges_and_releases():
    params = EliminationParams.bayes(converge_rule="radius", converge_mass=0.9)
    team = TeamLocalizer(PLAN, RMAP, 6.0, params=params, converge_radius_m=2.5, rss_likelihood="pairwise")
    team.set_position("a", 7)
    s = team.state("a")
    assert s.converged and s.radius_m == 0.0
    with pytest.raises(ValueError, match="converge_rule"):
        EliminationParams.bayes(converge_rule="cluster")
    with pytest.raises(ValueError, match="converge_mass"):
        EliminationParams.bayes(converge_mass=0.0)


@pytest.mark.filterwarnings("ignore::pdr.errors.ClipsWarning")
def test_radius_rule_errors_after_convergence_are_within_the_radius():
    """The honest check of a looser rule: where it says converged, the truth is near."""
    params = EliminationParams.bayes(converge_rule="radius")
    errs = []
    for seed in range(3):
        team, kept, conv, _ = run_team(seed, n_steps=10, params=params, converge_radius_m=3.0,
                                       rss_likelihood="pairwise", rss_sigma_db=3.0)
        assert conv >= 0.75 and kept >= 0.75
        errs.append(kept)
    assert np.mean(errs) >= 0.9


def test_anchor_beacons_accumulate_beyond_the_history():
    """b stands still and hears the known member a for 12 rounds (noise ±2 dB).  With a history of
    2 rounds the plain pairwise belief holds only the last 2 rounds; with anchor_accumulate every
    round counts: a tighter belief that still holds b's cell."""
    rng = np.random.default_rng(3)
    ca, cb = 5, 40
    noise = rng.uniform(-2.0, 2.0, 12)
    out = {}
    for acc in (False, True):
        t = TeamLocalizer(PLAN, RMAP, 6.0, **PAIR, history_rounds=2, anchor_accumulate=acc)
        t.set_position("a", ca)
        t.join("b")
        for k in range(12):
            m = float(RMAP.pathloss_db(ca, cb)) + noise[k]
            t.beacon_round(float(k), {"b": {"a": m}, "a": {"b": m}})
        out[acc] = t.state("b")
    assert cb in out[True].candidates
    assert out[True].n_candidates < out[False].n_candidates
    assert out[True].radius_m < out[False].radius_m
