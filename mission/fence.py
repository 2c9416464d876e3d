"""The geofence on the wall: the fence items a ground station uploads (MAVLink mission
protocol, MISSION_TYPE_FENCE) checked and turned into the area the robot may use.

Items (https://mavlink.io/en/services/geofence.html), positions in the frames missions use
(mission/items.py WallMap: lat/lon around the origin, or the local frames):
- NAV_FENCE_POLYGON_VERTEX_INCLUSION (5001) / _EXCLUSION (5002): param1 = the polygon's
  vertex count, the same on each of its consecutive vertices; at least 3 vertices, no edge
  crossing another, no repeated vertex, a non-zero area;
- NAV_FENCE_CIRCLE_INCLUSION (5003) / _EXCLUSION (5004): param1 = radius (m, > 0);
- NAV_FENCE_RETURN_POINT (5000): kept and served back, not used (a breach holds: there is
  no return).
Anything else (another command, a frame without a position, a non-finite number, a
latitude out of range) is refused with MissionError naming the item.

The effective fence is the wall's usable rectangle (the wall less wall_margin_m, what a
download serves when no fence was uploaded) intersected with every inclusion zone (as
ArduPilot: inside all of them) less every exclusion zone. An uploaded fence can only shrink
the wall: an inclusion zone reaching beyond the usable rectangle is accepted and clipped to
it (``Fence.notes`` says so); one that leaves no usable area at all is refused.

``clearance(x, y)`` is the signed distance (m) to the nearest boundary of the effective
fence: > 0 inside, < 0 outside. A mission item of reach r (a circle's radius) must have
clearance >= r; a driven path is sampled every PATH_STEP_M.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as ml

from common.params import Params
from mission.items import (MISSION_INVALID, MISSION_INVALID_PARAM1, MISSION_UNSUPPORTED, NAV_LOITER_TIME,
                           NAV_LOITER_TURNS, POSITIONAL, MissionError, MissionItem, MissionPlan, WallMap,
                           build_plan)
from mission.reference import Arc, Line, Pose, ReferenceTrajectory

RETURN_POINT = ml.MAV_CMD_NAV_FENCE_RETURN_POINT
POLY_IN, POLY_OUT = ml.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, ml.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
CIRCLE_IN, CIRCLE_OUT = ml.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, ml.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
FENCE_COMMANDS = {RETURN_POINT: "return point", POLY_IN: "inclusion polygon vertex",
                  POLY_OUT: "exclusion polygon vertex", CIRCLE_IN: "inclusion circle",
                  CIRCLE_OUT: "exclusion circle"}
PATH_STEP_M = 0.02
#: what a skip over path samples leaves to spare (m): well above rounding, far below a sample step
SKIP_MARGIN_M = 1e-6
#: the grid (points per side) the usable rectangle is searched on for some usable area
AREA_GRID = 41

Point = tuple[float, float]


def _seg_dist(p: Point, a: Point, b: Point) -> float:
    (px, py), (ax, ay), (bx, by) = p, a, b
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 == 0.0 else max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / L2))
    return math.hypot(px - ax - t * dx, py - ay - t * dy)


def _inside_poly(p: Point, poly: list[Point]) -> bool:
    x, y = p
    inside = False
    j = len(poly) - 1
    for i in range(len(poly)):
        (xi, yi), (xj, yj) = poly[i], poly[j]
        if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi) + xi:
            inside = not inside
        j = i
    return inside


def _cross(o: Point, a: Point, b: Point) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _edges_cross(a: Point, b: Point, c: Point, d: Point) -> bool:
    """Segments ab and cd intersect (touching counts)."""
    d1, d2, d3, d4 = _cross(c, d, a), _cross(c, d, b), _cross(a, b, c), _cross(a, b, d)
    if ((d1 > 0) != (d2 > 0) and d1 != 0 and d2 != 0) and ((d3 > 0) != (d4 > 0) and d3 != 0 and d4 != 0):
        return True

    def on(p, q, r):  # r on segment pq, given collinear
        return min(p[0], q[0]) <= r[0] <= max(p[0], q[0]) and min(p[1], q[1]) <= r[1] <= max(p[1], q[1])
    return ((d1 == 0 and on(c, d, a)) or (d2 == 0 and on(c, d, b)) or (d3 == 0 and on(a, b, c))
            or (d4 == 0 and on(a, b, d)))


@dataclass(frozen=True)
class Zone:
    """One fence zone in wall metres: a polygon (``points``) or a circle (``center``, ``radius``)."""
    inclusion: bool
    seq: int  # the item it starts at
    points: tuple[Point, ...] = ()
    center: Point = (0.0, 0.0)
    radius: float = 0.0

    @property
    def kind(self) -> str:
        return ("inclusion " if self.inclusion else "exclusion ") + ("polygon" if self.points else "circle")

    def signed(self, p: Point) -> float:
        """Distance to the zone's boundary, > 0 inside the zone."""
        if not self.points:
            return self.radius - math.hypot(p[0] - self.center[0], p[1] - self.center[1])
        pts = self.points
        d = min(_seg_dist(p, pts[i - 1], pts[i]) for i in range(len(pts)))
        return d if _inside_poly(p, list(pts)) else -d

    def allowed(self, p: Point) -> float:
        """> 0 where the zone allows the robot (inside an inclusion, outside an exclusion)."""
        s = self.signed(p)
        return s if self.inclusion else -s


@dataclass(frozen=True)
class Fence:
    """The effective fence: the usable rectangle, and the uploaded zones."""
    rect: tuple[float, float, float, float]  # x_lo, x_hi, y_lo, y_hi (the wall less its margin)
    zones: tuple[Zone, ...] = ()
    notes: tuple[str, ...] = field(default=(), compare=False)  # what was clipped, for the STATUSTEXT

    @classmethod
    def of_wall(cls, wall: WallMap) -> "Fence":
        m = wall.margin
        return cls((wall.x_min + m, wall.x_max - m, wall.y_min + m, wall.y_max - m))

    def clearance(self, x: float, y: float) -> float:
        lo_x, hi_x, lo_y, hi_y = self.rect
        c = min(x - lo_x, hi_x - x, y - lo_y, hi_y - y)
        for z in self.zones:
            c = min(c, z.allowed((x, y)))
        return c

    def check_point(self, x: float, y: float, reach: float, seq: int, what: str) -> None:
        c = self.clearance(x, y)
        if not c >= reach:
            raise MissionError(MISSION_INVALID, f"{what} at ({x:.2f}, {y:.2f}) m (reach {reach:.2f} m) "
                               f"is {max(reach - c, 0.0):.2f} m beyond the fence", seq)

    def path_exit(self, traj: ReferenceTrajectory) -> tuple[float, float, float, str] | None:
        """Where the path first leaves the fence after being inside it: (t, x, y, what), or
        None. A path that starts outside (the robot already beyond the fence) may drive back
        in, and must: one that never enters is refused at its end.

        The path is sampled every PATH_STEP_M at most (``_samples``); a sample whose
        clearance is c decides every sample within |c| - SKIP_MARGIN_M of path after it
        (clearance is 1-Lipschitz: a signed distance, or the least of several), so those
        are not computed: the same samples decide, the same one is reported."""
        entered = False
        x = y = math.nan
        for pc in traj.pieces:
            n, dur, ds = _samples(pc)
            k = 0
            while k <= n:
                tau = dur * k / n
                x, y = pc.at(tau)[:2]
                c = self.clearance(x, y)
                if c >= -1e-9:
                    entered = True
                elif entered:
                    return pc.t0 + tau, x, y, "the path leaves the fence"
                skip = int((abs(c) - SKIP_MARGIN_M) / ds) if ds > 0.0 and abs(c) > SKIP_MARGIN_M else 0
                k = k + 1 + skip if k == n or k + 1 + skip < n else n  # the piece's end is sampled
        return None if entered else (traj.t_end_s, x, y, "the path never comes into the fence, ending")

    def has_area(self) -> bool:
        lo_x, hi_x, lo_y, hi_y = self.rect
        cand = [((lo_x + hi_x) / 2, (lo_y + hi_y) / 2)]
        for z in self.zones:
            cand.extend(z.points or (z.center,))
        n = AREA_GRID
        cand.extend((lo_x + (hi_x - lo_x) * (i + 0.5) / n, lo_y + (hi_y - lo_y) * (j + 0.5) / n)
                    for i in range(n) for j in range(n))
        return any(self.clearance(x, y) > 0.0 for x, y in cand)


def _samples(pc) -> tuple[int, float, float]:
    """A piece's path samples: n + 1 of them over its first dur seconds, ds m of path apart
    (one turn of an arc is enough: later turns retrace it)."""
    seg = pc.seg
    if isinstance(seg, Line):
        n = max(1, math.ceil(seg.length_m / PATH_STEP_M))
        return n, pc.duration, seg.length_m / n
    if isinstance(seg, Arc):
        length = min(abs(math.radians(seg.sweep_deg)), 2 * math.pi) * seg.radius_m
        n = max(1, math.ceil(length / PATH_STEP_M))
        return n, min(pc.duration, 2 * math.pi * seg.radius_m / seg.speed_mps), length / n
    return 1, pc.duration, 0.0  # a pivot or a hold stays where it is


# --- from the uploaded items ---------------------------------------------------------------
def _finite(it: MissionItem) -> None:
    if not math.isfinite(it.param1):
        raise MissionError(MISSION_INVALID_PARAM1, f"fence {FENCE_COMMANDS[it.command]}: param1 "
                           f"{it.param1} is not a finite number", it.seq)


def check_fence_item(it: MissionItem, wall: WallMap) -> None:
    """One item on its own: a fence command, with a position in a supported frame."""
    if it.command not in FENCE_COMMANDS:
        raise MissionError(MISSION_UNSUPPORTED, f"command {it.command} is not a fence item "
                           f"(5000-5004: return point, polygon vertices, circles)", it.seq)
    _finite(it)
    wall.position(it)  # the frame and the latitude/longitude (MissionError)
    if it.command in (CIRCLE_IN, CIRCLE_OUT) and not it.param1 > 0.0:
        raise MissionError(MISSION_INVALID_PARAM1, f"fence circle radius {it.param1} m must be > 0", it.seq)
    if it.command in (POLY_IN, POLY_OUT) and (it.param1 != int(it.param1) or it.param1 < 3):
        raise MissionError(MISSION_INVALID_PARAM1, f"polygon vertex count {it.param1:g}: a polygon "
                           f"needs at least 3 vertices", it.seq)


def _polygon(items: list[MissionItem], k: int, wall: WallMap) -> Zone:
    first = items[k]
    n = int(first.param1)
    verts = items[k:k + n]
    if len(verts) < n or any(v.command != first.command or v.param1 != first.param1 for v in verts):
        bad = next((v.seq for v in verts if v.command != first.command or v.param1 != first.param1),
                   items[-1].seq)
        raise MissionError(MISSION_INVALID_PARAM1, f"polygon from item {first.seq} declares {n} vertices "
                           f"(param1) but its vertices end at item {bad}", bad)
    pts = [wall.position(v) for v in verts]
    for i in range(n):
        if math.hypot(pts[i][0] - pts[i - 1][0], pts[i][1] - pts[i - 1][1]) < 1e-3:
            raise MissionError(MISSION_INVALID, f"polygon from item {first.seq}: vertex {verts[i].seq} "
                               f"repeats the one before it", verts[i].seq)
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue  # neighbouring edges share a vertex
            if _edges_cross(pts[i], pts[(i + 1) % n], pts[j], pts[(j + 1) % n]):
                raise MissionError(MISSION_INVALID, f"polygon from item {first.seq} intersects itself "
                                   f"(edge {i} crosses edge {j})", first.seq)
    area = 0.5 * sum(_cross((0.0, 0.0), pts[i - 1], pts[i]) for i in range(n))
    if abs(area) < 1e-6:
        raise MissionError(MISSION_INVALID, f"polygon from item {first.seq} has no area", first.seq)
    return Zone(first.command == POLY_IN, first.seq, tuple(pts))


def build_fence(items: list[MissionItem], wall: WallMap) -> Fence:
    """The effective fence of uploaded items (MissionError when malformed or leaving no area)."""
    base = Fence.of_wall(wall)
    zones: list[Zone] = []
    k = 0
    while k < len(items):
        it = items[k]
        if it.seq != k:
            raise MissionError(MISSION_INVALID, f"seq {it.seq} at position {k}", k)
        check_fence_item(it, wall)
        if it.command in (POLY_IN, POLY_OUT):
            zones.append(_polygon(items, k, wall))
            k += int(it.param1)
            continue
        if it.command in (CIRCLE_IN, CIRCLE_OUT):
            zones.append(Zone(it.command == CIRCLE_IN, it.seq, center=wall.position(it), radius=it.param1))
        k += 1
    lo_x, hi_x, lo_y, hi_y = base.rect
    notes = []
    for z in zones:
        if not z.inclusion:
            continue
        pts = z.points or ((z.center[0] - z.radius, z.center[1] - z.radius),
                           (z.center[0] + z.radius, z.center[1] + z.radius))
        if any(not (lo_x <= x <= hi_x and lo_y <= y <= hi_y) for x, y in pts):
            notes.append(f"fence: {z.kind} at item {z.seq} reaches beyond the wall: clipped to it")
    fence = Fence(base.rect, tuple(zones), tuple(notes))
    if not fence.has_area():
        raise MissionError(MISSION_INVALID, "the fence leaves no usable area on the wall "
                           f"([{lo_x:.2f}, {hi_x:.2f}] x [{lo_y:.2f}, {hi_y:.2f}] m)")
    return fence


# --- missions inside the fence -------------------------------------------------------------
def item_of(plan: MissionPlan, t: float) -> int | None:
    """The item whose part of the reference is driven at time t."""
    return next((seq for seq, t_end in sorted(plan.item_end_s.items(), key=lambda kv: kv[1]) if t_end >= t), None)


def check_plan(plan: MissionPlan, fence: Fence) -> None:
    """A driven path that leaves the fence is refused, naming the item and where."""
    ex = fence.path_exit(plan.trajectory)
    if ex is not None:
        t, x, y, what = ex
        raise MissionError(MISSION_INVALID, f"{what} at ({x:.2f}, {y:.2f}) m", item_of(plan, t))


def check_mission(items: list[MissionItem], fence: Fence, p: Params, home_item: bool,
                  plan: MissionPlan | None = None) -> None:
    """Every position (with its circle's reach) inside the fence, and the path between them
    (driven from the first position: ``plan``, what mission/items.py check_mission returned
    for these items, or built here the same way)."""
    wall = WallMap.from_params(p)
    driven = [it for it in items[1 if home_item else 0:] if it.command in POSITIONAL]
    for it in driven:
        reach = abs(it.param3) if it.command in (NAV_LOITER_TURNS, NAV_LOITER_TIME) else 0.0
        fence.check_point(*wall.position(it), reach, it.seq, it.name())
    if driven:
        if plan is None:
            plan = build_plan(items, Pose(*wall.position(driven[0]), 0.0), p, home_item=home_item)
        check_plan(plan, fence)


# --- convenience constructors (tests, clients' files) --------------------------------------
def polygon_items(seq0: int, points: list[Point], p: Params, inclusion: bool = True) -> list[MissionItem]:
    """A polygon of wall (X, Y) vertices as fence items in lat/lon (frame GLOBAL_INT)."""
    wall = WallMap.from_params(p)
    out = []
    for k, (x, y) in enumerate(points):
        lat, lon = wall.wall_to_latlon(x, y)
        out.append(MissionItem(seq0 + k, ml.MAV_FRAME_GLOBAL_INT, POLY_IN if inclusion else POLY_OUT,
                               float(len(points)), 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), 0.0,
                               0, 1, ml.MAV_MISSION_TYPE_FENCE))
    return out


def circle_item(seq: int, x: float, y: float, radius_m: float, p: Params, inclusion: bool = False) -> MissionItem:
    lat, lon = WallMap.from_params(p).wall_to_latlon(x, y)
    return MissionItem(seq, ml.MAV_FRAME_GLOBAL_INT, CIRCLE_IN if inclusion else CIRCLE_OUT, radius_m,
                       0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), 0.0, 0, 1, ml.MAV_MISSION_TYPE_FENCE)
