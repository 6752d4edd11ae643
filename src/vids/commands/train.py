"""``vids train TRACE... -o MODEL``: fit the dynamics, calibrate the thresholds, write MODEL."""

from __future__ import annotations

import argparse
import sys


def register(subparsers, name: str) -> None:
    p = subparsers.add_parser(
        name, help="fit the dynamics model and calibrate the detector on attack-free traces",
        description="Fit the learned dynamics (MLP 5-20-1, the UKF's process model) and the physics "
                    "baseline on the attack-free rows of TRACE... (rows with attack == 1 are left out), "
                    "calibrate each method's threshold on held-out attack-free data, and write MODEL.")
    p.add_argument("traces", nargs="+", metavar="TRACE", help="training traces (CSV or Parquet)")
    p.add_argument("-o", "--output", required=True, metavar="MODEL", help="model file to write (e.g. model.vids)")
    p.add_argument("--seed", type=int, default=0, help="seed of the MLP's weights and minibatch order (default 0)")
    p.add_argument("--epochs", type=int, default=None, help="epoch cap (default 1000, early stopping on)")
    p.add_argument("--window", type=int, default=None, help="detector window length in samples (default 4)")
    p.add_argument("--false-alarm-rate", type=float, default=None, metavar="R",
                   help="target per-sample false-alarm rate of the calibration (default 0.01)")
    p.add_argument("--gamma", type=float, default=None,
                   help="t2 = gamma * t1 (default 0: variance test off; the paper used 0.04)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vids.pipeline.training import train

    config = {k: v for k, v in (("epochs", args.epochs), ("window", args.window),
                                ("false_alarm_rate", args.false_alarm_rate), ("gamma", args.gamma))
              if v is not None}
    model = train(args.traces, seed=args.seed, progress=True, **config)
    model.save(args.output)
    tr = model.training
    print(f"trained on {tr['samples']} samples; MLP {'stopped early' if tr['stopped_early'] else 'ran to the cap'} "
          f"at epoch {tr['epochs_run']} (best {tr['best_epoch']}); thresholds t1: "
          + ", ".join(f"{m} {model.threshold(m):.4g}" for m in model.methods)
          + f" (gamma {model.detector.gamma:g}, window {model.detector.window}); wrote {args.output}",
          file=sys.stdout)
    return 0
