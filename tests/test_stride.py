"""pdr.stride: the stride-profile schema, usage-mode interpolation and the static fallback."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pdr.errors import InputNotFoundError, ProfileError
from pdr.stride import (
    FT_M,
    StrideProfile,
    StrideRow,
    fit_profile,
    load_profile,
    profile_from_json,
    save_profile,
    static_stride_m,
)

# Table I of the paper: a 5.83 ft man, 100 m laps (observed steps)
TABLE1 = [(100.0, 127, 74.5), (100.0, 77, 44.7), (100.0, 68, 31.9)]


def test_row_derives_stride_speed_and_cadence():
    r = StrideRow(100.0, 127, 74.5)
    assert r.stride_m == pytest.approx(100 / 127)
    assert r.speed_mps == pytest.approx(100 / 74.5)
    assert r.cadence_hz == pytest.approx(127 / 74.5)
    assert r.speed_mps == pytest.approx(r.cadence_hz * r.stride_m)  # v = f s


def test_static_stride_is_the_papers_at_the_papers_heights():
    assert static_stride_m(5.83 * FT_M, "m") == pytest.approx(0.737, abs=1e-6)
    assert static_stride_m(5.5 * FT_M, "female") == pytest.approx(0.673, abs=1e-6)
    assert static_stride_m(None, "m") == 0.737
    assert static_stride_m(1.9, "m") > static_stride_m(1.6, "m")


@pytest.mark.parametrize(
    "args, msg",
    [
        ((0.0, 10, 10.0), r"distance_m = 0 is outside the plausible range \[1, 1e\+06\]"),
        ((100.0, 0, 60.0), r"steps = 0 is outside"),
        ((100.0, 3, 60.0), r"stride_m = 33.33 is outside the plausible range \[0.2, 2.5\]"),
        ((100.0, 120, 5.0), r"cadence_hz = 24 is outside"),
        ((100.0, 12.5, 60.0), r"steps = 12.5 must be a whole number"),
    ],
)
def test_row_rejects_implausible_laps(args, msg):
    with pytest.raises(ProfileError, match=msg):
        StrideRow(*args)


def test_interpolation_passes_through_the_rows_and_is_bounded():
    p = fit_profile(TABLE1, name="m", height_m=1.777, sex="m")
    for r in p.rows:
        assert p.stride_at_cadence(r.cadence_hz) == pytest.approx(r.stride_m, rel=1e-9)
    f = np.linspace(0.5, 4.0, 200)
    s = p.stride_at_cadence(f)
    assert np.all(np.diff(s) >= -1e-12)  # the rows are monotone, so is the curve
    lo, hi = min(r.stride_m for r in p.rows), max(r.stride_m for r in p.rows)
    assert s.min() >= 0.75 * lo - 1e-9 and s.max() <= 1.25 * hi + 1e-9  # extrapolation limited to 25 %


def test_empty_profile_falls_back_to_the_static_stride():
    p = StrideProfile(name="x", height_m=5.5 * FT_M, sex="f")
    assert p.stride_at_cadence(1.8) == pytest.approx(0.673, abs=1e-6)
    assert np.allclose(p.stride_at_cadence([1.2, 2.4]), 0.673, atol=1e-6)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.4, 3.0))
def test_cadence_for_speed_inverts_usage_mode(v):
    p = fit_profile(TABLE1, sex="m")
    f = p.cadence_for_speed(v)
    assert f * p.stride_at_cadence(f) == pytest.approx(v, rel=1e-6)


def test_json_round_trip(tmp_path):
    p = fit_profile(TABLE1, name="ana", height_m=1.7, sex="f")
    path = save_profile(p, tmp_path / "ana.json")
    q = load_profile(path)
    assert q == p
    obj = json.loads(path.read_text())
    assert obj["format"] == "clips-stride-profile" and obj["version"] == 1
    assert obj["rows"][0]["stride_m"] == pytest.approx(100 / 127, abs=1e-6)


@pytest.mark.parametrize(
    "obj, msg",
    [
        ([], "must be a JSON object"),
        ({"format": "other", "version": 1}, "not a stride profile"),
        ({"format": "clips-stride-profile", "version": 9}, "unsupported profile version 9"),
        ({"format": "clips-stride-profile", "version": 1, "rows": [{"steps": 10}]}, "row 1 lacks 'distance_m'"),
        (
            {"format": "clips-stride-profile", "version": 1,
             "rows": [{"distance_m": 100, "steps": 127, "lap_time_s": 74.5, "stride_m": 0.9}]},
            "row 1: stride_m = 0.9 disagrees",
        ),
        ({"format": "clips-stride-profile", "version": 1, "sex": "x"}, "sex = 'x'"),
    ],
)
def test_invalid_profiles_are_rejected_with_the_reason(obj, msg):
    with pytest.raises(ProfileError, match=msg):
        profile_from_json(obj, "p.json")


def test_load_errors_name_the_file(tmp_path):
    with pytest.raises(InputNotFoundError, match="no such profile file"):
        load_profile(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "clips-stride-profile",\n "version": 1,\n oops}')
    with pytest.raises(ProfileError, match="invalid JSON") as e:
        load_profile(bad)
    assert e.value.path == str(bad) and e.value.line == 3


def test_a_failed_save_leaves_the_old_profile_intact(tmp_path, monkeypatch):
    path = save_profile(fit_profile(TABLE1[:1]), tmp_path / "p.json")
    before = path.read_bytes()

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr("pdr.atomic.os.replace", boom)
    with pytest.raises(OSError, match="disk full"):
        save_profile(fit_profile(TABLE1), path)
    assert path.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["p.json"]  # no temp file left behind
