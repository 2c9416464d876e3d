"""What a ground station sends to drive the robot itself: GUIDED's go-to, MANUAL's sticks.

Go-to (the vehicle's side: companion/guided.py):
- MAV_CMD_DO_REPOSITION (192) as COMMAND_INT (QGC: frame GLOBAL; MAVSDK Action.goto_location:
  GLOBAL_INT; MAVProxy ``guided LAT LON ALT``: GLOBAL_RELATIVE_ALT; x, y = lat, lon x 1e7) or
  COMMAND_LONG (param5, param6 = lat, lon in degrees: float32, about 0.5 m here). param1
  ground speed (< 0 or NaN: default), param2 MAV_DO_REPOSITION_FLAGS_CHANGE_MODE (1) switches
  to GUIDED once the go-to is accepted (a refused one leaves the mode as it was; without the
  flag, outside GUIDED: DENIED, as ArduPilot Rover), param3/param4 (loiter
  radius, yaw) and the altitude are not used by a wall robot. lat = lon = 0: DENIED (Rover's).
  One COMMAND_ACK: ACCEPTED, or DENIED with the reason in a STATUSTEXT.
- SET_POSITION_TARGET_GLOBAL_INT (frames 0, 3, 5, 6, 10, 11: lat_int, lon_int) and
  SET_POSITION_TARGET_LOCAL_NED (frames LOCAL_NED 1: from the wall origin, x north = wall Y,
  y east = wall X, as LOCAL_POSITION_NED reports; LOCAL_OFFSET_NED 7: from the robot;
  BODY_NED 8 / BODY_OFFSET_NED 9: from the robot, x forward, y right), only in GUIDED.
  Only the position is used: type_mask must leave x and y (bits 0, 1) set; a velocity-,
  yaw- or acceleration-only target is not supported. These have no answer: a refusal is a
  STATUSTEXT (at most one a second) and the target is ignored.

Sticks (companion/manual.py): MANUAL_CONTROL addressed to this system (``target``; 0 is
not this system, as ArduPilot reads it) and RC_CHANNELS_OVERRIDE, counted only armed in
MANUAL and dropped silently otherwise (QGC sends its joystick in every mode).

Every one of these is a write: from a station that is not in control
(companion/mavlink/gcs_control.py) it is refused, with a STATUSTEXT at most once a second.
Signing (companion/mavlink/signing.py) has already dropped what is not admitted.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as ml

from companion.manual import RcOverride, from_manual_control
from companion.mavlink import modes
from companion.mavlink.rate_limit import RateLimit
from mission.items import GLOBAL_FRAMES

GOTO_MESSAGES = frozenset({"SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT"})
STICK_MESSAGES = frozenset({"MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE"})
MESSAGES = GOTO_MESSAGES | STICK_MESSAGES
CHANGE_MODE = ml.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
IGNORE_X, IGNORE_Y = ml.POSITION_TARGET_TYPEMASK_X_IGNORE, ml.POSITION_TARGET_TYPEMASK_Y_IGNORE
LOCAL_NED, LOCAL_OFFSET_NED = ml.MAV_FRAME_LOCAL_NED, ml.MAV_FRAME_LOCAL_OFFSET_NED
BODY_FRAMES = frozenset({ml.MAV_FRAME_BODY_NED, ml.MAV_FRAME_BODY_OFFSET_NED})


def local_target(frame: int, x: float, y: float, pose) -> tuple[float, float] | str:
    """Wall (X, Y) of a SET_POSITION_TARGET_LOCAL_NED position, or why not."""
    if not (math.isfinite(x) and math.isfinite(y)):
        return "position is not a finite number"
    if frame == LOCAL_NED:
        return y, x  # north is wall Y, east wall X, from the wall origin
    if frame == LOCAL_OFFSET_NED:
        return pose.x_m + y, pose.y_m + x
    if frame in BODY_FRAMES:  # x forward, y right of the robot
        c, s = math.cos(pose.psi_rad), math.sin(pose.psi_rad)
        return pose.x_m + x * c + y * s, pose.y_m + x * s - y * c
    return f"frame {frame} not supported (1 LOCAL_NED, 7 LOCAL_OFFSET_NED, 8 BODY_NED, 9 BODY_OFFSET_NED)"


def latlon_target(lat_e7: float, lon_e7: float, wall) -> tuple[float, float] | str:
    lat, lon = lat_e7 / 1e7, lon_e7 / 1e7
    if not (math.isfinite(lat) and math.isfinite(lon) and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        return f"latitude/longitude {lat}, {lon} invalid"
    if lat_e7 == 0 and lon_e7 == 0:
        return "latitude and longitude are 0 (no position)"
    return wall.latlon_to_wall(lat, lon)


class Guidance:
    """Dispatches the go-to and stick messages (``v``: companion.mavlink.vehicle.MavlinkVehicle)."""

    def __init__(self, v) -> None:
        self.v = v
        self.rc = RcOverride()
        self._said = RateLimit(v.clock)  # refusal text (digits left out) -> when last said
        self.counts = {"goto": 0, "sticks": 0, "sticks_dropped": 0}

    def _say(self, why: str, now: float) -> None:
        """A refusal of a message that has no answer, each kind at most once a second (a
        stream of position targets or RC overrides must not become a stream of texts)."""
        if self._said.due("".join(c for c in why if not c.isdigit()), now):
            self.v.statustext(4, why)

    # --- DO_REPOSITION (companion/mavlink/commands.py hands it here) ------------------------
    def reposition(self, m, p) -> str | None:
        """A DO_REPOSITION: None if accepted, else the reason (DENIED)."""
        core = self.v.core
        if m.get_type() == "COMMAND_INT":
            if m.frame not in GLOBAL_FRAMES:
                return f"go-to refused: frame {m.frame} is not a global (lat/lon) frame"
            target = latlon_target(m.x, m.y, self.v.wall)
        else:
            lat, lon = p[4], p[5]
            ok = lat is not None and lon is not None and math.isfinite(lat) and math.isfinite(lon)
            target = latlon_target(lat * 1e7, lon * 1e7, self.v.wall) if ok else "latitude/longitude not given"
        if isinstance(target, str):
            return f"go-to refused: {target}"
        flags = p[1] if p[1] is not None and math.isfinite(p[1]) else 0.0
        speed = p[0] if p[0] is not None and math.isfinite(p[0]) else None
        if core.mode is modes.GUIDED:
            self.counts["goto"] += 1
            return core.goto(*target, speed)
        if not int(flags) & CHANGE_MODE:
            return f"go-to refused: in {core.mode.name}, not GUIDED (param2 flag 1 changes mode)"
        self.counts["goto"] += 1
        plan = core.plan_goto(*target, speed)  # first: a refused go-to leaves the mode as it was
        if isinstance(plan, str):
            return plan
        why = core.set_mode(modes.GUIDED)
        if why:
            return why
        core.drive_goto(plan, *target)
        return None

    # --- the messages --------------------------------------------------------------------------
    def handle(self, m, now: float) -> None:
        t = m.get_type()
        # sticks drive the robot: addressed to it by its id, a broadcast (0) drives no one, as
        # ArduPilot's MANUAL_CONTROL check (the target component, 0 or ours: the vehicle's _for_us)
        if t in STICK_MESSAGES and (m.target if t == "MANUAL_CONTROL" else m.target_system) != self.v.sysid:
            self.v.stats["ignored"] += 1
            return
        act = self._stick if t in STICK_MESSAGES else self._position_target
        self.v._if_allowed(m, "manual control" if t in STICK_MESSAGES else "position target", lambda: act(m, now))

    def _stick(self, m, now: float) -> None:
        if m.get_type() == "MANUAL_CONTROL":
            stick = from_manual_control(m.x, m.y, m.r)
        else:
            why = self.rc.update(m.chan1_raw, m.chan3_raw)
            if why:
                self._say(why, now)
                return
            stick = self.rc.stick()
            if stick is None:
                return  # both channels released: no input (the timeout stops the tracks)
        key = "sticks" if self.v.core.manual_input(*stick, m.get_srcSystem()) else "sticks_dropped"
        self.counts[key] += 1

    def _position_target(self, m, now: float) -> None:
        name = "SET_POSITION_TARGET_" + ("GLOBAL_INT" if m.get_type().endswith("GLOBAL_INT") else "LOCAL_NED")
        core = self.v.core
        if core.mode is not modes.GUIDED:
            return self._say(f"{name} ignored: in {core.mode.name}, not GUIDED", now)
        if m.type_mask & (IGNORE_X | IGNORE_Y):
            return self._say(f"{name} ignored: only position targets are supported (type_mask "
                             f"{m.type_mask:#06x} ignores x or y)", now)
        if name.endswith("GLOBAL_INT"):
            target = (latlon_target(m.lat_int, m.lon_int, self.v.wall) if m.coordinate_frame in GLOBAL_FRAMES
                      else f"frame {m.coordinate_frame} is not a global (lat/lon) frame")
        else:
            target = local_target(m.coordinate_frame, m.x, m.y, core.pose())
        why = f"go-to refused: {target}" if isinstance(target, str) else core.goto(*target)
        self.counts["goto"] += 1
        if why:
            self._say(f"{name} ignored: {why}", now)
