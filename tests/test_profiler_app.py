"""The stride-profile app (`clips profile`), driven by Textual's pilot with keys and clicks."""

from __future__ import annotations

import asyncio
import io
import functools
import os
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import shared_path
from rich.console import Console
from textual.content import Content

from pdr.errors import FormatError
from pdr.stride import MPH_MPS, StrideProfile, StrideRow, load_profile, save_profile
from profiler_app import usage
from profiler_app.app import ProfilerApp, preview_table
from profiler_app.fields import FieldError, parse_height_m, parse_number, parse_speed_mps, parse_steps
from profiler_app.screens import ConfirmQuit
from profiler_app.stopwatch import Stopwatch, format_clock
from profiler_app.table import ProfileTable

SIZE = (80, 24)


def sync(coro_fn):
    """Run an ``async def`` test with asyncio (no pytest-asyncio needed)."""

    @functools.wraps(coro_fn)
    def wrapper(*args, **kwargs):
        return asyncio.run(coro_fn(*args, **kwargs))

    return wrapper


class FakeClock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


def text(app, selector: str) -> str:
    """The plain text a Static shows (markup and styles removed)."""
    content = app.query_one(selector).content
    if isinstance(content, str):
        return Content.from_markup(content).plain
    return getattr(content, "plain", str(content))


async def type_into(pilot, selector: str, value: str) -> None:
    """Click a field, clear it and type ``value`` key by key."""
    await pilot.click(selector)
    await pilot.press("ctrl+u", "ctrl+k", *value)


async def fill(pilot, selector: str, value: str) -> None:
    """Set a field's text directly (fast; for tests where the typing itself is not the point)."""
    widget = pilot.app.query_one(selector)
    widget.focus()
    widget.value = value
    await pilot.pause()


def three_lap_profile() -> StrideProfile:
    # the paper's Table I laps (male, 5.83 ft)
    return StrideProfile(
        name="bob",
        height_m=1.777,
        sex="m",
        rows=(StrideRow(100, 127, 74.5), StrideRow(100, 78, 44.7), StrideRow(100, 70, 31.9)),
    )


# ------------------------------------------------------------------ field parsing (no app)
def test_fields_parse_numbers_with_units():
    assert parse_number("100", "distance", "m", 1, 1e4) == 100.0
    assert parse_number(" 74,5 s", "lap time", "s", 0.5, 1e4) == 74.5
    assert parse_height_m("5.83 ft") == pytest.approx(5.83 * 0.3048)
    assert parse_height_m("170 cm") == pytest.approx(1.70)
    assert parse_height_m("") is None
    assert parse_speed_mps("3") == pytest.approx(3 * MPH_MPS)
    assert parse_speed_mps("1.5 m/s") == 1.5
    assert parse_steps("127") == 127


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: parse_number("abc", "distance", "m", 1, 1e4), "'abc' is not a number"),
        (lambda: parse_number("0", "distance", "m", 1, 1e4), r"0 m is outside \[1, 10000\] m"),
        (lambda: parse_number("", "distance", "m", 1, 1e4), "is empty"),
        (lambda: parse_number("5 km", "distance", "m", 1, 1e4), "'5 km' is not a number of m"),
        (lambda: parse_steps("0"), "at least 1 step"),
        (lambda: parse_steps("12.5"), "not a whole number"),
        (lambda: parse_steps("1e6"), "absurd"),
        (lambda: parse_height_m("tall"), "not a number"),
        (lambda: parse_height_m("17"), "not a walker's height"),
        (lambda: parse_speed_mps("40"), "not a walking or running speed"),
    ],
)
def test_fields_reject_bad_input_with_what_to_fix(call, match):
    with pytest.raises(FieldError, match=match):
        call()


def test_format_clock():
    assert format_clock(74.56) == "01:14.6"
    assert format_clock(3725.0) == "1:02:05.0"


def test_profile_curve_is_the_usage_mode_stride():
    profile = three_lap_profile()
    speed, stride = usage.profile_curve(profile, n=40)
    f = speed / stride
    np.testing.assert_allclose(stride, profile.stride_at_cadence(f), rtol=1e-12)
    # passes through every lap
    for r in profile.rows:
        assert profile.stride_at_cadence(r.cadence_hz) == pytest.approx(r.stride_m)


# ------------------------------------------------------------------ full creation, keys and clicks
@sync
async def test_create_profile_with_keys_and_clicks(tmp_path):
    path = tmp_path / "ana.json"
    app = ProfilerApp(path)
    async with app.run_test(size=SIZE) as pilot:
        clock = FakeClock()
        app.query_one(Stopwatch).clock = clock
        await type_into(pilot, "#name", "ana")
        await pilot.press("tab", *"5.5 ft")
        await pilot.click("#sex")
        await pilot.press("down", "down", "down", "enter")
        await pilot.pause()

        # lap 1: 2 mph picked by click, stopwatch by keys, steps typed, Enter adds
        await pilot.click("#mph-2")
        assert "111.8 s" in text(app, "#target")  # 100 m / (2 mph)
        await pilot.press("ctrl+t")
        clock.t += 111.9
        await pilot.press("ctrl+t")
        await pilot.pause()
        assert app.query_one("#lap_time").value == "111.9"
        assert app.focused is app.query_one("#steps")
        await pilot.press(*"150", "enter")
        assert len(app.profile.rows) == 1

        # lap 2: 4 mph, stopwatch by clicks, Add by click
        await pilot.click("#mph-4")
        await pilot.click("#startstop")
        clock.t += 55.8
        await pilot.pause(0.25)  # a button ignores a second click during its 0.2 s press effect
        await pilot.click("#startstop")
        await type_into(pilot, "#steps", "84")
        assert "stride 1.190 m" in text(app, "#pending")
        await pilot.click("#add")

        # lap 3: a custom speed, lap time typed, ctrl+n adds
        await pilot.click("#mph-custom")
        await pilot.press(*"6.5")
        assert "34.4 s" in text(app, "#target")
        await type_into(pilot, "#lap_time", "34.1")
        await type_into(pilot, "#steps", "72")
        await pilot.press("ctrl+n")

        table = app.query_one(ProfileTable)
        assert table.row_count == 3
        assert app.dirty and "unsaved" in app.sub_title
        await pilot.press("ctrl+s")
        assert not app.dirty
        assert "saved 3 laps" in text(app, "#message")

        await pilot.press("f3")
        assert app.query_one("TabbedContent").active == "curve"
        assert "laps (3)" in text(app, "#curve_note")
        await pilot.press("ctrl+q")
        await pilot.pause()
        assert not app.is_running  # nothing unsaved: no question asked

    saved = load_profile(path)
    assert saved.name == "ana" and saved.sex == "f"
    assert saved.height_m == pytest.approx(5.5 * 0.3048)
    assert [(r.distance_m, r.steps, r.lap_time_s) for r in saved.rows] == [
        (100.0, 150, 111.9),
        (100.0, 84, 55.8),
        (100.0, 72, 34.1),
    ]
    assert saved.rows[0].stride_m == pytest.approx(100 / 150)
    assert saved.rows[1].speed_mps == pytest.approx(100 / 55.8)


@sync
async def test_edit_delete_and_redo_rows(tmp_path):
    path = tmp_path / "bob.json"
    save_profile(three_lap_profile(), path)
    app = ProfilerApp(path)
    async with app.run_test(size=SIZE) as pilot:
        assert app.query_one("#name").value == "bob"
        assert not app.dirty
        await pilot.click(ProfileTable)
        table = app.query_one(ProfileTable)
        table.move_cursor(row=1)
        await pilot.press("e")  # edit row 2: fix a miscounted step total
        assert app.query_one("#steps").value == "78"
        await pilot.press("ctrl+u", *"84", "enter")
        assert app.profile.rows[1].steps == 84 and len(app.profile.rows) == 3

        await pilot.click(ProfileTable)
        table.move_cursor(row=2)
        await pilot.press("r")  # redo row 3: walk it again
        assert app.query_one("#steps").value == "" and app.query_one("#lap_time").value == ""
        assert "31.9 s" in text(app, "#target")  # same speed as the lap being redone
        await fill(pilot, "#lap_time", "32.2")
        await fill(pilot, "#steps", "71")
        await pilot.press("ctrl+n")
        assert app.profile.rows[2] == StrideRow(100, 71, 32.2)

        table.move_cursor(row=0)
        await pilot.click("#delete")
        assert len(app.profile.rows) == 2 and table.row_count == 2
        await pilot.press("ctrl+s")
    saved = load_profile(path)
    assert [(r.steps, r.lap_time_s) for r in saved.rows] == [(84, 44.7), (71, 32.2)]


# ------------------------------------------------------------------ bad input: inline, no crash
@sync
async def test_bad_input_is_shown_inline(tmp_path):
    path = tmp_path / "p.json"
    app = ProfilerApp(path)
    async with app.run_test(size=SIZE) as pilot:
        await fill(pilot, "#distance", "abc")
        assert "distance: 'abc' is not a number" in text(app, "#target")
        assert app.query_one("#distance").has_class("-invalid")
        await fill(pilot, "#distance", "0")
        assert "0 m is outside [1, 10000] m" in text(app, "#target")
        await pilot.press("ctrl+n")
        assert "cannot add the lap: distance" in text(app, "#message")
        await fill(pilot, "#distance", "100")
        assert not app.query_one("#distance").has_class("-invalid")

        await fill(pilot, "#lap_time", "7x")
        await fill(pilot, "#steps", "120")
        assert "lap time: '7x' is not a number of s" in text(app, "#pending")
        await fill(pilot, "#lap_time", "75")
        for steps, why in (("0", "at least 1 step"), ("3", "stride_m"), ("99999", "stride_m"), ("x", "not a number")):
            await fill(pilot, "#steps", steps)
            assert why in text(app, "#pending"), steps
            assert app.query_one("#pending").has_class("-error")
            await pilot.press("enter")
            assert "cannot add the lap" in text(app, "#message")
        assert app.profile.rows == ()

        await pilot.click("#mph-custom")
        await pilot.press(*"fast")
        assert "speed: 'fast' is not a number" in text(app, "#target")

        await fill(pilot, "#height", "tall")
        assert "height: 'tall' is not a number" in text(app, "#message")
        await pilot.press("ctrl+s")
        assert "not saved: height" in text(app, "#message")
        assert app.is_running
    assert not path.exists()


@sync
async def test_unreadable_or_missing_recording_is_shown_inline(tmp_path, monkeypatch):
    bad = tmp_path / "lap.csv"
    bad.write_text("this is not a recording\n")

    def fake_load(path):
        raise FormatError("no accelerometer columns; export the accelerometer too", path, 1)

    monkeypatch.setattr(usage, "_pdr_counting", lambda: (fake_load, None))
    app = ProfilerApp(tmp_path / "p.json")
    async with app.run_test(size=SIZE) as pilot:
        await pilot.click("#count")
        assert "type the path of the lap's recording" in text(app, "#message")
        await fill(pilot, "#lap_recording", str(bad))
        await pilot.press("enter")
        await app.workers.wait_for_complete()
        await pilot.pause()
        message = text(app, "#message")
        assert f"cannot count steps: {bad}:1: no accelerometer columns" in message
        assert app.query_one("#lap_recording").has_class("-invalid")
        assert not app.query_one("#count").disabled


@sync
async def test_counting_unavailable_when_pdr_cannot_import(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pdr.formats", None)  # import fails
    app = ProfilerApp(tmp_path / "p.json")
    async with app.run_test(size=SIZE) as pilot:
        await fill(pilot, "#lap_recording", "lap.csv")
        await pilot.click("#count")
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert "needs pdr.formats and pdr.steps" in text(app, "#message")
        assert "type the step count in instead" in text(app, "#message")


def fake_pdr(n_steps: int, cadence_hz: float, duration_s: float):
    """Stand-ins for pdr.formats.load_recording and pdr.steps.detect_steps_in."""
    t = np.linspace(0, duration_s, 11)
    recording = SimpleNamespace(sensors={"accelerometer": SimpleNamespace(t_s=t)})
    steps = SimpleNamespace(t_s=np.arange(n_steps) / cadence_hz, cadence_hz=np.full(n_steps, cadence_hz))
    return (lambda path: recording), (lambda rec: steps)


@sync
async def test_steps_counted_in_background_fill_the_field(tmp_path, monkeypatch):
    monkeypatch.setattr(usage, "_pdr_counting", lambda: fake_pdr(127, 1.7, 74.7))
    app = ProfilerApp(tmp_path / "p.json")
    async with app.run_test(size=SIZE) as pilot:
        await fill(pilot, "#lap_time", "74.5")
        await fill(pilot, "#lap_recording", "lap.csv")
        await pilot.click("#count")
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert app.query_one("#steps").value == "127"
        assert app.query_one("#count_progress").progress == usage.STAGES
        assert "127 steps in 74.7 s" in text(app, "#count_status")
        await pilot.press("ctrl+n")
        assert app.profile.rows == (StrideRow(100, 127, 74.5),)


@sync
async def test_usage_preview_profile_beside_static(tmp_path, monkeypatch):
    path = tmp_path / "bob.json"
    profile = three_lap_profile()
    save_profile(profile, path)
    cadence = profile.rows[1].cadence_hz  # the "fast" lap
    monkeypatch.setattr(usage, "_pdr_counting", lambda: fake_pdr(84, cadence, 44.7))
    monkeypatch.setitem(sys.modules, "pdr.pipeline", None)  # the steps x stride_at_cadence path
    app = ProfilerApp(path)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("f4")
        await pilot.press(*"walk.csv")
        await fill(pilot, "#true_distance", "100")
        await pilot.click("#run_preview")
        await app.workers.wait_for_complete()
        await pilot.pause()
        result = app.preview
        assert result.steps == 84 and result.via == "steps × stride_at_cadence"
        assert result.distance_profile_m == pytest.approx(84 * 100 / 78)
        assert result.stride_static_m == pytest.approx(profile.static_stride_m)
        assert result.distance_static_m == pytest.approx(84 * profile.static_stride_m)
        console = Console(width=80, record=True, file=io.StringIO())
        console.print(preview_table(result, 100.0))
        lines = [line.split() for line in console.export_text().splitlines()]
        # the paper's "Dist Err." for this walk: |d - 100| / 100
        assert lines[0] == ["stride", "steps", "stride", "m", "distance", "m", "error"]
        assert lines[1] == ["profile", "84", "1.282", "(mean)", "107.7", "7.7", "%"]
        assert lines[2] == ["static", "84", "0.737", "61.9", "38.1", "%"]
        assert "walk.csv: 84 steps" in text(app, "#preview_status")


# ------------------------------------------------------------------ files and quitting
@sync
async def test_quit_asks_when_there_are_unsaved_changes(tmp_path):
    path = tmp_path / "p.json"
    app = ProfilerApp(path)
    async with app.run_test(size=SIZE) as pilot:
        await fill(pilot, "#name", "ana")
        await fill(pilot, "#lap_time", "60")
        await pilot.press("ctrl+q")
        await pilot.pause()
        assert isinstance(app.screen, ConfirmQuit)
        # a step count finishing behind the question still lands in the form
        app._count_done(usage.LapCount(steps=99, duration_s=None, source="lap.csv"))
        assert app.main.query_one("#steps").value == "99"
        await pilot.press("ctrl+n")  # the form's keys are off while the question is open
        assert app.profile.rows == ()
        await pilot.press("escape")
        await pilot.pause()
        assert app.is_running and not isinstance(app.screen, ConfirmQuit)
        await pilot.press("ctrl+q")
        await pilot.pause()
        await pilot.click("#save")
        await pilot.pause()
        assert not app.is_running
    assert load_profile(path).name == "ana"


@sync
async def test_f1_over_the_quit_question_opens_the_help_and_every_way_out_of_it_returns_to_the_question(tmp_path):
    from profiler_app.screens import HELP_TEXT, HelpScreen

    path = tmp_path / "bob.json"
    save_profile(three_lap_profile(), path)
    before = path.read_bytes()
    app = ProfilerApp(path)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.click(ProfileTable)
        await pilot.press("d")  # an unsaved change: two laps left in the table
        assert len(app.profile.rows) == 2
        await pilot.press("ctrl+q")
        await pilot.pause()
        question = app.screen
        assert isinstance(question, ConfirmQuit)
        keys = question.query_one("#dialog-keys").content
        assert "F1" in getattr(keys, "plain", str(keys))  # the question says F1 helps
        for close in ("escape", "q", "f1"):
            await pilot.press("f1")
            await pilot.pause()
            assert isinstance(app.screen, HelpScreen), close
            assert app.screen_stack[-2] is question  # on top of the question, which waits behind it
            await pilot.press("d", "s")  # the question's keys do nothing behind the help
            await pilot.pause()
            assert app.is_running and isinstance(app.screen, HelpScreen)
            await pilot.press(close)
            await pilot.pause()
            assert app.is_running and app.screen is question, close
            assert app.focused is question.query_one("#cancel")  # its focus is back where it was
        assert len(app.profile.rows) == 2 and path.read_bytes() == before  # nothing saved, nothing lost
        await pilot.press("escape")  # keep editing: the unsaved table is still there
        await pilot.pause()
        assert app.is_running and len(app.screen_stack) == 1 and len(app.profile.rows) == 2 and app.dirty
        await pilot.press("ctrl+q")
        await pilot.pause()
        await pilot.press("f1", "escape", "s")  # help, back to the question, save and quit
        await pilot.pause()
        assert not app.is_running
    assert len(load_profile(path).rows) == 2
    assert "s saves and quits" in HELP_TEXT


@sync
async def test_quit_discarding_changes_keeps_the_file(tmp_path):
    path = tmp_path / "bob.json"
    save_profile(three_lap_profile(), path)
    before = path.read_bytes()
    app = ProfilerApp(path)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.click(ProfileTable)
        await pilot.press("d")
        await pilot.press("ctrl+q")
        await pilot.pause()
        assert isinstance(app.screen, ConfirmQuit)
        await pilot.press("d")
        await pilot.pause()
        assert not app.is_running
    assert path.read_bytes() == before


@sync
async def test_failed_save_leaves_the_existing_profile_untouched(tmp_path, monkeypatch):
    path = tmp_path / "bob.json"
    save_profile(three_lap_profile(), path)
    before = path.read_bytes()

    def disk_full(fd):
        raise OSError(28, "No space left on device")

    app = ProfilerApp(path)
    async with app.run_test(size=SIZE) as pilot:
        await fill(pilot, "#lap_time", "60")
        await fill(pilot, "#steps", "100")
        await pilot.press("ctrl+n")
        monkeypatch.setattr(os, "fsync", disk_full)
        await pilot.press("ctrl+s")
        monkeypatch.undo()
        assert "not saved" in text(app, "#message") and "No space left on device" in text(app, "#message")
        assert "the file on disk is unchanged" in text(app, "#message")
        assert app.dirty and app.is_running
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bob.json"]  # no temp file left


@sync
async def test_unreadable_profile_is_never_overwritten(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"format": "clips-stride-profile", "version": 1,\n "rows": [}\n')
    before = path.read_bytes()
    app = ProfilerApp(path)
    async with app.run_test(size=SIZE) as pilot:
        assert "invalid JSON" in text(app, "#message")
        await fill(pilot, "#lap_time", "60")
        await fill(pilot, "#steps", "100")
        await pilot.press("ctrl+n", "ctrl+s")
        assert "could not be read, so it is kept" in text(app, "#message")
    assert path.read_bytes() == before


# ------------------------------------------------------------------ the command line
def test_cli_refuses_bad_profile_paths(tmp_path, run_clips):
    broken = tmp_path / "broken.json"
    broken.write_text("{\n  nope\n")
    code, out, err = run_clips("profile", broken)
    assert code == 2 and err.startswith(f"error: {broken}:2: invalid JSON")
    code, _, err = run_clips("profile", tmp_path)
    assert code == 2 and "is a folder" in err
    code, _, err = run_clips("profile", tmp_path / "p.txt")
    assert code == 2 and "a stride profile is a .json file" in err
    code, _, err = run_clips("profile", tmp_path / "nowhere" / "p.json")
    assert code == 2 and "does not exist" in err


# ------------------------------------------------------------------ with the real pdr loaders and step detector
def _real_counting_or_skip():
    try:
        usage._pdr_counting()
    except usage.CountingUnavailable as e:
        pytest.skip(f"pdr cannot count steps in this build: {e}")


@sync
async def test_real_recording_counted_and_junk_refused(tmp_path):
    _real_counting_or_skip()
    walk = sorted(shared_path("oxford-steps", "validation").glob("user1_*.csv"))[0]
    junk = tmp_path / "lap.csv"
    junk.write_text("hello\nworld\n")
    app = ProfilerApp(tmp_path / "p.json")
    async with app.run_test(size=SIZE) as pilot:
        await fill(pilot, "#lap_recording", str(junk))
        await pilot.press("enter")
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert f"cannot count steps: {junk}: cannot tell the format" in text(app, "#message")

        await fill(pilot, "#lap_recording", str(walk))
        await pilot.press("enter")
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert app.lap_count is not None and app.lap_count.steps > 100
        assert app.query_one("#steps").value == str(app.lap_count.steps)
        assert not app.query_one("#lap_recording").has_class("-invalid")


def test_preview_of_a_synthetic_fast_walk_favours_the_profile():
    """A walker whose stride follows the profile: the profile's distance beats the static one (Tables I-II)."""
    synth = pytest.importorskip("pdr.synth")
    profile = three_lap_profile()
    walk = synth.synthesize_walk(np.array([[0.0, 0.0], [80.0, 0.0]]), 2.2, profile=profile, seed=3)
    result = usage.preview_recording(walk.recording, profile, "synthetic")
    truth_m = 80.0
    try:
        import pdr.pipeline  # noqa: F401

        assert result.via == "pdr.pipeline.run_pdr"
    except ImportError:
        assert result.via == "steps × stride_at_cadence"
    assert result.steps == result.stride_profile_m.size > 0
    assert result.distance_profile_m == pytest.approx(float(np.sum(result.stride_profile_m)))
    assert result.distance_static_m == pytest.approx(result.steps * 0.737, rel=1e-3)
    assert abs(result.distance_profile_m - truth_m) < abs(result.distance_static_m - truth_m)
