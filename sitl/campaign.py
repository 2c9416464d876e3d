"""`sitl campaign`: Monte-Carlo campaigns of independent runs on Dask.

    sitl campaign SPEC.toml [--out RESULTS] [--scheduler ADDRESS] [--workers N] [--resume]
                            [--log-failed DIR] [--limit N] [--dry-run]
    sitl campaign report RESULTS [--out DIR]

A campaign is scenarios x controllers x estimator modes x samples of parameter
distributions. Each run is one `sitl run` (its exact command is in its row); runs go to a
Dask LocalCluster (one single-threaded worker process per core) or, with ``--scheduler``,
to an existing cluster (`dask scheduler`, then `dask worker tcp://HOST:8786` on each
machine). Rows are appended to RESULTS (a directory of Parquet files, default
runs/campaign-NAME.parquet) as runs finish: Ctrl-C or a killed worker loses nothing
finished, and ``--resume`` runs only what is not there yet (by run id: a hash of the run's
scenario, controller and assignments). ``--log-failed DIR`` keeps the MCAP logs of the runs
that do not pass (flown again with the log on; a passing run writes no log).

The spec (TOML)::

    name = "robustness"                # default: the file's stem
    description = "..."
    scenarios = ["paper_straight", "paper_circle"]   # shipped names or .toml paths
                                       # (relative to the spec's directory)
    controllers = ["flct", "pid"]      # default ["flct"]
    estimators = ["ekf", "truth"]      # default ["ekf"]; also "oracle"
    samples = 250                      # draws per scenario (x controllers x estimators)
    seed = 20240101                    # base seed of the draws and the sensor seeds
    nominal = true                     # also one unperturbed run per combination (default)

    [params]                           # fixed assignments for every run
    gamma_deg = 30.0                   #   NAME: the belief and the plant both
    "plant.mu" = 0.5                   #   plant.NAME: the plant alone

    [vary]                             # the drawn factors, one per parameter
    "plant.m" = { dist = "uniform", rel = 0.3 }      # the plant's mass, +-30% of the belief
    "plant.mu" = { dist = "normal", rel = 0.1 }      # sd 10% of the belief, cut at 3 sd
    "plant.leak_amp" = { dist = "uniform", abs = 0.05 }   # +-0.05 around the belief
    "gamma_deg" = { dist = "uniform", lo = -10, hi = 10 } # absolute bounds (uniform only)
    "K_shear" = { dist = "normal", abs = 0.002, clip = 2 } # shared: belief and plant

``plant.NAME`` draws a physical parameter (groups robot, wall, fan, motor) for the plant
alone, the controllers keep their belief; ``NAME`` changes the belief and the plant together.
Spreads are around the scenario's belief (its [params], then the spec's [params]). A spec
is refused, naming the entry, for an unknown parameter, a plant-only draw of a parameter
that is not physical, a parameter that is not real-valued, or a spread whose extremes
(uniform: +-1; normal: +-clip sd) leave the parameter's physical range on any scenario.
Sample k of every scenario, controller and estimator sees the same draws and the same
sensor seed (parameter ``seed``, a hash of the base seed and k; the nominal run uses the
base seed): sitl/campaign_spec.py.

A run passes when it completed, with no slid, detached or tipped, a true pressure margin
(against the plant's own dp_min) >= 0, and over the last third of the run a lateral RMS
under 1 cm and a heading RMS under 1 deg (sitl/campaign_run.py). The report
(sitl/campaign_report.py) gives pass rates overall and per factor, the worst runs with their
commands, settling times against the nominal run, and PNG plots.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sitl import campaign_spec


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="sitl campaign", description="Monte-Carlo campaigns on Dask.",
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("spec", help="the campaign spec (TOML); `sitl campaign report RESULTS` for a report")
    ap.add_argument("--out", metavar="RESULTS", help="results directory (default runs/campaign-NAME.parquet)")
    ap.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://HOST:8786 "
                    "(default: a LocalCluster on this machine)")
    ap.add_argument("--workers", type=int, metavar="N", help="LocalCluster worker processes (default: one per core)")
    ap.add_argument("--resume", action="store_true", help="skip the runs already in RESULTS")
    ap.add_argument("--log-failed", metavar="DIR", help="write the MCAP log of each run that does not pass into DIR")
    ap.add_argument("--limit", type=int, metavar="N", help="only N of the runs, spread evenly over the "
                    "campaign (a slice, to measure; --resume later runs the rest)")
    ap.add_argument("--dry-run", action="store_true", help="print the runs' commands, run nothing")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    return ap


def cmd_run(args) -> int:
    from sitl.campaign_exec import execute
    from sitl import campaign_store

    sp = campaign_spec.load(args.spec)
    runs = campaign_spec.expand(sp)
    if args.limit is not None and 0 < args.limit < len(runs):
        runs = [runs[k * len(runs) // args.limit] for k in range(args.limit)]
    if args.dry_run:
        for r in runs:
            print(f"{r.run_id}  {r.command()}")
        return 0
    out = args.out or str(Path("runs") / f"campaign-{sp.name}.parquet")
    if campaign_store.parts(out) and not args.resume:
        raise ValueError(f"{out} holds results already: --resume to go on, or another --out")
    print(f"campaign {sp.name}: {len(runs)} runs -> {out}", file=sys.stderr)
    s = execute(runs, out, campaign=sp.name, scheduler=args.scheduler, workers=args.workers,
                resume=args.resume, log_dir=args.log_failed, progress=not args.no_progress,
                meta={"code": code_revision()})
    for line in s.lines():
        print(line)
    if s.interrupted:
        print(f"interrupted: the finished runs are in {out}; --resume goes on", file=sys.stderr)
        return 130
    print(f"results: {out}  (`sitl campaign report {out}`)")
    return 0


def code_revision() -> str | None:
    """The code the runs fly (``git describe --always --dirty`` of this checkout), if known."""
    import subprocess
    try:
        r = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=Path(__file__).parent,
                           capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() or None if r.returncode == 0 else None


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        if argv and argv[0] == "report":
            from sitl.campaign_report import main as report_main
            return report_main(argv[1:])
        return cmd_run(build_parser().parse_args(argv))
    except ValueError as e:
        print(f"sitl campaign: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
