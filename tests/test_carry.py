"""A phone moved from the hand to a pocket (or back) mid-walk (pdr.carry): synthetic walks of two
placements joined, with exact truth, and the real walks that must not be cut."""

from __future__ import annotations

import glob
import warnings

import numpy as np
import pytest

from conftest import shared_path
from pdr.carry import carry_changes, split_recording
from pdr.pipeline import carry_cuts, run_pdr
from pdr.recording import Recording, SensorSeries
from pdr.synth import synthesize_walk


def joined(p1: str, p2: str, seed: int, include=None):
    """120 m: 70 m with the phone ``p1``, then 50 m ``p2`` (the change at the join, 53.8 s)."""
    kw = {} if include is None else {"include": include}
    a = synthesize_walk([(0, 0), (0, 40), (30, 40)], 1.3, placement=p1, seed=seed, jitter_s=0, **kw)
    b = synthesize_walk([(30, 40), (30, 10), (10, 10)], 1.3, placement=p2, seed=seed + 10, jitter_s=0,
                        t0_s=a.recording.t_end_s + 0.01, **kw)
    rec = Recording({k: SensorSeries(np.concatenate([a.recording.sensors[k].t_s, b.recording.sensors[k].t_s]),
                                     np.vstack([a.recording.sensors[k].values, b.recording.sensors[k].values]))
                     for k in a.recording.sensors})
    return rec, float(a.recording.t_end_s)


@pytest.mark.parametrize("p1, p2", [("hand", "pocket"), ("pocket", "hand"), ("hand", "swinging"), ("armband", "pocket"),
                                    ("hand", "bag")])
def test_a_change_of_carry_is_found_where_it_happened(p1, p2):
    rec, t_join = joined(p1, p2, seed=1)
    acc = rec.sensors["accelerometer"]
    cuts = carry_changes(acc.t_s, acc.values)
    assert len(cuts) == 1 and abs(cuts[0] - t_join) < 1.5


@pytest.mark.parametrize("placement", ["hand", "pocket", "swinging", "bag", "armband"])
def test_one_carry_all_along_is_not_cut(placement):
    rec, _ = joined(placement, placement, seed=2)
    acc = rec.sensors["accelerometer"]
    assert len(carry_changes(acc.t_s, acc.values)) == 0


@pytest.mark.parametrize("p1, p2", [("hand", "pocket"), ("pocket", "hand"), ("hand", "swinging"), ("hand", "bag")])
def test_the_heading_of_each_part_is_its_own(p1, p2):
    for seed in (1, 2):
        rec, _ = joined(p1, p2, seed)
        with pytest.warns(UserWarning, match=r"the phone's carry changed 1 time\(s\) .* each part on its own"):
            res = run_pdr(rec)
        end = np.hypot(res.track.x_m[-1] - 10.0, res.track.y_m[-1] - 10.0)
        assert end < 0.03 * 120.0, (p1, p2, seed, end)  # one decision for the whole walk: 13-56 % of 120 m off
        assert "→" in res.heading.placement


def test_without_an_absolute_heading_the_walk_is_not_cut():
    rec, _ = joined("hand", "pocket", seed=1, include=("accelerometer", "gyroscope"))
    assert len(carry_cuts(rec)) == 0  # the gyroscope alone would restart each part from north
    full, _ = joined("hand", "pocket", seed=1)
    assert len(carry_cuts(full, heading_options={"forward_axis": "y"})) == 0  # the caller fixed the carrying
    assert len(carry_cuts(full)) == 1


def test_split_recording_cuts_every_sensor_at_the_times():
    t = np.arange(0.0, 10.0, 0.5)
    rec = Recording({"accelerometer": SensorSeries(t, np.zeros((t.size, 3))), "gyroscope": SensorSeries(t[::2], np.zeros((10, 3)))})
    parts = split_recording(rec, np.array([3.0, 7.0]))
    assert [p.sensors["accelerometer"].t_s[[0, -1]].tolist() for p in parts] == [[0.0, 2.5], [3.0, 6.5], [7.0, 9.5]]
    assert sum(len(p.sensors["gyroscope"]) for p in parts) == 10


def test_the_real_walks_are_not_cut():
    files = sorted(glob.glob(str(shared_path("ilc20", "data", "site2", "F4", "path_data_files") / "*.txt")))
    if not files:
        pytest.skip("../shared/data/ilc20 is absent (a fresh clone): no real walks to check")
    from pdr.formats import load_recording

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for f in files:
            acc = load_recording(f).specific_force()
            assert len(carry_changes(acc.t_s, acc.values)) == 0, f  # the largest turn of gravity there: 6°


def test_the_oxford_recordings_in_one_carry_are_not_cut():
    # at 20° (40° before) a phone moved into a bag is seen; a phone held, pocketed or on an arm band
    # all along is not cut (the purse recording is: its phone shifts in the purse at 130 s)
    folder = shared_path("oxford-steps", "optimisation", "data")
    from pdr.formats import load_recording

    files = [f for f in sorted(folder.iterdir()) if "Purse" not in f.name]
    assert files
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for f in files:
            acc = load_recording(f).specific_force()
            assert len(carry_changes(acc.t_s, acc.values)) == 0, f.name
