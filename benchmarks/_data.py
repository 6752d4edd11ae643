"""Benchmark data: simulated drives when the simulator is present, else the test plant."""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

SCENARIOS = ("urban", "suburban", "highway", "mixed")


def drives(total_s: float, seed: int = 0) -> list[pd.DataFrame]:
    """Attack-free drives totalling ``total_s`` seconds at 20 Hz (four scenarios)."""
    each = total_s / len(SCENARIOS)
    try:
        from vids.simulate import simulate

        return [simulate(s, duration=each, seed=seed + i) for i, s in enumerate(SCENARIOS)]
    except ImportError:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
        from _plant import drive

        return [drive(each, seed=seed + i) for i in range(len(SCENARIOS))]
