"""Fly a scenario through the process-separated lockstep (sitl/sitl_process.py + companion/hw_hil.py)
and compare with the in-process run (sitl/runner.py).

    python -m sitl.lockstep_check [SCENARIO ...] [--set name=value ...] [--seed N]

Both sides fly the same vehicle (companion/app.py: modes, failsafes, control core) through
the same flight loop (sitl.runner.fly); here the plant, sensors and their seed are in the
other process and the estimator runs in this one, in hw_hil, as aboard. It prints both
metric sets, the largest difference and the lockstep speed-up (sim time / wall time).
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import time
from typing import Any

from companion.app import Companion
from companion.hw_hil import HilHardware
from companion.mavlink.params_protocol import ParamStore
from companion.params import Params
from sitl.metrics import tracking_metrics
from sitl.runner import fly
from sitl.scenario import Scenario, load

COMPARED = ("settling_time_s", "lateral_rms_tail_m", "heading_rms_tail_deg", "overshoot_m",
            "lateral_rms_m", "lateral_max_m", "heading_rms_deg")


def start_sitl(scenario: str | None, params_sets: list[str], *, port: int = 0, speedup: str = "max",
               log: str | None = None, timeout_s: float = 2.0, extra: list[str] = ()) -> tuple[subprocess.Popen, int]:
    """Start ``python -m sitl.sitl_process`` and return (process, port) once it listens."""
    cmd = [sys.executable, "-m", "sitl.sitl_process", *(["--scenario", scenario] if scenario else []),
           "--port", str(port), "--speedup", speedup, "--timeout", str(timeout_s), "--connect-timeout", "20", *extra]
    for s in params_sets:
        cmd += ["--set", s]
    if log:
        cmd += ["--log", log]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:  # bounded: the first line says where it listens
        line = proc.stderr.readline()
        if not line:
            break
        if "listening on" in line:
            return proc, int(line.rsplit(":", 1)[1])
    proc.kill()
    proc.wait(5)
    raise RuntimeError(f"sitl did not start: {' '.join(cmd)}")


def run_lockstep(scenario: Scenario, p: Params, port: int) -> dict[str, Any]:
    """The flight loop against HilHardware; returns tracking metrics (+ sim/wall time)."""
    hw = HilHardware(p, ("127.0.0.1", port))
    try:
        app = Companion(ParamStore(p, None), hw, None)
        f = fly(app, hw, scenario)
        sim = hw.truth.t_s
    finally:
        hw.close()
    s = f.series.arrays()
    m = tracking_metrics(s["t_s"], s["ey_m"], s["epsi_rad"])
    m.update(sim_time_s=sim, wall_time_s=f.wall_s, speedup=sim / f.wall_s, lost=hw.lost,
             events=list(hw.events), ticks=len(s["t_s"]))
    return m


def compare(a: dict, b: dict) -> float:
    """Largest absolute difference over the compared metrics (inf if one is None and not the other)."""
    worst = 0.0
    for k in COMPARED:
        x, y = a.get(k), b.get(k)
        if x is None or y is None:
            if x is not y:
                return math.inf
            continue
        worst = max(worst, abs(x - y))
    return worst


def check(name: str, sets: list[str]) -> tuple[dict, dict]:
    from sitl.runner import run
    scn = load(name)
    p = scn.make_params().with_assignments(sets)
    ref = run(scn, p, keep_series=False).metrics
    proc, port = start_sitl(name, sets)
    try:
        got = run_lockstep(scn, p, port)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    return ref, got


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=["paper_straight"])
    ap.add_argument("--set", dest="sets", action="append", default=[])
    a = ap.parse_args(argv)
    for name in a.scenarios:
        ref, got = check(name, a.sets)
        print(f"{name}: in-process {ref['speedup']:.0f}x, lockstep {got['speedup']:.1f}x real time, "
              f"max metric difference {compare(ref, got):.2e}")
        for k in COMPARED:
            print(f"  {k:22s} {ref.get(k)!s:>24} {got.get(k)!s:>24}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
