"""Parameters of the sensor models and the estimator: declared in the one table,
companion/params.py (groups 'sensors' and 'estimator'); this module resolves them.
"""

from __future__ import annotations

from typing import Any, Mapping

from companion.params import ESTIMATOR_SPECS, SENSOR_SPECS, SPEC_BY_NAME, Params

ALL_SPECS = SENSOR_SPECS + ESTIMATOR_SPECS


def resolve(params_like: Any = None, **overrides: Any) -> Params:
    """A Params with ``overrides`` applied on top of ``params_like`` (a Params, a flat
    mapping of parameter names, or None for the defaults). Unknown names and values out
    of range are refused, naming the parameter."""
    if params_like is None:
        base = Params()
    elif isinstance(params_like, Params):
        base = params_like
    elif isinstance(params_like, Mapping):
        base = Params(**{k: v for k, v in params_like.items() if k in SPEC_BY_NAME})
    else:
        base = Params(**{n: getattr(params_like, n) for n in SPEC_BY_NAME if hasattr(params_like, n)})
    return base.replace(**overrides) if overrides else base
