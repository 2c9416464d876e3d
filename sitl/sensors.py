"""Sensor models driven by the plant's true state: UWB tag, IMU, sprocket encoders, gauge.

Each sensor samples at its own rate, adds noise, bias, quantisation, dropouts and
outliers, and delivers its record (common.messages) after a latency: ``poll(truth)``
returns what has ARRIVED by ``truth.t_s``, each record stamped with the time it was
sampled at. Every parameter is declared in estimator/params.py (uwb_*, imu_*, enc_*,
baro_*); faults are parameters too (scheduled times) or ``Fault`` records.

The truth is any object with the attributes t_s, x_m, y_m, psi_rad, vx_mps, vy_mps
(body frame), psi_dot_rps, omega1_rps, omega2_rps, dp_pa, ax_mps2, ay_mps2 (and
optionally az_mps2). What ax/ay mean is the parameter imu_truth_accel:
'specific_force' (gravity included, as sitl/plant.py's PlantTruth) or 'kinematic'
(the body-frame acceleration; this model then adds gravity: f = a - g_body with
g_body = (-g cos(gamma) sin(psi), -g cos(gamma) cos(psi), +g sin(gamma))).

Randomness: one numpy Generator in, one independent child stream per sensor
(Generator.spawn), so the same seed gives the same records, and changing one
sensor's settings leaves the others' noise unchanged.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np

from common.angles import wrap_pi
from common.messages import (EncoderMeasurement, ImuMeasurement, PressureMeasurement,
                                UwbMeasurement)
from estimator.params import resolve

FAULT_KINDS = ("uwb_blackout", "imu_blackout", "enc_blackout", "baro_blackout",
               "gyro_bias_step", "baro_freeze", "uwb_outlier_burst")


@dataclass(frozen=True)
class Fault:
    """A scheduled fault: kind in FAULT_KINDS, from t_s for duration_s.

    gyro_bias_step adds ``value`` rad/s to the gyro bias at t_s (duration ignored).
    uwb_outlier_burst moves every UWB sample by ``value`` m in one direction (a reflection
    path: the same for the whole burst, drawn from the UWB stream's own generator).
    """
    kind: str
    t_s: float
    duration_s: float = math.inf
    value: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"fault kind {self.kind!r} is not one of {', '.join(FAULT_KINDS)}")

    def active(self, t: float) -> bool:
        return self.t_s <= t < self.t_s + self.duration_s


def _quant(x: float, q: float) -> float:
    return round(x / q) * q if q > 0.0 else x


class _Clock:
    """Nominal sample schedule t0 + k / rate, started at the first poll."""

    def __init__(self, rate_hz: float) -> None:
        self.period = 1.0 / rate_hz
        self.t0: float | None = None
        self.k = 0

    def due(self, t: float) -> bool:
        if self.t0 is None:
            self.t0 = t
        nxt = self.t0 + self.k * self.period
        if t + 1e-9 < nxt:
            return False
        # one sample now; skip samples missed by a coarse poll
        self.k = max(self.k + 1, int(math.floor((t - self.t0) / self.period + 1e-9)) + 1)
        return True


class SensorSuite:
    """All sensors of the robot.

    SensorSuite(params_like=None, rng=None, faults=(), **overrides)
      params_like: companion.params.Params, a mapping or a namespace; missing sensor
        parameters take their declared defaults (estimator/params.py), overrides win.
      rng: numpy Generator (default: default_rng(0)).
      faults: iterable of Fault.
    poll(truth) -> list of UwbMeasurement / ImuMeasurement / EncoderMeasurement /
      PressureMeasurement that arrived by truth.t_s, in arrival order.
    Read-only truth for tests: gyro_bias_rps, yaw_error_rad, uwb_in_blackout.
    """

    def __init__(self, params_like: Any = None, rng: np.random.Generator | None = None,
                 faults: Iterable[Fault] = (), **overrides: Any) -> None:
        p = resolve(params_like, **overrides)
        self.p = p
        rng = rng if rng is not None else np.random.default_rng(0)
        self._r_uwb, self._r_imu, self._r_enc, self._r_baro = rng.spawn(4)
        self.faults = tuple(faults)
        sched = []
        if p.uwb_blackout_t_s >= 0.0:
            sched.append(Fault("uwb_blackout", p.uwb_blackout_t_s, p.uwb_blackout_s))
        if p.imu_gyro_step_t_s >= 0.0:
            sched.append(Fault("gyro_bias_step", p.imu_gyro_step_t_s, value=p.imu_gyro_step_rps))
        if p.baro_freeze_t_s >= 0.0:
            sched.append(Fault("baro_freeze", p.baro_freeze_t_s, p.baro_freeze_s))
        if p.uwb_burst_t_s >= 0.0:
            for k in range(p.uwb_burst_n):
                sched.append(Fault("uwb_outlier_burst", p.uwb_burst_t_s + k * p.uwb_burst_every_s,
                                   p.uwb_burst_s, p.uwb_burst_m))
        self.faults += tuple(sched)
        self._steps_done: set[int] = set()

        self._c_uwb = _Clock(p.uwb_rate_hz)
        self._c_imu = _Clock(p.imu_rate_hz)
        self._c_enc = _Clock(p.enc_rate_hz)
        self._c_baro = _Clock(p.baro_rate_hz)
        self._cg = p.g * math.cos(math.radians(p.gamma_deg))
        self._sg = p.g * math.sin(math.radians(p.gamma_deg))

        self._queue: list[tuple[float, int, Any]] = []
        self._seq = 0
        self._t_prev: float | None = None
        # UWB
        self._uwb_spell_end = -math.inf
        self._burst_dir: dict[int, float] = {}
        self.uwb_in_blackout = False
        # IMU: turn-on biases
        ri = self._r_imu
        self.gyro_bias_rps = p.imu_gyro_bias0_sigma_rps * ri.standard_normal()
        self.yaw_error_rad = p.imu_yaw_bias_sigma_rad * ri.standard_normal()
        self._acc_bias = p.imu_acc_bias_sigma_mps2 * ri.standard_normal(3)
        self._acc_bias_f = self._acc_bias.tolist()
        self._t_imu_prev: float | None = None
        # encoders: sprocket angles with a random quantisation phase
        re = self._r_enc
        self._cpr = p.enc_counts_per_rev
        self._theta = [re.uniform(0.0, 2 * math.pi / self._cpr), re.uniform(0.0, 2 * math.pi / self._cpr)]
        self._enc_prev: tuple[float, int, int] | None = None
        # gauge
        self._baro_last: float | None = None

    # --- faults -------------------------------------------------------------------------
    @property
    def faults(self) -> tuple[Fault, ...]:
        return self._faults

    @faults.setter
    def faults(self, faults: Iterable[Fault]) -> None:
        # indexed by kind once (each sample asks a kind's faults: 0.9 us a question with a
        # generator over all of them, 0.1 us with the index); values (position in faults,
        # fault), in order
        self._faults = tuple(faults)
        self._by_kind: dict[str, tuple[tuple[int, Fault], ...]] = {
            k: tuple((i, f) for i, f in enumerate(self._faults) if f.kind == k) for k in FAULT_KINDS}

    def inject(self, fault: Fault) -> None:
        """Schedule one more fault (fault injection in a running world, for tests)."""
        self.faults += (fault,)

    def _fault(self, kind: str, t: float) -> bool:
        return any(f.active(t) for _, f in self._by_kind[kind])

    def _push(self, avail: float, rec: Any) -> None:
        heapq.heappush(self._queue, (avail, self._seq, rec))
        self._seq += 1

    # --- polling ------------------------------------------------------------------------
    def poll(self, truth: Any) -> list:
        t = float(truth.t_s)
        dt = 0.0 if self._t_prev is None else max(0.0, t - self._t_prev)
        self._t_prev = t
        # encoders integrate the sprocket angle at every poll
        self._theta[0] += truth.omega1_rps * dt
        self._theta[1] += truth.omega2_rps * dt

        if self._c_uwb.due(t):
            self._sample_uwb(truth, t)
        if self._c_imu.due(t):
            self._sample_imu(truth, t)
        if self._c_enc.due(t):
            self._sample_enc(t)
        if self._c_baro.due(t):
            self._sample_baro(truth, t)

        out = []
        q = self._queue
        while q and q[0][0] <= t + 1e-9:
            out.append(heapq.heappop(q)[2])
        return out

    def _sample_uwb(self, tr: Any, t: float) -> None:
        p, r = self.p, self._r_uwb
        period = self._c_uwb.period
        # draw everything first so the stream does not depend on which branch is taken
        # as Python floats (the same values; numpy scalars make the arithmetic and round()
        # below 2-10x slower)
        u_drop, u_out, u_spell, u_lat = r.random(4).tolist()
        n = r.standard_normal(4).tolist()
        mag_u, ang = r.random(2).tolist()
        spell_len = r.exponential(p.uwb_blackout_mean_s) if p.uwb_blackout_mean_s > 0 else 0.0
        if t >= self._uwb_spell_end and p.uwb_blackout_rate_hz > 0.0 and \
                u_spell < 1.0 - math.exp(-p.uwb_blackout_rate_hz * period):
            self._uwb_spell_end = t + spell_len
        self.uwb_in_blackout = t < self._uwb_spell_end or self._fault("uwb_blackout", t)
        if self.uwb_in_blackout or u_drop < p.uwb_dropout_prob:
            return
        x = tr.x_m + p.uwb_sigma_m * n[0]
        y = tr.y_m + p.uwb_sigma_m * n[1]
        if u_out < p.uwb_outlier_prob:
            m = p.uwb_outlier_m * (1.0 + mag_u)
            x += m * math.cos(2 * math.pi * ang)
            y += m * math.sin(2 * math.pi * ang)
        for i, f in self._by_kind["uwb_outlier_burst"]:
            if f.active(t):
                if i not in self._burst_dir:
                    self._burst_dir[i] = 2 * math.pi * ang
                x += f.value * math.cos(self._burst_dir[i])
                y += f.value * math.sin(self._burst_dir[i])
        vx = vy = sig = float("nan")
        if p.uwb_vel_enable:
            c, s = math.cos(tr.psi_rad), math.sin(tr.psi_rad)
            vx = _quant(tr.vx_mps * c - tr.vy_mps * s + p.uwb_vel_sigma_mps * n[2], 1e-4)
            vy = _quant(tr.vx_mps * s + tr.vy_mps * c + p.uwb_vel_sigma_mps * n[3], 1e-4)
        if p.uwb_report_sigma:
            sig = max(0.01, _quant(p.uwb_sigma_m, 0.01))
        rec = UwbMeasurement(t, _quant(x, p.uwb_quant_m), _quant(y, p.uwb_quant_m), vx, vy, sig)
        lat = p.uwb_latency_s + p.uwb_latency_jitter_s * (2.0 * u_lat - 1.0)
        self._push(t + max(0.0, lat), rec)

    def _sample_imu(self, tr: Any, t: float) -> None:
        p, r = self.p, self._r_imu
        n = r.standard_normal(7).tolist()  # Python floats, as in _sample_uwb
        u_drop = r.random()
        # slow errors evolve whether or not the sample is delivered
        dt = 0.0 if self._t_imu_prev is None else t - self._t_imu_prev
        self._t_imu_prev = t
        if dt > 0.0:
            self.gyro_bias_rps += p.imu_gyro_brw_rps_rts * math.sqrt(dt) * n[0]
            a = math.exp(-dt / p.imu_yaw_bias_tau_s)
            self.yaw_error_rad = a * self.yaw_error_rad + \
                p.imu_yaw_bias_sigma_rad * math.sqrt(max(0.0, 1.0 - a * a)) * n[1]
        for i, f in self._by_kind["gyro_bias_step"]:
            if t >= f.t_s and i not in self._steps_done:
                self._steps_done.add(i)
                self.gyro_bias_rps += f.value
        if u_drop < p.imu_dropout_prob or self._fault("imu_blackout", t):
            return
        psi = tr.psi_rad
        yaw = wrap_pi(_quant(psi + self.yaw_error_rad + p.imu_yaw_sigma_rad * n[2], p.imu_yaw_quant_rad))
        rate = _quant(tr.psi_dot_rps + self.gyro_bias_rps + p.imu_gyro_sigma_rps * n[3], p.imu_gyro_quant_rps)
        if p.imu_truth_accel == "kinematic":
            fx = tr.ax_mps2 + self._cg * math.sin(psi)
            fy = tr.ay_mps2 + self._cg * math.cos(psi)
            fz = -self._sg
        else:
            fx, fy = tr.ax_mps2, tr.ay_mps2
            fz = getattr(tr, "az_mps2", -self._sg)
        b, sa, q = self._acc_bias_f, p.imu_acc_sigma_mps2, p.imu_acc_quant_mps2
        rec = ImuMeasurement(t, yaw, rate, _quant(fx + b[0] + sa * n[4], q),
                             _quant(fy + b[1] + sa * n[5], q), _quant(fz + b[2] + sa * n[6], q))
        self._push(t + p.imu_latency_s, rec)

    def _sample_enc(self, t: float) -> None:
        p, r = self.p, self._r_enc
        u_drop = r.random()
        k = self._cpr / (2.0 * math.pi)
        c1, c2 = math.floor(self._theta[0] * k), math.floor(self._theta[1] * k)
        prev, self._enc_prev = self._enc_prev, (t, c1, c2)
        if prev is None or t <= prev[0]:
            return
        if u_drop < p.enc_dropout_prob or self._fault("enc_blackout", t):
            return
        dt = t - prev[0]
        rec = EncoderMeasurement(t, (c1 - prev[1]) / (k * dt), (c2 - prev[2]) / (k * dt))
        self._push(t + p.enc_latency_s, rec)

    def _sample_baro(self, tr: Any, t: float) -> None:
        p, r = self.p, self._r_baro
        n = r.standard_normal()
        if self._fault("baro_blackout", t):
            return
        if self._fault("baro_freeze", t) and self._baro_last is not None:
            dp = self._baro_last
        else:
            dp = _quant(tr.dp_pa + p.baro_sigma_pa * n, p.baro_quant_pa)
            self._baro_last = dp
        self._push(t + p.baro_latency_s, PressureMeasurement(t, dp))
