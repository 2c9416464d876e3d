"""The long fuzz of the vehicle's MAVLink link (issue 11, part 9; the suite's short one is
tests/test_fuzz_link.py, whose frame generators this uses).

The companion on simulated hardware runs its loop in this process, listening on loopback
UDP, with a mission stored and its parameters persisted; COUNT fuzz datagrams (random bytes,
a valid-CRC message of every common and ardupilotmega message with NaN, infinities and
extremes, MAVLink 1 frames, truncated, oversized and run-together frames, in turn) go out of
the ground station's socket, then PARAM_SET of every exposed parameter to NaN, infinities
and beyond its range. Every CHECK_EVERY datagrams and at the end: the loop alive, a
PARAM_REQUEST_READ and a COMMAND_LONG answered, the stored mission, the parameters (in
memory and on file) unchanged, the robot on the wall. Reported: datagrams and bytes sent by
kind, the send rate, the control loop's period while it ran (mean, p99, max) and the answer
latency after the fuzz.

    python bench/fuzz_link.py [--count 100000] [--seed 1] [--rate 2000] [--check-every 20000]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
from test_fuzz_link import answers, frames, fuzz_target, holds, param_set_frames  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--count", type=int, default=100_000, help="fuzz datagrams (default 100000)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rate", type=float, default=2000.0, help="datagrams per second sent (default 2000)")
    ap.add_argument("--check-every", type=int, default=20_000, help="check the invariants every N datagrams")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        pfile = Path(tmp) / "params.json"
        with fuzz_target(pfile, record_ticks=True) as (app, th, gcs, before):
            kinds, sizes = Counter(), Counter()
            t0 = time.monotonic()
            n_tick0 = len(app.tick_wall)
            period = 20 / args.rate
            next_t = t0
            for i, (kind, data) in enumerate(frames(args.seed, args.count), 1):
                gcs.conn.write(data)
                kinds[kind] += 1
                sizes[kind] += len(data)
                if i % 20 == 0:
                    while gcs.conn.recv_match(blocking=False) is not None:
                        pass
                    next_t += period
                    time.sleep(max(0.0, next_t - time.monotonic()))
                if i % args.check_every == 0:
                    holds(app, th, gcs, before, pfile)
                    print(f"  {i} datagrams: alive, answering, mission and parameters unchanged", flush=True)
                    next_t = time.monotonic()
            for data in param_set_frames(args.seed):
                gcs.conn.write(data)
                kinds["param_set"] += 1
                sizes["param_set"] += len(data)
                time.sleep(1.0 / args.rate)
            t_sent = time.monotonic() - t0
            t_ans = time.monotonic()
            answers(gcs)
            t_ans = time.monotonic() - t_ans
            holds(app, th, gcs, before, pfile)
            ticks = np.diff(np.array(app.tick_wall[n_tick0:]))
    total = sum(kinds.values())
    print(f"fuzz seed {args.seed}: {total} datagrams, {sum(sizes.values()) / 1e6:.1f} MB in {t_sent:.1f} s "
          f"({total / t_sent:.0f}/s)")
    for k in sorted(kinds):
        print(f"  {k:10s} {kinds[k]:7d} datagrams {sizes[k] / 1e6:8.2f} MB")
    if ticks.size:
        print(f"control loop while fuzzed: {ticks.size} periods, mean {1e3 * ticks.mean():.2f} ms, "
              f"p99 {1e3 * np.percentile(ticks, 99):.2f} ms, max {1e3 * ticks.max():.1f} ms")
    else:
        print("control loop periods not recorded (Companion.tick_wall empty)")
    print(f"after the fuzz: PARAM_VALUE and COMMAND_ACK in {t_ans:.2f} s; alive, mission and parameters "
          "unchanged, on the wall")
    return 0


if __name__ == "__main__":
    sys.exit(main())
