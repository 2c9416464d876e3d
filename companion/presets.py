"""Named configurations of the controllers, and the additions that separate them.

    'paper'  the paper's controllers as printed: Table 1 read as printed, the path's own
             heading as reference (eq. 38-39), no twist feedback, no turning pressure floor,
             no sideslip learning, no noise band, the set-point Ks dp_min of eq. 36;
    'ours'   the parameter defaults: the paper's controllers plus every addition below.

Each addition is one parameter; its ``off`` value is the paper's. ``sitl run --preset paper``
(or ``preset = "paper"`` at the top of a scenario file) starts from the paper's
configuration; ``--set`` and a scenario's [params] still apply on top. The reproduction
report (sitl/report_anatomy.py) measures each addition alone on top of 'paper'.

Readings of the paper's equations where its text contradicts itself (the dp_min terms, the
rule table's orientation, the fuzzy input ranges, the twist clips) are not additions: they
are listed with their alternatives in sitl/report_choices.py.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from companion.params import Params


@dataclass(frozen=True)
class Addition:
    """One of our additions to the paper's controllers, and the parameter that turns it off."""
    key: str  # short name, used in report tables
    param: str
    off: Any  # the paper's value of the parameter
    what: str  # what it does
    controllers: tuple[str, ...]  # the trajectory controllers it acts on
    needs_oracle: bool = False  # it reads a quantity no sensor aboard measures

    @property
    def on(self) -> Any:
        """Our value: the parameter's default."""
        return getattr(Params(), self.param)


ADDITIONS: tuple[Addition, ...] = (
    Addition("prose rules", "fuzzy_rules", "printed",
             "the gain scheduler's rule base is the table built from the paper's prose (3.2.2: "
             "Ky grows with the lateral error, Kpsi with the heading error), not Table 1 as printed", ("flct",)),
    Addition("twist feedback", "twist_feedback", "off",
             "the twist error also acts on the track speed targets, proportionally (twist_Kfb) and "
             "integrally (twist_Ki): stiff tracks make the computed force move the sprocket speed "
             "by little, and in a skid turn the tracks deliver less than Wong's law", ("flct",)),
    Addition("turning floor", "turn_pressure_floor", "off",
             "while the reference turns the suction set-point is at least Ks times the mean of "
             "dp_min over all headings, so the chamber does not dip where only the steering "
             "condition binds", ("flct", "pid")),
    Addition("drivable heading", "reference_heading", "path",
             "the heading reference includes the sideslip of a skid turn and the crab under the "
             "robot's weight (the heading at which its centre moves along the path)", ("flct", "pid")),
    Addition("sideslip learning", "sideslip_learning", "off",
             "the drivable heading's model sideslip is corrected from the measured lateral speed; "
             "no sensor aboard measures it (the EKF draws it from the same model), so it acts only "
             "on the simulator's oracle", ("flct", "pid"), needs_oracle=True),
    Addition("sideslip adaptation", "sideslip_adapt", "off",
             "the drivable heading's model sideslip and crab are scaled by what the lateral "
             "error says, for a robot heavier or lighter, or a wall more or less slippery, than "
             "the model believes (companion/sideslip_adapt.py)", ("flct", "pid")),
    Addition("grip boost", "grip_boost", "off",
             "the suction set-point is raised (up to grip_boost_max times) when the tracks slip "
             "lengthwise or sideways more than the estimator's model explains, and kept there "
             "(companion/grip_boost.py)", ("flct", "pid")),
    Addition("noise band", "noise_band", "off",
             "within a few sigmas of the path the lateral error is shrunk so the position "
             "estimate's noise costs at most ctrl_noise_heading_deg of heading "
             "(companion/noise_floor.py); no effect on the truth, where sigma is 0", ("flct", "pid")),
)

PRESETS: dict[str, dict[str, Any]] = {
    "ours": {},
    "paper": {**{a.param: a.off for a in ADDITIONS}, "pressure_setpoint": "paper"},
}


def preset_overrides(name: str) -> dict[str, Any]:
    """The parameter values of a named configuration (on top of the defaults)."""
    try:
        return dict(PRESETS[name])
    except KeyError:
        raise ValueError(f"unknown preset {name!r}: one of {', '.join(PRESETS)}") from None


def with_preset(name: str | None, base: Params | None = None) -> Params:
    """``base`` (default: the defaults) with a named configuration applied."""
    p = base if base is not None else Params()
    return p.replace(**preset_overrides(name)) if name else p
