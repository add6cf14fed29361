"""A lap stopwatch: started and stopped with a key, shows elapsed time against the target."""

from __future__ import annotations

import time
from typing import Callable

from textual.message import Message
from textual.reactive import reactive
from textual.widgets import Static


def format_clock(seconds: float) -> str:
    """``mm:ss.s`` (``h:mm:ss.s`` past an hour)."""
    seconds = max(0.0, seconds)
    minutes, s = divmod(seconds, 60.0)
    hours, minutes = divmod(int(minutes), 60)
    if hours:
        return f"{hours}:{minutes:02d}:{s:04.1f}"
    return f"{minutes:02d}:{s:04.1f}"


class Stopwatch(Static):
    """Elapsed lap time.  ``clock`` (seconds, monotonic) can be replaced in tests."""

    class Stopped(Message):
        """The stopwatch stopped; ``elapsed_s`` is the lap time."""

        def __init__(self, elapsed_s: float):
            self.elapsed_s = elapsed_s
            super().__init__()

    running = reactive(False)
    elapsed_s = reactive(0.0)
    target_s: reactive[float | None] = reactive(None)

    def __init__(self, *, clock: Callable[[], float] = time.monotonic, **kwargs):
        super().__init__("", **kwargs)
        self.clock = clock
        self._started_at: float | None = None
        self._base_s = 0.0

    def on_mount(self) -> None:
        self._ticker = self.set_interval(0.1, self._tick, pause=True)
        self._show()

    def _tick(self) -> None:
        if self.running and self._started_at is not None:
            self.elapsed_s = self._base_s + (self.clock() - self._started_at)

    def start(self) -> None:
        if self.running:
            return
        self._started_at = self.clock()
        self.running = True
        self._ticker.resume()

    def stop(self) -> float:
        if self.running:
            self._tick()
            self._base_s = self.elapsed_s
            self._started_at = None
            self.running = False
            self._ticker.pause()
            self.post_message(self.Stopped(self.elapsed_s))
        return self.elapsed_s

    def toggle(self) -> None:
        self.stop() if self.running else self.start()

    def reset(self) -> None:
        self._started_at = self.clock() if self.running else None
        self._base_s = 0.0
        self.elapsed_s = 0.0

    def watch_elapsed_s(self) -> None:
        self._show()

    def watch_running(self) -> None:
        self.set_class(self.running, "-running")
        self._show()

    def watch_target_s(self) -> None:
        self._show()

    def _show(self) -> None:
        text = f"⏱ {format_clock(self.elapsed_s)}"
        if self.target_s is not None:
            text += f" / {format_clock(self.target_s)}"
        text += "  running" if self.running else ("  stopped" if self.elapsed_s else "")
        self.update(text)
