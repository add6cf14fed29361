"""`clips info`: the text and JSON descriptions of a recording."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest


def _ilc(path, n=500, gap_at=None):
    lines = ["#\tstartTime:1574149352216", "#\tBrand:OPPO\tModel:PBCM10"]
    t = 1574149352000 + np.arange(n) * 20
    if gap_at is not None:
        t[gap_at:] += 1500
    lines.append(f"{t[0]}\tTYPE_WAYPOINT\t1.0\t2.0")
    for k, tk in enumerate(t):
        lines.append(f"{tk}\tTYPE_ACCELEROMETER\t0.1\t{np.sin(k / 5):.4f}\t9.8\t3")
        if k % 2 == 0:
            lines.append(f"{tk}\tTYPE_GYROSCOPE\t0.01\t0.02\t0.03\t3")
    lines.append(f"{t[-1]}\tTYPE_WAYPOINT\t5.0\t6.0")
    lines.append(f"{t[-1]}\tTYPE_WAYPOINT\t9.0\t6.0")
    path.write_text("\n".join(lines) + "\n")


def test_info_text_is_aligned_and_complete(run_clips, tmp_path):
    f = tmp_path / "walk.txt"
    _ilc(f, gap_at=250)
    code, out, err = run_clips("info", f)
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0] == f"recording   {f}"
    assert lines[1] == "format      ilc"
    assert re.match(r"^duration    11\.48 s  \(t = 1574149352\.000 \.\. 1574149363\.480 s\)$", lines[2]), lines[2]
    assert re.match(r"^sensors     sensor\s+samples\s+rate Hz\s+unit\s+span s$", lines[3])
    acc = next(ln for ln in lines if "accelerometer" in ln)
    gyro = next(ln for ln in lines if " gyroscope " in ln)
    assert re.search(r"accelerometer\s+500\s+43\.47\s+m/s²\s+11\.48$", acc), acc
    assert re.search(r"gyroscope\s+250\s+21\.73\s+rad/s\s+11\.46$", gyro), gyro
    assert acc.index("500") + 3 == gyro.index("250") + 3  # numbers right-aligned in one column
    assert "gaps        2 longer than 0.5 s" in out
    assert re.search(r"accelerometer\s+1574149356\.980 \.\. 1574149358\.500 s  \(1\.52 s\)", out)
    assert "truth       3 waypoints" in out
    assert "Model=PBCM10" in out


def test_info_json_has_the_same_facts(run_clips, tmp_path):
    f = tmp_path / "walk.txt"
    _ilc(f, gap_at=250)
    code, out, err = run_clips("info", f, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["format"] == "ilc"
    assert d["duration_s"] == pytest.approx(11.48)
    assert d["sensors"]["accelerometer"]["samples"] == 500
    assert d["sensors"]["accelerometer"]["mean_rate_hz"] == pytest.approx(499 / 11.48, abs=1e-3)
    assert d["sensors"]["accelerometer"]["median_rate_hz"] == pytest.approx(50.0)
    assert d["sensors"]["gyroscope"]["unit"] == "rad/s"
    assert [g["sensor"] for g in d["gaps"]] == ["accelerometer", "gyroscope"]
    assert d["gaps"][0]["length_s"] == pytest.approx(1.52)
    assert d["truth"] == {"kinds": ["waypoints"], "waypoints": 3, "steps": None}


def test_info_step_truth_and_check(run_clips, tmp_path):
    f = tmp_path / "user2_hand.csv"
    rows = [f"{6408038877844 + k * 10_000_000},-1.1,{np.sin(k / 8):.4f},10.0,0,{k // 60},0" for k in range(1200)]
    f.write_text("\n".join(rows) + "\n")
    code, out, err = run_clips("info", f, "--check")
    assert code == 0, err
    assert "format      oxford" in out
    assert "truth       19 true steps" in out
    assert "gaps        none longer than 0.5 s" in out


def test_info_forced_format_and_help(run_clips, tmp_path, capsys):
    f = tmp_path / "walk.txt"
    _ilc(f)
    code, out, _ = run_clips("info", f, "--format", "ilc", "--json")
    assert code == 0 and json.loads(out)["format"] == "ilc"
    with pytest.raises(SystemExit) as e:
        run_clips("info", "--help")
    assert e.value.code == 0
    text = capsys.readouterr().out
    assert "Examples:" in text and "--json" in text and "--format NAME" in text and "androsensor" in text
