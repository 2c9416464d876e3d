"""Side-by-side speed of ``sitl run`` at two revisions of this repository, on one machine.

    python bench/bench_core_speed.py [--base REV] [--scenario paper_circle] [--rounds 5]
        [--set name=value ...]

The scenario (default: FLCT on the truth, the paper's circle) is flown by each revision in
its own fresh process, the two alternating round by round so a machine's drift affects both
alike; REV is checked out into a temporary git worktree. Reported: each side's median wall
time of the flight loop (RunResult.metrics wall_time_s: the same ticks on both sides), its
real-time factor, and the ratio. The first run of each process compiles the plant (numba
caches it on disk) and builds the drivable reference's tables: one warm-up flight per
process is not timed.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
from sitl.scenario import load
from sitl.runner import run
s = load(sys.argv[2])
p = s.make_params().with_assignments(json.loads(sys.argv[3]))
run(s, p, keep_series=False)  # warm-up: numba, tables
m = run(s, p, keep_series=False).metrics
print(json.dumps({"wall_s": m["wall_time_s"], "sim_s": m["sim_time_s"], "settling_s": m["settling_time_s"]}))
"""


def flight(tree: Path, scenario: str, sets: list[str]) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, str(tree), scenario, json.dumps(sets)],
                         cwd=tree, capture_output=True, text=True, check=True, timeout=600)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="HEAD", help="the revision to compare the working tree with")
    ap.add_argument("--scenario", default="paper_circle")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--set", dest="sets", action="append", default=["estimator=truth", "controller=flct"])
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), a.base],
                       check=True, capture_output=True)
        try:
            times: dict[str, list[dict]] = {"base": [], "tree": []}
            for k in range(a.rounds):
                for side, tree in (("base", base), ("tree", ROOT)) if k % 2 == 0 else \
                        (("tree", ROOT), ("base", base)):
                    times[side].append(flight(tree, a.scenario, a.sets))
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)],
                           capture_output=True)
    med = {s: statistics.median(r["wall_s"] for r in rs) for s, rs in times.items()}
    sim = times["tree"][0]["sim_s"]
    print(f"{a.scenario} {' '.join(a.sets)}: {a.rounds} rounds, sim time {sim:.1f} s")
    for side, label in (("base", a.base), ("tree", "working tree")):
        r = times[side][0]
        print(f"  {label:14s} median {med[side]:.3f} s wall ({sim / med[side]:.0f}x real time), "
              f"settling {r['settling_s']} s")
    print(f"  working tree / base wall time: {med['tree'] / med['base']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
