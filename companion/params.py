"""Every parameter of the robot, its wall, its controllers and the simulated world,
declared once: name, unit, default, physical range and where the default comes from.

The same table feeds TOML overrides, ``--set name=value`` on the command line, the
MAVLink parameter protocol and the metadata of every log. A wrong name or a value
outside its range is refused with a message that names it.

Sources: "T2" is Table 2 of Zhang et al., Sensors 2024, 24(1), 144; "paper" is its
text; "chosen" means the paper gives no value and the default is ours, with the
reason in the description.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping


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


def _p(name, default, unit, lo, hi, group, doc, choices=()):
    return ParamSpec(name, default, unit, lo, hi, group, doc, tuple(choices))


SPECS: tuple[ParamSpec, ...] = (
    # --- robot geometry and mass (Table 2) -------------------------------------------
    _p("m", 2.73, "kg", 0.1, 100.0, "robot", "Robot mass. T2."),
    _p("Iz", 0.0383, "kg m^2", 1e-4, 10.0, "robot", "Yaw inertia about the wall normal. T2."),
    _p("l", 0.28, "m", 0.02, 2.0, "robot", "Track contact length. T2."),
    _p("B", 0.3, "m", 0.02, 2.0, "robot", "Tread: distance between track centre lines. T2."),
    _p("H", 0.116, "m", 0.0, 1.0, "robot", "Height of the centre of mass above the wall. T2."),
    _p("b", 0.045, "m", 0.005, 0.5, "robot", "Track width. T2 (not used by the model)."),
    _p("l1", 0.193, "m", 0.01, 2.0, "robot", "Suction chamber length. T2."),
    _p("l2", 0.179, "m", 0.01, 2.0, "robot", "Suction chamber width. T2."),
    _p("d", 0.03, "m", 0.0, 0.5, "robot", "Width of the sealing edge. T2."),
    _p("r", 0.027, "m", 0.005, 0.5, "robot", "Sprocket pitch radius. T2."),
    _p("n_support", 5, "-", 2, 50, "robot",
       "Support wheels per track, used by the tipping condition of eq. 35. Chosen: the paper "
       "does not give it; 5 is typical of a 0.28 m track (paper-model.md section 5)."),
    _p("seal_ratio", 0.0, "-", 0.0, 100.0, "robot",
       "k_s = Fp / F_delta, chamber force over seal-edge force. 0 means geometric: the pressure "
       "falls linearly across the edge, F_delta = dp((l1+l2)d + 4d^2/3), k_s = 2.795 for T2. "
       "Not the safety factor Ks."),
    _p("g", 9.81, "m/s^2", 1.0, 30.0, "robot", "Gravitational acceleration."),
    # --- wall and track-wall interaction (Table 2) -----------------------------------
    _p("gamma_deg", 0.0, "deg", -90.0, 90.0, "wall",
       "Wall inclination from the vertical: 0 vertical wall, +90 ceiling, -90 floor. The paper "
       "does not give it; its experiments are on a vertical wall."),
    _p("mu", 0.57, "-", 0.01, 2.0, "wall", "Track-wall friction coefficient (longitudinal). T2."),
    _p("mu_delta", 0.28, "-", 0.0, 2.0, "wall", "Seal-wall friction coefficient (longitudinal). T2."),
    _p("mu_f", 0.0263, "-", 0.0, 0.5, "wall", "Rolling resistance coefficient of a track. T2."),
    _p("mu_t", 0.388, "-", 0.01, 2.0, "wall", "Track-wall lateral friction coefficient. T2."),
    _p("mu_delta_t", 0.224, "-", 0.0, 2.0, "wall", "Seal-wall lateral friction coefficient. T2."),
    _p("K_shear", 0.01, "m", 1e-4, 0.5, "wall", "Shear deformation modulus of Wong's track law. T2."),
    _p("K_shear_lat", 0.001, "m", 1e-5, 0.5, "wall",
       "Lateral shear deformation modulus (plant only). The paper treats lateral resistance as "
       "Coulomb friction (its F_y and M_r); Wong's theory with K_shear sideways makes a robot "
       "heading sideways on a vertical wall crab about 5 deg under its weight. Chosen: 1 mm, "
       "near-Coulomb (crab about 0.5 deg); set it to K_shear for Wong's isotropic reading."),
    # --- safety analysis (section 2.3, 3.1) ------------------------------------------
    _p("Ks", 2.0, "-", 1.0, 10.0, "safety", "Pressure safety factor: set-point = Ks dp_min. T2."),
    _p("a_max_g", 0.24, "g", 0.0, 2.0, "safety",
       "Longitudinal acceleration the safe pressure must support, in g. Paper 2.3."),
    _p("dp_min_form", "summed", "-", None, None, "safety",
       "Traction condition of dp_min: 'summed' is the paper's summed-traction form; 'per_track' "
       "requires the lighter track alone to carry its share (paper-model.md section 5).",
       ("summed", "per_track")),
    _p("pressure_setpoint", "paper", "-", None, None, "safety",
       "'paper': Ks dp_min(psi, gamma) with worst-case acceleration at every instant. "
       "'traction': Ks times the pressure that covers the traction the trajectory controller "
       "asks for now (plus a_min_g), never below the static conditions times Ks.",
       ("paper", "traction")),
    _p("traction_a_min_g", 0.05, "g", 0.0, 2.0, "safety",
       "With pressure_setpoint='traction': acceleration reserve always kept on top of the "
       "current demand. Chosen: covers the set-point rate limits of the trajectory controller."),
    # --- trajectory controller (FLCT, section 3.2) -----------------------------------
    _p("controller", "flct", "-", None, None, "control", "Trajectory controller.", ("flct", "pid")),
    _p("ctrl_rate_hz", 100.0, "Hz", 10.0, 1000.0, "control",
       "Rate of the trajectory and pressure controllers. Chosen: 100 Hz, well above the "
       "sprocket loop bandwidth."),
    _p("Kx", 1.0, "1/s", 0.0, 50.0, "control", "Longitudinal error gain (constant, paper 3.2). Chosen."),
    _p("Ky_min", 20.0, "1/m^2", 0.0, 10000.0, "control", "Lower end of the lateral error gain. Chosen by tuning."),
    _p("Ky_max", 60.0, "1/m^2", 0.0, 10000.0, "control", "Upper end of the lateral error gain. Chosen by tuning."),
    _p("Kpsi_min", 4.0, "1/m", 0.0, 10000.0, "control", "Lower end of the heading error gain. Chosen by tuning."),
    _p("Kpsi_max", 12.0, "1/m", 0.0, 10000.0, "control", "Upper end of the heading error gain. Chosen by tuning."),
    _p("Kp_min", 4.0, "1/s", 0.0, 10000.0, "control", "Lower end of the twist error gain. Chosen by tuning."),
    _p("Kp_max", 12.0, "1/s", 0.0, 10000.0, "control", "Upper end of the twist error gain. Chosen by tuning."),
    _p("Kd_ratio", 0.01, "s", 0.0, 0.1, "control",
       "Kd = Kd_ratio * Kp; the paper advises 0.001-0.1 (3.2.2)."),
    _p("fuzzy_rules", "transposed", "-", None, None, "control",
       "Rule base of the gain scheduler: Table 1 'printed', 'transposed' (rows ey), or "
       "'prose' (consistent with the text of 3.2.2). Default chosen by measurement "
       "(docs/reproduction.md).", ("printed", "transposed", "prose")),
    _p("fuzzy_ey_range_m", 0.2, "m", 1e-3, 5.0, "control",
       "|ey| at which the lateral error is fully 'big' (NB/PB). Chosen: the paper's 0.2 m offset."),
    _p("fuzzy_epsi_range_deg", 30.0, "deg", 0.1, 180.0, "control",
       "|e_psi| at which the heading error is fully 'big'. Chosen."),
    _p("twist_Ki", 2.0, "1/s", 0.0, 100.0, "control",
       "Integral gain on the twist error, added to the track speed targets (beyond the paper: "
       "its slip inversion ignores lateral sliding in a skid turn). 0 = the paper's FLCT."),
    _p("twist_int_max", 0.05, "m/s", 0.0, 1.0, "control",
       "Limit of the twist integral's contribution to a track speed target."),
    _p("v_max_mps", 0.3, "m/s", 0.01, 5.0, "control",
       "Limit on the desired forward speed of the twist law. Chosen: below the sprocket limit."),
    _p("yaw_rate_max_rps", 1.0, "rad/s", 0.01, 20.0, "control", "Limit on the desired yaw rate. Chosen."),
    _p("s0_reg_rps", 0.05, "rad/s", 1e-4, 10.0, "control",
       "Regularisation of s0 in the controller's model: s0 follows the lateral balance "
       "scaled by tanh(|psi_dot|/s0_reg_rps), so s0 and s0_dot stay bounded as psi_dot -> 0."),
    # --- PID baseline (eq. 41-42) -----------------------------------------------------
    _p("pid_Tp", 2.0, "rad/s per rad", 0.0, 1000.0, "pid", "PID proportional gain Tp (sprocket rad/s per rad). Chosen by tuning."),
    _p("pid_Ti", 20.0, "s", 0.01, 1e4, "pid", "PID integral time Ti. Chosen by tuning."),
    _p("pid_Td", 0.05, "s", 0.0, 100.0, "pid", "PID derivative time Td. Chosen by tuning."),
    _p("pid_k_ey", 1.0, "1/s", 0.0, 100.0, "pid", "Cross-track term k_ey in e_delta = e_psi + atan(k_ey ey / v). Chosen."),
    _p("pid_k_ex", 5.0, "rad/s per m", 0.0, 1000.0, "pid", "Along-track term k_ex of the sprocket speed. Chosen."),
    # --- negative-pressure controller (eq. 36-37) -----------------------------------
    _p("fan_Kpf", 2.0, "rpm/Pa", 0.0, 1000.0, "pressure", "Fan PID proportional gain. Chosen by tuning."),
    _p("fan_Kif", 8.0, "rpm/(Pa s)", 0.0, 1e4, "pressure", "Fan PID integral gain. Chosen by tuning."),
    _p("fan_Kdf", 0.0, "rpm s/Pa", 0.0, 100.0, "pressure", "Fan PID derivative gain. Chosen: 0, the gauge is noisy."),
    _p("fan_ff", 1.0, "-", 0.0, 2.0, "pressure",
       "Weight of the feed-forward n_ff = sqrt(p_sp / fan_k_pa_per_rpm2). The paper's Kf p_psi is "
       "linear; a centrifugal fan's pressure grows with n^2, so the feed-forward inverts that."),
    _p("fan_rate_limit_rpm_s", 20000.0, "rpm/s", 1.0, 1e6, "pressure", "Rate limit of the fan speed command. Chosen."),
    _p("setpoint_rate_limit_pa_s", 3000.0, "Pa/s", 1.0, 1e6, "pressure",
       "Rate limit on falling pressure set-points (rises pass at once: safety first). Chosen."),
    # --- fan and suction chamber (not in the paper) ------------------------------------
    _p("fan_max_rpm", 30000.0, "rpm", 100.0, 1e5, "fan", "Fan speed limit. Chosen: a small centrifugal fan."),
    _p("fan_k_pa_per_rpm2", 9.0e-6, "Pa/rpm^2", 1e-9, 1e-3, "fan",
       "Static pressure per squared fan speed at nominal leakage: 8.1 kPa at full speed. Chosen "
       "so the heading-up set-point (about 4.3 kPa) needs about 73% speed."),
    _p("fan_tau_s", 0.15, "s", 0.001, 10.0, "fan", "Fan motor speed lag (first order). Chosen."),
    _p("chamber_tau_s", 0.1, "s", 0.001, 10.0, "fan", "Chamber pressure response (first order). Chosen."),
    _p("leak_amp", 0.15, "-", 0.0, 0.9, "fan",
       "Relative variation of leakage along the wall: static pressure is divided by "
       "1 + leak_amp sin(2 pi X / leak_wavelength_m) sin(2 pi Y / leak_wavelength_m). Chosen."),
    _p("leak_wavelength_m", 1.0, "m", 0.01, 100.0, "fan", "Spatial period of the leakage variation. Chosen."),
    # --- sprocket motors (not in the paper) -------------------------------------------
    _p("motor_tau_s", 0.05, "s", 0.001, 5.0, "motor", "Sprocket speed loop lag (first order). Chosen."),
    _p("motor_omega_max_rps", 15.0, "rad/s", 0.1, 1000.0, "motor",
       "Sprocket speed limit: 0.405 m/s track speed with r = 0.027 m. Chosen."),
    _p("motor_alpha_max_rps2", 40.0, "rad/s^2", 0.1, 1e5, "motor", "Sprocket acceleration limit. Chosen."),
    # --- simulation ---------------------------------------------------------------------
    _p("plant_rate_hz", 1000.0, "Hz", 100.0, 20000.0, "sim", "Plant integration rate."),
    _p("contact_points", 20, "-", 4, 200, "sim", "Contact elements per track in the plant's friction integral."),
    _p("slip_eps_mps", 0.001, "m/s", 1e-6, 0.1, "sim",
       "Velocity regularisation of the plant's Coulomb friction; sets the creep of a parked robot."),
    _p("seed", 1, "-", 0, 2**31 - 1, "sim", "Random seed of a run."),
    _p("log_rate_hz", 50.0, "Hz", 1.0, 1000.0, "sim",
       "Rate of the numeric series in a run's MCAP log (events are logged when they happen). "
       "Chosen: 50 Hz resolves the sprocket loop's 50 ms lag; logging costs time per message."),
    _p("estimator", "truth", "-", None, None, "sim",
       "What the controllers see: 'truth' hands them the plant's true state.", ("truth",)),
)

SPEC_BY_NAME: dict[str, ParamSpec] = {s.name: s for s in SPECS}
assert len(SPEC_BY_NAME) == len(SPECS), "duplicate parameter name"


class Params:
    """An immutable, validated set of parameter values. Read them as attributes.

    >>> p = Params(gamma_deg=30)
    >>> p.gamma_deg, p.m
    (30.0, 2.73)
    """

    __slots__ = tuple(SPEC_BY_NAME) + ("_frozen",)

    def __init__(self, **overrides: Any) -> None:
        values = {s.name: s.default for s in SPECS}
        for name, value in overrides.items():
            values[name] = _spec(name).check(value)
        for name, value in values.items():
            object.__setattr__(self, name, value)
        _check_cross(self)
        object.__setattr__(self, "_frozen", True)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("Params are immutable: use replace()")

    def __delattr__(self, name: str) -> None:
        raise AttributeError("Params are immutable")

    def replace(self, **overrides: Any) -> "Params":
        return Params(**{**self.as_dict(), **overrides})

    def as_dict(self) -> dict[str, float | int | str]:
        return {s.name: getattr(self, s.name) for s in SPECS}

    def changed(self) -> dict[str, float | int | str]:
        """The values that differ from their defaults."""
        return {s.name: getattr(self, s.name) for s in SPECS if getattr(self, s.name) != s.default}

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
                    spec = _spec(name)
                    if spec.group != key:
                        raise ValueError(f"parameter {name!r} belongs to group [{spec.group}], "
                                         f"not [{key}]")
                    flat[name] = v
            else:
                flat[key] = value
        return (base or cls()).replace(**flat)

    @classmethod
    def from_toml(cls, path: str | Path, base: "Params | None" = None) -> "Params":
        with open(path, "rb") as f:
            try:
                data = tomllib.load(f)
            except tomllib.TOMLDecodeError as e:
                raise ValueError(f"{path}: not valid TOML: {e}") from None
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
            spec = _spec(name)
            value = value.strip()
            # A choice may be given by name or by index (as MAVLink parameters carry it).
            over[name] = int(value) if spec.choices and value.isdigit() else value
        return self.replace(**over)


def _spec(name: str) -> ParamSpec:
    try:
        return SPEC_BY_NAME[name]
    except KeyError:
        import difflib
        close = difflib.get_close_matches(name, SPEC_BY_NAME, n=3)
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise ValueError(f"unknown parameter {name!r}{hint}") from None


def _check_cross(p: Params) -> None:
    """Constraints between parameters."""
    for lo, hi in (("Ky_min", "Ky_max"), ("Kpsi_min", "Kpsi_max"), ("Kp_min", "Kp_max")):
        if getattr(p, lo) > getattr(p, hi):
            raise ValueError(f"parameter {lo!r} ({getattr(p, lo)}) exceeds {hi!r} ({getattr(p, hi)})")
    if p.mu - p.mu_f - p.mu_delta / p.k_s <= 0.0:
        raise ValueError("parameters 'mu', 'mu_f', 'mu_delta', 'seal_ratio': mu - mu_f - mu_delta/k_s "
                         "must be positive, or no pressure can drive the robot")
    if p.plant_rate_hz < p.ctrl_rate_hz:
        raise ValueError("parameter 'plant_rate_hz' must be at least 'ctrl_rate_hz'")


def describe_table() -> str:
    """The parameter table as Markdown (docs/parameters.md is generated from it)."""
    rows = ["| name | group | default | unit | range | description |", "|---|---|---|---|---|---|"]
    for s in SPECS:
        rng = "/".join(s.choices) if s.choices else f"[{s.lo}, {s.hi}]"
        rows.append(f"| `{s.name}` | {s.group} | {s.default} | {s.unit} | {rng} | {s.doc} |")
    return "\n".join(rows)
