"""Diagnostic: does the dead reckoning lag the walker in time?  (synthetic walks, exact truth)

    python benchmarks/diag_step_timing.py

The ILC heading error per waypoint segment is largest on short segments (README).  One possible
cause on our side would be a time lag: a track that reaches each point late puts part of the
previous leg into a short segment after a corner.  This script measures it where the truth is
exact: :func:`pdr.synth.synthesize_walk` walks a route with four 90° corners in every phone
placement, and for each run it prints

* the median offset of each detected step from the nearest true heel strike (s), against the
  baseline of the same run: a 3 Hz low-pass + ``scipy.signal.find_peaks`` peak picker;
* the along-path lag: the median time by which the track reaches each distance later than the
  walker (s), with the true strides (so stride errors do not masquerade as lag) and with ours.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
from scipy.signal import butter, filtfilt, find_peaks

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pdr.pipeline import run_pdr  # noqa: E402
from pdr.recording import ACCELEROMETER  # noqa: E402
from pdr.synth import synthesize_walk  # noqa: E402

ROUTE = np.array([[0, 0], [0, 30], [20, 30], [20, 10], [40, 10]], float)


def nearest_offset_s(detected: np.ndarray, truth: np.ndarray) -> float:
    if detected.size == 0:
        return float("nan")
    i = np.clip(np.searchsorted(truth, detected), 1, len(truth) - 1)
    d = np.where(np.abs(detected - truth[i - 1]) < np.abs(detected - truth[i]), detected - truth[i - 1], detected - truth[i])
    return float(np.median(d))


def baseline_steps(rec) -> np.ndarray:
    acc = rec.sensors[ACCELEROMETER]
    t, a = acc.t_s, np.linalg.norm(acc.values, axis=1)
    fs = 1.0 / np.median(np.diff(t))
    b, c = butter(2, 3.0 / (fs / 2))
    pk, _ = find_peaks(filtfilt(b, c, a - a.mean()), distance=max(1, int(0.3 * fs)), height=0.5)
    return t[pk]


def along_path_lag_s(w, step_t: np.ndarray, stride_m: np.ndarray) -> float:
    tt = w.truth_t_s
    s_true = np.r_[0.0, np.cumsum(np.hypot(*np.diff(w.truth_xy_m, axis=0).T))]
    s_est = np.maximum.accumulate(np.interp(tt, np.r_[tt[0], step_t], np.r_[0.0, np.cumsum(stride_m)]))
    k = (s_true > 5) & (s_true < s_true[-1] - 5)
    return float(np.median(np.interp(s_true[k], s_est, tt) - tt[k]))


def main() -> int:
    warnings.simplefilter("ignore")
    print(f"{'placement':<10} {'seed':>4} {'steps':>9} | {'step offset s':>13} {'baseline':>9} | {'lag s, true strides':>19} {'lag s, ours':>11}")
    for placement in ("hand", "pocket", "bag", "armband", "swinging"):
        for seed in (0, 1):
            w = synthesize_walk(ROUTE, 1.3, placement=placement, seed=seed, pause_s=3)
            r = run_pdr(w.recording)
            st = np.asarray(r.steps.t_s)
            true_stride = np.interp(st, w.step_times_s, w.stride_m)
            print(f"{placement:<10} {seed:>4} {len(st):>4}/{len(w.step_times_s):<4} | {nearest_offset_s(st, w.step_times_s):>+13.3f} "
                  f"{nearest_offset_s(baseline_steps(w.recording), w.step_times_s):>+9.3f} | "
                  f"{along_path_lag_s(w, st, true_stride):>+19.3f} {along_path_lag_s(w, st, r.stride_m):>+11.3f}")
    print("\nlag > 0: the track reaches a point later than the walker.  'ours' includes the static stride's "
          "distance error (no profile given), which shows up as a growing lag.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
