"""Sections 8-10 of the reproduction report: the suction set-point rules, the other shipped
scenarios, and a parked robot below the minimum safe pressure."""

from __future__ import annotations

import math

import numpy as np

from companion.params import Params
from sitl.report_runs import (CONTROLLERS, CTRL_LABEL, PAPER_SCENARIOS, PARK_DURATION_S, PARK_FACTORS,
                              PARK_HEADINGS_DEG, SUCTION_SCENARIOS, park, run_case)
from sitl.report_verdicts import _less, flags, fmt
from sitl.tables import markdown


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
    lines = ["", "## 8. Suction set-point: the paper's rule against traction-based", "",
             "'paper' holds Ks dp_min(psi) with the worst-case acceleration a_max at every instant; "
             "'traction' holds Ks times the pressure that covers the traction the trajectory "
             "controller asks for now (plus a reserve), never below the static conditions times Ks. "
             "FLCT on the truth, all else at the defaults. The margin is dp - dp_min(psi) at a_max, so a "
             "negative margin under 'traction' means the pressure went below the paper's "
             "worst-case requirement; the flags say whether the robot actually slid.", "",
             markdown(["scenario", "mean set-point paper (Pa)", "mean set-point traction (Pa)",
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
    lines = ["", "## 9. The other shipped scenarios", "",
             "Inclined walls (gamma from the vertical: + overhang, - leaning back), other headings "
             "and speed steps, at the defaults, on the truth. 'FLCT faster' compares settling times.", "",
             markdown(["scenario", "gamma (deg)", "FLCT run", "FLCT settling (s)", "FLCT lateral RMS (m)",
                       "FLCT min margin (Pa)", "PID run", "PID settling (s)", "PID lateral RMS (m)",
                       "PID min margin (Pa)", "FLCT faster"], rows), ""]
    if notes:
        lines += ["Runs that did not complete or did not settle:", "", *notes, ""]
    return lines


def section_below(defaults: Params, quick: bool) -> list[str]:
    from companion.model import RobotModel
    from sitl.plant import SLIDE_DISTANCE_M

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
    lines = ["", "## 10. Below the minimum safe pressure: a parked robot", "",
             "The closed loop never asks for less than dp_min (with the 'paper' set-point, Ks dp_min), "
             "so this check drives the plant "
             f"directly: a robot parked on the wall (gamma = {p.gamma_deg:g} deg; sprockets commanded "
             "to zero, fan held "
             "at the speed of the initial pressure), started at a fraction of the binding static "
             "condition of eq. 35 (slip, tipping, steering; no acceleration), run for "
             f"{PARK_DURATION_S:g} s or to the first plant event. The plant stamps 'slid' once the "
             f"body has slid {SLIDE_DISTANCE_M * 100:g} cm where its tracks do not take it in one "
             "episode, so a slide begins a little before its stamp. For reference, dp_min at a_max "
             "(what the set-point is built on) is "
             + ", ".join(f"{model.dp_min(math.radians(h)):.0f} Pa at {h:g} deg" for h in headings) + ".", "",
             markdown(["heading (deg)", "static conditions (Pa)", "binding", "factor", "dp (Pa)",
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
