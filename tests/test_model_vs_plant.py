"""The controller's model against the plant it drives: in a skid turn the closed-form
track law (companion/skid.py via RobotModel.skid_turn) predicts the plant's centre of
rotation shift s0 = vy / psi_dot and its lateral force, where the paper's a = 0 formula
is centimetres off once the tracks pull or brake."""

import math

import pytest

from companion.model import RobotModel
from companion.params import Params
from sitl.plant import Plant


def drive(p, dp, psi0, om1, om2, seconds):
    plant = Plant.steady(p, dp, psi=psi0)
    n = int(seconds * p.plant_rate_hz / 10)
    for _ in range(n):
        plant.step(om1, om2, plant.fan_hold_rpm, 10)
    return plant.truth()


@pytest.mark.parametrize("om1, om2", [(2.0, 4.0), (1.0, 4.0), (3.0, 1.5)])
def test_skid_turn_predicts_s0_on_a_floor(om1, om2):
    p = Params(gamma_deg=-90.0)
    m = RobotModel(p)
    t = drive(p, 1500.0, 0.0, om1, om2, 4.0)
    s0_plant = t.vy_mps / t.psi_dot_rps
    s0, a1, a2, fy, mz = m.skid_turn(t.psi_rad, t.vx_mps, t.psi_dot_rps, t.dp_pa, t.f1_n, t.f2_n,
                                     None, 0.0, 0.0, 6, 20)
    assert s0 == pytest.approx(s0_plant, abs=0.005)
    assert fy == pytest.approx(t.fy1_n + t.fy2_n, abs=0.1)


@pytest.mark.parametrize("psi_deg", [60.0, 100.0, 250.0, 300.0])
def test_skid_turn_beats_the_papers_s0_on_a_wall(psi_deg):
    """A robot turning left at about 0.2 rad/s on a vertical wall, caught at a heading."""
    p = Params()
    m = RobotModel(p)
    plant = Plant.steady(p, 3300.0, psi=math.radians(psi_deg - 20.0))
    # turn through 20 deg at constant sprocket speeds
    while True:
        plant.step(1.6, 4.2, plant.fan_hold_rpm, 10)
        t = plant.truth()
        if math.degrees(t.psi_rad - math.radians(psi_deg - 20.0)) % 360 >= 20.0:
            break
    s0_plant = t.vy_mps / t.psi_dot_rps
    s0, *_ = m.skid_turn(t.psi_rad, t.vx_mps, t.psi_dot_rps, t.dp_pa, t.f1_n, t.f2_n,
                         None, 0.0, 0.0, 6, 20)
    s0_paper = m.s0_balance(t.psi_rad, t.vx_mps, t.psi_dot_rps, t.fn1_n + t.fn2_n)
    assert abs(s0 - s0_plant) < 0.015
    assert abs(s0 - s0_plant) <= abs(s0_paper - s0_plant) + 1e-3


def test_crab_angle_limits_and_symmetry():
    m = RobotModel(Params())
    dp = 2.0 * m.dp_min(0.0)
    assert m.crab_angle(math.pi / 2, 0.055, dp) == 0.0  # heading up: no weight sideways
    assert m.crab_angle(0.0, 0.0, dp) == 0.0  # parked: static friction holds, nothing creeps
    right = m.crab_angle(0.0, 0.055, dp)
    assert -math.radians(1.0) < right < 0.0  # heading right, it creeps down (to its right)
    assert m.crab_angle(math.pi, 0.055, dp) == pytest.approx(-right, rel=1e-6)  # mirror image
    assert abs(m.crab_angle(0.0, 0.055, 2 * dp)) < abs(right)  # more suction, more grip


@pytest.mark.parametrize("name", ["paper_straight", "diagonal_up_45", "diagonal_down_135"])
def test_crab_angle_matches_the_plant_driving_straight(name):
    """The robot's measured sideslip atan2(vy, vx) over the tail of a straight run against the
    model's crab angle at its heading (the FLCT's reference carries it)."""
    import numpy as np

    from sitl import scenario
    from sitl.runner import run
    scn = scenario.load(name)
    p = scn.make_params().replace(estimator="truth")
    seen = []
    import sitl.plant as plant_mod
    truth = plant_mod.Plant.truth

    def spy(self):
        tr = truth(self)
        seen.append((tr.t_s, math.atan2(tr.vy_mps, tr.vx_mps), tr.psi_rad, tr.vx_mps, tr.dp_pa))
        return tr
    plant_mod.Plant.truth = spy
    try:
        run(scn, p, keep_series=False)
    finally:
        plant_mod.Plant.truth = truth
    tail = np.array(seen[-len(seen) // 4:])
    beta, psi, v, dp = (float(np.mean(tail[:, k])) for k in (1, 2, 3, 4))
    assert RobotModel(p).crab_angle(psi, v, dp) == pytest.approx(beta, abs=math.radians(0.03))


@pytest.mark.parametrize("ks, gamma", [(1.0, 0.0), (1.0, 60.0), (2.0, -80.0), (1.1, 30.0)])
def test_crab_angle_never_raises_where_grip_is_short(ks, gamma):
    """Legal parameters with little grip: a finite angle (0 where no crab holds), never an
    exception (it is solved when a mission starts)."""
    m = RobotModel(Params(Ks=ks, gamma_deg=gamma))
    for k in range(24):
        psi = 2 * math.pi * k / 24
        b = m.crab_angle(psi, 0.055, max(ks * m.dp_min(psi), 0.0))
        assert math.isfinite(b) and abs(b) <= math.radians(45.0)


def test_drivable_reference_crabs_on_a_straight_and_keeps_that_heading_when_stopped():
    from companion.drivable import DrivableReference
    from mission.reference import Hold, Line, Pose, ReferenceTrajectory
    p = Params()
    m = RobotModel(p)
    traj = ReferenceTrajectory(Pose(0.0, 0.0, 0.0), [Line(0.1, 0.05), Hold(2.0)])
    dr = DrivableReference(m)
    dr.prepare(traj)
    crab = m.crab_angle(0.0, 0.05, p.Ks * m.dp_min(0.0))
    moving = dr(traj.at(1.0))
    assert crab < 0.0 and moving.psi_rad == pytest.approx(-crab)  # pointing uphill by the crab
    assert dr(traj.at(2.5)).psi_rad == pytest.approx(-crab)  # holding: no pivot back
    assert dr(traj.at(10.0)).psi_rad == pytest.approx(-crab)  # after the end, the same
    up = DrivableReference(m)  # heading up the wall the weight is along the track: no crab
    assert up(ReferenceTrajectory(Pose(0.0, 0.0, math.pi / 2), [Line(0.1, 0.05)]).at(1.0)).psi_rad == math.pi / 2
