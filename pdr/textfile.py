"""Text files whatever their Unicode encoding: UTF-8 (with or without a byte-order mark) and UTF-16
(little- or big-endian, with a BOM or without one).

Windows Notepad's "Unicode" is UTF-16 LE with a BOM, "Unicode big endian" UTF-16 BE with a BOM, its
"UTF-8" has a BOM; Excel's "Unicode text" is UTF-16 LE with a BOM; PowerShell and iconv can write
UTF-16 without one.  Every text input of the project (recordings, floor plans, scenario files,
profiles) is read through :func:`decode_text`, so they all accept the same encodings.

Detection (:func:`detect_encoding`)
    A BOM decides (``EF BB BF`` UTF-8, ``FF FE`` UTF-16 LE, ``FE FF`` UTF-16 BE).  Without one,
    UTF-16 is recognised by its NUL bytes: text of Latin letters, digits and punctuation has a NUL
    in every other position -- the odd ones (0-based) in LE, the even ones in BE.  In the first
    :data:`SNIFF_BYTES` bytes at least :data:`UTF16_NUL_SHARE` (90 %) of the byte pairs must have
    their NUL on that side and at most 10 % a NUL on the other; anything else is UTF-8.
Binary content
    Bytes with a NUL every other position are not always text (16-bit samples of small values):
    :func:`looks_binary` tells text from binary by the share of control characters once decoded.
"""

from __future__ import annotations

import codecs
import os
import re
from pathlib import Path

from .errors import ClipsError, FormatError

#: How many leading bytes :func:`detect_encoding` looks at for UTF-16 without a BOM.
SNIFF_BYTES = 4096
#: Least share of byte pairs with a NUL on the one side (and most on the other, 1 - this) for UTF-16.
UTF16_NUL_SHARE = 0.9
#: Largest share of control characters (other than tab, line ends, form feed) in text.
MAX_CONTROL_SHARE = 0.05

#: The advice every encoding error ends with.
SAVE_AS = "save it as UTF-8 (or UTF-16 with a byte-order mark)"

_NAMES = {"utf-8": "UTF-8", "utf-16-le": "UTF-16 LE", "utf-16-be": "UTF-16 BE"}
_BOMS = ((codecs.BOM_UTF8, "utf-8"), (codecs.BOM_UTF16_LE, "utf-16-le"), (codecs.BOM_UTF16_BE, "utf-16-be"))
_CONTROL = re.compile(r"[\x00-\x08\x0e-\x1f]")


def detect_encoding(data: bytes) -> tuple[str, int]:
    """``(codec, bom_length)`` of ``data``: codec ``"utf-8"``, ``"utf-16-le"`` or ``"utf-16-be"``, and
    the length of its byte-order mark in bytes (0 when there is none).  See the module notes."""
    for bom, codec in _BOMS:
        if data.startswith(bom):
            return codec, len(bom)
    sample = data[:SNIFF_BYTES]
    n = len(sample) // 2
    if n >= 2:
        even, odd = sample[0 : 2 * n : 2], sample[1 : 2 * n : 2]
        nul_even, nul_odd = even.count(0), odd.count(0)
        if nul_odd >= UTF16_NUL_SHARE * n and nul_even <= (1 - UTF16_NUL_SHARE) * n:
            return "utf-16-le", 0
        if nul_even >= UTF16_NUL_SHARE * n and nul_odd <= (1 - UTF16_NUL_SHARE) * n:
            return "utf-16-be", 0
    return "utf-8", 0


def encoding_name(codec: str) -> str:
    """``"utf-16-le"`` -> ``"UTF-16 LE"`` (as messages name it)."""
    return _NAMES.get(codec, codec)


def how_found(codec: str, bom: int) -> str:
    """How :func:`detect_encoding` found ``codec`` (``bom`` its BOM length), for messages:
    ``" (as its byte-order mark says)"``, ``" (as its NUL bytes say)"`` or ``""`` (plain UTF-8)."""
    if bom:
        return " (as its byte-order mark says)"
    return " (as its NUL bytes say)" if codec != "utf-8" else ""


def decode_text(
    data: bytes,
    path: str | os.PathLike | None = None,
    *,
    errors: str = "strict",
    error: type[ClipsError] = FormatError,
    what: str = "",
) -> str:
    """The text of ``data`` in the encoding :func:`detect_encoding` finds, byte-order mark removed
    (line ends are left as they are).

    Parameters
    ----------
    data : bytes
    path : path, optional
        The file, named by the error.
    errors : {"strict", "replace", "latin-1"}
        What bytes the encoding cannot decode become: ``"strict"`` raises ``error``; ``"replace"``
        makes them U+FFFD; ``"latin-1"`` reads a file that is not UTF-8 as Latin-1 (every byte is a
        character: old loggers' device names), UTF-16 then as with ``"replace"``.
    error : ClipsError subclass, default FormatError
        Raised (with ``path`` and the line of the first bad byte) when ``errors="strict"``.
    what : str
        What the file should be, appended to the message (e.g. ``"expected lines of 1, 0 and W"``).
    """
    if errors not in ("strict", "replace", "latin-1"):
        raise ValueError(f"errors = {errors!r}; choose from ('strict', 'replace', 'latin-1')")
    codec, bom = detect_encoding(data)
    body = data[bom:]
    try:
        return body.decode(codec)
    except UnicodeDecodeError as e:
        if errors == "latin-1" and codec == "utf-8":
            return body.decode("latin-1")
        if errors != "strict":
            return body.decode(codec, errors="replace")
        line = body[: e.start].decode(codec, errors="replace").count("\n") + 1
        why = "a character cut short" if e.reason == "truncated data" else e.reason
        msg = (f"not {encoding_name(codec)} text{how_found(codec, bom)}: byte {bom + e.start} cannot be decoded ({why}); "
               f"{SAVE_AS}")
        raise error(msg + (f"; {what}" if what else ""), path, line) from None


def looks_binary(text: str) -> bool:
    """Whether decoded ``text`` is binary content rather than text: a NUL character, or more than
    :data:`MAX_CONTROL_SHARE` of control characters, in its first 65,536 characters."""
    head = text[:65536]
    if "\x00" in head:
        return True
    return len(_CONTROL.findall(head)) > MAX_CONTROL_SHARE * max(len(head), 1)


def read_text_file(path: str | os.PathLike, *, errors: str = "strict", error: type[ClipsError] = FormatError,
                   what: str = "") -> str:
    """:func:`decode_text` of a file's bytes; a file that cannot be read is ``error`` naming it, not an
    ``OSError`` traceback."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise error(f"cannot read the file ({e.strerror or e}); check its permissions", p) from None
    return decode_text(data, p, errors=errors, error=error, what=what)
