"""`clips locate` with consecutive recordings per member and known entry points."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

import pdr.pipeline
from clips_fusion.floorplan import parse_text_grid
from clips_fusion.locate import (LocateSettings, make_engine, member_dead_reckoning, member_displacements,
                                 place_entry_points)
from clips_fusion.rssmap import PathLossModel, RssMap, model_pathloss_db
from clips_fusion.scenario import load_scenario
from pdr.displacement import Displacement

from test_scenario import LOADERS, TOML, make_folder

PARTS = TOML.replace('recording = "b.rec"\noffset_s = 5.0', 'recording = ["b.rec", "c.rec"]\noffset_s = [5.0, 110.0]')


def test_displacements_of_consecutive_recordings_are_concatenated(tmp_path, monkeypatch):
    folder = make_folder(tmp_path, toml=PARTS, recs={"a": (0, 100), "b": (-5, 95), "c": (0, 30)})
    sc = load_scenario(folder, **LOADERS)

    def fake_pdr(rec, **kw):  # one 2 m event east at the start and one north at the end of each file
        t0, t1 = float(rec.t_start_s), float(rec.t_end_s)
        # the track walks 0.5 m further north after the last event: part of a cell, in no event
        track = SimpleNamespace(t_s=np.array([t0, t0 + 1.0, t1 - 1.0, t1 - 0.5]),
                                xy_m=np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [2.0, 2.5]]) + 7.0)
        return SimpleNamespace(displacements=[Displacement(t0 + 1.0, 2.0, 0.0), Displacement(t1 - 1.0, 0.0, 2.0)],
                               track=track)

    monkeypatch.setattr(pdr.pipeline, "run_pdr", fake_pdr)
    d, paths = member_dead_reckoning(sc)
    assert d == member_displacements(sc)
    assert [e.t_s for e in d["a"]] == [1.0, 99.0]  # a lone (or last) file's rest is in no event: run_pdr's
    # b: -5..95 shifted by 5, then c: 0..30 shifted by 110 (the member stands still from 100 to 110 s);
    # the 0.5 m walked after b's last event is one short event at the end of b (99.5 s), so c goes
    # on from where b's track ended
    assert [e.t_s for e in d["b"]] == [1.0, 99.0, 99.5, 111.0, 139.0]
    assert [e.dy_m for e in d["b"]][2] == 0.5 and [e.dx_m for e in d["b"]][2] == 0.0
    assert sum(e.dx_m for e in d["b"]) == 4.0 and sum(e.dy_m for e in d["b"]) == 4.5
    # the paths are in the events' frame (from (0, 0), whatever the track's origin): at each event
    # the path is where the events so far put the member, and it goes on across the change of file
    pb = paths["b"]
    assert np.allclose(pb.at([0.0, 1.0, 99.0, 99.5]), [[0, 0], [2, 0], [2, 2], [2, 2.5]])
    assert np.allclose(pb.at([105.0, 110.0, 111.0, 139.0]), [[2, 2.5], [2, 2.5], [4, 2.5], [4, 4.5]])
    # a 98 s "step" is a stop, then one step in its last second: no creeping while standing
    assert np.allclose(paths["a"].at([50.0, 98.0, 98.5]), [[2.0, 0.0], [2.0, 0.0], [2.0, 1.0]])


def test_entry_point_places_the_member():
    fp = parse_text_grid("WWWWWWW\nW11111W\nW1WWW1W\nW11111W\nWWWWWWW\n")
    rm = RssMap.from_matrix(model_pathloss_db(fp, PathLossModel()))
    eng = make_engine(fp, rm, 10.0, ("a", "b"), LocateSettings(engine="clips", n_snapshots=1))
    start = tuple(float(v) for v in fp.cell_xy_m[3])
    sc = SimpleNamespace(floorplan=fp, spec=SimpleNamespace(members=(
        SimpleNamespace(name="a", start_xy_m=start), SimpleNamespace(name="b", start_xy_m=None))))
    assert place_entry_points(eng, sc, 0.0) == ["a"]
    a, b = eng.state("a"), eng.state("b")
    assert a.converged and a.candidates.tolist() == [3] and a.distance_at_convergence_m == 0.0
    assert not b.converged and b.n_candidates > 1
    assert np.isclose(a.radius_m, 0.0)


def test_entry_member_is_map_matched_from_its_entry_point(tmp_path):
    """A member with a known entry point is dead-reckoned on the floor plan: its displacements sum
    to a track that ends nearer its true end than the plain dead reckoning does."""
    import shutil
    from pathlib import Path

    from clips_fusion.locate import member_displacements
    from clips_fusion.scenario import load_scenario

    demo = Path(__file__).resolve().parents[1] / "recordings" / "demo"
    folder = tmp_path / "demo"
    shutil.copytree(demo, folder)
    sc0 = load_scenario(folder)
    t, xy = sc0.truth.track("ana")
    toml = folder / "scenario.toml"
    text = toml.read_text()
    toml.write_text(text.replace('name = "ana"', f'name = "ana"\nstart_xy_m = [{xy[0, 0]:.3f}, {xy[0, 1]:.3f}]', 1))
    sc = load_scenario(folder)
    plain = member_displacements(sc)["ana"]
    matched = member_displacements(sc, map_entry=True)["ana"]
    assert member_displacements(sc)["ben"] == member_displacements(sc, map_entry=True)["ben"]  # no entry: unchanged

    def end_error(ds):
        end = xy[0] + np.sum([[d.dx_m, d.dy_m] for d in ds], axis=0)
        t_end = ds[-1].t_s
        return float(np.hypot(*(end - sc.truth.at("ana", [t_end])[0])))

    assert end_error(matched) < end_error(plain)
    assert end_error(matched) < 4.0
