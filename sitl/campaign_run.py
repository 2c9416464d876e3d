"""One campaign run on a worker, the row it leaves, and what counts as a pass.

:func:`run_one` flies a :class:`~sitl.campaign_spec.RunSpec` exactly as its command line
(`sitl run SCENARIO --controller C --set ...`) would: the scenario's parameters, the
controller, then the assignments (``plant.NAME`` ones for the plant alone). It never raises:
a run that fails leaves a row with ``error`` set. With a log directory, a run that does not
pass is flown again with its MCAP log written there (runs are deterministic: the same inputs
fly the same run), so the passing runs pay nothing for logging.

:class:`WarmUp` is the worker plugin that pays the start-up once per worker process:
imports and the numba kernels (loaded from their disk cache or compiled), by flying a few
ticks of a scenario.
"""

from __future__ import annotations

import dataclasses
import math
import os
import socket
import time
from pathlib import Path
from typing import Any, Mapping

from sitl.campaign_spec import RunSpec

# A pass (issue 12): completed, none of the events, a true margin >= 0, settled tracking.
LATERAL_TAIL_MAX_M = 0.01
HEADING_TAIL_MAX_DEG = 1.0
EVENTS = ("slid", "detached", "tipped")


def fail_reasons(m: Mapping[str, Any]) -> list[str]:
    """Why a run's metrics do not pass (empty: it passes)."""
    if m.get("error"):
        return ["error"]
    out = [] if m.get("completed") else ["not completed"]
    out += [e for e in EVENTS if m.get(e)]
    margin = m.get("min_true_margin_pa")
    if margin is None or not margin >= 0:
        out.append("true margin < 0")
    lat, head = m.get("lateral_rms_tail_m"), m.get("heading_rms_tail_deg")
    if lat is None or not lat < LATERAL_TAIL_MAX_M:
        out.append("lateral tail >= 1 cm")
    if head is None or not head < HEADING_TAIL_MAX_DEG:
        out.append("heading tail >= 1 deg")
    return out


def _scalar(v: Any) -> Any:
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, (int, float)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, (list, tuple)):
        return "; ".join(str(x) for x in v)
    if hasattr(v, "item"):  # numpy scalars
        return _scalar(v.item())
    return None  # dicts: the inputs are columns already


def base_row(r: RunSpec, campaign: str = "") -> dict[str, Any]:
    row: dict[str, Any] = {"run_id": r.run_id, "campaign": campaign, "scenario": r.scenario,
                           "controller": r.controller, "estimator": r.estimator, "sample": r.sample,
                           "seed": r.seed, "nominal": r.sample < 0}
    row.update({f"in.{k}": float(v) for k, v in r.inputs})
    row.update(command=r.command(), error=None, log=None)
    return row


def _fly(r: RunSpec, mcap_path: str | None = None):
    from sitl import scenario
    from sitl.plant_truth import split_assignments, truth_params
    from sitl.runner import run

    scn = scenario.load(r.scenario)
    belief, plant = split_assignments(r.assignments)
    p = scn.make_params().replace(controller=r.controller).with_assignments(belief)
    truth_params(p, {**scn.plant, **plant})  # refused as `sitl run` refuses it
    return run(scn, p, mcap_path=mcap_path, keep_series=False, plant=plant)


def run_one(r: RunSpec, campaign: str = "", log_dir: str | None = None) -> dict[str, Any]:
    """Fly one run; its row (inputs, every scalar metric, the command, pass or not)."""
    row = base_row(r, campaign)
    t0 = time.perf_counter()
    try:
        m = _fly(r).metrics
        for k, v in m.items():
            if k not in row:
                row[k] = _scalar(v)
    except Exception as e:  # noqa: BLE001 - a run's failure is a row, not the campaign's end
        row["error"] = f"{type(e).__name__}: {e}"
    reasons = fail_reasons(row)
    row["passed"], row["fail_reasons"] = not reasons, "; ".join(reasons)
    if log_dir and reasons and not row["error"]:
        path = Path(log_dir) / f"{Path(r.scenario).stem}-{r.controller}-{r.run_id}.mcap"
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            _fly(r, str(path))
            row["log"] = str(path)
        except Exception as e:  # noqa: BLE001
            row["log"] = f"not written: {type(e).__name__}: {e}"
    row["run_wall_s"] = time.perf_counter() - t0
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return row


def warm_up(estimator: str = "ekf") -> float:
    """Fly a few ticks so this process has imported and loaded everything a run needs."""
    from sitl import scenario
    from sitl.runner import run

    t0 = time.perf_counter()
    scn = dataclasses.replace(scenario.load("paper_straight"), duration_s=0.05)
    run(scn, scn.make_params().replace(estimator=estimator), keep_series=False)
    return time.perf_counter() - t0


try:
    from distributed.diagnostics.plugin import WorkerPlugin
except ImportError:  # pragma: no cover - dask is the sitl extra
    WorkerPlugin = object


class WarmUp(WorkerPlugin):
    """Per-worker start-up, once: on every worker present and every worker that joins."""
    name = "wallclimb-warm-up"

    def setup(self, worker) -> None:
        try:
            warm_up()
        except Exception:  # noqa: BLE001 - a run will report what is wrong
            pass
