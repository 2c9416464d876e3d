"""Angle helpers, one place for the whole stack (conventions: docs/model.md section 1)."""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def wrap_pi(a):
    """Angle (rad) wrapped to [-pi, pi); a float or a numpy array. Near 0 it is exact to
    about 4e-16 rad (a + pi rounds): every figure this project reports uses this form."""
    return (a + math.pi) % TWO_PI - math.pi


def wrap_pi_exact(a: float) -> float:
    """Angle (rad) wrapped to [-pi, pi], exact (IEEE remainder): where a lookup's cell edge
    must not move by an ulp (the fuzzy surface)."""
    return math.remainder(a, TWO_PI)


def wrap_deg(a: float) -> float:
    """Angle (deg) wrapped to [-180, 180)."""
    return (a + 180.0) % 360.0 - 180.0
