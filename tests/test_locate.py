"""The `clips locate` job: event order, convergence bookkeeping, outputs, and the real team engine
on exact dead reckoning (no pdr involved: displacements are cut from known routes)."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from clips_fusion.floorplan import parse_text_grid
from clips_fusion.locate import (
    LocateSettings,
    MemberTimeline,
    convergence_index,
    errors_csv,
    locate_team,
    make_engine,
    merge_events,
    positions_csv,
    summarize_member,
)
from clips_fusion.metrics import distance_to_converge_m
from clips_fusion.scenario import BeaconRound, TruthLog, group_rounds
from pdr.displacement import Displacement

ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------- pure pieces


def test_merge_events_time_order_displacements_first_at_ties():
    d = {"b": [Displacement(2.0, 1.0, 0.0)], "a": [Displacement(1.0, 1.0, 0.0), Displacement(2.0, 0.0, 1.0)]}
    rounds = [BeaconRound(2.0, {"a": {"b": 60.0}}), BeaconRound(0.5, {"b": {"a": 60.0}})]
    ev = merge_events(d, rounds)
    assert [(t, k, who) for t, k, who, _ in ev] == [(0.5, 1, None), (1.0, 0, "a"), (2.0, 0, "a"), (2.0, 0, "b"), (2.0, 1, None)]


@pytest.mark.parametrize(
    "conv",
    [[], [0, 0, 0], [1, 1, 1], [0, 1, 1], [1, 0, 1, 1], [0, 1, 0], [1, 1, 0]],
)
def test_convergence_index_agrees_with_metrics(conv):
    c = np.asarray(conv, dtype=bool)
    d = np.arange(c.size, dtype=float) * 2.0
    k = convergence_index(c)
    expected = distance_to_converge_m(d, c, stay=True) if c.size else None
    assert (None if k is None else d[k]) == expected


def _timeline(name="m", conv=(0, 0, 1, 1), xy=((np.nan, np.nan), (1.0, 1.0), (2.0, 0.0), (4.0, 0.0))):
    n = len(conv)
    return MemberTimeline(
        name=name,
        t_s=np.arange(n, dtype=float),
        xy_m=np.asarray(xy, dtype=float),
        n_candidates=np.array([100, 10, 1, 1][:n]),
        converged=np.asarray(conv, dtype=bool),
        distance_m=np.arange(n, dtype=float) * 2.0,
        candidate_error_m=np.full(n, np.nan),
    )


def test_summarize_member_with_truth():
    truth = TruthLog([0.0, 3.0], np.array(["m", "m"], dtype=object), [[0.0, 0.0], [3.0, 0.0]])
    s = summarize_member(_timeline(), truth, walked_m=7.0)
    assert s.converged and s.t_converged_s == 2.0 and s.distance_to_converge_m == 4.0
    assert s.final_xy_m == (4.0, 0.0) and s.final_n_candidates == 1
    assert s.final_error_m == pytest.approx(1.0)
    assert s.median_error_after_convergence_m == pytest.approx(0.5)  # errors 0 and 1 after converging
    assert s.distance_walked_m == 7.0
    js = s.to_json()
    assert js["distance_to_converge_m"] == 4.0 and js["final_x_m"] == 4.0


def test_final_error_where_the_truth_ends_a_moment_early():
    """Truth ending 1 s before the last estimate: the final error is taken at the last estimate it
    covers; ending 4 s before (more than FINAL_TRUTH_GAP_S): none."""
    tl = _timeline()
    short = TruthLog([0.0, 2.0], np.array(["m", "m"], dtype=object), [[0.0, 0.0], [2.0, 0.5]])
    s = summarize_member(tl, short)
    assert s.final_error_m == pytest.approx(0.5) and s.median_error_after_convergence_m == pytest.approx(0.5)
    slow = dataclasses.replace(tl, t_s=tl.t_s * 2.0)  # estimates at 0, 2, 4, 6 s: the truth covers 0-2 s
    s = summarize_member(slow, short)
    assert s.final_error_m is None and s.median_error_after_convergence_m is None


def test_summarize_member_without_truth_or_convergence():
    s = summarize_member(_timeline(conv=(0, 1, 0, 0)), None)
    assert not s.converged and s.distance_to_converge_m is None and s.t_converged_s is None
    assert s.final_error_m is None and s.median_error_after_convergence_m is None


def test_settings_are_validated():
    with pytest.raises(ValueError, match="round_s"):
        LocateSettings(round_s=0.0)
    with pytest.raises(ValueError, match="alpha_db"):
        LocateSettings(alpha_db=-1.0)
    with pytest.raises(ValueError, match="mode"):
        LocateSettings(mode="fuzzy")


# ----------------------------------------------------------------------------- the event loop with a stub engine


class StubEngine:
    """Counts events; a member converges after its second displacement."""

    def __init__(self, fp):
        self.fp = fp
        self.n = {}
        self.rounds = []

    def displacement(self, member, d):
        self.n[member] = self.n.get(member, 0) + 1

    def beacon_round(self, t_s, table):
        self.rounds.append((t_s, {k: dict(v) for k, v in table.items()}))

    def state(self, member):
        k = self.n.get(member, 0)
        conv = k >= 2
        return SimpleNamespace(
            candidates=np.array([0]) if conv else np.arange(self.fp.n_accessible),
            converged=conv,
            centre_xy_m=(1.0, 1.0),
            n_components=1,
            spread_m=0.0 if conv else 50.0,
        )


def test_locate_team_records_touched_members_and_snapshots():
    fp = parse_text_grid("111\n111\n")
    eng = StubEngine(fp)
    disp = {"a": [Displacement(1.0, 2.0, 0.0), Displacement(3.0, 2.0, 0.0)], "b": []}
    rounds = [BeaconRound(2.0, {"b": {"a": 70.0}}), BeaconRound(4.0, {"a": {}})]
    calls = []
    res = locate_team(eng, fp, ["a", "b"], disp, rounds, n_snapshots=2, progress=lambda f, t: calls.append(f))
    a, b = res.timelines["a"], res.timelines["b"]
    assert a.t_s.tolist() == [1.0, 2.0, 3.0, 4.0]  # its displacements + both rounds (it sent, then listened)
    assert b.t_s.tolist() == [2.0]  # it heard a once
    assert a.converged.tolist() == [False, False, True, True]
    assert np.isnan(a.xy_m[0]).all() and a.xy_m[2].tolist() == [1.0, 1.0]  # no estimate while scattered
    assert a.distance_m.tolist() == [2.0, 2.0, 4.0, 4.0]
    assert res.summaries["a"].distance_to_converge_m == 4.0
    # two evenly spread moments for each member, and a's first convergence (at 3 s) besides
    assert len(res.snapshots) == 5 and {s.member for s in res.snapshots} == {"a", "b"}
    assert [s.t_s for s in res.snapshots if s.member == "a"] == sorted(s.t_s for s in res.snapshots if s.member == "a")
    assert 3.0 in [s.t_s for s in res.snapshots if s.member == "a"]
    assert calls[-1] == 1.0
    text = positions_csv(res)
    lines = text.splitlines()
    assert lines[0] == "t_s,member,x_m,y_m,n_candidates,converged"
    assert lines[1] == "1.000,a,,,6,0"
    assert lines[2] == "2.000,a,,,6,0" and lines[3] == "2.000,b,,,6,0"
    assert lines[4] == "3.000,a,1.000,1.000,1,1"


# ----------------------------------------------------------------------------- the real engine, exact dead reckoning

GRID = (ROOT / "recordings" / "floorplans" / "small20.txt").read_text()


def _routes_scenario(seed=1, n=4, walk_m=80.0, sigma_db=2.0):
    from clips_fusion.demo_scenario import simulate_beacons, team_routes
    from clips_fusion.rssmap import build_rssmap

    fp = parse_text_grid(GRID)
    rm = build_rssmap(fp)
    rng = np.random.default_rng(seed)
    names = [f"m{k}" for k in range(n)]
    tracks, disps, tt, mm, xx = {}, {}, [], [], []
    for name, r in zip(names, team_routes(fp, n, walk_m, rng)):
        s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(r, axis=0).T))]
        d = np.arange(0.0, s[-1], 0.1)
        xy = np.column_stack([np.interp(d, s, r[:, 0]), np.interp(d, s, r[:, 1])])
        t = d / 1.3
        tracks[name] = (t, xy)
        k = np.minimum(np.searchsorted(d, np.arange(2.0, s[-1], 2.0)), d.size - 1)
        prev, out = xy[0], []
        for kk in k:
            out.append(Displacement(float(t[kk]), float(xy[kk, 0] - prev[0]), float(xy[kk, 1] - prev[1]), ((0.01, 0), (0, 0.01))))
            prev = xy[kk]
        disps[name] = out
        tt.append(t), mm.extend([name] * t.size), xx.append(xy)
    truth = TruthLog(np.concatenate(tt), np.array(mm, dtype=object), np.concatenate(xx))
    beacons = simulate_beacons(tracks, fp, rm, rng, sigma_db=sigma_db)
    return fp, rm, names, disps, group_rounds(beacons, 20.0, 1.0), truth


def test_team_converges_on_exact_dead_reckoning():
    fp, rm, names, disps, rounds, truth = _routes_scenario()
    eng = make_engine(fp, rm, 10.0, names, LocateSettings(engine="clips"), t0_s=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = locate_team(eng, fp, names, disps, rounds, truth=truth)
    for m in names:
        s = res.summaries[m]
        assert s.converged, m
        assert s.median_error_after_convergence_m <= 2.0, (m, s)
        assert s.distance_to_converge_m <= 60.0, (m, s)
    text = errors_csv(res, truth)
    assert text.splitlines()[0] == "t_s,member,distance_m,error_m,candidate_error_m,truth_to_set_m,fcr"
    for m in names:  # the truth stayed in (or next to) the candidate set at the end
        hit = res.timelines[m].truth_to_set_m
        assert np.nanmax(hit[-5:]) <= 2.0, m


def test_outputs_are_atomic(tmp_path, monkeypatch):
    """A failure while writing leaves the output folder as it was."""
    from clips_fusion import plots_locate
    from clips_fusion.commands.locate import locate_to

    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("old")
    fp, rm, names, disps, rounds, truth = _routes_scenario(n=2, walk_m=20.0)

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(plots_locate, "write_figures", boom)
    monkeypatch.setattr("clips_fusion.locate.member_dead_reckoning", lambda sc, **kw: (disps, {}))
    spec = SimpleNamespace(member_names=tuple(names), round_s=1.0, alpha_db=10.0, tx_power_dbm=20.0, name="t", toml_path=tmp_path / "s.toml", rssmap=None, sensitivity_dbm=-95.0, members=())
    from clips_fusion.scenario import BeaconLog

    scenario = SimpleNamespace(spec=spec, floorplan=fp, truth=truth, beacons=BeaconLog([], np.zeros(0, object), np.zeros(0, object), []))
    monkeypatch.setattr("clips_fusion.locate.build_rssmap", lambda sc: rm)
    with pytest.raises(RuntimeError, match="disk full"):
        locate_to(scenario, out, SimpleNamespace(no_figures=False), LocateSettings(), "locate", quiet=True)
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out.")]


def test_inflate_dr_covariance_adds_along_and_across_track_terms():
    from clips_fusion.locate import inflate_dr_covariance
    from pdr.displacement import Displacement

    d = Displacement(1.0, 2.0, 0.0, ((0.01, 0.0), (0.0, 0.01)))
    (e,) = inflate_dr_covariance([d], heading_sigma_deg=10.0, stride_sigma_frac=0.1)
    np.testing.assert_allclose(e.cov, [[0.01 + 0.2**2, 0.0], [0.0, 0.01 + (2.0 * np.radians(10.0)) ** 2]], atol=1e-12)
    assert (e.t_s, e.dx_m, e.dy_m) == (1.0, 2.0, 0.0)
    (same,) = inflate_dr_covariance([d], None, None)
    assert same is d
    with pytest.raises(ValueError, match="heading_sigma_deg"):
        LocateSettings(heading_sigma_deg=120.0)
    with pytest.raises(ValueError, match="rss_likelihood"):
        LocateSettings(rss_likelihood="soft")


@pytest.mark.parametrize("engine", ["clips", "joint"])
def test_members_are_reported_where_they_are_between_their_events(engine):
    """At a beacon round a member has walked part of a cell since its last displacement event; with
    its walked path (``paths``) it is reported there, not up to a cell behind.  Exact dead
    reckoning, walking at 1.3 m/s, an event every 2 m, a round every second: behind by about a
    metre on average without the path."""
    from pdr.displacement import WalkedPath

    fp, rm, names, disps, rounds, truth = _routes_scenario(n=3, walk_m=60.0)
    paths = {}
    for m in names:
        t, xy = truth.track(m)
        paths[m] = WalkedPath(t, xy - xy[0], max_step_s=None)
    med = {}
    for key, p in (("events", None), ("paths", paths)):
        eng = make_engine(fp, rm, 10.0, names, LocateSettings(engine=engine), t0_s=0.0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = locate_team(eng, fp, names, disps, rounds, truth=truth, paths=p)
        errs = []
        for m in names:
            tl = res.timelines[m]
            at_round = np.isin(tl.t_s, [r.t_s for r in rounds])  # the rows between events
            ok = tl.converged & np.isfinite(tl.xy_m[:, 0]) & at_round
            assert ok.sum() >= 10, (key, m)
            errs.append(np.hypot(*(tl.xy_m[ok] - truth.at(m, tl.t_s[ok])).T))
        med[key] = float(np.median(np.concatenate(errs)))
    # measured: 1.05 m -> 0.00 m (paper's engine), 0.99 m -> 0.13 m (joint engine)
    assert med["events"] >= 0.5 and med["paths"] <= 0.3 * med["events"], med


def test_out_of_memory_is_one_error_line_and_nothing_written(tmp_path, capsys, monkeypatch):
    """A team too large for this machine's memory: the job stops with advice, DIR is not created."""
    import clips_fusion.locate as locate_mod
    from clips_fusion.cli import main

    def no_memory(*args, **kwargs):
        raise MemoryError()

    monkeypatch.setattr(locate_mod, "run_locate", no_memory)
    demo = Path(__file__).resolve().parents[1] / "recordings" / "demo"
    assert main(["locate", str(demo), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "scenario.toml: out of memory" in err[0]
    assert "max_hypotheses=1000" in err[0] and "--engine clips" in err[0]
    assert not (tmp_path / "o").exists()
