"""Mission files: QGroundControl ``.plan`` (JSON) and QGC WPL 110 (text), to and from the
mission items of mission/items.py.

``.plan`` (https://docs.qgroundcontrol.com/master/en/qgc-dev-guide/file_formats/plan.html):
``{"fileType": "Plan", "version": 1, "groundStation": ..., "mission": {"version": 2,
"firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed", "plannedHomePosition": [lat, lon,
alt], "items": [SimpleItem...]}, "geoFence": {...}, "rallyPoints": {...}}``. A SimpleItem is
``{"type": "SimpleItem", "command", "frame", "params": [p1..p7], "autoContinue",
"doJumpId"}``; params 5-7 are latitude, longitude (degrees) and altitude for global frames,
x, y, z in metres for local ones; a NaN parameter is written ``null`` (QGC does the same).
ComplexItems (survey, corridor scan, structure scan) have no MAVLink form and are refused:
convert them to waypoints in QGC first. Home is ``plannedHomePosition``.

QGC WPL 110 (https://mavlink.io/en/file_formats/, MAVProxy's ``wp save``/``wp load``): a
``QGC WPL 110`` line, then one tab-separated line per item ``seq current frame command p1 p2
p3 p4 x y z autocontinue``; line 0 is home (ArduPilot convention: MAVProxy uploads it as
item 0). A line-0 NAV_WAYPOINT in frame 0 is read as home; anything else at line 0 is an item.

In memory a file is a :class:`PlanFile`: ``items`` are the items to drive (numbered from 0,
no home) and ``home`` is (lat, lon, alt) or None. :func:`vehicle_items` gives what to upload:
the items, with the home item 0 in front for a vehicle following the ArduPilot convention.
Local frames carry metres in the files and integers in MISSION_ITEM_INT: ``local_scale``
(integer units per metre, 1e4 by the MAVLink spec; see param mav_local_scale) converts.

Malformed files raise :class:`PlanError` naming the file and the line (WPL) or the item
index (``.plan``, 0-based in ``mission.items``).
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass, field, replace
from pathlib import Path

from pymavlink.dialects.v20 import common as C

from common.params import Params
from mission.items import (FRAME_GLOBAL, GLOBAL_FRAMES, LOCAL_FRAMES, NAMES, NAV_WAYPOINT, SUPPORTED,
                           MissionItem, renumber)

WPL_HEADER = "QGC WPL 110"
MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_AUTOPILOT_PX4 = 3, 12
MAV_TYPE_GROUND_ROVER = 10
SPEC_LOCAL_SCALE = 1e4


class PlanError(ValueError):
    """A mission file that cannot be read: the message names the file and line or item."""


@dataclass
class PlanFile:
    items: list[MissionItem]
    home: tuple[float, float, float] | None = None  # lat deg, lon deg, alt m
    cruise_speed_mps: float | None = None
    warnings: list[str] = field(default_factory=list)


# --- helpers ------------------------------------------------------------------------------
def _xy_to_file(it: MissionItem, local_scale: float) -> tuple[float, float]:
    if it.frame in GLOBAL_FRAMES:
        return it.x / 1e7, it.y / 1e7
    if it.frame in LOCAL_FRAMES:
        return it.x / local_scale, it.y / local_scale
    return float(it.x), float(it.y)


def _item_xy(frame: int, x: float, y: float, local_scale, where: str, missing: str) -> tuple[int, int]:
    """x, y of a file's item as MISSION_ITEM_INT integers: a position in global and local
    frames (refused if missing), else the raw values (0 for NaN)."""
    if frame in GLOBAL_FRAMES or frame in LOCAL_FRAMES:
        if math.isnan(x) or math.isnan(y):
            raise PlanError(f"{where}: {missing} in frame {frame}")
        return _xy_from_file(frame, x, y, local_scale, where)
    return (0 if math.isnan(x) else round(x)), (0 if math.isnan(y) else round(y))


def _xy_from_file(frame: int, x: float, y: float, local_scale: float, where: str) -> tuple[int, int]:
    if frame in GLOBAL_FRAMES:
        if not -90.0 <= x <= 90.0:
            raise PlanError(f"{where}: latitude {x} out of range [-90, 90]")
        if not -180.0 <= y <= 180.0:
            raise PlanError(f"{where}: longitude {y} out of range [-180, 180]")
        k = 1e7
    elif frame in LOCAL_FRAMES:
        k = local_scale
    else:
        k = 1.0
    if abs(x * k) > 2**31 - 1 or abs(y * k) > 2**31 - 1:
        raise PlanError(f"{where}: x/y ({x}, {y}) do not fit MISSION_ITEM_INT")
    return round(x * k), round(y * k)


def _finite_or_nan(v, where: str, name: str) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise PlanError(f"{where}: {name} is {v!r}, not a number")
    v = float(v)
    if math.isinf(v):
        raise PlanError(f"{where}: {name} is infinite")
    return v


def _int_field(v, where: str, name: str, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or v != int(v) or not lo <= v <= hi:
        raise PlanError(f"{where}: {name} {v!r} is not an integer in [{lo}, {hi}]")
    return int(v)


def _f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def same_items(a: list[MissionItem], b: list[MissionItem], *, wire: bool = False) -> bool:
    """Item lists equal field by field, NaN equal to NaN (dataclass == says NaN != NaN).

    ``wire``: compare params and z as the float32 that MISSION_ITEM_INT carries.
    """
    def key(it: MissionItem):
        fl = [it.param1, it.param2, it.param3, it.param4, it.z]
        if wire:
            fl = [_f32(v) for v in fl]
        return tuple("nan" if isinstance(v, float) and math.isnan(v) else v
                     for v in [it.seq, it.frame, it.command, *fl, it.x, it.y, it.autocontinue])
    return len(a) == len(b) and all(key(x) == key(y) for x, y in zip(a, b))


def home_item_of(home: tuple[float, float, float]) -> MissionItem:
    lat, lon, alt = home
    return MissionItem(0, FRAME_GLOBAL, NAV_WAYPOINT, 0.0, 0.0, 0.0, 0.0,
                       round(lat * 1e7), round(lon * 1e7), float(alt))


def vehicle_items(plan: PlanFile, home_item: bool) -> list[MissionItem]:
    """The items to upload: with home as item 0 when ``home_item`` (ArduPilot convention)."""
    items = list(plan.items)
    if home_item:
        home = plan.home
        if home is None:
            raise PlanError("the vehicle expects a home item 0 and the plan has no home position")
        items = [home_item_of(home)] + items
    return renumber(items)


def from_vehicle_items(items: list[MissionItem], home_item: bool) -> PlanFile:
    """A downloaded mission as a PlanFile (item 0 taken as home when ``home_item``)."""
    if home_item and items and items[0].frame == FRAME_GLOBAL and items[0].command == NAV_WAYPOINT:
        h = items[0]
        return PlanFile(renumber(items[1:]), (h.x / 1e7, h.y / 1e7, h.z))
    return PlanFile(renumber(items))


# --- QGroundControl .plan ------------------------------------------------------------------
def dumps_plan(plan: PlanFile, *, local_scale: float = SPEC_LOCAL_SCALE,
               firmware_type: int = MAV_AUTOPILOT_ARDUPILOTMEGA) -> str:
    out_items = []
    for k, it in enumerate(plan.items):
        x, y = _xy_to_file(it, local_scale)
        params = [it.param1, it.param2, it.param3, it.param4, x, y, it.z]
        params = [None if math.isnan(v) else v for v in params]
        d = {"autoContinue": bool(it.autocontinue), "command": it.command, "doJumpId": k + 1,
             "frame": it.frame, "params": params, "type": "SimpleItem"}
        if it.frame in GLOBAL_FRAMES:  # what QGC writes for items with a coordinate
            d.update({"AMSLAltAboveTerrain": None, "Altitude": params[6] or 0.0,
                      "AltitudeMode": 1})
        out_items.append(d)
    if plan.home is not None:
        home = list(plan.home)
    else:  # QGC requires one: the wall's origin (a WPL file without home), not lat/lon 0/0
        d = Params()
        home = [d.origin_lat_deg, d.origin_lon_deg, 0.0]
    doc = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": plan.cruise_speed_mps if plan.cruise_speed_mps is not None else 0.05,
            "firmwareType": firmware_type,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": 0.05,
            "items": out_items,
            "plannedHomePosition": home,
            "vehicleType": MAV_TYPE_GROUND_ROVER,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    return json.dumps(doc, indent=4, allow_nan=False) + "\n"


def _current_item_form(d: dict, where: str) -> dict:
    """A simple item in QGC's current form (params: 7 values). QGC still reads its two older
    forms, and so do we: separate param1..param4 keys (type "missionItem"), then a 4-value
    params array with the position in a separate "coordinate" [lat, lon, alt]."""
    d = dict(d)
    if "params" not in d and all(f"param{i}" in d for i in range(1, 5)):
        d["params"] = [d.pop(f"param{i}") for i in range(1, 5)]
    if d.get("type") == "missionItem":
        d["type"] = "SimpleItem"
    coord = d.pop("coordinate", None)
    if coord is not None and isinstance(d.get("params"), list) and len(d["params"]) == 4:
        if not isinstance(coord, list) or len(coord) not in (2, 3):
            raise PlanError(f"{where}: coordinate must be [lat, lon, alt], got {coord!r}")
        d["params"] = list(d["params"]) + list(coord) + [0.0] * (3 - len(coord))
    return d


def loads_plan(text: str, source: str = "<plan>", *, local_scale: float = SPEC_LOCAL_SCALE) -> PlanFile:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise PlanError(f"{source}: line {e.lineno}: not JSON ({e.msg})") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise PlanError(f"{source}: fileType is not \"Plan\" (not a QGroundControl plan)")
    if doc.get("version") != 1:
        raise PlanError(f"{source}: plan version {doc.get('version')!r}, only version 1 is read")
    mis = doc.get("mission")
    if not isinstance(mis, dict):
        raise PlanError(f"{source}: no mission object")
    if mis.get("version") != 2:
        raise PlanError(f"{source}: mission version {mis.get('version')!r}, only version 2 is read")
    warnings = []
    for key, sub in (("geoFence", ("circles", "polygons")), ("rallyPoints", ("points",))):
        obj = doc.get(key) or {}
        if isinstance(obj, dict) and any(obj.get(s) for s in sub):
            warnings.append(f"{key} ignored: this vehicle supports neither geofence nor rally points")
    home = None
    hp = mis.get("plannedHomePosition")
    if isinstance(hp, list) and len(hp) == 3 and hp[2] is None:
        hp = [hp[0], hp[1], 0.0]  # QGC writes a null altitude when it has none: a wall has no use for it
    if hp is not None:
        if (not isinstance(hp, list) or len(hp) != 3
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in hp)):
            raise PlanError(f"{source}: plannedHomePosition must be [lat, lon, alt], got {hp!r}")
        _xy_from_file(FRAME_GLOBAL, float(hp[0]), float(hp[1]), 1.0, f"{source}: plannedHomePosition")
        if not all(math.isfinite(float(v)) for v in hp):
            raise PlanError(f"{source}: plannedHomePosition is not finite")
        home = (float(hp[0]), float(hp[1]), float(hp[2]))
    raw = mis.get("items")
    if not isinstance(raw, list):
        raise PlanError(f"{source}: mission.items is not a list")
    items = []
    for k, d in enumerate(raw):
        where = f"{source}: mission item {k}"
        if not isinstance(d, dict):
            raise PlanError(f"{where}: not an object")
        d = _current_item_form(d, where)
        typ = d.get("type")
        if typ == "ComplexItem":
            raise PlanError(f"{where}: ComplexItem {d.get('complexItemType', '?')!r} has no MAVLink "
                            f"form here: convert it to waypoints in QGroundControl first")
        if typ != "SimpleItem":
            raise PlanError(f"{where}: type {typ!r}, expected SimpleItem")
        for key in ("command", "frame", "params", "autoContinue"):
            if key not in d:
                raise PlanError(f"{where}: missing {key!r}")
        cmd = _int_field(d["command"], where, "command", 0, 65535)
        frame = _int_field(d["frame"], where, "frame", 0, 255)
        ps = d["params"]
        if not isinstance(ps, list) or len(ps) != 7:
            raise PlanError(f"{where}: params must be a list of 7 numbers (null for NaN)")
        vals = [_finite_or_nan(v, where, f"param{i + 1}") for i, v in enumerate(ps)]
        if not isinstance(d["autoContinue"], bool):
            raise PlanError(f"{where}: autoContinue {d['autoContinue']!r} is not true/false")
        if "doJumpId" in d:
            _int_field(d["doJumpId"], where, "doJumpId", 0, 65535)
        ix, iy = _item_xy(frame, vals[4], vals[5], local_scale, where, "position (params 5, 6) is null")
        items.append(MissionItem(len(items), frame, cmd, vals[0], vals[1], vals[2], vals[3], ix, iy,
                                 vals[6], 0, int(d["autoContinue"])))
    cs = mis.get("cruiseSpeed")
    return PlanFile(items, home, float(cs) if isinstance(cs, (int, float)) else None, warnings)


# --- QGC WPL 110 ---------------------------------------------------------------------------
def _num(v: float) -> str:
    if math.isnan(v):
        return "nan"
    return repr(float(v))


def dumps_wpl(plan: PlanFile, *, local_scale: float = SPEC_LOCAL_SCALE) -> str:
    """WPL text with the home line as item 0 (MAVProxy's and Mission Planner's convention).

    Without a home position, the items start at line 0 (a vehicle with the ArduPilot
    convention then reads item 0 as home only if it is a frame-0 waypoint).
    """
    lines = [WPL_HEADER]
    rows = vehicle_items(plan, plan.home is not None)
    for it in rows:
        x, y = _xy_to_file(it, local_scale)
        if it.frame in GLOBAL_FRAMES:
            xs, ys = f"{x:.8f}", f"{y:.8f}"
        else:
            xs, ys = _num(x), _num(y)
        lines.append("\t".join([str(it.seq), str(int(it.seq == 0)), str(it.frame), str(it.command),
                                _num(it.param1), _num(it.param2), _num(it.param3), _num(it.param4),
                                xs, ys, _num(it.z), str(it.autocontinue)]))
    return "\n".join(lines) + "\n"


def loads_wpl(text: str, source: str = "<wpl>", *, local_scale: float = SPEC_LOCAL_SCALE) -> PlanFile:
    lines = text.splitlines()
    if not lines or not lines[0].strip().startswith("QGC WPL"):
        raise PlanError(f"{source}: line 1: expected 'QGC WPL 110', got {lines[0][:40]!r}" if lines
                        else f"{source}: empty file")
    ver = lines[0].split()[-1]
    if ver != "110":
        raise PlanError(f"{source}: line 1: WPL version {ver}, only 110 is read")
    rows: list[MissionItem] = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        where = f"{source}: line {n}"
        f = line.split()
        if len(f) != 12:
            raise PlanError(f"{where}: {len(f)} fields, expected 12 (seq current frame command "
                            f"p1 p2 p3 p4 x y z autocontinue)")
        try:
            seq, cur, frame, cmd = (int(v) for v in f[0:4])
            vals = [float(v) for v in f[4:11]]
            auto = int(f[11])
        except ValueError as e:
            raise PlanError(f"{where}: {e}") from None
        if seq != len(rows):
            raise PlanError(f"{where}: item number {seq}, expected {len(rows)}")
        if not 0 <= frame <= 255 or not 0 <= cmd <= 65535 or auto not in (0, 1) or cur not in (0, 1):
            raise PlanError(f"{where}: frame {frame}, command {cmd}, current {cur} or autocontinue "
                            f"{auto} out of range")
        for i, v in enumerate(vals):
            if math.isinf(v):
                raise PlanError(f"{where}: field {i + 5} is infinite")
        ix, iy = _item_xy(frame, vals[4], vals[5], local_scale, where, "position is NaN")
        rows.append(MissionItem(seq, frame, cmd, vals[0], vals[1], vals[2], vals[3], ix, iy, vals[6],
                                0, auto))
    if not rows:
        raise PlanError(f"{source}: no items")
    home = None
    if rows[0].frame == FRAME_GLOBAL and rows[0].command == NAV_WAYPOINT:
        h, rows = rows[0], rows[1:]
        if not math.isfinite(h.z):  # as plannedHomePosition: every number of home finite
            raise PlanError(f"{source}: home (item 0) altitude is not finite")
        home = (h.x / 1e7, h.y / 1e7, h.z)
    return PlanFile(renumber(rows), home)


# --- files ---------------------------------------------------------------------------------
def load(path: str | Path, *, local_scale: float = SPEC_LOCAL_SCALE) -> PlanFile:
    """A .plan or WPL file (told apart by content: JSON or a 'QGC WPL' first line)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise PlanError(f"{path}: {e}") from None
    pl = (loads_plan if text.lstrip().startswith("{") else loads_wpl)(text, str(path), local_scale=local_scale)
    for k, it in enumerate(pl.items):  # refused here, not first at upload, with both numbers
        if it.command not in SUPPORTED:
            raise PlanError(f"{path}: mission item {k} of the file (vehicle item {k + 1} after home): "
                            f"{_command_name(it.command)} is not flown by this vehicle; it flies "
                            + ", ".join(sorted(NAMES.get(c, str(c)) for c in SUPPORTED)))
    return pl


def _command_name(command: int) -> str:
    """MAV_CMD_DO_JUMP -> 'DO_JUMP' (pymavlink's enum), or 'command N' if it has none."""
    e = C.enums["MAV_CMD"].get(command)
    return e.name.removeprefix("MAV_CMD_") if e is not None else f"command {command}"


def save(plan: PlanFile, path: str | Path, *, local_scale: float = SPEC_LOCAL_SCALE) -> None:
    """``.plan`` for a .plan suffix, WPL 110 otherwise (.txt, .waypoints)."""
    path = Path(path)
    text = (dumps_plan(plan, local_scale=local_scale) if path.suffix == ".plan"
            else dumps_wpl(plan, local_scale=local_scale))
    path.write_text(text, encoding="utf-8")


def with_home_at_origin(plan: PlanFile, lat0_deg: float, lon0_deg: float) -> PlanFile:
    return replace(plan, home=(lat0_deg, lon0_deg, 0.0))
