"""The estimator's monitors: the gyro consistency check and the health verdict.

Health: DEGRADED when UWB, IMU or encoders have not been fused for their timeout (at the
horizon); 'heading' while the gravity heading's running NIS exceeds ekf_nis_warn; 'gyro'
while the gyro check fails; 'baro' while the gauge is frozen. OK again when all clear;
FAILED when the position or heading sigma exceeds ekf_fail_*.
"""

from __future__ import annotations

import math
from typing import Any, Iterable

import numpy as np

from common.messages import Health
from estimator.filter import UnicycleEKF
from common.angles import wrap_pi
from estimator.process import IB, IPSI, IW, IX, IY


class GyroCheck:
    """Gyro consistency check (windows of ekf_gyro_check_s): the heading integrated from
    the bias-corrected gyro against the heading from gravity, each averaged over the first
    and last ekf_gyro_check_avg samples of the window. A drift beyond ekf_gyro_check_sigma
    of what the filter expects (its bias sigma over the window, the gravity heading's noise
    averaged, x ekf_gyro_check_corr for its correlation) and beyond ekf_gyro_check_rad is a
    bias the filter does not know (a step): ``fault`` (health DEGRADED 'gyro') until a window
    passes; the bias is reset by the drift rate and its covariance opened by as much, so the
    filter follows in seconds instead of minutes."""

    def __init__(self, p: Any, ekf: UnicycleEKF, stats: dict[str, int]) -> None:
        self.p, self.ekf, self.stats = p, ekf, stats
        self.n_win = max(2 * p.ekf_gyro_check_avg + 1, int(round(p.ekf_gyro_check_s * p.imu_rate_hz)))
        self.fault = False
        self._t: float | None = None  # last sample time
        self._n = 0  # samples in the window
        self._int = 0.0  # integrated bias-corrected gyro
        self._s0 = self._s1 = self._r = 0.0  # sums of the error over the first, last samples; of ra
        self._e0 = 0.0  # the error at the window's start

    def step(self, t: float, rate: float, psi_a: float, ra: float) -> None:
        """One IMU sample: gyro rate, gravity heading psi_a and its variance ra."""
        p = self.p
        if self._t is None:
            self._t = t
            return
        self._int += (rate - self.ekf.x[IB]) * (t - self._t)
        self._t = t
        e = wrap_pi(psi_a - self._int - self._e0)
        na = p.ekf_gyro_check_avg
        k = self._n
        if k == 0:
            self._e0 = psi_a - self._int
            e = 0.0
        if k < na:
            self._s0 += e
            self._r += ra
        elif k >= self.n_win - na:
            self._s1 += e
            self._r += ra
        self._n = k + 1
        if self._n >= self.n_win:
            self._judge()

    def _judge(self) -> None:
        """End of a window: compare the drift with what the filter expects, start anew."""
        p, ekf = self.p, self.ekf
        na = p.ekf_gyro_check_avg
        drift = (self._s1 - self._s0) / na
        span = (self.n_win - na) / p.imu_rate_hz
        var = ekf.P[IB, IB] * span * span + p.ekf_gyro_check_corr * self._r / (na * na)
        self._r = 0.0
        self.fault = abs(drift) > max(p.ekf_gyro_check_rad, p.ekf_gyro_check_sigma * math.sqrt(var))
        if self.fault:
            # the drift is a direct measurement of the bias error: reset the bias by it (as
            # PX4 resets a state on an innovation-check failure) and open its covariance by
            # as much, so the filter takes over from there
            self.stats["gyro_faults"] += 1
            db = -drift / span
            ekf.x[IB] += db
            ekf.x[IW] -= db
            ekf.P[IB, IB] += db * db
        self._n = 0
        self._s0 = self._s1 = 0.0


def health(p: Any, t: float, P: np.ndarray, last: Iterable[tuple[str, float, float]],
           heading_nis: float, gyro_fault: bool, baro_frozen: bool) -> tuple[Health, tuple[str, ...]]:
    """The verdict at horizon time t from the filter's P, each source's (name, time of its
    latest fused sample, timeout) and the monitors' flags."""
    if max(P[IX, IX], P[IY, IY]) > p.ekf_fail_pos_sigma_m ** 2 or P[IPSI, IPSI] > p.ekf_fail_psi_sigma_rad ** 2:
        return Health.FAILED, ("covariance",)
    why = tuple(k for k, t_last, tmo in last if t - t_last > tmo)
    if heading_nis > p.ekf_nis_warn:
        why += ("heading",)
    if gyro_fault:
        why += ("gyro",)
    if baro_frozen:
        why += ("baro",)
    return (Health.DEGRADED, why) if why else (Health.OK, ())
