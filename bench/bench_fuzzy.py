"""Cost of one evaluation of the FLCT gain scheduler (all three outputs).

    .venv/bin/python bench/bench_fuzzy.py [--rules transposed] [--skf-evals 30]

Prints microseconds per evaluation of: the scikit-fuzzy control reference (if installed),
the numpy Mamdani reference (one scalar point per call, and vectorised per point), the
lookup surface (levels and GainScheduler.gains, triangles and bilinear), plus the surface's
build time and its max error against the reference at random points.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))  # skfuzzy_adapter

from companion import fuzzy as fz  # noqa: E402
from companion.fuzzy_reference import RULE_NAMES, load_rules, reference_levels  # noqa: E402
from companion.params import Params  # noqa: E402
from skfuzzy_adapter import skfuzzy_levels, skfuzzy_system  # noqa: E402


def per_call_us(fn, points, repeat: int = 1) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for x, y in points:
            fn(x, y)
        best = min(best, time.perf_counter() - t0)
    return best / len(points) * 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rules", default="transposed", help="rule base name or path")
    ap.add_argument("--skf-evals", type=int, default=30, help="scikit-fuzzy evaluations")
    ap.add_argument("--grid", type=int, default=fz.DEFAULT_GRID)
    a = ap.parse_args(argv)

    rb = load_rules(a.rules)
    rng = np.random.default_rng(0)
    pts = [(float(x), float(y)) for x, y in rng.uniform(-1.0, 1.0, (20000, 2))]
    print(f"rule base {rb.name!r}, 2 inputs x 5 sets, 25 rules, 3 outputs; "
          f"python {sys.version.split()[0]}, numpy {np.__version__}")

    try:
        import skfuzzy  # noqa: F401
        from skfuzzy import control  # noqa: F401
        skfuzzy_system(rb)  # build once, outside the timing
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            us = per_call_us(lambda x, y: skfuzzy_levels(rb, x, y), pts[: a.skf_evals])
        print(f"scikit-fuzzy ControlSystemSimulation  {us:12.1f} us/eval")
    except ImportError as e:
        print(f"scikit-fuzzy control API unavailable ({e}); skipped")

    us = per_call_us(lambda x, y: reference_levels(rb, x, y), pts[:300])
    print(f"numpy Mamdani reference, scalar call  {us:12.1f} us/eval")
    X = np.array([p[0] for p in pts[:4000]])
    Y = np.array([p[1] for p in pts[:4000]])
    t0 = time.perf_counter()
    ref = reference_levels(rb, X, Y)
    print(f"numpy Mamdani reference, vectorised   {(time.perf_counter() - t0) / len(X) * 1e6:12.1f} "
          "us/point")

    p = Params(fuzzy_rules=rb.name) if rb.name in RULE_NAMES else Params()
    for interp in ("triangles", "bilinear"):
        n = a.grid
        if interp == "triangles" and (n - 1) % 8:
            continue
        fz._SURFACES.clear()
        t0 = time.perf_counter()
        s = fz.lookup_surface(rb, n, interp)
        build = time.perf_counter() - t0
        got = np.array([s.levels(x, y) for x, y in pts[:4000]])
        err = np.abs(got - ref).max()
        g = fz.GainScheduler(p, rules=rb, grid=n, interp=interp)
        lv_us = per_call_us(s.levels, pts, repeat=3)
        pts_m = [(x * g.ey_range_m, y * g.epsi_range_rad) for x, y in pts]
        gk_us = per_call_us(g.gains, pts_m, repeat=3)
        print(f"lookup {n}x{n} {interp:9s} levels     {lv_us:12.2f} us/eval   "
              f"(build {build * 1e3:.0f} ms, max |err| vs reference {err:.4f})")
        print(f"lookup {n}x{n} {interp:9s} gains()    {gk_us:12.2f} us/eval")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
