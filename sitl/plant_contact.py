"""Contact forces of the plant: the tracks and the seal ring on the wall (jitted).

Each track is integrated element by element with Wong's shear law made 2-D, under a load
distribution along the track that follows its pitch moment; the seal ring drags with
regularised Coulomb friction. An element's force and its 3x3 contribution to the friction
Jacobian J = dF/d(vx, vy, wz) come from one shear law (_shear) and one mapping (_element)
for both. J travels as a 9-tuple, row major, added to in the order of the elements.

The functions are compiled with inline='always', for sitl/plant_kernel.py's _kernel; their
argument c is its Consts (the scalar parameters).
"""

from __future__ import annotations

import math

from numba import njit

from sitl.plant_layout import O_F1, O_FN1, O_FY1, O_MZL1, O_R1, O_SAT1

SAT_LEVEL = 0.99  # an element counts as "saturated" when 1 - exp(-j/K) exceeds this
# Weight of the tangent term of the friction Jacobian. 1 would be the exact tangent
# (Rosenbrock-Euler); it chatters with a period of two steps (+-35 m/s^2 in the IMU)
# whenever an element must go from saturated to sticking (belt starting from rest, a
# slide arresting): in saturation the tangent slope of 1 - exp(-j/K) is ~0, so one step
# overshoots zero slip by ~dt mu F_N / m = 30 mm/s against a saturation scale of ~0.1 mm/s.
# 0 is the secant ("lagged magnitude", Picard) linearisation, f ~ -n [c(|s|)/|s|] A s with
# the magnitude frozen: it is stiffer than the tangent (1 - exp is concave), so a step never
# overshoots zero slip, and it has the same fixed points, so steady slips and forces are
# unchanged; transients stay first order in dt (test_dt_convergence_driving).
JAC_TANGENT = 0.0
PITCH_TIP_MARGIN = 1e-9  # relative margin on |e| -> l/2 when the load centre reaches a track end

_INLINE = {"cache": True, "fastmath": True, "inline": "always"}


@njit(**_INLINE)
def _track_weights(wbuf, xt, Nk, Mk, c):
    """Load distribution along a track carrying Nk > 0 with load moment Mk: linear
    (trapezoid) while the load centre e = Mk / Nk is within the middle third; beyond that
    the light end lifts and the contact becomes a triangle of length 3 (l/2 - |e|) (no
    tension between belt and wall). |e| >= l/2: the robot pitches over that end (e is held
    just inside it). Fills wbuf with the element weights; returns their sum and whether
    the robot pitches over."""
    nc = xt.shape[0]
    l = c.l
    half = c.half
    e = Mk / Nk
    emax = half * (1.0 - PITCH_TIP_MARGIN)
    over = e > emax or e < -emax
    if over:
        e = emax if e > 0.0 else -emax
    trap = abs(e) <= l / 6.0
    Lc = 3.0 * (half - abs(e))
    xe = half if e > 0.0 else -half
    wsum = 0.0
    for i in range(nc):
        xi = xt[i]
        if trap:
            w = 1.0 / l + 12.0 * e * xi / (l * l * l)
        else:
            dist = abs(xe - xi)
            w = 2.0 / Lc * (1.0 - dist / Lc) if dist < Lc else 0.0
        w = max(w, 0.0)
        wbuf[i] = w
        wsum += w
    if wsum <= 0.0:  # contact shorter than one cell: all on the end element
        wbuf[nc - 1 if e > 0.0 else 0] = 1.0
        wsum = 1.0
    return wsum, over


@njit(**_INLINE)
def _shear(k0, sig, sx, sy):
    """The 2-D shear law at slip velocity (sx, sy) of magnitude sig, with j / K = k0 sig:
    c = 1 - exp(-k0 sig), psi1 = c / sig, psi2 = sig dpsi1/dsig and e = s / sig (0 in the
    linear band a = k0 sig < 1e-6, where the series replace the exp)."""
    a = k0 * sig
    if a < 1e-6:
        c = a
        psi1 = k0 * (1.0 - 0.5 * a)
        psi2 = -0.5 * k0 * a
        ex = 0.0
        ey = 0.0
    else:
        inv = 1.0 / sig
        E = math.exp(-a)
        c = 1.0 - E
        psi1 = c * inv
        psi2 = ((1.0 + a) * E - 1.0) * inv
        ex = sx * inv
        ey = sy * inv
    return c, psi1, psi2, ex, ey


@njit(**_INLINE)
def _element(n, mux, muy, psi1, psi2, ex, ey, sx, sy, x, y, J):
    """Friction (fx, fy) of an element at body (x, y) loaded with n, and the 3x3 Jacobian J
    (a 9-tuple, row major) with the element's share added."""
    # f = -n psi1(|s|) A s, A = diag(mux, muy)
    fx = -n * psi1 * mux * sx
    fy = -n * psi1 * muy * sy
    # df/ds = -n [psi1 A + psi2 A e e^T], psi2 = |s| dpsi1/d|s|, e = s/|s|
    psi2 *= JAC_TANGENT
    D11 = -n * mux * (psi1 + psi2 * ex * ex)
    D12 = -n * mux * psi2 * ex * ey
    D21 = -n * muy * psi2 * ey * ex
    D22 = -n * muy * (psi1 + psi2 * ey * ey)
    J00, J01, J02, J10, J11, J12, J20, J21, J22 = J
    # map through ds/d(vx, vy, wz) = [[1, 0, -y], [0, 1, x]]
    J00 += D11
    J01 += D12
    J02 += -y * D11 + x * D12
    J10 += D21
    J11 += D22
    J12 += -y * D21 + x * D22
    J20 += -y * D11 + x * D21
    J21 += -y * D12 + x * D22
    J22 += y * y * D11 - x * y * (D12 + D21) + x * x * D22
    return fx, fy, (J00, J01, J02, J10, J11, J12, J20, J21, J22)


@njit(**_INLINE)
def _track_elements(wbuf, xt, scale, u, yk, vx, vy, wz, c, J):
    """Wong's shear law made 2-D over the elements of the track at y = yk, belt speed u,
    element loads wbuf * scale: (longitudinal friction, lateral friction, yaw moment of the
    lateral friction, saturated elements, J with the track's share added)."""
    half = c.half
    mu = c.mu
    mut = c.mut
    K = c.K
    Klat = c.Klat
    V = max(abs(u), c.eps)  # belt speed: sets the time an element has been in contact
    kv = 1.0 / V
    ub = u / V  # sign of the belt speed, linear inside the band
    sxk = vx - yk * wz - u  # slip velocity of the belt against the wall, x part
    Fk = 0.0
    Fyk = 0.0
    Mzl = 0.0
    nsat = 0
    for i in range(xt.shape[0]):
        xi = xt[i]
        ni = wbuf[i] * scale
        if ni <= 0.0:
            continue
        # distance travelled since the belt material entered contact: the belt runs
        # backward relative to the body, so for omega >= 0 it enters at the front
        # (x = +l/2), otherwise at the rear. Inside the regularisation band |r omega| < eps
        # this blends linearly to the uniform l/2: a stopped belt has no entry end (all of
        # it was laid when it stopped), so a parked robot's grip is symmetric, and the
        # force is continuous as omega changes sign (a switch on the sign would jump there).
        di = half - xi * ub
        sx = sxk
        sy = vy + xi * wz
        sig = math.sqrt(sx * sx + sy * sy)
        # Wong's shear displacement j = s d / V, normalised by its modulus per axis
        # (K_shear along the track, K_shear_lat across it: the paper's lateral law is
        # Coulomb, i.e. a small lateral modulus); the force acts against the slip
        # velocity, as Coulomb friction does once it slides.
        qx = sx / K
        qy = sy / Klat
        qn = math.sqrt(qx * qx + qy * qy)
        k0 = di * kv * (qn / sig if sig > 1e-12 else 1.0 / K)  # j / K = k0 |s|
        cs, psi1, psi2, ex, ey = _shear(k0, sig, sx, sy)
        if cs > SAT_LEVEL:
            nsat += 1
        fx, fy, J = _element(ni, mu, mut, psi1, psi2, ex, ey, sx, sy, xi, yk, J)
        Fk += fx
        Fyk += fy
        Mzl += xi * fy
    return Fk, Fyk, Mzl, nsat, J


@njit(**_INLINE)
def _tracks(out, c, xt, wbuf, om1, om2, N1raw, N2raw, Mk, vx, vy, wz):
    """Both tracks' push on the body (friction less rolling resistance): (Fx, Fy, Mz, J,
    whether a track's load centre reached its end). Writes the per-track outputs."""
    B = c.B
    r = c.r
    muf = c.muf
    eps = c.eps
    nc = xt.shape[0]
    Fx = 0.0
    Fy = 0.0
    Mz = 0.0
    J = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    over = False
    for k in range(2):  # track 1 at y = +B/2, track 2 at y = -B/2
        if k == 0:
            Nk = max(N1raw, 0.0)
            yk = 0.5 * B
            u = r * om1
        else:
            Nk = max(N2raw, 0.0)
            yk = -0.5 * B
            u = r * om2
        Fk = 0.0
        Fyk = 0.0
        Mzl = 0.0
        nsat = 0
        if Nk > 0.0:
            wsum, over_k = _track_weights(wbuf, xt, Nk, Mk, c)
            over = over or over_k
            Fk, Fyk, Mzl, nsat, J = _track_elements(wbuf, xt, Nk / wsum, u, yk, vx, vy, wz, c, J)
        # rolling resistance: the belt rolling over its wheels, against the belt's
        # motion relative to the body (so a parked robot has none); signed so that
        # the track's net push on the body is F_k - R_k
        Rk = muf * Nk * u / math.sqrt(u * u + eps * eps)
        Fx += Fk - Rk
        Fy += Fyk
        Mz += Mzl - yk * (Fk - Rk)
        out[O_F1 + k] = Fk
        out[O_R1 + k] = Rk
        out[O_FY1 + k] = Fyk
        out[O_MZL1 + k] = Mzl
        out[O_SAT1 + k] = nsat / nc
        out[O_FN1 + k] = Nk
    return Fx, Fy, Mz, J, over


@njit(**_INLINE)
def _seal_ring(seal, Fq, c, vx, vy, wz, J):
    """The seal ring's drag, regularised Coulomb with F_Nq shared evenly over the elements
    seal (N, 2): (fx, fy, mz, J with the ring's share added)."""
    mud = c.mud
    mudt = c.mudt
    sfx = 0.0
    sfy = 0.0
    smz = 0.0
    if Fq > 0.0:
        ns = seal.shape[0]
        nq = Fq / ns
        k0 = 1.0 / c.eps
        for i in range(ns):
            xi = seal[i, 0]
            yi = seal[i, 1]
            sx = vx - yi * wz
            sy = vy + xi * wz
            sig = math.sqrt(sx * sx + sy * sy)
            _c, psi1, psi2, ex, ey = _shear(k0, sig, sx, sy)
            fx, fy, J = _element(nq, mud, mudt, psi1, psi2, ex, ey, sx, sy, xi, yi, J)
            sfx += fx
            sfy += fy
            smz += xi * fy - yi * fx
    return sfx, sfy, smz, J