"""Detection on the innovation stream: the paper's sliding-window CUSUM and its calibration."""

from vids.detect.calibrate import FALSE_ALARM_RATE, calibrate_threshold
from vids.detect.cusum import (
    GAMMA, W_R1, W_R2, Detector, WindowCusum, alarm_counts, alarm_margin, alarms, alarms_for_thresholds,
    brute_force_stats,
)

__all__ = [
    "FALSE_ALARM_RATE", "GAMMA", "W_R1", "W_R2", "Detector", "WindowCusum", "alarm_counts", "alarm_margin",
    "alarms", "alarms_for_thresholds", "brute_force_stats", "calibrate_threshold",
]
