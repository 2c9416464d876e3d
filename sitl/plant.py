"""Software-in-the-loop plant: the robot's true 3-DOF dynamics on the wall.

This is the "world" the controllers drive; it is deliberately richer than the
controller's reduced model (companion/model.py): the track-wall friction is
integrated element by element along each track with Wong's shear law made 2-D,
the seal ring drags with regularised Coulomb friction, the load moves between
tracks and along them with gravity and inertia at the centre-of-mass height,
and the actuators (sprocket speed loops, fan, chamber) have their own dynamics.
Conventions are those of docs/model.md section 1: wall frame X right, Y up;
body x forward, y left; psi from X to x counter-clockwise; track 1 left
(y = +B/2), track 2 right (y = -B/2); gamma from the vertical.

Why numba: each plant step evaluates ~64 contact elements (2 x contact_points = 40
track elements + N_SEAL = 24 seal elements), each with an exp, a 2x2 force Jacobian and
its 3x3 projection, then a 3x3 linear solve. A numpy-vectorised version of the force
evaluation alone measures ~50 us per step (dozens of small-array operations at ~1 us
each, bench/bench_plant.py), i.e. ~500 us per 10-step call against a budget of ~30 us
for 100x real time with 100 Hz control; Python loops over the elements would be slower
still. The jitted kernel (sitl/plant_kernel.py, its contact forces in sitl/plant_contact.py,
the layout of its vectors in sitl/plant_layout.py) measures ~9 us per 10-step call (0.9 us
per step, call overhead ~0.75 us) on the development machine. Its helpers are inlined into
one compiled loop: a single compile (~2 s), cached on disk with cache=True (~0.3 s to load).

Time integration: the regularised friction is extremely stiff (at zero slip the
velocity slope is ~1e5 N s/m against m = 2.73 kg, i.e. a time constant of ~30 us),
so explicit Euler at 1 ms is violently unstable. The velocities use a linearly-implicit
Euler step: the friction forces F(v) and their Jacobian J = dF/d(vx, vy, wz) (each
element's 2x2 derivative of force w.r.t. slip, mapped through its lever arm) are
computed at the start of the step, then (M - dt J) dv = dt F is solved (3x3, Cramer).
The Jacobian is the secant one (see JAC_TANGENT in sitl/plant_contact.py for why not the
exact tangent). Positions then use the new velocities (semi-implicit Euler) at the
mid-step heading. Actuator and chamber lags use exact exponential discretisation. The
outputs of a call (forces, loads, accelerations, see PlantTruth) are those evaluated at the
start of its last substep, i.e. one plant step (1 ms) older than the state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.messages import TrueState
from companion.params import Params
# the kernel's constants and the layout of its vectors, re-exported: sitl.plant is the API
from sitl.plant_contact import JAC_TANGENT, PITCH_TIP_MARGIN, SAT_LEVEL  # noqa: F401
from sitl.plant_kernel import (DETACH_LOAD_FRAC, SLIDE_DISTANCE_M, SLIP_SPEED_MPS,  # noqa: F401
                               SLIP_TIME_S, _kernel)
from sitl.plant_layout import (A_AXP, A_AYP, A_CNT, A_EV_DET, A_EV_SLID, A_EV_TIP, A_EV_TSLIP,  # noqa: F401
                               ENDING_EVENTS,
                               A_SLIDT, EVENT_NAMES, IDP, IFAN, IOM1, IOM2, IPSI, IVX, IVY, IWZ,
                               IX, IY, NAUX, NOUT, NP, NX, O_AXK, O_AXSF, O_AYK, O_AYSF, O_F1,
                               O_F2, O_FN1, O_FN2, O_FNQ, O_FT, O_FY1, O_FY2, O_MZL1, O_MZL2,
                               O_N1RAW, O_N2RAW, O_R1, O_R2, O_SAT1, O_SAT2, O_SFX, O_SFY,
                               O_SMZ, O_VERR, O_WZD, P_ALMAX, P_AP, P_B, P_CHTAU, P_EPS, P_FANK,
                               P_FANMAX, P_FANTAU, P_G, P_GC, P_GS, P_H, P_IZ, P_K, P_KLAT, P_KS,
                               P_L, P_LEAKA, P_LEAKWL, P_M, P_MOTTAU, P_MU, P_MUD, P_MUDT, P_MUF,
                               P_MUT, P_OMMAX, P_R, _EVENT_IDX, pack_params)

assert _EVENT_IDX == tuple(range(A_EV_TIP, A_EV_TSLIP + 1)), "Plant.events reads the slots as one slice"

N_SEAL = 24  # elements around the seal ring; 24 puts the ring's yaw moment within ~0.5 %
# of the continuous integral at negligible cost (~8 exps more than 16).


def track_points(p: Params) -> np.ndarray:
    """x of the track contact elements: centres of contact_points equal cells on [-l/2, l/2]."""
    n = int(p.contact_points)
    return (np.arange(n) + 0.5) * (p.l / n) - p.l / 2


def seal_points(p: Params, n: int = N_SEAL) -> np.ndarray:
    """(n, 2) body-frame positions of the seal elements, equally spaced in arc length on the
    centre line of the sealing edge: the rectangle (l1 + d) x (l2 + d), l1 along x. The edge
    lies outside the chamber (docs/model.md section 2 integrates it outward)."""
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


@dataclass(slots=True)
class PlantTruth(TrueState):
    """The plant's true state and contact quantities (forces on the body, body frame).

    f1_n, f2_n: net longitudinal friction of the track elements (rolling resistance not
    included); r1_n, r2_n: rolling resistance, signed with the belt speed, so the track's
    net push on the body is f_k - r_k. ax/ay/az: specific force at the centre in body axes
    (what an accelerometer reads, gravity included). sat1/sat2: fraction of a track's
    elements whose shear law is saturated (1 - exp(-j/K) > SAT_LEVEL).
    """
    omega1_rps: float
    omega2_rps: float
    fan_rpm: float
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
        """{name: sim time it first happened} for the events that have happened (what each
        means: sitl/plant_kernel.py's _events)."""
        times = self._aux[A_EV_TIP:A_EV_TSLIP + 1].tolist()  # the event slots, in order
        if max(times) < 0.0:  # nothing happened: the common case, asked every control period
            return {}
        return {n: t for n, t in zip(EVENT_NAMES, times) if t >= 0.0}

    @property
    def out(self) -> np.ndarray:
        """The raw output vector (O_* indices), a view: cheap per-step access."""
        return self._out

    def truth(self) -> PlantTruth:
        s, o = self.state.tolist(), self._out.tolist()
        return PlantTruth(
            self.t_s, s[IX], s[IY], s[IPSI], s[IVX], s[IVY], s[IWZ], s[IDP], s[IOM1], s[IOM2],
            s[IFAN], o[O_FN1], o[O_FN2], o[O_FNQ], o[O_F1], o[O_F2], o[O_R1],
            o[O_R2], o[O_AXSF], o[O_AYSF], -self.params.g * math.sin(self.params.gamma),
            o[O_SAT1], o[O_SAT2], o[O_FY1], o[O_FY2], o[O_MZL1], o[O_MZL2], o[O_SFX],
            o[O_SFY], o[O_SMZ], o[O_WZD])
