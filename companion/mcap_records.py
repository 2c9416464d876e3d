"""The MCAP records McapLog lays out itself: messages, chunks with their message indexes, and
the summary section with the footer (companion/mcaplog.py).

A message is one ``struct.pack`` of its header (``MSG_HDR``) plus its data; a chunk's index
is an array of (log_time, offset) pairs per channel, written as the message index records
after the chunk. The other records come from the mcap package's record classes, so the file
is what the mcap readers expect.
"""

from __future__ import annotations

import struct
import sys
import zlib
from array import array
from typing import Iterable

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import ChunkIndex, Footer, SummaryOffset

MCAP_MAGIC = b"\x89MCAP0\r\n"

# Message record: opcode, record length, channel id, sequence, log_time, publish_time.
MSG_HDR = struct.Struct("<BQHIQQ")
MSG_OVERHEAD = MSG_HDR.size  # 31 bytes
# Chunk record up to its compression string's length; message index record up to its entries.
_CHUNK_HDR = struct.Struct("<BQQQQII")
_MI_HDR = struct.Struct("<BQHI")
_LITTLE = sys.byteorder == "little"


def chunk_with_indexes(raw: bytes, comp: bytes, index: dict[int, array], offset: int) -> tuple[bytes, ChunkIndex]:
    """The chunk record of the messages ``raw`` (``comp`` compressed with zstd), followed by
    their message index records, to be written at file ``offset``; and its chunk index.
    ``index``: channel id -> array of (log_time, offset in raw) pairs (byte-swapped in place
    on a big-endian machine)."""
    t0 = min(min(a[0::2]) for a in index.values())
    t1 = max(max(a[0::2]) for a in index.values())
    # Chunk record: start, end, uncompressed size and CRC, compression, records.
    chunk = b"".join((_CHUNK_HDR.pack(Opcode.CHUNK, 8 + 8 + 8 + 4 + 8 + 8 + len(comp), t0, t1, len(raw),
                                      zlib.crc32(raw), 4), b"zstd", struct.pack("<Q", len(comp)), comp))
    pieces = [chunk]
    off = offset + len(chunk)
    mi_start = off
    offsets = {}
    for cid, idx in index.items():
        if not _LITTLE:
            idx.byteswap()
        body = idx.tobytes()
        rec = _MI_HDR.pack(Opcode.MESSAGE_INDEX, 6 + len(body), cid, len(body)) + body
        offsets[cid] = off
        off += len(rec)
        pieces.append(rec)
    return b"".join(pieces), ChunkIndex(
        message_start_time=t0, message_end_time=t1, chunk_start_offset=offset,
        chunk_length=len(chunk), message_index_offsets=offsets, message_index_length=off - mi_start,
        compression="zstd", compressed_size=len(comp), uncompressed_size=len(raw))


def summary_and_footer(summary_start: int, groups: Iterable[tuple[Opcode, Iterable]]) -> bytes:
    """The summary section at file offset ``summary_start``: each group of records (opcode,
    records) that has any, then the summary offsets of those groups; then the footer
    (its CRC covers the summary and the footer's own fields)."""
    sb = RecordBuilder()
    offsets: list[SummaryOffset] = []
    for opcode, records in groups:
        start = sb.count
        for r in records:
            r.write(sb)
        if sb.count > start:
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=sb.count - start))
    summary_offset_start = summary_start + sb.count
    for o in offsets:
        o.write(sb)
    summary = sb.end()
    crc = zlib.crc32(summary)
    crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc)
    Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
           summary_crc=crc).write(sb)
    return summary + sb.end()
