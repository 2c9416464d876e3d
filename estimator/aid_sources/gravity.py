"""Gravity aiding: the heading from the accelerometer's in-plane specific force.

The in-plane specific force is f = (a_x + g cos(gamma) sin psi, a_y + g cos(gamma) cos psi);
with the rotating-frame terms removed (a_x ~ -vy psi_dot, a_y ~ v psi_dot),
psi = atan2(f_x, f_y). Its noise is ekf_acc_sigma_mps2 plus ekf_acc_dist_gain x the running
mean of (|f| - g cos gamma)^2: the unmodelled acceleration seen in the magnitude stands for
the part across gravity (in closed loop on the circle it is 0.2-0.25 m/s^2 equivalent
white, 5x the calm value). It cannot work where g cos(gamma) vanishes (floor, ceiling):
skipped when |cos gamma| < ekf_acc_min_cos, and for samples whose in-plane magnitude is off
g cos(gamma) by more than ekf_acc_mag_tol. There heading rests on the IMU yaw and gyro.

Its running normalised squared innovation (``nis``) is the heading consistency monitor.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from common.messages import ImuMeasurement
from estimator.filter import UnicycleEKF
from common.angles import wrap_pi
from estimator.process import IPSI, IVY, NX
from estimator.sideslip import SideslipModel

_H_PSI = np.eye(NX)[IPSI].copy()


def heading_from_specific_force(fx: float, fy: float, v: float, w: float) -> float:
    """psi from the in-plane specific force, centripetal part v psi_dot removed."""
    return math.atan2(fx, fy - v * w)


class GravityHeading:
    """Fuses the heading from the accelerometer of ImuMeasurement records.

    nis: running mean of the normalised squared innovation (1 when the filter's heading
    agrees with gravity as its covariance says)."""

    def __init__(self, p: Any, ekf: UnicycleEKF, ss: SideslipModel, stats: dict[str, int]) -> None:
        self.p, self.ekf, self.ss, self.stats = p, ekf, ss, stats
        cg = math.cos(math.radians(p.gamma_deg))
        self.gc = p.g * cg
        self.usable = abs(cg) >= p.ekf_acc_min_cos
        self.alpha = 1.0 - math.exp(-1.0 / (p.imu_rate_hz * p.ekf_acc_dist_tau_s))
        self.nis_alpha = 1.0 - math.exp(-1.0 / (p.imu_rate_hz * p.ekf_nis_tau_s))
        self.dev2 = 0.0  # running mean of (|f| - g cos gamma)^2
        self.nis = 1.0

    def fuse(self, m: ImuMeasurement) -> tuple[float, float] | None:
        """Fuse (or gate out) the sample's heading. Returns (heading, its variance) when it
        was tested against the filter, None when the sample was skipped."""
        p, ekf, st = self.p, self.ekf, self.stats
        if not self.usable:
            st["acc_skipped"] += 1
            return None
        # the state's scalars as Python floats (the same values, cheaper arithmetic than
        # numpy scalars)
        psi, v, w, _, dvy = ekf.x[IPSI:IVY + 1].tolist()
        vy = dvy + self.ss.vy(psi, v, w)
        fx, fy = m.accel_x_mps2 + vy * w, m.accel_y_mps2 - v * w
        gc = abs(self.gc)
        dev = math.hypot(fx, fy) - gc
        # The unmodelled acceleration (track chatter, v_dot, vy_dot) shows in the magnitude;
        # its part across gravity, which tilts the heading, is of the same order: track its
        # level and add it to the noise (ekf_acc_dist_gain, correlation included).
        self.dev2 += self.alpha * (dev * dev - self.dev2)
        if abs(dev) > p.ekf_acc_mag_tol * gc:
            st["acc_skipped"] += 1
            return None
        psi_a = math.atan2(fx, fy) if self.gc > 0 else math.atan2(-fx, -fy)
        ra = (p.ekf_acc_sigma_mps2 ** 2 + p.ekf_acc_dist_gain * self.dev2) / (gc * gc)
        ok, d2 = ekf.fuse_scalar(_H_PSI, wrap_pi(psi_a - psi), ra, p.ekf_acc_gate_chi2)
        st["acc_fused" if ok else "acc_rejected"] += 1
        self.nis += self.nis_alpha * (min(d2, 100.0) - self.nis)
        return psi_a, ra
