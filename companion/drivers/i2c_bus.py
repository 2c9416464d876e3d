"""An I2C bus for the drivers: a real adapter through smbus2 (Linux i2c-dev), or an emulator's
bus over a Unix datagram socket (sitl/devices/baro_emu.py serves one).

    open_i2c("/dev/i2c-1") or open_i2c("1")   -> smbus2.SMBus
    open_i2c("unix:/tmp/wallclimb-emu/i2c")   -> UnixI2cClient
    parse_spec(spec)                          -> ("i2c-dev" | "unix", path), ValueError if neither

Both offer what the drivers use: read_byte_data, write_byte_data, read_i2c_block_data,
write_i2c_block_data (SMBus block transfers: at most 32 bytes), close. Every failure is an
OSError, as smbus2 raises it from the i2c-dev ioctl: an address that does not acknowledge is
EREMOTEIO on most Linux adapters (ENXIO on some), a hung transfer ETIMEDOUT.

Socket protocol (one datagram each way per transfer; big-endian):
  request  seq u16, op u8 ('R' read / 'W' write), addr u8 (7-bit), reg u8, n u8, data[n if 'W']
  reply    seq u16, status u8 (0 = ACK, else the errno the bus gives), data[n if 'R' and status 0]
``seq`` pairs a reply with its request: a reply arriving after its request timed out is
dropped, not taken for the next one's. The client binds an abstract autobound address (Linux),
so the server can answer it without a file of its own.
"""

from __future__ import annotations

import errno
import os
import socket
import struct

REQ = struct.Struct(">HBBBB")
REP = struct.Struct(">HB")
OP_READ, OP_WRITE = ord("R"), ord("W")
MAX_BLOCK = 32  # SMBus block limit (I2C_SMBUS_BLOCK_MAX), which smbus2 enforces too
UNIX_PREFIX = "unix:"


def encode_request(seq: int, op: int, addr: int, reg: int, n: int, data: bytes = b"") -> bytes:
    return REQ.pack(seq & 0xFFFF, op, addr, reg, n) + bytes(data)


def decode_request(dgram: bytes) -> tuple[int, int, int, int, int, bytes]:
    """(seq, op, addr, reg, n, data); ValueError for a malformed request."""
    if len(dgram) < REQ.size:
        raise ValueError(f"I2C request of {len(dgram)} bytes, shorter than its {REQ.size}-byte header")
    seq, op, addr, reg, n = REQ.unpack_from(dgram)
    data = dgram[REQ.size:]
    if op not in (OP_READ, OP_WRITE) or addr > 0x7F or not 1 <= n <= MAX_BLOCK or \
            len(data) != (n if op == OP_WRITE else 0):
        raise ValueError(f"malformed I2C request op={op:#x} addr={addr:#x} n={n} data={len(data)} B")
    return seq, op, addr, reg, n, data


def encode_reply(seq: int, status: int, data: bytes = b"") -> bytes:
    return REP.pack(seq & 0xFFFF, status) + bytes(data)


def _check_block(addr: int, reg: int, n: int) -> None:
    if not 0 <= addr <= 0x7F or not 0 <= reg <= 0xFF:
        raise ValueError(f"I2C address {addr:#x} / register {reg:#x} out of range (7-bit, 8-bit)")
    if not 1 <= n <= MAX_BLOCK:
        raise ValueError(f"I2C block of {n} bytes: 1..{MAX_BLOCK} (SMBus block limit)")


class UnixI2cClient:
    """An smbus2.SMBus look-alike whose bus is an emulator at a Unix datagram socket.

    ``timeout_s`` bounds each transfer (a real transfer takes well under 1 ms at 400 kHz; the
    emulator is another process on a busy machine): past it, OSError(ETIMEDOUT).
    """

    def __init__(self, path: str, *, timeout_s: float = 0.1) -> None:
        self.path = path
        self.timeout_s = timeout_s
        self._seq = 0
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        try:
            self.sock.bind("")  # Linux autobind: an abstract address the server can reply to
            self.sock.connect(path)  # ENOENT / ECONNREFUSED (OSError) when no emulator is there
        except OSError:
            self.sock.close()
            raise

    def _transfer(self, op: int, addr: int, reg: int, n: int, data: bytes = b"") -> bytes:
        if self.sock.fileno() < 0:
            raise OSError(errno.EBADF, f"{self.path}: bus closed")
        self._seq = (self._seq + 1) & 0xFFFF
        seq = self._seq
        self.sock.settimeout(self.timeout_s)
        try:
            self.sock.send(encode_request(seq, op, addr, reg, n, data))
            while True:  # bounded by the timeout: stale replies are read and dropped
                rep = self.sock.recv(REP.size + MAX_BLOCK + 16)
                if len(rep) >= REP.size and REP.unpack_from(rep)[0] == seq:
                    break
        except socket.timeout:
            raise OSError(errno.ETIMEDOUT, f"{self.path}: no answer from {addr:#04x} within "
                                           f"{self.timeout_s * 1e3:.0f} ms") from None
        _, status = REP.unpack_from(rep)
        if status:
            raise OSError(status, f"{self.path}: {addr:#04x} reg {reg:#04x}: {os.strerror(status)}")
        body = rep[REP.size:]
        if op == OP_READ and len(body) != n:
            raise OSError(errno.EPROTO, f"{self.path}: {len(body)} bytes back for a {n}-byte read")
        return body

    # --- the smbus2 subset the drivers use (``force`` accepted and ignored, as a 7-bit bus has no use for it here)
    def read_byte_data(self, i2c_addr: int, register: int, force=None) -> int:
        _check_block(i2c_addr, register, 1)
        return self._transfer(OP_READ, i2c_addr, register, 1)[0]

    def write_byte_data(self, i2c_addr: int, register: int, value: int, force=None) -> None:
        _check_block(i2c_addr, register, 1)
        self._transfer(OP_WRITE, i2c_addr, register, 1, bytes([value & 0xFF]))

    def read_i2c_block_data(self, i2c_addr: int, register: int, length: int, force=None) -> list[int]:
        _check_block(i2c_addr, register, length)
        return list(self._transfer(OP_READ, i2c_addr, register, length))

    def write_i2c_block_data(self, i2c_addr: int, register: int, data, force=None) -> None:
        data = bytes(data)
        _check_block(i2c_addr, register, len(data))
        self._transfer(OP_WRITE, i2c_addr, register, len(data), data)

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> "UnixI2cClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def parse_spec(spec: str) -> tuple[str, str]:
    """"/dev/i2c-1" or "1" -> ("i2c-dev", "/dev/i2c-1"); "unix:/path" -> ("unix", "/path").
    ValueError for a spec of neither form (the robot file checks it as it loads)."""
    spec = str(spec).strip()
    if spec.startswith(UNIX_PREFIX):
        path = spec[len(UNIX_PREFIX):]
        if not path:
            raise ValueError("I2C spec 'unix:' needs a socket path: unix:/path/to.sock")
        return "unix", path
    if spec.isdigit():
        return "i2c-dev", f"/dev/i2c-{int(spec)}"
    if spec.startswith("/dev/"):
        return "i2c-dev", spec
    raise ValueError(f"I2C spec {spec!r}: expected '/dev/i2c-N', 'N' or 'unix:/path/to.sock'")


def open_i2c(spec: str, *, timeout_s: float = 0.1):
    """"/dev/i2c-1" or "1" -> smbus2.SMBus (i2c-dev); "unix:/path" -> UnixI2cClient.
    ValueError for a spec of neither form (parse_spec); OSError when the bus cannot be opened."""
    kind, path = parse_spec(spec)
    if kind == "unix":
        return UnixI2cClient(path, timeout_s=timeout_s)
    import smbus2  # aboard only: the socket bus needs nothing beyond the standard library
    return smbus2.SMBus(path)
