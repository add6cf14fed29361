"""Modal screens: the quit confirmation and the help page."""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Button, Static


class ConfirmQuit(ModalScreen[str]):
    """Ask what to do with unsaved changes.  Dismisses with "save", "discard" or "cancel"."""

    BINDINGS = [
        Binding("s", "choose('save')", "Save & quit"),
        Binding("d", "choose('discard')", "Discard & quit"),
        Binding("escape,c", "choose('cancel')", "Keep editing"),
    ]

    def __init__(self, detail: str):
        super().__init__()
        self.detail = detail

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog"):
            yield Static("Unsaved changes", id="dialog-title")
            yield Static(Text(self.detail), id="dialog-detail")  # plain text: a path may hold "[/b]"
            with Horizontal(id="dialog-buttons"):
                yield Button("Save & quit (s)", id="save", variant="primary", compact=True)
                yield Button("Discard (d)", id="discard", variant="error", compact=True)
                yield Button("Cancel (esc)", id="cancel", compact=True)
            yield Static("F1 help: what the keys do (Esc returns here)", id="dialog-keys")

    def on_mount(self) -> None:
        self.query_one("#cancel", Button).focus()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        self.dismiss(event.button.id)

    def action_choose(self, choice: str) -> None:
        self.dismiss(choice)


HELP_PARAGRAPHS = (
    "Making a stride profile (the paper's step-profiling app, Section IV-C.1)",
    "",
    "1. Name, height (1.70 m, 5.83 ft or 170 cm) and sex give the static stride that stands in "
    "where the profile has no laps.",
    "2. Distance: the length of a lap you measured (100 m by default).",
    "3. Pick a speed: the target lap time (distance / speed) is shown. Start the stopwatch (^t) on "
    "the start line, walk at that pace, stop it (^t) on the finish line. Or type the lap time.",
    "4. Steps: type the count, or give a recording of the lap (any format clips pdr reads) and "
    "press Count.",
    "5. Add the lap (^n). Walk three or more speeds, slow to fast: the profile interpolates the "
    "stride between them. In the table: e edit, r redo, d delete.",
    "6. F3 shows stride against speed with the curve pdr uses; F4 tries the profile on a recorded "
    "walk beside the static stride.",
    "7. ^s saves. The file is only ever replaced whole, by a valid profile; a file that cannot be "
    "read is never overwritten. ^q quits (and asks when there are unsaved changes).",
    "8. The quit question: s saves and quits, d discards and quits, Esc or c keeps editing; F1 "
    "there opens this page, and closing it returns to the question.",
    "",
    "Then: clips pdr WALK --profile THIS.json, or fit one from walks with ground truth: "
    "clips calibrate WALKS... --out THIS.json",
    "",
    "Keys: F1 this help, F2 / F3 / F4 tabs, ^t stopwatch, ^n add lap, ^s save, ^q quit, Esc "
    "cancel an edit. Esc, F1 or q closes this page.",
)
HELP_TEXT = "\n".join(HELP_PARAGRAPHS)


class HelpScreen(ModalScreen[None]):
    """The workflow and the keys, on top of the form (F1)."""

    BINDINGS = [Binding("escape,f1,q", "close", "Close help")]

    def compose(self) -> ComposeResult:
        with VerticalScroll(id="help"):
            yield Static(Text(HELP_TEXT), id="help-text")

    def action_close(self) -> None:
        self.dismiss(None)
