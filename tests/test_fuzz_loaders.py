"""Mutation fuzzing of every loader, on valid files written by pdr.formats.writers.

Property: :func:`pdr.formats.load_recording` either returns a Recording whose arrays are finite
and strictly increasing in time, or raises a :class:`pdr.errors.ClipsError` — never any other
exception; and ``clips info FILE`` exits with status 0 or 2 and prints no traceback.

Mutations (one to four per example): truncate at a random byte, delete / duplicate / swap lines,
inject garbage bytes, replace a field by NaN / inf / a huge number / nothing / text, change the
delimiter, add a BOM (UTF-8 or UTF-16), CRLF line ends, binary junk before or after, an empty
file, the header alone, rows reversed, the file appended to itself, a line with thousands of
extra fields.
"""

from __future__ import annotations

import contextlib
import functools
import io
import os
import re
import shutil
import tempfile
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from clips_fusion.cli import main as clips_main
from pdr.errors import ClipsError
from pdr.formats import load_recording
from pdr.formats import writers as W
from pdr.recording import Recording
from pdr.synth import synthesize_walk

# a fixed small profile for CI; CLIPS_FUZZ_EXAMPLES=2000 CLIPS_FUZZ_SEED=n for a deep, random run
_N = int(os.environ.get("CLIPS_FUZZ_EXAMPLES", "40"))
_DEEP = "CLIPS_FUZZ_EXAMPLES" in os.environ
FUZZ = settings(max_examples=_N, deadline=None, derandomize=not _DEEP, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
FUZZ_FEW = settings(FUZZ, max_examples=max(1, _N * 5 // 8))

TOKENS = [b"NaN", b"nan", b"inf", b"-Infinity", b"1e308", b"-9e99", b"1e400", b"", b"abc", b"1,5", b"0x1F",
          b"  ", b'"', b"1e-320", b"--1", b"9" * 40, b"\x00", b"\xff\xfe"]

_op = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0, 1)),
    st.tuples(st.just("delete_line"), st.floats(0, 1)),
    st.tuples(st.just("dup_line"), st.floats(0, 1)),
    st.tuples(st.just("swap_lines"), st.floats(0, 1), st.floats(0, 1)),
    st.tuples(st.just("garbage"), st.floats(0, 1), st.binary(min_size=1, max_size=16)),
    st.tuples(st.just("field"), st.floats(0, 1), st.floats(0, 1), st.sampled_from(TOKENS)),
    st.tuples(st.just("fields"), st.floats(0, 1), st.sampled_from(TOKENS)),
    st.tuples(st.just("delimiter"), st.sampled_from([(b",", b";"), (b"\t", b","), (b";", b"\t"), (b",", b" "),
                                                      (b".", b","), (b"\n", b"\r")])),
    st.tuples(st.just("bom"), st.sampled_from(["utf8", "utf16"])),
    st.tuples(st.just("crlf")),
    st.tuples(st.just("junk"), st.binary(min_size=1, max_size=300), st.booleans()),
    st.tuples(st.just("empty")),
    st.tuples(st.just("header_only")),
    st.tuples(st.just("reverse")),
    st.tuples(st.just("append_copy")),
    st.tuples(st.just("long_line"), st.floats(0, 1), st.integers(1, 5000)),
)
MUTATIONS = st.lists(_op, min_size=1, max_size=4)


def _idx(frac: float, n: int) -> int:
    return min(n - 1, int(frac * n)) if n else 0


def mutate(data: bytes, ops) -> bytes:
    """Apply the mutations ``ops`` to a file's bytes."""
    for op in ops:
        kind = op[0]
        lines = data.split(b"\n")
        if kind == "truncate":
            data = data[: _idx(op[1], len(data) + 1)]
        elif kind == "delete_line" and lines:
            del lines[_idx(op[1], len(lines))]
            data = b"\n".join(lines)
        elif kind == "dup_line" and lines:
            i = _idx(op[1], len(lines))
            lines.insert(i, lines[i])
            data = b"\n".join(lines)
        elif kind == "swap_lines" and lines:
            i, j = _idx(op[1], len(lines)), _idx(op[2], len(lines))
            lines[i], lines[j] = lines[j], lines[i]
            data = b"\n".join(lines)
        elif kind == "garbage":
            i = _idx(op[1], len(data) + 1)
            data = data[:i] + op[2] + data[i:]
        elif kind in ("field", "fields") and lines:
            rows = [_idx(op[1], len(lines))] if kind == "field" else range(len(lines))
            for i in rows:
                parts = re.split(rb"([,;\t])", lines[i])
                values = list(range(0, len(parts), 2))
                if kind == "field":
                    k = values[_idx(op[2], len(values))]
                else:  # the same field of every line
                    k = values[_idx(op[1], len(values))]
                parts[k] = op[-1]
                lines[i] = b"".join(parts)
            data = b"\n".join(lines)
        elif kind == "delimiter":
            data = data.replace(op[1][0], op[1][1])
        elif kind == "bom":
            text = data.decode("utf-8", errors="replace")
            data = (b"\xef\xbb\xbf" + data) if op[1] == "utf8" else text.encode("utf-16")
        elif kind == "crlf":
            data = data.replace(b"\n", b"\r\n")
        elif kind == "junk":
            data = (data + op[1]) if op[2] else (op[1] + data)
        elif kind == "empty":
            data = b""
        elif kind == "header_only":
            data = b"\n".join(lines[:2]) + b"\n"
        elif kind == "reverse":  # rows in reverse time order (the header stays first)
            data = b"\n".join(lines[:1] + lines[1:][::-1])
        elif kind == "append_copy":  # a second recording appended: the clock jumps back
            data = data + data
        elif kind == "long_line" and lines:
            i = _idx(op[1], len(lines))
            lines[i] = lines[i] + b",1.5" * op[2]
            data = b"\n".join(lines)
    return data


# ----------------------------------------------------------------------------- valid seeds


@functools.lru_cache(maxsize=None)
def _walk():
    return synthesize_walk([(0.0, 0.0), (4.0, 0.0), (4.0, 2.0)], 1.3, fs_hz=25.0, seed=7, t0_s=1.7e9)


@functools.lru_cache(maxsize=None)
def seed_bundle(fmt: str) -> dict[str, bytes]:
    """{relative name: bytes} of a small valid export of ``fmt`` (one entry for single files)."""
    rec = _walk().recording
    with tempfile.TemporaryDirectory() as d:
        if fmt in ("sensor_logger", "phyphox", "oxford"):
            out = Path(d) / "rec"
            W.write_recording(rec, out, fmt)
            return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
        name = {"ilc": "p.txt", "getsensordata": "g.txt"}.get(fmt, "f.csv")
        p = W.write_recording(rec, Path(d) / name, fmt)
        return {name: p.read_bytes()}


def check_result(rec: Recording) -> None:
    assert isinstance(rec, Recording)
    assert any(len(s) for s in rec.sensors.values())
    for name, s in rec.sensors.items():
        assert np.all(np.isfinite(s.t_s)), name
        assert np.all(np.diff(s.t_s) > 0), name
        assert np.all(np.isfinite(s.values)), name
    tr = rec.truth
    for a in (tr.waypoints_t_s, tr.waypoints_xy_m, tr.step_times_s):
        if a is not None:
            assert np.all(np.isfinite(a))


def load_or_clips_error(path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            rec = load_recording(path)
        except ClipsError:
            pass
        else:
            check_result(rec)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), warnings.catch_warnings(record=True):
        code = clips_main(["info", str(path)])
    assert code in (0, 2), (code, err.getvalue())
    assert "Traceback" not in err.getvalue()
    if code == 2:
        assert err.getvalue().startswith("error: "), err.getvalue()


@pytest.fixture(scope="module")
def workdir():
    d = Path(tempfile.mkdtemp(prefix="clips-fuzz-"))
    yield d
    shutil.rmtree(d, ignore_errors=True)


def _fresh(workdir: Path) -> Path:
    d = workdir / "case"
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir()
    return d


# ----------------------------------------------------------------------------- single-file formats


@pytest.mark.parametrize("fmt", ["ilc", "physics_toolbox", "androsensor", "getsensordata", "csv"])
@FUZZ
@given(ops=MUTATIONS)
def test_fuzz_single_file(workdir, fmt, ops):
    ((name, data),) = seed_bundle(fmt).items()
    p = _fresh(workdir) / name
    p.write_bytes(mutate(data, ops))
    load_or_clips_error(p)


# ----------------------------------------------------------------------------- bundle formats


@pytest.mark.parametrize("fmt", ["sensor_logger", "phyphox", "oxford"])
@FUZZ
@given(ops=MUTATIONS, which=st.floats(0, 1), as_zip=st.booleans())
def test_fuzz_bundle_member(workdir, fmt, ops, which, as_zip):
    files = dict(seed_bundle(fmt))
    names = sorted(files)
    target = names[_idx(which, len(names))]
    files[target] = mutate(files[target], ops)
    d = _fresh(workdir)
    if as_zip and fmt != "oxford":
        p = d / "export.zip"
        with zipfile.ZipFile(p, "w") as z:
            for n, b in files.items():
                z.writestr(n, b)
    else:
        p = d / "Phone_User_Hard_InHand_1"
        for n, b in files.items():
            (p / n).parent.mkdir(parents=True, exist_ok=True)
            (p / n).write_bytes(b)
    load_or_clips_error(p)


@pytest.mark.parametrize("fmt", ["sensor_logger", "phyphox"])
@FUZZ_FEW
@given(ops=st.lists(st.one_of(
    st.tuples(st.just("truncate"), st.floats(0, 1)),
    st.tuples(st.just("garbage"), st.floats(0, 1), st.binary(min_size=1, max_size=16)),
    st.tuples(st.just("junk"), st.binary(min_size=1, max_size=64), st.booleans()),
), min_size=1, max_size=2))
def test_fuzz_zip_bytes(workdir, fmt, ops):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for n, b in seed_bundle(fmt).items():
            z.writestr(n, b)
    p = _fresh(workdir) / "export.zip"
    p.write_bytes(mutate(buf.getvalue(), ops))
    load_or_clips_error(p)


@pytest.mark.parametrize("fmt", ["sensor_logger", "phyphox", "oxford"])
def test_bundle_with_a_missing_member(workdir, fmt):
    for drop in sorted(seed_bundle(fmt)):
        d = _fresh(workdir) / "rec"
        for n, b in seed_bundle(fmt).items():
            if n != drop:
                (d / n).parent.mkdir(parents=True, exist_ok=True)
                (d / n).write_bytes(b)
        load_or_clips_error(d)


def test_mutations_do_what_they_say():
    data = b"a,b\n1,2\n3,4\n"
    assert mutate(data, [("crlf",)]) == b"a,b\r\n1,2\r\n3,4\r\n"
    assert mutate(data, [("field", 0.3, 0.99, b"NaN")]) == b"a,b\n1,NaN\n3,4\n"
    assert mutate(data, [("fields", 0.0, b"")]) == b",b\n,2\n,4\n"
    assert mutate(data, [("swap_lines", 0.0, 0.3)]) == b"1,2\na,b\n3,4\n"
    assert mutate(data, [("header_only",)]) == b"a,b\n1,2\n"
    assert mutate(data, [("truncate", 0.0)]) == b""
    assert mutate(data, [("reverse",)]) == b"a,b\n\n3,4\n1,2"
    assert mutate(data, [("long_line", 0.3, 2)]) == b"a,b\n1,2,1.5,1.5\n3,4\n"


def test_regression_multibyte_sep_line_is_a_format_error(workdir):
    # found by this fuzzer (a UTF-16 BOM, then a field edit): 'sep=é' made pandas raise ValueError
    from pdr.errors import FormatError

    p = _fresh(workdir) / "a.csv"
    p.write_bytes("sep=é\nACCELEROMETER X (m/s²)éACCELEROMETER Y (m/s²)éACCELEROMETER Z (m/s²)é"
                  "Time since start in ms \n1é2é9é16\n".encode("utf-8"))
    with pytest.raises(FormatError, match="check the delimiter"):
        load_recording(p)
    load_or_clips_error(p)
