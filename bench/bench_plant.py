"""Micro-benchmark of the SITL plant: microseconds per 10-step call and per plant step.

Run: .venv/bin/python bench/bench_plant.py   (from the repository root)

It also times a numpy-vectorised version of one step's contact-force evaluation (forces
and Jacobian over the same elements, no integration, no events), to show why the kernel
is written with numba: at 1 kHz and 100 Hz control, 100x real time leaves ~100 us per
10 ms of sim for everything, ~30 us for the plant.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.params import Params  # noqa: E402
from sitl.plant import Plant, seal_points, track_points  # noqa: E402


def numpy_force_eval(p: Params, xt, seal, v, om, N, Fq):
    """One step's friction forces and 3x3 Jacobian, vectorised with numpy."""
    vx, vy, wz = v
    eps, K = p.slip_eps_mps, p.K_shear
    x = np.concatenate([xt, xt])
    y = np.concatenate([np.full_like(xt, p.B / 2), np.full_like(xt, -p.B / 2)])
    u = np.concatenate([np.full_like(xt, p.r * om[0]), np.full_like(xt, p.r * om[1])])
    n = np.concatenate([np.full_like(xt, N[0] / len(xt)), np.full_like(xt, N[1] / len(xt))])
    V = np.maximum(np.abs(u), eps)
    d = p.l / 2 - x * (u / V)
    k0 = d / (V * K)
    mu = np.full_like(x, p.mu)
    mut = np.full_like(x, p.mu_t)
    x = np.concatenate([x, seal[:, 0]])
    y = np.concatenate([y, seal[:, 1]])
    u = np.concatenate([u, np.zeros(len(seal))])
    n = np.concatenate([n, np.full(len(seal), Fq / len(seal))])
    k0 = np.concatenate([k0, np.full(len(seal), 1 / eps)])
    mu = np.concatenate([mu, np.full(len(seal), p.mu_delta)])
    mut = np.concatenate([mut, np.full(len(seal), p.mu_delta_t)])
    sx = vx - y * wz - u
    sy = vy + x * wz
    sig = np.hypot(sx, sy)
    a = k0 * sig
    c = 1 - np.exp(-a)
    psi1 = np.where(a > 1e-6, c / np.maximum(sig, 1e-300), k0)
    fx = -n * psi1 * mu * sx
    fy = -n * psi1 * mut * sy
    D11 = -n * mu * psi1
    D22 = -n * mut * psi1
    F = np.array([fx.sum(), fy.sum(), (x * fy - y * fx).sum()])
    J = np.array([[D11.sum(), 0.0, (-y * D11).sum()],
                  [0.0, D22.sum(), (x * D22).sum()],
                  [(-y * D11).sum(), (x * D22).sum(), (y * y * D11 + x * x * D22).sum()]])
    return F, J, (c > 0.99).sum()


def main() -> None:
    p = Params()
    t0 = time.perf_counter()
    plant = Plant.steady(p, 4000.0, psi=math.pi / 2)
    plant.step(5.0, 5.0, plant.fan_hold_rpm, 10)
    print(f"first construction + call (numba compile or cache load): "
          f"{(time.perf_counter() - t0) * 1e3:.0f} ms")
    plant.step(5.0, 5.0, plant.fan_hold_rpm, 1000)
    n_calls = 50_000
    for n in (1, 10, 100):
        best = math.inf
        for _rep in range(3):
            t0 = time.perf_counter()
            for _ in range(n_calls // n if n > 10 else n_calls):
                plant.step(5.0, 5.0, plant.fan_hold_rpm, n)
            dt = (time.perf_counter() - t0) / (n_calls // n if n > 10 else n_calls)
            best = min(best, dt)
        print(f"plant.step(..., n_steps={n:3d}): {best * 1e6:7.2f} us per call, "
              f"{best * 1e6 / n:6.3f} us per plant step")
    t0 = time.perf_counter()
    for _ in range(n_calls):
        plant.truth()
    print(f"plant.truth(): {(time.perf_counter() - t0) / n_calls * 1e6:.2f} us")
    print(f"  ({2 * p.contact_points} track + {len(plant._seal)} seal elements per step)")

    xt, seal = track_points(p), seal_points(p)
    args = (p, xt, seal, (0.12, 0.0, 0.01), (5.0, 5.0), (70.0, 70.0), 50.0)
    numpy_force_eval(*args)
    n = 5000
    t0 = time.perf_counter()
    for _ in range(n):
        numpy_force_eval(*args)
    us = (time.perf_counter() - t0) / n * 1e6
    print(f"numpy-vectorised force evaluation alone: {us:.1f} us per plant step "
          f"(~{10 * us:.0f} us per 10-step call, before loads, solve and integration)")


if __name__ == "__main__":
    main()
