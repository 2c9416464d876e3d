"""The FLCT gain scheduler in the loop (Zhang et al. 2024, section 3.2.2; docs/model.md).

Inputs are the lateral deviation ey (m) and the yaw deviation e_psi (rad), normalised to
[-1, 1] by ``fuzzy_ey_range_m`` and ``fuzzy_epsi_range_deg`` and saturated there. Three
outputs K'y, K'psi, K'p in [0, 1] are mapped to gains K = (K_max - K_min) K' + K_min.

The rule bases, membership functions and the reference Mamdani inference live in
companion/fuzzy_reference.py. This module holds the in-loop form:

* :class:`LookupSurface` - the reference sampled once on an n x n grid of the normalised
  inputs (81 x 81 by default), interpolated in pure Python on scalars (linear on triangles
  that follow the surface's kinks, or bilinear);
* :class:`GainScheduler` - what the FLCT controller (companion/trajectory.py) calls every
  control tick: physical inputs in, scheduled gains out.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from common.angles import wrap_pi_exact

from companion.fuzzy_reference import RuleBase, is_sign_symmetric, load_rules, reference_levels

DEFAULT_GRID = 81  # lookup surface resolution (81 x 81, step 0.025 in normalised units)


# --------------------------------------------------------------------------------------
# In-loop form: lookup surface
# --------------------------------------------------------------------------------------

class LookupSurface:
    """The reference sampled on an n x n grid of [-1, 1]^2, interpolated in pure Python.

    ``levels(x, y)`` takes normalised inputs (saturated here) and returns (K'y, K'psi, K'p)
    with plain float arithmetic: no numpy per call.

    interp='triangles' (default): each grid square is split into two triangles along the
    diagonal that follows the surface's kinks, and interpolated linearly on its triangle.
    The Mamdani surface is only piecewise smooth: min(mu_ey, mu_epsi) and the max over
    rules bend it along the lines mu_i(ey) = mu_j(e_psi), which are the two diagonals of
    every 0.5 x 0.5 cell between set peaks, and along the quarter lines where adjacent
    memberships cross. With (n - 1) divisible by 8 all quarter lines are grid lines and
    the diagonals run corner to corner through grid squares; choosing the split of those
    squares accordingly makes the error second order instead of first (81 x 81: max error
    about 0.003 against 0.007 for bilinear). Squares on neither diagonal split towards the
    origin's quadrant diagonal, so a sign-symmetric table gives an even surface.
    interp='bilinear': plain bilinear interpolation (any odd n).
    """

    __slots__ = ("n", "rule_base", "interp", "table", "_flat", "_diag", "_scale", "_nm2",
                 "_row")

    def __init__(self, rb: RuleBase, n: int = DEFAULT_GRID, interp: str = "triangles") -> None:
        if interp not in ("triangles", "bilinear"):
            raise ValueError(f"lookup interp {interp!r}: 'triangles' or 'bilinear'")
        if n < 3 or n % 2 == 0:
            raise ValueError(f"lookup grid n={n}: must be odd (a node at 0) and >= 3")
        if interp == "triangles" and (n - 1) % 8:
            raise ValueError(f"lookup grid n={n}: with interp='triangles' n - 1 must be a "
                             "multiple of 8 (41, 81, 161, ...)")
        g = np.linspace(-1.0, 1.0, n)
        g = 0.5 * (g - g[::-1])  # exactly antisymmetric nodes, so even tables give even surfaces
        c = n // 2
        g[c] = 0.0
        self.n = n
        self.rule_base = rb
        self.interp = interp
        if is_sign_symmetric(rb):
            # even in both inputs: compute the quadrant ey >= 0, e_psi >= 0 and mirror it
            Xq, Yq = np.meshgrid(g[c:], g[c:], indexing="ij")
            q = reference_levels(rb, Xq, Yq)
            k = np.abs(np.arange(n) - c)
            table = q[k[:, None], k[None, :]]
        else:
            X, Y = np.meshgrid(g, g, indexing="ij")
            table = reference_levels(rb, X, Y)
        self.table = np.ascontiguousarray(table)  # (n, n, 3), [i_ey, j_epsi, output]
        self.table.setflags(write=False)
        self._flat = self.table.reshape(-1).tolist()
        self._scale = 0.5 * (n - 1)
        self._nm2 = n - 2
        self._row = 3 * n
        if interp == "triangles":
            m = (n - 1) // 4  # grid squares per 0.5 cell
            i = np.arange(n - 1)
            pi, pj = (i % m)[:, None], (i % m)[None, :]
            main = pi == pj
            anti = pi + pj == m - 1
            centre = g[:-1] + 0.5 * np.diff(g)
            towards = (centre[:, None] * centre[None, :]) > 0.0
            self._diag = np.where(main, True, np.where(anti, False, towards)).reshape(-1).tolist()
        else:
            self._diag = None

    def flat_affine(self, span: tuple[float, float, float],
                    offset: tuple[float, float, float]) -> list[float]:
        """The flat table mapped through K = span K' + offset, per output."""
        f = self._flat
        out = [0.0] * len(f)
        for k in range(3):
            a, b = span[k], offset[k]
            out[k::3] = [a * v + b for v in f[k::3]]
        return out

    def evaluator(self, flat: list[float] | None = None):
        """A function (x, y) -> 3-tuple over ``flat`` (default: the levels table)."""
        t = self._flat if flat is None else flat
        if self._diag is None:
            return functools.partial(_bilinear, t, self._scale, self._nm2, self._row)
        return functools.partial(_triangles, t, self._diag, self._scale, self._nm2, self._row)

    def levels(self, x: float, y: float) -> tuple[float, float, float]:
        if self._diag is None:
            return _bilinear(self._flat, self._scale, self._nm2, self._row, x, y)
        return _triangles(self._flat, self._diag, self._scale, self._nm2, self._row, x, y)


def _cell(scale: float, nm2: int, x: float, y: float) -> tuple[int, int, float, float]:
    """Grid cell (i, j) of the saturated normalised inputs and the position inside it."""
    if x != x:
        raise ValueError("fuzzy gain scheduler: ey is NaN")
    if y != y:
        raise ValueError("fuzzy gain scheduler: e_psi is NaN")
    u = ((1.0 if x >= 1.0 else -1.0 if x <= -1.0 else x) + 1.0) * scale
    v = ((1.0 if y >= 1.0 else -1.0 if y <= -1.0 else y) + 1.0) * scale
    i = int(u)
    j = int(v)
    if i > nm2:
        i = nm2
    if j > nm2:
        j = nm2
    return i, j, u - i, v - j


def _bilinear(t: list, scale: float, nm2: int, row: int, x: float, y: float):
    i, j, fu, fv = _cell(scale, nm2, x, y)
    b = i * row + 3 * j
    c = b + row
    gu = 1.0 - fu
    gv = 1.0 - fv
    w00 = gu * gv
    w01 = gu * fv
    w10 = fu * gv
    w11 = fu * fv
    return (w00 * t[b] + w01 * t[b + 3] + w10 * t[c] + w11 * t[c + 3],
            w00 * t[b + 1] + w01 * t[b + 4] + w10 * t[c + 1] + w11 * t[c + 4],
            w00 * t[b + 2] + w01 * t[b + 5] + w10 * t[c + 2] + w11 * t[c + 5])


def _triangles(t: list, diag: list, scale: float, nm2: int, row: int, x: float, y: float):
    i, j, fu, fv = _cell(scale, nm2, x, y)
    b = i * row + 3 * j  # node (i, j); +3: (i, j+1); +row: (i+1, j)
    if diag[i * (nm2 + 1) + j]:  # split along (i, j)-(i+1, j+1)
        d = b + row + 3
        if fu >= fv:  # triangle (i,j), (i+1,j), (i+1,j+1)
            a, e = b + row, 1.0 - fu
            ga, gd = fu - fv, fv
        else:  # triangle (i,j), (i,j+1), (i+1,j+1)
            a, e = b + 3, 1.0 - fv
            ga, gd = fv - fu, fu
        return (e * t[b] + ga * t[a] + gd * t[d],
                e * t[b + 1] + ga * t[a + 1] + gd * t[d + 1],
                e * t[b + 2] + ga * t[a + 2] + gd * t[d + 2])
    # split along (i+1, j)-(i, j+1)
    p = b + row
    q = b + 3
    if fu + fv <= 1.0:  # triangle (i,j), (i+1,j), (i,j+1)
        e = 1.0 - fu - fv
        return (e * t[b] + fu * t[p] + fv * t[q],
                e * t[b + 1] + fu * t[p + 1] + fv * t[q + 1],
                e * t[b + 2] + fu * t[p + 2] + fv * t[q + 2])
    d = p + 3  # triangle (i+1,j+1), (i+1,j), (i,j+1)
    e = fu + fv - 1.0
    gp = 1.0 - fv
    gq = 1.0 - fu
    return (e * t[d] + gp * t[p] + gq * t[q],
            e * t[d + 1] + gp * t[p + 1] + gq * t[q + 1],
            e * t[d + 2] + gp * t[p + 2] + gq * t[q + 2])


_SURFACES: dict[tuple[bytes, int, str], LookupSurface] = {}


def lookup_surface(rb: RuleBase, n: int = DEFAULT_GRID, interp: str = "triangles") -> LookupSurface:
    """The lookup surface of a rule base, built once per table content, grid and interp."""
    key = (rb.key, n, interp)
    s = _SURFACES.get(key)
    if s is None:
        s = _SURFACES[key] = LookupSurface(rb, n, interp)
    return s


# --------------------------------------------------------------------------------------
# Gain scheduler
# --------------------------------------------------------------------------------------

def _wrap(a: float) -> float:
    """e_psi to [-pi, pi], exactly (the surface's cells must not move by an ulp); an infinite
    error is a caller's bug, refused."""
    if math.isinf(a):
        raise ValueError("fuzzy gain scheduler: e_psi is infinite")
    return wrap_pi_exact(a)


class GainScheduler:
    """Scheduled gains Ky (1/m^2), Kpsi (1/m), Kp (1/s) from ey (m) and e_psi (rad).

    ``rules`` is a RuleBase, a rule base name or path; default ``params.fuzzy_rules``.
    e_psi is wrapped to [-pi, pi] before normalising; ey beyond its range saturates (also
    +-inf); NaN inputs and an infinite e_psi raise ValueError.
    """

    def __init__(self, params, rules: RuleBase | str | Path | None = None,
                 grid: int = DEFAULT_GRID, interp: str = "triangles") -> None:
        if rules is None:
            rules = params.fuzzy_rules
        self.rule_base = rules if isinstance(rules, RuleBase) else load_rules(rules)
        self.surface = lookup_surface(self.rule_base, grid, interp)
        self.ey_range_m = float(params.fuzzy_ey_range_m)
        self.epsi_range_rad = math.radians(params.fuzzy_epsi_range_deg)
        self.k_min = (float(params.Ky_min), float(params.Kpsi_min), float(params.Kp_min))
        self.k_max = (float(params.Ky_max), float(params.Kpsi_max), float(params.Kp_max))
        span = tuple(hi - lo for lo, hi in zip(self.k_min, self.k_max))
        self._inv_ey = 1.0 / self.ey_range_m
        self._inv_epsi = 1.0 / self.epsi_range_rad
        s = self.surface
        self._lv = s.evaluator()
        self._gk = s.evaluator(s.flat_affine(span, self.k_min))

    def normalise(self, ey_m: float, epsi_rad: float) -> tuple[float, float]:
        """Normalised, saturated inputs in [-1, 1]."""
        if epsi_rad > math.pi or epsi_rad < -math.pi:
            epsi_rad = _wrap(epsi_rad)
        x, y = ey_m * self._inv_ey, epsi_rad * self._inv_epsi
        return min(1.0, max(-1.0, x)), min(1.0, max(-1.0, y))

    def levels(self, ey_m: float, epsi_rad: float) -> tuple[float, float, float]:
        """(K'y, K'psi, K'p) in [0, 1]."""
        if epsi_rad > math.pi or epsi_rad < -math.pi:
            epsi_rad = _wrap(epsi_rad)
        return self._lv(ey_m * self._inv_ey, epsi_rad * self._inv_epsi)

    def gains(self, ey_m: float, epsi_rad: float) -> tuple[float, float, float]:
        """(Ky, Kpsi, Kp) = (K_max - K_min) K' + K_min, in physical units."""
        if epsi_rad > math.pi or epsi_rad < -math.pi:
            epsi_rad = _wrap(epsi_rad)
        return self._gk(ey_m * self._inv_ey, epsi_rad * self._inv_epsi)

    def reference_gains(self, ey_m: float, epsi_rad: float) -> tuple[float, float, float]:
        """The same through the numpy reference (slow; for tests and plots)."""
        x, y = self.normalise(ey_m, epsi_rad)
        lv = reference_levels(self.rule_base, x, y)
        return tuple(float((hi - lo) * k + lo)
                     for lo, hi, k in zip(self.k_min, self.k_max, lv))  # type: ignore[return-value]
