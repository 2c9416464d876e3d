"""Shipped scenarios load, and bad scenario files are refused with a reason."""

import pytest

from sitl import scenario


def test_every_shipped_scenario_loads():
    names = scenario.shipped()
    for needed in ("paper_straight", "paper_circle", "exp_straight_004", "exp_straight_006",
                   "exp_curve_004", "exp_curve_006", "heading_up", "heading_down", "speed_steps"):
        assert needed in names
    for n in names:
        s = scenario.load(n)
        assert s.duration_s > 0 and s.description
        s.make_params()


def test_paper_straight_is_the_papers_line_run_for_30_s():
    s = scenario.load("paper_straight")
    assert s.duration_s == 30.0
    r0 = s.trajectory.at(0.0)
    assert r0.v_mps == 0.055
    assert abs(s.initial.y_m - r0.y_m) == pytest.approx(0.2)


def test_unknown_scenario_names_the_shipped_ones():
    with pytest.raises(ValueError, match="paper_straight"):
        scenario.find("no_such_scenario")


@pytest.mark.parametrize("text, msg", [
    ("name = 'x'\n", "segments"),
    ("[reference]\n[[reference.segments]]\ntype='line'\nlength_m=1\nspeed_mps=0.1\n[params]\nmu = 9\n", "'mu'"),
    ("[reference]\n[[reference.segments]]\ntype='line'\nlength_m=1\nspeed_mps=0.1\n[params]\nnot_a_param = 1\n", "not_a_param"),
    ("wrong = 1\n", "unknown keys"),
    ("[reference\n", "not valid TOML"),
    ("[initial]\nx_m = 'a'\n[reference]\n[[reference.segments]]\ntype='hold'\nduration_s=1\n", "finite"),
])
def test_bad_scenario_files_are_refused(tmp_path, text, msg):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ValueError, match=msg):
        scenario.load(str(f))
