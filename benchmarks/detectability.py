"""Detectability limits: the smallest attack magnitude the default detector finds in >= 90 % of windows.

Usage::

    python benchmarks/detectability.py [--vehicle sedan] [-o limits.json]

For one vehicle of the catalogue: the default detector is trained on its own 4 x 450 s of
normal driving (as `vids reproduce`), then each (mode, channel) below is swept over growing
magnitudes; at each magnitude the attack runs as one 8 s window from 25 s in 8 drives of 60 s
(seeds 1-2 x presets urban, suburban, highway, mixed), sensor attacks applied to the recorded
readings, actuator attacks inside the closed loop. A window counts as detected when an alarm
falls inside it or within the detection tail after it (docs/design.md, "Metrics"); every
window counts, also those below the 5-sigma rule of the oracle (which would hide the small
magnitudes this table is about). The table says, per row, the smallest magnitude
detected in >= 90 % of the windows (what an attacker must stay under), or "> largest" when
none is. The false-alarm rate is the one the detector was calibrated for (1 per hour); the
numbers in docs/results.md come from this script.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

#: (mode, side, channel, unit, magnitudes) swept
SWEEPS = (
    ("bias", "sensor", "speed", "m/s", (0.1, 0.2, 0.35, 0.5, 0.75, 1.0, 1.5)),
    ("bias", "sensor", "accel", "m/s^2", (0.1, 0.2, 0.35, 0.5, 0.8, 1.2)),
    ("bias", "sensor", "yaw_rate", "rad/s", (0.005, 0.01, 0.02, 0.035, 0.05, 0.08)),
    ("scale", "sensor", "speed", "factor", (0.99, 0.97, 0.95, 0.9, 0.8)),
    ("ramp", "sensor", "speed", "m/s per s", (0.02, 0.05, 0.1, 0.15, 0.3)),
    ("bias", "actuator", "steer", "1", (0.01, 0.02, 0.04, 0.06, 0.1)),
    ("bias", "actuator", "brake", "1", (0.05, 0.1, 0.2, 0.3)),
    ("scale", "actuator", "throttle", "factor", (0.9, 0.8, 0.6, 0.4, 0.2)),
)
PRESETS = ("urban", "suburban", "highway", "mixed")
SEEDS = (1, 2)
TARGET = 0.9


def spec(mode: str, side: str, channel: str, value: float) -> str:
    """The attack spec of one window (docs/design.md, "Attacks").

    >>> spec("bias", "sensor", "speed", 0.5)
    'bias-sensor:speed@25s,end=33s,value=0.5'
    """
    return f"{mode}-{side}:{channel}@25s,end=33s,value={value:g}"


def main(argv=None) -> int:
    from vids.attack import apply_attacks, parse_attacks
    from vids.evaluate.events import pulse_events
    from vids.pipeline import train
    from vids.simulate import simulate
    from vids.simulate.vehicles import VEHICLES

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", default="sedan", choices=sorted(VEHICLES), help="vehicle of the catalogue")
    ap.add_argument("-o", "--output", default=None, help="write the results as JSON here")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    veh = args.vehicle
    model = train([simulate(p, 450.0, 1000 + i, vehicle=veh) for i, p in enumerate(PRESETS)], seed=0)
    clean = [simulate(p, 60.0, s, vehicle=veh) for s in SEEDS for p in PRESETS]
    rows = []
    for mode, side, channel, unit, values in SWEEPS:
        found = []
        for v in values:
            attacks = parse_attacks(spec(mode, side, channel, v))
            if side == "sensor":
                traces = [apply_attacks(tr, attacks) for tr in clean]
            else:
                traces = [simulate(p, 60.0, s, attack=attacks, vehicle=veh) for s in SEEDS for p in PRESETS]
            obs = det = 0
            delays = []
            for tr in traces:
                verdicts = model.detect(tr)
                attacked = tr["attack"].to_numpy()
                for pulse in pulse_events(tr["t"].to_numpy(), attacked, attacked.astype(bool),
                                          verdicts["alarm"].to_numpy()):
                    if pulse.observable:
                        obs += 1
                        det += pulse.detected
                        if pulse.detected and pulse.delay is not None:
                            delays.append(pulse.delay)
            frac = det / obs if obs else None
            found.append({"value": v, "observable": obs, "detected": det, "fraction": frac,
                          "median_delay_s": float(np.median(delays)) if delays else None})
            print(f"[{time.perf_counter() - t0:6.1f} s] {mode}-{side}:{channel} {v:g}: {det}/{obs}", file=sys.stderr)
        ok = [f for f in found if f["fraction"] is not None and f["fraction"] >= TARGET]
        limit = ok[0]["value"] if ok else None
        rows.append({"mode": mode, "side": side, "channel": channel, "unit": unit, "limit": limit,
                     "largest": values[-1], "sweep": found})
    res = {"vehicle": veh, "target_fraction": TARGET, "rows": rows, "seconds": time.perf_counter() - t0}
    print(markdown(res))
    if args.output:
        with open(args.output, "w") as fh:
            json.dump(res, fh, indent=1)
    return 0


def markdown(res: dict) -> str:
    """The results as a markdown table."""
    lines = [f"| {res['vehicle']}: attack | smallest magnitude found in >= 90 % of windows (median delay) "
             "| sweep (found/windows) |", "|---|---|---|"]
    for r in res["rows"]:
        hit = [f for f in r["sweep"] if f["value"] == r["limit"]]
        delay = f" ({hit[0]['median_delay_s']:.2f} s)" if hit and hit[0]["median_delay_s"] is not None else ""
        lim = (f"{r['limit']:g} {r['unit']}{delay}" if r["limit"] is not None else f"> {r['largest']:g} {r['unit']}")
        sweep = ", ".join(f"{f['value']:g}: {f['detected']}/{f['observable']}" for f in r["sweep"])
        lines.append(f"| {r['mode']} {r['side']} {r['channel']} | {lim} | {sweep} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
