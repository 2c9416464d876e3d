"""Software-in-the-loop plant: the robot's true 3-DOF dynamics on the wall.

This is the "world" the controllers drive; it is deliberately richer than the
controller's reduced model (companion/model.py): the track-wall friction is
integrated element by element along each track with Wong's shear law made 2-D,
the seal ring drags with regularised Coulomb friction, the load moves between
tracks and along them with gravity and inertia at the centre-of-mass height,
and the actuators (sprocket speed loops, fan, chamber) have their own dynamics.
Conventions are those of docs paper-model.md section 1: wall frame X right, Y up;
body x forward, y left; psi from X to x counter-clockwise; track 1 left
(y = +B/2), track 2 right (y = -B/2); gamma from the vertical.

Why numba: each plant step evaluates ~64 contact elements (2 x contact_points = 40
track elements + N_SEAL = 24 seal elements), each with an exp, a 2x2 force Jacobian and
its 3x3 projection, then a 3x3 linear solve. A numpy-vectorised version of the force
evaluation alone measures ~50 us per step (dozens of small-array operations at ~1 us
each, bench/bench_plant.py), i.e. ~500 us per 10-step call against a budget of ~30 us
for 100x real time with 100 Hz control; Python loops over the elements would be slower
still. The jitted kernel below measures ~9 us per 10-step call (0.9 us per step, call
overhead ~0.75 us) on the development machine. One kernel does everything: a single
compile (~2 s), cached on disk with cache=True (~0.3 s to load).

Time integration: the regularised friction is extremely stiff (at zero slip the
velocity slope is ~1e5 N s/m against m = 2.73 kg, i.e. a time constant of ~30 us),
so explicit Euler at 1 ms is violently unstable. The velocities use a linearly-implicit
Euler step: the friction forces F(v) and their Jacobian J = dF/d(vx, vy, wz) (each
element's 2x2 derivative of force w.r.t. slip, mapped through its lever arm) are
computed at the start of the step, then (M - dt J) dv = dt F is solved (3x3, Cramer).
The Jacobian is the secant one (see JAC_TANGENT for why not the exact tangent).
Positions then use the new velocities (semi-implicit Euler) at the mid-step heading.
Actuator and chamber lags use exact exponential discretisation. The outputs of a call
(forces, loads, accelerations, see PlantTruth) are those evaluated at the start of its
last substep, i.e. one plant step (1 ms) older than the state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from companion.params import Params

# ---------------------------------------------------------------------------------------
# Module constants (candidates for params.py; see the report that introduced this file)
# ---------------------------------------------------------------------------------------
N_SEAL = 24  # elements around the seal ring; 24 puts the ring's yaw moment within ~0.5 %
# of the continuous integral at negligible cost (~8 exps more than 16).
SAT_LEVEL = 0.99  # an element counts as "saturated" when 1 - exp(-j/K) exceeds this
SLID_SPEED_MPS = 0.05  # 'slid': |centre velocity - track kinematic velocity| above this ...
SLID_TIME_S = 0.5  # ... continuously for this long (friction saturated, the robot slides)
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

# state vector indices
IX, IY, IPSI, IVX, IVY, IWZ, IOM1, IOM2, IFAN, IDP = range(10)
NX = 10

# aux vector: step counter, previous body acceleration (for the load transfer), slid
# timer, event times (NaN until the event happens)
A_CNT, A_AXP, A_AYP, A_SLIDT, A_EV_TIP, A_EV_DET, A_EV_SLID = range(7)
NAUX = 7
# Events, each stamped with the sim time of the state where it was first seen:
#  tipped   - the tracks still carry load (F_N1 + F_N2 > 0) but one of F_N1, F_N2 is negative
#             (a track lifts: roll about the lower track), or a track's load centre reaches
#             its end (pitch-over heading up or down: Fp < 2 H G cos(gamma) / l, inertia aside).
#             The plant then carries on with the loads clipped at 0; it does not simulate
#             the fall itself.
#  detached - Fp - G sin(gamma) <= 0: the tracks carry nothing (ceiling, or dp collapsed).
#  slid     - the centre's velocity differs from the tracks' kinematic velocity
#             r (omega1 + omega2) / 2 along the heading (lateral speed counted only beyond
#             the (l/2)|psi_dot| a skid turn explains) by more than SLID_SPEED_MPS for
#             SLID_TIME_S without a break; stamped when the SLID_TIME_S is complete.
EVENT_NAMES = ("tipped", "detached", "slid")
_EVENT_IDX = (A_EV_TIP, A_EV_DET, A_EV_SLID)

# output vector indices (values at the start of the last substep's force evaluation)
(O_FN1, O_FN2, O_FNQ, O_F1, O_F2, O_R1, O_R2, O_AXSF, O_AYSF, O_SAT1, O_SAT2,
 O_FY1, O_FY2, O_MZL1, O_MZL2, O_SFX, O_SFY, O_SMZ, O_AXK, O_AYK, O_WZD,
 O_N1RAW, O_N2RAW, O_VERR, O_FT) = range(25)
NOUT = 25

# parameter vector indices
(P_M, P_IZ, P_L, P_B, P_H, P_R, P_G, P_GC, P_GS, P_MU, P_MUD, P_MUF, P_MUT, P_MUDT,
 P_K, P_KS, P_AP, P_FANK, P_FANMAX, P_FANTAU, P_CHTAU, P_LEAKA, P_LEAKWL, P_MOTTAU,
 P_OMMAX, P_ALMAX, P_EPS, P_KLAT) = range(28)
NP = 28


def pack_params(p: Params) -> np.ndarray:
    """The flat float64 parameter vector of the kernel, packed once."""
    v = np.zeros(NP)
    v[P_M], v[P_IZ], v[P_L], v[P_B], v[P_H], v[P_R] = p.m, p.Iz, p.l, p.B, p.H, p.r
    v[P_G] = p.G
    v[P_GC] = p.G * math.cos(p.gamma)  # in-plane weight, along -Y
    v[P_GS] = p.G * math.sin(p.gamma)  # normal weight, pulling off the wall
    v[P_MU], v[P_MUD], v[P_MUF] = p.mu, p.mu_delta, p.mu_f
    v[P_MUT], v[P_MUDT], v[P_K] = p.mu_t, p.mu_delta_t, p.K_shear
    v[P_KLAT] = p.K_shear_lat
    v[P_KS] = p.k_s if math.isfinite(p.k_s) else 1e300  # d = 0: no seal load
    v[P_AP] = p.Ap
    v[P_FANK], v[P_FANMAX], v[P_FANTAU] = p.fan_k_pa_per_rpm2, p.fan_max_rpm, p.fan_tau_s
    v[P_CHTAU], v[P_LEAKA], v[P_LEAKWL] = p.chamber_tau_s, p.leak_amp, p.leak_wavelength_m
    v[P_MOTTAU], v[P_OMMAX], v[P_ALMAX] = p.motor_tau_s, p.motor_omega_max_rps, p.motor_alpha_max_rps2
    v[P_EPS] = p.slip_eps_mps
    return v


def track_points(p: Params) -> np.ndarray:
    """x of the track contact elements: centres of contact_points equal cells on [-l/2, l/2]."""
    n = int(p.contact_points)
    return (np.arange(n) + 0.5) * (p.l / n) - p.l / 2


def seal_points(p: Params, n: int = N_SEAL) -> np.ndarray:
    """(n, 2) body-frame positions of the seal elements, equally spaced in arc length on the
    centre line of the sealing edge: the rectangle (l1 + d) x (l2 + d), l1 along x. The edge
    lies outside the chamber (paper-model.md section 2 integrates it outward)."""
    a, b = (p.l1 + p.d) / 2, (p.l2 + p.d) / 2
    per = 4 * (a + b)
    pts = np.zeros((n, 2))
    for k in range(n):
        s = (k + 0.5) * per / n
        # walk the rectangle counter-clockwise from (a, -b)
        if s < 2 * b:
            pts[k] = a, -b + s
        elif s < 2 * b + 2 * a:
            pts[k] = a - (s - 2 * b), b
        elif s < 4 * b + 2 * a:
            pts[k] = -a, b - (s - 2 * b - 2 * a)
        else:
            pts[k] = -a + (s - 4 * b - 2 * a), -b
    return pts


@njit(cache=True, fastmath=True)
def _kernel(s, aux, out, pv, xt, seal, cmd1, cmd2, fan_cmd, n_steps, dt):  # noqa: C901
    """Advance the state s by n_steps of dt (dt = 0: evaluate the outputs only).

    s: state [X, Y, psi, vx, vy, wz, omega1, omega2, fan_rpm, dp]; aux, out: see the
    index constants; pv: packed parameters; xt: track element x; seal: (N, 2) seal
    element positions. Commands are held over the call.
    """
    m = pv[P_M]
    Iz = pv[P_IZ]
    l = pv[P_L]
    B = pv[P_B]
    H = pv[P_H]
    r = pv[P_R]
    Gc = pv[P_GC]
    Gs = pv[P_GS]
    mu = pv[P_MU]
    mud = pv[P_MUD]
    muf = pv[P_MUF]
    mut = pv[P_MUT]
    mudt = pv[P_MUDT]
    K = pv[P_K]
    Klat = pv[P_KLAT]
    eps = pv[P_EPS]
    nc = xt.shape[0]
    ns = seal.shape[0]
    dx = l / nc
    half = 0.5 * l

    # exact first-order lag factors
    if dt > 0.0:
        kmot = 1.0 - math.exp(-dt / pv[P_MOTTAU])
        kfan = 1.0 - math.exp(-dt / pv[P_FANTAU])
        kch = 1.0 - math.exp(-dt / pv[P_CHTAU])
    else:
        kmot = 0.0
        kfan = 0.0
        kch = 0.0
    ommax = pv[P_OMMAX]
    dommax = pv[P_ALMAX] * dt
    wc1 = min(max(cmd1, -ommax), ommax)
    wc2 = min(max(cmd2, -ommax), ommax)
    fanc = min(max(fan_cmd, 0.0), pv[P_FANMAX])
    kw = 2.0 * math.pi / pv[P_LEAKWL]
    wbuf = np.empty(nc)

    for _step in range(n_steps):
        X = s[IX]
        Y = s[IY]
        psi = s[IPSI]
        vx = s[IVX]
        vy = s[IVY]
        wz = s[IWZ]
        t_now = aux[A_CNT] * dt

        # --- adsorption and normal loads -------------------------------------------------
        Fp = s[IDP] * pv[P_AP]
        Fq = max(Fp / pv[P_KS], 0.0)  # seal edge load F_delta = Fp / k_s
        Ft = Fp - Gs  # the tracks together carry the chamber force minus the pull-off weight
        cps = math.cos(psi)
        sps = math.sin(psi)
        gx = -Gc * sps  # in-plane weight in the body frame
        gy = -Gc * cps
        axp = aux[A_AXP]  # last step's acceleration: avoids an algebraic loop
        ayp = aux[A_AYP]
        # roll balance about the body x axis at the wall plane (weight and inertia act at
        # height H): (B/2)(N1 - N2) - H gy = -H m ay  =>  N1 - N2 = (2H/B)(gy - m ay)
        dN = (H / B) * (gy - m * ayp)
        N1raw = 0.5 * Ft + dN
        N2raw = 0.5 * Ft - dN
        # pitch balance about the body y axis, shared equally by the tracks (this is what
        # the paper's support-wheel tipping condition of eq. 35 assumes):
        # sum int x n dx = H (gx - m ax); heading up (gx < 0) the rear carries more.
        Mk = 0.5 * H * (gx - m * axp)
        tipped = False
        detached = Ft <= 0.0
        if not detached and (N1raw < 0.0 or N2raw < 0.0):
            tipped = True  # a track lifts off: the robot rolls about its lower track

        Fx = 0.0
        Fy = 0.0
        Mz = 0.0
        J00 = 0.0
        J01 = 0.0
        J02 = 0.0
        J10 = 0.0
        J11 = 0.0
        J12 = 0.0
        J20 = 0.0
        J21 = 0.0
        J22 = 0.0
        for k in range(2):
            if k == 0:
                Nk = max(N1raw, 0.0)
                yk = 0.5 * B
                u = r * s[IOM1]
            else:
                Nk = max(N2raw, 0.0)
                yk = -0.5 * B
                u = r * s[IOM2]
            Fk = 0.0
            Fyk = 0.0
            Mzl = 0.0
            nsat = 0
            if Nk > 0.0:
                # load distribution along the track: linear (trapezoid) while the load
                # centre e is within the middle third; beyond that the light end lifts
                # and the contact becomes a triangle of length 3 (l/2 - |e|) (no tension
                # between belt and wall). |e| >= l/2: the robot pitches over that end.
                e = Mk / Nk
                emax = half * (1.0 - PITCH_TIP_MARGIN)
                if e > emax or e < -emax:
                    if not detached:
                        tipped = True
                    e = emax if e > 0.0 else -emax
                trap = abs(e) <= l / 6.0
                Lc = 3.0 * (half - abs(e))
                xe = half if e > 0.0 else -half
                # normalise the discretised weights so the elements carry exactly Nk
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
                V = max(abs(u), eps)  # belt speed: sets the time an element has been in contact
                kv = 1.0 / V
                ub = u / V  # sign of the belt speed, linear inside the band
                scale = Nk / wsum
                sxk = vx - yk * wz - u  # slip velocity of the belt against the wall, x part
                for i in range(nc):
                    xi = xt[i]
                    ni = wbuf[i] * scale
                    if ni <= 0.0:
                        continue
                    # distance travelled since the belt material entered contact: the belt
                    # runs backward relative to the body, so for omega >= 0 it enters at
                    # the front (x = +l/2), otherwise at the rear. Inside the regularisation
                    # band |r omega| < eps this blends linearly to the uniform l/2: a stopped
                    # belt has no entry end (all of it was laid when it stopped), so a parked
                    # robot's grip is symmetric, and the force is continuous as omega
                    # changes sign (the plain switch jumps there).
                    di = half - xi * ub
                    sx = sxk
                    sy = vy + xi * wz
                    sig = math.sqrt(sx * sx + sy * sy)
                    # Wong's shear displacement j = s d / V, normalised by its modulus per
                    # axis (K_shear along the track, K_shear_lat across it: the paper's
                    # lateral law is Coulomb, i.e. a small lateral modulus); the force acts
                    # against the slip velocity, as Coulomb friction does once it slides.
                    qx = sx / K
                    qy = sy / Klat
                    qn = math.sqrt(qx * qx + qy * qy)
                    k0 = di * kv * (qn / sig if sig > 1e-12 else 1.0 / K)  # j / K = k0 |s|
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
                    if c > SAT_LEVEL:
                        nsat += 1
                    # f = -n psi1(|s|) A s, A = diag(mu, mu_t), psi1 = (1 - exp(-k0|s|))/|s|
                    fx = -ni * psi1 * mu * sx
                    fy = -ni * psi1 * mut * sy
                    # df/ds = -n [psi1 A + psi2 A e e^T], psi2 = |s| dpsi1/d|s|, e = s/|s|
                    psi2 *= JAC_TANGENT
                    D11 = -ni * mu * (psi1 + psi2 * ex * ex)
                    D12 = -ni * mu * psi2 * ex * ey
                    D21 = -ni * mut * psi2 * ey * ex
                    D22 = -ni * mut * (psi1 + psi2 * ey * ey)
                    # map through ds/d(vx, vy, wz) = [[1, 0, -y], [0, 1, x]]
                    J00 += D11
                    J01 += D12
                    J02 += -yk * D11 + xi * D12
                    J10 += D21
                    J11 += D22
                    J12 += -yk * D21 + xi * D22
                    J20 += -yk * D11 + xi * D21
                    J21 += -yk * D12 + xi * D22
                    J22 += yk * yk * D11 - xi * yk * (D12 + D21) + xi * xi * D22
                    Fk += fx
                    Fyk += fy
                    Mzl += xi * fy
            # rolling resistance: the belt rolling over its wheels, against the belt's
            # motion relative to the body (so a parked robot has none); signed so that
            # the track's net push on the body is F_k - R_k
            Rk = muf * Nk * u / math.sqrt(u * u + eps * eps)
            Fx += Fk - Rk
            Fy += Fyk
            Mz += Mzl - yk * (Fk - Rk)
            if k == 0:
                out[O_F1] = Fk
                out[O_R1] = Rk
                out[O_FY1] = Fyk
                out[O_MZL1] = Mzl
                out[O_SAT1] = nsat / nc
                out[O_FN1] = Nk
            else:
                out[O_F2] = Fk
                out[O_R2] = Rk
                out[O_FY2] = Fyk
                out[O_MZL2] = Mzl
                out[O_SAT2] = nsat / nc
                out[O_FN2] = Nk

        # --- seal ring: regularised Coulomb, F_Nq shared evenly ---------------------------
        sfx = 0.0
        sfy = 0.0
        smz = 0.0
        if Fq > 0.0:
            nq = Fq / ns
            k0 = 1.0 / eps
            for i in range(ns):
                xi = seal[i, 0]
                yi = seal[i, 1]
                sx = vx - yi * wz
                sy = vy + xi * wz
                sig = math.sqrt(sx * sx + sy * sy)
                a = k0 * sig
                if a < 1e-6:
                    psi1 = k0 * (1.0 - 0.5 * a)
                    psi2 = -0.5 * k0 * a
                    ex = 0.0
                    ey = 0.0
                else:
                    inv = 1.0 / sig
                    E = math.exp(-a)
                    psi1 = (1.0 - E) * inv
                    psi2 = ((1.0 + a) * E - 1.0) * inv
                    ex = sx * inv
                    ey = sy * inv
                fx = -nq * psi1 * mud * sx
                fy = -nq * psi1 * mudt * sy
                psi2 *= JAC_TANGENT
                D11 = -nq * mud * (psi1 + psi2 * ex * ex)
                D12 = -nq * mud * psi2 * ex * ey
                D21 = -nq * mudt * psi2 * ey * ex
                D22 = -nq * mudt * (psi1 + psi2 * ey * ey)
                J00 += D11
                J01 += D12
                J02 += -yi * D11 + xi * D12
                J10 += D21
                J11 += D22
                J12 += -yi * D21 + xi * D22
                J20 += -yi * D11 + xi * D21
                J21 += -yi * D12 + xi * D22
                J22 += yi * yi * D11 - xi * yi * (D12 + D21) + xi * xi * D22
                sfx += fx
                sfy += fy
                smz += xi * fy - yi * fx
        Fx += sfx + gx
        Fy += sfy + gy
        Mz += smz
        # body-frame equations: m (vx' - vy wz) = Fx, m (vy' + vx wz) = Fy, Iz wz' = Mz;
        # the Coriolis terms are not stiff and stay explicit
        bx = Fx + m * vy * wz
        by = Fy - m * vx * wz
        bz = Mz

        if dt > 0.0:
            # (M - dt J) dv = dt b, Cramer's rule
            a00 = m - dt * J00
            a01 = -dt * J01
            a02 = -dt * J02
            a10 = -dt * J10
            a11 = m - dt * J11
            a12 = -dt * J12
            a20 = -dt * J20
            a21 = -dt * J21
            a22 = Iz - dt * J22
            r0 = dt * bx
            r1 = dt * by
            r2 = dt * bz
            c00 = a11 * a22 - a12 * a21
            c01 = a12 * a20 - a10 * a22
            c02 = a10 * a21 - a11 * a20
            det = a00 * c00 + a01 * c01 + a02 * c02
            dvx = (r0 * c00 + r1 * (a02 * a21 - a01 * a22) + r2 * (a01 * a12 - a02 * a11)) / det
            dvy = (r0 * c01 + r1 * (a00 * a22 - a02 * a20) + r2 * (a02 * a10 - a00 * a12)) / det
            dwz = (r0 * c02 + r1 * (a01 * a20 - a00 * a21) + r2 * (a00 * a11 - a01 * a10)) / det
            vdx = dvx / dt
            vdy = dvy / dt
            wzd = dwz / dt
        else:
            vdx = bx / m
            vdy = by / m
            wzd = bz / Iz
        axk = vdx - vy * wz  # acceleration of the centre in body axes
        ayk = vdy + vx * wz

        # --- events -----------------------------------------------------------------------
        vk = 0.5 * r * (s[IOM1] + s[IOM2])  # tracks' kinematic speed along the heading
        # A skid turn moves the centre sideways at vy = s0 wz with the rotation centre on the
        # tracks (|s0| <= l/2): that is steering, not sliding. Only lateral speed beyond
        # what such a turn explains counts, plus any longitudinal departure from the tracks.
        vy_excess = max(abs(vy) - half * abs(wz), 0.0)
        verr = math.sqrt((vx - vk) ** 2 + vy_excess * vy_excess)
        if tipped and aux[A_EV_TIP] < 0.0:
            aux[A_EV_TIP] = t_now
        if detached and aux[A_EV_DET] < 0.0:
            aux[A_EV_DET] = t_now
        if verr > SLID_SPEED_MPS:
            aux[A_SLIDT] += dt
            if aux[A_SLIDT] >= SLID_TIME_S - 1e-9 and aux[A_EV_SLID] < 0.0:
                aux[A_EV_SLID] = t_now
        else:
            aux[A_SLIDT] = 0.0

        out[O_FNQ] = Fq
        out[O_SFX] = sfx
        out[O_SFY] = sfy
        out[O_SMZ] = smz
        out[O_AXK] = axk
        out[O_AYK] = ayk
        out[O_AXSF] = axk - gx / m  # specific force (what an accelerometer reads): a - g
        out[O_AYSF] = ayk - gy / m
        out[O_WZD] = wzd
        out[O_N1RAW] = N1raw
        out[O_N2RAW] = N2raw
        out[O_VERR] = verr
        out[O_FT] = Ft

        if dt <= 0.0:
            break

        # --- integrate --------------------------------------------------------------------
        vxn = vx + dvx
        vyn = vy + dvy
        wzn = wz + dwz
        pm = psi + 0.5 * dt * wzn
        cm = math.cos(pm)
        sm = math.sin(pm)
        s[IX] = X + dt * (vxn * cm - vyn * sm)
        s[IY] = Y + dt * (vxn * sm + vyn * cm)
        s[IPSI] = psi + dt * wzn
        s[IVX] = vxn
        s[IVY] = vyn
        s[IWZ] = wzn
        aux[A_AXP] = axk
        aux[A_AYP] = ayk
        # sprocket speed loops: first-order lag, acceleration limited
        dw = (wc1 - s[IOM1]) * kmot
        s[IOM1] += min(max(dw, -dommax), dommax)
        dw = (wc2 - s[IOM2]) * kmot
        s[IOM2] += min(max(dw, -dommax), dommax)
        # fan and chamber
        s[IFAN] += (fanc - s[IFAN]) * kfan
        leak = 1.0 + pv[P_LEAKA] * math.sin(kw * X) * math.sin(kw * Y)
        dps = pv[P_FANK] * s[IFAN] * s[IFAN] / leak
        s[IDP] += (dps - s[IDP]) * kch
        aux[A_CNT] += 1.0


@dataclass(slots=True)
class PlantTruth:
    """The plant's true state and contact quantities (forces on the body, body frame).

    f1_n, f2_n: net longitudinal friction of the track elements (rolling resistance not
    included); r1_n, r2_n: rolling resistance, signed with the belt speed, so the track's
    net push on the body is f_k - r_k. ax/ay/az: specific force at the centre in body axes
    (what an accelerometer reads, gravity included). sat1/sat2: fraction of a track's
    elements whose shear law is saturated (1 - exp(-j/K) > SAT_LEVEL).
    """
    t_s: float
    x_m: float
    y_m: float
    psi_rad: float
    vx_mps: float
    vy_mps: float
    psi_dot_rps: float
    omega1_rps: float
    omega2_rps: float
    fan_rpm: float
    dp_pa: float
    fn1_n: float
    fn2_n: float
    fnq_n: float
    f1_n: float
    f2_n: float
    r1_n: float
    r2_n: float
    ax_mps2: float
    ay_mps2: float
    az_mps2: float
    sat1: float
    sat2: float
    fy1_n: float  # lateral friction of track 1 / 2
    fy2_n: float
    mz_lat1_nm: float  # yaw moment of a track's lateral friction about the centre
    mz_lat2_nm: float
    seal_fx_n: float  # seal friction force and yaw moment
    seal_fy_n: float
    seal_mz_nm: float
    psi_ddot_rps2: float


class Plant:
    """The robot on its wall. Step it with sprocket and fan commands held over a call.

    >>> p = Plant.steady(Params(), dp_pa=4000.0, psi=math.pi / 2)
    >>> p.step(5.0, 5.0, p.fan_hold_rpm, 10)
    """

    def __init__(self, params: Params, x: float = 0.0, y: float = 0.0, psi: float = 0.0,
                 dp: float = 0.0, fan_rpm: float = 0.0) -> None:
        self.params = params
        self.dt_s = 1.0 / params.plant_rate_hz
        self._pv = pack_params(params)
        self._xt = track_points(params)
        self._seal = seal_points(params)
        self.state = np.zeros(NX)
        self.state[IX], self.state[IY], self.state[IPSI] = x, y, psi
        self.state[IFAN], self.state[IDP] = fan_rpm, dp
        self._aux = np.zeros(NAUX)
        for i in _EVENT_IDX:
            self._aux[i] = -1.0  # not yet (no NaN: the kernel uses fastmath)
        self._out = np.zeros(NOUT)
        self.fan_hold_rpm = fan_rpm
        self.evaluate()

    @classmethod
    def steady(cls, params: Params, dp_pa: float, x: float = 0.0, y: float = 0.0,
               psi: float = 0.0) -> "Plant":
        """A parked robot in steady state: chamber at dp_pa, the fan at the speed whose
        static pressure at (x, y) is dp_pa (kept in .fan_hold_rpm; command it to hold)."""
        leak = 1.0 + params.leak_amp * math.sin(2 * math.pi * x / params.leak_wavelength_m) \
            * math.sin(2 * math.pi * y / params.leak_wavelength_m)
        rpm = math.sqrt(max(dp_pa, 0.0) * leak / params.fan_k_pa_per_rpm2)
        if rpm > params.fan_max_rpm:
            raise ValueError(f"dp {dp_pa} Pa needs {rpm:.0f} rpm, above fan_max_rpm "
                             f"{params.fan_max_rpm}")
        return cls(params, x, y, psi, dp=dp_pa, fan_rpm=rpm)

    def step(self, omega_cmd1: float, omega_cmd2: float, fan_cmd_rpm: float,
             n_steps: int = 1) -> None:
        """Advance n_steps plant steps of 1/plant_rate_hz with the commands held."""
        _kernel(self.state, self._aux, self._out, self._pv, self._xt, self._seal,
                float(omega_cmd1), float(omega_cmd2), float(fan_cmd_rpm), int(n_steps),
                self.dt_s)

    def evaluate(self) -> None:
        """Recompute the outputs at the current state without advancing time."""
        _kernel(self.state, self._aux, self._out, self._pv, self._xt, self._seal,
                0.0, 0.0, 0.0, 1, 0.0)

    @property
    def t_s(self) -> float:
        return float(self._aux[A_CNT]) * self.dt_s

    @property
    def events(self) -> dict[str, float]:
        """{name: sim time it first happened} for the events that have happened."""
        return {n: float(self._aux[i]) for n, i in zip(EVENT_NAMES, _EVENT_IDX)
                if self._aux[i] >= 0.0}

    @property
    def out(self) -> np.ndarray:
        """The raw output vector (O_* indices), a view: cheap per-step access."""
        return self._out

    def truth(self) -> PlantTruth:
        s, o = self.state.tolist(), self._out.tolist()
        return PlantTruth(
            self.t_s, s[IX], s[IY], s[IPSI], s[IVX], s[IVY], s[IWZ], s[IOM1], s[IOM2],
            s[IFAN], s[IDP], o[O_FN1], o[O_FN2], o[O_FNQ], o[O_F1], o[O_F2], o[O_R1],
            o[O_R2], o[O_AXSF], o[O_AYSF], -self.params.g * math.sin(self.params.gamma),
            o[O_SAT1], o[O_SAT2], o[O_FY1], o[O_FY2], o[O_MZL1], o[O_MZL2], o[O_SFX],
            o[O_SFY], o[O_SMZ], o[O_WZD])
