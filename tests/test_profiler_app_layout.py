"""The stride-profile app on small terminals and its help page (F1)."""

from __future__ import annotations

import pytest
from test_profiler_app import FakeClock, sync, text, type_into
from textual.widgets import Button, Input, RadioButton, Select

from pdr.stride import load_profile
from profiler_app.app import ProfilerApp
from profiler_app.screens import HELP_TEXT, HelpScreen
from profiler_app.stopwatch import Stopwatch
from profiler_app.table import ProfileTable

CONTROLS = (Input, Button, Select, RadioButton, Stopwatch, ProfileTable)


def shown(widget) -> bool:
    """Displayed: neither the widget nor any container above it has ``display: none``."""
    node = widget
    while node is not None and hasattr(node, "display"):
        if not node.display:
            return False
        node = node.parent
    return True


def off_screen(app) -> list[str]:
    """The Lap tab's displayed controls that are not whole on the screen (id and region)."""
    screen = app.screen.region
    bad = []
    for w in app.screen.query("#lap *"):
        if isinstance(w, CONTROLS) and shown(w):
            r = w.region
            if r.width < 3 or r.height < 1 or not screen.contains_region(r):
                bad.append(f"{w.id}: {r}")
    return bad


@pytest.mark.parametrize("size", [(80, 24), (79, 24), (70, 22), (60, 20)])
@sync
async def test_every_control_of_the_lap_tab_is_on_screen(tmp_path, size):
    app = ProfilerApp(tmp_path / "p.json")
    async with app.run_test(size=size) as pilot:
        await pilot.pause()
        assert off_screen(app) == []
        hidden = sorted(w.id for w in app.screen.query("#lap *") if isinstance(w, CONTROLS) and not shown(w))
        # below 80 columns only the table's buttons go; its keys e / r / d stand for them
        assert hidden == ([] if size[0] >= 80 else ["delete", "edit", "redo"])


@sync
async def test_a_lap_entered_on_a_60x20_terminal(tmp_path):
    path = tmp_path / "ana.json"
    app = ProfilerApp(path)
    async with app.run_test(size=(60, 20)) as pilot:
        app.query_one(Stopwatch).clock = FakeClock()
        await type_into(pilot, "#name", "ana")
        await type_into(pilot, "#distance", "50")
        await pilot.click("#mph-custom")
        await pilot.press(*"3.5")
        assert "50 m at 3.50 mph" in text(app, "#target")
        await type_into(pilot, "#lap_time", "32")
        await type_into(pilot, "#steps", "70")
        await pilot.click("#add")
        assert len(app.profile.rows) == 1
        await pilot.press("ctrl+s")
    row = load_profile(path).rows[0]
    assert (row.distance_m, row.steps, row.lap_time_s) == (50.0, 70, 32.0)


@sync
async def test_f1_shows_the_help_and_the_form_waits_behind_it(tmp_path):
    app = ProfilerApp(tmp_path / "p.json")
    async with app.run_test(size=(80, 24)) as pilot:
        await type_into(pilot, "#lap_time", "30")
        await type_into(pilot, "#steps", "60")
        await pilot.press("f1")
        await pilot.pause()
        assert isinstance(app.screen, HelpScreen)
        await pilot.press("ctrl+n", "f3")  # the form's keys do nothing behind the help
        await pilot.pause()
        assert len(app.profile.rows) == 0
        assert app.query_one("TabbedContent").active == "lap"
        await pilot.press("escape")
        await pilot.pause()
        assert not isinstance(app.screen, HelpScreen)
        await pilot.press("ctrl+n")
        assert len(app.profile.rows) == 1
    assert "F1" in HELP_TEXT and "clips pdr WALK --profile" in HELP_TEXT


# --------------------------------------------------------------------------- keys the profile does not use
def write_profile(path, **top):
    import json

    obj = {"format": "clips-stride-profile", "version": 1, "name": "ana", "height_m": 1.7, "sex": "f",
           "rows": [{"distance_m": 100, "steps": 140, "lap_time_s": 80.0}]}
    obj.update(top)
    path.write_text(json.dumps(obj), encoding="utf-8")
    return path


def test_keys_a_profile_does_not_use_are_kept_when_it_is_saved_again(tmp_path):
    import json

    from pdr.stride import save_profile

    p = write_profile(tmp_path / "ana.json", device="Pixel 7", calibrated={"by": "bob", "laps": [1, 2]})
    prof = load_profile(p)
    save_profile(prof.with_row(prof.rows[0]), p)
    obj = json.loads(p.read_text(encoding="utf-8"))
    assert obj["device"] == "Pixel 7" and obj["calibrated"] == {"by": "bob", "laps": [1, 2]}
    assert len(obj["rows"]) == 2 and obj["format"] == "clips-stride-profile"


def test_a_misspelt_key_and_a_rows_unknown_key_are_warnings(tmp_path):
    from pdr.errors import ClipsWarning

    p = write_profile(tmp_path / "ana.json", heigth_m=1.80, notes="windy day")
    with pytest.warns(ClipsWarning, match=r"'heigth_m' \(did you mean 'height_m'\?\)") as got:
        prof = load_profile(p)
    assert not any("notes" in str(w.message) for w in got)  # a note is not a misspelling
    assert prof.height_m == 1.7
    p = write_profile(tmp_path / "bob.json", rows=[{"distance_m": 100, "steps": 140, "lap_time_s": 80.0, "note": "wet"}])
    with pytest.warns(ClipsWarning, match=r"row 1: unknown key 'note'.*not written back"):
        load_profile(p)


@sync
async def test_the_app_keeps_unused_keys_and_shows_doubts(tmp_path):
    import json

    p = write_profile(tmp_path / "ana.json", device="Pixel 7", heigth_m=1.8)
    app = ProfilerApp(p)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.pause()
        assert "did you mean 'height_m'" in text(app, "#message")
        await type_into(pilot, "#lap_time", "60")
        await type_into(pilot, "#steps", "120")
        await pilot.press("ctrl+n", "ctrl+s")
    obj = json.loads(p.read_text(encoding="utf-8"))
    assert len(obj["rows"]) == 2 and obj["device"] == "Pixel 7" and obj["heigth_m"] == 1.8


def test_a_number_too_long_to_read_is_an_error_not_a_traceback(tmp_path, run_clips):
    from pdr.errors import FloorplanError, ProfileError

    p = tmp_path / "big.json"
    p.write_text('{"format": "clips-stride-profile", "version": 1, "n": ' + "9" * 5000 + ', "rows": []}', encoding="utf-8")
    with pytest.raises(ProfileError, match="invalid stride profile"):
        load_profile(p)
    from clips_fusion.floorplan_files import load_floorplan

    g = tmp_path / "geojson_map.json"
    g.write_text('{"type": "FeatureCollection", "n": ' + "9" * 5000 + "}", encoding="utf-8")
    with pytest.raises(FloorplanError, match="not valid JSON"):
        load_floorplan(g, cell_m=2.0)


def test_case_and_non_finite_values_in_unused_keys(tmp_path):
    import json

    from pdr.errors import ClipsWarning
    from pdr.stride import save_profile

    p = write_profile(tmp_path / "ana.json")
    obj = json.loads(p.read_text(encoding="utf-8"))
    obj.update(NAME="Bob", gain=float("nan"), notes={"peak": float("inf")})
    p.write_text(json.dumps(obj), encoding="utf-8")  # Python writes NaN / Infinity, which JSON has not
    with pytest.warns(ClipsWarning, match=r"'NAME' \(did you mean 'name'\?\)"):
        prof = load_profile(p)
    save_profile(prof, p)
    back = json.loads(p.read_text(encoding="utf-8"), parse_constant=lambda c: pytest.fail(f"{c} written"))
    assert back["gain"] is None and back["notes"] == {"peak": None} and back["NAME"] == "Bob"
