"""Event metrics: attack pulses detected, their delays, false alarms per hour.

Definitions (docs/design.md, "Metrics"):

* a **pulse** is a run of ``attack == 1``;
* it is **observable** when the attack changed at least ``min_changed`` (2) of
  its samples (:func:`vids.evaluate.oracle.changed_samples`);
* it is **detected** when an alarm falls inside it or within ``tail`` (0.25 s)
  after its last sample;
* its **delay** runs from its first changed sample to the first alarm in
  ``[first changed sample, end + tail]``; an alarm already on when the pulse
  starts (left over from the previous pulse) counts with delay 0;
* a **false alarm** is a run of ``alarm == 1`` that starts outside every pulse
  and its ``fa_tail`` (1 s); their number is divided by the hours of driving
  outside the pulses and their tails.

Examples
--------
>>> t = np.arange(10) * 0.5
>>> att = np.array([0, 0, 1, 1, 0, 0, 0, 0, 0, 0])
>>> alarm = np.array([0, 0, 0, 1, 0, 0, 0, 1, 1, 0])
>>> ev = pulse_events(t, att, att.astype(bool), alarm)
>>> [(p.detected, p.delay) for p in ev]
[(True, 0.5)]
>>> false_alarms(t, att, alarm).count
1
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DETECT_TAIL = 0.25
FALSE_ALARM_TAIL = 1.0
MIN_CHANGED = 2


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges ``[start, end)`` of the runs of True in ``mask``.

    >>> runs(np.array([0, 1, 1, 0, 1], dtype=bool))
    [(1, 3), (4, 5)]
    """
    m = np.asarray(mask).astype(np.int8)
    if m.size == 0:
        return []
    edges = np.diff(np.concatenate(([0], m, [0])))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


@dataclass(frozen=True)
class Pulse:
    """One attack pulse and what the detector made of it."""

    start_t: float
    end_t: float
    changed: int
    observable: bool
    detected: bool
    delay: float | None  # seconds, None when not detected


def pulse_events(t, attack, changed, alarm, tail: float = DETECT_TAIL, min_changed: int = MIN_CHANGED) -> list[Pulse]:
    """Classify every pulse of ``attack`` (see the module docstring)."""
    t = np.asarray(t, dtype=float)
    alarm = np.asarray(alarm).astype(bool)
    changed = np.asarray(changed).astype(bool)
    out = []
    for s, e in runs(np.asarray(attack).astype(bool)):
        n_changed = int(np.count_nonzero(changed[s:e]))
        window_end = np.searchsorted(t, t[e - 1] + tail + 1e-9, side="right")
        hits = np.flatnonzero(alarm[s:window_end]) + s
        detected = hits.size > 0
        delay = None
        if detected:
            first_changed = s + int(np.argmax(changed[s:e])) if n_changed else s
            later = hits[hits >= first_changed]
            delay = float(t[later[0]] - t[first_changed]) if later.size else 0.0
        out.append(Pulse(float(t[s]), float(t[e - 1]), n_changed, n_changed >= min_changed, detected, delay))
    return out


@dataclass(frozen=True)
class FalseAlarms:
    count: int
    hours: float

    @property
    def per_hour(self) -> float:
        return self.count / self.hours if self.hours > 0 else float("nan")


def false_alarms(t, attack, alarm, tail: float = FALSE_ALARM_TAIL) -> FalseAlarms:
    """Alarm runs that start outside every pulse and its ``tail``, and the hours at risk."""
    t = np.asarray(t, dtype=float)
    protected = np.asarray(attack).astype(bool).copy()
    for s, e in runs(protected.copy()):
        stop = np.searchsorted(t, t[e - 1] + tail + 1e-9, side="right")
        protected[s:stop] = True
    onsets = [s for s, _ in runs(np.asarray(alarm).astype(bool)) if not protected[s]]
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    hours = float(np.count_nonzero(~protected)) * dt / 3600.0
    return FalseAlarms(len(onsets), hours)


@dataclass(frozen=True)
class EventSummary:
    pulses: int
    observable: int
    detected_observable: int
    median_delay: float | None
    false_alarms: int
    hours: float

    @property
    def detected_fraction(self) -> float:
        return self.detected_observable / self.observable if self.observable else float("nan")

    @property
    def false_alarms_per_hour(self) -> float:
        return self.false_alarms / self.hours if self.hours > 0 else float("nan")

    def to_dict(self) -> dict:
        def clean(v):
            return None if isinstance(v, float) and np.isnan(v) else v

        return {
            "pulses": self.pulses,
            "observable_pulses": self.observable,
            "detected_observable_pulses": self.detected_observable,
            "detected_fraction": clean(self.detected_fraction),
            "median_delay_s": self.median_delay,
            "false_alarms": self.false_alarms,
            "attack_free_hours": self.hours,
            "false_alarms_per_hour": clean(self.false_alarms_per_hour),
        }


def summarise(pulses: list[Pulse], fa: FalseAlarms) -> EventSummary:
    """Pool pulses and false alarms (possibly over many traces) into one summary."""
    obs = [p for p in pulses if p.observable]
    det = [p for p in obs if p.detected]
    delays = [p.delay for p in det if p.delay is not None]
    return EventSummary(
        pulses=len(pulses),
        observable=len(obs),
        detected_observable=len(det),
        median_delay=float(np.median(delays)) if delays else None,
        false_alarms=fa.count,
        hours=fa.hours,
    )
