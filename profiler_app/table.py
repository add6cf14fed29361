"""The live profile table: one row per lap, keys to edit, redo and delete the row under the cursor."""

from __future__ import annotations

from textual.binding import Binding
from textual.message import Message
from textual.widgets import DataTable

from pdr.stride import MPH_MPS, StrideProfile

COLUMNS = ("#", "mph", "m/s", "Hz", "stride m", "lap s", "steps", "dist m")


class ProfileTable(DataTable):
    """The laps of a :class:`~pdr.stride.StrideProfile`, sorted as entered."""

    BINDINGS = [
        Binding("e", "row('edit')", "Edit row"),
        Binding("r", "row('redo')", "Redo row"),
        Binding("d,delete", "row('delete')", "Delete row"),
    ]

    class RowAction(Message):
        """The user asked to ``action`` ("edit", "redo", "delete") row ``index`` (0-based)."""

        def __init__(self, action: str, index: int):
            self.action = action
            self.index = index
            super().__init__()

    def __init__(self, **kwargs):
        super().__init__(cursor_type="row", zebra_stripes=True, **kwargs)

    def on_mount(self) -> None:
        self.add_columns(*COLUMNS)

    def show(self, profile: StrideProfile, cursor: int | None = None) -> None:
        """Redraw from ``profile``; keep the cursor on row ``cursor`` (default: where it was)."""
        keep = self.cursor_row if cursor is None else cursor
        self.clear()
        for k, r in enumerate(profile.rows):
            self.add_row(
                str(k + 1),
                f"{r.speed_mps / MPH_MPS:.2f}",
                f"{r.speed_mps:.3f}",
                f"{r.cadence_hz:.2f}",
                f"{r.stride_m:.3f}",
                f"{r.lap_time_s:.1f}",
                str(r.steps),
                f"{r.distance_m:g}",
                key=str(k),
            )
        if profile.rows:
            self.move_cursor(row=max(0, min(keep, len(profile.rows) - 1)))

    def action_row(self, action: str) -> None:
        if self.row_count:
            self.post_message(self.RowAction(action, self.cursor_row))
