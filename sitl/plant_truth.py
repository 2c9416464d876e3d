"""The plant's truth apart from the controllers' belief.

A run has two parameter sets: the *belief* (what the controllers, the estimator and the
suction set-point compute with: the defaults, the scenario's [params], ``--set NAME=V``)
and the *truth* the simulated world runs on: the belief with plant-only overrides on top
(a scenario's [plant] table, ``--set plant.NAME=V``). Only physical parameters (the
robot's body, its wall, fan and motors) can differ: a robot 30% heavier than its model
is ``--set plant.m=3.55``; 30% less friction than believed is ``--set plant.mu=0.4``.
"""

from __future__ import annotations

from typing import Any, Iterable, Mapping

from companion.params import Params, spec

PLANT_GROUPS = ("robot", "wall", "fan", "motor")
PREFIX = "plant."


def split_assignments(assignments: Iterable[str]) -> tuple[list[str], dict[str, str]]:
    """``--set`` assignments split into the belief's (NAME=V) and the plant's (plant.NAME=V,
    values still text)."""
    belief, plant = [], {}
    for a in assignments:
        name, sep, value = a.partition("=")
        if not sep:
            raise ValueError(f"--set {a!r}: expected NAME=VALUE")
        if name.strip().startswith(PREFIX):
            plant[name.strip()[len(PREFIX):]] = value.strip()
        else:
            belief.append(a)
    return belief, plant


def check_plant_names(overrides: Mapping[str, Any]) -> None:
    """Refuse a plant-only override of a parameter that is not physical."""
    for name in overrides:
        s = spec(name)
        if s.group not in PLANT_GROUPS:
            raise ValueError(f"plant.{name}: only the robot's physical parameters can differ in the "
                             f"plant (groups {', '.join(PLANT_GROUPS)}); {name!r} is in [{s.group}]")


def truth_params(belief: Params, overrides: Mapping[str, Any] | None) -> Params:
    """The parameters the world runs on: the belief with the plant-only overrides (values
    as numbers or as text), checked like any parameter."""
    if not overrides:
        return belief
    check_plant_names(overrides)
    text = [f"{k}={v}" for k, v in overrides.items() if isinstance(v, str)]
    vals = {k: v for k, v in overrides.items() if not isinstance(v, str)}
    p = belief.replace(**vals) if vals else belief
    return p.with_assignments(text) if text else p


def plant_differences(belief: Params, truth: Params) -> dict[str, Any]:
    """The parameters where the plant differs from the belief."""
    b, t = belief.as_dict(), truth.as_dict()
    return {k: t[k] for k in t if t[k] != b.get(k)}
