"""companion/drivers/can_bus.py: specs, and frames shared out to every driver on the bus."""

import select
import time
import types

import can
import pytest

from companion.drivers.can_bus import CanPort, open_can, parse_spec


def test_specs():
    assert parse_spec("slcan:/dev/ttyACM0") == ("slcan", {"channel": "/dev/ttyACM0", "bitrate": 1_000_000, "timeout": 0.0})
    assert parse_spec("slcan:/dev/ttyACM0@500000") == ("slcan", {"channel": "/dev/ttyACM0", "bitrate": 500_000, "timeout": 0.0})
    assert parse_spec("socketcan:can0") == ("socketcan", {"channel": "can0"})
    for bad in ("can0", "slcan:", "slcan:/dev/x@123", "pcan:1"):
        with pytest.raises(ValueError):
            parse_spec(bad)


def test_missing_adapter_is_oserror(tmp_path):
    with pytest.raises(OSError):
        open_can(f"slcan:{tmp_path}/no-such-tty")


def test_python_cans_config_environment_does_not_reach_the_robots_bus(monkeypatch):
    """The spec is the whole configuration: python-can's CAN_CONFIG (and its config files),
    which can.Bus merges in, would make a bus hand the drivers their own frames back."""
    monkeypatch.setenv("CAN_CONFIG", '{"receive_own_messages": true}')
    port = open_can("virtual:test_can_bus_env")
    try:
        inbox = port.subscribe(lambda m: True)
        port.send(can.Message(arbitration_id=0x12, data=b"\x01", is_extended_id=False))
        time.sleep(0.01)
        assert port.pump() == 0 and not inbox
    finally:
        port.close()


def test_pump_shares_frames_by_predicate():
    t = [5.0]
    port = open_can("virtual:test_can_bus_share", clock=lambda: t[0])
    peer = can.Bus(interface="virtual", channel="test_can_bus_share")
    try:
        odrive = port.subscribe(lambda m: (m.arbitration_id >> 5) in (1, 2))
        fan = port.subscribe(lambda m: m.is_extended_id)
        for aid, ext in ((0x29, False), (0x909, True), (0x49, False), (0x7FF, False)):
            peer.send(can.Message(arbitration_id=aid, is_extended_id=ext, data=b"\x01"))
        assert port.pump() == 4
        assert [m.arbitration_id for m in odrive] == [0x29, 0x49]
        assert [m.arbitration_id for m in fan] == [0x909]
        assert port.stats.frames == 4 and port.stats.unclaimed == 1
        assert all(m.timestamp == 5.0 for m in odrive)
        assert port.pump() == 0  # nothing left: never blocks
    finally:
        peer.shutdown()
        port.close()


def test_wraps_an_open_bus():
    bus = can.Bus(interface="virtual", channel="test_can_bus_wrap")
    port = CanPort(bus)
    port.send(can.Message(arbitration_id=1, data=b""))
    port.close()


def test_garbage_on_an_slcan_line_is_an_oserror_and_the_next_frame_gets_through():
    """python-can's slcan parser on a pty: a malformed line raises a bare ValueError from it; a
    non-UTF-8 byte a CanOperationError (its UnicodeDecodeError wrapped); python-can's own reader
    left that line in its buffer, in front of every later frame (open_can's BulkSlcanBus takes
    a line out before decoding it). Lawicel SLCAN: tiiildd..\\r is a standard frame,
    id iii hex, l data bytes (CAN232/CANUSB ASCII command set)."""
    from sitl.devices.pty_port import PtyPort
    pty = PtyPort()
    port = open_can(f"slcan:{pty.path}@1000000")
    try:
        assert select.select([pty.master], [], [], 1.0)[0]
        pty.read()  # the adapter's set-up commands (S8, O)
        pty.write(b"t1Z38\r" + b"\xffgarbage\r" + b"t12328899\r")
        assert select.select([port.fileno()], [], [], 1.0)[0]
        for why in ("ValueError", "CanOperationError"):
            with pytest.raises(OSError, match=why):
                port.pump()
        inbox = port.subscribe(lambda m: True)
        assert port.pump() == 1 and port.stats.errors == 2
        assert (inbox[0].arbitration_id, bytes(inbox[0].data)) == (0x123, b"\x88\x99")
    finally:
        port.close()
        pty.close()


def test_bulk_slcan_reads_every_line_behind_an_ack_in_one_pump_and_joins_split_lines():
    """open_can's SLCAN bus reads what the port holds in one call (BulkSlcanBus): an adapter's
    ack ('\\r', which python-can's recv returns as no frame), an error bell ('\\a') and the
    frames behind them, read ahead into its buffer, all reach the subscribers in the same pump;
    a frame split across two writes is joined; nothing is left pending after the pump."""
    from companion.drivers.can_bus import BulkSlcanBus
    from sitl.devices.pty_port import PtyPort
    pty = PtyPort()
    bus = BulkSlcanBus(channel=pty.path, bitrate=1_000_000, sleep_after_open=0, timeout=0.0)
    port = CanPort(bus)
    try:
        assert select.select([pty.master], [], [], 1.0)[0]
        pty.read()  # S8, O
        inbox = port.subscribe(lambda m: True)
        pty.write(b"\r\at12328899\r\rt4561AB\rt78")
        assert select.select([port.fileno()], [], [], 1.0)[0]
        time.sleep(0.05)  # all of it on the port
        assert port.pump() == 2 and bus.pending() is False
        pty.write(b"0111\r")
        assert select.select([port.fileno()], [], [], 1.0)[0]
        assert port.pump() == 1
        got = [(m.arbitration_id, bytes(m.data)) for m in inbox]
        assert got == [(0x123, b"\x88\x99"), (0x456, b"\xab"), (0x780, b"\x11")]
        assert port.stats.errors == 0 and bus._buffer == bytearray()
    finally:
        port.close()
        pty.close()


def test_frames_read_ahead_past_a_pumps_cap_are_buffered_and_the_odrive_driver_does_not_wait_on_them(monkeypatch):
    """BulkSlcanBus reads what the port holds in one call; a pump stops at
    MAX_FRAMES_PER_PUMP, so lines can be left in the bus's buffer with nothing on the
    descriptor: select() would not wake for them. CanPort.buffered() says so, the next pump
    hands them out, and ODriveTracks' wait for frames returns at once instead of selecting."""
    from companion.drivers.can_bus import MAX_FRAMES_PER_PUMP, BulkSlcanBus
    from companion.drivers.odrive_can import ODriveTracks
    from companion.drivers import odrive_can
    from sitl.devices.pty_port import PtyPort
    pty = PtyPort()
    bus = BulkSlcanBus(channel=pty.path, bitrate=1_000_000, sleep_after_open=0, timeout=0.0)
    port = CanPort(bus)
    n = MAX_FRAMES_PER_PUMP + 44
    try:
        assert select.select([pty.master], [], [], 1.0)[0]
        pty.read()  # S8, O
        inbox = port.subscribe(lambda m: True, maxlen=2 * n)
        assert not port.buffered()
        lines = b"".join(b"t%03X1%02X\r" % (0x100 + i, i % 256) for i in range(n))
        pty.write(lines)
        deadline = time.monotonic() + 2.0
        while bus.serialPortOrig.in_waiting < len(lines) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert port.pump() == MAX_FRAMES_PER_PUMP
        assert port.buffered() and bus.serialPortOrig.in_waiting == 0
        assert select.select([port.fileno()], [], [], 0.05)[0] == []  # the descriptor shows nothing

        def no_select(*a):
            raise AssertionError("waited on the descriptor with frames buffered")
        drv = ODriveTracks(port, 0, 1)
        with monkeypatch.context() as mp:  # the driver's own select only (pyserial writes use it too)
            mp.setattr(odrive_can, "select", types.SimpleNamespace(select=no_select))
            drv._wait(0.005)
        assert port.pump() == n - MAX_FRAMES_PER_PUMP and not port.buffered()
        assert [m.arbitration_id for m in inbox] == [0x100 + i for i in range(n)]
    finally:
        port.close()
        pty.close()
