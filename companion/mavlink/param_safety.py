"""What a ground station may not do to the parameters: the checks on PARAM_SET.

1. Robot configuration (``ParamSpec.config_only``, declared on each row: common/params.py)
   is read-only over MAVLink: the robot's body, wall, fan and motor limits, the reading of
   dp_min, the floor of Ks, failsafe actions, identity and control rate.
2. A tunable parameter is set only if the robot still hangs on the wall afterwards: the
   suction set-point Ks x dp_min must be reachable on every heading of the current wall
   within what the fan can physically produce, fan_k_pa_per_rpm2 x fan_max_rpm^2 at the
   worst leakage (divided by 1 + leak_amp), and Ks may not go below Ks_min.

A refusal is a reason (str); the protocol answers it with PARAM_VALUE echoing the stored
value and a STATUSTEXT. Nothing is stored on a refusal.
"""

from __future__ import annotations

import math

from companion.model import RobotModel
from companion.params import Params, ParamSpec, spec

HEADINGS = 72  # every 5 deg


def config_refusal(spec: ParamSpec, pid: str) -> str | None:
    """Why a ground station may not set this parameter, or None."""
    if spec.tunable:
        return None
    return (f"param set refused: {pid} is robot configuration ({spec.config_only}); set it in "
            f"the parameter file or with --set at start: takes effect only at restart")


def fan_capacity_pa(p: Params) -> float:
    """The chamber pressure the fan can hold at its physical limit, at the worst leakage."""
    return p.fan_k_pa_per_rpm2 * p.fan_max_rpm ** 2 / (1.0 + p.leak_amp)


def worst_setpoint(p: Params) -> tuple[float, float]:
    """(Ks x dp_min at the heading that needs most, that heading in deg) on the current wall."""
    model = RobotModel(p)
    worst, at = -math.inf, 0.0
    for k in range(HEADINGS):
        psi = 2.0 * math.pi * k / HEADINGS
        need = p.Ks * model.dp_min(psi)
        if need > worst:
            worst, at = need, math.degrees(psi)
    return worst, at


def suction_refusal(old: Params, new: Params, pid: str) -> str | None:
    """Why the set that makes ``new`` of ``old`` would leave the robot short of suction."""
    if new.Ks < new.Ks_min and new.Ks < old.Ks:
        return f"param set refused: {pid} {new.Ks:g} is below its floor {spec('Ks_min').mav_id} {new.Ks_min:g}"
    cap = fan_capacity_pa(new)
    need, at = worst_setpoint(new)
    if need > cap and need > worst_setpoint(old)[0]:
        return (f"param set refused: {pid}: Ks x dp_min {need:.0f} Pa at heading {at:.0f} deg "
                f"exceeds what the fan can hold, {cap:.0f} Pa")
    return None
