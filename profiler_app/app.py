"""The stride-profile app (Section IV-C.1, Fig. 5): create a profile lap by lap, see it, try it.

Profile creation mode: the user enters name, height, sex and the test distance ``D`` (default
100 m), picks a speed (1-7 mph or a custom one), walks the lap against the target lap time
``D / v`` with the stopwatch, and gives the lap's step count (typed, or counted by pdr from a
recording of the lap, in a background worker).  pdr's :class:`~pdr.stride.StrideRow` turns
``(D, n, T)`` into stride ``D / n``, speed ``D / T`` and cadence ``n / T``.

What the user sees: the live table of laps, the stride-against-speed plot with the curve pdr's
usage mode interpolates, and a usage preview (a walk's distance by the profile beside the
distance by the static stride: the paper's Tables I-II for this user).

Files: the same JSON profile pdr reads, written atomically by :func:`pdr.stride.save_profile`;
a file that exists is only ever replaced whole by a valid profile, and one that cannot be read
is never overwritten.
"""

from __future__ import annotations

import functools
import os
import warnings
from pathlib import Path

from rich.text import Text
from textual import on, work
from textual.markup import escape
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.css.query import NoMatches
from textual.widgets import (
    Button,
    Footer,
    Header,
    Input,
    Label,
    ProgressBar,
    RadioButton,
    RadioSet,
    Select,
    Static,
    TabbedContent,
    TabPane,
)
from textual.worker import get_current_worker
from textual_plot import HiResMode, PlotWidget

from pdr.atomic import output_file_target
from pdr.errors import ClipsError, InputNotFoundError, ProfileError
from pdr.stride import MPH_MPS, StrideProfile, StrideRow, load_profile, profile_from_json, save_profile

from . import usage
from .fields import FieldError, parse_height_m, parse_number, parse_speed_mps, parse_steps
from .screens import ConfirmQuit, HelpScreen
from .stopwatch import Stopwatch
from .table import ProfileTable

SPEEDS_MPH = (1, 2, 3, 4, 5, 6, 7)
DEFAULT_DISTANCE_M = 100.0
DISTANCE_RANGE_M = (1.0, 10_000.0)
LAP_TIME_RANGE_S = (0.5, 36_000.0)


def _while_open(handler):
    """Ignore events that arrive while the app is closing (its widgets are already gone)."""

    @functools.wraps(handler)
    def wrapper(self, *args, **kwargs):
        try:
            return handler(self, *args, **kwargs)
        except NoMatches:
            if self.is_running and not self._closing and self.main.query("#name"):
                raise  # a real bug, not the app closing
            return None

    return wrapper


def _fmt_height(height_m: float | None) -> str:
    return "" if height_m is None else f"{height_m:.3f}".rstrip("0").rstrip(".")


class ProfilerApp(App):
    """Create, edit and try a stride profile stored at ``path``."""

    CSS_PATH = "profiler.tcss"
    TITLE = "clips profile"
    ENABLE_COMMAND_PALETTE = False
    HORIZONTAL_BREAKPOINTS = [(0, "-narrow"), (80, "-wide")]  # profiler.tcss: rows wrap below 80 columns
    VERTICAL_BREAKPOINTS = [(0, "-short"), (24, "-tall")]  # no title bar below 24 lines

    BINDINGS = [
        Binding("f1", "help", "Help", priority=True),
        Binding("ctrl+t", "toggle_stopwatch", "Start/stop", priority=True),
        Binding("ctrl+n", "add_row", "Add lap", priority=True),
        Binding("ctrl+s", "save", "Save", priority=True),
        Binding("ctrl+q", "quit", "Quit", priority=True),
        Binding("f2", "show_tab('lap')", "Lap", priority=True),
        Binding("f3", "show_tab('curve')", "Curve", priority=True),
        Binding("f4", "show_tab('preview')", "Preview", priority=True),
        Binding("escape", "cancel_edit", "Cancel edit", show=False),
    ]

    def __init__(self, path: str | os.PathLike, **kwargs):
        super().__init__(**kwargs)
        self.path = Path(path)
        self.profile = StrideProfile()
        self.saved: StrideProfile | None = None  # what is on disk (None: no file yet)
        self.load_error: str | None = None  # the file exists but could not be read
        self.editing: int | None = None  # row being edited / redone
        self.lap_count: usage.LapCount | None = None
        self.preview: usage.UsagePreview | None = None
        self._initial = StrideProfile()

    # ---------------------------------------------------------------- layout
    def compose(self) -> ComposeResult:
        yield Header()
        with TabbedContent(initial="lap"):
            with TabPane("Lap·F2", id="lap"):
                # rows of fields; below 80 columns a row's groups wrap onto two lines (profiler.tcss)
                with Horizontal(id="meta", classes="row wraps"):
                    with Horizontal(classes="group"):
                        yield Label("Name ")
                        yield Input(placeholder="walker", id="name", compact=True)
                    with Horizontal(classes="group"):
                        yield Label(" Height ")
                        yield Input(placeholder="1.70 m", id="height", compact=True, tooltip="metres, or 5.83 ft, 170 cm")
                    with Horizontal(classes="group"):
                        yield Label(" Sex ")
                        yield Select([("m", "m"), ("f", "f")], prompt="–", id="sex", compact=True)
                    with Horizontal(classes="group"):
                        yield Label(" Distance ")
                        yield Input(f"{DEFAULT_DISTANCE_M:g}", id="distance", compact=True)
                        yield Label(" m")
                with Horizontal(id="pace", classes="row wraps"):
                    with Horizontal(classes="group"):
                        yield Label("Speed mph ", classes="wide-only")
                        yield Label("mph ", classes="narrow-only")
                        with RadioSet(id="speed", compact=True):
                            for mph in SPEEDS_MPH:
                                yield RadioButton(str(mph), id=f"mph-{mph}", value=(mph == 3), compact=True)
                            yield RadioButton("custom", id="mph-custom", compact=True)
                    with Horizontal(classes="group"):
                        yield Input(placeholder="3.5 mph", id="custom_speed", compact=True, disabled=True)
                yield Static("", id="target")
                with Horizontal(id="watch", classes="row"):
                    yield Label("Lap ")
                    yield Stopwatch(id="stopwatch")
                    yield Button("Start ^t", id="startstop", compact=True, variant="success")
                    yield Button("Reset", id="reset", compact=True)
                    yield Static("", classes="spacer")
                    yield Button("Add lap ^n", id="add", compact=True, variant="primary")
                with Horizontal(id="lap_fields", classes="row wraps"):
                    with Horizontal(classes="group"):
                        yield Label("Lap time ")
                        yield Input(placeholder="s", id="lap_time", compact=True)
                        yield Label(" s  Steps ")
                        yield Input(placeholder="count", id="steps", compact=True)
                    with Horizontal(classes="group"):
                        yield Label("  or count in ", classes="wide-only")
                        yield Label("or count in ", classes="narrow-only")
                        yield Input(placeholder="lap recording path", id="lap_recording", compact=True)
                        yield Button("Count", id="count", compact=True)
                with Horizontal(classes="row"):
                    yield ProgressBar(total=usage.STAGES, id="count_progress", show_eta=False)
                    yield Static("", id="count_status")
                yield Static("", id="pending")
                yield Static("", id="message")
                with Horizontal(id="table-row"):
                    yield ProfileTable(id="table")
                    with Vertical(id="row-buttons"):
                        yield Button("Edit  e", id="edit", compact=True)
                        yield Button("Redo  r", id="redo", compact=True)
                        yield Button("Delete d", id="delete", compact=True, variant="error")
            with TabPane("Curve·F3", id="curve"):
                yield PlotWidget(id="plot")
                yield Static("", id="curve_note")
            with TabPane("Preview·F4", id="preview"):
                with Horizontal(classes="row"):
                    yield Label("Walk recording ")
                    yield Input(placeholder="path of a recorded walk", id="walk", compact=True)
                    yield Button("Preview", id="run_preview", compact=True, variant="primary")
                with Horizontal(classes="row"):
                    yield Label("True distance ")
                    yield Input(placeholder="optional", id="true_distance", compact=True)
                    yield Label(" m (for the error %)")
                yield ProgressBar(total=usage.STAGES, id="preview_progress", show_eta=False)
                yield Static("", id="preview_status")
                yield Static("", id="preview_result")
        yield Footer()

    @property
    def main(self):
        """The form's screen (queries go there even while the quit question is on top)."""
        return self.screen_stack[0] if self.screen_stack else self.screen

    def on_mount(self) -> None:
        self.sub_title = str(self.path)
        doubts: list[str] = []
        if self.path.exists():
            try:
                with warnings.catch_warnings(record=True) as caught:  # shown in the app, not on its terminal
                    warnings.simplefilter("always")
                    self.profile = load_profile(self.path)
                doubts = [getattr(w.message, "message", str(w.message)) for w in caught]
                self.saved = self.profile
            except ClipsError as e:
                self.load_error = str(e)
            except OSError as e:
                self.load_error = f"{self.path}: {e.strerror or e}"
            except ValueError as e:  # not a ClipsError from a JSON reader: still never a crash on opening
                self.load_error = f"{self.path}: {e}"
        self._initial = self.profile
        self.main.query_one("#name", Input).value = self.profile.name if self.saved else ""
        self.main.query_one("#height", Input).value = _fmt_height(self.profile.height_m)
        if self.profile.sex:
            self.main.query_one("#sex", Select).value = self.profile.sex
        self._refresh_all()
        if self.load_error:
            self.say(f"{self.load_error}. The file is left untouched and will not be overwritten.", error=True)
        elif self.saved:
            # not styled as an error: the form's first field check would clear it
            self.say(f"opened {self.path}: {len(self.profile.rows)} laps" + "".join(f"; warning: {d}" for d in doubts))
        else:
            self.say(f"new profile; ^s creates {self.path}")
        self.main.query_one("#name", Input).focus()

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        # while the quit question or the help page is open, the form's keys do nothing behind it;
        # but F1 opens the help over the question too (Esc, q or F1 there return to the question,
        # which still holds the unsaved table), and on the help page F1 is the page's own close key
        if action == "help" and isinstance(self.screen, ConfirmQuit):
            return True
        if isinstance(self.screen, (ConfirmQuit, HelpScreen)) and action in self._FORM_ACTIONS:
            return False
        return True

    _FORM_ACTIONS = frozenset({"toggle_stopwatch", "add_row", "save", "quit", "show_tab", "cancel_edit", "help"})

    def action_help(self) -> None:
        self.push_screen(HelpScreen())

    # ---------------------------------------------------------------- reading the form
    def _value(self, widget_id: str) -> str:
        return self.main.query_one(f"#{widget_id}", Input).value

    def _mark(self, widget_id: str, bad: bool) -> None:
        self.main.query_one(f"#{widget_id}", Input).set_class(bad, "-invalid")

    def read_meta(self) -> tuple[dict | None, list[FieldError]]:
        """Name, height and sex from the form."""
        errors = []
        name = self._value("name").strip() or "user"
        try:
            height_text = self._value("height")
            if self.saved is not None and height_text == _fmt_height(self.saved.height_m):
                height_m = self.saved.height_m  # shown rounded, kept exact
            else:
                height_m = parse_height_m(height_text)
            self._mark("height", False)
        except FieldError as e:
            errors.append(e)
            self._mark("height", True)
            height_m = None
        sex = self.main.query_one("#sex", Select).value
        sex = None if sex is Select.NULL else sex
        return (None if errors else {"name": name, "height_m": height_m, "sex": sex}), errors

    def read_distance_m(self) -> float:
        return parse_number(self._value("distance"), "distance", "m", *DISTANCE_RANGE_M)

    def read_speed_mps(self) -> float:
        pressed = self.main.query_one("#speed", RadioSet).pressed_button
        if pressed is None or pressed.id == "mph-custom":
            return parse_speed_mps(self._value("custom_speed"))
        return int(str(pressed.id).removeprefix("mph-")) * MPH_MPS

    def read_row(self) -> tuple[StrideRow | None, str | None, bool]:
        """The lap in the form as a StrideRow, else (None, what to fix, whether it is an error)."""
        fields: dict[str, float] = {}
        empty: list[FieldError] = []  # not given yet: a hint, not an error
        bad: list[FieldError] = []
        for field, widget_id, parse in (
            ("distance", "distance", self.read_distance_m),
            ("lap time", "lap_time", lambda: parse_number(self._value("lap_time"), "lap time", "s", *LAP_TIME_RANGE_S)),
            ("steps", "steps", lambda: parse_steps(self._value("steps"))),
        ):
            is_empty = not self._value(widget_id).strip()
            try:
                fields[field] = parse()
            except FieldError as e:
                (empty if is_empty else bad).append(e)
            self._mark(widget_id, field not in fields and not is_empty)
        if bad:
            return None, f"{bad[0].field}: {bad[0].message}", True
        if empty:
            field = empty[0].field
            how = "stopwatch ^t, or type it" if field == "lap time" else "type it, or Count it in a recording"
            return None, f"then give the {field} ({how})", False
        try:
            row = StrideRow(fields["distance"], fields["steps"], fields["lap time"])
        except ClipsError as e:
            self._mark("steps", True)
            self._mark("lap_time", True)
            return None, f"{e.message}; check the step count and lap time", True
        return row, None, False

    def current_profile(self) -> tuple[StrideProfile | None, list[FieldError]]:
        meta, errors = self.read_meta()
        if meta is None:
            return None, errors
        try:
            return StrideProfile(rows=self.profile.rows, extra=self.profile.extra, **meta), []
        except ClipsError as e:
            return None, [FieldError("profile", e.message)]

    @property
    def dirty(self) -> bool:
        profile, _ = self.current_profile()
        reference = self.saved if self.saved is not None else self._initial
        if profile is None:
            return True
        if self.saved is None and not profile.rows and profile == StrideProfile(name="user"):
            return False
        return profile != reference

    # ---------------------------------------------------------------- showing
    def say(self, text: str, error: bool = False) -> None:
        msg = self.main.query_one("#message", Static)
        msg.update(Text(text))
        msg.set_class(error, "-error")

    def _refresh_all(self) -> None:
        self._refresh_target()
        self._refresh_pending()
        self.main.query_one(ProfileTable).show(self.profile)
        self._refresh_plot()
        self._refresh_title()

    def _refresh_title(self) -> None:
        self.sub_title = f"{self.path}" + (" • unsaved" if self.dirty else "")

    def _refresh_target(self) -> None:
        target = self.main.query_one("#target", Static)
        watch = self.main.query_one(Stopwatch)
        try:
            distance_m = self.read_distance_m()
            self._mark("distance", False)
        except FieldError as e:
            self._mark("distance", True)
            target.update(f"[b]distance:[/b] {escape(e.message)}")
            target.add_class("-error")
            watch.target_s = None
            return
        try:
            speed_mps = self.read_speed_mps()
            self._mark("custom_speed", False)
        except FieldError as e:
            custom_typed = bool(self._value("custom_speed").strip())
            self._mark("custom_speed", custom_typed)
            target.update(f"[b]speed:[/b] {escape(e.message)}")
            target.set_class(custom_typed, "-error")
            watch.target_s = None
            return
        lap_s = usage.target_lap_time_s(distance_m, speed_mps)
        target.remove_class("-error")
        target.update(
            f"Target lap [b]{lap_s:.1f} s[/b] for {distance_m:g} m at {speed_mps / MPH_MPS:.2f} mph "
            f"({speed_mps:.2f} m/s)"
        )
        watch.target_s = lap_s

    def _refresh_pending(self) -> None:
        pending = self.main.query_one("#pending", Static)
        row, problem, is_error = self.read_row()
        pending.set_class(is_error, "-error")
        if row is None:
            pending.update(Text(problem or ""))
        else:
            pending.update(
                f"→ stride [b]{row.stride_m:.3f} m[/b]  speed {row.speed_mps:.2f} m/s "
                f"({row.speed_mps / MPH_MPS:.2f} mph)  {row.cadence_hz:.2f} steps/s"
            )
        button = self.main.query_one("#add", Button)
        button.label = "Add lap ^n" if self.editing is None else f"Set row {self.editing + 1} ^n"

    def _refresh_plot(self) -> None:
        plot = self.main.query_one(PlotWidget)
        plot.clear()
        speed, stride = usage.profile_curve(self.profile)
        static = (self.current_profile()[0] or self.profile).static_stride_m  # the form's height and sex
        plot.plot(
            [speed.min(), speed.max()], [static, static], line_style="yellow", hires_mode=HiResMode.BRAILLE, label="static"
        )
        if self.profile.rows:
            plot.plot(speed, stride, line_style="cyan", hires_mode=HiResMode.BRAILLE, label="profile")
            plot.scatter(
                [r.speed_mps for r in self.profile.rows],
                [r.stride_m for r in self.profile.rows],
                marker="●",
                marker_style="bold magenta",
                label="laps",
            )
        plot.set_xlabel("speed (m/s)")
        plot.set_ylabel("stride (m)")
        plot.set_ylimits(0.0, None)
        note = self.main.query_one("#curve_note", Static)
        n = len(self.profile.rows)
        note.update(
            f"[bold magenta]●[/] laps ({n})  [cyan]━[/] the stride pdr uses (interpolated on cadence)  "
            f"[yellow]━[/] static {static:.3f} m"
            if n
            else f"no laps yet: pdr would use the static stride {static:.3f} m ([yellow]━[/]); add laps on the Lap tab"
        )

    # ---------------------------------------------------------------- events
    @on(Input.Changed)
    @_while_open
    def _input_changed(self, event: Input.Changed) -> None:
        if event.input.id in ("distance", "custom_speed"):
            self._refresh_target()
        if event.input.id in ("distance", "lap_time", "steps"):
            self._refresh_pending()
        if event.input.id in ("name", "height"):
            _, errors = self.read_meta()
            if errors:
                self.say(f"{errors[0].field}: {errors[0].message}", error=True)
            else:
                if self.main.query_one("#message", Static).has_class("-error") and not self.load_error:
                    self.say("")
                self._refresh_plot()
        self._refresh_title()

    @on(Select.Changed, "#sex")
    @_while_open
    def _sex_changed(self) -> None:
        self._refresh_plot()
        self._refresh_title()

    @on(Input.Submitted)
    def _input_submitted(self, event: Input.Submitted) -> None:
        if event.input.id in ("lap_time", "steps"):
            self.action_add_row()
        elif event.input.id == "lap_recording":
            self.action_count_steps()
        elif event.input.id in ("walk", "true_distance"):
            self.action_preview()
        else:
            self.screen.focus_next()

    @on(RadioSet.Changed, "#speed")
    @_while_open
    def _speed_changed(self, event: RadioSet.Changed) -> None:
        custom = self.main.query_one("#custom_speed", Input)
        custom.disabled = event.pressed.id != "mph-custom"
        if not custom.disabled:
            custom.focus()
        self._refresh_target()

    @on(Button.Pressed)
    def _button(self, event: Button.Pressed) -> None:
        actions = {
            "startstop": self.action_toggle_stopwatch,
            "reset": self.action_reset_stopwatch,
            "count": self.action_count_steps,
            "add": self.action_add_row,
            "run_preview": self.action_preview,
            "edit": lambda: self._row_action("edit"),
            "redo": lambda: self._row_action("redo"),
            "delete": lambda: self._row_action("delete"),
        }
        if event.button.id in actions:
            actions[event.button.id]()

    @on(Stopwatch.Stopped)
    @_while_open
    def _lap_stopped(self, event: Stopwatch.Stopped) -> None:
        self.main.query_one("#lap_time", Input).value = f"{event.elapsed_s:.1f}"
        self.main.query_one("#steps", Input).focus()
        self.say(f"lap time {event.elapsed_s:.1f} s; now give the step count (type it, or count it in a recording)")

    @on(ProfileTable.RowAction)
    def _table_action(self, event: ProfileTable.RowAction) -> None:
        self._row_action(event.action, event.index)

    # ---------------------------------------------------------------- actions
    FIRST_FOCUS = {"lap": "#name", "curve": "#plot", "preview": "#walk"}

    def action_show_tab(self, tab: str) -> None:
        tabs = self.main.query_one(TabbedContent)
        if tabs.active != tab:
            tabs.active = tab
            # focus inside the new pane, else the hidden pane's focused widget switches back
            self.main.query_one(self.FIRST_FOCUS[tab]).focus()

    def action_toggle_stopwatch(self) -> None:
        watch = self.main.query_one(Stopwatch)
        if not watch.running:
            watch.reset()
        watch.toggle()
        self.main.query_one("#startstop", Button).label = "Stop ^t" if watch.running else "Start ^t"
        if watch.running:
            self.say("walking… ^t stops the stopwatch at the end of the lap")

    def action_reset_stopwatch(self) -> None:
        self.main.query_one(Stopwatch).reset()

    def _form_snapshot(self) -> dict:
        """The lap form's inputs and speed buttons as the user left them (before an edit or redo
        filled them with a row's values)."""
        snap = {}
        for w in self.main.query(Input):
            if w.id:
                snap[("input", w.id)] = (w.value, w.disabled)
        for w in self.main.query(RadioButton):
            if w.id:
                snap[("radio", w.id)] = w.value
        return snap

    def _restore_form(self, snap: dict | None, keep_cleared: tuple[str, ...] = ()) -> None:
        """Put the form back as :meth:`_form_snapshot` found it (``keep_cleared``: inputs left empty)."""
        if not snap:
            return
        for (kind, wid), v in snap.items():
            try:
                if kind == "radio" and v:
                    self.main.query_one(f"#{wid}", RadioButton).value = True
                elif kind == "input" and wid not in keep_cleared:
                    w = self.main.query_one(f"#{wid}", Input)
                    w.value, w.disabled = v
            except Exception:  # noqa: BLE001 - a widget gone from the form: nothing to restore
                continue

    def action_cancel_edit(self) -> None:
        if self.editing is not None:
            self.editing = None
            self._restore_form(getattr(self, "_before_edit", None))  # the user's own values, not the row's
            self._before_edit = None
            self._refresh_target()
            self._refresh_pending()
            self.say("edit cancelled")

    def action_add_row(self) -> None:
        self.action_show_tab("lap")
        row, problem, _ = self.read_row()
        if row is None:
            self.say(f"cannot add the lap: {problem}", error=True)
            return
        if self.editing is None:
            self.profile = self.profile.with_row(row)
            index = len(self.profile.rows) - 1
            verb = "added"
        else:
            index = self.editing
            self.profile = self.profile.replace_row(index, row)
            verb = "replaced"
        if self.editing is not None:  # the distance and speed the user had before the edit come back
            self._restore_form(getattr(self, "_before_edit", None), keep_cleared=("lap_time", "steps", "lap_recording"))
            self._before_edit = None
        self.editing = None
        for widget_id in ("lap_time", "steps", "lap_recording"):
            self.main.query_one(f"#{widget_id}", Input).value = ""
        self.main.query_one(Stopwatch).reset()
        self.main.query_one(ProfileTable).show(self.profile, cursor=index)
        self._refresh_pending()
        self._refresh_plot()
        self._refresh_title()
        self.say(
            f"row {index + 1} {verb}: stride {row.stride_m:.3f} m at {row.speed_mps:.2f} m/s; "
            "pick the next speed, ^s saves"
        )

    def _row_action(self, action: str, index: int | None = None) -> None:
        table = self.main.query_one(ProfileTable)
        if not self.profile.rows:
            self.say("no laps yet: add one first", error=True)
            return
        index = table.cursor_row if index is None else index
        row = self.profile.rows[index]
        if action == "delete":
            self.profile = self.profile.without_row(index)
            if self.editing is not None:
                self.editing = None
            table.show(self.profile, cursor=index)
            self._refresh_pending()
            self._refresh_plot()
            self._refresh_title()
            self.say(f"row {index + 1} deleted ({row.steps} steps in {row.lap_time_s:.1f} s); ^s to keep the change")
            return
        if self.editing is None:  # a second edit keeps the values from before the first
            self._before_edit = self._form_snapshot()
        self.editing = index
        self.main.query_one("#distance", Input).value = f"{row.distance_m:g}"
        if action == "edit":
            self.main.query_one("#lap_time", Input).value = f"{row.lap_time_s:g}"
            self.main.query_one("#steps", Input).value = str(row.steps)
            self.main.query_one("#steps", Input).focus()
            self.say(f"editing row {index + 1}: change the values, ^n stores them, Esc cancels")
        else:  # redo: walk the lap again at the same speed
            self.main.query_one("#mph-custom", RadioButton).value = True
            self.main.query_one("#custom_speed", Input).disabled = False
            self.main.query_one("#custom_speed", Input).value = f"{row.speed_mps:.3f} m/s"
            self.main.query_one("#lap_time", Input).value = ""
            self.main.query_one("#steps", Input).value = ""
            self.main.query_one("#startstop", Button).focus()
            self.say(f"redo row {index + 1}: walk it again (^t starts), then give the steps; Esc cancels")
        self._refresh_target()
        self._refresh_pending()

    def action_save(self) -> bool:
        """Write the profile atomically; on any problem the file on disk is unchanged."""
        if self.load_error:
            self.say(
                f"not saved: {self.path} exists but could not be read, so it is kept as it is; "
                "fix it or run `clips profile` on another file",
                error=True,
            )
            return False
        profile, errors = self.current_profile()
        if profile is None:
            self.say(f"not saved: {errors[0].field}: {errors[0].message}", error=True)
            return False
        try:
            with warnings.catch_warnings():  # (its doubts were shown on opening; not on the terminal under the app)
                warnings.simplefilter("ignore")
                profile_from_json(profile.to_json(), self.path)  # what pdr will read back
            save_profile(profile, self.path)
        except ClipsError as e:
            self.say(f"not saved: {e}; the file on disk is unchanged", error=True)
            return False
        except OSError as e:
            self.say(f"not saved: {self.path}: {e.strerror or e}; the file on disk is unchanged", error=True)
            return False
        self.profile = self.saved = profile
        self._refresh_title()
        self.say(f"saved {len(profile.rows)} laps to {self.path}")
        return True

    async def action_quit(self) -> None:
        if not self.dirty:
            self.exit()
            return
        n = len(self.profile.rows)

        def chosen(choice: str | None) -> None:
            if choice == "discard" or (choice == "save" and self.action_save()):
                self.exit()

        self.push_screen(ConfirmQuit(f"{self.path} has unsaved changes ({n} laps in the table)."), chosen)

    # ---------------------------------------------------------------- background work
    def _progress(self, bar_id: str, status_id: str):
        bar = self.main.query_one(f"#{bar_id}", ProgressBar)
        status = self.main.query_one(f"#{status_id}", Static)

        def update(text: str, done: int) -> None:
            bar.update(progress=done)
            status.update(Text(text))

        def from_thread(text: str, done: int) -> None:
            self.call_from_thread(update, text, done)

        return update, from_thread

    def action_count_steps(self) -> None:
        path = self._value("lap_recording").strip()
        if not path:
            self._mark("lap_recording", True)
            self.say("type the path of the lap's recording first (e.g. lap3.csv), then Count", error=True)
            return
        self._mark("lap_recording", False)
        update, _ = self._progress("count_progress", "count_status")
        update("starting…", 0)
        self.main.query_one("#count", Button).disabled = True
        self.count_worker(path)

    @work(thread=True, exclusive=True, group="count")
    def count_worker(self, path: str) -> None:
        _, progress = self._progress("count_progress", "count_status")
        try:
            result = usage.count_lap_steps(path, progress)
        except Exception as e:  # shown inline; nothing a recording holds may crash the app
            text = usage.error_text(e)
            self.call_from_thread(self._count_failed, text)
            return
        if not get_current_worker().is_cancelled:
            self.call_from_thread(self._count_done, result)

    def _count_done(self, result: usage.LapCount) -> None:
        self.main.query_one("#count", Button).disabled = False
        self.lap_count = result
        self.main.query_one("#steps", Input).value = str(result.steps)
        extra = f" in {result.duration_s:.1f} s of recording" if result.duration_s else ""
        self.main.query_one("#count_status", Static).update(Text(f"{result.steps} steps{extra}"))
        if result.warnings:
            self.say(f"{result.steps} steps; warning: {result.warnings[0]}", error=True)
        else:
            self.say(f"pdr counted {result.steps} steps in {Path(result.source).name}; check them, then ^n adds the lap")

    def _count_failed(self, text: str) -> None:
        self.main.query_one("#count", Button).disabled = False
        self.main.query_one("#count_progress", ProgressBar).update(progress=0)
        self.main.query_one("#count_status", Static).update("failed")
        self._mark("lap_recording", True)
        self.say(f"cannot count steps: {text}", error=True)

    def action_preview(self) -> None:
        self.action_show_tab("preview")
        path = self._value("walk").strip()
        status = self.main.query_one("#preview_status", Static)
        if not path:
            self._mark("walk", True)
            status.update("[b]type the path of a recorded walk first[/b]")
            return
        self._mark("walk", False)
        profile, errors = self.current_profile()
        if profile is None:
            status.update(Text(f"fix {errors[0].field} on the Lap tab first: {errors[0].message}"))
            return
        update, _ = self._progress("preview_progress", "preview_status")
        update("starting…", 0)
        self.main.query_one("#run_preview", Button).disabled = True
        self.preview_worker(path, profile)

    @work(thread=True, exclusive=True, group="preview")
    def preview_worker(self, path: str, profile: StrideProfile) -> None:
        _, progress = self._progress("preview_progress", "preview_status")
        try:
            result = usage.preview_usage(path, profile, progress)
        except Exception as e:  # shown inline
            text = usage.error_text(e)
            self.call_from_thread(self._preview_failed, text)
            return
        if not get_current_worker().is_cancelled:
            self.call_from_thread(self._preview_done, result)

    def _preview_failed(self, text: str) -> None:
        self.main.query_one("#run_preview", Button).disabled = False
        self.main.query_one("#preview_progress", ProgressBar).update(progress=0)
        self._mark("walk", True)
        status = self.main.query_one("#preview_status", Static)
        status.update(Text(f"cannot preview: {text}"))
        status.add_class("-error")

    def _preview_done(self, result: usage.UsagePreview) -> None:
        self.main.query_one("#run_preview", Button).disabled = False
        self.main.query_one("#preview_status", Static).remove_class("-error")
        self.preview = result
        self._show_preview()

    @on(Input.Changed, "#true_distance")
    @_while_open
    def _true_distance_changed(self) -> None:
        if self.preview is not None:
            self._show_preview()

    def _show_preview(self) -> None:
        result = self.preview
        truth_text = self._value("true_distance").strip()
        truth_m = None
        note = ""
        if truth_text:
            try:
                truth_m = parse_number(truth_text, "true distance", "m", *DISTANCE_RANGE_M)
                self._mark("true_distance", False)
            except FieldError as e:
                self._mark("true_distance", True)
                note = f"\ntrue distance: {e.message}"
        self.main.query_one("#preview_result", Static).update(preview_table(result, truth_m))
        self.main.query_one("#preview_status", Static).update(
            Text(
                f"{Path(result.source).name}: {result.steps} steps (via {result.via}){note}"
                + "".join(f"\nwarning: {w}" for w in result.warnings[:2])
            )
        )


def preview_table(result: usage.UsagePreview, truth_m: float | None = None):
    """The Tables I-II comparison as a Rich table: profile stride vs static stride (and error %)."""
    from rich.table import Table

    table = Table(box=None, pad_edge=False, header_style="bold")
    for col in ("stride", "steps", "stride m", "distance m") + (("error",) if truth_m else ()):
        table.add_column(col, justify="left" if col == "stride" else "right")

    def err(d_m: float) -> tuple[str, ...]:
        return (f"{100 * abs(d_m - truth_m) / truth_m:.1f} %",) if truth_m else ()

    mean = result.stride_mean_m
    table.add_row(
        "profile",
        str(result.steps),
        "–" if mean is None else f"{mean:.3f} (mean)",
        f"{result.distance_profile_m:.1f}",
        *err(result.distance_profile_m),
    )
    table.add_row(
        "static",
        str(result.steps),
        f"{result.stride_static_m:.3f}",
        f"{result.distance_static_m:.1f}",
        *err(result.distance_static_m),
    )
    return table


def check_profile_path(path: str | os.PathLike) -> Path:
    """Refuse, before the app starts, a path that is not a readable profile or a new file.

    Raises :class:`pdr.errors.ClipsError` (e.g. ``ProfileError`` with the line of bad JSON).
    """
    p = Path(path)
    if p.is_dir():
        raise InputNotFoundError("is a folder; give the profile's file name, e.g. ana.json", p)
    if p.suffix.lower() != ".json":
        raise ProfileError("a stride profile is a .json file; give a name ending in .json", p)
    output_file_target(p)  # a device, pipe or socket is refused (reading a pipe would hang), a path below a file too
    if p.exists():
        load_profile(p)
    elif not p.parent.exists() and str(p.parent) not in ("", "."):
        raise InputNotFoundError(f"folder {p.parent} does not exist; create it or pick another place", p)
    return p


def run(path: str | os.PathLike) -> int:
    """Run the app on ``path``; returns 0."""
    ProfilerApp(path).run()
    return 0
