"""One commanding ground station and the arming checks (issue 11, parts 3 and 4).

- Pre-arm, as ArduPilot's: refused with the reason while suction is below dp_min (force-arm
  cannot override that), the estimator is FAILED, or the station asking sent no HEARTBEAT
  (no commanding ground station); force-arm (21196) overrides the last two. The no-link
  LocalLink (``sitl run``) arms without a ground station.
- While armed only the station that armed (or the listed ones, mav_gcs_sysid..hi) commands,
  writes missions and parameters; the others get DENIED with a STATUSTEXT; reads stay open.
- The ground-station failsafe watches the station in control, not anyone's heartbeat.

In-process tests hand the vehicle packed messages (with their sender's system id) and read
what it sends back; one test runs the same over loopback UDP with two pymavlink stations.
"""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import common as ml

from common.messages import Health
from companion.mavlink import modes
from companion.mavlink.commands import ARM_FORCE_MAGIC
from companion.params import Params
from mavlink_support import Gcs, running_companion
from mission.items import home_item, waypoint_wall
from sitl.companion_sim import build_companion

ARM = ml.MAV_CMD_COMPONENT_ARM_DISARM


class Station:
    """A ground station in process: packs messages as system ``sysid`` and hands them to the
    vehicle; ``out`` is what the vehicle sent, ``said`` its STATUSTEXTs."""

    def __init__(self, app, sysid: int, out: list, said: list) -> None:
        self.app, self.mav = app, ml.MAVLink(None, srcSystem=sysid, srcComponent=190)
        self.out, self.said = out, said

    def deliver(self, msg) -> None:
        msg.pack(self.mav)  # sets the header: the sender's system id
        self.app.vehicle._dispatch(msg, self.app.wall_clock())

    def heartbeat(self) -> None:
        self.deliver(self.mav.heartbeat_encode(ml.MAV_TYPE_GCS, ml.MAV_AUTOPILOT_INVALID, 0, 0, 0))

    def command(self, cmd: int, *p: float) -> int:
        p = list(p) + [0.0] * (7 - len(p))
        self.out.clear()
        self.deliver(self.mav.command_long_encode(1, 1, cmd, 0, *p))
        (ack,) = [m for m in self.out if m.get_type() == "COMMAND_ACK"]
        return ack.result


def _in_process(make_companion, **over):
    app = make_companion(Params(estimator="truth", **over))
    out, said = [], []
    app.vehicle.send = out.append
    app.vehicle.statustext = lambda sev, text: said.append(text)
    app.vehicle.params_proto.send = app.vehicle.mission.send = out.append
    app.vehicle.params_proto.statustext = app.vehicle.statustext
    app.tick()
    return app, (lambda sysid: Station(app, sysid, out, said)), out, said


def test_no_link_arms_without_a_ground_station():
    app = build_companion(Params(estimator="truth"), None)  # LocalLink, as sitl run
    assert app.arm(True, False) is None and app.armed
    app.close()


def test_prearm_checks_and_what_force_overrides(make_companion):
    app, station, out, said = _in_process(make_companion)
    a = station(255)
    assert a.command(ARM, 1) == ml.MAV_RESULT_DENIED and not app.armed
    assert "no ground station in control" in said[-1] and "255" in said[-1]
    a.heartbeat()
    app.hw.health_override = Health.FAILED
    app.tick()
    assert a.command(ARM, 1) == ml.MAV_RESULT_DENIED and "estimator not healthy (FAILED)" in said[-1]
    assert a.command(ARM, 1, ARM_FORCE_MAGIC) == ml.MAV_RESULT_ACCEPTED and app.armed
    assert a.command(ARM, 0) == ml.MAV_RESULT_ACCEPTED and not app.armed
    app.hw.health_override = None
    app.hw.dp_bias_pa = -9000.0  # the gauge reads far below dp_min
    app.tick()
    assert a.command(ARM, 1, ARM_FORCE_MAGIC) == ml.MAV_RESULT_DENIED and not app.armed
    assert "suction" in said[-1] and "force cannot override" in said[-1]
    app.hw.dp_bias_pa = 0.0
    app.tick()
    assert a.command(ARM, 1) == ml.MAV_RESULT_ACCEPTED and app.armed


def test_only_the_station_that_armed_commands_while_armed(make_companion):
    app, station, out, said = _in_process(make_companion)
    p = app.params
    items = [home_item(p), waypoint_wall(1, 1.0, 2.0, p)]
    app.vehicle.mission._store(items)
    a, b = station(255), station(254)
    a.heartbeat()
    b.heartbeat()
    assert a.command(ARM, 1) == ml.MAV_RESULT_ACCEPTED and app.vehicle.control.owner == 255
    # the other station: every write denied, with the reason (rate-limited: the first one)
    said.clear()
    for cmd, args in ((ARM, (0,)), (ml.MAV_CMD_DO_SET_MODE, (1, 10)), (ml.MAV_CMD_MISSION_START, (0,)),
                      (ml.MAV_CMD_NAV_RETURN_TO_LAUNCH, ()), (ARM, (0, ARM_FORCE_MAGIC))):
        assert b.command(cmd, *args) == ml.MAV_RESULT_DENIED, cmd
    assert "ground station 255 is in control" in said[0]
    out.clear()
    b.deliver(b.mav.mission_clear_all_encode(1, 1))
    b.deliver(b.mav.mission_count_encode(1, 1, 5))
    b.deliver(b.mav.param_set_encode(1, 1, b"CTRL_KX", 0.1, ml.MAV_PARAM_TYPE_REAL32))
    b.deliver(b.mav.set_mode_encode(1, 1, 15))
    acks = [m.type for m in out if m.get_type() == "MISSION_ACK"]
    assert acks == [ml.MAV_MISSION_DENIED] * 2
    (pv,) = [m for m in out if m.get_type() == "PARAM_VALUE"]
    assert pv.param_value == pytest.approx(p.Kx)
    assert app.armed and app.mode is modes.HOLD and app.items == items and app.params == p
    # reads stay open
    assert b.command(ml.MAV_CMD_REQUEST_MESSAGE, ml.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ml.MAV_RESULT_ACCEPTED
    b.deliver(b.mav.param_request_read_encode(1, 1, b"CTRL_KX", -1))
    b.deliver(b.mav.mission_request_list_encode(1, 1))
    types = {m.get_type() for m in out}
    assert {"PARAM_VALUE", "MISSION_COUNT", "AUTOPILOT_VERSION"} <= types
    # the station in control commands; once disarmed, the other may arm
    assert a.command(ml.MAV_CMD_DO_SET_MODE, 1, 10) == ml.MAV_RESULT_ACCEPTED and app.mode is modes.AUTO
    a.deliver(a.mav.param_set_encode(1, 1, b"CTRL_KX", 0.6, ml.MAV_PARAM_TYPE_REAL32))
    assert app.params.Kx == pytest.approx(0.6)
    assert a.command(ARM, 0) == ml.MAV_RESULT_ACCEPTED and not app.armed
    assert b.command(ARM, 1) == ml.MAV_RESULT_ACCEPTED and app.vehicle.control.owner == 254


def test_allowed_system_ids(make_companion):
    app, station, out, said = _in_process(make_companion, mav_gcs_sysid=250, mav_gcs_sysid_hi=251)
    a, b, c = station(250), station(251), station(255)
    for s in (a, b, c):
        s.heartbeat()
    assert c.command(ARM, 1, ARM_FORCE_MAGIC) == ml.MAV_RESULT_DENIED and not app.armed
    assert "not an allowed ground station (250..251)" in said[-1]
    assert a.command(ARM, 1) == ml.MAV_RESULT_ACCEPTED
    assert b.command(ml.MAV_CMD_DO_SET_MODE, 1, 15) == ml.MAV_RESULT_ACCEPTED and app.mode is modes.GUIDED
    assert c.command(ml.MAV_CMD_DO_SET_MODE, 1, 4) == ml.MAV_RESULT_DENIED and app.mode is modes.GUIDED


def test_gcs_failsafe_watches_the_station_in_control(make_companion, manual_clock):
    app = make_companion(Params(estimator="truth", fs_gcs_timeout_s=1.0), wall_clock=manual_clock)
    app.vehicle.send = lambda m: None
    a, b = (Station(app, s, [], []) for s in (255, 254))
    a.heartbeat()
    b.heartbeat()
    a.out = []
    app.vehicle.send = a.out.append
    assert a.command(ARM, 1) == ml.MAV_RESULT_ACCEPTED
    for _ in range(20):  # 2 s: the other station keeps beating, the one in control is silent
        manual_clock.advance(0.1)
        b.heartbeat()
        app.tick()
    assert "gcs" in [f.name for f in app.failsafes.active] and app.mode is modes.HOLD
    a.heartbeat()
    app.tick()
    assert not app.failsafes.active


@pytest.mark.process
def test_second_station_denied_over_udp():
    """(A udpin vehicle answers whoever spoke last: the ACKs are checked in process.)"""
    with running_companion(Params(estimator="truth")) as (app, port):
        a, b = Gcs(port, sysid=255), Gcs(port, sysid=254)
        try:
            a.connect()
            b.connect()
            assert a.command(ARM, 1).result == ml.MAV_RESULT_ACCEPTED
            ack = b.command(ml.MAV_CMD_DO_SET_MODE, 1, 10)
            assert ack.result == ml.MAV_RESULT_DENIED
            denied = app.vehicle.stats["denied"]
            b.mav.mission_clear_all_send(1, 1)
            b.mav.param_set_send(1, 1, b"CTRL_KX", 0.1, ml.MAV_PARAM_TYPE_REAL32)
            b.drain(0.3)
            assert app.vehicle.stats["denied"] == denied + 2
            assert app.armed and app.mode is modes.HOLD and app.params.Kx == Params().Kx
            t0 = time.monotonic()
            assert a.command(ARM, 0).result == ml.MAV_RESULT_ACCEPTED
            assert time.monotonic() - t0 < 1.0
        finally:
            a.close()
            b.close()


def test_rate_limit_once_a_second_per_key_and_bounded():
    """companion/mavlink/rate_limit.py: what the endpoint's three rate-limited texts share."""
    from companion.mavlink.rate_limit import RateLimit
    now = [10.0]
    r = RateLimit(lambda: now[0], 1.0, max_keys=3)
    assert r.due("a") and not r.due("a") and r.due("b")
    now[0] += 0.999
    assert not r.due("a") and r.due("a", now=11.0)  # the caller's time, when it has it
    assert not r.due("a") and not r.due("b", now=10.5)
    for k in range(4):
        assert r.due(k)
    assert len(r._last) <= 4 and r.due("a")  # past max_keys all were forgotten: "a" is due again
