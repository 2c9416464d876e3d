"""numpy's own BLAS, called from the kernels: the matrix products of the measurement updates
and of the output covariance inside one jitted call, with the same numbers to the bit.

numpy's ``ndarray.dot`` on float64 arrays of at most two dimensions is a call into the BLAS
numpy is built with (numpy/_core/src/common/cblasfuncs.c): a 2-D by 2-D product is
``cblas_dgemm(RowMajor, NoTrans or Trans (for an F-contiguous operand), ...)`` into a zeroed
output, a 2-D by 1-D one ``cblas_dgemv(RowMajor, NoTrans, ...)``, 1-D by 2-D the same with
Trans, 1-D by 1-D ``0.0 + cblas_ddot`` (arraytypes.c.src DOUBLE_dot). The helpers below make
those very calls, with the same arguments, into the same library, from numba (an external
symbol, resolved by name: numba's disk cache keeps working). The same function on the same
data gives the same bits, whatever the CPU and its BLAS kernel; the rounding of a product of
our own would match one CPU's kernel at best (estimator/kernels.py).

Only where that is known to hold: numba installed, numpy's PyPI wheel on Linux (its
scipy-openblas with 64-bit integers, symbols ``scipy_cblas_*64_``), and ``check()`` (run
when the first estimator is built) finding each helper equal to ``ndarray.dot`` to the bit on
random arrays of the shapes used. Elsewhere ``AVAILABLE`` stays False and the filter uses
ndarray.dot between its kernels (estimator/filter.py).

The helpers take C-contiguous float64 arrays (the callers check) and return a new array.
"""

from __future__ import annotations

import ctypes
import glob
import os
import sys

import numpy as np

from common.jit import HAVE_NUMBA, njit

AVAILABLE = False  # set by check()
_ROW, NO, TR = 101, 111, 112  # CblasRowMajor, CblasNoTrans, CblasTrans
_SYMBOLS = ("scipy_cblas_dgemm64_", "scipy_cblas_dgemv64_", "scipy_cblas_ddot64_")


def _library() -> str | None:
    """The path of numpy's scipy-openblas (64-bit integers) where numpy is the PyPI wheel."""
    if not (HAVE_NUMBA and sys.platform.startswith("linux")):
        return None
    try:
        blas = np.__config__.CONFIG["Build Dependencies"]["blas"]
    except (AttributeError, KeyError, TypeError):
        return None
    if blas.get("name") != "scipy-openblas" or "USE64BITINT" not in str(blas.get("openblas configuration", "")):
        return None
    found = glob.glob(os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs", "libscipy_openblas64_*.so"))
    if len(found) != 1:
        return None
    try:
        lib = ctypes.CDLL(found[0])
    except OSError:
        return None
    return found[0] if all(hasattr(lib, name) for name in _SYMBOLS) else None


LIBRARY = _library()

if LIBRARY is not None:
    import llvmlite.binding as llvm
    from numba import types

    llvm.load_library_permanently(LIBRARY)
    _i, _e, _f, _p = types.int64, types.int32, types.float64, types.voidptr
    _dgemm = types.ExternalFunction(_SYMBOLS[0],
                                    types.void(_e, _e, _e, _i, _i, _i, _f, _p, _i, _p, _i, _f, _p, _i))
    _dgemv = types.ExternalFunction(_SYMBOLS[1], types.void(_e, _e, _i, _i, _f, _p, _i, _p, _i, _f, _p, _i))
    _ddot = types.ExternalFunction(_SYMBOLS[2], types.float64(_i, _p, _i, _p, _i))

    @njit(cache=True, inline="always")
    def gemm(A, B, trans_b):
        """A.dot(B) (trans_b NO) or A.dot(B.T) (TR: B.T F-contiguous, numpy's Trans); A, B
        C-contiguous."""
        m, k = A.shape[0], A.shape[1]
        n = B.shape[1] if trans_b == NO else B.shape[0]
        C = np.zeros((m, n))
        _dgemm(_ROW, NO, trans_b, m, n, k, 1.0, A.ctypes.data, k, B.ctypes.data, B.shape[1], 0.0, C.ctypes.data, n)
        return C

    @njit(cache=True, inline="always")
    def gemv(A, x, trans):
        """A.dot(x) (trans NO) or x.dot(A) (TR); A C-contiguous, x contiguous."""
        m, n = A.shape[0], A.shape[1]
        y = np.zeros(m if trans == NO else n)
        _dgemv(_ROW, trans, m, n, 1.0, A.ctypes.data, n, x.ctypes.data, 1, 0.0, y.ctypes.data, 1)
        return y

    @njit(cache=True, inline="always")
    def dot(a, b):
        """float(a.dot(b)), a and b contiguous."""
        return 0.0 + _ddot(a.shape[0], a.ctypes.data, 1, b.ctypes.data, 1)


def _cases() -> list:
    """(helper, its ndarray.dot form, shapes of the two arguments): every product the
    filter makes (estimator/kernels.py, estimator/output.py)."""
    cases = [(lambda a, b: gemm(a, b, NO), lambda a, b: a.dot(b), shapes)
             for shapes in (((9, 9), (9, 9)), ((2, 9), (9, 2)), ((9, 2), (2, 2)), ((9, 2), (2, 9)))]
    cases += [(lambda a, b: gemm(a, b, TR), lambda a, b: a.dot(b.T), shapes)
              for shapes in (((9, 9), (9, 9)), ((9, 9), (2, 9)), ((9, 2), (9, 2)))]
    cases += [(lambda a, b: gemv(a, b, NO), lambda a, b: a.dot(b), shapes) for shapes in (((9, 9), (9,)), ((9, 2), (2,)))]
    cases.append((lambda a, b: gemv(a, b, TR), lambda a, b: b.dot(a), ((2, 2), (2,))))
    cases += [(dot, lambda a, b: float(a.dot(b)), shapes) for shapes in (((9,), (9,)), ((2,), (2,)))]
    return cases


def check(trials: int = 40) -> bool:
    """Set AVAILABLE: each helper equal to its ndarray.dot form to the bit on random arrays of
    the shapes the filter uses."""
    global AVAILABLE
    if LIBRARY is None:
        return False
    rng = np.random.default_rng(0)
    try:
        cases = _cases()
        for _ in range(trials):
            for helper, form, (sa, sb) in cases:
                a = rng.standard_normal(sa) * 10.0 ** rng.uniform(-6, 3)
                b = rng.standard_normal(sb) * 10.0 ** rng.uniform(-6, 3)
                if np.asarray(helper(a, b)).tobytes() != np.asarray(form(a, b)).tobytes():
                    return False
    except Exception:  # noqa: BLE001 - a helper that does not compile or link: not available
        return False
    AVAILABLE = True
    return True
