"""The anatomy of the report's result: the paper's controllers as printed, each of our
additions alone on top of them, and all together (companion/presets.py), for FLCT and PID,
on the ideal estimate ('truth') and on the EKF with the default sensors ('estimate').

The paper's figures come from two kinds of runs (a scenario's [paper] kind): its own
simulations, compared here with the runs on the truth, and its hardware experiments (UWB
and IMU), compared with the runs on the estimate. An addition that reads a quantity no
sensor aboard measures (the lateral speed) runs on the simulator's oracle only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from companion.presets import ADDITIONS, preset_overrides
from sitl.report_runs import CONTROLLERS, CTRL_LABEL, Case, Outcome
from sitl.report_verdicts import fmt
from sitl.tables import markdown

MODES = {"truth": "truth", "estimate": "ekf", "oracle": "oracle"}  # column -> estimator
COMPARED_ON = {"simulation": "truth", "experiment": "estimate"}
LATE_S = 3.0  # a run that entered the settling band this close to its end is flagged


@dataclass(frozen=True)
class Config:
    """A row of the anatomy: parameter overrides and the modes it runs in."""
    label: str
    overrides: tuple[tuple[str, Any], ...]
    modes: tuple[str, ...]

    def case(self, scenario: str, controller: str, mode: str) -> Case:
        return Case.of(scenario, controller, {**dict(self.overrides), "estimator": MODES[mode]})


def configs(controller: str, quick: bool = False) -> list[Config]:
    """The paper's configuration, each addition that acts on this controller alone on top of
    it, and ours (the defaults); ours once more on the oracle. ``quick`` (the tests' cut-down
    report) runs the single additions on the truth only."""
    paper = preset_overrides("paper")
    alone = ("truth",) if quick else ("truth", "estimate")
    rows = [Config("paper (as printed)", tuple(sorted(paper.items())), ("truth", "estimate"))]
    for a in ADDITIONS:
        if controller not in a.controllers:
            continue
        ov = {k: v for k, v in paper.items() if k != a.param}
        label = f"paper + {a.key}"
        if a.needs_oracle:
            # it corrects the drivable heading: on top of that one, on the oracle's lateral speed
            ov.pop("reference_heading", None)
            rows.append(Config(label + " (with drivable heading; oracle)", tuple(sorted(ov.items())), ("oracle",)))
        else:
            rows.append(Config(label, tuple(sorted(ov.items())), alone))
    rows.append(Config("ours (all additions)", (), ("truth", "estimate")))
    rows.append(Config("ours on the oracle", (), ("oracle",)))
    return rows


def cases(names: list[str], quick: bool = False) -> list[Case]:
    return [cfg.case(n, c, m) for n in names for c in CONTROLLERS for cfg in configs(c, quick)
            for m in cfg.modes]


def settled_text(o: Outcome | None) -> str:
    """Settling time, or why there is none: the run's end state."""
    if o is None:
        return "n/a"
    if o.error:
        return f"error: {o.error}"
    ev = [k for k in ("slid", "detached", "tipped") if o.get(k)]
    if ev or not o.get("completed"):
        return "ended early" + (f" ({', '.join(ev)})" if ev else "")
    ts = o.get("settling_time_s")
    if ts is not None:
        held = (o.get("sim_time_s") or ts) - ts
        # a band entered in the run's last seconds is a settling time only by the definition
        return f"{ts:.2f}" + (f" (in the band only for the last {held:.1f} s)" if held < LATE_S else "")
    return (f"- (tail ey {fmt(_mm(o.get('lateral_rms_tail_m')), '{:.1f}')} mm, "
            f"e_psi {fmt(o.get('heading_rms_tail_deg'), '{:.1f}')} deg)")


def _mm(v):
    return None if v is None else 1000.0 * v


def _cell(res: dict[Case, Outcome], cfg: Config, name: str, ctrl: str, mode: str) -> str:
    if mode == "truth" and "oracle" in cfg.modes:
        mode = "oracle"
    if mode not in cfg.modes:
        return "n/a (needs the oracle)" if "oracle" in cfg.modes else "n/a (quick mode)"
    return settled_text(res.get(cfg.case(name, ctrl, mode)))


def section_anatomy(names: list[str], res: dict[Case, Outcome], paper: dict[str, dict],
                    quick: bool = False) -> list[str]:
    lines = ["", "## 3. Anatomy: the paper's controllers, each addition alone, all together", "",
             "Settling time (s) of each configuration (companion/presets.py; section 1 lists the "
             "additions), on the ideal estimate of the sensed states ('truth') and on the EKF fed "
             "by the default sensor models ('estimate'). A run that does not settle shows '-' "
             "with its lateral and heading RMS over the last third of the run. 'paper + X' is the "
             "paper's configuration with addition X at our value. The sideslip learning reads the "
             "lateral speed, which no sensor aboard measures: its rows run on the simulator's "
             "oracle (plant's lateral speed), shown in the truth column, and 'ours' in the truth "
             "and estimate columns runs without it.", ""]
    for name in names:
        pp = paper.get(name, {})
        kind = pp.get("kind", "simulation")
        pts = pp.get("settling_time_s")
        lines += [f"### {name}", "",
                  f"The paper reports about {fmt(pts, '{:g}')} s from its {kind}; compared here "
                  f"with the runs on the {COMPARED_ON[kind]}.", ""]
        rows = []
        for ctrl in CONTROLLERS:
            for cfg in configs(ctrl, quick):
                rows.append([f"{CTRL_LABEL[ctrl]} {cfg.label}", _cell(res, cfg, name, ctrl, "truth"),
                             _cell(res, cfg, name, ctrl, "estimate")])
        lines += [markdown(["configuration", "truth: settling (s)", "estimate: settling (s)"], rows), ""]
    return lines


def headline(names: list[str], res: dict[Case, Outcome], paper: dict[str, dict]) -> list[str]:
    """Section 2: paper against ours on the runs each of the paper's figures is compared with,
    and the sentences that state the comparison."""
    ours = {c: next(g for g in configs(c) if g.label.startswith("ours (")) for c in CONTROLLERS}
    printed = {c: configs(c)[0] for c in CONTROLLERS}
    rows, within, faster = [], {"ours": [], "paper": []}, []
    for name in names:
        pp = paper.get(name, {})
        kind, pts = pp.get("kind", "simulation"), pp.get("settling_time_s")
        mode = COMPARED_ON[kind]
        o = {(c, k): res.get(cfg.case(name, c, mode)) for c in CONTROLLERS
             for k, cfg in (("paper", printed[c]), ("ours", ours[c]))}
        for k in ("paper", "ours"):
            ts = o[("flct", k)].get("settling_time_s") if o[("flct", k)] else None
            within[k].append((name, kind, ts is not None and pts is not None and ts <= pts, ts, pts))
        tf, tp = (o[(c, "ours")].get("settling_time_s") for c in CONTROLLERS)
        faster.append(tf is not None and (tp is None or tf < tp))
        rows.append([name, f"{kind} ({mode})", fmt(pts, "{:g}"),
                     settled_text(o[("flct", "paper")]), settled_text(o[("flct", "ours")]),
                     settled_text(o[("pid", "paper")]), settled_text(o[("pid", "ours")])])
    lines = ["", "## 2. Headline: the paper's figures against the runs they compare with", "",
             markdown(["scenario", "paper's figure from (our runs on)", "paper (s)", "FLCT paper",
                       "FLCT ours", "PID paper", "PID ours"], rows), ""]
    lines += [_claim(within, "simulation", "the truth"), "", _claim(within, "experiment", "the estimate"), "",
              f"FLCT 'ours' settles faster than PID 'ours' in {sum(faster)} of {len(names)} of these "
              "scenarios on the runs above.", ""]
    return lines


def _claim(within: dict[str, list], kind: str, on: str) -> str:
    """The sentence about beating the paper's reported time for one kind of figure."""
    rows = {k: [r for r in v if r[1] == kind] for k, v in within.items()}
    n = len(rows["ours"])
    if n == 0:
        return f"(No scenario compares with the paper's {kind}s in this report.)"
    k_ours, k_paper = (sum(1 for r in rows[k] if r[2]) for k in ("ours", "paper"))
    missed = [f"{r[0]} ({'not settled' if r[3] is None else f'{r[3]:.2f} s'} against {r[4]:g} s)"
              for r in rows["ours"] if not r[2]]
    verdict = ("it settles within the paper's reported time in every one" if k_ours == n else
               "the claim that it settles within the paper's reported time does not hold for "
               + ", ".join(missed))
    return (f"**Against the paper's {kind}s** (FLCT on {on}): 'ours' settles within the paper's "
            f"reported time in {k_ours} of {n} scenarios, the paper's controller as printed in "
            f"{k_paper} of {n}; {verdict}.")
