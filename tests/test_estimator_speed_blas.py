"""The updates in one jitted call with numpy's own BLAS inside (estimator/blas.py): taken
where numpy is the PyPI wheel; a gated-out measurement leaves x and P; an F-ordered P (not
for the kernel) falls back to ndarray.dot, with numpy's own numbers. The updates and the
output covariance on both paths against the written-out forms: tests/test_ekf_speed_
equivalence.py (its ``path`` fixture, used here too)."""

import math

import numpy as np
import pytest

from estimator import blas
from estimator.filter import UnicycleEKF
from estimator.process import NX
from test_ekf_speed_equivalence import path, random_state, ref_fuse_scalar  # noqa: F401 (path: the fixture)


def test_the_blas_path_is_taken_where_numpy_is_the_pypi_wheel():
    if blas.LIBRARY is None:
        pytest.skip("numba or numpy's PyPI wheel (scipy-openblas, 64-bit integers) absent")
    assert blas.check() and blas.AVAILABLE


@pytest.mark.parametrize("order", ["C", "F"])
def test_fuse_scalar_gated_and_f_ordered_to_the_bit(path, order):
    rng = np.random.default_rng(11)
    ekf = UnicycleEKF()
    for k in range(300):
        x, P = random_state(rng)
        h = rng.standard_normal(NX)  # a dense row: every term of the products counts
        innov, r = rng.normal(scale=0.01), 10.0 ** rng.uniform(-7, -3)
        gate = math.inf if k % 5 else 1.0  # some gated out
        P = np.array(P, order=order)  # F: not for the kernel (the filter falls back), numpy's products then ColMajor
        ekf.x, ekf.P = x.copy(), P.copy(order="K")
        ok, d2 = ekf.fuse_scalar(h, innov, r, gate)
        xr, Pr, d2r = ref_fuse_scalar(x.copy(), P, h, innov, r)
        assert d2 == d2r and ok == (d2r <= gate)
        if ok:
            assert ekf.x.tobytes() == xr.tobytes() and ekf.P.tobytes() == Pr.tobytes()
        else:
            assert np.array_equal(ekf.x, x) and np.array_equal(ekf.P, P)
