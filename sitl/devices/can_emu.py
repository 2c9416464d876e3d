"""The emulated CAN bus: nodes (emulated devices on the bus) and the adapters that connect the
companion's python-can to them.

A node is any object with
    on_frame(msg: can.Message, t_s: float) -> None    a frame the companion sent on the bus
    poll(t_s: float) -> list[can.Message]             the frames the node transmits now
(sitl/devices/odrive_emu.py, sitl/devices/vesc_emu.py). ``t_s`` is the emulator's clock, the
simulator's time. Nodes do not hear each other: neither the ODrive nor the VESC listens to
the other's frames.

:class:`SlcanAdapter` is a USB SLCAN adapter (a CANable and the like) on a pseudo-terminal:
the companion opens ``can.Bus(interface="slcan", channel=port.path, bitrate=...)`` on the
slave side. The Lawicel ASCII protocol as python-can's slcan interface speaks it
(can/interfaces/slcan.py) and as the CANable firmware answers it (normaldotcom/canable-fw,
src/slcan.c and src/usbd_cdc_if.c: every command line ends in '\\r' and is answered '\\r' when
done, BELL '\\a' when refused):
    Sn        bit rate, n = 0..8 (10k, 20k, 50k, 100k, 125k, 250k, 500k, 750k, 1M); sxxyy BTR
    O / L / C open (listen-only) / close the channel; frames pass only while open
    V / v     version 'V1013\\r' (python-can's get_version reads hw 10, sw 13); N serial 'NA123\\r'
    F         status flags 'F00\\r'; Z, M/m, A: accepted ('\\r')
    tiiiL dd.. / TiiiiiiiiL dd.. / riiiL / RiiiiiiiiL   standard / extended data / remote frames,
              both directions (the adapter writes received frames in the same form, no ack)
    an empty line (python-can writes one after S when no data bit rate is set): '\\r'
python-can does not wait for the answers at open; it reads each '\\r' later as "no frame".
:class:`BusBridge` is the same service over an open python-can bus (tests: ``virtual``).
"""

from __future__ import annotations

import string
from dataclasses import dataclass
from typing import Protocol

import can

from sitl.devices.pty_port import PtyPort

OK, ERROR = b"\r", b"\a"
BITRATES = (10_000, 20_000, 50_000, 100_000, 125_000, 250_000, 500_000, 750_000, 1_000_000)
MAX_LINE = 64  # longer than any Lawicel command: garbage
_HEX = frozenset(string.hexdigits)


class CanNode(Protocol):
    def on_frame(self, msg: can.Message, t_s: float) -> None: ...
    def poll(self, t_s: float) -> list[can.Message]: ...


def next_due(due_s: float, period_s: float, t_s: float, eps_s: float = 0.0) -> float:
    """A node's next cyclic transmission: one period on from the last due time (no drift), or
    one period from now when the polls fell behind (the missed slots skipped, no burst of
    catch-up frames). ``eps_s``: a due time that close past ``t_s`` counts as passed too."""
    nxt = due_s + period_s
    return nxt if nxt > t_s + eps_s else t_s + period_s


@dataclass
class AdapterStats:
    commands: int = 0  # command lines handled
    refused: int = 0  # answered BELL (unknown, malformed, a frame while closed)
    to_nodes: int = 0  # frames from the companion delivered to the nodes
    from_nodes: int = 0  # frames written to the companion
    dropped: int = 0  # node frames not written: channel closed


def encode_frame(msg: can.Message) -> bytes:
    """can.Message -> Lawicel line ('t0298' + data hex + '\\r')."""
    kind = "r" if msg.is_remote_frame else "t"
    if msg.is_extended_id:
        head = f"{kind.upper()}{msg.arbitration_id:08X}"
    else:
        head = f"{kind}{msg.arbitration_id:03X}"
    body = "" if msg.is_remote_frame else bytes(msg.data).hex().upper()
    return f"{head}{msg.dlc:d}{body}\r".encode("ascii")


def decode_frame(line: str) -> can.Message:
    """A 't'/'T'/'r'/'R' Lawicel line (without '\\r') -> can.Message; ValueError if malformed."""
    kind = line[:1]
    if kind not in ("t", "T", "r", "R"):
        raise ValueError(f"{line!r}: not a frame")
    n_id = 3 if kind in "tr" else 8
    ident, dlc_s = line[1:1 + n_id], line[1 + n_id:2 + n_id]
    if len(ident) != n_id or not set(ident) <= _HEX or not dlc_s.isdigit():
        raise ValueError(f"{line!r}: bad identifier or length")
    aid, dlc = int(ident, 16), int(dlc_s)
    if dlc > 8 or aid > (0x7FF if n_id == 3 else 0x1FFFFFFF):
        raise ValueError(f"{line!r}: length {dlc} or identifier {aid:#x} out of range")
    data = line[2 + n_id:]
    remote = kind in "rR"
    if len(data) != (0 if remote else 2 * dlc) or not set(data) <= _HEX:
        raise ValueError(f"{line!r}: {len(data)} data characters for length {dlc}")
    return can.Message(arbitration_id=aid, is_extended_id=n_id == 8, is_remote_frame=remote, dlc=dlc,
                       data=b"" if remote else bytes.fromhex(data))


class SlcanAdapter:
    """SlcanAdapter(port, nodes): call ``service(t_s)`` every emulator step."""

    def __init__(self, port: PtyPort, nodes: list, *, version: str = "V1013", serial: str = "NA123") -> None:
        self.port = port
        self.nodes = list(nodes)
        self.version, self.serial = version, serial
        self.bitrate: int | None = None
        self.open = False
        self.listen_only = False
        self.stats = AdapterStats()
        self._buf = bytearray()

    def service(self, t_s: float) -> None:
        """Parse what the companion wrote, deliver its frames, write what the nodes transmit."""
        out = bytearray()
        while chunk := self.port.read(4096):
            self._buf += chunk
        while (i := self._buf.find(b"\r")) >= 0:
            line, self._buf = bytes(self._buf[:i]), self._buf[i + 1:]
            out += self._command(line, t_s)
        if len(self._buf) > MAX_LINE:  # no '\r' in sight: garbage, keep the tail only
            self._buf = self._buf[-MAX_LINE:]
            self.stats.refused += 1
            out += ERROR
        for node in self.nodes:
            for msg in node.poll(t_s):
                if self.open:
                    out += encode_frame(msg)
                    self.stats.from_nodes += 1
                else:
                    self.stats.dropped += 1
        if out:
            self.port.write(bytes(out))

    def _command(self, raw: bytes, t_s: float) -> bytes:
        self.stats.commands += 1
        try:
            line = raw.decode("ascii")
        except UnicodeDecodeError:
            line = "?"
        c = line[:1]
        answer = None
        if c == "":
            answer = OK
        elif c == "S" and len(line) == 2 and line[1].isdigit() and int(line[1]) < len(BITRATES):
            answer, self.bitrate = (OK, BITRATES[int(line[1])]) if not self.open else (ERROR, self.bitrate)
        elif c == "s" and len(line) == 5 and set(line[1:]) <= _HEX:
            answer = OK
        elif c in ("O", "L") and len(line) == 1:
            self.open, self.listen_only = True, c == "L"
            answer = OK
        elif c == "C" and len(line) == 1:
            self.open = False
            answer = OK
        elif c in ("V", "v"):
            answer = (self.version + "\r").encode()
        elif c == "N":
            answer = (self.serial + "\r").encode()
        elif c == "F":
            answer = b"F00\r"
        elif c in ("Z", "M", "m", "A", "a"):
            answer = OK
        elif c in ("t", "T", "r", "R"):
            answer = self._transmit(line, t_s)
        if answer is None or answer == ERROR:
            self.stats.refused += 1
            return ERROR
        return answer

    def _transmit(self, line: str, t_s: float) -> bytes:
        if not self.open or self.listen_only:
            return ERROR
        try:
            msg = decode_frame(line)
        except ValueError:
            return ERROR
        msg.timestamp = t_s
        for node in self.nodes:
            node.on_frame(msg, t_s)
        self.stats.to_nodes += 1
        return OK


class BusBridge:
    """The nodes on an open python-can bus (``virtual`` in tests): ``service(t_s)`` delivers
    every frame waiting on ``bus`` and sends what the nodes transmit."""

    def __init__(self, bus: can.BusABC, nodes: list) -> None:
        self.bus = bus
        self.nodes = list(nodes)
        self.stats = AdapterStats()

    def service(self, t_s: float) -> None:
        while (msg := self.bus.recv(timeout=0.0)) is not None:
            for node in self.nodes:
                node.on_frame(msg, t_s)
            self.stats.to_nodes += 1
        for node in self.nodes:
            for msg in node.poll(t_s):
                self.bus.send(msg)
                self.stats.from_nodes += 1
