"""Reading a run's MCAP log back, whole or cut short.

``read_log(path)`` streams the file record by record (the mcap package's StreamReader, the
engine of its NonSeekingReader, with CRCs checked) instead of seeking to the summary: a file
whose writer was killed has no summary and no footer, and ``make_reader`` reads nothing from
it. Every complete chunk is read; a torn record at the end stops the stream, and the result
says the log was cut short (``truncated``) and where (``last_t_s``).

``recover(src, dst)`` writes what was readable into a new, finished, indexed file (summary,
footer), which every MCAP tool opens.

Decoding: JSON channels (``json``) are flattened (nested keys joined with '.'; null -> NaN);
CDR channels of a ros2msg schema of float64 fields (McapLog's ``encoding="cdr"``) are
unpacked. foxglove.FrameTransform / PoseInFrame records also get ``x_m``, ``y_m``,
``psi_rad`` (yaw from the quaternion); foxglove.Log records become events.
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Attachment, Channel, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

LEVEL_NAME = {0: "unknown", 1: "debug", 2: "info", 3: "warning", 4: "error", 5: "fatal"}


@dataclass
class Event:
    t_s: float
    level: str
    name: str
    message: str


@dataclass
class LogData:
    path: str
    series: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    schemas: dict[str, tuple[str, str, str]] = field(default_factory=dict)  # topic: name, schema enc, msg enc
    library: str = ""
    messages: int = 0
    truncated: bool = False
    error: str | None = None  # what stopped the stream, when it was cut short
    last_t_s: float | None = None
    epoch_ns: int = 0

    def has(self, topic: str) -> bool:
        return topic in self.series and len(self.series[topic].get("t_s", ())) > 0

    def param(self, name: str, default: Any = None) -> Any:
        v = self.metadata.get("params", {}).get(name)
        if v is None:
            return default
        try:
            return float(v)
        except ValueError:
            return v


def _flatten(d: dict, prefix: str = "", out: dict | None = None) -> dict:
    out = {} if out is None else out
    for k, v in d.items():
        key = prefix + k
        if isinstance(v, dict):
            _flatten(v, key + ".", out)
        else:
            out[key] = v
    return out


def _ros2_float_struct(schema_text: str) -> tuple[struct.Struct, tuple[str, ...]] | None:
    names = []
    for line in schema_text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        typ, _, name = line.partition(" ")
        if typ != "float64":
            return None  # not one of ours: leave it undecoded
        names.append(name.strip())
    return struct.Struct("<4x%dd" % len(names)), tuple(names)


def _stamp_s(rec: dict, epoch_ns: int) -> float | None:
    ts = rec.get("timestamp")
    if isinstance(ts, dict) and "sec" in ts:
        return (int(ts["sec"]) * 1_000_000_000 + int(ts.get("nsec", 0)) - epoch_ns) / 1e9
    return None


def iter_records(path: str | Path):
    """(record, None) for each readable record, then (None, error text) if the stream ended
    without its footer."""
    with open(path, "rb") as f:
        reader = StreamReader(f, validate_crcs=True)
        try:
            for rec in reader.records:
                yield rec, None
        except Exception as e:  # a torn record, a short chunk, a bad CRC
            yield None, f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
            return
    if reader._footer is None:
        yield None, "no footer"


class _Scan:
    """What ``read_log`` gathers from the records of a log, in the order they come."""

    def __init__(self, out: LogData) -> None:
        self.out = out
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.decoders: dict[int, Any] = {}
        self.rows: dict[str, dict[str, list]] = {}
        self.raw_events: list[tuple[int, dict]] = []
        self.last_ns = None
        self.saw_footer = False

    def record(self, rec) -> None:
        out = self.out
        if isinstance(rec, Header):
            out.library = rec.library
        elif isinstance(rec, Schema):
            self.schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            self.channels[rec.id] = rec
        elif isinstance(rec, Metadata):
            out.metadata[rec.name] = dict(rec.metadata)
            if rec.name == "clock":
                out.epoch_ns = int(rec.metadata.get("epoch_ns", 0))
        elif isinstance(rec, Attachment):
            out.attachments[rec.name] = rec.data
        elif isinstance(rec, Footer):
            self.saw_footer = True
        elif isinstance(rec, Message):
            self.message(rec)

    def decoder(self, ch: Channel) -> tuple[str, Any]:
        """(kind, info) for a channel's messages: ("cdr", (struct, names) or None),
        ("log", name), ("json", name) or ("skip", None)."""
        dec = self.decoders.get(ch.id)
        if dec is None:
            sc = self.schemas.get(ch.schema_id)
            name = sc.name if sc else ""
            self.out.schemas[ch.topic] = (name, sc.encoding if sc else "", ch.message_encoding)
            if ch.message_encoding == "cdr" and sc and sc.encoding == "ros2msg":
                dec = ("cdr", _ros2_float_struct(sc.data.decode()))
            elif ch.message_encoding == "json":
                dec = ("log" if name == "foxglove.Log" else "json", name)
            else:
                dec = ("skip", None)
            self.decoders[ch.id] = dec
        return dec

    def message(self, rec: Message) -> None:
        ch = self.channels.get(rec.channel_id)
        if ch is None:
            return
        self.out.messages += 1
        self.last_ns = rec.log_time if self.last_ns is None else max(self.last_ns, rec.log_time)
        kind, info = self.decoder(ch)
        if kind == "log":
            self.raw_events.append((rec.log_time, json.loads(rec.data)))
            return
        if kind == "json":
            d = _flatten(json.loads(rec.data))
        elif kind == "cdr" and info is not None:
            d = dict(zip(info[1], info[0].unpack_from(rec.data)))
        else:
            return
        d["_log_time"] = rec.log_time
        acc = self.rows.setdefault(ch.topic, {})
        n = len(next(iter(acc.values()))) if acc else 0
        for k, v in d.items():
            col = acc.get(k)
            if col is None:
                col = acc[k] = [math.nan] * n
            col.append(math.nan if v is None else v)
        for k, col in acc.items():  # a field missing from this record
            if len(col) == n:
                col.append(math.nan)

    def finish(self) -> None:
        """The series as arrays, the events in time order, the last message's time."""
        out = self.out
        epoch = out.epoch_ns
        for topic, acc in self.rows.items():
            out.series[topic] = _columns(acc, epoch, out.schemas.get(topic, ("",))[0])
        for ns, rec in sorted(self.raw_events, key=lambda e: e[0]):
            out.events.append(Event((ns - epoch) / 1e9, LEVEL_NAME.get(int(rec.get("level", 0)), "unknown"),
                                    str(rec.get("name", "")), str(rec.get("message", ""))))
        if self.last_ns is not None:
            out.last_t_s = (self.last_ns - epoch) / 1e9


def _columns(acc: dict[str, list], epoch: int, schema_name: str) -> dict[str, np.ndarray]:
    """A topic's columns as arrays, with ``t_s`` (from the log time when the records have
    none) and, for the Foxglove pose schemas, ``x_m``, ``y_m`` and ``psi_rad``."""
    cols = {}
    for k, v in acc.items():
        try:
            cols[k] = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            cols[k] = np.asarray(v, dtype=object)
    if "t_s" not in cols:
        cols["t_s"] = (cols["_log_time"] - epoch) / 1e9
    if schema_name in ("foxglove.FrameTransform", "foxglove.PoseInFrame"):
        pre = "translation." if schema_name == "foxglove.FrameTransform" else "pose.position."
        qpre = "rotation." if schema_name == "foxglove.FrameTransform" else "pose.orientation."
        cols["x_m"], cols["y_m"] = cols[pre + "x"], cols[pre + "y"]
        qx, qy, qz, qw = (cols[qpre + c] for c in "xyzw")
        cols["psi_rad"] = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return cols


def read_log(path: str | Path) -> LogData:
    """Everything readable in a log, cut short or not."""
    out = LogData(str(path))
    if Path(path).stat().st_size == 0:
        out.truncated, out.error = True, "empty file"
        return out
    scan = _Scan(out)
    for rec, err in iter_records(path):
        if err is not None:
            out.truncated, out.error = True, err
            break
        scan.record(rec)
    if not scan.saw_footer and not out.truncated:
        out.truncated, out.error = True, "no footer"
    scan.finish()
    return out


def recover(src: str | Path, dst: str | Path) -> LogData:
    """Copy every readable record of ``src`` into a finished, indexed MCAP file ``dst``
    (the messages keep their channels, times and bytes). Returns what ``read_log`` says
    of ``src``."""
    from mcap.writer import CompressionType, Writer

    info = read_log(src)
    with open(dst, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        header_done = False
        sid_map: dict[int, int] = {}
        cid_map: dict[int, int] = {}
        schemas: dict[int, Schema] = {}
        for rec, err in iter_records(src):
            if err is not None:
                break
            if isinstance(rec, Header):
                w.start(profile=rec.profile, library=rec.library)
                header_done = True
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                if rec.schema_id and rec.schema_id not in sid_map and rec.schema_id in schemas:
                    s = schemas[rec.schema_id]
                    sid_map[rec.schema_id] = w.register_schema(s.name, s.encoding, s.data)
                if rec.id not in cid_map:
                    cid_map[rec.id] = w.register_channel(rec.topic, rec.message_encoding,
                                                         sid_map.get(rec.schema_id, 0), dict(rec.metadata))
            elif isinstance(rec, Message) and rec.channel_id in cid_map:
                w.add_message(cid_map[rec.channel_id], rec.log_time, rec.data, rec.publish_time, rec.sequence)
            elif isinstance(rec, Metadata):
                w.add_metadata(rec.name, dict(rec.metadata))
            elif isinstance(rec, Attachment):
                w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
            elif isinstance(rec, (DataEnd, Footer)):
                break
        if not header_done:
            w.start(library="wallclimb/recovered")
        if info.truncated:
            w.add_metadata("recovered", {"source": str(src), "cut_short": "true", "reason": info.error or "",
                                         "last_t_s": "" if info.last_t_s is None else repr(info.last_t_s)})
        w.finish()
    return info
