"""``sitl run``: a scenario flown by the companion itself on the simulated world, in one
process, in lockstep, as fast as the machine goes.

The vehicle is the one aboard (companion/app.py: arming checks, modes, failsafes, the
control core) with no ground-station link: it arms, takes the scenario's reference as its
mission in AUTO, and ticks at ctrl_rate_hz on simulated hardware (sitl/companion_sim.py:
the plant at plant_rate_hz, sensors, the estimator aboard). Metrics are on the TRUE state
against the reference the controllers were given (sitl/metrics.py); after the mission ends
(HOLD) against where it ended.

The log (MCAP, CDR series: a third of the JSON cost per message, bench/bench_logging.py) has
the companion's own channels (companion/logchannels.py), the world's /truth and /tracking
(sitl/world.py) and the run's events.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from companion.app import Companion
from companion.logchannels import declare
from companion.mavlink.params_protocol import ParamStore
from companion.mcaplog import McapLog
from companion.model import RobotModel
from companion.params import Params
from companion.trajectory import tracking_errors
from sitl.companion_sim import SimHardware
from sitl.plant_layout import ENDING_EVENTS, EVENT_NAMES
from sitl.plant_truth import plant_differences, truth_params
from sitl.metrics import EstimatorMetrics, pressure_metrics, tracking_metrics
from sitl.scenario import Scenario
from sitl.world import TRACKING_FIELDS, TRUTH_FIELDS

__all__ = ["RunResult", "run", "TRUTH_FIELDS"]


@dataclass
class RunResult:
    metrics: dict[str, Any]
    series: dict[str, np.ndarray] = field(repr=False)
    events: list[tuple[float, str, str]]  # (t_s, text, level)
    log_path: str | None = None


def _open_log(path, scenario: Scenario, p: Params, truth: Params) -> McapLog:
    log = McapLog(path, encoding="cdr")
    log.metadata("run", {"scenario": scenario.name, "controller": p.controller,
                         "duration_s": scenario.duration_s, "source": scenario.source,
                         "plant": json.dumps(plant_differences(p, truth))})  # plant-only values
    log.metadata("params", p.as_dict())
    if scenario.source and Path(scenario.source).exists():
        log.attachment("scenario.toml", Path(scenario.source).read_bytes(), "application/toml")
    declare(log)
    log.channel("/truth", TRUTH_FIELDS)
    log.channel("/tracking", TRACKING_FIELDS)
    log.event(0.0, f"run start: {scenario.name}, controller {p.controller}")
    return log


class _Series:
    """The per-tick samples the metrics are computed from."""

    NAMES = ("t_s", "ex_m", "ey_m", "epsi_rad", "dp_pa", "dp_min_pa", "setpoint_pa", "fan_rpm", "saturated",
             "dp_min_true_pa")

    def __init__(self) -> None:
        self.rows: list[tuple] = []

    def arrays(self) -> dict[str, np.ndarray]:
        cols = list(zip(*self.rows)) if self.rows else [()] * len(self.NAMES)
        return {n: np.array(c, dtype=float) for n, c in zip(self.NAMES, cols)}


def _log_truth(log: McapLog, t: float, tr, tracking: tuple) -> None:
    log.write("/truth", t, [getattr(tr, f) for f in TRUTH_FIELDS])
    log.write_pose(t, tr.x_m, tr.y_m, tr.psi_rad)
    log.write("/tracking", t, tracking)


@dataclass
class Flight:
    """What a flown scenario left: the samples, the estimator's account, how it ended."""
    series: _Series
    estimator: EstimatorMetrics | None
    refused: str | None  # why the vehicle would not arm or fly, None if it did
    ended_by: str | None  # the plant event that ended it
    wall_s: float


def fly(app: Companion, hw, scenario: Scenario, log: McapLog | None = None) -> Flight:
    """Arm ``app``, fly the scenario's reference in AUTO for its duration, tick by tick; stop
    at the first plant event. ``hw`` is the app's hardware: it gives the truth at its last
    read (``read_truth``) and the plant events since last asked (``new_events()``)."""
    refused = app.fly_trajectory(scenario.trajectory)
    if refused and log:
        log.event(0.0, refused, "warning")
    n_ticks = int(math.floor(scenario.duration_s / (1.0 / app.params.ctrl_rate_hz) + 1e-9))
    est = getattr(hw, "estimator", None)
    series, est_m = _Series(), EstimatorMetrics() if est is not None else None
    model, last_ref, ended_by = app.core.model, None, None
    # Bound once: this loop is the run's hot path (bench/bench_core_speed.py).
    tick, new_events, add, at = app.tick, hw.new_events, series.rows.append, scenario.trajectory.at
    dp_min, has_fan, can_lose = model.dp_min, hasattr(hw.read_truth, "fan_rpm"), hasattr(hw, "lost")
    # the plant's own dp_min where its parameters differ from the controllers' (sitl/plant_truth.py)
    truth_p = getattr(hw, "plant_params", None)
    dp_min_plant = RobotModel(truth_p).dp_min if truth_p is not None and truth_p != app.params else None
    # with no estimator the estimate is the truth's pose: its errors and dp_min are the metrics'
    truth_is_estimate = est is None
    wall0 = time.perf_counter()
    for _ in range(n_ticks):
        r = tick()
        tr = hw.read_truth
        if truth_is_estimate and r.errors is not None:  # the controller's errors are the truth's
            e, dp_min_believed = r.errors, r.dp_min_pa
            ex, ey, epsi, last_ref = e.ex_m, e.ey_m, e.epsi_rad, r.reference
        else:
            ref = last_ref = r.reference or last_ref or at(r.t_s)
            ex, ey, epsi = tracking_errors(tr, ref)  # the truth has the pose fields an estimate has
            dp_min_believed = dp_min(tr.psi_rad)
        dp_min_true = dp_min_believed if dp_min_plant is None else dp_min_plant(tr.psi_rad)
        add((r.t_s, ex, ey, epsi, tr.dp_pa, dp_min_believed, r.fan.setpoint_pa,
             tr.fan_rpm if has_fan else math.nan, r.command.saturated, dp_min_true))
        if est_m is not None:
            est_m.add(r.estimate, tr, est.covariance)
        if log and app.log.logged:
            _log_truth(log, r.t_s, tr, (ex, ey, epsi, tr.dp_pa, dp_min_believed, dp_min_true))
        new = new_events()
        if new:
            for name, te in new:
                app.events.append((te, "error", name))
                if log:
                    log.event(te, f"plant event: {name}", "error")
            ending = [name for name, _ in new if name in ENDING_EVENTS]
            if ending:  # a slipping track alone does not end the run
                ended_by = ending[0]
                break
        if can_lose and hw.lost:  # a simulator process gone: nothing more to fly
            ended_by = "lost"
            break
    return Flight(series, est_m, refused, ended_by, time.perf_counter() - wall0)


def run(scenario: Scenario, params: Params | None = None, *, mcap_path: str | Path | None = None,
        keep_series: bool = True, plant: Mapping[str, Any] | None = None) -> RunResult:
    """Fly one scenario to its end (or to the first plant event that ends a real run).
    ``plant``: plant-only parameter overrides on top of the scenario's [plant] table
    (sitl/plant_truth.py); the controllers keep ``params``."""
    p = params if params is not None else scenario.make_params()
    truth = truth_params(p, {**scenario.plant, **(plant or {})})
    init = scenario.initial
    hw = SimHardware(p, init.x_m, init.y_m, init.psi_rad, plant=truth)
    log = _open_log(mcap_path, scenario, p, truth) if mcap_path else None
    app = Companion(ParamStore(p, None), hw, None, mcap=log)
    f = fly(app, hw, scenario, log)
    sim_time = hw.plant.truth().t_s
    if log:
        log.event(sim_time, f"run end: {'ended by ' + f.ended_by if f.ended_by else 'completed'}")
        log.close()
    s = f.series.arrays()
    plant_events = hw.plant.events
    m: dict[str, Any] = {"scenario": scenario.name, "controller": p.controller,
                         "completed": f.ended_by is None, "armed": f.refused is None,
                         **{name: name in plant_events for name in EVENT_NAMES},
                         **{f"{name}_t_s": plant_events.get(name) for name in EVENT_NAMES}}
    m.update(tracking_metrics(s["t_s"], s["ey_m"], s["epsi_rad"]))
    m["converged"] = m["settling_time_s"] is not None and f.ended_by is None
    m.update(pressure_metrics(s["dp_pa"], s["dp_min_pa"], s["fan_rpm"], truth.fan_max_rpm))
    m["min_true_margin_pa"] = float(np.min(s["dp_pa"] - s["dp_min_true_pa"])) if len(s["dp_pa"]) else None
    m["plant"] = plant_differences(p, truth)
    m["saturated_share"] = float(np.mean(s["saturated"])) if len(s["saturated"]) else 0.0
    m["estimator"] = p.estimator
    events = [(t, text, level) for t, level, text in app.events]
    if f.estimator is not None:
        m.update(f.estimator.summary(1.0 / p.ctrl_rate_hz, hw.estimator.stats))
        m["estimator_events"] = [f"{te:.2f} s: {msg}" for te, msg, _ in events if msg.startswith("estimator")]
    m["failsafes"] = sorted(app.failsafes.fired)
    m.update(sim_time_s=sim_time, wall_time_s=f.wall_s, speedup=sim_time / f.wall_s if f.wall_s > 0 else None)
    series_out = {k: v for k, v in s.items() if k != "saturated"} if keep_series else {}
    return RunResult(m, series_out, events, str(mcap_path) if mcap_path else None)
