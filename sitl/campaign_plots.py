"""The campaign report's PNG plots: each metric against each drawn factor (passing runs
and failing ones apart, the nominal runs marked), and each metric's distribution per
scenario/controller/estimator with the nominal value marked."""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Any

from sitl.plots import pyplot, save

METRICS = (("settling_time_s", "settling time (s)"), ("lateral_rms_tail_m", "lateral RMS, last third (m)"),
           ("heading_rms_tail_deg", "heading RMS, last third (deg)"), ("min_true_margin_pa", "true margin (Pa)"))
LIMITS = {"lateral_rms_tail_m": 0.01, "heading_rms_tail_deg": 1.0, "min_true_margin_pa": 0.0}


def _num(v: Any) -> float | None:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def _group(r: dict[str, Any]) -> str:
    return f"{r.get('scenario')}/{r.get('controller')}/{r.get('estimator')}"


def metric_vs_factor(rows, factor: str, metric: str, label: str, path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for passed, colour, name in ((True, "tab:blue", "passed"), (False, "tab:red", "failed")):
        pts = [(_num(r.get(factor)), _num(r.get(metric))) for r in rows
               if bool(r["passed"]) == passed and not r.get("nominal")]
        pts = [(x, y) for x, y in pts if x is not None and y is not None]
        if pts:
            ax.scatter(*zip(*pts), s=8, alpha=0.6, color=colour, label=f"{name} ({len(pts)})")
    nom = [(_num(r.get(factor)), _num(r.get(metric))) for r in rows if r.get("nominal")]
    nom = [(x, y) for x, y in nom if x is not None and y is not None]
    if nom:
        ax.scatter(*zip(*nom), marker="*", s=90, color="k", label="nominal")
    if metric in LIMITS:
        ax.axhline(LIMITS[metric], color="0.4", lw=0.8, ls="--")
    ax.set_xlabel(factor[3:] if factor.startswith("in.") else factor)
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return save(fig, path)


def distribution(rows, metric: str, label: str, path: Path) -> Path | None:
    groups: dict[str, list[float]] = defaultdict(list)
    nominal: dict[str, float] = {}
    for r in rows:
        v = _num(r.get(metric))
        if v is None:
            continue
        if r.get("nominal"):
            nominal[_group(r)] = v
        else:
            groups[_group(r)].append(v)
    if not groups:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for k, (g, vals) in enumerate(sorted(groups.items())):
        colour = f"C{k % 10}"
        ax.hist(vals, bins=30, alpha=0.5, color=colour, label=f"{g} ({len(vals)})")
        if g in nominal:
            ax.axvline(nominal[g], color=colour, lw=1.5, ls="--")
    ax.set_xlabel(label + ("; dashed: the nominal run" if nominal else ""))
    ax.set_ylabel("runs")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return save(fig, path)


def plot_all(rows: list[dict[str, Any]], factors: list[str], out: Path) -> list[Path]:
    """Every plot of the report into ``out``; their paths."""
    made = []
    for metric, label in METRICS:
        p = distribution(rows, metric, label, out / f"dist-{metric}.png")
        if p:
            made.append(p)
        for f in factors:
            made.append(metric_vs_factor(rows, f, metric, label, out / f"{metric}-vs-{f[3:]}.png"))
    return made
