"""The reference trajectory a mission or scenario becomes: (Xr, Yr, psi_r, vr, psi_dot_r)
as a function of time, built from segments the tracked robot can drive.

Segments chain: each starts at the pose where the previous one ended.
- Line(length_m, speed_mps[, heading_deg]): straight at constant speed.
- Arc(radius_m, sweep_deg, speed_mps): constant curvature; sweep > 0 turns left (CCW).
- Pivot(angle_deg, rate_dps): turn in place (a skid-steered robot can).
- Hold(duration_s): stand still.
A whole circle is an Arc of 360 deg. Past the last segment the reference holds its
final pose at zero speed.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

from common.messages import Reference


@dataclass(frozen=True)
class Pose:
    x_m: float
    y_m: float
    psi_rad: float


@dataclass(frozen=True)
class Line:
    length_m: float
    speed_mps: float
    heading_deg: float | None = None  # None: keep the heading the previous segment ended with

    def __post_init__(self):
        _positive("line length_m", self.length_m)
        _positive("line speed_mps", self.speed_mps)


@dataclass(frozen=True)
class Arc:
    radius_m: float
    sweep_deg: float
    speed_mps: float

    def __post_init__(self):
        _positive("arc radius_m", self.radius_m)
        _positive("arc speed_mps", self.speed_mps)
        if not math.isfinite(self.sweep_deg) or self.sweep_deg == 0.0:
            raise ValueError(f"arc sweep_deg must be a non-zero finite angle, got {self.sweep_deg!r}")


@dataclass(frozen=True)
class Pivot:
    angle_deg: float
    rate_dps: float = 20.0

    def __post_init__(self):
        if not math.isfinite(self.angle_deg):
            raise ValueError(f"pivot angle_deg must be finite, got {self.angle_deg!r}")
        _positive("pivot rate_dps", self.rate_dps)


@dataclass(frozen=True)
class Hold:
    duration_s: float

    def __post_init__(self):
        _positive("hold duration_s", self.duration_s)


Segment = Line | Arc | Pivot | Hold


def _positive(what: str, x: float) -> None:
    if not (isinstance(x, (int, float)) and math.isfinite(x) and x > 0.0):
        raise ValueError(f"{what} must be a positive finite number, got {x!r}")


class _Piece:
    """One segment placed in time and space."""

    __slots__ = ("t0", "duration", "start", "seg", "heading", "center", "turn")

    def __init__(self, t0: float, start: Pose, seg: Segment):
        self.t0, self.start, self.seg = t0, start, seg
        self.heading = start.psi_rad
        self.center = None
        self.turn = 0.0
        if isinstance(seg, Line):
            if seg.heading_deg is not None:
                self.heading = math.radians(seg.heading_deg)
            self.duration = seg.length_m / seg.speed_mps
        elif isinstance(seg, Arc):
            self.turn = 1.0 if seg.sweep_deg > 0 else -1.0
            h = start.psi_rad
            self.center = (start.x_m - self.turn * seg.radius_m * math.sin(h),
                           start.y_m + self.turn * seg.radius_m * math.cos(h))
            self.duration = abs(math.radians(seg.sweep_deg)) * seg.radius_m / seg.speed_mps
        elif isinstance(seg, Pivot):
            self.turn = 1.0 if seg.angle_deg > 0 else -1.0
            self.duration = abs(seg.angle_deg) / seg.rate_dps
        else:
            self.duration = seg.duration_s

    def at(self, tau: float) -> tuple[float, float, float, float, float]:
        """(x, y, psi, v, psi_dot) tau seconds into the piece."""
        seg, s = self.seg, self.start
        if isinstance(seg, Line):
            d = seg.speed_mps * tau
            return (s.x_m + d * math.cos(self.heading), s.y_m + d * math.sin(self.heading),
                    self.heading, seg.speed_mps, 0.0)
        if isinstance(seg, Arc):
            w = self.turn * seg.speed_mps / seg.radius_m
            th = s.psi_rad + w * tau
            cx, cy = self.center
            R = seg.radius_m
            return (cx + self.turn * R * math.sin(th), cy - self.turn * R * math.cos(th), th,
                    seg.speed_mps, w)
        if isinstance(seg, Pivot):
            w = self.turn * math.radians(seg.rate_dps)
            return s.x_m, s.y_m, s.psi_rad + w * tau, 0.0, w
        return s.x_m, s.y_m, s.psi_rad, 0.0, 0.0

    def end(self) -> Pose:
        x, y, psi, _, _ = self.at(self.duration)
        return Pose(x, y, psi)


class ReferenceTrajectory:
    """Segments chained from a start pose; ``at(t)`` gives the Reference at time t (s)."""

    def __init__(self, start: Pose, segments: list[Segment], t_start_s: float = 0.0):
        if not segments:
            raise ValueError("a reference trajectory needs at least one segment")
        self.start = start
        self.pieces: list[_Piece] = []
        t, pose = t_start_s, start
        for seg in segments:
            piece = _Piece(t, pose, seg)
            self.pieces.append(piece)
            t += piece.duration
            pose = piece.end()
        self.t_end_s = t
        self._t0s = [pc.t0 for pc in self.pieces]
        self.end_pose = pose

    @property
    def duration_s(self) -> float:
        return self.t_end_s - self.pieces[0].t0

    def at(self, t_s: float) -> Reference:
        if t_s >= self.t_end_s:
            e = self.end_pose
            return Reference(t_s, e.x_m, e.y_m, e.psi_rad, 0.0, 0.0)
        k = max(bisect.bisect_right(self._t0s, t_s) - 1, 0)
        pc = self.pieces[k]
        x, y, psi, v, w = pc.at(max(t_s - pc.t0, 0.0))
        return Reference(t_s, x, y, psi, v, w)

    def length_m(self) -> float:
        total = 0.0
        for pc in self.pieces:
            if isinstance(pc.seg, Line):
                total += pc.seg.length_m
            elif isinstance(pc.seg, Arc):
                total += abs(math.radians(pc.seg.sweep_deg)) * pc.seg.radius_m
        return total


def segment_from_dict(d: dict) -> Segment:
    """A segment from a TOML table: {type = 'line' | 'arc' | 'circle' | 'pivot' | 'hold', ...}."""
    d = dict(d)
    kind = d.pop("type", None)
    builders = {"line": Line, "arc": Arc, "pivot": Pivot, "hold": Hold}
    try:
        if kind == "circle":
            turns = d.pop("turns", 1.0)
            direction = d.pop("direction", "ccw")
            if direction not in ("ccw", "cw"):
                raise ValueError(f"circle direction must be 'ccw' or 'cw', got {direction!r}")
            sweep = 360.0 * turns * (1 if direction == "ccw" else -1)
            return Arc(radius_m=d.pop("radius_m"), sweep_deg=sweep, speed_mps=d.pop("speed_mps"), **d)
        if kind not in builders:
            raise ValueError(f"unknown segment type {kind!r} (line, arc, circle, pivot, hold)")
        return builders[kind](**d)
    except TypeError as e:
        raise ValueError(f"segment {kind!r}: {e}") from None
    except KeyError as e:
        raise ValueError(f"segment {kind!r}: missing {e}") from None
