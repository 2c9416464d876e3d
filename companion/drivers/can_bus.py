"""One CAN bus shared by several drivers (the track motor controllers and the fan's ESC).

``open_can(spec)`` opens it with python-can:
    slcan:/dev/ttyACM0[@1000000]   a USB-serial SLCAN (Lawicel) adapter, e.g. a CANable; bitrate in bit/s
    socketcan:can0                 a Linux SocketCAN interface (ip link set can0 up type can bitrate 1000000)
    virtual:NAME                   python-can's in-process bus (tests)
The spec is the bus's whole configuration: the interface classes are built directly, not
through can.Bus, which would merge python-can's config files (~/.canrc, ~/can.conf) and
environment (CAN_INTERFACE, CAN_BITRATE, CAN_CONFIG) into the robot's bus: CAN_CONFIG
'{"receive_own_messages": true}' alone would hand the drivers their own set-points back.

Why a wrapper: every driver on the bus needs its own frames, and can.BusABC.recv() hands each
frame to one caller only, so two drivers each calling recv() would steal each other's frames.
:class:`CanPort` reads every pending frame (``pump``) and appends it to each subscriber's inbox
whose predicate matches; a driver pumps and then empties its own inbox. Nothing blocks:
recv(timeout=0) at most ``MAX_FRAMES_PER_PUMP`` times per call, so a flooded bus cannot stall
the control loop. Bus errors are counted; the bus gone, or a line it cannot parse (garbage
on an SLCAN adapter's serial line, dropped so that the next frames get through), is raised
as OSError (RobotHardware counts those).
"""

from __future__ import annotations

import collections
import time
from dataclasses import dataclass
from typing import Callable

import can
import serial
from can.exceptions import error_check
from can.interfaces.slcan import slcanBus

MAX_FRAMES_PER_PUMP = 256  # 1 Mbit/s carries ~8,000 frames/s: 80 per 10 ms tick, with margin
DEFAULT_BITRATE = 1_000_000


@dataclass
class CanStats:
    frames: int = 0  # frames read off the bus
    unclaimed: int = 0  # read but matched by no subscriber
    errors: int = 0  # error frames and failed sends
    last_rx_s: float = float("nan")  # host time of the last frame read


def parse_spec(spec: str) -> tuple[str, dict]:
    """'slcan:/dev/ttyACM0@500000' -> ('slcan', {'channel': '/dev/ttyACM0', 'bitrate': 500000})."""
    kind, sep, rest = spec.partition(":")
    if not sep or not rest:
        raise ValueError(f"CAN bus {spec!r}: expected slcan:/dev/ttyX[@bitrate], socketcan:IFACE or virtual:NAME")
    if kind == "slcan":
        path, at, rate = rest.rpartition("@")
        if not at:
            path, rate = rest, str(DEFAULT_BITRATE)
        if not rate.isdigit() or int(rate) not in (10_000, 20_000, 50_000, 100_000, 125_000, 250_000,
                                                   500_000, 750_000, 800_000, 1_000_000):
            raise ValueError(f"CAN bus {spec!r}: bitrate {rate!r} is not one an SLCAN adapter sets (S0-S8)")
        # timeout 0: python-can's slcan otherwise waits out its 1 ms default at the end of every
        # read (measured: 1.8 ms against 0.6 ms p50 per tick, bench/bench_drivers_can.py); the
        # byte-by-byte reads are BulkSlcanBus's to avoid
        return "slcan", {"channel": path, "bitrate": int(rate), "timeout": 0.0}
    if kind in ("socketcan", "virtual"):
        return kind, {"channel": rest}
    raise ValueError(f"CAN bus {spec!r}: unknown kind {kind!r} (slcan, socketcan or virtual)")


def open_can(spec: str, *, clock: Callable[[], float] = time.monotonic) -> "CanPort":
    kind, kw = parse_spec(spec)
    try:
        bus = _bus_class(kind)(**kw)
    except (can.CanError, ValueError, OSError) as e:  # a missing tty or interface, no AF_CAN
        raise OSError(f"CAN bus {spec!r}: {e}") from e
    return CanPort(bus, clock=clock)


def _bus_class(kind: str) -> type[can.BusABC]:
    """The python-can class of a parsed spec's kind (imported here: SocketCAN is Linux's)."""
    if kind == "slcan":
        return BulkSlcanBus
    if kind == "socketcan":
        from can.interfaces.socketcan import SocketcanBus
        return SocketcanBus
    from can.interfaces.virtual import VirtualBus
    return VirtualBus


class BulkSlcanBus(slcanBus):
    """python-can's SLCAN bus, reading the serial port in bulk. Its own ``_read`` takes one
    byte per pyserial read(1), a system call each: 57 a tick for the two ODrives' encoder
    frames and the adapter's acks, 0.6 ms of the 1.0 ms the tracks cost a 10 ms tick on a
    pseudo-terminal (measured on this 2-core machine, bench/bench_drivers_can.py). This one
    reads what is waiting in one call and hands the lines (ended by '\\r', or '\\a' for an
    error) out one at a time, the same strings as python-can's. A line is taken out of the
    buffer before it is decoded, so a line that fails to decode is gone and the frames behind
    it stay (``drops_bad_lines``). Relies on slcanBus's ``_read`` contract (python-can 4.x,
    pinned in pyproject.toml): the next line, or None when none is complete by the timeout."""

    drops_bad_lines = True

    def _line_end(self) -> int:
        """Index of the first line's terminator in the buffer, or -1."""
        ends = [i for i in (self._buffer.find(self._OK), self._buffer.find(self._ERROR)) if i >= 0]
        return min(ends) if ends else -1

    def _take_line(self) -> str | None:
        end = self._line_end() + 1
        if end == 0:
            return None
        line = bytes(self._buffer[:end])
        del self._buffer[:end]
        return line.decode()

    def _read(self, timeout: float | None) -> str | None:
        deadline = serial.Timeout(timeout)
        with error_check("Could not read from serial device"):
            while True:
                line = self._take_line()
                if line is not None:
                    return line
                port = self.serialPortOrig
                n = port.in_waiting
                if n == 0 and deadline.expired():  # nothing there and no time to wait: no read call
                    return None
                chunk = port.read(max(1, n))  # what is there, or wait up to the timeout for a byte
                if chunk:
                    self._buffer.extend(chunk)
                elif deadline.expired():
                    return None

    def buffered(self) -> bool:
        """A complete line already read off the port (a select() on the port does not see it:
        a pump that stopped at its cap leaves lines here)."""
        return self._line_end() >= 0

    def pending(self) -> bool:
        """A complete line in the buffer, or bytes waiting on the port."""
        return self.buffered() or self.serialPortOrig.in_waiting > 0


class CanPort:
    def __init__(self, bus: can.BusABC, *, clock: Callable[[], float] = time.monotonic) -> None:
        self.bus = bus
        self.clock = clock
        self.stats = CanStats()
        self._subs: list[tuple[Callable[[can.Message], bool], collections.deque]] = []

    def subscribe(self, predicate: Callable[[can.Message], bool], maxlen: int = 1024) -> collections.deque:
        """An inbox of the frames ``predicate`` accepts (oldest dropped beyond ``maxlen``)."""
        inbox: collections.deque = collections.deque(maxlen=maxlen)
        self._subs.append((predicate, inbox))
        return inbox

    def send(self, msg: can.Message) -> None:
        try:
            self.bus.send(msg, timeout=0.0)
        except can.CanOperationError as e:  # TX buffer full, adapter gone
            self.stats.errors += 1
            raise OSError(f"CAN send 0x{msg.arbitration_id:X}: {e}") from e

    def pump(self) -> int:
        """Every frame waiting (at most MAX_FRAMES_PER_PUMP) to its subscribers; returns the count."""
        n = reads = 0
        while n < MAX_FRAMES_PER_PUMP and reads < 2 * MAX_FRAMES_PER_PUMP:
            reads += 1
            try:
                msg = self.bus.recv(timeout=0.0)
            except Exception as e:  # the adapter gone (CanOperationError), or garbage on the line:
                # python-can's slcan parser raises a bare ValueError for a malformed line (b"t1Z38\r")
                # and UnicodeDecodeError for a non-UTF-8 byte, which it then leaves in its buffer
                self.stats.errors += 1
                self._drop_partial_line()
                raise OSError(f"CAN receive: {type(e).__name__}: {e}") from e
            if msg is None:
                if self._serial_waiting():
                    continue  # an SLCAN ack, with frames behind it
                break
            n += 1
            if msg.is_error_frame:
                self.stats.errors += 1
                continue
            self.stats.frames += 1
            self.stats.last_rx_s = self.clock()
            # stamp on our clock: the drivers' records use the host's monotonic time
            msg.timestamp = self.stats.last_rx_s
            claimed = False
            for pred, inbox in self._subs:
                if pred(msg):
                    inbox.append(msg)
                    claimed = True
            self.stats.unclaimed += not claimed
        return n

    def _drop_partial_line(self) -> None:
        """python-can's slcan bus keeps the line it is reading in ``_buffer`` (a bytearray,
        can/interfaces/slcan.py _read) and clears it only after decoding it: a line that failed
        to decode would stay in front of every later frame."""
        buf = getattr(self.bus, "_buffer", None)
        if isinstance(buf, bytearray) and not getattr(self.bus, "drops_bad_lines", False):
            buf.clear()

    def _serial_waiting(self) -> bool:
        """SLCAN: the adapter answers every frame we send with '\\r', which python-can's recv
        returns as None ("no frame") although frames may be queued behind it; stopping there
        would leave one tick's frames behind per ack. Bytes still waiting on the serial port
        mean: read on."""
        ser = getattr(self.bus, "serialPortOrig", None)
        try:
            pending = getattr(self.bus, "pending", None)  # BulkSlcanBus: lines may wait in its buffer too
            if pending is not None:
                return pending()
            return ser is not None and ser.in_waiting > 0
        except (OSError, ValueError):  # the port is gone: the next recv raises
            return False

    def buffered(self) -> bool:
        """Frames read off the device into the bus's own buffer, not yet pumped (BulkSlcanBus):
        readable now although a select() on ``fileno()`` does not say so."""
        buffered = getattr(self.bus, "buffered", None)
        return bool(buffered is not None and buffered())

    def fileno(self) -> int:
        """The device's descriptor for select(); see ``buffered`` for what it cannot show."""
        try:
            return self.bus.fileno()
        except NotImplementedError:
            return -1

    def close(self) -> None:
        try:
            self.bus.shutdown()
        except can.CanError as e:  # an unplugged SLCAN adapter: the port is gone either way
            raise OSError(f"CAN close: {e}") from e
