"""Mission files: QGroundControl .plan and QGC WPL 110 import/export, refusals naming the
line or item, and the shipped plans (mission/plans/) as references inside the wall."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from companion.params import Params
from mission import plan as mp
from mission.items import (FRAME_GLOBAL, FRAME_LOCAL_ENU, MissionItem, WallMap, build_plan, change_speed,
                           check_mission, circle_wall, has_home, renumber, waypoint_wall)
from mission.reference import Pose

PLANS = Path(__file__).resolve().parents[1] / "mission" / "plans"
P = Params()
HOME = (P.origin_lat_deg, P.origin_lon_deg, 0.0)


def sample_plan() -> mp.PlanFile:
    items = [change_speed(0, 0.07), waypoint_wall(0, 1.0, 1.5, P, hold_s=2.0),
             circle_wall(0, 2.0, 2.0, 0.4, P, 1.5, ccw=False), waypoint_wall(0, 3.0, 1.25, P),
             MissionItem(0, FRAME_LOCAL_ENU, 16, 0.0, 0.0, 0.0, math.nan, 25_000, 12_500, 0.0),
             MissionItem(0, 2, 93, 3.0, -1.0, -1.0, -1.0, 0, 0, 0.0)]
    return mp.PlanFile(renumber(items), HOME)


def test_plan_round_trip():
    pl = sample_plan()
    text = mp.dumps_plan(pl)
    doc = json.loads(text)
    assert doc["fileType"] == "Plan" and doc["version"] == 1 and doc["mission"]["version"] == 2
    assert doc["mission"]["items"][1]["params"][3] is None  # NaN is null, as QGC writes it
    assert all(it["type"] == "SimpleItem" and len(it["params"]) == 7 for it in doc["mission"]["items"])
    back = mp.loads_plan(text)
    assert mp.same_items(back.items, pl.items)
    assert back.home == pytest.approx(HOME)
    assert mp.same_items(mp.loads_plan(mp.dumps_plan(back)).items, pl.items)


def test_wpl_round_trip_home_is_line_0(tmp_path):
    pl = sample_plan()
    path = tmp_path / "m.txt"
    mp.save(pl, path)
    lines = path.read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    f = lines[1].split("\t")
    assert f[0] == "0" and f[2] == str(FRAME_GLOBAL) and f[3] == "16"
    assert float(f[8]) == pytest.approx(HOME[0]) and float(f[9]) == pytest.approx(HOME[1])
    assert len(lines) == 2 + len(pl.items)
    back = mp.load(path)
    assert mp.same_items(back.items, pl.items)
    assert back.home == pytest.approx(HOME)
    # vehicle items carry home as item 0 for the ArduPilot convention, as MAVProxy uploads
    vi = mp.vehicle_items(back, home_item=True)
    assert has_home(vi, True) and len(vi) == len(pl.items) + 1
    assert mp.same_items(mp.from_vehicle_items(vi, True).items, pl.items)
    # .plan -> WPL -> .plan
    p2 = tmp_path / "m.plan"
    mp.save(back, p2)
    assert mp.same_items(mp.load(p2).items, pl.items)


def test_mavproxy_style_wpl_reads():
    text = ("QGC WPL 110\n"
            "0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t47.397742\t8.545594\t0.000000\t1\n"
            "1\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t47.39775100\t8.54560730\t0.000000\t1\n")
    pl = mp.loads_wpl(text)
    assert pl.home == pytest.approx(HOME) and len(pl.items) == 1
    x, y = WallMap.from_params(P).latlon_to_wall(pl.items[0].x / 1e7, pl.items[0].y / 1e7)
    assert (x, y) == pytest.approx((1.0, 1.0), abs=0.02)


@pytest.mark.parametrize("text, where", [
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.3\t8.5\t0\t1\n1\t0\t3\t16\t0\t0\t0\n", "line 3"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.3\t8.5\t0\t1\n2\t0\t3\t16\t0\t0\t0\t0\t47.3\t8.5\t0\t1\n", "line 3"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.3\t8.5\t0\t1\n1\t0\t3\t16\t0\t0\t0\t0\t147.3\t8.5\t0\t1\n", "line 3"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.3\tabc\t0\t1\n", "line 2"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.3\tnan\t0\t1\n", "line 2"),
    ("QGC WPL 120\n", "line 1"),
    ("hello\n", "line 1"),
])
def test_malformed_wpl_refused_naming_the_line(text, where):
    with pytest.raises(mp.PlanError, match=where):
        mp.loads_wpl(text, "f.txt")


def _plan_doc():
    return json.loads(mp.dumps_plan(sample_plan()))


@pytest.mark.parametrize("edit, match", [
    (lambda d: d.__setitem__("fileType", "Mission"), "fileType"),
    (lambda d: d["mission"].__setitem__("version", 1), "mission version"),
    (lambda d: d["mission"]["items"][1].__setitem__("params", [0, 0, 0]), "mission item 1"),
    (lambda d: d["mission"]["items"][2]["params"].__setitem__(4, 95.0), "mission item 2: latitude"),
    (lambda d: d["mission"]["items"][3]["params"].__setitem__(5, "east"), "mission item 3"),
    (lambda d: d["mission"]["items"][3]["params"].__setitem__(4, None), "mission item 3: position"),
    (lambda d: d["mission"]["items"][0].__setitem__("type", "ComplexItem"), "mission item 0: ComplexItem"),
    (lambda d: d["mission"]["items"][4].pop("command"), "mission item 4: missing 'command'"),
    (lambda d: d["mission"].__setitem__("plannedHomePosition", [1, 2]), "plannedHomePosition"),
])
def test_malformed_plan_refused_naming_the_item(edit, match):
    d = _plan_doc()
    edit(d)
    with pytest.raises(mp.PlanError, match=match):
        mp.loads_plan(json.dumps(d), "x.plan")
    with pytest.raises(mp.PlanError, match="line 1"):
        mp.loads_plan("{ not json", "x.plan")


def test_fence_and_rally_ignored_with_a_warning():
    d = _plan_doc()
    d["rallyPoints"]["points"] = [[47.0, 8.0, 10.0]]
    assert "rallyPoints ignored" in mp.loads_plan(json.dumps(d)).warnings[0]


@pytest.mark.parametrize("path", sorted(PLANS.glob("*.plan")), ids=lambda p: p.stem)
def test_shipped_plan_becomes_a_reference_inside_the_wall(path):
    pl = mp.load(path)
    assert pl.home == pytest.approx(HOME)
    for home_item in (True, False):  # ArduPilot convention (home item 0) or not (PX4)
        items = mp.vehicle_items(pl, home_item)
        check_mission(items, P, home_item)
        plan = build_plan(items, Pose(1.0, 1.0, math.pi / 2), P, home_item=home_item)
        traj = plan.trajectory
        assert traj.duration_s > 10.0
        m = P.wall_margin_m
        for t in np.arange(0.0, traj.duration_s, 0.5):
            r = traj.at(t)
            assert P.wall_x_min_m + m - 1e-6 <= r.x_m <= P.wall_x_max_m - m + 1e-6
            assert P.wall_y_min_m + m - 1e-6 <= r.y_m <= P.wall_y_max_m - m + 1e-6
    assert len(list(PLANS.glob("*.plan"))) >= 4


def test_paper_straight_plan_speed_and_length():
    pl = mp.load(PLANS / "paper_straight.plan")
    plan = build_plan(mp.vehicle_items(pl, True), Pose(1.0, 1.0, math.pi / 2), P, home_item=True)
    r = plan.trajectory.at(5.0)
    assert r.v_mps == pytest.approx(0.055)
    assert plan.trajectory.length_m() == pytest.approx(1.65, abs=0.01)


def test_paper_circle_plan_radius():
    pl = mp.load(PLANS / "paper_circle.plan")
    plan = build_plan(mp.vehicle_items(pl, True), Pose(1.0, 1.0, math.pi / 2), P, home_item=True)
    tr = plan.trajectory
    pts = [tr.at(t) for t in np.linspace(tr.duration_s - 31.0, tr.duration_s - 0.5, 30)]
    d = [math.hypot(r.x_m - 1.575, r.y_m - 1.0) for r in pts]
    assert d == pytest.approx([0.375] * len(d), abs=0.01)
    assert pts[10].v_mps == pytest.approx(0.075)


def test_resuming_at_an_item_keeps_the_speed_the_items_before_it_set():
    """Issue 13: after a pause, `wp set` or a set-current, the mission drives at the speed of
    the last DO_CHANGE_SPEED before the current item, not at mis_speed_mps."""
    from companion.params import Params
    from mission.items import build_plan, change_speed, home_item, waypoint_wall
    from mission.reference import Pose

    p = Params()
    items = [home_item(p), change_speed(1, 0.2), waypoint_wall(2, 2.0, 1.0, p),
             waypoint_wall(3, 3.0, 1.0, p), change_speed(4, 0.1), waypoint_wall(5, 4.0, 1.0, p)]
    start = Pose(1.0, 1.0, 0.0)

    def line_speeds(first):
        plan = build_plan(items, start, p, home_item=True, first=first)
        return [pc.seg.speed_mps for pc in plan.trajectory.pieces if hasattr(pc.seg, "length_m")]

    assert line_speeds(1) == [0.2, 0.2, 0.1]
    assert line_speeds(3) == [0.2, 0.1]  # resumed after the 0.2 m/s change
    assert line_speeds(5) == [0.1]
    plain = [home_item(p), waypoint_wall(1, 2.0, 1.0, p), waypoint_wall(2, 3.0, 1.0, p)]
    plan = build_plan(plain, start, p, home_item=True, first=2)
    assert plan.trajectory.pieces[-1].seg.speed_mps == p.mis_speed_mps  # no change before: the default


def test_qgc_older_item_forms_and_a_null_home_altitude_read_as_the_current_form():
    """Issue 13: QGC still reads its older simple items (separate param1..param4; a 4-value
    params array with a "coordinate"), and writes a null home altitude: so do we."""
    text = mp.dumps_plan(sample_plan())
    doc = json.loads(text)
    cur = doc["mission"]["items"]
    old = []
    for k, d in enumerate(cur):
        d = dict(d)
        ps = d.pop("params")
        if k % 2:  # QGC's second form: 4 params and the position apart
            d["params"], d["coordinate"] = ps[:4], ps[4:]
        else:  # its first: each param its own key, type "missionItem"
            d.update({f"param{i + 1}": v for i, v in enumerate(ps[:4])}, coordinate=ps[4:],
                     type="missionItem")
        old.append(d)
    doc["mission"]["items"] = old
    doc["mission"]["plannedHomePosition"] = [HOME[0], HOME[1], None]
    got = mp.loads_plan(json.dumps(doc))
    assert mp.same_items(got.items, mp.loads_plan(text).items)
    assert got.home == (HOME[0], HOME[1], 0.0)
    doc["mission"]["items"][1]["coordinate"] = "here"
    with pytest.raises(mp.PlanError, match=r"mission item 1: coordinate must be \[lat, lon, alt\]"):
        mp.loads_plan(json.dumps(doc))


@pytest.mark.parametrize("command,name", [(183, "DO_SET_SERVO"), (177, "DO_JUMP"), (22, "NAV_TAKEOFF")])
def test_unsupported_command_refused_at_load_with_both_numbers(tmp_path, command, name):
    pl = sample_plan()
    bad = MissionItem(2, 2, command, 1.0, 1.0, 0.0, 0.0, 0, 0, 0.0)
    f = tmp_path / "bad.plan"
    mp.save(mp.PlanFile(renumber(pl.items[:2] + [bad] + pl.items[2:]), HOME), f)
    with pytest.raises(mp.PlanError, match=rf"mission item 2 of the file \(vehicle item 3 after home\): "
                                           rf"{name}\b.* is not flown by this vehicle"):
        mp.load(f)


def test_a_wpl_without_home_saved_as_plan_gets_the_wall_origin_not_0_0(tmp_path):
    wpl = tmp_path / "nohome.txt"
    wpl.write_text("QGC WPL 110\n0\t0\t2\t93\t2.0\t0\t0\t0\t0\t0\t0\t1\n", encoding="utf-8")
    pl = mp.load(wpl)
    assert pl.home is None
    out = tmp_path / "nohome.plan"
    mp.save(pl, out)
    assert json.loads(out.read_text())["mission"]["plannedHomePosition"] == [P.origin_lat_deg, P.origin_lon_deg, 0.0]


def test_a_waypoint_within_the_acceptance_radius_of_the_start_is_reached_where_the_robot_is():
    """paper_straight.plan's first waypoint lies 2.9 mm from its start; with the estimate 3-5 mm
    off, the bearing onto it was noise and the robot pivoted 0-112 deg onto it by chance."""
    start = Pose(1.0, 1.0, math.pi / 2)
    near = [waypoint_wall(0, 1.004, 0.997, P), waypoint_wall(1, 1.004, 2.0, P)]
    plan = build_plan(near, start, P, home_item=False)
    kinds = [type(pc.seg).__name__ for pc in plan.trajectory.pieces]
    assert kinds == ["Line"]  # no pivot, no leg onto the first waypoint
    assert plan.item_end_s[0] == 0.0 and plan.item_end_s[1] > 0.0
    far = [waypoint_wall(0, 1.02, 1.0, P), waypoint_wall(1, 1.02, 2.0, P)]
    kinds = [type(pc.seg).__name__ for pc in build_plan(far, start, P, home_item=False).trajectory.pieces]
    assert kinds[:2] == ["Pivot", "Line"]  # 2 cm away: driven to (mis_accept_radius_m 1 cm)
