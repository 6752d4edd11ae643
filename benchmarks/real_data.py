"""Real-data detection on the embedded RAV4 drive (numbers for docs/real-data.md).

Ingest the 60 s comma2k19 RAV4 log, train on the first 40 s, then run both
methods on the last 20 s: clean (false alarms) and with sensor DoS on speed,
acceleration and both (PWM, 1 s on / 1 s off from 42 s to 58 s), at the
threshold calibrated on the training drive, for both training profiles: "paper"
(the paper's settings) and "robust" (innovation gating, speed residual weighted).

    .venv/bin/python benchmarks/real_data.py [--json OUT.json] [--seed N]

Prints a Markdown table; everything is deterministic for a given seed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import vids
from vids.attack import parse_attack
from vids.can import ingest
from vids.can.rav4 import RAV4_CAR, RAV4_LOG
from vids.evaluate import evaluate

SPLIT_S = 40.0
ATTACKS = {
    "none": None,
    "DoS speed": "dos-sensor:speed@42s,period=2s,duty=0.5,end=58s",
    "DoS accel": "dos-sensor:accel@42s,period=2s,duty=0.5,end=58s",
    "DoS speed+accel": "dos-sensor:speed+accel@42s,period=2s,duty=0.5,end=58s",
}
VARIANTS = {"paper profile": {"profile": "paper"}, "robust profile": {"profile": "robust"}}


def rows(seed: int = 0):
    t0 = time.perf_counter()
    trace, report = ingest(RAV4_LOG, car=RAV4_CAR)
    ingest_s = time.perf_counter() - t0
    train = trace[trace.t < SPLIT_S].reset_index(drop=True)
    test = trace[trace.t >= SPLIT_S].reset_index(drop=True)
    meta = {"frames": report.frames, "kinds": report.kinds, "samples": report.samples,
            "train_samples": len(train), "test_samples": len(test), "ingest_s": round(ingest_s, 3), "seed": seed}
    out = []
    for variant, options in VARIANTS.items():
        model = vids.train([train], seed=seed, **options)
        for method in ("ukf-mlp", "kf-physics"):
            for name, spec in ATTACKS.items():
                tr = test if spec is None else parse_attack(spec).apply(test)
                d = evaluate(model, [tr], method=method).to_dict()
                ev, conf = d["events"], d["at_threshold"]
                out.append({
                    "variant": variant, "method": method, "attack": name, "threshold": round(model.threshold(method), 3),
                    "alarm_samples": conf["tp"] + conf["fp"], "fp_rate": conf["fp_rate"], "tp_rate": conf["tp_rate"],
                    "f1": conf["f1"], "oracle_f1": d["oracle_f1"], "pulses": ev["pulses"],
                    "observable": ev["observable_pulses"], "detected": ev["detected_observable_pulses"],
                    "median_delay_s": ev["median_delay_s"], "false_alarms": ev["false_alarms"],
                })
    return meta, out


def _fmt(x):
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.3g}"
    return str(x)


def markdown(out) -> str:
    cols = ["variant", "method", "attack", "threshold", "false_alarms", "fp_rate", "observable", "detected",
            "tp_rate", "f1", "oracle_f1", "median_delay_s"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_fmt(r[c]) for c in cols) + " |" for r in out]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", metavar="OUT", help="also write the rows as JSON")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    meta, out = rows(args.seed)
    print(f"RAV4 drive: {meta['frames']} frames, {meta['samples']} samples at 20 Hz; "
          f"train {meta['train_samples']} (first {SPLIT_S:g} s), test {meta['test_samples']}; seed {args.seed}")
    print(markdown(out))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"meta": meta, "rows": out}, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
