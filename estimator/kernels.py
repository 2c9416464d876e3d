"""The filter's measurement updates, jitted (numba).

The matrix products are numpy's BLAS either way: their rounding is the BLAS kernel's (FMA,
its order of summation, chosen by the CPU at run time), which a loop of our own could match
on one machine only. ``fuse_scalar_blas`` and ``fuse_vector_blas`` make the whole update one
call, with the very cblas calls ndarray.dot makes (estimator/blas.py); where that is not
available the filter calls ndarray.dot between the kernels ``scalar_gain``, ``scalar_close``,
``innovation_2x2`` and ``vector_close``. Those are elementwise: each entry the same IEEE
operations in the same order as the numpy expression they replace (no fastmath, so LLVM
neither contracts a * b + c into an FMA nor reorders), hence the same numbers to the bit
(tests/test_ekf_speed_equivalence.py on both paths; replays of recorded closed-loop runs
unchanged).

Why: in numpy each of those expressions is a call with its own temporary (~0.5-1 us on a
9 x 9, whatever the size); the scalar update had ten of them, and each product's call from
Python costs about as much again as its arithmetic. Measured (timeit, the same P and gyro
row, this 2-core box): fuse_scalar 13.5 us (numpy) -> 7.1 us (kernels between ndarray.dot)
-> 3.0 us (one call), 3.5 calls a 100 Hz tick; fuse_vector (UWB position, 0.5 a tick)
16.3 -> 12.8 -> 6.9 us.

numba's disk cache (cache=True) keys each kernel on this file. Without numba (common/jit.py)
the array loops are their numpy forms.
"""

from __future__ import annotations

import math

import numpy as np

from common.angles import wrap_pi
from common.jit import HAVE_NUMBA, njit
from estimator.blas import LIBRARY

_JIT = {"cache": True}  # no fastmath: bit-identical to the numpy forms
_TWO_PI = 2.0 * math.pi


@njit(**_JIT)
def scalar_gain(pht, h, s):
    """k = pht / s and I - k h^T (numpy: ``pht / s``, ``_E - k[:, None] * h``)."""
    n = pht.shape[0]
    k = pht / s
    ikh = np.empty((n, n))
    for i in range(n):
        ki = k[i]
        for j in range(n):
            ikh[i, j] = (1.0 if i == j else 0.0) - ki * h[j]
    return k, ikh


@njit(**_JIT, inline="always")
def _sym_step(A, x, dx, ipsi):
    """P = (A + A^T) / 2 and x + dx with x[ipsi] wrapped to [-pi, pi) (numpy: ``P = A + A.T;
    P *= 0.5``, ``x + dx``, common.angles.wrap_pi)."""
    n = x.shape[0]
    P = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            P[i, j] = (A[i, j] + A[j, i]) * 0.5
    xo = x + dx
    xo[ipsi] = (xo[ipsi] + math.pi) % _TWO_PI - math.pi
    return P, xo


@njit(**_JIT)
def scalar_close(A, k, r, x, innov, ipsi):
    """The scalar Joseph update's end from A = (I - k h) P (I - k h)^T: sym(A + r k k^T) and
    x + k innov (numpy: ``kk = k[:, None] * k; kk *= r; A += kk``, then ``_sym_step``)."""
    n = k.shape[0]
    for i in range(n):
        ki = k[i]
        for j in range(n):
            A[i, j] += ki * k[j] * r
    return _sym_step(A, x, k * innov, ipsi)


@njit(**_JIT)
def vector_close(A, B, x, dx, ipsi):
    """The 2-D Joseph update's end: sym(A + B), x + dx (numpy: ``A += B``, ``_sym_step``)."""
    A += B
    return _sym_step(A, x, dx, ipsi)


@njit(**_JIT)
def innovation_2x2(HPHt, R):
    """S = H P H^T + R and its inverse in closed form, [[d, -b], [-c, a]] / det."""
    S = HPHt + R
    a, b, c, d = S[0, 0], S[0, 1], S[1, 0], S[1, 1]
    det = a * d - b * c
    Si = np.empty((2, 2))
    Si[0, 0], Si[0, 1], Si[1, 0], Si[1, 1] = d / det, -b / det, -c / det, a / det
    return S, Si


if not HAVE_NUMBA:  # the numpy forms (as estimator/filter.py had them before the kernels)
    _E = np.eye(9)

    def scalar_gain(pht, h, s):  # noqa: F811
        k = pht / s
        return k, _E - k[:, None] * h

    def _sym_step(A, x, dx, ipsi):  # noqa: F811
        P = A + A.T
        P *= 0.5
        x = x + dx
        x[ipsi] = wrap_pi(x.item(ipsi))
        return P, x

    def scalar_close(A, k, r, x, innov, ipsi):  # noqa: F811
        kk = k[:, None] * k
        kk *= r
        A += kk
        return _sym_step(A, x, k * innov, ipsi)

    def vector_close(A, B, x, dx, ipsi):  # noqa: F811
        A += B
        return _sym_step(A, x, dx, ipsi)


if LIBRARY is not None:  # the whole update in one call, numpy's BLAS inside (estimator/blas.py)
    from estimator.blas import NO, TR, dot, gemm, gemv

    @njit(**_JIT)
    def fuse_scalar_blas(P, x, h, innov, r, gate, ipsi):
        """UnicycleEKF.fuse_scalar as one call: (1 fused, 0 gated out, -1 not done: an array
        not C-contiguous), d2, P, x."""
        if not (P.flags.c_contiguous and h.flags.c_contiguous):
            return -1, 0.0, P, x
        pht = gemv(P, h, NO)
        s = dot(h, pht) + r
        d2 = innov * innov / s
        if d2 > gate:
            return 0, d2, P, x
        k, ikh = scalar_gain(pht, h, s)
        P, x = scalar_close(gemm(gemm(ikh, P, NO), ikh, TR), k, r, x, innov, ipsi)
        return 1, d2, P, x

    @njit(**_JIT)
    def fuse_vector_blas(P, x, H, innov, R, gate, ipsi):
        """UnicycleEKF.fuse_vector as one call: (1 fused, 0 gated out, -1 not done), d2, P, x,
        S, S^-1, K."""
        if not (P.flags.c_contiguous and H.flags.c_contiguous and innov.flags.c_contiguous
                and R.flags.c_contiguous):
            return -1, 0.0, P, x, R, R, R
        pht = gemm(P, H, TR)
        S, Si = innovation_2x2(gemm(H, pht, NO), R)
        d2 = dot(gemv(Si, innov, TR), innov)
        if d2 > gate:
            return 0, d2, P, x, S, Si, pht
        K = gemm(pht, Si, NO)
        ikh = gemm(K, H, NO)
        n = ikh.shape[0]
        for i in range(n):
            for j in range(n):
                ikh[i, j] = (1.0 if i == j else 0.0) - ikh[i, j]
        P, x = vector_close(gemm(gemm(ikh, P, NO), ikh, TR), gemm(gemm(K, R, NO), K, TR), x, gemv(K, innov, NO), ipsi)
        return 1, d2, P, x, S, Si, K
