"""Wong's track force law: the tractive force a track develops at a longitudinal slip, and
its inverse (docs/model.md section 3). Scalar ``math`` code: it runs in the control tick.

With x = |i| l / K (slip i, track contact length l, shear modulus K) a track develops the
share g(x) = 1 - (1 - exp(-x)) / x of mu F_N: g(0) = 0, g ~ x/2 for small x, g -> 1 - 1/x.
"""

from __future__ import annotations

import math

# Largest share of mu F_N the controller asks of a track: Wong's law only reaches
# mu F_N at infinite slip; 0.95 needs |i| l / K = 20 (i = 0.71 for Table 2).
TRACTION_USE_MAX = 0.95


def wong_ratio(x: float) -> float:
    """g(x) = 1 - (1 - exp(-x)) / x for x = |i| l / K >= 0: the share of mu F_N a track
    develops at slip i. g(0) = 0, g ~ x/2 for small x, g -> 1 - 1/x for large x."""
    if x < 1e-4:
        return x * (0.5 - x / 6.0)
    return 1.0 - (1.0 - math.exp(-x)) / x


def wong_ratio_inverse(g: float) -> float:
    """x >= 0 with wong_ratio(x) = g, for 0 <= g < 1 (Newton from an asymptotic guess)."""
    if g <= 0.0:
        return 0.0
    if g >= 1.0:
        return math.inf
    # Guess matches both ends: 2g for small g, 1/(1-g) as g -> 1.
    x = g * (2.0 - g) / (1.0 - g)
    for _ in range(30):
        if x < 1e-4:
            f = x * (0.5 - x / 6.0) - g
            df = 0.5 - x / 3.0
        else:
            e = math.exp(-x)
            f = 1.0 - (1.0 - e) / x - g
            df = (1.0 - e - x * e) / (x * x)
        step = f / df
        x_new = x - step
        if x_new <= 0.0:
            x_new = 0.5 * x
        if abs(x_new - x) <= 1e-12 * max(1.0, x):
            return x_new
        x = x_new
    return x


def track_force(i: float, fn: float, mu: float, l: float, K: float) -> float:
    """Longitudinal tractive force of a track at slip i (N), Wong's law in sign form:
    F = sign(i) mu F_N [1 - K/(|i| l) (1 - exp(-|i| l / K))]. Braking (i < 0) mirrors driving."""
    if fn <= 0.0:
        return 0.0
    x = abs(i) * l / K
    return math.copysign(mu * fn * wong_ratio(x), i)


def slip_for_force(force: float, fn: float, mu: float, l: float, K: float) -> tuple[float, bool]:
    """Inverse of track_force: the slip i that develops ``force``; and whether the force
    asked had to be limited to TRACTION_USE_MAX mu F_N (saturated)."""
    if fn <= 0.0:
        return 0.0, force != 0.0
    g = abs(force) / (mu * fn)
    saturated = g > TRACTION_USE_MAX
    if saturated:
        g = TRACTION_USE_MAX
    return math.copysign(wong_ratio_inverse(g) * K / l, force), saturated


