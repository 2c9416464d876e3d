"""Rule bases and the reference Mamdani inference of the FLCT gain scheduler.

Zhang et al. 2024, section 3.2.2 (docs/model.md). Inputs are the lateral deviation ey and
the yaw deviation e_psi, normalised to [-1, 1] (see companion/fuzzy.py for the scaling) and
saturated there. Each has five fuzzy sets NB, NM, Z, PM, PB. Three outputs K'y, K'psi, K'p
in [0, 1] come from five output levels 1 (lowest) .. 5 (highest).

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
centroid defuzzification. :func:`reference_levels` is a vectorised numpy implementation
(piecewise-linear exact centroid on a 1001-point output grid), checked against scikit-fuzzy
in the tests (tests/skfuzzy_adapter.py). It serves tests, plots and the construction of the
in-loop lookup surface (companion/fuzzy.py).

Rule bases are data: ``companion/rules/<name>.toml``, see :func:`load_rules`. In memory a
:class:`RuleBase` stores each output's 5 x 5 level table indexed ``[i_ey, j_epsi]`` (rows =
the FIRST input ey, columns = e_psi, set order NB, NM, Z, PM, PB) whatever the file's
orientation. :func:`prose_agreement` checks a rule base against the six statements of the
paper's prose.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, NoReturn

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


_RULES_KEYS = frozenset({"name", "source", "rows", "columns", "column_sets", "outputs", "cells"})


def parse_rules(data: Mapping[str, Any], origin: str = "<rules>") -> RuleBase:
    """Build a RuleBase from the mapping of a rules TOML file (see load_rules)."""

    def fail(msg: str) -> NoReturn:
        raise ValueError(f"{origin}: {msg}")

    rows, cols, col_sets, outputs = _layout(data, fail)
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
            levels = _cell_levels(cell, f"cell [{rows}={rs}, {cols}={cs}]", outputs, fail)
            i_set, j_set = (rs, cs) if rows == "ey" else (cs, rs)
            for out, lv in zip(outputs, levels):
                tables[out][SETS.index(i_set), SETS.index(j_set)] = lv
    return RuleBase(str(data.get("name", Path(origin).stem)), tables["Ky"], tables["Kpsi"],
                    tables["Kp"], str(data.get("source", "")), None)


def _layout(data: Mapping[str, Any], fail: Callable[[str], NoReturn]):
    """The file's orientation: (rows input, columns input, column set order, output order)."""
    for k in data:
        if k not in _RULES_KEYS:
            fail(f"unknown key {k!r} (expected {', '.join(sorted(_RULES_KEYS))})")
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
    return rows, cols, col_sets, outputs


def _cell_levels(cell: Any, where: str, outputs, fail: Callable[[str], NoReturn]) -> list[int]:
    """The three integer levels 1..5 of one cell ("a/b/c" or [a, b, c]), in ``outputs`` order."""
    if isinstance(cell, str):
        parts = [p.strip() for p in cell.split("/")]
    elif isinstance(cell, list):
        parts = cell
    else:
        fail(f"{where}: {cell!r} is not 'a/b/c' nor a list of 3 levels")
    if len(parts) != 3:
        fail(f"{where}: {cell!r} has {len(parts)} levels, expected 3 ({'/'.join(outputs)})")
    levels = []
    for out, p in zip(outputs, parts):
        try:
            if isinstance(p, bool) or (isinstance(p, float) and p != int(p)):
                raise ValueError
            lv = int(p)
        except (TypeError, ValueError):
            fail(f"{where}: {out} level {p!r} is not an integer")
        if not 1 <= lv <= 5:
            fail(f"{where}: {out} level {lv} is outside 1..5")
        levels.append(lv)
    return levels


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
    reading under which docs/model.md counts 2 (printed) and 4 (transposed).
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
