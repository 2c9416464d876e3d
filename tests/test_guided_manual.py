"""GUIDED go-to and MANUAL sticks (issue 13 item 6): the mappings and refusals, and closed
loop on the simulated robot in lockstep (the companion ticked here, no link traffic).

Figures (printed with -s): the go-to's arrival error on the truth, and the time from the
last stick input to the tracks stopped.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as ml

from companion import manual as mn
from companion.mavlink import modes
from companion.mavlink.guidance import CHANGE_MODE, latlon_target, local_target
from companion.mavlink.mission_protocol import STATE_ACTIVE
from companion.params import Params
from mission.fence import circle_item
from mission.items import WallMap, home_item, waypoint_wall
from mission.reference import Pose


# --- the stick mappings (companion/manual.py) -------------------------------------------------
def test_axis_deadband_and_rescale():
    assert mn.axis(0) == 0.0 and mn.axis(50) == 0.0 and mn.axis(-50) == 0.0  # within the deadband
    assert mn.axis(1000) == 1.0 and mn.axis(-1000) == -1.0
    assert mn.axis(525) == pytest.approx(0.5)  # (525 - 50) / 950: continuous past the deadband
    assert mn.axis(51) == pytest.approx(1 / 950)
    assert mn.axis(5000) == 1.0 and mn.axis(float("nan")) == 0.0


def test_manual_control_axes():
    # x forward; r turns (+ = yaw right); y when r is 0 or INT16_MAX (invalid, MAVLink page)
    assert mn.from_manual_control(1000, 0, 0) == (1.0, 0.0)
    assert mn.from_manual_control(0, 0, 1000) == (0.0, 1.0)
    assert mn.from_manual_control(0, -1000, 0) == (0.0, -1.0)
    assert mn.from_manual_control(0, 1000, mn.INT16_MAX) == (0.0, 1.0)
    assert mn.from_manual_control(mn.INT16_MAX, 0, 0) == (0.0, 0.0)
    assert mn.from_manual_control(0, 1000, -1000) == (0.0, -1.0)  # r wins over y


def test_rc_override_channels_release_and_ignore():
    rc = mn.RcOverride()
    assert rc.stick() is None
    assert rc.update(1900, 1100) is None  # ch1 full right, ch3 full astern
    assert rc.stick() == (-1.0, 1.0)
    assert rc.update(mn.UINT16_MAX, 1500) is None  # ch1 ignored: keeps 1900; ch3 at trim
    assert rc.stick() == (0.0, 1.0)
    assert rc.update(1520, 1900) is None  # within the 20 us deadband of trim
    assert rc.stick() == (1.0, 0.0)
    assert rc.update(0, 0) is None  # both released: no input
    assert rc.stick() is None
    why = rc.update(2500, 1500)
    assert "channel 1 2500 us refused" in why
    assert rc.stick() is None  # a refused message changes nothing


def test_manual_drive_is_skid_steer_kinematics():
    p = Params()
    cmd = mn.ManualDrive(0.1, 0.0).command(0.0, p)
    assert cmd.omega1_rps == pytest.approx(0.1 / p.r) and cmd.omega2_rps == pytest.approx(0.1 / p.r)
    cmd = mn.ManualDrive(0.0, 0.5).command(0.0, p)  # counter-clockwise: the right track ahead
    assert cmd.omega2_rps == pytest.approx(0.5 * p.B / 2 / p.r) and cmd.omega1_rps == -cmd.omega2_rps
    cmd = mn.ManualDrive(10.0, 0.0).command(0.0, p)
    assert cmd.saturated and cmd.omega1_rps == p.motor_omega_max_rps


def test_manual_input_times_out_and_is_rate_limited():
    p = Params()
    m = mn.ManualInput()
    assert m.drive(0.0, p) is None
    m.set(0.0, 1.0, -1.0)
    d = m.drive(0.0, p)
    step = p.a_max_g * p.g / p.ctrl_rate_hz
    assert d.v_mps == pytest.approx(step) and d.a_mps2 == pytest.approx(p.a_max_g * p.g)
    assert d.psi_dot_rps == pytest.approx(math.radians(p.mis_pivot_dps))  # turn -1: left, CCW
    for k in range(1, 15):  # 0.14 s, within the timeout: at full speed after 5 periods
        d = m.drive(k / p.ctrl_rate_hz, p)
    assert d.v_mps == pytest.approx(p.man_speed_mps)
    assert m.drive(p.man_timeout_s + 1e-6, p) is None


def test_timeout_parameter_is_bounded_by_the_half_second():
    with pytest.raises(ValueError):
        Params().replace(man_timeout_s=0.3)


# --- go-to targets (companion/mavlink/guidance.py) ------------------------------------------
def test_local_frames():
    pose = Pose(2.0, 3.0, math.pi / 2)  # facing up the wall
    assert local_target(1, 4.0, 1.0, pose) == (1.0, 4.0)  # LOCAL_NED: north = Y, east = X
    assert local_target(7, 1.0, 0.5, pose) == (2.5, 4.0)  # LOCAL_OFFSET_NED from the robot
    x, y = local_target(8, 1.0, 0.5, pose)  # BODY_NED: 1 m ahead (up), 0.5 m right (+X)
    assert (x, y) == (pytest.approx(2.5), pytest.approx(4.0))
    x, y = local_target(9, 1.0, 0.0, Pose(2.0, 3.0, 0.0))  # facing +X: ahead is +X
    assert (x, y) == (pytest.approx(3.0), pytest.approx(3.0))
    assert "frame 12 not supported" in local_target(12, 0.0, 0.0, pose)
    assert "finite" in local_target(1, float("nan"), 0.0, pose)


def test_latlon_target():
    w = WallMap.from_params(Params())
    lat, lon = w.wall_to_latlon(2.0, 1.5)
    x, y = latlon_target(round(lat * 1e7), round(lon * 1e7), w)
    assert (x, y) == (pytest.approx(2.0, abs=0.01), pytest.approx(1.5, abs=0.01))
    assert "are 0" in latlon_target(0, 0, w)
    assert "invalid" in latlon_target(91e7, 0, w)


# --- the vehicle's go-to, closed loop -------------------------------------------------------
@pytest.fixture
def robot(make_companion):
    app = make_companion(Params(estimator="truth"), start=(1.0, 1.0, math.pi / 2))
    assert app.arm(True, True) is None
    return app


def _truth(app):
    return app.hw.read_truth


def test_goto_refusals(robot):
    app = robot
    assert app.goto(1.5, 1.5) == "go-to refused: in HOLD, not GUIDED"
    assert app.set_mode(modes.GUIDED) is None
    assert "10.20 m beyond the fence" in app.goto(20.0, 1.5)  # off the wall: the fence is the wall less its margin
    assert "speed 5 m/s outside" in app.goto(1.5, 1.5, 5.0)
    app.vehicle.fence.store([circle_item(0, 1.5, 1.5, 0.3, app.params)])  # an exclusion circle
    assert "beyond the fence" in app.goto(1.5, 1.5)  # the target inside it
    assert "leaves the fence" in app.goto(2.0, 2.0)  # the straight path crosses it
    assert app.plan is None and app.mode is modes.GUIDED
    app.arm(False, False)
    assert app.goto(1.2, 1.2) == "go-to refused: not armed"


class _Reposition:
    """A COMMAND_INT DO_REPOSITION as pymavlink hands it to Guidance.reposition."""

    def __init__(self, app, x, y):
        lat, lon = WallMap.from_params(app.params).wall_to_latlon(x, y)
        self.frame, self.x, self.y = ml.MAV_FRAME_GLOBAL_INT, round(lat * 1e7), round(lon * 1e7)

    def get_type(self):
        return "COMMAND_INT"


def _reposition(app, x, y, speed=-1.0):
    m = _Reposition(app, x, y)
    return app.vehicle.guidance.reposition(m, [speed, float(CHANGE_MODE), 0.0, math.nan, m.x, m.y, 0.0])


@pytest.mark.parametrize("mode", ["HOLD", "AUTO"])
def test_a_refused_reposition_leaves_the_mode(robot, mode):
    """A DO_REPOSITION with CHANGE_MODE that its go-to refuses (off the wall, too fast, across
    an exclusion zone) switches nothing: from AUTO the mission drives on."""
    app = robot
    p = app.params
    if mode == "AUTO":
        app.vehicle.mission._store([home_item(p), waypoint_wall(1, 1.0, 2.5, p)])
        assert app.set_mode(modes.AUTO) is None and app.plan is not None
    before, plan = app.mode, app.plan
    assert "beyond the fence" in _reposition(app, 20.0, 1.5)  # off the wall
    assert "speed 5 m/s outside" in _reposition(app, 1.5, 1.2, speed=5.0)
    app.vehicle.fence.store([circle_item(0, 1.5, 1.5, 0.3, app.params)])
    assert "leaves the fence" in _reposition(app, 2.0, 2.0)
    assert app.mode is before and app.plan is plan and app.guided_target is None
    if mode == "AUTO":
        assert app.mission_state() == STATE_ACTIVE
    assert _reposition(app, 1.2, 1.3) is None  # accepted: GUIDED, driving there
    assert app.mode is modes.GUIDED and app.guided_target == pytest.approx((1.2, 1.3), abs=0.01)
    assert app.plan is not None and app.plan is not plan
    app.arm(False, False)
    app.set_mode(modes.HOLD)
    assert _reposition(app, 1.2, 1.3) == "go-to refused: not armed" and app.mode is modes.HOLD


def test_goto_arrives_and_stays_guided(robot):
    app = robot
    assert app.set_mode(modes.GUIDED) is None and app.plan is None  # GUIDED holds with no target
    assert app.goto(1.6, 1.4) is None
    t0 = app.hw.now()
    fan_ok = True
    while app.plan is not None and app.hw.now() - t0 < 60.0:
        r = app.tick()
        fan_ok &= r.fan_rpm == r.fan.fan_rpm and _truth(app).dp_pa > r.dp_min_pa
    tr = _truth(app)
    err = math.hypot(tr.x_m - 1.6, tr.y_m - 1.4)
    print(f"\ngo-to 0.72 m: arrived after {app.hw.now() - t0:.1f} s, error {err * 100:.1f} cm")
    assert app.plan is None and app.mode is modes.GUIDED
    assert err < 0.03
    assert fan_ok  # the suction controller's own command, the chamber above dp_min throughout
    assert any("GUIDED: reached (1.60, 1.40) m" in text for _, _, text in app.events)


def test_new_goto_replaces_and_same_target_keeps(robot):
    app = robot
    app.set_mode(modes.GUIDED)
    assert app.goto(1.6, 1.4) is None
    plan = app.plan
    for _ in range(50):
        app.tick()
    assert app.goto(1.6, 1.4) is None and app.plan is plan  # the same target streamed again
    assert app.goto(1.2, 1.6) is None and app.plan is not plan
    app.set_mode(modes.HOLD)
    assert app.plan is None and app.guided_target is None


# --- MANUAL, closed loop --------------------------------------------------------------------
def test_manual_drives_then_stops_within_half_a_second(robot):
    """Sticks forward at 25 Hz (QGC's rate) for 2 s, then nothing: the tracks stop within
    0.5 s of the last input; the fan is the suction controller's throughout."""
    app = robot
    assert app.set_mode(modes.MANUAL) is None
    p = app.params
    y0 = _truth(app).y_m
    every = round(0.04 * p.ctrl_rate_hz)
    last = None
    for k in range(int(2.0 * p.ctrl_rate_hz)):
        if k % every == 0:
            assert app.manual_input(1.0, 0.0)
            last = app.hw.now()
        r = app.tick()
        assert r.fan_rpm == r.fan.fan_rpm
    moved = _truth(app).y_m - y0
    stopped_at = None
    while app.hw.now() - last < 2.0:
        r = app.tick()
        tr = _truth(app)
        # stopped: both tracks' surface speed and the robot's below 1 mm/s
        if stopped_at is None and max(abs(tr.omega1_rps), abs(tr.omega2_rps)) * p.r < 1e-3 and abs(tr.vx_mps) < 1e-3:
            stopped_at = app.hw.now()
        assert r.fan_rpm == r.fan.fan_rpm and tr.dp_pa > r.dp_min_pa
    latency = stopped_at - last
    print(f"\nmanual: {moved * 100:.1f} cm up the wall in 2 s; tracks stopped {latency:.3f} s after the last input")
    assert moved > 0.15  # about man_speed_mps for 2 s, less the ramp
    assert latency < 0.5
    assert not app.manual.moving(app.hw.now(), p.man_timeout_s)  # idle: simulated time may stand still


def test_manual_turns_right_on_positive_turn(robot):
    app = robot
    app.set_mode(modes.MANUAL)
    psi0 = _truth(app).psi_rad
    for k in range(100):
        if k % 4 == 0:
            app.manual_input(0.0, 1.0)
        app.tick()
    assert _truth(app).psi_rad < psi0 - 0.05  # yaw right: clockwise seen from the front


def test_sticks_ignored_outside_manual_or_disarmed(robot):
    app = robot
    assert not app.manual_input(1.0, 0.0)  # HOLD
    app.set_mode(modes.MANUAL)
    app.arm(False, False)
    assert not app.manual_input(1.0, 0.0)
    for _ in range(50):
        r = app.tick()
    assert r.command.omega1_rps == 0.0 and r.command.omega2_rps == 0.0
