"""The FLCT gain scheduler: rule bases and the reference Mamdani (companion/fuzzy_reference.py),
checked against scikit-fuzzy (tests/skfuzzy_adapter.py); the lookup surface and the scheduler
in the loop (companion/fuzzy.py); the surface plots (sitl/plots.py)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # skfuzzy_adapter

from companion import fuzzy as fz  # noqa: E402
from companion import fuzzy_reference as fr  # noqa: E402
from companion.params import Params  # noqa: E402
from sitl.plots import render_surfaces  # noqa: E402
from skfuzzy_adapter import skfuzzy_levels  # noqa: E402  (tests/skfuzzy_adapter.py)

# Table 1 of docs/model.md section 6, as printed: rows e_psi, columns ey, "Ky/Kpsi/Kp".
TABLE1 = [
    ["1/3/3", "2/2/4", "3/1/5", "2/2/4", "1/3/3"],
    ["2/4/2", "3/3/3", "4/2/4", "3/3/3", "2/4/2"],
    ["3/5/1", "4/4/2", "5/3/3", "4/4/2", "3/5/1"],
    ["2/4/2", "3/3/3", "4/2/4", "3/3/3", "2/4/2"],
    ["1/3/3", "2/2/4", "3/1/5", "2/2/4", "1/3/3"],
]


@pytest.fixture(scope="module")
def bases():
    return {n: fr.load_rules(n) for n in fr.RULE_NAMES}


# --- rule bases as data ----------------------------------------------------------------

def test_printed_is_table1_with_rows_epsi(bases):
    rb = bases["printed"]
    for r, epsi_set in enumerate(fr.SETS):
        for c, ey_set in enumerate(fr.SETS):
            want = tuple(int(v) for v in TABLE1[r][c].split("/"))
            assert rb.cell(ey_set, epsi_set) == want, (epsi_set, ey_set)
    # e.g. e_psi big, ey zero: Ky 3, Kpsi 1, Kp 5
    assert rb.cell("Z", "NB") == (3, 1, 5)


def test_transposed_is_the_printed_cells_read_with_rows_ey(bases):
    p, t = bases["printed"], bases["transposed"]
    for out in fr.OUTPUTS:
        assert np.array_equal(t.table(out), p.table(out).T)
    assert t.cell("NB", "Z") == (3, 1, 5)


def test_every_shipped_table_is_sign_symmetric(bases):
    for name, rb in bases.items():
        assert fr.is_sign_symmetric(rb), name
        t = rb.stacked()
        assert t.min() >= 1 and t.max() <= 5


def test_unknown_rule_base_name_is_refused():
    with pytest.raises(ValueError, match="unknown rule base 'sideways'"):
        fr.load_rules("sideways")


def _write(tmp_path: Path, cells: dict, **over) -> Path:
    head = {"rows": '"e_psi"', "columns": '"ey"',
            "column_sets": '["NB", "NM", "Z", "PM", "PB"]'}
    head.update(over)
    lines = [f"{k} = {v}" for k, v in head.items()] + ["[cells]"]
    lines += [f"{k} = [{', '.join(repr(c).replace(chr(39), chr(34)) for c in row)}]"
              for k, row in cells.items()]
    p = tmp_path / "bad.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


def _good_cells() -> dict:
    return {s: list(row) for s, row in zip(fr.SETS, TABLE1)}


def test_well_formed_file_loads(tmp_path):
    rb = fr.load_rules(_write(tmp_path, _good_cells()))
    assert rb.same_tables(fr.load_rules("printed"))


# A malformed [cells] table: (row set, cell index or None for the whole row, the new row or
# cell, or None to delete the row) and the message, which follows the file's name.
BAD_CELLS = {
    "wrong_row_length": ("NM", None, TABLE1[1][:4], "row e_psi=NM has 4 cells, expected 5"),
    "missing_row": ("PB", None, None, "[cells]: row e_psi=PB is missing"),
    "level_outside_1_to_5": ("PM", 4, "2/4/6", "cell [e_psi=PM, ey=PB]: Kp level 6 is outside 1..5"),
    "cell_with_two_levels": ("Z", 0, "3/5", "cell [e_psi=Z, ey=NB]: '3/5' has 2 levels"),
    "non_integer_level": ("Z", 1, "4/x/2", "cell [e_psi=Z, ey=NM]: Kpsi level 'x' is not an integer"),
}


@pytest.mark.parametrize("case", sorted(BAD_CELLS))
def test_malformed_cells_are_refused_naming_the_file_and_the_cell(tmp_path, case):
    row, col, value, message = BAD_CELLS[case]
    cells = _good_cells()
    if value is None:
        del cells[row]
    elif col is None:
        cells[row] = list(value)
    else:
        cells[row][col] = value
    p = _write(tmp_path, cells)
    with pytest.raises(ValueError) as e:
        fr.load_rules(p)
    assert str(e.value).startswith(f"{p}: {message}")


def test_unknown_row_set_name_is_refused(tmp_path):
    cells = _good_cells()
    cells["XB"] = cells.pop("NB")
    p = _write(tmp_path, cells)
    with pytest.raises(ValueError) as e:
        fr.load_rules(p)
    assert str(p) in str(e.value) and "unknown set name 'XB'" in str(e.value)


def test_unknown_column_set_name_is_refused(tmp_path):
    p = _write(tmp_path, _good_cells(), column_sets='["NB", "NM", "ZE", "PM", "PB"]')
    with pytest.raises(ValueError, match=r"bad\.toml: column_sets: unknown set name 'ZE'"):
        fr.load_rules(p)


def test_bad_orientation_is_refused(tmp_path):
    p = _write(tmp_path, _good_cells(), columns='"e_psi"')
    with pytest.raises(ValueError, match="columns = 'e_psi': must be the other input"):
        fr.load_rules(p)


def test_column_order_is_honoured(tmp_path):
    cells = {s: list(reversed(row)) for s, row in zip(fr.SETS, TABLE1)}
    p = _write(tmp_path, cells, column_sets='["PB", "PM", "Z", "NM", "NB"]')
    assert fr.load_rules(p).same_tables(fr.load_rules("printed"))


# --- agreement with the prose of 3.2.2 --------------------------------------------------

def test_prose_agreement_counts(bases):
    got = {n: fr.prose_agreement(rb) for n, rb in bases.items()}
    yes = {n: sorted(k for k, v in r.items() if v) for n, r in got.items()}
    print("\nprose agreement (trend reading):", {n: f"{len(v)}/6 {v}" for n, v in yes.items()})
    assert yes["printed"] == ["Kp_falls_with_ey", "Ky_falls_with_epsi"]
    assert yes["transposed"] == ["Kp_falls_with_epsi", "Kpsi_falls_with_ey",
                                 "Kpsi_rises_with_epsi", "Ky_falls_with_epsi"]
    assert len(yes["prose"]) == 6
    assert [len(yes[n]) for n in fr.RULE_NAMES] == [2, 4, 6]  # as docs/model.md says


def test_prose_agreement_with_joint_reading_of_the_kp_sentence(bases):
    # Read "Kp small when both are large, large when both are small" as two statements
    # about the corners and the centre: Table 1's Kp is 3 at both, so neither reading of
    # Table 1 meets them, and the counts drop to 1 and 3.
    counts = [sum(fr.prose_agreement(bases[n], "corners").values()) for n in fr.RULE_NAMES]
    assert counts == [1, 3, 6]


# --- reference Mamdani ------------------------------------------------------------------

def test_membership_functions_partition_unity():
    x = np.linspace(-1.2, 1.2, 97)
    assert np.allclose(fr.input_memberships(x).sum(axis=-1), 1.0)
    y = np.linspace(0.0, 1.0, 101)
    assert np.allclose(fr.output_memberships(y).sum(axis=-1), 1.0)


def test_single_rule_centroids():
    # at a set peak exactly one rule fires with strength 1: the centroid of its level
    rb = fr.load_rules("printed")
    lv = fr.reference_levels(rb, 0.0, 0.0)  # (ey Z, e_psi Z) = 5/3/3
    assert lv == pytest.approx([11 / 12, 0.5, 0.5], abs=1e-9)
    lv = fr.reference_levels(rb, 1.0, 1.0)  # (PB, PB) = 1/3/3
    assert lv == pytest.approx([1 / 12, 0.5, 0.5], abs=1e-9)


def _probe_points():
    g = np.linspace(-0.93, 0.97, 5)
    pts = [(a, b) for a in g for b in g]
    rng = np.random.default_rng(7)
    pts += [tuple(p) for p in rng.uniform(-1.1, 1.1, (8, 2))]
    return pts


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_numpy_reference_matches_scikit_fuzzy_control(bases):
    pytest.importorskip("networkx")
    pytest.importorskip("skfuzzy.control")
    for name in ("printed", "prose"):
        rb = bases[name]
        pts = _probe_points()
        sk = np.array([skfuzzy_levels(rb, x, y) for x, y in pts])
        ref = fr.reference_levels(rb, [p[0] for p in pts], [p[1] for p in pts])
        err = np.abs(sk - ref).max()
        print(f"\n{name}: numpy reference vs scikit-fuzzy control, max |diff| = {err:.2e}")
        assert err < 1e-4


def test_numpy_reference_matches_scikit_fuzzy_functional_api(bases):
    fuzz = pytest.importorskip("skfuzzy")
    rb = bases["transposed"]
    u_in = np.linspace(-1, 1, 401)
    u_out = np.linspace(0, 1, 1001)
    in_mf = [fuzz.trimf(u_in, [p - 0.5, p, p + 0.5]) for p in fr.INPUT_PEAKS]
    out_mf = [fuzz.trimf(u_out, [p - 0.25, p, p + 0.25]) for p in fr.OUTPUT_PEAKS]
    for x, y in [(0.13, -0.71), (-0.4, 0.22), (0.9, 0.05), (-0.66, -0.66)]:
        mx = [fuzz.interp_membership(u_in, m, x) for m in in_mf]
        my = [fuzz.interp_membership(u_in, m, y) for m in in_mf]
        ref = fr.reference_levels(rb, x, y)
        for k, out in enumerate(fr.OUTPUTS):
            agg = np.zeros_like(u_out)
            for i in range(5):
                for j in range(5):
                    w = min(mx[i], my[j])
                    agg = np.fmax(agg, np.fmin(w, out_mf[rb.table(out)[i, j] - 1]))
            assert fuzz.defuzz(u_out, agg, "centroid") == pytest.approx(ref[k], abs=1e-4)


def test_reference_is_even_in_both_inputs(bases):
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-1, 1, (2, 400))
    for name, rb in bases.items():
        a = fr.reference_levels(rb, x, y)
        assert np.allclose(a, fr.reference_levels(rb, -x, y), atol=1e-12, rtol=0), name
        assert np.allclose(a, fr.reference_levels(rb, x, -y), atol=1e-12, rtol=0), name


def test_reference_saturates_inputs(bases):
    rb = bases["prose"]
    assert np.allclose(fr.reference_levels(rb, 3.0, -7.0), fr.reference_levels(rb, 1.0, -1.0))


# --- lookup surface ---------------------------------------------------------------------

def test_surface_matches_reference(bases):
    rng = np.random.default_rng(11)
    pts = rng.uniform(-1.05, 1.05, (4000, 2))
    worst = {}
    for name, rb in bases.items():
        ref = fr.reference_levels(rb, pts[:, 0], pts[:, 1])
        for interp, bound in (("triangles", 0.004), ("bilinear", 0.008)):
            s = fz.lookup_surface(rb, fz.DEFAULT_GRID, interp)
            got = np.array([s.levels(float(x), float(y)) for x, y in pts])
            worst[(name, interp)] = err = float(np.abs(got - ref).max())
            assert err < bound, (name, interp, err)
        # exact at the grid nodes
        s = fz.lookup_surface(rb)
        g = np.linspace(-1, 1, s.n)
        for i in (0, 7, s.n // 2, s.n - 1):
            for j in (0, 33, s.n - 1):
                assert s.levels(g[i], g[j]) == pytest.approx(
                    fr.reference_levels(rb, g[i], g[j]), abs=1e-12)
    print("\nsurface vs reference, max |error| over 4000 random points:",
          {f"{n}/{i}": round(e, 5) for (n, i), e in worst.items()})


def test_surface_is_even_in_both_inputs(bases):
    rng = np.random.default_rng(5)
    for name, rb in bases.items():
        s = fz.lookup_surface(rb)
        for x, y in rng.uniform(-1, 1, (500, 2)):
            a = s.levels(x, y)
            for b in (s.levels(-x, y), s.levels(x, -y), s.levels(-x, -y)):
                assert a == pytest.approx(b, abs=1e-12), (name, x, y)


def test_surface_outputs_within_unit_interval(bases):
    g = np.linspace(-1.3, 1.3, 131)
    for name, rb in bases.items():
        s = fz.lookup_surface(rb)
        vals = np.array([s.levels(x, y) for x in g for y in g])
        # centroid on [0, 1] of half-triangles: the extremes are 1/12 and 11/12
        assert vals.min() >= 1 / 12 - 1e-12 and vals.max() <= 11 / 12 + 1e-12, name
        assert 0.0 <= vals.min() and vals.max() <= 1.0


def test_surface_cached_per_rule_base():
    a = fz.lookup_surface(fr.load_rules("printed"))
    b = fz.lookup_surface(fr.load_rules("printed"))
    assert a is b
    assert fz.lookup_surface(fr.load_rules("prose")) is not a


def test_surface_grid_must_suit_the_interpolation():
    rb = fr.load_rules("prose")
    with pytest.raises(ValueError, match="multiple of 8"):
        fz.LookupSurface(rb, 51)
    with pytest.raises(ValueError, match="must be odd"):
        fz.LookupSurface(rb, 40, "bilinear")


# --- gain scheduler ---------------------------------------------------------------------

def test_scheduler_uses_params_rule_base_and_ranges():
    p = Params()
    g = fz.GainScheduler(p)
    assert g.rule_base.same_tables(fr.load_rules(p.fuzzy_rules))
    assert g.ey_range_m == p.fuzzy_ey_range_m
    assert g.epsi_range_rad == pytest.approx(math.radians(p.fuzzy_epsi_range_deg))
    g2 = fz.GainScheduler(p.replace(fuzzy_rules="prose"))
    assert g2.rule_base.name == "prose"
    assert fz.GainScheduler(p, rules="printed").rule_base.name == "printed"


def test_gains_are_the_affine_map_of_levels():
    p = Params(fuzzy_rules="prose", Ky_min=10.0, Ky_max=90.0, Kpsi_min=1.0, Kpsi_max=3.0,
               Kp_min=0.5, Kp_max=20.0)
    g = fz.GainScheduler(p)
    lo = (p.Ky_min, p.Kpsi_min, p.Kp_min)
    hi = (p.Ky_max, p.Kpsi_max, p.Kp_max)
    rng = np.random.default_rng(2)
    for ey, epsi in zip(rng.uniform(-0.4, 0.4, 300), rng.uniform(-1.2, 1.2, 300)):
        lv = g.levels(ey, epsi)
        k = g.gains(ey, epsi)
        for a, b, kp, kk in zip(lo, hi, lv, k):
            assert kk == pytest.approx((b - a) * kp + a, rel=1e-12, abs=1e-12)
            assert a <= kk <= b
        x, y = g.normalise(ey, epsi)
        assert lv == pytest.approx(fr.reference_levels(g.rule_base, x, y), abs=0.004)
        assert k == pytest.approx(g.reference_gains(ey, epsi), abs=0.004 * 80)


def test_gains_saturate_and_wrap():
    p = Params()
    g = fz.GainScheduler(p)
    big = math.radians(p.fuzzy_epsi_range_deg)
    assert g.gains(5.0, 0.0) == g.gains(p.fuzzy_ey_range_m, 0.0)
    assert g.gains(-0.01, 3.0) == g.gains(-0.01, big)
    assert g.gains(0.03, 0.1 + 2 * math.pi) == pytest.approx(g.gains(0.03, 0.1), abs=1e-12)
    assert g.gains(0.03, -0.1 - 4 * math.pi) == pytest.approx(g.gains(0.03, -0.1), abs=1e-12)
    assert g.gains(math.inf, -0.2) == g.gains(1.0, -0.2)
    with pytest.raises(ValueError, match="e_psi is infinite"):
        g.gains(0.0, -math.inf)


def test_nan_input_is_refused():
    g = fz.GainScheduler(Params())
    with pytest.raises(ValueError, match="ey is NaN"):
        g.gains(math.nan, 0.0)
    with pytest.raises(ValueError, match="e_psi is NaN"):
        g.levels(0.0, math.nan)


def test_prose_surface_trends():
    # The prose table in the loop: Ky grows with |ey|, Kpsi with |e_psi|, Kp is largest on track.
    g = fz.GainScheduler(Params(fuzzy_rules="prose"))
    assert g.gains(0.2, 0.0)[0] > g.gains(0.0, 0.0)[0]
    assert g.gains(0.0, 0.5)[1] > g.gains(0.0, 0.0)[1]
    assert g.gains(0.0, 0.0)[2] > g.gains(0.2, 0.5)[2]


def test_render_surfaces_writes_png(tmp_path):
    pytest.importorskip("matplotlib")
    out = render_surfaces("transposed", tmp_path / "surf.png", n=21, params=Params())
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
