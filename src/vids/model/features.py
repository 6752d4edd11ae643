"""Features and training data for the learned dynamics (paper, "Machine Learning").

The MLP sees the inputs declared in :mod:`vids.model.inputs` at sample :math:`k` and predicts the
acceleration 50 ms later (Xu et al. 2019, as the paper); the declaration holds the paper's five:

======  ===========================================  ======
index   input                                        unit
======  ===========================================  ======
0       unified pedal :math:`u = (T - B + 1)/2`      1
1       steering command                             1
2       speed                                        m/s
3       yaw rate                                     rad/s
4       acceleration                                 m/s^2
======  ===========================================  ======

target: acceleration at sample :math:`k + L`, with the lead :math:`L` the number
of samples in 50 ms (:func:`lead_steps`; 1 at 20 Hz).

Data rules
----------
*Pairs.* A pair (inputs at ``k``, target at ``k + L``) is kept only when every row
``k..k+L`` is attack-free, has all three measurements, and the time from ``k`` to
``k+L`` is ``L`` nominal intervals (within a quarter interval): a pair never
straddles a gap.

*Outliers* (:func:`outlier_rows`): a row is an outlier when a measurement is
physically implausible (``|accel| > 15`` m/s^2, ``|yaw_rate| > 3`` rad/s) or is a
spike: its distance to the centred 9-sample running median exceeds 8 times the
signal's white-noise scale (robust, from second differences:
:math:`1.4826\\,\\mathrm{MAD}(\\Delta^2 x)/\\sqrt 6`, floored at 1e-3).  Running
medians follow genuine steps and ramps (hard braking), so only isolated spikes
are removed. A pair that touches an outlier row is dropped.

*Split* (:func:`chronological_split`): per contiguous attack-free segment, the
first 80 % of its pairs (in time) train and the last 20 % validate. Adjacent
samples are strongly correlated, so a random split would leak; a chronological
split per segment keeps validation honest, and every drive contributes to both.

Examples
--------
>>> import numpy as np
>>> unified_pedal(np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])).tolist()
[1.0, 0.0, 0.5]
>>> lead_steps(0.05), lead_steps(0.01), lead_steps(0.1)
(1, 5, 1)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from vids.errors import InputError
from vids.model import inputs as _inputs

#: paper: the target is the acceleration 50 ms after the input
LEAD_S = 0.05
#: the MLP's inputs, from their declaration (:mod:`vids.model.inputs`)
FEATURES = _inputs.FEATURES
N_FEATURES = _inputs.N_IN
MEASURED = ("speed", "yaw_rate", "accel")
#: plausibility bounds of the outlier rule
ACCEL_LIMIT = 15.0
YAW_RATE_LIMIT = 3.0
SPIKE_WINDOW = 9
SPIKE_FACTOR = 8.0
SPIKE_SCALE_FLOOR = 1e-3
TRAIN_FRACTION = 0.8


def unified_pedal(throttle, brake):
    """Unified pedal command of paper eq. (18): ``(T - B + 1) / 2`` in [0, 1]."""
    return (np.asarray(throttle, dtype=float) - np.asarray(brake, dtype=float) + 1.0) * 0.5


#: the sample rates vids trains and detects at (docs/design.md, "Trace")
MIN_RATE_HZ, MAX_RATE_HZ = 5.0, 100.0


def seconds_to_samples(seconds: float, dt: float, least: int = 0) -> int:
    """``seconds`` as a whole number of samples at interval ``dt`` (rounded, at least ``least``).

    >>> seconds_to_samples(0.3, 0.05), seconds_to_samples(0.3, 0.1), seconds_to_samples(0.1, 0.1, least=2)
    (6, 3, 2)
    """
    return max(int(least), int(np.floor(seconds / dt + 0.5)))


def lead_steps(dt: float, lead_s: float = LEAD_S, source: str | None = None) -> int:
    """Number of samples in the prediction lead at sample interval ``dt``: the paper's 50 ms
    rounded to whole samples, at least one (one sample ahead at 10 Hz and 5 Hz, 2 at 40 Hz).

    Raises
    ------
    vids.errors.InputError
        When the rate is outside 5-100 Hz (1 % tolerance).

    >>> lead_steps(0.1), lead_steps(0.025), lead_steps(1 / 30)
    (1, 2, 2)
    >>> lead_steps(0.5)
    Traceback (most recent call last):
    ...
    vids.errors.InputError: column 't': sample interval 0.5 s (2 Hz) is outside the 5-100 Hz that vids supports; resample the log
    """
    if not np.isfinite(dt) or dt <= 0:
        raise InputError(f"sample interval {dt!r} s is not positive", file=source, column="t")
    rate = 1.0 / dt
    if not MIN_RATE_HZ * 0.99 <= rate <= MAX_RATE_HZ * 1.01:
        raise InputError(f"sample interval {dt:.6g} s ({rate:.4g} Hz) is outside the {MIN_RATE_HZ:g}-{MAX_RATE_HZ:g} Hz "
                         "that vids supports; resample the log", file=source, column="t")
    return max(1, int(np.floor(lead_s / dt + 0.5 + 1e-9)))


def feature_matrix(trace: pd.DataFrame, segment: np.ndarray | None = None) -> np.ndarray:
    """The MLP inputs (:data:`vids.model.inputs.INPUTS`) of every row, shape ``(n, N_FEATURES)`` (NaN where
    missing).  A command input with a lag takes the commands ``lag`` rows earlier within the row's
    ``segment`` (:func:`segments`; the segment's first row stands in before it, as in the kernel)."""
    n = len(trace)
    rows = np.arange(n)
    if _inputs.MAX_LAG and segment is not None:
        first = np.r_[0, np.flatnonzero(np.diff(segment) != 0) + 1]
        start = np.repeat(first, np.diff(np.r_[first, n]))
    else:
        start = np.zeros(n, dtype=np.int64)
    throttle, brake = trace["throttle"].to_numpy(dtype=float), trace["brake"].to_numpy(dtype=float)
    source = {"pedal": unified_pedal(throttle, brake), "throttle": throttle, "brake": brake,
              **{c: trace[c].to_numpy(dtype=float) for c in ("steer",) + _inputs.STATE_SOURCES}}
    return np.column_stack([source[i.source][np.maximum(rows - i.lag, start)] if i.lag else source[i.source]
                            for i in _inputs.INPUTS])


def _running_median(x: np.ndarray, width: int) -> np.ndarray:
    half = width // 2
    padded = np.pad(x, half, mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, width)
    return np.nanmedian(windows, axis=1) if np.isnan(x).any() else np.median(windows, axis=1)


def outlier_rows(trace: pd.DataFrame) -> np.ndarray:
    """Boolean mask of outlier rows (rule in the module docstring).

    >>> import pandas as pd
    >>> a = np.sin(np.arange(40) / 5.0) + np.random.default_rng(0).normal(0, 0.05, 40); a[20] += 5.0
    >>> tr = pd.DataFrame({"speed": np.full(40, 10.0), "yaw_rate": np.zeros(40), "accel": a})
    >>> np.flatnonzero(outlier_rows(tr)).tolist()
    [20]
    """
    n = len(trace)
    bad = np.zeros(n, dtype=bool)
    acc = trace["accel"].to_numpy(dtype=float)
    yaw = trace["yaw_rate"].to_numpy(dtype=float)
    with np.errstate(invalid="ignore"):
        bad |= np.abs(acc) > ACCEL_LIMIT
        bad |= np.abs(yaw) > YAW_RATE_LIMIT
    if n < SPIKE_WINDOW:
        return bad
    for name in MEASURED:
        x = trace[name].to_numpy(dtype=float)
        if np.isnan(x).all():
            continue
        dev = np.abs(x - _running_median(x, SPIKE_WINDOW))
        d2 = np.diff(x, 2)
        d2 = d2[np.isfinite(d2)]
        mad = float(np.median(np.abs(d2 - np.median(d2)))) if len(d2) else 0.0
        scale = max(1.4826 * mad / np.sqrt(6.0), SPIKE_SCALE_FLOOR)
        with np.errstate(invalid="ignore"):
            bad |= dev > SPIKE_FACTOR * scale
    return bad


@dataclass(frozen=True)
class Pairs:
    """Transitions of one trace: ``inputs[i]`` at row ``rows[i]``, ``future[i]`` ``lead`` rows later.

    Both are feature rows (:data:`FEATURES`); the MLP target is the acceleration of ``future``.
    ``segment[i]`` numbers the contiguous attack-free stretch the pair lies in
    (used by the chronological split).
    """

    inputs: np.ndarray
    future: np.ndarray
    rows: np.ndarray
    segment: np.ndarray

    @property
    def targets(self) -> np.ndarray:
        """Acceleration ``lead`` samples after the inputs."""
        return self.future[:, _inputs.I_ACCEL]

    def select(self, mask: np.ndarray) -> "Pairs":
        return Pairs(self.inputs[mask], self.future[mask], self.rows[mask], self.segment[mask])

    @staticmethod
    def concat(parts: "list[Pairs]") -> "Pairs":
        if not parts:
            return Pairs(np.zeros((0, N_FEATURES)), np.zeros((0, N_FEATURES)), np.zeros(0, np.int64),
                         np.zeros(0, np.int64))
        return Pairs(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("inputs", "future", "rows", "segment")))


def usable_rows(trace: pd.DataFrame) -> np.ndarray:
    """Rows that may enter training: attack-free, all measurements present, no outlier."""
    ok = np.isfinite(trace[list(MEASURED)].to_numpy(dtype=float)).all(axis=1)
    if "attack" in trace.columns:
        ok &= trace["attack"].to_numpy() == 0
    return ok & ~outlier_rows(trace)


def segments(trace: pd.DataFrame, dt: float) -> np.ndarray:
    """Label of the contiguous stretch of each row: a new one after each gap or attack row.

    A gap is an interval longer than 1.5 nominal intervals.  Attack rows get -1.
    """
    t = trace["t"].to_numpy(dtype=float)
    attack = trace["attack"].to_numpy() != 0 if "attack" in trace.columns else np.zeros(len(t), bool)
    brk = np.zeros(len(t), dtype=bool)
    brk[1:] = (np.diff(t) > 1.5 * dt) | (attack[1:] != attack[:-1])
    seg = np.cumsum(brk)
    seg[attack] = -1
    return seg


def attack_free_pieces(trace: pd.DataFrame, dt: float, warm: int):
    """Row indices of every attack-free, complete contiguous stretch (:func:`segments` over
    :func:`usable_rows`) longer than ``warm + 1`` samples: what calibration runs a test over."""
    ok = usable_rows(trace)
    seg = segments(trace, dt)
    for s in np.unique(seg[ok]):
        rows = np.flatnonzero(seg == s)
        if len(rows) > warm + 1:
            yield rows


def supervised_pairs(trace: pd.DataFrame, dt: float, lead: int) -> Pairs:
    """Pairs (features at ``k``, features at ``k + lead``) of one trace (rules in the module docstring)."""
    seg = segments(trace, dt)
    x = feature_matrix(trace, seg)
    ok = usable_rows(trace)
    t = trace["t"].to_numpy(dtype=float)
    n = len(trace) - lead
    if n <= 0:
        return Pairs.concat([])
    keep = np.ones(n, dtype=bool)
    for j in range(lead + 1):
        keep &= ok[j:j + n]
    keep &= np.abs((t[lead:] - t[:n]) - lead * dt) <= 0.25 * dt
    keep &= seg[:n] == seg[lead:]
    rows = np.flatnonzero(keep)
    return Pairs(x[rows], x[rows + lead], rows, seg[rows])


def chronological_split(pairs: Pairs, train_fraction: float = TRAIN_FRACTION) -> np.ndarray:
    """Boolean mask, True for training pairs: the first 80 % of each segment.

    >>> p = Pairs(np.zeros((10, 5)), np.zeros((10, 5)), np.arange(10), np.array([0] * 5 + [1] * 5))
    >>> chronological_split(p).astype(int).tolist()
    [1, 1, 1, 1, 0, 1, 1, 1, 1, 0]
    """
    train = np.zeros(len(pairs.rows), dtype=bool)
    for s in np.unique(pairs.segment):
        idx = np.flatnonzero(pairs.segment == s)
        n_train = int(np.floor(train_fraction * len(idx) + 0.5))
        if len(idx) >= 2:
            n_train = min(max(n_train, 1), len(idx) - 1)
        train[idx[:n_train]] = True
    return train


@dataclass(frozen=True)
class Normaliser:
    """Z-score of the five inputs and the target, plus the input envelope.

    Parameters
    ----------
    input_mean, input_scale : ndarray, shape (5,)
    target_mean, target_scale : float
    input_low, input_high : ndarray, shape (5,)
        The range the MLP was trained on, widened by 5 % of its width on each
        side; inputs are clamped to it before the MLP (an extrapolating ReLU net is
        unbounded, a clamped one is not).
    """

    input_mean: np.ndarray
    input_scale: np.ndarray
    target_mean: float
    target_scale: float
    input_low: np.ndarray
    input_high: np.ndarray

    @classmethod
    def fit(cls, inputs: np.ndarray, targets: np.ndarray) -> "Normaliser":
        """Statistics of the training inputs; a constant input gets scale 1.

        >>> nz = Normaliser.fit(np.array([[0.0, 1, 2, 3, 4], [1.0, 1, 4, 3, 6]]), np.array([1.0, 3.0]))
        >>> nz.input_scale.tolist(), nz.target_mean
        ([0.5, 1.0, 1.0, 1.0, 1.0], 2.0)
        """
        mean = inputs.mean(axis=0)
        scale = inputs.std(axis=0)
        scale = np.where(scale > 1e-9, scale, 1.0)
        tscale = float(targets.std())
        lo, hi = inputs.min(axis=0), inputs.max(axis=0)
        pad = 0.05 * (hi - lo)
        return cls(mean, scale, float(targets.mean()), tscale if tscale > 1e-9 else 1.0, lo - pad, hi + pad)

    def inputs(self, raw: np.ndarray) -> np.ndarray:
        """Clamp to the envelope, then z-score."""
        return (np.clip(raw, self.input_low, self.input_high) - self.input_mean) / self.input_scale

    def target(self, raw: np.ndarray) -> np.ndarray:
        return (raw - self.target_mean) / self.target_scale

    def untarget(self, z: np.ndarray) -> np.ndarray:
        return z * self.target_scale + self.target_mean

