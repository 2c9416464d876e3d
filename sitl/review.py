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
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from companion.mcap_recover import LogData, read_log
from sitl.metrics import SETTLE_EPSI_RAD, SETTLE_EY_M, pressure_metrics, tracking_metrics

DPI = 100
LEVEL_MARK = {"warning": ("tab:orange", "--"), "error": ("tab:red", "-"), "fatal": ("tab:red", "-")}
PLANT_EVENTS = ("detached", "tipped", "slid")


# ---------------------------------------------------------------------------------------
# Metrics
# ---------------------------------------------------------------------------------------
def _aligned(log: LogData, *topics: str) -> int:
    """Samples common to the topics (a cut-short log may end one channel a sample early)."""
    return min(len(log.series[t]["t_s"]) for t in topics)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def log_metrics(log: LogData) -> dict[str, Any]:
    """The runner's summary metrics, recomputed from the log (keys as in `sitl run --json`)."""
    run = log.metadata.get("run", {})
    m: dict[str, Any] = {"scenario": run.get("scenario"), "controller": run.get("controller")}
    ends = [e for e in log.events if e.message.startswith("run end:")]
    plant = {e.message.split(":", 1)[1].strip() for e in log.events if e.message.startswith("plant event:")}
    m["completed"] = (ends[-1].message.endswith("completed") and not plant) if ends else False
    for name in PLANT_EVENTS:
        m[name] = name in plant
    if log.has("/errors"):
        e = log.series["/errors"]
        m.update(tracking_metrics(e["t_s"], e["ey_m"], e["epsi_rad"]))
    m["converged"] = m.get("settling_time_s") is not None and m["completed"]
    if log.has("/pressure") and log.has("/truth"):
        n = _aligned(log, "/pressure", "/truth")
        pr, tr = log.series["/pressure"], log.series["/truth"]
        fan_max = log.param("fan_max_rpm")
        m.update(pressure_metrics(pr["dp_pa"][:n], pr["dp_min_pa"][:n], tr["fan_rpm"][:n],
                                  float(fan_max) if fan_max is not None else math.nan))
    if log.has("/commands"):
        m["saturated_share"] = float(np.mean(log.series["/commands"]["saturated"]))
    m["estimator"] = log.param("estimator")
    if log.has("/estimate") and log.has("/truth"):
        n = _aligned(log, "/estimate", "/truth")
        es, tr = log.series["/estimate"], log.series["/truth"]
        dx, dy = es["x_m"][:n] - tr["x_m"][:n], es["y_m"][:n] - tr["y_m"][:n]
        dpsi = _wrap(es["psi_rad"][:n] - tr["psi_rad"][:n])
        m["est_position_rmse_m"] = float(np.sqrt(np.mean(dx * dx + dy * dy)))
        m["est_heading_rmse_deg"] = float(np.degrees(np.sqrt(np.mean(dpsi * dpsi))))
        m["estimator_events"] = [f"{e.t_s:.2f} s: {e.message}" for e in log.events
                                 if e.message.startswith("estimator")]
    m["sim_time_s"] = ends[-1].t_s if ends else log.last_t_s
    return m


def sample_rate_note(log: LogData) -> str | None:
    log_hz, ctrl_hz = log.param("log_rate_hz"), log.param("ctrl_rate_hz")
    if log_hz is None or ctrl_hz is None or abs(log_hz - ctrl_hz) < 1e-9:
        return None
    return (f"logged at {log_hz:g} Hz, the runner's metrics use every {ctrl_hz:g} Hz control tick: "
            "same definitions on fewer samples (settling time within one log period)")


# ---------------------------------------------------------------------------------------
# Plots
# ---------------------------------------------------------------------------------------
def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _mark_events(ax, log: LogData) -> None:
    for e in log.events:
        if e.level in LEVEL_MARK:
            color, ls = LEVEL_MARK[e.level]
            ax.axvline(e.t_s, color=color, ls=ls, lw=0.8, alpha=0.7)


def _label(log: LogData) -> str:
    run = log.metadata.get("run", {})
    if run.get("scenario"):
        return f"{run.get('scenario')}/{str(run.get('controller', '?')).upper()}"
    return Path(log.path).stem


def _save(fig, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    _plt().close(fig)
    return str(path)


def plot_log(log: LogData, out_dir: Path) -> dict[str, str]:
    """The PNG plots of one log; returns {name: path}."""
    plt = _plt()
    out_dir.mkdir(parents=True, exist_ok=True)
    S, files = log.series, {}
    title = _label(log) + ("  (log cut short)" if log.truncated else "")
    if log.has("/truth"):
        fig, ax = plt.subplots(figsize=(6.5, 6))
        if log.has("/reference"):
            ax.plot(S["/reference"]["x_m"], S["/reference"]["y_m"], "k--", lw=1, label="reference")
        tr = S["/truth"]
        ax.plot(tr["x_m"], tr["y_m"], "tab:blue", lw=1.5, label="robot (truth)")
        if log.has("/estimate"):
            ax.plot(S["/estimate"]["x_m"], S["/estimate"]["y_m"], "tab:green", lw=0.8, alpha=0.8, label="estimate")
        ax.plot(tr["x_m"][0], tr["y_m"][0], "go", label="start")
        ax.plot(tr["x_m"][-1], tr["y_m"][-1], "rs", label="end")
        for e in log.events:
            if e.level in LEVEL_MARK:
                k = min(np.searchsorted(tr["t_s"], e.t_s), len(tr["t_s"]) - 1)
                ax.plot(tr["x_m"][k], tr["y_m"][k], "x", color=LEVEL_MARK[e.level][0], ms=9)
        ax.set_xlabel("x on the wall (m)"), ax.set_ylabel("y on the wall (m)")
        ax.set_aspect("equal", adjustable="datalim"), ax.grid(alpha=0.3), ax.legend(fontsize=8)
        ax.set_title(title)
        files["path"] = _save(fig, out_dir / "path.png")
    if log.has("/errors"):
        e = S["/errors"]
        fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
        for ax, key, scale, unit, band in ((axs[0], "ex_m", 100.0, "e_x (cm)", None),
                                           (axs[1], "ey_m", 100.0, "e_y (cm)", SETTLE_EY_M * 100.0),
                                           (axs[2], "epsi_rad", 180.0 / math.pi, "e_psi (deg)",
                                            math.degrees(SETTLE_EPSI_RAD))):
            ax.plot(e["t_s"], e[key] * scale, lw=1)
            if band:
                ax.axhspan(-band, band, color="tab:green", alpha=0.12, lw=0)
            ax.set_ylabel(unit), ax.grid(alpha=0.3)
            _mark_events(ax, log)
        axs[0].set_title(title + ": tracking errors (green: settling band)")
        axs[-1].set_xlabel("time (s)")
        files["errors"] = _save(fig, out_dir / "errors.png")
    if log.has("/truth"):
        tr = S["/truth"]
        fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
        axs[0].plot(tr["t_s"], tr["vx_mps"], label="v (truth)")
        axs[1].plot(tr["t_s"], tr["psi_dot_rps"], label="psi_dot (truth)")
        if log.has("/reference"):
            ref = S["/reference"]
            axs[0].plot(ref["t_s"], ref["v_mps"], "k--", lw=1, label="reference")
            axs[1].plot(ref["t_s"], ref["psi_dot_rps"], "k--", lw=1, label="reference")
        if log.has("/estimate"):
            es = S["/estimate"]
            axs[0].plot(es["t_s"], es["v_mps"], lw=0.7, alpha=0.8, label="estimate")
            axs[1].plot(es["t_s"], es["psi_dot_rps"], lw=0.7, alpha=0.8, label="estimate")
        axs[2].plot(tr["t_s"], tr["omega1_rps"], label="omega1")
        axs[2].plot(tr["t_s"], tr["omega2_rps"], label="omega2")
        for ax, unit in zip(axs, ("forward speed (m/s)", "yaw rate (rad/s)", "sprocket speed (rad/s)")):
            ax.set_ylabel(unit), ax.grid(alpha=0.3), ax.legend(fontsize=8)
            _mark_events(ax, log)
        axs[0].set_title(title + ": speeds")
        axs[-1].set_xlabel("time (s)")
        files["speeds"] = _save(fig, out_dir / "speeds.png")
    if log.has("/commands"):
        c = S["/commands"]
        fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
        axs[0].plot(c["t_s"], c["omega1_cmd_rps"], label="omega1 command")
        axs[0].plot(c["t_s"], c["omega2_cmd_rps"], label="omega2 command")
        sat = c["saturated"] > 0.5
        if sat.any():
            axs[0].fill_between(c["t_s"], 0, 1, where=sat, color="tab:red", alpha=0.15,
                                transform=axs[0].get_xaxis_transform(), label="saturated")
        axs[1].plot(c["t_s"], c["fan_cmd_rpm"], "tab:purple", label="fan command")
        if log.has("/truth"):
            axs[1].plot(S["/truth"]["t_s"], S["/truth"]["fan_rpm"], "k", lw=0.7, alpha=0.6, label="fan (truth)")
        axs[0].set_ylabel("sprocket command (rad/s)"), axs[1].set_ylabel("fan (rpm)")
        for ax in axs:
            ax.grid(alpha=0.3), ax.legend(fontsize=8)
            _mark_events(ax, log)
        axs[0].set_title(title + ": commands")
        axs[-1].set_xlabel("time (s)")
        files["commands"] = _save(fig, out_dir / "commands.png")
    if log.has("/pressure"):
        p = S["/pressure"]
        fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
        axs[0].plot(p["t_s"], p["dp_pa"], label="dp")
        axs[0].plot(p["t_s"], p["setpoint_pa"], "k--", lw=1, label="set-point")
        axs[0].plot(p["t_s"], p["dp_min_pa"], "tab:red", lw=1, label="dp_min (safe minimum)")
        axs[1].plot(p["t_s"], p["margin_pa"], "tab:green")
        axs[1].axhline(0.0, color="tab:red", lw=0.8)
        axs[0].set_ylabel("pressure (Pa)"), axs[1].set_ylabel("margin dp - dp_min (Pa)")
        for ax in axs:
            ax.grid(alpha=0.3)
            _mark_events(ax, log)
        axs[0].legend(fontsize=8)
        axs[0].set_title(title + ": suction")
        axs[-1].set_xlabel("time (s)")
        files["pressure"] = _save(fig, out_dir / "pressure.png")
    if log.has("/estimate") and log.has("/truth"):
        n = _aligned(log, "/estimate", "/truth")
        es, tr = S["/estimate"], S["/truth"]
        t = tr["t_s"][:n]
        fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
        dx = (es["x_m"][:n] - tr["x_m"][:n]) * 100.0
        dy = (es["y_m"][:n] - tr["y_m"][:n]) * 100.0
        dpsi = np.degrees(_wrap(es["psi_rad"][:n] - tr["psi_rad"][:n]))
        for ax, d, sig, unit in ((axs[0], dx, es.get("pos_sigma_m"), "x error (cm)"),
                                 (axs[1], dy, es.get("pos_sigma_m"), "y error (cm)"),
                                 (axs[2], dpsi, es.get("psi_sigma_rad"), "heading error (deg)")):
            ax.plot(t, d, lw=1, label="estimate - truth")
            if sig is not None:
                s = 3.0 * sig[:n] * (100.0 if "cm" in unit else 180.0 / math.pi)
                ax.fill_between(t, -s, s, color="tab:gray", alpha=0.2, lw=0, label="3 sigma")
            ax.set_ylabel(unit), ax.grid(alpha=0.3)
            _mark_events(ax, log)
        axs[0].legend(fontsize=8)
        axs[0].set_title(title + ": estimate against truth")
        axs[-1].set_xlabel("time (s)")
        files["estimate"] = _save(fig, out_dir / "estimate.png")
    return files


def plot_compare(logs: list[LogData], out_dir: Path) -> dict[str, str]:
    """Overlays of several logs: path, errors, pressure, commands."""
    plt = _plt()
    out_dir.mkdir(parents=True, exist_ok=True)
    labels = [_label(lg) for lg in logs]
    if len(set(labels)) < len(labels):
        labels = [f"{lab} ({Path(lg.path).stem})" for lab, lg in zip(labels, logs)]
    files = {}
    fig, ax = plt.subplots(figsize=(6.5, 6))
    ref = next((lg for lg in logs if lg.has("/reference")), None)
    if ref is not None:
        ax.plot(ref.series["/reference"]["x_m"], ref.series["/reference"]["y_m"], "k--", lw=1, label="reference")
    for lg, lab in zip(logs, labels):
        if lg.has("/truth"):
            ax.plot(lg.series["/truth"]["x_m"], lg.series["/truth"]["y_m"], lw=1.3, label=lab)
    ax.set_xlabel("x on the wall (m)"), ax.set_ylabel("y on the wall (m)")
    ax.set_aspect("equal", adjustable="datalim"), ax.grid(alpha=0.3), ax.legend(fontsize=8)
    files["path"] = _save(fig, out_dir / "compare_path.png")

    fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for lg, lab in zip(logs, labels):
        if lg.has("/errors"):
            e = lg.series["/errors"]
            axs[0].plot(e["t_s"], e["ex_m"] * 100.0, lw=1, label=lab)
            axs[1].plot(e["t_s"], e["ey_m"] * 100.0, lw=1, label=lab)
            axs[2].plot(e["t_s"], np.degrees(e["epsi_rad"]), lw=1, label=lab)
    for ax, unit in zip(axs, ("e_x (cm)", "e_y (cm)", "e_psi (deg)")):
        ax.set_ylabel(unit), ax.grid(alpha=0.3)
    axs[0].legend(fontsize=8), axs[-1].set_xlabel("time (s)")
    files["errors"] = _save(fig, out_dir / "compare_errors.png")

    fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for lg, lab in zip(logs, labels):
        if lg.has("/pressure"):
            p = lg.series["/pressure"]
            line, = axs[0].plot(p["t_s"], p["dp_pa"], lw=1, label=f"{lab} dp")
            axs[0].plot(p["t_s"], p["dp_min_pa"], lw=0.8, ls=":", color=line.get_color(), label=f"{lab} dp_min")
            axs[1].plot(p["t_s"], p["margin_pa"], lw=1, color=line.get_color(), label=lab)
    axs[1].axhline(0.0, color="tab:red", lw=0.8)
    axs[0].set_ylabel("pressure (Pa)"), axs[1].set_ylabel("margin (Pa)")
    for ax in axs:
        ax.grid(alpha=0.3), ax.legend(fontsize=7)
    axs[-1].set_xlabel("time (s)")
    files["pressure"] = _save(fig, out_dir / "compare_pressure.png")

    fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for lg, lab in zip(logs, labels):
        if lg.has("/commands"):
            c = lg.series["/commands"]
            axs[0].plot(c["t_s"], c["omega1_cmd_rps"], lw=1, label=lab)
            axs[1].plot(c["t_s"], c["omega2_cmd_rps"], lw=1, label=lab)
    axs[0].set_ylabel("omega1 command (rad/s)"), axs[1].set_ylabel("omega2 command (rad/s)")
    for ax in axs:
        ax.grid(alpha=0.3), ax.legend(fontsize=8)
    axs[-1].set_xlabel("time (s)")
    files["commands"] = _save(fig, out_dir / "compare_commands.png")
    return files


# ---------------------------------------------------------------------------------------
# The review
# ---------------------------------------------------------------------------------------
def review_one(log: LogData, out_dir: Path | None) -> dict[str, Any]:
    status = "complete"
    if log.truncated:
        status = f"cut short: readable up to t = {log.last_t_s if log.last_t_s is not None else 0.0:.2f} s ({log.error})"
    out = {
        "path": log.path,
        "label": _label(log),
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
def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


METRIC_KEYS = ("completed", "converged", "detached", "tipped", "slid", "settling_time_s", "overshoot_m",
               "lateral_rms_m", "lateral_max_m", "heading_rms_deg", "lateral_rms_tail_m", "heading_rms_tail_deg",
               "min_pressure_margin_pa", "mean_pressure_pa", "fan_effort", "saturated_share",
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
    w0 = max(len(k) for k in keys)
    heads = [r["label"] for r in logs]
    widths = [max(len(h), 12) for h in heads]
    lines.append("")
    lines.append(" " * w0 + "  " + "  ".join(h.rjust(w) for h, w in zip(heads, widths)))
    for k in keys:
        lines.append(k.ljust(w0) + "  " + "  ".join(_fmt(r["metrics"].get(k)).rjust(w) for r, w in zip(logs, widths)))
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
