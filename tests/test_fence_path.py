"""The fence's path check (mission/fence.py Fence.path_exit) skips the path samples a
clearance already decides: it must answer exactly what sampling every one of them did, on
missions, go-tos and resumed missions from inside and outside fences of every zone kind."""

from __future__ import annotations

import math
import random

import pytest

from common.params import Params
from mission import fence as geo
from mission.items import (FRAME_MISSION, NAV_DELAY, MissionError, MissionItem, WallMap, build_plan,
                           circle_wall, home_item, renumber, waypoint_wall)
from mission.reference import Arc, Line, Pose

P = Params()
WALL = WallMap.from_params(P)


def every_sample_exit(fence: geo.Fence, traj):
    """path_exit as it was: every sample PATH_STEP_M apart computed (the reference)."""
    entered = False
    x = y = math.nan
    for pc in traj.pieces:
        seg = pc.seg
        if isinstance(seg, Line):
            n = max(1, math.ceil(seg.length_m / geo.PATH_STEP_M))
        elif isinstance(seg, Arc):
            n = max(1, math.ceil(min(abs(math.radians(seg.sweep_deg)), 2 * math.pi) * seg.radius_m / geo.PATH_STEP_M))
        else:
            n = 1
        dur = pc.duration if not isinstance(seg, Arc) else min(pc.duration, 2 * math.pi * seg.radius_m / seg.speed_mps)
        for k in range(n + 1):
            tau = dur * k / n
            x, y = pc.at(tau)[:2]
            if fence.clearance(x, y) >= -1e-9:
                entered = True
            elif entered:
                return pc.t0 + tau, x, y, "the path leaves the fence"
    return None if entered else (traj.t_end_s, x, y, "the path never comes into the fence, ending")


def _fences(rng):
    out = [geo.Fence.of_wall(WALL)]
    while len(out) < 8:
        items = []
        for _ in range(rng.randint(1, 3)):
            if rng.random() < 0.5:
                cx, cy, r = rng.uniform(1, 9), rng.uniform(1, 9), rng.uniform(0.5, 4)
                k = rng.randint(3, 6)
                pts = [(cx + r * math.cos(a), cy + r * math.sin(a))
                       for a in sorted(rng.uniform(0, 2 * math.pi) for _ in range(k))]
                items += geo.polygon_items(len(items), pts, P, inclusion=rng.random() < 0.5)
            else:
                items.append(geo.circle_item(len(items), rng.uniform(1, 9), rng.uniform(1, 9),
                                             rng.uniform(0.2, 3), P, inclusion=rng.random() < 0.5))
        try:
            out.append(geo.build_fence(items, WALL))
        except MissionError:
            continue  # crossing itself, or no area: refused at upload, never checked against
    return out


def _missions(rng):
    out = []
    while len(out) < 12:
        items = [home_item(P)]
        for _ in range(rng.randint(1, 4)):
            if rng.random() < 0.3:
                r = rng.uniform(0.1, 1.0)
                items.append(circle_wall(0, rng.uniform(0.2 + r, 9.8 - r), rng.uniform(0.2 + r, 9.8 - r), r, P,
                                         turns=rng.choice((0.5, 1.0, 2.0)), ccw=rng.random() < 0.5))
            else:
                items.append(waypoint_wall(0, rng.uniform(0.2, 9.8), rng.uniform(0.2, 9.8), P))
        if rng.random() < 0.2:
            items.append(MissionItem(0, FRAME_MISSION, NAV_DELAY, 2.0, -1.0, -1.0, -1.0, 0, 0, 0.0))
        out.append(renumber(items))
    return out


@pytest.mark.parametrize("seed", range(3))
def test_the_same_exits_as_every_sample(seed):
    rng = random.Random(seed)
    fences, outcomes = _fences(rng), set()
    for items in _missions(rng):
        for _ in range(2):  # from a pose anywhere, the wall's margin band and beyond included
            start = Pose(rng.uniform(-0.5, 10.5), rng.uniform(-0.5, 10.5), rng.uniform(-math.pi, math.pi))
            first = rng.randint(1, len(items) - 1)
            try:
                plan = build_plan(items, start, P, home_item=True, first=first)
            except MissionError:
                continue
            for f in fences:
                want = every_sample_exit(f, plan.trajectory)
                assert f.path_exit(plan.trajectory) == want
                outcomes.add(None if want is None else want[3])
    assert outcomes == {None, "the path leaves the fence", "the path never comes into the fence, ending"}


def test_a_path_along_the_boundary_and_a_resumed_delay_outside():
    """Clearances of 0 (a pass on the usable rectangle's edge) and a plan that never moves
    from a pose in the margin band: decided as before."""
    f = geo.Fence.of_wall(WALL)
    items = renumber([home_item(P), waypoint_wall(0, 0.2, 0.2, P), waypoint_wall(0, 9.79, 0.2, P),
                      MissionItem(0, FRAME_MISSION, NAV_DELAY, 2.0, -1.0, -1.0, -1.0, 0, 0, 0.0)])
    for start, first in ((Pose(0.2, 0.2, 0.0), 1), (Pose(0.1, 1.0, 0.0), 3), (Pose(5.0, 5.0, 0.0), 1)):
        plan = build_plan(items, start, P, home_item=True, first=first)
        assert f.path_exit(plan.trajectory) == every_sample_exit(f, plan.trajectory)
    plan = build_plan(items, Pose(0.1, 1.0, 0.0), P, home_item=True, first=3)
    assert f.path_exit(plan.trajectory)[3] == "the path never comes into the fence, ending"


def test_the_upload_checks_the_fence_on_the_plan_its_item_check_built():
    """mission/items.py check_mission returns the plan it built; the fence check on it
    refuses what the fence check building its own refuses."""
    from mission.items import check_mission
    f = geo.build_fence([geo.circle_item(0, 5.0, 5.0, 1.0, P)], WALL)
    across = renumber([home_item(P), waypoint_wall(0, 3.0, 5.0, P), waypoint_wall(0, 7.0, 5.0, P)])
    beside = renumber([home_item(P), waypoint_wall(0, 3.0, 3.0, P), waypoint_wall(0, 7.0, 3.0, P)])
    assert check_mission(renumber([home_item(P)]), P, True) is None  # nothing to drive
    plan = check_mission(beside, P, True)
    assert plan.trajectory.length_m() == pytest.approx(4.0, abs=0.02)
    geo.check_mission(beside, f, P, True, plan)
    with pytest.raises(MissionError) as built:
        geo.check_mission(across, f, P, True)
    with pytest.raises(MissionError) as given:
        geo.check_mission(across, f, P, True, check_mission(across, P, True))
    assert str(given.value) == str(built.value) and "leaves the fence" in str(given.value)
