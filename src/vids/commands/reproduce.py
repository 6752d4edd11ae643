"""``vids reproduce``: the paper end to end on the embedded simulator."""

from __future__ import annotations

import sys


def register(sub, name: str) -> None:
    p = sub.add_parser(
        name,
        help="reproduce the paper end to end (simulate, train, detect, evaluate, tables, figures)",
        description="Simulate attack-free training drives, train the MLP and the KF physics baseline, "
        "run both on the paper's actuator (throttle+brake) and sensor (accel, speed) PWM DoS scenarios "
        "over several seeds and driving presets, sweep the threshold, and write results.md, "
        "results.json and the paper's figures (PNG) to DIR. Deterministic for a seed.",
    )
    p.add_argument("-o", "--output", default="reproduce-out", metavar="DIR", help="output directory (default: %(default)s)")
    p.add_argument("--quick", action="store_true", help="a smaller run (fewer and shorter drives) for smoke tests")
    p.add_argument("--seed", type=int, default=0, help="training seed (default: %(default)s)")
    p.add_argument("--vehicles", default=None, metavar="NAMES",
                   help="the vehicles of the catalogue part, comma-separated: catalogue names or drawn:N, cars "
                        "drawn at random that no setting has seen (default: the whole catalogue)")
    p.set_defaults(func=run)


def run(args) -> int:
    from dataclasses import replace

    from vids.report import FULL, QUICK
    from vids.report.reproduce import reproduce

    protocol = replace(QUICK if args.quick else FULL, seed=args.seed)
    if args.vehicles is not None:
        from vids.errors import SpecError
        from vids.simulate.vehicles import get_vehicle

        names = tuple(n.strip() for n in args.vehicles.split(",") if n.strip())
        if not names:
            raise SpecError("--vehicles: give at least one vehicle name (a catalogue name or drawn:N)")
        for name in names:
            get_vehicle(name)  # an unknown name fails before any work
        protocol = replace(protocol, vehicles=replace(protocol.vehicles, vehicles=names))
    results = reproduce(args.output, protocol)
    print(f"wrote {args.output}/results.md, results.json and {len(results.get('figures', []))} figures "
          f"in {results['timing']['total_s'] + results['timing'].get('figures_s', 0):.1f} s", file=sys.stderr)
    return 0
