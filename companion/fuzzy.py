"""The FLCT gain scheduler of Zhang et al. 2024, section 3.2.2.

Inputs are the lateral deviation ey (m) and the yaw deviation e_psi (rad), normalised to
[-1, 1] by ``fuzzy_ey_range_m`` and ``fuzzy_epsi_range_deg`` and saturated there. Each has
five fuzzy sets NB, NM, Z, PM, PB. Three outputs K'y, K'psi, K'p in [0, 1] come from
five output levels 1 (lowest) .. 5 (highest); the gains are K = (K_max - K_min) K' + K_min.

Membership functions (the paper's Fig. 8 gives no numbers; these are our choice):

* inputs: triangles on [-1, 1] with peaks at -1, -0.5, 0, 0.5, 1 and half-width 0.5, so
  adjacent sets cross at 0.5 and the memberships of any input sum to 1. NB and PB are
  shoulders: inputs beyond the range are saturated to +-1 first.
* outputs: triangles on [0, 1] with peaks at 0, 0.25, 0.5, 0.75, 1 (level L peaks at
  (L - 1) / 4), half-width 0.25; levels 1 and 5 are the half-triangles cut by the universe.
  Consequence of centroid defuzzification on [0, 1]: a rule base firing only level 1 gives
  K' = 1/12 (the centroid of the half-triangle), only level 5 gives 11/12, so K' never
  reaches exactly 0 or 1 and the gains stay inside [K_min + span/12, K_max - span/12].

Inference is Mamdani: min for AND, min (clipping) for implication, max aggregation,
centroid defuzzification. Three implementations:

* :func:`skfuzzy_levels` - scikit-fuzzy's control API, the independent reference (about
  tens of ms per evaluation; needs networkx). Used only by tests and the bench.
* :func:`reference_levels` - a vectorised numpy Mamdani (piecewise-linear exact centroid
  on a 1001-point output grid), checked against scikit-fuzzy in the tests. Used for
  tests, plots and to build the lookup surface.
* :class:`LookupSurface` - the in-loop form: the reference sampled once on an n x n grid
  of the normalised inputs (81 x 81 by default), interpolated in pure Python on scalars
  (linear on triangles that follow the surface's kinks, or bilinear).

Rule bases are data: ``companion/rules/<name>.toml``, see :func:`load_rules`. In memory a
:class:`RuleBase` stores each output's 5 x 5 level table indexed ``[i_ey, j_epsi]`` (rows =
the FIRST input ey, columns = e_psi, set order NB, NM, Z, PM, PB) whatever the file's
orientation.
"""

from __future__ import annotations

import functools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

SETS: tuple[str, ...] = ("NB", "NM", "Z", "PM", "PB")
INPUTS: tuple[str, ...] = ("ey", "e_psi")
OUTPUTS: tuple[str, ...] = ("Ky", "Kpsi", "Kp")
RULE_NAMES: tuple[str, ...] = ("printed", "transposed", "prose")
RULES_DIR = Path(__file__).resolve().parent / "rules"

INPUT_PEAKS: tuple[float, ...] = (-1.0, -0.5, 0.0, 0.5, 1.0)
INPUT_HALF_WIDTH = 0.5
OUTPUT_PEAKS: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)  # level L -> OUTPUT_PEAKS[L-1]
OUTPUT_HALF_WIDTH = 0.25
OUTPUT_GRID_POINTS = 1001  # output universe sampling of the numpy reference
DEFAULT_GRID = 81  # lookup surface resolution (81 x 81, step 0.025 in normalised units)

_DIST = (2, 1, 0, 1, 2)  # |distance from Z| of each set, used by the prose checks


# --------------------------------------------------------------------------------------
# Rule bases
# --------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class RuleBase:
    """Three 5 x 5 tables of output levels 1..5, indexed [i_ey, j_epsi] (set order SETS)."""

    name: str
    Ky: np.ndarray
    Kpsi: np.ndarray
    Kp: np.ndarray
    source: str = ""
    path: Path | None = None
    _key: bytes = field(default=b"", repr=False)

    def __post_init__(self) -> None:
        for out in OUTPUTS:
            a = np.array(getattr(self, out), dtype=np.int64)
            if a.shape != (5, 5):
                raise ValueError(f"rule base {self.name!r}: {out} table has shape {a.shape}, "
                                 "expected (5, 5)")
            if a.min() < 1 or a.max() > 5:
                raise ValueError(f"rule base {self.name!r}: {out} levels must be 1..5")
            a.setflags(write=False)
            object.__setattr__(self, out, a)
        object.__setattr__(self, "_key", self.stacked().tobytes())

    def table(self, output: str) -> np.ndarray:
        """The level table of one output, indexed [i_ey, j_epsi]."""
        if output not in OUTPUTS:
            raise ValueError(f"unknown output {output!r}: one of {', '.join(OUTPUTS)}")
        return getattr(self, output)

    def stacked(self) -> np.ndarray:
        """(3, 5, 5) int array: Ky, Kpsi, Kp."""
        return np.stack([self.Ky, self.Kpsi, self.Kp])

    @property
    def key(self) -> bytes:
        """Identity of the tables' content (the cache key of lookup surfaces)."""
        return self._key

    def same_tables(self, other: "RuleBase") -> bool:
        return self._key == other._key

    def cell(self, ey_set: str, epsi_set: str) -> tuple[int, int, int]:
        i, j = SETS.index(ey_set), SETS.index(epsi_set)
        return int(self.Ky[i, j]), int(self.Kpsi[i, j]), int(self.Kp[i, j])

    def format(self) -> str:
        """The tables as text, rows ey, columns e_psi."""
        lines = ["ey \\ e_psi " + " ".join(f"{s:>7}" for s in SETS)]
        for i, s in enumerate(SETS):
            cells = [f"{self.Ky[i, j]}/{self.Kpsi[i, j]}/{self.Kp[i, j]}" for j in range(5)]
            lines.append(f"{s:<10} " + " ".join(f"{c:>7}" for c in cells))
        return "\n".join(lines)


def rules_path(name: str) -> Path:
    return RULES_DIR / f"{name}.toml"


def load_rules(name: str | Path) -> RuleBase:
    """Load a rule base: one of RULE_NAMES (companion/rules/<name>.toml) or a path to a TOML file.

    File format (see companion/rules/printed.toml)::

        name = "printed"
        source = "..."                 # where the table comes from
        rows = "e_psi"                 # input that indexes the rows: "ey" or "e_psi"
        columns = "ey"                 # the other input
        column_sets = ["NB", "NM", "Z", "PM", "PB"]   # order of the cells in each row
        outputs = ["Ky", "Kpsi", "Kp"] # order of the levels in each cell (optional)
        [cells]
        NB = ["1/3/3", "2/2/4", "3/1/5", "2/2/4", "1/3/3"]   # row set = cells
        ...

    A cell is "a/b/c" or a list [a, b, c] of integer levels 1..5. Anything malformed is
    refused with a ValueError naming the file and the cell.
    """
    if isinstance(name, str) and name in RULE_NAMES:
        path = rules_path(name)
    else:
        path = Path(name)
        if not path.suffix and not path.exists():
            raise ValueError(f"unknown rule base {str(name)!r}: one of {', '.join(RULE_NAMES)} "
                             "or a path to a .toml file")
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise ValueError(f"{path}: rule base file not found") from None
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML: {e}") from None
    rb = parse_rules(data, origin=str(path))
    return RuleBase(rb.name, rb.Ky, rb.Kpsi, rb.Kp, rb.source, path)


def parse_rules(data: Mapping[str, Any], origin: str = "<rules>") -> RuleBase:
    """Build a RuleBase from the mapping of a rules TOML file (see load_rules)."""

    def fail(msg: str) -> None:
        raise ValueError(f"{origin}: {msg}")

    known = {"name", "source", "rows", "columns", "column_sets", "outputs", "cells"}
    for k in data:
        if k not in known:
            fail(f"unknown key {k!r} (expected {', '.join(sorted(known))})")
    for k in ("rows", "columns", "cells"):
        if k not in data:
            fail(f"missing key {k!r}")
    rows, cols = data["rows"], data["columns"]
    if rows not in INPUTS:
        fail(f"rows = {rows!r}: must be one of {', '.join(INPUTS)}")
    if cols not in INPUTS or cols == rows:
        fail(f"columns = {cols!r}: must be the other input of {', '.join(INPUTS)}")
    col_sets = data.get("column_sets", list(SETS))
    if not isinstance(col_sets, list) or len(col_sets) != 5:
        fail(f"column_sets must list the five sets {', '.join(SETS)}")
    for s in col_sets:
        if s not in SETS:
            fail(f"column_sets: unknown set name {s!r} (sets are {', '.join(SETS)})")
    if len(set(col_sets)) != 5:
        fail("column_sets: each set must appear once")
    outputs = data.get("outputs", list(OUTPUTS))
    if list(outputs) != list(OUTPUTS):
        if sorted(outputs) != sorted(OUTPUTS) or len(outputs) != 3:
            fail(f"outputs = {outputs!r}: must be a permutation of {', '.join(OUTPUTS)}")
    cells = data["cells"]
    if not isinstance(cells, Mapping):
        fail("[cells] must be a table of row set = [cells]")
    for s in cells:
        if s not in SETS:
            fail(f"[cells]: unknown set name {s!r} for row {rows} (sets are {', '.join(SETS)})")
    for s in SETS:
        if s not in cells:
            fail(f"[cells]: row {rows}={s} is missing")

    tables = {o: np.zeros((5, 5), dtype=np.int64) for o in OUTPUTS}
    for rs in SETS:
        row = cells[rs]
        if not isinstance(row, list) or len(row) != 5:
            n = len(row) if isinstance(row, list) else "no list of"
            fail(f"row {rows}={rs} has {n} cells, expected 5")
        for cs, cell in zip(col_sets, row):
            where = f"cell [{rows}={rs}, {cols}={cs}]"
            if isinstance(cell, str):
                parts = [p.strip() for p in cell.split("/")]
            elif isinstance(cell, list):
                parts = cell
            else:
                fail(f"{where}: {cell!r} is not 'a/b/c' nor a list of 3 levels")
            if len(parts) != 3:
                fail(f"{where}: {cell!r} has {len(parts)} levels, expected 3 ({'/'.join(outputs)})")
            for out, p in zip(outputs, parts):
                try:
                    if isinstance(p, bool) or (isinstance(p, float) and p != int(p)):
                        raise ValueError
                    lv = int(p)
                except (TypeError, ValueError):
                    fail(f"{where}: {out} level {p!r} is not an integer")
                if not 1 <= lv <= 5:
                    fail(f"{where}: {out} level {lv} is outside 1..5")
                i_set = rs if rows == "ey" else cs
                j_set = cs if rows == "ey" else rs
                tables[out][SETS.index(i_set), SETS.index(j_set)] = lv
    return RuleBase(str(data.get("name", Path(origin).stem)), tables["Ky"], tables["Kpsi"],
                    tables["Kp"], str(data.get("source", "")), None)


def is_sign_symmetric(rb: RuleBase) -> bool:
    """True if every table is unchanged when either input changes sign (NB<->PB, NM<->PM)."""
    t = rb.stacked()
    return bool(np.array_equal(t, t[:, ::-1, :]) and np.array_equal(t, t[:, :, ::-1]))


# --------------------------------------------------------------------------------------
# The six statements of the prose (paper 3.2.2)
# --------------------------------------------------------------------------------------

# (key, output, axis input, +1 rises / -1 falls with |axis|, text)
PROSE_STATEMENTS: tuple[tuple[str, str, str, int, str], ...] = (
    ("Ky_rises_with_ey", "Ky", "ey", +1,
     "When the lateral deviation is large Ky takes a larger value; when small, Ky is reduced."),
    ("Ky_falls_with_epsi", "Ky", "e_psi", -1,
     "When the yaw angle deviation is large Ky takes a smaller value; when small, larger."),
    ("Kpsi_rises_with_epsi", "Kpsi", "e_psi", +1,
     "When the yaw angle deviation is large Kpsi takes a larger value; when small, smaller."),
    ("Kpsi_falls_with_ey", "Kpsi", "ey", -1,
     "When the lateral deviation is large Kpsi is set small; when small, Kpsi is increased."),
    ("Kp_falls_with_ey", "Kp", "ey", -1,
     "Kp small when the lateral deviation (and the yaw deviation) is large, large when small."),
    ("Kp_falls_with_epsi", "Kp", "e_psi", -1,
     "Kp small when the yaw deviation (and the lateral deviation) is large, large when small."),
)


def _trend(table: np.ndarray, axis_input: str, sign: int) -> bool:
    """Does the table rise (sign +1) or fall (-1) with |axis_input| on every line?

    Along each line of fixed other input, the level must move monotonically (non-strictly)
    from Z out to the M and B sets on both sides, and the B sets must differ from Z in the
    stated direction.
    """
    t = table if axis_input == "ey" else table.T  # now axis 0 is the axis input
    for j in range(5):
        line = t[:, j] * sign
        for outward in ((2, 1, 0), (2, 3, 4)):
            vals = line[list(outward)]
            if not (vals[1] >= vals[0] and vals[2] >= vals[1] and vals[2] > vals[0]):
                return False
    return True


def prose_agreement(rb: RuleBase, kp_reading: str = "trend") -> dict[str, bool]:
    """Which of the six prose statements the rule base satisfies.

    kp_reading='trend' (default): the Kp sentence is read as two monotonic trends, "Kp falls
    with |ey|" and "Kp falls with |e_psi|", like the four Ky/Kpsi statements; this is the
    reading under which paper-model.md counts 2 (printed) and 4 (transposed).
    kp_reading='corners': the Kp sentence is read jointly, "Kp is smallest where both errors
    are big" (the four NB/PB corners hold the table's minimum) and "Kp is largest where both
    are small" (Z, Z holds the maximum), each strictly; then printed meets 1 and transposed 3.
    """
    res: dict[str, bool] = {}
    for key, out, axis, sign, _ in PROSE_STATEMENTS:
        if out == "Kp" and kp_reading == "corners":
            continue
        res[key] = _trend(rb.table(out), axis, sign)
    if kp_reading == "corners":
        kp = rb.Kp
        corners = [kp[0, 0], kp[0, 4], kp[4, 0], kp[4, 4]]
        res["Kp_small_when_both_big"] = bool(max(corners) == kp.min() and max(corners) < kp[2, 2])
        res["Kp_large_when_both_small"] = bool(kp[2, 2] == kp.max() and kp[2, 2] > min(corners))
    elif kp_reading != "trend":
        raise ValueError(f"kp_reading {kp_reading!r}: 'trend' or 'corners'")
    return res


# --------------------------------------------------------------------------------------
# Reference Mamdani (numpy, vectorised)
# --------------------------------------------------------------------------------------

def input_memberships(x: np.ndarray) -> np.ndarray:
    """Memberships of normalised inputs in NB..PB, shape x.shape + (5,). x is saturated."""
    x = np.clip(np.asarray(x, dtype=np.float64), -1.0, 1.0)
    peaks = np.asarray(INPUT_PEAKS)
    return np.maximum(0.0, 1.0 - np.abs(x[..., None] - peaks) / INPUT_HALF_WIDTH)


def output_memberships(y: np.ndarray) -> np.ndarray:
    """Memberships of output values y in levels 1..5, shape y.shape + (5,)."""
    y = np.asarray(y, dtype=np.float64)
    peaks = np.asarray(OUTPUT_PEAKS)
    return np.maximum(0.0, 1.0 - np.abs(y[..., None] - peaks) / OUTPUT_HALF_WIDTH)


_Y = np.linspace(0.0, 1.0, OUTPUT_GRID_POINTS)
_YMF = output_memberships(_Y).T.copy()  # (5, G)


def _centroid(agg: np.ndarray) -> np.ndarray:
    """Exact centroid of the piecewise-linear function through (_Y, agg[..., :])."""
    y1, y2 = agg[..., :-1], agg[..., 1:]
    x1, x2 = _Y[:-1], _Y[1:]
    dx = x2 - x1
    area = 0.5 * dx * (y1 + y2)
    moment = dx * (x1 * (2.0 * y1 + y2) + x2 * (y1 + 2.0 * y2)) / 6.0
    return moment.sum(axis=-1) / area.sum(axis=-1)


def reference_levels(rb: RuleBase, ey_norm, epsi_norm, chunk: int = 64) -> np.ndarray:
    """Mamdani K'y, K'psi, K'p at normalised inputs (scalars or arrays, broadcast together).

    Returns an array of shape broadcast_shape + (3,). Inputs are saturated to [-1, 1].
    """
    x, y = np.broadcast_arrays(np.asarray(ey_norm, dtype=np.float64),
                               np.asarray(epsi_norm, dtype=np.float64))
    shape = x.shape
    mx = input_memberships(x.reshape(-1))  # (N, 5)
    my = input_memberships(y.reshape(-1))
    w = np.minimum(mx[:, :, None], my[:, None, :]).reshape(-1, 25)  # AND = min, [i_ey, j_epsi]
    n = w.shape[0]
    out = np.empty((n, 3))
    for k, name in enumerate(OUTPUTS):
        lv = rb.table(name).reshape(25) - 1
        # strength of each output level = max of the strengths of the rules that fire it
        s = np.zeros((n, 5))
        for L in range(5):
            sel = lv == L
            if sel.any():
                s[:, L] = w[:, sel].max(axis=1)
        for a in range(0, n, chunk):
            sc = s[a:a + chunk]
            agg = np.minimum(sc[:, :, None], _YMF[None, :, :]).max(axis=1)  # clip, then max
            out[a:a + chunk, k] = _centroid(agg)
    return out.reshape(shape + (3,))


# --------------------------------------------------------------------------------------
# scikit-fuzzy reference (tests and bench only)
# --------------------------------------------------------------------------------------

_SKF_SYSTEMS: dict[bytes, Any] = {}


def skfuzzy_system(rb: RuleBase):
    """The rule base as a scikit-fuzzy ControlSystem (cached per table content)."""
    cs = _SKF_SYSTEMS.get(rb.key)
    if cs is not None:
        return cs
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    u_in = np.linspace(-1.0, 1.0, 401)
    u_out = np.linspace(0.0, 1.0, OUTPUT_GRID_POINTS)
    ins = [ctrl.Antecedent(u_in, "ey"), ctrl.Antecedent(u_in, "e_psi")]
    for var in ins:
        for s, p in zip(SETS, INPUT_PEAKS):
            var[s] = fuzz.trimf(u_in, [p - INPUT_HALF_WIDTH, p, p + INPUT_HALF_WIDTH])
    outs = [ctrl.Consequent(u_out, o, defuzzify_method="centroid") for o in OUTPUTS]
    for var in outs:
        for L, p in enumerate(OUTPUT_PEAKS, start=1):
            var[f"L{L}"] = fuzz.trimf(u_out, [p - OUTPUT_HALF_WIDTH, p, p + OUTPUT_HALF_WIDTH])
    rules = []
    for i, si in enumerate(SETS):
        for j, sj in enumerate(SETS):
            cons = tuple(var[f"L{rb.table(o)[i, j]}"] for var, o in zip(outs, OUTPUTS))
            rules.append(ctrl.Rule(ins[0][si] & ins[1][sj], cons))
    cs = ctrl.ControlSystem(rules)
    _SKF_SYSTEMS[rb.key] = cs
    return cs


def skfuzzy_levels(rb: RuleBase, ey_norm: float, epsi_norm: float) -> tuple[float, float, float]:
    """K'y, K'psi, K'p at one normalised input point by scikit-fuzzy's control API."""
    from skfuzzy import control as ctrl

    sim = ctrl.ControlSystemSimulation(skfuzzy_system(rb), cache=False)
    sim.input["ey"] = min(1.0, max(-1.0, float(ey_norm)))
    sim.input["e_psi"] = min(1.0, max(-1.0, float(epsi_norm)))
    sim.compute()
    return tuple(float(sim.output[o]) for o in OUTPUTS)  # type: ignore[return-value]


# --------------------------------------------------------------------------------------
# In-loop form: lookup surface
# --------------------------------------------------------------------------------------

class LookupSurface:
    """The reference sampled on an n x n grid of [-1, 1]^2, interpolated in pure Python.

    ``levels(x, y)`` takes normalised inputs (saturated here) and returns (K'y, K'psi, K'p)
    with plain float arithmetic: no numpy per call.

    interp='triangles' (default): each grid square is split into two triangles along the
    diagonal that follows the surface's kinks, and interpolated linearly on its triangle.
    The Mamdani surface is only piecewise smooth: min(mu_ey, mu_epsi) and the max over
    rules bend it along the lines mu_i(ey) = mu_j(e_psi), which are the two diagonals of
    every 0.5 x 0.5 cell between set peaks, and along the quarter lines where adjacent
    memberships cross. With (n - 1) divisible by 8 all quarter lines are grid lines and
    the diagonals run corner to corner through grid squares; choosing the split of those
    squares accordingly makes the error second order instead of first (81 x 81: max error
    about 0.003 against 0.007 for bilinear). Squares on neither diagonal split towards the
    origin's quadrant diagonal, so a sign-symmetric table gives an even surface.
    interp='bilinear': plain bilinear interpolation (any odd n).
    """

    __slots__ = ("n", "rule_base", "interp", "table", "_flat", "_diag", "_scale", "_nm2",
                 "_row")

    def __init__(self, rb: RuleBase, n: int = DEFAULT_GRID, interp: str = "triangles") -> None:
        if interp not in ("triangles", "bilinear"):
            raise ValueError(f"lookup interp {interp!r}: 'triangles' or 'bilinear'")
        if n < 3 or n % 2 == 0:
            raise ValueError(f"lookup grid n={n}: must be odd (a node at 0) and >= 3")
        if interp == "triangles" and (n - 1) % 8:
            raise ValueError(f"lookup grid n={n}: with interp='triangles' n - 1 must be a "
                             "multiple of 8 (41, 81, 161, ...)")
        g = np.linspace(-1.0, 1.0, n)
        g = 0.5 * (g - g[::-1])  # exactly antisymmetric nodes, so even tables give even surfaces
        c = n // 2
        g[c] = 0.0
        self.n = n
        self.rule_base = rb
        self.interp = interp
        if is_sign_symmetric(rb):
            # even in both inputs: compute the quadrant ey >= 0, e_psi >= 0 and mirror it
            Xq, Yq = np.meshgrid(g[c:], g[c:], indexing="ij")
            q = reference_levels(rb, Xq, Yq)
            k = np.abs(np.arange(n) - c)
            table = q[k[:, None], k[None, :]]
        else:
            X, Y = np.meshgrid(g, g, indexing="ij")
            table = reference_levels(rb, X, Y)
        self.table = np.ascontiguousarray(table)  # (n, n, 3), [i_ey, j_epsi, output]
        self.table.setflags(write=False)
        self._flat = self.table.reshape(-1).tolist()
        self._scale = 0.5 * (n - 1)
        self._nm2 = n - 2
        self._row = 3 * n
        if interp == "triangles":
            m = (n - 1) // 4  # grid squares per 0.5 cell
            i = np.arange(n - 1)
            pi, pj = (i % m)[:, None], (i % m)[None, :]
            main = pi == pj
            anti = pi + pj == m - 1
            centre = g[:-1] + 0.5 * np.diff(g)
            towards = (centre[:, None] * centre[None, :]) > 0.0
            self._diag = np.where(main, True, np.where(anti, False, towards)).reshape(-1).tolist()
        else:
            self._diag = None

    def flat_affine(self, span: tuple[float, float, float],
                    offset: tuple[float, float, float]) -> list[float]:
        """The flat table mapped through K = span K' + offset, per output."""
        f = self._flat
        out = [0.0] * len(f)
        for k in range(3):
            a, b = span[k], offset[k]
            out[k::3] = [a * v + b for v in f[k::3]]
        return out

    def evaluator(self, flat: list[float] | None = None):
        """A function (x, y) -> 3-tuple over ``flat`` (default: the levels table)."""
        t = self._flat if flat is None else flat
        if self._diag is None:
            return functools.partial(_bilinear, t, self._scale, self._nm2, self._row)
        return functools.partial(_triangles, t, self._diag, self._scale, self._nm2, self._row)

    def levels(self, x: float, y: float) -> tuple[float, float, float]:
        if self._diag is None:
            return _bilinear(self._flat, self._scale, self._nm2, self._row, x, y)
        return _triangles(self._flat, self._diag, self._scale, self._nm2, self._row, x, y)


def _cell(scale: float, nm2: int, x: float, y: float) -> tuple[int, int, float, float]:
    """Grid cell (i, j) of the saturated normalised inputs and the position inside it."""
    if x >= 1.0:
        x = 1.0
    elif x <= -1.0:
        x = -1.0
    elif x != x:
        raise ValueError("fuzzy gain scheduler: ey is NaN")
    if y >= 1.0:
        y = 1.0
    elif y <= -1.0:
        y = -1.0
    elif y != y:
        raise ValueError("fuzzy gain scheduler: e_psi is NaN")
    u = (x + 1.0) * scale
    i = int(u)
    if i > nm2:
        i = nm2
    fu = u - i
    v = (y + 1.0) * scale
    j = int(v)
    if j > nm2:
        j = nm2
    fv = v - j
    return i, j, fu, fv


def _bilinear(t: list, scale: float, nm2: int, row: int, x: float, y: float):
    i, j, fu, fv = _cell(scale, nm2, x, y)
    b = i * row + 3 * j
    c = b + row
    gu = 1.0 - fu
    gv = 1.0 - fv
    w00 = gu * gv
    w01 = gu * fv
    w10 = fu * gv
    w11 = fu * fv
    return (w00 * t[b] + w01 * t[b + 3] + w10 * t[c] + w11 * t[c + 3],
            w00 * t[b + 1] + w01 * t[b + 4] + w10 * t[c + 1] + w11 * t[c + 4],
            w00 * t[b + 2] + w01 * t[b + 5] + w10 * t[c + 2] + w11 * t[c + 5])


def _triangles(t: list, diag: list, scale: float, nm2: int, row: int, x: float, y: float):
    i, j, fu, fv = _cell(scale, nm2, x, y)
    b = i * row + 3 * j  # node (i, j); +3: (i, j+1); +row: (i+1, j)
    if diag[i * (nm2 + 1) + j]:  # split along (i, j)-(i+1, j+1)
        d = b + row + 3
        if fu >= fv:  # triangle (i,j), (i+1,j), (i+1,j+1)
            a, e = b + row, 1.0 - fu
            ga, gd = fu - fv, fv
        else:  # triangle (i,j), (i,j+1), (i+1,j+1)
            a, e = b + 3, 1.0 - fv
            ga, gd = fv - fu, fu
        return (e * t[b] + ga * t[a] + gd * t[d],
                e * t[b + 1] + ga * t[a + 1] + gd * t[d + 1],
                e * t[b + 2] + ga * t[a + 2] + gd * t[d + 2])
    # split along (i+1, j)-(i, j+1)
    p = b + row
    q = b + 3
    if fu + fv <= 1.0:  # triangle (i,j), (i+1,j), (i,j+1)
        e = 1.0 - fu - fv
        return (e * t[b] + fu * t[p] + fv * t[q],
                e * t[b + 1] + fu * t[p + 1] + fv * t[q + 1],
                e * t[b + 2] + fu * t[p + 2] + fv * t[q + 2])
    d = p + 3  # triangle (i+1,j+1), (i+1,j), (i,j+1)
    e = fu + fv - 1.0
    gp = 1.0 - fv
    gq = 1.0 - fu
    return (e * t[d] + gp * t[p] + gq * t[q],
            e * t[d + 1] + gp * t[p + 1] + gq * t[q + 1],
            e * t[d + 2] + gp * t[p + 2] + gq * t[q + 2])


_SURFACES: dict[tuple[bytes, int, str], LookupSurface] = {}


def lookup_surface(rb: RuleBase, n: int = DEFAULT_GRID, interp: str = "triangles") -> LookupSurface:
    """The lookup surface of a rule base, built once per table content, grid and interp."""
    key = (rb.key, n, interp)
    s = _SURFACES.get(key)
    if s is None:
        s = _SURFACES[key] = LookupSurface(rb, n, interp)
    return s


# --------------------------------------------------------------------------------------
# Gain scheduler
# --------------------------------------------------------------------------------------

_TWO_PI = 2.0 * math.pi


def _wrap(a: float) -> float:
    if math.isinf(a):
        raise ValueError("fuzzy gain scheduler: e_psi is infinite")
    return math.remainder(a, _TWO_PI)


class GainScheduler:
    """Scheduled gains Ky (1/m^2), Kpsi (1/m), Kp (1/s) from ey (m) and e_psi (rad).

    ``rules`` is a RuleBase, a rule base name or path; default ``params.fuzzy_rules``.
    e_psi is wrapped to [-pi, pi] before normalising; ey beyond its range saturates (also
    +-inf); NaN inputs and an infinite e_psi raise ValueError.
    """

    def __init__(self, params, rules: RuleBase | str | Path | None = None,
                 grid: int = DEFAULT_GRID, interp: str = "triangles") -> None:
        if rules is None:
            rules = params.fuzzy_rules
        self.rule_base = rules if isinstance(rules, RuleBase) else load_rules(rules)
        self.surface = lookup_surface(self.rule_base, grid, interp)
        self.ey_range_m = float(params.fuzzy_ey_range_m)
        self.epsi_range_rad = math.radians(params.fuzzy_epsi_range_deg)
        self.k_min = (float(params.Ky_min), float(params.Kpsi_min), float(params.Kp_min))
        self.k_max = (float(params.Ky_max), float(params.Kpsi_max), float(params.Kp_max))
        span = tuple(hi - lo for lo, hi in zip(self.k_min, self.k_max))
        self._inv_ey = 1.0 / self.ey_range_m
        self._inv_epsi = 1.0 / self.epsi_range_rad
        s = self.surface
        self._lv = s.evaluator()
        self._gk = s.evaluator(s.flat_affine(span, self.k_min))

    def normalise(self, ey_m: float, epsi_rad: float) -> tuple[float, float]:
        """Normalised, saturated inputs in [-1, 1]."""
        if epsi_rad > math.pi or epsi_rad < -math.pi:
            epsi_rad = _wrap(epsi_rad)
        x, y = ey_m * self._inv_ey, epsi_rad * self._inv_epsi
        return min(1.0, max(-1.0, x)), min(1.0, max(-1.0, y))

    def levels(self, ey_m: float, epsi_rad: float) -> tuple[float, float, float]:
        """(K'y, K'psi, K'p) in [0, 1]."""
        if epsi_rad > math.pi or epsi_rad < -math.pi:
            epsi_rad = _wrap(epsi_rad)
        return self._lv(ey_m * self._inv_ey, epsi_rad * self._inv_epsi)

    def gains(self, ey_m: float, epsi_rad: float) -> tuple[float, float, float]:
        """(Ky, Kpsi, Kp) = (K_max - K_min) K' + K_min, in physical units."""
        if epsi_rad > math.pi or epsi_rad < -math.pi:
            epsi_rad = _wrap(epsi_rad)
        return self._gk(ey_m * self._inv_ey, epsi_rad * self._inv_epsi)

    def reference_gains(self, ey_m: float, epsi_rad: float) -> tuple[float, float, float]:
        """The same through the numpy reference (slow; for tests and plots)."""
        x, y = self.normalise(ey_m, epsi_rad)
        lv = reference_levels(self.rule_base, x, y)
        return tuple(float((hi - lo) * k + lo)
                     for lo, hi, k in zip(self.k_min, self.k_max, lv))  # type: ignore[return-value]


# --------------------------------------------------------------------------------------
# Plots
# --------------------------------------------------------------------------------------

def render_surfaces(rb: RuleBase | str, path: str | Path, n: int = 61, params=None,
                    title: str | None = None) -> Path:
    """Render the three output surfaces of a rule base (reference Mamdani) to a PNG.

    With ``params`` the axes are in physical units (m, deg) over the fuzzy ranges and the
    surfaces are the gains; without, normalised inputs and levels K' in [0, 1].
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not isinstance(rb, RuleBase):
        rb = load_rules(rb)
    g = np.linspace(-1.0, 1.0, n)
    X, Y = np.meshgrid(g, g, indexing="ij")
    L = reference_levels(rb, X, Y)
    if params is not None:
        ax_x, ax_y = X * params.fuzzy_ey_range_m, Y * params.fuzzy_epsi_range_deg
        xl, yl = "ey (m)", "e_psi (deg)"
        lims = [(params.Ky_min, params.Ky_max), (params.Kpsi_min, params.Kpsi_max),
                (params.Kp_min, params.Kp_max)]
        Z = [(hi - lo) * L[..., k] + lo for k, (lo, hi) in enumerate(lims)]
        zl = ["Ky (1/m^2)", "Kpsi (1/m)", "Kp (1/s)"]
    else:
        ax_x, ax_y = X, Y
        xl, yl = "ey / ey_range", "e_psi / e_psi_range"
        lims = [(0.0, 1.0)] * 3
        Z = [L[..., k] for k in range(3)]
        zl = ["K'y", "K'psi", "K'p"]
    fig = plt.figure(figsize=(15, 4.8))
    for k in range(3):
        ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        ax.plot_surface(ax_x, ax_y, Z[k], cmap="viridis", linewidth=0, antialiased=True,
                        vmin=lims[k][0], vmax=lims[k][1])
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_zlabel(zl[k])
        ax.set_zlim(*lims[k])
        ax.set_title(zl[k])
        ax.view_init(elev=28, azim=-130)
    fig.suptitle(title or f"FLCT gain surfaces, rule base '{rb.name}'")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
