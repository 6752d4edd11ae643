"""Attacks on the vehicle: a catalogue of modes on actuators and sensors (docs/design.md, "Attacks").

>>> a = parse_attack("dos-sensor:speed+accel@20s,period=2s,duty=0.5,end=80s")
>>> a.kind, a.channels, a.spec()
('dos-sensor', ('speed', 'accel'), 'dos-sensor:speed+accel@20s,period=2s,duty=0.5,end=80s')
>>> sorted(MODES)
['bias', 'delay', 'dos', 'freeze', 'noise', 'ramp', 'replay', 'scale']
"""

from vids.attack.apply import CommandLoop, apply_attacks, as_attacks
from vids.attack.base import SIDES, Attack, AttackBase, Plan
from vids.attack.dos import ActuatorDos, SensorDos
from vids.attack.modes import MODES, Bias, Delay, Dos, Freeze, Noise, Ramp, Replay, Scale
from vids.attack.schedule import PwmSchedule, Schedule, Window
from vids.attack.spec import attack_from_table, attacks_from_items, load_attack_file, parse_attack, parse_attacks

__all__ = [
    "MODES", "SIDES", "ActuatorDos", "Attack", "AttackBase", "Bias", "CommandLoop", "Delay", "Dos", "Freeze", "Noise",
    "Plan", "PwmSchedule", "Ramp", "Replay", "Scale", "Schedule", "SensorDos", "Window", "apply_attacks",
    "as_attacks", "attack_from_table", "attacks_from_items", "load_attack_file", "parse_attack", "parse_attacks",
]
