"""The estimator's monitors: the consistency checks between sensors and the health verdict.

- GyroCheck: a gyro bias the filter does not know (a small step): DEGRADED 'gyro', bias reset.
- GyroFailCheck: a gyro plainly wrong against the heading from gravity (a 10 rad/s step):
  FAILED 'gyro', the gyro out of the filter until it agrees again.
- OdometryCheck: UWB against the track encoders (displacement over a window, repeated
  position resets): FAILED 'position'.

Health: FAILED when the position or heading sigma exceeds ekf_fail_*, or a sensor is plainly
wrong (above); else DEGRADED when UWB, IMU or encoders have not been fused for their timeout
(at the horizon); 'heading' while the gravity heading's running NIS exceeds ekf_nis_warn;
'gyro' while the gyro check fails; 'baro' while the gauge is frozen. OK again when all clear.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any, Iterable, NamedTuple

import numpy as np

from common.messages import Health
from estimator.filter import UnicycleEKF
from common.angles import wrap_pi
from estimator.process import IB, IPSI, IW, IX, IY


class GyroCheck:
    """Gyro consistency check (windows of ekf_gyro_check_s): the heading integrated from
    the bias-corrected gyro against the heading from gravity, each averaged over the first
    and last ekf_gyro_check_avg samples of the window. A drift beyond ekf_gyro_check_sigma
    of what the filter expects (its bias sigma over the window, the gravity heading's noise
    averaged, x ekf_gyro_check_corr for its correlation) and beyond ekf_gyro_check_rad is a
    bias the filter does not know (a step): ``fault`` (health DEGRADED 'gyro') until a window
    passes; the bias is reset by the drift rate and its covariance opened by as much, so the
    filter follows in seconds instead of minutes."""

    def __init__(self, p: Any, ekf: UnicycleEKF, stats: dict[str, int]) -> None:
        self.p, self.ekf, self.stats = p, ekf, stats
        self.n_win = max(2 * p.ekf_gyro_check_avg + 1, int(round(p.ekf_gyro_check_s * p.imu_rate_hz)))
        self.fault = False
        self._t: float | None = None  # last sample time
        self._n = 0  # samples in the window
        self._int = 0.0  # integrated bias-corrected gyro
        self._s0 = self._s1 = self._r = 0.0  # sums of the error over the first, last samples; of ra
        self._e0 = 0.0  # the error at the window's start

    def restart(self) -> None:
        """Start a new window at the next sample (after the gyro was out of the filter)."""
        self._t = None
        self._n = 0
        self._int = self._s0 = self._s1 = self._r = 0.0
        self.fault = False

    def step(self, t: float, rate: float, psi_a: float, ra: float) -> None:
        """One IMU sample: gyro rate, gravity heading psi_a and its variance ra."""
        p = self.p
        if self._t is None:
            self._t = t
            return
        self._int += (rate - self.ekf.x.item(IB)) * (t - self._t)  # .item: a Python float, same value
        self._t = t
        e = wrap_pi(psi_a - self._int - self._e0)
        na = p.ekf_gyro_check_avg
        k = self._n
        if k == 0:
            self._e0 = psi_a - self._int
            e = 0.0
        if k < na:
            self._s0 += e
            self._r += ra
        elif k >= self.n_win - na:
            self._s1 += e
            self._r += ra
        self._n = k + 1
        if self._n >= self.n_win:
            self._judge()

    def _judge(self) -> None:
        """End of a window: compare the drift with what the filter expects, start anew."""
        p, ekf = self.p, self.ekf
        na = p.ekf_gyro_check_avg
        drift = (self._s1 - self._s0) / na
        span = (self.n_win - na) / p.imu_rate_hz
        var = ekf.P[IB, IB] * span * span + p.ekf_gyro_check_corr * self._r / (na * na)
        self._r = 0.0
        self.fault = abs(drift) > max(p.ekf_gyro_check_rad, p.ekf_gyro_check_sigma * math.sqrt(var))
        if self.fault:
            # the drift is a direct measurement of the bias error: reset the bias by it (as
            # PX4 resets a state on an innovation-check failure) and open its covariance by
            # as much, so the filter takes over from there
            self.stats["gyro_faults"] += 1
            db = -drift / span
            ekf.x[IB] += db
            ekf.x[IW] -= db
            ekf.P[IB, IB] += db * db
        self._n = 0
        self._s0 = self._s1 = 0.0


class _GyroSample(NamedTuple):
    t: float
    integ: float  # gyro integrated, bias-corrected
    psi_u: float  # gravity heading, unwrapped
    ra: float  # its variance
    b: float  # the filter's bias at this sample


class GyroFailCheck:
    """The gyro plainly wrong. Run on every IMU record as it ARRIVES (not at the delayed
    horizon), on raw measurements only: over a sliding window of ekf_gyro_fail_s, the heading
    change the gyro integrates (less the filter's bias) against the change of the raw heading
    from gravity, atan2(f_x, f_y) (no centripetal correction: that needs the yaw rate, the
    gyro; on the paper circle it is 1.5 mrad against the 0.1 rad floor). Beyond
    ekf_gyro_fail_rps x the window and ekf_gyro_fail_sigma x the two headings' noise, on
    ekf_gyro_fail_n samples in a row, the gyro has ``failed`` (health FAILED 'gyro'): the
    filter and the output predictor stop using it (with the horizon ekf_delay_s behind, a
    large step's bad samples never reach the state; a smaller one's may, ``reset_filter``
    undoes them). Cleared after ekf_gyro_fail_clear_s of agreement (the
    raw gyro is still tested while it is out).

    ``max_ratio``: the largest disagreement over its threshold seen (1 = the threshold)."""

    def __init__(self, p: Any, ekf: UnicycleEKF) -> None:
        self.p, self.ekf = p, ekf
        self.win: deque[_GyroSample] = deque(maxlen=max(2, int(round(p.ekf_gyro_fail_s * p.imu_rate_hz))) + 1)
        self.failed = False
        self.max_ratio = 0.0
        cg = math.cos(math.radians(p.gamma_deg))
        self.gc = p.g * cg
        self.usable = abs(cg) >= p.ekf_acc_min_cos
        self.alpha = 1.0 - math.exp(-1.0 / (p.imu_rate_hz * p.ekf_acc_dist_tau_s))
        self.dev2 = 0.0
        self._bad = 0
        self._t_bad = -math.inf
        self._t: float | None = None  # last IMU sample
        self._rate = 0.0
        self._int = 0.0
        self._psi_u = math.nan

    def step(self, t: float, rate: float, ax: float, ay: float) -> str | None:
        """One IMU record: 'failed' when the gyro has just failed, 'cleared' when it agrees
        again, else None."""
        if self._t is not None and t <= self._t:
            return None  # out of order: the integration runs forward only
        if self._t is not None:
            self._int += (self._rate - self.ekf.x.item(IB)) * (t - self._t)
        self._t, self._rate = t, rate
        if not self.usable:
            return None
        p, gc = self.p, abs(self.gc)
        dev = math.hypot(ax, ay) - gc
        self.dev2 += self.alpha * (dev * dev - self.dev2)
        if abs(dev) > p.ekf_acc_mag_tol * gc:
            return None
        psi_a = math.atan2(ax, ay) if self.gc > 0 else math.atan2(-ax, -ay)
        ra = (p.ekf_acc_sigma_mps2 ** 2 + p.ekf_acc_dist_gain * self.dev2) / (gc * gc)
        self._psi_u = psi_a if self._psi_u != self._psi_u else self._psi_u + wrap_pi(psi_a - self._psi_u)
        return self._judge(t, ra)

    def _judge(self, t: float, ra: float) -> str | None:
        p, win = self.p, self.win
        win.append(_GyroSample(t, self._int, self._psi_u, ra, self.ekf.x.item(IB)))
        if len(win) < win.maxlen:
            return None
        old = win[0]
        d = (self._int - old.integ) - (self._psi_u - old.psi_u)
        thr = max(p.ekf_gyro_fail_rps * (t - old.t), p.ekf_gyro_fail_sigma * math.sqrt(ra + old.ra))
        ratio = abs(d) / thr
        self.max_ratio = max(self.max_ratio, ratio)
        if ratio > 1.0:
            self._bad += 1
            self._t_bad = t
            if not self.failed and self._bad >= p.ekf_gyro_fail_n:
                self.failed = True
                return "failed"
            return None
        self._bad = 0
        if self.failed and t - self._t_bad >= p.ekf_gyro_fail_clear_s:
            self.failed = False
            return "cleared"
        return None

    def reset_filter(self, t_h: float) -> None:
        """The filter at horizon time t_h may have fused some of the bad samples already (the
        disagreement takes up to the window to show): heading to gravity's at t_h, yaw rate
        to gravity's over the window up to there, bias to what it was at the window's start,
        each with its variance (the heading and yaw rate decorrelated from the rest)."""
        ekf, win = self.ekf, self.win
        old = win[0]
        at = next((s for s in reversed(win) if s.t <= t_h), old)
        if at.t - old.t < 0.25 * (win[-1].t - old.t):
            at = win[-1]  # too short a span for a rate: the whole window
        span = max(at.t - old.t, 1e-3)
        x, P = ekf.x, ekf.P
        w = (at.psi_u - old.psi_u) / span
        for i, val, var in ((IPSI, wrap_pi(at.psi_u), 4.0 * at.ra),
                            (IW, w, max(8.0 * at.ra / (span * span), 0.05 ** 2))):
            P[i, :] = 0.0
            P[:, i] = 0.0
            P[i, i] = var
            x[i] = val
        x[IB] = old.b
        self.win.clear()


class OdometryCheck:
    """UWB against the track encoders.

    - Displacement: over windows of ekf_odo_check_s, the displacement between the means of
      the first and last ekf_odo_check_avg fused UWB fixes, against what the encoders dead
      reckon between the same instants (track speed over the filter's track ratio, along its
      heading, with its lateral speed). A difference beyond ekf_odo_fail_m + ekf_odo_fail_frac
      x the distance and ekf_odo_fail_sigma x the averaged fixes' noise: the encoders or the
      robot's motion disagree with UWB (a stuck or runaway encoder, the robot sliding). A
      position reset to UWB ends a window early, the reset's fix its end.
    - Resets: ekf_uwb_fail_resets position resets within ekf_uwb_fail_window_s (each one 2 s of
      nothing but rejected fixes): UWB and the dead reckoning keep parting.
    Either makes ``failed`` (health FAILED 'position') until a window passes, resp. the resets
    age out. Outlier bursts shorter than ekf_uwb_reset_s are rejected fixes: not counted."""

    def __init__(self, p: Any) -> None:
        self.p = p
        self.failed_odo = False
        self.max_ratio = 0.0
        self.resets: deque[float] = deque()
        self._d = np.zeros(2)  # dead-reckoned position
        self._t_enc: float | None = None
        self._fixes: list[tuple[float, np.ndarray, np.ndarray, float]] = []  # t, uwb, dead reckoned, var

    @property
    def failed(self) -> bool:
        return self.failed_odo or len(self.resets) >= self.p.ekf_uwb_fail_resets

    def enc(self, t: float, v_ground: float, psi: float, vy: float) -> None:
        """An encoder sample: its ground speed held over the interval since the last one."""
        if self._t_enc is not None and t > self._t_enc:
            dt = t - self._t_enc
            c, s = math.cos(psi), math.sin(psi)
            self._d += ((v_ground * c - vy * s) * dt, (v_ground * s + vy * c) * dt)
        self._t_enc = t

    def reset(self, t: float, x: float, y: float, var: float) -> None:
        """The filter reset its position to the UWB fix (x, y) at t: that fix ends the window
        (judged however short), and starts the next."""
        self.resets.append(t)
        self.age(t)
        self._fixes.append((t, np.array((x, y)), self._d.copy(), var))
        self._judge(end_n=1)

    def age(self, t: float) -> None:
        while self.resets and t - self.resets[0] > self.p.ekf_uwb_fail_window_s:
            self.resets.popleft()

    def fix(self, t: float, x: float, y: float, var: float) -> None:
        """A fused UWB fix (variance var per axis)."""
        self.age(t)
        fx = self._fixes
        fx.append((t, np.array((x, y)), self._d.copy(), var))
        if t - fx[0][0] >= self.p.ekf_odo_check_s:
            self._judge()

    def _judge(self, end_n: int | None = None) -> None:
        """Means of the first ekf_odo_check_avg fixes and of the last ones (end_n of them)."""
        p, fx = self.p, self._fixes
        na = p.ekf_odo_check_avg
        nb = end_n or na
        if len(fx) >= na + nb:
            a, b = fx[:na], fx[-nb:]
            du = sum(f[1] for f in b) / nb - sum(f[1] for f in a) / na
            dd = sum(f[2] for f in b) / nb - sum(f[2] for f in a) / na
            var = sum(f[3] for f in a) / (na * na) + sum(f[3] for f in b) / (nb * nb)
            err = float(np.hypot(*(du - dd)))
            thr = max(p.ekf_odo_fail_m + p.ekf_odo_fail_frac * float(np.hypot(*dd)),
                      p.ekf_odo_fail_sigma * math.sqrt(var))
            ratio = err / thr
            self.max_ratio = max(self.max_ratio, ratio)
            self.failed_odo = ratio > 1.0
        self._fixes = [fx[-1]]

def health(p: Any, t: float, P: np.ndarray, last: Iterable[tuple[str, float, float]],
           heading_nis: float, gyro_fault: bool, baro_frozen: bool,
           failed: tuple[str, ...] = ()) -> tuple[Health, tuple[str, ...]]:
    """The verdict at horizon time t from the filter's P, each source's (name, time of its
    latest fused sample, timeout), the monitors' flags and the sensors they found plainly
    wrong (``failed``: 'gyro', 'position')."""
    # P.item: the same values as Python floats; a list, not a generator: Estimator.health 2.1
    # -> 1.8 us (timeit), once a tick
    if (max(P.item(IX, IX), P.item(IY, IY)) > p.ekf_fail_pos_sigma_m ** 2
            or P.item(IPSI, IPSI) > p.ekf_fail_psi_sigma_rad ** 2):
        return Health.FAILED, ("covariance",) + tuple(failed)
    if failed:
        return Health.FAILED, tuple(failed)
    why = tuple([k for k, t_last, tmo in last if t - t_last > tmo])
    if heading_nis > p.ekf_nis_warn:
        why += ("heading",)
    if gyro_fault:
        why += ("gyro",)
    if baro_frozen:
        why += ("baro",)
    return (Health.DEGRADED, why) if why else (Health.OK, ())
