"""Where the training drives leave the learned models guessing: a pedal never pressed at a speed.

A data-driven model knows a car only where its training drives took it.  The command-response model
(:mod:`vids.model.response`) predicts from the pedals and the speed; at a speed where the training
driver never pressed a pedal it extrapolates, and its scale says nothing about how wrong that is.
One case was measured: an electric car's training driver slowed down on regeneration alone and never
braked above 5 m/s.  A light brake at 19 m/s in a new drive then made the car decelerate at 2.6 m/s^2
where the model predicted 1.1, and every training seed raised a false alarm there (docs/results.md,
"Round 9").  Checking every command feature's envelope per speed band at detection time cost more
detections than it saved; this module looks only at the two pedals, and only at the bands the training
drove without pressing them.

:func:`coverage` counts, per speed band (:data:`SPEED_BANDS`, m/s), the seconds of attack-free
driving, and the seconds with each pedal pressed (throttle over :data:`PRESSED`, the brake over
:data:`PRESSED`).  A **gap** is a pedal pressed for less than :data:`MIN_USE_S` in a band where the
car drove at least :data:`MIN_BAND_S`; neighbouring gap bands are reported as one range.  ``vids train``
prints each gap as a warning and stores the report in the model's training summary
(``training["coverage"]``).  In the default profile (``coverage_abstain``) the pedal-based tests also
abstain there (:func:`gap_mask`, the verdict column ``coverage_gap``): while a pedal is pressed in one of
its gaps and for :data:`HOLD_S` after, as they do in automatic drive and at a stop.  Training drives that
cover the range remove the gap.

Examples
--------
>>> import pandas as pd
>>> n = 2400                                      # 2 min at 20 Hz, 12 m/s, throttle only
>>> tr = pd.DataFrame({"t": np.arange(n) * 0.05, "throttle": 0.3, "brake": 0.0, "speed": 12.0})
>>> cov = coverage([tr], 0.05)
>>> [(g.pedal, g.low, g.high, round(g.band_s)) for g in cov.gaps]
[('brake', 10.0, 15.0, 120)]
>>> print(cov.warnings()[0])  # doctest: +ELLIPSIS
the training drives press the brake for less than 5 s at 10-15 m/s (2.0 min of driving there)...

Neighbouring bands make one gap; a band with too little driving to judge (under a minute) joins them:

>>> speed = np.r_[np.full(1600, 7.0), np.full(400, 17.0), np.full(1600, 22.0)]   # 80 s, 20 s, 80 s
>>> drive = pd.DataFrame({"throttle": 0.3, "brake": 0.0, "speed": speed})
>>> [(g.pedal, g.low, g.high) for g in coverage([drive], 0.05).gaps]
[('brake', 5.0, 25.0)]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vids.model.response import LAG_BINS

#: speed bands (m/s): ``[edges[i], edges[i + 1])``, the last one open
SPEED_BANDS = (0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0)
#: a pedal counts as pressed above this (the oracle's command tolerance, docs/design.md "Metrics")
PRESSED = 0.05
#: a band needs at least this much driving (s) for a gap in it to count
MIN_BAND_S = 60.0
#: a pedal pressed for less than this in a band (s) is a gap
MIN_USE_S = 5.0


@dataclass(frozen=True)
class Gap:
    """A pedal (``throttle`` or ``brake``) pressed for ``used_s`` in the speeds ``[low, high)`` m/s, where the
    car drove ``band_s`` (``high`` inf for the last band)."""

    pedal: str
    low: float
    high: float
    band_s: float
    used_s: float

    def describe(self) -> str:
        band = f"{self.low:g}-{self.high:g} m/s" if np.isfinite(self.high) else f"above {self.low:g} m/s"
        return (f"the training drives press the {self.pedal} for less than {MIN_USE_S:g} s at {band} "
                f"({self.band_s / 60:.1f} min of driving there)")


@dataclass(frozen=True)
class Coverage:
    """Seconds of driving per speed band and seconds with each pedal pressed there, and the gaps."""

    edges: tuple
    seconds: tuple
    pressed: dict
    gaps: tuple

    def to_dict(self) -> dict:
        return {"speed_bands": list(self.edges), "seconds": [round(s, 2) for s in self.seconds],
                "pressed_seconds": {p: [round(s, 2) for s in v] for p, v in self.pressed.items()},
                "gaps": self.warnings(),
                "gap_ranges": [[p, lo, hi if np.isfinite(hi) else None] for p, lo, hi in self.ranges()]}

    def ranges(self) -> tuple:
        """``(pedal, low, high)`` of every gap (``high`` inf for the last band): :func:`gap_mask`'s input."""
        return tuple((g.pedal, g.low, g.high) for g in self.gaps)

    def warnings(self) -> list[str]:
        """One line per gap, saying what it does and what fixes it."""
        return [g.describe() + f"; the models would extrapolate where a driver presses the {g.pedal} there, "
                "so the default detector abstains there; train on drives that do to have it checked"
                for g in self.gaps]


def coverage(traces, dt: float, pedals=("throttle", "brake")) -> Coverage:
    """The coverage of the attack-free rows of ``traces`` (sample interval ``dt``); ``pedals``: those the
    logs have (a log without a brake channel has no brake gaps)."""
    edges = np.asarray(SPEED_BANDS, dtype=float)
    seconds = np.zeros(len(edges))
    pressed = {p: np.zeros(len(edges)) for p in pedals}
    for tr in traces:
        speed = tr["speed"].to_numpy(dtype=float)
        keep = np.isfinite(speed)
        if "attack" in tr.columns:
            keep &= tr["attack"].to_numpy() == 0
        band = np.searchsorted(edges, np.abs(speed[keep]), side="right") - 1
        seconds += np.bincount(band, minlength=len(edges)) * dt
        for p in pedals:
            if p in tr.columns:
                on = np.nan_to_num(tr[p].to_numpy(dtype=float)[keep]) > PRESSED
                pressed[p] += np.bincount(band[on], minlength=len(edges)) * dt
    gaps = tuple(g for p in pedals for g in _gaps(p, edges, seconds, pressed[p]))
    return Coverage(tuple(float(e) for e in edges), tuple(float(s) for s in seconds),
                    {p: tuple(float(s) for s in v) for p, v in pressed.items()}, gaps)


def _gaps(pedal: str, edges, seconds, used) -> list[Gap]:
    """The runs of consecutive bands where ``pedal`` is pressed for less than :data:`MIN_USE_S`, each holding
    at least one band with :data:`MIN_BAND_S` of driving; a band with too little driving to tell and no use
    joins its neighbours, but does not start or end a run."""
    out, run = [], []
    for b in range(len(edges) + 1):
        unused = b < len(edges) and used[b] < MIN_USE_S
        if unused:
            run.append(b)
            continue
        judged = [k for k in run if seconds[k] >= MIN_BAND_S]
        if judged:
            lo, hi = judged[0], judged[-1]
            out.append(Gap(pedal, float(edges[lo]), float(edges[hi + 1]) if hi + 1 < len(edges) else float("inf"),
                           float(sum(seconds[lo:hi + 1])), float(sum(used[lo:hi + 1]))))
        run = []
    return out


#: after a pedal is released the command-response model still sees it in its command history for this
#: long (s): the tests abstain that much longer
HOLD_S = LAG_BINS[-1][1]


def gap_mask(ranges, throttle, brake, speed, hold: int) -> np.ndarray:
    """Samples where a pedal pressed in one of the ``ranges`` (:meth:`Coverage.ranges`) at the filter's
    ``speed``, or up to ``hold`` samples before, asks the models for what training never showed them.

    >>> gap_mask((("brake", 5.0, 40.0),), np.zeros(6), np.r_[0, 0.2, 0, 0, 0, 0.2], np.r_[9, 9, 9, 9, 9, 3], 2)
    array([False,  True,  True,  True, False, False])
    """
    v = np.abs(np.asarray(speed, dtype=float))
    raw = np.zeros(len(v), dtype=bool)
    for pedal, lo, hi in ranges:
        x = np.nan_to_num(np.asarray(throttle if pedal == "throttle" else brake, dtype=float))
        raw |= (x > PRESSED) & (v >= lo) & (v < hi)
    if not raw.any():
        return raw
    k = np.arange(len(raw))
    last = np.maximum.accumulate(np.where(raw, k, -(10 ** 12)))
    return (k - last) <= hold


class GapStream:
    """:func:`gap_mask` sample by sample (the same rule: a test shows they agree)."""

    def __init__(self, ranges, hold: int):
        # per range: (whether it is the throttle's, from, to), so a step reads no strings
        self._checks = tuple((p == "throttle", float(lo), float(hi)) for p, lo, hi in ranges)
        self._hold = int(hold)
        self._since = 10 ** 12

    def reset(self) -> None:
        self._since = 10 ** 12

    def step(self, throttle: float, brake: float, speed: float) -> bool:
        v = abs(speed)
        hit = False
        for is_throttle, lo, hi in self._checks:  # a loop, not any() over a generator: a third of the cost
            if (throttle if is_throttle else brake) > PRESSED and lo <= v < hi:
                hit = True
                break
        self._since = 0 if hit else self._since + 1
        return self._since <= self._hold
