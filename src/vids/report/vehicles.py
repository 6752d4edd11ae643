"""``vids reproduce`` over the vehicle catalogue and the attack families beyond DoS.

For each vehicle of :data:`vids.simulate.vehicles.VEHICLES`: the default detector
(``vids train`` with no options) is trained on that vehicle's own attack-free drives,
then run on its attacked drives -- the paper's three PWM DoS and one window of each
family of the attack catalogue, at the magnitudes of issue 12's table -- and on its
attack-free drives.  Per (vehicle, attack): observable pulses (windows count as one)
detected, median delay, per-sample F1 at the calibrated thresholds against the
oracle's, and isolation (the share of alarmed attacked samples whose ``suspect``
names an attacked channel, docs/design.md "Metrics"); per vehicle: false alarms per
hour.  The paper's profile and the KF baseline are run on the same drives for the DoS.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vids.evaluate.events import false_alarms, pulse_events
from vids.evaluate.metrics import Confusion
from vids.evaluate.oracle import changed_samples

#: one window of each family, 8 s at 25 s (issue 12's magnitudes), plus the paper's DoS
FAMILIES = {
    "dos-actuator": "dos-actuator:throttle+brake@20s,period=2s,duty=0.5",
    "dos-accel": "dos-sensor:accel@20s,period=2s,duty=0.5",
    "dos-speed": "dos-sensor:speed@20s,period=2s,duty=0.5",
    "bias-speed": "bias-sensor:speed@25s,end=33s,value=1.0",
    "bias-accel": "bias-sensor:accel@25s,end=33s,value=0.8",
    "bias-yaw_rate": "bias-sensor:yaw_rate@25s,end=33s,value=0.05",
    "ramp-speed": "ramp-sensor:speed@25s,end=45s,value=0.15",
    "freeze-speed": "freeze-sensor:speed@25s,end=33s",
    "delay-speed+accel": "delay-sensor:speed+accel@25s,end=33s,lag=1.0",
    "replay-all": "replay-sensor:speed+yaw_rate+accel@40s,end=52s,lag=20s",
    "scale-throttle": "scale-actuator:throttle@25s,end=33s,value=0.4",
    "bias-brake": "bias-actuator:brake@25s,end=33s,value=0.3",
    "bias-steer": "bias-actuator:steer@25s,end=33s,value=0.06",
}
DOS = ("dos-actuator", "dos-accel", "dos-speed")
COMPARED = ("paper/ukf-mlp", "robust/kf-physics")


@dataclass(frozen=True)
class VehicleProtocol:
    """Drives per vehicle: training (per preset), attacked (per preset and seed) and attack-free."""

    train_duration: float = 450.0
    test_seeds: tuple[int, ...] = (1, 2)
    test_duration: float = 60.0
    normal_duration: float = 900.0
    normal_seeds: tuple[int, ...] = (600,)
    presets: tuple[str, ...] = ("urban", "suburban", "highway", "mixed")
    families: tuple[str, ...] = tuple(FAMILIES)
    #: which vehicles, in order: catalogue names or drawn cars (``drawn:N``); None: the whole catalogue
    vehicles: tuple[str, ...] | None = None


VEHICLE_FULL = VehicleProtocol()
VEHICLE_QUICK = VehicleProtocol(train_duration=240.0, test_seeds=(1,), normal_duration=60.0,
                                presets=("mixed",), families=DOS + ("bias-speed",), vehicles=("van",))


def score(traces, verdicts, sigmas) -> dict:
    """Pulses, delay, F1 against the oracle, isolation and false alarms of ``verdicts`` on ``traces``."""
    obs = det = 0
    delays: list[float] = []
    tp = fp = fn = tn = 0
    otp = ofp = ofn = 0
    iso_ok = iso_n = 0
    blamed: dict[str, int] = {}
    fa, hours = 0, 0.0
    for tr, v in zip(traces, verdicts):
        t = tr["t"].to_numpy(float)
        att = tr["attack"].to_numpy().astype(bool) if "attack" in tr else np.zeros(len(tr), bool)
        al = v["alarm"].to_numpy().astype(bool)
        ch = changed_samples(tr, sigmas) if att.any() else np.zeros(len(tr), bool)
        for p in pulse_events(t, att, ch, al):
            if p.observable:
                obs += 1
                det += p.detected
                if p.detected and p.delay is not None:
                    delays.append(p.delay)
        c = Confusion.from_arrays(att, al)
        tp, fp, fn, tn = tp + c.tp, fp + c.fp, fn + c.fn, tn + c.tn
        o = Confusion.from_arrays(att, ch)
        otp, ofp, ofn = otp + o.tp, ofp + o.fp, ofn + o.fn
        f = false_alarms(t, att, al)
        fa, hours = fa + f.count, hours + f.hours
        if "suspect" in v and att.any():
            names = tr.attrs.get("channels") or set()
            hit = al & att
            for s in v["suspect"].to_numpy()[hit]:
                iso_n += 1
                iso_ok += bool(set(str(s).split("+")) & names)
                blamed[str(s)] = blamed.get(str(s), 0) + 1
    f1 = 2 * tp / (2 * tp + fp + fn) if tp + fp + fn else None
    oracle = 2 * otp / (2 * otp + ofp + ofn) if otp + ofp + ofn else None
    return {"observable": obs, "detected": det, "detected_fraction": det / obs if obs else None,
            "median_delay_s": float(np.median(delays)) if delays else None, "f1": f1, "oracle_f1": oracle,
            "f1_vs_oracle": f1 / oracle if (f1 is not None and oracle) else None,
            "isolation": iso_ok / iso_n if iso_n else None, "suspects": blamed, "false_alarms": fa,
            "hours": hours}


def run_vehicles(protocol: VehicleProtocol = VEHICLE_FULL, say=lambda msg: None, seed: int = 0) -> dict:
    """The catalogue protocol (module docstring); JSON-ready results keyed by vehicle."""
    from vids.attack import parse_attacks
    from vids.pipeline import train
    from vids.simulate import sensor_sigmas, simulate
    from vids.simulate.vehicles import VEHICLES, get_vehicle

    out: dict = {}
    for name in protocol.vehicles if protocol.vehicles is not None else tuple(VEHICLES):
        entry = get_vehicle(name)  # a catalogue name or a drawn car (drawn:N)
        sig = sensor_sigmas(entry.sensors)
        train_tr = [simulate(p, protocol.train_duration, 1000 + i, vehicle=name) for i, p in enumerate(protocol.presets)]
        models = {"default": train(train_tr, seed=seed), "paper": train(train_tr, seed=seed, profile="paper")}
        res = {"attacks": {}, "thresholds": {"t1": models["default"].threshold(),
                                             "page": models["default"].page_threshold(),
                                             "response": models["default"].response_threshold}}
        for fam in protocol.families:
            attacks = parse_attacks(FAMILIES[fam])
            channels = set().union(*(a.channels for a in attacks))
            traces = []
            for s in protocol.test_seeds:
                for p in protocol.presets:
                    tr = simulate(p, protocol.test_duration, s, attack=attacks, vehicle=name)
                    tr.attrs["channels"] = channels
                    traces.append(tr)
            block = {"spec": FAMILIES[fam], "vids": score(traces, [models["default"].detect(t) for t in traces], sig)}
            if fam in DOS:
                block["paper/ukf-mlp"] = score(traces, [models["paper"].detect(t) for t in traces], sig)
                block["robust/kf-physics"] = score(traces, [models["default"].detect(t, method="kf-physics")
                                                            for t in traces], sig)
            res["attacks"][fam] = block
            b = block["vids"]
            say(f"{name} / {fam}: {b['detected']}/{b['observable']} detected, isolation {b['isolation']}")
        normals = [simulate(p, protocol.normal_duration, s + 10 * i, vehicle=name)
                   for s in protocol.normal_seeds for i, p in enumerate(protocol.presets)]
        n = score(normals, [models["default"].detect(t) for t in normals], sig)
        res["normal"] = {"false_alarms": n["false_alarms"], "hours": n["hours"],
                         "false_alarms_per_hour": n["false_alarms"] / n["hours"] if n["hours"] else None}
        say(f"{name}: {n['false_alarms']} false alarms in {n['hours']:.2f} h")
        out[name] = res
    return out


def _cell(b: dict | None) -> str:
    if not b or not b.get("observable"):
        return "n/a"
    d = f"{b['detected']}/{b['observable']}"
    delay = "" if b["median_delay_s"] is None else f", {b['median_delay_s']:.2f} s"
    f1 = "" if b["f1_vs_oracle"] is None else f", F1/oracle {b['f1_vs_oracle']:.2f}"
    iso = "" if b["isolation"] is None else f", iso {100 * b['isolation']:.0f} %"
    return d + delay + f1 + iso


def vehicles_markdown(results: dict) -> str:
    """Per-vehicle tables for results.md; a vehicle outside the catalogue (``drawn:N``) is described."""
    from vids.simulate.vehicles import VEHICLES, get_vehicle

    which = "Every vehicle of the catalogue" if set(results) <= set(VEHICLES) else "The vehicles asked for"
    lines = [f"## {which}, every attack family (default detector)", "",
             "Cells: observable pulses or windows detected / observable, median delay, per-sample F1 at the "
             "calibrated thresholds over the oracle's, isolation (alarmed attacked samples whose `suspect` names "
             "an attacked channel).", ""]
    for name, res in results.items():
        n = res["normal"]
        fah = "n/a" if n["false_alarms_per_hour"] is None else f"{n['false_alarms_per_hour']:.2f}"
        lines += [f"### {name}", ""] + ([f"A {get_vehicle(name).description}.", ""] if name not in VEHICLES else [])
        lines += [f"False alarms: {n['false_alarms']} in {n['hours']:.2f} h of attack-free "
                  f"driving ({fah} per hour).", "", "| attack | vids (default) | paper profile | KF baseline |",
                  "|---|---|---|---|"]
        for fam, block in res["attacks"].items():
            lines.append(f"| {fam} | {_cell(block['vids'])} | {_cell(block.get('paper/ukf-mlp'))} | "
                         f"{_cell(block.get('robust/kf-physics'))} |")
        lines.append("")
    return "\n".join(lines + blame_markdown(results)).rstrip("\n")  # the caller puts the blank line after it


def blame_matrix(results: dict, variant: str | None = "vids") -> dict[str, dict]:
    """Over every vehicle of ``results``: per attack family, the alarmed attacked samples (``n``) and the share
    of them whose ``suspect`` names each channel (:data:`vids.detect.isolate.CHANNELS`; a sample that names two
    channels counts in both, so a row may sum to more than 1).  ``variant``: the detector's key in each family's
    block (None: the block is the detector's score itself, as ``benchmarks/heldout_vehicles.py`` writes it).

    >>> r = {"car": {"attacks": {"bias-accel": {"vids": {"suspects": {"accel": 3, "speed+accel": 1}}}}}}
    >>> blame_matrix(r)["bias-accel"]["accel"], blame_matrix(r)["bias-accel"]["speed"]
    (1.0, 0.25)
    """
    columns = _blame_columns()
    pooled: dict[str, dict[str, int]] = {}
    for res in results.values():
        for fam, block in res["attacks"].items():
            scored = block if variant is None else (block.get(variant) or {})
            for s, k in (scored.get("suspects") or {}).items():
                row = pooled.setdefault(fam, {})
                row[s] = row.get(s, 0) + k
    out = {}
    for fam, row in pooled.items():
        n = sum(row.values())
        shares = {c: sum(k for s, k in row.items() if _names(s, c)) / n for c in columns}
        out[fam] = {"n": n, **shares}
    return out


def _blame_columns() -> tuple[str, ...]:
    """The blame matrix's columns: the channels a ``suspect`` can name, in its order."""
    from vids.detect.isolate import CHANNELS, NAMES

    return tuple(NAMES[b] for b in CHANNELS)


def _names(suspect: str, column: str) -> bool:
    if column == "throttle+brake":
        return bool({"throttle", "brake"} & set(suspect.split("+")))
    return column in suspect.split("+")


def blame_markdown(results: dict, variant: str | None = "vids") -> list[str]:
    """The blame matrix (:func:`blame_matrix`) as a results.md table; nothing for results without suspects."""
    m = blame_matrix(results, variant)
    if not m:
        return []
    columns = _blame_columns()
    lines = ["### Which channel the alarms blame (default detector, every vehicle above)", "",
             "Rows: the attack family and its attacked channels; cells: the share of its alarmed attacked samples "
             "whose `suspect` names each channel (a sample naming two counts in both).", "",
             "| attack | alarmed attacked samples | " + " | ".join(columns) + " |",
             "|---|---|" + "---|" * len(columns)]
    for fam, row in m.items():
        cells = " | ".join(f"{100 * row[c]:.0f} %" for c in columns)
        lines.append(f"| {fam} | {row['n']} | {cells} |")
    return lines + [""]
