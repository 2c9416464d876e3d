"""Failsafes in simulated time (no link thread): trigger after their persistence, act, clear."""

from __future__ import annotations

from companion.mavlink import modes
from common.messages import Health
from companion.params import Params
from mavlink_support import free_udp_port
from mission.items import home_item, waypoint_wall
from sitl.companion_sim import build_companion


def _app(**kw):
    return build_companion(Params(**kw), f"udpin:127.0.0.1:{free_udp_port()}")


def _ticks(app, s):
    for _ in range(int(s * app.params.ctrl_rate_hz)):
        app.tick()


def test_suction_failsafe_stops_with_full_suction():
    app = _app()
    assert app.arm(True, False) is None
    app.hw.dp_bias_pa = -9000.0  # the gauge reads far below dp_min (more than the fan can make up)
    _ticks(app, 0.1)
    assert not app.failsafes.active  # persistence 0.2 s
    _ticks(app, 0.3)
    assert [f.name for f in app.failsafes.active] == ["suction"]
    assert app.mode is modes.HOLD and app.hw.cmd[2] == app.params.fan_max_rpm
    assert app.hw.cmd[0] == 0.0 and app.hw.cmd[1] == 0.0
    app.hw.dp_bias_pa = 0.0
    _ticks(app, 0.1)
    assert not app.failsafes.active
    app.close()


def test_estimator_failsafe_holds_mission():
    app = _app()
    p = app.params
    app.vehicle.mission._store([home_item(p), waypoint_wall(1, 1.0, 2.0, p)])
    assert app.set_mode(modes.AUTO) is None and app.arm(True, False) is None
    _ticks(app, 1.0)
    app.hw.health_override = Health.FAILED
    _ticks(app, 1.0)
    assert app.mode is modes.AUTO  # 1.5 s persistence
    _ticks(app, 0.6)
    assert app.mode is modes.HOLD and "ekf" in [f.name for f in app.failsafes.active]
    app.close()


def test_gcs_heartbeat_lost_holds():
    clock = [0.0]
    app = build_companion(Params(fs_gcs_timeout_s=1.0), f"udpin:127.0.0.1:{free_udp_port()}",
                          wall_clock=lambda: clock[0])
    p = app.params
    app.vehicle.mission._store([home_item(p), waypoint_wall(1, 1.0, 2.0, p)])
    app.vehicle.control.heartbeat(0, 0.0)  # a ground station (system 0) heard at t = 0
    assert app.set_mode(modes.AUTO) is None and app.arm(True, False) is None
    clock[0] = 0.5
    _ticks(app, 0.1)
    assert app.mode is modes.AUTO
    clock[0] = 1.6
    _ticks(app, 0.1)
    assert app.mode is modes.HOLD and app.failsafes.active[0].name == "gcs"
    app.close()


def test_shutdown_leaves_the_robot_safe_tracks_stopped_fan_holding():
    """What SIGINT/SIGTERM do (companion/app.py runs safe_state() on the way out)."""
    app = _app()
    p = app.params
    app.vehicle.mission._store([home_item(p), waypoint_wall(1, 1.0, 2.0, p)])
    assert app.set_mode(modes.AUTO) is None and app.arm(True, False) is None
    _ticks(app, 2.0)
    assert app.hw.cmd[0] != 0.0 or app.hw.cmd[1] != 0.0  # it was driving
    psi = app.sample.estimate.psi_rad  # the heading safe_state holds the robot at
    app.safe_state()
    assert app.hw.cmd[0] == 0.0 and app.hw.cmd[1] == 0.0
    sp, _ = app.core.suction.setpoint(psi)
    # the fan keeps the robot on (the test's hardware keeps the command as a float32: 0.002 rpm)
    assert app.hw.cmd[2] >= app.core.suction.initial_fan_rpm(sp) - 0.01
    assert not app.armed and app.mode is modes.HOLD
    app.close()


def test_which_failsafes_need_simulated_time():
    """A lockstep companion holding time still lets it run only for a hardware-time condition
    persisting toward an action, or a full-suction action working (companion/app.py idle)."""
    from companion.failsafe import Failsafe, Failsafes
    cond = {"ekf": False, "gcs": False}
    action = {"ekf": "hold"}
    fs = Failsafes([Failsafe("ekf", lambda: cond["ekf"], lambda: 1.0, lambda: action["ekf"], "e"),
                    Failsafe("gcs", lambda: cond["gcs"], lambda: 0.0, lambda: "stop", "g",
                             on_hardware_time=False)], lambda f, ev: None)
    fs.update(0.0)
    assert not fs.needs_time
    cond["gcs"] = True
    fs.update(0.0)
    assert fs.items[1].active and not fs.needs_time  # wall-clock trigger: time may stay held
    cond["ekf"] = True
    fs.update(0.0)
    assert fs.needs_time  # persisting toward its action
    fs.update(1.0)
    assert fs.items[0].active and not fs.needs_time  # HOLD taken: nothing left to simulate
    action["ekf"] = "stop"
    assert fs.needs_time  # full suction working
    action["ekf"] = "none"
    assert not fs.needs_time  # reported only
