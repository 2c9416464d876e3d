"""The fence breach failsafe (issue 13, item 4) in simulated time, closed loop on the plant:
a mission driving across a fence shrunk while it drives ends in HOLD with the fan on; AUTO
refuses a path that leaves the fence; the declared action and margin are what act."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as ml

from companion.mavlink import modes
from mission.fence import polygon_items
from mission.items import home_item, waypoint_wall
from test_mavlink_failsafe import _app

#: a strip the robot (starting at (1, 1), facing up) leaves by driving up past y = 1.5
STRIP = [(0.5, 0.5), (3.0, 0.5), (3.0, 1.5), (0.5, 1.5)]


def _ticks(app, s, until=None):
    for _ in range(int(s * app.params.ctrl_rate_hz)):
        app.tick()
        if until is not None and until():
            return


def _drive_up(app, to_y=2.5):
    p = app.params
    app.vehicle.mission._store([home_item(p), waypoint_wall(1, 1.0, to_y, p)])
    assert app.set_mode(modes.AUTO) is None and app.arm(True, False) is None


def test_a_mission_crossing_a_shrunk_fence_ends_in_hold_with_the_fan_on():
    app = _app(mis_speed_mps=0.1)
    p = app.params
    _drive_up(app)
    _ticks(app, 1.0)
    assert app.mode is modes.AUTO and app.plan is not None
    # the fence shrinks while the robot drives (an upload is accepted in any mode)
    assert app.vehicle.fence.store(polygon_items(0, STRIP, p)) == ()
    _ticks(app, 20.0, until=lambda: app.mode is modes.HOLD)
    assert app.mode is modes.HOLD and [f.name for f in app.failsafes.active] == ["fence"]
    assert any("failsafe fence: beyond the geofence, action hold" in t for _, _, t in app.events)
    e = app.sample.estimate
    # stopped just past the edge: the margin plus the persistence at 0.1 m/s, plus the stop
    assert 1.5 + p.fs_fence_margin_m < e.y_m < 1.5 + p.fs_fence_margin_m + 0.1 * p.fs_fence_persist_s + 0.1
    _ticks(app, 2.0)
    assert app.hw.cmd[0] == 0.0 and app.hw.cmd[1] == 0.0  # tracks stopped
    assert app.record.fan_rpm > 0.0 and app.sample.dp_pa >= app.dp_min_pa  # suction held
    y_hold = app.sample.estimate.y_m
    _ticks(app, 1.0)
    assert abs(app.sample.estimate.y_m - y_hold) < 0.01  # it stays
    # AUTO again: the rest of the mission never comes back into the fence: refused, with the reason
    why = app.set_mode(modes.AUTO)
    assert why and "never comes into the fence" in why and app.mode is modes.HOLD, why
    # cleared: the wall is the fence, the breach clears
    app.vehicle.fence.clear()
    _ticks(app, 0.1)
    assert not app.failsafes.active
    app.close()


def test_auto_refuses_a_mission_the_fence_excludes_but_drives_back_in():
    app = _app()
    p = app.params
    app.vehicle.fence.store(polygon_items(0, STRIP, p))
    app.vehicle.mission._store([home_item(p), waypoint_wall(1, 1.0, 2.5, p)])
    assert app.arm(True, False) is None
    why = app.set_mode(modes.AUTO)
    assert why and "leaves the fence" in why and app.mode is modes.HOLD
    # from outside (the fence moved away from the robot) a path back into it is driven
    app.vehicle.fence.store(polygon_items(0, [(0.5, 1.5), (3.0, 1.5), (3.0, 3.0), (0.5, 3.0)], p))
    assert app.set_mode(modes.AUTO) is None and app.mode is modes.AUTO
    app.close()


def test_breach_persistence_and_action_none():
    app = _app(fs_fence_action="none")
    p = app.params
    _drive_up(app, 1.2)
    app.vehicle.fence.store(polygon_items(0, [(2.0, 2.0), (4.0, 2.0), (4.0, 4.0)], p))  # robot outside
    _ticks(app, p.fs_fence_persist_s - 0.1)
    assert not app.failsafes.active
    _ticks(app, 0.2)
    assert [f.name for f in app.failsafes.active] == ["fence"]
    assert app.mode is modes.AUTO  # 'none': reported only
    app.close()


def test_disarmed_outside_is_not_a_failsafe_but_arming_is_refused():
    app = _app()
    app.vehicle.fence.store(polygon_items(0, [(2.0, 2.0), (4.0, 2.0), (4.0, 4.0)], app.params))
    _ticks(app, 1.0)
    assert not app.failsafes.active
    e = app.sample.estimate
    assert app.vehicle.fence.breached(e.x_m, e.y_m)  # breached all the same (SYS_STATUS says so)
    why = app.arm(True, False)
    assert why and "outside the geofence" in why and not app.armed  # ArduPilot's pre-arm check
    assert app.arm(True, True) is None and app.armed  # force-arm overrides it (to drive back in)
    app.close()


def _clear_all(app, mission_type):
    """MISSION_CLEAR_ALL from a ground station: the MISSION_ACK's type."""
    sent = []
    app.vehicle.mission.send = sent.append
    m = ml.MAVLink(None, srcSystem=255, srcComponent=190).mission_clear_all_encode(1, 1, mission_type)
    m.pack(ml.MAVLink(None, srcSystem=255, srcComponent=190))
    app.vehicle.mission.handle(m)
    (ack,) = [a for a in sent if a.get_type() == "MISSION_ACK"]
    return ack.type


def test_clear_all_refused_while_driving_clears_nothing():
    """MISSION_CLEAR_ALL of type ALL while driving is DENIED (the mission's clear is refused)
    and leaves the fence in force as well; a fence-only clear is taken in any mode."""
    app = _app(mis_speed_mps=0.1)
    p = app.params
    box = polygon_items(0, [(0.5, 0.5), (3.0, 0.5), (3.0, 3.0), (0.5, 3.0)], p)
    assert app.vehicle.fence.store(box) == ()
    _drive_up(app)
    _ticks(app, 0.5)
    assert app.mode is modes.AUTO and app.plan is not None
    assert _clear_all(app, ml.MAV_MISSION_TYPE_ALL) == ml.MAV_MISSION_DENIED
    assert app.vehicle.fence.items == box and len(app.items) == 2 and app.mode is modes.AUTO
    assert _clear_all(app, ml.MAV_MISSION_TYPE_FENCE) == ml.MAV_MISSION_ACCEPTED
    assert app.vehicle.fence.items == [] and len(app.items) == 2
    assert app.vehicle.fence.store(box) == ()
    app.arm(False, False)
    assert _clear_all(app, ml.MAV_MISSION_TYPE_ALL) == ml.MAV_MISSION_ACCEPTED
    assert app.vehicle.fence.items == [] and app.items == []
    app.close()
