"""Every figure of the review, the report and the gain scheduler, drawn with matplotlib.

matplotlib is imported on first use, with the Agg backend (files, no display), so the
modules that use this one import without it.

* helpers: :func:`pyplot`, :func:`save` (PNG without a software tag, so the same figure
  gives the same file), event marks and the shared axes styles;
* `sitl review`: :func:`plot_log` (the figures of one log) and :func:`plot_compare`
  (several logs overlaid);
* `sitl report`: :func:`fig_path`, :func:`fig_errors`, :func:`fig_pressure` (FLCT and PID
  runs of one scenario) and :func:`render_surfaces` (the gain surfaces of a rule base).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from sitl.metrics import SETTLE_EPSI_RAD, SETTLE_EY_M
from common.angles import wrap_pi
from sitl.review_log import aligned, has_estimate, log_label

if TYPE_CHECKING:
    from companion.fuzzy_reference import RuleBase
    from companion.mcap_recover import LogData

DPI = 100
LEVEL_MARK = {"warning": ("tab:orange", "--"), "error": ("tab:red", "-"), "fatal": ("tab:red", "-")}
COLORS = {"flct": "tab:blue", "pid": "tab:orange"}  # the report's controllers


# ---------------------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------------------
def pyplot():
    """matplotlib.pyplot on the Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path: Path, dpi: int = DPI) -> Path:
    """Lay out, write as PNG (creating the directory) and close a figure."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi, metadata={"Software": None})
    pyplot().close(fig)
    return path


def mark_events(ax, log: LogData) -> None:
    """Vertical lines at the log's warning and error events."""
    for e in log.events:
        if e.level in LEVEL_MARK:
            color, ls = LEVEL_MARK[e.level]
            ax.axvline(e.t_s, color=color, ls=ls, lw=0.8, alpha=0.7)


def _wall_axes(ax, xlabel: str = "x on the wall (m)", ylabel: str = "y on the wall (m)") -> None:
    ax.set_xlabel(xlabel), ax.set_ylabel(ylabel)
    ax.set_aspect("equal", adjustable="datalim"), ax.grid(alpha=0.3), ax.legend(fontsize=8)


def _finish(axs, units, log: LogData | None = None, legend: int | None = None,
            xlabel: str = "time (s)") -> None:
    """Label and grid a column of time plots; with ``legend`` a legend of that font size on
    each, with ``log`` its events marked."""
    for ax, unit in zip(axs, units):
        ax.set_ylabel(unit), ax.grid(alpha=0.3)
        if legend:
            ax.legend(fontsize=legend)
        if log is not None:
            mark_events(ax, log)
    axs[-1].set_xlabel(xlabel)


# ---------------------------------------------------------------------------------------
# `sitl review`: one log
# ---------------------------------------------------------------------------------------
def _log_path(plt, log: LogData, title: str):
    S = log.series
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
    _wall_axes(ax)
    ax.set_title(title)
    return fig


def _log_errors(plt, log: LogData, title: str):
    e = log.series["/errors"]
    fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for ax, key, scale, band in ((axs[0], "ex_m", 100.0, None),
                                 (axs[1], "ey_m", 100.0, SETTLE_EY_M * 100.0),
                                 (axs[2], "epsi_rad", 180.0 / math.pi, math.degrees(SETTLE_EPSI_RAD))):
        ax.plot(e["t_s"], e[key] * scale, lw=1)
        if band:
            ax.axhspan(-band, band, color="tab:green", alpha=0.12, lw=0)
    _finish(axs, ("e_x (cm)", "e_y (cm)", "e_psi (deg)"), log)
    axs[0].set_title(title + ": tracking errors (green: settling band)")
    return fig


def _log_speeds(plt, log: LogData, title: str):
    S = log.series
    tr = S["/truth"]
    fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for ax, key, ref_key, name in ((axs[0], "vx_mps", "v_mps", "v"), (axs[1], "psi_dot_rps", "psi_dot_rps", "psi_dot")):
        ax.plot(tr["t_s"], tr[key], label=f"{name} (truth)")
        if log.has("/reference"):
            ax.plot(S["/reference"]["t_s"], S["/reference"][ref_key], "k--", lw=1, label="reference")
        if log.has("/estimate"):  # the estimate's channel names the speeds as the reference does
            ax.plot(S["/estimate"]["t_s"], S["/estimate"][ref_key], lw=0.7, alpha=0.8, label="estimate")
    axs[2].plot(tr["t_s"], tr["omega1_rps"], label="omega1")
    axs[2].plot(tr["t_s"], tr["omega2_rps"], label="omega2")
    _finish(axs, ("forward speed (m/s)", "yaw rate (rad/s)", "sprocket speed (rad/s)"), log, legend=8)
    axs[0].set_title(title + ": speeds")
    return fig


def _log_commands(plt, log: LogData, title: str):
    c = log.series["/commands"]
    fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    axs[0].plot(c["t_s"], c["omega1_cmd_rps"], label="omega1 command")
    axs[0].plot(c["t_s"], c["omega2_cmd_rps"], label="omega2 command")
    sat = c["saturated"] > 0.5
    if sat.any():
        axs[0].fill_between(c["t_s"], 0, 1, where=sat, color="tab:red", alpha=0.15,
                            transform=axs[0].get_xaxis_transform(), label="saturated")
    axs[1].plot(c["t_s"], c["fan_cmd_rpm"], "tab:purple", label="fan command")
    if log.has("/truth"):
        tr = log.series["/truth"]
        axs[1].plot(tr["t_s"], tr["fan_rpm"], "k", lw=0.7, alpha=0.6, label="fan (truth)")
    _finish(axs, ("sprocket command (rad/s)", "fan (rpm)"), log, legend=8)
    axs[0].set_title(title + ": commands")
    return fig


def _log_pressure(plt, log: LogData, title: str):
    p = log.series["/pressure"]
    fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    axs[0].plot(p["t_s"], p["dp_pa"], label="dp")
    axs[0].plot(p["t_s"], p["setpoint_pa"], "k--", lw=1, label="set-point")
    axs[0].plot(p["t_s"], p["dp_min_pa"], "tab:red", lw=1, label="dp_min (safe minimum)")
    axs[1].plot(p["t_s"], p["margin_pa"], "tab:green")
    axs[1].axhline(0.0, color="tab:red", lw=0.8)
    _finish(axs, ("pressure (Pa)", "margin dp - dp_min (Pa)"), log)
    axs[0].legend(fontsize=8)
    axs[0].set_title(title + ": suction")
    return fig


def _log_estimate(plt, log: LogData, title: str):
    n = aligned(log, "/estimate", "/truth")
    es, tr = log.series["/estimate"], log.series["/truth"]
    t = tr["t_s"][:n]
    fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    dx = (es["x_m"][:n] - tr["x_m"][:n]) * 100.0
    dy = (es["y_m"][:n] - tr["y_m"][:n]) * 100.0
    dpsi = np.degrees(wrap_pi(es["psi_rad"][:n] - tr["psi_rad"][:n]))
    units = ("x error (cm)", "y error (cm)", "heading error (deg)")
    for ax, d, sig, unit in zip(axs, (dx, dy, dpsi),
                                (es.get("pos_sigma_m"), es.get("pos_sigma_m"), es.get("psi_sigma_rad")), units):
        ax.plot(t, d, lw=1, label="estimate - truth")
        if sig is not None:
            s = 3.0 * sig[:n] * (100.0 if "cm" in unit else 180.0 / math.pi)
            ax.fill_between(t, -s, s, color="tab:gray", alpha=0.2, lw=0, label="3 sigma")
    _finish(axs, units, log)
    axs[0].legend(fontsize=8)
    axs[0].set_title(title + ": estimate against truth")
    return fig


# (name, whether the log has what it shows, how it is drawn), in the order of the listing
LOG_FIGURES = (
    ("path", lambda log: log.has("/truth"), _log_path),
    ("errors", lambda log: log.has("/errors"), _log_errors),
    ("speeds", lambda log: log.has("/truth"), _log_speeds),
    ("commands", lambda log: log.has("/commands"), _log_commands),
    ("pressure", lambda log: log.has("/pressure"), _log_pressure),
    ("estimate", has_estimate, _log_estimate),
)


def plot_log(log: LogData, out_dir: Path) -> dict[str, str]:
    """The PNG plots of one log (those its channels allow); returns {name: path}."""
    plt = pyplot()
    out_dir.mkdir(parents=True, exist_ok=True)
    title = log_label(log) + ("  (log cut short)" if log.truncated else "")
    return {name: str(save(draw(plt, log, title), out_dir / f"{name}.png"))
            for name, shows, draw in LOG_FIGURES if shows(log)}


# ---------------------------------------------------------------------------------------
# `sitl review --compare`: several logs overlaid
# ---------------------------------------------------------------------------------------
def _overlay(plt, logs: list[LogData], labels: list[str], topic: str, keys, units, figsize):
    """A column of time plots, one per (key, scaling) of ``keys``, one line per log."""
    fig, axs = plt.subplots(len(keys), 1, figsize=figsize, sharex=True)
    for lg, lab in zip(logs, labels):
        if lg.has(topic):
            s = lg.series[topic]
            for ax, (key, scale) in zip(axs, keys):
                ax.plot(s["t_s"], scale(s[key]), lw=1, label=lab)
    _finish(axs, units)
    return fig, axs


def _compare_errors(plt, logs: list[LogData], labels: list[str]):
    cm = lambda v: v * 100.0  # noqa: E731
    fig, axs = _overlay(plt, logs, labels, "/errors", (("ex_m", cm), ("ey_m", cm), ("epsi_rad", np.degrees)),
                        ("e_x (cm)", "e_y (cm)", "e_psi (deg)"), (8, 7))
    axs[0].legend(fontsize=8)
    return fig


def _compare_commands(plt, logs: list[LogData], labels: list[str]):
    same = lambda v: v  # noqa: E731
    fig, axs = _overlay(plt, logs, labels, "/commands", (("omega1_cmd_rps", same), ("omega2_cmd_rps", same)),
                        ("omega1 command (rad/s)", "omega2 command (rad/s)"), (8, 5.5))
    for ax in axs:
        ax.legend(fontsize=8)
    return fig


def _compare_path(plt, logs: list[LogData], labels: list[str]):
    fig, ax = plt.subplots(figsize=(6.5, 6))
    ref = next((lg for lg in logs if lg.has("/reference")), None)
    if ref is not None:
        ax.plot(ref.series["/reference"]["x_m"], ref.series["/reference"]["y_m"], "k--", lw=1, label="reference")
    for lg, lab in zip(logs, labels):
        if lg.has("/truth"):
            ax.plot(lg.series["/truth"]["x_m"], lg.series["/truth"]["y_m"], lw=1.3, label=lab)
    _wall_axes(ax)
    return fig


def _compare_pressure(plt, logs: list[LogData], labels: list[str]):
    fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for lg, lab in zip(logs, labels):
        if lg.has("/pressure"):
            p = lg.series["/pressure"]
            line, = axs[0].plot(p["t_s"], p["dp_pa"], lw=1, label=f"{lab} dp")
            axs[0].plot(p["t_s"], p["dp_min_pa"], lw=0.8, ls=":", color=line.get_color(), label=f"{lab} dp_min")
            axs[1].plot(p["t_s"], p["margin_pa"], lw=1, color=line.get_color(), label=lab)
    axs[1].axhline(0.0, color="tab:red", lw=0.8)
    _finish(axs, ("pressure (Pa)", "margin (Pa)"), legend=7)
    return fig


def plot_compare(logs: list[LogData], out_dir: Path) -> dict[str, str]:
    """Overlays of several logs: path, errors, pressure, commands."""
    plt = pyplot()
    out_dir.mkdir(parents=True, exist_ok=True)
    labels = [log_label(lg) for lg in logs]
    if len(set(labels)) < len(labels):
        labels = [f"{lab} ({Path(lg.path).stem})" for lab, lg in zip(labels, logs)]
    figs = {name: draw(plt, logs, labels) for name, draw in (
        ("path", _compare_path), ("errors", _compare_errors), ("pressure", _compare_pressure),
        ("commands", _compare_commands))}
    return {name: str(save(fig, out_dir / f"compare_{name}.png")) for name, fig in figs.items()}


# ---------------------------------------------------------------------------------------
# `sitl report`: the FLCT and PID runs of one scenario ({controller: run})
# ---------------------------------------------------------------------------------------
def fig_path(name: str, runs: Mapping[str, Any], path: Path) -> Path:
    """Paths on the wall read back from the runs' logs (``run.paths``), with the reference."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    ref_drawn = False
    for c, o in runs.items():
        if not o.paths:
            continue
        if not ref_drawn:
            r = o.paths["/reference"]
            ax.plot(r["x_m"], r["y_m"], "k--", lw=1.2, label="reference")
            ref_drawn = True
        t = o.paths["/truth"]
        ax.plot(t["x_m"], t["y_m"], color=COLORS[c], lw=1.4, label=f"{c.upper()} (true)")
        if len(t["x_m"]):
            ax.plot(t["x_m"][0], t["y_m"][0], "o", color=COLORS[c], ms=5)
    _wall_axes(ax, "X (m, wall frame, right)", "Y (m, up)")
    ax.set_title(f"{name}: path on the wall (from the MCAP log)")
    return save(fig, path)


def fig_errors(name: str, runs: Mapping[str, Any], path: Path) -> Path:
    """ey and e_psi of the runs (``run.series``) against the settling band."""
    plt = pyplot()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.5, 5.6), sharex=True)
    for c, o in runs.items():
        s = o.series
        if not len(s.get("t_s", ())):
            continue
        a1.plot(s["t_s"], s["ey_m"] * 100.0, color=COLORS[c], lw=1.2, label=c.upper())
        a2.plot(s["t_s"], np.degrees(s["epsi_rad"]), color=COLORS[c], lw=1.2, label=c.upper())
        ts = o.get("settling_time_s")
        if ts is not None:
            for a in (a1, a2):
                a.axvline(ts, color=COLORS[c], ls=":", lw=1.0)
    for a in (a1, a2):
        a.axhspan(-1.0, 1.0, color="0.85", alpha=0.6, lw=0)
    _finish((a1, a2), ("ey (cm)", "e_psi (deg)"), xlabel="t (s)")
    a1.legend(loc="best", fontsize=8)
    a1.set_title(f"{name}: tracking errors (band: settling limits; dotted: settling time)")
    return save(fig, path)


def fig_pressure(name: str, runs: Mapping[str, Any], path: Path) -> Path:
    """Suction pressure of each run against its set-point and dp_min, one plot per run."""
    plt = pyplot()
    fig, axes = plt.subplots(len(runs), 1, figsize=(7.5, 2.8 * len(runs)), sharex=True, squeeze=False)
    for ax, (c, o) in zip(axes[:, 0], runs.items()):
        s = o.series
        if len(s.get("t_s", ())):
            ax.plot(s["t_s"], s["dp_pa"], color=COLORS[c], lw=1.2, label="dp (true)")
            ax.plot(s["t_s"], s["setpoint_pa"], "k--", lw=1.0, label="set-point")
            ax.plot(s["t_s"], s["dp_min_pa"], color="tab:red", lw=1.0, label="dp_min(psi) at a_max")
        ax.set_title(f"{name}, {c.upper()}: suction pressure", fontsize=10)
    _finish(axes[:, 0], ["Pa"] * len(runs), legend=8, xlabel="t (s)")
    return save(fig, path)


# ---------------------------------------------------------------------------------------
# Gain surfaces of the FLCT scheduler
# ---------------------------------------------------------------------------------------
def render_surfaces(rb: RuleBase | str, path: str | Path, n: int = 61, params=None,
                    title: str | None = None) -> Path:
    """Render the three output surfaces of a rule base (reference Mamdani) to a PNG.

    With ``params`` the axes are in physical units (m, deg) over the fuzzy ranges and the
    surfaces are the gains; without, normalised inputs and levels K' in [0, 1].
    """
    from companion.fuzzy_reference import RuleBase, load_rules, reference_levels

    plt = pyplot()
    if not isinstance(rb, RuleBase):
        rb = load_rules(rb)
    g = np.linspace(-1.0, 1.0, n)
    X, Y = np.meshgrid(g, g, indexing="ij")
    L = reference_levels(rb, X, Y)
    if params is not None:
        ax_x, ax_y = X * params.fuzzy_ey_range_m, Y * params.fuzzy_epsi_range_deg
        xl, yl = "ey (m)", "e_psi (deg)"
        lims = [(params.Ky_min, params.Ky_max), (params.Kpsi_min, params.Kpsi_max),
                (params.Kp_min, params.Kp_max)]
        Z = [(hi - lo) * L[..., k] + lo for k, (lo, hi) in enumerate(lims)]
        zl = ["Ky (1/m^2)", "Kpsi (1/m)", "Kp (1/s)"]
    else:
        ax_x, ax_y = X, Y
        xl, yl = "ey / ey_range", "e_psi / e_psi_range"
        lims = [(0.0, 1.0)] * 3
        Z = [L[..., k] for k in range(3)]
        zl = ["K'y", "K'psi", "K'p"]
    fig = plt.figure(figsize=(15, 4.8))
    for k in range(3):
        ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        ax.plot_surface(ax_x, ax_y, Z[k], cmap="viridis", linewidth=0, antialiased=True,
                        vmin=lims[k][0], vmax=lims[k][1])
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_zlabel(zl[k])
        ax.set_zlim(*lims[k])
        ax.set_title(zl[k])
        ax.view_init(elev=28, azim=-130)
    fig.suptitle(title or f"FLCT gain surfaces, rule base '{rb.name}'")
    return save(fig, path, dpi=90)
