"""Encoder aiding: the track speed from the two sprocket encoders.

z = ekf_enc_scale r (w1 + w2) / 2 = (1 + i(psi) + slip) v, with the slip prior
i(psi) = ekf_slip_mean + ekf_slip_sin cos(gamma) sin(psi) and the slip state; noise
ekf_enc_sigma_mps plus ekf_enc_slip_frac v (the fast slip chatter). Not gated. The track
difference is not used for yaw rate (skid steering: the kinematic yaw rate r(w2-w1)/B is
far from the true one).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from common.messages import EncoderMeasurement
from estimator.filter import UnicycleEKF
from estimator.process import IPSI, IS, IV, NX


class EncoderAiding:
    """Fuses EncoderMeasurement records. last_t: the latest sample fused.

    slip_sin: the heading term of the slip prior, ekf_slip_sin cos(gamma)."""

    def __init__(self, p: Any, ekf: UnicycleEKF, stats: dict[str, int], t0: float) -> None:
        self.p, self.ekf, self.stats = p, ekf, stats
        self.last_t = t0
        self.slip_sin = p.ekf_slip_sin * math.cos(math.radians(p.gamma_deg))
        self._k_speed = p.ekf_enc_scale * p.r * 0.5  # the same product, evaluated once
        self._ratio0 = 1.0 + p.ekf_slip_mean
        self._r0 = (p.ekf_enc_scale * p.ekf_enc_sigma_mps) ** 2  # the noise's constant part
        self._h = np.zeros(NX)

    def speed(self, m: EncoderMeasurement) -> float:
        """The track speed the encoders report (calibrated by ekf_enc_scale)."""
        return self._k_speed * (m.omega1_rps + m.omega2_rps)

    def track_ratio(self, x: np.ndarray) -> float:
        """Track speed / ground speed, 1 + i: the slip prior at the heading plus the state."""
        return self._ratio0 + self.slip_sin * math.sin(x[IPSI]) + x[IS]

    def fuse(self, m: EncoderMeasurement) -> None:
        p, ekf = self.p, self.ekf
        self.last_t = max(self.last_t, m.t_s)
        z = self.speed(m)
        x = ekf.x
        k, v = self.track_ratio(x), x.item(IV)
        h = self._h  # the row's other entries stay 0; fuse_scalar keeps no reference to it (saves np.zeros)
        h[IV], h[IS] = k, v
        h[IPSI] = v * self.slip_sin * math.cos(x.item(IPSI))
        ekf.fuse_scalar(h, z - k * v, self._r0 + (p.ekf_enc_slip_frac * z) ** 2, math.inf)
        self.stats["enc_fused"] += 1
