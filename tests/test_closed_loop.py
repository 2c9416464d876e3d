"""Controllers in closed loop against the plant: the paper's scenarios converge, the
suction never drops below dp_min, and a robot whose fan cannot reach dp_min really slides.
Which controller is better is a measurement, reported in docs/reproduction.md."""

import math

import pytest

from sitl import scenario
from sitl.runner import run


def metrics(name, **over):
    """Issue 2's targets hold for controllers that see the true state."""
    s = scenario.load(name)
    return run(s, s.make_params().replace(**{"estimator": "truth", **over}), keep_series=False).metrics


@pytest.fixture(scope="module")
def straight():
    return {c: metrics("paper_straight", controller=c) for c in ("flct", "pid")}


@pytest.fixture(scope="module")
def circle():
    return {c: metrics("paper_circle", controller=c) for c in ("flct", "pid")}


def test_flct_settles_on_the_papers_straight_line_within_10_s(straight):
    m = straight["flct"]
    assert m["completed"] and m["converged"]
    assert m["settling_time_s"] <= 10.0
    assert m["lateral_rms_m"] <= 0.005
    assert m["heading_rms_deg"] < 1.0
    # no steady offset: the reference carries the crab angle (1.2 mm without it). 0.10 mm
    # before the grip boost's start-up floor, 0.47 mm with it: the crab adaptation, learning
    # within 3 cm of the path, takes the floor's slower final approach for less crab and
    # learns it back over the run (docs/design.md).
    assert m["lateral_rms_tail_m"] < 6e-4


def test_pid_baseline_converges_on_the_straight_line(straight):
    # Tuned by the same search as FLCT (docs/reproduction.md compares them).
    pid = straight["pid"]
    assert pid["completed"] and pid["converged"]


def test_flct_settles_on_the_papers_circle_within_12_5_s(circle):
    # On the ideal estimate of the sensed states (no lateral speed: no sideslip learning):
    # 5.1 s measured, tail 0.5 mm / 0.24 deg, with the adaptation on or off. Before the
    # drivable table was solved at the heading's own rate (companion/turn_table.py) the
    # believed sideslip was 1-2 deg off where it changes fastest: 34.8 s (27.1 s off).
    m = circle["flct"]
    assert m["completed"] and m["converged"]
    assert m["settling_time_s"] <= 12.5
    assert m["lateral_rms_tail_m"] <= 0.001 and m["heading_rms_tail_deg"] < 0.5
    base = metrics("paper_circle", controller="flct", sideslip_adapt="off")
    assert base["settling_time_s"] <= 12.5
    assert base["lateral_rms_m"] <= 0.005
    assert base["lateral_max_m"] <= 0.01


def test_flct_on_the_oracle_settles_on_the_papers_circle_within_12_5_s():
    # With the plant's lateral speed (a signal no sensor aboard gives) the sideslip learning
    # acts: 7.5 s measured.
    m = metrics("paper_circle", estimator="oracle")
    assert m["completed"] and m["converged"]
    assert m["settling_time_s"] <= 12.5


@pytest.mark.parametrize("name", ["exp_curve_004", "exp_curve_006", "circle_inclined_p30"])
def test_flct_converges_on_the_other_circles(name):
    m = metrics(name)
    assert m["completed"] and m["converged"], name
    assert m["lateral_rms_m"] <= 0.005


@pytest.mark.parametrize("name", scenario.shipped())
def test_every_shipped_scenario_completes_with_flct_above_dp_min(name):
    m = metrics(name)
    assert m["completed"], f"{name}: ended early"
    assert m["min_pressure_margin_pa"] >= 0.0


def test_traction_aware_setpoint_keeps_the_margin_and_needs_less_when_climbing_steadily():
    s = scenario.load("heading_up")
    runs = {mode: run(s, s.make_params().replace(pressure_setpoint=mode, estimator="truth"))
            for mode in ("paper", "traction")}
    for r in runs.values():
        assert r.metrics["completed"] and r.metrics["min_pressure_margin_pa"] >= 0.0
    # Once tracking steadily (the last third), the traction-aware set-point is lower.
    tail = {mode: r.series["setpoint_pa"][-len(r.series["setpoint_pa"]) // 3:].mean()
            for mode, r in runs.items()}
    assert tail["traction"] < 0.95 * tail["paper"]


def test_a_fan_too_weak_for_dp_min_lets_the_robot_slide():
    # 11000 rpm holds at most 9e-6 * 11000^2 = 1089 Pa, below the slip threshold (1157 Pa).
    m = metrics("heading_up", fan_max_rpm=11000.0)
    assert not m["completed"]
    assert m["slid"] or m["detached"]
    assert m["min_pressure_margin_pa"] < 0.0


def test_controllers_on_the_estimate_still_track():
    m = metrics("paper_straight", estimator="ekf")
    assert m["completed"]
    assert m["lateral_rms_tail_m"] <= 0.02  # on the true state
    assert m["est_position_rmse_m"] <= 0.025
    assert m["est_heading_rmse_deg"] <= 1.0
