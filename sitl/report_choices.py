"""Section 7 of the reproduction report: every reading of the paper this project had to
choose, with the alternative and its measured effect.

The paper's text contradicts itself in places (the terms of eq. 35, the orientation of
Table 1) and leaves numbers out (the membership functions, the seal ratio, the support
wheels, the twist limits). Each choice is one parameter; ``READINGS`` lists them once, and
the report runs ours against the alternative.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from companion.model import RobotModel
from companion.params import Params
from sitl.report_anatomy import settled_text
from sitl.report_runs import Case, Outcome
from sitl.report_verdicts import fmt
from sitl.tables import markdown

SCENARIOS = ("paper_straight", "paper_circle")
HEADINGS_DEG = (0.0, 45.0, 90.0, -90.0)  # sideways, 45 deg up, up, down


@dataclass(frozen=True)
class Reading:
    """A choice where the paper is contradictory or silent."""
    what: str
    paper: str  # what the paper prints or gives
    ours: str  # our reading, and why
    alternative: tuple[tuple[str, Any], ...]  # parameter values of the alternative
    alt_label: str
    dp_min: bool = False  # it changes dp_min: show it at a few headings


READINGS: tuple[Reading, ...] = (
    Reading("dp_min steering term", "eq. 34-35: G cos(gamma) sin(psi) / ((mu + mu_delta/k_s) Ap)",
            "the lateral balance written just before it (eq. 33, F1' + F2' = G cos(gamma) cos(psi) + m a_y): "
            "abs(cos psi) with the lateral coefficients mu_t, mu_delta_t (`dp_min_steering=balance`)",
            (("dp_min_steering", "printed"),), "as printed", dp_min=True),
    Reading("dp_min lengthwise tipping term", "eq. 32 and 35: 2(n-1)/((n+1) l)",
            "6(n-1)/((n+1) l), the support-wheel load of eq. 31 times 2n (`dp_min_tipping=derived`)",
            (("dp_min_tipping", "printed"),), "as printed", dp_min=True),
    Reading("seal ratio k_s", "the seal carries 1/k_s of the chamber's force; no value (its Ks = 2 is "
            "the safety factor)", "geometric: the pressure falls linearly across the seal edge, k_s = 2.795 "
            "for Table 2 (`seal_ratio=0`)", (("seal_ratio", 2.0),), "k_s = 2", dp_min=True),
    Reading("support wheels per track n", "not given", "5, typical of a 0.28 m track (`n_support`)",
            (("n_support", 3),), "n = 3", dp_min=True),
    Reading("traction condition of dp_min", "summed over both tracks (eq. 35)",
            "the paper's (`dp_min_form=summed`); the lighter track saturates first in straight motion, "
            "so 'per_track' is offered", (("dp_min_form", "per_track"),), "per track", dp_min=True),
    Reading("orientation of Table 1", "rows e_psi, columns ey; its prose (3.2.2) disagrees",
            "the table built from the prose (`fuzzy_rules=prose`); section 6 compares all three at "
            "their own gains", (("fuzzy_rules", "printed"),), "as printed, at our gains"),
    Reading("lateral error range of the fuzzy inputs", "no numbers (Fig. 8 unlabelled)",
            "a lateral error of 0.05 m is fully 'big' (`fuzzy_ey_range_m`), by tuning",
            (("fuzzy_ey_range_m", 0.2),), "0.2 m (the paper's starting offset)"),
    Reading("heading error range of the fuzzy inputs", "no numbers",
            "a heading error of 30 deg is fully 'big' (`fuzzy_epsi_range_deg`), by tuning",
            (("fuzzy_epsi_range_deg", 10.0),), "10 deg"),
    Reading("limits of the desired twist", "none given (eq. 40 is unbounded)",
            "v_d within 0.3 m/s, psi_dot_d within 1 rad/s (`v_max_mps`, `yaw_rate_max_rps`): below the "
            "sprocket limit of 0.405 m/s", (("v_max_mps", 5.0), ("yaw_rate_max_rps", 20.0)),
            "5 m/s, 20 rad/s (not binding)"),
)


def choice_cases(quick: bool) -> list[Case]:
    scns = SCENARIOS[:1] if quick else SCENARIOS
    reads = READINGS[:1] if quick else READINGS
    return [Case.of(s, "flct", ov) for s in scns for ov in ({}, *(dict(r.alternative) for r in reads))]


def _dp_text(p: Params) -> str:
    m = RobotModel(p)
    return ", ".join(f"{m.dp_min(math.radians(h)):.0f}" for h in HEADINGS_DEG)


def _dp_change(a: Params, b: Params, n: int = 360) -> str:
    """Where over all headings dp_min differs between two parameter sets, and by how much."""
    ma, mb = RobotModel(a), RobotModel(b)
    d = [(mb.dp_min(2 * math.pi * k / n) - ma.dp_min(2 * math.pi * k / n), 360.0 * k / n) for k in range(n)]
    changed = [x for x in d if abs(x[0]) >= 0.5]
    if not changed:
        return "dp_min unchanged at every heading"
    big = max(changed, key=lambda x: abs(x[0]))
    return (f"dp_min differs at {len(changed)} of {n} headings, by up to {big[0]:+.0f} Pa "
            f"(at {math.remainder(big[1], 360.0):g} deg)")


def _effect(o: Outcome) -> str:
    return (f"{settled_text(o)}; margin {fmt(o.get('min_pressure_margin_pa'), '{:.0f}')} Pa, "
            f"fan {fmt(o.get('fan_effort'), '{:.3f}')}")


def section_choices(defaults: Params, res: dict[Case, Outcome], quick: bool) -> list[str]:
    scns = SCENARIOS[:1] if quick else SCENARIOS
    reads = READINGS[:1] if quick else READINGS
    rows = []
    for r in reads:
        alt = dict(r.alternative)
        dp = (f" dp_min {_dp_text(defaults)} -> {_dp_text(defaults.replace(**alt))} Pa; "
              f"{_dp_change(defaults, defaults.replace(**alt))}." if r.dp_min else "")
        effects = "; ".join(f"{s}: {_effect(res[Case.of(s, 'flct', {})])} -> {_effect(res[Case.of(s, 'flct', alt)])}"
                            for s in scns)
        rows.append([r.what, r.paper, r.ours, r.alt_label + " (" + ", ".join(f"{k}={v}" for k, v in alt.items())
                     + ")", (dp + " " + effects).strip()])
    vr = 0.075  # the paper circle's speed
    lo, hi = (vr * defaults.Ky_min * 0.2, vr * defaults.Ky_max * 0.2)
    return ["", "## 7. Readings of the paper: each choice against its alternative", "",
            "Where the paper contradicts itself or gives no number, this project chose; each choice "
            "is one parameter. Measured effect: FLCT 'ours' on the truth, ours -> the alternative "
            "(settling time in s, or the tail RMS of a run that does not settle; lowest pressure "
            "margin dp - dp_min, the margin measured against the run's own dp_min; fan effort). "
            f"dp_min is given at headings {', '.join(f'{h:g}' for h in HEADINGS_DEG)} deg "
            "(sideways, 45 deg up, up, down) on the vertical wall.", "",
            markdown(["choice", "the paper", "ours", "alternative", "measured effect"], rows), "",
            f"The twist limits bind at the start of every approach: 0.2 m off the paper circle "
            f"(0.075 m/s), vr Ky ey is {lo:.1f} to {hi:.1f} rad/s over the scheduled Ky range "
            f"({defaults.Ky_min:g}-{defaults.Ky_max:g} 1/m^2), against the {defaults.yaw_rate_max_rps:g} "
            "rad/s limit, so there the scheduled Ky has no effect until |ey| is a few centimetres.",
            "",
            "Model-side extensions kept in every configuration (docs/model.md): the seal's drag in "
            "the computed torque, the skid-turn solver for s0, the braking condition of dp_min, the "
            "fan's square-law feed-forward in place of the paper's linear K_f p_psi.", ""]
