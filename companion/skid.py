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

from common.jit import HAVE_NUMBA, njit

# numba's disk cache keys each kernel on this file; no fastmath, so each kernel does the same
# IEEE operations in the same order as its plain-Python form (the same numbers to the bit).
_JIT = {"cache": True}


@njit(**_JIT)
def _prims(a: float, u: float) -> tuple[float, float, float, float]:
    """(a asinh(u/|a|), R, P2, P3) at u, R = sqrt(a^2 + u^2): the primitives of a/R, u/R,
    u^2/R and u^3/R in u; their a -> 0 limits at |a| < 1e-12."""
    aa = abs(a)
    if aa < 1e-12:
        au = abs(u)
        return 0.0, au, 0.5 * u * au, u * u * au / 3.0
    r = math.sqrt(a * a + u * u)
    ash = math.asinh(u / aa)
    return a * ash, r, 0.5 * (u * r - a * a * ash), (u * u - 2.0 * a * a) * r / 3.0


@njit(**_JIT)
def track_forces(a: float, s0: float, fn: float, w: float, mu: float, mu_t: float,
                 l: float, c: float = 0.0) -> tuple[float, float, float]:
    """(F_x, F_y, M_z) of one track in a skid turn at yaw rate w (rad/s, nonzero), slip
    length a = s_x / w (m; s_x = ground speed of the track minus belt speed), centre of
    rotation shift s0 (m) and normal load fn (N), spread along the track as
    fn (1 + c x) / l (c = 12 e / l^2 for a load centre at x = e, the plant's trapezoid;
    |e| <= l/6 keeps it positive). M_z is about the track's own mid-point."""
    if fn <= 0.0 or w == 0.0:
        return 0.0, 0.0, 0.0
    sg = 1.0 if w > 0.0 else -1.0
    lo, hi = s0 - 0.5 * l, s0 + 0.5 * l
    b_lo, r_lo, p2_lo, p3_lo = _prims(a, lo)
    b_hi, r_hi, p2_hi, p3_hi = _prims(a, hi)
    # weight 1 + c x = A + c u with x = u - s0
    A = 1.0 - c * s0
    dr, dp2 = r_hi - r_lo, p2_hi - p2_lo
    fx = -mu * fn * sg * (A * (b_hi - b_lo) + c * a * dr) / l
    fy = -mu_t * fn * sg * (A * dr + c * dp2) / l
    # int (u - s0)(A + c u) u / R du
    mz = -mu_t * fn * sg * ((A - c * s0) * dp2 + c * (p3_hi - p3_lo) - s0 * A * dr) / l
    return fx, fy, mz


@njit(**_JIT)
def slip_length_for_force(force: float, s0: float, fn: float, w: float, mu: float,
                          l: float, a0: float = 0.0, use_max: float = 0.95,
                          iters: int = 8, c: float = 0.0) -> tuple[float, bool]:
    """The slip length a (m) at which a turning track delivers tractive force ``force``
    (N), and whether the force had to be limited to use_max mu F_N (saturated).

    |F_x| = mu F_N h(|a|) / l with h(x) = x [asinh(u/x)] (uniform load) rising from 0 to l, infinitely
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
    k = -mu * fn * sg / l  # F_x = k a ((1 - c s0) [asinh(u / |a|)] + c [R])
    A = 1.0 - c * s0
    target = abs(f / k)  # h(x) = target, 0 < target < use_max * l
    sign = 1.0 if f * k > 0.0 else -1.0
    x_lo, x_hi = 0.0, math.inf  # h(x_lo) < target < h(x_hi)
    # warm start, or a cold guess (h'(x) is about 4 where most forces sit)
    x = abs(a0) if math.isfinite(a0) and abs(a0) > 1e-4 * l else 0.25 * target
    for _ in range(iters):
        r_lo, r_hi = math.sqrt(x * x + lo * lo), math.sqrt(x * x + hi * hi)
        ash = math.asinh(hi / x) - math.asinh(lo / x)
        dr = r_hi - r_lo
        g = x * (A * ash + c * dr) - target
        if g < 0.0:
            x_lo = x
        else:
            x_hi = x
        dg = A * (ash - (hi / r_hi - lo / r_lo)) + c * (dr + x * x * (1.0 / r_hi - 1.0 / r_lo))  # h' > 0
        # Newton in ln x: the root spans decades (a ~ 1e-4 m at small forces, ~l near the
        # cap), and a step in ln x never crosses zero.
        if dg > 0.0 and math.isfinite(dg):
            x_new = x * math.exp(max(min(-g / (x * dg), 4.0), -4.0))
            if abs(x_new - x) < 1e-10 * l:
                x = x_new
                break
        else:  # h' lost to cancellation (x >> l): no Newton step, bisect
            x_new = math.nan
        if not x_lo < x_new < x_hi:  # the step left the bracket: bisect it (in ln x), or grow it
            if x_hi == math.inf:
                x_new = x_lo * math.exp(4.0)
            elif x_lo > 0.0:
                x_new = math.sqrt(x_lo * x_hi)
            else:
                x_new = 0.5 * x_hi
        x = x_new
    return sign * x, sat


@njit(**_JIT)
def _lateral_force_slope(a: float, fn: float, c: float, s0: float, sg: float, mu_t: float,
                         l: float) -> tuple[float, float]:
    """(F_y, dF_y/ds0) of one loaded track (fn > 0) at shift s0: s0_for_lateral_force's
    Newton terms."""
    half = 0.5 * l
    k = -mu_t * fn * sg / l
    lo, hi = s0 - half, s0 + half
    _, r_lo, p2_lo, _ = _prims(a, lo)
    _, r_hi, p2_hi, _ = _prims(a, hi)
    A = 1.0 - c * s0
    g = k * (A * (r_hi - r_lo) + c * (p2_hi - p2_lo))
    # d/ds0: the weight at each end is 1 + c x, x = +-l/2; dA/ds0 = -c
    t_hi = hi / r_hi if r_hi > 0 else 1.0
    t_lo = lo / r_lo if r_lo > 0 else -1.0
    return g, k * (t_hi * (1.0 + c * half) - t_lo * (1.0 - c * half) - c * (r_hi - r_lo))


@njit(**_JIT)
def s0_for_lateral_force(f_req: float, a1: float, a2: float, fn1: float, fn2: float, w: float,
                         mu_t: float, l: float, s0_init: float = 0.0,
                         iters: int = 8, c1: float = 0.0, c2: float = 0.0) -> float:
    """The shift s0 (m, |s0| <= l/2) at which both tracks together push sideways with
    f_req (N, + left): Newton's method on F_y1 + F_y2, monotonic in s0."""
    if w == 0.0 or fn1 + fn2 <= 0.0:
        return 0.0
    sg = 1.0 if w > 0.0 else -1.0
    half = 0.5 * l
    s0 = max(min(s0_init, half), -half)
    for _ in range(iters):
        g, dg = -f_req, 0.0
        if not fn1 <= 0.0:  # (not <=: a NaN load makes the sum NaN, as it always did)
            g1, dg1 = _lateral_force_slope(a1, fn1, c1, s0, sg, mu_t, l)
            g += g1
            dg += dg1
        if not fn2 <= 0.0:
            g2, dg2 = _lateral_force_slope(a2, fn2, c2, s0, sg, mu_t, l)
            g += g2
            dg += dg2
        if dg == 0.0:
            break
        step = g / dg
        s0_new = max(min(s0 - step, half), -half)
        if abs(s0_new - s0) < 1e-10:
            s0 = s0_new
            break
        s0 = s0_new
    return s0


@njit(**_JIT)
def turn_balance(f1: float, f2: float, s0: float, a1: float, a2: float, fn1: float, fn2: float,
                 c1: float, c2: float, w: float, mu: float, mu_t: float, l: float,
                 use_max: float, f_base: float, v: float, seal_fn: float, seal_mu_t: float,
                 seal_wr: float, iters: int, newton: int) -> tuple[float, float, float, float, float]:
    """(s0, a1, a2, F_y, M_z) of a steady skid turn at yaw rate w (nonzero) with the tracks
    (loads fn1, fn2 > 0 in sum, gradients c1, c2) delivering f1, f2: ``iters`` rounds of the
    slip lengths a_k for those forces, then the shift s0 at which the tracks' lateral friction
    holds f_base (N, the in-plane gravity's lateral part and the centripetal force) plus the
    seal's lateral drag at vy = s0 w, from the warm start (s0, a1, a2); F_y and M_z of both
    tracks at the result. One compiled call for RobotModel.skid_turn, which says what each
    term is: its five calls a round from Python cost more than their arithmetic. The seal's
    drag is RobotModel.seal_drag's lateral part, the same operations in the same order:
    seal_mu_t (seal_fn / sqrt(v^2 + vy^2 + seal_wr^2 + 1e-6)) vy, seal_wr the ring's mean
    radius times w (tests/test_skid.py holds the two together)."""
    for _ in range(iters):
        a1 = slip_length_for_force(f1, s0, fn1, w, mu, l, a1, use_max, newton, c1)[0]
        a2 = slip_length_for_force(f2, s0, fn2, w, mu, l, a2, use_max, newton, c2)[0]
        vy = s0 * w
        dy = seal_mu_t * (seal_fn / math.sqrt(v * v + vy * vy + seal_wr * seal_wr + 1e-6)) * vy
        s0 = s0_for_lateral_force(f_base + dy, a1, a2, fn1, fn2, w, mu_t, l, s0, newton, c1, c2)
    _, fy1, mz1 = track_forces(a1, s0, fn1, w, mu, mu_t, l, c1)
    _, fy2, mz2 = track_forces(a2, s0, fn2, w, mu, mu_t, l, c2)
    return s0, a1, a2, fy1 + fy2, mz1 + mz2


_WARM: list[bool] = []  # turn_balance has run once in this process


def warm() -> None:
    """Run turn_balance once in this process (numba compiles it, or loads it from its disk
    cache: 0.4 s from the cache on this 2-core box), so that the first turning tick does not
    stall the loop for it. A no-op after the first call, and without numba."""
    if _WARM:
        return
    _WARM.append(True)
    if HAVE_NUMBA:
        turn_balance(3.0, 5.0, 0.01, 0.0, 0.0, 20.0, 25.0, 0.0, 0.0, 0.2, 0.6, 0.4, 0.28, 0.95, 3.0,
                     0.075, 5.0, 0.3, 0.02, 1, 3)
