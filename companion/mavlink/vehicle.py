"""The MAVLink 2 vehicle endpoint on pymavlink: identity, heartbeat, dispatch.

Identity (docs/clients.md section 1): sysid mav_sysid, compid 1 (MAV_COMP_ID_AUTOPILOT1),
MAV_TYPE_GROUND_ROVER, autopilot ARDUPILOTMEGA or PX4 as param mav_autopilot says (the
heartbeat's custom_mode, the integer parameter encoding and the home-item convention
follow it; both mode encodings are accepted either way). HEARTBEAT at 1 Hz and at once
after every arm or mode change. AUTOPILOT_VERSION announces MAVLINK2, MISSION_INT,
COMMAND_INT, MISSION_FENCE (companion/mavlink/fence_protocol.py), SET_POSITION_TARGET_LOCAL_NED
and _GLOBAL_INT (position targets in GUIDED, companion/mavlink/guidance.py) and the parameter
encoding in use: nothing else (no FTP, rally, float missions, velocity or attitude targets).
The companion's own logs are listed, downloaded and erased with the MAVLink log protocol
(companion/mavlink/log_protocol.py), which has no capability bit.

Who may talk to it: MAVLink 2 signing (companion/mavlink/signing.py, parameter mav_signing)
decides which messages are dispatched at all; one commanding ground station
(companion/mavlink/gcs_control.py) decides whose writes are accepted while armed.

The endpoint never blocks: ``poll(now)`` reads what has arrived and sends what is due.
Everything from the link is untrusted: a message that fails to parse is dropped by
pymavlink (counted in ``stats['bad']``), and an exception in a handler is caught,
reported with a STATUSTEXT and counted, never raised into the control loop.
"""

from __future__ import annotations

import os
import select
import time
from typing import Callable, Protocol

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from companion.logchannels import severity_level  # noqa: E402
from companion.mavlink import modes  # noqa: E402
from companion.mavlink.commands import Commands  # noqa: E402
from companion.mavlink.fence_protocol import FenceStore, fence_path_for  # noqa: E402
from companion.mavlink.gcs_control import MISSION_WRITES, GcsControl  # noqa: E402
from companion.mavlink.guidance import MESSAGES as GUIDANCE_MESSAGES, Guidance  # noqa: E402
from companion.mavlink.log_protocol import LogProtocol, link_rate  # noqa: E402
from companion.mavlink.mission_file import MissionFile, mission_path_for  # noqa: E402
from companion.mavlink.mission_protocol import MissionProtocol  # noqa: E402
from companion.mavlink.params_protocol import ParamProtocol, ParamStore  # noqa: E402
from companion.mavlink.receive_budget import attach as attach_budget  # noqa: E402
from companion.mavlink.signing import Signing, key_path_for  # noqa: E402
from companion.mavlink.telemetry import Telemetry, VehicleSnapshot  # noqa: E402
from companion.params import Params  # noqa: E402
from mission.items import MissionItem, WallMap  # noqa: E402
from mission.items import home_item as vehicle_home_item  # noqa: E402

COMPID = 1
MAV_TYPE_GROUND_ROVER, MAV_TYPE_GCS = mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_TYPE_GCS
MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_AUTOPILOT_PX4, MAV_AUTOPILOT_INVALID = (
    mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_AUTOPILOT_INVALID)
MAV_STATE_STANDBY, MAV_STATE_ACTIVE, MAV_STATE_CRITICAL = (
    mavlink.MAV_STATE_STANDBY, mavlink.MAV_STATE_ACTIVE, mavlink.MAV_STATE_CRITICAL)
# MAVLink FTP (its own payload protocol: pymavlink has no enum for these)
FTP_OPCODE_NAK, FTP_ERR_UNKNOWN_COMMAND = 129, 9
CAP = mavlink


class VehicleCore(Protocol):
    """What the endpoint asks of the companion (companion/app.py implements it).

    The methods return None when done, or the reason for refusing.
    """
    armed: bool
    mode: modes.Mode
    failsafe_active: bool

    def arm(self, on: bool, force: bool) -> str | None: ...
    def set_mode(self, mode: modes.Mode) -> str | None: ...
    def mission_start(self, first: int | None) -> str | None: ...
    def set_current(self, seq: int) -> str | None: ...
    def mission_stored(self, items: list[MissionItem]) -> None: ...
    def upload_refusal(self) -> str | None: ...
    def params_changed(self, params: Params) -> None: ...
    def goto(self, x_m: float, y_m: float, speed_mps: float | None = None) -> str | None: ...
    def plan_goto(self, x_m: float, y_m: float, speed_mps: float | None = None): ...
    def drive_goto(self, plan, x_m: float, y_m: float) -> None: ...
    def manual_input(self, fwd: float, turn: float, sysid: int | None = None) -> bool: ...
    def snapshot(self) -> VehicleSnapshot: ...


def mission_file(param_path, warn) -> MissionFile | None:
    """Where the mission is kept across restarts (beside the parameter file), if anywhere."""
    path = mission_path_for(param_path)
    return MissionFile(path, warn) if path is not None else None


class MavlinkVehicle:
    def __init__(self, core: VehicleCore, store: ParamStore, url: str, *,
                 clock: Callable[[], float] = time.monotonic,
                 log: Callable[[str, str], None] = lambda sev, text: None,
                 on_command: Callable | None = None) -> None:
        self.core, self.store, self.clock, self.log = core, store, clock, log
        # on_command(msg, command, params, result, reason): every command answered (the log)
        self.on_command = on_command
        p = store.params
        self.sysid = p.mav_sysid
        self.identity = p.mav_autopilot
        self.conn = mavutil.mavlink_connection(url, source_system=self.sysid,
                                               source_component=COMPID, dialect="common")
        self.mav = self.conn.mav
        self.mav.robust_parsing = True
        self.wall = WallMap.from_params(p)
        self.stats = {"rx": 0, "bad": 0, "handler_errors": 0, "ignored": 0, "tx": 0, "unsigned": 0,
                      "denied": 0}
        self.signing = Signing(self.conn, key_path_for(store.path), lambda: self.store.params.mav_signing,
                               warn=lambda text: log("warning", text))
        self.control = GcsControl(lambda: self.store.params, lambda: core.armed, clock)
        self.requester: int | None = None  # system id of the command being handled (pre-arm)
        self._any_gcs = False  # a ground station's HEARTBEAT was heard (once)
        self._next_hb = 0.0
        self._statustext_id = 0
        self.fence = FenceStore(lambda: self.store.params, path=fence_path_for(store.path),
                                warn=lambda text: log("warning", text))
        self.params_proto = ParamProtocol(self.mav, store, bytewise=self.bytewise, send=self.send,
                                          statustext=self.statustext, on_change=self._params_changed)
        self.mission = MissionProtocol(
            self.mav, params=lambda: self.store.params, clock=clock, send=self.send,
            statustext=self.statustext, home_item=lambda: self.home_item,
            upload_refusal=core.upload_refusal, on_stored=core.mission_stored,
            on_set_current=core.set_current, file=mission_file(store.path, lambda text: log("warning", text)),
            home=self.home_mission_item, fence=self.fence)
        # the companion's logs (core.log_files: companion/app.py), ids from 1, or 0 as PX4's
        self.logs = LogProtocol(self.mav, getattr(core, "log_files", None), send=self.send,
                                statustext=self.statustext, armed=lambda: core.armed,
                                first_id=lambda: 0 if self.identity == "px4" else 1,
                                heard=self.control.heard.get, rate=link_rate(self.conn), clock=clock)
        self.commands = Commands(self)
        self.guidance = Guidance(self)  # go-to targets and sticks (companion/mavlink/guidance.py)
        self.telemetry = Telemetry(self)
        self.rx_budget = attach_budget(self)  # reads bounded per poll (receive_budget.py)

    # --- who is in control -----------------------------------------------------------------
    @property
    def gcs_last_heartbeat(self) -> float | None:
        """Wall time of the last HEARTBEAT of the ground station in control (the failsafe's)."""
        return self.control.last_heartbeat

    def arm_refusal(self) -> str | None:
        """Pre-arm check of the link (companion/failsafe.py): a commanding ground station."""
        return self.control.arm_refusal(self.requester, self.params.fs_gcs_timeout_s)

    def _denied(self, m, what: str) -> str | None:
        """None if the sender may write now; else the reason ('' when it was told lately)."""
        why = self.control.refusal(m.get_srcSystem(), what)
        if why is None:
            return None
        self.stats["denied"] += 1
        return why if self.control.say(m.get_srcSystem()) else ""

    # --- identity -------------------------------------------------------------------------
    @property
    def params(self) -> Params:
        return self.store.params

    @property
    def bytewise(self) -> bool:
        return self.identity == "px4"

    @property
    def home_item(self) -> bool:
        """ArduPilot convention: mission item 0 is home and is not driven."""
        return self.identity == "ardupilot"

    @property
    def autopilot(self) -> int:
        return MAV_AUTOPILOT_PX4 if self.identity == "px4" else MAV_AUTOPILOT_ARDUPILOTMEGA

    def capabilities(self) -> int:
        c = (CAP.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | CAP.MAV_PROTOCOL_CAPABILITY_MISSION_INT
             | CAP.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | CAP.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
             | CAP.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
             | CAP.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT)
        c |= (CAP.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE if self.bytewise
              else CAP.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
        return c

    # --- sending --------------------------------------------------------------------------
    def send(self, msg) -> None:
        try:
            self.mav.send(msg)
            self.stats["tx"] += 1
        except OSError:
            pass  # no route yet (udpin before the GCS spoke) or a transient send error

    def statustext(self, severity: int, text: str) -> None:
        """STATUSTEXT, in 50-byte chunks (MAVLink 2 id/chunk_seq) when longer."""
        self.log(severity_level(severity), text)
        raw = text.encode("utf-8", "replace")
        chunks = [raw[i:i + 50] for i in range(0, len(raw), 50)] or [b""]
        if len(chunks) == 1:
            self.send(self.mav.statustext_encode(severity, chunks[0]))
            return
        self._statustext_id = self._statustext_id % 65535 + 1
        if len(chunks[-1]) == 50:
            chunks.append(b"")
        for k, ch in enumerate(chunks):
            self.send(self.mav.statustext_encode(severity, ch, self._statustext_id, k))

    def heartbeat(self) -> None:
        c = self.core
        state = MAV_STATE_CRITICAL if c.failsafe_active else (MAV_STATE_ACTIVE if c.armed else MAV_STATE_STANDBY)
        self.send(self.mav.heartbeat_encode(MAV_TYPE_GROUND_ROVER, self.autopilot,
                                            modes.base_mode(c.mode, c.armed),
                                            c.mode.custom_mode(self.identity), state))
        self._next_hb = self.clock() + 1.0

    def send_autopilot_version(self) -> None:
        self.send(self.mav.autopilot_version_encode(
            self.capabilities(), (0 << 24) | (1 << 16) | (0 << 8) | 255, 0, 0, 0,
            b"wallclb\0", [0] * 8, [0] * 8, 0, 0, 0x57434C42 + self.sysid))

    def home_xy(self) -> tuple[float, float]:
        """The vehicle's home on the wall: where the robot was armed (or started), which RTL
        drives back to; the wall origin for a core that keeps none."""
        h = getattr(self.core, "home", None)
        return (h.x_m, h.y_m) if h is not None else (0.0, 0.0)

    def home_mission_item(self) -> MissionItem:
        return vehicle_home_item(self.store.params, *self.home_xy())

    def send_home(self) -> None:
        lat, lon = self.wall.wall_to_latlon(*self.home_xy())
        self.send(self.mav.home_position_encode(int(round(lat * 1e7)), int(round(lon * 1e7)), 0,
                                                0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0))

    # --- receiving ------------------------------------------------------------------------
    def _datagram_msgs(self) -> list | None:
        """Messages of one UDP datagram (None when nothing is waiting).

        Each datagram is parsed on its own: a frame truncated at its end is dropped instead
        of swallowing the start of the next datagram.
        """
        data = self.conn.recv()
        if not data:
            return None
        out = []
        mav = self.mav
        try:
            mav.buf.extend(data)
            while True:
                m = mav.parse_char(b"")
                if m is None:
                    break
                out.append(m)
        except Exception:
            self.stats["bad"] += 1
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = 8  # HEADER_LEN_V1 + 2: start looking for a new frame
        return out

    def wait_readable(self, timeout_s: float) -> bool:
        """Wait up to timeout_s for a datagram (True if one is waiting)."""
        try:
            r, _, _ = select.select([self.conn.port], [], [], max(timeout_s, 0.0))
        except (OSError, ValueError, AttributeError):
            time.sleep(max(timeout_s, 0.0))
            return False
        return bool(r)

    def poll(self, now: float | None = None, max_datagrams: int = 200) -> None:
        """Read within the receive budget (companion/mavlink/receive_budget.py: messages,
        bytes and time per call, oversized datagrams dropped unparsed, request floods
        rate-limited), then send what is due."""
        now = self.clock() if now is None else now
        budget = self.rx_budget
        budget.start(now)
        for _ in range(max_datagrams):
            if not budget.allow():
                break
            try:
                msgs = self._datagram_msgs()
            except OSError:
                break
            if msgs is None:
                break
            budget.spent(len(msgs))
            for m in msgs:
                self.stats["rx"] += 1
                if budget.limited(m, now):
                    self.stats["ignored"] += 1
                    continue
                try:
                    self._dispatch(m, now)
                except Exception as e:
                    self.stats["handler_errors"] += 1
                    self.statustext(3, f"internal error on {m.get_type()}: {type(e).__name__}: {e}")
        self.stats["unsigned"] = self.signing.rejected
        self.signing.poll()
        self.params_proto.poll()
        self.mission.poll()
        self.logs.poll(budget.deadline)  # LOG_ENTRY / LOG_DATA within their own budget
        if now >= self._next_hb:
            self.heartbeat()
        self.telemetry.poll(now)

    def _for_us(self, m) -> bool:
        ts = getattr(m, "target_system", 0)
        tc = getattr(m, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, COMPID)

    def _dispatch(self, m, now: float) -> None:
        t = m.get_type()
        if t == "BAD_DATA":
            self.stats["bad"] += 1
            return
        if m.get_srcSystem() == self.sysid and m.get_srcComponent() == COMPID:
            return  # our own echo
        if not self.signing.admit(m):
            return  # signing required and no key yet: only SETUP_SIGNING
        if t == "HEARTBEAT":
            if m.type == MAV_TYPE_GCS:
                self.control.heartbeat(m.get_srcSystem(), now)
                if not self._any_gcs:  # a listening vehicle (udpin) answers its first GCS at once
                    self._any_gcs = True
                    self.heartbeat()
            return
        if not self._for_us(m):
            self.stats["ignored"] += 1
            return
        if t in ("COMMAND_LONG", "COMMAND_INT"):
            self.commands.handle(m)
        elif t in GUIDANCE_MESSAGES:
            self.guidance.handle(m, now)
        elif t == "SET_MODE":
            why = self._denied(m, "SET_MODE")
            if why is None:
                mode = modes.decode(m.custom_mode, 0, m.base_mode)
                why = self.core.set_mode(mode) if mode else f"SET_MODE custom_mode {m.custom_mode} unknown"
            if why:
                self.statustext(4, why)
        elif t == "PARAM_SET" and (why := self._denied(m, "param set")) is not None:
            self.params_proto.refuse(m, why)
        elif t in MISSION_WRITES and (why := self._denied(m, t)) is not None:
            self._mission_denied(m, why)
        elif t == "SETUP_SIGNING":
            self._if_allowed(m, "signing setup", lambda: self._setup_signing(m))
        elif t == "LOG_ERASE":  # a destructive write: signed like all, and from a station in control
            self._if_allowed(m, "log erase", self.logs.erase)
        elif t == "FILE_TRANSFER_PROTOCOL":
            self._ftp_nak(m)
        elif self.params_proto.handle(m) or self.mission.handle(m) or self.logs.handle(m):
            pass
        else:
            self.stats["ignored"] += 1

    def _if_allowed(self, m, what: str, act: Callable[[], None]) -> None:
        """Do a write if its sender may; else say why (rate-limited per station)."""
        why = self._denied(m, what)
        if why is None:
            act()
        elif why:
            self.statustext(4, why)

    def _setup_signing(self, m) -> None:
        ok, why = self.signing.setup(m, self.core.armed)
        self.statustext(6 if ok else 4, why)

    def _mission_denied(self, m, why: str) -> None:
        if m.get_type() != "MISSION_SET_CURRENT":
            self.send(self.mav.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(),
                                                  mavlink.MAV_MISSION_DENIED, getattr(m, "mission_type", 0)))
        if why:
            self.statustext(4, why)

    def _ftp_nak(self, m) -> None:
        """MAVFTP is not supported: NAK every request (MAVProxy then falls back at once)."""
        pl = bytes(m.payload)
        if len(pl) < 12:
            return
        seq = int.from_bytes(pl[0:2], "little")
        session, opcode = pl[2], pl[3]
        out = bytearray(251)
        out[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        out[2], out[3], out[4], out[5] = session, FTP_OPCODE_NAK, 1, opcode
        out[12] = FTP_ERR_UNKNOWN_COMMAND
        self.send(self.mav.file_transfer_protocol_encode(0, m.get_srcSystem(), m.get_srcComponent(), out))

    # --- events from the companion ---------------------------------------------------------
    def _params_changed(self, params: Params) -> None:
        self.wall = WallMap.from_params(params)
        self.telemetry.apply_params(params)
        self.core.params_changed(params)

    def close(self) -> None:
        self.logs.close()
        self.signing.close()
        try:
            self.conn.close()
        except Exception:
            pass
