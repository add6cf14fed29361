"""Atomic file output: nothing the user had is lost half-way.

Every file is written to a temporary sibling and renamed into place (``os.replace`` is atomic on
POSIX and Windows for the same file system).  A whole output folder is built in a temporary
sibling folder and moved into place at the end with :func:`atomic_output_dir`.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and an atomic rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp creates 0600; a result file gets the usual mode (0666 less the umask)
        os.chmod(tmp, 0o666 & ~_umask())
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
def atomic_output_dir(path: str | os.PathLike) -> Iterator[Path]:
    """Build an output folder in a temporary sibling; move it into place only on success.

    Files already in ``path`` that the job does not write are kept; files the job writes replace
    their old versions only after the whole job succeeded.  On an exception nothing in ``path``
    changes and the temporary folder is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    path.mkdir(parents=True, exist_ok=True)
    mask = _umask()
    for src in sorted(tmp.rglob("*")):
        if src.is_dir():
            continue
        if src.stat().st_mode & 0o077 == 0:  # written via mkstemp: give it the usual mode
            os.chmod(src, 0o666 & ~mask)
        dst = path / src.relative_to(tmp)
        dst.parent.mkdir(parents=True, exist_ok=True)
        os.replace(src, dst)
    shutil.rmtree(tmp, ignore_errors=True)
