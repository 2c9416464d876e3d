"""The drivable heading table of one steady turn, from the model's fixed-point solutions:
smoothed, and solved at the rate the robot's heading really turns.

DrivableReference (companion/drivable.py) holds, per (speed v, path turn rate w), the
heading offset H(c) - c at each course c of the circle: the heading at which the robot's
centre moves along the path. RobotModel.heading_for_course solves it for a robot whose
heading turns at the path's rate w. But the heading reference it becomes turns at
w dH/dc = w (1 + offset'(c)): on the paper's circle offset' reaches +-0.45, and the
sideslip grows with the yaw rate (beta = atan(s0 psi_dot / v), the paper's eq. 11). Solved at
w alone the table was 1-2 deg off where the offset changes fastest (course 120-140 and
210-230 deg on the paper circle); the lateral loop then held the path by asking that much
heading, 2-3 mm of lateral error, and the heading tail (the drivable reference minus the
truth) of the nominal paper circle on the truth was 0.75 deg with the adaptation off, its
settling 27 s.

So the table is solved again at the heading's own rate, taking the centre-of-rotation shift
s0 the model gave at each heading as independent of the yaw rate: offset(c) = -atan(s0(c +
offset(c)) w (1 + offset'(c)) / v), solved on the 180 entries by Newton's method. Measured
on the paper circle's and exp_curve_006's tables against re-solving the whole skid model at
the new rate six times over (each pass as dear as building the table): within 0.18 deg,
0.05 deg RMS, for 1.5-2.7 ms a table on this 2-core machine idle (6.7 ms under a campaign's
load). The +-SMOOTH_DEG circular moving average rounds the kinks of dp_min as before
(DrivableReference._build says why), on the solution. Should Newton not converge, the table
solved at w is kept (the behaviour before).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import sparse
from scipy.sparse import linalg as splinalg

MAX_STEPS = 30
TOL_RAD = 1e-10
RATE_FLOOR = 0.2  # the heading's rate never taken below 0.2 w (the table turning back on itself)


def circular_mean(x: np.ndarray, h: int) -> np.ndarray:
    """The circular moving average of x over 2 h + 1 entries."""
    if h <= 0:
        return x.copy()
    ext = np.concatenate((x[-h:], x, x[:h]))
    c = np.concatenate(([0.0], np.cumsum(ext)))
    return (c[2 * h + 1:] - c[:-(2 * h + 1)]) / (2 * h + 1)


def turn_table(raw: list[float], smooth_deg: int, v: float, w: float) -> list[float]:
    """The closed table (n + 1 entries, rad) of the heading offsets ``raw`` (n entries at
    courses 2 pi k / n, solved with the heading turning at w), solved at the heading's own
    rate and smoothed. v > 0 (m/s), w != 0 (rad/s).

    The offsets T solve T = g(T), g(T) = -atan(s0(c + T) w max(1 + D T, RATE_FLOOR) / v),
    D the central difference in course. A plain iteration T <- g(T) diverges (the slope
    term's gain reaches |s0 w / v| n / (2 pi), about 6 on the paper circle, on the finest
    ripple), so Newton's method: its Jacobian is cyclic tridiagonal, a sparse solve a step
    (scipy's SuperLU, 0.12-0.22 ms for 180 entries on this 2-core machine idle; a dense
    product and solve cost 10-25 ms each under a campaign's load), 4-5 steps on the shipped
    circles."""
    n = len(raw)
    off0 = np.asarray(raw, dtype=float)
    h = smooth_deg * n // 360
    if w == 0.0 or v <= 0.0:  # no turn: nothing turns faster or slower
        return _closed(circular_mean(off0, h))
    course = 2.0 * math.pi * np.arange(n) / n
    # s0 at the headings the model solved at (course + offset), interpolated periodically
    s0 = np.tan(-off0) * v / w
    psi0 = np.mod(course + off0, 2.0 * math.pi)
    order = np.argsort(psi0)
    hp = np.concatenate(([psi0[order[-1]] - 2.0 * math.pi], psi0[order], [psi0[order[0]] + 2.0 * math.pi]))
    sp = np.concatenate(([s0[order[-1]]], s0[order], [s0[order[0]]]))
    half = n / (4.0 * math.pi)  # central difference: (T[k+1] - T[k-1]) / (2 step)
    idx = np.arange(n)
    up, down = (idx + 1) % n, (idx - 1) % n
    tab = off0.copy()
    for _ in range(MAX_STEPS):
        psi = np.mod(course + tab, 2.0 * math.pi)
        s = np.interp(psi, hp, sp)
        ds = (np.interp(psi + 1e-4, hp, sp) - np.interp(psi - 1e-4, hp, sp)) / 2e-4
        slope = (tab[up] - tab[down]) * half
        free = 1.0 + slope > RATE_FLOOR
        rate = np.where(free, 1.0 + slope, RATE_FLOOR)
        x = s * w * rate / v
        # J = I - dg/dT, dg/dT = k (ds rate I + s D) (D only where the rate is free)
        k = -(w / v) / (1.0 + x * x)
        off = k * s * free * half
        jac = sparse.csc_matrix((np.concatenate((1.0 - k * ds * rate, -off, off)),
                                 (np.concatenate((idx, idx, idx)), np.concatenate((idx, up, down)))),
                                shape=(n, n))
        delta = splinalg.spsolve(jac, -np.arctan(x) - tab)
        tab = tab + delta
        if float(np.max(np.abs(delta))) < TOL_RAD:
            return _closed(circular_mean(tab, h))
    # not converged (never seen on the shipped scenarios; 3-5 steps): the table solved at w
    return _closed(circular_mean(off0, h))


def _closed(tab: np.ndarray) -> list[float]:
    out = [float(x) for x in tab]
    out.append(out[0])
    return out
