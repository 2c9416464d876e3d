"""Benchmark: what the track ODrives cost the companion per control tick over CAN.

    .venv/bin/python bench/bench_drivers_can.py [--ticks N] [--rate HZ]

One tick is ODriveTracks.measurements(0.0) then set_speeds(...), RobotHardware's order: every
frame waiting read and decoded (encoder estimates of both axes every 10 ms,
heartbeats every 100 ms), two Set_Input_Vel frames out. Two buses:
  virtual    python-can's in-process bus, the emulated axes behind a BusBridge;
  slcan      an SLCAN bus on a pseudo-terminal, SlcanAdapter and the emulated axes on the
             master side: python-can's own slcan interface with its default pyserial read
             timeout (1 ms) and with timeout=0 (non-blocking reads), then BulkSlcanBus with
             timeout=0, as open_can opens it (companion/drivers/can_bus.py: bulk reads).
The emulator is serviced between ticks, outside the timed region (it is the world, not the
companion); the loop sleeps to the tick period (--rate, default the companion's 100 Hz).
Prints p50, p99 and max per tick and the records per tick. Not a test: figures depend on
the machine.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import can

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.drivers.can_bus import BulkSlcanBus, CanPort  # noqa: E402
from companion.drivers.odrive_can import ODriveTracks  # noqa: E402
from sitl.devices.can_emu import BusBridge, SlcanAdapter  # noqa: E402
from sitl.devices.odrive_emu import track_axes  # noqa: E402
from sitl.devices.pty_port import PtyPort  # noqa: E402


def run(port: CanPort, service, axes, ticks: int, period_s: float) -> tuple[list[float], int]:
    drv = ODriveTracks(port, 0, 1)
    t0 = time.monotonic()
    service(0.0)
    drv.start()
    cost, recs = [], 0
    next_t = time.monotonic()
    for k in range(ticks):
        service(time.monotonic() - t0)
        for a in axes:  # the axes report what they were told (the plant's part, untimed)
            a.measure(a.omega_cmd_rps or 0.0)
        s = time.perf_counter()
        got = drv.measurements(0.0)  # RobotHardware's order: read, then write
        drv.set_speeds(1.0 + 0.001 * k, -1.0)
        cost.append(time.perf_counter() - s)
        if k >= ticks // 10:  # after the start-up
            recs += len(got)
        next_t += period_s
        time.sleep(max(0.0, next_t - time.monotonic()))
    if drv.fault:
        print("  fault:", drv.fault)
    return cost[ticks // 10:], recs


def report(name: str, cost: list[float], recs: int) -> None:
    ms = sorted(c * 1e3 for c in cost)
    p99 = ms[min(len(ms) - 1, int(0.99 * len(ms)))]
    print(f"{name:31s} p50 {statistics.median(ms):6.3f} ms  p99 {p99:6.3f} ms  max {ms[-1]:6.3f} ms  "
          f"records/tick {recs / len(ms):.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ticks", type=int, default=500)
    ap.add_argument("--rate", type=float, default=100.0, help="control ticks per second")
    a = ap.parse_args()
    period = 1.0 / a.rate
    axes = track_axes(0, 1)
    port = CanPort(can.Bus(interface="virtual", channel="bench_can"))
    bridge = BusBridge(can.Bus(interface="virtual", channel="bench_can"), list(axes))
    report("virtual", *run(port, bridge.service, axes, a.ticks, period))
    port.close()
    bridge.bus.shutdown()
    for label, kw in (("python-can slcan, timeout 1 ms", {}), ("python-can slcan, timeout 0", {"timeout": 0.0}),
                      ("BulkSlcanBus, timeout 0", {"timeout": 0.0, "bulk": True})):
        axes = track_axes(0, 1)
        with PtyPort() as pty:
            adapter = SlcanAdapter(pty, list(axes))
            make = BulkSlcanBus if kw.pop("bulk", False) else lambda **k: can.Bus(interface="slcan", **k)
            bus = make(channel=pty.path, bitrate=1_000_000, sleep_after_open=0, **kw)
            port = CanPort(bus)
            report(label, *run(port, adapter.service, axes, a.ticks, period))
            port.close()


if __name__ == "__main__":
    main()
