"""Mission items (MAVLink MISSION_ITEM_INT semantics) on the wall, and the reference they become.

Positions
- Global frames (0 GLOBAL, 3 GLOBAL_RELATIVE_ALT, 5 GLOBAL_INT, 6 GLOBAL_RELATIVE_ALT_INT,
  10/11 terrain): x = lat x 1e7, y = lon x 1e7, mapped onto the wall around a declared
  origin (params origin_lat_deg, origin_lon_deg): east is wall X (right), north is wall Y
  (up), equirectangular on the WGS-84 equatorial radius. Altitude (z) is ignored. This is
  the frame QGroundControl plans in, and it avoids the local-frame scaling ambiguity.
- Local frames: 1 LOCAL_NED (x north = wall Y, y east = wall X) and 4 LOCAL_ENU (x = wall X,
  y = wall Y). x, y are metres x 1e4 (the MAVLink spec; mav_local_scale='spec') or x 1e7
  (what MAVProxy and QGC send; mav_local_scale='e7').
- Frame 2 (MISSION) for items without a position.

Commands: NAV_WAYPOINT (16, p1 = hold time s), NAV_LOITER_TURNS (18, p1 turns, p3 radius m,
> 0 clockwise as the spec says), NAV_LOITER_TIME (19, p1 s, p3 radius), NAV_DELAY (93, p1 s),
CONDITION_DELAY (112, p1 s), DO_CHANGE_SPEED (178, p2 m/s, -1 or NaN = unchanged). Any other
command is refused (MAV_MISSION_UNSUPPORTED) with its number in the reason.

With the ArduPilot identity an item 0 that is a NAV_WAYPOINT in frame 0 (GLOBAL, absolute
altitude) is the home position, as MAVProxy's WPL files and QGC (ArduPilot) send it, and is
not driven; MAVSDK 4.1 sends no home item (its waypoints are frame 3), so its item 0 is
driven. With the PX4 identity every item is driven.

A mission becomes reference segments (mission/reference.py): each waypoint leg is a pivot
at the corner (skipped below mis_corner_deg) then a straight line; a circle is approached
on the line to its nearest point, pivoted onto the tangent and driven as an arc.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from pymavlink.dialects.v20 import common as ml

from common.angles import wrap_deg
from common.params import Params
from mission.reference import Arc, Hold, Line, Pivot, Pose, ReferenceTrajectory, Segment, _Piece

C = ml  # the MAVLink enums, as pymavlink's common dialect has them
NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME = (
    C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_LOITER_UNLIM, C.MAV_CMD_NAV_LOITER_TURNS, C.MAV_CMD_NAV_LOITER_TIME)
NAV_RETURN_TO_LAUNCH, NAV_DELAY, CONDITION_DELAY, DO_CHANGE_SPEED = (
    C.MAV_CMD_NAV_RETURN_TO_LAUNCH, C.MAV_CMD_NAV_DELAY, C.MAV_CMD_CONDITION_DELAY, C.MAV_CMD_DO_CHANGE_SPEED)
FRAME_GLOBAL, FRAME_LOCAL_NED, FRAME_MISSION, FRAME_GLOBAL_REL = (
    C.MAV_FRAME_GLOBAL, C.MAV_FRAME_LOCAL_NED, C.MAV_FRAME_MISSION, C.MAV_FRAME_GLOBAL_RELATIVE_ALT)
FRAME_LOCAL_ENU, FRAME_GLOBAL_INT, FRAME_GLOBAL_REL_INT = (
    C.MAV_FRAME_LOCAL_ENU, C.MAV_FRAME_GLOBAL_INT, C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
GLOBAL_FRAMES = {FRAME_GLOBAL, FRAME_GLOBAL_REL, FRAME_GLOBAL_INT, FRAME_GLOBAL_REL_INT,
                 C.MAV_FRAME_GLOBAL_TERRAIN_ALT, C.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
LOCAL_FRAMES = {FRAME_LOCAL_NED, FRAME_LOCAL_ENU}
(MISSION_ACCEPTED, MISSION_ERROR, MISSION_UNSUPPORTED_FRAME, MISSION_UNSUPPORTED, MISSION_NO_SPACE,
 MISSION_INVALID, MISSION_INVALID_PARAM1, MISSION_INVALID_PARAM2, MISSION_INVALID_PARAM3,
 MISSION_INVALID_PARAM5_X, MISSION_INVALID_PARAM6_Y, MISSION_INVALID_SEQUENCE, MISSION_DENIED,
 MISSION_OPERATION_CANCELLED) = (getattr(C, "MAV_MISSION_" + n) for n in (
    "ACCEPTED", "ERROR", "UNSUPPORTED_FRAME", "UNSUPPORTED", "NO_SPACE", "INVALID", "INVALID_PARAM1",
    "INVALID_PARAM2", "INVALID_PARAM3", "INVALID_PARAM5_X", "INVALID_PARAM6_Y", "INVALID_SEQUENCE",
    "DENIED", "OPERATION_CANCELLED"))

NAMES = {c: C.enums["MAV_CMD"][c].name.removeprefix("MAV_CMD_") for c in (
    NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH,
    C.MAV_CMD_NAV_LAND, C.MAV_CMD_NAV_TAKEOFF, NAV_DELAY, CONDITION_DELAY, C.MAV_CMD_DO_JUMP, DO_CHANGE_SPEED)}
POSITIONAL = {NAV_WAYPOINT, NAV_LOITER_TURNS, NAV_LOITER_TIME}
SUPPORTED = POSITIONAL | {NAV_DELAY, CONDITION_DELAY, DO_CHANGE_SPEED}
EARTH_R_M = 6378137.0
MIN_RADIUS_M = 0.05


class MissionError(ValueError):
    """An item (or the mission) refused: ``code`` is the MAV_MISSION_RESULT to answer."""

    def __init__(self, code: int, reason: str, seq: int | None = None):
        super().__init__(f"item {seq}: {reason}" if seq is not None else reason)
        self.code, self.reason, self.seq = code, reason, seq


@dataclass(frozen=True)
class MissionItem:
    """One item as MISSION_ITEM_INT carries it (x, y integers; see the module doc)."""
    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    current: int = 0
    autocontinue: int = 1
    mission_type: int = 0

    @classmethod
    def from_msg(cls, m) -> "MissionItem":
        """From a pymavlink MISSION_ITEM_INT (or legacy float MISSION_ITEM, converted)."""
        x, y = m.x, m.y
        if m.get_type() == "MISSION_ITEM":
            x, y = _legacy_xy(m.frame, m.x, m.y)
        return cls(int(m.seq), int(m.frame), int(m.command), float(m.param1), float(m.param2),
                   float(m.param3), float(m.param4), int(x), int(y), float(m.z), int(m.current),
                   int(m.autocontinue), int(getattr(m, "mission_type", 0)))

    def name(self) -> str:
        return NAMES.get(self.command, f"command {self.command}")


def _legacy_xy(frame: int, x: float, y: float) -> tuple[int, int]:
    """Float MISSION_ITEM x, y (degrees or metres) as MISSION_ITEM_INT integers (spec scaling)."""
    if not (math.isfinite(x) and math.isfinite(y)):
        raise MissionError(MISSION_INVALID_PARAM5_X, "x/y is not a finite number")
    k = 1e7 if frame in GLOBAL_FRAMES else 1e4
    if abs(x * k) > 2**31 - 1 or abs(y * k) > 2**31 - 1:
        raise MissionError(MISSION_INVALID_PARAM5_X, "x/y out of range")
    return round(x * k), round(y * k)


@dataclass(frozen=True)
class WallMap:
    """Maps item positions onto the wall frame and back (lat/lon around the origin)."""
    lat0_deg: float
    lon0_deg: float
    local_scale: float  # integer units per metre in local frames
    x_min: float
    x_max: float
    y_min: float
    y_max: float
    margin: float

    @classmethod
    def from_params(cls, p: Params) -> "WallMap":
        return cls(p.origin_lat_deg, p.origin_lon_deg, 1e4 if p.mav_local_scale == "spec" else 1e7,
                   p.wall_x_min_m, p.wall_x_max_m, p.wall_y_min_m, p.wall_y_max_m, p.wall_margin_m)

    def latlon_to_wall(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        k = math.pi / 180.0 * EARTH_R_M
        return ((lon_deg - self.lon0_deg) * k * math.cos(math.radians(self.lat0_deg)),
                (lat_deg - self.lat0_deg) * k)

    def wall_to_latlon(self, x_m: float, y_m: float) -> tuple[float, float]:
        k = math.pi / 180.0 * EARTH_R_M
        return (self.lat0_deg + y_m / k,
                self.lon0_deg + x_m / (k * math.cos(math.radians(self.lat0_deg))))

    def position(self, it: MissionItem) -> tuple[float, float]:
        """Wall (X, Y) in metres of a positional item, or MissionError."""
        if it.frame in GLOBAL_FRAMES:
            lat, lon = it.x / 1e7, it.y / 1e7
            if not (-90.0 <= lat <= 90.0):
                raise MissionError(MISSION_INVALID_PARAM5_X, f"latitude {lat} out of range", it.seq)
            if not (-180.0 <= lon <= 180.0):
                raise MissionError(MISSION_INVALID_PARAM6_Y, f"longitude {lon} out of range", it.seq)
            return self.latlon_to_wall(lat, lon)
        if it.frame == FRAME_LOCAL_ENU:
            return it.x / self.local_scale, it.y / self.local_scale
        if it.frame == FRAME_LOCAL_NED:
            return it.y / self.local_scale, it.x / self.local_scale
        raise MissionError(MISSION_UNSUPPORTED_FRAME,
                           f"{it.name()} in frame {it.frame}: use a global (lat/lon) or local "
                           f"(1 NED, 4 ENU) frame", it.seq)

    def check_inside(self, x: float, y: float, r: float, seq: int, frame: int = FRAME_LOCAL_ENU) -> None:
        # Which item field carries wall X: y (param6) for global and NED frames, x for ENU.
        cx, cy = ((MISSION_INVALID_PARAM5_X, MISSION_INVALID_PARAM6_Y) if frame == FRAME_LOCAL_ENU
                  else (MISSION_INVALID_PARAM6_Y, MISSION_INVALID_PARAM5_X))
        m = self.margin + r
        if not (self.x_min + m <= x <= self.x_max - m):
            raise MissionError(cx,
                               f"X = {x:.2f} m (reach {r:.2f} m) is outside the wall "
                               f"[{self.x_min + self.margin:.2f}, {self.x_max - self.margin:.2f}] m", seq)
        if not (self.y_min + m <= y <= self.y_max - m):
            raise MissionError(cy,
                               f"Y = {y:.2f} m (reach {r:.2f} m) is outside the wall "
                               f"[{self.y_min + self.margin:.2f}, {self.y_max - self.margin:.2f}] m", seq)


def _f(v: float, default: float = 0.0) -> float:
    return default if math.isnan(v) else v


#: the fields each command uses, that must be numbers; the others (NaN as MAVLink's "unset",
#: a waypoint's yaw, the altitude) are not flown. DO_CHANGE_SPEED's speed NaN or -1: unchanged.
USED_FIELDS = {NAV_WAYPOINT: ("param1",), NAV_LOITER_TURNS: ("param1", "param3"),
               NAV_LOITER_TIME: ("param1", "param3"), NAV_DELAY: ("param1",),
               CONDITION_DELAY: ("param1",)}
_FIELD_CODE = {"param1": MISSION_INVALID_PARAM1, "param2": MISSION_INVALID_PARAM2,
               "param3": MISSION_INVALID_PARAM3, "param4": C.MAV_MISSION_INVALID_PARAM4,
               "z": C.MAV_MISSION_INVALID_PARAM7}


def check_item(it: MissionItem, wall: WallMap, p: Params) -> None:
    """Refuse an item that cannot be driven on this wall, or is beyond the mission sanity
    limits (mission/params.py: mis_max_turns, mis_max_delay_s, mis_speed_min_mps; v_max_mps):
    MissionError with the MAV_MISSION_RESULT and the reason, naming the item."""
    seq = it.seq
    for k in ("param1", "param2", "param3", "param4", "z"):
        if math.isinf(getattr(it, k)):
            raise MissionError(_FIELD_CODE.get(k, MISSION_INVALID), f"{it.name()}: {k} is infinite", seq)
    if it.command not in SUPPORTED:
        raise MissionError(MISSION_UNSUPPORTED, f"{it.name()} is not supported by this vehicle", seq)
    for k in USED_FIELDS.get(it.command, ()):
        if math.isnan(getattr(it, k)):
            raise MissionError(_FIELD_CODE[k], f"{it.name()}: {k} is not a number", seq)
    if it.command in POSITIONAL:
        x, y = wall.position(it)
        r = 0.0
        if it.command in (NAV_LOITER_TURNS, NAV_LOITER_TIME):
            r = abs(it.param3)
            if r < MIN_RADIUS_M:
                raise MissionError(MISSION_INVALID_PARAM3, f"{it.name()}: radius {it.param3} m "
                                   f"(at least {MIN_RADIUS_M} m)", seq)
            if not it.param1 > 0.0:
                raise MissionError(MISSION_INVALID_PARAM1,
                                   f"{it.name()}: param1 {it.param1} must be > 0", seq)
        elif not it.param1 >= 0.0:
            raise MissionError(MISSION_INVALID_PARAM1, f"hold time {it.param1} s must be >= 0", seq)
        _check_limits(it, p)
        wall.check_inside(x, y, r, seq, it.frame)
    elif it.command in (NAV_DELAY, CONDITION_DELAY):
        if not it.param1 >= 0.0:
            raise MissionError(MISSION_INVALID_PARAM1, f"{it.name()}: delay {it.param1} s must be >= 0", seq)
        _check_limits(it, p)
    elif it.command == DO_CHANGE_SPEED:
        v = it.param2
        if not (math.isnan(v) or v == -1.0 or p.mis_speed_min_mps <= v <= p.v_max_mps):
            raise MissionError(MISSION_INVALID_PARAM2,
                               f"speed {v} m/s outside [{p.mis_speed_min_mps}, {p.v_max_mps}] "
                               f"(mis_speed_min_mps, v_max_mps)", seq)


def _check_limits(it: MissionItem, p: Params) -> None:
    c, v = it.command, it.param1  # turns, or the time of a timed command, within the limits
    if c == NAV_LOITER_TURNS:
        if v > p.mis_max_turns:
            raise MissionError(MISSION_INVALID_PARAM1,
                               f"{it.name()}: {v:g} turns, at most {p.mis_max_turns:g} (mis_max_turns)", it.seq)
        return
    what = "hold time" if c == NAV_WAYPOINT else f"{it.name()}: time"
    if v > p.mis_max_delay_s:
        raise MissionError(MISSION_INVALID_PARAM1,
                           f"{what} {v:g} s, at most {p.mis_max_delay_s:g} s (mis_max_delay_s)", it.seq)


def check_duration(plan: "MissionPlan", p: Params) -> None:
    """The mission's reference ends within mis_max_duration_s (MissionError naming the first
    item that ends beyond it)."""
    traj = plan.trajectory
    if traj.duration_s > p.mis_max_duration_s:
        late = [seq for seq, t in sorted(plan.item_end_s.items()) if t > traj.pieces[0].t0 + p.mis_max_duration_s]
        raise MissionError(MISSION_INVALID, f"the mission lasts {traj.duration_s:.0f} s, at most "
                           f"{p.mis_max_duration_s:.0f} s (mis_max_duration_s)", late[0] if late else None)


def has_home(items: list[MissionItem], ardupilot: bool) -> bool:
    """Item 0 is a home position (ArduPilot convention), not a place to drive to."""
    return bool(ardupilot and items and is_home_item(items[0]))


def is_home_item(it: MissionItem) -> bool:
    return it.seq == 0 and it.command == NAV_WAYPOINT and it.frame == FRAME_GLOBAL


def check_mission(items: list[MissionItem], p: Params, home_item: bool) -> MissionPlan | None:
    """Every item (check_item) and the duration: the plan driven from the first position, or None."""
    wall = WallMap.from_params(p)
    for k, it in enumerate(items):
        if it.seq != k:
            raise MissionError(MISSION_INVALID_SEQUENCE, f"seq {it.seq} at position {k}", k)
        if home_item and k == 0:
            continue
        check_item(it, wall, p)
    driven = [it for it in items[1 if home_item else 0:] if it.command in POSITIONAL]
    # how long it lasts (build_plan's check_duration); the fence's path check takes the plan
    return build_plan(items, Pose(*wall.position(driven[0]), 0.0), p, home_item=home_item) if driven else None


@dataclass
class MissionPlan:
    """The reference a mission becomes, and when the reference passes each item."""
    trajectory: ReferenceTrajectory
    item_end_s: dict[int, float] = field(default_factory=dict)  # item seq -> reference time it is done
    first: int = 0
    last: int = 0

    def items_done(self, t_s: float, reported: set[int]) -> list[int]:
        """Items whose end the reference has passed by t_s and not in ``reported``, in order."""
        return [seq for seq in sorted(self.item_end_s)
                if seq not in reported and t_s >= self.item_end_s[seq]]


def build_plan(items: list[MissionItem], start: Pose, p: Params, *, home_item: bool,
               first: int | None = None, t_start_s: float = 0.0) -> MissionPlan:
    """Segments from the robot's pose ``start`` through items[first:], placed at t_start_s."""
    wall = WallMap.from_params(p)
    lo = (1 if home_item else 0)
    first = lo if first is None else max(first, lo)
    if first >= len(items):
        raise MissionError(MISSION_INVALID, "no item to drive")
    # resuming at ``first`` keeps the speed the items before it set (their last DO_CHANGE_SPEED)
    speed = next((it.param2 for it in reversed(items[lo:first])
                  if it.command == DO_CHANGE_SPEED and it.param2 > 0.0), p.mis_speed_mps)
    pivot_rate = p.mis_pivot_dps
    pose = start
    segs: list[Segment] = []
    owners: list[int] = []
    marks: list[tuple[int, int]] = []  # (item seq, number of segments before its end)

    def add(seg: Segment, seq: int) -> None:
        nonlocal pose
        segs.append(seg)
        owners.append(seq)
        pose = _Piece(0.0, pose, seg).end()

    def turn_to(h_deg: float, seq: int) -> None:
        d = wrap_deg(h_deg - math.degrees(pose.psi_rad))
        if abs(d) >= max(p.mis_corner_deg, 1e-6):
            add(Pivot(d, pivot_rate), seq)

    def goto(x: float, y: float, seq: int, reached_m: float = 1e-3) -> None:
        dx, dy = x - pose.x_m, y - pose.y_m
        dist = math.hypot(dx, dy)
        if dist < reached_m:
            return
        h = math.degrees(math.atan2(dy, dx))
        turn_to(h, seq)
        add(Line(dist, speed, heading_deg=h), seq)

    for it in items[first:]:
        check_item(it, wall, p)
        c = it.command
        if c == NAV_WAYPOINT:
            x, y = wall.position(it)
            goto(x, y, it.seq, p.mis_accept_radius_m)  # within it: reached where the robot is
            if _f(it.param1) > 0.0:
                add(Hold(it.param1), it.seq)
        elif c in (NAV_LOITER_TURNS, NAV_LOITER_TIME):
            cx, cy = wall.position(it)
            r = abs(it.param3)
            cw = it.param3 > 0.0
            dx, dy = pose.x_m - cx, pose.y_m - cy
            d = math.hypot(dx, dy)
            ux, uy = (dx / d, dy / d) if d > 1e-6 else (1.0, 0.0)
            goto(cx + r * ux, cy + r * uy, it.seq)
            th = math.degrees(math.atan2(uy, ux))
            turn_to(th - 90.0 if cw else th + 90.0, it.seq)
            if c == NAV_LOITER_TURNS:
                sweep = 360.0 * it.param1
            else:
                sweep = math.degrees(it.param1 * speed / r)
            add(Arc(r, -sweep if cw else sweep, speed), it.seq)
        elif c in (NAV_DELAY, CONDITION_DELAY):
            if it.param1 > 0.0:
                add(Hold(it.param1), it.seq)
        elif c == DO_CHANGE_SPEED:
            if not math.isnan(it.param2) and it.param2 > 0.0:
                speed = it.param2
        marks.append((it.seq, len(segs)))
    if not segs:
        add(Hold(0.1), items[-1].seq)
    traj = ReferenceTrajectory(start, segs, t_start_s)
    ends = [pc.t0 + pc.duration for pc in traj.pieces]
    item_end = {}
    for seq, n in marks:
        item_end[seq] = ends[n - 1] if n > 0 else t_start_s
    plan = MissionPlan(traj, item_end, first, items[-1].seq)
    check_duration(plan, p)
    return plan


# --- convenience constructors (tests, plan files) -------------------------------------------
def waypoint_latlon(seq: int, lat_deg: float, lon_deg: float, hold_s: float = 0.0,
                    frame: int = FRAME_GLOBAL_REL_INT) -> MissionItem:
    return MissionItem(seq, frame, NAV_WAYPOINT, hold_s, 0.0, 0.0, float("nan"),
                       round(lat_deg * 1e7), round(lon_deg * 1e7), 0.0)


def waypoint_wall(seq: int, x_m: float, y_m: float, p: Params, hold_s: float = 0.0) -> MissionItem:
    """A waypoint at wall (X, Y), carried as lat/lon around the origin."""
    lat, lon = WallMap.from_params(p).wall_to_latlon(x_m, y_m)
    return waypoint_latlon(seq, lat, lon, hold_s)


def circle_wall(seq: int, cx_m: float, cy_m: float, radius_m: float, p: Params, turns: float = 1.0,
                ccw: bool = True) -> MissionItem:
    lat, lon = WallMap.from_params(p).wall_to_latlon(cx_m, cy_m)
    return MissionItem(seq, FRAME_GLOBAL_REL_INT, NAV_LOITER_TURNS, turns, 0.0,
                       -radius_m if ccw else radius_m, 0.0, round(lat * 1e7), round(lon * 1e7), 0.0)


def change_speed(seq: int, speed_mps: float) -> MissionItem:
    return MissionItem(seq, FRAME_MISSION, DO_CHANGE_SPEED, 1.0, speed_mps, -1.0, 0.0, 0, 0, float("nan"))


def home_item(p: Params, x_m: float = 0.0, y_m: float = 0.0) -> MissionItem:
    lat, lon = WallMap.from_params(p).wall_to_latlon(x_m, y_m)  # home at wall (x_m, y_m)
    return MissionItem(0, FRAME_GLOBAL, NAV_WAYPOINT, 0, 0, 0, 0, round(lat * 1e7), round(lon * 1e7), 0.0)


def renumber(items: list[MissionItem]) -> list[MissionItem]:
    return [replace(it, seq=k) for k, it in enumerate(items)]
