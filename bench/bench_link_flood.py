"""The control loop under link floods, and MISSION_START of a long mission (issue 11).

The companion on simulated hardware runs its 100 Hz loop (``Companion.run``) in this
process, listening on loopback UDP; a ground station (heartbeats, telemetry arrival times)
and a flooder run in their own processes so that they do not share this interpreter. Three
cases, each reporting the control tick period (mean, p99, max, from the wall time of each
period's start) and the longest pause of the telemetry the ground station receives:

    msgs     5,000 valid MAVLink 2 messages a second (parameter and mission requests,
             commands, heartbeats, PARAM_REQUEST_LIST among them) from a second station
    big      100 datagrams of 65,000 bytes a second
    mission  a 500-item mission of distinct circles uploaded, armed, MISSION_START timed to
             its COMMAND_ACK, then the loop watched while the tables are built

Targets: tick period p99 < 12 ms, telemetry pause < 0.5 s, MISSION_START answered < 100 ms.
Also printed: the CPU time of the loop's own tick, poll and table work per call (what the
companion spends, whatever else loads the machine), and the longest full collection of the
interpreter's garbage collector during the case. The period figures depend on what else
runs: the 'none' case (no flood) is the baseline of the same moment.

    python bench/bench_link_flood.py [--seconds 10] [--case msgs big mission]
"""

from __future__ import annotations

import argparse
import gc
import math
import multiprocessing as mp
import os
import socket
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MAVLINK20", "1")

MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_MISSION_START, MAV_CMD_REQUEST_MESSAGE = 400, 300, 512


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --- the ground station (its own process) ---------------------------------------------------
#: telemetry message ids (HEARTBEAT, SYS_STATUS, ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT)
TELEMETRY_IDS = {0, 1, 30, 32, 33}
#: message ids the ground station decodes (MISSION_REQUEST_INT, MISSION_ACK, COMMAND_ACK)
DECODED_IDS = {51, 47, 77}


def gcs_main(port: int, seconds: float, mission: bool, out) -> None:
    """A light ground station: heartbeats at 1 Hz; every datagram from the vehicle is timed
    from its MAVLink 2 header alone (the vehicle also sends it the answers to the flood:
    decoding them all with pymavlink would load the machine more than the vehicle does)."""
    from pymavlink.dialects.v20 import common as ml
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(0.01)
    dest = ("127.0.0.1", port)
    mav = ml.MAVLink(None, 255, 190)
    parser = ml.MAVLink(None, 255, 190)
    parser.robust_parsing = True
    res: dict = {}
    arrivals: list[float] = []
    state = {"next_hb": 0.0}

    def send(msg) -> None:
        sock.sendto(msg.pack(mav), dest)

    def pump(t_end: float, want=None):
        """Receive until t_end; return the first decoded message ``want`` accepts."""
        while time.monotonic() < t_end:
            if time.monotonic() >= state["next_hb"]:
                send(mav.heartbeat_encode(6, 8, 0, 0, 0))
                state["next_hb"] = time.monotonic() + 1.0
            try:
                data = sock.recv(65535)
            except socket.timeout:
                continue
            if len(data) < 10 or data[0] != 0xFD or data[5] != 1:
                continue
            msgid = int.from_bytes(data[7:10], "little")
            if msgid in TELEMETRY_IDS:
                arrivals.append(time.monotonic())
            if want is not None and msgid in DECODED_IDS:
                m = parser.parse_char(data)
                parser.buf, parser.buf_index = bytearray(), 0
                if m is not None and want(m):
                    return m
        return None

    pump(time.monotonic() + 1.0)
    t_from = time.monotonic()  # telemetry pauses counted from here (the mission case: its start too)
    if mission:
        res.update(_fly_mission(send, mav, pump))
    out.put(("ready", None))
    t0 = time.monotonic()
    pump(t0 + seconds)
    a = np.array([t for t in arrivals if t >= (t_from if mission else t0)])
    res["telemetry_msgs"] = len(a)
    res["telemetry_max_gap_s"] = float(np.diff(a).max()) if len(a) > 1 else math.inf
    out.put(("done", res))


def _fly_mission(send, mav, pump) -> dict:
    from companion.params import Params
    from mission.items import circle_wall, home_item
    p = Params()
    items = [home_item(p)] + [circle_wall(k + 1, 1.0 + (k % 20) * 0.4, 1.0 + (k // 20) * 0.32,
                                          0.1 + 0.0002 * k, p) for k in range(499)]
    t0 = time.monotonic()
    send(mav.mission_count_encode(1, 1, len(items), 0))
    ack = None
    while ack is None and time.monotonic() - t0 < 60.0:
        m = pump(time.monotonic() + 2.0, lambda m: m.get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK"))
        if m is None:
            break
        if m.get_type() == "MISSION_ACK":
            ack = m
            break
        it = items[m.seq]
        send(mav.mission_item_int_encode(1, 1, it.seq, it.frame, it.command, 0, 1, it.param1, it.param2,
                                         it.param3, it.param4, it.x, it.y, it.z, 0))
    r = {"upload_s": time.monotonic() - t0, "upload_ack": None if ack is None else ack.type}
    for cmd, params, key in ((MAV_CMD_COMPONENT_ARM_DISARM, (1,), "arm"), (MAV_CMD_MISSION_START, (0, 0), "start")):
        t = time.monotonic()
        send(mav.command_long_encode(1, 1, cmd, 0, *(list(params) + [0.0] * (7 - len(params)))))
        a = pump(t + 5.0, lambda m, c=cmd: m.get_type() == "COMMAND_ACK" and m.command == c)
        r[f"{key}_ack_s"] = time.monotonic() - t
        r[f"{key}_result"] = None if a is None else a.result
    return r


# --- the flooder (its own process) ----------------------------------------------------------
def flood_main(port: int, case: str, seconds: float, rate: float, out) -> None:
    from pymavlink.dialects.v20 import common as ml
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dest = ("127.0.0.1", port)
    mav = ml.MAVLink(None, 250, 190)
    if case == "big":
        frames = [bytes(range(256)) * 253 + bytes(232)]  # 65,000 bytes
    else:
        msgs = [mav.param_request_read_encode(1, 1, b"SUCT_KS", -1),
                mav.param_request_read_encode(1, 1, b"", 3),
                mav.mission_request_list_encode(1, 1, 0),
                mav.mission_request_int_encode(1, 1, 0, 0),
                mav.command_long_encode(1, 1, MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0),
                mav.param_request_list_encode(1, 1),
                mav.heartbeat_encode(6, 8, 0, 0, 0),
                mav.system_time_encode(0, 0)]
        frames = [m.pack(mav) for m in msgs]
    out.put(("flooding", None))
    t0 = time.monotonic()
    n = 0
    while True:
        now = time.monotonic()
        if now - t0 >= seconds:
            break
        due = int((now - t0) * rate)
        while n < due:
            try:
                s.sendto(frames[n % len(frames)], dest)
            except OSError:
                pass
            n += 1
        time.sleep(0.001)
    out.put(("sent", n / (time.monotonic() - t0)))


# --- the companion (this process) -----------------------------------------------------------
def run_case(case: str, seconds: float) -> dict:
    from companion.params import Params
    from sitl.companion_sim import build_companion
    from companion import sideslip_tables
    port = free_udp_port()
    app = build_companion(Params(), f"udpin:127.0.0.1:{port}")
    busy = {"tick": _Times(), "poll": _Times(), "prep": _Times()}  # the loop's CPU time per call (s)
    app.tick = _timed(app.tick, busy["tick"])
    app.vehicle.poll = _timed(app.vehicle.poll, busy["poll"])
    work = sideslip_tables.TableBuilder.work
    sideslip_tables.TableBuilder.work = lambda self, *a, **k: _timed(work, busy["prep"])(self, *a, **k)
    th = threading.Thread(target=app.run, kwargs={"record_ticks": True}, daemon=True)
    th.start()
    ctx = mp.get_context("spawn")
    q_gcs, q_fl = ctx.Queue(), ctx.Queue()
    gcs = ctx.Process(target=gcs_main, args=(port, seconds, case == "mission", q_gcs))
    n_mission = len(app.tick_wall)
    gcs.start()
    tag, _ = q_gcs.get(timeout=120)
    fl = None
    if case in ("msgs", "big"):
        fl = ctx.Process(target=flood_main, args=(port, case, seconds, 5000.0 if case == "msgs" else 100.0, q_fl))
        fl.start()
        q_fl.get(timeout=30)
    n0 = n_mission if case == "mission" else len(app.tick_wall)
    pauses: list[float] = []
    gc_t = [0.0]

    def on_gc(phase, info):  # the interpreter's cycle collector stops every thread meanwhile
        if phase == "start":
            gc_t[0] = time.perf_counter()
        elif info["generation"] == 2:
            pauses.append(time.perf_counter() - gc_t[0])
    gc.callbacks.append(on_gc)
    tag, res = q_gcs.get(timeout=seconds + 60)
    gc.callbacks.remove(on_gc)
    res["gc2"] = (len(pauses), max(pauses, default=0.0))
    ticks = np.diff(np.array(app.tick_wall[n0:]))
    if fl is not None:
        res["sent_per_s"] = q_fl.get(timeout=30)[1]
        fl.join(10)
    gcs.join(10)
    budget = getattr(app.vehicle, "rx_budget", None)
    pending = getattr(app.core.drivable, "pending", None)
    res.update(ticks=len(ticks), period_mean_ms=ticks.mean() * 1e3, period_p99_ms=np.percentile(ticks, 99) * 1e3,
               period_max_ms=ticks.max() * 1e3, rx=app.vehicle.stats["rx"],
               budget=dict(budget.stats) if budget else None,
               tables=dict(pending.stats) if pending else None)
    for k, v in busy.items():
        a, w = np.array(v[-20000:]) * 1e3, np.array(getattr(v, "wall", [])[-20000:]) * 1e3
        res[f"{k}_ms"] = (len(a), np.percentile(a, 99) if len(a) else 0.0, a.max() if len(a) else 0.0,
                          w.max() if len(w) else 0.0)
    app.stop()
    th.join(5)
    app.close()
    sideslip_tables.TableBuilder.work = work
    return res


class _Times(list):
    wall: list


def _timed(f, out: list):
    """f, recording the CPU time of the loop's thread in each call (preemption by other
    processes on a loaded machine left out: what the loop itself spends)."""
    def g(*a, **k):
        t, w = time.thread_time(), time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            out.append(time.thread_time() - t)
            wall.append(time.perf_counter() - w)
    wall = out.wall = []  # and the wall time (preemption included)
    return g


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--case", nargs="+", default=["msgs", "big", "mission"], choices=["none", "msgs", "big", "mission"])
    a = ap.parse_args()
    print(f"nproc {os.cpu_count()}, load average {os.getloadavg()[0]:.1f} (1 min), {a.seconds:g} s a case")
    for case in a.case:
        r = run_case(case, a.seconds)
        line = (f"{case:8s} tick period mean {r['period_mean_ms']:.2f} ms, p99 {r['period_p99_ms']:.2f} ms, "
                f"max {r['period_max_ms']:.1f} ms over {r['ticks']} ticks; telemetry max pause "
                f"{r['telemetry_max_gap_s'] * 1e3:.0f} ms ({r['telemetry_msgs']} msgs)")
        if "sent_per_s" in r:
            line += f"; sent {r['sent_per_s']:.0f}/s, handled {r['rx']}"
        if "start_ack_s" in r:
            line += (f"; upload {r['upload_s']:.2f} s (ack {r['upload_ack']}), arm {r['arm_result']}, "
                     f"MISSION_START answered in {r['start_ack_s'] * 1e3:.1f} ms (result {r['start_result']})")
        print(line)
        print("         CPU time per call p99/max (ms): " + ", ".join(
            f"{k} {r[k + '_ms'][1]:.2f}/{r[k + '_ms'][2]:.1f} (wall max {r[k + '_ms'][3]:.0f}, {r[k + '_ms'][0]} calls)"
            for k in ("tick", "poll", "prep")))
        print(f"         budget {r['budget']}, tables {r['tables']}, full collections "
              f"{r['gc2'][0]} (longest {r['gc2'][1] * 1e3:.0f} ms)")


if __name__ == "__main__":
    main()
