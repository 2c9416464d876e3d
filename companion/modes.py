"""What each vehicle mode does, one class per mode as ArduPilot Rover's modes are (enter,
exit, update). Their MAVLink identities (numbers, PX4 encodings, base_mode flags) are in
companion/mavlink/modes.py; the vehicle that switches between them is companion/app.py.

Every mode keeps the suction running: the fan is never stopped on a wall. A mode's
``update`` returns the path sample the tracks follow this period, or None: the tracks stop.

- HOLD: the tracks stop.
- MANUAL: the ground station's sticks (MANUAL_CONTROL, RC_CHANNELS_OVERRIDE) as track speed
  set-points, open loop; the tracks stop man_timeout_s after the last input, and while the
  sticks are centred (companion/manual.py).
- GUIDED: a go-to (DO_REPOSITION, SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT) driven as a
  drivable reference from the robot to the target; there, and with no target, the tracks
  stop and the mode stays GUIDED (companion/guided.py). QGC also sets GUIDED on its way to
  a mission (before arming and MISSION_START).
- AUTO: the stored mission's reference, item by item; at its end, HOLD. Refused (MissionError)
  when the path from the robot leaves the geofence in force (companion/mavlink/fence_protocol.py).
- RTL: a straight return to home, where the robot was last armed (ArduPilot sets home at
  arming: companion/app.py); at its end, HOLD.

A driving mode drives only while armed: ``start`` builds its plan (refused with a reason,
e.g. no mission stored), called on entering it armed and on arming in it; GUIDED's is None
until a go-to comes. ``moving`` says whether the tracks may be asked to move (simulated time
runs then, companion/scheduler.py).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from companion.mavlink import modes as ident
from companion.mavlink.mission_protocol import STATE_ACTIVE, STATE_COMPLETE, STATE_PAUSED
from common.messages import Reference
from companion.manual import ManualDrive
from mission.items import MissionPlan, build_plan, change_speed, waypoint_wall
from mission.reference import Pose

if TYPE_CHECKING:  # the vehicle, companion/app.py
    from companion.app import Companion
    from companion.params import Params

#: the reference keeps its end pose this long before the mode counts as done (s)
END_SETTLE_S = 0.5


class Mode:
    ident: ident.Mode
    drives = False

    def enter(self, v: Companion) -> str | None:
        """Called before the switch; a reason refuses it."""
        return None

    def exit(self, v: Companion) -> None:
        v.stop_driving()

    def start(self, v: Companion, t: float) -> MissionPlan | None:
        raise NotImplementedError

    def update(self, v: Companion, t: float) -> Reference | ManualDrive | None:
        return None

    def moving(self, v: Companion) -> bool:
        return self.drives and v.plan is not None


class Hold(Mode):
    ident = ident.HOLD


class Manual(Mode):
    ident = ident.MANUAL

    def exit(self, v: Companion) -> None:
        v.stop_driving()
        v.manual.clear()

    def update(self, v: Companion, t: float) -> ManualDrive | None:
        return v.manual.drive(t, v.params)

    def moving(self, v: Companion) -> bool:
        return v.manual.moving(v.hw.now(), v.params.man_timeout_s)


def goto_plan(start: Pose, x_m: float, y_m: float, speed_mps: float | None, p: Params,
              t_start_s: float) -> MissionPlan:
    """The reference from ``start`` to wall (x_m, y_m) (MissionError if it cannot be driven):
    RTL's return and GUIDED's go-to (companion/guided.py)."""
    items = [change_speed(0, speed_mps)] if speed_mps is not None else []
    items.append(waypoint_wall(len(items), x_m, y_m, p))
    return build_plan(items, start, p, home_item=False, t_start_s=t_start_s)


class _Driving(Mode):
    drives = True
    done_text = ""

    def update(self, v: Companion, t: float) -> Reference | None:
        plan = v.plan
        if plan is None:
            return None
        if t >= plan.trajectory.t_end_s + END_SETTLE_S:
            self.arrive(v)
            return None
        return plan.trajectory.at(t)

    def arrive(self, v: Companion) -> None:
        """At the plan's end (after END_SETTLE_S): by default finish, then HOLD."""
        self.finish(v)
        v.plan = None
        v.switch_to(HOLD, f"{self.done_text}: HOLD")

    def finish(self, v: Companion) -> None:
        pass


class Auto(_Driving):
    ident = ident.AUTO
    done_text = "mission complete"

    def enter(self, v: Companion) -> str | None:
        return None if v.has_mission() else "AUTO refused: no mission stored"

    def start(self, v: Companion, t: float) -> MissionPlan:
        ms = v.mission
        if v.fixed_plan is not None:  # a reference given whole (sitl run's scenario)
            plan = v.fixed_plan
        else:
            plan = build_plan(v.items, v.pose(), v.params, home_item=v.home_item,
                              first=ms.current, t_start_s=t)
            fence = getattr(v.vehicle, "fence", None)  # from here, in the fence (may drive back in)
            if fence is not None:
                fence.check_plan(plan)
        ms.current = plan.first
        ms.state = STATE_ACTIVE
        v.reported = {s for s in v.reported if s < plan.first}
        ms.send_current()
        return plan

    def exit(self, v: Companion) -> None:
        v.stop_driving()
        if v.mission.state == STATE_ACTIVE:
            v.mission.state = STATE_PAUSED

    def update(self, v: Companion, t: float) -> Reference | None:
        plan = v.plan
        if plan is not None and plan.item_end_s:
            ms = v.mission
            for seq in plan.items_done(t, v.reported):
                v.reported.add(seq)
                ms.send_reached(seq)
                if seq + 1 < len(v.items):
                    ms.current = seq + 1
                ms.send_current()
        return _Driving.update(self, v, t)

    def finish(self, v: Companion) -> None:
        ms = v.mission
        ms.state = STATE_COMPLETE
        ms.current = v.plan.last
        ms.send_current()


class Rtl(_Driving):
    ident = ident.RTL
    done_text = "returned"

    def start(self, v: Companion, t: float) -> MissionPlan:
        return goto_plan(v.pose(), v.home.x_m, v.home.y_m, None, v.params, t)


class Guided(_Driving):
    ident = ident.GUIDED

    def start(self, v: Companion, t: float) -> None:
        v.guided_target = None  # entering or arming in GUIDED: hold until a go-to comes
        return None

    def exit(self, v: Companion) -> None:
        v.stop_driving()
        v.guided_target = None

    def arrive(self, v: Companion) -> None:
        """At the target the tracks stop and the mode stays GUIDED, as Rover's does."""
        v.plan = None
        x, y = v.guided_target or (float("nan"),) * 2
        v.guided_target = None
        v._say(6, f"GUIDED: reached ({x:.2f}, {y:.2f}) m")


HOLD, MANUAL, GUIDED, AUTO, RTL = Hold(), Manual(), Guided(), Auto(), Rtl()
MODES: tuple[Mode, ...] = (MANUAL, HOLD, AUTO, RTL, GUIDED)
BY_IDENT = {m.ident: m for m in MODES}
