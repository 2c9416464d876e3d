"""The lateral speed of a skid turn, from the track-wall friction balance."""

from __future__ import annotations

import math
from typing import Any


class SideslipModel:
    """Lateral speed of a skid turn from the track-wall friction balance (companion/model.py
    s0_balance): the centre of rotation shifts by s0 until the tracks' lateral friction
    holds the in-plane gravity's lateral part and the centripetal force,

        s0 = -(G cos(gamma) cos(psi) + m v w) l tanh(w / s0_reg) / (2 mu_t F_N),  |s0| <= l/2
        vy_model = gain * s0 * w,

    F_N = dp A_p - G sin(gamma) from the gauge (off, vy_model = 0, until a pressure sample
    arrives). Against sitl/plant.py in closed loop it explains 85-99% of the variance of vy
    (gain 0.88 by least squares); the filter's vy state is the rest (Gauss-Markov)."""

    def __init__(self, p: Any, gain: float) -> None:
        self.gain = gain
        self.gcg = p.G * math.cos(math.radians(p.gamma_deg))
        self.gsg = p.G * math.sin(math.radians(p.gamma_deg))
        self.m, self.l, self.mu_t, self.ap = p.m, p.l, p.mu_t, p.Ap
        self.reg = p.s0_reg_rps
        self.lim = 0.5 * p.l
        self.glim = gain * self.lim  # the clamp on s0 (vy is evaluated ~20 times a tick)
        self.c = 0.0  # gain l / (2 mu_t F_N); 0 = off

    def set_pressure(self, dp_pa: float) -> None:
        fn = dp_pa * self.ap - self.gsg
        self.c = self.gain * self.l / (2.0 * self.mu_t * fn) if fn > 0.0 and self.gain != 0.0 else 0.0

    def vy(self, psi: float, v: float, w: float) -> float:
        c = self.c
        if c == 0.0:
            return 0.0
        s0 = -(self.gcg * math.cos(psi) + self.m * v * w) * c * math.tanh(w / self.reg)
        lim = self.glim
        s0 = lim if s0 > lim else -lim if s0 < -lim else s0
        return s0 * w

    def grad(self, psi: float, v: float, w: float) -> tuple[float, float, float]:
        """(d vy / d psi, d vy / d v, d vy / d w)."""
        if self.c == 0.0:
            return 0.0, 0.0, 0.0
        a = self.gcg * math.cos(psi) + self.m * v * w
        th = math.tanh(w / self.reg)
        s0 = -a * self.c * th
        lim = self.gain * self.lim
        if abs(s0) >= lim:
            return 0.0, 0.0, (lim if s0 > 0 else -lim)
        ds_psi = self.gcg * math.sin(psi) * self.c * th
        ds_v = -self.m * w * self.c * th
        ds_w = -self.c * (self.m * v * th + a * (1.0 - th * th) / self.reg)
        return w * ds_psi, w * ds_v, s0 + w * ds_w
