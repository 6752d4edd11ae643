"""Fleet speed: the fleet kernel, ``vids fleet`` end to end, on Dask; each against the one-by-one loop.

Run: ``.venv/bin/python benchmarks/bench_fleet.py [kernel|e2e|all] [--vehicles 200] [--minutes 5]``.
Measures (numba compilation excluded: a warm-up call first, later processes load the cache)

* ``kernel``: the monitor kernel of 1, 10, 100, 1000 vehicles (50 s drives, 1000 samples
  each) run together by :func:`vids.fleet.kernel.run_fleet` (packing included), with 1 and
  with all threads, against a Python loop of :func:`vids.pipeline.kernel.run` over the same
  vehicles one by one (``--repeats N``: and every one of N runs of the 1,000-vehicle call, 1 and all
  threads); then the whole verdicts of 100 vehicles, :func:`vids.fleet.detect_fleet` against a loop of
  ``model.detect``;
* ``e2e``: ``VEHICLES`` Parquet traces of ``MINUTES`` min (copies of 20 distinct simulated
  drives: simulating 200 distinct 5-min drives would take 4 min here) through

  - the loop: ``model.detect(path)`` and one Parquet verdict file per vehicle,
  - :func:`vids.fleet.detect_dataset` in this process (``vids fleet``),
  - the same on a ``LocalCluster`` of 1 and of 2 worker processes (cluster start included),

  each in a fresh process, reporting wall time and peak resident memory (``ru_maxrss`` and
  ``VmHWM`` of the driver process, ``VmHWM`` of each Dask worker: ``ru_maxrss`` carries a
  parent's peak across ``exec``, so the driver is started through ``sh`` and the workers, which
  Dask forks from the driver, are read through ``/proc``).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()


def _model(profile: str):
    import vids
    from vids.simulate import simulate

    return vids.train([simulate("mixed", duration=300, seed=1)], epochs=50, profile=profile)


def _pool(model, n: int, seconds: float):
    from vids.simulate import simulate
    from vids.trace import validate_trace

    return [model.prepare(validate_trace(simulate("mixed", duration=seconds, seed=100 + i))) for i in range(n)]


def _best(fn, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_kernel(profile: str, repeats: int = 0) -> None:
    import numba

    from vids.fleet import detect_fleet
    from vids.fleet.kernel import FleetState, offsets, run_fleet
    from vids.pipeline import kernel as K
    from vids.pipeline.model import trace_samples

    model = _model(profile)
    pool = _pool(model, 10, 50.0)
    cfg, mats = model.kernel_config()
    samples = [trace_samples(tr) for tr in pool]
    cores = numba.get_num_threads()
    print(f"kernel, profile {model.profile}, {len(samples[0])} samples per vehicle, {cores} numba threads")
    print("| vehicles | one by one (K.run loop) | fleet, 1 thread | fleet, all threads | speed-up |")
    print("|---|---|---|---|---|")
    for n in (1, 10, 100, 1000):
        mine = [samples[i % len(samples)] for i in range(n)]
        total = sum(len(s) for s in mine)

        def loop():
            for s in mine:
                K.run(*model.new_state().arrays(), cfg, mats, s, np.empty((len(s), K.OUT_SIZE)))

        def fleet(threads):
            state = FleetState.pack([model.new_state() for _ in mine], [cfg] * n, [mats] * n)
            run_fleet(state, np.concatenate(mine), offsets([len(s) for s in mine]), threads)

        fleet(None)  # compile or load the cache
        rep = 5 if n < 100 else 2
        a, b, c = _best(loop, rep), _best(lambda: fleet(1), rep), _best(lambda: fleet(None), rep)
        rate = lambda s: f"{total / s / 1e6:.3g} M/s"  # noqa: E731
        print(f"| {n} | {rate(a)} | {rate(b)} | {rate(c)} | x{a / c:.2f} |")
    if repeats:  # the machine's speed drifts: every run of the 1,000-vehicle call, not only the best
        mine = [samples[i % len(samples)] for i in range(1000)]
        flat, at = np.concatenate(mine), offsets([len(s) for s in mine])
        runs = {1: [], None: []}
        for _ in range(repeats):
            for threads in runs:
                state = FleetState.pack([model.new_state() for _ in mine], [cfg] * 1000, [mats] * 1000)
                t0 = time.perf_counter()
                run_fleet(state, flat, at, threads)
                runs[threads].append(len(flat) / (time.perf_counter() - t0) / 1e6)
        for threads, rates in runs.items():
            print(f"1000 vehicles, {threads or cores} thread(s), {repeats} runs: "
                  f"{', '.join(f'{r:.2f}' for r in rates)} M/s (median {np.median(rates):.2f})")
    traces = [pool[i % len(pool)] for i in range(100)]
    detect_fleet([(model, traces[0])])
    a = _best(lambda: [model.detect(tr) for tr in traces], 2)
    b = _best(lambda: detect_fleet([(model, tr) for tr in traces]), 2)
    n = sum(len(t) for t in traces)
    print(f"whole verdicts, 100 vehicles ({n} samples): model.detect loop {a:.2f} s ({n / a / 1e6:.3g} M/s), "
          f"detect_fleet {b:.2f} s ({n / b / 1e6:.3g} M/s): x{a / b:.2f}")


def _make_traces(folder: Path, vehicles: int, minutes: float, profile: str) -> Path:
    from vids.simulate import simulate
    from vids.trace import write_trace

    folder.mkdir(parents=True, exist_ok=True)
    distinct = min(20, vehicles)
    for i in range(distinct):
        write_trace(simulate("mixed", duration=60.0 * minutes, seed=500 + i), folder / f"src{i}.parquet")
    for v in range(vehicles):
        shutil.copyfile(folder / f"src{v % distinct}.parquet", folder / f"car{v:05d}.parquet")
    for i in range(distinct):
        (folder / f"src{i}.parquet").unlink()
    model = _model(profile)
    model.save(folder.parent / "model.vids")
    return folder.parent / "model.vids"


def _maxrss_mib(who) -> float:
    return resource.getrusage(who).ru_maxrss / 1024.0


def _hwm_mib() -> float:
    """This process's peak resident set (Linux ``VmHWM``): unlike ``ru_maxrss`` it starts afresh at
    ``exec``, so a worker that its parent forked does not report the parent's peak."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def one(config: str, traces: str, model_path: str, out: str, batch: int) -> dict:
    """Run one configuration in this (fresh) process; wall time and peak memory."""
    import pandas as pd

    from vids.fleet import detect_dataset
    from vids.pipeline.modelfile import load_model
    from vids.simulate import simulate

    model = load_model(model_path)
    model.detect(simulate("urban", duration=5, seed=0))  # load the numba cache (not timed)
    from vids.fleet import detect_fleet

    detect_fleet([(model, simulate("urban", duration=5, seed=0))])
    files = sorted(Path(traces).glob("*.parquet"))
    workers: list = []
    wall = None
    t0 = time.perf_counter()
    if config == "loop":
        os.makedirs(out, exist_ok=True)
        for f in files:
            model.detect(f).to_parquet(Path(out) / f"{f.stem}.parquet", index=False)
    elif config == "fleet":
        detect_dataset(model_path, [traces], out, batch=batch)
    else:
        import logging

        from distributed import Client, LocalCluster

        n = int(config.split(":")[1])
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                          silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
            detect_dataset(model_path, [traces], out, batch=batch, dask=cluster.scheduler_address,
                           threads=max(1, (os.cpu_count() or 1) // n))
            wall = time.perf_counter() - t0
            workers = sorted(client.run(_hwm_mib).values())
    if wall is None:
        wall = time.perf_counter() - t0
    samples = sum(pd.read_parquet(f, columns=["t"]).shape[0] for f in files[:1]) * len(files)
    return {"config": config, "wall_s": wall, "samples": samples, "vehicles": len(files),
            "maxrss_mib": _maxrss_mib(resource.RUSAGE_SELF), "hwm_mib": _hwm_mib(), "workers_hwm_mib": workers}


def bench_e2e(vehicles: int, minutes: float, profile: str, batch: int) -> None:
    work = Path(tempfile.mkdtemp(prefix="vids-bench-fleet-"))
    try:
        t0 = time.perf_counter()
        model_path = _make_traces(work / "traces", vehicles, minutes, profile)
        print(f"e2e: {vehicles} vehicles x {minutes:g} min Parquet traces (made in {time.perf_counter() - t0:.0f} s), "
              f"profile {profile}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
        rows = []
        for config, size in (("loop", 0), ("fleet", 256), ("fleet", batch), ("local:1", batch), ("local:2", batch)):
            out = work / f"out-{config.replace(':', '')}"
            # through sh, not exec'd (the trailing ": "): ru_maxrss survives exec, so a child of this (large)
            # process would report this process's peak; sh's child starts from sh's few MiB
            cmd = " ".join(shlex.quote(a) for a in (sys.executable, str(HERE), "_one", config, str(work / "traces"),
                                                    str(model_path), str(out), "--batch", str(max(size, 1))))
            res = subprocess.run(["/bin/sh", "-c", cmd + "; :"], capture_output=True, text=True, check=True)
            rows.append(json.loads(res.stdout.strip().splitlines()[-1]) | {"batch": size})
            shutil.rmtree(out, ignore_errors=True)
        base = rows[0]["wall_s"]
        print("| run | wall | vehicle-samples/s | vs loop | peak RSS: ru_maxrss (VmHWM) of the driver; workers' VmHWM |")
        print("|---|---|---|---|---|")
        for r in rows:
            mem = f"{r['maxrss_mib']:.0f} ({r['hwm_mib']:.0f}) MiB"
            if r["workers_hwm_mib"]:
                mem += "; " + ", ".join(f"{m:.0f}" for m in r["workers_hwm_mib"]) + " MiB"
            name = r["config"] + (f", batch {r['batch']}" if r["batch"] else "")
            print(f"| {name} | {r['wall_s']:.1f} s | {r['samples'] / r['wall_s'] / 1e6:.3g} M/s "
                  f"| x{base / r['wall_s']:.2f} | {mem} |")
        print(f"load average after: {os.getloadavg()[0]:.2f}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("what", nargs="?", default="all", choices=["kernel", "e2e", "all", "_one"])
    p.add_argument("args", nargs="*")
    p.add_argument("--vehicles", type=int, default=200)
    p.add_argument("--minutes", type=float, default=5.0)
    p.add_argument("--batch", type=int, default=50, help="batch of the Dask runs and the second in-process run")
    p.add_argument("--profile", default="robust", choices=["paper", "robust"])
    p.add_argument("--repeats", type=int, default=0,
                   help="kernel: also time the 1,000-vehicle call this many times")
    a = p.parse_args()
    if a.what == "_one":
        print(json.dumps(one(*a.args, batch=a.batch)))
        return
    if a.what in ("kernel", "all"):
        bench_kernel(a.profile, a.repeats)
    if a.what in ("e2e", "all"):
        bench_e2e(a.vehicles, a.minutes, a.profile, a.batch)


if __name__ == "__main__":
    main()
