"""The joint engine (clips_fusion.joint): walls, replayed pair histories, a team on a floor plan."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clips_fusion.demo_scenario import FLOORPLANS, simulate_beacons, team_routes
from clips_fusion.floorplan import load_floorplan, parse_text_grid
from clips_fusion.joint import (JointParams, JointTeamLocalizer, ancestral_mean, ancestral_mean_reference, diverse_top, edge_weight,
                                duplicate_groups, merge_duplicates, merge_duplicates_reference,
                                segment_hits_wall, segment_hits_wall_reference, start_cells, team_bp)
from clips_fusion.locate import EVENT_DISPLACEMENT, merge_events
from clips_fusion.rssmap import PathLossModel, RssMap, model_pathloss_db
from clips_fusion.scenario import group_rounds
from pdr.displacement import Displacement

from conftest import SMALL_PLAN_TEXT

PLAN = parse_text_grid(SMALL_PLAN_TEXT)
DEMO = Path(__file__).resolve().parents[1] / "recordings" / "demo"


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-4.0, 40.0)] * 4), min_size=1, max_size=8))
def test_segment_wall_test_agrees_with_the_reference(segs):
    s = np.array(segs, dtype=float)
    a, b = s[:, :2], s[:, 2:]
    assert np.array_equal(segment_hits_wall(PLAN, a, b), segment_hits_wall_reference(PLAN, a, b))


def test_params_are_validated():
    with pytest.raises(ValueError, match="heading_offsets_deg"):
        JointParams(heading_offsets_deg=())
    with pytest.raises(ValueError, match="wall_likelihood"):
        JointParams(wall_likelihood=2.0)
    with pytest.raises(ValueError, match="max_hypotheses"):
        JointParams(max_hypotheses=3)
    with pytest.raises(ValueError, match="bp_edge_weight"):
        JointParams(bp_edge_weight=0.0)
    with pytest.raises(ValueError, match="cap_block_m"):
        JointParams(cap_block_m=-1.0)
    with pytest.raises(ValueError, match="merge_duplicates_m"):
        JointParams(merge_duplicates_m=0.0)
    with pytest.raises(ValueError, match="branch_parents_factor"):
        JointParams(branch_parents_factor=0.5)
    with pytest.raises(ValueError, match="coarse_refine = 1 must be true, false or null"):
        JointParams(coarse_refine=1)


@pytest.mark.parametrize("plan", ["small", "building48", "corridors48"])
@pytest.mark.parametrize("spacing_m", [None, 2.0, 4.0, 6.0, 9.0])
def test_start_lattice_covers_every_accessible_cell(plan, spacing_m):
    """One start per k x k block that holds an accessible cell: every accessible cell has a start
    in its own block (so within (k - 1)·√2 cells), and no block has two."""
    fp = PLAN if plan == "small" else load_floorplan(FLOORPLANS / f"{plan}.txt")
    cells = start_cells(fp, spacing_m)
    assert np.all(np.diff(cells) > 0) and cells.min() >= 0 and cells.max() < fp.n_accessible
    k = 1 if spacing_m is None else max(1, round(spacing_m / fp.cell_m))
    rc = fp.accessible_rc
    block = lambda i: (int(rc[i, 0]) // k, int(rc[i, 1]) // k)  # noqa: E731
    owners = [block(i) for i in cells]
    assert len(set(owners)) == len(owners)
    assert set(owners) == {block(i) for i in range(fp.n_accessible)}
    if spacing_m is None:
        assert len(cells) == fp.n_accessible


def test_a_start_lattice_thins_the_hypotheses():
    rmap = RssMap.from_matrix(model_pathloss_db(PLAN, PathLossModel()))
    eng = JointTeamLocalizer(PLAN, rmap, JointParams(start_spacing_m=4.0))
    eng.join("a")
    n = len(start_cells(PLAN, 4.0))
    assert n < PLAN.n_accessible
    assert len(eng.members["a"].hyps) == n * len(eng.params.heading_offsets_deg)
    with pytest.raises(ValueError, match="start_spacing_m"):
        JointParams(start_spacing_m=0.0)


def _walk(route_xy, speed_mps, t0_s, dt_s=0.5):
    seg = np.hypot(*np.diff(route_xy, axis=0).T)
    s = np.r_[0.0, np.cumsum(seg)]
    t = t0_s + np.arange(0.0, s[-1] / speed_mps, dt_s)
    d = (t - t0_s) * speed_mps
    return t, np.column_stack([np.interp(d, s, route_xy[:, 0]), np.interp(d, s, route_xy[:, 1])])


def _events(t_s, xy_m, delta_deg, cell_m=2.0):
    """Displacement events every cell_m of the true track, rotated by a heading offset δ (the
    phone's compass error: the walked heading θ is read as θ + δ)."""
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy_m, axis=0).T))]
    marks = np.arange(cell_m, s[-1], cell_m)
    ts = np.interp(marks, s, t_s)
    pts = np.column_stack([np.interp(marks, s, xy_m[:, 0]), np.interp(marks, s, xy_m[:, 1])])
    d = np.diff(np.vstack([xy_m[:1], pts]), axis=0)
    c, sn = np.cos(np.radians(delta_deg)), np.sin(np.radians(delta_deg))
    d = np.column_stack([c * d[:, 0] + sn * d[:, 1], -sn * d[:, 0] + c * d[:, 1]])
    return [Displacement(float(t), float(v[0]), float(v[1]), ((0.04, 0.0), (0.0, 0.04))) for t, v in zip(ts, d)]


def _team_engine(offsets_deg, walk_m, params, stop_t_s=np.inf, check_joined=None):
    """Members a, b, … on building48 walking ``walk_m`` with the given compass offsets; beacons
    N(0, 4 dB); the engine fed every event up to ``stop_t_s``.  ``check_joined(eng)`` runs after the
    joins.  Returns (floor plan, engine, tracks, names)."""
    fp = load_floorplan(FLOORPLANS / "building48.txt")
    rmap = RssMap.from_matrix(model_pathloss_db(fp, PathLossModel()))
    rng = np.random.default_rng(7)
    names = [chr(ord("a") + k) for k in range(len(offsets_deg))]
    routes = team_routes(fp, len(names), walk_m, rng)
    tracks = {n: _walk(r, 1.3, 0.0) for n, r in zip(names, routes)}
    log = simulate_beacons(tracks, fp, rmap, rng, sigma_db=4.0)
    rounds = group_rounds(log, 20.0, 1.0)
    disp = {n: _events(*tracks[n], d) for n, d in zip(names, offsets_deg)}
    eng = JointTeamLocalizer(fp, rmap, params)
    for n in names:
        eng.join(n, 0.0)
    if check_joined is not None:
        check_joined(eng)
    for t, kind, who, payload in merge_events(disp, rounds):
        if t > stop_t_s:
            break
        if kind == EVENT_DISPLACEMENT:
            eng.displacement(who, payload)
        else:
            eng.beacon_round(t, payload.pathloss_db)
    return fp, eng, tracks, names


@pytest.fixture(scope="module")
def team_run():
    """Four members on building48, phones whose headings are off by 0, +20, −30 and +10 degrees."""
    return _team_engine((0.0, 20.0, -30.0, 10.0), 90.0, JointParams(max_pathloss_db=115.0))


def test_a_team_with_rotated_compasses_converges_on_the_truth(team_run):
    fp, eng, tracks, names = team_run
    for n in names:
        st_ = eng.state(n)
        truth = tracks[n][1][-1]
        assert st_.converged, n
        assert np.hypot(*(np.array(st_.centre_xy_m) - truth)) <= 3.0, n
        assert st_.distance_at_convergence_m <= 60.0, n


def test_incremental_pair_histories_equal_a_replay(team_run):
    """M_ab summed round by round (through pruning) equals M_ab rebuilt from the kept rounds."""
    _, eng, _, names = team_run
    assert eng.pair
    for (a, b), M in eng.pair.items():
        kept = M.copy()
        eng._make_pair(a, b)
        assert np.allclose(eng.pair[(a, b)], kept)


def test_edge_weight_caps_the_weighted_degree():
    assert edge_weight(None, 4) == pytest.approx(0.5) and edge_weight(None, 2) == 1.0
    assert edge_weight(0.6, 16) == 0.6  # no cap: the constant
    assert edge_weight(0.6, 6, 3.0, 5) == 0.6  # 0.6 x 5 neighbours = 3: the cap does not bind
    assert edge_weight(0.6, 16, 3.0, 15) == pytest.approx(0.2)
    assert edge_weight(None, 16, 3.0, 15) == pytest.approx(0.125)  # 2/n is below the cap
    assert edge_weight(0.6, 16, 3.0, 0) == 0.6  # nobody heard anybody yet
    with pytest.raises(ValueError, match="bp_max_weighted_degree"):
        JointParams(bp_max_weighted_degree=0.0)


def test_the_degree_counts_the_members_heard_not_the_team():
    """ρ follows the pairs that exchanged beacons (a member nobody heard adds no neighbour)."""
    rmap = RssMap.from_matrix(model_pathloss_db(PLAN, PathLossModel()))
    eng = JointTeamLocalizer(PLAN, rmap, JointParams(bp_every_rounds=1, bp_max_weighted_degree=0.5))
    for n in "abc":
        eng.join(n)
    eng.beacon_round(1.0, {"a": {"b": 70.0}, "b": {"a": 71.0}})
    assert eng.bp_rho == pytest.approx(0.5)  # degree 1 (a-b): min(0.6, 0.5 / 1)
    eng.beacon_round(2.0, {"a": {"b": 70.0, "c": 80.0}, "c": {"a": 79.0}})
    assert eng.bp_rho == pytest.approx(0.25)  # a now has 2 neighbours: 0.5 / 2


def test_the_team_runs_bp_with_the_constant_edge_weight(team_run):
    _, eng, _, names = team_run
    assert eng.bp_rho == pytest.approx(0.6)  # no cap by default: the constant edge weight


def test_a_known_start_collapses_the_hypotheses_to_it():
    rmap = RssMap.from_matrix(model_pathloss_db(PLAN, PathLossModel()))
    eng = JointTeamLocalizer(PLAN, rmap)
    eng.join("a")
    assert len(eng.members["a"].hyps) == PLAN.n_accessible * len(eng.params.heading_offsets_deg)
    cell = 5
    st_ = eng.set_position("a", cell)
    assert np.allclose(st_.centre_xy_m, PLAN.cell_xy_m[cell])
    assert st_.radius_m < 1e-9


def test_clips_locate_engine_joint_end_to_end(tmp_path, capsys):
    """`clips locate --engine joint` on a small generated scenario: outputs written, JSON summary."""
    import json
    import warnings

    from clips_fusion.cli import main
    from clips_fusion.demo_scenario import DemoConfig, build_demo_scenario

    d = tmp_path / "small"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        build_demo_scenario(d, DemoConfig(n_members=3, floorplan="small20.txt", walk_m=40, fs_hz=25.0))
        code = main(["locate", str(d), "--out", str(tmp_path / "out"), "--engine", "joint", "--json", "--quiet",
                     "--no-figures", "--joint-option", "heading_offsets_deg=[-15, 0, 15]", "--joint-option", "branch_jitter_m=1"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    members = summary["members"] if isinstance(summary, dict) and "members" in summary else summary
    assert len(members) == 3
    rows = (tmp_path / "out" / "positions.csv").read_text().splitlines()
    assert rows[0].startswith("t_s,member,x_m,y_m,n_candidates,converged")
    assert len(rows) > 10
    runs = [json.loads(p.read_text()) for p in (tmp_path / "out").glob("*.json")]
    assert any(r.get("settings", {}).get("engine_options") == {"heading_offsets_deg": [-15, 0, 15], "branch_jitter_m": 1}
               for r in runs if isinstance(r, dict))


def test_releasing_the_rss_map_keeps_the_quantised_path_loss_and_the_results(monkeypatch):
    """``release_rssmap`` builds the quantised path loss and lets the map go (the scores are the same;
    the formula's reference needs the map); where the matrix is too large it keeps the map."""
    import clips_fusion.joint as J

    rmap = RssMap.from_matrix(model_pathloss_db(PLAN, PathLossModel()))
    ca, cb = np.array([0, 3, -1, 7]), np.array([5, 1, 2])
    kept = JointTeamLocalizer(PLAN, rmap, JointParams(max_pathloss_db=110.0))
    want = kept._loglik(ca, cb, 70.0, None)
    eng = JointTeamLocalizer(PLAN, rmap, JointParams(max_pathloss_db=110.0))
    assert eng.release_rssmap() and eng.rssmap is None and eng._Lq is not None
    assert not eng.release_rssmap()  # nothing left to let go
    assert np.array_equal(eng._loglik(ca, cb, 70.0, None), want)
    with pytest.raises(ValueError, match="release_rssmap"):
        eng._loglik_reference(ca, cb, 70.0)
    monkeypatch.setattr(J, "LQ_MAX_BYTES", 2 * PLAN.n_accessible ** 2 - 1)
    big = JointTeamLocalizer(PLAN, rmap)
    assert not big.release_rssmap() and big.rssmap is rmap


def test_clips_locate_lets_the_rss_map_go_for_the_joint_team_run_and_reports_the_same(tmp_path, monkeypatch):
    """``run_locate`` with the joint engine lets its RSS map go before the team run (the summary's
    radio offsets from the truth read first): timelines, summaries and offsets equal those of a run
    that keeps the map."""
    import warnings

    from clips_fusion.demo_scenario import DemoConfig, build_demo_scenario
    from clips_fusion.locate import LocateSettings, run_locate
    from clips_fusion.scenario import load_scenario

    d = tmp_path / "small"
    released = []
    release = JointTeamLocalizer.release_rssmap

    def spy(self):
        released.append(release(self))
        return released[-1]

    results = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        build_demo_scenario(d, DemoConfig(n_members=3, floorplan="small20.txt", walk_m=40, fs_hz=25.0))
        # (the compass check after the run reads the map, so the map goes only when the check is off)
        settings = LocateSettings(engine="joint", engine_options={"heading_offsets_deg": (-15.0, 0.0, 15.0)},
                                  compass_check="off")
        for keep in (False, True):
            monkeypatch.setattr(JointTeamLocalizer, "release_rssmap", (lambda self: False) if keep else spy)
            results.append(run_locate(load_scenario(d), settings))
    assert released == [True]
    let_go, kept = results
    assert let_go.radio == kept.radio and let_go.radio is not None
    assert let_go.summaries == kept.summaries
    for m, tl in kept.timelines.items():
        assert np.array_equal(let_go.timelines[m].xy_m, tl.xy_m, equal_nan=True)
        assert np.array_equal(let_go.timelines[m].converged, tl.converged)


def test_locate_settings_validate_the_engine():
    from clips_fusion.locate import LocateSettings

    with pytest.raises(ValueError, match="engine"):
        LocateSettings(engine="magic")


@settings(max_examples=20, deadline=None)
@given(st.lists(st.integers(-1, PLAN.n_accessible - 1), min_size=1, max_size=12),
       st.lists(st.integers(-1, PLAN.n_accessible - 1), min_size=1, max_size=12),
       st.lists(st.one_of(st.none(), st.floats(40.0, 130.0)), min_size=1, max_size=2))
def test_tabulated_beacon_likelihood_agrees_with_the_formula(ca, cb, losses_db):
    """One round's beacons of a pair (one or both ways, heard or not), tabulated and gathered, against
    the formula summed over them."""
    rmap = RssMap.from_matrix(model_pathloss_db(PLAN, PathLossModel()))
    eng = JointTeamLocalizer(PLAN, rmap, JointParams(max_pathloss_db=110.0))
    ca, cb = np.array(ca), np.array(cb)
    fast = eng._loglik(ca, cb, *losses_db)
    ref = sum(eng._loglik_reference(ca, cb, m_db) for m_db in losses_db)
    assert fast.shape == ref.shape == (len(ca), len(cb))
    # the stored loss is off by at most LOSS_STEP_DB / 2, and |d log-likelihood / dL| stays below
    # 3 / σ (the slope z/σ of the Gaussian, z < 3 before the outlier floor ε takes over)
    from clips_fusion.joint import LOSS_STEP_DB

    assert np.allclose(fast, ref, rtol=0, atol=len(losses_db) * LOSS_STEP_DB / 2 * 3 / eng.params.sigma_db + 1e-5)


def test_quantised_path_loss_is_read_by_columns_and_falls_back_to_the_formula(monkeypatch):
    """The map's columns give the same quantised path loss as its full matrix (floors beyond 6,000
    cells no longer fall back to the formula, 12x slower per round); a map too large for it, or a
    map object without columns beyond 6,000 cells, uses the formula."""
    import clips_fusion.joint as J

    rmap = RssMap.from_matrix(model_pathloss_db(PLAN, PathLossModel()))
    eng = JointTeamLocalizer(PLAN, rmap)
    assert eng._quantise_pathloss()
    L = rmap.matrix().astype(np.float64)
    assert eng._L0 == L.min()
    assert np.array_equal(eng._Lq, np.rint((L - L.min()) / J.LOSS_STEP_DB).astype(np.uint16))
    assert eng._levels_db[-1] == pytest.approx(L.max(), abs=J.LOSS_STEP_DB)
    monkeypatch.setattr(J, "LQ_MAX_BYTES", 2 * PLAN.n_accessible ** 2 - 1)
    small = JointTeamLocalizer(PLAN, rmap)
    assert not small._quantise_pathloss() and small._Lq is None
    ca, cb = np.arange(5), np.arange(3, 9)
    assert np.allclose(small._loglik(ca, cb, 80.0), small._loglik_reference(ca, cb, 80.0), atol=1e-5)
    assert np.allclose(small._loglik(ca, cb, 80.0), eng._loglik(ca, cb, 80.0), atol=J.LOSS_STEP_DB / 2 * 3 / 6.0 + 1e-5)


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 6), st.integers(1, 6), st.integers(0, 2**31 - 1))
def test_bp_message_sum_agrees_with_scipy_logsumexp(n_rows, n_cols, seed):
    from scipy.special import logsumexp

    from clips_fusion.bp import log_marginal_over_rows

    rng = np.random.default_rng(seed)
    F = rng.normal(0, 20, (n_rows, n_cols)).astype(np.float32)
    inc = rng.normal(0, 20, n_rows).astype(np.float32)
    F[rng.random(F.shape) < 0.2] = -np.inf  # ruled-out pairs
    with np.errstate(divide="ignore", invalid="ignore"):
        ref = logsumexp(F.astype(float) + inc[:, None].astype(float), axis=0)
    got = log_marginal_over_rows(F, inc)
    assert np.array_equal(np.isfinite(got), np.isfinite(ref))
    ok = np.isfinite(ref)
    assert np.allclose(got[ok], ref[ok], rtol=1e-5, atol=1e-3)


@pytest.mark.parametrize("cell", [0, 5, 17])
def test_branching_adds_position_children_except_into_walls(cell):
    """A re-anchoring gives the δ children at the parent's place, and one child per accessible
    neighbour one cell east, west, north and south (branch_jitter_m None: one cell)."""
    rmap = RssMap.from_matrix(model_pathloss_db(PLAN, PathLossModel()))
    eng = JointTeamLocalizer(PLAN, rmap, JointParams(heading_offsets_deg=(0.0,)))
    eng.join("a")
    eng.set_position("a", cell)
    m = eng.members["a"]
    eng._regrid(m, relative=True)
    xy0 = PLAN.cell_xy_m[cell]
    steps = np.array([[2.0, 0.0], [-2.0, 0.0], [0.0, 2.0], [0.0, -2.0]])
    open_ = [s for s in steps if PLAN.cell_index_at_xy((xy0 + s)[None, :])[0] >= 0]
    n_delta = len(eng.params.branch_offsets_deg) * len(eng.params.branch_scales)  # δ x κ children
    assert len(m.hyps) == n_delta + len(open_)
    moved = m.hyps.xy - xy0
    assert np.allclose(moved[:n_delta], 0.0)
    assert sorted(map(tuple, moved[n_delta:].round(9))) == sorted(map(tuple, np.array(open_).round(9)))
    assert np.all(PLAN.cell_index_at_xy(m.hyps.xy) >= 0)
    off = JointTeamLocalizer(PLAN, rmap, JointParams(heading_offsets_deg=(0.0,), branch_jitter_m=0.0))
    off.join("a")
    off.set_position("a", cell)
    off._regrid(off.members["a"], relative=True)
    assert len(off.members["a"].hyps) == n_delta


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 5), st.floats(-30, 5), st.floats(-30, 5)), min_size=1, max_size=40),
       st.booleans())
def test_merge_duplicates_agrees_with_the_reference(rows, with_belief):
    g = np.array([r[0] for r in rows])
    g = np.unique(g, return_inverse=True)[1]  # labels 0 .. G-1, as duplicate_groups gives them
    u = np.array([r[1] for r in rows])
    b = np.array([r[2] for r in rows]) if with_belief else None
    rep, mu, mb = merge_duplicates(g, u, b)
    r_rep, r_mu, r_mb = merge_duplicates_reference(g, u, b)
    assert np.array_equal(rep, r_rep)
    assert np.allclose(mu, r_mu)
    assert (mb is None) == (r_mb is None) and (mb is None or np.allclose(mb, r_mb))
    assert sorted(g[rep]) == list(range(g.max() + 1))  # one per group


def test_duplicate_groups_key_on_position_offset_and_scale():
    xy = np.array([[0.1, 0.1], [0.4, 0.2], [0.6, 0.2], [0.1, 0.1], [0.1, 0.1]])
    delta = np.radians([0.0, 0.0, 0.0, 5.0, 0.0])
    scale = np.array([1.0, 1.0, 1.0, 1.0, 1.05])
    g = duplicate_groups(xy, delta, scale, 0.5)
    assert g[0] == g[1] and len(set(g)) == 4  # 0 and 1 share a 0.5 m square, δ and κ; the others differ in one


def test_a_reanchoring_merges_children_that_will_move_alike():
    """Two hypotheses a cell apart with one δ and κ: the western one's child one cell east stands
    where the eastern one's unmoved child stands.  The re-anchoring keeps one of them, with the
    pair's summed probability, so no probability is lost and no two hypotheses are copies."""
    from scipy.special import logsumexp

    rmap = RssMap.from_matrix(model_pathloss_db(PLAN, PathLossModel()))
    west = next(c for c in range(PLAN.n_accessible)
                if PLAN.cell_index_at_xy((PLAN.cell_xy_m[c] + [2.0, 0.0])[None, :])[0] >= 0)
    east = int(PLAN.cell_index_at_xy((PLAN.cell_xy_m[west] + [2.0, 0.0])[None, :])[0])
    masses = {}
    for merge in (0.5, None):
        eng = JointTeamLocalizer(PLAN, rmap, JointParams(heading_offsets_deg=(0.0,), merge_duplicates_m=merge))
        eng.join("a")
        eng.set_position("a", west)
        m = eng.members["a"]
        m.hyps = m.hyps.take(np.array([0, 0]))
        m.hyps.xy = m.hyps.anchor_xy = PLAN.cell_xy_m[[west, east]].astype(float)
        m.hyps.cell = np.array([west, east])
        m.hyps.unary = np.log([0.25, 0.75])
        eng._regrid(m, relative=True)
        g = duplicate_groups(m.hyps.xy, m.hyps.delta, m.hyps.scale, 0.5)
        masses[merge] = (len(m.hyps), len(set(g.tolist())), float(logsumexp(m.hyps.unary)))
    n_merged, n_distinct, mass = masses[0.5]
    n_plain, n_plain_distinct, plain_mass = masses[None]
    assert n_merged == n_distinct == n_plain_distinct < n_plain  # the copies are gone, nothing else
    assert n_plain - n_merged == 2  # west's east child = east's unmoved child, and east's west child = west's
    assert mass == pytest.approx(plain_mass)  # the probability of the copies is kept


@pytest.fixture(scope="module")
def coarse_run():
    """Three members (default: coarse pairs), the first 15 s: they enter the pair factors at once, by
    units, and are pruned (on their belief) while on them."""
    def joined(eng):
        assert all(m.unit is not None for m in eng.members.values()) and len(eng.pair) == 3

    fp, eng, _, names = _team_engine((0.0, 15.0, -15.0), 60.0, JointParams(max_pathloss_db=115.0),
                                     stop_t_s=15.0, check_joined=joined)
    assert all(len(eng.members[n].hyps) < 5 * fp.n_accessible for n in names)  # pruned while on units
    return fp, eng, names


def test_coarse_units_group_hypotheses_of_one_block_and_offset(coarse_run):
    fp, eng, names = coarse_run
    from scipy.special import logsumexp

    assert any(eng.members[n].unit is not None for n in names)  # still on units after 15 s
    for n in names:
        m = eng.members[n]
        if m.unit is None:
            continue
        assert len(m.reps) <= eng.params.max_hypotheses
        assert np.array_equal(np.unique(m.unit), np.arange(len(m.reps)))  # no empty unit is kept
        assert np.allclose(m.hyps.delta, m.reps.delta[m.unit])  # a unit is one compass offset
        ref = np.array([logsumexp(m.hyps.unary[m.unit == u]) for u in range(len(m.reps))])
        assert np.allclose(eng._pair_unary(m), ref)


def test_coarse_pair_histories_equal_a_replay(coarse_run):
    _, eng, _ = coarse_run
    assert eng.pair
    for (a, b), M in list(eng.pair.items()):
        kept = M.copy()
        eng._make_pair(a, b)
        assert eng.pair[(a, b)].shape == kept.shape
        assert np.allclose(eng.pair[(a, b)], kept)


def test_coarse_refine_forms_finer_units_as_the_walls_prune():
    """``coarse_refine``: with a cap of 1,000 the first units are 4 x 4 blocks; once the pruning
    leaves few enough hypotheses, the units are formed again on finer blocks (one block and one δ
    each, represented by a hypothesis of their own), and the pair matrices equal a replay."""
    from clips_fusion.joint import start_blocks

    seen = []

    def joined(eng):
        refine = eng._refine_units

        def checked(m):
            before = m.unit_k
            refine(m)
            if m.unit_k == before:
                return
            fp = eng.floorplan
            block = start_blocks(fp, m.unit_k)[0]
            start, rep_start = fp.cell_index_at_xy(m.hyps.anchor_xy), fp.cell_index_at_xy(m.reps.anchor_xy)
            pairs_replayed = []
            for key in [k for k in eng.pair if m.name in k]:
                kept = eng.pair[key].copy()
                eng._make_pair(*key)
                pairs_replayed.append(kept.shape == (len(m.reps), len(eng._pair_hist(key[1])))
                                      if key[0] == m.name else kept.shape[1] == len(m.reps))
                pairs_replayed.append(np.allclose(eng.pair[key], kept))
            seen.append(dict(
                finer=m.unit_k < before,
                fits=len(m.reps) <= 1000 and np.array_equal(np.unique(m.unit), np.arange(len(m.reps))),
                one_block=np.array_equal(block[start], block[rep_start][m.unit]),
                one_delta=np.allclose(m.hyps.delta, m.reps.delta[m.unit]),
                pairs=bool(pairs_replayed) and all(pairs_replayed)))
        eng._refine_units = checked

    _team_engine((0.0, 15.0, -15.0), 60.0, JointParams(max_pathloss_db=115.0, max_hypotheses=1000, coarse_refine=True),
                 stop_t_s=30.0, check_joined=joined)
    assert len(seen) >= 3, "the members' units were not refined"
    for s in seen:
        assert all(s.values()), s


def test_coarse_prune_nats_is_the_cut_on_units():
    """A member on units keeps every hypothesis within ``coarse_prune_nats`` of its best, so a
    wider cut keeps more of them; None is ``prune_nats``."""
    def run(**kw):
        params = JointParams(max_pathloss_db=115.0, coarse_refine=True, **kw)
        return _team_engine((0.0, 15.0, -15.0), 60.0, params, stop_t_s=10.0)[1]

    narrow, wide = run(coarse_prune_nats=8.0), run(coarse_prune_nats=30.0)
    default, same = run(), run(coarse_prune_nats=12.0)
    on_units = [n for n in narrow.members if narrow.members[n].unit is not None and wide.members[n].unit is not None]
    assert on_units
    for n in on_units:
        assert len(wide.members[n].hyps) > len(narrow.members[n].hyps)
    for n in default.members:
        assert np.array_equal(default.members[n].hyps.unary, same.members[n].hyps.unary)
    with pytest.raises(ValueError, match="coarse_prune_nats"):
        JointParams(coarse_prune_nats=0.5)


@pytest.mark.parametrize("coarse_refine, n_members, on", [
    (None, 6, False), (None, 7, True), (None, 12, True), (True, 2, True), (False, 12, False)])
def test_coarse_refine_by_default_from_the_seventh_member(coarse_refine, n_members, on):
    from clips_fusion.joint import COARSE_REFINE_MIN_MEMBERS

    assert COARSE_REFINE_MIN_MEMBERS == 7
    fp = PLAN
    eng = JointTeamLocalizer(fp, RssMap.from_matrix(model_pathloss_db(fp, PathLossModel())),
                             JointParams(coarse_refine=coarse_refine))
    for k in range(n_members):
        eng.join(f"m{k}", 0.0)
    assert eng._coarse_refine() is on


@pytest.mark.parametrize("options, message", [
    (["nonsense=1"], "not a parameter of the joint engine"),
    (["start_spacing_m"], "give KEY=VALUE"),
    (["start_spacing_m=six"], "VALUE must be JSON"),
    (["start_spacing_m=-1"], "start_spacing_m"),
    (["heading_offsets_deg=5"], "takes a [list]"),
    (["max_hypotheses=[1,2]"], "single value"),
])
def test_joint_options_on_the_command_line_are_validated(tmp_path, capsys, options, message):
    from clips_fusion.cli import main

    args = ["locate", str(DEMO), "--out", str(tmp_path / "o"), "--engine", "joint", "--quiet"]
    for o in options:
        args += ["--joint-option", o]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and message in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_joint_options_need_the_joint_engine(tmp_path, capsys):
    from clips_fusion.cli import main

    assert main(["locate", str(DEMO), "--out", str(tmp_path / "o"), "--engine", "clips",
                 "--joint-option", "coarse_pairs=true"]) == 2
    assert "--engine joint" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_auto_engine_picks_joint_for_small_teams_only():
    from clips_fusion.locate import AUTO_JOINT_MAX_MEMBERS, choose_engine

    assert choose_engine("auto", 1) == "joint"
    assert choose_engine("auto", AUTO_JOINT_MAX_MEMBERS) == "joint"
    assert choose_engine("auto", AUTO_JOINT_MAX_MEMBERS + 1) == "clips"
    assert choose_engine("clips", 2) == "clips" and choose_engine("joint", 30) == "joint"
    with pytest.raises(ValueError, match="allowed: auto, clips, joint"):
        choose_engine("fastest", 3)


def test_make_engine_follows_the_choice():
    from clips_fusion.locate import AUTO_JOINT_MAX_MEMBERS, LocateSettings, make_engine
    from clips_fusion.team import TeamLocalizer

    fp = PLAN
    rm = RssMap.from_matrix(model_pathloss_db(fp, PathLossModel()))
    names = [f"m{k}" for k in range(AUTO_JOINT_MAX_MEMBERS + 1)]
    assert isinstance(make_engine(fp, rm, 10.0, names[:3], LocateSettings()), JointTeamLocalizer)
    assert isinstance(make_engine(fp, rm, 10.0, names, LocateSettings()), TeamLocalizer)
    assert isinstance(make_engine(fp, rm, 10.0, names[:3], LocateSettings(engine="clips")), TeamLocalizer)


def test_joint_options_refused_when_auto_picks_the_paper_engine(tmp_path, capsys):
    """A team one larger than auto's limit (the demo's five recordings, reused): auto runs the
    paper's engine, so --joint-option is an error before any work, and it says how to get the joint
    engine."""
    import shutil

    from clips_fusion.cli import main
    from clips_fusion.locate import AUTO_JOINT_MAX_MEMBERS

    folder = tmp_path / "big"
    shutil.copytree(DEMO, folder)
    toml = (folder / "scenario.toml").read_text()
    extra = []
    blocks = toml.split("[[members]]")[1:]
    n = AUTO_JOINT_MAX_MEMBERS + 1
    for k in range(n - len(blocks)):
        block = blocks[k % len(blocks)]
        first = block.strip().splitlines()[0]
        extra.append("[[members]]\n" + block.replace(first, f'name = "extra{k}"', 1))
    (folder / "scenario.toml").write_text(toml.rstrip() + "\n\n" + "\n".join(extra))
    assert main(["locate", str(folder), "--out", str(tmp_path / "o"), "--quiet",
                 "--joint-option", "coarse_pairs=true"]) == 2
    err = capsys.readouterr().err
    # (a warning first: the copies share the demo's recordings)
    line = next(ln for ln in err.splitlines() if ln.startswith("error:"))
    assert f"{n} members" in line and "--engine joint" in line
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- BP and the cap


def _brute_marginals(unary, factors):
    """Exact log marginals of p(x) ∝ Π exp(u_a) Π_{a<b} exp(M_ab) by enumeration (tiny teams)."""
    names = list(unary)
    sizes = [len(unary[a]) for a in names]
    logp = np.zeros(sizes)
    for k, a in enumerate(names):
        shape = [1] * len(names)
        shape[k] = sizes[k]
        logp = logp + unary[a].reshape(shape)
    for (a, b), F in factors.items():
        ka, kb = names.index(a), names.index(b)
        if ka < kb:
            shape = [1] * len(names)
            shape[ka], shape[kb] = sizes[ka], sizes[kb]
            logp = logp + F.reshape(shape)
    logp -= logp.max()
    p = np.exp(logp)
    p /= p.sum()
    return {a: p.sum(axis=tuple(j for j in range(len(names)) if j != k)) for k, a in enumerate(names)}


def _float32(pairs):
    return {key: F.astype(np.float32) for key, F in pairs.items()}


def _normalised(logb):
    w = np.exp(logb - logb.max())
    return w / w.sum()


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_bp_is_exact_on_a_chain(seed):
    """Sum-product BP (ρ = 1) on a tree — a chain of three members — gives the exact marginals."""
    rng = np.random.default_rng(seed)
    unary = {a: rng.normal(0, 1, n) for a, n in (("a", 4), ("b", 3), ("c", 5))}
    pairs = {("a", "b"): rng.normal(0, 2, (4, 3)), ("b", "c"): rng.normal(0, 2, (3, 5))}
    factors = _float32(pairs)
    _, into = team_bp(unary, factors, {}, rho=1.0, damping=0.0, iterations=20, tolerance_nats=1e-9)
    exact = _brute_marginals(unary, factors)
    for a in unary:
        np.testing.assert_allclose(_normalised(unary[a] + into[a]), exact[a], atol=1e-4)


def _two_mode_team(n_members=4, coupling=3.0, bias=0.3):
    """Members with two hypotheses each ("here", "there"): the pair factors favour agreement
    (``coupling`` nats), a weak unary ``bias`` favours "here" — a team that is almost symmetric."""
    names = [f"m{k}" for k in range(n_members)]
    unary = {a: np.array([bias, 0.0]) for a in names}
    agree = np.array([[coupling, 0.0], [0.0, coupling]])
    pairs = {(a, b): agree for i, a in enumerate(names) for b in names[i + 1:]}
    return unary, _float32(pairs)


def test_tree_reweighted_bp_is_less_sure_than_bp_on_a_near_symmetric_team():
    """On a loopy team graph with two near-equal modes, plain BP puts far more mass on the leading
    mode than the exact marginal does; tree-reweighted BP with ρ = 2/n stays nearer to it."""
    unary, factors = _two_mode_team()
    exact = _brute_marginals(unary, factors)["m0"][0]
    _, into_bp = team_bp(unary, factors, {}, rho=1.0, damping=0.5, iterations=200, tolerance_nats=1e-9)
    _, into_trw = team_bp(unary, factors, {}, rho=0.5, damping=0.5, iterations=200, tolerance_nats=1e-9)
    p_bp = _normalised(unary["m0"] + into_bp["m0"])[0]
    p_trw = _normalised(unary["m0"] + into_trw["m0"])[0]
    assert 0.5 < exact < 0.9
    assert p_bp > 0.99  # the overconfidence the option is for
    assert abs(p_trw - exact) < abs(p_bp - exact) / 3


def test_team_bp_rho_one_is_the_engines_plain_bp_update():
    """ρ = 1 is plain sum-product: one undamped sweep from zero messages is log Σ exp(M + u)."""
    rng = np.random.default_rng(3)
    unary = {"a": rng.normal(0, 1, 3), "b": rng.normal(0, 1, 4)}
    factors = _float32({("a", "b"): rng.normal(0, 1, (3, 4))})
    msgs, _ = team_bp(unary, factors, {}, rho=1.0, damping=0.0, iterations=1)
    ref = np.log(np.exp(factors[("a", "b")] + unary["a"][:, None]).sum(axis=0))
    np.testing.assert_allclose(msgs[("a", "b")], ref - ref.max(), atol=1e-5)


def _diverse_top_reference(score, block, cap):
    n = len(score)
    if cap >= n:
        return list(range(n))
    order = sorted(range(n), key=lambda i: (-score[i], i))
    best_of_block = {}
    for i in order:
        best_of_block.setdefault(block[i], i)
    firsts = sorted(best_of_block.values(), key=lambda i: (-score[i], i))[: cap // 2]
    chosen = list(firsts)
    for i in order:
        if len(chosen) == cap:
            break
        if i not in firsts:
            chosen.append(i)
    return sorted(chosen)


@settings(max_examples=80, deadline=None)
@given(st.lists(st.tuples(st.integers(-20, 20), st.integers(0, 6)), min_size=1, max_size=40), st.integers(1, 45))
def test_diverse_top_agrees_with_the_reference(rows, cap):
    score = np.array([float(r[0]) for r in rows])
    block = np.array([r[1] for r in rows])
    got = diverse_top(score, block, cap)
    assert list(got) == _diverse_top_reference(list(score), list(block), cap)
    assert len(got) == min(cap, len(score))


def test_the_cap_keeps_a_foothold_in_every_block():
    """A leading mode with many hypotheses in one block and a weak second mode elsewhere: a plain
    top-k keeps only the leading block; diverse_top keeps the second mode's best too."""
    score = np.r_[np.linspace(0, -1, 50), [-30.0, -31.0]]
    block = np.r_[np.zeros(50, int), [7, 7]]
    assert 50 not in np.argsort(-score)[:10]
    kept = diverse_top(score, block, 10)
    assert 50 in kept and 51 not in kept and len(kept) == 10


def test_with_the_shift_check_a_member_latches_only_after_a_passed_check():
    """shift_check: every converged member has a passed rigid-shift check on record, and every
    failed check left its member unconverged at the time."""
    _, eng, _, names = _team_engine((0.0, 20.0, -30.0, 10.0), 70.0, JointParams(max_pathloss_db=115.0, shift_check=True))
    assert eng.shift_checks, "no member came near converging: the test says nothing"
    passed = {n for (n, _, mass, _, _) in eng.shift_checks if mass >= eng.params.shift_mass}
    for n in names:
        if eng.members[n].distance_at_convergence_m is not None:
            assert n in passed, n
    chk = eng.placement_check(names[0])
    assert np.array_equal(chk.shifts_m[0], [0.0, 0.0]) and 0.0 <= chk.mass <= 1.0 and np.isfinite(chk.scores[0])


def test_the_convergence_mass_changes_when_members_converge_not_their_belief_or_candidates(team_run):
    """converge_mass is the convergence rule only: with 0.8 and 0.9 the engine holds the same belief
    and reports the same candidate cells (candidate_mass); with 0.8 no member converges later, and
    the rigid-shift check keeps its own bar (shift_mass)."""
    _, lo, _, names = team_run  # the default, 0.8
    assert lo.params.converge_mass == 0.8
    _, hi, _, _ = _team_engine((0.0, 20.0, -30.0, 10.0), 90.0, JointParams(max_pathloss_db=115.0, converge_mass=0.9))
    some = False
    for n in names:
        a, b = lo.state(n), hi.state(n)
        assert np.array_equal(a.candidates, b.candidates) and np.allclose(a.weights, b.weights), n
        assert a.radius_m <= b.radius_m + 1e-9, n  # the disc holding 80 % is no larger than the one holding 90 %
        if b.distance_at_convergence_m is not None:
            assert a.distance_at_convergence_m is not None and a.distance_at_convergence_m <= b.distance_at_convergence_m, n
        some |= a.distance_at_convergence_m is not None
    assert some, "nobody converged: the test says nothing"


def test_joint_params_validate_the_masses():
    for name in ("converge_mass", "shift_mass", "candidate_mass"):
        with pytest.raises(ValueError, match=name):
            JointParams(**{name: 0.3})


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 6), st.integers(1, 5), st.integers(0, 2**32 - 1))
def test_ancestral_mean_agrees_with_the_reference(n_hyps, n_rounds, seed):
    rng = np.random.default_rng(seed)
    H = rng.normal(0.0, 20.0, (n_hyps, n_rounds, 2))
    H[rng.random((n_hyps, n_rounds)) < 0.3] = np.nan  # rounds before a hypothesis existed
    w = rng.random(n_hyps) * (rng.random(n_hyps) < 0.8)  # some weights exactly 0
    got, want = ancestral_mean(H, w), ancestral_mean_reference(H, w)
    chunked = ancestral_mean(H, w, rounds_per_chunk=2)  # a long mission, a few rounds at a time
    for g, r, c in zip(got, want, chunked):
        assert np.allclose(g, r, equal_nan=True, atol=1e-9)
        assert np.array_equal(g, c, equal_nan=True)


def test_ancestral_mean_validates_its_shapes():
    with pytest.raises(ValueError, match="hist_xy"):
        ancestral_mean(np.zeros((3, 4, 2)), np.ones(2))
    with pytest.raises(ValueError, match="rounds_per_chunk"):
        ancestral_mean(np.zeros((3, 4, 2)), np.ones(3), rounds_per_chunk=0)


def test_smoothed_tracks_place_the_whole_walk_before_the_members_converged(team_run):
    """The whole mission's evidence places each member from its start: the smoothed track is within
    2.5 m of the truth on the rounds *before* the member converged (when the online estimate had
    none or a wrong one), and over the whole walk."""
    fp, eng, tracks, names = team_run
    for n in names:
        tr = eng.smoothed_track(n)
        t, xy = tracks[n]
        assert tr.t_s.shape == (len(eng.rounds),) and tr.xy_m.shape == (len(eng.rounds), 2)
        inside = (tr.t_s >= t[0]) & (tr.t_s <= t[-1])
        truth = np.column_stack([np.interp(tr.t_s, t, xy[:, 0]), np.interp(tr.t_s, t, xy[:, 1])])
        err = np.hypot(*(tr.xy_m - truth).T)[inside]
        walked = np.interp(tr.t_s[inside], t, np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        before = walked < eng.state(n).distance_at_convergence_m
        assert before.sum() >= 5, n
        assert np.median(err[before]) <= 2.5, (n, np.median(err[before]))
        assert np.median(err) <= 2.0, (n, np.median(err))
        assert np.all(np.isfinite(tr.spread_m[inside]))


def _lone_member(**params):
    """building48, its model RSS map, and an engine with one member "a" joined (one heading offset, no shift check)."""
    fp = load_floorplan(FLOORPLANS / "building48.txt")
    rmap = RssMap.from_matrix(model_pathloss_db(fp, PathLossModel()))
    eng = JointTeamLocalizer(fp, rmap, JointParams(heading_offsets_deg=(0.0,), shift_check=False, **params))
    eng.join("a")
    return fp, eng


@pytest.mark.parametrize("release_on_jump", [True, False])
def test_a_fix_that_jumps_farther_than_the_walk_is_released(release_on_jump):
    """A converged member whose belief leaves the fix for a place it cannot have walked to (its
    hypotheses there died) is converged no more: the new place has to be earned again."""
    fp, eng = _lone_member(release_on_jump=release_on_jump)
    here = fp.n_accessible // 2
    far = int(np.argmax(np.hypot(*(fp.cell_xy_m - fp.cell_xy_m[here]).T)))
    eng.set_position("a", here)
    step = lambda k: eng.displacement("a", Displacement(float(k), 0.0, 0.0, ((0.04, 0.0), (0.0, 0.04))))
    for k in range(1, 4):
        st_ = step(k)
    assert st_.converged
    m = eng.members["a"]
    m.hyps.anchor_xy = fp.cell_xy_m[[far]].astype(float)  # the belief now sits 60+ m away, as tight as before
    m.hyps.cell = np.array([far])
    st_ = step(4)
    assert np.hypot(*(np.array(st_.centre_xy_m) - fp.cell_xy_m[far])) < 1.0
    assert st_.converged is (not release_on_jump)
    if release_on_jump:  # held there, it converges again after the usual hold
        assert [step(k).converged for k in range(5, 8)] == [False, False, True]


@pytest.mark.parametrize("release_hold", [1, 3])
def test_a_fix_whose_belief_widens_is_released_after_release_hold_events(release_hold):
    """A converged member whose credible radius grows past ``release_radius_m`` is released at the
    ``release_hold``-th such event in a row (1: at once), not before."""
    fp, eng = _lone_member(release_hold=release_hold)
    here = fp.n_accessible // 2
    d = np.hypot(*(fp.cell_xy_m - fp.cell_xy_m[here]).T)
    other = int(np.flatnonzero((d > 9.0) & (d < 12.0))[0])  # a second place 9-12 m away
    eng.set_position("a", here)
    step = lambda k: eng.displacement("a", Displacement(float(k), 0.0, 0.0, ((0.04, 0.0), (0.0, 0.04))))
    assert [step(k).converged for k in range(1, 4)] == [False, False, True]
    m = eng.members["a"]
    m.hyps = m.hyps.take(np.array([0, 0]))  # as likely here as there: 80 % of the belief spans ~10 m
    m.hyps.anchor_xy = m.hyps.anchor_xy.copy()
    m.hyps.anchor_xy[1] = fp.cell_xy_m[other]
    m.hyps.cell = np.array([here, other])
    wide = [step(k) for k in range(4, 8)]
    assert all(s.radius_m > eng.params.release_radius_m for s in wide)
    want = [k + 1 < release_hold for k in range(4)]
    assert [s.converged for s in wide] == want


@pytest.mark.parametrize("when_few", [False, True])
def test_a_paired_member_with_few_hypotheses_branches_after_a_cell(when_few):
    """``branch_when_few``: a paired member whose hypotheses' children all fit under the cap is
    re-anchored (children over δ and position) once it has walked a cell, not only every
    ``branch_every_m``; without it, it keeps its few until then."""
    fp, eng = _lone_member(branch_when_few=when_few)
    d = np.hypot(*(fp.cell_xy_m - fp.cell_xy_m[0]).T)
    eng.set_position("a", int(np.argmax(d > 20.0)))  # one hypothesis, paired
    m = eng.members["a"]
    assert m.paired and len(m.hyps) == 1
    cov = ((0.04, 0.0), (0.0, 0.04))
    eng.displacement("a", Displacement(1.0, 0.5, 0.0, cov))  # half a cell: no branching yet
    assert len(m.hyps) == 1
    for k in range(2, 6):
        eng.displacement("a", Displacement(float(k), 0.5, 0.0, cov))
    if when_few:  # 3 δ children and up to 4 position children per re-anchoring, a cell apart
        assert 3 <= len(m.hyps) <= eng.params.max_hypotheses and m.walked_at_branch_m > 0
        assert len(np.unique(np.round(m.hyps.delta, 6))) == 3
    else:
        assert len(m.hyps) == 1 and m.walked_at_branch_m == 0


# ----------------------------------------------------------------------------- a team that enters together (nineteenth session)


def test_team_entry_options_are_validated_and_the_shift_check_counts_every_crossing_from_a_fifth_off_the_plan():
    p = JointParams()
    assert p.shift_absolute_walls == 0.2 and p.coarse_bound is False and p.together_radius_m is None
    for bad in (dict(shift_absolute_walls=1.0), dict(shift_absolute_walls=-0.1), dict(together_radius_m=0.0),
                dict(together_rounds=0)):
        with pytest.raises(ValueError, match=next(iter(bad))):
            JointParams(**bad)


def test_placement_check_asks_for_absolute_walls(monkeypatch):
    import clips_fusion.ambiguity as A

    rmap = RssMap.from_matrix(model_pathloss_db(PLAN, PathLossModel()))
    seen = {}

    def fake(*args, **kwargs):
        seen.update(kwargs)
        return "checked"

    monkeypatch.setattr(A, "rigid_shift_mass", fake)
    for share, on in ((0.2, True), (None, False)):
        eng = JointTeamLocalizer(PLAN, rmap, JointParams(shift_absolute_walls=share))
        eng.join("a")
        assert eng.placement_check("a") == "checked"
        assert seen["absolute_walls"] is on and seen["absolute_min_off_share"] == (share or 0.0)


def test_pairs_held_together_get_the_edge_weight_of_their_group():
    """together_radius_m: pairs that heard each other near in enough rounds weigh min(ρ, 2 / (1 + s));
    the others keep ρ; off (None), ρ itself."""
    rmap = RssMap.from_matrix(model_pathloss_db(PLAN, PathLossModel()))
    eng = JointTeamLocalizer(PLAN, rmap, JointParams(together_radius_m=10.0, together_rounds=2))
    for m in "abcde":
        eng.join(m)
    group = "abce"  # four together, d far from c
    near = {x: {y: 50.0 for y in group if y != x} for x in group}
    near["c"]["d"] = 95.0
    near["d"] = {"c": 95.0}
    eng.beacon_round(1.0, near)
    pairs = [("a", "b"), ("a", "c"), ("b", "c"), ("c", "d"), ("a", "e"), ("b", "e"), ("c", "e")]
    assert eng._edge_weights(0.6, pairs) == 0.6  # one round: not yet held together
    eng.beacon_round(2.0, near)
    w = eng._edge_weights(0.6, pairs)
    assert all(w[p] == pytest.approx(0.5) for p in pairs if "d" not in p)  # a group of four: 2 / (1 + 3)
    assert w[("c", "d")] == 0.6
    assert eng._edge_weights(0.6, [("a", "b"), ("a", "c"), ("b", "c")]) == {p: 0.6 for p in [("a", "b"), ("a", "c"), ("b", "c")]}  # three: 2 / 3 > ρ
    off = JointTeamLocalizer(PLAN, rmap, JointParams())
    assert off._edge_weights(0.6, pairs) == 0.6


def test_coarse_bound_scores_each_beacon_at_the_best_path_loss_around_the_cells():
    """coarse_bound: the log-likelihood of a pair on units is the largest over the cells within the
    radius of each side's cell (heard: 0 inside the interval, else the Gaussian at its nearer end;
    missed: Φ at its largest loss), against a plain loop over the neighbours."""
    from clips_fusion.radio import Unheard

    rmap = RssMap.from_matrix(model_pathloss_db(PLAN, PathLossModel()))
    eng = JointTeamLocalizer(PLAN, rmap, JointParams(coarse_bound=True))
    assert eng._quantise_pathloss()
    rc, grid = PLAN.accessible_rc, PLAN.index_grid

    def around(c, r):
        out = []
        for dr in range(-r, r + 1):
            for dc in range(-r, r + 1):
                rr, cc = rc[c, 0] + dr, rc[c, 1] + dc
                k = grid[rr, cc] if 0 <= rr < grid.shape[0] and 0 <= cc < grid.shape[1] else -1
                out.append(k if k >= 0 else c)
        return out

    rng = np.random.default_rng(3)
    ca, cb = rng.integers(0, PLAN.n_accessible, 9), rng.integers(0, PLAN.n_accessible, 7)
    for radii in ((2, 0), (0, 2), (2, 2), (1, 2)):
        got = eng._loglik(ca, cb, 62.0, Unheard(100.0), radii=radii)
        want = np.zeros_like(got)
        for i, a in enumerate(ca):
            for j, b in enumerate(cb):
                L = np.array([eng._levels_db[eng._Lq[x, y]] for x in around(a, radii[0]) for y in around(b, radii[1])])
                lo, hi = L.min(), L.max()
                heard = 0.0 if lo <= 62.0 <= hi else float(eng._loglik_of_loss(np.array([lo if 62.0 < lo else hi]), 62.0)[0])
                want[i, j] = heard + float(eng._loglik_of_loss(np.array([hi]), Unheard(100.0))[0])
        np.testing.assert_allclose(got, want, atol=1e-5)
        assert (got >= eng._loglik(ca, cb, 62.0, Unheard(100.0)) - 1e-5).all()  # an upper bound of the cells' own


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(-1, PLAN.n_accessible - 1), min_size=1, max_size=40),
       st.lists(st.integers(-1, PLAN.n_accessible - 1), min_size=1, max_size=40),
       st.lists(st.one_of(st.none(), st.floats(40.0, 130.0)), min_size=1, max_size=2))
def test_the_blocked_gathers_of_the_beacon_likelihood_equal_one_gather(ca, cb, losses_db):
    """``_loglik`` gathers the quantised path loss a block of rows at a time (``LOGLIK_BLOCK_BYTES``):
    the same values to the bit as one block, and ``out=`` adds them in place (``M + _loglik``), with
    hypotheses that did not exist yet (cell −1) among them."""
    import clips_fusion.joint as J

    rmap = RssMap.from_matrix(model_pathloss_db(PLAN, PathLossModel()))
    eng = JointTeamLocalizer(PLAN, rmap, JointParams(max_pathloss_db=110.0))
    ca, cb = np.array(ca), np.array(cb)
    one = eng._loglik(ca, cb, *losses_db)  # the small plan's rows fit one block
    assert len(ca) <= max(8, J.LOGLIK_BLOCK_BYTES // (2 * PLAN.n_accessible))
    table = sum(eng._loglik_of_loss(eng._levels_db, m_db) for m_db in losses_db).astype(np.float32)
    plain = table[eng._Lq[np.ix_(np.maximum(ca, 0), np.maximum(cb, 0))]]  # the plain 2-D gather
    plain[(ca < 0)[:, None] | (cb < 0)[None, :]] = 0.0
    assert np.array_equal(one, plain)
    block = J.LOGLIK_BLOCK_BYTES
    try:
        J.LOGLIK_BLOCK_BYTES = 1  # blocks of 8 rows: many of them, and a ragged last one
        assert np.array_equal(eng._loglik(ca, cb, *losses_db), one)
        M = np.random.default_rng(len(ca)).normal(0, 5, (len(ca), len(cb))).astype(np.float32)
        want = M + one
        assert eng._loglik(ca, cb, *losses_db, out=M) is M
        assert np.array_equal(M, want)
    finally:
        J.LOGLIK_BLOCK_BYTES = block


def test_bp_within_its_memory_budget_changes_nothing(monkeypatch):
    """``BP_PAIR_MIN_BYTES`` 0: BP keeps no exponentiated pair factor beyond the pair matrices' most so
    far (the first update keeps none, every pair is exponentiated block by block in every sweep), and
    ``_loglik`` gathers in small blocks; the engine's pair matrices, messages, beliefs and states equal
    those of the run that keeps every factor and gathers in one block, to the bit."""
    import clips_fusion.bp as bp
    import clips_fusion.joint as J

    kept = []
    exp = bp.exp_factor

    def spy(M, rho=1.0, *, keep=True):
        kept.append(keep)
        return exp(M, rho, keep=keep)

    monkeypatch.setattr(bp, "exp_factor", spy)
    runs = []
    for min_bytes, block in ((1 << 40, 1 << 40), (0, 1)):
        monkeypatch.setattr(J, "BP_PAIR_MIN_BYTES", min_bytes)
        monkeypatch.setattr(J, "LOGLIK_BLOCK_BYTES", block)
        kept.clear()
        _, eng, _, names = _team_engine((0.0, 15.0, -15.0), 60.0, JointParams(max_pathloss_db=115.0), stop_t_s=25.0)
        runs.append((eng, names, list(kept)))
    (big, names, kept_big), (lean, _, kept_lean) = runs
    assert all(kept_big) and not all(kept_lean) and not any(kept_lean[:3])  # the first update keeps none
    assert big.pair.keys() == lean.pair.keys() and big.msgs.keys() == lean.msgs.keys()
    assert all(np.array_equal(big.pair[k], lean.pair[k]) for k in big.pair)
    assert all(np.array_equal(big.msgs[k], lean.msgs[k]) for k in big.msgs)
    for n in names:
        a, b = big.members[n], lean.members[n]
        assert (a.belief is None) == (b.belief is None) and (a.belief is None or np.array_equal(a.belief, b.belief))
        assert np.array_equal(a.hyps.unary, b.hyps.unary) and np.array_equal(a.hyps.xy, b.hyps.xy)
        sa, sb = big.state(n), lean.state(n)
        assert np.array_equal(sa.candidates, sb.candidates) and np.array_equal(sa.weights, sb.weights)
        assert (sa.centre_xy_m, sa.radius_m, sa.converged) == (sb.centre_xy_m, sb.radius_m, sb.converged)
