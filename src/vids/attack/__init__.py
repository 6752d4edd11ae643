"""Attacks on the vehicle: PWM denial of service on actuators and sensors.

>>> a = parse_attack("dos-sensor:speed+accel@20s,period=2s,duty=0.5,end=80s")
>>> a.kind, a.targets, a.spec() == "dos-sensor:speed+accel@20s,period=2s,duty=0.5,end=80s"
('dos-sensor', ('speed', 'accel'), True)
"""

from vids.attack.dos import ATTACK_KINDS, ActuatorDos, Attack, SensorDos, apply_attacks, as_attacks
from vids.attack.schedule import PwmSchedule
from vids.attack.spec import attack_from_table, load_attack_file, parse_attack

__all__ = [
    "ATTACK_KINDS", "ActuatorDos", "Attack", "PwmSchedule", "SensorDos", "apply_attacks", "as_attacks",
    "attack_from_table", "load_attack_file", "parse_attack",
]
