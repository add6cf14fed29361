"""Receivers whose sensitivity differs (clips_fusion.radio): per-member ``sensitivity_dbm``, each
receiver's censoring threshold, the probit fit from known positions, the simulator, the warning for
beacons below a receiver's sensitivity, and clips locate's report."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clips_fusion.radio import RadioOffsets, SensitivityFit, estimate_sensitivity_dbm, link_max_pathloss_db
from clips_fusion.scenario import BeaconLog, check_beacons_below_sensitivity


def probit_links(rng, sensitivity_dbm, lapse, n, sigma_db=5.0, lo=-125.0, hi=-55.0):
    """``n`` link-rounds of one receiver: expected RSSI uniform in [lo, hi], heard by the probit with a lapse."""
    e = rng.uniform(lo, hi, n)
    heard = (e - rng.normal(0.0, sigma_db, n) >= sensitivity_dbm) & (rng.uniform(size=n) >= lapse)
    return e, heard


def test_each_receiver_has_its_own_threshold():
    thr = link_max_pathloss_db({"a": 115.0, "b": 108.0, "c": 120.0}, ["a", "b", "c"], {"a": 2.0}, {"b": -1.0})
    assert thr[("b", "a")] == 108.0 + 2.0 - 1.0  # (receiver b, sender a): b's own m_max
    assert thr[("a", "b")] == 115.0 and thr[("c", "b")] == 120.0
    assert link_max_pathloss_db(115.0, ["a", "b"]) == {("a", "b"): 115.0, ("b", "a"): 115.0}


@settings(max_examples=15, deadline=None)
@given(st.floats(-104.0, -84.0), st.sampled_from([0.0, 0.02, 0.1]), st.integers(0, 10_000))
def test_the_probit_fit_recovers_the_sensitivity_and_the_lapse(s_true, lapse, seed):
    rng = np.random.default_rng(seed)
    e, heard = probit_links(rng, s_true, lapse, 4000)
    fit = estimate_sensitivity_dbm(e, heard, np.array(["r"] * e.size, object), 5.0)["r"]
    assert fit.sensitivity_dbm == pytest.approx(s_true, abs=1.2)
    assert fit.lapse == pytest.approx(lapse, abs=0.03)
    assert fit.n_heard >= 30 and fit.n_missed >= 30


def test_a_receiver_never_near_its_range_is_not_fitted_and_receivers_are_fitted_apart():
    rng = np.random.default_rng(3)
    near_e, near_h = probit_links(rng, -90.0, 0.0, 3000)
    far_e = rng.uniform(-70.0, -50.0, 3000)  # always 20+ dB above: says nothing of its threshold
    far_h = np.ones(far_e.size, bool)
    e = np.r_[near_e, far_e, np.nan]
    h = np.r_[near_h, far_h, False]
    who = np.array(["deaf"] * near_e.size + ["close"] * far_e.size + ["deaf"], object)
    fits = estimate_sensitivity_dbm(e, h, who, 5.0)
    assert set(fits) == {"deaf"} and fits["deaf"].sensitivity_dbm == pytest.approx(-90.0, abs=1.0)
    with pytest.raises(ValueError, match="one shape"):
        estimate_sensitivity_dbm(e[:-1], h, who, 5.0)
    with pytest.raises(ValueError, match="sigma_db"):
        estimate_sensitivity_dbm(e, h, who, 0.0)


def test_scenario_key_sets_a_receivers_threshold(tmp_path):
    from test_scenario import LOADERS, TOML, make_folder

    from clips_fusion.scenario import load_scenario, radio_calibration
    from pdr.errors import ScenarioError

    toml = TOML.replace('recording = "a.rec"', 'recording = "a.rec"\nsensitivity_dbm = -88')
    sc = load_scenario(make_folder(tmp_path, toml=toml), **LOADERS)
    assert sc.spec.receiver_sensitivity_dbm("a") == -88.0 and sc.spec.receiver_sensitivity_dbm("b") == -95.0
    tx, rx, m_max = radio_calibration(sc.spec)
    assert tx is None and rx is None  # no offsets: only the thresholds differ
    assert m_max == {("a", "b"): 20.0 + 88.0, ("b", "a"): 20.0 + 95.0}
    same = TOML.replace('recording = "a.rec"', 'recording = "a.rec"\nsensitivity_dbm = -95')
    assert radio_calibration(load_scenario(make_folder(tmp_path, toml=same), **LOADERS).spec) == (None, None, None)
    bad = TOML.replace('recording = "a.rec"', 'recording = "a.rec"\nsensitivity_dbm = 5')
    with pytest.raises(ScenarioError) as ei:
        load_scenario(make_folder(tmp_path, toml=bad), **LOADERS)
    assert "members[0].sensitivity_dbm = 5 is outside the allowed range [-150.0, 0.0]" in "\n".join(ei.value.problems)


def test_beacons_below_a_receivers_sensitivity_are_a_warning_that_says_what_to_set(tmp_path):
    from test_scenario import LOADERS, TOML, make_folder

    from clips_fusion.scenario import load_scenario

    log = BeaconLog([1.0, 2.0, 3.0, 4.0], np.array(["a", "a", "b", "b"], object), np.array(["b", "b", "a", "a"], object),
                    [-101.0, -80.0, -95.4, -96.0])
    (text,) = check_beacons_below_sensitivity(log, {"a": -95.0, "b": -95.0}, 20.0)
    assert "a (1 beacon(s) down to -101 dBm, below its -95)" in text and "b (" not in text  # within 1 dB: let pass
    assert "sensitivity_dbm = -101" in text
    assert check_beacons_below_sensitivity(log, {"a": -102.0, "b": -95.0}, 20.0) == []
    beacons = "t_s,receiver,sender,rssi_dbm\n1.0,a,b,-60\n1.5,b,a,-99\n3.0,a,b,-70\n"
    with pytest.warns(UserWarning, match=r"b \(1 beacon\(s\) down to -99 dBm, below its -95\)"):
        load_scenario(make_folder(tmp_path, beacons=beacons), **LOADERS)
    toml = TOML.replace('recording = "b.rec"', 'recording = "b.rec"\nsensitivity_dbm = -100')
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        load_scenario(make_folder(tmp_path, toml=toml, beacons=beacons), **LOADERS)
    assert not [w for w in seen if "weaker than their sensitivity" in str(w.message)]


def test_the_simulator_censors_each_receiver_at_its_own_sensitivity():
    from clips_fusion.demo_scenario import simulate_beacons
    from clips_fusion.floorplan import parse_text_grid
    from clips_fusion.rssmap import PathLossModel, RssMap, model_pathloss_db

    fp = parse_text_grid("\n".join(["1" * 40] * 3), cell_m=2.0)
    rmap = RssMap.from_matrix(model_pathloss_db(fp, PathLossModel()))
    t = np.linspace(0.0, 200.0, 201)
    tracks = {"a": (t, np.column_stack([1.0 + 0.38 * t, np.full(t.size, 3.0)])),
              "b": (t, np.column_stack([79.0 - 0.38 * t, np.full(t.size, 3.0)])),
              "c": (t, np.column_stack([np.full(t.size, 40.0), np.full(t.size, 1.0)]))}
    log = simulate_beacons(tracks, fp, rmap, np.random.default_rng(0), tx_power_dbm=0.0, sigma_db=4.0,
                           sensitivity_dbm={"a": -85.0, "b": -100.0})
    for who, s in (("a", -85.0), ("b", -100.0), ("c", -95.0)):
        v = log.rssi_dbm[log.receiver == who]
        assert v.min() >= s and v.min() < s + 3.0, who  # censored there, and the walk reaches that range


@pytest.fixture(scope="module")
def deaf_team(tmp_path_factory):
    """Five members on building48; ben's receiver reports nothing below -87 dBm, scenario.toml silent
    about it (False) or stating every receiver's sensitivity (True)."""
    from clips_fusion.demo_scenario import DemoConfig, build_demo_scenario

    sens = (-95.0, -87.0, -95.0, -95.0, -95.0)
    return {in_toml: build_demo_scenario(tmp_path_factory.mktemp(f"deaf{int(in_toml)}"),
                                         DemoConfig(sensitivities_dbm=sens, radio_offsets_in_toml=in_toml))
            for in_toml in (False, True)}


def test_locate_fits_a_deaf_receiver_at_the_true_positions_and_the_cli_names_it(deaf_team, tmp_path):
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "clips_fusion", "locate", str(deaf_team[False]), "--out", str(tmp_path / "o"),
                          "--no-figures", "--quiet"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("radios (from the truth)"))
    assert "receivers more than 2 dB off their sensitivity: ben hears down to" in line and "ana hears" not in line
    js = json.loads((tmp_path / "o" / "summary.json").read_text())["radio_offsets_from_truth"]["members"]
    assert js["ben"]["sensitivity_dbm"] == pytest.approx(-87.0, abs=1.5)
    out = subprocess.run([sys.executable, "-m", "clips_fusion", "locate", str(deaf_team[True]), "--out", str(tmp_path / "c"),
                          "--no-figures", "--quiet"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "off their sensitivity" not in out.stdout  # stated: nothing left to say


def test_the_radio_line_names_only_receivers_off_their_configured_sensitivity():
    from clips_fusion.commands.locate import format_radio

    fit = RadioOffsets({"a": 0.0, "b": 0.0}, {"a": 0.0, "b": 0.0}, {"a": 50, "b": 50}, 4.0,
                       sensitivity_dbm={"a": SensitivityFit(-94.0, 0.0, 80, 80), "b": SensitivityFit(-101.3, 0.01, 60, 70)},
                       configured_sensitivity_dbm={"a": -95.0, "b": -95.0})
    assert fit.receivers_apart() == {"b": -101.3}
    assert "b hears down to -101.3 dBm, not -95" in format_radio(fit) and "a hears" not in format_radio(fit)
    assert "off their sensitivity" not in format_radio(RadioOffsets(fit.tx_offset_db, fit.rx_offset_db, fit.n_beacons, 4.0))
