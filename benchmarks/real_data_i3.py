"""Real drives of a BMW i3 (TUM, 12 trips at 10 Hz): false alarms on held-out trips and injected sensor DoS.

Usage::

    python benchmarks/real_data_i3.py [--data ../shared/data/tum-i3] [--profile robust] [--train A01,...] [--set KEY=VALUE]

Each trip is ingested with the built-in ``bmw-i3`` mapping (throttle, speed, accel, and the
optional motor torque and regeneration, no brake, steering or yaw rate), the model is trained at
the trips' own 10 Hz on the training trips (default A01-A06, 2.9 h) and run on the others:
false alarms per hour of attack-free driving, then speed and acceleration DoS (PWM, 2 s period,
duty 0.5, from 60 s on) injected with the attack catalogue into each held-out trip, with the
pulses detected of those the attack changed (docs/design.md, "Metrics") and the isolation (the share of the
alarmed attacked samples whose ``suspect`` names the attacked reading).  The numbers in
docs/real-data.md come from this script.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ATTACKS = {
    "sensor-speed": "dos-sensor:speed@60s,period=2s,duty=0.5",
    "sensor-accel": "dos-sensor:accel@60s,period=2s,duty=0.5",
    "bias-speed": "bias-sensor:speed@60s,period=20s,duty=0.25,value=1.0",
    "bias-accel": "bias-sensor:accel@60s,period=20s,duty=0.25,value=0.8",
    "freeze-speed": "freeze-sensor:speed@60s,period=20s,duty=0.25",
    "freeze-accel": "freeze-sensor:accel@60s,period=20s,duty=0.25",
    "delay-speed+accel": "delay-sensor:speed+accel@60s,period=20s,duty=0.25,lag=1.0",
    "replay-speed+accel": "replay-sensor:speed+accel@80s,period=40s,duty=0.25,lag=20s",
    "scale-speed": "scale-sensor:speed@60s,period=20s,duty=0.25,value=0.9",
}


def main(argv=None) -> int:
    import vids
    from _options import training_options
    from vids.attack import apply_attacks, parse_attack
    from vids.evaluate.events import false_alarms
    from vids.report.vehicles import score
    from vids.ingest import ingest_log

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[2] / "shared" / "data" / "tum-i3"))
    ap.add_argument("--profile", default="robust")
    ap.add_argument("--train", default="A01,A02,A03,A04,A05,A06")
    ap.add_argument("-o", "--output", default=None, help="write the results as JSON here")
    ap.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                    help="a training option over the profile's, VALUE as JSON (e.g. --set cross_folds=4); repeatable")
    args = ap.parse_args(argv)
    options = training_options(args.set, ap)
    files = sorted(Path(args.data).glob("Trip*.csv.gz"))
    if not files:
        print(f"no Trip*.csv.gz in {args.data}", file=sys.stderr)
        return 2
    trips = {f.name[4:7]: ingest_log(f, "bmw-i3").trace for f in files}
    train_ids = [s.strip() for s in args.train.split(",")]
    test_ids = [k for k in trips if k not in train_ids]
    t0 = time.perf_counter()
    model = vids.train([trips[k] for k in train_ids], profile=args.profile, **options)
    train_s = time.perf_counter() - t0
    hours = sum(len(trips[k]) for k in train_ids) * model.sample_interval / 3600
    res = {"profile": args.profile, "options": options, "train": train_ids, "test": test_ids, "train_hours": hours,
           "train_seconds": train_s, "channels": list(model.channels), "rate_hz": model.sample_rate}
    fa, fa_h, per_trip = 0, 0.0, {}
    for k in test_ids:
        v = model.detect(trips[k])
        f = false_alarms(v["t"].to_numpy(), np.zeros(len(v)), v["alarm"].to_numpy())
        fa += f.count
        fa_h += f.hours
        per_trip[k] = f.count
    res["false_alarms"] = {"count": fa, "hours": fa_h, "per_hour": fa / fa_h, "per_trip": per_trip}
    sig = {"speed": 0.05, "yaw_rate": 0.005, "accel": 0.05}  # the 5-sigma rule with the i3's logged resolution
    for name, spec in ATTACKS.items():
        attack = parse_attack(spec)
        traces = [apply_attacks(trips[k], [attack]) for k in test_ids]
        for tr in traces:
            tr.attrs["channels"] = set(attack.channels)  # what the isolation counts as named right
        b = score(traces, [model.detect(tr) for tr in traces], sig)
        res[name] = {"observable": b["observable"], "detected": b["detected"], "fraction": b["detected_fraction"],
                     "median_delay_s": b["median_delay_s"], "isolation": b["isolation"]}
    print(json.dumps(res, indent=1))
    if args.output:
        Path(args.output).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
