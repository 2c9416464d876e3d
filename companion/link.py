"""The vehicle's endpoint toward ground stations, and one without a link.

The companion (companion/app.py) is handed its endpoint: the MAVLink vehicle
(companion/mavlink/vehicle.py) for a URL, or ``LocalLink`` where no ground station is on a
link (``sitl run``, the report, tests of modes and failsafes): the same mission state and
the same calls, nothing sent, no socket.
"""

from __future__ import annotations

import os
import time
from typing import Callable, Protocol

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from companion.logchannels import severity_level  # noqa: E402
from companion.mavlink.mission_protocol import MissionProtocol  # noqa: E402


class Endpoint(Protocol):
    """What the vehicle asks of its link. ``poll`` reads within a bounded budget and never
    blocks; an endpoint that has one exposes it as ``rx_budget``
    (companion/mavlink/receive_budget.py), which the scheduler tells when the next period
    starts and asks whether it is spent."""
    mission: MissionProtocol
    gcs_last_heartbeat: float | None  # wall time of the commanding station's last HEARTBEAT
    home_item: bool  # mission item 0 is home (ArduPilot) and is not driven

    def heartbeat(self) -> None: ...
    def statustext(self, severity: int, text: str) -> None: ...
    def poll(self, now: float | None = None) -> None: ...
    def wait_readable(self, timeout_s: float) -> bool: ...
    def close(self) -> None: ...


EndpointFactory = Callable[..., Endpoint]  # (vehicle, store, clock=, log=, on_command=) -> Endpoint


def mavlink_endpoint(url: str) -> EndpointFactory:
    """The MAVLink vehicle on a pymavlink connection URL (imported here: a process with no
    link never opens one)."""
    def make(core, store, **kw):
        from companion.mavlink.vehicle import MavlinkVehicle
        return MavlinkVehicle(core, store, url, **kw)
    return make


class LocalLink:
    """An endpoint with no ground station: missions are set in-process, messages dropped;
    a STATUSTEXT goes to the vehicle's own log (its ``log`` callback), as the MAVLink one's does."""

    gcs_last_heartbeat = None

    def __init__(self, core, store, *, clock: Callable[[], float] = time.monotonic,
                 log: Callable[[str, str], None] = lambda sev, text: None, **_kw) -> None:
        self.store, self.log = store, log
        self.mav = mavlink.MAVLink(None)
        self.mission = MissionProtocol(
            self.mav, params=lambda: store.params, clock=clock, send=lambda msg: None,
            statustext=lambda sev, text: None, home_item=lambda: self.home_item,
            upload_refusal=core.upload_refusal, on_stored=core.mission_stored,
            on_set_current=core.set_current)

    @property
    def home_item(self) -> bool:
        return self.store.params.mav_autopilot == "ardupilot"

    def heartbeat(self) -> None:
        pass

    def statustext(self, severity: int, text: str) -> None:
        self.log(severity_level(severity), text)

    def poll(self, now: float | None = None) -> None:
        pass

    def wait_readable(self, timeout_s: float) -> bool:
        time.sleep(max(0.0, timeout_s))
        return False

    def close(self) -> None:
        pass
