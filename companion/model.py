"""The robot model the companion computes with (docs/model.md sections 2-5).

Adsorption and seal forces, track normal loads, Wong's track force law and its
inverse, lateral and turning resistance, the reduced dynamics used by the
computed-torque controller, and the minimum safe pressure dp_min(psi, gamma).

Everything here runs in the control tick, so it is scalar ``math`` code: numpy's
per-call overhead (about 1 us per small-array operation) exceeds the arithmetic.
Signs follow docs/model.md section 1: body x forward, y left; track 1 left
(y = +B/2), track 2 right; psi from the wall's X axis, psi = 90 deg heads up.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.optimize import brentq

from companion import skid
from companion.safe_pressure import dp_min_conditions
from companion.wong import TRACTION_USE_MAX, slip_for_force, track_force
from companion.params import Params

# 16-point Gauss-Legendre nodes and weights on [-1, 1] (crab_angle's integral along a track)
_GL_Z, _GL_W = (tuple(float(v) for v in a) for a in np.polynomial.legendre.leggauss(16))

# --- the model ------------------------------------------------------------------------------
class ReducedDynamics(NamedTuple):
    """M_bar v_dot + C_bar v + F1_bar + F2_bar + G_bar + S_bar = B_bar tau (2x2 and 2-vectors,
    as nested tuples). S_bar is the seal drag the paper leaves out. A NamedTuple: built every
    control period, and a frozen dataclass costs 0.8 us more to build (1.16 against 0.38 us)."""
    M: tuple[tuple[float, float], tuple[float, float]]
    C: tuple[tuple[float, float], tuple[float, float]]
    F1: tuple[float, float]
    F2: tuple[float, float]
    G: tuple[float, float]
    S: tuple[float, float]
    B: tuple[tuple[float, float], tuple[float, float]]


class RobotModel:
    """The paper's model of the robot on its wall, for one parameter set."""

    def __init__(self, p: Params) -> None:
        self.p = p
        self._turn_floor: float | None = None  # turn_floor_pa, computed on first use
        self._dp_min_last: tuple[float, float] = (math.nan, math.nan)  # (psi, dp_min(psi))
        self.m, self.Iz, self.l, self.B, self.H = p.m, p.Iz, p.l, p.B, p.H
        self.r, self.K = p.r, p.K_shear
        self.mu, self.mu_f, self.mu_t = p.mu, p.mu_f, p.mu_t
        self.mu_delta, self.mu_delta_t = p.mu_delta, p.mu_delta_t
        self.G, self.Ap, self.k_s = p.G, p.Ap, p.k_s
        self.gamma = p.gamma
        self.cos_g, self.sin_g = math.cos(self.gamma), math.sin(self.gamma)
        self.s0_reg = p.s0_reg_rps
        # Mean distance of the seal's centre line (a rectangle (l1 + d) x (l2 + d)) from the
        # centre: the lever arm of the seal's friction when the robot turns in place.
        self.seal_radius = _rect_mean_radius(p.l1 + p.d, p.l2 + p.d)
        skid.warm()  # the compiled skid turn loaded now, not inside the first turning tick

    # --- adsorption (section 2) ------------------------------------------------------------
    def chamber_force(self, dp: float) -> float:
        """Fp = dp Ap (N)."""
        return dp * self.Ap

    def seal_force(self, dp: float) -> float:
        """F_delta = Fp / k_s, the seal edge's share, carried by the seal (F_Nq) (N)."""
        return dp * self.Ap / self.k_s

    def adsorption(self, dp: float) -> float:
        """Total adsorption P = Fp + F_delta (N)."""
        return self.chamber_force(dp) + self.seal_force(dp)

    def normal_loads(self, dp: float, psi: float, gamma: float | None = None) -> tuple[float, float]:
        """(F_N1, F_N2): wall reaction on the left and right track (N). Negative: lifts off.
        The in-plane gravity at height H tips the robot about its lower track."""
        cg, sg = (self.cos_g, self.sin_g) if gamma is None else (math.cos(gamma), math.sin(gamma))
        half = 0.5 * (dp * self.Ap - self.G * sg)
        tip = self.G * self.H * cg * math.cos(psi) / self.B
        return half - tip, half + tip

    # --- track-wall interaction (section 3) -------------------------------------------------
    def track_force(self, i: float, fn: float) -> float:
        return track_force(i, fn, self.mu, self.l, self.K)

    def slip_for_force(self, force: float, fn: float) -> tuple[float, bool]:
        return slip_for_force(force, fn, self.mu, self.l, self.K)

    def rolling_resistance(self, fn: float) -> float:
        """R_k = mu_f F_Nk (N), against the motion."""
        return self.mu_f * max(fn, 0.0)

    def lateral_resistance(self, s0: float, psi_dot: float, fn_sum: float) -> float:
        """F_y = -2 sign(psi_dot) mu_t s0 (F_N1 + F_N2) / l (N), lateral force of the tracks
        with the centre of rotation shifted to x = -s0."""
        return -2.0 * _sign(psi_dot) * self.mu_t * s0 * fn_sum / self.l

    def turning_resistance(self, s0: float, psi_dot: float, fn_sum: float) -> float:
        """M_r = sign(psi_dot) mu_t (F_N1 + F_N2)(l^2/4 - s0^2) / l (N m)."""
        return _sign(psi_dot) * self.mu_t * fn_sum * (0.25 * self.l ** 2 - s0 * s0) / self.l

    def s0_balance(self, psi: float, v: float, psi_dot: float, fn_sum: float) -> float:
        """Shift s0 (m) at which the tracks' lateral friction balances the in-plane gravity's
        lateral part and the centripetal force: F_y = G cos(gamma) cos(psi) + m v psi_dot.
        Regularised: sign(psi_dot) -> tanh(psi_dot / s0_reg), so s0 -> 0 when not turning
        (static friction then holds the robot sideways) and s0_dot stays bounded."""
        if fn_sum <= 0.0:
            return 0.0
        f_need = self.G * self.cos_g * math.cos(psi) + self.m * v * psi_dot
        s0 = -f_need * self.l * math.tanh(psi_dot / self.s0_reg) / (2.0 * self.mu_t * fn_sum)
        lim = 0.5 * self.l
        return lim if s0 > lim else -lim if s0 < -lim else s0

    def skid_turn(self, psi: float, v: float, w: float, dp: float, f1: float, f2: float,
                  s0: float | None = None, a1: float = 0.0, a2: float = 0.0,
                  iters: int = 2, newton: int = 4) -> tuple[float, float, float, float, float]:
        """(s0, a1, a2, F_y, M_z) of a steady skid turn at yaw rate w with the tracks
        delivering f1, f2 (companion/skid.py): the slip lengths a_k that give those forces
        and the centre-of-rotation shift s0 at which the tracks' lateral friction F_y holds
        the in-plane gravity, the centripetal force and the seal's lateral drag. M_z is the
        tracks' lateral friction moment about the centre (the turning resistance is -M_z).
        Warm starts (s0, a1, a2: last tick's) keep it to a few Newton steps."""
        fn1, fn2 = self.normal_loads(dp, psi)
        fn1, fn2 = max(fn1, 0.0), max(fn2, 0.0)
        if w == 0.0 or fn1 + fn2 <= 0.0:
            return 0.0, 0.0, 0.0, 0.0, 0.0
        if s0 is None:
            s0 = self.s0_balance(psi, v, w, fn1 + fn2)
        # A uniform load shifted by a common centroid left s0 off by up to 1 cm where a track
        # brakes hard in a turn: each track's own linear load (load_gradients) does not.
        c1, c2 = self.load_gradients(psi, fn1, fn2)
        f_base = self.G * self.cos_g * math.cos(psi) + self.m * v * w
        # all floats: one compiled form of the kernel (an int would compile another mid-flight)
        return skid.turn_balance(float(f1), float(f2), float(s0), float(a1), float(a2), float(fn1), float(fn2),
                                 float(c1), float(c2), float(w), float(self.mu), float(self.mu_t), float(self.l),
                                 TRACTION_USE_MAX, float(f_base), float(v), float(self.seal_force(dp)),
                                 float(self.mu_delta_t), float(self.seal_radius * w), int(iters), int(newton))

    def load_gradients(self, psi: float, fn1: float, fn2: float) -> tuple[float, float]:
        """(c1, c2) in 1/m: each track's load along it is F_Nk (1 + c_k x) / l. The in-plane
        gravity along the track at height H loads the lower end; each track carries half the
        pitch moment, so its load centre sits at e_k = M / F_Nk (heading up, behind the
        centre; the lighter track's further out): the plant's trapezoid, c_k = 12 e_k / l^2,
        valid to |e_k| = l/6 (clipped there)."""
        m_pitch = -0.5 * self.H * self.G * self.cos_g * math.sin(psi)
        lim, k12 = self.l / 6.0, 12.0 / (self.l * self.l)
        return tuple(k12 * max(min(m_pitch / fn, lim), -lim) if fn > 0.0 else 0.0 for fn in (fn1, fn2))

    def steady_track_forces(self, psi: float, v: float, psi_dot: float, dp: float,
                            s0: float, fy: float | None = None, mz: float | None = None) -> tuple[float, float]:
        """Tractive forces (F1, F2) that hold a constant twist (v, psi_dot) at heading psi:
        the reduced dynamics with v_dot = 0 solved for tau."""
        d = self.reduced_dynamics(psi, v, psi_dot, s0, 0.0, dp, fy, mz)
        rhs0 = d.C[0][1] * psi_dot + d.F1[0] + d.F2[0] + d.G[0] + d.S[0]
        rhs1 = d.C[1][0] * v + d.F1[1] + d.F2[1] + d.G[1] + d.S[1]
        hb = 0.5 * self.B
        return 0.5 * (rhs0 - rhs1 / hb), 0.5 * (rhs0 + rhs1 / hb)

    def sideslip(self, psi: float, v: float, psi_dot: float, dp: float) -> float:
        """Sideslip angle beta (rad) of the centre in a steady turn: the kinematics of eq. 11
        give a lateral velocity vy = s0 psi_dot, so the centre moves at beta = atan2(s0 psi_dot,
        v) to the heading. s0 comes from the skid-turn balance (skid_turn) with the forces
        the tracks need for that steady turn; beta reaches about 13 deg on the paper's
        circle heading sideways.
        """
        if v <= 0.0:
            return 0.0
        s0, a1, a2 = None, 0.0, 0.0
        f1 = f2 = 0.0
        for _ in range(3):
            s0, a1, a2, fy, mz = self.skid_turn(psi, v, psi_dot, dp, f1, f2, s0, a1, a2, 2, 8)
            f1, f2 = self.steady_track_forces(psi, v, psi_dot, dp, s0, fy, mz)
        return math.atan2(s0 * psi_dot, v)

    def crab_angle(self, psi: float, v: float, dp: float) -> float:
        """Sideslip angle beta (rad) of a robot driving straight at heading psi, speed v (m/s):
        the tracks hold the in-plane weight sideways only by creeping (Wong's shear law across
        the track, K_shear_lat: an element carries mu_t n (1 - exp(-j/K)) once its shear
        displacement j = slip x time in contact has built up), so a robot crossing a wall
        sideways crabs down at a small angle (0.5 deg heading sideways on the paper's wall);
        the FLCT, with no integral on ey, held a 1.2 mm offset for it. The same 2-D law as the
        plant, integrated along each track (Gauss-Legendre, trapezoid load), with each
        track's lengthwise slip set by its straight-line traction (steady_track_forces; the
        small yaw moment of the creep forces is left out, 0.003 deg) and the seal's lateral
        drag; beta = atan2(vy, v), vy < 0 when creeping to the right. 0 where no crab up to
        45 deg holds (grip too low to drive straight). dp: the chamber pressure (Pa, >= 0)."""
        if v <= 0.0:
            return 0.0
        p = self.p
        fn = [max(f, 0.0) for f in self.normal_loads(dp, psi)]
        f_lat = self.G * self.cos_g * math.cos(psi)  # the tracks and seal must push sideways (+ left)
        if abs(f_lat) < 1e-9 or sum(fn) <= 0.0:
            return 0.0
        f_trac = self.steady_track_forces(psi, v, 0.0, dp, 0.0)
        grads = self.load_gradients(psi, *fn)
        x_nodes = [0.5 * self.l * z for z in _GL_Z]
        w_nodes = [0.5 * self.l * w for w in _GL_W]
        kx, ky = self.K, p.K_shear_lat

        def track(sx: float, vy: float, n: float, c: float) -> tuple[float, float]:
            fx = fy = 0.0
            sig = math.hypot(sx, vy) + 1e-15
            q = math.hypot(sx / kx, vy / ky)
            for x, w in zip(x_nodes, w_nodes):
                d = 0.5 * self.l - x  # distance since the belt entered contact (driving forward)
                g = n * (1.0 + c * x) / self.l * w * (1.0 - math.exp(-d * q / v)) / sig
                fx -= g * self.mu * sx
                fy -= g * self.mu_t * vy
            return fx, fy

        def lateral(vy: float) -> float:
            total = 0.0
            for n, f, c in zip(fn, f_trac, grads):
                if n <= 0.0:
                    continue
                g_lo, g_hi = track(-v, vy, n, c)[0] - f, track(v, vy, n, c)[0] - f
                if g_lo * g_hi > 0.0:  # sliding this much sideways it cannot give that traction:
                    sx = -v if abs(g_lo) < abs(g_hi) else v  # it gives what it can
                else:
                    sx = brentq(lambda sx: track(sx, vy, n, c)[0] - f, -v, v, xtol=1e-12)
                total += track(sx, vy, n, c)[1]
            seal_y = self.seal_drag(dp, v, 0.0, vy)[1]  # against the creep
            return total - seal_y - f_lat

        for frac in (0.1, 0.3, 1.0):  # the root is near 0.01 v at the defaults
            lim = frac * v
            if lateral(-lim) * lateral(lim) <= 0.0:
                return math.atan2(brentq(lateral, -lim, lim, xtol=1e-12), v)
        # No crab up to 45 deg holds the weight: the robot cannot drive straight here (the plant
        # slides); the reference is left as the path's.
        return 0.0

    @property
    def turn_floor_pa(self) -> float:
        """The suction set-point's floor while turning (parameter turn_pressure_floor): Ks times
        the mean of dp_min over all headings (Pa), or 0 with 'off'."""
        if self._turn_floor is None:
            if self.p.turn_pressure_floor == "off":
                self._turn_floor = 0.0
            else:
                n = 360
                self._turn_floor = self.p.Ks * sum(self.dp_min(2.0 * math.pi * k / n) for k in range(n)) / n
        return self._turn_floor

    def turning_setpoint(self, psi: float) -> float:
        """The chamber pressure a turning robot holds at heading psi (Pa): the paper's Ks dp_min
        with the turning floor, which is what companion/suction.py holds with
        pressure_setpoint='paper'. With 'traction' the set-point also follows the forces
        asked (not known ahead), and the drivable reference keeps this approximation."""
        return max(self.p.Ks * self.dp_min(psi), self.turn_floor_pa)

    def heading_for_course(self, course: float, v: float, psi_dot: float, dp: float | None = None) -> float:
        """The heading psi at which the robot's centre moves along ``course`` (rad) at speed v
        and yaw rate psi_dot: psi = course - beta(psi), solved by fixed point. dp defaults to
        the set-point a turning robot holds at that heading (turning_setpoint)."""
        psi = course
        if psi_dot == 0.0 or v <= 0.0:
            return psi
        for _ in range(3):
            p_dp = self.turning_setpoint(psi) if dp is None else dp
            psi = course - self.sideslip(psi, v, psi_dot, p_dp)
        return psi

    def seal_drag(self, dp: float, v: float, psi_dot: float, vy: float = 0.0) -> tuple[float, float, float]:
        """(D_x, D_y, M_seal): the seal's longitudinal and lateral drag (N) and its yaw moment
        (N m), all against the motion. The seal slides in translation (v, vy) and rotation at
        once, so its Coulomb friction is shared between them by the ring's slip direction (a
        smooth friction ellipse with the ring's mean radius; the plant integrates the ring
        exactly)."""
        fnq = self.seal_force(dp)
        w = self.seal_radius * psi_dot
        norm = math.sqrt(v * v + vy * vy + w * w + 1e-6)  # 1 mm/s regularisation
        k = fnq / norm
        return (self.mu_delta * k * v, self.mu_delta_t * k * vy,
                self.mu_delta_t * k * self.seal_radius * w)

    def reduced_dynamics(self, psi: float, v: float, psi_dot: float, s0: float, s0_dot: float,
                         dp: float, fy: float | None = None, mz: float | None = None) -> ReducedDynamics:
        """The reduced model of eq. 18-23 with q_dot = J(q) [v, psi_dot]. The tracks' lateral
        force fy and lateral-friction moment mz default to the paper's a = 0 forms (F_y and
        -M_r, regularised in psi_dot); skid_turn() gives them with the tracks' own slip."""
        m = self.m
        fn1, fn2 = self.normal_loads(dp, psi)
        fn_sum = max(fn1, 0.0) + max(fn2, 0.0)
        reg = math.tanh(psi_dot / self.s0_reg)
        if fy is None:
            fy = -2.0 * reg * self.mu_t * s0 * fn_sum / self.l
        if mz is None:
            mr = reg * self.mu_t * fn_sum * (0.25 * self.l ** 2 - s0 * s0) / self.l
        else:
            mr = -mz * abs(reg)
        hb = 0.5 * self.B
        # Each track's rolling resistance opposes that track's own speed (smoothly, 1 mm/s).
        r1 = self.rolling_resistance(fn1) * math.tanh((v - hb * psi_dot) / 1e-3)
        r2 = self.rolling_resistance(fn2) * math.tanh((v + hb * psi_dot) / 1e-3)
        # The centre slides sideways at vy = s0 psi_dot (the constraint of J(q)).
        dx, dy, mseal = self.seal_drag(dp, v, psi_dot, s0 * psi_dot)
        gc = self.G * self.cos_g
        return ReducedDynamics(
            M=((m, 0.0), (0.0, m * s0 * s0 + self.Iz)),
            C=((0.0, -m * s0 * psi_dot), (m * s0 * psi_dot, m * s0 * s0_dot)),
            F1=(0.0, mr - s0 * fy),
            F2=(r1 + r2, (r2 - r1) * hb),
            G=(gc * math.sin(psi), s0 * gc * math.cos(psi)),
            S=(dx, s0 * dy + mseal),
            B=((1.0, 1.0), (-hb, hb)),
        )

    # --- minimum safe pressure (section 5, eq. 35) ------------------------------------------
    def dp_min_conditions(self, psi: float, gamma: float | None = None, a: float | None = None,
                          form: str | None = None) -> dict[str, float]:
        """Each condition of eq. 35 (Pa): companion/safe_pressure.py."""
        return dp_min_conditions(self, psi, gamma, a, form)

    def dp_min(self, psi: float, gamma: float | None = None, a: float | None = None,
               form: str | None = None) -> float:
        """Minimum safe pressure difference dp_min(psi, gamma) of eq. 35 (Pa)."""
        if gamma is None and a is None and form is None:
            # One tick asks for the same heading's value 2-4 times (failsafe, suction, metrics):
            # keep the last one (it cost 9% of a truth-mode run, bench/bench_core_speed.py).
            if psi != self._dp_min_last[0]:
                self._dp_min_last = (psi, max(self.dp_min_conditions(psi).values()))
            return self._dp_min_last[1]
        return max(self.dp_min_conditions(psi, gamma, a, form).values())

    def dp_static(self, psi: float, gamma: float | None = None) -> float:
        """The conditions that hold whatever the tracks do: no slip, no tipping, steering (Pa)."""
        c = self.dp_min_conditions(psi, gamma, 0.0, "summed")
        return max(c["slip"], c["tipping"], c["steering"])

    def dp_for_track_forces(self, f1: float, f2: float, psi: float, reserve_n: float = 0.0,
                            dp_now: float = 0.0, v: float = 0.0) -> float:
        """Pressure (Pa) at which each track can deliver the force asked of it plus a reserve
        within mu F_Nk, with F_Nk of normal_loads().

        The forces were computed at dp_now and hold the seal's drag, which grows with the
        pressure itself (its share per track mu_delta dp Ap / (2 k_s), against the motion v):
        it is taken out and put back at the pressure solved for, as eq. 35 does with its
        (mu - mu_f - mu_delta / k_s) denominator. Without that a safety factor on the result
        would feed on its own seal drag."""
        tip = self.G * self.H * self.cos_g * math.cos(psi) / self.B
        c = self.mu_delta * self.Ap / (2.0 * self.k_s) * _sign(v)  # seal drag share per Pa
        need = 0.0
        for f, t in ((f1, tip), (f2, -tip)):
            f0 = f - c * dp_now  # the part that does not scale with the pressure
            # |f0 + c dp| + reserve <= mu ((dp Ap - G sin g) / 2 - t): seal drag adds to a
            # pulling track's load and relieves a braking one.
            s = 1.0 if f0 * c >= 0.0 else -1.0
            den = 0.5 * self.mu * self.Ap - s * abs(c)
            need = max(need, (abs(f0) + reserve_n + self.mu * (0.5 * self.G * self.sin_g + t)) / den)
        return need


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else -1.0 if x < 0.0 else 0.0


def _rect_mean_radius(a: float, b: float, n: int = 400) -> float:
    """Mean distance from the centre of the perimeter of an a x b rectangle (numerical)."""
    total = 0.0
    length = 0.0
    for side_len, half_other, along in ((a, b / 2, True), (b, a / 2, False)):
        for k in range(n):
            s = -side_len / 2 + (k + 0.5) * side_len / n
            total += 2.0 * math.hypot(s, half_other) * side_len / n
        length += 2.0 * side_len
    return total / length
