"""A campaign spec (TOML) and its expansion into independent runs.

The format is documented in sitl/campaign.py. :func:`load` reads and checks a spec,
:func:`expand` turns it into :class:`RunSpec` rows: scenarios x controllers x estimator
modes x samples (plus one unperturbed run per combination with ``nominal = true``).

Draws are deterministic: factor ``NAME`` of sample ``k`` comes from its own random stream,
``numpy.random.SeedSequence([seed, k, crc32(NAME)])``, as a unit variate (uniform on
[-1, 1], or a standard normal truncated at ``clip`` standard deviations) scaled per
scenario around the scenario's belief. The same spec gives the same runs; adding a factor
does not change the others' draws; the same sample k of two scenarios, controllers or
estimator modes sees the same perturbation and the same sensor seed (common random
numbers, so the factors are compared on the same draws).
"""

from __future__ import annotations

import hashlib
import math
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from companion.params import Params, read_toml, spec as param_spec
from sitl.plant_truth import PREFIX, check_plant_names, split_assignments, truth_params

_TOP_KEYS = {"name", "description", "scenarios", "controllers", "estimators", "samples", "seed",
             "nominal", "params", "vary"}
_FACTOR_KEYS = {"dist", "rel", "abs", "lo", "hi", "clip"}
CONTROLLERS = ("flct", "pid")
NOMINAL = -1  # the sample index of the unperturbed run
SHIPPED_DIR = Path(__file__).parent / "campaigns"


@dataclass(frozen=True)
class Factor:
    """One drawn parameter: ``plant.NAME`` (the plant alone) or ``NAME`` (belief and plant)."""
    key: str
    dist: str  # 'uniform' | 'normal'
    rel: float | None = None  # half-width (uniform) or sd (normal), relative to the belief
    abs: float | None = None  # the same in the parameter's unit
    lo: float | None = None  # absolute bounds (uniform only)
    hi: float | None = None
    clip: float = 3.0  # a normal draw is truncated at clip standard deviations

    @property
    def name(self) -> str:
        return self.key[len(PREFIX):] if self.key.startswith(PREFIX) else self.key

    @property
    def plant_only(self) -> bool:
        return self.key.startswith(PREFIX)

    def unit_draw(self, seed: int, sample: int) -> float:
        """The unit variate of ``sample``: uniform on [-1, 1] or a truncated standard normal."""
        rng = np.random.default_rng(np.random.SeedSequence([seed, sample, zlib.crc32(self.key.encode())]))
        if self.dist == "uniform":
            return float(rng.uniform(-1.0, 1.0))
        while True:
            z = float(rng.standard_normal())
            if abs(z) <= self.clip:
                return z

    def value(self, belief: float, u: float) -> float:
        """The drawn value for unit variate ``u`` around ``belief`` (6 significant digits, so
        the command line that repeats it is short and exact)."""
        if self.lo is not None:
            v = self.lo + (u + 1.0) / 2.0 * (self.hi - self.lo)
        elif self.rel is not None:
            v = belief * (1.0 + self.rel * u)
        else:
            v = belief + self.abs * u
        return float(f"{v:.6g}")

    def span(self) -> float:
        """The unit variate's extremes (1 for uniform, clip for normal)."""
        return 1.0 if self.dist == "uniform" else self.clip

    def describe(self) -> str:
        what = {"uniform": "uniform", "normal": "normal"}[self.dist]
        if self.lo is not None:
            return f"{self.key}: {what} on [{self.lo}, {self.hi}]"
        w = f"+-{self.rel * 100:g}%" if self.rel is not None else f"+-{self.abs:g}"
        return f"{self.key}: {what} {w}" + (" (sd)" if self.dist == "normal" else "")


@dataclass
class Spec:
    name: str
    description: str
    scenarios: list[str]
    controllers: list[str]
    estimators: list[str]
    samples: int
    seed: int
    nominal: bool
    params: dict[str, Any] = field(default_factory=dict)  # fixed assignments (plant.NAME too)
    factors: list[Factor] = field(default_factory=list)
    source: str = ""


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: everything `sitl run` needs to repeat it."""
    scenario: str  # a shipped name or a path
    controller: str
    estimator: str
    sample: int  # NOMINAL for the unperturbed run
    seed: int  # the sensor-noise seed (parameter ``seed``)
    sets: tuple[tuple[str, Any], ...]  # --set assignments after estimator and seed, in order
    inputs: tuple[tuple[str, float], ...] = ()  # the drawn factors' values

    @property
    def assignments(self) -> list[str]:
        return [f"estimator={self.estimator}", f"seed={self.seed}"] + [f"{k}={_text(v)}" for k, v in self.sets]

    @property
    def run_id(self) -> str:
        key = "\x1f".join([self.scenario, self.controller, *self.assignments])
        return hashlib.sha1(key.encode()).hexdigest()[:16]

    def command(self) -> str:
        sets = " ".join(f"--set {a}" for a in self.assignments)
        return f"sitl run {self.scenario} --controller {self.controller} {sets} --no-log --json"


def _text(v: Any) -> str:
    return repr(v) if isinstance(v, float) else str(v)


def _fail(where: str, msg: str):
    raise ValueError(f"campaign spec {where}: {msg}" if where else f"campaign spec: {msg}")


def _factor(key: str, d: Any) -> Factor:
    where = f"[vary] {key!r}"
    if not isinstance(d, dict):
        _fail(where, "expected a table such as { dist = \"uniform\", rel = 0.3 }")
    unknown = set(d) - _FACTOR_KEYS
    if unknown:
        _fail(where, f"unknown keys {sorted(unknown)} (dist, rel, abs, lo, hi, clip)")
    dist = d.get("dist", "uniform")
    if dist not in ("uniform", "normal"):
        _fail(where, f"dist {dist!r} is not 'uniform' or 'normal'")
    given = [k for k in ("rel", "abs") if k in d] + (["lo/hi"] if "lo" in d or "hi" in d else [])
    if len(given) != 1:
        _fail(where, "give exactly one spread: rel (relative to the belief), abs (in the "
                     "parameter's unit) or lo and hi (uniform only)")
    if given == ["lo/hi"] and (dist != "uniform" or "lo" not in d or "hi" not in d or not d["lo"] < d["hi"]):
        _fail(where, "lo and hi (lo < hi) bound a uniform draw only")
    for k in ("rel", "abs", "clip"):
        if k in d and not (isinstance(d[k], (int, float)) and math.isfinite(d[k]) and d[k] > 0):
            _fail(where, f"{k} must be a positive number, got {d[k]!r}")
    name = key[len(PREFIX):] if key.startswith(PREFIX) else key
    try:
        s = param_spec(name)
        if key.startswith(PREFIX):
            check_plant_names({name: None})
    except ValueError as e:
        _fail(where, str(e))
    if s.choices or s.kind is not float:
        _fail(where, f"{name!r} is not a real-valued parameter: it cannot be drawn")
    if name in ("seed", "estimator", "controller"):
        _fail(where, f"{name!r} is a factor of its own (seed, estimators, controllers)")
    return Factor(key, dist, d.get("rel"), d.get("abs"), d.get("lo"), d.get("hi"), float(d.get("clip", 3.0)))


def _strings(data: dict, key: str, default: list[str] | None, choices=None) -> list[str]:
    v = data.get(key, default)
    if isinstance(v, str):
        v = [v]
    if not v or not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        _fail(key, "expected a non-empty list of names")
    if choices is not None:
        bad = [x for x in v if x not in choices]
        if bad:
            _fail(key, f"{bad} not among {', '.join(choices)}")
    return list(dict.fromkeys(v))


def _resolve_scenario(name: str, base_dir: Path | None) -> str:
    """A path relative to the spec's directory becomes absolute; a shipped name stays."""
    if name.endswith(".toml") and base_dir is not None and not Path(name).is_absolute():
        cand = base_dir / name
        if cand.exists():
            return str(cand.resolve())
    return name


def from_dict(data: dict, source: str = "") -> Spec:
    unknown = set(data) - _TOP_KEYS
    if unknown:
        _fail("", f"unknown keys {sorted(unknown)} ({', '.join(sorted(_TOP_KEYS))})")
    base_dir = Path(source).parent if source else None
    est_choices = param_spec("estimator").choices
    samples, seed = data.get("samples", 0), data.get("seed", 1)
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 0:
        _fail("samples", f"expected a whole number >= 0, got {samples!r}")
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2 ** 31:
        _fail("seed", f"expected a whole number in [0, 2^31), got {seed!r}")
    vary = data.get("vary", {})
    if not isinstance(vary, dict) or not isinstance(data.get("params", {}), dict):
        _fail("[vary]/[params]", "expected tables")
    sp = Spec(name=str(data.get("name") or (Path(source).stem if source else "campaign")),
              description=str(data.get("description", "")),
              scenarios=[_resolve_scenario(s, base_dir) for s in _strings(data, "scenarios", None)],
              controllers=_strings(data, "controllers", ["flct"], CONTROLLERS),
              estimators=_strings(data, "estimators", ["ekf"], est_choices),
              samples=samples, seed=seed, nominal=bool(data.get("nominal", True)),
              params=dict(data.get("params", {})), factors=[_factor(k, v) for k, v in vary.items()],
              source=source)
    for k in sp.params:
        if k in ("seed", "estimator", "controller"):
            _fail(f"[params] {k!r}", "is a factor of its own (seed, estimators, controllers)")
        if k in vary:
            _fail(f"[params] {k!r}", "is also drawn in [vary]")
    if sp.samples == 0 and not sp.nominal:
        _fail("samples", "0 samples and nominal = false: no runs")
    check(sp)
    return sp


def load(path: str | Path) -> Spec:
    return from_dict(read_toml(path), source=str(path))


def _beliefs(sp: Spec, scenario_name: str) -> tuple[Params, dict[str, str]]:
    """The scenario's belief with the spec's fixed assignments, and its fixed plant ones."""
    from sitl import scenario
    scn = scenario.load(scenario_name)
    fixed = [f"{k}={v}" for k, v in sp.params.items()]
    belief, plant = split_assignments(fixed)
    try:
        p = scn.make_params().with_assignments(belief)
        truth_params(p, {**scn.plant, **plant})
    except ValueError as e:
        _fail(f"[params] on {scenario_name}", str(e))
    return p, {**scn.plant, **plant}


def check(sp: Spec) -> None:
    """Refuse a spread whose extremes leave a parameter's physical range on any scenario, or
    that the parameters' checks between them refuse (each factor at its extremes alone)."""
    for name in sp.scenarios:
        try:
            p, plant = _beliefs(sp, name)
        except ValueError as e:
            if str(e).startswith("campaign spec"):
                raise
            _fail("scenarios", str(e))
        for f in sp.factors:
            centre, s = getattr(p, f.name), param_spec(f.name)
            for u in (-f.span(), f.span()):
                v = f.value(centre, u)
                where = f"[vary] {f.key!r}"
                try:
                    s.check(v)
                except ValueError:
                    _fail(where, f"{f.describe()} around {centre:g} {s.unit} on {name} "
                                 f"reaches {v:g}, outside its physical range [{s.lo}, {s.hi}]")
                try:
                    _check_run(p, plant, ((f.key, v),), name, 0)
                except ValueError as e:
                    _fail(where, f"{f.describe()} reaches {v:g} on {name}, refused: "
                                 f"{str(e).split(': ', 2)[-1]}")


def expand(sp: Spec) -> list[RunSpec]:
    """Every run of the campaign, in a fixed order (scenario, sample, controller, estimator);
    each draw checked as `sitl run` would check it."""
    samples = ([NOMINAL] if sp.nominal else []) + list(range(sp.samples))
    units = {k: {f.key: f.unit_draw(sp.seed, k) for f in sp.factors} for k in samples if k != NOMINAL}
    runs = []
    for name in sp.scenarios:
        p, plant = _beliefs(sp, name)
        fixed = tuple(sp.params.items())
        for k in samples:
            if k == NOMINAL:  # the belief's own values, recorded as inputs but not set
                drawn, inputs = (), tuple((f.key, float(getattr(p, f.name))) for f in sp.factors)
            else:
                drawn = inputs = tuple((f.key, f.value(getattr(p, f.name), units[k][f.key])) for f in sp.factors)
            seed = sp.seed if k == NOMINAL else _sensor_seed(sp.seed, k)
            _check_run(p, plant, drawn, name, k)
            for ctrl in sp.controllers:
                for est in sp.estimators:
                    runs.append(RunSpec(name, ctrl, est, k, seed, fixed + drawn, inputs))
    return runs


def _check_run(belief: Params, plant: dict[str, Any], drawn, scenario_name: str, sample: int) -> None:
    """Refuse a draw whose combination the parameters' own checks refuse (a cross-check
    between parameters), naming the sample, before anything runs."""
    if not drawn:
        return
    b, t = split_assignments([f"{k}={_text(v)}" for k, v in drawn])
    try:
        truth_params(belief.with_assignments(b) if b else belief, {**plant, **t})
    except ValueError as e:
        _fail(f"sample {sample} on {scenario_name}", f"{e} (the draws: {dict(drawn)})")


def _sensor_seed(seed: int, sample: int) -> int:
    return int(np.random.SeedSequence([seed, sample, 0x5EED]).generate_state(1)[0] % (2 ** 31 - 1))
