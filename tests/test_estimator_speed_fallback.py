"""The estimator without numba (common/jit.py): numba is an extra, not a base dependency,
so a robot installed without it runs the kernels as their plain Python and numpy forms.
Those must give the very numbers the jitted kernels give: the same runs (a gyro failing, a
UWB outlier burst with position resets and late fixes) in a subprocess where numba cannot be
imported and here, compared to the bit."""

import hashlib
import json

import pytest

from common.jit import HAVE_NUMBA
from no_numba import call_without_numba
from sitl.sensors import Fault
from test_ekf import simulate

RUNS = (("circle", (Fault("gyro_bias_step", 2.0, value=10.0),), {}),
        ("line", (Fault("uwb_outlier_burst", 1.0, 4.0, value=0.5),), {"ekf_delay_s": 0.05}))


def digests() -> list[list]:
    """Per run: a hash of every tick's error, health and horizon NEES, and of the final x, P;
    the counts."""
    out = []
    for kind, faults, est in RUNS:
        _, err, health, nees3, e = simulate(kind, seed=3, T=6.0, faults=faults, est=est)
        h = hashlib.sha256()
        for a in (err, health, nees3, e.ekf.x, e.ekf.P, e.covariance):
            h.update(a.tobytes())
        out.append([h.hexdigest(), e.stats])
    return out


@pytest.mark.process
@pytest.mark.skipif(not HAVE_NUMBA, reason="compares the jitted kernels with their Python forms")
def test_without_numba_the_same_numbers():
    plain = call_without_numba("test_estimator_speed_fallback", "digests")
    jitted = digests()
    assert plain == json.loads(json.dumps(jitted))
    stats = [s for _, s in jitted]
    assert stats[0]["gyro_failures"] == 1 and stats[1]["uwb_resets"] >= 1 and stats[1]["late"] > 0
