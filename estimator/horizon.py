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

import numpy as np


class DelayBuffer:
    """Records ordered by time stamp, ties in arrival order. ``items``: (t_s, seq, record);
    ``rows()``: the same records as rows (t_s, kind, value) in the same order, for the output
    predictor's kernel (estimator/output.py record_row: what a push passes as kind, value).

    The rows live in one array with room for twice the buffer, the live ones from ``_lo``:
    taking the due records moves ``_lo`` on, a push writes one row (and moves the later ones
    down one, for a record older than the newest), and the live rows are moved back to the
    start once they reach the end."""

    def __init__(self, maxlen: int) -> None:
        self.maxlen = maxlen
        self.items: list[tuple[float, int, Any]] = []
        self._seq = itertools.count()
        self._rows = np.zeros((2 * maxlen + 2, 3))
        self._lo = 0

    def __len__(self) -> int:
        return len(self.items)

    def push(self, t: float, m: Any, kind: float = 0.0, value: float = 0.0) -> bool:
        """Insert m stamped t. Returns True when that pushed the oldest record out."""
        items, rows, lo = self.items, self._rows, self._lo
        rec = (t, next(self._seq), m)
        i = bisect.bisect_right(items, rec)  # bisect.insort's place
        items.insert(i, rec)
        n = len(items)
        if lo + n > len(rows):
            rows[:n - 1] = rows[lo:lo + n - 1]
            lo = self._lo = 0
        j = lo + i
        if i < n - 1:
            rows[j + 1:lo + n] = rows[j:lo + n - 1]
        rows[j, 0] = t  # three item writes: 0.22 us, the row from a tuple 0.51 us
        rows[j, 1] = kind
        rows[j, 2] = value
        if n > self.maxlen:
            items.pop(0)
            self._lo = lo + 1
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
            self._lo += i
        return due

    def rows(self) -> np.ndarray:
        """The records' rows (t_s, kind, value), a view: valid until the next push or take."""
        return self._rows[self._lo:self._lo + len(self.items)]
