"""Held-out vehicles: the default detector on cars that are not in the catalogue and that nobody tuned to.

``vids reproduce`` runs the catalogue (sedan, van, ev, towing), the vehicles the detector was
developed on.  This benchmark asks what a fleet operator asks: does the default detector, trained
on 30 min of a *new* car's normal driving, hold up on that car?  Three cars are defined here and
only here (they are registered in this process and never enter the catalogue, so that no setting
is tuned to them): a small petrol city car (1.15 t, 5-speed automatic, slow engine response), a
rear-drive sports saloon (1.65 t, 500 N m, 8-speed automatic, quick shifts), a large electric
car (2.1 t, 220 kW, strong one-pedal regeneration), and, added in round 6, a diesel compact with a
7-speed dual-clutch box, a 2.4 t pickup with a 10-speed automatic and noisy sensors, and a small
electric car with weak regeneration, each with its own sensor noise.  ``--vehicles drawn:0,drawn:1``
runs cars drawn at random (:mod:`vids.simulate.draw`): a new draw is a car no setting has seen.

Per vehicle: the default detector (``vids.train`` with no options) is trained on four 450 s drives
(urban, suburban, highway, mixed), run on four 900 s attack-free drives (1 h: false alarms per
hour) and on two 60 s drives per preset for each attack family of ``vids reproduce``
(:data:`vids.report.vehicles.FAMILIES`), scored as there (observable pulses or windows detected,
median delay, per-sample F1 over the oracle's, isolation).  About 20 s per vehicle on this 2-core
machine when it is quiet, 70 s when it is loaded.

Run: ``.venv/bin/python benchmarks/heldout_vehicles.py [-o results.json] [--vehicles city,sport] [--rate 10]
[--train-seconds 225] [--set page_drift=0.3] [--markdown]``; ``--from-json results.json`` prints the table of an earlier run.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from _options import training_options
from vids.errors import SpecError
from vids.report.vehicles import blame_markdown
from vids.simulate.params import SensorParams, VehicleParams
from vids.simulate.vehicles import VEHICLES, Vehicle, electric_torque_curve, get_vehicle

_CITY = VehicleParams(
    mass=1150.0, yaw_inertia=1700.0, cg_to_front=1.00, cg_to_rear=1.45, cg_height=0.52,
    wheel_radius=0.29, wheel_inertia=2.6, drag_area=0.62, rolling_coeff=0.011,
    torque_rpm=(800, 1000, 1500, 2000, 2500, 3000, 3500, 4000, 5000, 5500, 6000, 6500),
    torque_max=(70, 80, 95, 110, 118, 122, 124, 122, 115, 105, 90, 0),
    drag_torque_base=9.0, drag_torque_per_rpm=0.007, engine_inertia=0.12,
    stall_rpm=2600.0, creep_torque=9.0, redline_rpm=6300.0,
    gear_ratios=(3.73, 2.05, 1.36, 1.03, 0.82), final_drive=4.06, driveline_efficiency=0.91,
    upshift_rpm=(1900.0, 5800.0), downshift_rpm=(1000.0, 2600.0), shift_time=0.4,
    brake_force_max=10500.0, friction=0.95, max_steer_angle=0.6, steer_rate_max=0.75,
    throttle_lag=0.2, brake_lag=0.09, cornering_front=11.0, cornering_rear=17.0)
_SPORT = VehicleParams(
    mass=1650.0, yaw_inertia=2900.0, cg_to_front=1.40, cg_to_rear=1.45, cg_height=0.48,
    wheel_radius=0.34, wheel_inertia=4.4, drag_area=0.60, rolling_coeff=0.010, driven_axle="rear",
    torque_rpm=(800, 1000, 1500, 2000, 3000, 4000, 5000, 5500, 6000, 6500, 7000, 7500),
    torque_max=(220, 300, 420, 500, 500, 500, 490, 470, 440, 400, 330, 0),
    drag_torque_base=16.0, drag_torque_per_rpm=0.010, engine_inertia=0.2, redline_rpm=7000.0,
    gear_ratios=(4.71, 3.14, 2.11, 1.67, 1.29, 1.0, 0.84, 0.67), final_drive=3.15, driveline_efficiency=0.9,
    upshift_rpm=(1600.0, 6500.0), downshift_rpm=(900.0, 2800.0), shift_time=0.2, min_shift_interval=0.8,
    brake_force_max=17000.0, friction=1.05, max_steer_angle=0.55, steer_rate_max=0.8,
    throttle_lag=0.1, brake_lag=0.06, steer_lag=0.05, cornering_front=13.0, cornering_rear=19.0)
_EV_RPM, _EV_TORQUE = electric_torque_curve(420.0, 220e3, 15000.0)
_EV_LARGE = VehicleParams(
    mass=2100.0, yaw_inertia=3600.0, cg_to_front=1.45, cg_to_rear=1.45, cg_height=0.5,
    wheel_radius=0.35, wheel_inertia=4.8, drag_area=0.58, rolling_coeff=0.010,
    torque_rpm=_EV_RPM, torque_max=_EV_TORQUE, engine_inertia=0.05, redline_rpm=15000.0,
    gear_ratios=(9.0,), final_drive=1.0, driveline_efficiency=0.94, powertrain="electric", driven_axle="rear",
    regen_pedal=0.15, regen_torque=110.0, regen_power=70e3, regen_fade_speed=2.0,
    brake_force_max=19000.0, friction=1.0, throttle_lag=0.06, brake_lag=0.07,
    cornering_front=12.0, cornering_rear=17.0)

_DIESEL = VehicleParams(
    mass=1450.0, yaw_inertia=2300.0, cg_to_front=1.05, cg_to_rear=1.58, cg_height=0.55,
    wheel_radius=0.32, wheel_inertia=3.4, drag_area=0.66, rolling_coeff=0.011,
    torque_rpm=(800, 1000, 1250, 1500, 1750, 2500, 3000, 3500, 4000, 4500, 4800, 5000),
    torque_max=(110, 150, 220, 300, 340, 340, 320, 290, 250, 200, 120, 0),
    drag_torque_base=20.0, drag_torque_per_rpm=0.012, engine_inertia=0.22,
    stall_rpm=2000.0, creep_torque=10.0, redline_rpm=4800.0,
    gear_ratios=(3.56, 2.53, 1.68, 1.02, 0.79, 0.64, 0.53), final_drive=3.3, driveline_efficiency=0.92,
    upshift_rpm=(1500.0, 4300.0), downshift_rpm=(1000.0, 2000.0), shift_time=0.15, min_shift_interval=0.7,
    brake_force_max=13000.0, friction=0.98, throttle_lag=0.25, brake_lag=0.08,
    cornering_front=11.5, cornering_rear=17.5)
_PICKUP = VehicleParams(
    mass=2400.0, yaw_inertia=5000.0, cg_to_front=1.55, cg_to_rear=2.15, cg_height=0.85,
    wheel_radius=0.40, wheel_inertia=8.0, drag_area=1.25, rolling_coeff=0.014, driven_axle="rear",
    torque_rpm=(800, 1000, 1500, 2000, 2500, 3000, 3500, 4000, 4500, 5000, 5500, 6000),
    torque_max=(250, 300, 400, 460, 500, 530, 540, 530, 510, 470, 400, 0),
    drag_torque_base=25.0, drag_torque_per_rpm=0.014, engine_inertia=0.35, redline_rpm=5800.0,
    gear_ratios=(4.70, 2.99, 2.15, 1.80, 1.52, 1.28, 1.0, 0.85, 0.69, 0.64), final_drive=3.31,
    driveline_efficiency=0.87, upshift_rpm=(1500.0, 5500.0), downshift_rpm=(850.0, 2200.0),
    shift_time=0.25, min_shift_interval=0.6, brake_force_max=22000.0, friction=0.85,
    max_steer_angle=0.6, steer_rate_max=0.55, throttle_lag=0.2, brake_lag=0.11, steer_lag=0.09,
    cornering_front=8.5, cornering_rear=12.0, tyre_shape=1.4)
_EVS_RPM, _EVS_TORQUE = electric_torque_curve(160.0, 60e3, 12000.0)
_EV_SMALL = VehicleParams(
    mass=1100.0, yaw_inertia=1500.0, cg_to_front=0.95, cg_to_rear=1.45, cg_height=0.5,
    wheel_radius=0.29, wheel_inertia=2.4, drag_area=0.64, rolling_coeff=0.010,
    torque_rpm=_EVS_RPM, torque_max=_EVS_TORQUE, engine_inertia=0.03, redline_rpm=12000.0,
    gear_ratios=(8.2,), final_drive=1.0, driveline_efficiency=0.95, powertrain="electric",
    regen_pedal=0.04, regen_torque=30.0, regen_power=20e3, regen_fade_speed=3.0,
    brake_force_max=10000.0, friction=0.92, throttle_lag=0.1, brake_lag=0.09,
    cornering_front=10.5, cornering_rear=16.0)

#: the held-out cars: never in :data:`vids.simulate.vehicles.VEHICLES` outside this benchmark
HELD_OUT = {
    "city": Vehicle(_CITY, SensorParams(speed_sigma=0.07, yaw_rate_sigma=0.006, accel_sigma=0.12,
                                        accel_bias_sigma=0.04),
                    "small petrol city car, 1.15 t, 5-speed automatic"),
    "sport": Vehicle(_SPORT, SensorParams(speed_sigma=0.04, yaw_rate_sigma=0.004, accel_sigma=0.08),
                     "rear-drive sports saloon, 1.65 t, 500 N m, 8-speed automatic"),
    "ev-large": Vehicle(_EV_LARGE, SensorParams(speed_sigma=0.05, yaw_rate_sigma=0.005, accel_sigma=0.09),
                        "large electric car, 2.1 t, 220 kW, strong one-pedal regeneration"),
    "diesel": Vehicle(_DIESEL, SensorParams(speed_sigma=0.06, yaw_rate_sigma=0.005, accel_sigma=0.15,
                                            accel_bias_sigma=0.05),
                      "diesel compact, 1.45 t, 340 N m from 1750 rpm, 7-speed dual-clutch (0.15 s shifts)"),
    "pickup": Vehicle(_PICKUP, SensorParams(speed_sigma=0.08, speed_scale_sigma=0.006, yaw_rate_sigma=0.007,
                                            accel_sigma=0.18, accel_bias_sigma=0.05),
                      "full-size pickup, 2.4 t, V8 540 N m, 10-speed automatic, rear drive, noisy sensors"),
    "ev-small": Vehicle(_EV_SMALL, SensorParams(speed_sigma=0.05, yaw_rate_sigma=0.005, accel_sigma=0.1),
                        "small electric car, 1.1 t, 60 kW, front drive, weak regeneration (a brake-pedal driver)"),
}
PRESETS = ("urban", "suburban", "highway", "mixed")


def run_vehicle(name: str, say=print, rate_hz: float = 20.0, train_s: float = 450.0, options=None) -> dict:
    """Train on the vehicle's normal drives (four of ``train_s`` seconds; ``options``: training keywords over the
    default's), score the attack-free hour and every family, everything sampled at ``rate_hz``."""
    from vids.attack import parse_attacks
    from vids.pipeline import train
    from vids.report.vehicles import FAMILIES, score
    from vids.simulate import sensor_sigmas, simulate

    entry = get_vehicle(name)
    sig = sensor_sigmas(entry.sensors)
    t0 = time.perf_counter()
    model = train([simulate(p, train_s, 1000 + i, vehicle=name, rate_hz=rate_hz) for i, p in enumerate(PRESETS)],
                  seed=0, **(options or {}))
    normals = [simulate(p, 900.0, 600 + i, vehicle=name, rate_hz=rate_hz) for i, p in enumerate(PRESETS)]
    verdicts = [model.detect(t) for t in normals]
    normal = score(normals, verdicts, sig)
    tests = sorted({c for v in verdicts for c in v.columns if c.endswith("_alarm")})
    by_test = {c[:-6]: sum(int((np.diff(np.r_[0, v[c].to_numpy() != 0].astype(int)) == 1).sum())
                           for v in verdicts if c in v) for c in tests}
    out = {"description": entry.description, "false_alarms": normal["false_alarms"],
           "hours": normal["hours"], "false_alarms_per_hour": normal["false_alarms"] / normal["hours"],
           "alarm_runs_by_test": by_test, "attacks": {}}
    say(f"{name}: {normal['false_alarms']} false alarms in {normal['hours']:.2f} h of attack-free driving "
        f"(alarm runs by test: {by_test})")
    for fam, spec in FAMILIES.items():
        attacks = parse_attacks(spec)
        channels = set().union(*(a.channels for a in attacks))
        traces = []
        for s in (1, 2):
            for p in PRESETS:
                tr = simulate(p, 60.0, s, attack=attacks, vehicle=name, rate_hz=rate_hz)
                tr.attrs["channels"] = channels
                traces.append(tr)
        r = score(traces, [model.detect(t) for t in traces], sig)
        out["attacks"][fam] = r
        say(f"  {fam:18s} {r['detected']}/{r['observable']}, median delay {r['median_delay_s']}, "
            f"F1/oracle {r['f1_vs_oracle'] if r['f1_vs_oracle'] is None else round(r['f1_vs_oracle'], 2)}, "
            f"isolation {r['isolation'] if r['isolation'] is None else round(r['isolation'], 2)}")
    out["seconds"] = time.perf_counter() - t0
    return out


#: the families of the markdown table's columns (the others are summed in its last column)
TABLE_FAMILIES = ("dos-actuator", "dos-accel", "dos-speed", "scale-throttle", "delay-speed+accel", "replay-all")


def markdown(results: dict) -> str:
    """A results table as in docs/results.md: per car its false alarms and the windows or pulses detected of
    :data:`TABLE_FAMILIES`, every other family summed, and the totals."""
    rest = [f for f in next(iter(results.values()))["attacks"] if f not in TABLE_FAMILIES]
    head = ["car", "false alarms", *TABLE_FAMILIES, "every other family"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    total = {f: [0, 0] for f in (*TABLE_FAMILIES, "rest")}
    fa = hours = 0.0
    for name, r in results.items():
        cells = [f"{name} ({r['description']})", str(r["false_alarms"])]
        fa, hours = fa + r["false_alarms"], hours + r["hours"]
        for fam in (*TABLE_FAMILIES, "rest"):
            got = [r["attacks"][f] for f in ((fam,) if fam != "rest" else rest)]
            d, o = sum(x["detected"] for x in got), sum(x["observable"] for x in got)
            total[fam][0] += d
            total[fam][1] += o
            cells.append(f"{d}/{o}")
        lines.append("| " + " | ".join(cells) + " |")
    pct = {f: f" ({100 * d / o:.1f} %)" if o else "" for f, (d, o) in total.items()}
    lines.append(f"| all | {fa:g} in {hours:.0f} h | " + " | ".join(f"{d}/{o}{pct[f]}" for f, (d, o) in total.items())
                 + " |")
    return "\n".join(lines + [""] + blame_markdown(results, variant=None))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", default=",".join(HELD_OUT),
                    help="comma-separated, from " + ", ".join(HELD_OUT) + " (catalogue cars and drawn:N also accepted)")
    ap.add_argument("-o", "--output", default=None, help="write the results as JSON here")
    ap.add_argument("--rate", type=float, default=20.0, help="sample rate of every drive, Hz (default 20)")
    ap.add_argument("--train-seconds", type=float, default=450.0,
                    help="length of each of the four training drives (default 450 s: 30 min in all)")
    ap.add_argument("--markdown", action="store_true", help="print the results table (docs/results.md's form)")
    ap.add_argument("--from-json", metavar="FILE", default=None,
                    help="print the table of an earlier run's -o FILE instead of running (with --markdown)")
    ap.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                    help="a training option over the default's, VALUE as JSON (e.g. --set page_drift=0.3); repeatable")
    args = ap.parse_args()
    options = training_options(args.set, ap)
    if args.from_json:
        with open(args.from_json) as fh:
            print(markdown(json.load(fh)))
        return
    names = [v for v in args.vehicles.split(",") if v]
    VEHICLES.update({n: HELD_OUT[n] for n in names if n in HELD_OUT})  # this process only
    for n in names:
        try:
            get_vehicle(n)  # an unknown name or a malformed drawn:N fails before any work, naming the choices
        except SpecError as err:
            raise SystemExit(f"heldout_vehicles.py: {err}; or a held-out car: {', '.join(HELD_OUT)}") from None
    results = {n: run_vehicle(n, rate_hz=args.rate, train_s=args.train_seconds, options=options) for n in names}
    if args.output:
        with open(args.output, "w") as fh:
            json.dump(results, fh, indent=1, default=float)
    if args.markdown:
        print(markdown(results))


if __name__ == "__main__":
    main()
