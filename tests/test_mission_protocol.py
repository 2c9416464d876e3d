"""Mission protocol, vehicle side, against pymavlink: upload, download, clear, set current,
fence/rally, and bad input refused without touching the stored mission."""

from __future__ import annotations

import math
import time

import pytest

from companion.params import Params
from mavlink_support import Gcs, running_companion
from mission.items import WallMap, home_item, waypoint_wall
from pymavlink.dialects.v20 import common as ml
pytestmark = pytest.mark.process  # every test here talks over loopback UDP or to a subprocess

P = Params()


def wp_items(n, x0=1.0, y0=1.0):
    items = [home_item(P)]
    for k in range(1, n):
        items.append(waypoint_wall(k, x0 + 0.01 * k, y0 + 0.5 * (k % 2), P))
    return items


def send_item(gcs, it, seq=None, **over):
    f = dict(frame=it.frame, command=it.command, p1=it.param1, p2=it.param2, p3=it.param3,
             p4=it.param4, x=it.x, y=it.y, z=it.z)
    f.update(over)
    gcs.mav.mission_item_int_send(1, 1, it.seq if seq is None else seq, f["frame"], f["command"], 0, 1,
                                  f["p1"], f["p2"], f["p3"], f["p4"], f["x"], f["y"], f["z"], 0)


def upload(gcs, items, bad=None, timeout=3.0):
    """GCS side of an upload; ``bad(seq, item)`` may return overrides for one item."""
    gcs.drain(0.02)
    gcs.mav.mission_count_send(1, 1, len(items), 0)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = gcs.wait(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 1.0)
        if m is None:
            continue
        if m.get_type() == "MISSION_ACK":
            return m
        over = bad(m.seq, items[m.seq]) if bad else None
        send_item(gcs, items[m.seq], **(over or {}))
    return None


def download(gcs, mission_type=0):
    gcs.mav.mission_request_list_send(1, 1, mission_type)
    c = gcs.wait("MISSION_COUNT", cond=lambda m: m.mission_type == mission_type)
    out = []
    for k in range(c.count):
        gcs.mav.mission_request_int_send(1, 1, k, mission_type)
        out.append(gcs.wait("MISSION_ITEM_INT", cond=lambda m, k=k: m.seq == k))
    gcs.mav.mission_ack_send(1, 1, 0, mission_type)
    return out


@pytest.fixture(scope="module")
def link():
    with running_companion(Params(mis_timeout_s=0.2, mis_retries=2)) as (app, port):
        gcs = Gcs(port)
        gcs.connect()
        yield app, gcs
        gcs.close()


def test_upload_download_200_items_fast(link):
    app, gcs = link
    items = wp_items(200)
    t0 = time.perf_counter()
    ack = upload(gcs, items)
    dt = time.perf_counter() - t0
    assert ack.type == ml.MAV_MISSION_ACCEPTED
    assert dt < 1.0, f"200-item upload took {dt:.2f} s"
    got = download(gcs)
    # item 0 is the vehicle's home (where the robot started), not the one uploaded
    assert [(m.x, m.y, m.command, m.frame) for m in got][1:] == [(i.x, i.y, i.command, i.frame) for i in items][1:]
    assert len(app.items) == 200


def _stored(app):
    return [(i.x, i.y) for i in app.items]


def _prep(link, n=4):
    app, gcs = link
    assert upload(gcs, wp_items(n)).type == ml.MAV_MISSION_ACCEPTED
    return app, gcs, _stored(app)


@pytest.mark.parametrize("name,bad,code", [
    # every number flown is finite (mission/items.py USED_FIELDS): a NaN hold time is refused
    ("nan param1", lambda s, it: {"p1": math.nan} if s == 2 else None, ml.MAV_MISSION_INVALID_PARAM1),
    ("inf param", lambda s, it: {"p2": math.inf} if s == 2 else None, ml.MAV_MISSION_INVALID_PARAM2),
    ("out of bounds", lambda s, it: {"x": waypoint_wall(2, 50.0, 1.0, P).x, "y": waypoint_wall(2, 50.0, 1.0, P).y}
     if s == 2 else None, ml.MAV_MISSION_INVALID_PARAM6_Y),
    ("unsupported command", lambda s, it: {"command": ml.MAV_CMD_NAV_TAKEOFF} if s == 2 else None,
     ml.MAV_MISSION_UNSUPPORTED),
    ("bad frame", lambda s, it: {"frame": ml.MAV_FRAME_BODY_FRD} if s == 2 else None,
     ml.MAV_MISSION_UNSUPPORTED_FRAME),
    ("latitude out of range", lambda s, it: {"x": 95 * 10**7} if s == 3 else None, ml.MAV_MISSION_INVALID_PARAM5_X),
])
def test_bad_items_refused_stored_mission_kept(link, name, bad, code):
    app, gcs, before = _prep(link)
    ack = upload(gcs, wp_items(5, x0=2.0), bad=bad)
    if code is None:
        assert ack.type == ml.MAV_MISSION_ACCEPTED
        return
    assert ack.type == code, name
    assert _stored(app) == before


def test_count_over_limit_refused(link):
    app, gcs, before = _prep(link)
    gcs.mav.mission_count_send(1, 1, 10_000, 0)
    ack = gcs.wait("MISSION_ACK")
    assert ack.type == ml.MAV_MISSION_NO_SPACE
    assert _stored(app) == before


def test_wrong_sequence_rerequested(link):
    app, gcs, before = _prep(link)
    items = wp_items(4, x0=3.0)
    gcs.mav.mission_count_send(1, 1, 4, 0)
    r = gcs.wait("MISSION_REQUEST_INT")
    assert r.seq == 0
    send_item(gcs, items[2], seq=2)  # out of order
    r = gcs.wait("MISSION_REQUEST_INT")
    assert r.seq == 0
    for k in range(4):
        send_item(gcs, items[k])
        m = gcs.wait(["MISSION_REQUEST_INT", "MISSION_ACK"])
    assert m.get_type() == "MISSION_ACK" and m.type == ml.MAV_MISSION_ACCEPTED
    assert _stored(app)[1:] == [(i.x, i.y) for i in items][1:]  # item 0: the vehicle's home


def test_upload_halfway_times_out_and_keeps_mission(link):
    app, gcs, before = _prep(link)
    items = wp_items(6, x0=4.0)
    gcs.mav.mission_count_send(1, 1, 6, 0)
    for k in range(3):
        r = gcs.wait("MISSION_REQUEST_INT")
        send_item(gcs, items[r.seq])
    t0 = time.monotonic()
    reqs = 0
    while True:  # then go silent: the vehicle repeats its request, then cancels
        m = gcs.wait(["MISSION_REQUEST_INT", "MISSION_ACK"], 2.0)
        assert m is not None
        if m.get_type() == "MISSION_ACK":
            break
        reqs += 1
    assert m.type == ml.MAV_MISSION_OPERATION_CANCELLED
    assert reqs >= 2 and time.monotonic() - t0 < 1.5
    assert _stored(app) == before


def test_the_wall_is_the_fence_and_rally_points_are_none(link):
    app, gcs = link
    # the geofence downloads as the wall's usable area: one inclusion polygon of 4 vertices
    gcs.mav.mission_request_list_send(1, 1, 1)
    assert gcs.wait("MISSION_COUNT", cond=lambda m: m.mission_type == 1).count == 4
    wm = WallMap.from_params(P)
    corners = []
    for k in range(4):
        gcs.mav.mission_request_int_send(1, 1, k, 1)
        it = gcs.wait("MISSION_ITEM_INT", cond=lambda m, k=k: m.seq == k and m.mission_type == 1)
        assert it.command == ml.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION and it.param1 == 4
        corners.append(wm.latlon_to_wall(it.x / 1e7, it.y / 1e7))
    want = [(wm.x_min + wm.margin, wm.y_min + wm.margin), (wm.x_max - wm.margin, wm.y_min + wm.margin),
            (wm.x_max - wm.margin, wm.y_max - wm.margin), (wm.x_min + wm.margin, wm.y_max - wm.margin)]
    for (x, y), (wx, wy) in zip(corners, want):  # to the lat/lon grid's 1e-7 deg and the map's projection
        assert abs(x - wx) < 0.02 and abs(y - wy) < 0.02, (corners, want)
    gcs.mav.mission_request_list_send(1, 1, 2)
    assert gcs.wait("MISSION_COUNT", cond=lambda m: m.mission_type == 2).count == 0
    for mt in (2,):  # rally points are not supported (fence uploads: tests/test_fence_protocol.py)
        gcs.mav.mission_count_send(1, 1, 0, mt)
        assert gcs.wait("MISSION_ACK").type == ml.MAV_MISSION_ACCEPTED
        gcs.mav.mission_count_send(1, 1, 3, mt)
        assert gcs.wait("MISSION_ACK").type == ml.MAV_MISSION_UNSUPPORTED


def test_set_current_and_clear(link):
    app, gcs, before = _prep(link, 5)
    gcs.mav.mission_set_current_send(1, 1, 3)
    mc = gcs.wait("MISSION_CURRENT", cond=lambda m: m.seq == 3)
    assert mc is not None and mc.total == 4  # the spec's: home item 0 not counted, last seq == total
    ack = gcs.command(ml.MAV_CMD_DO_SET_MISSION_CURRENT, 2)
    assert ack.result == ml.MAV_RESULT_ACCEPTED
    assert gcs.command(ml.MAV_CMD_DO_SET_MISSION_CURRENT, 99).result == ml.MAV_RESULT_DENIED
    gcs.mav.mission_clear_all_send(1, 1, 0)
    assert gcs.wait("MISSION_ACK").type == ml.MAV_MISSION_ACCEPTED
    assert app.items == []
    gcs.mav.mission_request_list_send(1, 1, 0)
    assert gcs.wait("MISSION_COUNT").count == 0
    # no mission: MISSION_CURRENT's total is UINT16_MAX (the spec)
    assert gcs.wait("MISSION_CURRENT", cond=lambda m: m.total == 0xFFFF) is not None


def test_download_bad_seq_answered(link):
    app, gcs, _ = _prep(link, 3)
    gcs.mav.mission_request_int_send(1, 1, 77, 0)
    assert gcs.wait("MISSION_ACK").type == ml.MAV_MISSION_INVALID_SEQUENCE
