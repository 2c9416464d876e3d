"""Mission sanity limits (issue 11, part 6): declared once with the mission parameters
(mission/params.py), checked on every item (mission/items.py check_item) and on the whole
mission (its duration); every number flown finite; a home item stored as the vehicle's own.
Refusals answer the right MISSION_ACK and keep the stored mission."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as ml

from companion.params import Params
from mission.items import (CONDITION_DELAY, DO_CHANGE_SPEED, FRAME_GLOBAL_REL_INT, FRAME_MISSION,
                           NAV_DELAY, NAV_LOITER_TIME, MissionError, MissionItem, WallMap, build_plan,
                           change_speed, check_item, check_mission, circle_wall, home_item,
                           waypoint_wall)
from mission.reference import Pose
from test_mission_protocol import download, link, upload  # noqa: F401  (link: the fixture)

P = Params()
WALL = WallMap.from_params(P)


def _loiter_time(seq, seconds, p=P):
    c = circle_wall(seq, 5.0, 5.0, 0.5, p)
    return MissionItem(seq, c.frame, NAV_LOITER_TIME, seconds, 0.0, c.param3, 0.0, c.x, c.y, 0.0)


def _delay(seq, seconds, cmd=NAV_DELAY):
    return MissionItem(seq, FRAME_MISSION, cmd, seconds, -1.0, -1.0, -1.0, 0, 0, 0.0)


def _code(it, p=P):
    with pytest.raises(MissionError) as e:
        check_item(it, WallMap.from_params(p), p)
    return e.value


@pytest.mark.parametrize("name,item,code", [
    ("1e9 turns", circle_wall(1, 5.0, 5.0, 0.5, P, turns=1e9), ml.MAV_MISSION_INVALID_PARAM1),
    ("turns above the limit", circle_wall(1, 5.0, 5.0, 0.5, P, turns=P.mis_max_turns + 1), ml.MAV_MISSION_INVALID_PARAM1),
    ("NaN turns", circle_wall(1, 5.0, 5.0, 0.5, P, turns=math.nan), ml.MAV_MISSION_INVALID_PARAM1),
    ("loiter time 1e30 s", _loiter_time(1, 1e30), ml.MAV_MISSION_INVALID_PARAM1),
    ("NAV_DELAY 3e38 s", _delay(1, 3e38), ml.MAV_MISSION_INVALID_PARAM1),
    ("CONDITION_DELAY above the limit", _delay(1, P.mis_max_delay_s * 2, CONDITION_DELAY), ml.MAV_MISSION_INVALID_PARAM1),
    ("NaN delay", _delay(1, math.nan), ml.MAV_MISSION_INVALID_PARAM1),
    ("hold time above the limit", waypoint_wall(1, 2.0, 2.0, P, hold_s=P.mis_max_delay_s + 1), ml.MAV_MISSION_INVALID_PARAM1),
    ("NaN hold time", waypoint_wall(1, 2.0, 2.0, P, hold_s=math.nan), ml.MAV_MISSION_INVALID_PARAM1),
    ("speed 1e-30 m/s", change_speed(1, 1e-30), ml.MAV_MISSION_INVALID_PARAM2),
    ("speed above v_max_mps", change_speed(1, P.v_max_mps * 1.5), ml.MAV_MISSION_INVALID_PARAM2),
    ("infinite speed", change_speed(1, math.inf), ml.MAV_MISSION_INVALID_PARAM2),
    ("NaN radius", circle_wall(1, 5.0, 5.0, math.nan, P), ml.MAV_MISSION_INVALID_PARAM3),
    ("infinite param4", MissionItem(1, FRAME_GLOBAL_REL_INT, 16, 0.0, 0.0, 0.0, math.inf,
                                    waypoint_wall(1, 2, 2, P).x, waypoint_wall(1, 2, 2, P).y), ml.MAV_MISSION_INVALID_PARAM4),
    ("infinite z", MissionItem(1, FRAME_MISSION, DO_CHANGE_SPEED, 1.0, 0.1, -1.0, 0.0, 0, 0, -math.inf), ml.MAV_MISSION_INVALID_PARAM7),
])
def test_item_beyond_a_limit_refused_with_its_number_and_reason(name, item, code):
    e = _code(item)
    assert e.code == code, name
    assert e.seq == 1 and str(e).startswith("item 1: "), str(e)


@pytest.mark.parametrize("item", [
    circle_wall(1, 5.0, 5.0, 0.5, P, turns=P.mis_max_turns),
    _loiter_time(1, P.mis_max_delay_s),
    _delay(1, P.mis_max_delay_s),
    waypoint_wall(1, 2.0, 2.0, P, hold_s=P.mis_max_delay_s),
    change_speed(1, P.mis_speed_min_mps), change_speed(1, P.v_max_mps),
    change_speed(1, -1.0), change_speed(1, math.nan),  # unchanged (MAVLink's -1, NaN)
])
def test_item_at_a_limit_accepted(item):
    check_item(item, WALL, P)


def test_limits_are_parameters():
    p = Params(mis_max_turns=2.0, mis_max_delay_s=10.0, mis_speed_min_mps=0.02)
    assert _code(circle_wall(1, 5.0, 5.0, 0.5, p, turns=3.0), p).code == ml.MAV_MISSION_INVALID_PARAM1
    assert _code(_delay(1, 11.0), p).code == ml.MAV_MISSION_INVALID_PARAM1
    assert _code(change_speed(1, 0.01), p).code == ml.MAV_MISSION_INVALID_PARAM2
    assert "mis_max_turns" in str(_code(circle_wall(1, 5.0, 5.0, 0.5, p, turns=3.0), p))


def test_mission_longer_than_the_limit_refused_naming_the_first_item_beyond():
    p = Params(mis_max_duration_s=600.0)
    circle_s = 2 * math.pi * 0.5 / p.mis_speed_mps  # 63 s a turn
    items = [home_item(p)] + [circle_wall(k, 5.0, 5.0, 0.5, p, turns=3.0) for k in range(1, 6)]
    with pytest.raises(MissionError) as e:
        check_mission(items, p, home_item=True)
    assert e.value.code == ml.MAV_MISSION_INVALID and "mis_max_duration_s" in str(e.value)
    assert e.value.seq == 4  # 3 x 189 s end at 567 s, the 4th beyond 600 s
    assert 3 * 3 * circle_s < 600.0 < 4 * 3 * circle_s
    check_mission(items[:4], p, home_item=True)
    with pytest.raises(MissionError):  # and at MISSION_START, from where the robot is
        build_plan(items, Pose(1.0, 1.0, 0.0), p, home_item=True)


def _mission(p=P):
    return [home_item(p), waypoint_wall(1, 2.0, 2.0, p), circle_wall(2, 5.0, 5.0, 0.5, p, turns=2.0)]


@pytest.mark.process
@pytest.mark.parametrize("name,seq,over,code", [
    ("1e9 turns", 2, {"p1": 1e9}, ml.MAV_MISSION_INVALID_PARAM1),
    ("loiter time 1e30 s", 2, {"command": NAV_LOITER_TIME, "p1": 1e30}, ml.MAV_MISSION_INVALID_PARAM1),
    ("NAV_DELAY 3e38 s", 1, {"command": NAV_DELAY, "frame": FRAME_MISSION, "p1": 3e38}, ml.MAV_MISSION_INVALID_PARAM1),
    ("speed 1e-30 m/s", 1, {"command": DO_CHANGE_SPEED, "frame": FRAME_MISSION, "p2": 1e-30}, ml.MAV_MISSION_INVALID_PARAM2),
    ("NaN turns", 2, {"p1": math.nan}, ml.MAV_MISSION_INVALID_PARAM1),
])
def test_refused_over_mavlink_and_stored_mission_kept(link, name, seq, over, code):
    app, gcs = link
    assert upload(gcs, _mission()).type == ml.MAV_MISSION_ACCEPTED
    before = list(app.items)
    ack = upload(gcs, _mission(), bad=lambda s, it: over if s == seq else None)
    assert ack is not None and ack.type == code, name
    assert app.items == before


@pytest.mark.process
def test_home_item_stored_as_the_vehicles_home(link):
    app, gcs = link
    bad_home = {"p1": math.nan, "p2": math.nan, "p3": math.nan, "p4": math.nan, "x": 2**31 - 1, "z": math.nan}
    ack = upload(gcs, _mission(), bad=lambda s, it: bad_home if s == 0 else None)
    assert ack.type == ml.MAV_MISSION_ACCEPTED
    h = home_item(P, app.home.x_m, app.home.y_m)  # the vehicle's home: where the robot started
    assert app.items[0] == h  # not as received
    assert abs(h.y - home_item(P, 1.0, 1.0).y) <= 1 and abs(h.x - home_item(P, 1.0, 1.0).x) <= 1
    got = download(gcs)
    assert (got[0].x, got[0].y, got[0].frame, got[0].command) == (h.x, h.y, h.frame, h.command)
    assert all(math.isfinite(v) for v in (got[0].param1, got[0].param2, got[0].param3, got[0].param4, got[0].z))
    assert len(got) == 3 and got[2].x == _mission()[2].x


def test_plan_file_home_must_be_finite():
    from mission.plan import PlanError, loads_wpl
    text = "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.3977\t8.5456\tnan\t1\n"
    with pytest.raises(PlanError, match="home"):
        loads_wpl(text + "1\t0\t3\t16\t0\t0\t0\t0\t47.3978\t8.5457\t0\t1\n")
