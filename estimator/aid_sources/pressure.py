"""The chamber pressure gauge: not a measurement update of the state, but the normal force
of the sideslip model (estimator/sideslip.py), and a freeze check: ekf_baro_freeze_n
identical readings in a row mark the gauge frozen (health 'baro'), and a frozen gauge's
value is not passed on.
"""

from __future__ import annotations

from typing import Any

from common.messages import PressureMeasurement
from estimator.sideslip import SideslipModel


class PressureGauge:
    """Takes PressureMeasurement records. last_dp_pa, last_dp_t_s: the latest reading
    (NaN before the first); frozen: the freeze check's verdict."""

    def __init__(self, p: Any, ss: SideslipModel) -> None:
        self.freeze_n = p.ekf_baro_freeze_n
        self.ss = ss
        self.last_dp_pa = float("nan")
        self.last_dp_t_s = float("nan")
        self.repeat = 0
        self.frozen = False

    def take(self, m: PressureMeasurement) -> None:
        if m.dp_pa == self.last_dp_pa:
            self.repeat += 1
        else:
            self.repeat = 0
        self.frozen = self.repeat + 1 >= self.freeze_n
        self.last_dp_pa, self.last_dp_t_s = m.dp_pa, m.t_s
        if not self.frozen:
            self.ss.set_pressure(m.dp_pa)
