"""The reference the robot can drive: a path reference with its heading turned by the
sideslip a skid-steered robot has on the wall (DrivableReference). The trajectory
controllers (companion/trajectory.py) are asked to hold it.
"""

from __future__ import annotations

import math

from common.angles import wrap_pi
from common.messages import Reference, StateEstimate
from companion.model import RobotModel
from companion.sideslip_adapt import SideslipAdaptation
from companion.turn_table import turn_table

_TABLES: dict = {}  # (parameters, (v, w)) -> offset table, see DrivableReference._table


class DrivableReference:
    """Turns a path reference into the one the robot can drive: psi_r set to the heading at
    which the robot's centre moves along the path, and psi_dot_r to its rate.

    On a wall a turning skid-steered robot slides sideways at vy = s0 psi_dot (the paper's
    eq. 11, s0 from the lateral balance), so its heading differs from the path tangent by
    the sideslip angle beta, which changes with the heading itself (about +-13 deg on the
    paper's circle). psi_r = H(course) with H the fixed point of psi = course - beta(psi),
    and psi_dot_r = H'(course) * course_rate. On straight segments the reference is the
    path's own but for the crab angle: driving straight across the wall the tracks creep
    sideways under the in-plane weight (RobotModel.crab_angle, 0.5 deg heading sideways),
    so psi_r points that much uphill. H is tabulated once per (speed, turn rate) over the
    course angle: solving it costs ~40 ms, the lookup ~2 us; a crab angle ~4 ms, once per
    straight segment.
    """

    N_TABLE = 180  # 2 deg steps; the sideslip changes by < 1 deg per step
    SMOOTH_DEG = 12
    S0_GAIN = 0.1  # per call: a 0.1 s low-pass on the model's s0 error at 100 Hz

    def __init__(self, model: RobotModel, vy_is_measured: bool = False) -> None:
        """vy_is_measured: the estimate's vy is an independent measurement of the sideslip
        (the truth in SITL, or an estimator that observes it). With parameter
        sideslip_learning = 'auto' the model's s0 is corrected from vy only then: the EKF's
        vy is itself drawn from the sideslip model, and learning from it is circular (it
        took FLCT on the estimate from 6 mm to 37 mm lateral RMS on the paper's circle)."""
        self.model = model
        mode = model.p.sideslip_learning
        self.learn = mode == "on" or (mode == "auto" and vy_is_measured)
        # where no measured vy teaches s0, the lateral error scales the model's sideslip
        self.adapt = None if self.learn else SideslipAdaptation(model.p)
        # 'path': the paper's reference, the path's own tangent (no sideslip, no crab)
        self.path_heading = model.p.reference_heading == "path"
        self._tables: dict[tuple[float, float], list[float]] = {}
        self._last_vw, self._last_tab = (math.nan, math.nan), []
        self._crabs: dict[tuple[float, float], float] = {}
        self._last_crab: tuple[float, float] | None = None  # (course, offset) of the last straight
        self._params_key = tuple(model.p.as_dict().items())
        self._s0_bias = 0.0  # learnt error of the model's s0 (m), measured minus model
        self.pending = None  # a TableBuilder building the tables outside the tick (sideslip_tables.py)

    def learnt_from(self, old: DrivableReference) -> None:
        """Go on from what ``old`` learnt of the sideslip (a parameter change rebuilt the core)."""
        self._s0_bias = old._s0_bias
        if self.adapt is not None and old.adapt is not None:
            self.adapt.learnt_from(old.adapt)

    def _table(self, v: float, w: float) -> list[float]:
        if v == self._last_vw[0] and w == self._last_vw[1]:  # the same twist as last tick
            return self._last_tab
        tab = self._table_for(v, w)
        if getattr(tab, "not_ready", False):  # a stand-in (companion/sideslip_tables.py): ask again
            return tab
        self._last_vw, self._last_tab = (v, w), tab
        return tab

    def _table_for(self, v: float, w: float) -> list[float]:
        key = (round(v, 9), round(w, 9))
        tab = self._tables.get(key)
        if tab is None:
            # Shared by every DrivableReference of the same parameters (a campaign of runs
            # builds each table once): ~0.1 s per (speed, turn rate) pair.
            gkey = (self._params_key, key)
            tab = _TABLES.get(gkey)
            if tab is None:
                # While a TableBuilder (companion/sideslip_tables.py) builds them outside the
                # tick, take its table if done, else drive on its stand-in (not cached here).
                pending = self.pending
                tab = self._build(v, w) if pending is None else pending.take(key)
                if tab is None:
                    return pending.fallback(key, v, w)
                if len(_TABLES) > 256:
                    _TABLES.clear()
                _TABLES[gkey] = tab
            self._tables[key] = tab
        return tab

    def _build(self, v: float, w: float) -> list[float]:
        n = self.N_TABLE
        raw = [wrap_pi(self.model.heading_for_course(2.0 * math.pi * k / n, v, w) - 2.0 * math.pi * k / n)
               for k in range(n)]
        # dp_min switches between its conditions with kinks, and so does the sideslip at
        # the set-point pressure; the real pressure lags the set-point and rounds them. A
        # +-SMOOTH_DEG circular moving average keeps the heading reference's rate free of
        # steps (a 0.07 rad/s step at a kink set the robot oscillating). turn_table solves the
        # offsets again at the rate the heading reference turns, then smooths them
        # (companion/turn_table.py).
        return turn_table(raw, self.SMOOTH_DEG, v, w)

    def prepare(self, trajectory) -> None:
        """Build the sideslip tables of every turning segment of a ReferenceTrajectory, and the
        crab angle of every straight one, now (about 50 ms and 4 ms each), so the control loop
        never stalls on the first tick of a segment."""
        for piece in trajectory.pieces:
            seg = piece.seg
            if hasattr(seg, "radius_m"):
                self._table(seg.speed_mps, piece.turn * seg.speed_mps / seg.radius_m)
            elif hasattr(seg, "length_m"):
                self._crab(piece.heading, seg.speed_mps)

    def _crab(self, course: float, v: float) -> float:
        """Heading offset on a straight segment: minus the model's crab angle (the tracks
        creep sideways under the in-plane weight), at the paper's set-point pressure."""
        key = (round(course, 9), round(v, 9))
        off = self._crabs.get(key)
        if off is None:
            gkey = (self._params_key, "crab", key)  # shared across runs, as the tables
            off = _TABLES.get(gkey)
            if off is None:
                mdl = self.model  # at the paper's straight-line set-point (a fan makes no suction < 0)
                off = -mdl.crab_angle(course, v, max(mdl.p.Ks * mdl.dp_min(course), 0.0))
                if len(_TABLES) > 256:
                    _TABLES.clear()
                _TABLES[gkey] = off
            self._crabs[key] = off
        return off

    def __call__(self, ref: Reference, est: StateEstimate | None = None) -> Reference:
        if self.path_heading:
            return ref
        if ref.v_mps <= 0.0:
            last = self._last_crab
            if ref.psi_dot_rps == 0.0 and last is not None and ref.psi_rad == last[0]:
                # Stopped at the end of a straight (a hold, the trajectory's end): keep the
                # heading it crabbed at rather than ask for a half-degree pivot on the spot.
                return Reference(ref.t_s, ref.x_m, ref.y_m, ref.psi_rad + last[1], 0.0, 0.0,
                                 ref.a_mps2, ref.psi_ddot_rps2)
            return ref
        if ref.psi_dot_rps == 0.0:
            off = self._crab(ref.psi_rad, ref.v_mps)
            if self.adapt is not None:
                off = self.adapt.crab(ref, est, off)
            self._last_crab = (ref.psi_rad, off)
            return Reference(ref.t_s, ref.x_m, ref.y_m, ref.psi_rad + off,
                             ref.v_mps, 0.0, ref.a_mps2, ref.psi_ddot_rps2)
        self._last_crab = None
        tab = self._table(ref.v_mps, ref.psi_dot_rps)
        n = self.N_TABLE
        u = (ref.psi_rad % (2.0 * math.pi)) / (2.0 * math.pi) * n
        k = min(int(u), n - 1)
        a = u - k
        offset = tab[k] + a * (tab[k + 1] - tab[k])
        slope = (tab[k + 1] - tab[k]) * n / (2.0 * math.pi)  # d(offset)/d(course)
        if self.adapt is not None:
            scale = self.adapt.turn(ref, est, offset)
            offset, slope = scale * offset, scale * slope
        if (self.learn and est is not None and abs(est.psi_dot_rps) > 0.25 * abs(ref.psi_dot_rps)
                and math.isfinite(est.vy_mps)):  # an estimate that does not know vy teaches nothing
            # The model's sideslip misses the coupling of traction and lateral friction in a
            # skid turn (a few degrees where the tracks brake or pull hard). Measure the
            # centre-of-rotation shift s0 = vy / psi_dot and learn the model's error in it
            # (low-passed), then apply model + correction at the reference twist. Using the
            # measured sideslip itself would feed back the robot's own yaw rate (beta grows
            # with psi_dot) and oscillate where s0 < 0; low-passing s0 alone lags the fast
            # change of s0 with heading that the model does capture.
            # The robot's heading turns at the heading reference's rate, not the path's, and
            # its sideslip is s0 times that rate.
            to_s0 = ref.v_mps / (ref.psi_dot_rps * max(1.0 + slope, 0.2))
            s0_model = math.tan(-offset) * ref.v_mps / ref.psi_dot_rps
            s0 = est.vy_mps / est.psi_dot_rps
            lim = 0.5 * self.model.l
            s0 = lim if s0 > lim else -lim if s0 < -lim else s0
            self._s0_bias += self.S0_GAIN * (s0 - s0_model - self._s0_bias)
            s0_use = s0_model + self._s0_bias
            offset = -math.atan2(s0_use, to_s0)
        return Reference(ref.t_s, ref.x_m, ref.y_m, ref.psi_rad + offset, ref.v_mps,
                         ref.psi_dot_rps * (1.0 + slope), ref.a_mps2, ref.psi_ddot_rps2)
