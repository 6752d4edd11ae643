"""``vids report --model MODEL TRACE -o REPORT.html``: one self-contained page per drive."""

from __future__ import annotations

import argparse

SUFFIXES = {".html", ".htm"}


def register(subparsers, name: str) -> None:
    p = subparsers.add_parser(
        name, help="write a self-contained HTML page of one drive for an analyst",
        description="Run MODEL over TRACE and write one HTML page (it opens offline: the plotting library is "
                    "inlined) with the commands and readings over time, what the model expected, the residuals, "
                    "each test's statistic against its threshold, alarms and attack truth (when the trace has an "
                    "attack column) shaded, the suspect channel, and a table of incidents. Zoom and pan are "
                    "shared by all rows; clicking an incident zooms to it.")
    p.add_argument("trace", metavar="TRACE", help="trace to check (CSV or Parquet)")
    p.add_argument("--model", required=True, metavar="MODEL", help="model file written by 'vids train'")
    p.add_argument("-o", "--output", required=True, metavar="REPORT.html", help="page to write")
    p.add_argument("--method", default="ukf-mlp", choices=["ukf-mlp", "kf-physics"],
                   help="ukf-mlp (the paper's method, default) or kf-physics (the baseline)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    import vids
    from vids.commands.detect import summary
    from vids.errors import SpecError
    from vids.report.html import Thresholds, incidents, write_report

    out = Path(args.output)
    if out.suffix.lower() not in SUFFIXES:  # before the (long) detection
        raise SpecError(f"{out}: a report is an HTML page: name it with .html, not {out.suffix or '(no extension)'!r}")
    model = vids.load_model(args.model)
    trace = vids.read_trace(args.trace)
    model.prepare(trace, args.trace)  # rate and channels, before any work
    print(f"detecting with {args.method} over {len(trace)} samples ...", file=sys.stderr, flush=True)
    verdicts = model.detect(trace, method=args.method)
    th = Thresholds.of(model, args.method)
    t = trace["t"]
    meta = {
        "trace": args.trace,
        "model": f"{args.model} (profile {model.profile}, trained at {model.input_rate:g} Hz)",
        "method": args.method,
        "drive": f"{len(trace)} samples, {t.iloc[-1] - t.iloc[0]:.1f} s (t {t.iloc[0]:g} to {t.iloc[-1]:g} s)",
        "thresholds": ", ".join(f"{k} {v:.4g}" for k, v in vars(th).items() if v != float("inf")),
        "summary": summary(verdicts),
    }
    size = write_report(out, trace, verdicts, th, title=f"vids report: {Path(args.trace).name}", meta=meta)
    print(f"{summary(verdicts)}; {len(incidents(verdicts, th))} incidents; wrote {out} ({size / 1e6:.2f} MB)")
    return 0
