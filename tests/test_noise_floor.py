"""The lateral error shrunk inside the position estimate's noise band (companion/noise_floor.py):
hand calculations, limit cases, and FLCT and the PID on the EKF in closed loop."""

import math

import pytest

from companion.noise_floor import shrunk_lateral_error
from sitl import scenario
from sitl.runner import run

TH = math.radians(0.3)


def test_identity_without_noise_or_when_off():
    assert shrunk_lateral_error(0.004, 8.0, 0.0, TH, 3.0) == (0.004, 1.0)  # the truth: sigma 0
    assert shrunk_lateral_error(0.004, 8.0, 0.005, 0.0, 3.0) == (0.004, 1.0)  # feature off
    # slope already below theta / sigma = 1.047 rad/m: nothing to cap
    assert shrunk_lateral_error(0.004, 1.0, 0.005, TH, 3.0) == (0.004, 1.0)


def test_hand_calculation_inside_and_beyond_the_band():
    # slope 8 rad/m, sigma 5 mm, theta 0.3 deg, k 3: low = theta / (sigma slope) = 0.130900,
    # band = 15 mm
    low = TH / (0.005 * 8.0)
    assert low == pytest.approx(0.1309, abs=1e-4)
    e, d = shrunk_lateral_error(0.010, 8.0, 0.005, TH, 3.0)
    assert e == pytest.approx(0.001309, abs=1e-6) and d == pytest.approx(low)
    # one sigma of noise asks at most theta of heading: slope * e(sigma) = theta
    e1, _ = shrunk_lateral_error(0.005, 8.0, 0.005, TH, 3.0)
    assert 8.0 * e1 == pytest.approx(TH)
    # beyond the band: the band's edge plus the full slope, odd in ey
    e, d = shrunk_lateral_error(0.030, 8.0, 0.005, TH, 3.0)
    assert e == pytest.approx(low * 0.015 + 0.015) and d == 1.0
    assert shrunk_lateral_error(-0.030, 8.0, 0.005, TH, 3.0)[0] == pytest.approx(-e)


def test_continuous_and_never_steeper_than_the_law():
    prev = None
    for i in range(-400, 401):
        ey = i * 1e-4
        e, d = shrunk_lateral_error(ey, 8.0, 0.005, TH, 3.0)
        assert 0.0 < d <= 1.0
        if prev is not None:
            assert 0.0 <= e - prev <= 1e-4 + 1e-12  # monotone, slope at most 1
        prev = e


@pytest.mark.parametrize("controller", ["flct", "pid"])
def test_on_the_ekf_the_circle_holds_heading(controller):
    """Closed loop on the default sensors: with the band FLCT settles on the paper circle
    within 1 cm / 1 deg (heading tail 0.41 deg measured; 2.8 deg without it); the PID
    does not slide."""
    scn = scenario.load("paper_circle")
    p = scn.make_params().replace(controller=controller)
    m = run(scn, p, keep_series=False).metrics
    assert m["completed"] and not m["slid"] and m["min_true_margin_pa"] > 0.0
    if controller == "flct":
        assert m["converged"]
        assert m["heading_rms_tail_deg"] < 1.0 and m["lateral_rms_tail_m"] < 0.01
        off = run(scn, p.replace(noise_band="off"), keep_series=False).metrics
        assert off["heading_rms_tail_deg"] > 2.0 * m["heading_rms_tail_deg"]
