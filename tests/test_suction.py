"""The negative-pressure controller: set-points, and the fan loop closed on the plant."""

import math

import pytest

from common.messages import TrackCommand
from companion.model import RobotModel
from companion.params import Params
from companion.suction import SuctionController
from sitl.plant import Plant


def test_paper_setpoint_is_ks_times_dp_min():
    p = Params()
    sc = SuctionController(p)
    sp, dmin = sc.setpoint(math.pi / 2)
    assert dmin == pytest.approx(RobotModel(p).dp_min(math.pi / 2))
    assert sp == pytest.approx(2.0 * dmin)


def test_turning_floor_is_ks_times_the_mean_dp_min_over_headings():
    p = Params()
    m, sc = RobotModel(p), SuctionController(p)
    headings = [2 * math.pi * k / 3600 for k in range(3600)]
    mean = sum(m.dp_min(h) for h in headings) / len(headings)
    assert m.turn_floor_pa == pytest.approx(p.Ks * mean, rel=1e-3)
    # between the extremes of Ks dp_min: it fills the dips, it does not cap the peaks
    assert p.Ks * min(map(m.dp_min, headings)) < m.turn_floor_pa < p.Ks * max(map(m.dp_min, headings))
    for psi in (0.0, math.pi / 2, math.pi, 1.25 * math.pi):
        straight, _ = sc.setpoint(psi)
        turning, _ = sc.setpoint(psi, turning=True)
        assert straight == pytest.approx(p.Ks * m.dp_min(psi))  # the paper's rule, untouched
        assert turning == pytest.approx(max(straight, m.turn_floor_pa))
        assert m.turning_setpoint(psi) == pytest.approx(turning)  # the drivable reference's pressure
    off = Params(turn_pressure_floor="off")
    assert RobotModel(off).turn_floor_pa == 0.0
    assert SuctionController(off).setpoint(0.0, turning=True)[0] == pytest.approx(p.Ks * m.dp_min(0.0))


def test_traction_setpoint_never_below_dp_min_and_covers_the_asked_forces():
    p = Params(pressure_setpoint="traction")
    sc, m = SuctionController(p), RobotModel(p)
    # parked: no force asked -> the static conditions times Ks, never below dp_min
    sp, dmin = sc.setpoint(math.pi / 2, TrackCommand(0.0, 0.0, 0.0, 0.0, 0.0))
    assert sp >= dmin and sp == pytest.approx(max(dmin, 2.0 * m.dp_static(math.pi / 2)))
    # a hard pull: the set-point lets each track deliver it with traction_margin to spare
    big = TrackCommand(0.0, 0.0, 0.0, 40.0, 40.0)
    sp_big, _ = sc.setpoint(math.pi / 2, big, dp_now=4000.0, v=0.05)
    assert sp_big > sp
    need = sp_big / p.traction_margin
    fn1, fn2 = m.normal_loads(need, math.pi / 2)
    # the seal drag share moves with the pressure: at `need` it is what the track must add
    seal = m.mu_delta * m.Ap / (2 * m.k_s)
    assert 0.57 * min(fn1, fn2) == pytest.approx(40.0 - seal * 4000.0 + seal * need + 0.5 * p.m * p.traction_a_min_g * p.g)


def closed_loop(p, psi, steps, sp_schedule):
    sc = SuctionController(p)
    plant = Plant.steady(p, sc.setpoint(psi)[0], psi=psi)
    out = []
    for k in range(steps):
        tr = plant.truth()
        cmd = sc.update(tr.t_s, psi, tr.dp_pa)
        plant.step(0.0, 0.0, cmd.fan_rpm, 10)
        out.append((tr.t_s, tr.dp_pa, cmd.setpoint_pa, cmd.fan_rpm))
    return out


def test_fan_loop_holds_the_setpoint_on_the_plant():
    p = Params()
    out = closed_loop(p, math.pi / 2, 500, None)
    t, dp, sp, _ = out[-1]
    assert dp == pytest.approx(sp, rel=0.01)  # leakage varies along the wall; the loop takes it out


def test_rising_setpoint_passes_at_once_falling_one_is_rate_limited():
    p = Params()
    sc = SuctionController(p)
    up = sc.update(0.0, math.pi / 2, 4000.0)          # heading up: 4335 Pa
    down = sc.update(0.01, 0.0, 4000.0)                # sideways: 3312 Pa, falls at 3000 Pa/s
    assert down.setpoint_pa == pytest.approx(up.setpoint_pa - 3000.0 * 0.01)
    back = sc.update(0.02, math.pi / 2, 4000.0)
    assert back.setpoint_pa == pytest.approx(up.setpoint_pa)


def test_fan_command_is_limited_and_does_not_wind_up():
    p = Params()
    sc = SuctionController(p)
    # a chamber that never responds (dp stuck at 0): the command saturates at fan_max_rpm
    for k in range(300):
        cmd = sc.update(k * 0.01, math.pi / 2, 0.0)
    assert cmd.fan_rpm == pytest.approx(p.fan_max_rpm)
    # then the pressure is there: the command comes back promptly (no stored windup)
    for k in range(300, 330):
        cmd = sc.update(k * 0.01, math.pi / 2, cmd.setpoint_pa)
    assert cmd.fan_rpm < 0.9 * p.fan_max_rpm
