"""The reproduction report: every number it states is measured by running the simulator.

    sitl report [--out docs/reproduction.md] [--workers N]

writes a Markdown file and its PNG figures (in ``figures/`` next to it). The report holds
no date and no wall-clock time, so regenerating it at the same parameters gives the same
file and a change of defaults shows as a readable diff. Its headline configuration is
'ours' (the defaults); 'paper' is the paper's controllers as printed (companion/presets.py).
Runs compared with the paper's simulations use ``estimator=truth`` (the ideal estimate of
the sensed states), runs compared with its experiments ``estimator=ekf``.

Sections:
 1. how it was made: the configuration, our additions, every controller default;
 2. headline: the paper's figures against the runs they compare with, and the verdicts;
 3. anatomy: paper, each addition alone on top of it, ours; FLCT and PID; truth and estimate;
 4. the paper's scenarios in detail, FLCT against PID, and 5. their figures (paths read back
    from each run's MCAP log);
 6. the rule bases of the gain scheduler, each at its own tuned gains;
 7. the readings of the paper: each choice against its alternative;
 8. the suction set-point: the paper's worst-case rule against the traction-based one;
 9. every other shipped scenario; 10. a parked robot below the minimum safe pressure.

``write_report(out, quick=True)`` runs a cut-down version (two scenarios, one row of the
later sections) for the tests. The runs are made in parallel processes (sitl/report_runs.py
run_cases); sections are written by sitl/report_paper.py (1, 4, 5), report_anatomy.py (2, 3),
report_rules.py (6), report_choices.py (7) and report_studies.py (8-10).
"""

from __future__ import annotations

from pathlib import Path

from companion.params import Params
from sitl.report_anatomy import cases as anatomy_cases
from sitl.report_anatomy import headline, section_anatomy
from sitl.report_choices import choice_cases, section_choices
from sitl.report_paper import section_header, section_paper
from sitl.report_rules import rule_cases, section_rules
from sitl.report_runs import CONTROLLERS, PAPER_SCENARIOS, QUICK_SCENARIOS, Case, run_cases
from sitl.report_studies import section_below, section_others, section_suction
from sitl.report_verdicts import _less, fmt  # noqa: F401  (the report's helpers, as sitl.report.*)


def _detail_case(name: str, controller: str) -> Case:
    """A paper scenario in detail: on the runs its paper figure compares with, log read back."""
    from sitl import scenario

    kind = scenario.load(name).paper.get("kind", "simulation")
    return Case.of(name, controller, {"estimator": "ekf" if kind == "experiment" else "truth"}, with_log=True)


def write_report(out: Path = Path("docs/reproduction.md"), scenarios: list[str] | None = None,
                 quick: bool = False, workers: int | None = None) -> Path:
    """Run the simulator and write the Markdown report at ``out`` (figures in
    ``out.parent / 'figures'``). ``scenarios`` replaces the paper scenarios of sections 2-5;
    ``quick`` runs two of them and one row of each later section; ``workers`` processes run
    the cases (default: the CPUs). Returns ``out``."""
    from sitl import scenario

    out = Path(out)
    out_dir = out.parent
    figdir = out_dir / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    defaults = Params()
    names = list(scenarios) if scenarios else list(QUICK_SCENARIOS if quick else PAPER_SCENARIOS)
    paper = {n: scenario.load(n).paper for n in names}
    detail = {(n, c): _detail_case(n, c) for n in names for c in CONTROLLERS}
    res = run_cases([*anatomy_cases(names, quick), *detail.values(), *rule_cases(quick),
                     *choice_cases(quick)], workers)
    runs = {k: res[c] for k, c in detail.items()}

    lines = section_header(defaults, quick)
    lines += headline(names, res, paper)
    lines += section_anatomy(names, res, paper, quick)
    lines += section_paper(names, runs, figdir, out_dir)
    lines += section_rules(defaults, res, figdir, out_dir, quick)
    lines += section_choices(defaults, res, quick)
    lines += section_suction(quick)
    lines += section_others(quick)
    lines += section_below(defaults, quick)
    text = "\n".join(lines).rstrip() + "\n"
    out.write_text(text, encoding="utf-8")
    return out
