"""The wall as a geofence (issue 13, item 4), against pymavlink as the ground station:
fence upload (MISSION_TYPE_FENCE) that shrinks the wall, clipped beyond it, malformed fences
refused with the reason while the fence in force is kept, clear back to the wall, the fence
kept across a restart, missions checked against it, SYS_STATUS's geofence bit."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink.dialects.v20 import common as ml

from companion.mavlink.fence_protocol import fence_path_for
from companion.params import Params
from mavlink_support import Gcs, running_companion
from mission.fence import CIRCLE_IN, POLY_IN, circle_item, polygon_items
from mission.items import MissionItem, WallMap, home_item, waypoint_wall
from test_mission_protocol import link, upload  # noqa: F401  (link: the fixture)

pytestmark = pytest.mark.process

P = Params()
WALL = WallMap.from_params(P)
SQUARE = [(1.0, 1.0), (5.0, 1.0), (5.0, 5.0), (1.0, 5.0)]
FENCE = 1


def fence_upload(gcs, items, over=None, legacy=False, timeout=3.0):
    """GCS side of a fence upload; ``over(seq)`` may return field overrides for one item.
    Returns (MISSION_ACK, the STATUSTEXTs seen)."""
    gcs.drain(0.02)
    gcs.mav.mission_count_send(1, 1, len(items), FENCE)
    texts = []
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = gcs.wait(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "STATUSTEXT"], 1.0)
        if m is None:
            continue
        if m.get_type() == "STATUSTEXT":
            texts.append(m)
            continue
        if m.get_type() == "MISSION_ACK":
            return m, _join(texts + _texts(gcs, raw=True))
        it = items[m.seq]
        f = dict(frame=it.frame, command=it.command, p1=it.param1, x=it.x, y=it.y)
        f.update((over(m.seq) if over else None) or {})
        if legacy:
            gcs.mav.mission_item_send(1, 1, m.seq, f["frame"], f["command"], 0, 1, f["p1"], 0, 0, 0,
                                      f["x"] / 1e7, f["y"] / 1e7, 0.0, FENCE)
        else:
            gcs.mav.mission_item_int_send(1, 1, m.seq, f["frame"], f["command"], 0, 1, f["p1"], 0, 0, 0,
                                          f["x"], f["y"], 0.0, FENCE)
    return None, _join(texts)


def _join(msgs):
    """STATUSTEXTs as texts, the chunks of a long one (MAVLink 2 id, chunk_seq) joined."""
    out, long = [], {}
    for m in msgs:
        if getattr(m, "id", 0):
            if m.id not in long:
                long[m.id] = len(out)
                out.append("")
            out[long[m.id]] += m.text
        else:
            out.append(m.text)
    return out


def _texts(gcs, t=0.3, raw=False):
    out = []
    end = time.monotonic() + t
    while time.monotonic() < end:
        m = gcs.conn.recv_match(type="STATUSTEXT", blocking=True, timeout=0.05)
        if m is not None:
            out.append(m)
    return out if raw else _join(out)


def fence_download(gcs):
    gcs.mav.mission_request_list_send(1, 1, FENCE)
    c = gcs.wait("MISSION_COUNT", cond=lambda m: m.mission_type == FENCE)
    out = []
    for k in range(c.count):
        gcs.mav.mission_request_int_send(1, 1, k, FENCE)
        out.append(gcs.wait("MISSION_ITEM_INT", cond=lambda m, k=k: m.seq == k and m.mission_type == FENCE))
    gcs.mav.mission_ack_send(1, 1, 0, FENCE)
    return out


def shrunk():
    """An inclusion square inside the wall and an exclusion circle within it."""
    return polygon_items(0, SQUARE, P) + [circle_item(4, 3.0, 3.0, 0.5, P)]


def _in_force(app):
    return [(i.command, i.x, i.y, i.param1) for i in app.vehicle.fence.items]


def test_fence_upload_shrinks_the_wall_download_returns_it_clear_returns_the_wall(link):
    app, gcs = link
    ack, texts = fence_upload(gcs, shrunk())
    assert ack.type == ml.MAV_MISSION_ACCEPTED and ack.mission_type == FENCE, texts
    assert any("fence stored: 5 items" in t for t in texts), texts
    got = fence_download(gcs)
    assert [(m.command, m.x, m.y, m.param1) for m in got] == [(i.command, i.x, i.y, i.param1) for i in shrunk()]
    f = app.vehicle.fence
    assert f.clearance(2.0, 2.0) > 0.9  # inside the square, away from the circle
    assert f.clearance(3.0, 3.0) < -0.4  # in the exclusion circle
    assert f.clearance(7.0, 7.0) < -1.9  # on the wall, outside the square
    assert not f.breached(2.0, 2.0) and f.breached(7.0, 7.0)
    # cleared: the wall is the fence again, served as its four corners
    gcs.mav.mission_clear_all_send(1, 1, FENCE)
    assert gcs.wait("MISSION_ACK", cond=lambda m: m.mission_type == FENCE).type == ml.MAV_MISSION_ACCEPTED
    got = fence_download(gcs)
    assert len(got) == 4 and all(m.command == POLY_IN and m.param1 == 4 for m in got)
    assert app.vehicle.fence.items == [] and not app.vehicle.fence.breached(7.0, 7.0)
    # an upload of 0 items clears too
    assert fence_upload(gcs, shrunk())[0].type == ml.MAV_MISSION_ACCEPTED
    assert fence_upload(gcs, [])[0].type == ml.MAV_MISSION_ACCEPTED
    assert app.vehicle.fence.items == []


def test_inclusion_beyond_the_wall_is_clipped_and_said(link):
    app, gcs = link
    big = polygon_items(0, [(-5.0, -5.0), (20.0, -5.0), (20.0, 6.0), (-5.0, 6.0)], P)
    ack, texts = fence_upload(gcs, big + [circle_item(4, 8.0, 5.0, 3.0, P, inclusion=True)])
    assert ack.type == ml.MAV_MISSION_ACCEPTED, texts
    assert sum("clipped" in t for t in texts) == 2, texts  # the polygon and the circle
    f = app.vehicle.fence
    assert f.clearance(9.0, 5.0) > 0.0  # in both zones and on the wall
    assert f.clearance(9.9, 5.0) < 0.0  # beyond the wall's usable area: not grown past it
    assert f.clearance(2.0, 2.0) < 0.0  # outside the circle
    gcs.mav.mission_clear_all_send(1, 1, FENCE)
    gcs.wait("MISSION_ACK")


def _bad_case(name):
    sq = polygon_items(0, SQUARE, P)
    bow = polygon_items(0, [(1.0, 1.0), (5.0, 5.0), (5.0, 1.0), (1.0, 5.0)], P)
    far = polygon_items(0, [(20.0, 20.0), (25.0, 20.0), (25.0, 25.0)], P)
    nan_x = {"x": math.nan}
    return {  # items, override(seq), legacy MISSION_ITEM, MISSION_ACK, words of the reason
        "count inconsistent": (sq, lambda s: {"p1": 5.0} if s == 2 else None, False,
                               ml.MAV_MISSION_INVALID_PARAM1, "declares 4 vertices"),
        "polygon cut short": (sq[:3] + [circle_item(3, 3.0, 3.0, 0.5, P)], None, False,
                              ml.MAV_MISSION_INVALID_PARAM1, "declares 4 vertices"),
        "two vertices": (polygon_items(0, SQUARE[:2], P), None, False, ml.MAV_MISSION_INVALID_PARAM1,
                         "at least 3 vertices"),
        "self-intersecting": (bow, None, False, ml.MAV_MISSION_INVALID, "intersects itself"),
        "non-finite coordinates": (sq, lambda s: nan_x if s == 1 else None, True,
                                   ml.MAV_MISSION_INVALID_PARAM5_X, "not a finite number"),
        "non-finite radius": ([circle_item(0, 3.0, 3.0, 1.0, P)], lambda s: {"p1": math.inf}, False,
                              ml.MAV_MISSION_INVALID_PARAM1, "not a finite number"),
        "unsupported command": (sq, lambda s: {"command": ml.MAV_CMD_NAV_WAYPOINT} if s == 1 else None,
                                False, ml.MAV_MISSION_UNSUPPORTED, "not a fence item"),
        "unsupported frame": (sq, lambda s: {"frame": ml.MAV_FRAME_BODY_FRD} if s == 0 else None, False,
                              ml.MAV_MISSION_UNSUPPORTED_FRAME, "in frame"),
        "off the wall": (far, None, False, ml.MAV_MISSION_INVALID, "no usable area"),
    }[name]


@pytest.mark.parametrize("name", ["count inconsistent", "polygon cut short", "two vertices",
                                  "self-intersecting", "non-finite coordinates", "non-finite radius",
                                  "unsupported command", "unsupported frame", "off the wall"])
def test_malformed_fence_refused_with_reason_fence_in_force_kept(link, name):
    app, gcs = link
    assert fence_upload(gcs, shrunk())[0].type == ml.MAV_MISSION_ACCEPTED
    before = _in_force(app)
    items, over, legacy, code, words = _bad_case(name)
    ack, texts = fence_upload(gcs, items, over, legacy=legacy)
    assert ack is not None and ack.type == code and ack.mission_type == FENCE, (name, ack, texts)
    assert any(t.startswith("fence refused") and words in t for t in texts), (name, texts)
    assert _in_force(app) == before  # nothing stored is lost
    assert len(fence_download(gcs)) == 5


def test_missions_beyond_the_fence_refused_with_the_reason(link):
    app, gcs = link
    assert fence_upload(gcs, shrunk())[0].type == ml.MAV_MISSION_ACCEPTED
    inside = [home_item(P), waypoint_wall(1, 1.5, 1.5, P), waypoint_wall(2, 2.0, 1.5, P)]
    assert upload(gcs, inside).type == ml.MAV_MISSION_ACCEPTED
    kept = list(app.items)
    cases = {  # on the wall, but beyond the fence: a waypoint outside, one in the exclusion circle,
        "outside": [home_item(P), waypoint_wall(1, 1.5, 1.5, P), waypoint_wall(2, 7.0, 2.0, P)],
        "excluded": [home_item(P), waypoint_wall(1, 3.1, 3.1, P)],
        # and a leg between two waypoints inside that crosses the circle
        "leg": [home_item(P), waypoint_wall(1, 2.0, 2.0, P), waypoint_wall(2, 4.0, 4.0, P)],
    }
    for name, items in cases.items():
        n0 = len(app.events)
        ack = upload(gcs, items)
        assert ack.type == ml.MAV_MISSION_INVALID, name
        why = [text for _, _, text in app.events[n0:] if "mission refused" in text]  # its STATUSTEXT
        assert why and ("beyond the fence" in why[0] or "leaves the fence" in why[0]), (name, why)
        assert app.items == kept
    gcs.mav.mission_clear_all_send(1, 1, FENCE)
    gcs.wait("MISSION_ACK")
    assert upload(gcs, cases["leg"]).type == ml.MAV_MISSION_ACCEPTED  # the wall alone allows them


def test_geofence_health_bit_present_enabled_healthy_inside(link):
    app, gcs = link
    gcs.mav.mission_clear_all_send(1, 1, FENCE)
    gcs.wait("MISSION_ACK")
    st = gcs.wait("SYS_STATUS", 3.0)
    bit = ml.MAV_SYS_STATUS_GEOFENCE
    assert st.onboard_control_sensors_present & bit and st.onboard_control_sensors_enabled & bit
    assert st.onboard_control_sensors_health & bit  # the robot (1, 1) is inside the wall's fence
    # a fence that leaves the robot outside: the bit clears (MAVProxy: "fence breach")
    far = polygon_items(0, [(4.0, 4.0), (6.0, 4.0), (6.0, 6.0)], P)
    assert fence_upload(gcs, far)[0].type == ml.MAV_MISSION_ACCEPTED
    st = gcs.wait("SYS_STATUS", 3.0, cond=lambda m: not m.onboard_control_sensors_health & bit)
    assert st is not None
    gcs.mav.mission_clear_all_send(1, 1, FENCE)
    gcs.wait("MISSION_ACK")
    assert gcs.wait("SYS_STATUS", 3.0, cond=lambda m: m.onboard_control_sensors_health & bit) is not None


def test_fence_kept_across_a_restart(tmp_path):
    pf = tmp_path / "wallclimb-params.json"
    with running_companion(Params(), param_file=pf) as (app, port):
        gcs = Gcs(port)
        gcs.heartbeat()
        assert fence_upload(gcs, shrunk())[0].type == ml.MAV_MISSION_ACCEPTED
        gcs.close()
    assert fence_path_for(pf).exists()
    with running_companion(Params(), param_file=pf) as (app, port):
        assert [(i.command, i.x, i.y) for i in app.vehicle.fence.items] == [(i.command, i.x, i.y) for i in shrunk()]
        gcs = Gcs(port)
        gcs.heartbeat()
        gcs.mav.mission_clear_all_send(1, 1, FENCE)
        assert gcs.wait("MISSION_ACK").type == ml.MAV_MISSION_ACCEPTED
        gcs.close()
    with running_companion(Params(), param_file=pf) as (app, _):
        assert app.vehicle.fence.items == []


def test_item_constructors_match_the_spec():
    sq = polygon_items(0, SQUARE, P)
    assert [i.param1 for i in sq] == [4.0] * 4 and all(i.mission_type == FENCE for i in sq)
    c = circle_item(0, 3.0, 3.0, 0.5, P, inclusion=True)
    assert c.command == CIRCLE_IN and c.param1 == 0.5
    x, y = WALL.latlon_to_wall(sq[2].x / 1e7, sq[2].y / 1e7)
    assert abs(x - 5.0) < 0.02 and abs(y - 5.0) < 0.02
    assert isinstance(sq[0], MissionItem)
