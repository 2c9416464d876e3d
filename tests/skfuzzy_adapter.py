"""The FLCT rule bases as scikit-fuzzy control systems: the independent reference that the
numpy Mamdani of companion/fuzzy_reference.py is checked against (tests and bench only;
scikit-fuzzy's control API needs networkx). About tens of ms per evaluation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from companion.fuzzy_reference import (INPUT_HALF_WIDTH, INPUT_PEAKS, OUTPUT_GRID_POINTS,
                                       OUTPUT_HALF_WIDTH, OUTPUT_PEAKS, OUTPUTS, SETS, RuleBase)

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
