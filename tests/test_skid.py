"""The skid-turn track law in closed form (companion/skid.py) against numerical
integration of Coulomb friction along the track, its a = 0 limit against the paper's
F_y and M_r, and its inverses."""

import math

import numpy as np
import pytest

from companion.skid import s0_for_lateral_force, slip_length_for_force, track_forces

MU, MU_T, L, N = 0.57, 0.388, 0.28, 50.0


def numeric(a, s0, w, n=200001, c=0.0):
    x = np.linspace(-L / 2, L / 2, n)
    sx, sy = a * w, w * (x + s0)
    s = np.sqrt(sx * sx + sy * sy) + 1e-300
    q = N / L * (1.0 + c * x)  # the plant's trapezoid: load centre at e = c l^2 / 12
    fx = np.trapezoid(-q * MU * sx / s, x)
    fy = np.trapezoid(-q * MU_T * sy / s, x)
    mz = np.trapezoid(x * (-q * MU_T * sy / s), x)
    return fx, fy, mz


@pytest.mark.parametrize("a, s0, w", [(0.02, -0.03, 0.2), (-0.05, 0.1, 0.2), (0.3, 0.0, 0.5),
                                      (0.01, 0.2, 0.2), (0.04, 0.05, -0.3)])
def test_closed_forms_match_numerical_integration(a, s0, w):
    assert track_forces(a, s0, N, w, MU, MU_T, L) == pytest.approx(numeric(a, s0, w), abs=2e-4)


@pytest.mark.parametrize("e", [-L / 6, -0.02, 0.03, L / 6])
@pytest.mark.parametrize("a, s0, w", [(0.02, -0.03, 0.2), (-0.05, 0.1, 0.2), (0.0, 0.05, 0.2), (0.04, 0.05, -0.3)])
def test_closed_forms_with_a_linear_load_match_numerical_integration(a, s0, w, e):
    c = 12.0 * e / L ** 2
    assert track_forces(a, s0, N, w, MU, MU_T, L, c) == pytest.approx(numeric(a, s0, w, c=c), abs=2e-4)


def test_inverses_hold_with_a_linear_load():
    c = 12.0 * 0.035 / L ** 2
    for f in (-20.0, -3.0, 5.0, 25.0):
        a, _ = slip_length_for_force(f, -0.06, N, 0.2, MU, L, 0.0, 0.95, 40, c)
        assert track_forces(a, -0.06, N, 0.2, MU, MU_T, L, c)[0] == pytest.approx(f, abs=1e-8)
    s0 = s0_for_lateral_force(12.0, 0.02, -0.03, 50.0, 60.0, 0.2, MU_T, L, 0.0, 30, c, -c)
    total = (track_forces(0.02, s0, 50.0, 0.2, MU, MU_T, L, c)[1]
             + track_forces(-0.03, s0, 60.0, 0.2, MU, MU_T, L, -c)[1])
    assert total == pytest.approx(12.0, abs=1e-8)


def test_no_longitudinal_slip_gives_the_papers_lateral_force_and_turning_resistance():
    s0, w = 0.05, 0.2
    fx, fy, mz = track_forces(0.0, s0, N, w, MU, MU_T, L)
    assert fx == 0.0
    assert fy == pytest.approx(-2 * MU_T * s0 * N / L, rel=1e-12)  # paper: F_y = -2 sgn mu_t s0 N / l
    assert -mz == pytest.approx(MU_T * N * (L * L / 4 - s0 * s0) / L, rel=1e-12)  # paper: M_r


def test_large_slip_length_tends_to_full_longitudinal_friction():
    fx, fy, _ = track_forces(100.0, 0.0, N, 0.2, MU, MU_T, L)
    assert fx == pytest.approx(-MU * N, rel=1e-4)  # sliding lengthwise, a belt braking
    assert abs(fy) < 1e-3


@pytest.mark.parametrize("force", [-25.0, -5.0, 0.1, 10.0, 27.0])
@pytest.mark.parametrize("w", [0.2, -0.3])
def test_slip_length_inverts_the_force(force, w):
    a, sat = slip_length_for_force(force, 0.04, N, w, MU, L, iters=40)
    assert not sat
    assert track_forces(a, 0.04, N, w, MU, MU_T, L)[0] == pytest.approx(force, abs=1e-6)


def test_slip_length_converges_from_any_start_and_never_cycles():
    """Plain Newton on the signed slip length fell into a 2-cycle a = +-l/2 (F_x +-16 N where
    -6.5 N was asked) on the paper's circle, and the inner track's sprocket command jumped
    2.6 <-> 0.3 rad/s every tick; the bracketed Newton in ln|a| converges from any start."""
    mu, fn, s0, w = 19.42 / 0.95 / 35.9, 35.9, -0.0927, 0.206  # the case logged on the circle
    for a0 in (0.14, -0.14, 0.0, 1e-6, 5.0, -5.0, 1000.0, math.inf, math.nan):
        a, _ = slip_length_for_force(-6.517, s0, fn, w, mu, L, a0, 0.95, 60)
        assert track_forces(a, s0, fn, w, mu, mu, L)[0] == pytest.approx(-6.517, abs=1e-9), a0
    a, _ = slip_length_for_force(-6.517, s0, fn, w, mu, L, 0.14, 0.95, 4)  # the loop's budget
    a2, _ = slip_length_for_force(-6.517, s0, fn, w, mu, L, a, 0.95, 4)  # next tick, warm
    assert track_forces(a2, s0, fn, w, mu, mu, L)[0] == pytest.approx(-6.517, abs=1e-6)
    rng = np.random.default_rng(0)
    for _ in range(2000):
        fn, s0, w = rng.uniform(5, 80), rng.uniform(-L / 2, L / 2), rng.choice([-1, 1]) * rng.uniform(0.01, 1)
        f, a0 = rng.uniform(-0.95, 0.95) * MU * fn, rng.uniform(-1, 1) * rng.choice([0.0, 1e-3, 0.1, 1.0])
        a, _ = slip_length_for_force(f, s0, fn, w, MU, L, a0, 0.95, 40)
        assert track_forces(a, s0, fn, w, MU, MU_T, L)[0] == pytest.approx(f, abs=1e-9 * MU * fn)


def test_slip_length_saturates_beyond_the_friction_budget():
    a, sat = slip_length_for_force(40.0, 0.0, N, 0.2, MU, L, iters=60)
    assert sat
    assert track_forces(a, 0.0, N, 0.2, MU, MU_T, L)[0] == pytest.approx(0.95 * MU * N, rel=1e-4)


def test_s0_balances_the_lateral_force():
    for w, f in ((0.2, 20.0), (-0.2, -20.0), (0.2, -10.0)):
        s0 = s0_for_lateral_force(f, 0.02, -0.03, 50.0, 60.0, w, MU_T, L, iters=20)
        total = (track_forces(0.02, s0, 50.0, w, MU, MU_T, L)[1]
                 + track_forces(-0.03, s0, 60.0, w, MU, MU_T, L)[1])
        assert total == pytest.approx(f, abs=1e-6)
        assert abs(s0) < L / 2


def _skid_turn_in_python(mdl, psi, v, w, dp, f1, f2, s0, a1, a2, iters, newton):
    """RobotModel.skid_turn as it was written before turn_balance: the public functions one by
    one from Python, the seal's drag from RobotModel.seal_drag itself."""
    from companion import skid
    fn1, fn2 = (max(f, 0.0) for f in mdl.normal_loads(dp, psi))
    c1, c2 = mdl.load_gradients(psi, fn1, fn2)
    f_base = mdl.G * mdl.cos_g * math.cos(psi) + mdl.m * v * w
    for _ in range(iters):
        a1, _ = skid.slip_length_for_force(f1, s0, fn1, w, mdl.mu, mdl.l, a1, 0.95, newton, c1)
        a2, _ = skid.slip_length_for_force(f2, s0, fn2, w, mdl.mu, mdl.l, a2, 0.95, newton, c2)
        dy = mdl.seal_drag(dp, v, w, s0 * w)[1]
        s0 = skid.s0_for_lateral_force(f_base + dy, a1, a2, fn1, fn2, w, mdl.mu_t, mdl.l, s0, newton, c1, c2)
    _, fy1, mz1 = skid.track_forces(a1, s0, fn1, w, mdl.mu, mdl.mu_t, mdl.l, c1)
    _, fy2, mz2 = skid.track_forces(a2, s0, fn2, w, mdl.mu, mdl.mu_t, mdl.l, c2)
    return s0, a1, a2, fy1 + fy2, mz1 + mz2


@pytest.mark.parametrize("psi, v, w, f1, f2, iters, newton", [
    (0.3, 0.075, 0.2, 3.0, 5.0, 1, 3), (-2.0, 0.1, -0.4, -4.0, 9.0, 2, 8), (1.5, 0.0, 1.0, -6.0, 6.0, 2, 4),
    (3.0, 0.06, 0.16, 12.0, -2.0, 3, 8)])
def test_the_compiled_skid_turn_is_the_python_one_to_the_bit(psi, v, w, f1, f2, iters, newton):
    """turn_balance (one compiled call) gives what the five functions and seal_drag give called
    one by one from Python, to the bit: the loop and the seal's lateral drag written inside it
    are RobotModel's. (Those five are compiled too; compiled against plain Python is the
    subprocess test below.)"""
    from companion import skid
    from companion.model import RobotModel
    from companion.params import Params
    mdl = RobotModel(Params())
    s0 = mdl.s0_balance(psi, v, w, sum(mdl.normal_loads(1500.0, psi)))
    want = _skid_turn_in_python(mdl, psi, v, w, 1500.0, f1, f2, s0, 0.0, 0.0, iters, newton)
    assert mdl.skid_turn(psi, v, w, 1500.0, f1, f2, s0, 0.0, 0.0, iters, newton) == want
    assert mdl.skid_turn(psi, v, w, 1500.0, f1, f2, None, 0.0, 0.0, iters, newton) == want
    fn1, fn2 = (max(f, 0.0) for f in mdl.normal_loads(1500.0, psi))
    c1, c2 = mdl.load_gradients(psi, fn1, fn2)
    args = (f1, f2, s0, 0.0, 0.0, fn1, fn2, c1, c2, w, mdl.mu, mdl.mu_t, mdl.l, 0.95,
            mdl.G * mdl.cos_g * math.cos(psi) + mdl.m * v * w, v, mdl.seal_force(1500.0), mdl.mu_delta_t,
            mdl.seal_radius * w, iters, newton)
    assert getattr(skid.turn_balance, "py_func", skid.turn_balance)(*args) == want


def test_a_nan_load_makes_the_turn_nan_not_a_stale_shift():
    """A NaN pressure or heading (both loads NaN) gives NaN throughout, as the loop in Python
    did, not the clamped warm start as if the tracks carried nothing."""
    from companion.model import RobotModel
    from companion.params import Params
    assert math.isnan(s0_for_lateral_force(1.0, 0.0, 0.0, math.nan, 60.0, 0.2, MU_T, L, 0.0, 4))
    out = RobotModel(Params()).skid_turn(0.3, 0.07, 0.2, math.nan, 3.0, 5.0, 0.01, 0.0, 0.0, 1, 3)
    assert all(math.isnan(x) for x in out)


SKID_CASES = [(psi, v, w, f1, f2, s0, it, nt) for psi in (-2.5, -0.4, 0.3, 1.5, 3.0) for v in (0.0, 0.06, 0.1)
              for w in (-0.4, 0.2, 1.0) for f1, f2 in ((3.0, 5.0), (-4.0, 9.0), (12.0, -2.0))
              for s0, it, nt in ((None, 2, 8), (0.01, 1, 3))]


def skid_digest() -> list:
    """skid_turn over SKID_CASES, as the hex of each float (exact)."""
    from companion.model import RobotModel
    from companion.params import Params
    mdl = RobotModel(Params())
    return [[x.hex() for x in mdl.skid_turn(psi, v, w, 1500.0, f1, f2, s0, 0.0, 0.0, it, nt)]
            for psi, v, w, f1, f2, s0, it, nt in SKID_CASES]


@pytest.mark.process
def test_without_numba_the_skid_turn_gives_the_same_numbers():
    """numba is an extra (common/jit.py): a robot installed without it runs companion/skid.py
    as plain Python, which must give the compiled kernels' numbers to the bit."""
    from common.jit import HAVE_NUMBA
    from no_numba import call_without_numba
    if not HAVE_NUMBA:
        pytest.skip("compares the compiled kernels with their Python forms")
    assert call_without_numba("test_skid", "skid_digest") == skid_digest()
