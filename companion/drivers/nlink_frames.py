"""The NLink protocol of the Nooploop LinkTrack UWB tag: frame layouts, decoders, encoders and
the incremental stream parser (docs/clients.md section 3). The tag on a serial port is
companion/drivers/nlink.py.

Frames start with 0x55 and a function mark; all fields are little-endian; the last byte is
the checksum, the sum of every preceding byte mod 256. Scaled integers: int24 positions and
distances /1000 (m), int24 velocities /10000 (m/s), int16 angles /100 (deg), u8 eop /100 (m),
u16 voltage /1000 (V), u8 RSSI / -2 (dBm); gyro (rad/s), accelerometer (m/s^2) and
quaternion (w, x, y, z) are float32. Times are the device's milliseconds (u32):
``local_time`` since the tag powered on, ``system_time`` the network's synchronised clock.

TagFrame0 (mark 0x01), fixed 128 bytes. Byte offsets:
    2 id, 3 role, 4 pos 3 x int24, 13 vel 3 x int24, 22 dis 8 x int24, 46 gyro 3 x f32,
    58 acc 3 x f32, (70..81 reserved), 82 angle 3 x int16, 88 quaternion 4 x f32,
    (104..107 reserved), 108 local_time u32, 112 system_time u32, (116 reserved),
    117 eop 3 x u8, 120 voltage u16, (122..126 reserved), 127 checksum.
NodeFrame2 (mark 0x04; what ArduPilot's AP_Beacon_Nooploop parses), variable length:
    2 frame length u16 (whole frame, checksum included), 4 role, 5 id, 6 system_time u32,
    10 eop 3 x u8, 13 pos 3 x int24, 22 vel 3 x int24, (31..39 reserved), 40 gyro 3 x f32,
    52 acc 3 x f32, (64..75 reserved), 76 angle 3 x int16, 82 quaternion 4 x f32,
    (98..101 reserved), 102 local_time u32, (106..115 reserved), 116 voltage u16,
    118 valid node count u8; then per node 13 bytes: role u8, id u8, dis int24, fp_rssi u8,
    rx_rssi u8, system_time u32, 2 reserved; then the checksum. So length = 120 + 13 n.

The layouts are those published by Nooploop (nooploop-dev/nlink_unpack, nlink_parser); this
module is written from the layout, and its tests decode Nooploop's published test vectors.

:class:`NLinkParser` is incremental: ``feed(bytes)`` returns the frames completed so far and
keeps a partial frame for the next call. On a noisy stream it resynchronises: it looks for
0x55 followed by a known mark, checks the length (fixed, or plausible and consistent with the
node count), verifies the checksum, and on any failure skips ONE byte and searches again, so a
false 0x55 inside garbage or inside a corrupted frame never costs the next good frame.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

HEADER = 0x55
MARK_TAG_FRAME0 = 0x01
MARK_NODE_FRAME2 = 0x04
TAG_FRAME0_LEN = 128
NODE_FRAME2_FIXED = 119  # bytes before the node records
NODE_FRAME2_NODE = 13
NODE_FRAME2_MAX = 4096  # the protocol's own bound on a frame
NODE_FRAME2_MIN = NODE_FRAME2_FIXED + 1

ROLE_NODE, ROLE_ANCHOR, ROLE_TAG, ROLE_CONSOLE, ROLE_DT_MASTER, ROLE_DT_SLAVE, ROLE_MONITOR = range(7)
ROLE_MAX = ROLE_MONITOR

_F32x3 = struct.Struct("<3f")
_F32x4 = struct.Struct("<4f")
_I16x3 = struct.Struct("<3h")
_U32 = struct.Struct("<I")
_U16 = struct.Struct("<H")


def _i24(b: bytes | bytearray | memoryview, o: int) -> int:
    v = b[o] | (b[o + 1] << 8) | (b[o + 2] << 16)
    return v - 0x1000000 if v & 0x800000 else v


def _i24s(b, o: int, n: int, scale: float) -> tuple[float, ...]:
    return tuple(_i24(b, o + 3 * k) / scale for k in range(n))


def checksum(data: bytes | bytearray | memoryview) -> int:
    return sum(data) & 0xFF


@dataclass(slots=True)
class TagFrame0:
    id: int
    role: int
    pos_m: tuple[float, float, float]
    vel_mps: tuple[float, float, float]
    dis_m: tuple[float, ...]  # 8 anchor distances
    gyro_rps: tuple[float, float, float]
    acc_mps2: tuple[float, float, float]
    angle_deg: tuple[float, float, float]  # roll, pitch, yaw
    quaternion: tuple[float, float, float, float]  # w, x, y, z
    local_time_ms: int
    system_time_ms: int
    eop_m: tuple[float, float, float]
    voltage_v: float


@dataclass(slots=True)
class NodeRange:
    role: int
    id: int
    dis_m: float
    fp_rssi_dbm: float
    rx_rssi_dbm: float
    system_time_ms: int


@dataclass(slots=True)
class NodeFrame2:
    role: int
    id: int
    system_time_ms: int
    eop_m: tuple[float, float, float]
    pos_m: tuple[float, float, float]
    vel_mps: tuple[float, float, float]
    gyro_rps: tuple[float, float, float]
    acc_mps2: tuple[float, float, float]
    angle_deg: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    local_time_ms: int
    voltage_v: float
    nodes: list[NodeRange] = field(default_factory=list)


def decode_tag_frame0(b: bytes | bytearray | memoryview) -> TagFrame0:
    """Decode one complete, checksum-verified TagFrame0 (128 bytes)."""
    return TagFrame0(
        id=b[2], role=b[3],
        pos_m=_i24s(b, 4, 3, 1000.0), vel_mps=_i24s(b, 13, 3, 10000.0), dis_m=_i24s(b, 22, 8, 1000.0),
        gyro_rps=_F32x3.unpack_from(b, 46), acc_mps2=_F32x3.unpack_from(b, 58),
        angle_deg=tuple(a / 100.0 for a in _I16x3.unpack_from(b, 82)),
        quaternion=_F32x4.unpack_from(b, 88),
        local_time_ms=_U32.unpack_from(b, 108)[0], system_time_ms=_U32.unpack_from(b, 112)[0],
        eop_m=(b[117] / 100.0, b[118] / 100.0, b[119] / 100.0),
        voltage_v=_U16.unpack_from(b, 120)[0] / 1000.0)


def decode_node_frame2(b: bytes | bytearray | memoryview) -> NodeFrame2:
    """Decode one complete, checksum-verified NodeFrame2."""
    n = b[118]
    nodes = []
    for k in range(n):
        o = NODE_FRAME2_FIXED + NODE_FRAME2_NODE * k
        nodes.append(NodeRange(b[o], b[o + 1], _i24(b, o + 2) / 1000.0, b[o + 5] / -2.0, b[o + 6] / -2.0,
                               _U32.unpack_from(b, o + 7)[0]))
    return NodeFrame2(
        role=b[4], id=b[5], system_time_ms=_U32.unpack_from(b, 6)[0],
        eop_m=(b[10] / 100.0, b[11] / 100.0, b[12] / 100.0),
        pos_m=_i24s(b, 13, 3, 1000.0), vel_mps=_i24s(b, 22, 3, 10000.0),
        gyro_rps=_F32x3.unpack_from(b, 40), acc_mps2=_F32x3.unpack_from(b, 52),
        angle_deg=tuple(a / 100.0 for a in _I16x3.unpack_from(b, 76)),
        quaternion=_F32x4.unpack_from(b, 82),
        local_time_ms=_U32.unpack_from(b, 102)[0], voltage_v=_U16.unpack_from(b, 116)[0] / 1000.0,
        nodes=nodes)


class NLinkParser:
    """Incremental NLink frame extractor and decoder for TagFrame0 and NodeFrame2.

    ``feed(data) -> list[TagFrame0 | NodeFrame2]``. Counters: ``frames``, ``bad_checksum``
    (a candidate with a plausible header and length whose checksum failed), ``bad_length``
    (a NodeFrame2 length out of range or inconsistent with its node count), ``skipped_bytes``
    (bytes discarded while resynchronising), ``implausible`` (checksum right but the role byte
    out of range: a false candidate in noise).

    An 8-bit checksum lets about 1 in 256 false candidates through (a 0x55 + mark inside noise
    whose claimed span happens to sum right); the role check cuts that by 36x for random noise.
    A false frame accepted swallows the bytes it spans, so the worst case is one good frame
    lost per false accept; parsing then continues at the false frame's end.
    """

    def __init__(self, max_buffer: int = 2 * NODE_FRAME2_MAX) -> None:
        self._buf = bytearray()
        self.max_buffer = max_buffer
        self.frames = 0
        self.bad_checksum = 0
        self.bad_length = 0
        self.skipped_bytes = 0
        self.implausible = 0

    def reset(self) -> None:
        self._buf.clear()

    @property
    def pending(self) -> int:
        return len(self._buf)

    def feed(self, data: bytes | bytearray | memoryview) -> list:
        buf = self._buf
        buf += data
        out: list = []
        i, n = 0, len(buf)
        while i < n:  # every pass consumes at least one byte or ends the loop
            j = buf.find(HEADER, i)
            if j < 0:
                self.skipped_bytes += n - i
                i = n
                break
            self.skipped_bytes += j - i
            i = j
            if n - i < 2:
                break  # wait for the mark
            mark = buf[i + 1]
            if mark == MARK_TAG_FRAME0:
                length = TAG_FRAME0_LEN
            elif mark == MARK_NODE_FRAME2:
                if n - i < 4:
                    break
                length = buf[i + 2] | (buf[i + 3] << 8)
                if not NODE_FRAME2_MIN <= length <= NODE_FRAME2_MAX or \
                        (length - NODE_FRAME2_MIN) % NODE_FRAME2_NODE:
                    self.bad_length += 1
                    i += 1
                    self.skipped_bytes += 1
                    continue
            else:
                i += 1
                self.skipped_bytes += 1
                continue
            if n - i < length:
                break  # wait for the rest
            end = i + length
            frame = memoryview(buf)[i:end]
            try:
                ok = (sum(frame[:-1]) & 0xFF) == buf[end - 1]
                if ok and buf[i + (3 if mark == MARK_TAG_FRAME0 else 4)] > ROLE_MAX:
                    self.implausible += 1  # an 8-bit checksum passes 1 false candidate in 256
                    ok = False
                elif ok and mark == MARK_NODE_FRAME2 and \
                        length != NODE_FRAME2_MIN + NODE_FRAME2_NODE * buf[i + 118]:
                    self.bad_length += 1
                    ok = False
                elif not ok:
                    self.bad_checksum += 1
                if ok:
                    out.append(decode_tag_frame0(frame) if mark == MARK_TAG_FRAME0 else decode_node_frame2(frame))
            finally:
                frame.release()
            if ok:
                self.frames += 1
                i = end
            else:
                i += 1
                self.skipped_bytes += 1
        del buf[:i]
        if len(buf) > self.max_buffer:  # cannot happen with the bounds above; a guard all the same
            self.skipped_bytes += len(buf) - self.max_buffer
            del buf[:len(buf) - self.max_buffer]
        return out


# --- encoding (tests, benchmarks, simulated devices) -----------------------------------------
def _p24(v: float, scale: float) -> bytes:
    k = int(round(v * scale))
    if not -0x800000 <= k <= 0x7FFFFF:
        raise ValueError(f"{v} does not fit an int24 at scale {scale}")
    return (k & 0xFFFFFF).to_bytes(3, "little")


def _p24s(vals, scale: float) -> bytes:
    return b"".join(_p24(v, scale) for v in vals)


def encode_tag_frame0(f: TagFrame0) -> bytes:
    b = bytearray(TAG_FRAME0_LEN)
    b[0], b[1], b[2], b[3] = HEADER, MARK_TAG_FRAME0, f.id, f.role
    b[4:13] = _p24s(f.pos_m, 1000.0)
    b[13:22] = _p24s(f.vel_mps, 10000.0)
    b[22:46] = _p24s(tuple(f.dis_m) + (0.0,) * (8 - len(f.dis_m)), 1000.0)
    _F32x3.pack_into(b, 46, *f.gyro_rps)
    _F32x3.pack_into(b, 58, *f.acc_mps2)
    _I16x3.pack_into(b, 82, *(int(round(a * 100.0)) for a in f.angle_deg))
    _F32x4.pack_into(b, 88, *f.quaternion)
    _U32.pack_into(b, 108, f.local_time_ms)
    _U32.pack_into(b, 112, f.system_time_ms)
    b[117:120] = bytes(min(255, int(round(e * 100.0))) for e in f.eop_m)
    _U16.pack_into(b, 120, int(round(f.voltage_v * 1000.0)))
    b[127] = checksum(b[:127])
    return bytes(b)


def encode_node_frame2(f: NodeFrame2) -> bytes:
    length = NODE_FRAME2_MIN + NODE_FRAME2_NODE * len(f.nodes)
    b = bytearray(length)
    b[0], b[1] = HEADER, MARK_NODE_FRAME2
    _U16.pack_into(b, 2, length)
    b[4], b[5] = f.role, f.id
    _U32.pack_into(b, 6, f.system_time_ms)
    b[10:13] = bytes(min(255, int(round(e * 100.0))) for e in f.eop_m)
    b[13:22] = _p24s(f.pos_m, 1000.0)
    b[22:31] = _p24s(f.vel_mps, 10000.0)
    _F32x3.pack_into(b, 40, *f.gyro_rps)
    _F32x3.pack_into(b, 52, *f.acc_mps2)
    _I16x3.pack_into(b, 76, *(int(round(a * 100.0)) for a in f.angle_deg))
    _F32x4.pack_into(b, 82, *f.quaternion)
    _U32.pack_into(b, 102, f.local_time_ms)
    _U16.pack_into(b, 116, int(round(f.voltage_v * 1000.0)))
    b[118] = len(f.nodes)
    for k, nd in enumerate(f.nodes):
        o = NODE_FRAME2_FIXED + NODE_FRAME2_NODE * k
        b[o], b[o + 1] = nd.role, nd.id
        b[o + 2:o + 5] = _p24(nd.dis_m, 1000.0)
        b[o + 5] = int(round(-2.0 * nd.fp_rssi_dbm)) & 0xFF
        b[o + 6] = int(round(-2.0 * nd.rx_rssi_dbm)) & 0xFF
        _U32.pack_into(b, o + 7, nd.system_time_ms)
    b[-1] = checksum(b[:-1])
    return bytes(b)
