"""A log download while the control loop runs (issue 13, item 7): throughput, and the tick
period during the download against the same loop idle just before.

The companion on simulated hardware runs its real-time 100 Hz loop (``Companion.run``,
speedup 1) in this process, listening on loopback UDP, with a finished log of a simulated
run beside the one it writes. A ground station in its own process (so as not to share this
interpreter) downloads that log with the MAVLink log protocol, as one of:

    mavproxy  one LOG_REQUEST_DATA(0, 0xFFFFFFFF); after 0.7 s of silence the missing bins
              are asked again (MAVProxy 1.8.75's mavproxy_log.py)
    qgc       46,080-byte chunks (512 bins of 90 bytes) one after the other; after 0.5 s of
              silence the first gap of the chunk is asked again (QGroundControl's
              LogDownloadController)

and checks the bytes against the file (SHA-256). Printed: throughput (kB/s, 1 kB = 1000
bytes, as MAVProxy prints it), retries, and the tick period (mean, p99, max) during the
download and in the idle seconds before it, with the loop's CPU time per poll call.

    python bench/bench_log_download.py [--ticks 20000] [--style mavproxy qgc] [--rate N]
"""

from __future__ import annotations

import argparse
import hashlib
import multiprocessing as mp
import os
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MAVLINK20", "1")

DATA_LEN, QGC_BINS = 90, 512


# --- the ground station (its own process) ---------------------------------------------------
class Station:
    def __init__(self, port: int) -> None:
        from pymavlink.dialects.v20 import common as ml
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.settimeout(0.01)
        self.dest = ("127.0.0.1", port)
        self.mav = ml.MAVLink(None, 255, 190)
        self.parser = ml.MAVLink(None, 255, 190)
        self.parser.robust_parsing = True
        self.next_hb = 0.0

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.dest)

    def recv(self, types: set[str]):
        """The next message of one of types (None after 10 ms without one); heartbeats at 1 Hz."""
        if time.monotonic() >= self.next_hb:
            self.send(self.mav.heartbeat_encode(6, 8, 0, 0, 0))
            self.next_hb = time.monotonic() + 1.0
        try:
            data = self.sock.recv(65535)
        except socket.timeout:
            return None
        for m in self.parser.parse_buffer(data) or ():
            if m.get_type() in types:
                return m
        return None


def gcs_main(port: int, log_id: int, style: str, out) -> None:
    st = Station(port)
    t_end = time.monotonic() + 10
    while time.monotonic() < t_end and st.recv({"HEARTBEAT"}) is None:
        pass
    st.send(st.mav.log_request_list_encode(1, 1, 0, 0xFFFF))
    entry = None
    while entry is None and time.monotonic() < t_end:
        m = st.recv({"LOG_ENTRY"})
        if m is not None and m.id == log_id:
            entry = m
    out.put(("ready", None))
    time.sleep(2.0)  # the vehicle's idle baseline
    size = entry.size
    buf, got = bytearray(size), set()
    t0 = time.monotonic()
    retries = (_mavproxy if style == "mavproxy" else _qgc)(st, log_id, size, buf, got)
    t1 = time.monotonic()
    st.send(st.mav.log_request_end_encode(1, 1))
    out.put(("done", {"t0": t0, "t1": t1, "size": size, "retries": retries, "complete": len(got),
                      "sha256": hashlib.sha256(bytes(buf)).hexdigest()}))


def _store(m, buf, got) -> None:
    buf[m.ofs:m.ofs + m.count] = bytes(m.data[:m.count])
    if m.count:
        got.add(m.ofs // DATA_LEN)


def _receive(st: Station, buf, got, done, silence_s: float, ask_again) -> int:
    """LOG_DATA until done(); after silence_s without one, ask_again() (it returns how many
    requests it sent). Returns the requests sent again."""
    last, retries = time.monotonic(), 0
    while not done() and retries < 200:
        m = st.recv({"LOG_DATA"})
        if m is not None:
            _store(m, buf, got)
            last = time.monotonic()
        elif time.monotonic() - last > silence_s:
            last = time.monotonic()
            retries += ask_again()
    return retries


def _mavproxy(st: Station, log_id: int, size: int, buf, got) -> int:
    bins = (size + DATA_LEN - 1) // DATA_LEN

    def ask_again() -> int:  # up to 20 missing bins (mavproxy_log.py handle_log_data_missing)
        missing = sorted(set(range(bins)) - got)[:20]
        for b in missing:
            st.send(st.mav.log_request_data_encode(1, 1, log_id, b * DATA_LEN, DATA_LEN))
        return len(missing)
    st.send(st.mav.log_request_data_encode(1, 1, log_id, 0, 0xFFFFFFFF))
    return _receive(st, buf, got, lambda: len(got) >= bins, 0.7, ask_again)


def _qgc(st: Station, log_id: int, size: int, buf, got) -> int:
    chunk_bytes = QGC_BINS * DATA_LEN
    retries = 0
    for c in range((size + chunk_bytes - 1) // chunk_bytes):
        lo = c * chunk_bytes
        n_bins = min(QGC_BINS, (size - lo + DATA_LEN - 1) // DATA_LEN)  # chunkBins()
        want = set(range(lo // DATA_LEN, lo // DATA_LEN + n_bins))

        def ask_again(want=want) -> int:  # the first gap of the chunk (_findMissingData)
            gap = sorted(want - got)
            end = gap[0]
            while end + 1 in want and end + 1 not in got:
                end += 1
            st.send(st.mav.log_request_data_encode(1, 1, log_id, gap[0] * DATA_LEN, (end + 1 - gap[0]) * DATA_LEN))
            return 1
        st.send(st.mav.log_request_data_encode(1, 1, log_id, lo, n_bins * DATA_LEN))
        retries += _receive(st, buf, got, lambda want=want: want <= got, 0.5, ask_again)
    return retries


# --- the companion (this process) -----------------------------------------------------------
def make_old_log(path: Path, ticks: int) -> int:
    from companion.params import Params
    from sitl.companion_sim import build_companion
    app = build_companion(Params(), None, mcap=path)
    for _ in range(ticks):
        app.tick()
    app.close()
    return path.stat().st_size


def run(style: str, ticks: int) -> dict:
    from companion.params import Params
    from sitl.companion_sim import build_companion
    from sitl.mission_job import free_udp_port
    with tempfile.TemporaryDirectory() as d:
        old = Path(d) / "companion-20260101T000000Z.mcap"
        make_old_log(old, ticks)
        digest = hashlib.sha256(old.read_bytes()).hexdigest()
        port = free_udp_port()
        app = build_companion(Params(), f"udpin:127.0.0.1:{port}", mcap=Path(d) / "companion-now.mcap")
        poll_cpu: list[tuple[float, float]] = []  # (monotonic time, CPU time of the call)
        poll = app.vehicle.poll

        def timed_poll(*a, **k):
            t = time.thread_time()
            try:
                return poll(*a, **k)
            finally:
                poll_cpu.append((time.monotonic(), time.thread_time() - t))
        app.vehicle.poll = timed_poll
        th = threading.Thread(target=app.run, kwargs={"record_ticks": True}, daemon=True)
        th.start()
        ctx = mp.get_context("spawn")
        q = ctx.Queue()
        gcs = ctx.Process(target=gcs_main, args=(port, 1, style, q))
        gcs.start()
        q.get(timeout=60)
        t_ready = time.monotonic()
        _, res = q.get(timeout=600)
        gcs.join(10)
        app.stop()
        th.join(5)
        stats = dict(app.vehicle.logs.stats)
        app.close()
    wall = np.array(app.tick_wall)
    idle = np.diff(wall[(wall >= t_ready + 0.2) & (wall < res["t0"])])
    during = np.diff(wall[(wall >= res["t0"]) & (wall < res["t1"])])
    res.update(identical=res["sha256"] == digest, stats=stats)
    pc = np.array(poll_cpu)
    for name, a, lo, hi in (("idle", idle, t_ready + 0.2, res["t0"]), ("during", during, res["t0"], res["t1"])):
        cpu = pc[(pc[:, 0] >= lo) & (pc[:, 0] < hi), 1] * 1e3
        res[name] = (len(a), a.mean() * 1e3, np.percentile(a, 99) * 1e3, a.max() * 1e3,
                     np.percentile(cpu, 99), cpu.max())
    return res


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ticks", type=int, default=20000, help="control ticks of the simulated run logged")
    ap.add_argument("--style", nargs="+", default=["mavproxy", "qgc"], choices=["mavproxy", "qgc"])
    ap.add_argument("--rate", type=float, help="override log_protocol.TX_PER_S (messages/s)")
    a = ap.parse_args()
    if a.rate:
        from companion.mavlink import log_protocol
        log_protocol.TX_PER_S = a.rate
    from companion.mavlink.log_protocol import TX_BURST, TX_PER_S
    print(f"nproc {os.cpu_count()}, load average {os.getloadavg()[0]:.1f} (1 min); "
          f"budget {TX_PER_S:.0f} messages/s, burst {TX_BURST:.0f}")
    for style in a.style:
        r = run(style, a.ticks)
        dt = r["t1"] - r["t0"]
        print(f"{style:8s} {r['size']} bytes in {dt:.2f} s: {r['size'] / dt / 1e3:.1f} kB/s, "
              f"{r['retries']} retries, identical {r['identical']}; LOG_DATA sent {r['stats']['data']}")
        for name in ("idle", "during"):
            n, mean, p99, mx, cpu99, cpumax = r[name]
            print(f"         {name:6s} tick period mean {mean:.2f} ms, p99 {p99:.2f} ms, max {mx:.1f} ms "
                  f"({n} ticks); poll CPU per call p99 {cpu99:.2f} ms, max {cpumax:.1f} ms")


if __name__ == "__main__":
    main()
