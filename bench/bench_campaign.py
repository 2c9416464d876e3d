"""A campaign's throughput against one run's speed alone.

    python bench/bench_campaign.py [SPEC] [--alone N] [--slice N] [--workers W]

1. ``--alone N``: N runs of the spec, spread over it, flown one after the other in this
   process (warmed up first): one run's speed alone, simulated s per wall s.
2. ``--slice N``: N runs (the same spread) as a campaign on a LocalCluster of W workers:
   its throughput in simulated robot-seconds per wall-second, against W x the speed alone.
Prints the load average beside the figures: on a shared machine they move with it.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

from sitl import campaign_spec
from sitl.campaign_exec import execute
from sitl.campaign_run import run_one, warm_up


def spread(runs, n):
    return runs if n >= len(runs) else [runs[k * len(runs) // n] for k in range(n)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("spec", nargs="?", default=str(campaign_spec.SHIPPED_DIR / "robustness.toml"))
    ap.add_argument("--alone", type=int, default=4)
    ap.add_argument("--slice", type=int, default=0)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    args = ap.parse_args()
    runs = campaign_spec.expand(campaign_spec.load(args.spec))
    print(f"nproc {os.cpu_count()}, load average {os.getloadavg()}")
    alone = None
    if args.alone:
        warm_up()
        t0 = time.perf_counter()
        sim = sum(run_one(r)["sim_time_s"] or 0.0 for r in spread(runs, args.alone))
        wall = time.perf_counter() - t0
        alone = sim / wall
        print(f"alone: {args.alone} runs, {sim:.0f} simulated s in {wall:.1f} s: {alone:.1f}x real time")
    if args.slice:
        with tempfile.TemporaryDirectory() as d:
            s = execute(spread(runs, args.slice), os.path.join(d, "r.parquet"), workers=args.workers,
                        progress=False)
        print("\n".join(s.lines()))
        if alone:
            print(f"throughput {s.throughput:.1f} robot-s/wall-s = {s.throughput / (s.workers * alone):.0%} "
                  f"of {s.workers} workers x {alone:.1f} (alone)")
    print(f"load average {os.getloadavg()}")


if __name__ == "__main__":
    main()
