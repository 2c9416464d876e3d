"""`sitl campaign report RESULTS [--out DIR]`: what a campaign found.

Pass rates overall and per factor (the categorical ones, scenario, controller, estimator,
level by level; each drawn parameter in quintiles of its drawn range), why runs failed,
the worst runs with the command that repeats each, settling times against the nominal run
of the same scenario, controller and estimator (when the campaign has one), and PNG plots
(sitl/campaign_plots.py). The pass rule is sitl/campaign_run.py's, applied afresh to the rows.
The report is printed and written as DIR/report.md beside the plots (default DIR:
RESULTS-report next to RESULTS).
"""

from __future__ import annotations

import argparse
import statistics
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

from sitl import campaign_store, tables
from sitl.campaign_run import fail_reasons

CATEGORIES = ("scenario", "controller", "estimator")
QUANTILES = 5
WORST = 10


def factor_columns(rows: list[dict[str, Any]]) -> list[str]:
    return sorted({k for r in rows for k in r if k.startswith("in.")})


def with_verdicts(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for r in campaign_store.unique_latest(rows):
        reasons = fail_reasons(r)
        out.append({**r, "passed": not reasons, "fail_reasons": "; ".join(reasons)})
    return out


def _rate(rs: list[dict[str, Any]]) -> str:
    n = len(rs)
    k = sum(1 for r in rs if r["passed"])
    return f"{k}/{n} ({100.0 * k / n:.1f}%)" if n else "-"


def _safe(rows) -> list[dict[str, Any]]:
    """The rows with their verdict replaced by: no error, completed, no event, margin kept."""
    tracking = ("lateral tail >= 1 cm", "heading tail >= 1 deg")
    return [{**r, "passed": all(x in tracking for x in filter(None, r["fail_reasons"].split("; ")))} for r in rows]


def pass_by_category(rows) -> list[list[str]]:
    out = []
    for c in CATEGORIES:
        groups = defaultdict(list)
        for r in rows:
            groups[str(r.get(c))].append(r)
        out += [[c, level, _rate(rs), _rate(_safe(rs))] for level, rs in sorted(groups.items())]
    return out


def pass_by_factor(rows) -> list[list[str]]:
    """Each drawn factor in QUANTILES bins of equal width over its drawn range."""
    out = []
    drawn = [r for r in rows if not r.get("nominal")]
    for col in factor_columns(drawn):
        vals = [r[col] for r in drawn if r.get(col) is not None]
        if not vals:
            continue
        lo, hi = min(vals), max(vals)
        width = (hi - lo) / QUANTILES or 1.0
        bins = defaultdict(list)
        for r in drawn:
            if r.get(col) is not None:
                bins[min(int((r[col] - lo) / width), QUANTILES - 1)].append(r)
        for b in range(QUANTILES):
            a, rs = lo + b * width, bins.get(b, [])
            out.append([col[3:], f"[{a:.4g}, {a + width:.4g}]", _rate(rs), _rate(_safe(rs))])
    return out


def _severity(r: dict[str, Any]) -> float:
    """Worse runs score higher: an event or an error first, then a margin lost, then tracking."""
    s = 0.0
    if r.get("error") or not r.get("completed") or any(r.get(e) for e in ("slid", "detached", "tipped")):
        s += 1000.0
    margin = r.get("min_true_margin_pa")
    if margin is None or margin < 0:
        s += 100.0 + (0.0 if margin is None else min(-margin / 100.0, 99.0))
    lat, head = r.get("lateral_rms_tail_m") or 0.0, r.get("heading_rms_tail_deg") or 0.0
    return s + max(lat / 0.01, head / 1.0)


def worst_runs(rows, n: int = WORST) -> list[list[str]]:
    ranked = sorted(rows, key=_severity, reverse=True)[:n]
    return [[r.get("fail_reasons") or "passed", tables.fmt(r.get("lateral_rms_tail_m"), "{:.4f}"),
             tables.fmt(r.get("heading_rms_tail_deg"), "{:.2f}"), tables.fmt(r.get("min_true_margin_pa"), "{:.0f}"),
             r.get("command", "")] for r in ranked]


def _pct(vals: list[float], q: float) -> float:
    s = sorted(vals)
    return s[min(int(q * len(s)), len(s) - 1)]


def settling_table(rows) -> list[list[str]]:
    """Per scenario/controller/estimator: nominal settling time against the perturbed runs'."""
    groups = defaultdict(list)
    nominal: dict[tuple, Any] = {}
    for r in rows:
        key = tuple(str(r.get(c)) for c in CATEGORIES)
        if r.get("nominal"):
            nominal[key] = r.get("settling_time_s")
        else:
            groups[key].append(r)
    out = []
    for key, rs in sorted(groups.items()):
        t = [r["settling_time_s"] for r in rs if r.get("settling_time_s") is not None]
        nom = nominal.get(key)
        within = f"{sum(1 for x in t if x <= 2 * nom)}/{len(rs)}" if nom is not None else "-"
        nom_cell = "no nominal run" if key not in nominal else ("not settled" if nom is None else f"{nom:.2f}")
        cells = [tables.fmt(x, "{:.2f}") for x in
                 ((statistics.median(t), _pct(t, 0.9), max(t)) if t else (None, None, None))]
        out.append(["/".join(key), nom_cell, *cells, f"{len(rs) - len(t)}/{len(rs)}", within])
    return out


def build(rows: list[dict[str, Any]]) -> str:
    """The report as Markdown text."""
    rows = with_verdicts(rows)
    reasons = Counter(x for r in rows for x in filter(None, r["fail_reasons"].split("; ")))
    md = tables.markdown
    parts = [f"# Campaign report: {rows[0].get('campaign') or '-'}" if rows else "# Campaign report",
             f"\nruns: {len(rows)}; passed: {_rate(rows)} (perturbed only: "
             f"{_rate([r for r in rows if not r.get('nominal')])})",
             f"\nsafe (completed; no slid, detached or tipped; true margin >= 0): {_rate(_safe(rows))}",
             "\npass: completed; no slid, detached or tipped; true margin >= 0 Pa; over the last third, "
             "lateral RMS < 1 cm and heading RMS < 1 deg.",
             "\n## Why runs failed\n", md(["reason", "runs"], sorted(reasons.items(), key=lambda x: -x[1]))
             if reasons else "none failed",
             "\n## Pass rate per factor\n", md(["factor", "level", "passed", "safe"], pass_by_category(rows))]
    by_factor = pass_by_factor(rows)
    if by_factor:
        parts += ["\n", md(["drawn factor", "range", "passed", "safe"], by_factor)]
    parts += ["\n## Settling time against the nominal run\n",
              md(["scenario/controller/estimator", "nominal s", "median s", "p90 s", "max s", "not settled",
                  "<= 2x nominal"], settling_table(rows)),
              f"\n## The {WORST} worst runs\n",
              md(["why", "lat tail m", "head tail deg", "true margin Pa", "repeat with"], worst_runs(rows))]
    return "\n".join(parts) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="sitl campaign report", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", help="a campaign's results directory (or one Parquet file)")
    ap.add_argument("--out", metavar="DIR", help="where report.md and the plots go (default RESULTS-report)")
    ap.add_argument("--no-plots", action="store_true", help="the tables only")
    args = ap.parse_args(argv)
    rows = campaign_store.rows(args.results)
    if not rows:
        raise ValueError(f"{args.results}: no campaign results there")
    text = build(rows)
    out = Path(args.out) if args.out else Path(str(Path(args.results)).rstrip("/") + "-report")
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.md").write_text(text)
    print(text)
    if not args.no_plots:
        from sitl.campaign_plots import plot_all
        pngs = plot_all(with_verdicts(rows), factor_columns(rows), out)
        print(f"report and {len(pngs)} plots in {out}")
    return 0
