"""``vids ingest-can``: a CAN log through a DBC and a mapping into a trace."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vids.can.cars import CARS
from vids.can.logs import FORMATS

DESCRIPTION = """\
Read a CAN log with python-can, decode it with cantools through a DBC, and write a
trace (CSV or Parquet) on a uniform grid. Each grid sample holds the latest value
received at or before its time (zero-order hold, never a later frame).
Undecodable frames, unknown IDs and checksum failures are counted, not fatal.

Log formats: {formats}; any of them gzip-compressed (.log.gz).

Built-in cars (--car): {cars}.
The first was checked against comma's own decodes of a real drive; the others share
its opendbc database (toyota_new_mc_pt) and mapping, unchecked.
"""


def register(subparsers, name: str) -> None:
    p = subparsers.add_parser(
        name,
        help="decode a CAN log (candump, ASC, BLF, TRC, MF4) into a trace",
        description=DESCRIPTION.format(
            formats=", ".join(f"{k} ({v})" for k, v in FORMATS.items()), cars=", ".join(CARS)
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("log", metavar="LOG", nargs="?", help="the CAN log file")
    p.add_argument("-o", "--output", metavar="TRACE", help="trace to write (.csv or .parquet)")
    p.add_argument("--car", metavar="NAME", help=f"built-in car: {', '.join(CARS)}")
    p.add_argument("--dbc", metavar="FILE", help="DBC file, or opendbc:NAME (e.g. opendbc:toyota_new_mc_pt)")
    p.add_argument("--mapping", metavar="FILE", help="TOML mapping of messages/signals to trace columns (see docs/real-data.md)")
    p.add_argument("--rate", type=float, default=20.0, metavar="HZ", help="grid rate in Hz (default 20)")
    p.add_argument("--channel", metavar="CH", help="keep only frames of this channel (default: the mapping's; 'any' keeps all)")
    p.add_argument("--report", metavar="JSON", help="also write the ingest report as JSON")
    p.add_argument("--show-mapping", action="store_true", help="print the mapping in use as TOML and exit")
    p.set_defaults(func=run)


def run(args) -> int:
    from vids.can.ingest import check_rate, ingest_frames, resolve_setup
    from vids.can.logs import read_frames
    from vids.can.mapping import format_mapping
    from vids.errors import InputError, VidsError
    from vids.trace.io import CSV_SUFFIXES, PARQUET_SUFFIXES, atomic_path, write_table

    if args.car is None and args.mapping is None:
        raise VidsError("give --car NAME or --mapping FILE (with --dbc FILE unless the mapping names its DBC)")
    setup = resolve_setup(args.car, args.dbc, args.mapping)
    if args.show_mapping:
        sys.stdout.write(format_mapping(setup.mapping))
        return 0
    if not args.log:
        raise VidsError("give the CAN log to read (LOG)")
    if not args.output:
        raise VidsError("give the output trace with -o TRACE")
    if Path(args.output).suffix.lower() not in CSV_SUFFIXES | PARQUET_SUFFIXES:
        raise InputError("unknown trace format: use .csv or .parquet", file=args.output)
    rate = check_rate(args.rate)
    channel = "mapping" if args.channel is None else (None if args.channel == "any" else args.channel)
    frames = read_frames(args.log)
    sys.stderr.write(f"reading {args.log} ...\n")
    result = ingest_frames(frames, setup, rate, channel=channel, source=args.log)
    write_table(result.trace, args.output)
    if args.report:
        with atomic_path(args.report) as tmp:
            tmp.write_text(result.report.to_json() + "\n", encoding="utf-8")
    sys.stderr.write(result.report.summary() + "\n")
    sys.stderr.write(f"wrote {args.output} ({len(result.trace)} samples)\n")
    return 0
