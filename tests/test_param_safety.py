"""No PARAM_SET can drop the robot off the wall (issue 11, part 2).

- Robot configuration (``ParamSpec.config_only``) is read-only over MAVLink: PARAM_VALUE
  echoes the stored value, a STATUSTEXT names the reason, nothing is stored or persisted.
- A tunable set that would leave Ks x dp_min out of the fan's reach, or Ks below Ks_min, is
  refused the same way.
- The sweep: every exposed parameter to its minimum, its maximum and beyond (every choice
  index and one past the last), NaN, parked and mid-mission, through the vehicle's own
  dispatch, on the in-process simulated robot (truth estimate: the plant's physics are the
  robot's, fixed at start; the companion's parameters are what the link changes). After each
  set the robot runs, and the set is undone: the robot must neither slide nor detach nor tip,
  and the true chamber pressure must stay at or above the robot's dp_min.
"""

from __future__ import annotations

import json
import math

import pytest
from pymavlink.dialects.v20 import common as ml

from companion.mavlink import modes
from companion.mavlink.param_safety import fan_capacity_pa, worst_setpoint
from companion.mavlink.params_protocol import EXPOSED, encode, mav_type, param_id_of
from companion.model import RobotModel
from companion.params import Params, spec
from mission.items import WallMap, circle_wall, home_item

MAV = ml.MAVLink(None, srcSystem=255, srcComponent=190)
PARTS = 4  # the sweep in parts, so pytest -n spreads it


def _param_set(name: str, wire: float):
    s = spec(name)
    return MAV.param_set_encode(1, 1, param_id_of(name).encode(), wire, mav_type(s))


class Capture:
    """What the parameter protocol sends (PARAM_VALUE) and says (STATUSTEXT)."""

    def __init__(self, app) -> None:
        self.sent, self.said = [], []
        proto = app.vehicle.params_proto
        proto.send = self.sent.append
        proto.statustext = lambda sev, text: self.said.append(text)


def _set(app, name: str, wire: float) -> None:
    app.vehicle._dispatch(_param_set(name, wire), app.wall_clock())


def test_robot_configuration_is_read_only_over_mavlink(make_companion, param_file):
    app = make_companion(Params(estimator="truth"), param_file=param_file)
    cap = Capture(app)
    before = app.params
    for name, wire in (("fan_max_rpm", 100.0), ("m", 0.1), ("fs_dp_action", 2.0), ("Ks_min", 1.0),
                       ("dp_min_form", 1.0), ("mav_sysid", 99.0), ("ctrl_rate_hz", 1000.0),
                       ("a_max_g", 0.0), ("gamma_deg", 90.0), ("mav_signing", 1.0)):
        cap.sent.clear()
        cap.said.clear()
        _set(app, name, wire)
        assert app.params == before, name
        err, pv = cap.sent  # PARAM_ERROR (the refusal), then PARAM_VALUE (the stored value)
        assert err.get_type() == "PARAM_ERROR" and err.error == ml.MAV_PARAM_ERROR_PERMISSION_DENIED
        assert pv.param_id == param_id_of(name)
        assert pv.param_value == pytest.approx(encode(spec(name), getattr(before, name), False))
        (text,) = cap.said
        assert "robot configuration" in text and "restart" in text, text
    assert not param_file.exists()  # nothing persisted


def test_ks_floor_and_fan_reach_checked_on_set(make_companion):
    app = make_companion(Params(estimator="truth"))
    cap = Capture(app)
    p = app.params
    _set(app, "Ks", 1.2)  # below Ks_min = 1.5
    assert app.params.Ks == p.Ks and "SUCT_KS 1.2 is below its floor SUCT_KS_MIN" in cap.said[-1], cap.said
    cap_pa = fan_capacity_pa(p)
    need_at_ks1 = worst_setpoint(p.replace(Ks=1.0))[0]
    too_much = math.ceil(cap_pa / need_at_ks1 * 10) / 10 + 0.1  # just past what the fan can hold
    _set(app, "Ks", too_much)
    assert app.params.Ks == p.Ks and "exceeds what the fan can hold" in cap.said[-1], cap.said
    assert isinstance(cap.sent[-1], ml.MAVLink_param_value_message) and cap.sent[-1].param_value == p.Ks
    _set(app, "Ks", 2.5)  # inside both
    assert app.params.Ks == 2.5


def _values(s) -> list[float]:
    """The wire values of the sweep: every choice and one past; lo, hi and beyond; NaN."""
    if s.choices:
        return [float(k) for k in range(len(s.choices) + 1)] + [math.nan]
    out = []
    for bound, sign in ((s.lo, -1.0), (s.hi, 1.0)):
        if bound is None:
            out.append(sign * 1e30)
        else:
            out += [float(bound), float(bound) + sign * max(1.0, abs(bound))]
    return out + [math.nan]


def _run_checked(app, phys: RobotModel, seconds: float, where: str, failures: list) -> None:
    hw = app.hw
    worst = math.inf
    for _ in range(int(seconds * phys.p.ctrl_rate_hz)):
        app.tick()
        tr = hw.read_truth
        worst = min(worst, tr.dp_pa - phys.dp_min(tr.psi_rad))
    events = hw.new_events()
    if events or worst < 0.0:
        failures.append(f"{where}: events {events}, dp - dp_min down to {worst:.0f} Pa")


def _sweep(app, driving: bool, names: list[str]) -> list[str]:
    base = app.params
    phys = RobotModel(base)  # the robot the plant is: its dp_min
    Capture(app)
    failures: list[str] = []
    for name in names:
        for wire in _values(spec(name)):
            if driving and (app.mode is not modes.AUTO or app.plan is None):
                failures.append(f"{name}={wire}: not driving any more ({app.mode.name})")
                assert app.set_mode(modes.AUTO) is None
            core = app.core
            _set(app, name, wire)
            changed = app.params != base
            _run_checked(app, phys, 0.5 if changed else 0.05, f"{name}={wire}", failures)
            if changed:  # undo it: the parameters and the controllers they were built into
                app.store.params, app.store.saved, app.core = base, {}, core
                app.vehicle.wall = WallMap.from_params(base)
                app.vehicle.telemetry.apply_params(base)
    return failures


@pytest.mark.slow
@pytest.mark.parametrize("driving", [False, True], ids=["parked", "mid_mission"])
@pytest.mark.parametrize("part", range(PARTS))
def test_no_single_param_set_drops_the_robot(make_companion, driving, part):
    app = make_companion(Params(estimator="truth"))
    p = app.params
    x0, y0 = app.hw.read_truth.x_m, app.hw.read_truth.y_m
    if driving:
        app.vehicle.mission._store([home_item(p), circle_wall(1, 2.0, 2.0, 0.375, p, turns=10)])
        assert app.set_mode(modes.AUTO) is None and app.arm(True, False) is None
        for _ in range(200):
            app.tick()
    names = [s.name for s in EXPOSED][part::PARTS]
    failures = _sweep(app, driving, names)
    _run_checked(app, RobotModel(p), 2.0, "after the sweep", failures)
    assert not failures, "\n".join(failures)
    tr = app.hw.read_truth
    if not driving:  # parked: it has not moved
        assert math.hypot(tr.x_m - x0, tr.y_m - y0) < 0.005
    print(json.dumps({"params": len(names), "driving": driving, "t_s": app.hw.now()}))
