"""RSS map: the P.1238 multi-wall model, wall counting, the sorted index, files and the CLI."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clips_fusion.floorplan import FloorPlan, parse_text_grid, rooms_and_corridors
from clips_fusion.rssmap import (
    PathLossModel,
    RssMap,
    build_rssmap,
    cache_key,
    cached_rssmap,
    count_walls_reference,
    first_at_or_above,
    load_pathloss_file,
    model_pathloss_db,
    wall_counts,
)
from pdr.errors import FloorplanError, FormatError


def test_p1238_values():
    m = PathLossModel()
    np.testing.assert_allclose(m.pathloss_db([1.0, 10.0, 100.0]), [39.6, 69.6, 99.6])
    np.testing.assert_allclose(m.pathloss_db(0.2), 39.6)  # clamped to 1 m
    np.testing.assert_allclose(m.pathloss_db(10.0, walls=3), 69.6 + 12.0)
    capped = PathLossModel(max_walls=2, wall_loss_db=5.0)
    np.testing.assert_allclose(capped.pathloss_db(10.0, walls=7), 69.6 + 10.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(min_distance_m=0.0), "min_distance_m = 0.0 must be a positive"),
        (dict(wall_loss_db=-1.0), r"wall_loss_db = -1.0 must be in \[0, 10,000\] dB"),
        (dict(wall_loss_db=1e5), r"wall_loss_db = 100000.0 must be in \[0, 10,000\] dB"),
        (dict(exponent_db=1e308), "exponent_db = 1e\\+308 must be a finite number of dB within ±10,000"),
        (dict(max_walls=-1), "max_walls = -1 must be None or an integer"),
        (dict(pl0_db=float("nan")), "pl0_db = nan must be a finite"),
    ],
)
def test_model_parameters_are_validated(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PathLossModel(**kwargs)


THREE_ROOMS = """
WWWWWWWWWWWWW
W111W11WW111W
W111W11WW111W
W111W11WW111W
WWWWWWWWWWWWW
"""


def test_wall_runs_count_once_and_thin_walls_count():
    fp = parse_text_grid(THREE_ROOMS)
    idx = fp.index_grid
    a, b, c = idx[2, 1], idx[2, 5], idx[2, 9]
    w = wall_counts(fp)
    assert w[a, b] == 1  # a one-cell wall
    assert w[b, c] == 1  # a two-cell-thick wall is one wall
    assert w[a, c] == 2
    assert w[a, idx[1, 3]] == 0  # same room
    np.testing.assert_array_equal(w, w.T)


def test_model_map_distances_and_walls():
    fp = parse_text_grid(THREE_ROOMS, cell_m=2.0)
    L = model_pathloss_db(fp, PathLossModel(wall_loss_db=4.0), dtype=np.float64)
    idx = fp.index_grid
    a, c = idx[2, 1], idx[2, 9]
    np.testing.assert_allclose(L[a, c], 39.6 + 30 * np.log10(16.0) + 8.0)
    np.testing.assert_allclose(L, L.T)
    assert L.dtype == np.float64


@settings(max_examples=25, deadline=None, derandomize=True)
@given(st.integers(0, 2**31 - 1))
def test_vectorised_wall_counts_equal_the_plain_walk(seed):
    rng = np.random.default_rng(seed)
    grid = rng.choice([0, 1, 1, 1, 2, 2], size=(int(rng.integers(2, 9)), int(rng.integers(2, 9))))
    grid[0, 0] = 1
    fp = FloorPlan(grid.astype(np.uint8))
    w = wall_counts(fp)
    rc = fp.accessible_rc
    for i in range(len(rc)):
        for j in range(len(rc)):
            assert w[i, j] == count_walls_reference(fp, rc[i], rc[j])


def test_straight_segment_cannot_jump_a_wall_line():
    # a diagonal line of sight across a one-cell horizontal wall at a shallow angle
    text = "\n".join(["1" * 20, "1" * 20, "W" * 20, "1" * 20, "1" * 20])
    fp = parse_text_grid(text)
    w = wall_counts(fp)
    idx = fp.index_grid
    assert w[idx[0, 0], idx[4, 19]] == 1
    assert w[idx[1, 0], idx[3, 19]] == 1
    assert w[idx[0, 0], idx[1, 19]] == 0


def test_rssmap_round_trip_of_values():
    rng = np.random.default_rng(2)
    L = rng.uniform(40, 90, size=(13, 13))
    rmap = RssMap.from_matrix(L)
    assert rmap.n == 13
    u, v = np.meshgrid(np.arange(13), np.arange(13), indexing="ij")
    np.testing.assert_array_equal(rmap.pathloss_db(u, v), L)
    np.testing.assert_array_equal(rmap.matrix(), L)
    np.testing.assert_array_equal(rmap.column(4), L[:, 4])
    assert not rmap.symmetric
    for u in (0, 5, 12):
        np.testing.assert_array_equal(rmap.row(u), L[u])
    S = L + L.T
    rsym = RssMap.from_matrix(S)
    assert rsym.symmetric
    np.testing.assert_array_equal(rsym.row(3), S[3])
    for v in range(13):
        others = np.delete(L[:, v], v)
        np.testing.assert_array_equal(rmap.sorted_db[v], np.sort(others))
    assert rmap.nbytes >= 13 * 12 * 8 + 13 * 13 * 2


def test_float16_storage_and_memory():
    L = model_pathloss_db(rooms_and_corridors(20, 20), dtype=np.float32)
    n = L.shape[0]
    r16 = RssMap.from_matrix(L, dtype=np.float16)
    assert r16.sorted_db.dtype == np.float16 and r16.rank.dtype == np.uint16
    np.testing.assert_allclose(r16.pathloss_db(3, 7), L[3, 7], atol=0.07)
    values_and_ranks = n * (n - 1) * 2 + n * n * 2
    assert values_and_ranks <= r16.nbytes <= values_and_ranks + n * 4200 * 2 + 64 * n


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    st.lists(st.integers(0, 8), min_size=4, max_size=64),
    st.lists(st.floats(-1, 9, allow_nan=False), min_size=1, max_size=5),
)
def test_first_at_or_above_equals_searchsorted(values, thresholds):
    n = int(np.sqrt(len(values)))
    L = np.array(values[: n * n], dtype=float).reshape(n, n)
    rmap = RssMap.from_matrix(L)
    got = first_at_or_above(rmap, np.arange(n), np.array(thresholds))
    for v in range(n):
        np.testing.assert_array_equal(got[v], np.searchsorted(rmap.sorted_db[v], thresholds, side="left"))


def test_save_load_and_bad_files(tmp_path):
    fp = rooms_and_corridors(20, 20, seed=1)
    rmap = build_rssmap(fp)
    path = rmap.save(tmp_path / "m.npz")
    back = RssMap.load(path)
    np.testing.assert_array_equal(back.sorted_db, rmap.sorted_db)
    np.testing.assert_array_equal(back.rank, rmap.rank)
    np.testing.assert_array_equal(back.cell_rc, fp.accessible_rc)
    assert back.meta["cache_key"] == cache_key(fp, PathLossModel(), np.float32)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(FormatError, match="junk.npz: cannot read the RSS map"):
        RssMap.load(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(FormatError, match="not an RSS map"):
        RssMap.load(tmp_path / "other.npz")


@pytest.mark.skipif(__import__("os").name != "posix", reason="file modes are POSIX")
def test_saved_map_has_the_usual_file_mode(tmp_path):
    """Written through mkstemp (0600), the map must end with 0666 less the umask, like every other output."""
    import os

    rmap = build_rssmap(rooms_and_corridors(20, 20, seed=2))
    old = os.umask(0o022)
    try:
        path = rmap.save(tmp_path / "m.npz")
    finally:
        os.umask(old)
    assert os.stat(path).st_mode & 0o777 == 0o644


def test_cached_rssmap_reuses_the_file(tmp_path, monkeypatch):
    fp = rooms_and_corridors(20, 20, seed=4)
    first = cached_rssmap(fp, cache_dir=tmp_path)
    files = list(tmp_path.glob("*.npz"))
    assert len(files) == 1

    def no_build(*a, **k):
        raise AssertionError("rebuilt although cached")

    monkeypatch.setattr("clips_fusion.rssmap.build_rssmap", no_build)
    again = cached_rssmap(fp, cache_dir=tmp_path)
    np.testing.assert_array_equal(again.sorted_db, first.sorted_db)
    with pytest.raises(AssertionError, match="rebuilt"):
        cached_rssmap(fp, PathLossModel(wall_loss_db=6.0), cache_dir=tmp_path)


def test_load_refuses_a_matrix_or_a_text_file_with_one_error(tmp_path):
    """An .npy (a ray tracer's matrix) or any non-.npz file is a FormatError, never a TypeError traceback."""
    np.save(tmp_path / "m.npy", np.zeros((3, 3)))
    with pytest.raises(FormatError, match=r"m.npy: is a single .npy array.*--matrix"):
        RssMap.load(tmp_path / "m.npy")
    (tmp_path / "t.csv").write_text("a,b\n1,2\n")
    with pytest.raises(FormatError, match=r"t.csv: cannot read the RSS map \(not an .npz archive\)"):
        RssMap.load(tmp_path / "t.csv")


def test_scenario_with_a_ray_tracers_npy_matrix(tmp_path, small_scenario):
    """scenario.toml's rssmap may name a ray tracer's .npy (N, N) matrix: clips locate reads it."""
    import shutil
    import warnings

    from clips_fusion.locate import build_rssmap as scenario_rssmap
    from clips_fusion.scenario import load_scenario

    sc = tmp_path / "sc"
    shutil.copytree(small_scenario, sc)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fp = load_scenario(sc).floorplan
    L = model_pathloss_db(fp, dtype=np.float64) + 1.0
    np.save(sc / "rt.npy", L)
    toml = (sc / "scenario.toml").read_text()
    (sc / "scenario.toml").write_text(toml.replace("\n[[members]]", '\nrssmap = "rt.npy"\n\n[[members]]', 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scenario = load_scenario(sc)
    assert scenario.spec.rssmap is not None
    m = scenario_rssmap(scenario)
    assert m.n == fp.n_accessible
    np.testing.assert_allclose(m.matrix(), L, atol=1e-3)


def test_ray_tracer_files(tmp_path):
    fp = parse_text_grid(THREE_ROOMS)
    n = fp.n_accessible
    L = model_pathloss_db(fp, dtype=np.float64)
    np.save(tmp_path / "rt.npy", L)
    got, rc = load_pathloss_file(tmp_path / "rt.npy", fp)
    np.testing.assert_array_equal(got, L)
    # an .npz in a different cell order, with the (row, col) of each index
    perm = np.random.default_rng(0).permutation(n)
    np.savez(tmp_path / "rt.npz", pathloss_db=L[np.ix_(perm, perm)], cell_rc=fp.accessible_rc[perm])
    got, rc = load_pathloss_file(tmp_path / "rt.npz", fp)
    np.testing.assert_array_equal(got, L)
    np.testing.assert_array_equal(rc, fp.accessible_rc)
    np.save(tmp_path / "small.npy", L[:-1, :-1])
    with pytest.raises(FloorplanError, match=f"small.npy: the path-loss matrix is {n - 1} x {n - 1} but the floor plan has {n}"):
        load_pathloss_file(tmp_path / "small.npy", fp)
    bad_rc = fp.accessible_rc.copy()
    bad_rc[0] = (0, 0)  # a wall cell
    np.savez(tmp_path / "badrc.npz", pathloss_db=L, cell_rc=bad_rc)
    with pytest.raises(FloorplanError, match=r"cell_rc\[0\] = \(0, 0\) is not an accessible cell"):
        load_pathloss_file(tmp_path / "badrc.npz", fp)
    (tmp_path / "rt.csv").write_text("1,2\n")
    with pytest.raises(FormatError, match="expected .npy or .npz"):
        load_pathloss_file(tmp_path / "rt.csv", fp)


def test_ray_tracer_matrix_of_rss_refused_negative_and_asymmetric_losses_warned(tmp_path):
    """RSS in dBm saved instead of path loss is refused; a few negative losses (a gain) and a
    matrix that is not reciprocal are warnings naming the file; the model's own matrix is neither."""
    from pdr.errors import ClipsWarning

    fp = parse_text_grid(THREE_ROOMS)
    L = model_pathloss_db(fp, dtype=np.float64)
    np.save(tmp_path / "rss.npy", 20.0 - L)  # received power, dBm
    with pytest.raises(FormatError, match=r"rss.npy: the median off-diagonal value is -\d.* looks like RSS in dBm"):
        load_pathloss_file(tmp_path / "rss.npy", fp)
    neg = L.copy()
    neg[0, 1] = neg[1, 0] = -3.0
    np.save(tmp_path / "neg.npy", neg)
    with pytest.warns(ClipsWarning, match=r"neg.npy: 2 path losses are negative \(down to -3.0 dB"):
        load_pathloss_file(tmp_path / "neg.npy", fp)
    asym = L.copy()
    asym[0, 1] += 4.0
    np.save(tmp_path / "asym.npy", asym)
    with pytest.warns(ClipsWarning, match=r"asym.npy: the path-loss matrix is not symmetric .* up to 4.0 dB"):
        load_pathloss_file(tmp_path / "asym.npy", fp)
    np.save(tmp_path / "ok.npy", L)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_pathloss_file(tmp_path / "ok.npy", fp)


def test_cli_builds_then_reuses(tmp_path, run_clips):
    src = tmp_path / "floor.txt"
    src.write_text(THREE_ROOMS)
    out = tmp_path / "map.npz"
    code, stdout, _ = run_clips("rssmap", src, "--out", out, "--quiet")
    assert code == 0 and "accessible cells" in stdout
    rmap = RssMap.load(out)
    assert rmap.n == parse_text_grid(THREE_ROOMS).n_accessible
    code, stdout, _ = run_clips("rssmap", src, "--out", out)
    assert code == 0 and "up to date" in stdout
    code, stdout, _ = run_clips("rssmap", src, "--out", out, "--wall-db", "6", "--quiet")
    assert code == 0 and "6 dB/wall" in stdout
    # a ray tracer's matrix
    np.save(tmp_path / "rt.npy", rmap.matrix().astype(np.float64) + 1.0)
    code, stdout, _ = run_clips("rssmap", src, "--out", tmp_path / "rt_map.npz", "--matrix", tmp_path / "rt.npy", "--quiet")
    assert code == 0 and "ray-tracer" in stdout


def test_cli_errors(tmp_path, run_clips):
    src = tmp_path / "floor.txt"
    src.write_text("11X\n")
    code, _, err = run_clips("rssmap", src, "--out", tmp_path / "m.npz")
    assert code == 2 and f"error: {src}:1: unexpected character" in err
    src.write_text(THREE_ROOMS)
    code, _, err = run_clips("rssmap", src, "--out", tmp_path / "m.npz", "--wall-db", "-2")
    assert code == 2 and "wall_loss_db = -2.0 must be in [0, 10,000] dB" in err
    code, _, err = run_clips("rssmap", tmp_path / "none.txt", "--out", tmp_path / "m.npz")
    assert code == 2 and "no such floor-plan file" in err


def test_cli_progress_into_a_log_has_no_carriage_returns(tmp_path, run_clips):
    """Progress to a file or pipe (not a terminal) is a few plain lines, not a redrawn bar."""
    src = tmp_path / "floor.txt"
    src.write_text(THREE_ROOMS)
    code, _, err = run_clips("rssmap", src, "--out", tmp_path / "map.npz")
    assert code == 0
    assert "\r" not in err and "100%" in err
    assert len(err.splitlines()) <= 20


def test_cli_draws_the_plan_as_read_and_the_path_loss_from_one_cell(tmp_path, run_clips):
    src = tmp_path / "plan.txt"
    src.write_text("WWWWWWWW\nW111111W\nW11W111W\nW111111W\nWWWWWWWW\n")
    out, png = tmp_path / "map.npz", tmp_path / "plan.png"
    code, stdout, _ = run_clips("rssmap", src, "--out", out, "--png", png, "--png-from", "3,5", "--quiet")
    assert code == 0 and png.read_bytes().startswith(b"\x89PNG")
    assert "path loss from (3.0, 5.0) m" in stdout  # the accessible cell nearest (3, 5): its centre
    png.unlink()
    code, stdout, _ = run_clips("rssmap", src, "--out", out, "--png", png, "--quiet")  # up to date: still drawn
    assert code == 0 and "up to date" in stdout and png.exists()
    for bad, said in ((["--png-from", "3,5"], "needs --png"), (["--png", tmp_path / "p.jpg"], "name it p.png"),
                      (["--png", png, "--png-from", "3"], "two numbers"), (["--png", src], "is a PNG")):
        code, _, err = run_clips("rssmap", src, "--out", out, *bad)
        assert code == 2 and said in err and "Traceback" not in err


def test_cli_refuses_a_picture_over_the_map(tmp_path, run_clips):
    src = tmp_path / "plan.txt"
    src.write_text("WWWWWWWW\nW111111W\nW11W111W\nW111111W\nWWWWWWWW\n")
    code, _, err = run_clips("rssmap", src, "--out", tmp_path / "x.png", "--png", tmp_path / "x.png")
    assert code == 2 and "would replace the map" in err and not (tmp_path / "x.png").exists()
