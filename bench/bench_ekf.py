"""Cost of the estimator per 100 Hz control tick, and its accuracy, on the test trajectories.

    .venv/bin/python bench/bench_ekf.py [--seconds 60]

Kinematic truth (no slip, no sideslip: KINEMATIC_EST). Prints microseconds per tick (update() of what arrived + predict() + estimate()), the
cost of a bare filterpy-style predict and of each update kind, the worst tick, and
position/heading RMSE and pose NEES at the defaults (full sensor models).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from companion.messages import (EncoderMeasurement, ImuMeasurement, PressureMeasurement,  # noqa: E402
                                StateEstimate, UwbMeasurement)
from estimator.ekf import Estimator, wrap  # noqa: E402
from sitl.sensors import SensorSuite  # noqa: E402
from test_ekf import KINEMATIC_EST, truth_at  # noqa: E402
from estimator.ekf import NX, f_state, jacobian_f  # noqa: E402


def per_tick(kind: str, seconds: float, seed: int = 0) -> dict:
    s = SensorSuite(None, np.random.default_rng(seed), imu_truth_accel="kinematic")
    tr0 = truth_at(0.0, kind)
    e = Estimator(None, StateEstimate(0.0, tr0.x_m, tr0.y_m, tr0.psi_rad, tr0.vx_mps, tr0.psi_dot_rps),
                  **KINEMATIC_EST)
    n = int(seconds * 100)
    cost = np.zeros(n)
    err = np.zeros((n, 3))
    nees = np.zeros(n)
    for k in range(n):
        t = k * 0.01
        tr = truth_at(t, kind)
        ms = s.poll(tr)
        t0 = time.perf_counter()
        for m in ms:
            e.update(m)
        e.predict(t)
        o = e.estimate()
        cost[k] = time.perf_counter() - t0
        err[k] = (o.x_m - tr.x_m, o.y_m - tr.y_m, wrap(o.psi_rad - tr.psi_rad))
        th, xh, Ph = e.horizon()
        trh = truth_at(max(th, 0.0), kind)
        d = np.array([xh[0] - trh.x_m, xh[1] - trh.y_m, wrap(xh[2] - trh.psi_rad)])
        nees[k] = d @ np.linalg.solve(Ph[:3, :3], d)
    k0 = 200
    return dict(us_mean=1e6 * cost.mean(), us_p99=1e6 * np.percentile(cost, 99), us_max=1e6 * cost.max(),
                rmse_cm=100 * math.sqrt(np.mean(err[k0:, 0] ** 2 + err[k0:, 1] ** 2)),
                psi_deg=math.degrees(math.sqrt(np.mean(err[k0:, 2] ** 2))),
                nees3=float(nees[k0:].mean()), stats=e.stats)


def micro(reps: int = 20000) -> dict:
    e = Estimator(None, StateEstimate(0.0, 0.0, 0.0, 0.3, 0.05, 0.1), ekf_delay_s=0.0)
    e._set_q(0.01)
    out = {}
    t0 = time.perf_counter()
    for _ in range(reps):
        e.ekf.predict(0.01)
    out[f"ekf.predict ({NX} states)"] = (time.perf_counter() - t0) / reps
    # what a predict is made of
    x, P, Q, ss = e.ekf.x.copy(), e.ekf.P.copy(), e.ekf.Q.copy(), e.ss
    e.update(PressureMeasurement(0.0, 3000.0)); e.predict(0.0)  # sideslip model on
    for name, fn in (("  jacobian_f (with sideslip model)", lambda: jacobian_f(x, 0.01, 4.0, 5.0, ss, 60.0)),
                     ("  f_state (with sideslip model)", lambda: f_state(x, 0.01, 4.0, 5.0, ss, 60.0)),
                     ("  F P F^T + Q (numpy 9x9)", lambda: F @ P @ F.T + Q),
                     ("  _set_q", lambda: e._set_q(0.01))):
        F = jacobian_f(x, 0.01, 4.0, 5.0, ss, 60.0)
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        out[name] = (time.perf_counter() - t0) / reps
    imu = ImuMeasurement(0.0, 0.3, 0.1, 9.81 * math.sin(0.3), 9.81 * math.cos(0.3), 0.0)
    enc = EncoderMeasurement(0.0, 2.0, 2.1)
    uwb = UwbMeasurement(0.0, 0.0, 0.0)
    for name, m, fn in (("IMU update (gyro + yaw + gravity)", imu, e._fuse_imu),
                        ("encoder update", enc, e._fuse_enc), ("UWB update (2-D, gated)", uwb, e._fuse_uwb)):
        e.reset(StateEstimate(0.0, 0.0, 0.0, 0.3, 0.05, 0.1))
        t0 = time.perf_counter()
        for _ in range(reps):
            fn(m)
        out[name] = (time.perf_counter() - t0) / reps
    e.reset(StateEstimate(0.0, 0.0, 0.0, 0.3, 0.05, 0.1))
    for k in range(20):
        e.update(ImuMeasurement(k * 0.01, 0.3, 0.1, imu.accel_x_mps2, imu.accel_y_mps2, 0.0))
    t0 = time.perf_counter()
    for _ in range(reps):
        e._output()
    out["output predictor (10 buffered samples + P over the lag)"] = (time.perf_counter() - t0) / reps
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    a = ap.parse_args()
    mic = micro()
    for name, dt in mic.items():
        print(f"{name:40s} {dt * 1e6:7.1f} us")
    pu = mic[f"ekf.predict ({NX} states)"] + mic["IMU update (gyro + yaw + gravity)"]
    print(f"one predict + IMU update: {pu * 1e6:.1f} us")
    for kind in ("line", "circle"):
        r = per_tick(kind, a.seconds)
        print(f"{kind:6s} per 100 Hz tick: mean {r['us_mean']:.0f} us, p99 {r['us_p99']:.0f} us, "
              f"max {r['us_max']:.0f} us | position RMSE {r['rmse_cm']:.2f} cm, heading RMSE "
              f"{r['psi_deg']:.3f} deg, pose NEES mean {r['nees3']:.2f} (3 dof) | "
              f"UWB fused {r['stats']['uwb_fused']}, rejected {r['stats']['uwb_rejected']}")


if __name__ == "__main__":
    main()
