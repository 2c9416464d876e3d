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

Sections 1-3 are written by sitl/report_paper.py, 4-7 by sitl/report_studies.py, from runs
made by sitl/report_runs.py and judged by sitl/report_verdicts.py; the figures are drawn by
sitl/plots.py and the tables printed by sitl/tables.py.
"""

from __future__ import annotations

from pathlib import Path

from companion.params import Params
from sitl.report_paper import section_header, section_paper
from sitl.report_runs import CONTROLLERS, PAPER_SCENARIOS, QUICK_SCENARIOS, run_case
from sitl.report_studies import section_below, section_others, section_rules, section_suction
from sitl.report_verdicts import _less, fmt  # noqa: F401  (the report's helpers, as sitl.report.*)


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
