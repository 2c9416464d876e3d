"""Benchmark: the companion's whole 100 Hz control tick on the estimate.

    .venv/bin/python bench/bench_control_tick.py [SCENARIO ...] [--controller flct|pid] [--repeat N]

One tick is what the companion computer does every 10 ms once the sensor records of the
tick have arrived: estimator (update() of each record, predict(), estimate()), drivable
reference, trajectory controller, suction controller. The plant and the sensor models run
outside the timed region (they are the world, not the companion). Prints p50, p99 and max
per tick and the split by part (each part timed on its own in the same loop), against the
budget of 10 ms.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.model import RobotModel  # noqa: E402
from companion.suction import SuctionController  # noqa: E402
from companion.drivable import DrivableReference  # noqa: E402
from companion.trajectory import make_controller  # noqa: E402
from estimator.ekf import Estimator  # noqa: E402
from sitl import scenario  # noqa: E402
from sitl.plant import Plant  # noqa: E402
from sitl.sensors import SensorSuite  # noqa: E402


def ticks(name: str, controller: str) -> dict[str, np.ndarray]:
    scn = scenario.load(name)
    p = scn.make_params().replace(controller=controller, estimator="ekf")
    model = RobotModel(p)
    ctrl = make_controller(p, model)
    suction = SuctionController(p, model)
    substeps = max(1, int(round(p.plant_rate_hz / p.ctrl_rate_hz)))
    n = int(math.floor(scn.duration_s * p.ctrl_rate_hz + 1e-9))
    init = scn.initial
    sp0, _ = suction.setpoint(init.psi_rad)
    sp0 = min(sp0, 0.99 * p.fan_k_pa_per_rpm2 * p.fan_max_rpm ** 2 / (1.0 + p.leak_amp))
    plant = Plant.steady(p, sp0, init.x_m, init.y_m, init.psi_rad)
    drivable = DrivableReference(model)
    drivable.prepare(scn.trajectory)  # as the runner and the companion do before the loop
    sensors = SensorSuite(p, np.random.default_rng(p.seed))
    est = Estimator(p, initial=(init.x_m, init.y_m, init.psi_rad), t_s=0.0)
    parts = {k: np.zeros(n) for k in ("estimator", "reference", "controller", "suction", "tick")}
    clock = time.perf_counter
    done = 0
    for k in range(n):
        tr = plant.truth()
        t = tr.t_s
        recs = sensors.poll(tr)
        t0 = clock()
        for r in recs:
            est.update(r)
        est.predict(t)
        e = est.estimate()
        dp = est.last_dp_pa if math.isfinite(est.last_dp_pa) else sp0
        t1 = clock()
        ref = drivable(scn.trajectory.at(t), e)
        t2 = clock()
        cmd, _ = ctrl.update(e, ref, dp)
        t3 = clock()
        fan = suction.update(t, e.psi_rad, dp, cmd, ctrl.last_accel_demand, e.v_mps, ref.psi_dot_rps != 0.0)
        t4 = clock()
        parts["estimator"][k], parts["reference"][k] = t1 - t0, t2 - t1
        parts["controller"][k], parts["suction"][k], parts["tick"][k] = t3 - t2, t4 - t3, t4 - t0
        plant.step(cmd.omega1_rps, cmd.omega2_rps, fan.fan_rpm, substeps)
        done = k + 1
        if plant.events:
            break
    return {name: v[:done] for name, v in parts.items()}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenarios", nargs="*", default=["paper_straight", "paper_circle"])
    ap.add_argument("--controller", default="flct", choices=("flct", "pid"))
    ap.add_argument("--repeat", type=int, default=1)
    a = ap.parse_args()
    for name in a.scenarios:
        runs = [ticks(name, a.controller) for _ in range(a.repeat)]
        parts = {k: np.concatenate([r[k] for r in runs]) * 1e6 for k in runs[0]}
        tk = parts["tick"]
        print(f"{name} ({a.controller}, {tk.size} ticks): tick p50 {np.percentile(tk, 50):.0f} us, "
              f"p99 {np.percentile(tk, 99):.0f} us, max {tk.max():.0f} us (budget 10000 us)")
        for k in ("estimator", "reference", "controller", "suction"):
            v = parts[k]
            print(f"    {k:10s} p50 {np.percentile(v, 50):6.0f} us  p99 {np.percentile(v, 99):6.0f} us  "
                  f"mean share {v.mean() / tk.mean():5.1%}")


if __name__ == "__main__":
    main()
