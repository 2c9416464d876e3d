"""The lateral speed of a skid turn, from the track-wall friction balance."""

from __future__ import annotations

import math
from typing import Any

from common.jit import njit


class SideslipModel:
    """Lateral speed of a skid turn from the track-wall friction balance (companion/model.py
    s0_balance): the centre of rotation shifts by s0 until the tracks' lateral friction
    holds the in-plane gravity's lateral part and the centripetal force,

        s0 = -(G cos(gamma) cos(psi) + m v w) l tanh(w / s0_reg) / (2 mu_t F_N),  |s0| <= l/2
        vy_model = gain * s0 * w,

    F_N = dp A_p - G sin(gamma) from the gauge (off, vy_model = 0, until a pressure sample
    arrives). Against sitl/plant.py in closed loop it explains 85-99% of the variance of vy
    (gain 0.88 by least squares); the filter's vy state is the rest (Gauss-Markov).

    ``give_s0(s0_m)`` replaces the balance by an s0 the caller gives (vy_model = s0 w, until
    ``give_s0(None)``), kept across pressure samples: another model's s0, such as the
    controller's skid turn for the command it sent (companion/skid.py), which has the pitch's
    load transfer and the tracks' forces this balance lacks (docs/design.md, "That last
    reading was wrong in its cause"). Nothing in the companion gives one yet: the
    experiments that did are bench/exp_sideslip_input.py."""

    def __init__(self, p: Any, gain: float) -> None:
        self.gain = gain
        self.gcg = p.G * math.cos(math.radians(p.gamma_deg))
        self.gsg = p.G * math.sin(math.radians(p.gamma_deg))
        self.m, self.l, self.mu_t, self.ap = p.m, p.l, p.mu_t, p.Ap
        self.reg = p.s0_reg_rps
        self.lim = 0.5 * p.l
        self.glim = gain * self.lim  # the clamp on s0 (vy is evaluated ~20 times a tick)
        self.c = 0.0  # gain l / (2 mu_t F_N); 0 = off
        self.s0_given: float | None = None  # give_s0's, clamped to +-l/2; None: the balance
        self._pack()

    def set_pressure(self, dp_pa: float) -> None:
        fn = dp_pa * self.ap - self.gsg
        self.c = self.gain * self.l / (2.0 * self.mu_t * fn) if fn > 0.0 and self.gain != 0.0 else 0.0
        self._pack()

    def give_s0(self, s0_m: float | None) -> None:
        """Use s0_m (m) as the centre-of-rotation shift from now on; None or NaN: the balance."""
        if s0_m is None or s0_m != s0_m:
            self.s0_given = None
        else:
            self.s0_given = max(-self.lim, min(self.lim, float(s0_m)))
        self._pack()

    def _pack(self) -> None:
        """k: the constants the functions below take (floats: one type for the kernels); a
        given s0 is k = (GIVEN_S0, 0, s0, s0_reg, l / 2)."""
        if self.s0_given is not None:
            self.k = (GIVEN_S0, 0.0, self.s0_given, float(self.reg), float(self.lim))
            return
        self.k = (float(self.c), float(self.gcg), float(self.m), float(self.reg), float(self.glim))

    def vy(self, psi: float, v: float, w: float) -> float:
        return _vy(self.k, psi, v, w)

    def grad(self, psi: float, v: float, w: float) -> tuple[float, float, float]:
        """(d vy / d psi, d vy / d v, d vy / d w)."""
        return _grad(self.k, psi, v, w)


GIVEN_S0 = -1.0  # k[0] of a given s0 (the balance's c is never negative)


# The model's two functions on its constants k = (c, G cos(gamma), m, s0_reg, gain l / 2)
# (SideslipModel.k), jitted for the kernels of estimator/process.py and estimator/output.py
# and called as plain Python (py_func) by the methods above: one source for both. The same
# IEEE operations either way (no fastmath; cos, sin and tanh are the C library's in both:
# tests/test_ekf_speed_equivalence.py).
@njit(cache=True, inline="always")
def vy_of(k, psi, v, w):
    """vy_model at (psi, v, w)."""
    c = k[0]
    if c == 0.0:
        return 0.0
    if c < 0.0:  # GIVEN_S0
        return k[2] * w
    s0 = -(k[1] * math.cos(psi) + k[2] * v * w) * c * math.tanh(w / k[3])
    lim = k[4]
    s0 = lim if s0 > lim else -lim if s0 < -lim else s0
    return s0 * w


@njit(cache=True, inline="always")
def grad_of(k, psi, v, w):
    """(d vy / d psi, d vy / d v, d vy / d w) at (psi, v, w)."""
    c = k[0]
    if c == 0.0:
        return 0.0, 0.0, 0.0
    if c < 0.0:  # GIVEN_S0: vy = s0 w
        return 0.0, 0.0, k[2]
    gcg, m, reg = k[1], k[2], k[3]
    a = gcg * math.cos(psi) + m * v * w
    th = math.tanh(w / reg)
    s0 = -a * c * th
    lim = k[4]
    if abs(s0) >= lim:
        return 0.0, 0.0, (lim if s0 > 0 else -lim)
    ds_psi = gcg * math.sin(psi) * c * th
    ds_v = -m * w * c * th
    ds_w = -c * (m * v * th + a * (1.0 - th * th) / reg)
    return w * ds_psi, w * ds_v, s0 + w * ds_w


_vy, _grad = vy_of.py_func, grad_of.py_func
