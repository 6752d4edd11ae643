"""``vids monitor``: watch a live CAN bus, or replay a CAN log onto one, and report alarms as JSON lines."""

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
A bus on which no frame arrives for --idle-timeout seconds (default {idle:g}) is an
error (exit 2), not a quiet session.

--replay LOG plays a CAN log (any format 'vids ingest-can' reads) onto a python-can
virtual bus inside this process and monitors that bus live: the frames of the
mapping's channel, at --speed times their own pace (0 or 'max': as fast as the
monitor takes them), keeping their timestamps, e.g.
  vids monitor --model rav4.vids --replay src/vids/data/rav4/can.log.gz --car toyota-rav4-2017 --speed max
Built-in cars: {cars}.
"""

#: seconds without a frame before a live session stops with an error
IDLE_TIMEOUT_S = 10.0


def register(subparsers, name: str) -> None:
    p = subparsers.add_parser(
        name,
        help="watch a live CAN bus and report alarms (JSON lines)",
        description=DESCRIPTION.format(cars=", ".join(CARS), idle=IDLE_TIMEOUT_S),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--model", required=True, metavar="MODEL", help="model file written by 'vids train'")
    p.add_argument("--bus", metavar="INTERFACE",
                   help="python-can interface: socketcan, virtual, pcan, ... (not with --replay)")
    p.add_argument("--channel", metavar="CH", help="bus channel, e.g. can0 (not with --replay)")
    p.add_argument("--replay", metavar="LOG", help="play this CAN log onto an in-process virtual bus and monitor it")
    p.add_argument("--speed", metavar="X",
                   help="with --replay: X times the log's own pace (default 1); 0 or 'max': as fast as possible")
    p.add_argument("--idle-timeout", type=float, default=IDLE_TIMEOUT_S, metavar="S",
                   help="live bus: stop with an error after S s without a frame "
                        f"(default {IDLE_TIMEOUT_S:g}; 0: wait forever)")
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
    import threading
    from collections import Counter

    from vids.can.ingest import resolve_setup
    from vids.can.live import LiveDecoder, monitor_bus, open_bus, verdict_record
    from vids.can.replay import IdleWatch, Player, channel_frames, parse_speed, virtual_channel
    from vids.errors import VidsError
    from vids import load_model

    if args.car is None and args.mapping is None:
        raise VidsError("give --car NAME or --mapping FILE")
    if args.duration is not None and not args.duration > 0:
        raise VidsError(f"--duration must be > 0 s, not {args.duration}")
    if not args.idle_timeout >= 0:
        raise VidsError(f"--idle-timeout must be >= 0 s (0: wait forever), not {args.idle_timeout}")
    if args.replay is not None:
        if args.bus is not None or args.channel is not None:
            raise VidsError("--replay plays onto an in-process virtual bus: leave out --bus and --channel")
        speed = parse_speed("1" if args.speed is None else args.speed)
    else:
        if args.bus is None or args.channel is None:
            raise VidsError("give --bus INTERFACE and --channel CH (or --replay LOG)")
        if args.speed is not None:
            raise VidsError("--speed goes with --replay LOG")
    setup = resolve_setup(args.car, args.dbc, args.mapping)
    model = load_model(args.model)
    live = LiveDecoder(setup, rate_hz=model.input_rate)
    monitor = model.monitor(method=args.method, threshold=args.threshold)
    stop = threading.Event()
    player = watch = None
    with contextlib.ExitStack() as stack:
        if args.replay is not None:
            from vids.can.logs import read_frames

            frames = read_frames(args.replay)  # a missing or unreadable log fails here, in one line
            bus_name, log_channel, seen = virtual_channel(), setup.mapping.channel, Counter()
            bus = open_bus("virtual", bus_name)
            stack.callback(bus.shutdown)
            player = Player(channel_frames(frames, log_channel, seen), bus_name, speed,
                            backlog=getattr(getattr(bus, "queue", None), "qsize", None))
            stop = player.done
            where = f"replay of {args.replay}" + (f" (channel {log_channel})" if log_channel else "")
            pace = "as fast as possible" if speed == float("inf") else f"at {speed:g}x"
        else:
            extra = {} if args.bitrate is None else {"bitrate": args.bitrate}
            bus = open_bus(args.bus, args.channel, **extra)
            stack.callback(bus.shutdown)
            if args.idle_timeout > 0:
                bus = watch = IdleWatch(bus, args.idle_timeout, stop)
            where = f"{args.bus}:{args.channel}"
            pace = "Ctrl-C to stop" if args.duration is None else f"{args.duration:g} s"
        try:
            out = stack.enter_context(open(args.log, "w", encoding="utf-8")) if args.log else sys.stdout
        except OSError as exc:
            raise VidsError(f"{args.log}: cannot write the alarm log ({exc.strerror})") from None

        def on_verdict(sample, verdict):
            if args.all or verdict.alarm:
                out.write(json.dumps(verdict_record(sample, verdict, live.t_start)) + "\n")
                out.flush()

        sys.stderr.write(f"monitoring {where} at {model.input_rate:g} Hz ({pace}) ...\n")
        if player is not None:
            player.start()
        try:
            report = monitor_bus(bus, live, monitor, on_verdict, duration=args.duration, stop=stop)
        finally:
            if player is not None:
                player.join(timeout=10.0)
    k = report.live.kinds
    stopped_by = report.live.stopped_by
    if player is not None and stopped_by == "stop":
        stopped_by = "end of replay"
    elif watch is not None and watch.idle:
        stopped_by = f"no frames for {args.idle_timeout:g} s"
    if report.live.frames:
        sys.stderr.write(
            f"monitor: {report.live.frames} frames (decoded {k.get('decoded', 0)}, unknown id {k.get('unknown_id', 0)}, "
            f"undecodable {k.get('undecodable', 0)}, checksum failed {k.get('checksum_failed', 0)}), "
            f"{report.verdicts} samples, {report.alarms} alarms; stopped by {stopped_by}\n"
        )
    if player is not None:
        if not report.live.frames and stopped_by == "end of replay":
            channels = ", ".join(f"{c} ({n})" for c, n in sorted(seen.items())) or "none"
            what = f"on channel {log_channel!r} " if log_channel else ""
            raise VidsError(f"{args.replay}: no frames {what}to replay; frames by channel in the log: {channels}")
        sys.stderr.write(f"replay: sent {player.sent} frames in {player.wall_s:.2f} s\n")
    elif not report.live.frames or (watch is not None and watch.idle):
        waited = (args.idle_timeout if watch is not None and watch.idle
                  else args.duration if report.live.stopped_by == "duration" else round(report.live.wall_s, 1))
        after = f" (after {report.live.frames} frames)" if report.live.frames else ""
        raise VidsError(f"no frames received in {waited:g} s on {args.bus} bus {args.channel!r}{after}: is anything "
                        "sending? check --bus, --channel and --bitrate (--idle-timeout 0 waits forever)")
    return 0
