"""The reproduction report: every number it states is measured by running the simulator.

    sitl report [--out docs/reproduction.md]

writes a Markdown file and its PNG figures (in ``figures/`` next to it). The report holds
no date and no wall-clock time, so regenerating it at the same parameters gives the same
file and a change of defaults shows as a readable diff. All runs use the current parameter
defaults (plus each scenario's own overrides) with ``estimator=truth``: the controllers see
the plant's true state, so the comparison is between the control laws, not the estimator.

Sections:
 1. header and reading guide;
 2. the paper's scenarios, FLCT against PID, with the paper's reported settling time and
    verdicts computed from the numbers;
 3. figures for each of them: path on the wall (read back from the run's MCAP log),
    tracking errors, suction pressure;
 4. the three candidate rule bases of the gain scheduler;
 5. the suction set-point: the paper's worst-case rule against the traction-based one;
 6. every other shipped scenario, one line per controller;
 7. what the plant does below the minimum safe pressure (a parked robot).

``write_report(out, quick=True)`` runs a cut-down version (two scenarios, one row per later
section) for the tests.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from companion.params import Params

PAPER_SCENARIOS = ("paper_straight", "paper_circle", "exp_straight_004", "exp_straight_006",
                   "exp_curve_004", "exp_curve_006")
QUICK_SCENARIOS = ("paper_straight", "paper_circle")
RULE_SCENARIOS = ("paper_straight", "paper_circle")
SUCTION_SCENARIOS = ("paper_straight", "paper_circle", "heading_up", "heading_down", "diagonal_up_45")
CONTROLLERS = ("flct", "pid")
CTRL_LABEL = {"flct": "FLCT", "pid": "PID"}
DPI = 100
TAIL_S = 10.0  # the end of a run, to show how far from settled an unsettled run is

# Section 7: a parked robot (sprockets held at zero, fan held at the speed of the initial
# pressure) at fractions of the pressure its static safety conditions need.
PARK_HEADINGS_DEG = (90.0, 0.0, -90.0)
PARK_FACTORS = (0.8, 1.0, 1.2)
PARK_DURATION_S = 5.0


# ---------------------------------------------------------------------------------------
# Running
# ---------------------------------------------------------------------------------------
@dataclass
class Outcome:
    """One run: its metrics and series, plus the paths read back from its MCAP log."""
    scenario: str
    controller: str
    overrides: dict[str, Any]
    metrics: dict[str, Any] = field(default_factory=dict)
    series: dict[str, np.ndarray] = field(default_factory=dict)
    events: list = field(default_factory=list)
    paths: dict[str, dict[str, np.ndarray]] | None = None
    log_messages: int = 0
    error: str | None = None

    def get(self, key: str) -> Any:
        return self.metrics.get(key)


def run_case(name: str, controller: str = "flct", overrides: dict[str, Any] | None = None,
             with_log: bool = False) -> Outcome:
    """Run a shipped scenario at the current defaults (estimator=truth) with overrides.

    With ``with_log`` the run writes its MCAP log into a temporary directory and the
    /truth and /reference positions are read back from it (``Outcome.paths``).
    """
    from sitl import scenario
    from sitl.runner import run

    ov = {"estimator": "truth", **(overrides or {})}
    out = Outcome(name, controller, ov)
    try:
        scn = scenario.load(name)
        p = scn.make_params().replace(controller=controller, **ov)
        if with_log:
            with tempfile.TemporaryDirectory(prefix="wallclimb-report-") as d:
                mcap = Path(d) / f"{name}-{controller}.mcap"
                res = run(scn, p, mcap_path=mcap, keep_series=True)
                out.paths, out.log_messages = read_paths(mcap)
        else:
            res = run(scn, p, keep_series=True)
    except ValueError as e:  # a parameter or scenario the current defaults refuse
        out.error = str(e)
        return out
    out.metrics, out.series, out.events = res.metrics, res.series, res.events
    s = res.series
    if len(s.get("dp_pa", ())):
        dev = s["dp_pa"] - s["setpoint_pa"]
        out.metrics["pressure_dev_rms_pa"] = float(np.sqrt(np.mean(dev ** 2)))
        tail = s["t_s"] >= s["t_s"][-1] - TAIL_S
        out.metrics["_tail_ey_max_m"] = float(np.max(np.abs(s["ey_m"][tail])))
        out.metrics["_tail_epsi_max_deg"] = float(np.degrees(np.max(np.abs(s["epsi_rad"][tail]))))
    return out


def read_paths(mcap_path: str | Path) -> tuple[dict[str, dict[str, np.ndarray]], int]:
    """Positions on the /truth and /reference channels of a run's MCAP log, and how many
    messages the log holds on those channels (read with the log reader the review uses,
    whatever the channels' encoding)."""
    from companion.mcap_recover import read_log

    d = read_log(mcap_path)
    out, n = {}, 0
    for t in ("/truth", "/reference"):
        s = d.series[t]
        out[t] = {k: np.asarray(s[k], dtype=float) for k in ("t_s", "x_m", "y_m")}
        n += len(out[t]["t_s"])
    return out, n


def ref_distance(name: str, t_s: float | None) -> float | None:
    """Distance along a scenario's reference path travelled in its first t_s seconds."""
    if t_s is None:
        return None
    from sitl import scenario

    traj = scenario.load(name).trajectory
    if t_s <= 0:
        return 0.0
    t = np.linspace(0.0, t_s, max(2, int(math.ceil(t_s / 0.01)) + 1))
    v = np.array([abs(traj.at(float(x)).v_mps) for x in t])
    return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t)))


# ---------------------------------------------------------------------------------------
# Formatting
# ---------------------------------------------------------------------------------------
def fmt(v: Any, spec: str = "{:.3f}") -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float) and not math.isfinite(v):
        return "-"
    try:
        return spec.format(v)
    except (ValueError, TypeError):
        return str(v)


def md_table(headers: Iterable[str], rows: Iterable[Iterable[Any]]) -> str:
    headers = list(headers)
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(str(c).replace("|", "/") for c in r) + " |")
    return "\n".join(lines)


def flags(o: Outcome) -> str:
    if o.error:
        return f"error: {o.error}"
    ev = [k for k in ("slid", "detached", "tipped") if o.get(k)]
    return ("completed" if o.get("completed") else "ended early") + (f" ({', '.join(ev)})" if ev else "")


# Rows of the per-scenario tables: (label, metric key, format).
METRIC_ROWS = (
    ("completed", "completed", "{}"),
    ("settling time (s)", "settling_time_s", "{:.2f}"),
    ("distance to settle (m)", "_settle_dist_m", "{:.2f}"),
    ("overshoot (m)", "overshoot_m", "{:.4f}"),
    ("lateral RMS after settling (m)", "lateral_rms_m", "{:.5f}"),
    ("lateral max after settling (m)", "lateral_max_m", "{:.5f}"),
    ("heading RMS after settling (deg)", "heading_rms_deg", "{:.3f}"),
    (f"max abs ey over the last {TAIL_S:g} s (m)", "_tail_ey_max_m", "{:.4f}"),
    (f"max abs e_psi over the last {TAIL_S:g} s (deg)", "_tail_epsi_max_deg", "{:.2f}"),
    ("min pressure margin dp - dp_min (Pa)", "min_pressure_margin_pa", "{:.0f}"),
    ("pressure deviation RMS dp - set-point (Pa)", "pressure_dev_rms_pa", "{:.1f}"),
    ("fan effort mean (n/n_max)^3", "fan_effort", "{:.4f}"),
    ("sprocket saturation share", "saturated_share", "{:.3f}"),
)


def _less(a: float | None, b: float | None, what_a: str = "FLCT", what_b: str = "PID",
          missing: str = "has no value") -> str:
    """'yes' if a < b, 'no' if a > b, 'tie'; a missing number counts as worse."""
    if a is None and b is None:
        return "n/a (" + ("neither settles" if missing == "does not settle" else "neither has a value") + ")"
    if a is None:
        return f"no ({what_a} {missing})"
    if b is None:
        return f"yes ({what_b} {missing})"
    if a == b:
        return "tie"
    return "yes" if a < b else "no"


def _add(answer: str, detail: str) -> str:
    """Append a detail to an answer, inside its parenthesis if it has one."""
    if answer.endswith(")"):
        return answer[:-1] + "; " + detail + ")"
    return f"{answer} ({detail})"


def verdicts(name: str, f: Outcome, p: Outcome, paper: dict[str, Any]) -> list[tuple[str, str]]:
    """Claims checked from the numbers of one scenario: (claim, answer)."""
    out: list[tuple[str, str]] = []
    ts_f, ts_p = f.get("settling_time_s"), p.get("settling_time_s")
    out.append(("FLCT settles faster than PID",
                _add(_less(ts_f, ts_p, missing="does not settle"),
                     f"FLCT {fmt(ts_f, '{:.2f}')} s, PID {fmt(ts_p, '{:.2f}')} s")))
    ov_f, ov_p = f.get("overshoot_m"), p.get("overshoot_m")
    out.append(("FLCT smaller overshoot than PID",
                _add(_less(ov_f, ov_p), f"FLCT {fmt(ov_f, '{:.4f}')} m, PID {fmt(ov_p, '{:.4f}')} m")))
    r_f, r_p = f.get("lateral_rms_m"), p.get("lateral_rms_m")
    if r_f is None or r_p is None:
        ans = "n/a (" + ", ".join(f"{CTRL_LABEL[o.controller]} does not settle" for o in (f, p)
                                  if o.get("lateral_rms_m") is None) + ")"
    else:
        ans = _add(_less(r_f, r_p), f"FLCT {r_f * 1000:.2f} mm, PID {r_p * 1000:.2f} mm")
    out.append(("FLCT lower post-settling lateral RMS than PID", ans))
    d_f, d_p = f.get("pressure_dev_rms_pa"), p.get("pressure_dev_rms_pa")
    out.append(("FLCT holds the pressure set-point closer than PID (RMS of dp - set-point)",
                _add(_less(d_f, d_p), f"FLCT {fmt(d_f, '{:.1f}')} Pa, PID {fmt(d_p, '{:.1f}')} Pa")))
    pts = paper.get("settling_time_s")
    if pts is not None:
        if ts_f is None:
            ans = f"no (FLCT does not settle; paper about {pts:g} s)"
        else:
            ans = ("yes" if ts_f <= pts else "no") + f" (FLCT {ts_f:.2f} s against the paper's about {pts:g} s)"
        out.append(("FLCT settles within the paper's reported time", ans))
    for o in (f, p):
        if o.error or not o.get("completed"):
            out.append((f"{CTRL_LABEL[o.controller]} completes the run", f"no: {flags(o)}"))
    return out


# ---------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, metadata={"Software": None})
    _plt().close(fig)
    return path


COLORS = {"flct": "tab:blue", "pid": "tab:orange"}


def fig_path(name: str, runs: dict[str, Outcome], path: Path) -> Path:
    plt = _plt()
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
        ax.plot(t["x_m"], t["y_m"], color=COLORS[c], lw=1.4, label=f"{CTRL_LABEL[c]} (true)")
        if len(t["x_m"]):
            ax.plot(t["x_m"][0], t["y_m"][0], "o", color=COLORS[c], ms=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("X (m, wall frame, right)")
    ax.set_ylabel("Y (m, up)")
    ax.set_title(f"{name}: path on the wall (from the MCAP log)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def fig_errors(name: str, runs: dict[str, Outcome], path: Path) -> Path:
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.5, 5.6), sharex=True)
    for c, o in runs.items():
        s = o.series
        if not len(s.get("t_s", ())):
            continue
        a1.plot(s["t_s"], s["ey_m"] * 100.0, color=COLORS[c], lw=1.2, label=CTRL_LABEL[c])
        a2.plot(s["t_s"], np.degrees(s["epsi_rad"]), color=COLORS[c], lw=1.2, label=CTRL_LABEL[c])
        ts = o.get("settling_time_s")
        if ts is not None:
            for a in (a1, a2):
                a.axvline(ts, color=COLORS[c], ls=":", lw=1.0)
    for a, lim, lab in ((a1, 1.0, "ey (cm)"), (a2, 1.0, "e_psi (deg)")):
        a.axhspan(-lim, lim, color="0.85", alpha=0.6, lw=0)
        a.set_ylabel(lab)
        a.grid(True, alpha=0.3)
    a1.legend(loc="best", fontsize=8)
    a1.set_title(f"{name}: tracking errors (band: settling limits; dotted: settling time)")
    a2.set_xlabel("t (s)")
    fig.tight_layout()
    return _save(fig, path)


def fig_pressure(name: str, runs: dict[str, Outcome], path: Path) -> Path:
    plt = _plt()
    fig, axes = plt.subplots(len(runs), 1, figsize=(7.5, 2.8 * len(runs)), sharex=True, squeeze=False)
    for ax, (c, o) in zip(axes[:, 0], runs.items()):
        s = o.series
        if len(s.get("t_s", ())):
            ax.plot(s["t_s"], s["dp_pa"], color=COLORS[c], lw=1.2, label="dp (true)")
            ax.plot(s["t_s"], s["setpoint_pa"], "k--", lw=1.0, label="set-point")
            ax.plot(s["t_s"], s["dp_min_pa"], color="tab:red", lw=1.0, label="dp_min(psi) at a_max")
        ax.set_ylabel("Pa")
        ax.set_title(f"{name}, {CTRL_LABEL[c]}: suction pressure", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("t (s)")
    fig.tight_layout()
    return _save(fig, path)


# ---------------------------------------------------------------------------------------
# Sections
# ---------------------------------------------------------------------------------------
def _version() -> str:
    try:
        from importlib.metadata import version

        return version("wallclimb")
    except Exception:  # noqa: BLE001 - not installed: a source checkout
        return "dev"


def section_header(defaults: Params, quick: bool) -> list[str]:
    keys = ("controller", "fuzzy_rules", "pressure_setpoint", "dp_min_form", "Ks", "a_max_g",
            "twist_Kfb", "twist_Ki")
    shown = ", ".join(f"{k}={getattr(defaults, k)}" for k in keys)
    lines = [
        "# Reproduction report: Zhang et al., Sensors 2024, in simulation",
        "",
        "## 1. How this report was made",
        "",
        "Generated by `sitl report` (wallclimb " + _version() + ")"
        + (", quick mode (a cut-down version for the tests)" if quick else "") + ". "
        "Every number and verdict below is computed by running the simulator at the "
        "parameter defaults of this version (plus each scenario's own overrides) with "
        "`estimator=truth`; regenerate the file rather than edit it.",
        "",
        f"Defaults used: {shown}.",
        "",
        "**Reading guide.** A run *settles* at the first time from which, to the end of the run, "
        "|ey| < 1 cm and |e_psi| < 1 deg; a run that is outside that band at its end has no "
        "settling time (shown as -), and then no post-settling RMS either. *Overshoot* is how far "
        "ey crosses to the other side of the reference. All metrics are measured on the plant's "
        "true state (sitl/metrics.py). e_psi is measured against the *drivable* reference heading "
        "the controllers are given (companion/trajectory.py DrivableReference), which on arcs "
        "includes the robot's sideslip (the heading at which its centre moves along the path), "
        "not the path tangent. The pressure margin is dp - dp_min(psi) with dp_min of eq. 35 at "
        "the worst-case acceleration a_max; fan effort is the time mean of (fan rpm / max rpm)^3, "
        "the fan's power as a share of full power. The paper gives curves, not tables: its "
        "settling times are read from its figures and text (docs paper-model.md section 8).",
    ]
    return lines


def section_paper(names: list[str], runs: dict[tuple[str, str], Outcome], figdir: Path,
                  out_dir: Path) -> list[str]:
    from sitl import scenario

    lines = ["", "## 2. The paper's scenarios: FLCT against PID", ""]
    summary = []
    details: list[str] = []
    figures: list[str] = ["", "## 3. Figures of the paper's scenarios", "",
                          "Paths are read back from each run's MCAP log (channels /truth and "
                          "/reference), which shows the logs are usable on their own.", ""]
    for name in names:
        scn = scenario.load(name)
        f, p = runs[(name, "flct")], runs[(name, "pid")]
        for o in (f, p):
            o.metrics["_settle_dist_m"] = ref_distance(name, o.get("settling_time_s"))
        pts = scn.paper.get("settling_time_s")
        paper_dist = ref_distance(name, pts) if pts is not None else None
        v0 = scn.trajectory.at(0.0).v_mps
        vd = verdicts(name, f, p, scn.paper)
        short = ("FLCT settles faster than PID", "FLCT smaller overshoot than PID",
                 "FLCT lower post-settling lateral RMS than PID")
        vmap = dict(vd)
        summary.append([name,
                        fmt(f.get("settling_time_s"), "{:.2f}"), fmt(p.get("settling_time_s"), "{:.2f}"),
                        fmt(pts, "{:g}"),
                        *(vmap[k].split(" (")[0] for k in short)])
        details += [f"### {name}", "", scn.description + ".", "",
                    f"Reference speed at the start {v0:g} m/s, run {scn.duration_s:g} s. "
                    f"Paper: {scn.paper.get('note', 'no reported figure')}"
                    + (f" (settling about {pts:g} s, i.e. {paper_dist:.2f} m along the path)."
                       if pts is not None else "."),
                    ""]
        rows = [[label, fmt(f.get(key), spec), fmt(p.get(key), spec)] for label, key, spec in METRIC_ROWS]
        rows.append(["paper's settling time (s)", fmt(pts, "{:g}"), ""])
        details.append(md_table(["metric", "FLCT", "PID"], rows))
        details += ["", "Verdicts (computed):", ""]
        details += [f"- {claim}: **{ans.split(' (')[0]}**" + (f" ({ans.split(' (', 1)[1]}" if " (" in ans else "")
                    for claim, ans in vd]
        if f.error or p.error:
            details += [f"- run error: {o.error}" for o in (f, p) if o.error]
        details.append("")

        pair = {"flct": f, "pid": p}
        figs = []
        if any(o.paths for o in pair.values()):
            figs.append(("path on the wall", fig_path(name, pair, figdir / f"{name}_path.png")))
        figs.append(("tracking errors", fig_errors(name, pair, figdir / f"{name}_errors.png")))
        figs.append(("suction pressure", fig_pressure(name, pair, figdir / f"{name}_pressure.png")))
        n_logged = {c: o.log_messages for c, o in pair.items()}
        figures += [f"### {name}", "",
                    f"Log messages read back on /truth and /reference: FLCT {n_logged['flct']}, "
                    f"PID {n_logged['pid']}.", ""]
        for what, fp in figs:
            figures += [f"![{name}: {what}]({fp.relative_to(out_dir).as_posix()})", ""]

    lines.append(md_table(["scenario", "FLCT settling (s)", "PID settling (s)", "paper (s)",
                           "FLCT faster", "FLCT less overshoot", "FLCT lower RMS"], summary))
    n_f = sum(1 for n in names if runs[(n, "flct")].get("settling_time_s") is not None)
    n_p = sum(1 for n in names if runs[(n, "pid")].get("settling_time_s") is not None)
    faster = sum(1 for n in names if dict(verdicts(n, runs[(n, "flct")], runs[(n, "pid")], {}))
                 ["FLCT settles faster than PID"].startswith("yes"))
    lines += ["", f"Over these {len(names)} scenarios FLCT settles in {n_f}, PID in {n_p}; FLCT "
              f"settles faster than PID in {faster} of {len(names)}. The paper's experiments are "
              "distance-limited, so the tables also give the distance along the reference travelled "
              "before settling.", ""]
    return lines + details + figures


def _rank_key(outs: list[Outcome]) -> tuple:
    """Order of merit of a rule base over some scenarios: more runs settled, then the
    shorter summed settling time, then the lower summed post-settling lateral RMS."""
    settled = [o for o in outs if o.get("settling_time_s") is not None]
    return (-len(settled), sum(o.get("settling_time_s") for o in settled),
            sum(o.get("lateral_rms_m") or 0.0 for o in settled))


def section_rules(defaults: Params, figdir: Path, out_dir: Path, quick: bool) -> list[str]:
    from companion.fuzzy import RULE_NAMES, render_surfaces

    names = [defaults.fuzzy_rules] if quick else list(RULE_NAMES)
    scns = RULE_SCENARIOS[:1] if quick else RULE_SCENARIOS
    res = {(rb, s): run_case(s, "flct", {"fuzzy_rules": rb}) for rb in names for s in scns}
    rows = []
    for rb in names:
        for s in scns:
            o = res[(rb, s)]
            rows.append([rb + (" (default)" if rb == defaults.fuzzy_rules else ""), s, flags(o),
                         fmt(o.get("settling_time_s"), "{:.2f}"), fmt(o.get("overshoot_m"), "{:.4f}"),
                         fmt(o.get("lateral_rms_m"), "{:.5f}"), fmt(o.get("heading_rms_deg"), "{:.3f}")])
    lines = ["", "## 4. Rule bases of the gain scheduler", "",
             "Table 1 of the paper can be read three ways (companion/rules/): as 'printed', "
             "'transposed' (rows indexed by ey), and 'prose' (consistent with the text of 3.2.2). "
             "FLCT with each, all else at the defaults:", "",
             md_table(["rule base", "scenario", "run", "settling (s)", "overshoot (m)",
                       "lateral RMS (m)", "heading RMS (deg)"], rows), ""]
    ranked = sorted(names, key=lambda rb: _rank_key([res[(rb, s)] for s in scns]))
    best = ranked[0]
    crit = ("more runs settled, then the shorter summed settling time, then the lower summed "
            "post-settling lateral RMS")
    if len(names) == 1:
        lines.append(f"The defaults use '{defaults.fuzzy_rules}' (quick mode: no comparison made).")
    else:
        tied = [rb for rb in ranked if _rank_key([res[(rb, s)] for s in scns]) ==
                _rank_key([res[(best, s)] for s in scns])]
        verdict = ("supports it" if defaults.fuzzy_rules in tied else
                   f"does not support it: '{best}' ranks first")

        def score(rb: str) -> str:
            k = _rank_key([res[(rb, s)] for s in scns])
            return f"{rb} ({-k[0]} settled, {k[1]:.2f} s summed)"

        lines.append(f"The defaults use '{defaults.fuzzy_rules}'. Ranking by {crit} over "
                     f"{', '.join(scns)}: {' > '.join(score(rb) for rb in ranked)}; the measurement "
                     f"{verdict}.")
        per = []
        for s in scns:
            bits = []
            for label, key in (("settling", "settling_time_s"), ("overshoot", "overshoot_m"),
                               ("lateral RMS", "lateral_rms_m"), ("heading RMS", "heading_rms_deg")):
                vals = {rb: res[(rb, s)].get(key) for rb in names if res[(rb, s)].get(key) is not None}
                if vals:
                    lo = min(vals.values())
                    bits.append(f"{label} {'/'.join(rb for rb in names if vals.get(rb) == lo)}")
            per.append(f"{s}: " + ", ".join(bits))
        lines.append("Best rule base per metric (lowest value among the runs that have one): "
                     + "; ".join(per) + ".")
    lines.append("")
    if not quick:
        lines += ["Gain surfaces of each rule base (reference Mamdani inference, in physical "
                  "units at the default gain ranges):", ""]
        for rb in names:
            fp = render_surfaces(rb, figdir / f"rules_{rb}.png", params=defaults)
            lines += [f"![gain surfaces, rule base {rb}]({fp.relative_to(out_dir).as_posix()})", ""]
    return lines


def section_suction(quick: bool) -> list[str]:
    scns = SUCTION_SCENARIOS[:1] if quick else SUCTION_SCENARIOS
    rows, ratios = [], []
    worst = {"paper": None, "traction": None}
    for s in scns:
        a = run_case(s, "flct", {"pressure_setpoint": "paper"})
        b = run_case(s, "flct", {"pressure_setpoint": "traction"})
        ea, eb = a.get("fan_effort"), b.get("fan_effort")
        ratio = eb / ea if ea and eb is not None else None
        if ratio is not None:
            ratios.append(ratio)
        for k, o in (("paper", a), ("traction", b)):
            m = o.get("min_pressure_margin_pa")
            if m is not None and (worst[k] is None or m < worst[k][0]):
                worst[k] = (m, s)
        sp_a, sp_b = (float(np.mean(o.series["setpoint_pa"])) if len(o.series.get("setpoint_pa", ())) else None
                      for o in (a, b))
        rows.append([s, fmt(sp_a, "{:.0f}"), fmt(sp_b, "{:.0f}"), fmt(ea, "{:.4f}"), fmt(eb, "{:.4f}"),
                     fmt(ratio, "{:.3f}"),
                     fmt(a.get("min_pressure_margin_pa"), "{:.0f}"), fmt(b.get("min_pressure_margin_pa"), "{:.0f}"),
                     flags(a), flags(b), fmt(a.get("settling_time_s"), "{:.2f}"),
                     fmt(b.get("settling_time_s"), "{:.2f}")])
    lines = ["", "## 5. Suction set-point: the paper's rule against traction-based", "",
             "'paper' holds Ks dp_min(psi) with the worst-case acceleration a_max at every instant; "
             "'traction' holds Ks times the pressure that covers the traction the trajectory "
             "controller asks for now (plus a reserve), never below the static conditions times Ks. "
             "FLCT, all else at the defaults. The margin is dp - dp_min(psi) at a_max, so a "
             "negative margin under 'traction' means the pressure went below the paper's "
             "worst-case requirement; the flags say whether the robot actually slid.", "",
             md_table(["scenario", "mean set-point paper (Pa)", "mean set-point traction (Pa)",
                       "fan effort paper", "fan effort traction", "ratio traction/paper",
                       "min margin paper (Pa)", "min margin traction (Pa)", "run paper", "run traction",
                       "settling paper (s)", "settling traction (s)"], rows), ""]
    if ratios:
        mean = float(np.mean(ratios))
        how = (f"{(1 - mean) * 100:.1f} % fan power saved by 'traction'" if mean <= 1 else
               f"'traction' costs {(mean - 1) * 100:.1f} % more fan power than 'paper'")
        lines.append(f"Mean fan-effort ratio traction/paper over {len(ratios)} scenario(s): "
                     f"**{mean:.3f}** ({how}). Ratios below 1 are savings.")
    for k in ("paper", "traction"):
        if worst[k] is not None:
            m, s = worst[k]
            lines += ["", f"Lowest margin with '{k}': {m:.0f} Pa ({s})"
                      + (", below dp_min at a_max." if m < 0 else ".")]
    lines.append("")
    return lines


def section_others(quick: bool) -> list[str]:
    from sitl import scenario

    # fault_* scenarios exercise the estimator (estimator = ekf); this report runs on the truth
    others = [n for n in scenario.shipped() if n not in PAPER_SCENARIOS and not n.startswith("fault_")]
    if quick:
        others = others[:1]
    rows = []
    notes = []
    for n in others:
        scn = scenario.load(n)
        pair = {c: run_case(n, c) for c in CONTROLLERS}
        row = [n, f"{scn.params.get('gamma_deg', 0.0):g}"]
        for c in CONTROLLERS:
            o = pair[c]
            row += [flags(o), fmt(o.get("settling_time_s"), "{:.2f}"),
                    fmt(o.get("lateral_rms_m"), "{:.5f}"), fmt(o.get("min_pressure_margin_pa"), "{:.0f}")]
        ts = {c: pair[c].get("settling_time_s") for c in CONTROLLERS}
        row.append(_less(ts["flct"], ts["pid"]).split(" (")[0])
        rows.append(row)
        for c in CONTROLLERS:
            o = pair[c]
            if o.error or not o.get("completed") or o.get("settling_time_s") is None:
                notes.append(f"- {n}, {CTRL_LABEL[c]}: {flags(o)}, "
                             + ("does not settle" if o.get("settling_time_s") is None else "settles")
                             + f"; {scn.description}.")
    lines = ["", "## 6. The other shipped scenarios", "",
             "Inclined walls (gamma from the vertical: + overhang, - leaning back), other headings "
             "and speed steps, at the defaults. 'FLCT faster' compares settling times.", "",
             md_table(["scenario", "gamma (deg)", "FLCT run", "FLCT settling (s)", "FLCT lateral RMS (m)",
                       "FLCT min margin (Pa)", "PID run", "PID settling (s)", "PID lateral RMS (m)",
                       "PID min margin (Pa)", "FLCT faster"], rows), ""]
    if notes:
        lines += ["Runs that did not complete or did not settle:", "", *notes, ""]
    return lines


def park(params: Params, psi_rad: float, dp_pa: float, duration_s: float = PARK_DURATION_S):
    """A parked robot (sprockets commanded to zero, fan held) at dp_pa: the first plant event
    and when, and how far the robot moved by then (or by the end)."""
    from sitl.plant import Plant

    plant = Plant.steady(params, dp_pa, 0.0, 0.0, psi_rad)
    substeps = max(1, int(round(params.plant_rate_hz / params.ctrl_rate_hz)))
    n = int(round(duration_s * params.ctrl_rate_hz))
    for _ in range(n):
        plant.step(0.0, 0.0, plant.fan_hold_rpm, substeps)
        if plant.events:
            break
    tr = plant.truth()
    return plant.events, tr.t_s, math.hypot(tr.x_m, tr.y_m), math.hypot(tr.vx_mps, tr.vy_mps), tr.dp_pa


def section_below(defaults: Params, quick: bool) -> list[str]:
    from companion.model import RobotModel
    from sitl.plant import SLID_TIME_S

    p = defaults.replace(estimator="truth")
    model = RobotModel(p)
    headings = PARK_HEADINGS_DEG[:1] if quick else PARK_HEADINGS_DEG
    factors = PARK_FACTORS[:1] if quick else PARK_FACTORS
    rows = []
    held_below, slid_above = [], []
    for hd in headings:
        psi = math.radians(hd)
        cond = model.dp_min_conditions(psi, a=0.0)
        static = {k: cond[k] for k in ("slip", "tipping", "steering")}
        binding = max(static, key=static.get)
        thr = static[binding]
        static_txt = ", ".join(f"{k} {v:.0f}" for k, v in static.items())
        for fct in factors:
            dp = fct * thr
            violated = ", ".join(k for k, v in static.items() if v > dp) or "none"
            try:
                ev, t_end, moved, speed, dp_end = park(p, psi, dp)
            except ValueError as e:
                rows.append([f"{hd:g}", static_txt, binding, f"{fct:g}", f"{dp:.0f}", violated, f"error: {e}",
                             "", "", ""])
                continue
            evs = ", ".join(f"{k} at {t:.2f} s" for k, t in sorted(ev.items(), key=lambda kv: kv[1])) or "none"
            rows.append([f"{hd:g}", static_txt, binding, f"{fct:g}", f"{dp:.0f}", violated, evs,
                         f"{t_end:.2f}", f"{moved * 100:.1f}", f"{speed * 1000:.1f}"])
            if fct < 1.0 and not ev:
                held_below.append(f"{hd:g} deg at {fct:g}x")
            if fct > 1.0 and ev:
                slid_above.append(f"{hd:g} deg at {fct:g}x ({evs})")
    lines = ["", "## 7. Below the minimum safe pressure: a parked robot", "",
             "The closed loop never asks for less than dp_min (with the 'paper' set-point, Ks dp_min), "
             "so this check drives the plant "
             f"directly: a robot parked on the wall (gamma = {p.gamma_deg:g} deg; sprockets commanded "
             "to zero, fan held "
             "at the speed of the initial pressure), started at a fraction of the binding static "
             "condition of eq. 35 (slip, tipping, steering; no acceleration), run for "
             f"{PARK_DURATION_S:g} s or to the first plant event. The plant stamps 'slid' once the "
             f"centre has moved unlike its tracks for {SLID_TIME_S:g} s without a break, so a slide "
             "begins that long before its stamp. For reference, dp_min at a_max "
             "(what the set-point is built on) is "
             + ", ".join(f"{model.dp_min(math.radians(h)):.0f} Pa at {h:g} deg" for h in headings) + ".", "",
             md_table(["heading (deg)", "static conditions (Pa)", "binding", "factor", "dp (Pa)",
                       "conditions violated", "plant events", "ended at (s)", "moved (cm)",
                       "speed at end (mm/s)"], rows), ""]
    below = [r for r in rows if float(r[3]) < 1.0]
    n_ev = sum(1 for r in below if r[6] != "none" and not r[6].startswith("error"))
    lines.append(f"Below the threshold the plant reported an event in {n_ev} of {len(below)} run(s)"
                 + (f"; it held without an event at {', '.join(held_below)}" if held_below else "")
                 + "." + (f" Above it, events still occurred: {'; '.join(slid_above)}." if slid_above else
                          (" Above the threshold no event occurred." if any(float(r[3]) > 1.0 for r in rows) else "")))
    lines.append("")
    return lines


# ---------------------------------------------------------------------------------------
# Entry point
# ---------------------------------------------------------------------------------------
def write_report(out: Path = Path("docs/reproduction.md"), scenarios: list[str] | None = None,
                 quick: bool = False) -> Path:
    """Run the simulator and write the Markdown report at ``out`` (figures in
    ``out.parent / 'figures'``). ``scenarios`` replaces the paper scenarios of sections 2-3;
    ``quick`` runs two of them and one row of each later section. Returns ``out``."""
    out = Path(out)
    out_dir = out.parent
    figdir = out_dir / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    defaults = Params()
    names = list(scenarios) if scenarios else list(QUICK_SCENARIOS if quick else PAPER_SCENARIOS)
    runs = {(n, c): run_case(n, c, with_log=True) for n in names for c in CONTROLLERS}

    lines = section_header(defaults, quick)
    lines += section_paper(names, runs, figdir, out_dir)
    lines += section_rules(defaults, figdir, out_dir, quick)
    lines += section_suction(quick)
    lines += section_others(quick)
    lines += section_below(defaults, quick)
    text = "\n".join(lines).rstrip() + "\n"
    out.write_text(text, encoding="utf-8")
    return out
