"""companion/sideslip_adapt.py: the drivable reference's sideslip scaled by the lateral error,
for a robot or wall off the belief: the law's signs, its gates and limits, and in closed loop
on the plant a robot heavier or lighter than the controllers believe."""

import math

import pytest

from common.messages import Reference, StateEstimate
from companion.params import Params
from companion.sideslip_adapt import SideslipAdaptation
from sitl import scenario
from sitl.runner import run


def _ref(t, v=0.1):
    return Reference(t, 1.0, 1.0, 0.0, v, 0.0, 0.0, 0.0)  # at (1, 1) heading +x


def _est(t, ey):
    """The robot at heading +x, ey = reference minus robot in its body frame (+y left)."""
    return StateEstimate(t, 1.0, 1.0 - ey, 0.0, 0.1, 0.0)


def _feed(a, ey, off, n=100, kind="turn", v=0.1):
    out = None
    for k in range(n):
        t = 0.01 * k
        out = getattr(a, kind)(_ref(t, v), _est(t, ey), off)
    return out


def test_turn_scale_follows_the_lateral_error_times_the_offset_sign():
    p = Params()
    # ey < 0 (the robot left of the path) with a positive offset: too much offset, k falls at
    # adapt_turn_gain x ey per second (|off| beyond adapt_turn_ref_deg: r = 1)
    a = SideslipAdaptation(p)
    k = _feed(a, -0.01, math.radians(10.0))
    assert k == pytest.approx(1.0 - p.adapt_turn_gain * 0.01 * 0.99, rel=1e-6)  # 99 steps of 10 ms
    b = SideslipAdaptation(p)
    assert _feed(b, -0.01, math.radians(-10.0)) > 1.0
    # a small offset learns in proportion: 1 deg against the 3 deg reference is a third
    c = SideslipAdaptation(p)
    assert 1.0 - _feed(c, -0.01, math.radians(1.0)) == pytest.approx((1.0 - k) / 3.0, rel=1e-6)


def test_gates_and_limits():
    p = Params()
    off = math.radians(10.0)
    assert _feed(SideslipAdaptation(p), 0.04, off) == 1.0  # beyond adapt_window_m: the feedback's
    assert _feed(SideslipAdaptation(p), 0.01, off, v=0.0) == 1.0  # a reference at rest teaches nothing
    import dataclasses
    from common.messages import Health
    d = SideslipAdaptation(p)
    for k in range(100):  # a degraded estimate (predicting through a UWB blackout) teaches nothing
        d.turn(_ref(0.01 * k), dataclasses.replace(_est(0.01 * k, 0.01), health=Health.DEGRADED), off)
    assert d.k_turn == 1.0
    a = SideslipAdaptation(p)
    a.turn(_ref(0.0), _est(0.0, 0.01), off)
    a.turn(_ref(0.5), _est(0.5, 0.01), off)  # a 0.5 s gap (a stall, a pause) teaches nothing
    assert a.k_turn == 1.0
    assert _feed(SideslipAdaptation(p), 0.02, off, n=10000) == p.adapt_turn_scale_max
    assert _feed(SideslipAdaptation(p), -0.02, off, n=10000) == pytest.approx(1.0 / p.adapt_turn_scale_max)
    off_p = Params().replace(sideslip_adapt="off")
    assert _feed(SideslipAdaptation(off_p), 0.02, off) == 1.0
    assert _feed(SideslipAdaptation(off_p), 0.02, off, kind="crab") == off


def test_crab_heading_moves_at_its_gain_and_stays_on_gravitys_side():
    """The robot right of the path (ey > 0) on a straight: it crabs more than the model's
    crab (positive offset: psi_r turned left of the course), so the crab grows."""
    p = Params()
    off = math.radians(0.5)
    a = SideslipAdaptation(p)
    used = _feed(a, 0.02, off, kind="crab")
    assert used - off == pytest.approx(p.adapt_crab_gain * 0.02 * 0.99, rel=1e-6)
    assert _feed(a, 0.02, off, kind="crab", n=100000) == pytest.approx(math.radians(p.adapt_crab_max_deg))
    b = SideslipAdaptation(p)
    assert _feed(b, -0.02, off, kind="crab", n=5000) == 0.0  # never the crab's opposite
    # driving nearly straight up: a crab under the floor learns slower in proportion
    c = SideslipAdaptation(p)
    tiny = 0.0002
    _feed(c, 0.02, tiny, kind="crab")
    assert c.k_crab * tiny - tiny == pytest.approx(p.adapt_crab_gain * 0.02 * 0.99 * tiny / 0.002, rel=1e-6)


@pytest.mark.parametrize("name, plant", [("paper_straight", {"m": 3.3, "mu_t": 0.3}),
                                         ("paper_circle", {"m": 2.19})])
def test_closed_loop_a_robot_off_the_belief_is_brought_back_to_its_path(name, plant):
    """On the truth (the estimate's noise apart): a heavy robot on a slippery wall driving
    straight crabs far more than the model believes; a light one on the circle slides less
    in its turn. Adapting the sideslip halves the tail errors or better (measured off:
    8.6 mm / 4.0 deg straight, 3.4 mm / 1.59 deg circle; on: 1.8 mm / 0.84 deg, 1.1 mm / 0.55 deg;
    the circle's with the table at the heading's own rate, companion/turn_table.py).
    The grip boost's start-up floor is off here: the adaptation alone is under test. With it
    the heavy robot converges without the overshoot its crab is learnt from fastest, and its
    heading tail is 1.6 deg (docs/design.md)."""
    s = scenario.load(name)
    p = s.make_params().replace(estimator="truth", grip_start_boost=1.0)
    off = run(s, p.replace(sideslip_adapt="off"), keep_series=False, plant=plant).metrics
    on = run(s, p, keep_series=False, plant=plant).metrics
    assert not on["slid"] and not off["slid"]
    assert on["heading_rms_tail_deg"] < 0.6 * off["heading_rms_tail_deg"]
    assert on["lateral_rms_tail_m"] < 0.6 * off["lateral_rms_tail_m"]
    assert on["heading_rms_tail_deg"] < 1.0 and on["lateral_rms_tail_m"] < 0.005
