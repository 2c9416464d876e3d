"""The plant's truth apart from the controllers' belief (sitl/plant_truth.py): physical
parameters set for the world alone, the true pressure margin beside the believed one."""

import math

import pytest

from companion.model import RobotModel
from companion.params import Params
from sitl import scenario
from sitl.companion_sim import SimHardware
from sitl.plant_truth import plant_differences, split_assignments, truth_params
from sitl.runner import run
from sitl.sitl_process import build_parser, load_params


def test_assignments_split_and_only_physical_parameters_may_differ():
    belief, plant = split_assignments(["Kx=1", "plant.mu=0.4", " plant.m = 3.5"])
    assert belief == ["Kx=1"] and plant == {"mu": "0.4", "m": "3.5"}
    t = truth_params(Params(), plant)
    assert (t.mu, t.m) == (0.4, 3.5) and plant_differences(Params(), t) == {"mu": 0.4, "m": 3.5}
    with pytest.raises(ValueError, match="only the robot's physical parameters"):
        truth_params(Params(), {"Kx": 2.0})
    with pytest.raises(ValueError, match="physical range"):
        truth_params(Params(), {"mu": "7"})
    with pytest.raises(ValueError, match="NAME=VALUE"):
        split_assignments(["plant.mu"])


def test_the_world_runs_on_the_truth_and_the_companion_on_its_belief():
    belief = Params(estimator="truth")
    hw = SimHardware(belief, plant=belief.replace(m=3.55), wire=False)
    assert hw.world.plant.params.m == 3.55 and hw.p.m == belief.m
    # the robot starts at the suction its controllers believe in, within the plant's fan
    sp = 2.0 * RobotModel(belief).dp_min(math.pi / 2)
    assert hw.world.dp0_pa == pytest.approx(sp, rel=1e-9)


def test_run_reports_the_true_margin_beside_the_believed_one(tmp_path):
    s = scenario.load("paper_straight")
    p = s.make_params().replace(estimator="truth")
    same = run(s, p, keep_series=False).metrics
    assert same["min_true_margin_pa"] == same["min_pressure_margin_pa"] and same["plant"] == {}
    heavy = run(s, p, keep_series=False, plant={"m": 3.2}).metrics
    assert heavy["plant"] == {"m": 3.2}
    assert heavy["min_true_margin_pa"] < heavy["min_pressure_margin_pa"] - 100.0
    # a scenario's [plant] table does the same
    f = tmp_path / "s.toml"
    f.write_text(scenario.find("paper_straight").read_text() + "\n[plant]\nm = 3.2\n")
    assert scenario.load(str(f)).plant == {"m": 3.2}
    f.write_text(scenario.find("paper_straight").read_text() + "\n[plant]\nKx = 3.2\n")
    with pytest.raises(ValueError, match="physical"):
        scenario.load(str(f))


def test_sitl_process_takes_plant_only_assignments():
    args = build_parser().parse_args(["--set", "plant.mu=0.45", "--set", "Kx=0.7"])
    truth, _, _, belief = load_params(args)
    assert (truth.mu, belief.mu, truth.Kx, belief.Kx) == (0.45, Params().mu, 0.7, 0.7)
