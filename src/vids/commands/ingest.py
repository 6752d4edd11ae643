"""``vids ingest``: a decoded-signal log (CSV, Parquet, MF4) through a mapping into a trace."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DESCRIPTION = """\
Read a log of decoded signals (one column per signal: CSV of any separator and
encoding, gzip-compressed too; Parquet; MF4) and write a trace (CSV or Parquet) in
the trace's units. A mapping (TOML) names the time column and, per trace channel,
the log's column and its unit, scale, sign, offset and clip (an example:
`vids ingest --mapping bmw-i3 --show-mapping`).
The log's own rate (5..100 Hz) is kept; --rate HZ puts the trace on a uniform grid,
each sample holding the latest row at or before its time (never a later one).
Raw CAN logs: use `vids ingest-can`.

Built-in mappings (--mapping NAME): {builtins}.
"""


def register(subparsers, name: str) -> None:
    from vids.ingest import builtin_mappings

    p = subparsers.add_parser(
        name,
        help="convert a decoded-signal log (CSV, Parquet, MF4) into a trace",
        description=DESCRIPTION.format(builtins=", ".join(builtin_mappings())),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("log", metavar="LOG", nargs="?", help="the log file (.csv, .csv.gz, .parquet, .mf4, ...)")
    p.add_argument("--mapping", metavar="NAME|FILE.toml", help="built-in mapping name or TOML mapping file")
    p.add_argument("-o", "--output", metavar="TRACE", help="trace to write (.csv or .parquet)")
    p.add_argument("--rate", metavar="HZ", help="resample onto a uniform grid of this rate (5..100 Hz)")
    p.add_argument("--show-mapping", action="store_true", help="print the mapping's TOML and exit")
    p.set_defaults(func=run)


def run(args) -> int:
    from vids.errors import InputError, VidsError
    from vids.ingest import ingest_log, mapping_text, resolve_mapping
    from vids.trace.io import CSV_SUFFIXES, PARQUET_SUFFIXES, write_table

    if args.mapping is None:
        raise VidsError("give --mapping NAME or --mapping FILE.toml")
    if args.show_mapping:
        resolve_mapping(args.mapping)  # check it first
        sys.stdout.write(mapping_text(args.mapping))
        return 0
    if not args.log:
        raise VidsError("give the log to read (LOG)")
    if not args.output:
        raise VidsError("give the output trace with -o TRACE")
    if Path(args.output).suffix.lower() not in CSV_SUFFIXES | PARQUET_SUFFIXES:
        raise InputError("unknown trace format: use .csv or .parquet", file=args.output)
    result = ingest_log(args.log, args.mapping, rate=args.rate, progress=True)  # a bar on a terminal only
    write_table(result.trace, args.output)
    sys.stderr.write(f"{result.report.summary()}; wrote {args.output}\n")
    return 0
