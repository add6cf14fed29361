"""The benchmark scripts still import and build their variants (they are run by hand, not by CI:
a broken one would otherwise only show when somebody next measures with it)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
SCRIPTS = sorted(p for p in BENCH.glob("*.py"))


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(f"_bench_{path.stem}", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    sys.path.insert(0, str(BENCH))
    try:
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(str(BENCH))
    return mod


@pytest.mark.parametrize("path", SCRIPTS, ids=[p.stem for p in SCRIPTS])
def test_benchmark_imports_and_has_a_main(path):
    mod = _load(path)
    assert callable(getattr(mod, "main", None)), f"{path.name} has no main()"


def test_locate_benchmarks_build_every_variant():
    from clips_fusion.locate import LocateSettings

    ilc = _load(BENCH / "bench_locate_ilc.py")
    variants = ilc.make_variants("bayes", True)
    assert variants["CLIPS"].engine == "clips" and variants["joint"].engine == "joint"
    assert all(isinstance(s, LocateSettings) for s in variants.values())
    synth = _load(BENCH / "bench_locate_synth.py")
    every = synth.variant_settings(tuple(synth.variant_settings.__defaults__[0]) + ("CLIPS, exact DR",))
    assert every["CLIPS"].engine == "clips" and every["joint"].engine == "joint"


def test_the_large_team_benchmark_counts_goals_and_draws_its_teams_from_seed_and_size():
    large = _load(BENCH / "bench_large_teams.py")
    a, b = large.team_config(16, "building48", 1), large.team_config(16, "building48", 1)
    assert a == b and a.n_members == 16 and len(a.heading_offsets_deg) == 16
    assert large.team_config(12, "building48", 1).heading_offsets_deg != a.heading_offsets_deg[:12]
    summary = {"members": [
        {"distance_to_converge_m": 30.0, "median_error_after_convergence_m": 1.0},  # both goals
        {"distance_to_converge_m": 80.0, "median_error_after_convergence_m": 2.0},  # converged late
        {"distance_to_converge_m": 20.0, "median_error_after_convergence_m": 9.0},  # a wrong fix
        {"distance_to_converge_m": None, "median_error_after_convergence_m": None},
    ]}
    assert large.goals(summary) == (3, 1, 1, 4)


@pytest.mark.parametrize("script", ["bench_locate_ilc.py", "diag_joint_convergence.py", "bench_pdr_ilc.py"])
def test_the_ilc_benchmarks_take_any_floor_folder_and_refuse_one_that_is_not(script, tmp_path, capsys):
    """``--data`` points the ILC checks at another site or floor; a folder that is not an ILC floor
    is one ``error:`` line and exit status 2, before any work."""
    mod = _load(BENCH / script)
    (tmp_path / "path_data_files").mkdir()
    assert mod.main(["--data", str(tmp_path / "absent")]) == 2
    assert mod.main(["--data", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("error: ") for line in err)
    assert ("geojson_map.json" if script != "bench_pdr_ilc.py" else "no ILC path files") in err[1]


def test_the_pdr_benchmark_builds_its_mask_as_clips_pdr_does(tmp_path):
    """``bench_pdr_ilc.load_mask`` is ``load_walkable_mask`` (the ``clips pdr --floorplan`` mask)."""
    import json

    import numpy as np

    from clips_fusion.floorplan_files import load_walkable_mask

    bench = _load(BENCH / "bench_pdr_ilc.py")
    (tmp_path / "path_data_files").mkdir()
    assert bench.load_mask(tmp_path / "path_data_files") is None
    k = 1.0 / 111319.49
    ring = [[0, 0], [20 * k, 0], [20 * k, 10 * k], [0, 10 * k], [0, 0]]
    shop = [[8 * k, 0], [12 * k, 0], [12 * k, 4.8 * k], [8 * k, 4.8 * k], [8 * k, 0]]
    feats = [{"geometry": {"type": "Polygon", "coordinates": [r]}} for r in (ring, shop)]
    (tmp_path / "geojson_map.json").write_text(json.dumps({"features": feats}))
    for ss in (1, 4):
        got = bench.load_mask(tmp_path / "path_data_files", ss)
        ref = load_walkable_mask(tmp_path / "geojson_map.json", supersample=ss)
        assert np.array_equal(got.walkable, ref.walkable) and got.cell_m == ref.cell_m == 0.5
        assert (got.origin_x_m, got.origin_y_m) == (ref.origin_x_m, ref.origin_y_m)
    assert np.array_equal(bench.load_mask(tmp_path / "path_data_files").walkable,
                          load_walkable_mask(tmp_path / "geojson_map.json").walkable)


def test_ilc_floor_folder_check_and_label(tmp_path):
    ilc = _load(BENCH / "bench_locate_ilc.py")
    floor = tmp_path / "site7" / "B1"
    (floor / "path_data_files").mkdir(parents=True)
    (floor / "geojson_map.json").write_text("{}")
    assert "holds no .txt walk" in ilc.check_floor_folder(floor)
    (floor / "path_data_files" / "a.txt").write_text("")
    assert ilc.check_floor_folder(floor) is None and ilc.floor_label(floor) == "site7/B1"
    assert ilc.load_walks(floor) == []  # an unreadable walk is skipped with a warning, not a traceback


def test_the_large_team_benchmark_parses_its_own_default_variants(capsys):
    """Variant names hold commas ("joint, coarse units"): they are separated by ';'."""
    large = _load(BENCH / "bench_large_teams.py")
    with pytest.raises(SystemExit) as e:
        large.main(["--variants", "joint;no such variant"])
    assert e.value.code == 2 and "no such variant" in capsys.readouterr().err
    assert ";".join(large.VARIANTS).split(";") == list(large.VARIANTS)
