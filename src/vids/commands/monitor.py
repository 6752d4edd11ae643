"""``vids monitor``: watch a live CAN bus and report alarms as JSON lines."""

from __future__ import annotations

import argparse
import sys

from vids.can.cars import CARS

DESCRIPTION = """\
Decode frames as they arrive on a python-can bus, hold the latest value of each
mapped signal, and step the detector at the model's trace rate on the frames' own
timestamps (the same zero-order hold as 'vids ingest-can', so live verdicts equal
'vids detect' on the ingest of the same frames). Alarms are printed, or written
with --log, as one JSON object per line:
  {{"t": ..., "t_log": ..., "alarm": 1, "s1": ..., "s2": ..., "r_speed": ..., ...}}
('t' counts from the first sample, 't_log' is the bus clock).

Any python-can interface works by configuration, e.g. on Linux
  vids monitor --model model.vids --bus socketcan --channel can0 --car toyota-rav4-2017
Built-in cars: {cars}.
"""


def register(subparsers, name: str) -> None:
    p = subparsers.add_parser(
        name,
        help="watch a live CAN bus and report alarms (JSON lines)",
        description=DESCRIPTION.format(cars=", ".join(CARS)),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--model", required=True, metavar="MODEL", help="model file written by 'vids train'")
    p.add_argument("--bus", required=True, metavar="INTERFACE", help="python-can interface: socketcan, virtual, pcan, ...")
    p.add_argument("--channel", required=True, metavar="CH", help="bus channel, e.g. can0")
    p.add_argument("--bitrate", type=int, metavar="BPS", help="bit rate, for interfaces that set it")
    p.add_argument("--car", metavar="NAME", help=f"built-in car: {', '.join(CARS)}")
    p.add_argument("--dbc", metavar="FILE", help="DBC file or opendbc:NAME (overrides the car's)")
    p.add_argument("--mapping", metavar="FILE", help="TOML signal mapping (overrides the car's)")
    p.add_argument("--log", metavar="ALARMS.jsonl", help="write the JSON lines here instead of stdout")
    p.add_argument("--all", action="store_true", help="write every verdict, not only alarms")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: until Ctrl-C)")
    p.add_argument("--method", default="ukf-mlp", choices=["ukf-mlp", "kf-physics"], help="detection method")
    p.add_argument("--threshold", type=float, metavar="T", help="threshold t1 (default: the calibrated one)")
    p.set_defaults(func=run)


def run(args) -> int:
    import contextlib
    import json

    from vids.can.ingest import resolve_setup
    from vids.can.live import LiveDecoder, monitor_bus, open_bus, verdict_record
    from vids.errors import VidsError
    from vids import load_model

    if args.car is None and args.mapping is None:
        raise VidsError("give --car NAME or --mapping FILE")
    if args.duration is not None and not args.duration > 0:
        raise VidsError(f"--duration must be > 0 s, not {args.duration}")
    model = load_model(args.model)
    live = LiveDecoder(resolve_setup(args.car, args.dbc, args.mapping), rate_hz=model.sample_rate)
    monitor = model.monitor(method=args.method, threshold=args.threshold)
    extra = {} if args.bitrate is None else {"bitrate": args.bitrate}
    bus = open_bus(args.bus, args.channel, **extra)
    with contextlib.ExitStack() as stack:
        stack.callback(bus.shutdown)
        try:
            out = stack.enter_context(open(args.log, "w", encoding="utf-8")) if args.log else sys.stdout
        except OSError as exc:
            raise VidsError(f"{args.log}: cannot write the alarm log ({exc.strerror})") from None

        def on_verdict(sample, verdict):
            if args.all or verdict.alarm:
                out.write(json.dumps(verdict_record(sample, verdict, live.t_start)) + "\n")
                out.flush()

        sys.stderr.write(f"monitoring {args.bus}:{args.channel} at {model.sample_rate:g} Hz "
                         f"({'Ctrl-C to stop' if args.duration is None else f'{args.duration:g} s'}) ...\n")
        report = monitor_bus(bus, live, monitor, on_verdict, duration=args.duration)
    k = report.live.kinds
    sys.stderr.write(
        f"monitor: {report.live.frames} frames (decoded {k.get('decoded', 0)}, unknown id {k.get('unknown_id', 0)}, "
        f"undecodable {k.get('undecodable', 0)}, checksum failed {k.get('checksum_failed', 0)}), "
        f"{report.verdicts} samples, {report.alarms} alarms; stopped by {report.live.stopped_by}\n"
    )
    return 0
