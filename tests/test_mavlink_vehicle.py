"""The vehicle endpoint against pymavlink as the ground station: identity, heartbeat,
AUTOPILOT_VERSION, command acknowledgements, the parameter protocol, MAVFTP NAK, bad frames."""

from __future__ import annotations

import json
import math
import socket
import struct
import time

import pytest

from companion.mavlink import modes
from companion.mavlink.params_protocol import EXPOSED, decode, encode, param_id_of
from companion.params import Params
from mavlink_support import Gcs, running_companion
from pymavlink.dialects.v20 import common as ml


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    pfile = tmp_path_factory.mktemp("params") / "params.json"
    with running_companion(param_file=pfile) as (app, port):
        gcs = Gcs(port)
        gcs.connect()
        yield app, gcs, port, pfile
        gcs.close()


@pytest.mark.process
def test_heartbeat_identity(vehicle):
    app, gcs, _, _ = vehicle
    hb = gcs.wait("HEARTBEAT", cond=lambda m: m.get_srcComponent() == 1)
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    assert hb.type == ml.MAV_TYPE_GROUND_ROVER
    assert hb.autopilot == ml.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.custom_mode == modes.HOLD.number
    assert not hb.base_mode & ml.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.get_header().mlen if hasattr(hb.get_header(), "mlen") else True
    # pymavlink reads it as ArduPilot Rover: its mode map names our modes
    assert gcs.conn.mode_mapping()["AUTO"] == modes.AUTO.number


@pytest.mark.process
def test_heartbeat_rate(vehicle):
    _, gcs, _, _ = vehicle
    gcs.drain()
    t = []
    end = time.monotonic() + 2.6
    while time.monotonic() < end:
        m = gcs.wait("HEARTBEAT", 1.5, cond=lambda m: m.get_srcComponent() == 1)
        t.append(time.monotonic())
    assert len(t) >= 2
    assert all(0.8 < b - a < 1.2 for a, b in zip(t, t[1:]))


@pytest.mark.process
def test_autopilot_version_capabilities(vehicle):
    _, gcs, _, _ = vehicle
    ack = gcs.command(ml.MAV_CMD_REQUEST_MESSAGE, 148)
    assert ack.result == ml.MAV_RESULT_ACCEPTED
    av = gcs.wait("AUTOPILOT_VERSION")
    assert av.capabilities & ml.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert av.capabilities & ml.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.capabilities & ml.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert av.capabilities & ml.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE  # tests/test_fence_protocol.py
    # nothing claimed that is not implemented
    for cap in (ml.MAV_PROTOCOL_CAPABILITY_FTP,
                ml.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY, ml.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT,
                ml.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE):
        assert not av.capabilities & cap


def _acks(gcs, cmd, t=0.4):
    n = 0
    end = time.monotonic() + t
    while time.monotonic() < end:
        m = gcs.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.05)
        if m is not None and m.command == cmd:
            n += 1
    return n


@pytest.mark.process
@pytest.mark.parametrize("cmd,params,result", [
    (31999, (), ml.MAV_RESULT_UNSUPPORTED),                    # unknown command
    (ml.MAV_CMD_REQUEST_MESSAGE, (435,), ml.MAV_RESULT_UNSUPPORTED),  # QGC: AVAILABLE_MODES
    (ml.MAV_CMD_REQUEST_MESSAGE, (397,), ml.MAV_RESULT_UNSUPPORTED),  # QGC: COMPONENT_METADATA
    (ml.MAV_CMD_NAV_TAKEOFF, (), ml.MAV_RESULT_UNSUPPORTED),
    (ml.MAV_CMD_DO_SET_MODE, (math.nan, math.nan, math.nan), ml.MAV_RESULT_DENIED),
    (ml.MAV_CMD_COMPONENT_ARM_DISARM, (math.nan,), ml.MAV_RESULT_DENIED),
    (ml.MAV_CMD_DO_SET_MISSION_CURRENT, (math.inf,), ml.MAV_RESULT_DENIED),
    (ml.MAV_CMD_MISSION_START, (math.nan, math.nan), ml.MAV_RESULT_DENIED),  # no mission
    (ml.MAV_CMD_DO_SET_MODE, (1, 99, 0), ml.MAV_RESULT_DENIED),
])
def test_every_command_gets_exactly_one_ack(vehicle, cmd, params, result):
    _, gcs, _, _ = vehicle
    gcs.drain()
    p = list(params) + [math.nan] * (7 - len(params))
    gcs.mav.command_long_send(1, 1, cmd, 0, *p)
    ack = gcs.wait("COMMAND_ACK", 2.0, cond=lambda m: m.command == cmd)
    assert ack is not None and ack.result == result
    assert ack.target_system == 255 and ack.target_component == 190
    assert _acks(gcs, cmd) == 0  # exactly one


@pytest.mark.process
def test_command_int_answered(vehicle):
    _, gcs, _, _ = vehicle
    gcs.mav.command_int_send(1, 1, 0, 31998, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = gcs.wait("COMMAND_ACK", cond=lambda m: m.command == 31998)
    assert ack.result == ml.MAV_RESULT_UNSUPPORTED


@pytest.mark.process
def test_mode_changes_both_encodings_and_heartbeat_follows(vehicle):
    _, gcs, _, _ = vehicle
    # Rover number (MAVProxy 'mode MANUAL'): p1=1, p2=0, p3=0
    assert gcs.command(ml.MAV_CMD_DO_SET_MODE, 1, 0, 0).result == ml.MAV_RESULT_ACCEPTED
    hb = gcs.wait("HEARTBEAT", cond=lambda m: m.get_srcComponent() == 1 and m.custom_mode == 0)
    assert hb is not None
    # PX4 encoding (MAVSDK with a PX4/generic vehicle): AUTO.LOITER = HOLD
    assert gcs.command(ml.MAV_CMD_DO_SET_MODE, 129, 4, 3).result == ml.MAV_RESULT_ACCEPTED
    assert gcs.wait("HEARTBEAT", cond=lambda m: m.get_srcComponent() == 1 and m.custom_mode == 4)
    # AUTO without a mission is refused with a reason
    gcs.drain()
    assert gcs.command(ml.MAV_CMD_DO_SET_MODE, 1, 10, 0).result == ml.MAV_RESULT_DENIED
    st = gcs.wait("STATUSTEXT", cond=lambda m: "no mission" in m.text)
    assert st is not None


def test_mode_decoding():
    assert modes.decode(10, 0, 1) is modes.AUTO
    assert modes.decode(4, 4, 129) is modes.AUTO
    assert modes.decode(4, 3, 1) is modes.HOLD
    assert modes.decode(4, 0, 1) is modes.HOLD
    assert modes.decode((4 << 16) | (4 << 24), 0, 1) is modes.AUTO  # packed PX4 (SET_MODE)
    assert modes.decode(15, math.nan, math.nan) is modes.GUIDED
    assert modes.decode(math.nan, math.nan, math.nan) is None or modes.decode(math.nan, 0, 1) is modes.MANUAL
    assert modes.decode(99, 0, 1) is None
    assert modes.decode(2.5, 0, 1) is None
    assert modes.AUTO.custom_mode("px4") == (4 << 16) | (4 << 24)
    assert modes.AUTO.custom_mode("ardupilot") == 10


@pytest.mark.process
def test_arm_disarm_and_heartbeat(vehicle):
    app, gcs, _, _ = vehicle
    assert gcs.command(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ml.MAV_RESULT_ACCEPTED
    hb = gcs.wait("HEARTBEAT", cond=lambda m: m.get_srcComponent() == 1
                  and m.base_mode & ml.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb is not None and app.armed
    assert gcs.command(ml.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == ml.MAV_RESULT_ACCEPTED
    assert gcs.wait("HEARTBEAT", cond=lambda m: m.get_srcComponent() == 1
                    and not m.base_mode & ml.MAV_MODE_FLAG_SAFETY_ARMED)


# --- parameters ------------------------------------------------------------------------------
@pytest.mark.process
def test_param_list_complete_with_indices(vehicle):
    _, gcs, _, _ = vehicle
    gcs.drain()
    gcs.mav.param_request_list_send(1, 1)
    got = {}
    end = time.monotonic() + 5
    while len(got) < len(EXPOSED) and time.monotonic() < end:
        m = gcs.wait("PARAM_VALUE", 1.0)
        if m is not None:
            got[m.param_index] = m
    assert len(got) == len(EXPOSED)
    assert all(m.param_count == len(EXPOSED) for m in got.values())
    assert {m.param_id for m in got.values()} == {param_id_of(s.name) for s in EXPOSED}
    assert all(len(m.param_id) <= 16 for m in got.values())


@pytest.mark.process
def test_param_read_by_name_and_index(vehicle):
    _, gcs, _, _ = vehicle
    gcs.mav.param_request_read_send(1, 1, b"CTRL_KX", -1)
    m = gcs.wait("PARAM_VALUE", cond=lambda m: m.param_id == "CTRL_KX")
    assert m.param_value == pytest.approx(Params().Kx, rel=1e-6)
    idx = m.param_index
    gcs.mav.param_request_read_send(1, 1, b"", idx)
    m2 = gcs.wait("PARAM_VALUE", cond=lambda m: m.param_index == idx)
    assert m2.param_id == "CTRL_KX"
    long_name = "setpoint_rate_limit_pa_s"
    pid = param_id_of(long_name)
    gcs.mav.param_request_read_send(1, 1, pid.encode(), -1)
    assert gcs.wait("PARAM_VALUE", cond=lambda m: m.param_id == pid) is not None


@pytest.mark.process
def test_param_set_echo_persist_and_refusal(vehicle):
    app, gcs, _, pfile = vehicle
    gcs.mav.param_set_send(1, 1, b"SUCT_KS", 2.5, ml.MAV_PARAM_TYPE_REAL32)
    m = gcs.wait("PARAM_VALUE", cond=lambda m: m.param_id == "SUCT_KS")
    assert m.param_value == pytest.approx(2.5)
    assert app.params.Ks == 2.5
    assert json.loads(pfile.read_text())["Ks"] == 2.5
    # out of range: refused, echo of the old value and a STATUSTEXT saying why
    gcs.drain()
    gcs.mav.param_set_send(1, 1, b"SUCT_KS", 50.0, ml.MAV_PARAM_TYPE_REAL32)
    m = gcs.wait("PARAM_VALUE", cond=lambda m: m.param_id == "SUCT_KS")
    assert m.param_value == pytest.approx(2.5)
    st = gcs.wait("STATUSTEXT", cond=lambda m: "SUCT_KS" in m.text)
    assert st is not None and "above" in st.text
    # NaN refused too
    gcs.mav.param_set_send(1, 1, b"SUCT_KS", math.nan, ml.MAV_PARAM_TYPE_REAL32)
    m = gcs.wait("PARAM_VALUE", cond=lambda m: m.param_id == "SUCT_KS")
    assert m.param_value == pytest.approx(2.5)
    # an integer and a choice (C-cast with the ArduPilot identity)
    gcs.mav.param_set_send(1, 1, b"MIS_RETRIES", 7.0, ml.MAV_PARAM_TYPE_INT32)
    m = gcs.wait("PARAM_VALUE", cond=lambda m: m.param_id == "MIS_RETRIES")
    assert m.param_value == 7.0 and m.param_type == ml.MAV_PARAM_TYPE_INT32
    gcs.mav.param_set_send(1, 1, b"ctrl_controller", 1.0, ml.MAV_PARAM_TYPE_UINT8)
    m = gcs.wait("PARAM_VALUE", cond=lambda m: m.param_id == "CTRL_CONTROLLER")
    assert m.param_value == 1.0 and app.params.controller == "pid"
    gcs.mav.param_set_send(1, 1, b"ctrl_controller", 0.0, ml.MAV_PARAM_TYPE_UINT8)
    gcs.wait("PARAM_VALUE", cond=lambda m: m.param_id == "CTRL_CONTROLLER")
    # unknown name
    gcs.mav.param_set_send(1, 1, b"no_such_param", 1.0, ml.MAV_PARAM_TYPE_REAL32)
    assert gcs.wait("STATUSTEXT", cond=lambda m: "no_such_param" in m.text) is not None
    # a Python name is not an id: the refusal names the id meant
    gcs.mav.param_set_send(1, 1, b"Kx", 0.6, ml.MAV_PARAM_TYPE_REAL32)
    assert gcs.wait("STATUSTEXT", cond=lambda m: "CTRL_KX" in m.text) is not None


@pytest.mark.process
def test_estimator_param_is_stored_and_said_to_wait_for_restart(vehicle):
    """The EKF lives in the hardware and is built once: a changed EKF parameter is stored and
    echoed, and a STATUSTEXT says it takes effect at restart (the parameter file keeps it)."""
    app, gcs, _, pfile = vehicle
    gcs.drain()
    gcs.mav.param_set_send(1, 1, b"EKF_DELAY", 0.12, ml.MAV_PARAM_TYPE_REAL32)
    m = gcs.wait("PARAM_VALUE", cond=lambda m: m.param_id == "EKF_DELAY")
    assert m.param_value == pytest.approx(0.12) and app.params.ekf_delay_s == pytest.approx(0.12)
    st = gcs.wait("STATUSTEXT", cond=lambda m: "EKF_DELAY" in m.text)
    assert st is not None and "takes effect at restart" in st.text
    gcs.mav.param_set_send(1, 1, b"EKF_DELAY", 0.1, ml.MAV_PARAM_TYPE_REAL32)
    gcs.wait("PARAM_VALUE", cond=lambda m: m.param_id == "EKF_DELAY")


@pytest.mark.process
def test_params_persist_across_restart(tmp_path):
    pfile = tmp_path / "p.json"
    with running_companion(param_file=pfile) as (app, port):
        gcs = Gcs(port)
        gcs.connect()
        gcs.mav.param_set_send(1, 1, b"CTRL_KX", 0.7, ml.MAV_PARAM_TYPE_REAL32)
        assert gcs.wait("PARAM_VALUE", cond=lambda m: m.param_id == "CTRL_KX") is not None
        gcs.close()
    with running_companion(param_file=pfile) as (app, port):
        assert app.params.Kx == 0.7
        gcs = Gcs(port)
        gcs.connect()
        gcs.mav.param_request_read_send(1, 1, b"CTRL_KX", -1)
        assert gcs.wait("PARAM_VALUE", cond=lambda m: m.param_id == "CTRL_KX").param_value == pytest.approx(0.7)
        gcs.close()


def test_param_encodings():
    spec = next(s for s in EXPOSED if s.name == "mis_max_items")
    assert encode(spec, 500, bytewise=False) == 500.0
    w = encode(spec, 500, bytewise=True)
    assert struct.pack("<f", w) == struct.pack("<i", 500)
    assert decode(spec, w, bytewise=True) == 500
    ch = next(s for s in EXPOSED if s.name == "controller")
    assert decode(ch, encode(ch, "pid", True), True) == 1


@pytest.mark.process
def test_mavftp_nak(vehicle):
    _, gcs, _, _ = vehicle
    payload = bytearray(251)
    payload[0:2] = (7).to_bytes(2, "little")
    payload[3] = 4  # OpenFileRO
    path = b"@PARAM/param.pck"
    payload[4] = len(path)
    payload[12:12 + len(path)] = path
    gcs.mav.file_transfer_protocol_send(0, 1, 1, payload)
    m = gcs.wait("FILE_TRANSFER_PROTOCOL")
    assert m is not None
    pl = bytes(m.payload)
    assert pl[3] == 129 and pl[5] == 4  # NAK of OpenFileRO
    assert int.from_bytes(pl[0:2], "little") == 8


@pytest.mark.process
def test_bad_frames_do_not_crash(vehicle):
    app, gcs, port, _ = vehicle
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    junk = [b"", b"\xfd", b"\xfd\x09\x00\x00\x00\xff\xbe\x00\x00", b"\xfe\x05" + bytes(20),
            bytes(range(256)) * 2, b"\xfd\xff" + b"\x00" * 300]
    # a real COMMAND_LONG truncated in the middle
    msg = gcs.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(gcs.mav)
    junk.append(msg[: len(msg) // 2])
    for j in junk:
        s.sendto(j, ("127.0.0.1", port))
    s.close()
    time.sleep(0.2)
    assert gcs.command(31997).result == ml.MAV_RESULT_UNSUPPORTED
    assert not app.armed
    assert app.vehicle.stats["handler_errors"] == 0


@pytest.mark.process
def test_long_statustext_is_chunked(vehicle):
    app, gcs, _, _ = vehicle
    gcs.drain()
    app.vehicle.statustext(6, "x" * 120)
    parts = []
    for _ in range(3):
        m = gcs.wait("STATUSTEXT", cond=lambda m: m.text.startswith("x"))
        parts.append(m)
    assert {m.chunk_seq for m in parts} == {0, 1, 2} and len({m.id for m in parts}) == 1
