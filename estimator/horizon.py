"""The delayed-horizon measurement buffer (the PX4 EKF2 / ArduPilot EKF3 design).

Every measurement is buffered in time-stamp order and the filter runs on a delayed horizon
t_h = t - ekf_delay_s, fusing what the horizon has passed; a measurement older than the
horizon is fused at the horizon as if current ('late' in stats) or dropped beyond
ekf_late_max_s (the Estimator decides that). Beyond ekf_buffer_len records the oldest is
dropped ('dropped_overflow').
"""

from __future__ import annotations

import bisect
import itertools
from typing import Any


class DelayBuffer:
    """Records ordered by time stamp, ties in arrival order. ``items``: (t_s, seq, record)."""

    def __init__(self, maxlen: int) -> None:
        self.maxlen = maxlen
        self.items: list[tuple[float, int, Any]] = []
        self._seq = itertools.count()

    def __len__(self) -> int:
        return len(self.items)

    def push(self, t: float, m: Any) -> bool:
        """Insert m stamped t. Returns True when that pushed the oldest record out."""
        bisect.insort(self.items, (t, next(self._seq), m))
        if len(self.items) > self.maxlen:
            self.items.pop(0)
            return True
        return False

    def take_due(self, t_h: float) -> list[tuple[float, int, Any]]:
        """Remove and return the records stamped at or before t_h, oldest first."""
        items = self.items
        i = 0
        while i < len(items) and items[i][0] <= t_h:
            i += 1
        due = items[:i]
        if i:
            del items[:i]
        return due
