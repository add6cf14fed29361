"""Monte-Carlo of Section V-B (clips_fusion.simulate) and `clips simulate`."""

from __future__ import annotations

import json
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from clips_fusion.floorplan import parse_text_grid
from clips_fusion.simulate import (
    DrNoise,
    MapSource,
    SimConfig,
    measured_pathloss,
    noisy_displacement,
    run_sweep,
    simulate_run,
    summarize,
    sweep_configs,
)

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "recordings" / "floorplans" / "small20.txt"


@pytest.fixture(scope="module")
def small():
    return MapSource(parse_text_grid(SMALL.read_text(), name="small20"))


# ----------------------------------------------------------------------------- pieces
def test_dr_noise_parse_and_validation():
    assert DrNoise.parse(None).exact and DrNoise.parse("none").exact
    n = DrNoise.parse("stride=0.1,heading=10")
    assert (n.stride_frac, n.heading_deg) == (0.1, 10.0) and str(n) == "stride=0.1,heading=10"
    assert DrNoise.parse("heading=5") == DrNoise(0.0, 5.0)
    with pytest.raises(ValueError, match="expected stride=FRACTION"):
        DrNoise.parse("speed=2")
    with pytest.raises(ValueError, match="is not a number"):
        DrNoise.parse("stride=abc")
    with pytest.raises(ValueError, match="stride_frac"):
        DrNoise(stride_frac=1.5)


def test_exact_displacement_is_the_true_step():
    d = noisy_displacement(np.array([2.0, 0.0]), 0.8, DrNoise(), np.random.default_rng(0))
    assert (d.dx_m, d.dy_m) == (2.0, 0.0) and d.heading_deg == pytest.approx(90.0)
    assert np.allclose(d.cov, 0.0)


def test_noisy_displacement_statistics_and_covariance():
    rng = np.random.default_rng(1)
    noise = DrNoise(stride_frac=0.1, heading_deg=10.0)
    ds = [noisy_displacement(np.array([0.0, 2.0]), 0.0, noise, rng) for _ in range(4000)]
    lengths = np.array([d.length_m for d in ds])
    headings = np.array([(d.heading_deg + 180) % 360 - 180 for d in ds])
    assert lengths.mean() == pytest.approx(2.0, abs=0.02)
    assert lengths.std() == pytest.approx(0.2, rel=0.08)
    assert headings.std() == pytest.approx(10.0, rel=0.08)
    # covariance of a northward step: along-track = y
    cov = noisy_displacement(np.array([0.0, 2.0]), 0.0, noise, np.random.default_rng(5)).cov
    assert np.all(np.linalg.eigvalsh(cov) > 0)


def test_measured_pathloss_noise_and_sensitivity():
    true = np.array([[0.0, 60.0, 90.0], [60.0, 0.0, 70.0], [90.0, 70.0, 0.0]])
    r = measured_pathloss(true, 0.0, np.random.default_rng(0))
    assert r == {0: {1: 60.0, 2: 90.0}, 1: {0: 60.0, 2: 70.0}, 2: {0: 90.0, 1: 70.0}}
    r = measured_pathloss(true, 0.0, np.random.default_rng(0), max_pathloss_db=80.0)
    assert r[0] == {1: 60.0} and r[2] == {1: 70.0}
    big = np.full((40, 40), 80.0)
    r = measured_pathloss(big, 5.0, np.random.default_rng(2))
    vals = np.array([v for row in r.values() for v in row.values()]) - 80.0
    assert vals.std() == pytest.approx(5.0, rel=0.06) and abs(vals.mean()) < 0.3


def test_config_validation_names_the_parameter():
    with pytest.raises(ValueError, match="n_anchors"):
        SimConfig(n_members=2, n_anchors=2)
    with pytest.raises(ValueError, match="alpha_db"):
        SimConfig(alpha_db=-1)
    with pytest.raises(ValueError, match="elimination"):
        SimConfig(elimination="magic")
    assert SimConfig().sigma_db == pytest.approx(math.sqrt(5))


def test_sweep_configs():
    base = SimConfig(n_members=4)
    t = sweep_configs("table", base)
    assert [c.use_rss for c in t] == [True, False]
    a = sweep_configs("alpha", base, teams=(1, 3), alphas=(2, 6))
    assert [(c.n_members, c.alpha_db, c.max_distance_m) for c in a] == [(1, 2, 0), (1, 6, 0), (3, 2, 0), (3, 6, 0)]
    assert [c.n_anchors for c in sweep_configs("anchors", base, anchor_counts=(0, 2))] == [0, 2]
    with pytest.raises(ValueError, match="anchor counts"):
        sweep_configs("anchors", base, anchor_counts=(4,))
    with pytest.raises(ValueError, match="sweep"):
        sweep_configs("nope", base)


# --------------------------------------------------------------------------- full runs
def test_run_without_rss_starts_from_every_cell_and_shrinks(small):
    cfg = SimConfig(n_members=2, use_rss=False, max_distance_m=40.0, report_every_m=10.0)
    r = simulate_run(small, cfg, np.random.SeedSequence(4))
    assert r.fcr.shape == (5, 2)
    assert np.allclose(r.fcr[0], 1.0)  # nothing known at the start
    assert r.hit.all()  # exact DR + the paper's elimination never loses the truth
    assert (np.diff(r.fcr, axis=0) <= 1e-12).all()  # candidates only ever go away
    assert r.fcr[-1].mean() < 0.2


def test_mobile_anchors_cut_the_feasible_set_and_keep_the_truth(small):
    base = SimConfig(n_members=5, max_distance_m=20.0, report_every_m=10.0, beacon_every_m=None)
    none, one, two, no_rss = run_sweep(
        small, [base, replace(base, n_anchors=1), replace(base, n_anchors=2), replace(base, use_rss=False)],
        runs=4, seed=1, jobs=1,
    )
    assert no_rss[0].fcr == 1.0 and none[0].fcr > 0.9  # one scan of 4 unknown peers says little (Fig. 15)
    assert one[0].fcr < 0.7 * none[0].fcr and two[0].fcr < 0.8 * one[0].fcr  # Fig. 18
    assert two[-1].error_mean_m < 0.6 * no_rss[-1].error_mean_m
    assert all(r.hit_ratio == 1.0 for g in (none, one, two) for r in g)  # σ = √5 dB against α = 10 dB


def test_results_do_not_depend_on_executor(small):
    cfgs = [SimConfig(n_members=3, max_distance_m=10.0), SimConfig(n_members=3, n_anchors=1, max_distance_m=10.0)]
    calls = []
    serial = run_sweep(small, cfgs, runs=3, seed=7, jobs=1, progress=lambda d, t: calls.append((d, t)))
    assert calls == [(k, 6) for k in range(1, 7)]
    with ThreadPoolExecutor(max_workers=3) as ex:
        threaded = run_sweep(small, cfgs, runs=3, seed=7, executor=ex)
    processes = run_sweep(small, cfgs, runs=3, seed=7, jobs=2)  # ProcessPoolExecutor
    as_dicts = lambda res: [[r.as_dict() for r in g] for g in res]  # noqa: E731
    assert as_dicts(serial) == as_dicts(threaded) == as_dicts(processes)
    alone = run_sweep(small, cfgs[1:], runs=3, seed=7, jobs=1)  # a run does not depend on what ran before
    assert [r.as_dict() for r in alone[0]] == [r.as_dict() for r in serial[1]]
    other = run_sweep(small, cfgs, runs=3, seed=8, jobs=1)
    assert [r.as_dict() for r in serial[0]] != [r.as_dict() for r in other[0]]


def test_summarize_pools_runs_and_members():
    from clips_fusion.simulate import RunResult

    d = np.array([0.0, 10.0])
    a = RunResult(d, np.array([[1.0, 0.5], [0.2, 0.2]]), np.ones((2, 2), bool), np.array([[10.0, 20.0], [1.0, 3.0]]), np.zeros((2, 2), bool))
    b = RunResult(d, np.array([[0.5, 0.5], [0.2, 0.0]]), np.zeros((2, 2), bool), np.array([[30.0, 40.0], [5.0, 7.0]]), np.ones((2, 2), bool))
    rows = summarize(SimConfig(), [a, b])
    assert rows[0].fcr == pytest.approx(0.625) and rows[0].hit_ratio == 0.5
    assert rows[0].error_mean_m == pytest.approx(25.0) and rows[0].error_std_m == pytest.approx(np.std([10, 20, 30, 40]))
    assert rows[1].converged == 0.5 and rows[1].n_runs == 2
    assert rows[0].error_std_runs_m == pytest.approx(np.std([15.0, 35.0]))  # std of the runs' team means


# ---------------------------------------------------------------------------------- CLI
def test_cli_json_and_outputs(run_clips, tmp_path):
    out = tmp_path / "sim"
    code, stdout, err = run_clips(
        "simulate", "--floorplan", SMALL, "--team", 3, "--runs", 2, "--distance", 10, "--jobs", 1,
        "--sweep", "table,anchors", "--anchor-counts", "0,1", "--out", out, "--json",
    )
    assert code == 0, err
    doc = json.loads(stdout)
    assert doc["params"]["runs"] == 2
    rows = doc["rows"]
    assert {r["sweep"] for r in rows} == {"table", "anchors"}
    for key in ("distance_m", "fcr", "hit_ratio", "error_mean_m", "error_std_m", "alpha_db", "sigma_db", "n_members"):
        assert key in rows[0]
    assert {p.name for p in out.iterdir()} >= {
        "table.csv", "anchors.csv", "run.json", "table3_error_vs_distance.png", "fig18_fcr_vs_anchors.png",
    }
    code2, stdout2, _ = run_clips(
        "simulate", "--floorplan", SMALL, "--team", 3, "--runs", 2, "--distance", 10, "--jobs", 1,
        "--sweep", "table,anchors", "--anchor-counts", "0,1", "--json",
    )
    assert json.loads(stdout2)["rows"] == rows  # same seed, same numbers


def test_cli_bad_input(run_clips, tmp_path):
    code, _, err = run_clips("simulate", "--floorplan", tmp_path / "missing.txt")
    assert code == 2 and "missing.txt" in err and "no such floor plan" in err
    code, _, err = run_clips("simulate", "--floorplan", SMALL, "--sweep", "bogus")
    assert code == 2 and "unknown sweep bogus" in err
    code, _, err = run_clips("simulate", "--floorplan", SMALL, "--team", 2, "--anchors", 2)
    assert code == 2 and "n_anchors" in err
    code, _, err = run_clips("simulate", "--floorplan", SMALL, "--dr-noise", "stride=x")
    assert code == 2 and "is not a number" in err
    bad = tmp_path / "bad.txt"
    bad.write_text("11X\n")
    code, _, err = run_clips("simulate", "--floorplan", bad)
    assert code == 2 and "bad.txt:1" in err


def test_alpha_sweep_single_node_knows_nothing(small):
    # Fig. 15: "all coordinates are considered as feasible in the single node case"
    groups = run_sweep(small, sweep_configs("alpha", SimConfig(), teams=(1, 8), alphas=(2.0, 10.0)), runs=3, seed=2, jobs=1)
    (one_a2,), (one_a10,), (eight_a2,), (eight_a10,) = groups
    assert one_a2.fcr == one_a10.fcr == 1.0 and one_a2.distance_m == 0.0
    assert eight_a2.fcr < 0.95 and eight_a2.fcr < eight_a10.fcr  # more peers and a tighter slack: fewer points


def test_plots_render_every_figure():
    from clips_fusion.plots_sim import figure_png, plot_alpha, plot_anchors, plot_fcr_vs_distance, plot_table3
    from clips_fusion.simulate import SummaryRow

    def rows(cfg, fcrs):
        return [SummaryRow(cfg, 10.0 * k, f, 1.0, 30.0 - 3 * k, 2.0, 0.0, 2) for k, f in enumerate(fcrs)]

    alpha = [rows(SimConfig(n_members=n, alpha_db=a), [0.5 + a / 40]) for n in (2, 5) for a in (2.0, 10.0)]
    team = [rows(SimConfig(n_members=n), [0.9, 0.2, 0.01]) for n in (2, 5)]
    anchors = [rows(SimConfig(n_members=3, n_anchors=a), [0.5 / (a + 1), 0.1, 0.01]) for a in (0, 1, 2)]
    figs = [
        plot_alpha(alpha, "fcr"), plot_alpha(alpha, "hit_ratio"), plot_fcr_vs_distance(team, "team"),
        plot_fcr_vs_distance(anchors, "anchors"), plot_anchors(anchors), plot_table3(team[0], team[1]),
    ]
    for fig in figs:
        assert figure_png(fig).startswith(b"\x89PNG")
    assert [line.get_label() for line in figs[0].axes[0].get_lines()] == ["2 nodes", "5 nodes"]
    # equal curves stay apart (a marker and line style each); anchors are counted in whole members
    assert len({(ln.get_marker(), ln.get_linestyle()) for ln in figs[1].axes[0].get_lines()}) == 2
    figs[4].canvas.draw()
    assert all(float(t).is_integer() for t in figs[4].axes[0].get_xticks())
    assert "after 0 m" in figs[4].axes[0].get_title()
    with pytest.raises(ValueError, match="metric"):
        plot_alpha(alpha, "error")


def test_default_executor_honours_jobs():
    from concurrent.futures import ProcessPoolExecutor

    from clips_fusion.simulate import default_executor

    serial = default_executor(1)
    assert not isinstance(serial, ProcessPoolExecutor) and serial.submit(pow, 2, 5).result() == 32
    pool = default_executor(2)
    try:
        assert isinstance(pool, ProcessPoolExecutor)
    finally:
        pool.shutdown()
    with pytest.raises(ValueError, match="jobs"):
        default_executor(0)


# ------------------------------------------------------------------- engines and metrics
def test_engine_presets_and_validation():
    from clips_fusion.simulate import ENGINES

    c = SimConfig.with_engine("bayes-pairwise", n_members=3)
    assert (c.elimination, c.rss_likelihood, c.engine) == ("bayes", "pairwise", "bayes-pairwise")
    assert all(SimConfig.with_engine(name).engine == name for name in ENGINES)
    assert SimConfig().engine == "hard" and SimConfig().params()["rss_likelihood"] == "binary"
    with pytest.raises(ValueError, match="needs elimination = 'bayes'"):
        SimConfig(rss_likelihood="pairwise")
    with pytest.raises(ValueError, match="rss_likelihood"):
        SimConfig(elimination="bayes", rss_likelihood="magic")
    with pytest.raises(ValueError, match="engine"):
        SimConfig.with_engine("quantum")
    with pytest.raises(ValueError, match="rss_model_sigma_db"):
        SimConfig(rss_model_sigma_db=0.0)
    with pytest.raises(ValueError, match="converge_hold"):
        SimConfig(converge_hold=0)


def test_error_is_belief_weighted(small):
    cfg = SimConfig.with_engine("bayes-pairwise", n_members=3, max_distance_m=10.0)
    r = simulate_run(small, cfg, np.random.SeedSequence(5))
    assert r.error_set_m is not None and r.error_m.shape == r.error_set_m.shape
    assert np.isfinite(r.error_m).all() and not np.allclose(r.error_m, r.error_set_m)  # weights matter
    hard = simulate_run(small, replace(cfg, elimination="hard", rss_likelihood="binary"), np.random.SeedSequence(5))
    np.testing.assert_allclose(hard.error_m, hard.error_set_m)  # equally weighted cells: the paper's plain mean


def test_pairwise_engine_converges_sooner_than_hard_sets(small):
    # the 10-20 m gap of Table III: the soft pairwise likelihood uses the peers' broad beliefs
    hard, pair = run_sweep(
        small, [SimConfig.with_engine(e, n_members=4, max_distance_m=20.0) for e in ("hard", "bayes-pairwise")],
        runs=6, seed=3, jobs=1,
    )
    assert pair[-1].error_mean_m < 0.5 * hard[-1].error_mean_m
    assert pair[-1].hit_ratio >= 0.9


def test_beacon_rate_above_one_round_per_cell(small, monkeypatch):
    import clips_fusion.simulate as sim

    times = []
    real = sim._engine_beacons
    monkeypatch.setattr(sim, "_engine_beacons", lambda loc, t_s, rounds: (times.append(t_s), real(loc, t_s, rounds)))
    cfg = SimConfig(n_members=2, max_distance_m=4.0, report_every_m=2.0)
    simulate_run(small, cfg, np.random.SeedSequence(0))
    assert len(times) == 3  # ticks 0, 1, 2: one round per 2 m cell
    times.clear()
    simulate_run(small, replace(cfg, beacon_every_m=0.5), np.random.SeedSequence(0))
    assert len(times) == 12 and times == sorted(times) and len(set(times)) == 12  # 4 rounds per cell, in time order
    times.clear()
    simulate_run(small, replace(cfg, beacon_every_m=4.0), np.random.SeedSequence(0))
    assert len(times) == 2  # ticks 0 and 2


def test_bundled_floorplans_are_reproducible():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_floorplans", ROOT / "recordings" / "make_floorplans.py")
    mk = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mk)
    for name, p in mk.PLANS.items():
        text = mk.to_text(mk.building(*p["args"], **p["kw"]), p["header"])
        assert text == (ROOT / "recordings" / "floorplans" / f"{name}.txt").read_text(encoding="utf-8"), name
    fp = parse_text_grid((ROOT / "recordings" / "floorplans" / "corridors48.txt").read_text())
    assert fp.shape == (48, 48) and fp.n_accessible > 1000


def test_cli_engine_flag(run_clips):
    code, stdout, err = run_clips(
        "simulate", "--floorplan", SMALL, "--team", 3, "--runs", 1, "--distance", 4, "--jobs", 1,
        "--engine", "bayes-pairwise", "--rss-model-sigma", "4", "--json",
    )
    assert code == 0, err
    row = json.loads(stdout)["rows"][0]
    assert (row["elimination"], row["rss_likelihood"], row["rss_model_sigma_db"]) == ("bayes", "pairwise", 4.0)
    assert "error_set_mean_m" in row


def test_cli_errors_name_the_option(run_clips):
    """A bad value is reported with the option the user typed, exit status 2, no traceback."""
    plan = ROOT / "recordings" / "floorplans" / "small20.txt"
    code, out, err = run_clips("simulate", "--floorplan", plan, "--team", "0", "--runs", "1", "--quiet")
    assert code == 2 and err.startswith("error: --team 0: n_members = 0 must be in [1, 100]")
    assert "Traceback" not in err
