"""A track in a skid turn: Coulomb friction along the contact, in closed form.

In a turn every element of a track slides sideways (at w (x + s0), x along the track, the
centre of rotation shifted to x = -s0) while the belt also slips lengthwise at s_x, the
same for the whole track. Coulomb friction acts against each element's slip direction,
so one budget is shared between the two directions: the more a track slides sideways,
the more lengthwise slip it needs for the same tractive force. With a uniform load N
over the contact length l, u = x + s0 and the slip length a = s_x / w (m), the integrals
have closed forms (anisotropic coefficients mu lengthwise, mu_t sideways, as the plant):

    F_x  = -mu   N sgn(w) (a / l) [asinh(u / |a|)]          (tractive force, + forward)
    F_y  = -mu_t N sgn(w) (1 / l) [sqrt(a^2 + u^2)]         (lateral force, + left)
    M_z  = -mu_t N sgn(w) (1 / l) [(u sqrt(a^2+u^2) - a^2 asinh(u/|a|)) / 2 - s0 sqrt(a^2+u^2)]

each bracket taken from u = s0 - l/2 to s0 + l/2. At a = 0 they reduce to the paper's
F_y = -2 sgn(w) mu_t s0 N / l and M_r = sgn(w) mu_t N (l^2/4 - s0^2) / l (M_z = -M_r).
The paper's model uses those a = 0 limits; the plant (sitl/plant.py) integrates the same
law element by element, which is why this module exists: the reduced model's s0 and
turning resistance were off by 20-60% wherever a track pulls or brakes hard in a turn.
"""

from __future__ import annotations

import math


def _bracket_asinh(a: float, lo: float, hi: float) -> float:
    """a * [asinh(u / |a|)]_lo^hi, continuous at a = 0 (-> 0)."""
    aa = abs(a)
    if aa < 1e-12:
        return 0.0
    return a * (math.asinh(hi / aa) - math.asinh(lo / aa))


def track_forces(a: float, s0: float, fn: float, w: float, mu: float, mu_t: float,
                 l: float) -> tuple[float, float, float]:
    """(F_x, F_y, M_z) of one track in a skid turn at yaw rate w (rad/s, nonzero), slip
    length a = s_x / w (m; s_x = ground speed of the track minus belt speed), centre of
    rotation shift s0 (m) and normal load fn (N). M_z is about the track's own mid-point."""
    if fn <= 0.0 or w == 0.0:
        return 0.0, 0.0, 0.0
    sg = 1.0 if w > 0.0 else -1.0
    lo, hi = s0 - 0.5 * l, s0 + 0.5 * l
    r_lo, r_hi = math.sqrt(a * a + lo * lo), math.sqrt(a * a + hi * hi)
    fx = -mu * fn * sg * _bracket_asinh(a, lo, hi) / l
    fy = -mu_t * fn * sg * (r_hi - r_lo) / l
    aa = abs(a)
    if aa < 1e-12:
        prim_hi, prim_lo = 0.5 * hi * abs(hi), 0.5 * lo * abs(lo)
    else:
        prim_hi = 0.5 * (hi * r_hi - a * a * math.asinh(hi / aa))
        prim_lo = 0.5 * (lo * r_lo - a * a * math.asinh(lo / aa))
    mz = -mu_t * fn * sg * ((prim_hi - prim_lo) - s0 * (r_hi - r_lo)) / l
    return fx, fy, mz


def slip_length_for_force(force: float, s0: float, fn: float, w: float, mu: float,
                          l: float, a0: float = 0.0, use_max: float = 0.95,
                          iters: int = 8) -> tuple[float, bool]:
    """The slip length a (m) at which a turning track delivers tractive force ``force``
    (N), and whether the force had to be limited to use_max mu F_N (saturated).

    |F_x| = mu F_N h(|a|) / l with h(x) = x [asinh(u/x)] rising from 0 to l, infinitely
    steep at 0 and flat far out, and the sign of a is known from the force's. Plain Newton on
    the signed a fell into a 2-cycle between a = +-l/2 there (F_x +-16 N asked -6.5 N: the
    inner track's sprocket command then jumped 2.6 <-> 0.3 rad/s every tick on the paper's
    circle). So: Newton on x = |a| from the warm start |a0|, kept inside a bracket that
    every evaluation narrows (bisection when a step leaves it): it cannot leave the root's
    side of zero, and converges from any start."""
    if fn <= 0.0 or w == 0.0:
        return 0.0, force != 0.0
    cap = use_max * mu * fn
    sat = abs(force) > cap
    f = max(min(force, cap), -cap)
    if f == 0.0:
        return 0.0, sat
    sg = 1.0 if w > 0.0 else -1.0
    lo, hi = s0 - 0.5 * l, s0 + 0.5 * l
    k = -mu * fn * sg / l  # F_x = k a [asinh(u / |a|)]
    target = abs(f / k)  # h(x) = target, 0 < target < use_max * l
    sign = 1.0 if f * k > 0.0 else -1.0
    x_lo, x_hi = 0.0, math.inf  # h(x_lo) < target < h(x_hi)
    # warm start, or a cold guess (h'(x) is about 4 where most forces sit)
    x = abs(a0) if abs(a0) > 1e-4 * l else 0.25 * target
    for _ in range(iters):
        r_lo, r_hi = math.sqrt(x * x + lo * lo), math.sqrt(x * x + hi * hi)
        ash = math.asinh(hi / x) - math.asinh(lo / x)
        g = x * ash - target
        if g < 0.0:
            x_lo = x
        else:
            x_hi = x
        dg = ash - (hi / r_hi - lo / r_lo)  # h'(x) > 0
        # Newton in ln x: the root spans decades (a ~ 1e-4 m at small forces, ~l near the
        # cap), and a step in ln x never crosses zero.
        x_new = x * math.exp(max(min(-g / (x * dg), 4.0), -4.0)) if dg > 0.0 else x
        if abs(x_new - x) < 1e-10 * l:
            x = x_new
            break
        if not x_lo < x_new < x_hi:  # the step left the bracket: bisect it (in ln x)
            x_new = math.sqrt(x_lo * x_hi) if x_lo > 0.0 else 0.5 * x_hi
        x = x_new
    return sign * x, sat


def s0_for_lateral_force(f_req: float, a1: float, a2: float, fn1: float, fn2: float, w: float,
                         mu_t: float, l: float, s0_init: float = 0.0,
                         iters: int = 8) -> float:
    """The shift s0 (m, |s0| <= l/2) at which both tracks together push sideways with
    f_req (N, + left): Newton's method on F_y1 + F_y2, monotonic in s0."""
    if w == 0.0 or fn1 + fn2 <= 0.0:
        return 0.0
    sg = 1.0 if w > 0.0 else -1.0
    half = 0.5 * l
    s0 = max(min(s0_init, half), -half)
    for _ in range(iters):
        g, dg = -f_req, 0.0
        for a, fn in ((a1, fn1), (a2, fn2)):
            if fn <= 0.0:
                continue
            k = -mu_t * fn * sg / l
            lo, hi = s0 - half, s0 + half
            r_lo, r_hi = math.sqrt(a * a + lo * lo), math.sqrt(a * a + hi * hi)
            g += k * (r_hi - r_lo)
            dg += k * ((hi / r_hi if r_hi > 0 else 1.0) - (lo / r_lo if r_lo > 0 else -1.0))
        if dg == 0.0:
            break
        step = g / dg
        s0_new = max(min(s0 - step, half), -half)
        if abs(s0_new - s0) < 1e-10:
            s0 = s0_new
            break
        s0 = s0_new
    return s0
