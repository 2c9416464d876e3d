"""Benchmark: the default closed loop (FLCT on the EKF, no log) against FLCT on the truth.

    .venv/bin/python bench/bench_default_speed.py [SCENARIO ...] [--repeat 3] [--root DIR]

Prints, side by side, the speed-up (simulated s per wall s, median of --repeat runs of
sitl.runner.run with no log; in brackets per CPU s of this process, steadier when other work
shares the machine) of FLCT on the EKF and on the truth, and a split of one control
tick on the EKF in microseconds (one more run, timed by wrapping the methods with
perf_counter accumulators; the wrappers add ~1 us a call, so the split's total is a little
above the untimed tick):
  sensors    SensorSuite.poll (the sensor models)
  wire       WireCodec.records (the HIL codec applied in-process)
  estimator  Estimator.update + predict + estimate (the EKF, output predictor, health)
  metrics    Estimator.covariance + EstimatorMetrics.add (the runner's per-tick NEES)
  plant      SimWorld.step (the numba plant)
  read rest  the rest of SimHardware.read (the plant's truth, glue)
  controller the rest of Companion.tick (modes, failsafes, FLCT, suction; the runner's loop not
             included)
--root DIR runs another tree's code (e.g. a copy of the original estimator and sensors beside
this tree's controller) for a before/after comparison.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path


def _speed(scenario, run, name: str, estimator: str, repeat: int) -> tuple[float, float]:
    """(median sim s / wall s of the flight, as sitl run reports it; median sim s / CPU s of
    this process over the whole run, setup included: steadier on a loaded machine)."""
    scn = scenario.load(name)
    p = scn.make_params().replace(estimator=estimator)
    wall, cpu = [], []
    for _ in range(repeat):
        c0 = time.process_time()
        m = run(scn, p, mcap_path=None, keep_series=False).metrics
        cpu.append(m["sim_time_s"] / (time.process_time() - c0))
        wall.append(m["sim_time_s"] / m["wall_time_s"])
    return statistics.median(wall), statistics.median(cpu)


def _wrap(acc: dict, key: str, cls, attr: str) -> None:
    fn = getattr(cls, attr)
    pc = time.perf_counter
    if isinstance(fn, property):
        get = fn.fget

        def timed_get(self):
            t0 = pc()
            try:
                return get(self)
            finally:
                acc[key] += pc() - t0
        setattr(cls, attr, property(timed_get))
        return

    def timed(*a, **kw):
        t0 = pc()
        try:
            return fn(*a, **kw)
        finally:
            acc[key] += pc() - t0
    setattr(cls, attr, timed)


def split(name: str) -> dict[str, float]:
    """Microseconds per control tick in each part of FLCT on the EKF (no log)."""
    from companion.app import Companion
    from estimator.ekf import Estimator
    from sitl import scenario
    from sitl.companion_sim import SimHardware
    from sitl.hil_codec import WireCodec
    from sitl.metrics import EstimatorMetrics
    from sitl.runner import run
    from sitl.sensors import SensorSuite
    from sitl.world import SimWorld

    keys = ("sensors", "wire", "estimator", "metrics", "plant", "read", "tick")
    acc = dict.fromkeys(keys, 0.0)
    saved = [(c, a, c.__dict__[a]) for c, a in (
        (SensorSuite, "poll"), (WireCodec, "records"), (Estimator, "update"), (Estimator, "predict"),
        (Estimator, "estimate"), (Estimator, "covariance"), (EstimatorMetrics, "add"), (SimWorld, "step"),
        (SimHardware, "read"), (Companion, "tick"))]
    for key, cls, attr in (("sensors", SensorSuite, "poll"), ("wire", WireCodec, "records"),
                           ("estimator", Estimator, "update"), ("estimator", Estimator, "predict"),
                           ("estimator", Estimator, "estimate"), ("metrics", Estimator, "covariance"),
                           ("metrics", EstimatorMetrics, "add"), ("plant", SimWorld, "step"),
                           ("read", SimHardware, "read"), ("tick", Companion, "tick")):
        _wrap(acc, key, cls, attr)
    try:
        scn = scenario.load(name)
        p = scn.make_params().replace(estimator="ekf")
        m = run(scn, p, mcap_path=None, keep_series=False).metrics
    finally:
        for cls, attr, fn in saved:
            setattr(cls, attr, fn)
    n = round(m["sim_time_s"] * p.ctrl_rate_hz)
    us = {k: v / n * 1e6 for k, v in acc.items()}
    out = {k: us[k] for k in ("sensors", "wire", "estimator")}
    out["read rest"] = us["read"] - us["sensors"] - us["wire"] - us["estimator"]
    out["metrics"] = us["metrics"]
    out["plant"] = us["plant"]
    out["controller"] = us["tick"] - us["read"] - us["plant"]
    out["EKF path"] = us["sensors"] + us["wire"] + us["estimator"] + us["metrics"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenarios", nargs="*", default=["paper_circle", "paper_straight"])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--root", default=str(Path(__file__).resolve().parents[1]),
                    help="the tree whose code runs (default this one)")
    a = ap.parse_args()
    sys.path.insert(0, a.root)
    from sitl import scenario
    from sitl.runner import run
    import estimator
    print(f"code: estimator from {Path(estimator.__file__).parent}")
    run(scenario.load("paper_straight"), keep_series=False)  # numba compile / cache load
    print(f"speed-up, median of {a.repeat}: sim s / wall s of the flight (sim s / CPU s of the run)")
    print(f"{'scenario':16s} {'FLCT on EKF':>16s} {'FLCT on truth':>16s}")
    for name in a.scenarios:
        ekf = _speed(scenario, run, name, "ekf", a.repeat)
        truth = _speed(scenario, run, name, "truth", a.repeat)
        print(f"{name:16s} {ekf[0]:8.1f} ({ekf[1]:5.1f}) {truth[0]:8.1f} ({truth[1]:5.1f})")
    for name in a.scenarios:
        print(f"\nper control tick (us), {name}, FLCT on the EKF, no log:")
        for k, v in split(name).items():
            print(f"  {k:12s} {v:7.1f}")


if __name__ == "__main__":
    main()
