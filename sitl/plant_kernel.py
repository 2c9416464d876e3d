"""The plant's step (jitted): sitl/plant.py's Plant advances its state with _kernel.

_kernel loops over the plant steps of a call; each concept of a step is a function:
normal loads, contact forces (sitl/plant_contact.py), the linearly implicit velocity
step, events, integration, motors, fan and chamber. The helpers are compiled with
inline='always': numba inlines them into _kernel, which compiles to one loop without calls.
They take and return scalars where they can: an array handed to an inlined helper costs a
reference count increment and decrement (atomic) per call.

numba's disk cache (cache=True) keys _kernel on this file alone: a change to the code it
inlines from sitl/plant_contact.py or to the constants of sitl/plant_layout.py does not
recompile it. tests/test_plant.py::test_cached_kernel_matches_its_source catches a stale
cache; delete sitl/__pycache__/plant_kernel.*.nb[ic] (or touch this file) after such a change.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from sitl.plant_contact import _seal_ring, _tracks
from sitl.plant_layout import (A_AXP, A_AYP, A_CNT, A_EV_DET, A_EV_SLID, A_EV_TIP, A_EV_TSLIP,
                               A_SLIDD, A_SLIDT, IDP,
                               IFAN, IOM1, IOM2, IPSI, IVX, IVY, IWZ, IX, IY, O_AXK, O_AXSF, O_AYK,
                               O_AYSF, O_FNQ, O_FT, O_N1RAW, O_N2RAW, O_SFX, O_SFY, O_SMZ, O_VERR,
                               O_WZD, P_ALMAX, P_AP, P_B, P_CHTAU, P_EPS, P_FANK, P_FANMAX,
                               P_FANTAU, P_GC, P_GS, P_H, P_IZ, P_K, P_KLAT, P_KS, P_L, P_LEAKA,
                               P_LEAKWL, P_M, P_MOTTAU, P_MU, P_MUD, P_MUDT, P_MUF, P_MUT, P_OMMAX,
                               P_G, P_R)

# The events (see _events). Declared thresholds: a slide is the body moving where its tracks
# do not take it; a slipping track is a belt moving against the wall beyond what a skid turn
# explains; detachment is the wall no longer carrying the robot.
SLIDE_DISTANCE_M = 0.05  # 'slid': one slide episode carried the body this far: five times the
#                          tracks' shear modulus K (Wong's law develops 63% of the grip over a
#                          shear of K = 1 cm, so a hard start creeps a few cm without sliding) ...
SLIDE_FLOOR_MPS = 0.01  # ... an episode ends when the slide speed falls below this
SLIP_SPEED_MPS = 0.05  # 'track_slip': a belt's speed against the wall above this ...
SLIP_TIME_S = 0.5  # ... continuously for this long
DETACH_LOAD_FRAC = 0.05  # 'detached': the tracks carry less than this share of the weight
#                          (1.3 N for the paper's robot: dp ~ 40 Pa on a vertical wall)

#: the scalar parameters of a step (half = l/2), read from pv once per call before the step
#: loop. pv might alias the arrays the loop writes, so a read of pv inside the loop is
#: repeated at every step, and fastmath then arranges the arithmetic around it differently
#: (other roundings in the last bits).
Consts = namedtuple("Consts", "m Iz l B H r Gc Gs mu mud muf mut mudt K Klat eps half G")

_INLINE = {"cache": True, "fastmath": True, "inline": "always"}


@njit(**_INLINE)
def _lag_factors(tau_mot, tau_fan, tau_ch, dt):
    """Exact first-order lag factors 1 - exp(-dt/tau) of the motors, the fan and the chamber."""
    if dt > 0.0:
        kmot = 1.0 - math.exp(-dt / tau_mot)
        kfan = 1.0 - math.exp(-dt / tau_fan)
        kch = 1.0 - math.exp(-dt / tau_ch)
    else:
        kmot = 0.0
        kfan = 0.0
        kch = 0.0
    return kmot, kfan, kch


@njit(**_INLINE)
def _loads(c, dp, psi, axp, ayp, Ap, ks):
    """Adsorption and normal loads at chamber pressure dp and heading psi, with the last
    step's body acceleration (axp, ayp) (which avoids an algebraic loop), chamber area Ap,
    seal ratio ks: (F_Nq, Ft, in-plane weight gx, gy in the body frame, raw track loads N1,
    N2, pitch moment Mk each track's load carries, tipped, detached)."""
    m = c.m
    B = c.B
    H = c.H
    Fp = dp * Ap
    Fq = max(Fp / ks, 0.0)  # seal edge load F_delta = Fp / k_s
    Ft = Fp - c.Gs  # the tracks together carry the chamber force minus the pull-off weight
    cps = math.cos(psi)
    sps = math.sin(psi)
    gx = -c.Gc * sps  # in-plane weight in the body frame
    gy = -c.Gc * cps
    # roll balance about the body x axis at the wall plane (weight and inertia act at
    # height H): (B/2)(N1 - N2) - H gy = -H m ay  =>  N1 - N2 = (2H/B)(gy - m ay)
    dN = (H / B) * (gy - m * ayp)
    N1raw = 0.5 * Ft + dN
    N2raw = 0.5 * Ft - dN
    # pitch balance about the body y axis, shared equally by the tracks (this is what
    # the paper's support-wheel tipping condition of eq. 35 assumes):
    # sum int x n dx = H (gx - m ax); heading up (gx < 0) the rear carries more.
    Mk = 0.5 * H * (gx - m * axp)
    detached = Ft <= DETACH_LOAD_FRAC * c.G
    # a track lifts off: the robot rolls about its lower track
    tipped = not detached and (N1raw < 0.0 or N2raw < 0.0)
    return Fq, Ft, gx, gy, N1raw, N2raw, Mk, tipped, detached


@njit(**_INLINE)
def _velocity_step(m, Iz, J, bx, by, bz, dt):
    """The linearly implicit Euler step (M - dt J) dv = dt b, by Cramer's rule: (dvx, dvy,
    dwz, and the accelerations dv/dt). dt = 0: dv = 0 and the explicit accelerations b / M."""
    J00, J01, J02, J10, J11, J12, J20, J21, J22 = J
    if dt > 0.0:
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
        return dvx, dvy, dwz, dvx / dt, dvy / dt, dwz / dt
    return 0.0, 0.0, 0.0, bx / m, by / m, bz / Iz


@njit(**_INLINE)
def _events(aux, c, om1, om2, vx, vy, wz, tipped, detached, t_now, dt):
    """Stamp the events in aux with the sim time t_now of the state where each was first
    seen; returns the speed of the body against its tracks' kinematics (an output).

    tipped     - the tracks still carry load but one of F_N1, F_N2 is negative (a track
                 lifts: roll about the lower track), or a track's load centre reaches its end
                 (pitch-over heading up or down: Fp < 2 H G cos(gamma) / l, inertia aside).
                 The plant then carries on with the loads clipped at 0; it does not simulate
                 the fall itself.
    detached   - Fp - G sin(gamma) <= DETACH_LOAD_FRAC G: the wall no longer carries the
                 robot (ceiling, or dp collapsed on any wall); from then on the plant moves
                 it as a free body under its in-plane weight (no contact forces).
    slid       - the body moved where its tracks do not take it: sideways beyond what a
                 skid turn explains ((l/2)|psi_dot|), or lengthwise faster than the tracks
                 carry it in its direction of motion (down the wall with the tracks stopped,
                 or against them); stamped when one such episode (speed above
                 SLIDE_FLOOR_MPS without a break) has covered SLIDE_DISTANCE_M.
    track_slip - a track moves against the wall (its belt speed r omega_k against its ground
                 speed, or sideways, beyond the (l/2)|psi_dot| of a skid turn) faster than
                 SLIP_SPEED_MPS for
                 SLIP_TIME_S without a break: a spinning or skidding track, whether or not
                 the body follows.
    """
    half = c.half
    vk = 0.5 * c.r * (om1 + om2)  # tracks' kinematic speed along the heading
    # A skid turn moves the centre sideways at vy = s0 wz with the rotation centre on the
    # tracks (|s0| <= l/2): that is steering, not sliding.
    turn = half * abs(wz)
    vy_excess = max(abs(vy) - turn, 0.0)
    verr = math.sqrt((vx - vk) ** 2 + vy_excess * vy_excess)
    sgn = 1.0 if vx >= 0.0 else -1.0
    lon = max(abs(vx) - max(vk * sgn, 0.0), 0.0)  # lengthwise motion the tracks do not make
    slide = math.sqrt(lon * lon + vy_excess * vy_excess)
    hb = 0.5 * c.B
    belt_lon = max(abs(c.r * om1 - (vx - hb * wz)), abs(c.r * om2 - (vx + hb * wz))) - turn
    belt = math.sqrt(max(belt_lon, 0.0) ** 2 + vy_excess * vy_excess)  # lengthwise or sideways
    if tipped and aux[A_EV_TIP] < 0.0:
        aux[A_EV_TIP] = t_now
    if detached and aux[A_EV_DET] < 0.0:
        aux[A_EV_DET] = t_now
    if slide > SLIDE_FLOOR_MPS:
        aux[A_SLIDD] += slide * dt
        if aux[A_SLIDD] >= SLIDE_DISTANCE_M and aux[A_EV_SLID] < 0.0:
            aux[A_EV_SLID] = t_now
    else:
        aux[A_SLIDD] = 0.0
    if belt > SLIP_SPEED_MPS:
        aux[A_SLIDT] += dt
        if aux[A_SLIDT] >= SLIP_TIME_S - 1e-9 and aux[A_EV_TSLIP] < 0.0:
            aux[A_EV_TSLIP] = t_now
    else:
        aux[A_SLIDT] = 0.0
    return verr


@njit(**_INLINE)
def _integrate(X, Y, psi, vx, vy, wz, dvx, dvy, dwz, dt):
    """New velocities, then positions with them (semi-implicit Euler) at the mid-step
    heading, from the step's start (X, Y, psi, vx, vy, wz): the new (X, Y, psi, vx, vy, wz)."""
    vxn = vx + dvx
    vyn = vy + dvy
    wzn = wz + dwz
    pm = psi + 0.5 * dt * wzn
    cm = math.cos(pm)
    sm = math.sin(pm)
    Xn = X + dt * (vxn * cm - vyn * sm)
    Yn = Y + dt * (vxn * sm + vyn * cm)
    return Xn, Yn, psi + dt * wzn, vxn, vyn, wzn


@njit(**_INLINE)
def _motor(om, wc, kmot, dommax):
    """A sprocket speed loop: first-order lag from om towards the command wc, acceleration
    limited; the new speed."""
    dw = (wc - om) * kmot
    return om + min(max(dw, -dommax), dommax)


@njit(**_INLINE)
def _fan_chamber(fan, dp, fanc, kfan, kch, kw, X, Y, leak_amp, fan_k):
    """Fan speed lag towards fanc, then the chamber pressure's lag towards the fan's static
    pressure fan_k fan^2 / leak, the leak (wavenumber kw) at the position (X, Y) where the
    step started: the new (fan, dp)."""
    fan = fan + (fanc - fan) * kfan
    leak = 1.0 + leak_amp * math.sin(kw * X) * math.sin(kw * Y)
    dps = fan_k * fan * fan / leak
    return fan, dp + (dps - dp) * kch


@njit(cache=True, fastmath=True)
def _kernel(s, aux, out, pv, xt, seal, cmd1, cmd2, fan_cmd, n_steps, dt):
    """Advance the state s by n_steps of dt (dt = 0: evaluate the outputs only).

    s: state [X, Y, psi, vx, vy, wz, omega1, omega2, fan_rpm, dp]; aux, out: see the
    index constants of sitl/plant_layout.py; pv: packed parameters; xt: track element x;
    seal: (N, 2) seal element positions. Commands are held over the call.
    """
    c = Consts(pv[P_M], pv[P_IZ], pv[P_L], pv[P_B], pv[P_H], pv[P_R], pv[P_GC], pv[P_GS],
               pv[P_MU], pv[P_MUD], pv[P_MUF], pv[P_MUT], pv[P_MUDT], pv[P_K], pv[P_KLAT],
               pv[P_EPS], 0.5 * pv[P_L], pv[P_G])
    m = c.m
    kmot, kfan, kch = _lag_factors(pv[P_MOTTAU], pv[P_FANTAU], pv[P_CHTAU], dt)
    ommax = pv[P_OMMAX]
    dommax = pv[P_ALMAX] * dt
    wc1 = min(max(cmd1, -ommax), ommax)
    wc2 = min(max(cmd2, -ommax), ommax)
    fanc = min(max(fan_cmd, 0.0), pv[P_FANMAX])
    kw = 2.0 * math.pi / pv[P_LEAKWL]
    wbuf = np.empty(xt.shape[0])

    for _step in range(n_steps):
        X = s[IX]
        Y = s[IY]
        psi = s[IPSI]
        vx = s[IVX]
        vy = s[IVY]
        wz = s[IWZ]
        t_now = aux[A_CNT] * dt
        Fq, Ft, gx, gy, N1raw, N2raw, Mk, tipped, detached = _loads(
            c, s[IDP], psi, aux[A_AXP], aux[A_AYP], pv[P_AP], pv[P_KS])
        Fx, Fy, Mz, J, over = _tracks(out, c, xt, wbuf, s[IOM1], s[IOM2], N1raw, N2raw, Mk,
                                      vx, vy, wz)
        if over and not detached:
            tipped = True  # pitch-over about a track end
        sfx, sfy, smz, J = _seal_ring(seal, Fq, c, vx, vy, wz, J)
        Fx += sfx + gx
        Fy += sfy + gy
        Mz += smz
        if detached:  # off the wall: no contact carries it, it falls under its in-plane weight
            Fx, Fy, Mz = gx, gy, 0.0
            J = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        # body-frame equations: m (vx' - vy wz) = Fx, m (vy' + vx wz) = Fy, Iz wz' = Mz;
        # the Coriolis terms are not stiff and stay explicit
        bx = Fx + m * vy * wz
        by = Fy - m * vx * wz
        dvx, dvy, dwz, vdx, vdy, wzd = _velocity_step(m, c.Iz, J, bx, by, Mz, dt)
        axk = vdx - vy * wz  # acceleration of the centre in body axes
        ayk = vdy + vx * wz
        verr = _events(aux, c, s[IOM1], s[IOM2], vx, vy, wz, tipped, detached, t_now, dt)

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
        s[IX], s[IY], s[IPSI], s[IVX], s[IVY], s[IWZ] = _integrate(X, Y, psi, vx, vy, wz,
                                                                   dvx, dvy, dwz, dt)
        aux[A_AXP] = axk
        aux[A_AYP] = ayk
        s[IOM1] = _motor(s[IOM1], wc1, kmot, dommax)
        s[IOM2] = _motor(s[IOM2], wc2, kmot, dommax)
        s[IFAN], s[IDP] = _fan_chamber(s[IFAN], s[IDP], fanc, kfan, kch, kw, X, Y,
                                       pv[P_LEAKA], pv[P_FANK])
        aux[A_CNT] += 1.0
