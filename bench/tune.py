"""Random search over controller gains: how the shipped defaults were chosen.

    python bench/tune.py flct --samples 110 --seed 7     # FLCT: gain ranges, Kx, twist
                                                         # feedback, fuzzy universes, per rule base
    python bench/tune.py pid --samples 200 --seed 8      # the PID baseline, same objective

Objective (lower is better), summed over paper_straight, paper_circle, exp_straight_006 and
exp_curve_004 with the controller on the true state: settling_time / the paper's time
(10 s, 12.5 s, 28 s, 44 s) + post-settling lateral RMS / 5 mm, or 10 for a run that does
not settle or does not complete. Gains are drawn log-uniformly. It prints the best
configurations (and, for FLCT, the best per rule base). The defaults in companion/params.py
came from `flct --samples 110 --seed 7` (the best prose configuration, which also ranked
first of the three rule bases at their own best gains, then re-checked on every shipped
scenario), run on the code of commit "Drivable reference: sideslip at the heading
reference's own rate", and `pid --samples 200 --seed 8` (the best configuration, score
6.73, every run settling), re-run on the code of commit "Turning pressure floor" because
the floor changed what the PID had been tuned on (its old gains no longer settled the
circles). FLCT re-searched with the same seed found nothing better than its defaults,
after the skid-turn solver fix (best sample 5.53 against the defaults' 5.59) and again
with the turning floor and the crab angle (best 2.37 against the defaults' 1.98). About 5
minutes each on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
from multiprocessing import Pool
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl import scenario  # noqa: E402
from sitl.runner import run  # noqa: E402

LIMITS = {"paper_straight": 10.0, "paper_circle": 12.5, "exp_straight_006": 28.0, "exp_curve_004": 44.0}


def evaluate(args):
    controller, cfg = args
    out, score = {}, 0.0
    for name, lim in LIMITS.items():
        s = scenario.load(name)
        p = s.make_params().replace(controller=controller, estimator="truth", **cfg)
        m = run(s, p, keep_series=False).metrics
        out[name] = (m["settling_time_s"], m["lateral_rms_m"], m["completed"])
        st, rms, ok = out[name]
        score += 10.0 if (st is None or not ok) else st / lim + rms / 0.005
    return score, cfg, out


def sample_flct(rng: random.Random, rules: str) -> dict:
    lu = lambda a, b: math.exp(rng.uniform(math.log(a), math.log(b)))  # noqa: E731
    ky = lu(10, 300)
    kp = lu(3, 60)
    ks = lu(2, 40)
    return dict(fuzzy_rules=rules, Ky_min=ky, Ky_max=ky * lu(1, 5), Kpsi_min=ks, Kpsi_max=ks * lu(1, 4),
                Kp_min=kp, Kp_max=kp * lu(1, 4), Kx=lu(0.3, 5), twist_Ki=lu(0.3, 10),
                twist_Kfb=rng.choice([0.0, 0.5, 1.0, 2.0]), fuzzy_ey_range_m=rng.choice([0.05, 0.1, 0.2]),
                fuzzy_epsi_range_deg=rng.choice([10.0, 20.0, 30.0, 45.0]))


def sample_pid(rng: random.Random) -> dict:
    lu = lambda a, b: math.exp(rng.uniform(math.log(a), math.log(b)))  # noqa: E731
    return dict(pid_Tp=lu(0.3, 30), pid_Ti=lu(1, 200), pid_Td=lu(0.001, 2), pid_k_ey=lu(0.1, 20),
                pid_k_ex=lu(0.5, 50))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("controller", choices=("flct", "pid"))
    ap.add_argument("--samples", type=int, default=100, help="per rule base for flct")
    ap.add_argument("--seed", type=int, default=7)
    a = ap.parse_args()
    rng = random.Random(a.seed)
    if a.controller == "flct":
        cfgs = [sample_flct(rng, r) for r in ("printed", "transposed", "prose") for _ in range(a.samples)]
    else:
        cfgs = [sample_pid(rng) for _ in range(a.samples)]
    with Pool(2) as pool:
        res = sorted(pool.map(evaluate, [(a.controller, c) for c in cfgs]), key=lambda r: r[0])
    for score, cfg, out in res[:8]:
        print(f"{score:.3f}", json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in cfg.items()}), out)
    if a.controller == "flct":
        for rules in ("printed", "transposed", "prose"):
            best = next(r for r in res if r[1]["fuzzy_rules"] == rules)
            print("BEST", rules, f"{best[0]:.3f}", best[2])


if __name__ == "__main__":
    main()
