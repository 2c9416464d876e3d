"""Section 6 of the reproduction report: the three readings of the paper's Table 1 as rule
bases of the gain scheduler, each at the defaults' gains and at its own tuned gains.

Each rule base's own gains come from the same random search (sitl/tuning.py, `sitl tune
flct --rules R --write`), stored in sitl/tuned_gains.toml; the report re-measures them on
the search's own scenarios and objective, so the comparison is the search's, not a claim.
"""

from __future__ import annotations

from pathlib import Path

from companion.fuzzy_reference import RULE_NAMES
from companion.params import Params
from sitl.plots import render_surfaces
from sitl.report_anatomy import settled_text
from sitl.report_runs import Case, Outcome
from sitl.report_verdicts import fmt
from sitl.tables import markdown
from sitl.tuning import FLCT_GAINS, LIMITS, OBJECTIVE, read_tuned


def _score(outs: list[Outcome]) -> float:
    """The search's objective (sitl/tuning.py) from the report's own runs."""
    total = 0.0
    for o in outs:
        st, rms = o.get("settling_time_s"), o.get("lateral_rms_m")
        total += 10.0 if (st is None or not o.get("completed")) else st / LIMITS[o.scenario] + rms / 0.005
    return total


def rule_cases(quick: bool) -> list[Case]:
    tuned = read_tuned()
    out = []
    for rb in _names(quick):
        for s in _scenarios(quick):
            out.append(Case.of(s, "flct", {"fuzzy_rules": rb}))
            if rb in tuned:
                out.append(Case.of(s, "flct", {"fuzzy_rules": rb, **tuned[rb]["gains"]}))
    return out


def _names(quick: bool) -> list[str]:
    return [Params().fuzzy_rules] if quick else list(RULE_NAMES)


def _scenarios(quick: bool) -> list[str]:
    return list(LIMITS)[:1] if quick else list(LIMITS)


def section_rules(defaults: Params, res: dict[Case, Outcome], figdir: Path, out_dir: Path,
                  quick: bool) -> list[str]:
    tuned = read_tuned()
    names, scns = _names(quick), _scenarios(quick)
    rows, scores = [], {}
    for rb in names:
        for which, extra in (("defaults' gains", {}), ("own tuned gains", tuned.get(rb, {}).get("gains"))):
            if extra is None:
                rows.append([rb, which, *(["not tuned"] * len(scns)), "-"])
                continue
            outs = [res[Case.of(s, "flct", {"fuzzy_rules": rb, **extra})] for s in scns]
            sc = _score(outs)
            scores[(rb, which)] = sc
            rows.append([rb + (" (default)" if rb == defaults.fuzzy_rules else ""), which,
                         *(settled_text(o) for o in outs), f"{sc:.2f}"])
    lines = ["", "## 6. Rule bases of the gain scheduler, each at its own tuned gains", "",
             "Table 1 of the paper can be read three ways (companion/rules/): as 'printed' (rows "
             "e_psi, columns ey), 'transposed' (rows ey), and 'prose', a table this project built "
             "from the text of 3.2.2 (Ky grows with the lateral error, Kpsi with the heading error; its Kp column follows "
             "Table 1's Ky pattern), which is therefore ours rather than a reading of the table. "
             "The shipped gains were tuned for 'prose', so each rule base also runs at its own best "
             "gains from the same search. FLCT 'ours' otherwise, on the truth; settling times (s) "
             "and the search's objective (lower is better).", "",
             markdown(["rule base", "gains", *scns, "objective"], rows), ""]
    lines += _search_text(tuned, names)
    own = {rb: scores.get((rb, "own tuned gains")) for rb in names}
    if len(names) > 1 and all(v is not None for v in own.values()):
        best = min(own, key=own.get)
        lines.append(f"At their own tuned gains the ranking by the objective is "
                     + " < ".join(f"{rb} ({own[rb]:.2f})" for rb in sorted(own, key=own.get))
                     + f"; the default '{defaults.fuzzy_rules}' "
                     + ("ranks first." if best == defaults.fuzzy_rules else f"does not: '{best}' ranks first."))
        lines.append("")
    if not quick:
        lines += ["Gain surfaces of each rule base (reference Mamdani inference, in physical "
                  "units at the default gain ranges):", ""]
        for rb in names:
            fp = render_surfaces(rb, figdir / f"rules_{rb}.png", params=defaults)
            lines += [f"![gain surfaces, rule base {rb}]({fp.relative_to(out_dir).as_posix()})", ""]
    return lines


def _search_text(tuned: dict, names: list[str]) -> list[str]:
    rows = []
    for rb in names:
        d = tuned.get(rb)
        if d is None:
            rows.append([rb, "-", "-", "-", f"not tuned: `sitl tune flct --rules {rb} --write`"])
            continue
        gains = ", ".join(f"{k}={fmt(float(d['gains'][k]), '{:.4g}')}" for k in FLCT_GAINS if k in d["gains"])
        rows.append([rb, str(d["samples"]), str(d["seed"]), f"{d['score']:.2f}", gains])
    return ["The search (sitl/tuning.py): configurations drawn log-uniformly over the scheduled "
            "gain ranges, Kx, the twist feedback gains and the fuzzy input ranges (with one seed, "
            "every rule base is tried on the same candidate gains); objective: "
            + OBJECTIVE + ". Reproduce a row with `sitl tune flct --rules R --samples N --seed S "
            "--write` (about 3 s per configuration on one core of the reference machine).", "",
            markdown(["rule base", "samples", "seed", "best objective in the search", "gains found"], rows), ""]
