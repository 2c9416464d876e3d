"""The lateral gain on a noisy position estimate: the controllers must not chase the
estimate's noise (the UWB floor).

Both trajectory laws turn a lateral error into a heading demand: FLCT holds
Ky ey + Kpsi sin(e_psi) near zero (eq. 40), so it asks e_psi ~ -(Ky / Kpsi) ey; the PID
asks atan(k_ey ey / v) ~ (k_ey / v) ey. Call that slope H, in rad per metre of lateral
error. On the estimate, ey carries the position estimate's error n (sigma ~5 mm on the
default sensors, correlated over 0.5-1 s: the UWB noise the EKF cannot average away over the
lateral speed it must let the robot have). A loop that follows n makes the robot turn by
H n: with the tuned FLCT gains H ~ 8 rad/m, 5 mm of noise is 2.3 deg of true heading error,
which is what kept FLCT on the EKF out of the 1 deg band on every circle.

So, with parameter noise_band on, the lateral error the law acts on is shrunk inside the
noise band |ey| < k sigma (k = ctrl_noise_sigmas; sigma the estimate's horizontal position
sigma, StateEstimate.pos_sigma_m): there its slope is H_max = theta / sigma (theta =
ctrl_noise_heading_deg), so the noise the estimator admits costs at most theta of heading. Beyond the band the error grows again at the full slope,
continuing from the band's edge: the demand is continuous and its slope is never above the
law's own, so a real error (the start of a run, a disturbance) is corrected as before, short
of (H - H_max) k sigma. A gain scaled down inside the band and back up outside it was tried
first: across the band's edge its demand rose faster than the full gain's and set the
heading oscillating at +-0.3 rad/s driving across a vertical wall. On the truth sigma is 0
and nothing changes. The price is a slower lateral loop inside the band: a steady crab the
drivable reference misses is held at a few millimetres more offset.
"""

from __future__ import annotations

import math


def noise_heading_rad(p) -> float:
    """theta in rad, 0 with the band off (parameter noise_band)."""
    return math.radians(p.ctrl_noise_heading_deg) if p.noise_band == "on" else 0.0


def shrunk_lateral_error(ey_m: float, slope_rad_per_m: float, sigma_m: float,
                         heading_noise_rad: float, k_sigmas: float) -> tuple[float, float]:
    """(ey_eff, d ey_eff / d ey): the lateral error a law of heading demand per metre
    ``slope_rad_per_m`` acts on. ey itself (and slope 1) where the estimate has no noise
    (sigma 0), with the feature off (heading_noise 0) or the slope already below
    theta / sigma."""
    if sigma_m <= 0.0 or heading_noise_rad <= 0.0 or slope_rad_per_m <= 0.0:
        return ey_m, 1.0
    low = heading_noise_rad / (sigma_m * slope_rad_per_m)
    if low >= 1.0:
        return ey_m, 1.0
    band = k_sigmas * sigma_m
    a = abs(ey_m)
    if a <= band:
        return low * ey_m, low
    mag = low * band + (a - band)
    return (mag if ey_m > 0.0 else -mag), 1.0
