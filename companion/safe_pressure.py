"""The minimum safe pressure difference dp_min(psi, gamma): the paper's eq. 31-35
(docs/model.md section 5), each condition on its own, for a RobotModel (companion/model.py).
Which reading of the printed equations is used is a parameter (dp_min_steering,
dp_min_tipping, dp_min_form); docs/reproduction.md measures each against its alternative."""

from __future__ import annotations

import math


def dp_min_conditions(mdl, psi: float, gamma: float | None = None, a: float | None = None,
                      form: str | None = None) -> dict[str, float]:
    """Each condition of eq. 35 (Pa) at heading psi, inclination gamma (rad) and
    longitudinal acceleration a (m/s^2, default a_max_g g). ``form`` 'summed' (paper)
    or 'per_track' for the traction and braking conditions."""
    p = mdl.p
    gamma = mdl.gamma if gamma is None else gamma
    a = p.a_max_g * p.g if a is None else a
    form = p.dp_min_form if form is None else form
    G, Ap, ks, H, B, l, m = mdl.G, mdl.Ap, mdl.k_s, mdl.H, mdl.B, mdl.l, mdl.m
    mu, mu_f, mu_t, mud, mudt = mdl.mu, mdl.mu_f, mdl.mu_t, mdl.mu_delta, mdl.mu_delta_t
    cg, sg = math.cos(gamma), math.sin(gamma)
    cp, sp = math.cos(psi), math.sin(psi)
    n = p.n_support
    tip_lat = 2.0 * G * H * cg * abs(cp) / B
    # The readings of eq. 31-35 (docs/reproduction.md, readings of the paper): the tipping
    # term's 6(n-1) follows from eq. 31's wheel load times 2n, eq. 32/35 print 2(n-1);
    # the steering balance of eq. 33 is lateral (|cos psi|, mu_t), eq. 34-35 print sin psi, mu.
    k_tip = 6.0 if p.dp_min_tipping == "derived" else 2.0
    if p.dp_min_steering == "balance":
        steer = (G * cg * abs(cp) + mu_t * G * sg) / ((mu_t + mudt / ks) * Ap)
    else:
        steer = G * cg * abs(sp) / ((mu + mud / ks) * Ap)
    out = {
        "slip": (G * cg + mu * G * sg) / ((mu + mud / ks) * Ap),
        "tipping": (G * sg + tip_lat + k_tip * (n - 1) / ((n + 1) * l) * G * H * cg * abs(sp)) / Ap,
        "steering": steer,
    }
    if form == "summed":
        out["traction"] = (m * a + G * cg * sp + (mu - mu_f) * G * sg) / ((mu - mu_f - mud / ks) * Ap)
        out["braking"] = (m * a - G * cg * sp + (mu + mu_f) * G * sg) / ((mu + mu_f + mud / ks) * Ap)
    else:
        # Straight motion: the yaw balance F1 - R1 = F2 - R2 leaves the lighter track
        # (2 F_N,light = Fp - X, X = G sin(gamma) + 2 G H cos(gamma) |cos psi| / B) with
        # (ma + G cos(gamma) sin(psi) + seal drag) / 2 + R_light, so
        # (mu - mu_f)(Fp - X) >= ma + G cos(gamma) sin(psi) + mu_delta Fp / k_s; braking mirrors.
        x = G * sg + tip_lat
        out["traction"] = (m * a + G * cg * sp + (mu - mu_f) * x) / ((mu - mu_f - mud / ks) * Ap)
        out["braking"] = (m * a - G * cg * sp + (mu + mu_f) * x) / ((mu + mu_f + mud / ks) * Ap)
    return out
