"""Shared fixtures of the test suite.

    default_params    Params() at its defaults
    scenario_params   scenario_params(name, sets=(), **over) -> (Scenario, Params): a shipped
                      scenario and its parameters, with "name=value" assignments and overrides
    udp_port          a free UDP port on 127.0.0.1
    udp_link          "udpin:127.0.0.1:<udp_port>": a vehicle link listening on loopback
    param_file        tmp_path / "params.json" (not created): where a companion persists PARAM_SET
    manual_clock      a ManualClock: time that moves only when the test (or a wait) moves it
    make_companion    make_companion(params=None, **kw) -> Companion on the simulated robot
                      (sitl.companion_sim.build_companion), listening on a free loopback port;
                      closed at teardown
    procs             a list to append subprocess.Popen objects to; whatever is still running
                      at teardown is killed
    pty               (master_fd, slave_path): a raw pseudo-terminal, both ends closed at teardown

Markers (pyproject.toml [tool.pytest.ini_options]): ``slow`` and ``process``. Everything runs
by default (``make test``); ``pytest -m "not slow and not process"`` is the quick, hermetic
subset.

The project's modules are imported inside the fixtures, not here: a module that fails to
import fails the tests that need it, not the collection of the whole suite.
"""

from __future__ import annotations

import math
import os
import socket
import subprocess
from pathlib import Path
from typing import Callable

import pytest


# --- clocks ---------------------------------------------------------------------------------
class ManualClock:
    """A clock for code that takes a ``clock``/``now``/``wall_clock`` callable.

    ``clock()`` reads it; ``advance(dt)`` (alias ``sleep``) moves it. It starts at 1000 s, not
    0, so that code assuming a clock that starts at zero shows. ``drive(app)`` lets a
    Companion's ``run()`` loop run on it: the loop's waits for the next period (the endpoint's
    ``wait_readable(timeout_s)``) advance this clock by the wait instead of sleeping, so
    ``run(duration_s=...)`` takes exactly duration_s of this clock, one tick per period, and
    almost no wall time.
    """

    def __init__(self, t: float = 1000.0) -> None:
        self.t = float(t)
        self.waits: list[float] = []  # each wait drive() turned into clock time

    def __call__(self) -> float:
        return self.t

    def advance(self, dt_s: float) -> float:
        if dt_s < 0:
            raise ValueError(f"a clock does not go back ({dt_s} s)")
        self.t += dt_s
        return self.t

    sleep = advance

    def drive(self, app):
        """Make ``app.run()`` wait on this clock (see the class docstring); returns app."""
        def wait_readable(timeout_s: float) -> bool:
            dt = max(0.0, timeout_s)
            self.waits.append(dt)
            self.advance(dt)
            return False  # no datagram: nothing outside the test talks to the vehicle
        app.vehicle.wait_readable = wait_readable
        return app


@pytest.fixture
def manual_clock() -> ManualClock:
    return ManualClock()


# --- parameters and scenarios ---------------------------------------------------------------
@pytest.fixture
def default_params():
    from companion.params import Params
    return Params()


@pytest.fixture
def scenario_params() -> Callable:
    """``scenario_params("paper_straight", ["estimator=ekf"], seed=5)`` -> (scenario, params)."""
    from sitl.scenario import load

    def make(name: str, sets=(), **over):
        scn = load(name)
        p = scn.make_params()
        if sets:
            p = p.with_assignments(list(sets))
        if over:
            p = p.replace(**over)
        return scn, p
    return make


@pytest.fixture
def param_file(tmp_path: Path) -> Path:
    return tmp_path / "params.json"


# --- network ---------------------------------------------------------------------------------
def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def udp_port() -> int:
    return free_udp_port()


@pytest.fixture
def udp_link(udp_port: int) -> str:
    return f"udpin:127.0.0.1:{udp_port}"


# --- a companion on the simulated robot -----------------------------------------------------
@pytest.fixture
def make_companion():
    """Build companions on the in-process simulated robot; each is closed at teardown
    (closing twice is harmless, a test may close its own)."""
    from sitl.companion_sim import build_companion
    made = []

    def make(params=None, *, link: str | None = None, param_file=None, speedup: int = 1,
             start=(1.0, 1.0, math.pi / 2), **kw):
        if params is None:
            from companion.params import Params
            params = Params()
        app = build_companion(params, link or f"udpin:127.0.0.1:{free_udp_port()}",
                              param_file=param_file, speedup=speedup, start=start, **kw)
        made.append(app)
        return app

    yield make
    for app in made:
        app.close()


# --- processes and devices ------------------------------------------------------------------
@pytest.fixture
def procs():
    started: list[subprocess.Popen] = []
    yield started
    for p in started:  # teardown: whatever a test left running
        if p.poll() is None:
            p.kill()
        p.wait(5)


@pytest.fixture
def pty():
    from companion.drivers import nlink
    master, slave = os.openpty()
    nlink.configure_raw(master)
    yield master, os.ttyname(slave)
    os.close(master)
    os.close(slave)
