"""GUIDED go-to and MANUAL input, as the vehicle (companion/app.py) takes them from its link.

A go-to (DO_REPOSITION, SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT, read by
companion/mavlink/guidance.py) becomes a drivable reference from the robot's estimated pose
to the target, built as RTL's is (mission/items.py build_plan: a pivot onto the bearing,
then a straight line at the go-to's speed). It is refused, with the reason, when:
- the vehicle is not armed, or not in GUIDED (DO_REPOSITION with MAV_DO_REPOSITION_FLAGS_
  CHANGE_MODE switches to GUIDED, as ArduPilot Rover does, once its go-to has passed the
  checks below: ``plan_goto`` first, the switch, then ``drive_goto``);
- the target is off the wall or beyond the geofence in force (companion/mavlink/
  fence_protocol.py), or the path to it leaves the fence;
- the speed is outside [mis_speed_min_mps, v_max_mps] (-1, 0 or NaN: mis_speed_mps).
A refused go-to changes nothing, not even the mode: a go-to being driven goes on. At the
target the robot stops and stays in GUIDED (ArduPilot Rover holds there too); a new go-to
replaces the one being driven, from where the robot is. Leaving GUIDED, disarming or a
failsafe drops the target: arming again in GUIDED never resumes an old go-to.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from companion import modes
from mission.items import MissionError, MissionPlan

if TYPE_CHECKING:
    from companion.params import Params

#: a target this close (m) to the one being driven is the same target (a stream of position
#: set-points, offboard style, does not restart the reference every message)
SAME_TARGET_M = 0.01


def goto_speed(speed: float | None, p: Params) -> tuple[float | None, str | None]:
    """The go-to speed asked (None: the mission speed), or the reason it is refused."""
    if speed is None or not speed > 0.0:  # -1 (the spec's "default"), 0, NaN
        return None, None
    if not p.mis_speed_min_mps <= speed <= p.v_max_mps:
        return None, (f"speed {speed:g} m/s outside [{p.mis_speed_min_mps:g}, {p.v_max_mps:g}] "
                      f"(mis_speed_min_mps, v_max_mps)")
    return speed, None


class GuidedDriving:
    """The Companion's go-to and manual-input entry points (mixed into companion/app.py)."""

    guided_target: tuple[float, float] | None = None

    def goto(self, x_m: float, y_m: float, speed_mps: float | None = None) -> str | None:
        """Drive to wall (x_m, y_m) in GUIDED; None, or why not (nothing changes then)."""
        if self.armed and self._mode is not modes.GUIDED:
            return f"go-to refused: in {self.mode.name}, not GUIDED"
        cur = self.guided_target
        same = cur is not None and abs(cur[0] - x_m) + abs(cur[1] - y_m) < SAME_TARGET_M
        if same and self.armed and self.plan is not None and goto_speed(speed_mps, self.params)[1] is None:
            return None  # the target being driven, sent again (a bad speed is refused below)
        plan = self.plan_goto(x_m, y_m, speed_mps)
        if isinstance(plan, str):
            return plan
        self.drive_goto(plan, x_m, y_m)
        return None

    def plan_goto(self, x_m: float, y_m: float, speed_mps: float | None = None) -> MissionPlan | str:
        """The go-to's plan from here and now, or why it is refused (not armed, the speed, the
        fence, the wall): the checks, in any mode, changing nothing (a DO_REPOSITION that
        switches to GUIDED plans first, companion/mavlink/guidance.py)."""
        if not self.armed:
            return "go-to refused: not armed"
        speed, why = goto_speed(speed_mps, self.params)
        if why:
            return f"go-to refused: {why}"
        fence = getattr(self.vehicle, "fence", None)  # a link with no fence: the wall's checks alone
        try:
            if fence is not None:
                fence.fence.check_point(x_m, y_m, 0.0, None, "go-to target")
            plan = modes.goto_plan(self.pose(), x_m, y_m, speed, self.params, self.hw.now())
            if fence is not None:
                fence.check_plan(plan)
        except MissionError as e:
            return f"go-to refused: {e}"
        return plan

    def drive_goto(self, plan: MissionPlan, x_m: float, y_m: float) -> None:
        """Drive a plan from ``plan_goto`` to (x_m, y_m), in GUIDED (it replaces the one driven)."""
        self.plan, self.guided_target = plan, (x_m, y_m)
        self.core.prepare(plan.trajectory, defer=self.defer_preparation)
        self._say(6, f"GUIDED: to ({x_m:.2f}, {y_m:.2f}) m, {plan.trajectory.duration_s:.1f} s")

    def manual_input(self, fwd: float, turn: float, sysid: int | None = None) -> bool:
        """A stick input (-1..1 forward, -1..1 turn right); True if MANUAL takes it now
        (armed in MANUAL), else it is dropped."""
        if not (self.armed and self._mode is modes.MANUAL):
            return False
        self.manual.set(self.hw.now(), fwd, turn, sysid)
        return True
