"""The in-process closed-loop runner: plant and controllers stepped in lockstep.

The plant integrates at plant_rate_hz (1 kHz); the trajectory and suction controllers
run every 1/ctrl_rate_hz (100 Hz) on what they are given (the true state here; the
estimator's output once sensors are in the loop), and their commands are held over the
plant steps between ticks (zero-order hold, as a real motor driver holds its set-point).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import chi2

from companion.mcaplog import McapLog
from companion.messages import Health, PressureMeasurement, StateEstimate
from companion.model import RobotModel
from companion.params import Params
from companion.suction import SuctionController
from companion.trajectory import DrivableReference, make_controller, tracking_errors, wrap_pi
from estimator.ekf import Estimator
from sitl.hil_codec import WireCodec
from sitl.metrics import pressure_metrics, tracking_metrics
from sitl.plant import Plant
from sitl.scenario import Scenario
from sitl.sensors import SensorSuite

TRUTH_FIELDS = ("x_m", "y_m", "psi_rad", "vx_mps", "vy_mps", "psi_dot_rps", "omega1_rps",
                "omega2_rps", "fan_rpm", "dp_pa", "fn1_n", "fn2_n")
REF_FIELDS = ("x_m", "y_m", "psi_rad", "v_mps", "psi_dot_rps")
ERR_FIELDS = ("ex_m", "ey_m", "epsi_rad", "ky", "kpsi", "kp")  # ros2msg field names are lower case
CMD_FIELDS = ("omega1_cmd_rps", "omega2_cmd_rps", "force1_n", "force2_n", "saturated", "fan_cmd_rpm")
PRESSURE_FIELDS = ("dp_pa", "setpoint_pa", "dp_min_pa", "margin_pa")
EST_FIELDS = ("x_m", "y_m", "psi_rad", "v_mps", "psi_dot_rps", "vy_mps", "health", "pos_sigma_m", "psi_sigma_rad")


@dataclass
class RunResult:
    metrics: dict[str, Any]
    series: dict[str, np.ndarray] = field(repr=False)
    events: list[tuple[float, str, str]]
    log_path: str | None = None


def truth_estimate(tr) -> StateEstimate:
    """What a perfect estimator would say: the plant's true pose and twist."""
    return StateEstimate(tr.t_s, tr.x_m, tr.y_m, tr.psi_rad, tr.vx_mps, tr.psi_dot_rps, Health.OK,
                         vy_mps=tr.vy_mps)


def run(scenario: Scenario, params: Params | None = None, *, mcap_path: str | Path | None = None,
        keep_series: bool = True) -> RunResult:
    """Run one scenario to its end (or to the first event that ends a real run)."""
    p = params if params is not None else scenario.make_params()
    model = RobotModel(p)
    ctrl = make_controller(p, model)
    suction = SuctionController(p, model)
    ctrl_dt = 1.0 / p.ctrl_rate_hz
    substeps = max(1, int(round(p.plant_rate_hz / p.ctrl_rate_hz)))
    n_ticks = int(math.floor(scenario.duration_s / ctrl_dt + 1e-9))
    log_every = max(1, int(round(p.ctrl_rate_hz / p.log_rate_hz)))

    # Start as a robot that has been holding on the wall: suction at the set-point for its
    # initial heading, sprockets still.
    init = scenario.initial
    sp0, _ = suction.setpoint(init.psi_rad)
    # A fan too weak for the set-point holds what it can (that run will show what happens).
    sp0 = min(sp0, 0.99 * p.fan_k_pa_per_rpm2 * p.fan_max_rpm ** 2 / (1.0 + p.leak_amp))
    plant = Plant.steady(p, sp0, init.x_m, init.y_m, init.psi_rad)
    traj = scenario.trajectory
    drivable = DrivableReference(model, vy_is_measured=p.estimator == "truth")
    drivable.prepare(traj)

    # What the controllers see: the truth, or the estimator fed by the sensor models.
    use_ekf = p.estimator == "ekf"
    # The sensor records and the commands cross the HIL wire's codec (float32 fields, whole-us
    # times) as they do behind sitl/sitl_process.py, so both paths compute the same run.
    wire = WireCodec()
    if use_ekf:
        sensors = SensorSuite(p, np.random.default_rng(p.seed))
        estimator = Estimator(p, initial=wire.pose(init.x_m, init.y_m, init.psi_rad), t_s=0.0)
        nees_pos, nees_psi, degraded = [], [], []  # per-part NEES, health != OK per tick
        gauge_pa = float("nan")  # the last pressure-gauge record (the estimator fuses it later)

    # Numeric series in CDR with ros2msg schemas (Foxglove and PlotJuggler read them): a third
    # of the JSON cost per message (bench/bench_logging.py).
    log = McapLog(mcap_path, encoding="cdr") if mcap_path else None
    if log:
        log.metadata("run", {"scenario": scenario.name, "controller": p.controller,
                             "duration_s": scenario.duration_s, "source": scenario.source})
        log.metadata("params", p.as_dict())
        if scenario.source and Path(scenario.source).exists():
            log.attachment("scenario.toml", Path(scenario.source).read_bytes(), "application/toml")
        log.channel("/truth", TRUTH_FIELDS)
        log.channel("/reference", REF_FIELDS)
        log.channel("/errors", ERR_FIELDS)
        log.channel("/commands", CMD_FIELDS)
        log.channel("/pressure", PRESSURE_FIELDS)
        if use_ekf:
            log.channel("/estimate", EST_FIELDS)
        log.event(0.0, f"run start: {scenario.name}, controller {p.controller}")

    ts, eys, epsis, exs, dps, dpmins, fans, sps, sats = [], [], [], [], [], [], [], [], []
    pos_err2, psi_err, nees = [], [], []
    health = Health.OK
    events: list[tuple[float, str, str]] = []
    seen_events: set[str] = set()
    wall0 = time.perf_counter()
    ended_by = None
    for k in range(n_ticks):
        tr = plant.truth()
        t = wire.time(tr.t_s)
        true_state = truth_estimate(tr)
        if use_ekf:
            for rec in wire.records(sensors.poll(tr)):
                estimator.update(rec)
                if isinstance(rec, PressureMeasurement):
                    gauge_pa = rec.dp_pa  # the suction loop takes the freshest reading, as aboard
            estimator.predict(t)
            est = estimator.estimate()
            dp_meas = gauge_pa if math.isfinite(gauge_pa) else sp0
            if est.health != health:
                health = est.health
                why = ", ".join(estimator.health()[1]) or "all sensors fresh"
                events.append((t, f"estimator {health.name} ({why})", "warning" if health else "info"))
                if log:
                    log.event(t, events[-1][1], events[-1][2], "estimator")
            e = np.array([est.x_m - tr.x_m, est.y_m - tr.y_m, wrap_pi(est.psi_rad - tr.psi_rad)])
            P = estimator.covariance[:3, :3]
            pos_err2.append(e[0] * e[0] + e[1] * e[1]); psi_err.append(e[2])
            nees.append(float(e @ np.linalg.solve(P, e)))
            nees_pos.append(float(e[:2] @ np.linalg.solve(P[:2, :2], e[:2])))
            nees_psi.append(float(e[2] * e[2] / P[2, 2]))
            degraded.append(est.health != Health.OK)
        else:
            est, dp_meas = true_state, tr.dp_pa
        path = traj.at(t)
        ref = drivable(path, est)
        cmd, err = ctrl.update(est, ref, dp_meas)
        fan = suction.update(t, est.psi_rad, dp_meas, cmd, ctrl.last_accel_demand, est.v_mps,
                              ref.psi_dot_rps != 0.0)

        # Metrics on the true state against the reference the controllers were given.
        ex, ey, epsi = tracking_errors(true_state, ref)
        dp_min_true = model.dp_min(tr.psi_rad)
        ts.append(t); exs.append(ex); eys.append(ey); epsis.append(epsi)
        dps.append(tr.dp_pa); dpmins.append(dp_min_true); fans.append(tr.fan_rpm)
        sps.append(fan.setpoint_pa); sats.append(cmd.saturated)
        if log and k % log_every == 0:
            log.write("/truth", t, [getattr(tr, f) for f in TRUTH_FIELDS])
            log.write_pose(t, tr.x_m, tr.y_m, tr.psi_rad)
            log.write("/reference", t, (ref.x_m, ref.y_m, ref.psi_rad, ref.v_mps, ref.psi_dot_rps))
            log.write("/errors", t, (ex, ey, epsi, *err.gains))
            log.write("/commands", t, (cmd.omega1_rps, cmd.omega2_rps, cmd.force1_n, cmd.force2_n,
                                       float(cmd.saturated), fan.fan_rpm))
            log.write("/pressure", t, (tr.dp_pa, fan.setpoint_pa, dp_min_true, tr.dp_pa - dp_min_true))
            if use_ekf:
                log.write_pose(t, est.x_m, est.y_m, est.psi_rad, child="base_link_estimate")
                log.write("/estimate", t, (est.x_m, est.y_m, est.psi_rad, est.v_mps, est.psi_dot_rps,
                                           est.vy_mps, int(est.health), est.pos_sigma_m, est.psi_sigma_rad))

        plant.step(*wire.commands(cmd.omega1_rps, cmd.omega2_rps, fan.fan_rpm), substeps)

        new = [(name, te) for name, te in plant.events.items() if name not in seen_events]
        plant_new = bool(new)
        for name, te in new:
            seen_events.add(name)
            events.append((te, name, "error"))
            if log:
                log.event(te, f"plant event: {name}", "error")
        if plant_new:
            ended_by = new[0][0]
            break
    wall = time.perf_counter() - wall0
    sim_time = plant.truth().t_s
    if log:
        log.event(sim_time, f"run end: {'ended by ' + ended_by if ended_by else 'completed'}")
        log.close()

    t_a, ey_a, epsi_a = np.array(ts), np.array(eys), np.array(epsis)
    metrics: dict[str, Any] = {
        "scenario": scenario.name,
        "controller": p.controller,
        "completed": ended_by is None,
        "detached": "detached" in seen_events,
        "tipped": "tipped" in seen_events,
        "slid": "slid" in seen_events,
    }
    metrics.update(tracking_metrics(t_a, ey_a, epsi_a))
    metrics["converged"] = metrics["settling_time_s"] is not None and ended_by is None
    metrics.update(pressure_metrics(np.array(dps), np.array(dpmins), np.array(fans), p.fan_max_rpm))
    metrics["saturated_share"] = float(np.mean(sats)) if sats else 0.0
    metrics["estimator"] = p.estimator
    if use_ekf and nees:
        lo, hi = chi2.ppf(0.025, 3), chi2.ppf(0.975, 3)
        nees_a = np.array(nees)
        metrics["est_position_rmse_m"] = float(np.sqrt(np.mean(pos_err2)))
        metrics["est_heading_rmse_deg"] = float(np.degrees(np.sqrt(np.mean(np.square(psi_err)))))
        metrics["nees_mean"] = float(np.mean(nees_a))
        metrics["nees_in_95_share"] = float(np.mean((nees_a >= lo) & (nees_a <= hi)))
        # which part is off: position (2 dof, mean 2) or heading (1 dof, mean 1)
        metrics["nees_pos_mean"] = float(np.mean(nees_pos))
        metrics["nees_psi_mean"] = float(np.mean(nees_psi))
        metrics["est_position_err_max_m"] = float(np.sqrt(np.max(pos_err2)))
        metrics["health_degraded_s"] = float(np.sum(degraded)) * ctrl_dt
        metrics["uwb_rejected"] = int(estimator.stats.get("uwb_rejected", 0))
        metrics["estimator_events"] = [f"{te:.2f} s: {msg}" for te, msg, _ in events if msg.startswith("estimator")]
    metrics["sim_time_s"] = sim_time
    metrics["wall_time_s"] = wall
    metrics["speedup"] = sim_time / wall if wall > 0 else None
    series = {}
    if keep_series:
        series = {"t_s": t_a, "ex_m": np.array(exs), "ey_m": ey_a, "epsi_rad": epsi_a,
                  "dp_pa": np.array(dps), "dp_min_pa": np.array(dpmins), "setpoint_pa": np.array(sps),
                  "fan_rpm": np.array(fans)}
    return RunResult(metrics, series, events, str(mcap_path) if mcap_path else None)
