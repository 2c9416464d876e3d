"""The sitl command line: runs, JSON keys, refusals with reasons."""

import json

from sitl.cli import main

KEYS = ("completed", "detached", "settling_time_s", "overshoot_m", "lateral_rms_m", "lateral_max_m",
        "heading_rms_deg", "min_pressure_margin_pa", "fan_effort", "sim_time_s", "wall_time_s")


def test_run_json_has_the_metrics_and_writes_the_log(tmp_path, capsys):
    log = tmp_path / "r.mcap"
    assert main(["run", "paper_straight", "--controller", "pid", "--json", "--mcap", str(log)]) == 0
    m = json.loads(capsys.readouterr().out)
    for k in KEYS:
        assert k in m
    assert m["controller"] == "pid" and m["log"] == str(log) and log.stat().st_size > 0


def test_set_and_params_file_override(tmp_path, capsys):
    f = tmp_path / "p.toml"
    f.write_text("[wall]\nmu = 0.6\n")
    assert main(["run", "speed_steps", "--params", str(f), "--set", "gamma_deg=10", "--json", "--no-log"]) == 0
    assert json.loads(capsys.readouterr().out)["completed"]


def test_bad_parameter_is_refused_with_its_name(capsys):
    assert main(["run", "paper_straight", "--set", "mu=7", "--no-log"]) == 2
    err = capsys.readouterr().err
    assert "'mu'" in err and "range" in err
    assert main(["run", "paper_straight", "--set", "muu=0.5", "--no-log"]) == 2
    assert "did you mean" in capsys.readouterr().err


def test_unknown_scenario_lists_the_shipped_ones(capsys):
    assert main(["run", "nowhere", "--no-log"]) == 2
    assert "paper_circle" in capsys.readouterr().err


def test_list_and_params(capsys):
    assert main(["list"]) == 0
    assert "paper_straight" in capsys.readouterr().out
    assert main(["params"]) == 0
    assert "`K_shear`" in capsys.readouterr().out
