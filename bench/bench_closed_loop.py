"""Benchmark: simulated seconds per wall second of one closed-loop run, MCAP logging on.

    python bench/bench_closed_loop.py [SCENARIO ...] [--repeat N]

Goal: at least 100x real time on one core with the controllers on the true
state. Prints the speed-up with logging on and off, on the truth and on the EKF (sensor
models + estimator), and a split of one control tick measured by timing each part of the
loop separately.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.model import RobotModel  # noqa: E402
from companion.suction import SuctionController  # noqa: E402
from companion.drivable import DrivableReference  # noqa: E402
from companion.trajectory import make_controller  # noqa: E402
from sitl import scenario  # noqa: E402
from sitl.plant import Plant  # noqa: E402
from companion.hardware import ideal_estimate  # noqa: E402
from sitl.runner import run  # noqa: E402


def speed(name: str, controller: str, log: bool, repeat: int, estimator: str = "truth") -> tuple[float, float]:
    scn = scenario.load(name)
    p = scn.make_params().replace(controller=controller, estimator=estimator)
    speeds = []
    with tempfile.TemporaryDirectory() as d:
        for _ in range(repeat):
            m = run(scn, p, mcap_path=(Path(d) / "b.mcap") if log else None, keep_series=False).metrics
            speeds.append(m["sim_time_s"] / m["wall_time_s"])
    return statistics.median(speeds), max(speeds)


def split(name: str) -> dict[str, float]:
    """Microseconds per control tick spent in each part (FLCT, no log)."""
    scn = scenario.load(name)
    p = scn.make_params().replace(estimator="truth")
    model = RobotModel(p)
    ctrl, suc = make_controller(p, model), SuctionController(p, model)
    drivable = DrivableReference(model, vy_is_measured=True)  # as sitl/runner.py on the truth
    drivable.prepare(scn.trajectory)
    plant = Plant.steady(p, suc.setpoint(scn.initial.psi_rad)[0], scn.initial.x_m, scn.initial.y_m,
                         scn.initial.psi_rad)
    n = int(scn.duration_s * p.ctrl_rate_hz)
    sub = int(p.plant_rate_hz / p.ctrl_rate_hz)
    acc = {"plant.truth": 0.0, "reference": 0.0, "flct": 0.0, "suction": 0.0, "plant.step": 0.0}
    pc = time.perf_counter
    for _ in range(n):
        t0 = pc(); tr = plant.truth(); est = ideal_estimate(tr, "truth")
        t1 = pc(); ref = drivable(scn.trajectory.at(tr.t_s), est)
        t2 = pc(); cmd, _ = ctrl.update(est, ref, tr.dp_pa)
        t3 = pc(); fan = suc.update(tr.t_s, est.psi_rad, tr.dp_pa, cmd, ctrl.last_accel_demand, est.v_mps,
                                    ref.psi_dot_rps != 0.0)
        t4 = pc(); plant.step(cmd.omega1_rps, cmd.omega2_rps, fan.fan_rpm, sub)
        t5 = pc()
        for k, a, b in (("plant.truth", t0, t1), ("reference", t1, t2), ("flct", t2, t3),
                        ("suction", t3, t4), ("plant.step", t4, t5)):
            acc[k] += b - a
    return {k: v / n * 1e6 for k, v in acc.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenarios", nargs="*", default=["paper_straight", "paper_circle"])
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    run(scenario.load("paper_straight"), keep_series=False)  # numba compile / cache load
    print(f"{'scenario':20s} {'ctrl':5s} {'est':6s} {'log':4s} {'median x':>9s} {'best x':>8s}")
    for name in a.scenarios:
        for ctrl in ("flct", "pid"):
            for est in ("truth", "ekf"):
                for log in (True, False):
                    med, best = speed(name, ctrl, log, a.repeat, est)
                    print(f"{name:20s} {ctrl:5s} {est:6s} {'on' if log else 'off':4s} {med:9.0f} {best:8.0f}")
    print("\nper control tick (us), paper_circle, FLCT, no log:")
    for k, v in split("paper_circle").items():
        print(f"  {k:12s} {v:7.1f}")


if __name__ == "__main__":
    main()
