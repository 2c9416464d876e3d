"""IMU aiding: the gyro's yaw rate and the IMU's own yaw (its on-board fusion).

- Gyro z = psi_dot + b_g, variance ekf_gyro_sigma_rps^2, not gated. Fused first: it is the
  best-known and carries the bias. Not fused while the gyro check finds it plainly wrong.
- IMU yaw z = psi + b_yaw (b_yaw: its slow error, a state), innovation wrapped to
  (-pi, pi], gated on ekf_yaw_gate_chi2; skipped when the record's yaw is NaN.
The accelerometer of the same record is the gravity source (aid_sources/gravity.py).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from common.messages import ImuMeasurement
from estimator.filter import UnicycleEKF
from common.angles import wrap_pi
from estimator.process import IB, IPSI, IW, IYB, NX

_E = np.eye(NX)
_H_YAW = _E[IPSI] + _E[IYB]
_H_GYRO = _E[IW] + _E[IB]


class ImuAiding:
    """Fuses the gyro rate and the yaw of ImuMeasurement records. last_t: the latest sample."""

    def __init__(self, p: Any, ekf: UnicycleEKF, stats: dict[str, int], t0: float) -> None:
        self.p, self.ekf, self.stats = p, ekf, stats
        self.last_t = t0

    def fuse(self, m: ImuMeasurement, use_gyro: bool = True) -> None:
        """use_gyro False: the gyro is out (estimator/monitors.py GyroFailCheck), the yaw is fused."""
        p, ekf, st = self.p, self.ekf, self.stats
        self.last_t = max(self.last_t, m.t_s)
        if use_gyro:
            x = ekf.x
            ekf.fuse_scalar(_H_GYRO, m.yaw_rate_rps - x.item(IW) - x.item(IB), p.ekf_gyro_sigma_rps ** 2, math.inf)
            st["gyro_fused"] += 1
        if m.yaw_rad == m.yaw_rad:
            x = ekf.x  # the state's scalars as Python floats (.item: the same values, cheaper arithmetic)
            ok, _ = ekf.fuse_scalar(_H_YAW, wrap_pi(m.yaw_rad - x.item(IPSI) - x.item(IYB)),
                                    p.ekf_yaw_sigma_rad ** 2, p.ekf_yaw_gate_chi2)
            st["yaw_fused" if ok else "yaw_rejected"] += 1
