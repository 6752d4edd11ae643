"""``vids train TRACE... -o MODEL``: fit the dynamics, calibrate the thresholds, write MODEL."""

from __future__ import annotations

import argparse
import sys

from vids.pipeline.alarms import ALARM_TESTS


#: the robust profile's tests and calibration steps that `vids train` can switch on or off, with their help
SWITCHES = {
    "response": "the command-response test",
    "kinematic": "the kinematic (speed vs accelerometer) test",
    "blocked": "the blocked-command test: does the car move as if it got no commands?",
    "joint": "the joint test: the Page and command-response tests both part of the way to their thresholds",
    "stuck": "the stuck-reading test: a reading that repeats exactly while the car moves",
    "lateral": "the lateral response test on the yaw rate from the steering",
    "cross_calibrate": "cross-fitted thresholds",
    "response_gear": "the gear as an input of the command-response model, when the logs have it",
    "coverage_abstain": "the pedal-based tests abstain where the training drives never pressed that pedal at "
                        "that speed",
}
SWITCHES.update({name: test.description for name, test in ALARM_TESTS.items()})  # the alarm tests' own


def register(subparsers, name: str) -> None:
    p = subparsers.add_parser(
        name, help="fit the dynamics model and calibrate the detector on attack-free traces",
        description="Fit the learned dynamics (MLP 5-20-1, the UKF's process model), the command-response "
                    "model and the physics baseline on the attack-free rows of TRACE... (rows with attack == 1 "
                    "are left out), calibrate every test's threshold on the attack-free data (robust profile: "
                    "cross-fitted, i.e. also checked on folds the fold model did not see), and write MODEL. "
                    "Give at least 30 min of varied attack-free driving, better an hour: the 1-per-hour target "
                    "needs the rare excursions of normal driving.")
    p.add_argument("traces", nargs="+", metavar="TRACE", help="training traces (CSV or Parquet)")
    p.add_argument("-o", "--output", required=True, metavar="MODEL", help="model file to write (e.g. model.vids)")
    p.add_argument("--profile", default="robust", choices=["robust", "paper"],
                   help="settings profile: robust (the default: innovation gating, Page, command-response and "
                        "kinematic tests, cross-fitted thresholds) or paper (the paper's settings exactly); the "
                        "options below override it")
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
    p.add_argument("--max-gap", type=float, default=None, metavar="S",
                   help="longest interval bridged by predict-only steps (default 1 s; longer ones re-initialise)")
    p.add_argument("--adapt-learning-rate", type=float, default=None, metavar="LR",
                   help="online adaptation rate of the MLP (paper 1e-3, robust 1e-4; 0 = frozen)")
    p.add_argument("--cross-folds", type=int, default=None, metavar="K",
                   help="folds of the cross-fitted calibration: each fold model is trained on the other K-1 and "
                        "tested on its own (default 2; fewer where a fold would hold under 5 min of driving; 4 found "
                        "more blocked pedals and raised twice the false alarms on new cars, docs/results.md)")
    p.add_argument("--page-drift", type=float, default=None, metavar="NU",
                   help="drift of the Page CUSUM on the acceleration innovation, 0 = off (robust 0.2)")
    from vids.pipeline.profiles import PROFILES

    robust = PROFILES["robust"].settings
    for name, what in SWITCHES.items():
        p.add_argument("--" + name.replace("_", "-"), choices=["on", "off"], default=None,
                       help=what + (" (robust: on)" if robust.get(name) else " (robust: off)"))
    p.set_defaults(func=run)


#: attack-free training driving below which `vids train` warns (minutes)
MIN_MINUTES = 30.0
#: ... and below which it notes that more would help: on sixteen drawn cars, 1 h instead of 30 min gave
#: 2 false alarms in 16 h instead of 5, and 89.0 % of the actuator DoS pulses instead of 87.3 %
#: (docs/results.md, "Round 14")
GOOD_MINUTES = 60.0


def training_advice(minutes: float, target: str) -> str | None:
    """What ``vids train`` says of ``minutes`` of usable attack-free driving, calibrated for ``target``
    (``"1 false alarm(s)/h"``, ``"0.01 per sample"``): a warning below
    :data:`MIN_MINUTES`, a note below :data:`GOOD_MINUTES`, nothing from there on.

    >>> training_advice(75.0, "1 false alarm(s)/h") is None
    True
    >>> training_advice(40.0, "1 false alarm(s)/h").startswith("note: 40.0 min")
    True
    """
    if minutes < MIN_MINUTES:
        return (f"warning: only {minutes:.1f} min of usable attack-free driving; the thresholds are calibrated "
                f"for {target} but so little data under-samples the rare excursions of normal driving (one 10-min "
                f"drive gave 12-36 per hour on new drives); give at least {MIN_MINUTES:.0f} min of varied driving")
    if minutes < GOOD_MINUTES:
        return (f"note: {minutes:.1f} min of usable attack-free driving; on new cars {GOOD_MINUTES:.0f} min instead "
                f"of 30 gave fewer false alarms on new drives and found more blocked-pedal attacks "
                f"(docs/results.md, \"Round 14\")")
    return None


#: above this sample rate `vids train` warns when the detector runs at the traces' own rate (``native_max_hz``
#: turned off): its per-sample settings were measured at 10-20 Hz and lose detections and gain false alarms
#: at 50 Hz (docs/results.md, "Round 10")
MAX_TESTED_RATE_HZ = 25.0


def run(args: argparse.Namespace) -> int:
    from vids.pipeline.training import train

    config = {k: v for k, v in (("epochs", args.epochs), ("window", args.window),
                                ("false_alarm_rate", args.false_alarm_rate),
                                ("false_alarms_per_hour", args.false_alarms_per_hour),
                                ("gamma", args.gamma), ("gate", args.gate), ("max_gap", args.max_gap),
                                ("adapt_learning_rate", args.adapt_learning_rate), ("page_drift", args.page_drift),
                                ("cross_folds", args.cross_folds))
              if v is not None}
    for key in SWITCHES:
        if getattr(args, key) is not None:
            config[key] = getattr(args, key) == "on"
    model = train(args.traces, seed=args.seed, progress=True, profile=args.profile, **config)
    model.save(args.output)
    tr = model.training
    minutes = (tr["samples"] + tr["validation_samples"]) * model.sample_interval / 60.0
    d = model.detector
    target = (f"{d.false_alarm_rate:g} per sample" if d.false_alarm_rate is not None
              else f"{d.false_alarms_per_hour:g} false alarm(s)/h")
    advice = training_advice(minutes, target)
    if advice:
        print(f"vids train: {advice}", file=sys.stderr)
    for line in tr.get("coverage", {}).get("gaps", []):  # where the models extrapolate (vids.model.coverage)
        print(f"vids train: warning: {line}", file=sys.stderr)
    if model.profile == "robust" and model.sample_rate > MAX_TESTED_RATE_HZ * 1.01:
        print(f"vids train: warning: the detector runs at the traces' {model.sample_rate:.4g} Hz; it holds its "
              f"targets at 10-20 Hz, and at 50 Hz it found fewer blocked-pedal attacks and raised more "
              f"false alarms on new cars (docs/results.md, \"Round 10\"); leave native_max_hz at its default "
              f"or resample the traces to 20 Hz (vids ingest --rate 20)", file=sys.stderr)
    if model.decimation > 1:
        print(f"vids train: the traces are sampled at {model.input_rate:.4g} Hz; the detector runs on "
              f"one sample in {model.decimation} ({model.sample_rate:.4g} Hz), the rate its settings were "
              "measured at (docs/results.md, \"Round 12\")", file=sys.stderr)
    print(f"profile {model.profile}: trained on {tr['samples']} samples; MLP {'stopped early' if tr['stopped_early'] else 'ran to the cap'} "
          f"at epoch {tr['epochs_run']} (best {tr['best_epoch']}); thresholds t1: "
          + ", ".join(f"{m} {model.threshold(m):.4g}" for m in model.methods)
          + f" (calibrated for {target}; gamma {d.gamma:g}, window {d.window}, "
            f"gate {model.gating.describe()}); wrote {args.output}",
          file=sys.stdout)
    return 0
