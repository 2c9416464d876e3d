"""UWB aiding: the tag's wall-frame position, and optionally its velocity.

Position z = [X, Y], R = max(ekf_uwb_sigma_m, device sigma, floor)^2, gated on the
Mahalanobis distance y^T S^-1 y <= ekf_uwb_gate_chi2 (chi-square, 2 dof). If every sample
is rejected for ekf_uwb_reset_s the position is reset to the UWB (PX4 does the same on an
innovation-check timeout). Optional tag velocity z = R(psi) [v, vy], same gate.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from common.messages import UwbMeasurement
from estimator.filter import UnicycleEKF
from estimator.process import IPSI, IV, IVY, IX, IY, NX

_H_POS = np.eye(NX)[:2].copy()


def h_uwb_vel(x: np.ndarray) -> np.ndarray:
    """Wall-frame velocity R(psi) [v, vy]."""
    c, s, v, vy = math.cos(x[IPSI]), math.sin(x[IPSI]), x[IV], x[IVY]
    return np.array([v * c - vy * s, v * s + vy * c])


def jacobian_uwb_vel(x: np.ndarray) -> np.ndarray:
    c, s, v, vy = math.cos(x[IPSI]), math.sin(x[IPSI]), x[IV], x[IVY]
    H = np.zeros((2, NX))
    H[0, IPSI], H[0, IV], H[0, IVY] = -v * s - vy * c, c, -s
    H[1, IPSI], H[1, IV], H[1, IVY] = v * c - vy * s, s, c
    return H


class UwbAiding:
    """Fuses UwbMeasurement records. last_t: the latest sample fused (or reset to)."""

    def __init__(self, p: Any, ekf: UnicycleEKF, stats: dict[str, int], t0: float) -> None:
        self.p, self.ekf, self.stats = p, ekf, stats
        self.last_t = t0
        self.rejected_since: float | None = None
        self._r, self._R = math.nan, None

    def fuse(self, m: UwbMeasurement) -> tuple[str, float]:
        """('fused' | 'rejected' | 'reset', the variance per axis used)."""
        p, ekf, st = self.p, self.ekf, self.stats
        sig = p.ekf_uwb_sigma_m
        if m.sigma_m == m.sigma_m and m.sigma_m > sig:
            sig = m.sigma_m
        sig = max(sig, p.ekf_uwb_sigma_floor_m)
        r = sig * sig
        if r != self._r:  # R for the last r kept: the device's sigma rarely changes (saves 0.6 us a fix)
            self._r, self._R = r, np.array([[r, 0.0], [0.0, r]])
        x = ekf.x
        innov = np.array([m.x_m - x.item(IX), m.y_m - x.item(IY)])  # .item: the same values as Python floats
        R = self._R
        ok, _ = ekf.fuse_vector(_H_POS, innov, R, p.ekf_uwb_gate_chi2)
        if not ok:
            st["uwb_rejected"] += 1
            return ("reset" if self._rejected(m, r) else "rejected"), r
        st["uwb_fused"] += 1
        self.last_t = max(self.last_t, m.t_s)
        self.rejected_since = None
        if p.ekf_uwb_use_vel and m.vx_mps == m.vx_mps and m.vy_mps == m.vy_mps:
            self._fuse_velocity(m)
        return "fused", r

    def _rejected(self, m: UwbMeasurement, r: float) -> bool:
        """Count the rejection; after ekf_uwb_reset_s of nothing but rejections the filter
        has left the measurements behind: reset the position to this one, variance r."""
        if self.rejected_since is None:
            self.rejected_since = m.t_s
            return False
        if m.t_s - self.rejected_since < self.p.ekf_uwb_reset_s:
            return False
        ekf = self.ekf
        P = ekf.P
        P[:2, :] = 0.0
        P[:, :2] = 0.0
        P[0, 0] = P[1, 1] = r
        ekf.x[IX], ekf.x[IY] = m.x_m, m.y_m
        self.stats["uwb_resets"] += 1
        self.rejected_since = None
        self.last_t = max(self.last_t, m.t_s)
        return True

    def _fuse_velocity(self, m: UwbMeasurement) -> None:
        p, ekf = self.p, self.ekf
        rv = p.ekf_uwb_vel_sigma_mps ** 2
        z = np.array([m.vx_mps, m.vy_mps])
        ok, _ = ekf.fuse_vector(jacobian_uwb_vel(ekf.x), z - h_uwb_vel(ekf.x),
                                np.array([[rv, 0.0], [0.0, rv]]), p.ekf_uwb_gate_chi2)
        self.stats["uwb_vel_fused" if ok else "uwb_vel_rejected"] += 1
