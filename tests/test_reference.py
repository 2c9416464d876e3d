"""The reference trajectory: geometry of lines, arcs, pivots and their chaining."""

import math

import pytest

from mission.reference import Arc, Hold, Line, Pivot, Pose, ReferenceTrajectory, segment_from_dict


def test_line_moves_at_speed_along_heading():
    tr = ReferenceTrajectory(Pose(1.0, 2.0, math.radians(90)), [Line(1.0, 0.05)])
    r = tr.at(10.0)
    assert (r.x_m, r.y_m) == pytest.approx((1.0, 2.5), abs=1e-12)
    assert r.v_mps == 0.05 and r.psi_dot_rps == 0.0
    assert tr.duration_s == pytest.approx(20.0)


def test_circle_closes_and_turns_at_v_over_r():
    R, v = 0.375, 0.075
    tr = ReferenceTrajectory(Pose(0, 0, 0), [Arc(R, 360.0, v)])
    assert tr.duration_s == pytest.approx(2 * math.pi * R / v)
    quarter = tr.at(tr.duration_s / 4)
    # CCW from heading 0: centre at (0, R); a quarter turn later at (R, R) heading up.
    assert (quarter.x_m, quarter.y_m) == pytest.approx((R, R), abs=1e-9)
    assert quarter.psi_rad == pytest.approx(math.pi / 2)
    assert quarter.psi_dot_rps == pytest.approx(v / R)
    end = tr.at(tr.duration_s - 1e-9)
    assert (end.x_m, end.y_m) == pytest.approx((0, 0), abs=1e-9)
    for k in range(50):  # every point lies on the circle
        r = tr.at(k * tr.duration_s / 50)
        assert math.hypot(r.x_m, r.y_m - R) == pytest.approx(R, abs=1e-12)


def test_clockwise_arc_turns_right():
    tr = ReferenceTrajectory(Pose(0, 0, 0), [Arc(1.0, -90.0, 0.1)])
    end = tr.end_pose
    assert (end.x_m, end.y_m, end.psi_rad) == pytest.approx((1.0, -1.0, -math.pi / 2), abs=1e-9)


def test_segments_chain_and_hold_after_end():
    tr = ReferenceTrajectory(Pose(0, 0, 0), [Line(0.5, 0.1), Pivot(90, 45), Line(0.5, 0.1), Hold(2.0)])
    assert tr.duration_s == pytest.approx(5 + 2 + 5 + 2)
    mid_pivot = tr.at(6.0)
    assert (mid_pivot.x_m, mid_pivot.y_m, mid_pivot.v_mps) == pytest.approx((0.5, 0.0, 0.0))
    assert mid_pivot.psi_dot_rps == pytest.approx(math.radians(45))
    after = tr.at(100.0)
    assert (after.x_m, after.y_m, after.psi_rad, after.v_mps) == pytest.approx((0.5, 0.5, math.pi / 2, 0.0))
    assert tr.length_m() == pytest.approx(1.0)


@pytest.mark.parametrize("bad, msg", [
    ({"type": "line", "length_m": -1, "speed_mps": 0.1}, "length_m"),
    ({"type": "line", "length_m": 1, "speed_mps": float("nan")}, "speed_mps"),
    ({"type": "arc", "radius_m": 1, "sweep_deg": 0, "speed_mps": 0.1}, "sweep_deg"),
    ({"type": "circle", "radius_m": 1, "speed_mps": 0.1, "direction": "up"}, "direction"),
    ({"type": "spiral"}, "unknown segment type"),
    ({"type": "line", "length_m": 1}, "speed_mps"),
    ({"type": "line", "length_m": 1, "speed_mps": 1, "colour": 3}, "colour"),
])
def test_bad_segments_are_refused_with_a_reason(bad, msg):
    with pytest.raises(ValueError, match=msg):
        segment_from_dict(bad)
