"""The censored likelihood of the pairwise engine: a beacon not heard is evidence (max_pathloss_db)."""

from __future__ import annotations

import numpy as np
import pytest

from clips_fusion.team import TeamLocalizer

from test_team import PLAN, RMAP

PAIR = dict(mode="bayes", rss_likelihood="pairwise", rss_sigma_db=3.0)


def test_unheard_pairs_need_a_listening_receiver_and_a_sender_on_air():
    rounds = {"a": (["b"], None), "b": (["a", "c"], None), "c": ([], None)}
    # a heard b, so it listens; c was heard by b, so it was on air; a did not hear c
    assert TeamLocalizer._unheard_pairs(rounds) == {"a": ["c"]}
    # c heard nobody: it may not have been listening, it says nothing
    assert "c" not in TeamLocalizer._unheard_pairs(rounds)
    assert TeamLocalizer._unheard_pairs({"a": ([], None)}) == {}


def _posterior(max_pathloss_db, heard, cells):
    t = TeamLocalizer(PLAN, RMAP, 6.0, **PAIR, max_pathloss_db=max_pathloss_db)
    for name in cells:
        t.join(name)
    for name in ("y", "z"):
        t.set_position(name, cells[name])
    t.beacon_round(0.0, heard)
    return t.candidate_state("x").weights


def test_a_beacon_not_heard_moves_belief_away_from_the_silent_sender():
    """y and z are placed (anchors).  x hears z but not y, while z hears y: with the censored
    likelihood the cells from which x would surely have heard y lose weight; without it they keep
    what the heard beacon alone gives them."""
    xy = PLAN.cell_xy_m
    cells = {"y": 0, "z": int(np.argmax(np.hypot(*(xy - xy[0]).T))), "x": None}
    pl = RMAP.pathloss_db
    far = int(np.argmax(np.hypot(*(xy - xy[0]).T) - np.hypot(*(xy - xy[cells["z"]]).T)))  # near z, far from y
    cells["x"] = far
    heard = {"x": {"z": float(pl(cells["z"], far))}, "z": {"y": float(pl(cells["y"], cells["z"]))}}
    m_max = float(np.percentile(RMAP.pathloss_db(np.array([cells["y"]])[:, None], np.arange(PLAN.n_accessible)[None, :]), 30))
    w_off = _posterior(None, heard, cells)
    w_on = _posterior(m_max, heard, cells)
    near_y = pl(np.full(PLAN.n_accessible, cells["y"]), np.arange(PLAN.n_accessible)) < m_max - 10.0
    assert near_y.any()
    assert w_on[near_y].sum() < 0.2 * w_off[near_y].sum()
    assert w_on[far] > w_off[far]  # the truth gains


def test_max_pathloss_db_is_validated():
    with pytest.raises(ValueError, match="max_pathloss_db"):
        TeamLocalizer(PLAN, RMAP, 6.0, **PAIR, max_pathloss_db=float("nan"))


def test_a_links_own_threshold_censors_its_missed_beacons():
    """With ``link_max_pathloss_db`` (phones whose radios differ, clips_fusion.radio) x's missed
    beacon of y is censored at that link's threshold: the same posterior as an engine whose one
    m_max is that threshold, unlike the engine's own m_max."""
    from clips_fusion.radio import Unheard

    xy = PLAN.cell_xy_m
    cells = {"y": 0, "z": int(np.argmax(np.hypot(*(xy - xy[0]).T))), "x": None}
    pl = RMAP.pathloss_db
    far = int(np.argmax(np.hypot(*(xy - xy[0]).T) - np.hypot(*(xy - xy[cells["z"]]).T)))
    cells["x"] = far
    heard = {"x": {"z": float(pl(cells["z"], far))}, "z": {"y": float(pl(cells["y"], cells["z"]))}}
    row = RMAP.pathloss_db(np.array([cells["y"]])[:, None], np.arange(PLAN.n_accessible)[None, :])
    low, high = float(np.percentile(row, 30)), float(np.percentile(row, 70))

    def posterior(m_max, links):
        t = TeamLocalizer(PLAN, RMAP, 6.0, **PAIR, max_pathloss_db=m_max)
        t.link_max_pathloss_db = links
        for name in cells:
            t.join(name)
        for name in ("y", "z"):
            t.set_position(name, cells[name])
        t.beacon_round(0.0, heard)
        return t, t.candidate_state("x").weights

    t, w_link = posterior(high, {("x", "y"): low})
    assert [h[0] for h in t._pair_history[("x", "y")]] == [Unheard(low)]
    _, w_low = posterior(low, {})
    _, w_high = posterior(high, {})
    assert np.allclose(w_link, w_low) and not np.allclose(w_link, w_high)
