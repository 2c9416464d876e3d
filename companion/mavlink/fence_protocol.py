"""The geofence a ground station uploads (MAVLink mission protocol, MISSION_TYPE_FENCE), kept
by the vehicle: what a fence download serves, the area the fence failsafe and the mission
checks use, and its file across restarts.

The transfer itself is the mission protocol's (companion/mavlink/mission_protocol.py: the
same requests, retries, timeouts and buffer); this store checks each item as it arrives and
the whole fence at its end (mission/fence.py), and replaces what is in force only when all
of it was accepted: a fence refused, or an upload cancelled halfway, keeps the one before.

- No fence uploaded (or cleared: MISSION_CLEAR_ALL of type FENCE or ALL, or an upload of 0
  items): the wall itself is the fence, served as one inclusion polygon of the usable
  rectangle's corners (``wall_fence``).
- Uploaded: the items as uploaded are served back; the effective fence is the wall's usable
  rectangle within every inclusion zone, less every exclusion zone. An inclusion zone reaching
  beyond the wall is accepted and clipped to it, with a STATUSTEXT saying so.
- Kept beside the parameter file (wallclimb-params.fence.json), as the mission is; a file the
  vehicle would refuse now is ignored with a warning (the wall is the fence then).

A breach (``breached``) is the estimate beyond the effective fence by more than
fs_fence_margin_m: the fence failsafe (companion/failsafe.py) acts on it, and SYS_STATUS
clears its geofence health bit (companion/mavlink/telemetry.py).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from pymavlink.dialects.v20 import common as ml

from companion.mavlink.mission_file import MissionFile
from mission import fence as geo
from mission.items import MissionError, MissionItem, MissionPlan, WallMap

TYPE_FENCE = ml.MAV_MISSION_TYPE_FENCE


def fence_path_for(param_path: str | Path | None) -> Path | None:
    if not param_path:
        return None
    p = Path(param_path)
    return p.with_name(p.stem + ".fence.json")


def wall_fence(w: WallMap) -> list[MissionItem]:
    """The wall's usable area as a geofence: one inclusion polygon of its four corners
    (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, param1 = vertex count), in lat/lon."""
    lo_x, hi_x, lo_y, hi_y = w.x_min + w.margin, w.x_max - w.margin, w.y_min + w.margin, w.y_max - w.margin
    out = []
    for k, (x, y) in enumerate(((lo_x, lo_y), (hi_x, lo_y), (hi_x, hi_y), (lo_x, hi_y))):
        lat, lon = w.wall_to_latlon(x, y)
        out.append(MissionItem(k, 0, ml.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, 4.0, 0.0, 0.0, 0.0,
                               round(lat * 1e7), round(lon * 1e7), 0.0, 0, 1, TYPE_FENCE))
    return out


class FenceStore:
    def __init__(self, params: Callable, *, path: Path | None = None,
                 warn: Callable[[str], None] = lambda text: None) -> None:
        self.params, self.warn = params, warn
        self.items: list[MissionItem] = []  # as uploaded; [] = the wall alone
        self._cache: tuple[WallMap, tuple[MissionItem, ...], geo.Fence] | None = None
        self.file = MissionFile(path, warn, what="fence") if path is not None else None
        if self.file is not None:
            self.items = self.file.load(lambda its: geo.build_fence(its, self.wall()))
            if self.items:
                warn(f"fence restored: {len(self.items)} items")

    def wall(self) -> WallMap:
        return WallMap.from_params(self.params())

    @property
    def fence(self) -> geo.Fence:
        """The effective fence (rebuilt when the wall's parameters or the items change)."""
        wall, items = self.wall(), tuple(self.items)
        c = self._cache
        if c is None or c[0] != wall or c[1] != items:
            try:
                f = geo.build_fence(self.items, wall) if items else geo.Fence.of_wall(wall)
            except MissionError as e:  # the wall changed under a stored fence: the wall alone
                self.warn(f"fence no longer fits the wall ({e}): the wall is the fence")
                f = geo.Fence.of_wall(wall)
            self._cache = c = (wall, items, f)
        return c[2]

    # --- the protocol's --------------------------------------------------------------------
    def served(self) -> list[MissionItem]:
        """What a fence download serves: the items as uploaded, or with none the wall's usable
        rectangle (``wall_fence``). Not always what is in force: after a wall parameter change
        the stored items no longer fit, ``fence`` is the wall alone while this still serves them."""
        return list(self.items) if self.items else wall_fence(self.wall())

    def check_item(self, it: MissionItem) -> None:
        geo.check_fence_item(it, self.wall())

    def store(self, items: list[MissionItem]) -> tuple[str, ...]:
        """Put ``items`` in force (MissionError if refused: nothing changes); the notes to say."""
        f = geo.build_fence(items, self.wall())
        self.items = list(items)
        self._save()
        return f.notes

    def clear(self) -> None:
        self.items = []
        self._save()

    def _save(self) -> None:
        if self.file is not None:
            self.file.save(self.items)

    # --- what the vehicle asks ---------------------------------------------------------------
    def clearance(self, x: float, y: float) -> float:
        return self.fence.clearance(x, y)

    def breached(self, x: float, y: float) -> bool:
        """The estimate beyond the effective fence by more than fs_fence_margin_m (NaN: no)."""
        return self.fence.clearance(x, y) < -self.params().fs_fence_margin_m

    def check_mission(self, items: list[MissionItem], home_item: bool, plan: MissionPlan | None = None) -> None:
        """``plan``: mission/items.py check_mission's for these items (else built again)."""
        geo.check_mission(items, self.fence, self.params(), home_item, plan)

    def check_plan(self, plan: MissionPlan) -> None:
        geo.check_plan(plan, self.fence)
