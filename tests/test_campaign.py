"""`sitl campaign`: the spec and its expansion, a tiny campaign on a Dask LocalCluster and on
a scheduler and a worker started as processes on loopback, resume, interruption, the report.

The campaigns fly a 4-second copy of paper_straight on the ideal estimate, so their cost is
the clusters' start-up (shared: one LocalCluster campaign per module, one external cluster).
"""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import pytest

TINY_SCENARIO_S = 4.0


def _spec(**over) -> dict:
    base = {"name": "t", "scenarios": ["paper_straight"], "controllers": ["flct"], "estimators": ["truth"],
            "samples": 3, "seed": 11, "vary": {"plant.m": {"dist": "uniform", "rel": 0.3}}}
    base.update(over)
    return base


def _toml_value(v) -> str:
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    return json.dumps(v)


def _write_spec(path: Path, data: dict) -> Path:
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for table in ("params", "vary"):
        if table in data:
            lines.append(f"[{table}]")
            lines += [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in data[table].items()]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def tiny_dir(tmp_path_factory) -> Path:
    """A directory with a 4 s copy of paper_straight (tiny.toml)."""
    from sitl import scenario

    d = tmp_path_factory.mktemp("campaign")
    text = Path(scenario.find("paper_straight")).read_text()
    lines = [ln for ln in text.splitlines() if not ln.startswith("duration_s")]
    first_table = next(i for i, ln in enumerate(lines) if ln.startswith("["))
    lines.insert(first_table, f"duration_s = {TINY_SCENARIO_S}")
    (d / "tiny.toml").write_text("\n".join(lines) + "\n")
    return d


def _tiny_spec(d: Path, name: str, samples: int = 2) -> Path:
    return _write_spec(d / f"{name}.toml", _spec(name=name, scenarios=["tiny.toml"], samples=samples,
                                                 vary={"plant.m": {"dist": "uniform", "rel": 0.2},
                                                       "plant.mu": {"dist": "normal", "rel": 0.05}}))


# --- the spec -----------------------------------------------------------------------------------
def test_expansion_is_deterministic_and_crosses_the_factors():
    from sitl import campaign_spec as cs

    data = _spec(scenarios=["paper_straight", "paper_circle"], controllers=["flct", "pid"],
                 estimators=["truth", "ekf"], samples=3,
                 params={"plant.leak_amp": 0.1},
                 vary={"plant.m": {"dist": "uniform", "rel": 0.3}, "mu": {"dist": "normal", "abs": 0.02},
                       "plant.K_shear": {"dist": "uniform", "lo": 0.008, "hi": 0.012}})
    runs = cs.expand(cs.from_dict(data))
    assert runs == cs.expand(cs.from_dict(data))  # the same spec, the same runs
    assert len(runs) == 2 * 2 * 2 * (3 + 1) and len({r.run_id for r in runs}) == len(runs)
    drawn = [r for r in runs if r.sample >= 0]
    for r in drawn:
        v = dict(r.inputs)
        assert 2.73 * 0.7 <= v["plant.m"] <= 2.73 * 1.3
        assert abs(v["mu"] - 0.57) <= 3 * 0.02 and 0.008 <= v["plant.K_shear"] <= 0.012
        assert "--set plant.leak_amp=0.1" in r.command() and f"--set mu={v['mu']!r}" in r.command()
    # sample k: the same draws and sensor seed for every scenario, controller and estimator
    by_sample = {}
    for r in drawn:
        by_sample.setdefault(r.sample, set()).add((r.inputs, r.seed))
    assert all(len(s) == 1 for s in by_sample.values()) and len(by_sample) == 3
    assert len({next(iter(s)) for s in by_sample.values()}) == 3
    nominal = [r for r in runs if r.sample == cs.NOMINAL]
    assert len(nominal) == 8 and all("plant.m=" not in r.command() for r in nominal)
    assert cs.expand(cs.from_dict({**data, "seed": 12}))[-1].inputs != runs[-1].inputs


@pytest.mark.parametrize("over, reason", [
    ({"vary": {"plant.mass": {"rel": 0.3}}}, "unknown parameter 'plant.mass'|unknown parameter 'mass'"),
    ({"vary": {"plant.ctrl_rate_hz": {"rel": 0.1}}}, "only the robot's physical parameters"),
    ({"vary": {"plant.leak_amp": {"rel": 6.0}}}, "outside its physical range"),
    ({"vary": {"mu": {"dist": "normal", "abs": 0.2}}}, "outside its physical range"),
    ({"vary": {"plant.mu": {"rel": 0.8}}}, "refused: .*must be positive"),
    ({"vary": {"plant.m": {"dist": "cauchy", "rel": 0.1}}}, "not 'uniform' or 'normal'"),
    ({"vary": {"plant.m": {"rel": 0.1, "abs": 0.1}}}, "exactly one spread"),
    ({"vary": {"controller": {"rel": 0.1}}}, "not a real-valued parameter"),
    ({"controllers": ["lqr"]}, "not among flct, pid"),
    ({"scenarios": ["no_such_scenario"]}, "no scenario 'no_such_scenario'"),
    ({"samples": -1}, "samples"),
    ({"runs": 5}, "unknown keys"),
])
def test_a_bad_spec_is_refused_with_its_reason(over, reason):
    from sitl import campaign_spec as cs

    with pytest.raises(ValueError, match=reason):
        cs.from_dict(_spec(**over))


def test_the_shipped_campaigns():
    from sitl import campaign_spec as cs
    from sitl.campaign_spec import SHIPPED_DIR

    sp = cs.load(SHIPPED_DIR / "robustness.toml")
    runs = cs.expand(sp)
    assert len([r for r in runs if r.sample >= 0]) >= 1000
    assert set(sp.scenarios) == {"paper_straight", "paper_circle", "exp_straight_006", "exp_curve_006"}
    assert (sp.controllers, sp.estimators) == (["flct"], ["ekf"])
    assert {(f.key, f.dist, f.rel) for f in sp.factors} == {
        (f"plant.{n}", "uniform", 0.3) for n in ("m", "mu", "mu_t", "K_shear", "fan_k_pa_per_rpm2", "leak_amp")}
    assert len(cs.expand(cs.load(SHIPPED_DIR / "smoke.toml"))) <= 10


# --- a campaign on a LocalCluster -----------------------------------------------------------------
def _check_repro(row, capsys) -> None:
    """The row's command, run through `sitl` itself, gives the row's metrics."""
    from sitl import cli

    capsys.readouterr()
    assert cli.main(shlex.split(row["command"])[1:]) == 0
    m = json.loads(capsys.readouterr().out)
    for k in ("lateral_rms_m", "min_true_margin_pa", "heading_rms_tail_deg", "fan_effort", "settling_time_s"):
        assert m[k] == row[k], k


@pytest.mark.slow
@pytest.mark.process
def test_a_local_campaign_its_commands_resume_and_report(tiny_dir, tmp_path, capsys):
    """One LocalCluster campaign (its start-up is the cost): rows, repro, resume, report."""
    from sitl import campaign, campaign_report, campaign_store

    spec, out = str(_tiny_spec(tiny_dir, "local")), tiny_dir / "local.parquet"
    assert campaign.main([spec, "--out", str(out), "--workers", "2", "--no-progress"]) == 0
    assert "on 2 workers" in capsys.readouterr().out
    rows = campaign_store.rows(out)
    assert len(rows) == 3 and len({r["run_id"] for r in rows}) == 3
    assert all(r["error"] is None and r["completed"] and r["sim_time_s"] == pytest.approx(TINY_SCENARIO_S, abs=0.02)
               for r in rows)
    drawn = next(r for r in rows if not r["nominal"])
    assert "--set plant.m=" in drawn["command"] and drawn["in.plant.m"] != 2.73
    _check_repro(drawn, capsys)
    # a second campaign into the same results is refused; --resume runs nothing more
    assert campaign.main([spec, "--out", str(out)]) == 2
    assert "--resume" in capsys.readouterr().err
    assert campaign.main([spec, "--out", str(out), "--resume", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "0 finished this time" in text and "3 skipped as done" in text
    assert len(campaign_store.rows(out)) == 3
    # the report
    assert campaign_report.main([str(out), "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert re.search(r"runs: 3; passed: \d/3 \(\d+\.\d%\)", text) and "| controller | flct |" in text
    assert "Pass rate per factor" in text and drawn["command"] in text
    assert len(list(tmp_path.glob("*.png"))) >= 4 and (tmp_path / "report.md").exists()


# --- on a scheduler and a worker started as processes ---------------------------------------------
@pytest.fixture
def dask_cluster(tmp_path, procs):
    """`dask scheduler` and one `dask worker` on 127.0.0.1: the scheduler's address."""
    from distributed import Client

    dask = str(Path(sys.executable).parent / "dask")
    sched_file = tmp_path / "scheduler.json"
    loopback = ["--host", "127.0.0.1", "--no-dashboard", "--dashboard-address", "127.0.0.1:0"]
    quiet = dict(cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    procs.append(subprocess.Popen([dask, "scheduler", "--port", "0", *loopback,
                                   "--scheduler-file", str(sched_file)], **quiet))
    deadline = time.monotonic() + 30
    while not sched_file.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    address = json.loads(sched_file.read_text())["address"]
    procs.append(subprocess.Popen([dask, "worker", address, "--nworkers", "1", "--nthreads", "1", *loopback],
                                  **quiet))
    with Client(address, timeout="30s") as c:
        c.wait_for_workers(1, timeout=60)
    yield address
    for p in reversed(procs):
        p.terminate()
        p.wait(timeout=20)


@pytest.mark.slow
@pytest.mark.process
def test_a_campaign_on_a_scheduler_interrupted_and_resumed(dask_cluster, tiny_dir, capsys):
    """On `dask scheduler` + `dask worker` processes: a campaign interrupted (Ctrl-C) after
    its first row keeps that row; `--resume` runs the rest on the same scheduler."""
    from sitl import campaign, campaign_spec, campaign_store
    from sitl.campaign_exec import execute

    assert dask_cluster.startswith("tcp://127.0.0.1:")
    spec = _tiny_spec(tiny_dir, "remote", samples=3)
    runs, out = campaign_spec.expand(campaign_spec.load(spec)), str(tiny_dir / "remote.parquet")
    seen = []

    def ctrl_c(row):
        seen.append(row["run_id"])
        raise KeyboardInterrupt

    s = execute(runs, out, scheduler=dask_cluster, progress=False, on_row=ctrl_c)
    assert s.interrupted and [r["run_id"] for r in campaign_store.rows(out)] == seen
    assert campaign.main([str(spec), "--out", out, "--scheduler", dask_cluster, "--resume", "--no-progress"]) == 0
    assert f"{len(runs) - 1} finished this time" in capsys.readouterr().out
    rows = campaign_store.rows(out)
    assert sorted(r["run_id"] for r in rows) == sorted(r.run_id for r in runs)
    assert all(r["error"] is None and r["command"].startswith("sitl run ") for r in rows)
    # the same engine for other work (the gain search): results in the items' order
    from sitl.campaign_exec import dask_map
    assert dask_map(abs, [-1, 2, -3], scheduler=dask_cluster, progress=False) == [1, 2, 3]


@pytest.mark.slow
def test_a_failed_run_keeps_its_log_and_a_passing_one_writes_none(tiny_dir, tmp_path):
    from sitl.campaign_run import run_one
    from sitl.campaign_spec import RunSpec

    scn = str(tiny_dir / "tiny.toml")
    bad = run_one(RunSpec(scn, "flct", "truth", 0, 5, (("plant.mu", 0.15),)), log_dir=str(tmp_path))
    assert not bad["passed"] and bad["error"] is None and bad["fail_reasons"]
    assert bad["log"].endswith(f"{bad['run_id']}.mcap") and Path(bad["log"]).stat().st_size > 0
    good = run_one(RunSpec("paper_straight", "flct", "truth", -1, 5, ()), log_dir=str(tmp_path))
    assert good["passed"] and good["log"] is None and len(list(tmp_path.iterdir())) == 1
