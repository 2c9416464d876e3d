"""The control loop never waits for the link (issue 11, part 5): bounded reads, oversized
datagrams dropped unparsed, request floods rate-limited, and the mission's sideslip tables
built outside the tick so that MISSION_START answers at once.

The figures under load (tick period p99, telemetry pauses, MISSION_START of 500 circles over
MAVLink) are measured by bench/bench_link_flood.py; these tests assert the bounds on the
vehicle's own clock (manual_clock) and on loopback sockets only.
"""

from __future__ import annotations

import math
import os
import socket
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as ml  # noqa: E402

from companion.mavlink import receive_budget as rb  # noqa: E402
from companion.params import Params  # noqa: E402


def _sender():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    return s


def _port(app) -> int:
    return app.vehicle.conn.port.getsockname()[1]


def _arrived(app, timeout=2.0) -> None:
    assert app.vehicle.wait_readable(timeout), "nothing arrived on loopback"


def _frames(n, sysid=200):
    mav = ml.MAVLink(None, sysid, 190)
    return [mav.param_request_read_encode(1, 1, b"SUCT_KS", -1).pack(mav) for _ in range(n)]


def test_oversized_datagram_dropped_without_parsing(make_companion, manual_clock):
    app = make_companion(wall_clock=manual_clock)
    v = app.vehicle
    v.poll()  # the budget is attached on the first poll
    calls = []
    parse = v.mav.parse_char
    v.mav.parse_char = lambda c: calls.append(1) or parse(c)
    s = _sender()
    big = b"".join(_frames(16))  # valid frames, 288 bytes > one MAVLink 2 frame (280)
    assert len(big) > rb.MAX_FRAME_BYTES
    rx0 = v.stats["rx"]
    s.sendto(big, ("127.0.0.1", _port(app)))
    s.sendto(bytes(65000), ("127.0.0.1", _port(app)))
    _arrived(app)
    time.sleep(0.05)
    v.poll(manual_clock())
    assert v.rx_budget.stats["oversized"] == 2
    assert v.stats["rx"] == rx0 and not calls  # not a byte of it parsed
    assert s.getsockname() not in v.conn.clients  # its sender is not a client we send to
    s.sendto(_frames(1)[0], ("127.0.0.1", _port(app)))  # a real frame still is handled
    _arrived(app)
    v.poll(manual_clock())
    assert v.stats["rx"] == rx0 + 1 and calls
    s.close()


def test_burst_spread_over_periods(make_companion, manual_clock):
    app = make_companion(wall_clock=manual_clock)
    v = app.vehicle
    v.poll(manual_clock())
    s = _sender()
    n = 150
    for f in _frames(n):
        s.sendto(f, ("127.0.0.1", _port(app)))
    _arrived(app)
    time.sleep(0.1)  # all of them in the socket
    rx0 = v.stats["rx"]
    for _ in range(20):  # no time passes: a burst at most (fewer if a poll's time cap binds)
        v.poll(manual_clock())
    first = v.stats["rx"] - rx0
    assert 0 < first <= rb.RX_MSG_BURST and v.rx_budget.exhausted
    polls = 0
    while v.stats["rx"] - rx0 < n and polls < 100:  # 10 ms periods: the rest follows
        manual_clock.advance(0.01)
        before = v.stats["rx"]
        v.poll(manual_clock())
        assert v.stats["rx"] - before <= rb.RX_MSGS_PER_S * 0.01 + 1
        polls += 1
    assert v.stats["rx"] - rx0 == n, "messages lost: they wait in the socket, not dropped"
    assert polls >= 2
    s.close()


def test_param_request_list_flood_rate_limited(make_companion, manual_clock):
    app = make_companion(wall_clock=manual_clock)
    v = app.vehicle
    v.poll(manual_clock())
    s = _sender()
    mav = ml.MAVLink(None, 200, 190)
    for _ in range(30):
        s.sendto(mav.param_request_list_encode(1, 1).pack(mav), ("127.0.0.1", _port(app)))
        s.sendto(mav.mission_request_list_encode(1, 1, 0).pack(mav), ("127.0.0.1", _port(app)))
    _arrived(app)
    time.sleep(0.1)
    for _ in range(3):
        manual_clock.advance(0.01)
        v.poll(manual_clock())
    st = v.rx_budget.stats
    assert v.stats["rx"] == 60
    # PARAM_REQUEST_LIST: a burst of 2 then 1/s; MISSION_REQUEST_LIST: 5 then 5/s
    assert st["rate_limited"] >= 60 - rb.LIST_BURST - rb.MISSION_LIST_BURST - 2
    manual_clock.advance(rb.LIST_INTERVAL_S)
    s.sendto(mav.param_request_list_encode(1, 1).pack(mav), ("127.0.0.1", _port(app)))
    _arrived(app)
    limited = st["rate_limited"]
    v.poll(manual_clock())
    assert st["rate_limited"] == limited  # a second later, one is answered again
    s.close()


# --- the mission's tables, outside the tick -----------------------------------------------------
def _circles(p, n):
    from mission.items import circle_wall, home_item
    return [home_item(p)] + [circle_wall(k + 1, 1.0 + (k % 20) * 0.4, 1.0 + (k // 20) * 0.32,
                                         0.1 + 0.0002 * k, p) for k in range(n)]


def _started(manual_clock, n=499):
    from companion.scheduler import Scheduler
    from sitl.companion_sim import build_companion
    p = Params()
    app = build_companion(p, None, wall_clock=manual_clock)
    sched = Scheduler(app, record_ticks=True)  # the real-time loop: tables deferred
    app.vehicle.mission._store(_circles(p, n))
    assert app.arm(True, force=False) is None
    t0 = time.perf_counter()
    why = app.mission_start(None)
    return app, sched, why, time.perf_counter() - t0


def test_mission_start_of_500_distinct_circles_answers_at_once(manual_clock):
    from companion.scheduler import PREP_SHARE
    app, sched, why, dt = _started(manual_clock)
    assert why is None
    assert dt < 0.5, f"MISSION_START took {dt * 1e3:.0f} ms"  # ~40 ms; the target is 100 ms
    pending = app.core.drivable.pending
    assert pending.busy and pending.stats["tables"] == 0  # queued, none built yet
    manual_clock.drive(app)
    t0 = time.perf_counter()
    sched.run(duration_s=2.0)
    # one tick every period while the tables are built in the idle time
    assert len(app.tick_wall) == pytest.approx(200, abs=2)
    assert pending.stats["entries"] > 0
    assert time.perf_counter() - t0 < 2.0 * (1 + PREP_SHARE) + 5.0  # at most the prep share a period
    app.close()


def test_tables_built_outside_are_those_built_at_once():
    from companion.model import RobotModel
    from companion.sideslip_tables import TableBuilder
    from companion.drivable import DrivableReference
    from mission.reference import Arc, Pose, ReferenceTrajectory
    p = Params()
    d = DrivableReference(RobotModel(p))
    d.pending = TableBuilder(d)
    traj = ReferenceTrajectory(Pose(2.0, 2.0, 0.0), [Arc(0.123457, 360.0, 0.05)])
    d.pending.enqueue(traj)
    while d.pending.busy:
        d.pending.work(time.perf_counter() + 1.0, slice_s=1.0)
    v, w = 0.05, traj.pieces[0].turn * 0.05 / 0.123457
    assert d._table(v, w) == DrivableReference(RobotModel(p))._build(v, w)  # bit for bit


def test_circle_reached_before_its_table_is_driven_on_a_stand_in():
    from common.messages import Reference
    from companion.model import RobotModel
    from companion.sideslip_tables import TableBuilder
    from companion.drivable import DrivableReference
    p = Params()
    d = DrivableReference(RobotModel(p))
    d.pending = TableBuilder(d)
    ref = Reference(0.0, 1.0, 1.0, 0.3, 0.05, 0.05 / 0.2)
    t0 = time.perf_counter()
    out = d(ref)
    assert time.perf_counter() - t0 < 0.02  # no table built inside the tick
    assert (out.psi_rad, out.psi_dot_rps) == (ref.psi_rad, ref.psi_dot_rps)  # the path's tangent
    assert d.pending.busy  # and its table first in the queue
    while d.pending.busy:
        d.pending.work(time.perf_counter() + 1.0, slice_s=1.0)
    built = d(ref)
    assert built.psi_rad != ref.psi_rad and math.isfinite(built.psi_rad)  # the drivable heading now
    # a circle of a nearby radius, not built yet, borrows the built one scaled by its turn rate
    near = d(Reference(0.0, 1.0, 1.0, 0.3, 0.05, 0.05 / 0.21))
    assert near.psi_rad - ref.psi_rad == pytest.approx((built.psi_rad - ref.psi_rad) * 0.2 / 0.21, rel=1e-9)


def test_circle_tables_built_from_the_upload_are_those_the_plan_drives(manual_clock):
    from companion.scheduler import Scheduler
    from mission.items import change_speed, circle_wall, home_item
    from sitl.companion_sim import build_companion
    p = Params()
    app = build_companion(p, None, wall_clock=manual_clock)
    Scheduler(app)
    items = [home_item(p), circle_wall(1, 3.0, 3.0, 0.3, p), change_speed(2, 0.04),
             circle_wall(3, 5.0, 5.0, 0.4, p, ccw=False)]
    app.vehicle.mission._store(items)  # on_stored: the circles' tables queued at once
    pending = app.core.drivable.pending
    assert pending.busy
    while pending.busy:
        pending.work(time.perf_counter() + 1.0, slice_s=1.0)
    assert pending.stats["tables"] == 2
    assert app.arm(True, force=False) is None and app.mission_start(None) is None
    d = app.core.drivable
    arcs = [pc for pc in app.plan.trajectory.pieces if hasattr(pc.seg, "radius_m")]
    assert len(arcs) == 2
    for pc in arcs:  # every circle of the plan finds its table built
        assert (round(pc.seg.speed_mps, 9), round(pc.turn * pc.seg.speed_mps / pc.seg.radius_m, 9)) in d._tables
    assert all(isinstance(j, tuple) for j in pending._jobs)  # only crab angles left
    app.close()
