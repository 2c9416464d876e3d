"""What the messages of a McapLog look like: the Foxglove JSON schemas of its events and poses,
and the schema and encoder of a numeric series (companion/mcaplog.py).

A numeric series is ``t_s`` and named float64 fields, in one of two encodings (Foxglove and
PlotJuggler read both); every channel has a schema, since PlotJuggler refuses a channel
without one (docs/clients.md section 2):
- ``json``: a JSON schema and one flat JSON object per sample; NaN, inf and None are
  written as null;
- ``cdr``: a ros2msg schema of float64 fields and ROS 2 CDR little-endian, one struct.pack
  per sample (about 20x cheaper than the JSON text); None is written as NaN.
"""

from __future__ import annotations

import math
import re
import struct
from typing import Any, Callable, Iterable

_TIME = {"type": "object", "title": "time",
         "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0}}}
_VEC3 = {"type": "object", "title": "foxglove.Vector3",
         "properties": {k: {"type": "number"} for k in ("x", "y", "z")}}
_QUAT = {"type": "object", "title": "foxglove.Quaternion",
         "properties": {k: {"type": "number"} for k in ("x", "y", "z", "w")}}

FOXGLOVE_LOG_SCHEMA = {
    "title": "foxglove.Log", "type": "object",
    "properties": {
        "timestamp": _TIME,
        "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
        "message": {"type": "string"}, "name": {"type": "string"},
        "file": {"type": "string"}, "line": {"type": "integer"},
    },
}
FOXGLOVE_FRAME_TRANSFORM_SCHEMA = {
    "title": "foxglove.FrameTransform", "type": "object",
    "description": "A transform between two reference frames in 3D space",
    "properties": {
        "timestamp": _TIME,
        "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
        "translation": _VEC3, "rotation": _QUAT,
    },
}
FOXGLOVE_POSE_IN_FRAME_SCHEMA = {
    "title": "foxglove.PoseInFrame", "type": "object",
    "description": "A timestamped pose for an object or reference frame in 3D space",
    "properties": {
        "timestamp": _TIME, "frame_id": {"type": "string"},
        "pose": {"type": "object", "title": "foxglove.Pose",
                 "properties": {"position": _VEC3, "orientation": _QUAT}},
    },
}
LOG_LEVEL = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}

_CDR_LE = b"\x00\x01\x00\x00"  # CDR encapsulation header: plain CDR, little-endian

#: a series encoder: the sample (t_s, *values) -> the message bytes
Encoder = Callable[[tuple], bytes]


def _number_schema(title: str, fields: Iterable[str]) -> dict:
    return {"title": title, "type": "object",
            "properties": {"t_s": {"type": "number"}, **{f: {"type": ["number", "null"]} for f in fields}}}


def json_series(topic: str, fields: tuple[str, ...], title: str | None = None) -> tuple[str, dict, Encoder]:
    """(schema name, JSON schema, encoder) of a JSON series on ``topic``."""
    name = title or "wallclimb" + topic.replace("/", ".")
    # %.17g round-trips every double exactly and costs 40% less than %r.
    tmpl = "{" + ",".join(f'"{f}":%.17g' for f in ("t_s",) + fields) + "}"
    all_fields = ("t_s",) + fields

    def enc(vals, tmpl=tmpl, all_fields=all_fields):
        try:
            if math.isfinite(sum(vals)):
                return (tmpl % vals).encode()
        except TypeError:  # a None among them
            pass
        return ("{" + ",".join(
            f'"{n}":' + ("null" if v is None or not math.isfinite(v) else "%.17g" % v)
            for n, v in zip(all_fields, vals)) + "}").encode()
    return name, _number_schema(name, fields), enc


def cdr_series(topic: str, fields: tuple[str, ...], title: str | None = None) -> tuple[str, str, Encoder]:
    """(schema name, ros2msg schema text, encoder) of a CDR series on ``topic``."""
    name = title or "wallclimb_msgs/msg/" + "".join(w.capitalize() for w in re.split(r"[/_.]", topic) if w)
    text = "".join(f"float64 {f}\n" for f in ("t_s",) + fields)
    pack = struct.Struct("<4s%dd" % (len(fields) + 1)).pack

    def enc(vals, pack=pack):
        try:
            return pack(_CDR_LE, *vals)
        except (struct.error, TypeError):
            return pack(_CDR_LE, *(math.nan if v is None else float(v) for v in vals))
    return name, text, enc


def log_record(ns: int, message: str, level: str, name: str) -> dict[str, Any]:
    """A foxglove.Log record at ``ns`` (log time)."""
    return {"timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
            "level": LOG_LEVEL[level], "message": message, "name": name, "file": "", "line": 0}


def yaw_quaternion(psi: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by psi about the wall normal (z)."""
    return 0.0, 0.0, math.sin(0.5 * psi), math.cos(0.5 * psi)
