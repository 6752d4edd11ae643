"""Detection on the innovation stream: the paper's sliding-window CUSUM and its calibration."""

import vids.model._cache  # noqa: F401  (drop stale cross-module numba caches first)

from vids.detect.calibrate import FALSE_ALARM_RATE, calibrate_threshold
from vids.detect.cusum import (
    GAMMA, PAPER_GAMMA, W_R1, W_R2, WINDOW, Detector, WindowCusum, alarm_counts, alarm_margin, alarms, alarms_for_thresholds,
    brute_force_stats,
)

__all__ = [
    "FALSE_ALARM_RATE", "GAMMA", "PAPER_GAMMA", "W_R1", "W_R2", "WINDOW", "Detector", "WindowCusum", "alarm_counts", "alarm_margin",
    "alarms", "alarms_for_thresholds", "brute_force_stats", "calibrate_threshold",
]
