"""The drivable heading table solved at the heading's own rate (companion/turn_table.py)."""

import math

import numpy as np
import pytest

from common.angles import wrap_pi
from companion.drivable import DrivableReference
from companion.model import RobotModel
from companion.turn_table import circular_mean, turn_table
from sitl import scenario

N = 180


def _raw_for(s0_of_psi, v, w):
    """Offsets at the 180 courses for a sideslip s0(psi) (m), heading turning at w: the
    fixed point psi = c - atan(s0(psi) w / v), as RobotModel.heading_for_course solves it."""
    out = []
    for k in range(N):
        c = 2.0 * math.pi * k / N
        psi = c
        for _ in range(200):
            psi = c - math.atan2(s0_of_psi(psi) * w, v)
        out.append(wrap_pi(psi - c))
    return out


def test_circular_mean_by_hand():
    x = np.array([0.0, 3.0, 6.0, 9.0])
    assert circular_mean(x, 1) == pytest.approx([4.0, 3.0, 6.0, 5.0])  # (9+0+3)/3, ...
    assert circular_mean(x, 0) == pytest.approx(x)


def test_a_constant_sideslip_is_left_as_it_is():
    # a constant offset has no slope: the heading turns at the path's rate, nothing to solve
    raw = [0.1] * N
    tab = turn_table(raw, 12, 0.075, 0.2)
    assert len(tab) == N + 1 and tab[0] == tab[-1]
    assert tab[:-1] == pytest.approx(raw, abs=1e-12)


@pytest.mark.parametrize("w", [0.2, -0.2, 0.05])
def test_the_table_satisfies_the_sideslip_at_its_own_rate(w):
    # s0 changing with heading (gravity's lateral part): offset(c) must equal
    # -atan(s0(c + offset) w (1 + offset'(c)) / v), which the table solved at w misses
    v, amp = 0.075, 0.04
    s0 = lambda psi: amp * math.cos(psi)  # noqa: E731
    raw = _raw_for(s0, v, w)
    tab = np.array(turn_table(raw, 0, v, w)[:-1])
    course = 2.0 * math.pi * np.arange(N) / N
    slope = (np.roll(tab, -1) - np.roll(tab, 1)) * N / (4.0 * math.pi)
    want = -np.arctan2(amp * np.cos(course + tab) * w * (1.0 + slope), v)
    assert np.max(np.abs(tab - want)) < 5e-5  # s0 interpolated between the 2-deg entries
    # and it differs from the table solved at w where the offset changes with course
    assert np.max(np.abs(tab - np.array(raw))) > math.radians(0.2 if abs(w) > 0.1 else 0.02)


def test_the_papers_circle_table_agrees_with_the_model_solved_at_the_new_rate():
    # The approximation (s0 taken independent of the yaw rate) against re-solving the whole
    # skid model at each entry's own rate w (1 + offset'), smoothed alike: within 0.25 deg
    # (0.18 deg, 0.05 RMS, measured against six such passes).
    model = RobotModel(scenario.load("paper_circle").make_params())
    v, w = 0.075, 0.2
    tab = np.array(DrivableReference(model)._build(v, w)[:-1])
    slope = (np.roll(tab, -1) - np.roll(tab, 1)) * N / (4.0 * math.pi)
    resolved = np.array([wrap_pi(model.heading_for_course(2 * math.pi * k / N, v, w * (1.0 + slope[k]))
                                 - 2 * math.pi * k / N) for k in range(N)])
    h = DrivableReference.SMOOTH_DEG * N // 360
    assert np.max(np.abs(circular_mean(resolved, h) - tab)) < math.radians(0.25)
    # the table solved at w alone is 1-2 deg away from it
    at_w = [wrap_pi(model.heading_for_course(2 * math.pi * k / N, v, w) - 2 * math.pi * k / N) for k in range(N)]
    assert np.max(np.abs(circular_mean(np.array(at_w), h) - tab)) > math.radians(1.0)


def test_no_turn_leaves_the_smoothed_offsets():
    raw = [0.01 * math.sin(2 * math.pi * k / N) for k in range(N)]
    assert turn_table(raw, 12, 0.075, 0.0)[:-1] == pytest.approx(list(circular_mean(np.array(raw), 6)), abs=1e-15)


def test_the_builder_solves_a_table_only_where_its_cost_fits():
    # the last unit of a table (its solve, 3-7 ms) waits for a period with room for it, as a
    # crab angle does: the scheduler's later calls in a period give no room and a short deadline
    import time
    from companion.sideslip_tables import TableBuilder
    from companion.params import Params
    from mission.reference import Arc, Pose, ReferenceTrajectory
    d = DrivableReference(RobotModel(Params()))
    b = d.pending = TableBuilder(d)
    b.enqueue(ReferenceTrajectory(Pose(2.0, 2.0, 0.0), [Arc(0.2345, 360.0, 0.05)]))  # a table no other test builds
    while len(b._jobs[0].raw) < N:
        b.work(time.perf_counter() + 1.0, slice_s=1.0)
    assert b.busy and b.stats["tables"] == 0
    now = time.perf_counter()
    assert b.work(now + 0.0005, room_end=None) == 0 and b.stats["tables"] == 0  # no room: waits
    assert b.work(time.perf_counter() + 1.0, room_end=time.perf_counter() + 1.0) == 1
    assert b.stats["tables"] == 1 and not b.busy
