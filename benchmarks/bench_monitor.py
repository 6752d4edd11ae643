"""Monitor and detect speed (targets: step <= 20 us with adaptation; detect <= 5 us per sample).

Run: ``.venv/bin/python benchmarks/bench_monitor.py``.  Measures

* ``Monitor.step(dict)`` called from a Python loop, UKF-MLP with online
  adaptation (the full per-sample work: UKF predict/update with the MLP in the
  transition, one Adam step, window CUSUM), and the KF baseline;
* ``Model.detect`` over a 100,000-sample trace (whole loop in numba);
* a reference in the same run: filterpy's ``UnscentedKalmanFilter`` with a numpy
  MLP in ``fx`` plus one numpy backward pass and Adam step per sample (the
  issue's figure for filterpy + PyTorch MLP + PyTorch Adam is ~2,100 us).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd


SCENARIOS = ("urban", "suburban", "highway", "mixed")


def drives(total_s: float, seed: int = 0):
    """Attack-free simulated drives totalling ``total_s`` seconds at 20 Hz (four scenarios)."""
    from vids.simulate import simulate

    each = total_s / len(SCENARIOS)
    return [simulate(s, duration=each, seed=seed + i) for i, s in enumerate(SCENARIOS)]


def _reference(model, rows, n):
    """filterpy UKF + numpy MLP in fx + one numpy Adam step per sample."""
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    H, nz = model.hidden, model.normaliser
    th = model.theta.copy()
    w1, b1, w2, b2 = th[:5 * H].reshape(H, 5).copy(), th[5 * H:6 * H].copy(), th[6 * H:7 * H].copy(), th[7 * H:].copy()
    params = [w1, b1, w2, b2]
    m = [np.zeros_like(p) for p in params]
    v = [np.zeros_like(p) for p in params]
    ya = model.yaw

    def mlp(z):
        return float(w2 @ np.maximum(w1 @ z + b1, 0.0) + b2[0])

    def fx(x, dt, pedal, steer):
        z = (np.clip([pedal, steer, x[0], x[1], x[2]], nz.input_low, nz.input_high) - nz.input_mean) / nz.input_scale
        a = mlp(z) * nz.target_scale + nz.target_mean
        return np.array([x[0] + dt * x[2], ya.alpha * x[1] + ya.gain * x[0] * steer / (1 + ya.understeer * x[0] ** 2), a])

    fit = model.methods["ukf-mlp"]
    ukf = UnscentedKalmanFilter(3, 3, 0.05, hx=lambda x: x, fx=fx,
                                points=MerweScaledSigmaPoints(3, alpha=1.0, beta=2.0, kappa=0.0))
    ukf.Q, ukf.R, ukf.P = fit.process_noise, fit.measurement_noise, fit.initial_cov.copy()
    ukf.x = np.array([rows[0]["speed"], rows[0]["yaw_rate"], rows[0]["accel"]])
    prev = None
    t0 = time.perf_counter()
    for k, r in enumerate(rows[:n]):
        pedal = (r["throttle"] - r["brake"] + 1) / 2
        ukf.predict(pedal=pedal, steer=r["steer"])
        ukf.update(np.array([r["speed"], r["yaw_rate"], r["accel"]]))
        if prev is not None:  # one Adam step on (previous inputs, accel now)
            z = (np.clip(prev, nz.input_low, nz.input_high) - nz.input_mean) / nz.input_scale
            pre = w1 @ z + b1
            h = np.maximum(pre, 0.0)
            err = float(w2 @ h + b2[0]) - (r["accel"] - nz.target_mean) / nz.target_scale
            dh = 2 * err * w2 * (pre > 0)
            grads = [np.outer(dh, z), dh, 2 * err * h, np.array([2 * err])]
            lr = 1e-3 / (1 + np.exp(10 * np.linalg.norm(ukf.y)))
            for p, g, mm, vv in zip(params, grads, m, v):
                mm *= 0.9
                mm += 0.1 * g
                vv *= 0.999
                vv += 0.001 * g * g
                p -= lr * (mm / (1 - 0.9 ** k)) / (np.sqrt(vv / (1 - 0.999 ** k)) + 1e-8)
        prev = [pedal, r["steer"], r["speed"], r["yaw_rate"], r["accel"]]
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=50_000)
    ap.add_argument("--detect-samples", type=int, default=100_000)
    ap.add_argument("--reference-steps", type=int, default=2_000)
    ap.add_argument("--profile", action="append", choices=["paper", "robust"],
                    help="training profile(s) to time (default both; robust has innovation gating on)")
    args = ap.parse_args()

    from vids.pipeline.training import train

    train_drives = drives(1200.0)
    long = pd.concat(drives(args.detect_samples / 20.0, seed=100), ignore_index=True)
    long["t"] = np.arange(len(long)) * 0.05
    rows = long.iloc[: args.steps][["t", "throttle", "brake", "steer", "speed", "yaw_rate", "accel"]].to_dict("records")
    for profile in args.profile or ["paper", "robust"]:
        model = train(train_drives, seed=0, profile=profile)
        for method in ("ukf-mlp", "kf-physics"):
            model.detect(long.iloc[:100], method=method)  # compile
            mon = model.monitor(method=method)
            step = mon.step
            t0 = time.perf_counter()
            for r in rows:
                step(r)
            us = (time.perf_counter() - t0) / len(rows) * 1e6
            adapt = "with adaptation" if method == "ukf-mlp" else "no MLP to adapt"
            print(f"[{profile}, gate {model.gating.describe()}] monitor.step {method:10s} ({adapt}), Python loop "
                  f"over {len(rows)} dict samples: {us:.2f} us/sample")
        for method in ("ukf-mlp", "kf-physics"):
            t0 = time.perf_counter()
            v = model.detect(long, method=method)
            us = (time.perf_counter() - t0) / len(long) * 1e6
            print(f"[{profile}] detect {method:10s} over {len(long)} samples: {us:.2f} us/sample "
                  f"({len(long) / 20 / 3600:.2f} h of driving in {us * len(long) / 1e6:.2f} s; "
                  f"alarms {int(v.alarm.sum())}, gated samples {int((v.gated != 0).sum())})")
    ref = _reference(model, rows, args.reference_steps)
    mon = model.monitor()
    t0 = time.perf_counter()
    for r in rows[: args.reference_steps]:
        mon.step(r)
    ours = (time.perf_counter() - t0) / args.reference_steps * 1e6
    print(f"reference filterpy UKF + numpy MLP fx + numpy Adam step: {ref:.0f} us/sample; "
          f"ours {ours:.2f} us/sample (x{ref / ours:.0f}); issue's filterpy + PyTorch figure ~2100 us (x{2100 / ours:.0f})")


if __name__ == "__main__":
    main()
