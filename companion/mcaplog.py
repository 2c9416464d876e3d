"""MCAP logging shared by SITL runs and the companion (it lives here because the companion
logs aboard the robot and never imports sitl).

What a log holds:
- numeric series (``channel`` / ``write``): JSON or CDR messages with a registered schema
  (PlotJuggler refuses schema-less channels), one flat record per sample with ``t_s``
  (companion/mcap_schemas.py);
- events on ``/events`` as ``foxglove.Log``;
- the robot on the wall (``write_pose``): ``foxglove.FrameTransform`` on ``/tf`` (parent
  ``wall``, child ``base_link``) and ``foxglove.PoseInFrame`` on ``/pose``, so Foxglove's 3D
  panel shows it without a converter;
- metadata (``clock``: the epoch; ``version``: the project version and git commit; whatever
  the caller adds, e.g. ``run`` and ``params``) and attachments (the scenario file).

log_time (and publish_time) is the run's clock (sim time in SITL) added to a fixed epoch
stored in the ``clock`` metadata, so Foxglove plays a SITL run in simulated time.

Crash survival (docs/clients.md section 2): schema, channel, metadata and attachment records
go to the file at once, outside chunks; messages are gathered in a chunk that is closed,
compressed and handed to the OS every ``flush_period_s`` of log time (0.5 s), at a sample
boundary. A process killed with SIGKILL therefore loses at most the chunk in progress: under
0.5 s of log time (measured by tests/test_mcap_crash.py). ``fsync_period_s`` (off in SITL;
a few seconds aboard) also fsyncs, for power loss. SIGTERM: :func:`install_sigterm_handler`
(companion/mcap_sigterm.py; installed by default when the log is opened in the main thread
and SIGTERM has its default action) finishes every open log and then lets the signal
terminate the process.

The writer is this module's own, not ``mcap.writer.Writer``: that one builds a dataclass and
makes a dozen small writes per message (about 4 us); here a message is one ``struct.pack``
and a list append, and the indexes are arrays (companion/mcap_records.py). The records around
the messages (header, schemas, chunk index, statistics, footer...) are written with the mcap
package's record classes, so the file is what the mcap readers expect (tests decode it with
them).
"""

from __future__ import annotations

import json
import math
import os
import signal
from array import array
from collections import defaultdict
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, DataEnd, Header, Metadata,
                          MetadataIndex, Schema, Statistics)

from companion.mcap_records import MCAP_MAGIC, MSG_HDR, MSG_OVERHEAD, chunk_with_indexes, summary_and_footer
from companion.mcap_schemas import (FOXGLOVE_FRAME_TRANSFORM_SCHEMA, FOXGLOVE_LOG_SCHEMA,  # noqa: F401 (re-exported)
                                    FOXGLOVE_POSE_IN_FRAME_SCHEMA, LOG_LEVEL, cdr_series, json_series,
                                    log_record, yaw_quaternion)
from companion.mcap_sigterm import OPEN_LOGS, die, install_sigterm_handler

# 2026-01-01T00:00:00Z: SITL log times are this epoch plus sim time.
SIM_EPOCH_NS = 1_767_225_600 * 1_000_000_000


@lru_cache(maxsize=1)
def project_version() -> dict[str, str]:
    """The project version (package metadata), the git commit when run from a checkout (read
    from .git without running git), and the versions of Python and mcap."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    def ver(name: str) -> str:
        try:
            return version(name)
        except PackageNotFoundError:
            return "unknown"

    out = {"wallclimb": ver("wallclimb"), "mcap": ver("mcap"), "python": platform.python_version(),
           "git_commit": ""}
    git = Path(__file__).resolve().parents[1] / ".git"
    try:
        head = (git / "HEAD").read_text().strip()
        if head.startswith("ref: "):
            ref = head[5:]
            refp = git / ref
            if refp.exists():
                head = refp.read_text().strip()
            else:
                head = next((ln.split()[0] for ln in (git / "packed-refs").read_text().splitlines()
                             if ln.endswith(" " + ref)), "")
        out["git_commit"] = head
    except OSError:
        pass
    return out


class _Written(bytes):
    """Records already written, as summary_and_footer takes a record (``write(builder)``)."""

    def write(self, rb: RecordBuilder) -> None:
        rb.write(self)


class McapLog:
    """A run's MCAP file. ``channel(topic, fields)`` declares a numeric series once;
    ``write(topic, t_s, values)`` appends a sample (values in declared field order).
    ``overwrite=False``: an existing file is refused (FileExistsError), never truncated."""

    def __init__(self, path: str | Path, *, profile: str = "", flush_period_s: float = 0.5,
                 chunk_size: int = 512 * 1024, epoch_ns: int = SIM_EPOCH_NS, fsync_period_s: float = 0.0,
                 zstd_level: int = 1, sigterm: bool = True, encoding: str = "json",
                 pose_period_s: float = 0.05, overwrite: bool = True) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "wb" if overwrite else "xb")
        self.epoch_ns = epoch_ns
        self.encoding = encoding
        self.flush_period_s = flush_period_s
        self.fsync_period_s = fsync_period_s
        self._chunk_size = chunk_size
        # Parameters for chunk-sized inputs: small tables that stay in cache between chunks.
        self._zstd = zstandard.ZstdCompressor(compression_params=zstandard.ZstdCompressionParameters.from_level(
            zstd_level, source_size=64 * 1024))
        self._next_flush = flush_period_s
        self._next_fsync = fsync_period_s if fsync_period_s > 0 else math.inf
        self._pos = 0
        #: bytes handed to the OS at the last flush, whole records (the log protocol offers this much)
        self.flushed_bytes = 0
        self.finished = False  # no longer written: closed with its summary and footer, or abandoned
        self._rb = RecordBuilder()
        self._schemas: dict[int, Schema] = {}
        self._schema_ids: dict[tuple[str, str], int] = {}
        self._chans: dict[int, Channel] = {}
        self._channels: dict[str, tuple[int, Any]] = {}
        self._json_topics: dict[str, int] = {}
        self._chunk_indexes = RecordBuilder()  # ChunkIndex records, written as each chunk closes
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: defaultdict[int, int] = defaultdict(int)
        self._msg_start, self._msg_end = None, 0
        self._chunk_count = self._seq = 0
        self._new_chunk()
        self.messages_written = self.bytes_raw = 0
        self._closed = self._busy = self._term_pending = False

        self._raw(MCAP_MAGIC)
        version = project_version()
        Header(profile, f"wallclimb/{version['wallclimb']}").write(self._rb)
        self._emit()
        self._log_ch = self._register("/events", FOXGLOVE_LOG_SCHEMA, "foxglove.Log")
        self._tf_ch = None
        self._pose_chs: dict[str, int | None] = {}
        self.pose_period_s = pose_period_s
        self._pose_last: dict[str, float] = {}
        self.metadata("clock", {"epoch_ns": epoch_ns, "time_base": "sim"})
        self.metadata("version", version)
        self._hand_over()
        OPEN_LOGS.add(self)
        if sigterm:
            install_sigterm_handler()

    # -- low level -----------------------------------------------------------------------
    def _raw(self, data: bytes) -> None:
        self._f.write(data)
        self._pos += len(data)

    def _hand_over(self) -> None:
        self._f.flush()
        self.flushed_bytes = self._pos

    def _emit(self) -> int:
        """Write the record builder's content to the file; returns its offset."""
        off = self._pos
        self._raw(self._rb.end())
        return off

    def _new_chunk(self) -> None:
        self._parts: list[bytes] = []
        self._index: defaultdict[int, array] = defaultdict(lambda: array("Q"))
        self._off = 0

    def _register(self, topic: str, schema: dict | str, name: str, schema_encoding: str = "jsonschema",
                  message_encoding: str = "json") -> int:
        data = (json.dumps(schema) if isinstance(schema, dict) else schema).encode()
        key = (name, schema_encoding, data)
        sid = self._schema_ids.get(key)
        if sid is None:
            sid = len(self._schemas) + 1
            s = Schema(id=sid, name=name, encoding=schema_encoding, data=data)
            self._schemas[sid] = s
            self._schema_ids[key] = sid
            s.write(self._rb)
        cid = len(self._chans) + 1
        ch = Channel(id=cid, topic=topic, message_encoding=message_encoding, schema_id=sid, metadata={})
        self._chans[cid] = ch
        ch.write(self._rb)
        self._emit()
        self._hand_over()
        return cid

    # -- channels ------------------------------------------------------------------------
    def channel(self, topic: str, fields: Iterable[str], title: str | None = None,
                encoding: str | None = None) -> None:
        """Declare a numeric series: ``t_s`` and ``fields``, all float64. ``encoding`` is
        ``json`` (JSON schema; NaN and None written as null) or ``cdr`` (a ros2msg schema of
        float64 fields, ROS 2 CDR little-endian: one struct.pack, about 20x cheaper than the
        JSON text; Foxglove and PlotJuggler read both). Default: the log's ``encoding``."""
        fields = tuple(fields)
        encoding = encoding or self.encoding
        if encoding == "json":
            name, schema, enc = json_series(topic, fields, title)
            cid = self._register(topic, schema, name)
        elif encoding == "cdr":
            name, text, enc = cdr_series(topic, fields, title)
            cid = self._register(topic, text, name, schema_encoding="ros2msg", message_encoding="cdr")
        else:
            raise ValueError(f"unknown encoding {encoding!r} (json or cdr)")
        self._channels[topic] = (cid, enc)

    def json_channel(self, topic: str, schema: dict, name: str | None = None) -> None:
        """A channel of arbitrary JSON records (``write_json``) under a JSON schema."""
        self._json_topics[topic] = self._register(topic, schema, name or schema.get("title", topic))

    def _t_ns(self, t_s: float) -> int:
        return self.epoch_ns + round(t_s * 1e9)

    def write(self, topic: str, t_s: float, values: Iterable[Any]) -> None:
        """One sample: values are numbers in the declared field order (pass booleans as
        0/1); NaN, inf and None become null in JSON, NaN in CDR."""
        cid, enc = self._channels[topic]
        self._add(cid, t_s, enc((t_s, *values)))

    def write_json(self, topic: str, t_s: float, record: dict) -> None:
        self._add(self._json_topics[topic], t_s, json.dumps(record).encode())

    def event(self, t_s: float, message: str, level: str = "info", name: str = "wallclimb") -> None:
        rec = log_record(self._t_ns(t_s), message, level, name)
        self._add(self._log_ch, t_s, json.dumps(rec).encode())

    # -- the robot on the wall -----------------------------------------------------------
    def pose_channels(self, child: str = "base_link", pose_topic: str | None = "",
                      tf_topic: str | None = "/tf") -> None:
        """Register foxglove.FrameTransform on ``tf_topic`` (one channel for every child
        frame) and foxglove.PoseInFrame for ``child`` on ``pose_topic`` (default ``/pose``
        for base_link, ``/pose/<child>`` for another, e.g. the estimate); None for none.
        ``write_pose`` calls this on first use of a child frame."""
        if tf_topic and self._tf_ch is None:
            self._tf_ch = self._register(tf_topic, FOXGLOVE_FRAME_TRANSFORM_SCHEMA, "foxglove.FrameTransform")
        if pose_topic == "":
            pose_topic = "/pose" if child == "base_link" else f"/pose/{child}"
        self._pose_chs[child] = (self._register(pose_topic, FOXGLOVE_POSE_IN_FRAME_SCHEMA, "foxglove.PoseInFrame")
                                 if pose_topic else None)

    def write_pose(self, t_s: float, x: float, y: float, psi: float, frame: str = "wall",
                   child: str = "base_link") -> None:
        """The robot's pose on the wall plane (x, y in m, heading psi in rad about the wall
        normal): a FrameTransform frame -> child on /tf and a PoseInFrame in ``frame``. At
        most one per ``pose_period_s`` (20 Hz) for each child frame: enough for Foxglove's
        3D panel, and the numeric series hold the full-rate path."""
        last = self._pose_last.get(child)
        if last is not None and t_s - last < self.pose_period_s - 1e-9:
            return
        if not math.isfinite(x + y + psi):
            return  # Foxglove's JSON has no NaN; a missing pose is simply not sent
        self._pose_last[child] = t_s
        if child not in self._pose_chs:
            self.pose_channels(child)
        ns = self._t_ns(t_s)
        sec, nsec = divmod(ns, 1_000_000_000)
        qz, qw = math.sin(0.5 * psi), math.cos(0.5 * psi)
        if self._tf_ch is not None:
            self._add(self._tf_ch, t_s, (
                '{"timestamp":{"sec":%d,"nsec":%d},"parent_frame_id":"%s","child_frame_id":"%s",'
                '"translation":{"x":%r,"y":%r,"z":0.0},"rotation":{"x":0.0,"y":0.0,"z":%r,"w":%r}}'
                % (sec, nsec, frame, child, x, y, qz, qw)).encode())
        pose_ch = self._pose_chs[child]
        if pose_ch is not None:
            self._add(pose_ch, t_s, (
                '{"timestamp":{"sec":%d,"nsec":%d},"frame_id":"%s","pose":{"position":'
                '{"x":%r,"y":%r,"z":0.0},"orientation":{"x":0.0,"y":0.0,"z":%r,"w":%r}}}'
                % (sec, nsec, frame, x, y, qz, qw)).encode())

    # -- messages and chunks -------------------------------------------------------------
    def _add(self, cid: int, t_s: float, data: bytes) -> None:
        if t_s >= self._next_flush:  # before the message: chunks hold whole samples
            self._next_flush = t_s + self.flush_period_s
            self.flush()
        self._busy = True
        ns = self.epoch_ns + round(t_s * 1e9)
        self._seq += 1
        n = len(data)
        self._parts.append(MSG_HDR.pack(5, 22 + n, cid, self._seq, ns, ns) + data)
        self._index[cid].extend((ns, self._off))
        self._off += MSG_OVERHEAD + n
        self._counts[cid] += 1
        self.messages_written += 1
        self._busy = False
        if self._off >= self._chunk_size:
            self._finish_chunk()
        if self._term_pending:
            self.close()
            die(signal.SIGTERM)

    def _finish_chunk(self) -> None:
        if not self._parts:
            return
        raw = b"".join(self._parts)
        records, chunk_index = chunk_with_indexes(raw, self._zstd.compress(raw), self._index, self._pos)
        t0, t1 = chunk_index.message_start_time, chunk_index.message_end_time
        if self._msg_start is None or t0 < self._msg_start:
            self._msg_start = t0
        if t1 > self._msg_end:
            self._msg_end = t1
        self._raw(records)
        chunk_index.write(self._chunk_indexes)  # ~6 us now; all of them at the close took 45 ms an hour
        self._chunk_count += 1
        self.bytes_raw += len(raw)
        self._new_chunk()

    def size(self) -> int:
        """Bytes written so far (not the chunk in progress), as _raw counts every write."""
        return self._pos

    def flush(self) -> None:
        """Close the chunk in progress and hand the file to the OS (no fsync unless
        fsync_period_s has passed in log time)."""
        self._finish_chunk()
        self._hand_over()
        if self._next_flush >= self._next_fsync:
            os.fsync(self._f.fileno())
            self._next_fsync = self._next_flush + self.fsync_period_s

    # -- metadata and attachments --------------------------------------------------------
    def metadata(self, name: str, values: dict[str, Any]) -> None:
        Metadata(name=name, metadata={k: str(v) for k, v in values.items()}).write(self._rb)
        length = self._rb.count
        off = self._emit()
        self._metadata_indexes.append(MetadataIndex(offset=off, length=length, name=name))
        self._hand_over()

    def attachment(self, name: str, data: bytes, media_type: str = "text/plain", t_s: float = 0.0) -> None:
        ns = self._t_ns(t_s)
        Attachment(create_time=ns, log_time=ns, name=name, media_type=media_type, data=data).write(self._rb)
        length = self._rb.count
        off = self._emit()
        self._attachment_indexes.append(AttachmentIndex(
            offset=off, length=length, create_time=ns, log_time=ns, data_size=len(data), name=name,
            media_type=media_type))
        self._hand_over()

    # -- the end -------------------------------------------------------------------------
    def close(self) -> None:
        """Finish the file: last chunk, data end, summary (schemas, channels, statistics,
        chunk/attachment/metadata indexes, summary offsets), footer, magic."""
        if self._closed:
            return
        self._closed = True
        OPEN_LOGS.discard(self)
        self._finish_chunk()
        DataEnd(0).write(self._rb)
        self._emit()
        stats = Statistics(
            message_count=self.messages_written, schema_count=len(self._schemas),
            channel_count=len(self._chans), attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes), chunk_count=self._chunk_count,
            message_start_time=self._msg_start or 0, message_end_time=self._msg_end,
            channel_message_counts=dict(self._counts))
        self._raw(summary_and_footer(self._pos, (
            (Opcode.SCHEMA, self._schemas.values()), (Opcode.CHANNEL, self._chans.values()),
            (Opcode.STATISTICS, [stats]), (Opcode.CHUNK_INDEX, [_Written(self._chunk_indexes.end())]),
            (Opcode.ATTACHMENT_INDEX, self._attachment_indexes),
            (Opcode.METADATA_INDEX, self._metadata_indexes))))
        self._raw(MCAP_MAGIC)
        self._hand_over()
        if self.fsync_period_s > 0:
            os.fsync(self._f.fileno())
        self._f.close()
        self.finished = True

    def abandon(self) -> None:
        """Stop writing, the file unfinished (the disk is full: a write raised): ``finished``, no longer
        written. What reached the disk stays readable (companion/mcap_recover.py); the fd is closed."""
        self.finished = True  # also after a close that failed half-way
        if self._closed:
            return
        self._closed = True
        OPEN_LOGS.discard(self)
        self._new_chunk()
        try:
            self._f.close()  # flushes the buffer first: may raise again
        except OSError:
            try:
                os.close(self._f.fileno())
            except (OSError, ValueError):
                pass

    def __enter__(self) -> "McapLog":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
