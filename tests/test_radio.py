"""The phones' radio offsets (clips_fusion.radio): calibrated path loss, shared censoring, the fit from
known positions, the scenario keys, the simulator, and clips locate's report."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clips_fusion.radio import (
    RadioOffsets,
    _fit,
    Unheard,
    estimate_radio_offsets,
    estimate_radio_offsets_reference,
    link_max_pathloss_db,
    pathloss_of_beacons_db,
)
from clips_fusion.scenario import BeaconLog, group_rounds

NAMES = ("a", "b", "c", "d")


def test_pathloss_of_beacons_adds_the_sender_tx_and_the_receiver_rx_offset():
    rssi = np.array([-60.0, -70.0, -80.0])
    snd, rcv = ["a", "b", "c"], ["b", "c", "a"]
    assert np.array_equal(pathloss_of_beacons_db(rssi, snd, rcv, 20.0), [80.0, 90.0, 100.0])
    pl = pathloss_of_beacons_db(rssi, snd, rcv, 20.0, {"a": 3.0, "b": -2.0}, {"a": 1.0, "c": 4.0})
    assert np.allclose(pl, [80.0 + 3.0 + 0.0, 90.0 - 2.0 + 4.0, 100.0 + 0.0 + 1.0])


def test_every_link_is_censored_at_its_own_threshold():
    tx, rx = {"a": 2.0, "b": -5.0, "c": 1.0}, {"a": -1.0, "b": 3.0, "c": -4.0}
    thr = link_max_pathloss_db(115.0, list(tx), tx, rx)
    assert thr == {(i, j): 115.0 + tx[j] + rx[i] for i in tx for j in tx if i != j}  # (receiver, sender)
    assert thr[("c", "b")] == 106.0 and ("a", "a") not in thr
    assert set(link_max_pathloss_db(115.0, ["a", "b"]).values()) == {115.0}


def test_the_engines_censor_a_missed_beacon_at_its_links_threshold():
    """A beacon not heard on a link whose threshold is 100 dB scores as it would with the engine's
    own m_max at 100 dB; the joint engine marks missed beacons of such links with it."""
    from clips_fusion.floorplan import parse_text_grid
    from clips_fusion.joint import JointParams, JointTeamLocalizer
    from clips_fusion.rssmap import PathLossModel, RssMap, model_pathloss_db

    fp = parse_text_grid("\n".join(["1" * 12] * 3), cell_m=2.0)
    rmap = RssMap.from_matrix(model_pathloss_db(fp, PathLossModel()))
    L = np.linspace(60.0, 130.0, 15)
    at_115 = JointTeamLocalizer(fp, rmap, JointParams(max_pathloss_db=115.0))
    at_100 = JointTeamLocalizer(fp, rmap, JointParams(max_pathloss_db=100.0))
    assert np.allclose(at_115._loglik_of_loss(L, Unheard(100.0)), at_100._loglik_of_loss(L, None))
    assert not np.allclose(at_115._loglik_of_loss(L, None), at_100._loglik_of_loss(L, None))
    for n in "abc":
        at_115.join(n)
    at_115.link_max_pathloss_db = {("c", "a"): 104.0}
    # b heard a, c heard b: c missed a (a heard nobody, so it says nothing of what it missed)
    at_115.beacon_round(1.0, {"b": {"a": 70.0}, "c": {"b": 75.0}})
    missed = {(j, i): m for j, i, m in at_115.rounds[-1][1] if m is None or isinstance(m, Unheard)}
    assert missed == {("c", "a"): Unheard(104.0)}
    at_115.link_max_pathloss_db = {}
    at_115.beacon_round(2.0, {"b": {"a": 70.0}, "c": {"b": 75.0}})
    assert [m for j, i, m in at_115.rounds[-1][1] if (j, i) == ("c", "a")] == [None]  # the engine's own m_max


def synthetic_beacons(rng, tx, rx, n=3000, sigma_db=5.0, p_tx=20.0):
    names = list(tx)
    s = rng.integers(0, len(names), n)
    r = (s + rng.integers(1, len(names), n)) % len(names)
    L = rng.uniform(50.0, 100.0, n)
    rssi = p_tx + np.array([tx[names[k]] for k in s]) + np.array([rx[names[k]] for k in r]) - L - rng.normal(0, sigma_db, n)
    return rssi, np.array(names, object)[s], np.array(names, object)[r], L


def test_the_fit_recovers_every_link_from_beacons_between_known_positions():
    rng = np.random.default_rng(3)
    tx = dict(zip(NAMES, rng.normal(0, 4, 4)))
    rx = dict(zip(NAMES, rng.normal(0, 4, 4)))
    rssi, snd, rcv, L = synthetic_beacons(rng, tx, rx)
    fit = estimate_radio_offsets(rssi, snd, rcv, L, 20.0)
    for i in NAMES:
        for j in NAMES:
            if i != j:
                assert fit.link_db(i, j) == pytest.approx(tx[j] + rx[i], abs=0.6)
    assert fit.rms_residual_db == pytest.approx(5.0, abs=0.3)
    assert sum(fit.n_beacons.values()) == 2 * len(rssi)
    assert fit.phone_db("a") == pytest.approx(fit.tx_offset_db["a"] + fit.rx_offset_db["a"])
    assert fit.largest_link_db() == pytest.approx(max(abs(fit.link_db(i, j)) for i in NAMES for j in NAMES if i != j))


def test_the_fit_leaves_out_beacons_near_the_sensitivity_and_unknown_positions():
    """Near the sensitivity only the beacons that faded up are heard: with them the fit would read
    every phone loud; the margin keeps them out.  NaN path losses (no position) are not used."""
    rng = np.random.default_rng(5)
    zero = dict.fromkeys(NAMES, 0.0)
    rssi, snd, rcv, L = synthetic_beacons(rng, zero, zero, n=6000, sigma_db=6.0)
    L = rng.uniform(80.0, 125.0, len(L))  # many links near the sensitivity
    rssi = 20.0 - L - rng.normal(0, 6.0, len(L))
    heard = rssi >= -95.0  # m_max = 115 dB
    biased = estimate_radio_offsets(rssi[heard], snd[heard], rcv[heard], L[heard], 20.0, margin_db=-10.0,
                                    max_pathloss_db=115.0)
    fair = estimate_radio_offsets(rssi[heard], snd[heard], rcv[heard], L[heard], 20.0, max_pathloss_db=115.0)
    links = [(i, j) for i in NAMES for j in NAMES if i != j]
    assert np.mean([biased.link_db(i, j) for i, j in links]) > 0.8  # the censoring bias: every phone reads loud
    assert all(abs(fair.link_db(i, j)) < 0.7 for i, j in links)
    L_unknown = L.copy()
    L_unknown[:] = np.nan
    assert estimate_radio_offsets(rssi, snd, rcv, L_unknown, 20.0) is None
    assert estimate_radio_offsets(rssi[:5], snd[:5], rcv[:5], L[:5], 20.0) is None  # too few
    rare = (snd != "d") & (rcv != "d") | (np.arange(len(snd)) < 60)  # d in only a handful of beacons
    fit = estimate_radio_offsets(rssi[rare], snd[rare], rcv[rare], L[rare], 20.0, max_pathloss_db=115.0)
    n_d = int(np.sum(((snd == "d") | (rcv == "d")) & rare & (L <= 100.0)))
    assert 0 < n_d < 40 and set(fit.tx_offset_db) == {"a", "b", "c"}  # d is not guessed from a few beacons
    with pytest.raises(ValueError, match="one shape"):
        estimate_radio_offsets(rssi, snd, rcv, L[:-1], 20.0)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 6), k=st.integers(5, 80), seed=st.integers(0, 10_000))
def test_the_counted_normal_equations_agree_with_the_plain_least_squares(n, k, seed):
    rng = np.random.default_rng(seed)
    si = rng.integers(0, n, k)
    ri = (si + rng.integers(1, n, k)) % n
    r = rng.normal(0, 5, k)
    x = _fit(r, si, ri, n, 1e-9)
    ref = estimate_radio_offsets_reference(r, si, ri, n)
    A = np.zeros((k, 2 * n))
    A[np.arange(k), si] += 1
    A[np.arange(k), n + ri] += 1
    assert np.allclose(A @ x, A @ ref, atol=1e-4)  # the same fit of every beacon (the split may differ off the data)


def test_group_rounds_with_the_phones_offsets():
    log = BeaconLog(np.array([0.0, 0.2, 0.4, 2.0, 2.1]), np.array(["a", "b", "a", "a", "b"], object),
                    np.array(["b", "a", "c", "b", "a"], object), np.array([-60.0, -61.0, -93.0, -62.0, -90.0]))
    plain = group_rounds(log, 20.0)
    assert [dict(r.pathloss_db["a"]) for r in plain] == [{"b": 80.0, "c": 113.0}, {"b": 82.0}]
    tx, rx = {"b": 2.0}, {"a": -3.0}
    rounds = group_rounds(log, 20.0, tx_offset_db=tx, rx_offset_db=rx)
    assert [r.t_s for r in rounds] == [r.t_s for r in plain]
    assert dict(rounds[0].pathloss_db["a"]) == {"b": 79.0, "c": 110.0}  # 20 + 2 - 3 + 60; 20 + 0 - 3 + 93
    assert dict(rounds[0].pathloss_db["b"]) == {"a": 81.0}
    assert dict(rounds[1].pathloss_db["b"]) == {"a": 110.0}


def test_radio_offsets_object_links():
    r = RadioOffsets({"a": 1.0, "b": -2.0}, {"a": 0.5, "b": 3.0}, {"a": 10, "b": 10}, 4.0)
    assert r.link_db("a", "b") == -1.5 and r.link_db("b", "a") == 4.0
    assert r.largest_link_db() == 4.0 and r.phone_db("b") == 1.0


# ----------------------------------------------------------------------------- scenario keys, simulator, locate


def test_scenario_keys_give_each_phone_its_offsets(tmp_path):
    from test_scenario import LOADERS, TOML, make_folder

    from clips_fusion.scenario import load_scenario, radio_calibration
    from pdr.errors import ScenarioError

    sc = load_scenario(make_folder(tmp_path), **LOADERS)
    assert radio_calibration(sc.spec) == (None, None, None)  # every phone at 0 dB: as before
    toml = TOML.replace('recording = "a.rec"', 'recording = "a.rec"\ntx_offset_db = 3.5\nrx_offset_db = -2')
    sc = load_scenario(make_folder(tmp_path, toml=toml), **LOADERS)
    a, b = sc.spec.members
    assert (a.tx_offset_db, a.rx_offset_db, b.tx_offset_db, b.rx_offset_db) == (3.5, -2.0, 0.0, 0.0)
    tx, rx, m_max = radio_calibration(sc.spec)
    assert tx == {"a": 3.5, "b": 0.0} and rx == {"a": -2.0, "b": 0.0}
    assert m_max == {("a", "b"): 115.0 + 0.0 - 2.0, ("b", "a"): 115.0 + 3.5 + 0.0}
    bad = TOML.replace('recording = "a.rec"', 'recording = "a.rec"\ntx_offset_db = 45\nrx_offset_db = "loud"')
    with pytest.raises(ScenarioError) as ei:
        load_scenario(make_folder(tmp_path, toml=bad), **LOADERS)
    text = "\n".join(ei.value.problems)
    assert "members[0].tx_offset_db = 45 is outside the allowed range [-30.0, 30.0]" in text
    assert "members[0].rx_offset_db = 'loud' must be a number" in text


def test_the_simulator_gives_each_phone_its_offsets_and_censors_the_reported_rssi():
    from clips_fusion.demo_scenario import simulate_beacons
    from clips_fusion.floorplan import parse_text_grid
    from clips_fusion.rssmap import PathLossModel, RssMap, model_pathloss_db

    fp = parse_text_grid("\n".join(["1" * 30] * 3), cell_m=2.0)
    rmap = RssMap.from_matrix(model_pathloss_db(fp, PathLossModel()))
    t = np.linspace(0.0, 200.0, 201)
    tracks = {"a": (t, np.column_stack([np.full_like(t, 1.0), np.full_like(t, 1.0)])),
              "b": (t, np.column_stack([np.full_like(t, 41.0), np.full_like(t, 3.0)])),
              "c": (t, np.column_stack([np.full_like(t, 59.0), np.full_like(t, 5.0)]))}
    plain = simulate_beacons(tracks, fp, rmap, np.random.default_rng(1))
    zero = simulate_beacons(tracks, fp, rmap, np.random.default_rng(1), tx_offset_db={"a": 0.0}, rx_offset_db={})
    assert np.array_equal(plain.rssi_dbm, zero.rssi_dbm)  # 0 dB: the same beacons, the same draws
    loud = simulate_beacons(tracks, fp, rmap, np.random.default_rng(1), tx_offset_db={"a": 6.0}, rx_offset_db={"c": -25.0})

    def mean(log, r, s):
        sel = (log.receiver == r) & (log.sender == s)
        return log.rssi_dbm[sel].mean(), int(sel.sum())

    assert mean(loud, "b", "a")[0] - mean(plain, "b", "a")[0] == pytest.approx(6.0, abs=0.15)
    assert mean(loud, "a", "b")[0] == pytest.approx(mean(plain, "a", "b")[0], abs=0.01)
    assert loud.rssi_dbm.min() >= -95.0  # censored at the reported RSSI
    assert mean(loud, "c", "a")[1] < 0.9 * mean(plain, "c", "a")[1]  # c reads 25 dB low: it misses a's far beacons


@pytest.fixture(scope="module")
def radio_team(tmp_path_factory):
    """Three members whose phones differ (T, G per phone), once with scenario.toml silent about it
    and once calibrated (the offsets in their [[members]] tables)."""
    from clips_fusion.demo_scenario import DemoConfig, build_demo_scenario

    radio = ((6.0, 0.0), (-4.0, 2.0), (0.0, -5.0))
    out = {}
    for in_toml in (False, True):
        cfg = DemoConfig(n_members=3, seed=5, walk_m=120.0, radio_offsets_db=radio, radio_offsets_in_toml=in_toml)
        out[in_toml] = build_demo_scenario(tmp_path_factory.mktemp(f"radio{int(in_toml)}"), cfg)
    return radio, out


@pytest.mark.parametrize("in_toml", [False, True])
def test_locate_fits_the_phones_offsets_at_the_true_positions(radio_team, in_toml):
    from clips_fusion.demo_scenario import DEMO_NAMES
    from clips_fusion.locate import run_locate, summary_json
    from clips_fusion.scenario import load_scenario

    radio, folders = radio_team
    sc = load_scenario(folders[in_toml])
    assert (sc.spec.members[0].tx_offset_db == 6.0) is in_toml
    res = run_locate(sc)
    names = DEMO_NAMES[:3]
    true = {n: radio[k] for k, n in enumerate(names)}
    for i in names:  # the offsets the phones have, whether or not scenario.toml states them already
        for j in names:
            if i != j:
                assert res.radio.link_db(i, j) == pytest.approx(true[j][0] + true[i][1], abs=1.5), (i, j)
    js = summary_json(res)["radio_offsets_from_truth"]
    assert set(js["members"]) == set(names) and js["members"][names[0]]["n_beacons"] > 20


def test_locate_without_truth_fits_nothing_and_the_cli_names_phones_that_read_apart(radio_team, tmp_path):
    import shutil
    import subprocess
    import sys

    from clips_fusion.locate import run_locate
    from clips_fusion.scenario import load_scenario

    _, folders = radio_team
    folder = tmp_path / "sc"
    shutil.copytree(folders[False], folder)
    out = subprocess.run([sys.executable, "-m", "clips_fusion", "locate", str(folder), "--out", str(tmp_path / "o"),
                          "--no-figures", "--quiet"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "radios (from the truth): the phones read apart (ana +6.0" not in out.stdout  # fitted, not copied
    assert "the phones read apart" in out.stdout and "tx_offset_db / rx_offset_db" in out.stdout
    text = (folder / "scenario.toml").read_text().replace('truth = "truth.csv"\n', "")
    (folder / "scenario.toml").write_text(text)
    assert run_locate(load_scenario(folder)).radio is None


def test_smoothed_positions_use_tight_rounds_only_and_bridge_no_gap():
    from clips_fusion.joint import SmoothedTrack
    from clips_fusion.locate import smoothed_positions

    t = np.arange(0.0, 20.0, 2.0)  # rounds every 2 s
    xy = np.column_stack([t, np.zeros_like(t)])
    spread = np.full(len(t), 1.0)
    spread[4:7] = 8.0  # 8-12 s: the hypotheses disagree
    at = smoothed_positions({"a": SmoothedTrack("a", t, xy, spread)})
    got = at("a", np.array([1.0, 3.0, 9.0, 15.0, 25.0, -1.0]))
    assert np.allclose(got[:2, 0], [1.0, 3.0]) and np.allclose(got[3, 0], 15.0)
    assert np.isnan(got[2]).all()  # inside the wide stretch: not bridged from 6 s to 14 s
    assert np.isnan(got[4:]).all()  # outside the track
    assert np.isnan(at("nobody", np.array([1.0]))).all()


def test_with_radio_offsets_sets_each_members_totals(tmp_path):
    from test_scenario import LOADERS, TOML, make_folder

    from clips_fusion.locate import with_radio_offsets
    from clips_fusion.scenario import load_scenario

    toml = TOML.replace('recording = "a.rec"', 'recording = "a.rec"\ntx_offset_db = 3.5')
    sc = load_scenario(make_folder(tmp_path, toml=toml), **LOADERS)
    out = with_radio_offsets(sc, RadioOffsets({"a": 5.0}, {"a": -1.0}, {"a": 99}, 4.0))
    a, b = out.spec.members
    assert (a.tx_offset_db, a.rx_offset_db, b.tx_offset_db, b.rx_offset_db) == (5.0, -1.0, 0.0, 0.0)
    assert sc.spec.members[0].tx_offset_db == 3.5  # the scenario itself is not changed


def test_fit_radios_fits_at_the_smoothed_positions_and_runs_again(radio_team):
    from clips_fusion.demo_scenario import DEMO_NAMES
    from clips_fusion.locate import LocateSettings, run_locate, summary_json
    from clips_fusion.scenario import load_scenario

    radio, folders = radio_team
    sc = load_scenario(folders[False])
    res = run_locate(sc, LocateSettings(engine="joint", fit_radios=True))
    names = DEMO_NAMES[:3]
    true = {n: radio[k] for k, n in enumerate(names)}
    err = [res.radio_fitted.link_db(i, j) - (true[j][0] + true[i][1]) for i in names for j in names if i != j]
    assert np.sqrt(np.mean(np.square(err))) < 2.0  # the links themselves read 0-11 dB off
    assert "second_pass_s" in res.timings_s and res.engine == "joint"
    js = summary_json(res)
    assert set(js["radio_offsets_fitted"]["members"]) == set(names) and "radio_offsets_from_truth" in js
    with pytest.raises(ValueError, match="fit_radios needs the joint engine"):
        run_locate(sc, LocateSettings(engine="clips", fit_radios=True))


def test_the_cli_refuses_fit_radios_without_the_joint_engine(radio_team, tmp_path):
    import subprocess
    import sys

    _, folders = radio_team
    for extra, why in ((["--engine", "clips"], "add --engine joint"), (["--no-rss"], "--no-rss ignores the beacons")):
        out = subprocess.run([sys.executable, "-m", "clips_fusion", "locate", str(folders[False]), "--out",
                              str(tmp_path / "o"), "--fit-radios", *extra], capture_output=True, text=True)
        assert out.returncode == 2 and why in out.stderr and "Traceback" not in out.stderr
        assert not (tmp_path / "o").exists()


def test_the_radio_line_judges_what_is_left_beyond_the_offsets_scenario_toml_sets():
    from clips_fusion.commands.locate import format_radio

    loud = RadioOffsets({"a": 6.0, "b": 0.0}, {"a": 0.0, "b": 0.0}, {"a": 50, "b": 50}, 4.0)
    assert "the phones read apart (a +6.0 dB, b +0.0 dB" in format_radio(loud)
    calibrated = RadioOffsets(loud.tx_offset_db, loud.rx_offset_db, loud.n_beacons, 4.0, beyond_configured_db=0.8)
    assert format_radio(calibrated) == ("radios (from the truth): every link within 3 dB of the path-loss model with "
                                        "the offsets scenario.toml sets")
    off = RadioOffsets(loud.tx_offset_db, loud.rx_offset_db, loud.n_beacons, 4.0, beyond_configured_db=5.0)
    assert "read apart with the offsets scenario.toml sets" in format_radio(off, ["a", "b", "c"])
    assert "not fitted, too few beacons well above the sensitivity: c" in format_radio(off, ["a", "b", "c"])
