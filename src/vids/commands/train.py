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
    p.add_argument("--profile", default="paper", choices=["paper", "robust"],
                   help="settings profile: paper (the paper's settings, default) or robust (innovation gating, "
                        "speed residual weighted, window 2, gamma 0, adaptation lr 1e-4); the options below "
                        "override it")
    p.add_argument("--seed", type=int, default=0, help="seed of the MLP's weights and minibatch order (default 0)")
    p.add_argument("--epochs", type=int, default=None, help="epoch cap (default 1000, early stopping on)")
    p.add_argument("--window", type=int, default=None, help="detector window length in samples (paper profile 4, robust 2)")
    p.add_argument("--false-alarms-per-hour", type=float, default=None, metavar="F",
                   help="calibrate t1 for F false alarms per hour of attack-free driving (default 1)")
    p.add_argument("--false-alarm-rate", type=float, default=None, metavar="R",
                   help="calibrate t1 for a per-sample false-alarm rate R instead (e.g. 0.01)")
    p.add_argument("--gamma", type=float, default=None,
                   help="t2 = gamma * t1 (paper profile 0.04, robust 0: variance test off)")
    p.add_argument("--gate", type=float, default=None, metavar="SIGMAS",
                   help="innovation gate in standard deviations for every reading, 0 = off (paper profile: off; "
                        "robust: 8 on speed and yaw rate, acceleration not gated)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vids.pipeline.training import train

    config = {k: v for k, v in (("epochs", args.epochs), ("window", args.window),
                                ("false_alarm_rate", args.false_alarm_rate),
                                ("false_alarms_per_hour", args.false_alarms_per_hour),
                                ("gamma", args.gamma), ("gate", args.gate))
              if v is not None}
    model = train(args.traces, seed=args.seed, progress=True, profile=args.profile, **config)
    model.save(args.output)
    tr = model.training
    d = model.detector
    target = (f"{d.false_alarm_rate:g} per sample" if d.false_alarm_rate is not None
              else f"{d.false_alarms_per_hour:g} false alarm(s)/h")
    print(f"profile {model.profile}: trained on {tr['samples']} samples; MLP {'stopped early' if tr['stopped_early'] else 'ran to the cap'} "
          f"at epoch {tr['epochs_run']} (best {tr['best_epoch']}); thresholds t1: "
          + ", ".join(f"{m} {model.threshold(m):.4g}" for m in model.methods)
          + f" (calibrated for {target}; gamma {d.gamma:g}, window {d.window}, "
            f"gate {model.gating.describe()}); wrote {args.output}",
          file=sys.stdout)
    return 0
