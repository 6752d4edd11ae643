"""Training speed: the paper's MLP configuration on 36,000 samples (target <= 15 s).

Run: ``.venv/bin/python benchmarks/bench_train.py``.  Reports the full
``vids.train`` (features, MLP with early stopping, yaw/physics fits, noise,
threshold calibration of both methods) and the MLP alone for the full 1000
epochs with early stopping off (the worst case).  numba compilation is excluded
(one warm-up run first).  Reference: the paper-style PyTorch ``DataLoader``
loop takes ~750 s on this machine (issue 3).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


SCENARIOS = ("urban", "suburban", "highway", "mixed")


def drives(total_s: float, seed: int = 0):
    """Attack-free simulated drives totalling ``total_s`` seconds at 20 Hz (four scenarios)."""
    from vids.simulate import simulate

    each = total_s / len(SCENARIOS)
    return [simulate(s, duration=each, seed=seed + i) for i, s in enumerate(SCENARIOS)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=36_000)
    args = ap.parse_args()

    from vids.model.features import Normaliser, supervised_pairs
    from vids.model.mlp import MlpConfig, fit_mlp
    from vids.pipeline.training import train

    traces = drives(args.samples / 20.0)
    n = sum(len(t) for t in traces)
    train(traces[:1], seed=0, epochs=2)  # compile
    for profile in ("paper", "robust"):
        t0 = time.perf_counter()
        model = train(traces, seed=0, profile=profile)
        full = time.perf_counter() - t0
        tr = model.training
        print(f"vids.train (profile {profile}) on {n} samples ({tr['samples']} train / {tr['validation_samples']} "
              f"validation pairs): {full:.2f} s; MLP {tr['epochs_run']} epochs (best {tr['best_epoch']}, "
              f"{'early stop' if tr['stopped_early'] else 'cap'}) {tr['train_seconds']:.2f} s; calibration on "
              f"{tr['calibration_samples']} samples: t1 " + ", ".join(f"{m} {model.threshold(m):.3g}" for m in model.methods))

    pairs = [supervised_pairs(t, 0.05, 1) for t in traces]
    x = np.concatenate([p.inputs for p in pairs])
    y = np.concatenate([p.targets for p in pairs])
    nz = Normaliser.fit(x, y)
    cut = int(0.8 * len(x))
    cfg = MlpConfig(max_epochs=1000, patience=10**9)
    t0 = time.perf_counter()
    fit = fit_mlp(nz.inputs(x[:cut]), nz.target(y[:cut]), nz.inputs(x[cut:]), nz.target(y[cut:]),
                  np.random.default_rng(0), cfg)
    worst = time.perf_counter() - t0
    print(f"MLP 5-20-1, Adam lr 1e-3, batch 64, 1000 epochs (no early stop) on {cut} samples: {worst:.2f} s "
          f"({1000 * worst / fit.report.epochs_run:.2f} ms/epoch); target <= 15 s; PyTorch reference ~750 s "
          f"(x{750 / worst:.0f})")


if __name__ == "__main__":
    main()
