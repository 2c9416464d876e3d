"""Named configurations (companion/presets.py): 'paper' is the paper's controllers as printed,
each addition is one parameter that turns it off, and truth mode reads no oracle signal."""

import math

import pytest

from companion.hardware import ideal_estimate
from companion.model import RobotModel
from companion.params import Params, spec
from companion.presets import ADDITIONS, PRESETS, preset_overrides, with_preset
from companion.drivable import DrivableReference
from companion.trajectory import FLCT
from common.messages import Health, Reference, StateEstimate, TrueState
from sitl import scenario
from sitl.cli import main as sitl_main
from sitl.companion_sim import SimHardware


def test_each_addition_is_one_parameter_whose_off_value_is_a_valid_other_value():
    d = Params()
    for a in ADDITIONS:
        s = spec(a.param)
        assert a.off in s.choices and a.off != getattr(d, a.param) == a.on, a.key
        assert PRESETS["paper"][a.param] == a.off


def test_paper_preset_is_the_paper_configuration():
    p = with_preset("paper")
    assert (p.fuzzy_rules, p.twist_feedback, p.turn_pressure_floor, p.reference_heading,
            p.sideslip_learning, p.pressure_setpoint) == ("printed", "off", "off", "path", "off", "paper")
    assert with_preset("ours") == Params() == with_preset(None)
    with pytest.raises(ValueError, match="unknown preset 'nope'"):
        preset_overrides("nope")


def test_scenario_preset_key_and_cli_option(tmp_path, capsys):
    text = scenario.find("paper_straight").read_text()
    f = tmp_path / "s.toml"
    f.write_text('preset = "paper"\n' + text)
    scn = scenario.load(str(f))
    assert scn.make_params().fuzzy_rules == "printed"
    assert scn.make_params(preset="ours").fuzzy_rules == "prose"  # the command line's preset wins
    assert scn.make_params().gamma_deg == 0.0  # the scenario's [params] still apply
    f.write_text('preset = "nope"\n' + text)
    with pytest.raises(ValueError, match="unknown preset"):
        scenario.load(str(f))
    with pytest.raises(SystemExit):
        sitl_main(["run", "paper_straight", "--preset", "nope"])
    assert "invalid choice" in capsys.readouterr().err


def _est(psi=0.0, vy=0.01, w=0.2):
    return StateEstimate(0.0, 0.0, 0.0, psi, 0.075, w, Health.OK, vy_mps=vy)


def test_path_reference_heading_is_the_path_itself():
    ref = Reference(0.0, 1.0, 2.0, 0.3, 0.075, 0.2, 0.0, 0.0)
    assert DrivableReference(RobotModel(Params(reference_heading="path"))).__call__(ref, _est()) is ref
    moved = DrivableReference(RobotModel(Params()))(ref, _est())
    assert moved.psi_rad != ref.psi_rad  # the drivable heading carries the sideslip


def test_twist_feedback_off_is_both_gains_at_zero():
    ref = Reference(0.0, 0.0, 0.05, 0.0, 0.075, 0.2, 0.0, 0.0)
    outs = []
    for p in (Params(twist_feedback="off"), Params(twist_Kfb=0.0, twist_Ki=0.0), Params()):
        c = FLCT(p)
        for k in range(5):
            est = StateEstimate(0.01 * k, 0.0, 0.0, 0.0, 0.05, 0.1, Health.OK)
            cmd, _ = c.update(est, ref, 3000.0)
        outs.append((cmd.omega1_rps, cmd.omega2_rps))
    assert outs[0] == outs[1] != outs[2]


def test_truth_mode_gives_no_lateral_speed_and_the_oracle_does():
    tr = TrueState(1.0, 0.5, 0.6, 0.1, 0.07, 0.004, 0.2, 3000.0)
    assert math.isnan(ideal_estimate(tr, "truth").vy_mps)
    assert ideal_estimate(tr, "oracle").vy_mps == 0.004
    assert not SimHardware(Params(estimator="truth"), wire=False).vy_is_measured
    assert SimHardware(Params(estimator="oracle"), wire=False).vy_is_measured
    # 'on' learning with an estimate that does not know vy learns nothing (and stays finite)
    ref = Reference(0.0, 0.0, 0.0, 0.3, 0.075, 0.2, 0.0, 0.0)
    dr = DrivableReference(RobotModel(Params(sideslip_learning="on")))
    out = dr(ref, _est(vy=float("nan")))
    assert math.isfinite(out.psi_rad) and dr._s0_bias == 0.0


def test_every_reading_of_the_paper_is_a_declared_choice_with_a_valid_alternative():
    from sitl.report_choices import READINGS

    named = {k for r in READINGS for k, _ in r.alternative}
    for name in ("dp_min_steering", "dp_min_tipping", "fuzzy_rules", "fuzzy_ey_range_m",
                 "fuzzy_epsi_range_deg", "yaw_rate_max_rps", "v_max_mps", "seal_ratio", "n_support"):
        assert name in named, name
    d = Params()
    for r in READINGS:
        alt = d.replace(**dict(r.alternative))  # each alternative is a valid configuration
        assert alt != d, r.what
