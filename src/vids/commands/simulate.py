"""``vids simulate``: one drive on the embedded simulator, optionally under attack."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vids.errors import SpecError

DESCRIPTION = """\
Simulate a drive of a car (nonlinear powertrain and tyres, a human-like driver,
noisy 20 Hz sensors) and write its trace as CSV or Parquet (by extension).
--vehicle NAME picks the car from the simulator's catalogue (--list-vehicles lists
it: the default sedan, a van, a one-pedal electric car, a car towing a trailer), or
drawn:N, a plausible car drawn at random with seed N.
Attacks: --attack 'dos-actuator:throttle+brake@20s,period=2s,duty=0.5[,end=80s]'
(targets throttle, brake, steer), 'dos-sensor:speed+accel@20s,...' (targets speed,
yaw_rate, accel), or a TOML file of [[attack]] tables (kind, targets, start,
period, duty, end); repeat --attack to combine them."""


def register(subparsers, name: str) -> None:
    p = subparsers.add_parser(name, help="simulate a drive (optionally under DoS attack) and write its trace",
                              description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-o", "--output", metavar="TRACE", help="output trace file (.csv or .parquet)")
    p.add_argument("--scenario", default="mixed", metavar="NAME",
                   help="driving preset: urban, suburban, highway or mixed (default: mixed)")
    p.add_argument("--duration", type=float, default=120.0, metavar="S", help="seconds of driving (default: 120)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of route, driver and noise (default: 0)")
    p.add_argument("--attack", action="append", default=[], metavar="SPEC|FILE.toml",
                   help="an attack spec or a TOML file of attacks; repeatable")
    p.add_argument("--rate", type=float, default=20.0, metavar="HZ", help="sample rate (default: 20)")
    p.add_argument("--vehicle", default="sedan", metavar="NAME",
                   help="the simulated car: a name of --list-vehicles or drawn:N (default: sedan)")
    p.add_argument("--list-scenarios", action="store_true", help="list the driving presets and exit")
    p.add_argument("--list-vehicles", action="store_true", help="list the simulated vehicles and exit")
    p.set_defaults(func=run)



def run(args) -> int:
    from vids.simulate import SCENARIOS, VEHICLES
    from vids.simulate.vehicles import get_vehicle

    if args.list_scenarios:
        for name, sc in SCENARIOS.items():
            print(f"{name:<10} {sc.description}")
        return 0
    if args.list_vehicles:
        for name, entry in VEHICLES.items():
            print(f"{name:<10} {entry.description}")
        return 0
    get_vehicle(args.vehicle)  # an unknown name fails before any work
    if not args.output:
        raise SpecError("-o TRACE is required: the output trace file (.csv or .parquet)")
    from vids.trace.io import CSV_SUFFIXES, PARQUET_SUFFIXES

    out = Path(args.output)
    if out.suffix.lower() not in CSV_SUFFIXES | PARQUET_SUFFIXES:
        raise SpecError(f"{out}: unknown trace format {out.suffix or '(no extension)'!r}: use .csv or .parquet")
    from vids.attack import attacks_from_items

    attacks = attacks_from_items(args.attack)

    from vids.simulate import simulate
    from vids.trace import write_table

    trace = simulate(args.scenario, duration=args.duration, seed=args.seed, attack=attacks, rate_hz=args.rate,
                     vehicle=args.vehicle)
    write_table(trace, out)
    kmh = trace["true_speed"] * 3.6
    attack = "no attack"
    if attacks:
        attack = f"attack {' + '.join(a.spec() for a in attacks)} ({int(trace['attack'].sum())} blocked samples)"
    print(
        f"vids simulate: wrote {out}: {trace.attrs['scenario']}, {args.vehicle}, seed {args.seed}, "
        f"{len(trace)} samples ({args.duration:g} s at {args.rate:g} Hz), {trace.attrs['distance'] / 1000:.2f} km, "
        f"mean {kmh.mean():.0f} km/h, max {kmh.max():.0f} km/h, {trace.attrs['stops']} stops; {attack}",
        file=sys.stderr,
    )
    return 0
