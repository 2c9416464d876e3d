"""Process-separated lockstep speed: simulated seconds per wall second of SITL in its own process
(sitl/sitl_process.py) and the companion's control stack behind companion/hw_hil.py.

    .venv/bin/python bench/bench_lockstep.py [--scenarios paper_straight paper_circle] [--repeat 3]

For each scenario and estimator (truth, ekf) and each lockstep spin (the default, and 0 = always
sleep in select), prints the median speed-up over --repeat runs, the in-process runner's for
the same run, and the largest metric difference between the two paths (it should be ~1e-7:
the float32 of the truth the metrics are computed on). Goal: at least 20x at maximum speed.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import companion.hw_hil as hw_hil  # noqa: E402
from sitl.lockstep_check import compare, run_lockstep, start_sitl  # noqa: E402
from sitl.runner import run  # noqa: E402
from sitl.scenario import load  # noqa: E402


def lockstep(name: str, sets: list[str], spin_us: float | None) -> dict:
    scn = load(name)
    p = scn.make_params().with_assignments(sets)
    extra = [] if spin_us is None else ["--spin-us", str(spin_us)]
    proc, port = start_sitl(name, sets, extra=extra)
    default = hw_hil.default_spin_s
    if spin_us is not None:
        hw_hil.default_spin_s = lambda: spin_us * 1e-6  # the companion side waits the same way
    try:
        m = run_lockstep(scn, p, port)
        proc.wait(10)
    finally:
        hw_hil.default_spin_s = default
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    return m


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["paper_straight", "paper_circle"])
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    print(f"default spin {hw_hil.default_spin_s() * 1e6:.0f} us")
    print(f"{'scenario':16s} {'estimator':9s} {'spin':>8s} {'lockstep':>9s} {'in-process':>11s} {'max diff':>9s}")
    for name in a.scenarios:
        for est in ("truth", "ekf"):
            sets = [f"estimator={est}"]
            ref = run(load(name), load(name).make_params().with_assignments(sets), keep_series=False).metrics
            for spin in (None, 0.0):
                ms = [lockstep(name, sets, spin) for _ in range(a.repeat)]
                speed = statistics.median(m["speedup"] for m in ms)
                diff = max(compare(ref, m) for m in ms)
                label = "default" if spin is None else f"{spin:g} us"
                print(f"{name:16s} {est:9s} {label:>8s} {speed:8.1f}x {ref['speedup']:10.0f}x {diff:9.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
