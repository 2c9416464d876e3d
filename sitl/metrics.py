"""Run metrics, computed from sampled series so the runner and a log review agree.

Definitions (all on the TRUE state):
- settling_time_s: the first time from which |ey| < 1 cm and |e_psi| < 1 deg hold to the
  end of the run; None if they do not hold at the end.
- overshoot_m: how far ey crosses to the other side of the reference, max(-sign(ey0) ey),
  zero if the robot never crosses (or started on it).
- lateral_rms_m, lateral_max_m, heading_rms_deg: over the samples after settling.
- lateral_rms_tail_m, heading_rms_tail_deg: over the last third of the run, settled or not
  (runs on a noisy estimate may never meet the 1 deg band).
- min_pressure_margin_pa: min over the run of dp - dp_min(psi_true, gamma).
- fan_effort: time mean of (fan_rpm / fan_max_rpm)^3, the fan's aerodynamic power as a
  share of its full-speed power.
"""

from __future__ import annotations

import math

import numpy as np

from common.angles import wrap_pi
from scipy.stats import chi2

SETTLE_EY_M = 0.01
SETTLE_EPSI_RAD = math.radians(1.0)


def settling_index(ey: np.ndarray, epsi: np.ndarray) -> int | None:
    """Index of the first sample from which both errors stay inside the band, or None."""
    bad = (np.abs(ey) >= SETTLE_EY_M) | (np.abs(epsi) >= SETTLE_EPSI_RAD)
    if len(bad) == 0 or bad[-1]:
        return None
    idx = np.flatnonzero(bad)
    return 0 if len(idx) == 0 else int(idx[-1]) + 1


def tracking_metrics(t: np.ndarray, ey: np.ndarray, epsi: np.ndarray) -> dict:
    k = settling_index(ey, epsi)
    ey0 = ey[0] if len(ey) else 0.0
    if abs(ey0) >= SETTLE_EY_M:
        overshoot = float(max(0.0, np.max(-math.copysign(1.0, ey0) * ey)))
    else:
        overshoot = 0.0
    tail = t >= t[0] + (t[-1] - t[0]) * 2.0 / 3.0 if len(t) else t
    out = {
        "settling_time_s": None if k is None else float(t[k] - t[0]),
        # Defined whether or not the run settled: the last third of the run.
        "lateral_rms_tail_m": float(np.sqrt(np.mean(ey[tail] ** 2))) if len(t) else None,
        "heading_rms_tail_deg": float(np.degrees(np.sqrt(np.mean(epsi[tail] ** 2)))) if len(t) else None,
        "overshoot_m": overshoot,
        "lateral_rms_m": None, "lateral_max_m": None, "heading_rms_deg": None,
    }
    if k is not None:
        out["lateral_rms_m"] = float(np.sqrt(np.mean(ey[k:] ** 2)))
        out["lateral_max_m"] = float(np.max(np.abs(ey[k:])))
        out["heading_rms_deg"] = float(np.degrees(np.sqrt(np.mean(epsi[k:] ** 2))))
    return out


def pressure_metrics(dp: np.ndarray, dp_min: np.ndarray, fan_rpm: np.ndarray, fan_max_rpm: float) -> dict:
    return {
        "min_pressure_margin_pa": float(np.min(dp - dp_min)) if len(dp) else None,
        "mean_pressure_pa": float(np.mean(dp)) if len(dp) else None,
        "fan_effort": float(np.mean((fan_rpm / fan_max_rpm) ** 3)) if len(fan_rpm) else None,
    }


class EstimatorMetrics:
    """The estimate against the truth, tick by tick: errors, NEES (whole pose, position,
    heading) and the time health was not OK."""

    def __init__(self) -> None:
        self.pos_err2: list[float] = []
        self.psi_err: list[float] = []
        self.nees: list[float] = []
        self.nees_pos: list[float] = []
        self.nees_psi: list[float] = []
        self.degraded = 0

    def add(self, est, tr, covariance: np.ndarray) -> None:
        # Closed forms of e^T P^-1 e on Python floats (P symmetric positive definite): the 2x2
        # position block inverted, the heading added through its Schur complement. Equal to
        # np.linalg.solve's to round-off (1e-15 relative on the paper scenarios), 2 us a tick
        # against 20 us for the two solves and the arrays around them.
        ex, ey = est.x_m - tr.x_m, est.y_m - tr.y_m
        epsi = wrap_pi(est.psi_rad - tr.psi_rad)
        (a, b, c), (_, d, f), (_, _, g) = covariance[:3, :3].tolist()
        det = a * d - b * b
        yx, yy = (d * ex - b * ey) / det, (a * ey - b * ex) / det  # P_pos^-1 e_pos
        nees_pos = ex * yx + ey * yy
        gx, gy = (d * c - b * f) / det, (a * f - b * c) / det  # P_pos^-1 P_pos,psi
        res = epsi - (c * yx + f * yy)
        self.pos_err2.append(ex * ex + ey * ey)
        self.psi_err.append(epsi)
        self.nees.append(nees_pos + res * res / (g - (c * gx + f * gy)))
        self.nees_pos.append(nees_pos)
        self.nees_psi.append(epsi * epsi / g)
        self.degraded += est.health != 0

    def summary(self, ctrl_dt_s: float, stats: dict) -> dict:
        if not self.nees:
            return {}
        lo, hi = chi2.ppf(0.025, 3), chi2.ppf(0.975, 3)
        nees = np.array(self.nees)
        return {
            "est_position_rmse_m": float(np.sqrt(np.mean(self.pos_err2))),
            "est_heading_rmse_deg": float(np.degrees(np.sqrt(np.mean(np.square(self.psi_err))))),
            "nees_mean": float(np.mean(nees)),
            "nees_in_95_share": float(np.mean((nees >= lo) & (nees <= hi))),
            # which part is off: position (2 dof, mean 2) or heading (1 dof, mean 1)
            "nees_pos_mean": float(np.mean(self.nees_pos)),
            "nees_psi_mean": float(np.mean(self.nees_psi)),
            "est_position_err_max_m": float(np.sqrt(np.max(self.pos_err2))),
            "health_degraded_s": float(self.degraded) * ctrl_dt_s,
            "uwb_rejected": int(stats.get("uwb_rejected", 0)),
        }
