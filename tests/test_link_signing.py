"""MAVLink 2 message signing (issue 11, part 1): companion/mavlink/signing.py.

- The key: SETUP_SIGNING only while disarmed, and while a key is set only correctly signed;
  kept in a file beside the parameters, mode 0600; the timestamp persists and never goes
  back across restarts.
- With signing required: unsigned, wrongly signed and replayed messages are not acted on
  (10,000+ of them over loopback: ARM, MISSION_START, mission writes, PARAM_SET,
  MISSION_CLEAR_ALL, SET_MODE, SETUP_SIGNING, HEARTBEAT, MAVLink 1), while the station that
  signs keeps control.
- MAVProxy's own ``signing`` module provisions the key and flies a signed session: upload,
  arm, AUTO, a parameter.
"""

from __future__ import annotations

import json
import os
import stat
import threading
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as ml

from companion.mavlink import modes
from companion.mavlink.signing import (REPLAY_MARGIN, KeyFile, key_path_for, passphrase_to_key,
                                       wall_timestamp)
from companion.params import Params
from mavlink_support import free_udp_port
from mission.items import home_item, waypoint_wall
from sitl.companion_sim import build_companion

KEY = passphrase_to_key("wall-climber")
ARM = ml.MAV_CMD_COMPONENT_ARM_DISARM


class Packer:
    """Frames as a station would send them: unsigned, or signed with ``key``."""

    def __init__(self, sysid: int = 255, key: bytes | None = None, link_id: int = 0, v1: bool = False):
        self.mav = ml.MAVLink(None, srcSystem=sysid, srcComponent=190)
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = link_id
            self.mav.signing.timestamp = wall_timestamp()
        self.v1 = v1

    def frame(self, msg) -> bytes:
        return bytes(msg.pack(self.mav, force_mavlink1=self.v1 and msg.id < 256))


def _deliver(app, raw: bytes) -> None:
    """As the vehicle's receive path does: parse (signature checked there), dispatch."""
    for m in app.vehicle.mav.parse_buffer(raw) or []:
        app.vehicle._dispatch(m, app.wall_clock())


def _setup(p: Packer, key: bytes, ts: int | None = None) -> bytes:
    return p.frame(p.mav.setup_signing_encode(1, 1, list(key), wall_timestamp() if ts is None else ts))


def test_setup_signing_key_file_and_timestamp(make_companion, param_file):
    app = make_companion(Params(estimator="truth"), param_file=param_file)
    gcs, other = Packer(), Packer(sysid=254)
    _deliver(app, _setup(gcs, KEY))  # no key yet: an unsigned SETUP_SIGNING provisions it
    assert app.vehicle.signing.key == KEY
    kf = key_path_for(param_file)
    assert kf.exists() and stat.S_IMODE(kf.stat().st_mode) == 0o600
    assert bytes.fromhex(json.loads(kf.read_text())["key"]) == KEY
    # now an unsigned one (another key) is refused, and so is one signed with a wrong key
    _deliver(app, _setup(other, passphrase_to_key("intruder")))
    _deliver(app, _setup(Packer(key=passphrase_to_key("x")), passphrase_to_key("intruder")))
    assert app.vehicle.signing.key == KEY
    # a correctly signed one replaces it, not while armed
    signed = Packer(key=KEY)
    signed.mav.signing.timestamp = app.vehicle.signing.timestamp + 1
    _deliver(app, signed.frame(signed.mav.heartbeat_encode(ml.MAV_TYPE_GCS, 8, 0, 0, 0)))
    _deliver(app, signed.frame(signed.mav.command_long_encode(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)))
    assert app.armed
    key2 = passphrase_to_key("second")
    _deliver(app, _setup(signed, key2))
    assert app.vehicle.signing.key == KEY  # armed: refused
    _deliver(app, signed.frame(signed.mav.command_long_encode(1, 1, ARM, 0, 0, 0, 0, 0, 0, 0, 0)))
    assert not app.armed
    _deliver(app, _setup(signed, key2, ts=1))  # an old timestamp: the vehicle's does not go back
    assert app.vehicle.signing.key == key2
    ts = app.vehicle.signing.timestamp
    assert ts >= wall_timestamp() - 100_000
    app.close()
    saved = json.loads(kf.read_text())["timestamp"]
    assert saved >= ts
    again = make_companion(Params(estimator="truth"), param_file=param_file)
    assert again.vehicle.signing.key == key2
    assert again.vehicle.signing.timestamp >= saved + REPLAY_MARGIN


def test_key_file_aboard_is_made_owner_only(make_companion, param_file):
    from companion.mavlink.signing import main
    kf = key_path_for(param_file)
    assert main([str(kf), "wall-climber"]) == 0  # written aboard: python -m companion.mavlink.signing
    assert stat.S_IMODE(kf.stat().st_mode) == 0o600 and KeyFile(kf).load()[0] == KEY
    os.chmod(kf, 0o644)
    app = make_companion(Params(estimator="truth"), param_file=param_file)
    assert app.vehicle.signing.key == KEY
    assert stat.S_IMODE(kf.stat().st_mode) == 0o600
    assert any("now 600" in e[2] for e in app.events)


def test_required_without_a_key_accepts_only_setup_signing(make_companion):
    app = make_companion(Params(estimator="truth", mav_signing="required"))
    gcs = Packer()
    _deliver(app, gcs.frame(gcs.mav.heartbeat_encode(ml.MAV_TYPE_GCS, 8, 0, 0, 0)))
    _deliver(app, gcs.frame(gcs.mav.command_long_encode(1, 1, ARM, 0, 1, 21196, 0, 0, 0, 0, 0)))
    assert not app.armed and not app.vehicle.control.heard
    assert app.vehicle.signing.rejected == 2
    _deliver(app, _setup(gcs, KEY))
    assert app.vehicle.signing.key == KEY
    # removing the key is refused while signing is required
    signed = Packer(key=KEY)
    signed.mav.signing.timestamp = app.vehicle.signing.timestamp + 1
    _deliver(app, _setup(signed, bytes(32), ts=0))
    assert app.vehicle.signing.key == KEY


def test_key_removed_by_a_signed_setup_when_not_required(make_companion, param_file):
    app = make_companion(Params(estimator="truth"), param_file=param_file)
    _deliver(app, _setup(Packer(), KEY))
    signed = Packer(key=KEY)
    signed.mav.signing.timestamp = app.vehicle.signing.timestamp + 1
    _deliver(app, _setup(signed, bytes(32), ts=0))
    assert app.vehicle.signing.key is None and not key_path_for(param_file).exists()


def _flood_frames(n: int, replay: list[bytes]) -> list[bytes]:
    """n frames a hostile or careless station sends: unsigned (spoofing the real station's
    system id too), signed with the wrong key, MAVLink 1, and replays of signed frames."""
    senders = [Packer(255), Packer(254), Packer(255, key=passphrase_to_key("guess"), link_id=0),
               Packer(77, key=passphrase_to_key("other"), link_id=3), Packer(255, v1=True)]
    out = []
    for i in range(n):
        s = senders[i % len(senders)]
        mav = s.mav
        msgs = (mav.command_long_encode(1, 1, ARM, 0, 1, 21196, 0, 0, 0, 0, 0),
                mav.command_long_encode(1, 1, ml.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0),
                mav.command_long_encode(1, 1, ml.MAV_CMD_DO_SET_MODE, 0, 1, 10, 0, 0, 0, 0, 0),
                mav.mission_clear_all_encode(1, 1), mav.mission_count_encode(1, 1, 3),
                mav.mission_item_int_encode(1, 1, 0, 3, 16, 0, 1, 0, 0, 0, 0, 473977420, 85455940, 0),
                mav.param_set_encode(1, 1, b"CTRL_KX", 0.1, ml.MAV_PARAM_TYPE_REAL32),
                mav.param_set_encode(1, 1, b"SUCT_KS", 3.0, ml.MAV_PARAM_TYPE_REAL32),
                mav.set_mode_encode(1, 1, 10), mav.setup_signing_encode(1, 1, [7] * 32, 1),
                mav.heartbeat_encode(ml.MAV_TYPE_GCS, 8, 0, 0, 0))
        if replay and i % 10 == 9:
            out.append(replay[i % len(replay)])
        else:
            out.append(s.frame(msgs[(i // len(senders)) % len(msgs)]))
    return out


@pytest.mark.process
@pytest.mark.slow
def test_unsigned_and_wrongly_signed_messages_are_not_acted_on(tmp_path):
    pfile = tmp_path / "params.json"
    KeyFile(key_path_for(pfile)).save(KEY, wall_timestamp())
    port = free_udp_port()
    app = build_companion(Params(estimator="truth", mav_signing="required"), f"udpin:127.0.0.1:{port}",
                          param_file=pfile)
    p = app.params
    items = [home_item(p), waypoint_wall(1, 1.0, 2.0, p)]
    app.vehicle.mission._store(items)
    th = threading.Thread(target=app.run, daemon=True)
    th.start()
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    gcs.setup_signing(KEY, sign_outgoing=True, link_id=0)
    sock = gcs.port
    try:
        # a signed PARAM_SET is acted on, and its frame replayed later is not
        good = Packer(key=KEY, link_id=9)
        replay = [good.frame(good.mav.param_set_encode(1, 1, b"CTRL_KX", 0.9, ml.MAV_PARAM_TYPE_REAL32))]
        sock.sendto(replay[0], ("127.0.0.1", port))
        _until(lambda: app.params.Kx == pytest.approx(0.9), 2.0)
        gcs.mav.param_set_send(1, 1, b"CTRL_KX", 0.56, ml.MAV_PARAM_TYPE_REAL32)
        _until(lambda: app.params.Kx == pytest.approx(0.56), 2.0)
        before, rejected0 = app.params, app.vehicle.signing.rejected
        frames = _flood_frames(10_500, replay)
        t0 = time.monotonic()
        for k in range(0, len(frames), 100):  # paced: the vehicle reads every one of them
            for f in frames[k:k + 100]:
                sock.sendto(f, ("127.0.0.1", port))
            _until(lambda: app.vehicle.signing.rejected - rejected0 >= min(k + 100, len(frames)) - 30, 3.0)
        elapsed = time.monotonic() - t0
        end = time.monotonic() + 1.0  # the last ones still in flight
        while app.vehicle.signing.rejected - rejected0 < len(frames) and time.monotonic() < end:
            time.sleep(0.01)
        refused = app.vehicle.signing.rejected - rejected0
        assert refused >= 10_000, refused
        assert not app.armed and app.mode is modes.HOLD and app.items == items
        assert app.params == before and app.vehicle.signing.key == KEY
        assert app.vehicle.commands.counts == {}  # not one command reached the command table
        assert not app.vehicle.control.heard  # nor a heartbeat the failsafe would count
        # the signed station still commands
        gcs.mav.heartbeat_send(ml.MAV_TYPE_GCS, 8, 0, 0, 0)
        time.sleep(0.1)
        gcs.mav.command_long_send(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
        _until(lambda: app.armed, 2.0)
        print(json.dumps({"refused": refused, "sent": len(frames), "seconds": round(elapsed, 2)}))
    finally:
        app.stop()
        th.join(5)
        app.close()
        gcs.close()


def _until(cond, timeout: float) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.01)
    assert cond(), "condition not reached"


@pytest.mark.process
@pytest.mark.slow
def test_mavproxy_signing_module_flies_a_signed_session(tmp_path):
    """MAVProxy's own ``signing setup`` provisions the key (signing required, none aboard);
    then a signed session: parameters, upload, arm, AUTO, a parameter set."""
    from test_mavlink_mavproxy import PLANS, MavProxy, wait_for

    from companion.mavlink.params_protocol import EXPOSED
    from mavlink_support import running_companion
    from mission import plan as mp
    passphrase = "wallclimb-signing-test"
    with running_companion(Params(mav_signing="required"), speedup=10) as (app, port):
        mpx = MavProxy(port, tmp_path)
        try:
            mpx.expect("Detected vehicle 1:1", 15.0)
            assert app.vehicle.signing.key is None
            mpx.send("module load signing")
            mpx.expect("Loaded module signing", 5.0)
            mpx.send(f"signing setup {passphrase}")
            mpx.expect("Setup signing key", 5.0)
            wait_for(lambda: app.vehicle.signing.key == passphrase_to_key(passphrase), 3.0)
            mpx.send("param fetch")
            mpx.expect(f"Received {len(EXPOSED)} parameters", 15.0)
            wpl = tmp_path / "straight.txt"
            mp.save(mp.load(PLANS / "paper_straight.plan"), wpl)
            mpx.send(f"wp load {wpl}")
            mpx.expect("Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 5.0)
            mpx.send("arm throttle")
            mpx.expect("COMPONENT_ARM_DISARM: ACCEPTED", 5.0)
            assert app.armed and app.vehicle.control.owner == 255
            mpx.send("mode AUTO")
            mpx.expect("DO_SET_MODE: ACCEPTED", 5.0)
            wait_for(lambda: app.mode.name == "AUTO" and app.plan is not None, 3.0)
            # a parameter file in MAVProxy's format, by the MAVLink id
            parm = tmp_path / "kx.parm"
            parm.write_text("CTRL_KX 0.61\n")
            mpx.send(f"param load {parm}")
            wait_for(lambda: abs(app.params.Kx - 0.61) < 1e-6, 5.0)
            mpx.expect("waypoint 2", 10.0)  # it drives: progress reaches MAVProxy, signed
            sig = app.vehicle.mav.signing
            assert sig.goodsig_count >= 5 and sig.unsigned_count == 0  # every message it acted on was signed
            assert app.vehicle.signing.key == passphrase_to_key(passphrase)
            print(json.dumps({"signed_accepted": sig.goodsig_count, "refused": app.vehicle.signing.rejected}))
        finally:
            mpx.close()


def test_timestamp_saved_as_it_moves_on(make_companion, param_file):
    """A signed station's newer timestamp moves the vehicle's on; the next periodic save (every
    SAVE_EVERY_S) writes it, so a restart never starts behind it."""
    app = make_companion(Params(estimator="truth"), param_file=param_file)
    _deliver(app, _setup(Packer(), KEY))
    signed = Packer(key=KEY)
    signed.mav.signing.timestamp = app.vehicle.signing.timestamp + 50_000_000  # 500 s ahead
    _deliver(app, signed.frame(signed.mav.heartbeat_encode(ml.MAV_TYPE_GCS, 8, 0, 0, 0)))
    ahead = app.vehicle.signing.timestamp
    assert ahead >= signed.mav.signing.timestamp - 1
    app.vehicle.signing._next_save = 0.0  # the save is due
    app.vehicle.signing.poll()
    assert json.loads(key_path_for(param_file).read_text())["timestamp"] == ahead
