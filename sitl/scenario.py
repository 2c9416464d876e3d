"""Scenarios as TOML files: the wall, the robot's start, the reference it must track.

    name = "paper_straight"
    description = "..."
    duration_s = 30.0              # how long to run (default: the reference's duration)

    [initial]                       # the robot's true start pose
    x_m = 0.0
    y_m = 0.2
    psi_deg = 0.0

    [reference]                     # where the reference starts, then its segments
    x_m = 0.0
    y_m = 0.0
    psi_deg = 0.0
    [[reference.segments]]
    type = "line"                   # line | arc | circle | pivot | hold (mission/reference.py)
    length_m = 1.65
    speed_mps = 0.055

    [params]                        # parameter overrides (companion/params.py names)
    gamma_deg = 0.0

A [plant] table sets physical parameters for the simulated world alone (the controllers
keep their belief; sitl/plant_truth.py), e.g. ``[plant]\nmu = 0.4``.

A top-level ``preset = "paper"`` (before any table) starts from a named configuration of the
controllers (companion/presets.py) instead of the defaults; [params] applies on top.

Shipped scenarios live in sitl/scenarios/; a name without a path finds them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.params import Params, read_toml
from companion.presets import with_preset
from sitl.plant_truth import truth_params
from mission.reference import Pose, ReferenceTrajectory, segment_from_dict

SCENARIO_DIR = Path(__file__).parent / "scenarios"
_TOP_KEYS = {"name", "description", "duration_s", "initial", "reference", "params", "paper", "faults", "preset", "plant"}


@dataclass
class Scenario:
    name: str
    description: str
    initial: Pose
    trajectory: ReferenceTrajectory
    duration_s: float
    params: dict[str, Any] = field(default_factory=dict)
    preset: str | None = None  # a named configuration (companion/presets.py) under [params]
    plant: dict[str, Any] = field(default_factory=dict)  # plant-only overrides (sitl/plant_truth.py)
    paper: dict[str, Any] = field(default_factory=dict)  # what the paper reports, for the report
    faults: dict[str, Any] = field(default_factory=dict)
    source: str = ""

    def make_params(self, base: Params | None = None, preset: str | None = None) -> Params:
        """The run's parameters: ``base`` (default: the defaults), then the named configuration
        (``preset``, else the scenario's own; companion/presets.py), then the scenario's [params]."""
        return Params.from_mapping(self.params, with_preset(preset or self.preset, base))


def shipped() -> list[str]:
    """Names of the scenarios shipped in sitl/scenarios/."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def find(name_or_path: str) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.exists():
        return p
    cand = SCENARIO_DIR / f"{p.stem if p.suffix == '.toml' else name_or_path}.toml"
    if cand.exists():
        return cand
    raise ValueError(f"no scenario {name_or_path!r}: not a file, and not one of the shipped "
                     f"scenarios ({', '.join(shipped())})")


def load(name_or_path: str) -> Scenario:
    path = find(name_or_path)
    data = read_toml(path)
    try:
        return from_dict(data, source=str(path))
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


def _pose(d: dict, what: str) -> Pose:
    unknown = set(d) - {"x_m", "y_m", "psi_deg"}
    if unknown:
        raise ValueError(f"[{what}]: unknown keys {sorted(unknown)} (x_m, y_m, psi_deg)")
    vals = [d.get("x_m", 0.0), d.get("y_m", 0.0), d.get("psi_deg", 0.0)]
    if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals):
        raise ValueError(f"[{what}]: x_m, y_m, psi_deg must be finite numbers")
    return Pose(float(vals[0]), float(vals[1]), math.radians(vals[2]))


def from_dict(data: dict, source: str = "") -> Scenario:
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise ValueError(f"unknown keys {sorted(unknown)}")
    ref = dict(data.get("reference", {}))
    segs = ref.pop("segments", None)
    if not segs:
        raise ValueError("[reference] needs at least one [[reference.segments]]")
    segments = []
    for k, s in enumerate(segs):
        try:
            segments.append(segment_from_dict(s))
        except ValueError as e:
            raise ValueError(f"reference segment {k}: {e}") from None
    traj = ReferenceTrajectory(_pose(ref, "reference"), segments)
    duration = float(data.get("duration_s", traj.duration_s))
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration_s must be positive, got {duration}")
    params = data.get("params", {})
    preset = data.get("preset")
    base = Params.from_mapping(params, with_preset(preset))  # refuse a bad preset or parameter now
    plant = dict(data.get("plant", {}))
    truth_params(base, plant)  # and a plant-only override that is not physical or out of range
    return Scenario(
        name=data.get("name", Path(source).stem if source else "scenario"),
        description=data.get("description", ""),
        initial=_pose(data.get("initial", {}), "initial"),
        trajectory=traj,
        duration_s=duration,
        params=params,
        preset=preset,
        plant=plant,
        paper=data.get("paper", {}),
        faults=data.get("faults", {}),
        source=source,
    )
