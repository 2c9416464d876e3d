"""The companion's fixed-rate loop: control periods on hardware time, the link answered
between them, and the safe state on the way out.

Time: the control loop runs on hardware time (``Hardware.now``); the link (heartbeat,
telemetry rates, protocol timeouts, the ground-station failsafe) on the monotonic wall
clock. With a lockstep (simulated) hardware, ``--speedup N`` runs N control ticks per wall
period, and with N > 1 simulated time stands still while the vehicle is idle (not driving a
plan, no failsafe on the simulated state persisting or pulling full suction): a ground
station's round trips take wall time, and at 50 ticks a period that wall time would become
a machine-dependent stretch of simulated time before the mission starts and after it ends.
So a mission flown faster than real time starts at the same simulated instant whatever the
ground station's timing, and the same seed gives the same log. At N = 1 (a robot's time)
time always runs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the vehicle, companion/app.py
    from companion.app import Companion

#: a lockstep simulator is told we are alive this often while simulated time stands still (s)
KEEPALIVE_S = 0.25
#: behind schedule by more than this (s), the loop starts afresh instead of catching up
MAX_LAG_S = 0.1


class Scheduler:
    def __init__(self, app: Companion, *, record_ticks: bool = False) -> None:
        self.app = app
        self.record_ticks = record_ticks  # wall time of each period's start in app.tick_wall (bench)
        self._keepalive_at = 0.0

    def run(self, duration_s: float | None = None) -> None:
        """Periods until app.stop() (or duration_s of wall time), then the safe state."""
        app = self.app
        clock = app.wall_clock
        period = 1.0 / app.params.ctrl_rate_hz
        t0 = clock()
        next_t = t0
        try:
            while not app._stop:
                now = clock()
                if duration_s is not None and now - t0 >= duration_s:
                    break
                if self.record_ticks:
                    app.tick_wall.append(now)
                self.period(now)
                next_t += period
                self.wait_until(next_t)
                if next_t - clock() < -MAX_LAG_S:  # overloaded: do not try to catch up a backlog
                    next_t = clock()
        finally:
            app.safe_state()

    def period(self, now: float) -> None:
        """The ticks of one wall period (speedup of them), or an idle refresh."""
        app = self.app
        ticks = 0
        for _ in range(app.speedup):
            if app.hold_time_while_idle and app.idle:
                break
            app.tick()
            ticks += 1
        if not ticks:  # time stands still
            if now >= self._keepalive_at:  # keep the link up (and find out if it is)
                self._keepalive_at = now + KEEPALIVE_S
                getattr(app.hw, "keepalive", lambda: None)()
            app.refresh_idle()
        app.vehicle.poll(now)

    def wait_until(self, next_t: float) -> None:
        """Wait for the next period, answering the link as soon as a datagram arrives (a
        mission upload is one round trip per item)."""
        app = self.app
        delay = next_t - app.wall_clock()
        while delay > 0:
            if app.vehicle.wait_readable(delay):
                app.vehicle.poll()
            delay = next_t - app.wall_clock()
