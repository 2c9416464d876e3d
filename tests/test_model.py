"""Unit tests of companion/model.py against hand calculations with Table 2 numbers.

Every expected value below is written out as arithmetic on the literal numbers of
Table 2 (docs/model.md section 7) so that a wrong formula in model.py cannot make
its own test pass. Recurring hand values:

    G    = m g                  = 2.73 * 9.81                       = 26.7813 N
    Ap   = l1 l2                = 0.193 * 0.179                     = 0.034547 m^2
    seal = (l1 + l2) d + 4d^2/3 = 0.372 * 0.03 + 4 * 0.0009 / 3     = 0.01236 m^2
    k_s  = Ap / seal            = 0.034547 / 0.01236                = 2.79506...
    G H  = 26.7813 * 0.116                                          = 3.10663 N m
    m a  = 2.73 * 0.24 * 9.81                                       = 6.427512 N
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion import model as mdl
from companion import wong
from companion.model import RobotModel
from companion.wong import TRACTION_USE_MAX, slip_for_force, track_force, wong_ratio
from companion.params import Params

# --- Table 2 literals (deliberately not read from Params) ---------------------------------
m, Iz, l, B, H = 2.73, 0.0383, 0.28, 0.3, 0.116
l1, l2, d, r = 0.193, 0.179, 0.03, 0.027
mu, mu_d, mu_f, mu_t, mu_dt, K = 0.57, 0.28, 0.0263, 0.388, 0.224, 0.01
g = 9.81
G = 2.73 * 9.81                      # 26.7813
Ap = 0.193 * 0.179                   # 0.034547
SEAL = (0.193 + 0.179) * 0.03 + 4 * 0.03 ** 2 / 3   # 0.01236
KS_GEO = Ap / SEAL                   # 2.795065
MA = 2.73 * 0.24 * 9.81              # 6.427512
S45 = math.sqrt(0.5)
DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def geo() -> RobotModel:
    """Default parameters: geometric seal ratio."""
    return RobotModel(Params())


@pytest.fixture(scope="module")
def ks2() -> RobotModel:
    """Seal ratio 2 (as if the safety factor were the seal ratio): docs/model.md section 5 check values."""
    return RobotModel(Params(seal_ratio=2.0))


# ==========================================================================================
# Section 2: adsorption
# ==========================================================================================
def test_hand_constants():
    assert G == pytest.approx(26.7813, abs=1e-12)
    assert Ap == pytest.approx(0.034547, abs=1e-12)
    assert SEAL == pytest.approx(0.01236, abs=1e-12)
    assert KS_GEO == pytest.approx(2.795065, abs=1e-6)


def test_geometric_seal_ratio(geo):
    # k_s = Ap / ((l1 + l2) d + 4 d^2 / 3) = 0.034547 / 0.01236 = 2.7951
    assert geo.k_s == pytest.approx(0.034547 / 0.01236, rel=1e-12)
    assert geo.k_s == pytest.approx(2.795, abs=5e-4)
    # F_delta ~= 0.358 Fp (docs/model.md section 2)
    assert 1.0 / geo.k_s == pytest.approx(0.3578, abs=1e-4)


def test_seal_ratio_parameter_overrides_geometry(ks2):
    assert ks2.k_s == 2.0


def test_seal_ratio_without_edge_is_infinite():
    assert RobotModel(Params(d=0.0)).k_s == math.inf
    assert RobotModel(Params(d=0.0)).seal_force(2000.0) == 0.0


def test_adsorption_forces_by_hand(geo):
    dp = 3000.0
    fp = 3000.0 * 0.034547                      # 103.641 N
    fd = 3000.0 * 0.01236                       # 37.08 N: dp times the seal integral
    assert fp == pytest.approx(103.641, abs=1e-9)
    assert geo.chamber_force(dp) == pytest.approx(103.641, rel=1e-12)
    assert geo.seal_force(dp) == pytest.approx(37.08, rel=1e-12)
    assert geo.adsorption(dp) == pytest.approx(103.641 + 37.08, rel=1e-12)
    assert geo.adsorption(0.0) == 0.0


def test_adsorption_with_ks2(ks2):
    assert ks2.seal_force(3000.0) == pytest.approx(103.641 / 2, rel=1e-12)
    assert ks2.adsorption(3000.0) == pytest.approx(1.5 * 103.641, rel=1e-12)


# --- normal loads -------------------------------------------------------------------------
def test_normal_loads_sideways_by_hand(geo):
    # psi = 0 heads +X: the left track (y = +B/2) is the upper one and the lighter.
    dp = 2000.0
    fp = 2000.0 * 0.034547                      # 69.094 N
    tip = 26.7813 * 0.116 / 0.3                  # G H cos(0) cos(0) / B = 10.35544 N
    fn1, fn2 = geo.normal_loads(dp, 0.0)
    assert fn1 == pytest.approx(69.094 / 2 - 10.355436, abs=1e-5)   # 24.191564
    assert fn2 == pytest.approx(69.094 / 2 + 10.355436, abs=1e-5)   # 44.902436
    assert fn1 == pytest.approx(fp / 2 - tip, rel=1e-12)
    assert fn2 - fn1 == pytest.approx(2 * 26.7813 * 0.116 / 0.3, rel=1e-12)
    assert fn1 + fn2 == pytest.approx(fp, rel=1e-12)


def test_normal_loads_other_sideways_heading(geo):
    # psi = 180 deg heads -X: now the left track is the lower one, heavier.
    fn1, fn2 = geo.normal_loads(2000.0, math.pi)
    assert fn1 - fn2 == pytest.approx(2 * 26.7813 * 0.116 / 0.3, rel=1e-9)


@pytest.mark.parametrize("psi_deg", [90.0, -90.0])
def test_normal_loads_equal_heading_up_or_down(geo, psi_deg):
    fn1, fn2 = geo.normal_loads(2000.0, psi_deg * DEG)
    assert fn1 == pytest.approx(fn2, abs=1e-12)
    assert fn1 == pytest.approx(2000.0 * 0.034547 / 2, rel=1e-12)


@pytest.mark.parametrize("gamma_deg", [-90.0, -30.0, 0.0, 20.0, 45.0, 90.0])
@pytest.mark.parametrize("psi_deg", [0.0, 37.0, 123.0, 270.0])
def test_normal_load_sum(geo, gamma_deg, psi_deg):
    gam = gamma_deg * DEG
    fn1, fn2 = geo.normal_loads(2500.0, psi_deg * DEG, gam)
    assert fn1 + fn2 == pytest.approx(2500.0 * 0.034547 - 26.7813 * math.sin(gam), abs=1e-9)


def test_normal_loads_ceiling_and_floor(geo):
    # Ceiling: gravity pulls the robot off the wall, no in-plane part, so no tipping split.
    fn1, fn2 = geo.normal_loads(2000.0, 0.0, math.pi / 2)
    assert fn1 == pytest.approx(fn2, abs=1e-9)
    assert fn1 + fn2 == pytest.approx(69.094 - 26.7813, abs=1e-9)
    # Floor: gravity presses it on.
    fn1, fn2 = geo.normal_loads(2000.0, 0.0, -math.pi / 2)
    assert fn1 == pytest.approx(fn2, abs=1e-9)
    assert fn1 + fn2 == pytest.approx(69.094 + 26.7813, abs=1e-9)
    # Ceiling with too little pressure: the robot falls off (sum <= 0).
    dp_fall = 26.7813 / 0.034547                 # 775.2 Pa holds exactly G
    fn1, fn2 = geo.normal_loads(0.99 * dp_fall, 0.3, math.pi / 2)
    assert fn1 + fn2 < 0.0


def test_normal_loads_tipping_sign(geo):
    # Below 2 G H / (B Ap) = 599.5 Pa the upper track lifts off heading sideways.
    dp_tip = 2 * 26.7813 * 0.116 / (0.3 * 0.034547)
    assert dp_tip == pytest.approx(599.50, abs=0.01)
    fn1, fn2 = geo.normal_loads(dp_tip, 0.0)
    assert fn1 == pytest.approx(0.0, abs=1e-9)
    assert geo.normal_loads(0.95 * dp_tip, 0.0)[0] < 0.0 < geo.normal_loads(0.95 * dp_tip, 0.0)[1]


def test_normal_loads_default_gamma_is_the_models(geo):
    inc = RobotModel(Params(gamma_deg=30.0))
    assert inc.normal_loads(2000.0, 0.4) == pytest.approx(geo.normal_loads(2000.0, 0.4, 30 * DEG))


# ==========================================================================================
# Section 3: Wong's law and its inverse
# ==========================================================================================
def test_wong_value_at_005_by_hand():
    # x = |i| l / K = 0.05 * 0.28 / 0.01 = 1.4
    # g = 1 - (1 - e^-1.4) / 1.4 = 1 - (1 - 0.2465970) / 1.4 = 1 - 0.5381450 = 0.4618550
    # F = mu F_N g = 0.57 * 50 * 0.4618550 = 13.16287 N
    assert math.exp(-1.4) == pytest.approx(0.2465970, abs=1e-7)
    assert wong_ratio(1.4) == pytest.approx(0.4618550, abs=1e-7)
    assert track_force(0.05, 50.0, mu, l, K) == pytest.approx(13.16287, abs=1e-5)
    assert track_force(-0.05, 50.0, mu, l, K) == pytest.approx(-13.16287, abs=1e-5)


@pytest.mark.parametrize("i", [1e-7, 1e-6, 1e-5, 1e-4])
def test_wong_small_slip_limit(i):
    # F -> mu F_N i l / (2K); series g(x) = x/2 - x^2/6 + x^3/24 - ..., i.e.
    # g / (x/2) = 1 - x/3 + x^2/12 - ...
    lin = 0.57 * 50.0 * i * 0.28 / (2 * 0.01)
    x = i * 0.28 / 0.01
    assert track_force(i, 50.0, mu, l, K) == pytest.approx(lin * (1 - x / 3 + x * x / 12), rel=1e-9)
    assert track_force(i, 50.0, mu, l, K) == pytest.approx(lin, rel=x)


def test_wong_series_branch_is_continuous():
    # model.wong_ratio switches to the series below x = 1e-4. Reference: the cancellation-free
    # form 1 + expm1(-x)/x. Above the switch the model's 1 - (1 - e^-x)/x loses digits
    # (about 1e-16 / x absolute), so allow 1e-11 absolute (relative 2e-7 at x = 1e-4).
    for x in (1e-4 * (1 - 1e-9), 1e-4 * (1 + 1e-9), 3e-4, 1e-3, 1e-2):
        assert wong_ratio(x) == pytest.approx(1 + math.expm1(-x) / x, abs=1e-11)
    lo, hi = wong_ratio(1e-4 * (1 - 1e-9)), wong_ratio(1e-4 * (1 + 1e-9))
    assert abs(hi - lo) < 1e-11
    assert wong_ratio(0.0) == 0.0


@pytest.mark.parametrize("i", [1.0, 10.0, 100.0])
def test_wong_large_slip_limit(i):
    # 1 - K/(i l)(1 - e^{-i l/K}) -> 1 - K / (i l) -> 1
    f = track_force(i, 50.0, mu, l, K)
    assert f / (0.57 * 50.0) == pytest.approx(1 - 0.01 / (i * 0.28), abs=1e-12)
    assert track_force(-i, 50.0, mu, l, K) == -f
    assert f < 0.57 * 50.0


@pytest.mark.parametrize("i", [0.001, 0.03, 0.3, 0.9])
def test_wong_odd_symmetry(i):
    assert track_force(-i, 42.0, mu, l, K) == -track_force(i, 42.0, mu, l, K)


def test_wong_braking_does_not_explode():
    # The i (not |i|) form gives f(-0.3) = 1 - (1/-8.4)(1 - e^8.4) ~= -528.3 (mu F_N): the
    # sign form mirrors the driving value instead.
    naive = 1 - (0.01 / (-0.3 * 0.28)) * (1 - math.exp(0.3 * 0.28 / 0.01))
    assert naive == pytest.approx(-528.3, abs=0.1)
    x = 0.3 * 0.28 / 0.01                         # 8.4
    mirrored = -(1 - (1 - math.exp(-x)) / x)      # -0.880979
    assert track_force(-0.3, 1.0, 1.0, l, K) == pytest.approx(mirrored, abs=1e-12)
    assert mirrored == pytest.approx(-0.880979, abs=1e-6)


def test_wong_monotone_and_bounded():
    ii = np.linspace(-2, 2, 801)
    f = np.array([track_force(float(i), 30.0, mu, l, K) for i in ii])
    assert np.all(np.diff(f) > 0)
    assert np.all(np.abs(f) < 0.57 * 30.0)


def test_track_force_lifted_track():
    assert track_force(0.3, 0.0, mu, l, K) == 0.0
    assert track_force(0.3, -5.0, mu, l, K) == 0.0


@pytest.mark.parametrize("fn", [5.0, 40.0, 120.0])
def test_slip_for_force_inverts_track_force(fn):
    cap = 0.57 * fn
    for share in np.concatenate([np.linspace(-0.949, 0.949, 61), [1e-9, -1e-9, 1e-6, 5e-5, 0.0]]):
        f = float(share) * cap
        i, sat = slip_for_force(f, fn, mu, l, K)
        assert not sat
        assert track_force(i, fn, mu, l, K) == pytest.approx(f, abs=1e-9)
        assert math.copysign(1.0, i) == math.copysign(1.0, f) or f == 0.0


def test_slip_for_force_by_hand():
    # Inverse of test_wong_value_at_005_by_hand.
    i, sat = slip_for_force(13.162867, 50.0, mu, l, K)
    assert i == pytest.approx(0.05, abs=1e-7)
    assert not sat


def test_slip_for_force_saturation():
    fn = 40.0
    cap = 0.57 * 40.0                               # 22.8 N
    # At the limit: not saturated.
    i, sat = slip_for_force(TRACTION_USE_MAX * cap * (1 - 1e-12), fn, mu, l, K)
    assert not sat
    # Beyond: limited to 0.95 mu F_N, flagged. 0.95 needs x ~= 20, i = 20 K / l = 0.714.
    for f in (0.96 * cap, cap, 5 * cap):
        i, sat = slip_for_force(f, fn, mu, l, K)
        assert sat
        assert track_force(i, fn, mu, l, K) == pytest.approx(0.95 * cap, rel=1e-10)
        assert i == pytest.approx(20 * 0.01 / 0.28, rel=1e-6)   # 1 - (1-e^-20)/20 = 0.95 + 1e-10
        i_neg, sat_neg = slip_for_force(-f, fn, mu, l, K)
        assert sat_neg and i_neg == -i


def test_slip_for_force_lifted_track():
    assert slip_for_force(0.0, 0.0, mu, l, K) == (0.0, False)
    assert slip_for_force(3.0, 0.0, mu, l, K) == (0.0, True)
    assert slip_for_force(-3.0, -1.0, mu, l, K) == (0.0, True)


def test_wong_ratio_inverse_edges():
    assert wong.wong_ratio_inverse(0.0) == 0.0
    assert wong.wong_ratio_inverse(-0.1) == 0.0
    assert wong.wong_ratio_inverse(1.0) == math.inf
    for gg in (1e-8, 0.3, 0.9, 0.999):
        assert wong_ratio(wong.wong_ratio_inverse(gg)) == pytest.approx(gg, abs=1e-13)


def test_model_methods_wrap_the_functions(geo):
    assert geo.track_force(0.05, 50.0) == pytest.approx(13.16287, abs=1e-5)
    assert geo.slip_for_force(13.162867, 50.0)[0] == pytest.approx(0.05, abs=1e-7)


# --- resistances -------------------------------------------------------------------------
def test_rolling_resistance(geo):
    assert geo.rolling_resistance(50.0) == pytest.approx(0.0263 * 50.0, rel=1e-12)  # 1.315 N
    assert geo.rolling_resistance(-3.0) == 0.0


def test_lateral_resistance_by_hand(geo):
    # F_y = -2 sign(psi_dot) mu_t s0 (F_N1 + F_N2) / l
    #     = -2 * 1 * 0.388 * (-0.05) * 100 / 0.28 = 3.88 / 0.28 = 13.857143 N
    assert geo.lateral_resistance(-0.05, 0.2, 100.0) == pytest.approx(13.857143, abs=1e-6)
    assert geo.lateral_resistance(-0.05, -0.2, 100.0) == pytest.approx(-13.857143, abs=1e-6)
    assert geo.lateral_resistance(0.05, 0.2, 100.0) == pytest.approx(-13.857143, abs=1e-6)
    assert geo.lateral_resistance(-0.05, 0.0, 100.0) == 0.0
    # Whole track sliding sideways (s0 = l/2): full Coulomb friction mu_t F_N.
    assert geo.lateral_resistance(-0.14, 1.0, 100.0) == pytest.approx(0.388 * 100.0, rel=1e-12)


def test_lateral_resistance_from_contact_integral(geo):
    # Integrate the Coulomb law: lateral velocity of the contact point at x is
    # psi_dot (s0 + x); friction per length -mu_t F_N / l sign(psi_dot (s0 + x)).
    s0, pd, fn = -0.05, 0.2, 100.0
    x = (np.arange(200000) + 0.5) / 200000 * 0.28 - 0.14
    f = -0.388 * fn / 0.28 * np.sign(pd * (s0 + x)) * (0.28 / 200000)
    fy = f.sum()
    mz = (x * f).sum()        # moment of the friction about the centre (acts against the turn)
    assert geo.lateral_resistance(s0, pd, fn) == pytest.approx(fy, rel=1e-4)
    assert geo.turning_resistance(s0, pd, fn) == pytest.approx(-mz, rel=1e-4)


def test_turning_resistance_by_hand(geo):
    # M_r = sign(psi_dot) mu_t (F_N1 + F_N2) (l^2/4 - s0^2) / l
    #     = 0.388 * 100 * (0.0196 - 0.0025) / 0.28 = 0.66348 / 0.28 = 2.369571 N m
    assert geo.turning_resistance(-0.05, 0.2, 100.0) == pytest.approx(2.369571, abs=1e-6)
    assert geo.turning_resistance(0.05, 0.2, 100.0) == pytest.approx(2.369571, abs=1e-6)
    assert geo.turning_resistance(-0.05, -0.2, 100.0) == pytest.approx(-2.369571, abs=1e-6)
    # s0 = 0: mu_t F_N l / 4 = 0.388 * 100 * 0.07 = 2.716
    assert geo.turning_resistance(0.0, 1.0, 100.0) == pytest.approx(2.716, abs=1e-9)
    # s0 = l/2: nothing left to resist the turn.
    assert geo.turning_resistance(0.14, 1.0, 100.0) == pytest.approx(0.0, abs=1e-12)
    assert geo.turning_resistance(0.0, 0.0, 100.0) == 0.0


# --- s0 from the lateral balance ------------------------------------------------------------
def _fn_setpoint_sideways(ks: float) -> float:
    """F_N1 + F_N2 heading sideways at the set-point Ks dp_min(0) = 2 * steering condition."""
    dpmin = 26.7813 / ((0.388 + 0.224 / ks) * 0.034547)
    return 2.0 * dpmin * 0.034547


def test_s0_sideways_at_setpoint_by_hand(geo, ks2):
    # Geometric k_s: dp_min(0) = 1655.94 Pa, set-point 3311.88 Pa, F_N sum 114.416 N,
    # s0 = -G l tanh(pd/0.05) / (2 mu_t F_N) = -26.7813 * 0.28 / (0.776 * 114.416) = -0.08446 m
    fn = _fn_setpoint_sideways(KS_GEO)
    assert fn == pytest.approx(114.416, abs=1e-3)
    pd = 0.2                                     # circle scenario yaw rate
    s0 = geo.s0_balance(0.0, 0.0, pd, fn)
    assert s0 == pytest.approx(-26.7813 * 0.28 * math.tanh(0.2 / 0.05) / (2 * 0.388 * fn), rel=1e-12)
    assert s0 == pytest.approx(-0.08440, abs=1e-4)
    assert 0.06 <= abs(s0) <= 0.09              # docs/model.md section 3
    # k_s = 2: set-point 3100.85 Pa, F_N 107.126 N, s0 = -0.0901 m (the top of "about 0.06-0.09")
    fn2 = _fn_setpoint_sideways(2.0)
    s0_2 = ks2.s0_balance(0.0, 0.0, pd, fn2)
    assert s0_2 == pytest.approx(-0.0901, abs=2e-4)
    assert abs(s0_2) < 0.14


def test_s0_includes_centripetal_term(geo):
    fn, v, pd = 114.416, 0.075, 0.2
    expect = -(26.7813 + 2.73 * 0.075 * 0.2) * 0.28 * math.tanh(4.0) / (2 * 0.388 * fn)
    assert geo.s0_balance(0.0, v, pd, fn) == pytest.approx(expect, rel=1e-12)


def test_s0_balances_lateral_force(geo):
    # With tanh(pd/reg) ~= 1, F_y(s0) equals the lateral load G cos(psi) + m v pd.
    fn, v, pd, psi = 100.0, 0.05, 2.0, 0.5
    s0 = geo.s0_balance(psi, v, pd, fn)
    assert geo.lateral_resistance(s0, pd, fn) == pytest.approx(
        26.7813 * math.cos(0.5) + 2.73 * 0.05 * 2.0, rel=1e-8)


def test_s0_flips_with_psi_dot(geo):
    fn = 114.416
    for pd in (0.01, 0.2, 1.0):
        a, b = geo.s0_balance(0.0, 0.0, pd, fn), geo.s0_balance(0.0, 0.0, -pd, fn)
        assert a == pytest.approx(-b, rel=1e-12)
        assert a < 0.0 < b


def test_s0_regularised_to_zero(geo):
    fn = 114.416
    vals = [abs(geo.s0_balance(0.0, 0.0, pd, fn)) for pd in (0.05, 5e-3, 5e-4, 5e-6)]
    assert vals == sorted(vals, reverse=True)
    assert geo.s0_balance(0.0, 0.0, 0.0, fn) == 0.0
    # near 0: s0 ~ -G l (pd / reg) / (2 mu_t F_N), linear in psi_dot, so s0_dot stays bounded
    assert geo.s0_balance(0.0, 0.0, 5e-6, fn) == pytest.approx(
        -26.7813 * 0.28 * (5e-6 / 0.05) / (2 * 0.388 * fn), rel=1e-8)


def test_s0_clipped_to_half_length(geo):
    assert geo.s0_balance(0.0, 0.0, 1.0, 5.0) == pytest.approx(-0.14, abs=1e-15)
    assert geo.s0_balance(0.0, 0.0, -1.0, 5.0) == pytest.approx(0.14, abs=1e-15)
    assert geo.s0_balance(0.0, 0.0, 1.0, 0.0) == 0.0
    assert geo.s0_balance(0.0, 0.0, 1.0, -3.0) == 0.0


def test_s0_zero_heading_up_not_turning_fast(geo):
    # Heading up, no lateral gravity: only the centripetal term.
    assert geo.s0_balance(math.pi / 2, 0.0, 0.5, 100.0) == pytest.approx(0.0, abs=1e-15)


# --- seal drag -----------------------------------------------------------------------------
def test_rect_mean_radius_closed_form():
    # Mean distance from the centre over the perimeter of an a x b rectangle: a side of
    # length a at distance h = b/2 contributes [ (a/2) sqrt(a^2/4 + h^2) + h^2 asinh(a/2h) ].
    def side(a, h):
        return (a / 2) * math.sqrt(a * a / 4 + h * h) + h * h * math.asinh(a / (2 * h))
    a, b = 0.193 + 0.03, 0.179 + 0.03
    exact = 2 * (side(a, b / 2) + side(b, a / 2)) / (2 * (a + b))
    assert mdl._rect_mean_radius(a, b) == pytest.approx(exact, rel=1e-6)
    # square: h (sqrt 2 + ln(1 + sqrt 2)) / 2 with h = a/2
    assert mdl._rect_mean_radius(0.2, 0.2) == pytest.approx(0.1 * (math.sqrt(2) + math.log(1 + math.sqrt(2))) / 2,
                                                            rel=1e-6)


def test_seal_drag_limits(geo):
    dp = 3000.0
    fnq = 3000.0 * 0.01236                       # 37.08 N
    # Pure translation: full mu_delta F_Nq against the motion (1 mm/s regularisation).
    dx, dy, ms = geo.seal_drag(dp, 0.05, 0.0)
    assert dx == pytest.approx(0.28 * 37.08, rel=1e-3) and ms == 0.0 and dy == 0.0
    assert geo.seal_drag(dp, -0.05, 0.0)[0] == pytest.approx(-0.28 * 37.08, rel=1e-3)
    # Pure rotation: mu_delta_t F_Nq times the ring's mean radius.
    R = geo.seal_radius
    dx, dy, ms = geo.seal_drag(dp, 0.0, 1.0)
    assert dx == 0.0 and dy == 0.0
    assert ms == pytest.approx(0.224 * fnq * R, rel=1e-3)
    assert geo.seal_drag(dp, 0.0, -1.0)[2] == -ms
    # Pure sideways slide: full mu_delta_t F_Nq against it.
    assert geo.seal_drag(dp, 0.0, 0.0, 0.05)[1] == pytest.approx(0.224 * 37.08, rel=1e-3)


# docs/model.md section 4: S_bar[1] = s0 D_y + M_seal, the seal's lateral friction acting through s0.
def test_seal_moment_depends_on_s0(geo):
    s_centre = geo.reduced_dynamics(0.0, 0.0, 0.2, 0.0, 0.0, 3312.0).S[1]
    s_shift = geo.reduced_dynamics(0.0, 0.0, 0.2, -0.085, 0.0, 3312.0).S[1]
    assert s_shift > 1.05 * s_centre


# ==========================================================================================
# Section 4: reduced dynamics
# ==========================================================================================
PSI, V, PD, S0, S0D, DP = 30 * DEG, 0.05, 0.3, -0.05, 0.02, 3000.0


def test_reduced_dynamics_entries_by_hand(geo):
    rd = geo.reduced_dynamics(PSI, V, PD, S0, S0D, DP)
    # M_bar = [[m, 0], [0, m s0^2 + Iz]] = [[2.73, 0], [0, 2.73*0.0025 + 0.0383 = 0.045125]]
    assert rd.M[0] == pytest.approx((2.73, 0.0), abs=1e-15)
    assert rd.M[1] == pytest.approx((0.0, 0.045125), abs=1e-12)
    # C_bar = [[0, -m s0 pd], [m s0 pd, m s0 s0_dot]]
    #       = [[0, 2.73*0.05*0.3 = 0.04095], [-0.04095, -2.73*0.05*0.02 = -0.00273]]
    assert rd.C[0] == pytest.approx((0.0, 0.04095), abs=1e-12)
    assert rd.C[1] == pytest.approx((-0.04095, -0.00273), abs=1e-12)
    # G_bar = [G cos(g) sin(psi), s0 G cos(g) cos(psi)] = [13.39065, -0.05*26.7813*0.8660254]
    assert rd.G == pytest.approx((13.39065, -1.1596648), abs=1e-6)
    # B_bar = [[1, 1], [-B/2, B/2]]
    assert rd.B == ((1.0, 1.0), (-0.15, 0.15))
    # Loads: half = 1500 * 0.034547 = 51.8205, tip = 3.1066308 * 0.8660254 / 0.3 = 8.968071
    half, tip = 1500 * 0.034547, 26.7813 * 0.116 * math.cos(PSI) / 0.3
    assert tip == pytest.approx(8.968071, abs=1e-6)
    fn1, fn2 = half - tip, half + tip            # 42.852429, 60.788571
    # F1_bar = [0, M_r - s0 F_y] with the tanh(pd/0.05) = tanh(6) regularised sign
    reg = math.tanh(6.0)
    fy = -2 * reg * 0.388 * (-0.05) * 103.641 / 0.28          # 14.36168 reg
    mr = reg * 0.388 * 103.641 * (0.0196 - 0.0025) / 0.28     # 2.455848 reg
    assert fy == pytest.approx(14.36168, abs=1e-3)
    assert mr == pytest.approx(2.45583, abs=1e-3)
    assert rd.F1[0] == 0.0
    assert rd.F1[1] == pytest.approx(mr + 0.05 * fy, rel=1e-9)   # 3.17389
    # F2_bar = [R1 + R2, (R2 - R1) B/2]; track speeds 0.05 -/+ 0.15*0.3 = 0.005, 0.095 m/s
    r1 = 0.0263 * fn1 * math.tanh(0.005 / 1e-3)
    r2 = 0.0263 * fn2 * math.tanh(0.095 / 1e-3)
    assert rd.F2 == pytest.approx((r1 + r2, (r2 - r1) * 0.15), rel=1e-9)
    assert rd.F2[0] == pytest.approx(0.0263 * 103.641, rel=2e-4)


def _J(psi: float, s0: float) -> np.ndarray:
    return np.array([[math.cos(psi), -s0 * math.sin(psi)],
                     [math.sin(psi), s0 * math.cos(psi)],
                     [0.0, 1.0]])


@pytest.mark.parametrize("psi,pd,s0,s0d", [(PSI, PD, S0, S0D), (2.1, -0.7, 0.08, -0.3), (-0.4, 1.3, -0.12, 0.5)])
def test_reduced_dynamics_derivation(geo, psi, pd, s0, s0d):
    Mq = np.diag([2.73, 2.73, 0.0383])
    J = _J(psi, s0)
    h = 1e-6
    Jdot = (_J(psi + pd * h, s0 + s0d * h) - _J(psi - pd * h, s0 - s0d * h)) / (2 * h)
    rd = geo.reduced_dynamics(psi, 0.05, pd, s0, s0d, DP)
    assert np.allclose(J.T @ Mq @ J, np.array(rd.M), atol=1e-12)
    assert np.allclose(J.T @ Mq @ Jdot, np.array(rd.C), atol=1e-8)
    Gq = np.array([0.0, 26.7813, 0.0])       # gamma = 0
    assert np.allclose(J.T @ Gq, np.array(rd.G), atol=1e-9)
    # The constraint vy = s0 psi_dot (A q_dot = 0) is annihilated by J^T.
    A = np.array([-math.sin(psi), math.cos(psi), -s0])
    assert np.allclose(J.T @ A, 0.0, atol=1e-15)


def test_reduced_dynamics_gravity_inclined():
    inc = RobotModel(Params(gamma_deg=45.0))
    rd = inc.reduced_dynamics(PSI, V, PD, S0, S0D, DP)
    gc = 26.7813 * S45                           # 18.93724
    assert rd.G == pytest.approx((gc * 0.5, -0.05 * gc * math.cos(PSI)), rel=1e-9)


def test_reduced_dynamics_projects_world_newton(geo):
    """J^T (world forces) = B_bar tau - F1_bar - F2_bar - G_bar - S_bar with the forces built
    by hand: tracks along body x at y = +-B/2, lateral friction F_y along body y, turning and
    seal moments, gravity -G cos(gamma) Y, seal drag along -x."""
    psi, v, pd, s0, s0d = PSI, V, PD, S0, S0D
    tau = np.array([7.0, 9.0])
    rd = geo.reduced_dynamics(psi, v, pd, s0, s0d, DP)
    fn1, fn2 = geo.normal_loads(DP, psi)
    reg = math.tanh(pd / 0.05)
    fy = -2 * reg * 0.388 * s0 * (fn1 + fn2) / 0.28
    mr = reg * 0.388 * (fn1 + fn2) * (0.28 ** 2 / 4 - s0 ** 2) / 0.28
    R1 = 0.0263 * fn1 * math.tanh((v - 0.15 * pd) / 1e-3)
    R2 = 0.0263 * fn2 * math.tanh((v + 0.15 * pd) / 1e-3)
    dx, dy, mseal = geo.seal_drag(DP, v, pd, s0 * pd)
    fy = fy - dy  # the seal's lateral friction joins the tracks' lateral force
    c, s = math.cos(psi), math.sin(psi)
    fx_body = tau[0] + tau[1] - R1 - R2 - dx
    mz = 0.15 * (tau[1] - R2 - tau[0] + R1) - mr - mseal
    Q = np.array([fx_body * c - fy * s, fx_body * s + fy * c - 26.7813, mz])
    lhs = _J(psi, s0).T @ Q
    rhs = np.array(rd.B) @ tau - np.array(rd.F1) - np.array(rd.F2) - np.array(rd.G) - np.array(rd.S)
    assert np.allclose(lhs, rhs, atol=1e-9)


def test_reduced_dynamics_lifted_track_carries_nothing(geo):
    # dp below 599.5 Pa heading sideways: F_N1 < 0 is clipped, no negative resistance.
    rd = geo.reduced_dynamics(0.0, 0.05, 0.0, 0.0, 0.0, 400.0)
    fn2 = 200 * 0.034547 + 26.7813 * 0.116 / 0.3
    assert rd.F2[0] == pytest.approx(0.0263 * fn2 * math.tanh(50.0), rel=1e-12)


# ==========================================================================================
# Section 5: minimum safe pressure
# ==========================================================================================
# Hand denominators (Pa^-1 scale: times Ap)
DEN_STEER_2 = (0.388 + 0.224 / 2) * 0.034547          # 0.0172735
DEN_TRAC_2 = (0.57 - 0.0263 - 0.28 / 2) * 0.034547    # 0.4037 Ap = 0.013946624
DEN_BRAKE_2 = (0.57 + 0.0263 + 0.28 / 2) * 0.034547   # 0.7363 Ap = 0.025436956
DEN_SLIP_2 = (0.57 + 0.28 / 2) * 0.034547             # 0.71 Ap
TIP_LONG = 6 * (5 - 1) / ((5 + 1) * 0.28) * 26.7813 * 0.116   # 14.285714 * 3.1066308 = 44.38044


def test_dp_min_ks2_check_values(ks2):
    c0 = ks2.dp_min_conditions(0.0)
    # sideways: steering G / (0.5 Ap) = 26.7813 / 0.0172735 = 1550.43
    assert 26.7813 / DEN_STEER_2 == pytest.approx(1550.43, abs=0.01)
    assert c0["steering"] == pytest.approx(1550.43, abs=0.01)
    assert ks2.dp_min(0.0) == pytest.approx(1550, abs=0.5)
    assert max(c0, key=c0.get) == "steering"
    # 45 deg up: traction (m a + G sin 45) / (0.4037 Ap) = (6.427512 + 18.93724) / 0.0139466 = 1818.70
    assert (MA + 26.7813 * S45) / DEN_TRAC_2 == pytest.approx(1818.70, abs=0.01)
    assert ks2.dp_min(45 * DEG) == pytest.approx(1819, abs=0.5)
    assert ks2.dp_min_conditions(45 * DEG)["traction"] == pytest.approx((MA + 26.7813 * S45) / DEN_TRAC_2, rel=1e-12)
    # heading up: (6.427512 + 26.7813) / 0.0139466 = 2381.14
    assert ks2.dp_min(90 * DEG) == pytest.approx((MA + 26.7813) / DEN_TRAC_2, rel=1e-12)
    assert ks2.dp_min(90 * DEG) == pytest.approx(2381, abs=0.5)
    # heading down: braking (6.427512 + 26.7813) / (0.7363 Ap) = 1305.53; tipping 44.38044/Ap = 1284.64
    cd = ks2.dp_min_conditions(-90 * DEG)
    assert cd["braking"] == pytest.approx((MA + 26.7813) / DEN_BRAKE_2, rel=1e-12)
    assert ks2.dp_min(-90 * DEG) == pytest.approx(1306, abs=0.5)
    assert max(cd, key=cd.get) == "braking"
    assert cd["tipping"] == pytest.approx(TIP_LONG / 0.034547, rel=1e-12)
    assert cd["tipping"] == pytest.approx(1284.6, abs=0.05)
    # slip (independent of psi): G / (0.71 Ap) = 1091.85
    assert c0["slip"] == pytest.approx(26.7813 / DEN_SLIP_2, rel=1e-12)
    assert c0["slip"] == pytest.approx(1091.85, abs=0.01)


def test_dp_min_geometric_ks_by_hand(geo):
    ks = 0.034547 / 0.01236                       # 2.795065
    mud, mudt = 0.28 / ks, 0.224 / ks             # 0.100177, 0.080141
    assert mud == pytest.approx(0.100177, abs=1e-6)
    steer = 26.7813 / ((0.388 + mudt) * 0.034547)               # 1655.94
    trac45 = (MA + 26.7813 * S45) / ((0.57 - 0.0263 - mud) * 0.034547)   # 1655.40
    trac90 = (MA + 26.7813) / ((0.57 - 0.0263 - mud) * 0.034547)        # 2167.34
    brake = (MA + 26.7813) / ((0.57 + 0.0263 + mud) * 0.034547)        # 1380.18
    assert (steer, trac45, trac90, brake) == pytest.approx((1655.94, 1655.40, 2167.34, 1380.18), abs=0.01)
    assert geo.dp_min(0.0) == pytest.approx(steer, abs=0.5)
    assert geo.dp_min(45 * DEG) == pytest.approx(trac45, abs=0.5)
    assert geo.dp_min(90 * DEG) == pytest.approx(trac90, abs=0.5)
    assert geo.dp_min(-90 * DEG) == pytest.approx(brake, abs=0.5)
    # At 45 deg up traction and steering nearly tie: steering there = G cos45 / ((0.388 + mudt) Ap) = 1170.9
    c45 = geo.dp_min_conditions(45 * DEG)
    assert c45["steering"] == pytest.approx(26.7813 * S45 / ((0.388 + mudt) * 0.034547), rel=1e-12)
    assert c45["tipping"] == pytest.approx((2 * 26.7813 * 0.116 * S45 / 0.3 + TIP_LONG * S45) / 0.034547, rel=1e-12)


def test_dp_min_per_track_by_hand(ks2):
    # X = 2 G H cos(psi) / B; 45 deg: 2 * 3.1066308 * 0.7071068 / 0.3 = 14.644798
    x45 = 2 * 26.7813 * 0.116 * S45 / 0.3
    assert x45 == pytest.approx(14.644798, abs=1e-6)
    want = (MA + 26.7813 * S45 + (0.57 - 0.0263) * x45) / DEN_TRAC_2   # 33.32733 / 0.0139466 = 2389.62
    assert want == pytest.approx(2389.62, abs=0.01)
    assert ks2.dp_min(45 * DEG, form="per_track") == pytest.approx(want, abs=0.5)
    assert ks2.dp_min(45 * DEG, form="per_track") == pytest.approx(2390, abs=0.5)   # "about 2.39 kPa"
    # Peak: d/dpsi [G sin psi + (mu - mu_f) 2 G H cos psi / B] = 0 -> tan psi = B / ((mu - mu_f) 2 H)
    k = (0.57 - 0.0263) * 2 * 0.116 / 0.3             # 0.420459
    psi_pk = math.atan(1 / k)                          # 67.19 deg
    peak = (MA + 26.7813 * math.sqrt(1 + k * k)) / DEN_TRAC_2   # 2543.98
    assert math.degrees(psi_pk) == pytest.approx(67.19, abs=0.01)
    assert peak == pytest.approx(2543.98, abs=0.01)
    assert ks2.dp_min(psi_pk, form="per_track") == pytest.approx(peak, abs=0.5)
    sweep = [ks2.dp_min(a * DEG, form="per_track") for a in np.arange(0, 180.01, 0.25)]
    assert max(sweep) == pytest.approx(peak, abs=0.5)
    # heading straight up or down the two forms agree (no lateral load transfer)
    for a in (90, -90):
        assert ks2.dp_min(a * DEG, form="per_track") == pytest.approx(ks2.dp_min(a * DEG, form="summed"), rel=1e-12)


def test_dp_min_per_track_via_params_form():
    m_pt = RobotModel(Params(seal_ratio=2.0, dp_min_form="per_track"))
    assert m_pt.dp_min(45 * DEG) == pytest.approx(2389.62, abs=0.01)


def test_dp_min_per_track_braking_by_hand(ks2):
    # Heading 45 deg down: (m a + G sin45 + (mu + mu_f) X) / ((mu + mu_f + mu_d/2) Ap)
    x45 = 2 * 26.7813 * 0.116 * S45 / 0.3
    want = (MA + 26.7813 * S45 + (0.57 + 0.0263) * x45) / DEN_BRAKE_2     # 1340.47
    assert ks2.dp_min_conditions(-45 * DEG, form="per_track")["braking"] == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("form", ["summed", "per_track"])
@pytest.mark.parametrize("ks", [0.0, 2.0])
def test_dp_min_continuous_at_sideways_headings(form, ks):
    mod = RobotModel(Params(seal_ratio=ks))
    for psi0 in (0.0, math.pi, -math.pi):
        for e in (1e-7, 1e-5):
            assert mod.dp_min(psi0 + e, form=form) == pytest.approx(mod.dp_min(psi0 - e, form=form), abs=0.05)
    # No jumps anywhere: slopes are below about 2 kPa/rad, so < 5 Pa per 0.1 deg.
    vals = np.array([mod.dp_min(float(a), form=form) for a in np.radians(np.arange(-180, 180.01, 0.1))])
    assert np.max(np.abs(np.diff(vals))) < 5.0


def test_dp_min_inclined_steering_claim(ks2, geo):
    """docs/model.md section 5: at gamma = 45 deg the mu_t G sin(gamma) term 'raises this
    condition from 1.10 to 1.52 kPa'. By hand (k_s = 2, psi = 0):
      without the term: G cos45 / (0.5 Ap) = 18.93724 / 0.0172735 = 1096.32 Pa
      with it: (18.93724 + 0.388 * 18.93724) / 0.0172735 = 26.28489 / 0.0172735 = 1521.69 Pa
    so the claim holds for k_s = 2 as the term's contribution at gamma = 45 deg. It is not a
    rise with gamma: on the vertical wall the same condition is 1550.43 Pa, so going to 45 deg
    lowers it slightly. With the geometric k_s the numbers are 1170.93 -> 1625.25 Pa."""
    gam = 45 * DEG
    gc = 26.7813 * S45
    without = gc / DEN_STEER_2
    with_term = (gc + 0.388 * gc) / DEN_STEER_2
    assert without == pytest.approx(1096.32, abs=0.01)
    assert with_term == pytest.approx(1521.69, abs=0.01)
    assert ks2.dp_min_conditions(0.0, gam)["steering"] == pytest.approx(with_term, rel=1e-12)
    assert ks2.dp_min_conditions(0.0, 0.0)["steering"] > with_term          # 1550.43 > 1521.69
    den_geo = (0.388 + 0.224 * 0.01236 / 0.034547) * 0.034547
    assert geo.dp_min_conditions(0.0, gam)["steering"] == pytest.approx((gc + 0.388 * gc) / den_geo, rel=1e-12)
    assert geo.dp_min_conditions(0.0, gam)["steering"] == pytest.approx(1625.25, abs=0.01)


def test_dp_min_inclined_other_conditions_by_hand(ks2):
    gam = 45 * DEG
    gc = gs = 26.7813 * S45
    c = ks2.dp_min_conditions(90 * DEG, gam)
    assert c["slip"] == pytest.approx((gc + 0.57 * gs) / DEN_SLIP_2, rel=1e-12)
    assert c["tipping"] == pytest.approx((gs + TIP_LONG * S45) / 0.034547, rel=1e-12)
    assert c["traction"] == pytest.approx((MA + gc + (0.57 - 0.0263) * gs) / DEN_TRAC_2, rel=1e-12)
    assert c["braking"] == pytest.approx((MA - gc + (0.57 + 0.0263) * gs) / DEN_BRAKE_2, rel=1e-12)


def test_dp_min_ceiling_needs_at_least_weight(ks2):
    # Ceiling: tipping = G / Ap = 775.2 Pa; traction = (m a + 0.5437 G) / (0.4037 Ap)
    c = ks2.dp_min_conditions(0.3, math.pi / 2)
    assert c["tipping"] == pytest.approx(26.7813 / 0.034547, rel=1e-9)
    assert c["traction"] == pytest.approx((MA + 0.5437 * 26.7813) / DEN_TRAC_2, rel=1e-9)


def test_dp_min_acceleration_argument(ks2):
    c = ks2.dp_min_conditions(90 * DEG, a=0.0)
    assert c["traction"] == pytest.approx(26.7813 / DEN_TRAC_2, rel=1e-12)
    assert ks2.dp_min(90 * DEG, a=2.3544) == pytest.approx(ks2.dp_min(90 * DEG), rel=1e-12)


def test_dp_static(ks2):
    # heading up, a = 0: max(slip 1091.85, tipping 1284.64, steering 0) = tipping
    assert ks2.dp_static(90 * DEG) == pytest.approx(TIP_LONG / 0.034547, rel=1e-12)
    assert ks2.dp_static(0.0) == pytest.approx(1550.43, abs=0.01)


def test_dp_for_track_forces_by_hand(geo):
    # psi = 0, F1 = 10 N, F2 = -5 N (braking), reserve 1 N:
    # tip = G H / B = 10.355436; need1 = 11/0.57 + 10.355436 = 29.653682;
    # need2 = 6/0.57 - 10.355436 = 0.170880; dp = 2 * 29.653682 / Ap = 1716.71 Pa
    tip = 26.7813 * 0.116 / 0.3
    need1 = 11 / 0.57 + tip
    assert need1 == pytest.approx(29.653682, abs=1e-6)
    dp = geo.dp_for_track_forces(10.0, -5.0, 0.0, reserve_n=1.0)
    assert dp == pytest.approx(2 * need1 / 0.034547, rel=1e-12)
    assert dp == pytest.approx(1716.71, abs=0.01)
    fn1, fn2 = geo.normal_loads(dp, 0.0)
    assert 0.57 * fn1 == pytest.approx(11.0, rel=1e-12)
    assert 0.57 * fn2 > 6.0
    # psi = 180 deg: the right track is now the upper one and governs.
    dp_b = geo.dp_for_track_forces(-5.0, 10.0, math.pi, reserve_n=1.0)
    assert dp_b == pytest.approx(dp, rel=1e-9)


def test_dp_for_track_forces_inclined():
    inc = RobotModel(Params(gamma_deg=30.0))
    # heading up, no tip split: F_N = (dp Ap - G sin30) / 2 >= 8 / 0.57
    dp = inc.dp_for_track_forces(8.0, 3.0, math.pi / 2)
    assert dp == pytest.approx((2 * 8 / 0.57 + 26.7813 * 0.5) / 0.034547, rel=1e-9)   # 1200.13 Pa


def test_dp_for_track_forces_takes_the_seal_drag_at_the_solved_pressure(geo):
    # Heading up at 0.05 m/s: each track pulls 15 N of its own plus its share of the seal's
    # drag, mu_delta dp Ap / (2 k_s), computed by the controller at dp_now = 4000 Pa.
    c = 0.28 * 0.034547 / (2 * 2.795065)          # 0.0017303 N/Pa
    f = 15.0 + c * 4000.0
    dp = geo.dp_for_track_forces(f, f, math.pi / 2, 0.0, dp_now=4000.0, v=0.05)
    # at the answer, mu F_N = own part + seal share at that pressure
    fn1, _ = geo.normal_loads(dp, math.pi / 2)
    assert 0.57 * fn1 == pytest.approx(15.0 + c * dp, rel=1e-6)
    assert dp == pytest.approx(15.0 / (0.5 * 0.57 * 0.034547 - c), rel=1e-4)   # ~1887 Pa
    # the answer does not depend on the pressure the forces were computed at
    f_b = 15.0 + c * 2000.0
    assert geo.dp_for_track_forces(f_b, f_b, math.pi / 2, 0.0, dp_now=2000.0, v=0.05) == pytest.approx(dp)
    # braking heading down: the seal drag helps, so less is needed than without it
    fb = -12.0 + c * 3000.0
    dp_brake = geo.dp_for_track_forces(fb, fb, -math.pi / 2, 0.0, dp_now=3000.0, v=0.05)
    assert dp_brake == pytest.approx(12.0 / (0.5 * 0.57 * 0.034547 + c), rel=1e-4)


def test_dp_min_printed_readings_by_hand():
    """The readings of eq. 34-35 as printed (docs/reproduction.md section 7): the steering
    term G cos(gamma) |sin psi| / ((mu + mu_delta/k_s) Ap), the tipping term with 2(n-1)."""
    p = Params(seal_ratio=2.0, dp_min_steering="printed", dp_min_tipping="printed")
    m = RobotModel(p)
    # sideways the printed steering term vanishes; heading up it is the slip condition
    assert m.dp_min_conditions(0.0)["steering"] == pytest.approx(0.0, abs=1e-9)
    up = m.dp_min_conditions(90 * DEG)
    assert up["steering"] == pytest.approx(26.7813 / DEN_SLIP_2, rel=1e-12) == up["slip"]
    # heading down the lengthwise tipping term is a third of the derived one: 44.38044/3/Ap
    assert m.dp_min_conditions(-90 * DEG)["tipping"] == pytest.approx(TIP_LONG / 3 / 0.034547, rel=1e-12)
    assert m.dp_min_conditions(-90 * DEG)["tipping"] == pytest.approx(428.2, abs=0.05)
    # the derived readings are the defaults
    d = RobotModel(Params(seal_ratio=2.0))
    assert d.dp_min_conditions(0.0)["steering"] == pytest.approx(1550.43, abs=0.01)
