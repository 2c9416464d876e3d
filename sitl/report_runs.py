"""The runs of the reproduction report: which scenarios, and how each is run and measured.

Every run uses the current parameter defaults (plus the scenario's own overrides and the
report's) with ``estimator=truth`` unless its overrides say otherwise; :func:`run_case`
adds the report's own measures to the runner's metrics, :func:`run_cases` runs many in
parallel processes, :func:`park` drives the plant directly for the below-threshold check.
"""

from __future__ import annotations

import math
import os
import tempfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from companion.params import Params

PAPER_SCENARIOS = ("paper_straight", "paper_circle", "exp_straight_004", "exp_straight_006",
                   "exp_curve_004", "exp_curve_006")
QUICK_SCENARIOS = ("paper_straight", "paper_circle")
SUCTION_SCENARIOS = ("paper_straight", "paper_circle", "heading_up", "heading_down", "diagonal_up_45")
CONTROLLERS = ("flct", "pid")
CTRL_LABEL = {"flct": "FLCT", "pid": "PID"}
TAIL_S = 10.0  # the end of a run, to show how far from settled an unsettled run is

# Section 7: a parked robot (sprockets held at zero, fan held at the speed of the initial
# pressure) at fractions of the pressure its static safety conditions need.
PARK_HEADINGS_DEG = (90.0, 0.0, -90.0)
PARK_FACTORS = (0.8, 1.0, 1.2)
PARK_DURATION_S = 5.0


@dataclass
class Outcome:
    """One run: its metrics and series, plus the paths read back from its MCAP log."""
    scenario: str
    controller: str
    overrides: dict[str, Any]
    metrics: dict[str, Any] = field(default_factory=dict)
    series: dict[str, np.ndarray] = field(default_factory=dict)
    events: list = field(default_factory=list)
    paths: dict[str, dict[str, np.ndarray]] | None = None
    log_messages: int = 0
    error: str | None = None

    def get(self, key: str) -> Any:
        return self.metrics.get(key)


def run_case(name: str, controller: str = "flct", overrides: dict[str, Any] | None = None,
             with_log: bool = False) -> Outcome:
    """Run a shipped scenario at the current defaults (estimator=truth) with overrides
    (``plant.NAME`` keys: for the simulated plant alone, sitl/plant_truth.py).

    With ``with_log`` the run writes its MCAP log into a temporary directory and the
    /truth and /reference positions are read back from it (``Outcome.paths``).
    """
    from sitl import scenario
    from sitl.runner import run

    ov = {"estimator": "truth", **(overrides or {})}
    out = Outcome(name, controller, ov)
    plant = {k[len("plant."):]: v for k, v in ov.items() if k.startswith("plant.")}  # plant-only
    try:
        scn = scenario.load(name)
        p = scn.make_params().replace(controller=controller,
                                      **{k: v for k, v in ov.items() if not k.startswith("plant.")})
        if with_log:
            with tempfile.TemporaryDirectory(prefix="wallclimb-report-") as d:
                mcap = Path(d) / f"{name}-{controller}.mcap"
                res = run(scn, p, mcap_path=mcap, keep_series=True, plant=plant)
                out.paths, out.log_messages = read_paths(mcap)
        else:
            res = run(scn, p, keep_series=True, plant=plant)
    except ValueError as e:  # a parameter or scenario the current defaults refuse
        out.error = str(e)
        return out
    out.metrics, out.series, out.events = res.metrics, res.series, res.events
    s = res.series
    if len(s.get("dp_pa", ())):
        dev = s["dp_pa"] - s["setpoint_pa"]
        out.metrics["pressure_dev_rms_pa"] = float(np.sqrt(np.mean(dev ** 2)))
        tail = s["t_s"] >= s["t_s"][-1] - TAIL_S
        out.metrics["_tail_ey_max_m"] = float(np.max(np.abs(s["ey_m"][tail])))
        out.metrics["_tail_epsi_max_deg"] = float(np.degrees(np.max(np.abs(s["epsi_rad"][tail]))))
    return out


@dataclass(frozen=True)
class Case:
    """One run of the report: a scenario, a controller, parameter overrides (sorted pairs, so
    a case can key a dict), and whether its MCAP log is read back."""
    scenario: str
    controller: str = "flct"
    overrides: tuple[tuple[str, Any], ...] = ()
    with_log: bool = False

    @classmethod
    def of(cls, scenario: str, controller: str = "flct", overrides: dict[str, Any] | None = None,
           with_log: bool = False) -> "Case":
        return cls(scenario, controller, tuple(sorted((overrides or {}).items())), with_log)


def _run(case: Case) -> Outcome:
    return run_case(case.scenario, case.controller, dict(case.overrides), case.with_log)


def run_cases(cases, workers: int | None = None) -> dict[Case, Outcome]:
    """Run each distinct case once, in ``workers`` processes (default: the CPUs, or
    WALLCLIMB_REPORT_WORKERS); results are independent of the worker count."""
    todo = list(dict.fromkeys(cases))
    n = workers or int(os.environ.get("WALLCLIMB_REPORT_WORKERS", 0)) or os.cpu_count() or 1
    if n <= 1 or len(todo) <= 1:
        return {c: _run(c) for c in todo}
    with ProcessPoolExecutor(min(n, len(todo))) as pool:
        return dict(zip(todo, pool.map(_run, todo, chunksize=1)))


def read_paths(mcap_path: str | Path) -> tuple[dict[str, dict[str, np.ndarray]], int]:
    """Positions on the /truth and /reference channels of a run's MCAP log, and how many
    messages the log holds on those channels (read with the log reader the review uses,
    whatever the channels' encoding)."""
    from companion.mcap_recover import read_log

    d = read_log(mcap_path)
    out, n = {}, 0
    for t in ("/truth", "/reference"):
        s = d.series[t]
        out[t] = {k: np.asarray(s[k], dtype=float) for k in ("t_s", "x_m", "y_m")}
        n += len(out[t]["t_s"])
    return out, n


def ref_distance(name: str, t_s: float | None) -> float | None:
    """Distance along a scenario's reference path travelled in its first t_s seconds."""
    if t_s is None:
        return None
    from sitl import scenario

    traj = scenario.load(name).trajectory
    if t_s <= 0:
        return 0.0
    t = np.linspace(0.0, t_s, max(2, int(math.ceil(t_s / 0.01)) + 1))
    v = np.array([abs(traj.at(float(x)).v_mps) for x in t])
    return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t)))


def park(params: Params, psi_rad: float, dp_pa: float, duration_s: float = PARK_DURATION_S):
    """A parked robot (sprockets commanded to zero, fan held) at dp_pa: the first plant event
    and when, and how far the robot moved by then (or by the end)."""
    from sitl.plant import Plant

    plant = Plant.steady(params, dp_pa, 0.0, 0.0, psi_rad)
    substeps = max(1, int(round(params.plant_rate_hz / params.ctrl_rate_hz)))
    n = int(round(duration_s * params.ctrl_rate_hz))
    for _ in range(n):
        plant.step(0.0, 0.0, plant.fan_hold_rpm, substeps)
        if plant.events:
            break
    tr = plant.truth()
    return plant.events, tr.t_s, math.hypot(tr.x_m, tr.y_m), math.hypot(tr.vx_mps, tr.vy_mps), tr.dp_pa
