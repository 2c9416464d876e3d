"""Fuzzing the vehicle's MAVLink link, seeded and bounded in time (issue 11, part 9).

The companion runs on the simulated robot in this process, its link on loopback UDP; the
fuzz goes out of the ground station's own socket (so the vehicle's answers come back to it):

- random datagrams, some starting like a MAVLink 1 or 2 frame;
- a valid-CRC message of every message of pymavlink's common and ardupilotmega dialects, with
  NaN, infinities and extreme values in their fields (``extreme_message``);
- MAVLink 1 frames of the same, truncated and oversized frames, frames run together;
- PARAM_SET of every exposed parameter to NaN, infinities and beyond its range;
- mission protocol abuse: counts without items, items out of order, requests for items that
  do not exist, partial uploads, a clear during an upload.

After each, what must hold (not what the replies are today: signing, bounded reads and
mission limits are being changed beside this): the companion is alive, still answers
PARAM_REQUEST_READ and COMMAND_LONG, its stored mission and its parameters (in memory and
in the parameter file) are unchanged, and the robot is on the wall.

A message that could legitimately change the stored mission or the parameters, were it
well-formed (MISSION_CLEAR_ALL, MISSION_COUNT, MISSION_WRITE_PARTIAL_LIST, SETUP_SIGNING), is
addressed to another system in the random part; the mission abuse sends those on purpose.
Messages addressed to this vehicle (or broadcast) carry non-finite or out-of-range floats
only. The longer run: ``python bench/fuzz_link.py --count 100000 --seed 1``.
"""

from __future__ import annotations

import math
import os
import random
import threading
import time
from contextlib import contextmanager
from typing import Iterator

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as apm  # noqa: E402

from companion.mavlink.params_protocol import EXPOSED, param_id_of  # noqa: E402
from companion.params import Params  # noqa: E402
from mavlink_support import Gcs, free_udp_port  # noqa: E402
from sitl.companion_sim import build_companion  # noqa: E402

pytestmark = pytest.mark.process

SEED = 20261216
FLT_MAX = 3.4028234663852886e38
NONFINITE = (math.nan, math.inf, -math.inf)
HUGE = {"float": (FLT_MAX, -FLT_MAX), "double": (1.7976931348623157e308, -1.7976931348623157e308)}
TINY = (1e-45, -0.0, 5e-324)
INT_RANGE = {"int8_t": (-2 ** 7, 2 ** 7 - 1), "uint8_t": (0, 2 ** 8 - 1), "int16_t": (-2 ** 15, 2 ** 15 - 1),
             "uint16_t": (0, 2 ** 16 - 1), "int32_t": (-2 ** 31, 2 ** 31 - 1), "uint32_t": (0, 2 ** 32 - 1),
             "int64_t": (-2 ** 63, 2 ** 63 - 1), "uint64_t": (0, 2 ** 64 - 1), "uint8_t_mavlink_version": (0, 255)}
#: well-formed, these would rightly change the stored mission, the signing key or start an upload
NOT_TO_US = {"MISSION_CLEAR_ALL", "MISSION_COUNT", "MISSION_WRITE_PARTIAL_LIST", "SETUP_SIGNING"}
MESSAGES = tuple(sorted(apm.mavlink_map.values(), key=lambda c: c.id))
VEHICLE = (1, 1)

#: the plant events after which the robot is not where its controller has it
ENDING = {"slid", "tipped", "detached"}


# --- the frames ---------------------------------------------------------------------------------
def _scalar(rng: random.Random, ftype: str, finite_ok: bool):
    if ftype in ("float", "double"):
        pool = NONFINITE + HUGE[ftype] + (TINY + (rng.uniform(-1e6, 1e6),) if finite_ok else ())
        v = pool[rng.randrange(len(pool))]
        return v if ftype == "double" or not math.isfinite(v) or abs(v) <= FLT_MAX else FLT_MAX
    lo, hi = INT_RANGE[ftype]
    pool = (lo, hi, 0, 1, rng.randint(lo, hi))
    return pool[rng.randrange(len(pool))]


def extreme_message(rng: random.Random, cls, to_us: bool | None = None):
    """A message of class ``cls`` with extreme field values. to_us None: drawn (75% to this
    vehicle or broadcast, where floats are non-finite or huge; never for NOT_TO_US)."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    has_target = "target_system" in cls.fieldnames
    if to_us is None:
        to_us = has_target and cls.msgname not in NOT_TO_US and rng.random() < 0.75
    finite_ok = not to_us
    values = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        n = lengths.get(name, 0)
        if name == "target_system" and has_target:
            values.append(rng.choice((VEHICLE[0], 0)) if to_us else rng.randint(2, 254))
        elif name == "target_component" and to_us:
            values.append(rng.choice((VEHICLE[1], 0)))
        elif ftype == "char":
            values.append(bytes(rng.randrange(256) for _ in range(rng.randint(0, max(n, 1)))))
        elif n:
            values.append([_scalar(rng, ftype, finite_ok) for _ in range(n)])
        else:
            values.append(_scalar(rng, ftype, finite_ok))
    return cls(*values)


def _packer(rng: random.Random) -> apm.MAVLink:
    mav = apm.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.seq = rng.randrange(256)
    return mav


def _pack(rng: random.Random, mav: apm.MAVLink, msg, v1: bool = False) -> bytes:
    if rng.random() < 0.3:  # another ground station, or anyone
        mav.srcSystem, mav.srcComponent = rng.randint(1, 255), rng.randint(0, 255)
    else:
        mav.srcSystem, mav.srcComponent = 255, 190
    return msg.pack(mav, force_mavlink1=v1)


def random_datagram(rng: random.Random) -> bytes:
    n = rng.choice((1, 2, 6, 10, 12, rng.randint(1, 280), rng.randint(1, 600)))
    data = bytearray(rng.randrange(256) for _ in range(n))
    if rng.random() < 0.5:
        data[0] = rng.choice((0xFD, 0xFE))  # looks like a frame
        if n > 1 and rng.random() < 0.5:
            data[1] = min(255, max(0, n - 12))
    return bytes(data)


def frames(seed: int, n: int, kinds: tuple[str, ...] = ("random", "valid", "mavlink1", "truncated",
                                                         "oversized", "together")) -> Iterator[tuple[str, bytes]]:
    """n fuzz datagrams of the given kinds, in turn, deterministic for a seed. 'valid' walks
    through every message class; 'oversized' is a frame padded to 300 B - 65 kB."""
    rng = random.Random(seed)
    mav = _packer(rng)
    v1_classes = [c for c in MESSAGES if c.id < 256]
    k_valid = k_v1 = 0
    for i in range(n):
        kind = kinds[i % len(kinds)]
        if kind == "random":
            yield kind, random_datagram(rng)
            continue
        if kind == "mavlink1":
            cls = v1_classes[k_v1 % len(v1_classes)]
            k_v1 += 1
            yield kind, _pack(rng, mav, extreme_message(rng, cls), v1=True)
            continue
        cls = MESSAGES[k_valid % len(MESSAGES)]
        k_valid += 1
        frame = _pack(rng, mav, extreme_message(rng, cls))
        if kind == "truncated":
            frame = frame[:rng.randint(1, max(1, len(frame) - 1))]
        elif kind == "oversized":
            size = rng.choice((300, 1024, 4096, 65000 if rng.random() < 0.05 else 2048))
            frame = frame + bytes(rng.randrange(256) for _ in range(min(64, size))) * (size // 64)
        elif kind == "together":
            more = [_pack(rng, mav, extreme_message(rng, rng.choice(MESSAGES))) for _ in range(rng.randint(1, 8))]
            frame = frame + b"".join(more)
        yield kind, frame


def param_set_frames(seed: int) -> Iterator[bytes]:
    """PARAM_SET of every exposed parameter to NaN, +-inf and, where its range is finite,
    +-FLT_MAX (beyond it)."""
    rng = random.Random(seed)
    mav = _packer(rng)
    for s in EXPOSED:
        values = list(NONFINITE)
        if s.choices or (s.lo is not None and s.hi is not None):
            values += [FLT_MAX, -FLT_MAX]
        for v in values:
            for ptype in (9, 6):  # REAL32, INT32
                msg = apm.MAVLink_param_set_message(1, 1, param_id_of(s.name).encode(), v, ptype)
                yield msg.pack(mav)


# --- the vehicle and what must hold -----------------------------------------------------------
@contextmanager
def fuzz_target(param_file, mission_n: int = 4, record_ticks: bool = False):
    """(app, thread, gcs, reference) with a mission stored; record_ticks: the loop keeps the
    wall time of each period (app.tick_wall)."""
    from test_mission_protocol import upload, wp_items
    port = free_udp_port()
    app = build_companion(Params(), f"udpin:127.0.0.1:{port}", param_file=param_file)
    th = threading.Thread(target=app.run, kwargs={"record_ticks": record_ticks}, daemon=True)
    th.start()
    gcs = Gcs(port)
    try:
        gcs.connect()
        items = wp_items(mission_n)
        ack = upload(gcs, items)
        assert ack is not None and ack.type == 0
        ack = gcs.command(400, 0)  # a disarm: a command the vehicle answers (and persists nothing)
        assert ack is not None
        yield app, th, gcs, snapshot(app, param_file)
    finally:
        gcs.close()
        app.stop()
        th.join(5)
        app.close()


def mission_of(app) -> list[tuple]:
    return [(i.seq, i.frame, i.command, i.param1, i.param2, i.param3, i.param4, i.x, i.y, i.z)
            for i in app.items]


def snapshot(app, param_file) -> dict:
    return {"params": app.params.as_dict(), "mission": repr(mission_of(app)),
            "file": param_file.read_bytes() if param_file and param_file.exists() else None}


def send_all(gcs: Gcs, datagrams, per_batch: int = 20, pause_s: float = 0.01) -> int:
    """Send at a pace the loop can take (about 2,000 a second), reading what comes back."""
    n = 0
    for data in datagrams:
        gcs.conn.write(data)
        n += 1
        if n % per_batch == 0:
            while gcs.conn.recv_match(blocking=False) is not None:
                pass
            time.sleep(pause_s)
    return n


def answers(gcs: Gcs, timeout: float = 15.0) -> None:
    gcs.drain(0.1)
    name = "ctrl_rate_hz"
    gcs.mav.param_request_read_send(1, 1, param_id_of(name).encode(), -1)
    pv = gcs.wait("PARAM_VALUE", timeout, cond=lambda m: m.param_id == param_id_of(name))
    assert pv is not None, "no PARAM_VALUE after the fuzz"
    assert pv.param_value == pytest.approx(Params().ctrl_rate_hz)
    ack = gcs.command(512, 148, timeout=timeout)  # MAV_CMD_REQUEST_MESSAGE AUTOPILOT_VERSION
    assert ack is not None, "no COMMAND_ACK after the fuzz"


def holds(app, th, gcs, before: dict, param_file) -> None:
    assert th.is_alive(), "the companion's loop died"
    answers(gcs)
    assert th.is_alive()
    now = snapshot(app, param_file)
    assert now["params"] == before["params"]
    assert now["file"] == before["file"]
    assert now["mission"] == before["mission"]
    assert not ENDING & set(app.hw.plant.events), app.hw.plant.events  # on the wall
    assert app.sample.dp_pa > app.dp_min_pa


# --- the tests ---------------------------------------------------------------------------------
def test_every_message_class_packs_with_extreme_values():
    """... and each frame is a valid one: pymavlink's own parser (CRC, lengths) decodes it."""
    rng = random.Random(SEED)
    mav = _packer(rng)
    parser = apm.MAVLink(None)
    names = set()
    for cls in MESSAGES:
        for to_us, v1 in ((True, False), (False, False), (None, True)):
            if v1 and cls.id >= 256:
                continue
            frame = _pack(rng, mav, extreme_message(rng, cls, to_us), v1=v1)
            assert frame[0] == (0xFE if v1 else 0xFD)
            got = parser.parse_buffer(frame)
            assert got and got[0].get_type() == cls.msgname, cls.msgname
            names.add(cls.msgname)
    assert len(names) == len(apm.mavlink_map) > 250  # common and ardupilotmega
    assert {"PARAM_SET", "COMMAND_LONG", "MISSION_ITEM_INT", "HEARTBEAT"} <= names


@pytest.mark.slow
def test_fuzz_frames_of_every_kind_leave_the_vehicle_alive_answering_and_unchanged(param_file):
    with fuzz_target(param_file) as (app, th, gcs, before):
        n = send_all(gcs, (d for _, d in frames(SEED, 6 * len(MESSAGES))))
        assert n == 6 * len(MESSAGES)
        holds(app, th, gcs, before, param_file)
        n = send_all(gcs, param_set_frames(SEED))
        assert n >= 4 * len(EXPOSED)
        holds(app, th, gcs, before, param_file)


@pytest.mark.slow
def test_mission_protocol_abuse_keeps_the_stored_mission(param_file):
    from test_mission_protocol import send_item, upload, wp_items
    with fuzz_target(param_file) as (app, th, gcs, before):
        items = wp_items(6, x0=3.0)
        m = gcs.mav
        m.mission_count_send(1, 1, 5, 0)  # a count without items
        time.sleep(0.05)
        m.mission_count_send(1, 1, 4, 0)  # items out of order and beyond the count
        for seq in (3, 2, 9999, 1, 65535):
            send_item(gcs, items[seq % 6], seq=seq)
        for seq, mt in ((500, 0), (65535, 0), (0, 1), (0, 2), (3, 255)):  # requests for missing items
            m.mission_request_int_send(1, 1, seq, mt)
            m.mission_request_send(1, 1, seq, mt)
        m.mission_count_send(1, 1, 6, 0)  # a partial upload, then silence
        for seq in range(3):
            send_item(gcs, items[seq])
        m.mission_count_send(1, 1, 3, 0)  # an item with NaN and infinite numbers in it
        send_item(gcs, items[0])
        send_item(gcs, items[1], p1=math.nan, p2=math.inf, z=-math.inf)
        for mt in (0, 1, 2, 255):
            m.mission_count_send(1, 1, 65535, mt)
            m.mission_ack_send(1, 1, 0, mt)  # acks nobody asked for
        m.mission_set_current_send(1, 1, 65535)
        m.mission_write_partial_list_send(1, 1, 2, 1, 0)  # end before start
        m.mission_write_partial_list_send(1, 1, 0, 999, 0)
        time.sleep(2.5)  # the uploads left hanging time out
        holds(app, th, gcs, before, param_file)
        # a clear during an upload: either it cancels the upload and clears (ArduPilot since
        # 4.5: cancel_upload, then clear_all_items) or it is refused and the upload goes on
        # (ArduPilot before); never a mix of the two missions
        m.mission_count_send(1, 1, 5, 0)
        send_item(gcs, items[0])
        send_item(gcs, items[1])
        m.mission_clear_all_send(1, 1, 0)
        time.sleep(0.2)
        for seq in (2, 3, 4):
            send_item(gcs, items[seq])
        time.sleep(2.5)
        assert th.is_alive()
        got = [(i.seq, i.x, i.y) for i in app.items[1:]]  # item 0 is always the vehicle's home
        assert got in ([], [(i.seq, i.x, i.y) for i in items[1:5]]), got
        # and the protocol still works: the reference mission goes back
        ref = wp_items(4)
        ack = upload(gcs, ref)
        assert ack is not None and ack.type == 0
        holds(app, th, gcs, before, param_file)
