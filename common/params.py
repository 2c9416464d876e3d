"""The parameter registry: every parameter of the robot, its wall, its controllers and the
simulated world is declared once, in the package that owns it, with name, unit, default,
physical range and where the default comes from; this module merges the tables.

Who declares what (each table is registered when its package is imported, and each
package imports the packages below it, so whoever holds a package holds its parameters
and theirs):
- common/robot_params.py: the robot and its wall (geometry, mass, friction, fan, motors);
- mission/params.py: planning a mission on the wall (speeds, the wall's map and frame);
- estimator/params.py: the estimator (ekf_*) and the sensor rates it expects;
- companion/params.py: controllers, suction, failsafes, the MAVLink vehicle, the log;
- sitl/params.py: the simulated sensors and the plant's numerics (a robot has none).

The same tables feed TOML overrides, ``--set name=value`` on the command line, the MAVLink
parameter protocol and the metadata of every log. A wrong name or a value outside its
range is refused with a message that names it.

Who may set a parameter is declared on its row too: ``config_only`` (the reason, non-empty)
marks what describes the robot and its safety (mass, geometry, fan and motor limits, the
floor of the safety factor, failsafe actions, identity, control rate): those are set only
from the robot's own configuration (the parameter file, ``--set`` at start) and are
read-only over MAVLink (companion/mavlink/params_protocol.py). A row that does not say
takes its group's rule (``CONFIG_GROUPS``: the robot's body, its wall, fan and motors);
every other parameter a ground station may tune, within its range and the suction check
of companion/mavlink/param_safety.py.

Sources: "T2" is Table 2 of Zhang et al., Sensors 2024, 24(1), 144; "paper" is its text;
"chosen" means the paper gives no value and the default is ours, with the reason in the
description.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float | int | str
    unit: str
    lo: float | None  # inclusive physical lower bound, None = unbounded
    hi: float | None  # inclusive physical upper bound
    group: str
    doc: str
    choices: tuple[str, ...] = ()  # for choice parameters (default is a str)
    #: why a ground station may not set it ('' = tunable over MAVLink): robot configuration
    config_only: str = ""
    #: its MAVLink parameter id (``mav_id_of``: declared, or by the rule; '' = never sent)
    mav_id: str = ""

    @property
    def tunable(self) -> bool:
        """A ground station may set it (over MAVLink), within its range and the safety check."""
        return not self.config_only

    @property
    def kind(self) -> type:
        if self.choices:
            return str
        return type(self.default)

    def check(self, value: Any) -> float | int | str:
        """Return the value converted to this parameter's kind, or raise ValueError."""
        if self.choices:
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                idx = int(value)
                if idx != value or not 0 <= idx < len(self.choices):
                    raise ValueError(f"parameter {self.name!r}: index {value!r} is not one of "
                                     f"0..{len(self.choices) - 1} ({', '.join(self.choices)})")
                return self.choices[idx]
            if not isinstance(value, str) or value not in self.choices:
                raise ValueError(f"parameter {self.name!r}: {value!r} is not one of "
                                 f"{', '.join(self.choices)}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            if isinstance(value, str):
                try:
                    value = float(value)
                except ValueError:
                    raise ValueError(f"parameter {self.name!r}: {value!r} is not a number") from None
            else:
                raise ValueError(f"parameter {self.name!r}: {value!r} is not a number")
        if not math.isfinite(value):
            raise ValueError(f"parameter {self.name!r}: {value!r} is not finite")
        if self.kind is int:
            if value != int(value):
                raise ValueError(f"parameter {self.name!r}: {value!r} is not an integer")
            value = int(value)
        else:
            value = float(value)
        if self.lo is not None and value < self.lo:
            raise ValueError(f"parameter {self.name!r}: {value} {self.unit} is below its physical "
                             f"range [{self.lo}, {self.hi}]")
        if self.hi is not None and value > self.hi:
            raise ValueError(f"parameter {self.name!r}: {value} {self.unit} is above its physical "
                             f"range [{self.lo}, {self.hi}]")
        return value


#: groups whose parameters describe the robot and its wall: robot configuration, read-only over
#: MAVLink unless a row says otherwise (the reason is what the ground station is told)
CONFIG_GROUPS = {
    "robot": "describes the robot's body (mass, geometry): dp_min and the suction set-point "
             "are computed from it",
    "wall": "describes the wall (inclination, friction): dp_min is computed from it",
    "fan": "the fan's physical limits and model: the suction failsafe and the suction check use them",
    "motor": "the sprocket motors' physical limits",
    "pressure": "the pressure loop's tuning, what holds the robot on the wall: a feed-forward "
                "weight of 0 or the largest P gain let the chamber fall 0.9-1.6 kPa below dp_min "
                "(tests/test_param_safety.py)",
}


#: the MAVLink id's prefix of each group (ArduPilot style, as EK3_ or WPNAV_: ground stations
#: group parameters by the id's first word); None: the group never goes over MAVLink
MAV_ID_PREFIX: dict[str, str | None] = {
    "robot": "ROB", "wall": "WALL", "fan": "FAN", "motor": "MOT", "control": "CTRL", "pid": "PID",
    "pressure": "FAN", "safety": "SUCT", "estimator": "EKF", "mavlink": "MAV", "failsafe": "FS",
    "sensors": None, "sim": None,
}
#: a name whose first word is one of these has that word as its id's prefix (mis_speed_mps:
#: MIS_SPEED, not MAV_MIS_SPEED)
MAV_ID_WORDS = {"ekf": "EKF", "fan": "FAN", "motor": "MOT", "ctrl": "CTRL", "pid": "PID",
                "fs": "FS", "mav": "MAV", "mis": "MIS", "tel": "TEL", "wall": "WALL"}
#: unit suffixes the id leaves out (the unit is in the metadata), longest first
MAV_ID_UNITS = ("_rad_rts", "_rps_rts", "_rpm_s", "_pa_s", "_mps2", "_rps2", "_mps", "_dps",
                "_rps", "_deg", "_rad", "_rpm", "_hz", "_m", "_s", "_g")
MAV_ID_LEN = 16  # MAVLink's param_id
_MAV_ID_RE = re.compile(r"[A-Z][A-Z0-9_]*")


def mav_id_of(name: str, group: str, declared: str | None = None) -> str:
    """A parameter's MAVLink id: the one its row declares (``mav_id=``), else by the rule:
    the name upper-cased, less its unit suffix, after its group's prefix (``MAV_ID_PREFIX``)
    unless its first word is a prefix already (``MAV_ID_WORDS``): Kx (control) CTRL_KX,
    ekf_uwb_sigma_m EKF_UWB_SIGMA, fan_Kpf FAN_KPF. Upper case, at most 16 characters; a name
    the rule makes longer must declare its id. '' for a group that never goes over MAVLink."""
    if group not in MAV_ID_PREFIX:
        raise ValueError(f"parameter {name!r}: group {group!r} has no MAVLink id prefix (MAV_ID_PREFIX)")
    prefix = MAV_ID_PREFIX[group]
    if declared is None:
        if prefix is None:
            return ""
        stem = next((name[:-len(u)] for u in MAV_ID_UNITS if name.endswith(u)), name)
        first, _, rest = stem.partition("_")
        word = MAV_ID_WORDS.get(first.lower())
        declared = f"{word}_{rest}" if word and rest else f"{prefix}_{stem}"
        declared = declared.upper()
        if len(declared) > MAV_ID_LEN:
            raise ValueError(f"parameter {name!r}: its MAVLink id by the rule, {declared!r}, is "
                             f"longer than {MAV_ID_LEN} characters: declare one (mav_id=)")
    elif prefix is None:
        raise ValueError(f"parameter {name!r}: group {group!r} never goes over MAVLink, no mav_id")
    if len(declared) > MAV_ID_LEN or not _MAV_ID_RE.fullmatch(declared):
        raise ValueError(f"parameter {name!r}: MAVLink id {declared!r} must be upper case (A-Z, 0-9, "
                         f"'_'), at most {MAV_ID_LEN} characters")
    return declared


def param(name, default, unit, lo, hi, group, doc, choices=(), *, config_only: str | None = None,
          mav_id: str | None = None) -> ParamSpec:
    """One row of a package's parameter table. ``config_only``: why the parameter is robot
    configuration, read-only over MAVLink ('' = tunable; None = its group's rule,
    ``CONFIG_GROUPS``). ``mav_id``: its MAVLink id where the rule (``mav_id_of``) gives none
    that fits or reads well."""
    if config_only is None:
        config_only = CONFIG_GROUPS.get(group, "")
    return ParamSpec(name, default, unit, lo, hi, group, doc, tuple(choices), config_only,
                     mav_id_of(name, group, mav_id))



_REGISTRY: dict[str, ParamSpec] = {}  # name -> spec, in the order the tables were registered
_BY_MAV_ID: dict[str, ParamSpec] = {}  # MAVLink id -> spec
_SLOTTED: dict[tuple[str, ...], type] = {}  # Params' subclass for each set of names
_CROSS_CHECKS: list[Callable[["Params"], None]] = []


def register(table: Iterable[ParamSpec], cross_check: Callable[["Params"], None] | None = None) -> tuple[ParamSpec, ...]:
    """Add a package's table (and a check between its parameters); a name declared twice
    is refused. Registering the same table again is a no-op. Returns the table."""
    table = tuple(table)
    for s in table:
        old = _REGISTRY.get(s.name)
        if old is not None and old != s:
            raise ValueError(f"parameter {s.name!r} declared twice")
        other = _BY_MAV_ID.get(s.mav_id)
        if s.mav_id and other is not None and other.name != s.name:
            raise ValueError(f"parameters {other.name!r} and {s.name!r} have the same MAVLink id {s.mav_id!r}")
    for s in table:
        _REGISTRY[s.name] = s
        if s.mav_id:
            _BY_MAV_ID[s.mav_id] = s
    if cross_check is not None and cross_check not in _CROSS_CHECKS:
        _CROSS_CHECKS.append(cross_check)
    return table


def specs() -> tuple[ParamSpec, ...]:
    """Every parameter registered so far, in registration order."""
    return tuple(_REGISTRY.values())


def spec(name: str) -> ParamSpec:
    """The declaration of one parameter; an unknown name is refused with the closest ones."""
    try:
        return _REGISTRY[name]
    except KeyError:
        close = difflib.get_close_matches(name, _REGISTRY, n=3)
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise ValueError(f"unknown parameter {name!r}{hint}") from None


class Params:
    """An immutable, validated set of parameter values. Read them as attributes.

    >>> p = Params(gamma_deg=30)
    >>> p.gamma_deg, p.m
    (30.0, 2.73)
    """

    __slots__ = ("_names",)

    def __new__(cls, **overrides: Any) -> "Params":
        # The values live in slots, read in the control loop ~40% faster than from an instance
        # __dict__ filled at once (9 against 13-15 ns a read, Python 3.11): one subclass with
        # a slot per parameter for each state of the registry (a package imported later adds
        # its own parameters).
        names = tuple(_REGISTRY)
        sub = _SLOTTED.get(names)
        if sub is None:
            sub = _SLOTTED[names] = type("Params", (Params,), {"__slots__": names, "__module__": __name__})
        return object.__new__(sub)

    def __init__(self, **overrides: Any) -> None:
        values = {s.name: s.default for s in _REGISTRY.values()}
        for name, value in overrides.items():
            values[name] = spec(name).check(value)
        for name, value in values.items():
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_names", tuple(values))
        for check in _CROSS_CHECKS:
            check(self)

    def __reduce__(self):
        return (_params_of, (self.as_dict(),))

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("Params are immutable: use replace()")

    def __delattr__(self, name: str) -> None:
        raise AttributeError("Params are immutable")

    def replace(self, **overrides: Any) -> "Params":
        return Params(**{**self.as_dict(), **overrides})

    def as_dict(self) -> dict[str, float | int | str]:
        return {name: getattr(self, name) for name in self._names}

    def changed(self) -> dict[str, float | int | str]:
        """The values that differ from their defaults."""
        return {n: v for n, v in self.as_dict().items() if v != _REGISTRY[n].default}

    def __repr__(self) -> str:
        return f"Params({', '.join(f'{k}={v!r}' for k, v in self.changed().items())})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Params) and self.as_dict() == other.as_dict()

    # --- derived quantities used everywhere ---------------------------------------------
    @property
    def G(self) -> float:
        """Weight m g, N."""
        return self.m * self.g

    @property
    def gamma(self) -> float:
        """Wall inclination, rad."""
        return math.radians(self.gamma_deg)

    @property
    def Ap(self) -> float:
        """Chamber area l1 l2, m^2."""
        return self.l1 * self.l2

    @property
    def k_s(self) -> float:
        """Seal ratio Fp / F_delta (geometric unless seal_ratio is set)."""
        if self.seal_ratio > 0.0:
            return self.seal_ratio
        seal_area = (self.l1 + self.l2) * self.d + 4.0 * self.d ** 2 / 3.0
        return math.inf if seal_area == 0.0 else self.Ap / seal_area

    # --- loading ------------------------------------------------------------------------
    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], base: "Params | None" = None) -> "Params":
        """Build from a flat mapping or a TOML-like table of groups ({group: {name: value}})."""
        flat: dict[str, Any] = {}
        for key, value in values.items():
            if isinstance(value, Mapping):
                for name, v in value.items():
                    ps = spec(name)
                    if ps.group != key:
                        raise ValueError(f"parameter {name!r} belongs to group [{ps.group}], "
                                         f"not [{key}]")
                    flat[name] = v
            else:
                flat[key] = value
        return (base or cls()).replace(**flat)

    @classmethod
    def from_toml(cls, path: str | Path, base: "Params | None" = None) -> "Params":
        data = read_toml(path)
        try:
            return cls.from_mapping(data, base)
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None

    def with_assignments(self, assignments: Iterable[str]) -> "Params":
        """Apply command-line 'name=value' strings."""
        over: dict[str, Any] = {}
        for a in assignments:
            name, sep, value = a.partition("=")
            name = name.strip()
            if not sep or not name:
                raise ValueError(f"--set {a!r}: expected name=value")
            ps = spec(name)
            value = value.strip()
            # A choice may be given by name or by index (as MAVLink parameters carry it).
            over[name] = int(value) if ps.choices and value.isdigit() else value
        return self.replace(**over)


def _params_of(values: dict) -> Params:
    """Unpickling: the same values (a subclass made at run time cannot be pickled by name)."""
    return Params(**values)


def read_toml(path: str | Path) -> dict:
    """A TOML file's table; a syntax error is refused naming the file."""
    with open(path, "rb") as f:
        try:
            return tomllib.load(f)
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"{path}: not valid TOML: {e}") from None


def describe_table() -> str:
    """The parameter table as Markdown (docs/parameters.md is generated from it)."""
    rows = ["# Parameters", "",
            "Generated from the packages' parameter tables (common/params.py merges them) by `sitl params > docs/parameters.md`; do not edit.",
            "T2 is Table 2 of Zhang et al., Sensors 2024; 'chosen' defaults are ours, with the reason.",
            "Over MAVLink: 'tune' = a ground station may set it (within its range and the suction "
            "check, docs/mavlink.md); 'config' = robot configuration, set only in the parameter "
            "file or with --set at start, read-only over MAVLink (the reason follows).",
            "MAVLink id: the parameter's id over MAVLink (what MAVProxy and QGroundControl show, "
            "docs/mavlink.md); '-' = never sent (simulation only).",
            "", "| name | MAVLink id | group | default | unit | range | MAVLink | description |",
            "|---|---|---|---|---|---|---|---|"]
    for s in specs():
        rng = "/".join(s.choices) if s.choices else f"[{s.lo}, {s.hi}]"
        link = "tune" if s.tunable else f"config: {s.config_only}"
        mav_id = f"`{s.mav_id}`" if s.mav_id else "-"
        rows.append(f"| `{s.name}` | {mav_id} | {s.group} | {s.default} | {s.unit} | {rng} | {link} | {s.doc} |")
    return "\n".join(rows)
