"""Unit tests of companion/params.py: defaults, validation, loading and immutability."""

from __future__ import annotations

import math

import pytest

import sitl  # noqa: F401  (every package's parameters registered: common/params.py)
from common.params import Params, describe_table, spec, specs

SPECS = specs()

# Table 2 of Zhang et al. 2024 (docs/model.md section 7), parameter name -> value.
TABLE2 = {
    "m": 2.73, "Iz": 0.0383, "l": 0.28, "B": 0.3, "H": 0.116, "b": 0.045,
    "l1": 0.193, "l2": 0.179, "d": 0.03, "r": 0.027, "Ks": 2.0,
    "mu": 0.57, "mu_delta": 0.28, "mu_f": 0.0263, "mu_t": 0.388, "mu_delta_t": 0.224,
    "gamma_deg": 0.0, "K_shear": 0.01,
}


# --- defaults ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name,value", sorted(TABLE2.items()))
def test_defaults_equal_table2(name, value):
    assert getattr(Params(), name) == value
    assert spec(name).default == value


def test_other_documented_defaults():
    p = Params()
    assert p.g == 9.81
    assert p.n_support == 5 and isinstance(p.n_support, int)       # docs/model.md section 5
    assert p.a_max_g == 0.24                                         # paper 2.3
    assert p.seal_ratio == 0.0                                       # 0 = geometric
    assert p.dp_min_form == "summed"


def test_derived_quantities():
    p = Params()
    assert p.G == pytest.approx(2.73 * 9.81, rel=1e-15)              # 26.7813 N
    assert p.Ap == pytest.approx(0.193 * 0.179, rel=1e-15)           # 0.034547 m^2
    assert p.gamma == 0.0
    assert Params(gamma_deg=30).gamma == pytest.approx(math.pi / 6, rel=1e-15)
    # geometric k_s = 0.034547 / (0.372 * 0.03 + 4 * 0.0009 / 3) = 0.034547 / 0.01236
    assert p.k_s == pytest.approx(0.034547 / 0.01236, rel=1e-12)
    assert p.k_s == pytest.approx(2.795, abs=5e-4)
    assert Params(seal_ratio=2).k_s == 2.0


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
def test_every_default_passes_its_own_check(spec):
    assert spec.check(spec.default) == spec.default
    assert spec.doc and spec.group
    if spec.choices:
        assert spec.default in spec.choices
    else:
        assert spec.lo is None or spec.lo <= spec.default
        assert spec.hi is None or spec.default <= spec.hi


def test_names_unique_and_slotted():
    assert len({s.name for s in SPECS}) == len(SPECS)
    assert set(Params().as_dict()) == {s.name for s in SPECS}


# --- refusals ---------------------------------------------------------------------------------
def test_unknown_name_refused_with_suggestion():
    with pytest.raises(ValueError, match=r"unknown parameter 'mu_tt'.*did you mean.*mu_t"):
        Params(mu_tt=0.3)
    with pytest.raises(ValueError, match=r"unknown parameter 'zzzz'"):
        Params(zzzz=1)


@pytest.mark.parametrize("name,value,rng", [
    ("m", -1.0, r"\[0\.1, 100\.0\]"),
    ("gamma_deg", 100.0, r"\[-90\.0, 90\.0\]"),
    ("mu", 0.0, r"\[0\.01, 2\.0\]"),
    ("Kd_ratio", 0.2, r"\[0\.0, 0\.1\]"),
    ("n_support", 1, r"\[2, 50\]"),
])
def test_out_of_range_refused_naming_it_and_range(name, value, rng):
    with pytest.raises(ValueError, match=rf"parameter '{name}'.*(below|above).*{rng}"):
        Params(**{name: value})


def test_range_bounds_inclusive():
    assert Params(gamma_deg=90.0).gamma_deg == 90.0
    assert Params(gamma_deg=-90.0).gamma_deg == -90.0
    assert Params(Kd_ratio=0.1).Kd_ratio == 0.1


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf"), "nan"])
def test_non_finite_refused(bad):
    with pytest.raises(ValueError, match=r"parameter 'm'.*not finite"):
        Params(m=bad)


@pytest.mark.parametrize("bad", [True, None, "abc", [1.0]])
def test_non_number_refused(bad):
    with pytest.raises(ValueError, match=r"parameter 'mu'.*not a number"):
        Params(mu=bad)


def test_integer_parameters():
    assert Params(n_support=7.0).n_support == 7
    assert isinstance(Params(n_support=7.0).n_support, int)
    assert Params(n_support="8").n_support == 8
    with pytest.raises(ValueError, match=r"parameter 'n_support'.*not an integer"):
        Params(n_support=5.5)


def test_numeric_strings_accepted():
    assert Params(m="3.1").m == 3.1


# --- choice parameters --------------------------------------------------------------------------
def test_choice_by_name_and_index():
    assert Params(controller="pid").controller == "pid"
    assert Params(controller=1).controller == "pid"
    assert Params(controller=0).controller == "flct"
    assert Params(controller=1.0).controller == "pid"
    assert Params(fuzzy_rules=2).fuzzy_rules == "prose"
    assert Params(dp_min_form="per_track").dp_min_form == "per_track"


@pytest.mark.parametrize("bad", ["PID", "foo", 2, -1, 0.5, True])
def test_choice_refused(bad):
    with pytest.raises(ValueError, match=r"parameter 'controller'.*(not one of)"):
        Params(controller=bad)


# --- TOML and command line --------------------------------------------------------------------
def test_toml_with_groups(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('[robot]\nm = 3.0\nn_support = 6\n\n[wall]\nmu = 0.5\ngamma_deg = 15\n\n'
                 '[control]\ncontroller = "pid"\n')
    p = Params.from_toml(f)
    assert (p.m, p.n_support, p.mu, p.gamma_deg, p.controller) == (3.0, 6, 0.5, 15.0, "pid")
    assert p.changed() == {"m": 3.0, "n_support": 6, "mu": 0.5, "gamma_deg": 15.0, "controller": "pid"}


def test_toml_flat_keys_and_base(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("mu = 0.5\n")
    p = Params.from_toml(f, base=Params(m=3.0))
    assert (p.m, p.mu) == (3.0, 0.5)


def test_toml_wrong_group_refused(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[robot]\nmu = 0.5\n")
    with pytest.raises(ValueError, match=r"p\.toml.*'mu' belongs to group \[wall\], not \[robot\]"):
        Params.from_toml(f)


def test_toml_errors_name_the_file(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[wall]\nmu = 5.0\n")
    with pytest.raises(ValueError, match=r"bad\.toml.*parameter 'mu'.*above"):
        Params.from_toml(f)
    f.write_text("[wall\nmu = ")
    with pytest.raises(ValueError, match=r"bad\.toml: not valid TOML"):
        Params.from_toml(f)
    f.write_text("[wall]\nmuu = 0.5\n")
    with pytest.raises(ValueError, match=r"bad\.toml.*unknown parameter 'muu'"):
        Params.from_toml(f)


def test_from_mapping_groups():
    p = Params.from_mapping({"safety": {"Ks": 3}, "g": 9.8})
    assert (p.Ks, p.g) == (3.0, 9.8)


def test_with_assignments():
    p = Params().with_assignments(["mu=0.5", " gamma_deg = -30 ", "controller= pid ", "n_support=7"])
    assert (p.mu, p.gamma_deg, p.controller, p.n_support) == (0.5, -30.0, "pid", 7)
    assert Params().with_assignments([]) == Params()


@pytest.mark.parametrize("bad,msg", [
    ("mu", r"expected name=value"),
    ("=0.5", r"expected name=value"),
    ("muu=0.5", r"unknown parameter 'muu'"),
    ("mu=abc", r"parameter 'mu'.*not a number"),
    ("mu=9", r"parameter 'mu'.*above"),
    ("controller=foo", r"parameter 'controller'"),
])
def test_with_assignments_refused(bad, msg):
    with pytest.raises(ValueError, match=msg):
        Params().with_assignments([bad])


# --- immutability, replace, equality ---------------------------------------------------------
def test_params_immutable():
    p = Params()
    with pytest.raises(AttributeError):
        p.m = 3.0
    with pytest.raises(AttributeError):
        p.new_attribute = 1
    assert p.m == 2.73


def test_params_attributes_cannot_be_deleted():
    p = Params()
    with pytest.raises(AttributeError):
        del p.m
    assert p.m == 2.73


def test_replace_returns_new_validated_copy():
    p = Params()
    q = p.replace(mu=0.5)
    assert p.mu == 0.57 and q.mu == 0.5
    assert q != p and q == Params(mu=0.5)
    with pytest.raises(ValueError, match="'mu'"):
        p.replace(mu=-1)
    assert repr(q) == "Params(mu=0.5)"
    assert Params().changed() == {}


# --- cross-checks -----------------------------------------------------------------------------
@pytest.mark.parametrize("lo,hi", [("Ky_min", "Ky_max"), ("Kpsi_min", "Kpsi_max"), ("Kp_min", "Kp_max")])
def test_gain_range_order_refused(lo, hi):
    with pytest.raises(ValueError, match=rf"'{lo}'.*exceeds '{hi}'"):
        Params(**{lo: 100.0, hi: 50.0})
    assert getattr(Params(**{lo: 50.0, hi: 50.0}), lo) == 50.0   # equal ends allowed


def test_ky_min_above_default_max_refused():
    ky_max = Params().Ky_max
    with pytest.raises(ValueError, match=rf"'Ky_min' \({ky_max + 10}\) exceeds 'Ky_max' \({ky_max}\)"):
        Params(Ky_min=ky_max + 10)


def test_undrivable_friction_refused():
    # mu - mu_f - mu_delta / k_s = 0.1 - 0.0263 - 0.28 / 2.795 = -0.0265 <= 0
    with pytest.raises(ValueError, match=r"mu - mu_f - mu_delta/k_s must be positive"):
        Params(mu=0.1)
    with pytest.raises(ValueError, match=r"'seal_ratio'"):
        Params(seal_ratio=0.5)          # 0.57 - 0.0263 - 0.56 < 0


def test_plant_slower_than_controller_refused():
    with pytest.raises(ValueError, match=r"'plant_rate_hz'.*'ctrl_rate_hz'"):
        Params(plant_rate_hz=100.0, ctrl_rate_hz=200.0)


# --- documentation --------------------------------------------------------------------------
def test_describe_table_contains_every_parameter():
    table = describe_table()
    lines = [ln for ln in table.splitlines() if ln.startswith("|")]
    assert lines[0].startswith("| name | MAVLink id | group | default | unit | range |")
    assert len(lines) == len(SPECS) + 2
    for s in SPECS:
        assert f"| `{s.name}` | {f'`{s.mav_id}`' if s.mav_id else '-'} | {s.group} |" in table
    assert "| `Kx` | `CTRL_KX` | control |" in table and "| `seed` | - | sim |" in table
    assert "flct/pid" in table


def test_docs_parameter_table_is_up_to_date():
    from pathlib import Path
    doc = Path(__file__).resolve().parents[1] / "docs" / "parameters.md"
    assert doc.read_text().strip() == describe_table().strip(), \
        "docs/parameters.md is stale: run `sitl params > docs/parameters.md`"


def test_every_parameter_has_a_unit_and_a_description():
    for s in SPECS:
        assert s.unit and len(s.doc) > 10, s.name


def test_each_package_declares_its_own_parameters():
    """The registry merges the packages' tables: the robot's in common, the estimator's, the
    mission's, the companion's, the simulated world's; none declares another's."""
    from common.robot_params import ROBOT_SPECS
    from companion.params import COMPANION_SPECS
    from estimator.params import ESTIMATOR_SPECS
    from mission.params import MISSION_SPECS
    from sitl.params import SIM_SPECS
    tables = [ROBOT_SPECS, MISSION_SPECS, ESTIMATOR_SPECS, COMPANION_SPECS, SIM_SPECS]
    names = [s.name for t in tables for s in t]
    assert len(names) == len(set(names)) == len(SPECS)
    assert {s.group for s in SIM_SPECS} <= {"sensors", "sim"}  # what a robot does not have
    assert all(s.name.startswith("ekf_") or s.name.endswith("_rate_hz") for s in ESTIMATOR_SPECS)


def test_a_process_without_the_simulator_has_no_simulator_parameters():
    """The companion aboard does not import sitl: its parameters are the robot's alone."""
    import subprocess
    import sys
    code = ("import companion, sys; from common.params import Params; p = Params(); "
            "sys.exit(0 if hasattr(p, 'Ks') and hasattr(p, 'ekf_delay_s') and not hasattr(p, 'uwb_sigma_m') "
            "and 'sitl' not in sys.modules else 1)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
