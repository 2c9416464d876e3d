"""One commanding ground station (ArduPilot's MAV_GCS_SYSID, MAV_GCS_SYSID_HI).

- The station in control: with parameter mav_gcs_sysid = 0, the one that armed, until the
  vehicle disarms; with mav_gcs_sysid set, every station whose system id is in
  mav_gcs_sysid..mav_gcs_sysid_hi, and only those may arm or write at all.
- While armed, commands (but the reads: REQUEST_MESSAGE, capabilities, home, message
  intervals asked), SET_MODE, mission writes and PARAM_SET are accepted only from the
  station in control; the others get MAV_RESULT_DENIED / MAV_MISSION_DENIED / PARAM_VALUE
  with the stored value, and a STATUSTEXT with the reason (at most one a second per station).
- Reads stay open to all: parameter requests, mission downloads, telemetry.
- The ground-station failsafe watches the heartbeat of the station in control
  (``last_heartbeat``), not anyone's.
- Pre-arm (``arm_refusal``): the station asking must be a ground station whose HEARTBEAT was
  heard within fs_gcs_timeout_s (force-arm overrides it; an unlisted station never arms).
"""

from __future__ import annotations

from typing import Callable

from pymavlink.dialects.v20 import common as ml

from companion.mavlink.rate_limit import RateLimit
from companion.params import Params

READ_COMMANDS = frozenset({ml.MAV_CMD_REQUEST_MESSAGE, ml.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                           ml.MAV_CMD_GET_HOME_POSITION, ml.MAV_CMD_GET_MESSAGE_INTERVAL})
MISSION_WRITES = frozenset({"MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_CLEAR_ALL",
                            "MISSION_SET_CURRENT", "MISSION_WRITE_PARTIAL_LIST"})


class GcsControl:
    def __init__(self, params: Callable[[], Params], armed: Callable[[], bool],
                 clock: Callable[[], float]) -> None:
        self.params, self.armed, self.clock = params, armed, clock
        self.owner: int | None = None  # system id of the station that armed
        self.heard: dict[int, float] = {}  # system id -> wall time of its last GCS HEARTBEAT
        self._said = RateLimit(clock, max_keys=256)  # system id -> when it was last told it is denied
        self.denied = 0

    def allowed(self) -> range | None:
        """The listed system ids, or None (no list: whoever arms commands)."""
        p = self.params()
        lo = p.mav_gcs_sysid
        return None if lo == 0 else range(lo, max(lo, p.mav_gcs_sysid_hi) + 1)

    def in_control(self, sysid: int) -> bool:
        ids = self.allowed()
        if ids is not None:
            return sysid in ids
        return not self.armed() or self.owner is None or sysid == self.owner

    def refusal(self, sysid: int, what: str) -> str | None:
        """Why ``what`` (a write) from station ``sysid`` is denied, or None."""
        if self.in_control(sysid):
            return None
        self.denied += 1
        ids = self.allowed()
        if ids is not None:
            return f"{what} denied: system {sysid} is not an allowed ground station ({ids.start}..{ids.stop - 1})"
        return f"{what} denied: ground station {self.owner} is in control (armed), not {sysid}"

    def say(self, sysid: int) -> bool:
        """Whether to send the reason of a denial now (once a second per station)."""
        return self._said.due(sysid)

    def heartbeat(self, sysid: int, now: float) -> None:
        self.heard[sysid] = now  # at most 256 keys

    def armed_by(self, sysid: int) -> None:
        self.owner = sysid
        self.heard.setdefault(sysid, self.clock())  # force-armed unheard: the failsafe counts from now

    def disarmed(self) -> None:
        self.owner = None

    @property
    def last_heartbeat(self) -> float | None:
        """Wall time of the last HEARTBEAT of the station(s) in control (None: none heard)."""
        ids = self.allowed()
        if ids is not None:
            times = [t for s, t in self.heard.items() if s in ids]
            return max(times) if times else None
        if self.owner is not None:
            return self.heard.get(self.owner)
        return max(self.heard.values()) if self.heard else None

    def arm_refusal(self, sysid: int | None, timeout_s: float) -> str | None:
        """Pre-arm: no commanding ground station (None when there is one)."""
        if sysid is None:
            return None
        t = self.heard.get(sysid)
        if t is None or self.clock() - t > timeout_s:
            return f"no ground station in control: no HEARTBEAT from system {sysid} within {timeout_s:g} s"
        return None
