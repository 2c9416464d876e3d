"""Cost of the estimator per 100 Hz control tick, and its accuracy, on the test trajectories.

    .venv/bin/python bench/bench_ekf.py [--seconds 60] [--filterpy]
    .venv/bin/python bench/bench_ekf.py --replay ROOT [--scenarios NAME ...]

Kinematic truth (no slip, no sideslip: KINEMATIC_EST). Says which kernels run (numba,
numpy's BLAS inside them: common/jit.py, estimator/blas.py). Prints microseconds per tick
(update() of what arrived + predict() + estimate()), the cost of a predict and of each update
kind, the worst tick, and position/heading RMSE and pose NEES at the defaults (full sensor
models). --filterpy adds filterpy's own calls against the estimator's where it does not use
them (estimator/filter.py, process.py, output.py say why): time a call (timeit, best of 7)
and the difference they make to x, P or Q. --replay ROOT records every call the closed loop
(sitl.runner.run, FLCT on the EKF) makes on the estimator in each scenario, replays them on
this tree's estimator and on ROOT's (a copy of another version), and says whether every
estimate, covariance, final state and count is the same to the bit, and the time per tick.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import timeit

import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import ExtendedKalmanFilter
from filterpy.kalman import predict as kf_predict

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from common.messages import (EncoderMeasurement, ImuMeasurement, PressureMeasurement,  # noqa: E402
                                StateEstimate, UwbMeasurement)
from estimator import blas  # noqa: E402
from estimator.ekf import IPSI, IW, IX, IY, IYB, NX, Estimator, jacobian_f  # noqa: E402
from common.jit import HAVE_NUMBA  # noqa: E402
from common.angles import wrap_pi  # noqa: E402
from estimator.process import predict_state, process_noise, vy_variance  # noqa: E402
from sitl.sensors import SensorSuite  # noqa: E402
from test_ekf import KINEMATIC_EST, truth_at  # noqa: E402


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
        err[k] = (o.x_m - tr.x_m, o.y_m - tr.y_m, wrap_pi(o.psi_rad - tr.psi_rad))
        th, xh, Ph = e.horizon()
        trh = truth_at(max(th, 0.0), kind)
        d = np.array([xh[0] - trh.x_m, xh[1] - trh.y_m, wrap_pi(xh[2] - trh.psi_rad)])
        nees[k] = d @ np.linalg.solve(Ph[:3, :3], d)
    k0 = 200
    return dict(us_mean=1e6 * cost.mean(), us_p99=1e6 * np.percentile(cost, 99), us_max=1e6 * cost.max(),
                rmse_cm=100 * math.sqrt(np.mean(err[k0:, 0] ** 2 + err[k0:, 1] ** 2)),
                psi_deg=math.degrees(math.sqrt(np.mean(err[k0:, 2] ** 2))),
                nees3=float(nees[k0:].mean()), stats=e.stats)


def micro(reps: int = 20000) -> dict:
    e = Estimator(None, StateEstimate(0.0, 0.0, 0.0, 0.3, 0.05, 0.1), ekf_delay_s=0.0)
    e.ekf.Q = process_noise(e.p, 0.01, vy_variance(e.p, e.ekf.x[IW]))
    out = {}
    t0 = time.perf_counter()
    for _ in range(reps):
        e.ekf.predict(0.01)
    out[f"ekf.predict ({NX} states)"] = (time.perf_counter() - t0) / reps
    # what a predict is made of
    x, P, Q, ss = e.ekf.x.copy(), e.ekf.P.copy(), e.ekf.Q.copy(), e.ss
    e.update(PressureMeasurement(0.0, 3000.0)); e.predict(0.0)  # sideslip model on
    for name, fn in (("  jacobian_f (with sideslip model)", lambda: jacobian_f(x, 0.01, 4.0, 5.0, ss, 60.0)),
                     ("  predict_state: f and F (with sideslip)", lambda: predict_state(x, 0.01, 4.0, 5.0, ss, 60.0)),
                     ("  F P F^T + Q (numpy 9x9)", lambda: F @ P @ F.T + Q),
                     ("  process_noise", lambda: process_noise(e.p, 0.01, vy_variance(e.p, x[IW])))):
        F = jacobian_f(x, 0.01, 4.0, 5.0, ss, 60.0)
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        out[name] = (time.perf_counter() - t0) / reps
    imu = ImuMeasurement(0.0, 0.3, 0.1, 9.81 * math.sin(0.3), 9.81 * math.cos(0.3), 0.0)
    enc = EncoderMeasurement(0.0, 2.0, 2.1)
    uwb = UwbMeasurement(0.0, 0.0, 0.0)
    for name, m in (("IMU update (gyro + yaw + gravity)", imu), ("encoder update", enc),
                    ("UWB update (2-D, gated)", uwb)):
        e.reset(StateEstimate(0.0, 0.0, 0.0, 0.3, 0.05, 0.1))
        t0 = time.perf_counter()
        for _ in range(reps):
            e._fuse(m)
        out[name] = (time.perf_counter() - t0) / reps
    e.reset(StateEstimate(0.0, 0.0, 0.0, 0.3, 0.05, 0.1))
    for k in range(20):
        e.update(ImuMeasurement(k * 0.01, 0.3, 0.1, imu.accel_x_mps2, imu.accel_y_mps2, 0.0))
    t0 = time.perf_counter()
    for _ in range(reps):
        e._output()
    out["output predictor (10 buffered samples + P over the lag)"] = (time.perf_counter() - t0) / reps
    return out


def _best_us(fn, n: int = 5000) -> float:
    return min(timeit.repeat(fn, number=n, repeat=7)) / n * 1e6


def _converged() -> Estimator:
    """An estimator after 2 s of IMU and UWB fusion (a correlated P), sideslip model on."""
    e = Estimator(None, StateEstimate(0.0, 0.0, 0.0, 0.3, 0.05, 0.1), ekf_delay_s=0.0)
    e.update(PressureMeasurement(0.0, 3000.0))
    e.predict(0.0)
    for k in range(1, 200):
        e.update(ImuMeasurement(k * 0.01, 0.3 + 0.001 * k, 0.1, 9.81 * math.sin(0.3), 9.81 * math.cos(0.3), 0.0))
        if k % 10 == 0:
            e.update(UwbMeasurement(k * 0.01, 0.005 * k, 0.001 * k))
        e.predict(k * 0.01)
    return e


def _filterpy_updates(e: Estimator) -> dict:
    """The gated 2-D and scalar updates: ours (fuse_vector, fuse_scalar) against filterpy's
    ExtendedKalmanFilter.update with the same gate computed before it."""
    ekf = e.ekf
    x0, P0 = ekf.x.copy(), ekf.P.copy()
    eye = np.eye(NX)
    h_pos, h_yaw = eye[:2].copy(), eye[IPSI] + eye[IYB]
    R2, r1 = np.diag([0.05 ** 2, 0.05 ** 2]), math.radians(0.3) ** 2
    z_pos, yaw = np.array([x0[IX] + 0.03, x0[IY] - 0.02]), x0[IPSI] + x0[IYB] + 0.004

    def restore():
        ekf.x, ekf.P = x0.copy(), P0.copy()

    def finish():  # what fuse_* do after the update
        ekf.P = 0.5 * (ekf.P + ekf.P.T)
        ekf.x[IPSI] = wrap_pi(ekf.x[IPSI])

    def ours_vec():
        restore()
        ekf.fuse_vector(h_pos, z_pos - ekf.x[:2], R2, e.p.ekf_uwb_gate_chi2)

    def fp_vec():
        restore()
        S, y = h_pos @ ekf.P @ h_pos.T + R2, z_pos - ekf.x[:2]
        if float(y @ np.linalg.solve(S, y)) <= e.p.ekf_uwb_gate_chi2:
            ExtendedKalmanFilter.update(ekf, z_pos, lambda x: h_pos, lambda x: x[:2], R2)
            finish()

    def ours_sc():
        restore()
        ekf.fuse_scalar(h_yaw, wrap_pi(yaw - ekf.x[IPSI] - ekf.x[IYB]), r1, e.p.ekf_yaw_gate_chi2)

    def fp_sc():
        restore()
        s, y = float(h_yaw @ ekf.P @ h_yaw) + r1, wrap_pi(yaw - ekf.x[IPSI] - ekf.x[IYB])
        if y * y / s <= e.p.ekf_yaw_gate_chi2:
            ExtendedKalmanFilter.update(ekf, np.array([yaw]), lambda x: h_yaw.reshape(1, NX),
                                        lambda x: np.array([x[IPSI] + x[IYB]]), np.array([[r1]]),
                                        residual=lambda a, b: np.array([wrap_pi(a[0] - b[0])]))
            finish()

    def lean_pred():  # filterpy's predict without its x_prior, P_prior copies
        restore()
        ekf.predict_x(0.01)
        ekf.P = ekf.F @ ekf.P @ ekf.F.T + ekf.Q

    def fp_pred():
        restore()
        ekf.predict(0.01)

    base = _best_us(restore)
    out = {}
    for name, a, b in (("2-D UWB position update (gated)", ours_vec, fp_vec),
                       ("scalar IMU-yaw update (gated, wrapped)", ours_sc, fp_sc),
                       ("predict (lean / filterpy's, used)", lean_pred, fp_pred)):
        a()
        xa, Pa = ekf.x.copy(), ekf.P.copy()
        b()
        out[name] = (_best_us(a) - base, _best_us(b) - base, max(np.abs(xa - ekf.x).max(), np.abs(Pa - ekf.P).max()))
    restore()
    return out


def filterpy_vs_ours() -> dict:
    """name -> (ours us, filterpy us, max |difference| in x and P, or Q)."""
    e = _converged()
    out = _filterpy_updates(e)
    p, ekf = e.p, e.ekf
    F, P, Q, x = ekf.F.copy(), ekf.P.copy(), ekf.Q.copy(), ekf.x.copy()
    out["output covariance F P F^T + Q / kalman.predict"] = (
        _best_us(lambda: F @ P @ F.T + Q), _best_us(lambda: kf_predict(x, P, F, Q)),
        np.abs(F @ P @ F.T + Q - kf_predict(x, P, F, Q)[1]).max())

    def q_ours():
        return process_noise(p, 0.01, 1e-6)

    def q_fp():
        Qf = process_noise(p, 0.01, 1e-6)
        Qf[np.ix_([IPSI, IW], [IPSI, IW])] = Q_continuous_white_noise(2, 0.01, p.ekf_q_yaw_acc_rps2 ** 2)
        Qf[IPSI, IPSI] += p.ekf_q_psi_rad_rts ** 2 * 0.01
        return Qf

    out["Q (process_noise / Q_continuous_white_noise)"] = (_best_us(q_ours), _best_us(q_fp),
                                                           np.abs(q_ours() - q_fp()).max())
    return out


# --- replay: the estimator of two trees on the same recorded inputs -----------------------
# A worker, run with another tree first on sys.path: replays the recorded calls (one log per
# estimator: its construction, then update / predict / estimate / covariance), pickles every
# output (estimates' fields, covariances' bytes, the final x, P, counts and flags) and the
# time per tick.
_REPLAY_WORKER = """
import pickle, sys, time
root, logs_path, out_path = sys.argv[1:4]
sys.path.insert(0, root)
import companion.params, sitl.params, estimator.params  # the registries Params unpickles with
import common.messages as cm
from estimator.ekf import Estimator
Estimator()  # the first one compiles or loads the kernels (estimator/ekf.py): not timed
out, t_all, ticks = [], 0.0, 0
for init, calls in pickle.load(open(logs_path, "rb")):
    ops = [(k, getattr(cm, a[0])(*a[1]) if k == "update" else a) for k, a in calls]
    got, t0 = [], time.perf_counter()
    e = Estimator(*init[0], **init[1])
    for k, a in ops:
        if k == "update":
            e.update(a)
        elif k == "predict":
            e.predict(a)
            ticks += 1
        elif k == "estimate":
            o = e.estimate()
            got.append((o.t_s, o.x_m, o.y_m, o.psi_rad, o.v_mps, o.psi_dot_rps, int(o.health), o.pos_sigma_m,
                        o.psi_sigma_rad, o.vy_mps, o.slip_excess, o.vy_excess_mps))
        else:
            got.append(e.covariance.tobytes())
    t_all += time.perf_counter() - t0
    got.append((e.ekf.x.tobytes(), e.ekf.P.tobytes(), dict(e.stats), e.health(), e.gyro_failed, e.position_failed))
    out.append(got)
pickle.dump((out, t_all / ticks * 1e6, ticks), open(out_path, "wb"))
"""


def _record(scenarios: list[str]) -> list:
    """The calls the closed loop (sitl.runner.run, FLCT on the EKF, no log) makes on each
    estimator of each scenario: [(init args, [(call, args)])]."""
    from sitl import scenario
    from sitl.runner import run
    logs: list = []
    methods = {a: getattr(Estimator, a) for a in ("__init__", "update", "predict", "estimate")}
    cov = Estimator.covariance

    def init(self, *a, **kw):
        self._log = []
        logs.append(((a, kw), self._log))
        methods["__init__"](self, *a, **kw)

    def wrap(name):
        def call(self, *a):
            self._log.append((name, (type(a[0]).__name__, tuple(getattr(a[0], f) for f in a[0].__slots__))
                              if name == "update" else a[0] if a else None))
            return methods[name](self, *a)
        return call
    Estimator.__init__ = init
    for name in ("update", "predict", "estimate"):
        setattr(Estimator, name, wrap(name))
    Estimator.covariance = property(lambda self: (self._log.append(("covariance", None)), cov.fget(self))[1])
    try:
        for name in scenarios:
            scn = scenario.load(name)
            run(scn, scn.make_params().replace(estimator="ekf"), mcap_path=None, keep_series=False)
    finally:
        for name, fn in methods.items():
            setattr(Estimator, name, fn)
        Estimator.covariance = cov
    return [log for log in logs if len(log[1]) > 10]  # the warm-up's throwaway estimator left out


def replay(other: str, scenarios: list[str]) -> None:
    """Replay the recorded inputs of ``scenarios`` on this tree's estimator and on the one in
    ``other``; say whether every output is the same to the bit, and the time per tick."""
    import pickle
    import subprocess
    import tempfile
    here = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
    with tempfile.TemporaryDirectory() as tmp:
        logs = os.path.join(tmp, "logs.pkl")
        with open(logs, "wb") as f:
            pickle.dump(_record(scenarios), f)
        res = {}
        for root in (other, here):
            out = os.path.join(tmp, "out.pkl")
            subprocess.run([sys.executable, "-c", _REPLAY_WORKER, os.path.abspath(root), logs, out], check=True)
            with open(out, "rb") as f:
                res[root] = pickle.load(f)
    (a, us_a, ticks), (b, us_b, _) = res[other], res[here]
    same = a == b
    print(f"replay of {', '.join(scenarios)}: {ticks} ticks, {sum(map(len, a))} outputs: "
          f"{'bit-identical' if same else 'DIFFERENT'}; {us_a:.1f} us a tick ({other}), {us_b:.1f} us ({here})")
    if not same:
        worst = 0.0
        for ra, rb in zip(a, b):
            for oa, ob in zip(ra[:-1], rb[:-1]):
                if oa != ob:
                    u, v = ((np.frombuffer(o) if isinstance(o, bytes) else np.array(o)) for o in (oa, ob))
                    worst = max(worst, float(np.abs(u - v).max()))
        print(f"  largest difference in an output {worst:.3e}; final health, counts and flags "
              f"{'the same' if all(ra[-1][2:] == rb[-1][2:] for ra, rb in zip(a, b)) else 'DIFFERENT'}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--filterpy", action="store_true", help="also time filterpy's calls against ours")
    ap.add_argument("--replay", metavar="ROOT", help="only replay recorded closed-loop inputs on this tree's "
                    "estimator and ROOT's: the same numbers to the bit? and the time per tick")
    ap.add_argument("--scenarios", nargs="*", default=["paper_circle", "paper_straight"])
    a = ap.parse_args()
    if a.replay:
        replay(a.replay, a.scenarios)
        return
    if a.filterpy:
        for name, (ours, fp, diff) in filterpy_vs_ours().items():
            print(f"{name:48s} ours {ours:6.1f} us  filterpy {fp:6.1f} us  max |diff| {diff:.1e}")
    mic = micro()
    print(f"kernels: numba {HAVE_NUMBA}, numpy's BLAS inside them {blas.AVAILABLE} (common/jit.py, blas.py)")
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
