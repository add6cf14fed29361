"""What an audit of the stride-profile workflow found (calibrate -> the profiling app -> pdr
--profile; eighteenth session): each test failed on the previous code."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import warnings

import numpy as np
import pytest

from pdr.calibration import Lap, pool_laps, profile_doubts
from pdr.stride import StrideProfile, StrideRow


def lap(cadence_hz: float, stride_m: float, steps: int = 100) -> Lap:
    return Lap(distance_m=steps * stride_m, steps=steps, cadence_hz=cadence_hz, source="t")


def test_laps_of_one_pace_make_one_row_not_a_slope_of_noise():
    rows = pool_laps([lap(1.79, 0.722), lap(1.79, 0.729), lap(1.80, 0.732)], max_rows=3, min_row_m=20.0)
    assert len(rows) == 1  # before: three rows, a curve from 0.54 m at 1.65 Hz to 0.91 m at 1.90 Hz
    prof = StrideProfile(name="a", rows=tuple(rows))
    assert prof.stride_at_cadence(1.65) == pytest.approx(prof.stride_at_cadence(1.90))
    rows = pool_laps([lap(1.5, 0.62), lap(1.8, 0.72), lap(2.1, 0.85)], max_rows=3, min_row_m=20.0)
    assert len(rows) == 3  # three paces: three rows, as before


def test_profile_doubts_say_what_is_wrong():
    one_pace = StrideProfile(name="a", rows=(StrideRow(72.7, 100, 55.9),))
    assert any("one pace" in t for t in profile_doubts(one_pace, [lap(1.79, 0.72), lap(1.79, 0.73)]))
    mixed = StrideProfile(name="a", rows=(StrideRow(81.4, 100, 74.6), StrideRow(71.9, 100, 61.3)))
    assert any("which no walker's does" in t for t in profile_doubts(mixed, [lap(1.34, 0.81), lap(1.63, 0.72)]))
    short = StrideProfile(name="a", rows=(StrideRow(5.0, 6, 3.5),))
    assert any("rests on 6 steps" in t for t in profile_doubts(short, [Lap(5.0, 6, 1.7, "t")]))
    tall = StrideProfile(name="a", height_m=1.6, sex="f", rows=(StrideRow(250.0, 169, 99.4),))
    assert any("times the static stride" in t for t in profile_doubts(tall, [lap(1.70, 1.479, 169)]))
    good = StrideProfile(name="a", height_m=1.75, sex="m", rows=(StrideRow(62.0, 100, 66.7), StrideRow(85.0, 100, 47.6)))
    assert profile_doubts(good, [lap(1.5, 0.62), lap(2.1, 0.85)]) == []


def test_a_walk_outside_its_profiles_cadences_is_a_warning():
    from pdr.pipeline import run_pdr
    from pdr.synth import synthesize_walk

    w = synthesize_walk([(0, 0), (0, 60)], 0.9, seed=3)  # a slow walk, ~1.5 Hz
    fast = StrideProfile(name="ana", rows=(StrideRow(60.0, 85, 45.0), StrideRow(70.0, 88, 43.0)))  # 1.9-2.0 Hz
    with pytest.warns(UserWarning, match=r"lies outside the stride profile's 1\.89-2\.05 Hz \('ana'\)"):
        run_pdr(w.recording, fast)


def test_a_pooled_row_of_long_calibration_walks_is_plausible():
    StrideRow(12_000.0, 16_600, 9_200.0)  # 12 km pooled: before, "implausible profile row"


def test_a_recording_that_is_a_pipe_is_refused_not_waited_on(tmp_path):
    fifo = tmp_path / "lap.csv"
    os.mkfifo(fifo)
    out = subprocess.run([sys.executable, "-m", "clips_fusion", "pdr", str(fifo), "--json"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2 and "is not a regular file or folder" in out.stderr


def test_replacing_a_file_keeps_its_mode(tmp_path):
    from pdr.atomic import atomic_write_text

    p = tmp_path / "profile.json"
    p.write_text("{}")
    os.chmod(p, 0o600)
    atomic_write_text(p, '{"name": "a"}')
    assert stat.S_IMODE(os.stat(p).st_mode) == 0o600 and p.read_text() == '{"name": "a"}'


def test_the_quit_dialog_shows_a_path_with_brackets_as_text():
    import asyncio

    from textual.app import App

    from profiler_app.screens import ConfirmQuit

    class Host(App):
        def on_mount(self):
            self.push_screen(ConfirmQuit("unsaved laps in /tmp/ana[/b].json"))

    async def run():
        app = Host()
        async with app.run_test() as pilot:
            await pilot.pause()
            text = str(app.screen.query_one("#dialog-detail").render())
            assert "ana[/b].json" in text

    asyncio.run(run())


def test_an_edit_cancelled_puts_back_the_users_own_values(tmp_path):
    """Was: Esc left the edited row's 50 m in the form, and the next 100 m lap was stored as 50 m."""
    import asyncio

    from pdr.stride import load_profile, save_profile
    from profiler_app.app import ProfilerApp
    from profiler_app.table import ProfileTable

    p = tmp_path / "ana.json"
    save_profile(StrideProfile(name="ana", rows=(StrideRow(50, 70, 38.0), StrideRow(50, 62, 28.0))), p)

    async def fill(pilot, sel, value):
        w = pilot.app.query_one(sel)
        w.focus()
        w.value = value
        await pilot.pause()

    async def run():
        app = ProfilerApp(p)
        async with app.run_test(size=(80, 24)) as pilot:
            await fill(pilot, "#distance", "100")
            await pilot.click(ProfileTable)
            await pilot.press("e")
            await pilot.pause()
            assert app.query_one("#distance").value == "50"  # the row's values, to edit
            await pilot.press("escape")
            await pilot.pause()
            assert app.query_one("#distance").value == "100" and app.query_one("#steps").value == ""
            await fill(pilot, "#lap_time", "75")
            await fill(pilot, "#steps", "135")
            await pilot.press("ctrl+n")
            await pilot.pause()
            await pilot.press("ctrl+s")
            await pilot.pause()

    asyncio.run(run())
    rows = load_profile(p).rows
    assert len(rows) == 3 and any(r.distance_m == 100 and r.steps == 135 for r in rows)
