"""MCAP logging shared by SITL runs and the companion (it lives here because the companion
logs aboard the robot and never imports sitl).

Channels carry JSON with a registered JSON schema (PlotJuggler refuses schema-less
channels); events go on a foxglove.Log channel. log_time is the run's clock (sim time in
SITL) added to a fixed epoch stored in the metadata, so Foxglove plays a SITL run in
simulated time. The writer flushes its chunk every ``flush_period_s`` of log time: a
process killed with SIGKILL loses at most that much (field-notes.md section 2).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Iterable

from mcap.writer import CompressionType, Writer

# 2026-01-01T00:00:00Z: SITL log times are this epoch plus sim time.
SIM_EPOCH_NS = 1_767_225_600 * 1_000_000_000

FOXGLOVE_LOG_SCHEMA = {
    "title": "foxglove.Log", "type": "object",
    "properties": {
        "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
        "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
        "message": {"type": "string"}, "name": {"type": "string"},
        "file": {"type": "string"}, "line": {"type": "integer"},
    },
}
LOG_LEVEL = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}


def _number_schema(title: str, fields: Iterable[str]) -> dict:
    return {"title": title, "type": "object",
            "properties": {"t_s": {"type": "number"}, **{f: {"type": ["number", "null"]} for f in fields}}}


class McapLog:
    """A run's MCAP file. ``channel(topic, fields)`` declares a numeric series once;
    ``write(topic, t_s, values)`` appends a sample (values in declared field order)."""

    def __init__(self, path: str | Path, *, profile: str = "", flush_period_s: float = 1.0,
                 chunk_size: int = 256 * 1024, epoch_ns: int = SIM_EPOCH_NS) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "wb")
        self._w = Writer(self._f, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._w.start(profile=profile, library="wallclimb")
        self.epoch_ns = epoch_ns
        self.flush_period_s = flush_period_s
        self._next_flush = flush_period_s
        self._channels: dict[str, tuple[int, tuple[str, ...], str]] = {}
        self._seq = 0
        self._log_ch = self._register("/events", FOXGLOVE_LOG_SCHEMA, "foxglove.Log")
        self.messages_written = 0
        self._closed = False
        self._w.add_metadata("clock", {"epoch_ns": str(epoch_ns), "time_base": "sim"})

    def _register(self, topic: str, schema: dict, name: str) -> int:
        sid = self._w.register_schema(name=name, encoding="jsonschema",
                                      data=json.dumps(schema).encode())
        return self._w.register_channel(topic=topic, message_encoding="json", schema_id=sid)

    def channel(self, topic: str, fields: Iterable[str], title: str | None = None) -> None:
        fields = tuple(fields)
        name = title or "wallclimb" + topic.replace("/", ".")
        cid = self._register(topic, _number_schema(name, fields), name)
        # A %-template: formatting a flat record this way costs about a third of building it
        # field by field (measured by bench/bench_closed_loop.py's log on/off figures).
        tmpl = "{" + ",".join(f'"{f}":%r' for f in ("t_s",) + fields) + "}"
        self._channels[topic] = (cid, fields, tmpl)

    def _t_ns(self, t_s: float) -> int:
        return self.epoch_ns + int(round(t_s * 1e9))

    def write(self, topic: str, t_s: float, values: Iterable[Any]) -> None:
        """One sample: values are numbers in the declared field order (pass booleans as
        0/1); NaN, inf and None become null."""
        cid, fields, tmpl = self._channels[topic]
        vals = (t_s, *values)
        try:
            fast = math.isfinite(sum(vals))
        except TypeError:  # a None among them
            fast = False
        if fast:
            text = tmpl % vals
        else:
            text = "{" + ",".join(
                f'"{n}":' + ("null" if v is None or not math.isfinite(v) else repr(float(v)))
                for n, v in zip(("t_s",) + fields, vals)) + "}"
        self._add(cid, t_s, text.encode())

    def event(self, t_s: float, message: str, level: str = "info", name: str = "wallclimb") -> None:
        ns = self._t_ns(t_s)
        rec = {"timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
               "level": LOG_LEVEL[level], "message": message, "name": name, "file": "", "line": 0}
        self._add(self._log_ch, t_s, json.dumps(rec).encode())

    def _add(self, cid: int, t_s: float, data: bytes) -> None:
        ns = self._t_ns(t_s)
        self._seq += 1
        self._w.add_message(channel_id=cid, log_time=ns, data=data, publish_time=ns, sequence=self._seq)
        self.messages_written += 1
        if t_s >= self._next_flush:
            self._w.flush()
            self._f.flush()
            self._next_flush = t_s + self.flush_period_s

    def metadata(self, name: str, values: dict[str, Any]) -> None:
        self._w.add_metadata(name, {k: str(v) for k, v in values.items()})

    def attachment(self, name: str, data: bytes, media_type: str = "text/plain", t_s: float = 0.0) -> None:
        ns = self._t_ns(t_s)
        self._w.add_attachment(create_time=ns, log_time=ns, name=name, media_type=media_type, data=data)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._w.finish()
            self._f.close()

    def __enter__(self) -> "McapLog":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
