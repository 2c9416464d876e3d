"""Random search over controller gains: how the shipped gains were chosen, and each rule
base's own best gains for the report's comparison (sitl/report_rules.py).

    sitl tune flct --rules printed --samples 60 --seed 7 [--write]
    sitl tune pid --estimator ekf --samples 60 --seed 8

The shipped PID gains are that search's second best: on the default sensors, as the
controllers fly aboard; its best slid on heading_down, which the search does not fly; the
second slides in none of the 21 shipped scenarios on the EKF, nor on the truth in the five
checked (paper_straight, paper_circle, exp_straight_006, exp_curve_004, heading_down).

Objective (lower is better), summed over paper_straight, paper_circle, exp_straight_006 and
exp_curve_004 with the controller on the ideal estimate (estimator=truth) at the defaults
otherwise: settling_time / the paper's time (10 s, 12.5 s, 28 s, 44 s) + post-settling
lateral RMS / 5 mm, or 10 for a run that does not settle or does not complete. Gains are
drawn log-uniformly from the ranges below (FLCT: the scheduled gain ranges, Kx, the twist
feedback, the fuzzy input ranges; PID: its five gains). ``--write`` stores the best FLCT
configuration of a rule base in sitl/tuned_gains.toml, which the report reads.
"""

from __future__ import annotations

import math
import random
import tomllib
from pathlib import Path
from typing import Any

TUNED_FILE = Path(__file__).with_name("tuned_gains.toml")
LIMITS = {"paper_straight": 10.0, "paper_circle": 12.5, "exp_straight_006": 28.0, "exp_curve_004": 44.0}
FLCT_GAINS = ("Ky_min", "Ky_max", "Kpsi_min", "Kpsi_max", "Kp_min", "Kp_max", "Kx", "twist_Ki",
              "twist_Kfb", "fuzzy_ey_range_m", "fuzzy_epsi_range_deg")
OBJECTIVE = ("sum over " + ", ".join(f"{k} ({v:g} s)" for k, v in LIMITS.items())
             + " of settling time / that time + post-settling lateral RMS / 5 mm, 10 for a run that "
               "does not settle; estimator=truth")


def evaluate(controller: str, cfg: dict[str, Any], estimator: str = "truth") -> tuple[float, dict[str, Any]]:
    """The objective of one configuration, and each scenario's (settling, RMS, completed)."""
    from sitl import scenario
    from sitl.runner import run

    out, score = {}, 0.0
    for name, lim in LIMITS.items():
        s = scenario.load(name)
        p = s.make_params().replace(controller=controller, estimator=estimator, **cfg)
        m = run(s, p, keep_series=False).metrics
        st, rms, ok = m["settling_time_s"], m["lateral_rms_m"], m["completed"]
        out[name] = (st, rms, ok)
        score += 10.0 if (st is None or not ok) else st / lim + rms / 0.005
    return score, out


def sample_flct(rng: random.Random, rules: str) -> dict[str, Any]:
    lu = lambda a, b: math.exp(rng.uniform(math.log(a), math.log(b)))  # noqa: E731
    ky, kp, ks = lu(10, 300), lu(3, 60), lu(2, 40)
    return dict(fuzzy_rules=rules, Ky_min=ky, Ky_max=ky * lu(1, 5), Kpsi_min=ks, Kpsi_max=ks * lu(1, 4),
                Kp_min=kp, Kp_max=kp * lu(1, 4), Kx=lu(0.3, 5), twist_Ki=lu(0.3, 10),
                twist_Kfb=rng.choice([0.0, 0.5, 1.0, 2.0]), fuzzy_ey_range_m=rng.choice([0.05, 0.1, 0.2]),
                fuzzy_epsi_range_deg=rng.choice([10.0, 20.0, 30.0, 45.0]))


def sample_pid(rng: random.Random) -> dict[str, Any]:
    lu = lambda a, b: math.exp(rng.uniform(math.log(a), math.log(b)))  # noqa: E731
    return dict(pid_Tp=lu(0.3, 30), pid_Ti=lu(1, 200), pid_Td=lu(0.001, 2), pid_k_ey=lu(0.1, 20),
                pid_k_ex=lu(0.5, 50))


def _job(args):
    controller, cfg, estimator = args
    score, out = evaluate(controller, cfg, estimator)
    return score, cfg, out


def search(controller: str, rules: str | None, samples: int, seed: int, workers: int = 2,
           progress: bool = True, estimator: str = "truth",
           scheduler: str | None = None) -> list[tuple[float, dict, dict]]:
    """All sampled configurations, best first: (score, configuration, per-scenario results)."""
    rng = random.Random(seed)
    cfgs = [sample_flct(rng, rules or "prose") if controller == "flct" else sample_pid(rng)
            for _ in range(samples)]
    jobs = [(controller, c, estimator) for c in cfgs]
    # on the campaign engine (Dask: a local cluster, or the one at ``scheduler``)
    from sitl.campaign_exec import dask_map
    res = dask_map(_job, jobs, scheduler=scheduler, workers=max(1, workers), progress=progress,
                   desc=f"tune {controller} {rules or ''}".strip())
    return sorted(res, key=lambda r: r[0])


def read_tuned(path: Path = TUNED_FILE) -> dict[str, dict[str, Any]]:
    """The stored best configuration of each rule base: {rules: {gains, score, samples, seed}}."""
    if not path.exists():
        return {}
    with open(path, "rb") as f:
        return tomllib.load(f)


def write_tuned(rules: str, best: tuple[float, dict, dict], samples: int, seed: int,
                path: Path = TUNED_FILE) -> None:
    """Store a rule base's best configuration, keeping the others'."""
    data = read_tuned(path)
    score, cfg, _ = best
    data[rules] = {"score": round(score, 4), "samples": samples, "seed": seed,
                   "gains": {k: round(float(cfg[k]), 6) for k in FLCT_GAINS}}
    lines = ["# Each rule base's best FLCT gains from `sitl tune flct --rules R --samples N --seed S",
             "# --write` (sitl/tuning.py: the search and its objective). Read by the report.", ""]
    for rb in sorted(data):
        d = data[rb]
        lines += [f"[{rb}]", f"score = {d['score']}", f"samples = {d['samples']}", f"seed = {d['seed']}",
                  f"[{rb}.gains]"]
        lines += [f"{k} = {float(v)!r}" for k, v in d["gains"].items()]
        lines.append("")
    path.write_text("\n".join(lines), encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    import argparse
    import json

    ap = argparse.ArgumentParser(prog="sitl tune", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("controller", choices=("flct", "pid"))
    ap.add_argument("--rules", choices=("printed", "transposed", "prose"), default="prose",
                    help="FLCT: the rule base whose gains are searched (default prose)")
    ap.add_argument("--samples", type=int, default=60, help="configurations drawn (default 60)")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    ap.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler (`sitl campaign --help`)")
    ap.add_argument("--estimator", choices=("truth", "ekf"), default="truth",
                    help="what the controllers see during the search (default truth: the report's "
                         "stored gains; ekf tunes on the default sensors)")
    ap.add_argument("--write", action="store_true", help=f"store the best FLCT gains in {TUNED_FILE.name}")
    a = ap.parse_args(argv)
    res = search(a.controller, a.rules if a.controller == "flct" else None, a.samples, a.seed, a.workers,
                 estimator=a.estimator, scheduler=a.scheduler)
    for score, cfg, out in res[:5]:
        print(f"{score:.3f}", json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in cfg.items()}), out)
    if a.write and a.controller == "flct" and a.estimator == "truth":
        write_tuned(a.rules, res[0], a.samples, a.seed)
        print(f"wrote {TUNED_FILE}")
    return 0
