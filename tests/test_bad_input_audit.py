"""Regression tests of a malformed-input audit of every `clips` command that reads files: each input
here once gave a traceback (or a message without its file or line); now it is one `error:` line naming
the file (and line) with exit status 2, or a `warning:` and the work goes on."""

from __future__ import annotations

import re

import numpy as np
import pytest

from pdr.errors import ClipsWarning
from pdr.formats import load_recording


def _oxford_validation(path, gt_at=None, gt_value=None):
    """A 10 s Oxford validation CSV at 100 Hz, a true step every 0.5 s; the ground-truth counter of row
    ``gt_at`` replaced by ``gt_value`` (a damaged value)."""
    rows = []
    for k in range(1000):
        gt = max(0, (k - 100) // 50)
        hw = 0 if k < 900 else 12  # the hardware counter reports its first 12 steps at once, late
        cum = gt_value if k == gt_at else str(gt)
        rows.append(f"{6408038877844 + k * 10_000_000},-1.16,4.93,10.03,{gt},{cum},{hw}")
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize("value", ["1e308", "99999999999", "-5"])
def test_a_damaged_oxford_step_counter_value_is_a_warning_naming_its_line(clips, tmp_path, value):
    """Was: 1e308 in the ground-truth column -> ValueError traceback (np.repeat of a negative count);
    99999999999 -> an array of 1e11 step times (memory)."""
    f = _oxford_validation(tmp_path / "user2_hand_1.csv", gt_at=500, gt_value=value)
    with pytest.warns(ClipsWarning) as w:
        rec = load_recording(f)
    assert rec.truth.step_count in (17, 16)  # the glitch's jump is not counted (a drop to -5 costs one step)
    msgs = [str(x.message) for x in w if "impossible jump" in str(x.message)]
    assert len(msgs) == 1 and msgs[0].startswith(f"{f}:"), [str(x.message) for x in w]
    assert re.search(r"ground-truth step count \(first: \+[\d.e+]+ steps in [\d.]+ s", msgs[0]), msgs[0]
    code, out, err = clips("info", f)
    assert code == 0 and "Traceback" not in err, err
    assert re.search(rf"^warning: {re.escape(str(f))}:\d+: skipped 1 impossible jump", err, re.M), err


def test_a_batched_hardware_step_count_is_kept(tmp_path):
    """The phone's hardware counter jumps by 12 after 9 s of walking (the real user2 files do): not damage."""
    f = _oxford_validation(tmp_path / "user2_hand_1.csv")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", ClipsWarning)
        rec = load_recording(f)
    assert rec.truth.step_count == 17
    assert len(rec.meta["hw_step_times_s"].split(",")) == 12
