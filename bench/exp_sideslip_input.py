"""Experiment: the EKF's sideslip model replaced by an s0 handed to it after every control tick.

    .venv/bin/python bench/exp_sideslip_input.py --source SOURCE [--cut] [--scale-err X]
        [--rows bench/data/curve_slice_80.txt] [--workers 2] [--out FILE.jsonl]

Each row of --rows is a campaign row's `sitl run ...` command (the shipped file: 80 perturbed
paper_circle and exp_curve_006 rows of sitl/campaigns/robustness.toml, FLCT on the EKF);
each is flown as that command flies it, with the estimator's sideslip model
(estimator/sideslip.py) given its s0 by ``SideslipModel.give_s0`` after every tick from:

  model        nothing handed over: the EKF's own friction balance (the shipped estimator)
  true         the plant's true s0 = vy / psi_dot (a ceiling: no sensor gives it)
  flct         the FLCT's skid-turn s0 (companion/skid.py) for the command it just sent
  flct-oracle  that times the plant's (m / mu_t) over the belief's (times --scale-err): an
               oracle of its one scale
  flct-learnt  that times a scale fitted by least squares with a 10 s memory of the EKF's
               whole lateral speed (model + vy state) on the FLCT's unscaled s0 psi_dot,
               while that is at least 3 mm/s and the robot within 3 cm of the path; frozen
               after 1,000 such samples (10 s)

--blend undoes the hand-over at every pressure sample the EKF fuses (the balance then acts
until the next tick's hand-over: every other tick, part of it), as the first patch of this
experiment did by mistake; with the oracle scale it measured better than the hand-over
kept, with the learnt one worse (docs/design.md).
--cut cuts the EKF's vy-state noise (ekf_vy_s0_sigma_m 3 mm, ekf_vy_sigma_mps 0.5 mm/s): from
the start, or for flct-learnt once its scale is frozen. The hand-over reaches into the
controller's and the estimator's state (private attributes): an experiment, not the
product; docs/design.md has what it measured and what would be built from it. Prints the
pass count (lateral tail RMS < 1 cm, heading tail RMS < 1 deg, no slide) overall and per
scenario; --out writes one JSON line a row. The rows run on the campaign engine (Dask).
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CUT = {"ekf_vy_s0_sigma_m": 0.003, "ekf_vy_sigma_mps": 0.0005}
LEARN_TAU_S, LEARN_VMIN_MPS, LEARN_WINDOW_M, LEARN_FREEZE_N = 10.0, 0.003, 0.03, 1000


class _Learnt:
    """The two-stage scale fit of flct-learnt (one per run)."""

    def __init__(self) -> None:
        self.scale, self.sxy, self.sxx, self.n, self.unit = 1.0, 0.0, 0.0, 0, 0.0

    def step(self, est, ey_m: float | None, dt_s: float, cut: bool) -> None:
        from estimator.process import IPSI, IV, IVY, IW
        if self.n >= LEARN_FREEZE_N or self.unit == 0.0 or ey_m is None or abs(ey_m) >= LEARN_WINDOW_M:
            return
        x = est.ekf.x
        mu = self.unit * x[IW]  # the unscaled model's vy at the horizon
        if abs(mu) < LEARN_VMIN_MPS:
            return
        lam = math.exp(-dt_s / LEARN_TAU_S)
        self.sxy = lam * self.sxy + (est.ss.vy(x[IPSI], x[IV], x[IW]) + x[IVY]) * mu
        self.sxx = lam * self.sxx + mu * mu
        self.scale = min(2.0, max(0.5, self.sxy / self.sxx))
        self.n += 1
        if self.n == LEARN_FREEZE_N and cut:
            est.p = est.p.replace(**CUT)


def _hand_over(app, r, source: str, scale_err: float, cut: bool, learnt: _Learnt) -> None:
    est, ctrl = getattr(app.hw, "estimator", None), app.core.ctrl
    if est is None or source == "model":
        return
    if source == "true":
        tr = app.hw.read_truth
        est.ss.give_s0(tr.vy_mps / tr.psi_dot_rps if abs(tr.psi_dot_rps) > 1e-2 else 0.0)
        return
    s0 = getattr(ctrl, "_s0_prev", None) or 0.0  # the FLCT's, faded as the FLCT fades it
    s0 *= math.tanh(abs(r.estimate.psi_dot_rps) / app.params.s0_reg_rps)
    if source == "flct-oracle":
        tp, p = app.hw.plant_params, app.params
        s0 *= (tp.m / tp.mu_t) / (p.m / p.mu_t) * scale_err
    elif source == "flct-learnt":
        learnt.step(est, None if r.errors is None else r.errors.ey_m, 1.0 / app.params.ctrl_rate_hz, cut)
        learnt.unit = s0
        s0 *= learnt.scale
    est.ss.give_s0(s0)


def fly_row(job: tuple[str, str, str, float, bool, bool]) -> dict:
    """One row: (id, its sitl run command, source, scale_err, cut, blend) -> its tail metrics."""
    row_id, command, source, scale_err, cut, blend = job
    from companion.app import Companion
    from estimator.sideslip import SideslipModel
    from sitl import scenario
    from sitl.cli import _params_for, build_parser
    from sitl.runner import run

    args = build_parser().parse_args(shlex.split(command)[1:])
    scn = scenario.load(args.scenario)
    p, plant = _params_for(scn, args, args.controller)
    if cut and source != "flct-learnt":
        p = p.replace(**CUT)
    learnt = _Learnt()
    tick = Companion.tick

    def tick_and_hand_over(app):
        r = tick(app)
        _hand_over(app, r, source, scale_err, cut, learnt)
        return r
    set_pressure = SideslipModel.set_pressure

    def set_pressure_and_undo(ss, dp_pa):
        ss.s0_given = None
        set_pressure(ss, dp_pa)
    Companion.tick = tick_and_hand_over
    if blend:
        SideslipModel.set_pressure = set_pressure_and_undo
    try:
        m = run(scn, p, mcap_path=None, keep_series=False, plant=plant).metrics
    finally:
        Companion.tick, SideslipModel.set_pressure = tick, set_pressure
    lat, hd = m["lateral_rms_tail_m"], m["heading_rms_tail_deg"]
    return {"id": row_id, "scenario": scn.name, "lateral_rms_tail_m": lat, "heading_rms_tail_deg": hd,
            "slid": m["slid"], "passed": lat < 0.01 and hd < 1.0 and not m["slid"],
            "scale": learnt.scale if source == "flct-learnt" else None}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", required=True, choices=("model", "true", "flct", "flct-oracle", "flct-learnt"))
    ap.add_argument("--cut", action="store_true", help="cut the EKF's vy-state noise (see above)")
    ap.add_argument("--blend", action="store_true", help="undo the hand-over at each pressure sample (see above)")
    ap.add_argument("--scale-err", type=float, default=1.0, help="flct-oracle: the scale times this")
    ap.add_argument("--rows", type=Path, default=ROOT / "bench" / "data" / "curve_slice_80.txt")
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core)")
    ap.add_argument("--out", type=Path, help="one JSON line a row")
    a = ap.parse_args(argv)
    from sitl.campaign_exec import dask_map
    rows = [line.split(maxsplit=1) for line in a.rows.read_text().splitlines() if line.strip()]
    jobs = [(i, cmd, a.source, a.scale_err, a.cut, a.blend) for i, cmd in rows]
    out = dask_map(fly_row, jobs, workers=a.workers, desc=a.source)
    if a.out:
        a.out.write_text("".join(json.dumps(o) + "\n" for o in out))
    by: dict[str, list[int]] = {}
    for o in out:
        by.setdefault(o["scenario"], [0, 0])
        by[o["scenario"]][0] += 1
        by[o["scenario"]][1] += o["passed"]
    n_lat = sum(o["lateral_rms_tail_m"] < 0.01 for o in out)
    n_hd = sum(o["heading_rms_tail_deg"] < 1.0 for o in out)
    print(f"{a.source}{' --cut' if a.cut else ''}{' --blend' if a.blend else ''}: {sum(o['passed'] for o in out)} of {len(out)} pass "
          f"(lateral tails {n_lat}, headings {n_hd}); "
          + ", ".join(f"{k} {v[1]} of {v[0]}" for k, v in sorted(by.items())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
