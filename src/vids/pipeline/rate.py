"""The detector's own rate: traces sampled faster run on every ``m``-th sample.

The robust profile's per-sample settings (the Page test's drift, the blocked-command test's drift and
cap, the stuck-reading counts, the innovation gate's statistics) were measured at 10-20 Hz.  At 50 Hz
the filter corrects its acceleration two and a half times as often, so a blocked pedal's innovation
stays under the Page drift and the detector loses pulses, while other sums gain false alarms
(docs/results.md, "Round 10").  Rather than restate every setting per second, a model trained on traces
faster than :data:`NATIVE_MAX_HZ` runs the whole detector, in training and in detection alike, on every
``m``-th sample, with

.. math::

    m = \\lceil \\Delta_0 / \\Delta \\rceil, \\qquad \\Delta_0 = 50\\ \\mathrm{ms}

(the paper's step), so the detector itself never runs above 20 Hz: 50 Hz runs at 16.7 Hz (m = 3),
100 Hz at 20 Hz (m = 5).  What an in-vehicle logger at 20 Hz would record is the latest value on the
bus at each tick, which is what keeping every ``m``-th row is: exact values stay exact (a zeroed or
frozen reading is still exactly zero or frozen), and missing readings stay missing.

The verdict table keeps every input row: a row between two detector samples carries the verdict of the
last detector sample before it (its own ``t`` and ``attack``), so verdicts stay causal and an attack
that starts between ticks is seen at most ``m - 1`` input samples later (under 50 ms).
:class:`Decimated` does the same for the streaming monitor, so that streaming equals batch.

Examples
--------
>>> decimation(0.02), decimation(0.01), decimation(0.05), decimation(1 / 24)
(3, 5, 1, 1)
>>> import pandas as pd
>>> trace = pd.DataFrame({"t": [0.0, 0.02, 0.04, 0.06, 0.08], "speed": [1.0, 2, 3, 4, 5]})
>>> decimate(trace, 3)["speed"].tolist()
[1.0, 4.0]
>>> table = pd.DataFrame({"t": [0.0, 0.06], "alarm": [False, True]})
>>> expand(table, trace, 3)[["t", "alarm"]].values.tolist()
[[0.0, False], [0.02, False], [0.04, False], [0.06, True], [0.08, True]]
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

#: the detector's design step (the paper's 50 ms)
DESIGN_INTERVAL_S = 0.05
#: traces sampled up to this rate run at their own rate (measured: 10 and 20 Hz hold the targets)
NATIVE_MAX_HZ = 25.0


def decimation(dt: float, native_max_hz: float | None = NATIVE_MAX_HZ) -> int:
    """The factor ``m`` for traces sampled every ``dt`` s: 1 up to ``native_max_hz`` (None: always 1),
    else :math:`\\lceil 0.05 / dt \\rceil`."""
    if native_max_hz is None or not np.isfinite(dt) or dt <= 0 or 1.0 / dt <= native_max_hz * 1.01:
        return 1
    return max(1, math.ceil(DESIGN_INTERVAL_S / dt - 1e-9))


def detector_rows(n: int, m: int) -> np.ndarray:
    """The input rows the detector runs on: 0, m, 2m, ..."""
    return np.arange(0, n, max(1, int(m)))


def decimate(trace: pd.DataFrame, m: int) -> pd.DataFrame:
    """Every ``m``-th row of ``trace`` from the first (the trace itself when ``m`` is 1)."""
    if m <= 1:
        return trace
    return trace.iloc[detector_rows(len(trace), m)].reset_index(drop=True)


def expand(table: pd.DataFrame, trace: pd.DataFrame, m: int) -> pd.DataFrame:
    """The verdict ``table`` of ``decimate(trace, m)`` spread over every row of ``trace``: each row gets
    the verdict of the last detector row at or before it, with its own ``t`` (and ``attack``)."""
    if m <= 1:
        return table
    n = len(trace)
    out = table.iloc[np.arange(n) // m].reset_index(drop=True)
    out["t"] = trace["t"].to_numpy(dtype=np.float64)
    if "attack" in out.columns and "attack" in trace.columns:
        out["attack"] = trace["attack"].to_numpy().astype(out["attack"].dtype)
    return out


class Decimated:
    """A streaming monitor that steps ``inner`` on every ``m``-th sample and repeats its last verdict
    (with the sample's own ``t``) on the samples between, as :func:`expand` does in batch."""

    def __init__(self, inner, m: int):
        from vids.pipeline.monitor import sample_time

        self.inner = inner
        self.m = int(m)
        self._time = sample_time  # the inner monitor's check of ``t``, for the samples it does not see
        self._count = 0
        self._last = None

    def __getattr__(self, name):  # threshold, state, weights, ... of the monitor that runs
        return getattr(self.inner, name)

    def reset(self) -> None:
        """Forget everything seen; the next sample is a detector sample."""
        self.inner.reset()
        self._count = 0
        self._last = None

    def step(self, sample):
        """One input sample: the inner monitor's verdict on a detector sample, else the last one's."""
        k = self._count
        if k % self.m == 0:
            self._last = self.inner.step(sample)
        else:
            self._last = self._last._replace(t=self._time(sample))
        self._count = k + 1
        return self._last
