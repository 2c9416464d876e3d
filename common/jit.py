"""numba's njit for the compiled kernels (estimator, controller), where numba is installed.

numba comes with the [sitl] and [test] extras (pyproject.toml), not with the base
dependencies a robot may be installed with. Without it the kernels run as the plain Python
they are written in: the same operations in the same order, so the same numbers (tests/
test_estimator_speed_fallback.py), only slower; the kernels that loop over a 9 x 9 array
have a numpy form for that case (``HAVE_NUMBA`` False), as fast as the estimator was before
it had kernels.
"""

from __future__ import annotations

from typing import Any, Callable

try:
    from numba import njit as _njit
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - the test runs it in a subprocess without numba
    _njit = None
    HAVE_NUMBA = False


def njit(**options: Any) -> Callable[[Callable], Callable]:
    """numba.njit(**options) where numba is installed; else the function itself (its
    ``py_func`` too, as numba's dispatchers have it)."""
    if HAVE_NUMBA:
        return _njit(**options)

    def plain(fn: Callable) -> Callable:
        fn.py_func = fn
        return fn
    return plain
