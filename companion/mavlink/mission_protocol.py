"""Vehicle side of the MAVLink mission protocol (https://mavlink.io/en/services/mission.html).

Upload (GCS -> vehicle): MISSION_COUNT, then the vehicle requests each item with
MISSION_REQUEST_INT and the GCS answers with MISSION_ITEM_INT (legacy MISSION_ITEM is
converted); MISSION_ACK ends it. An unanswered request is repeated after mis_timeout_s, at
most mis_retries times, then the transfer is cancelled (MISSION_ACK OPERATION_CANCELLED).
Items arrive in a buffer: the stored mission is replaced only after the last item was
received and the whole mission checked (mission/items.py), so an upload that fails halfway,
is refused or times out leaves the stored mission as it was. An out-of-sequence item is
ignored and the expected one requested again. MISSION_COUNT above mis_max_items is refused
with NO_SPACE, count 0 clears.

With the ArduPilot identity an uploaded home item 0 is not stored as received: it is the
vehicle's home (the wall origin its HOME_POSITION reports), stored and served back as item 0
whatever the ground station sent (ArduPilot does the same).

Download: MISSION_REQUEST_LIST -> MISSION_COUNT; MISSION_REQUEST_INT (or legacy
MISSION_REQUEST, answered with MISSION_ITEM) -> the item as stored; the GCS's MISSION_ACK
ends it. Geofence (1): uploaded, checked, served and cleared through the same transfer by
the vehicle's fence store (companion/mavlink/fence_protocol.py); without one (LocalLink) the
wall is served. Rally (2) is not supported: downloads answer count 0, an upload of count 0 is
accepted, a non-empty one refused with UNSUPPORTED. A mission upload is checked against the
fence in force too (its items and its path: mission/fence.py).

Also MISSION_CLEAR_ALL and MISSION_SET_CURRENT. MISSION_CURRENT and MISSION_ITEM_REACHED
are sent by the vehicle (telemetry.py / app.py) from ``current`` and ``state`` here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from pymavlink.dialects.v20 import common as ml

from mission.items import (GLOBAL_FRAMES, MISSION_ACCEPTED, MISSION_DENIED, MISSION_ERROR,
                           MISSION_INVALID_SEQUENCE, MISSION_NO_SPACE, MISSION_OPERATION_CANCELLED,
                           MISSION_UNSUPPORTED, MissionError, MissionItem, WallMap, check_item,
                           check_mission, has_home, is_home_item)
from mission.items import home_item as vehicle_home

from companion.mavlink.fence_protocol import FenceStore, wall_fence

TYPE_MISSION, TYPE_FENCE, TYPE_RALLY, TYPE_ALL = (ml.MAV_MISSION_TYPE_MISSION, ml.MAV_MISSION_TYPE_FENCE,
                                              ml.MAV_MISSION_TYPE_RALLY, ml.MAV_MISSION_TYPE_ALL)
# MISSION_STATE
STATE_NO_MISSION, STATE_NOT_STARTED, STATE_ACTIVE, STATE_PAUSED, STATE_COMPLETE = 1, 2, 3, 4, 5


@dataclass
class _Upload:
    partner: tuple[int, int]
    count: int
    mission_type: int
    items: list[MissionItem] = field(default_factory=list)
    t_req: float = 0.0
    retries: int = 0


class MissionProtocol:
    def __init__(self, mav, *, params: Callable, clock: Callable[[], float], send, statustext,
                 home_item: Callable[[], bool], upload_refusal: Callable[[], str | None],
                 on_stored: Callable[[list[MissionItem]], None],
                 on_set_current: Callable[[int], str | None], file=None,
                 home: Callable[[], MissionItem] | None = None, fence: FenceStore | None = None) -> None:
        self.mav, self.params, self.clock, self.send, self.statustext = mav, params, clock, send, statustext
        self.home_item, self.upload_refusal = home_item, upload_refusal
        self.on_stored, self.on_set_current = on_stored, on_set_current
        self.items: list[MissionItem] = []
        self.current = 0
        self.state = STATE_NO_MISSION
        self._up: _Upload | None = None
        self._last_ack: tuple[tuple[int, int], int, int] | None = None  # partner, last seq, result
        self.stats = {"uploads": 0, "refused": 0, "timeouts": 0, "rerequests": 0}
        self.file = file  # the mission kept across restarts (mission_file.py), or None
        self.home = home or (lambda: vehicle_home(self.params()))  # the vehicle's home as item 0
        self._restored = file is None
        self.fence = fence  # the geofence in force (None: the wall, read-only)

    # --- helpers ---------------------------------------------------------------------------
    def _ack(self, partner, result: int, mission_type: int) -> None:
        self.send(self.mav.mission_ack_encode(partner[0], partner[1], result, mission_type))

    def _request(self) -> None:
        up = self._up
        up.t_req = self.clock()
        self.send(self.mav.mission_request_int_encode(up.partner[0], up.partner[1], len(up.items),
                                                      up.mission_type))

    def _refuse(self, partner, code: int, reason: str, mission_type: int = TYPE_MISSION) -> None:
        self.stats["refused"] += 1
        self.statustext(4, f"{'fence' if mission_type == TYPE_FENCE else 'mission'} refused: {reason}")
        self._ack(partner, code, mission_type)

    # --- dispatch ---------------------------------------------------------------------------
    def handle(self, m) -> bool:
        self._restore()  # before any message can change the mission
        t = m.get_type()
        partner = (m.get_srcSystem(), m.get_srcComponent())
        mt = int(getattr(m, "mission_type", 0))
        if t == "MISSION_COUNT":
            self._on_count(partner, int(m.count), mt)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._on_item(partner, m)
        elif t == "MISSION_REQUEST_LIST":
            self.send(self.mav.mission_count_encode(partner[0], partner[1], len(self._list(mt)), mt))
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._on_request(partner, int(m.seq), mt, legacy=(t == "MISSION_REQUEST"))
        elif t == "MISSION_CLEAR_ALL":
            why = self.upload_refusal() if mt in (TYPE_MISSION, TYPE_ALL) else None
            if why:  # refused before anything is cleared: DENIED leaves the fence too
                self._refuse(partner, MISSION_DENIED, f"clear: {why}", mt)
                return True
            if mt in (TYPE_FENCE, TYPE_ALL) and self.fence is not None:
                self.fence.clear()  # back to the wall
            if mt in (TYPE_MISSION, TYPE_ALL):
                self._store([])
            self._ack(partner, MISSION_ACCEPTED, mt)
        elif t == "MISSION_SET_CURRENT":
            why = self.on_set_current(int(m.seq))
            if why:
                self.statustext(4, f"set current refused: {why}")
            self.send_current()
        elif t == "MISSION_ACK":
            pass  # end of a download (or a GCS cancelling): nothing is held open for downloads
        else:
            return False
        return True

    def _on_count(self, partner, count: int, mt: int) -> None:
        if self._up and self._up.partner != partner:
            self._refuse(partner, MISSION_DENIED, "another upload is in progress", mt)
            return
        self._up = None
        fence = mt == TYPE_FENCE and self.fence is not None
        if not fence:
            if mt in (TYPE_FENCE, TYPE_RALLY):
                if count == 0:
                    self._ack(partner, MISSION_ACCEPTED, mt)
                else:
                    self._refuse(partner, MISSION_UNSUPPORTED, "geofence and rally points are not supported", mt)
                return
            if mt != TYPE_MISSION:
                self._refuse(partner, MISSION_UNSUPPORTED, f"mission type {mt}", mt)
                return
            why = self.upload_refusal()  # a fence is taken in any mode
            if why:
                self._refuse(partner, MISSION_DENIED, why)
                return
        lim = self.params().mis_max_items
        if count > lim:
            self._refuse(partner, MISSION_NO_SPACE, f"{count} items, at most {lim} (mis_max_items)", mt)
        elif count == 0 and fence:
            self.fence.clear()
            self._ack(partner, MISSION_ACCEPTED, mt)
            self.statustext(6, "fence cleared: the wall is the fence")
        elif count == 0:
            self._store([])
            self._ack(partner, MISSION_ACCEPTED, mt)
        else:
            self._up = _Upload(partner, count, mt)
            self._request()

    def _on_item(self, partner, m) -> None:
        up = self._up
        mt = int(getattr(m, "mission_type", 0))
        if up is None or up.partner != partner:
            # A repeat of the last item after our ACK was lost: repeat the ACK.
            if self._last_ack and self._last_ack[0] == partner and m.seq == self._last_ack[1]:
                self._ack(partner, self._last_ack[2], mt)
            return
        if mt != up.mission_type:
            self._cancel(MISSION_ERROR, f"item of mission type {mt} in a type {up.mission_type} upload")
            return
        if m.seq != len(up.items):
            self.stats["rerequests"] += 1
            self._request()
            return
        try:
            it = MissionItem.from_msg(m)
            if up.mission_type == TYPE_FENCE:
                self.fence.check_item(it)
            elif self.home_item() and is_home_item(it):
                it = self.home()  # never stored as received: it is the vehicle's
            else:
                check_item(it, WallMap.from_params(self.params()), self.params())
        except MissionError as e:
            self._cancel(e.code, str(e) if e.seq is not None else f"item {m.seq}: {e}", m.seq)
            return
        up.items.append(it)
        up.retries = 0
        if len(up.items) < up.count:
            self._request()
            return
        self._up = None
        self._done(partner, up)

    def _done(self, partner, up: _Upload) -> None:
        """The whole upload came: store it (a fence: in force), or refuse it keeping what was."""
        fence = up.mission_type == TYPE_FENCE
        try:
            notes = self.fence.store(up.items) if fence else self._store_checked(up.items)
        except MissionError as e:
            self._last_ack = (partner, up.count - 1, e.code)
            self._refuse(partner, e.code, str(e), up.mission_type)
            return
        self.stats["uploads"] += 1
        self._last_ack = (partner, up.count - 1, MISSION_ACCEPTED)
        self._ack(partner, MISSION_ACCEPTED, up.mission_type)
        self.statustext(6, f"{'fence' if fence else 'mission'} stored: {up.count} items")
        for text in notes:
            self.statustext(4, text)
        try:  # the mission stays; AUTO refuses to drive it out of the fence (companion/modes.py)
            if fence and self.items:
                self.fence.check_mission(self.items, has_home(self.items, self.home_item()))
        except MissionError as e:
            self.statustext(4, f"the stored mission leaves the fence: {e}")

    def _store_checked(self, items: list[MissionItem]) -> tuple[str, ...]:
        """A mission upload's last checks (the whole mission, the fence in force, the vehicle
        not driving), then stored; MissionError refuses it. Nothing more to say: ()."""
        home = has_home(items, self.home_item())
        plan = check_mission(items, self.params(), home)
        if self.fence is not None:
            self.fence.check_mission(items, home, plan)
        why = self.upload_refusal()
        if why:
            raise MissionError(MISSION_DENIED, why)
        self._store(items)
        return ()

    def _cancel(self, code: int, reason: str, seq: int | None = None) -> None:
        up, self._up = self._up, None
        self._last_ack = (up.partner, seq, code) if seq is not None else None
        self._refuse(up.partner, code, reason, up.mission_type)

    def _list(self, mt: int) -> list[MissionItem]:
        """What a download of mission type ``mt`` serves: the mission, or the geofence (the
        wall itself, read-only), or no rally points."""
        if mt == TYPE_MISSION:
            return self.items
        if mt == TYPE_FENCE:
            return self.fence.served() if self.fence is not None else wall_fence(WallMap.from_params(self.params()))
        return []

    def _on_request(self, partner, seq: int, mt: int, legacy: bool) -> None:
        items = self._list(mt)
        if not 0 <= seq < len(items):
            self._ack(partner, MISSION_INVALID_SEQUENCE, mt)
            return
        it = items[seq]
        cur = int(seq == self.current and mt == TYPE_MISSION)
        if legacy:
            k = 1e7 if it.frame in GLOBAL_FRAMES else 1e4
            self.send(self.mav.mission_item_encode(
                partner[0], partner[1], seq, it.frame, it.command, cur, it.autocontinue, it.param1,
                it.param2, it.param3, it.param4, it.x / k, it.y / k, it.z, mt))
        else:
            self.send(self.mav.mission_item_int_encode(
                partner[0], partner[1], seq, it.frame, it.command, cur, it.autocontinue, it.param1,
                it.param2, it.param3, it.param4, it.x, it.y, it.z, mt))

    def _store(self, items: list[MissionItem]) -> None:
        self.items = list(items)
        self.current = 1 if (has_home(items, self.home_item()) and len(items) > 1) else 0
        self.state = STATE_NOT_STARTED if items else STATE_NO_MISSION
        self.on_stored(self.items)
        self.send_current()
        if self.file is not None and self._restored:  # not while restoring what it holds
            self.file.save(self.items)

    # --- periodic ----------------------------------------------------------------------------
    def _restore(self) -> None:
        """The saved mission, once the vehicle is up (the first message or poll)."""
        if self._restored:
            return
        items = self.file.load(lambda its: check_mission(its, self.params(), has_home(its, self.home_item())))
        if items:
            self._store(items)
            self.statustext(6, f"mission restored: {len(items)} items")
        self._restored = True

    def poll(self) -> None:
        self._restore()
        up = self._up
        if up is None:
            return
        if self.clock() - up.t_req < self.params().mis_timeout_s:
            return
        up.retries += 1
        if up.retries > self.params().mis_retries:
            self.stats["timeouts"] += 1
            self._cancel(MISSION_OPERATION_CANCELLED,
                         f"upload timed out waiting for item {len(up.items)} of {up.count}")
            return
        self.stats["rerequests"] += 1
        self._request()

    @property
    def uploading(self) -> bool:
        return self._up is not None

    def total(self) -> int:
        return len(self.items)

    def send_current(self) -> None:
        # total as the spec has it: the items on the vehicle less a home item 0 (so the last
        # item's seq == total), UINT16_MAX with no mission
        n = len(self.items)
        total = n - 1 if n and self.home_item() and is_home_item(self.items[0]) else n
        self.send(self.mav.mission_current_encode(min(self.current, max(n - 1, 0)),
                                                  total if total > 0 else 0xFFFF, self.state, 0))

    def send_reached(self, seq: int) -> None:
        self.send(self.mav.mission_item_reached_encode(seq))

