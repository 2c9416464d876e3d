"""Regenerate the shipped mission plans (QGroundControl .plan files) from their wall geometry.

    .venv/bin/python -m mission.plans.generate

Positions are wall (X, Y) metres carried as lat/lon around the default wall origin
(params origin_lat_deg, origin_lon_deg); home is the origin. The simulated robot starts at
(1.0, 1.0) heading up (sitl/companion_sim.py), so the missions start there.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from common.params import Params
from mission.items import FRAME_GLOBAL_REL, FRAME_MISSION, NAV_DELAY, MissionItem, change_speed, circle_wall, renumber, waypoint_wall
from mission.plan import PlanFile, save

HERE = Path(__file__).resolve().parent


def delay(seq: int, s: float) -> MissionItem:
    return MissionItem(seq, FRAME_MISSION, NAV_DELAY, s, -1.0, -1.0, -1.0, 0, 0, 0.0)


def plans(p: Params) -> dict[str, tuple[str, list[MissionItem], float]]:
    wp = lambda x, y, hold=0.0: waypoint_wall(0, x, y, p, hold)  # noqa: E731
    out = {}
    # Paper 4.1: straight line up the wall, 1.65 m at 0.055 m/s.
    out["paper_straight"] = ("straight line up the wall at 0.055 m/s (paper 4.1)",
                             [change_speed(0, 0.055), wp(1.0, 1.0), wp(1.0, 2.65)], 0.055)
    # Paper 4.2: circle of 0.75 m diameter at 0.075 m/s, one turn counter-clockwise, the robot
    # starting 0.2 m outside it.
    out["paper_circle"] = ("circle of 0.75 m diameter at 0.075 m/s (paper 4.2)",
                           [change_speed(0, 0.075), circle_wall(0, 1.575, 1.0, 0.375, p, 1.0, ccw=True)],
                           0.075)
    # Wall inspection: horizontal passes 0.4 m apart over a 3 m x 2 m patch at 0.1 m/s.
    lawn = [change_speed(0, 0.1)]
    y, left = 1.0, True
    for _ in range(6):
        xs = (1.0, 4.0) if left else (4.0, 1.0)
        lawn += [wp(xs[0], y), wp(xs[1], y)]
        y, left = y + 0.4, not left
    out["wall_inspection_lawnmower"] = ("lawnmower over a 3 m x 2 m patch, passes 0.4 m apart", lawn, 0.1)
    # Corners up and down the wall: a sawtooth of diagonal climbs and descents, a vertical
    # climb and descent, a pause at the top corner.
    corners = [change_speed(0, 0.08), wp(1.0, 1.0), wp(1.8, 2.6), wp(2.6, 1.0), wp(3.4, 2.6, hold=2.0),
               wp(3.4, 3.4), delay(0, 1.0), wp(4.2, 3.4), wp(4.2, 1.0), wp(1.0, 1.0)]
    out["corners_up_down"] = ("sawtooth of climbs and descents with corners, a vertical climb "
                              "and descent", corners, 0.08)
    return out


def main() -> None:
    p = Params()
    for name, (_, items, v) in plans(p).items():
        # Frame 3 (GLOBAL_RELATIVE_ALT), as QGroundControl writes and uploads its plans.
        items = [replace(it, frame=FRAME_GLOBAL_REL) if it.frame == 6 else it for it in items]
        save(PlanFile(renumber(items), (p.origin_lat_deg, p.origin_lon_deg, 0.0), v), HERE / f"{name}.plan")
        print(HERE / f"{name}.plan")


if __name__ == "__main__":
    main()
