"""``vids fleet --model MODEL INPUT... -o OUTDIR [--dask local:N | --dask ADDRESS]``: many vehicles at once."""

from __future__ import annotations

import argparse
import sys

from vids.progress import progress_bar


def register(subparsers, name: str) -> None:
    p = subparsers.add_parser(
        name, help="run the detector over many vehicles' traces into one Parquet dataset",
        description="Run the detector over every vehicle of INPUT... (trace files, or directories of "
                    ".csv/.parquet traces; a vehicle is named by its trace file's stem), many vehicles "
                    "at once, and write OUTDIR: a Parquet dataset of verdict rows with a 'vehicle' column "
                    "(pandas.read_parquet(OUTDIR) reads it whole) and OUTDIR/_summary.csv (vehicle, trace, "
                    "part, samples, alarms, incidents, error). A vehicle whose trace or model is bad is "
                    "reported (stderr and summary) and the others go on; exit status 2 when any failed.")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="trace files or directories of traces")
    p.add_argument("--model", required=True, metavar="MODEL",
                   help="a model file for every vehicle, or a directory of <vehicle>.vids model files")
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR",
                   help="dataset directory to write (new, empty, or a previous fleet output, which is replaced)")
    p.add_argument("--dask", default=None, metavar="local:N|ADDRESS",
                   help="run the batches on Dask: local:N starts a local cluster of N worker processes; "
                        "an address (tcp://host:8786) joins a running scheduler whose workers see the same paths")
    p.add_argument("--batch", type=int, default=256, metavar="N",
                   help="vehicles per batch (default 256); one batch per worker is in memory at a time")
    p.add_argument("--threads", type=int, default=None, metavar="N",
                   help="kernel threads per process (default: all cores; with local:N, the cores divided by N)")
    p.add_argument("--method", default="ukf-mlp", choices=["ukf-mlp", "kf-physics"],
                   help="ukf-mlp (the paper's method, default) or kf-physics (the baseline)")
    p.add_argument("--threshold", type=float, default=None, metavar="T",
                   help="threshold t1 for every vehicle (default: each model's calibrated one)")
    p.add_argument("--no-adapt", action="store_true", help="freeze the MLP (no online adaptation)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vids.errors import SpecError
    from vids.fleet.run import Settings, detect_dataset

    if args.threads is not None and args.threads < 1:
        raise SpecError(f"--threads must be >= 1, got {args.threads}")
    settings = Settings(args.method, args.threshold, False if args.no_adapt else None)
    report = BatchReport()
    try:
        summary = detect_dataset(args.model, args.inputs, args.output, batch=args.batch, dask=args.dask,
                                 settings=settings, threads=args.threads, progress=report)
    finally:
        report.close()
    failed = int((summary["error"] != "").sum())
    ok = summary[summary["error"] == ""]
    print(f"vehicles {len(summary)} ({failed} failed), samples {int(ok['samples'].sum())}, "
          f"alarms {int(ok['alarms'].sum())}, incidents {int(ok['incidents'].sum())}; wrote {args.output}")
    return 2 if failed else 0


def batch_line(done: int, total: int, vehicles: int) -> str:
    """The stderr line after a batch when no progress bar is shown.

    >>> batch_line(2, 3, 1)
    'batch 2/3 done (1 vehicle so far)'
    """
    return f"batch {done}/{total} done ({vehicles} vehicle{'' if vehicles == 1 else 's'} so far)"


class BatchReport:
    """The ``progress`` callback of :func:`vids.fleet.run.detect_dataset` for the command.

    Every failed vehicle gets an error line on stderr.  On a terminal a bar counts the
    batches (and the vehicles done); elsewhere (a pipe, a log) one :func:`batch_line` per
    batch, as without the bar.  ``enabled`` forces the bar on or off (default: a terminal).

    >>> report = BatchReport(enabled=False)
    >>> report(0, 2, [])
    >>> report(1, 2, [{"vehicle": "a", "error": ""}])  # stderr: batch 1/2 done (1 vehicle so far)
    >>> report.vehicles
    1
    >>> report.close()
    """

    def __init__(self, enabled: bool | None = None):
        self.enabled = enabled
        self.vehicles = 0
        self.bar = None

    def __call__(self, done: int, total: int, rows: list) -> None:
        if self.bar is None:
            self.bar = progress_bar(total, "fleet", self.enabled, unit="batch")
        for r in rows:
            if r["error"]:
                self.say(f"vids fleet: error: vehicle {r['vehicle']}: {r['error']}")
        if done == 0:
            return
        self.vehicles += len(rows)
        if self.bar.disable:
            self.say(batch_line(done, total, self.vehicles))
        else:
            self.bar.set_postfix_str(f"{self.vehicles} vehicles", refresh=False)
            self.bar.update(1)

    def say(self, line: str) -> None:
        """A line on stderr (above the bar, when there is one)."""
        if self.bar is not None and not self.bar.disable:
            self.bar.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr, flush=True)

    def close(self) -> None:
        """Clear the bar (if any)."""
        if self.bar is not None:
            self.bar.close()
