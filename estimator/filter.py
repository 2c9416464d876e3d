"""The filter core: filterpy's ExtendedKalmanFilter with the unicycle process model, and
the gated Joseph-form measurement update every aiding source fuses through.

Prediction is filterpy's own ``ExtendedKalmanFilter.predict``: ``predict_x`` (the hook
filterpy provides for a nonlinear model) sets F at the prior state and moves x through f;
filterpy then forms P = F P F^T + Q and keeps x_prior, P_prior. The step dt goes in as u.
Same numbers to the bit as the product written out; the two prior copies cost about 1 us a
step (~1% of a 100 Hz tick, 1.3 steps a tick on the paper scenarios).

The update is not filterpy's ``ExtendedKalmanFilter.update(z, HJacobian, Hx, R,
residual=...)``, deliberately:
- every measurement is gated on its innovation before it is fused, which needs S = H P H^T
  + R first; filterpy has no gate, so S would be formed twice;
- filterpy inverts S with scipy.linalg.inv and copies z (deepcopy), x and P (x_post,
  P_post) on every call, where the measurements here are scalars (the inverse a division)
  or 2-D (a closed-form 2x2 inverse);
- filterpy's gain rounds differently (K = P H^T inv(S), K R K^T), so the estimates would
  move: by 1e-20 in P after one update, then along the trajectory.
Measured with ``.venv/bin/python bench/bench_ekf.py --filterpy`` (timeit, best of 7 x 5000,
on a P after 2 s of fusion; filterpy's call with the same gate computed before it):
  2-D UWB position update      ours 24-28 us, filterpy 60-63 us
  scalar IMU-yaw update        ours 19-21 us, filterpy 40-44 us (wrapped residual)
(ours before the updates below were written with ndarray.dot and broadcast products, the
same numbers to the bit: since then, timeit on the same P, scalar 20 -> 14 us, 2-D 27 -> 17
us; replays of recorded runs show x, P and every estimate unchanged to the bit. Then with
their elementwise steps as numba kernels, estimator/kernels.py: scalar 14 -> 7-8 us, 2-D 16
-> 13 us; then each update one call with numpy's BLAS inside, estimator/blas.py: scalar 3.0
us, 2-D 6.9 us; x, P and every estimate of replayed closed-loop runs unchanged to the bit.)
There are three scalar updates per 100 Hz IMU sample and one per 50 Hz encoder sample:
with every update routed through filterpy's (same gates), a replay of nine recorded runs
(15 500 ticks, the paper scenarios among them) took 12.8 s against 10.5 s, and its
estimates moved by up to 2e-15 (health and counts unchanged).
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from estimator import blas
from estimator.kernels import innovation_2x2, scalar_close, scalar_gain, vector_close
from estimator.process import IPSI, NX, SS_OFF, predict_kernel
from estimator.sideslip import SideslipModel

_E = np.eye(NX)
_F64 = np.dtype(np.float64)
if blas.LIBRARY is not None:
    from estimator.kernels import fuse_scalar_blas, fuse_vector_blas


class UnicycleEKF(ExtendedKalmanFilter):
    """filterpy's EKF with the nonlinear unicycle prediction (predict_x overridden, F
    analytic) and a lean gated Joseph-form update for the scalar and 2-D measurements."""

    def __init__(self, vy_tau_s: float = 10.0, slip_tau_s: float = 5.0,
                 ss: SideslipModel | None = None, yb_tau_s: float = 60.0) -> None:
        super().__init__(dim_x=NX, dim_z=2)
        self.vy_tau_s = vy_tau_s
        self.slip_tau_s = slip_tau_s
        self.yb_tau_s = yb_tau_s
        self.ss = ss

    def predict_x(self, u: float = 0.0) -> None:
        """u is the step dt. Sets F at the prior state, then moves x through f (one pass:
        estimator/process.py predict_state's kernel, the same numbers as jacobian_f and
        f_state), the heading wrapped."""
        ss = self.ss
        self.x, self.F = predict_kernel(self.x, float(u), self.vy_tau_s, self.slip_tau_s, self.yb_tau_s,
                                        SS_OFF if ss is None else ss.k, ss is not None, True)

    # The updates below are the same operations as written out with ``@`` and np.outer, in
    # the same order (bit for bit: tests/test_ekf_speed_equivalence.py), with ndarray.dot for
    # ``@`` (numpy 2's matmul costs ~1.4 us a call on these 9x9 / 9 arrays, dot ~0.7 us: the
    # same BLAS call). Each update is one jitted call with numpy's BLAS inside where that is
    # available (estimator/blas.py), else its elementwise steps are kernels between the
    # ndarray.dot products (estimator/kernels.py): timeit, the same P and gyro row, 13.5 ->
    # 7.1 -> 3.0 us (the numpy forms before: 20 -> 14 us against ``@`` / np.outer); 3.5 calls
    # a tick.
    def fuse_scalar(self, h: np.ndarray, innov: float, r: float, gate: float) -> tuple[bool, float]:
        """Fuse one scalar measurement with row h, innovation z - h(x), variance r.
        Returns (accepted, normalised squared innovation)."""
        if blas.AVAILABLE and self.P.dtype == _F64 and h.dtype == _F64:
            done, d2, P, x = fuse_scalar_blas(self.P, self.x, h, innov, r, gate, IPSI)
            if done >= 0:
                if done:
                    self.P, self.x = P, x
                return done == 1, d2
        P = self.P
        pht = P.dot(h)
        s = float(h.dot(pht)) + r
        d2 = innov * innov / s
        if d2 > gate:
            return False, d2
        k, ikh = scalar_gain(pht, h, s)
        self.P, self.x = scalar_close(ikh.dot(P).dot(ikh.T), k, r, self.x, innov, IPSI)
        return True, d2

    def fuse_vector(self, H: np.ndarray, innov: np.ndarray, R: np.ndarray, gate: float) -> tuple[bool, float]:
        """Fuse a 2-D measurement (Joseph form). Returns (accepted, Mahalanobis d^2)."""
        if blas.AVAILABLE and self.P.dtype == _F64 and H.dtype == _F64 and innov.dtype == _F64 and R.dtype == _F64:
            done, d2, P, x, S, Si, K = fuse_vector_blas(self.P, self.x, H, innov, R, gate, IPSI)
            if done >= 0:
                if done:
                    self.P, self.x = P, x
                    self.y, self.S, self.SI, self.K = innov, S, Si, K
                return done == 1, d2
        P = self.P
        pht = P.dot(H.T)
        S, Si = innovation_2x2(H.dot(pht), R)
        d2 = float(innov.dot(Si).dot(innov))
        if d2 > gate:
            return False, d2
        K = pht.dot(Si)
        ikh = _E - K.dot(H)
        self.P, self.x = vector_close(ikh.dot(P).dot(ikh.T), K.dot(R).dot(K.T), self.x, K.dot(innov), IPSI)
        self.y, self.S, self.SI, self.K = innov, S, Si, K
        return True, d2
