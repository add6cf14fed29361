"""Atomic file output: nothing the user had is lost half-way.

Every file is written to a temporary sibling and renamed into place (``os.replace`` is atomic on
POSIX and Windows for the same file system).  A whole output folder is built in a temporary
sibling folder and moved into place at the end with :func:`atomic_output_dir`.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import stat
import tempfile
from pathlib import Path
from typing import Iterator

from .errors import OutputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def output_file_target(path: str | os.PathLike) -> Path:
    """The file an atomic write of ``path`` replaces: ``path`` itself, or the file a symbolic link
    there points to (the link is kept).  Raises :class:`pdr.errors.OutputError` when something
    other than a regular file is there (``/dev/null``, a pipe, a socket: a rename would replace
    the device itself) and IsADirectoryError for a folder."""
    path = Path(path)
    target = path.resolve() if path.is_symlink() else path
    try:
        mode = target.stat().st_mode
    except FileNotFoundError:
        return target
    if stat.S_ISDIR(mode):
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
    if not stat.S_ISREG(mode):
        raise OutputError("is not a regular file (a device, pipe or socket); give the path of a file to write "
                          "(nothing was written)", path)
    return target


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and an atomic rename
    (:func:`output_file_target`: a link's file is replaced, a device is refused)."""
    path = output_file_target(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp creates 0600; a result file gets the usual mode (0666 less the umask)
        try:  # replacing a file keeps its mode (a profile kept private stays private)
            mode = stat.S_IMODE(os.stat(path).st_mode)
        except OSError:
            mode = 0o666 & ~_umask()
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode(encoding))


@contextlib.contextmanager
def atomic_output_dir(path: str | os.PathLike, stale: tuple[str, ...] = ()) -> Iterator[Path]:
    """Build an output folder in a temporary sibling; move it into place only on success.

    Files already in ``path`` that the job does not write are kept, except those matching one of
    the ``stale`` glob patterns (the names this job writes, ``candidates_*.png``...): outputs of an
    earlier run that this one does not write (figures after ``--no-figures``, another engine's
    smoothed tracks, a renamed member's pictures) would sit beside this run's as if they were its;
    they are removed, with a warning naming them.  Files the job writes replace their old versions
    only after the whole job succeeded, and only once every one of them can be moved (a folder where
    an output file goes is an error before anything moves).  On an exception nothing in ``path``
    changes and the temporary folder is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        yield tmp
        files = [src for src in sorted(tmp.rglob("*")) if not src.is_dir()]
        for src in files:  # every move must be possible before the first one
            dst = path / src.relative_to(tmp)
            if dst.is_dir() and not dst.is_symlink():
                raise OutputError("is a folder where an output file goes; remove or rename it, or choose another --out",
                                  dst)
            for parent in dst.relative_to(path).parents:
                if parent != Path(".") and (path / parent).exists() and not (path / parent).is_dir():
                    raise OutputError("is a file where an output folder goes; remove or rename it, or choose another "
                                      "--out", path / parent)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    path.mkdir(parents=True, exist_ok=True)
    mask = _umask()
    written = set()
    for src in files:
        if src.stat().st_mode & 0o077 == 0:  # written via mkstemp: give it the usual mode
            os.chmod(src, 0o666 & ~mask)
        dst = path / src.relative_to(tmp)
        dst.parent.mkdir(parents=True, exist_ok=True)
        os.replace(src, dst)
        written.add(dst.name)
    shutil.rmtree(tmp, ignore_errors=True)
    old = sorted({q for pat in stale for q in path.glob(pat) if q.is_file() and q.name not in written})
    if old:
        from .errors import warn

        for q in old:
            with contextlib.suppress(OSError):
                q.unlink()
        warn(f"removed {len(old)} file(s) an earlier run wrote that this one does not ({', '.join(q.name for q in old)}), "
             "so the folder holds this run's outputs only", path)
