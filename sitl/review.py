"""`sitl review`: review a run from its MCAP log alone, the way Flight Review reads a ULog.

    sitl review LOG.mcap [--compare LOG2.mcap ...] [--out DIR] [--json]

For each log: whether it is complete or was cut short (a killed writer leaves no summary;
the complete chunks are read, see companion/mcap_recover.py), the run's summary metrics
recomputed from the logged series with the runner's own definitions (sitl.metrics), the
event timeline (/events), and PNG plots:

  path.png      path on the wall against the reference (/truth, /reference)
  errors.png    longitudinal, lateral and heading errors with the settling band (/errors)
  speeds.png    forward speed and yaw rate against the reference, sprocket speeds (/truth)
  commands.png  sprocket speed commands and saturation, fan command (/commands)
  pressure.png  suction pressure against its set-point and dp_min, and the margin (/pressure)
  estimate.png  the estimate against the truth, with the filter's 3-sigma (/estimate, EKF runs)

``--compare`` overlays the logs on one set of figures (compare_*.png), FLCT against PID as
the paper's figures 11-26 do, and prints their metrics side by side.

The metrics match the runner's when the log holds every control tick (log_rate_hz equal to
ctrl_rate_hz). At the default log_rate_hz (50 Hz, the runner's metrics at 100 Hz) they are
the same definitions on every other sample: means and the lateral RMS agree to a fraction of
a percent, the heading RMS to a few percent (the heading error has a tick-to-tick ripple that
50 Hz sampling aliases: 3% on a 20 s paper_circle), the settling time to within one log
period; ``sample_rate_note`` says so. The NEES of EKF
runs needs the full covariance, which the log does not hold (only its position and heading
sigmas): it is not recomputed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from companion.mcap_recover import LogData, read_log
from sitl import tables
from sitl.plots import plot_compare, plot_log
from sitl.review_log import log_label, log_metrics, sample_rate_note


# ---------------------------------------------------------------------------------------
# The review
# ---------------------------------------------------------------------------------------
def review_one(log: LogData, out_dir: Path | None) -> dict[str, Any]:
    status = "complete"
    if log.truncated:
        status = f"cut short: readable up to t = {log.last_t_s if log.last_t_s is not None else 0.0:.2f} s ({log.error})"
    out = {
        "path": log.path,
        "label": log_label(log),
        "complete": not log.truncated,
        "cut_short": log.truncated,
        "status": status,
        "last_t_s": log.last_t_s,
        "messages": log.messages,
        "writer": log.library,
        "version": log.metadata.get("version", {}),
        "channels": {t: {"schema": s[0], "schema_encoding": s[1], "message_encoding": s[2],
                         "samples": int(len(log.series[t]["t_s"])) if t in log.series else None}
                     for t, s in log.schemas.items()},
        "metrics": log_metrics(log),
        "sample_rate_note": sample_rate_note(log),
        "events": [{"t_s": e.t_s, "level": e.level, "name": e.name, "message": e.message} for e in log.events],
        "attachments": sorted(log.attachments),
        "plots": {},
    }
    if out_dir is not None:
        out["plots"] = plot_log(log, out_dir)
    return out


def review(paths: list[Path], out_dir: Path, compare: bool = False) -> dict[str, Any]:
    """Review each log (plots in out_dir, or out_dir/<log name>/ for several logs); with
    ``compare``, also overlay them all (out_dir/compare_*.png)."""
    paths = [Path(p) for p in paths]
    out_dir = Path(out_dir)
    logs = [read_log(p) for p in paths]
    names = [p.stem for p in paths]
    if len(set(names)) < len(names):
        names = [f"{i}_{n}" for i, n in enumerate(names)]
    per = [review_one(lg, out_dir if len(logs) == 1 else out_dir / n) for lg, n in zip(logs, names)]
    result: dict[str, Any] = {"out_dir": str(out_dir), "logs": per}
    if compare and len(logs) > 1:
        result["compare"] = {"plots": plot_compare(logs, out_dir), "labels": [r["label"] for r in per]}
    return result


# ---------------------------------------------------------------------------------------
# Text and command line
# ---------------------------------------------------------------------------------------
def _value(v: Any) -> str:
    return tables.fmt(v, "{:.6g}" if isinstance(v, float) else "{}")


METRIC_KEYS = ("completed", "converged", "detached", "tipped", "slid", "track_slip", "settling_time_s", "overshoot_m",
               "lateral_rms_m", "lateral_max_m", "heading_rms_deg", "lateral_rms_tail_m", "heading_rms_tail_deg",
               "min_pressure_margin_pa", "min_true_margin_pa", "mean_pressure_pa", "fan_effort", "saturated_share",
               "est_position_rmse_m", "est_heading_rmse_deg", "sim_time_s")


def format_review(result: dict[str, Any]) -> str:
    lines = []
    logs = result["logs"]
    for r in logs:
        lines.append(f"== {r['path']}  [{r['label']}]")
        lines.append(f"log: {r['status']}; {r['messages']} messages; writer {r['writer']}"
                     + (f" (git {r['version'].get('git_commit', '')[:10]})" if r["version"].get("git_commit") else ""))
        if r["cut_short"]:
            lines.append("WARNING: the log was cut short (no summary/footer: the writer was killed); "
                         "metrics cover the readable part only.")
        if r["sample_rate_note"]:
            lines.append(f"note: {r['sample_rate_note']}")
        lines.append("events:")
        for e in r["events"]:
            lines.append(f"  {e['t_s']:9.3f} s  {e['level']:7s} {e['name']}: {e['message']}")
        if r["plots"]:
            lines.append("plots: " + ", ".join(r["plots"].values()))
    keys = [k for k in METRIC_KEYS if any(k in r["metrics"] for r in logs)]
    lines.append("")
    lines.append(tables.metric_columns([r["label"] for r in logs], keys,
                                       lambda i, k: _value(logs[i]["metrics"].get(k))))
    if "compare" in result:
        lines.append("compare plots: " + ", ".join(result["compare"]["plots"].values()))
    return "\n".join(lines)


def _add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("log", help="an MCAP log (complete or cut short)")
    ap.add_argument("--compare", nargs="+", metavar="LOG", default=[],
                    help="overlay these logs on the first (e.g. the PID run of the same scenario)")
    ap.add_argument("--out", metavar="DIR", help="where the PNG plots go (default: LOG without .mcap + '.review')")
    ap.add_argument("--json", action="store_true", help="print the review as JSON")


def _run(args) -> int:
    log = Path(args.log)
    paths = [log] + [Path(p) for p in args.compare]
    for p in paths:
        if not p.exists():
            raise ValueError(f"no such log: {p}")
    out = Path(args.out) if args.out else log.with_suffix(".review")
    result = review(paths, out, compare=bool(args.compare))
    print(json.dumps(result, indent=2, default=str) if args.json else format_review(result))
    return 0


def add_subcommand(sub) -> None:
    """Register `review` on the sitl command line's subparsers."""
    rv = sub.add_parser("review", help="review MCAP logs: metrics, events, plots (--compare overlays)")
    _add_arguments(rv)
    rv.set_defaults(func=_run)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="sitl review", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_arguments(ap)
    args = ap.parse_args(argv)
    try:
        return _run(args)
    except ValueError as e:
        print(f"sitl review: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
