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
