"""One exception hierarchy for everything a user can get wrong.

Every user-facing problem is a :class:`ClipsError`.  The command line prints it as one line,
``error: <file>[:<line>]: <what is wrong, what to do>``, and exits with status 2.  Subclasses
also inherit the matching built-in (``ValueError``, ``FileNotFoundError``) so library users can
catch either.

Recoverable problems are :class:`ClipsWarning` warnings (``warnings.warn``); the edge prints them as
``warning: <file>[:<line>]: <message>`` and the work goes on.
"""

from __future__ import annotations

import os


class ClipsError(Exception):
    """Root of all user-facing errors.

    Parameters
    ----------
    message : str
        What is wrong and what to do about it.
    path : str or os.PathLike, optional
        The file the problem is in.
    line : int, optional
        1-based line number in ``path``.
    """

    def __init__(self, message: str, path: str | os.PathLike | None = None, line: int | None = None):
        self.message = message
        self.path = None if path is None else os.fspath(path)
        self.line = line
        super().__init__(self.__str__())

    def __str__(self) -> str:  # "file:line: message"
        where = ""
        if self.path is not None:
            where = self.path if self.line is None else f"{self.path}:{self.line}"
            where += ": "
        return f"{where}{self.message}"


class InputNotFoundError(ClipsError, FileNotFoundError):
    """A path the user named does not exist."""


class FormatError(ClipsError, ValueError):
    """A file is not in the expected format (unknown format, truncated line, missing column...)."""


class DataError(ClipsError, ValueError):
    """A file parses but its content cannot be used (NaN, absurd magnitudes, too short, too slow)."""


class ProfileError(ClipsError, ValueError):
    """A stride profile is invalid."""


class FloorplanError(ClipsError, ValueError):
    """A floor plan cannot be read or is unusable."""


class OutputError(ClipsError, OSError):
    """An output path cannot take the result (a device, pipe or socket where a file is to be written)."""


class ScenarioError(ClipsError, ValueError):
    """A scenario folder is inconsistent.  ``problems`` lists every problem found at once."""

    def __init__(self, message: str, path=None, line=None, problems: tuple[str, ...] = ()):
        self.problems = tuple(problems)
        super().__init__(message, path, line)


class ClipsWarning(UserWarning):
    """A recoverable problem: the work goes on.  Optionally carries ``path`` and ``line``."""

    def __init__(self, message: str, path: str | os.PathLike | None = None, line: int | None = None):
        self.message = message
        self.path = None if path is None else os.fspath(path)
        self.line = line
        super().__init__(str(ClipsError(message, path, line)))


def warn(message: str, path=None, line=None, stacklevel: int = 2) -> None:
    """Emit a :class:`ClipsWarning` (shorthand used by loaders and algorithms)."""
    import warnings

    warnings.warn(ClipsWarning(message, path, line), stacklevel=stacklevel + 1)
