"""Run a scenario through the process-separated lockstep (sitl/sitl_process.py + companion/hw_hil.py)
with the companion's control stack, and compare with the in-process runner (sitl/runner.py).

    python -m sitl.lockstep_check [SCENARIO ...] [--set name=value ...] [--seed N]

The driver mirrors sitl/runner.py's tick exactly (the same controllers, drivable reference,
suction controller and metric definitions), with the plant, sensors and their seed in the
other process; the estimator runs here, in hw_hil, as aboard. It prints both metric sets, the
largest difference and the lockstep speed-up (sim time / wall time of the lockstep part).
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import time
from typing import Any

import numpy as np

from companion.hw_hil import HilHardware
from companion.model import RobotModel
from companion.params import Params
from companion.suction import SuctionController
from companion.trajectory import DrivableReference, make_controller, tracking_errors
from sitl.metrics import tracking_metrics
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
    """The runner's tick against HilHardware; returns tracking metrics (+ sim/wall time)."""
    model = RobotModel(p)
    ctrl = make_controller(p, model)
    suction = SuctionController(p, model)
    drivable = DrivableReference(model, vy_is_measured=p.estimator == "truth")  # as sitl/runner.py
    drivable.prepare(scenario.trajectory)  # tables and crab angles before the timed loop
    ctrl_dt = 1.0 / p.ctrl_rate_hz
    n_ticks = int(math.floor(scenario.duration_s / ctrl_dt + 1e-9))
    init = scenario.initial
    sp0, _ = suction.setpoint(init.psi_rad)
    sp0 = min(sp0, 0.99 * p.fan_k_pa_per_rpm2 * p.fan_max_rpm ** 2 / (1.0 + p.leak_amp))
    hw = HilHardware(p, ("127.0.0.1", port))
    use_ekf = p.estimator == "ekf"
    ts, eys, epsis = [], [], []
    wall0 = time.perf_counter()
    try:
        for _ in range(n_ticks):
            s = hw.read()
            tr, est = hw.truth, s.estimate
            t = tr.t_s
            if use_ekf:
                dp_meas = hw.gauge_pa if math.isfinite(hw.gauge_pa) else sp0
            else:
                dp_meas = tr.dp_pa
            ref = drivable(scenario.trajectory.at(t), est)
            cmd, _err = ctrl.update(est, ref, dp_meas)
            fan = suction.update(t, est.psi_rad, dp_meas, cmd, ctrl.last_accel_demand, est.v_mps,
                                 ref.psi_dot_rps != 0.0)
            _ex, ey, epsi = tracking_errors(tr, ref)
            ts.append(t); eys.append(ey); epsis.append(epsi)
            hw.write(cmd, fan.fan_rpm)
            hw.step(ctrl_dt)
            if hw.lost or hw.events:
                break
        wall = time.perf_counter() - wall0
        sim = hw.truth.t_s
    finally:
        hw.close()
    m = tracking_metrics(np.array(ts), np.array(eys), np.array(epsis))
    m.update(sim_time_s=sim, wall_time_s=wall, speedup=sim / wall, lost=hw.lost, events=list(hw.events),
             ticks=len(ts))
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
