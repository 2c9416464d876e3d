"""MAVLink figures: 200-item mission upload over loopback, telemetry rates against their
configured values, control-loop period jitter at 100 Hz while telemetry streams.

    python bench/bench_mavlink.py [--seconds 5]
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from mavlink_support import Gcs, free_udp_port  # noqa: E402
from test_mission_protocol import upload, wp_items  # noqa: E402

from companion.params import Params  # noqa: E402
from sitl.companion_sim import build_companion  # noqa: E402

RATES = {"ATTITUDE": "tel_attitude_hz", "LOCAL_POSITION_NED": "tel_position_hz",
         "GLOBAL_POSITION_INT": "tel_position_hz", "SYS_STATUS": "tel_status_hz",
         "SCALED_PRESSURE": "tel_pressure_hz", "MISSION_CURRENT": "tel_mission_hz"}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=5.0)
    a = ap.parse_args()
    p = Params(tel_attitude_hz=50.0, tel_position_hz=20.0)
    port = free_udp_port()
    app = build_companion(p, f"udpin:127.0.0.1:{port}")
    th = threading.Thread(target=app.run, kwargs={"record_ticks": True}, daemon=True)
    th.start()
    gcs = Gcs(port)
    gcs.connect()
    ups = []
    for _ in range(5):
        t0 = time.perf_counter()
        ack = upload(gcs, wp_items(200))
        ups.append(time.perf_counter() - t0)
        assert ack.type == 0
    print(f"200-item upload: median {np.median(ups) * 1e3:.0f} ms, max {max(ups) * 1e3:.0f} ms")
    gcs.drain(0.5)
    counts = {k: 0 for k in RATES}
    n0 = len(app.tick_wall)
    t0 = time.monotonic()
    while time.monotonic() - t0 < a.seconds:
        m = gcs.conn.recv_match(blocking=True, timeout=0.05)
        if m is not None and m.get_type() in counts:
            counts[m.get_type()] += 1
        if time.monotonic() - gcs._last_hb > 0.5:
            gcs.heartbeat()
    dt = time.monotonic() - t0
    for k, n in counts.items():
        want = getattr(p, RATES[k])
        print(f"{k:20s} {n / dt:6.2f} Hz  (configured {want:g} Hz, {100 * (n / dt / want - 1):+.1f}%)")
    ticks = np.diff(np.array(app.tick_wall[n0:]))
    jit = np.abs(ticks - 1.0 / p.ctrl_rate_hz)
    print(f"loop period {ticks.mean() * 1e3:.3f} ms mean, jitter p99 {np.percentile(jit, 99) * 1e3:.3f} ms, "
          f"max {jit.max() * 1e3:.3f} ms over {len(ticks)} ticks")
    app.stop()
    th.join(5)
    app.close()
    gcs.close()


if __name__ == "__main__":
    main()
