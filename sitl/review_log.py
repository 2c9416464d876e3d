"""What a run's MCAP log says about the run, read from the log alone: its label, the
samples its channels share, and the runner's summary metrics recomputed from the logged
series with the runner's own definitions (sitl.metrics). How closely they match the
runner's at a log rate below the control rate: see sitl/review.py.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from common.angles import wrap_pi
from companion.mcap_recover import LogData
from sitl.metrics import pressure_metrics, tracking_metrics

PLANT_EVENTS = ("detached", "tipped", "slid", "track_slip")
ENDING = ("detached", "tipped", "slid")  # sitl/plant_layout.py ENDING_EVENTS


def aligned(log: LogData, *topics: str) -> int:
    """Samples common to the topics (a cut-short log may end one channel a sample early)."""
    return min(len(log.series[t]["t_s"]) for t in topics)


def log_label(log: LogData) -> str:
    """'scenario/CONTROLLER' from the log's run metadata, else the file's name."""
    run = log.metadata.get("run", {})
    if run.get("scenario"):
        return f"{run.get('scenario')}/{str(run.get('controller', '?')).upper()}"
    return Path(log.path).stem


def has_estimate(log: LogData) -> bool:
    """The log has an estimate worth comparing with the truth (an estimator other than the
    truth itself ran)."""
    return log.has("/estimate") and log.has("/truth") and log.param("estimator") == "ekf"


def log_metrics(log: LogData) -> dict[str, Any]:
    """The runner's summary metrics, recomputed from the log (keys as in `sitl run --json`).

    Tracking and pressure are measured on the true state (/tracking) where the log has it
    (`sitl run`), else on the companion's own /errors and /pressure.
    """
    run = log.metadata.get("run", {})
    m: dict[str, Any] = {"scenario": run.get("scenario"), "controller": run.get("controller")}
    ends = [e for e in log.events if e.message.startswith("run end:")]
    plant: dict[str, float] = {}
    for e in log.events:
        if e.message.startswith("plant event:"):
            plant.setdefault(e.message.split(":", 1)[1].strip(), e.t_s)
    ended = any(name in plant for name in ENDING)
    m["completed"] = (ends[-1].message.endswith("completed") and not ended) if ends else False
    for name in PLANT_EVENTS:
        m[name] = name in plant
        m[f"{name}_t_s"] = plant.get(name)
    m["plant"] = json.loads(run.get("plant") or "{}")  # the plant-only parameters of the run
    if log.has("/mode"):  # the vehicle's modes: it flew if it was ever armed in AUTO
        md = log.series["/mode"]
        m["armed"] = any(a > 0.5 and mode == "AUTO" for a, mode in zip(md["armed"], md["mode"]))
        m["failsafes"] = sorted({e.message.split()[1].rstrip(":") for e in log.events
                                 if e.message.startswith("failsafe ") and not e.message.endswith("cleared")})
    true_state = log.has("/tracking")
    errors = "/tracking" if true_state else "/errors"
    if log.has(errors):
        e = log.series[errors]
        m.update(tracking_metrics(e["t_s"], e["ey_m"], e["epsi_rad"]))
    m["converged"] = m.get("settling_time_s") is not None and m["completed"]
    pressure = "/tracking" if true_state else "/pressure"
    if log.has(pressure) and log.has("/truth"):
        n = aligned(log, pressure, "/truth")
        pr, tr = log.series[pressure], log.series["/truth"]
        fan_max = m["plant"].get("fan_max_rpm", log.param("fan_max_rpm"))
        m.update(pressure_metrics(pr["dp_pa"][:n], pr["dp_min_pa"][:n], tr["fan_rpm"][:n],
                                  float(fan_max) if fan_max is not None else math.nan))
        true_min = pr["dp_min_true_pa"][:n] if "dp_min_true_pa" in pr else pr["dp_min_pa"][:n]
        if true_state and n:
            m["min_true_margin_pa"] = float(np.min(pr["dp_pa"][:n] - true_min))
    if log.has("/commands"):
        m["saturated_share"] = float(np.mean(log.series["/commands"]["saturated"]))
    m["estimator"] = log.param("estimator")
    if has_estimate(log):
        m.update(_estimate_errors(log))
    m["sim_time_s"] = ends[-1].t_s if ends else log.last_t_s
    return m


def _estimate_errors(log: LogData) -> dict[str, Any]:
    n = aligned(log, "/estimate", "/truth")
    es, tr = log.series["/estimate"], log.series["/truth"]
    dx, dy = es["x_m"][:n] - tr["x_m"][:n], es["y_m"][:n] - tr["y_m"][:n]
    dpsi = wrap_pi(es["psi_rad"][:n] - tr["psi_rad"][:n])
    return {"est_position_rmse_m": float(np.sqrt(np.mean(dx * dx + dy * dy))),
            "est_heading_rmse_deg": float(np.degrees(np.sqrt(np.mean(dpsi * dpsi)))),
            "estimator_events": [f"{e.t_s:.2f} s: {e.message}" for e in log.events
                                 if e.message.startswith("estimator")]}


def sample_rate_note(log: LogData) -> str | None:
    log_hz, ctrl_hz = log.param("log_rate_hz"), log.param("ctrl_rate_hz")
    if log_hz is None or ctrl_hz is None or abs(log_hz - ctrl_hz) < 1e-9:
        return None
    return (f"logged at {log_hz:g} Hz, the runner's metrics use every {ctrl_hz:g} Hz control tick: "
            "same definitions on fewer samples (settling time within one log period)")
