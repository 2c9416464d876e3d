"""The grip boost (companion/grip_boost.py): the set-point raised when the tracks slip, and
the suction loop's bumpless return from a full-suction override (companion/suction.py)."""

import math

import pytest

from common.messages import Health, StateEstimate
from companion.grip_boost import GripBoost
from companion.model import RobotModel
from companion.params import Params
from companion.suction import SuctionController
from sitl import scenario
from sitl.plant import Plant
from sitl.runner import run


def _est(t, slip=0.0, vy=0.0, health=Health.OK):
    return StateEstimate(t, 0.0, 0.0, 0.0, 0.1, 0.0, health, slip_excess=slip, vy_excess_mps=vy)


def _feed(g, t0, n, ey_m=None, **kw):
    """n control periods of 10 ms from t0; ey_m: the lateral error to a followed path."""
    for k in range(n):
        g.update(t0 + k * 0.01, _est(t0 + k * 0.01, **kw), ey_m)
    return t0 + n * 0.01


def test_boost_rises_with_slip_beyond_its_reference_and_never_falls():
    p = Params()
    g = GripBoost(p)
    t = _feed(g, 0.0, 500, slip=0.09, vy=0.009)  # below both references: nothing
    assert g.boost == 1.0
    t = _feed(g, t, 1000, slip=0.2)  # 10 s at 0.1 beyond the reference: 1 + 5 x 0.1
    assert g.boost == pytest.approx(1.5, abs=1e-3)
    _feed(g, t, 1000)  # the slip gone: the boost is kept
    assert g.boost == pytest.approx(1.5, abs=1e-3)
    g2 = GripBoost(p)
    _feed(g2, 0.0, 1000, vy=-0.014)  # sideways, either sign: 1 + 50 x 0.004
    assert g2.boost == pytest.approx(1.2, abs=1e-3)
    g3 = GripBoost(p)
    _feed(g3, 0.0, 1000, slip=5.0, vy=1.0)
    assert g3.boost == p.grip_boost_max


def test_boost_ignores_a_degraded_estimate_and_can_be_off():
    g = GripBoost(Params())
    _feed(g, 0.0, 1000, slip=1.0, health=Health.DEGRADED)
    assert g.boost == 1.0
    g = GripBoost(Params().replace(grip_boost="off"))
    _feed(g, 0.0, 1000, slip=1.0)
    assert g.boost == 1.0


def test_setpoint_is_the_rule_times_the_boost_and_dp_min_is_not():
    p = Params()
    sc = SuctionController(p)
    sp0, dmin0 = sc.setpoint(math.pi / 2)
    _feed(sc.grip, 0.0, 1000, slip=0.2)
    sp1, dmin1 = sc.setpoint(math.pi / 2)
    assert sp1 == pytest.approx(1.5 * sp0, rel=1e-3) and dmin1 == dmin0
    assert dmin0 == pytest.approx(RobotModel(p).dp_min(math.pi / 2))


def test_no_ground_station_can_set_the_boost():
    from common.params import spec
    for name in ("grip_boost", "grip_slip_ref", "grip_vy_ref_mps", "grip_boost_max", "grip_tau_s"):
        assert spec(name).config_only, name


def _hold_override_release(sent: bool):
    """The fan loop on the plant: held at the set-point, 4 s overridden at fan_max_rpm (the
    full-suction failsafe), then released; the lowest dp after the release."""
    p = Params()
    psi = math.pi / 2
    sc = SuctionController(p)
    plant = Plant.steady(p, sc.setpoint(psi)[0], psi=psi)
    low = math.inf
    for k in range(900):
        tr = plant.truth()
        cmd = sc.update(tr.t_s, psi, tr.dp_pa)
        n = p.fan_max_rpm if 200 <= k < 600 else cmd.fan_rpm
        if sent:
            sc.sent(n)
        plant.step(0.0, 0.0, n, 10)
        if k >= 600:
            low = min(low, tr.dp_pa)
    return low, cmd.setpoint_pa, RobotModel(p).dp_min(psi)


def test_release_from_full_suction_does_not_drop_the_pressure():
    low, sp, dp_min = _hold_override_release(sent=True)
    assert low > 0.9 * sp > dp_min
    # what it guards against: the loop, run but overridden, had ramped its own command down
    # against the override's pressure, and on release the fan fell to it
    low_unaware, _, _ = _hold_override_release(sent=False)
    assert low_unaware < dp_min


def test_closed_loop_a_heavy_robot_on_a_slippery_wall_holds_with_the_boost():
    """The robustness campaign's run 305dbc4b: m x1.30, mu x0.81, mu_t x0.80 of the belief, on
    the EKF: at Ks = 2 alone it slides sideways down the wall."""
    s = scenario.load("exp_straight_006")
    p = s.make_params().replace(seed=117997595)
    plant = {"m": 3.54766, "mu": 0.461405, "mu_t": 0.309856, "K_shear": 0.0123407,
             "fan_k_pa_per_rpm2": 6.65095e-06, "leak_amp": 0.111588}
    off = run(s, p.replace(grip_boost="off"), keep_series=False, plant=plant).metrics
    on = run(s, p, keep_series=False, plant=plant).metrics
    assert off["slid"]
    assert not on["slid"] and on["completed"] and on["min_true_margin_pa"] > 0
    assert on["lateral_rms_tail_m"] < 0.01 and on["heading_rms_tail_deg"] < 1.0


def test_a_parameter_change_keeps_the_boost_the_learnt_sideslip_and_the_fans_ramp():
    """Companion.params_changed rebuilds the core: the new one goes on from the old one."""
    from sitl.companion_sim import build_companion
    app = build_companion(Params())
    app.core.suction.grip.boost = 1.5  # as the tracks' slip had raised it
    for _ in range(300):
        r = app.tick()
    app.core.drivable.adapt.k_turn, app.core.drivable.adapt.k_crab = 1.3, 0.7
    before, sp_before = r.fan_rpm, r.fan.setpoint_pa
    app.params_changed(app.params.replace(man_speed_mps=0.05))  # any parameter a station may set
    r = app.tick()
    assert app.core.suction.grip.boost == 1.5
    assert r.fan.setpoint_pa == pytest.approx(sp_before, rel=0.02)
    assert abs(r.fan_rpm - before) <= app.params.fan_rate_limit_rpm_s / app.params.ctrl_rate_hz + 1e-6
    assert (app.core.drivable.adapt.k_turn, app.core.drivable.adapt.k_crab) == (1.3, 0.7)


def test_the_first_tick_ramps_from_the_fan_command_start_up_left():
    """Start-up (robot_devices.wait_ready) writes the fan before the companion exists: the
    suction loop's ramp starts there, not at its own first output."""
    from types import SimpleNamespace
    from companion.core import ControlCore
    p = Params()
    psi = math.pi / 2
    core = ControlCore.on(p, SimpleNamespace(fan_rpm_sent=p.fan_max_rpm))
    est = StateEstimate(0.0, 0.0, 0.0, psi, 0.0, 0.0)
    r = core.step(0.0, est, 8100.0, None)  # the chamber at full suction's pressure
    assert r.fan_rpm >= p.fan_max_rpm - p.fan_rate_limit_rpm_s / p.ctrl_rate_hz - 1e-6
    unseeded = ControlCore.on(p, SimpleNamespace()).step(0.0, est, 8100.0, None)
    assert unseeded.fan_rpm < 0.8 * p.fan_max_rpm  # what it guards against: a one-tick drop



def _drive(g, t0, seconds, ey_m=0.0, **kw):
    return _feed(g, t0, int(round(seconds * 100)), ey_m, **kw)


def test_start_up_floor_holds_until_converged_then_ramps_down():
    p = Params().replace(grip_start_boost=1.5, grip_start_window_m=0.02, grip_start_settle_s=1.0,
                         grip_start_ramp_s=2.0)
    g = GripBoost(p)
    assert g.factor == 1.0  # no path yet: nothing to start
    g.start()
    assert g.factor == 1.5  # raised before the first metre, for the start-up turn
    t = _drive(g, 0.0, 10.0, ey_m=None)  # parked, no path followed: the floor stays
    t = _drive(g, t, 20.0, ey_m=0.10)  # converging: 10 cm off the path
    assert g.factor == 1.5
    t = _drive(g, t, 0.5, ey_m=0.01)
    t = _drive(g, t, 0.6, ey_m=0.03)  # crossed the path, not settled on it: the clock restarts
    t = _drive(g, t, 1.0, ey_m=0.01)
    assert g.factor == 1.5
    t = _drive(g, t, 1.0, ey_m=0.01)  # within 2 cm for 1 s, then half the 2 s ramp
    assert g.factor == pytest.approx(1.25, abs=0.01)
    t = _drive(g, t, 1.1, ey_m=0.01)
    assert g.factor == 1.0 and g.boost == 1.0  # the floor was never evidence: nothing learnt
    g.start()  # a new path: its start-up turn gets the floor again
    assert g.factor == 1.5


def test_start_up_floor_yields_to_a_higher_learnt_boost_and_to_off():
    p = Params().replace(grip_start_boost=1.2)
    g = GripBoost(p)
    g.start()
    _feed(g, 0.0, 1000, slip=0.3)
    assert g.boost == p.grip_boost_max and g.factor == g.boost
    g = GripBoost(p.replace(grip_boost="off"))
    g.start()
    assert g.factor == 1.0
    g = GripBoost(p.replace(grip_start_boost=1.0))
    g.start()
    assert g.factor == 1.0


def test_slip_under_the_floor_counts_as_slip_at_the_learnt_pressure():
    """At 1.5x the pressure a slip of 0.1 is what 0.1 x 1.5 / b would be at the boost b (i ~
    F / (mu N)): b = 1 + 5 (0.15 / b - 0.1), b^2 - 0.5 b - 0.75 = 0, b = 1.151."""
    p = Params()
    g = GripBoost(p)
    g.start()
    _drive(g, 0.0, 10.0, ey_m=0.10, slip=0.10)
    assert g.boost == pytest.approx((0.5 + math.sqrt(0.25 + 3.0)) / 2.0, abs=1e-3)
    g = GripBoost(p)  # without the floor the same slip is at the reference: no boost
    _drive(g, 0.0, 10.0, ey_m=0.10, slip=0.10)
    assert g.boost == 1.0


def test_creeping_off_the_path_once_converged_raises_the_boost():
    p = Params()
    g = GripBoost(p)
    g.start()
    t = _drive(g, 0.0, 5.0, ey_m=0.20)  # the start-up offset is not evidence
    assert g.boost == 1.0
    t = _drive(g, t, 4.0, ey_m=0.005)  # converged: the floor comes down
    assert g.factor == 1.0
    _drive(g, t, 10.0, ey_m=-0.035)  # then 3.5 cm off, either side
    want = 1.0 + p.grip_creep_gain * (0.035 - p.grip_creep_ref_m)
    assert g.boost == pytest.approx(want, abs=1e-3)
    g = GripBoost(p.replace(grip_start_boost=1.0))  # no floor: the creep is evidence all the same
    g.start()
    t = _drive(g, 0.0, 2.0, ey_m=0.005)
    _drive(g, t, 10.0, ey_m=0.035)
    assert g.boost == pytest.approx(want, abs=1e-3)


def test_start_up_floor_scales_the_setpoint_from_the_core_prepare():
    from common.params import spec
    from companion.core import ControlCore
    p = Params()
    core = ControlCore(p)
    sp0, _ = core.suction.setpoint(math.pi / 2)
    core.prepare(scenario.load("paper_straight").trajectory)
    sp1, _ = core.suction.setpoint(math.pi / 2)
    assert sp1 == pytest.approx(p.grip_start_boost * sp0, rel=1e-9)
    for name in ("grip_start_boost", "grip_start_window_m", "grip_start_settle_s",
                 "grip_start_ramp_s", "grip_creep_ref_m", "grip_creep_gain"):
        assert spec(name).config_only, name


def test_the_boost_rising_is_told_in_steps_and_at_its_cap():
    p = Params()
    g = GripBoost(p)
    said = []
    g.say = said.append
    t = _feed(g, 0.0, 500, slip=0.09)  # below the reference: nothing to tell
    assert said == []
    t = _feed(g, t, 1000, slip=0.3)  # toward 1 + 5 x 0.2, capped at 1.5, passing 1.1, 1.2, ...
    boosts = [float(s.split("boost ")[1].split("x")[0]) for s in said]
    assert boosts[0] == pytest.approx(1.1, abs=0.01)
    assert all(b2 - b1 >= 0.1 - 0.01 for b1, b2 in zip(boosts[:-1], boosts[1:-1]))  # (2 decimals)
    assert boosts[-1] == p.grip_boost_max and "tracks slip" in said[-1]
    n = len(said)
    _feed(g, t, 1000, slip=0.4)  # at the cap: said once, not every period
    assert len(said) == n


def test_a_companion_tells_the_ground_station_and_the_log_when_suction_is_raised():
    from companion.app import Companion
    from companion.mavlink.params_protocol import ParamStore
    from sitl.companion_sim import SimHardware
    p = Params()
    app = Companion(ParamStore(p, None), SimHardware(p, 1.0, 1.0, 0.0), None)
    texts = []
    app.vehicle.statustext = lambda severity, text: texts.append((severity, text))
    app.params_changed(p.replace(man_speed_mps=0.05))  # a rebuilt core keeps the boost and its voice
    _feed(app.core.suction.grip, 0.0, 300, slip=0.2)
    assert texts and texts[0][0] == 4 and texts[0][1].startswith("suction raised: grip boost 1.1")
    assert any(lvl == "warning" and text == texts[0][1] for _, lvl, text in app.events)
