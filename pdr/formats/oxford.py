"""Oxford step-counter DataSet (Salvi et al., EMBC 2018): recording folders and validation CSVs.

Recording folder (``optimisation/data/<Phone>_<User>_<Surface>_<Position>_<n>/``)
    ``accelerometer.csv``, no header: ``ts_ns, accuracy, ax, ay, az`` (m/s² with gravity, ns
    since boot).  ``stepcounter.csv`` (optional): ``ts_ns, foot1, foot2`` foot-switch states; one
    true step is each 0 -> 1 change of either foot (a foot already down in the first row is not
    a step).  When ``../../stats.csv`` lists the folder, its step total is ``truth.step_count``
    (else the number of foot-switch steps).  A folder with only ``accelerometer.csv`` loads
    without truth; a damaged ``stepcounter.csv`` or ``metadata.txt`` is skipped with a warning, a
    damaged ``accelerometer.csv`` is an error.
Validation CSV (``validation/*.csv``), no header
    ``ts_ns, ax, ay, az, algo_steps_cum, groundtruth_steps_cum, hw_stepcounter_cum``: a true
    step at each increment of column 6.  Column 7, the phone's hardware step counter, is kept for
    benchmarks as ``meta["hw_step_times_s"]`` (read it with :func:`hardware_step_times`);
    column 5, the authors' app, as ``meta["algo_step_count"]``.

The clock is the phone's ``ts_ns / 1e9`` (seconds since boot).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ClipsError, FormatError, warn
from ..recording import ACCELEROMETER, GroundTruth, Recording
from . import _common as C

NAME = "oxford"
_ACC_NAMES = ["ts_ns", "accuracy", "ax", "ay", "az"]
_VAL_NAMES = ["ts_ns", "ax", "ay", "az", "algo_steps_cum", "groundtruth_steps_cum", "hw_stepcounter_cum"]
_STEP_NAMES = ["ts_ns", "foot1", "foot2"]


def _numeric_fields(line: str) -> int | None:
    f = [x.strip() for x in line.strip().rstrip(",").split(",")]
    try:
        [float(x) for x in f]
    except ValueError:
        return None
    if len(f) and f[0].isdigit() and int(f[0]) > 10**9:
        return len(f)
    return None


def sniff(head: str) -> bool:
    first = next((ln for ln in head.split("\n") if ln.strip()), "")
    return _numeric_fields(first) in (5, 7)


def sniff_bundle(b: C.Bundle) -> bool:
    m = b.find("accelerometer.csv")
    if m is None:
        return False
    first = next((ln for ln in b.head(m, 512).split("\n") if ln.strip()), "")
    if _numeric_fields(first) == 5:
        return True
    # a damaged accelerometer.csv beside the DataSet's foot-switch log is still an Oxford folder (the
    # loader then names the damage, not "cannot tell which logger app wrote this folder")
    sc = b.find("stepcounter.csv")
    first = next((ln for ln in b.head(sc, 512).split("\n") if ln.strip()), "") if sc is not None else ""
    return _numeric_fields(first) == 3


def _table(text, label, names):
    t = C.parse_table(text, label, None, names=names, sep=",", decimal=".")
    return t


def _accelerometer(text, label):
    table = _table(text, label, _ACC_NAMES)
    t = table.numeric("ts_ns") / 1e9
    return C.sensor_from_table(table, ACCELEROMETER, t, ["ax", "ay", "az"])


def foot_switch_steps(t_s: np.ndarray, foot1: np.ndarray, foot2: np.ndarray) -> np.ndarray:
    """Times of the 0 -> 1 changes of either foot switch (one true step each), sorted."""
    out = []
    for f in (foot1, foot2):
        f = np.asarray(f) > 0.5
        up = np.flatnonzero(~f[:-1] & f[1:]) + 1
        out.append(np.asarray(t_s)[up])
    return np.sort(np.concatenate(out)) if out else np.zeros(0)


def foot_switch_steps_reference(t_s, foot1, foot2) -> np.ndarray:
    """Plain loop version of :func:`foot_switch_steps` (kept for the agreement test)."""
    out = []
    for f in (foot1, foot2):
        for i in range(1, len(f)):
            if not f[i - 1] > 0.5 and f[i] > 0.5:
                out.append(float(t_s[i]))
    return np.array(sorted(out))


def _stepcounter(text, label) -> np.ndarray:
    table = _table(text, label, _STEP_NAMES)
    t = table.numeric("ts_ns") / 1e9
    f1, f2 = table.numeric("foot1"), table.numeric("foot2")
    good = C.select_good_rows(t, np.column_stack([f1, f2]), table.line_no, label, "stepcounter", table.lines, ",", 3)
    t, f1, f2 = t[good], f1[good], f2[good]
    order = np.argsort(t, kind="stable")
    return foot_switch_steps(t[order], f1[order], f2[order])


def _stats_total(folder: Path) -> int | None:
    for stats in (folder.parent.parent / "stats.csv", folder.parent / "stats.csv"):
        if stats.is_file():
            for ln in stats.read_text(errors="replace").splitlines():
                f = [x.strip() for x in ln.split(",")]
                if f and f[0] == folder.name and len(f) >= 7:
                    try:
                        return int(float(f[6]))
                    except ValueError:
                        return None
    return None


#: Fastest a step counter can count (steps per second); see :func:`_increments`.
MAX_STEP_RATE_HZ = 5.0


def _increments(t_s: np.ndarray, cum: np.ndarray, line_no: np.ndarray | None = None, label=None,
                what: str = "step counter") -> np.ndarray:
    """Times where a cumulative counter increments, repeated by the size of the increment.

    A counter may report steps in batches (the phone's hardware counter jumps by 6 or 12 after its
    first seconds), but not faster than :data:`MAX_STEP_RATE_HZ` since it last changed (plus one): a
    larger jump is a damaged value (a digit too many, 1e308), skipped with a warning naming its line,
    as is the drop back that follows it.
    """
    d = np.diff(cum)
    changed = np.flatnonzero(d != 0) + 1
    since = np.diff(np.concatenate([t_s[:1], t_s[changed]])) if len(changed) else np.zeros(0)
    inc = d[changed - 1]
    with np.errstate(invalid="ignore", over="ignore"):
        impossible = (inc > 0) & ~(inc <= 1.0 + MAX_STEP_RATE_HZ * since)
    if impossible.any():
        k = int(np.flatnonzero(impossible)[0])
        line = int(line_no[changed[k]]) if line_no is not None else None
        warn(f"skipped {int(impossible.sum())} impossible jump(s) of the {what} count (first: +{inc[k]:.6g} steps in "
             f"{since[k]:.3g} s, faster than {MAX_STEP_RATE_HZ:g} steps/s); the value is damaged there, those steps are "
             "not counted", label, line)
    ok = (inc > 0) & ~impossible
    return np.repeat(t_s[changed[ok]], inc[ok].astype(np.int64))


def _validation(path: Path) -> Recording:
    label = str(path)
    table = _table(C.read_text(path), label, _VAL_NAMES)
    t = table.numeric("ts_ns") / 1e9
    acc = C.sensor_from_table(table, ACCELEROMETER, t, ["ax", "ay", "az"])
    cum = np.column_stack([table.numeric(c) for c in _VAL_NAMES[4:]])
    good = C.select_good_rows(t, cum, table.line_no, label, "step counter", table.lines, ",", 7)
    tt, cum, rows = t[good], cum[good], table.line_no[good]
    order = np.argsort(tt, kind="stable")
    tt, cum, rows = tt[order], cum[order], rows[order]
    truth_t = _increments(tt, cum[:, 1], rows, label, "ground-truth step")
    hw_t = _increments(tt, cum[:, 2], rows, label, "hardware step counter")
    meta = {
        "kind": "validation",
        "algo_step_count": str(int(cum[-1, 0] - cum[0, 0])) if len(cum) else "0",
        "hw_step_count": str(len(hw_t)),
        "hw_step_times_s": ",".join(f"{x:.6f}" for x in hw_t),
    }
    truth = GroundTruth(step_times_s=truth_t, step_count=int(len(truth_t)))
    sensors = {ACCELEROMETER: acc} if acc is not None else {}
    return Recording(sensors, format=NAME, source=label, truth=truth, meta=meta)


def hardware_step_times(recording: Recording) -> np.ndarray | None:
    """Step times of the phone's hardware step counter (validation CSVs), or ``None`` when absent
    (user1 files have an all-zero counter: ``None`` too)."""
    s = recording.meta.get("hw_step_times_s")
    if not s:
        return None
    return np.array([float(x) for x in s.split(",")])


def load(path, **_opts) -> Recording:
    p = C.check_exists(path)
    if p.is_file():
        head = C.head_text(p, 4096)
        first = next((ln for ln in head.split("\n") if ln.strip()), "")
        n = _numeric_fields(first)
        if n == 7:
            return _validation(p)
        if n != 5:
            raise FormatError(
                "not an Oxford step-counter file: expected headerless 'ts_ns, accuracy, ax, ay, az' "
                "(accelerometer.csv) or the 7-column validation CSV",
                p,
                1,
            )
        folder, acc_path = p.parent, p
    else:
        folder = p
        entries = [q for q in p.iterdir() if not q.name.startswith(".")]
        if not (p / "accelerometer.csv").is_file() and len(entries) == 1 and entries[0].is_dir():
            folder = entries[0]  # a folder holding one recording folder
        acc_path = folder / "accelerometer.csv"
        if not acc_path.is_file():
            raise FormatError("an Oxford recording folder needs accelerometer.csv; it is missing", p)
    acc = _accelerometer(C.read_text(acc_path), acc_path)  # required: a damaged one is an error
    truth = GroundTruth()
    sc = folder / "stepcounter.csv"
    meta = {"kind": "recording"}
    steps = None
    if sc.is_file() and sc.stat().st_size > 0:
        try:  # truth only: a damaged foot-switch log costs it, not the recording
            steps = _stepcounter(C.read_text(sc), sc)
        except ClipsError as e:
            C.skip_damaged(e, "stepcounter.csv", "foot-switch step times", sc)
    total = _stats_total(folder)
    if steps is not None:
        truth = GroundTruth(step_times_s=steps, step_count=total if total is not None else int(len(steps)))
        meta["foot_switch_steps"] = str(len(steps))
    elif total is not None:
        truth = GroundTruth(step_count=total)
    md = folder / "metadata.txt"
    if md.is_file() and md.stat().st_size > 0:
        try:
            meta["sensor"] = C.read_text(md).strip().split("\n")[0][:200]
        except ClipsError as e:
            C.skip_damaged(e, "metadata.txt", "sensor name", md)
    sensors = {ACCELEROMETER: acc} if acc is not None else {}
    return Recording(sensors, format=NAME, source=str(p), truth=truth, meta=meta)
