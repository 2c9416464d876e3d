"""The robot's state estimator: an extended Kalman filter on the wall plane.

The Estimator composes:
- estimator/process.py: the state, the process model f, its Jacobian F and the noise Q;
- estimator/sideslip.py: the modelled lateral speed of a skid turn;
- estimator/filter.py: filterpy's EKF with that model and the gated Joseph-form update;
- estimator/aid_sources/: one module per sensor (UWB, IMU gyro and yaw, gravity heading,
  encoders, pressure gauge);
- estimator/horizon.py: the delayed-horizon buffer (measurements fused in time-stamp order
  at t - ekf_delay_s);
- estimator/output.py: the output predictor, horizon state and covariance carried to t;
- estimator/monitors.py: the consistency checks (gyro against gravity, UWB against the
  encoders) and the health verdict.
"""

from __future__ import annotations

import math
from operator import attrgetter
from typing import Any

import numpy as np

from common.jit import HAVE_NUMBA
from common.messages import (EncoderMeasurement, Health, ImuMeasurement, PressureMeasurement,
                                StateEstimate, UwbMeasurement)
from estimator import blas
from estimator.aid_sources.encoders import EncoderAiding
from estimator.aid_sources.gravity import GravityHeading, heading_from_specific_force  # noqa: F401
from estimator.aid_sources.imu import ImuAiding
from estimator.aid_sources.pressure import PressureGauge
from estimator.aid_sources.uwb import UwbAiding, h_uwb_vel, jacobian_uwb_vel  # noqa: F401
from estimator.filter import UnicycleEKF
from estimator.horizon import DelayBuffer
from estimator.monitors import GyroCheck, GyroFailCheck, OdometryCheck, health
from estimator.output import carry_kernel, output_covariance, record_row
from estimator.params import resolve
from common.angles import wrap_pi
from estimator.process import (IB, IPSI, IS, IV, IVY, IW, IX, IY, IYB, NX, f_state,  # noqa: F401
                               jacobian_f, process_noise, vy_variance)
from estimator.sideslip import SideslipModel

_KINDS = (UwbMeasurement, ImuMeasurement, EncoderMeasurement, PressureMeasurement)

_STATS = ("predict_steps", "uwb_fused", "uwb_rejected", "uwb_resets", "uwb_vel_fused",
          "uwb_vel_rejected", "yaw_fused", "yaw_rejected", "gyro_fused", "acc_fused",
          "acc_rejected", "acc_skipped", "gyro_faults", "gyro_failures", "enc_fused", "late",
          "dropped_late", "dropped_overflow")


class Estimator:
    """Estimator(params_like=None, initial=None, t_s=None, **overrides)

    initial: a StateEstimate, or a pose (x_m, y_m, psi_rad) with t_s (default 0).
    predict(t_s): advance to time t_s (fuses what the horizon has passed).
    update(record): take a UwbMeasurement / ImuMeasurement / EncoderMeasurement /
      PressureMeasurement (buffered; fused when the horizon reaches its t_s).
    estimate() -> StateEstimate at the last predict time (output predictor).
    covariance: NX x NX covariance at that time (horizon P propagated over the lag).
    horizon() -> (t_h, x, P) of the filter itself (for consistency checks).
    health() -> (Health, reasons) at the horizon; FAILED with 'gyro' / 'position' while a
      sensor is plainly wrong (gyro_failed, position_failed; estimator/monitors.py).
    stats: counts (uwb_fused, uwb_rejected, uwb_resets, late, ...).
    reset(state, t_s=None): restart from a StateEstimate or pose.
    """

    def __init__(self, params_like: Any = None, initial: Any = None, t_s: float | None = None,
                 **overrides: Any) -> None:
        self.p = p = resolve(params_like, **overrides)
        self.ss = SideslipModel(p, p.ekf_vy_model_gain)  # keeps its pressure across resets
        self.ekf = UnicycleEKF(p.ekf_vy_tau_s, p.ekf_slip_tau_s, self.ss, p.ekf_yaw_bias_tau_s)
        self._slip_mean, self._gyro_gate = float(p.ekf_slip_mean), float(p.ekf_gyro_out_gate_rps)  # the kernel's types
        self.reset(initial if initial is not None else (0.0, 0.0, 0.0), t_s)
        if not _WARM:
            _warm_kernels()

    # --- state management ----------------------------------------------------------------
    def reset(self, state: Any, t_s: float | None = None) -> None:
        p = self.p
        sp, spsi = p.ekf_init_pos_sigma_m, p.ekf_init_psi_sigma_rad
        if isinstance(state, StateEstimate):
            x0 = [state.x_m, state.y_m, state.psi_rad, state.v_mps, state.psi_dot_rps, 0.0, 0.0, 0.0, 0.0]
            t0 = state.t_s if t_s is None else t_s
            if state.pos_sigma_m > 0.0:
                sp = state.pos_sigma_m
            if state.psi_sigma_rad > 0.0:
                spsi = state.psi_sigma_rad
        else:
            vals = list(state) + [0.0] * (NX - len(state))
            x0 = vals[:NX]
            t0 = 0.0 if t_s is None else t_s
        x0[IPSI] = wrap_pi(x0[IPSI])
        self.ekf.x = np.array(x0, dtype=float)
        self.ekf.P = np.diag([sp ** 2, sp ** 2, spsi ** 2, p.ekf_init_v_sigma_mps ** 2,
                              p.ekf_init_w_sigma_rps ** 2, p.ekf_init_bias_sigma_rps ** 2,
                              p.ekf_vy_sigma_mps ** 2, p.ekf_slip_sigma ** 2,
                              p.ekf_yaw_bias_sigma_rad ** 2])
        self.t_h = float(t0)  # filter (horizon) time
        self.t_now = float(t0)
        self.stats = dict.fromkeys(_STATS, 0)
        self._buf = DelayBuffer(p.ekf_buffer_len)
        ekf, st = self.ekf, self.stats
        self.uwb = UwbAiding(p, ekf, st, t0)
        self.imu = ImuAiding(p, ekf, st, t0)
        self.gravity = GravityHeading(p, ekf, self.ss, st)
        self.enc = EncoderAiding(p, ekf, st, t0)
        self.gauge = PressureGauge(p, self.ss)
        self.gyro_check = GyroCheck(p, ekf, st)
        self.gyro_fail = GyroFailCheck(p, ekf)
        self.odo = OdometryCheck(p)
        self._out: StateEstimate | None = None
        self._out_P: np.ndarray | None = None

    @property
    def x(self) -> np.ndarray:
        return self.ekf.x

    def horizon(self) -> tuple[float, np.ndarray, np.ndarray]:
        return self.t_h, self.ekf.x.copy(), self.ekf.P.copy()

    # the monitors' flags and the gauge's latest reading, read-only
    heading_nis = property(attrgetter("gravity.nis"), doc="The gravity heading's running NIS.")
    gyro_fault = property(attrgetter("gyro_check.fault"), doc="The gyro check's last window failed.")
    gyro_failed = property(attrgetter("gyro_fail.failed"), doc="The gyro is plainly wrong (out of the filter).")
    position_failed = property(attrgetter("odo.failed"), doc="UWB and the encoders disagree grossly.")
    baro_frozen = property(attrgetter("gauge.frozen"), doc="The gauge repeats its value.")
    last_dp_pa = property(attrgetter("gauge.last_dp_pa"), doc="The latest gauge reading (NaN before one).")
    last_dp_t_s = property(attrgetter("gauge.last_dp_t_s"), doc="Its time stamp.")

    def track_ratio(self, x: np.ndarray | None = None) -> float:
        """Track speed / ground speed, 1 + i: the slip prior at the heading plus the state."""
        return self.enc.track_ratio(self.ekf.x if x is None else x)

    # --- time ------------------------------------------------------------------------
    def _advance(self, t: float) -> None:
        dt = t - self.t_h
        if dt <= 0.0:
            return
        p, ekf = self.p, self.ekf
        n = max(1, math.ceil(dt / p.ekf_max_dt_s - 1e-9))
        h = dt / n
        ekf.Q = process_noise(p, h, vy_variance(p, ekf.x.item(IW)))
        predict = ekf.predict
        for _ in range(n):
            predict(h)
        self.stats["predict_steps"] += n
        self.t_h = t

    def predict(self, t_s: float) -> None:
        if t_s > self.t_now:
            self.t_now = t_s
        t_h = self.t_now - self.p.ekf_delay_s
        for t_m, _, m in self._buf.take_due(t_h):
            self._advance(t_m)
            self._fuse(m)
        self._advance(t_h)
        self._out = None

    def update(self, m: Any) -> None:
        if not isinstance(m, _KINDS):
            raise TypeError(f"estimator cannot use a {type(m).__name__}")
        t = m.t_s
        self._out = None
        if type(m) is ImuMeasurement:
            self._check_gyro(m)
        if t < self.t_h:
            if self.t_h - t > self.p.ekf_late_max_s:
                self.stats["dropped_late"] += 1
                return
            self.stats["late"] += 1
            self._fuse(m)
            return
        if self._buf.push(t, m, *record_row(m, self.enc)):
            self.stats["dropped_overflow"] += 1

    # --- fusion --------------------------------------------------------------------------
    def _fuse(self, m: Any) -> None:
        if isinstance(m, ImuMeasurement):
            self._fuse_imu(m)
        elif isinstance(m, EncoderMeasurement):
            self.enc.fuse(m)
            x = self.ekf.x
            psi, v, w, _, vy = x[IPSI:IVY + 1].tolist()  # Python floats, the same values
            self.odo.enc(m.t_s, self.enc.speed(m) / self.enc.track_ratio(x), psi, vy + self.ss.vy(psi, v, w))
        elif isinstance(m, UwbMeasurement):
            outcome, r = self.uwb.fuse(m)
            if outcome == "fused":
                self.odo.fix(m.t_s, m.x_m, m.y_m, r)
            elif outcome == "reset":
                self.odo.reset(m.t_s, m.x_m, m.y_m, r)
        elif isinstance(m, PressureMeasurement):
            self.gauge.take(m)
        else:
            raise TypeError(f"estimator cannot use a {type(m).__name__}")

    def _check_gyro(self, m: ImuMeasurement) -> None:
        """The gross gyro check, on arrival (estimator/monitors.py GyroFailCheck)."""
        gf = self.gyro_fail
        ev = gf.step(m.t_s, m.yaw_rate_rps, m.accel_x_mps2, m.accel_y_mps2)
        if ev == "failed":
            self.stats["gyro_failures"] += 1
            gf.reset_filter(self.t_h)
        elif ev == "cleared":
            self.gyro_check.restart()

    def _fuse_imu(self, m: ImuMeasurement) -> None:
        """Gyro (unless it is out), IMU yaw, gravity heading; while the gyro is in, the fine
        gyro check."""
        gyro_in = not self.gyro_fail.failed
        self.imu.fuse(m, use_gyro=gyro_in)
        g = self.gravity.fuse(m)
        if g is not None and gyro_in:
            self.gyro_check.step(m.t_s, m.yaw_rate_rps, *g)

    # --- output --------------------------------------------------------------------------
    def health(self) -> tuple[Health, tuple[str, ...]]:
        p = self.p
        last = (("uwb", self.uwb.last_t, p.ekf_uwb_timeout_s), ("imu", self.imu.last_t, p.ekf_imu_timeout_s),
                ("enc", self.enc.last_t, p.ekf_enc_timeout_s))
        self.odo.age(self.t_h)
        failed = (("gyro",) if self.gyro_fail.failed else ()) + (("position",) if self.odo.failed else ())
        return health(p, self.t_h, self.ekf.P, last, self.gravity.nis, self.gyro_check.fault, self.gauge.frozen,
                      failed)

    def _output(self) -> None:
        """The output predictor's state and covariance at t_now (estimator/output.py)."""
        x, p = self.ekf.x, self.p
        t_end = self.t_now
        gyro_in = not self.gyro_fail.failed
        X, Y, psi, v, w, vy = carry_kernel(x, self.t_h, t_end, self._buf.rows(), self.ss.k, self._slip_mean,
                                           self.enc.slip_sin, gyro_in, self._gyro_gate)
        lag = t_end - self.t_h
        if lag > 0.0:
            self._out_P = output_covariance(p, x, self.ekf.P, self.ss, self.enc.track_ratio(x), lag,
                                            vy_variance(p, x[IW]), gyro_in)
        else:
            self._out_P = self.ekf.P.copy()
        P = self._out_P
        h, _ = self.health()
        self._out = StateEstimate(t_end, X, Y, wrap_pi(psi), v, w, h,  # .item: the same values as floats
                                  math.sqrt(0.5 * (P.item(IX, IX) + P.item(IY, IY))), math.sqrt(P.item(IPSI, IPSI)),
                                  vy, x.item(IS), x.item(IVY))

    def estimate(self) -> StateEstimate:
        if self._out is None:
            self._output()
        return self._out

    @property
    def covariance(self) -> np.ndarray:
        if self._out is None:
            self._output()
        return self._out_P.copy()


_WARM: list[bool] = []  # the kernels have run once in this process


def _warm_kernels() -> None:
    """Run the numba kernels once (common/jit.py), on a throwaway estimator, when the first
    one is built: numba compiles a kernel on its first call (or loads it from its disk
    cache), which would otherwise happen inside the first control tick (measured on this
    2-core box, loaded: 4.5-6.2 s cold, 0.25 s from the cache)."""
    _WARM.append(True)
    if not HAVE_NUMBA:
        return
    blas.check()  # numpy's BLAS inside the kernels, where it gives ndarray.dot's bits
    e = Estimator(None, (0.0, 0.0, 0.0), ekf_delay_s=0.02)
    e.update(PressureMeasurement(0.0, 3000.0))
    for k in range(1, 6):  # the first records reach the horizon (fused) at the fourth
        t = 0.01 * k
        for m in (ImuMeasurement(t, 0.0, 0.0, 0.0, 9.81, 0.0), EncoderMeasurement(t, 1.0, 1.0), UwbMeasurement(t, 0.0, 0.0)):
            e.update(m)
        e.predict(t)
        e.estimate()
