"""The SITL plant against hand calculations (docs/model.md sections 2-5).

Every expected value here is computed from the closed-form physics in the test, not
read back from the plant. Run with -s to see the measured numbers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from companion.params import Params
from sitl.plant import IOM1, IOM2, IVX, IVY, IWZ, SLIDE_DISTANCE_M, SLIP_TIME_S, Plant, seal_points

UP, SIDE, DOWN = math.pi / 2, 0.0, -math.pi / 2


def run(plant: Plant, w1: float, w2: float, seconds: float, fan: float | None = None) -> None:
    fan = plant.fan_hold_rpm if fan is None else fan
    n = int(round(seconds * plant.params.plant_rate_hz))
    plant.step(w1, w2, fan, n)


def wong(i: float, l: float, K: float) -> float:
    """F / (mu F_N) of Wong's law for a uniformly loaded track, sign form."""
    a = abs(i) * l / K
    return math.copysign(1.0 - (1.0 - math.exp(-a)) / a, i) if a > 0 else 0.0


def wong_linear(i: float, l: float, K: float, e: float) -> float:
    """F / (mu F_N) for a linear (trapezoid) load whose centre is at x = e, driving slip
    i > 0 with the belt entering at the front: n(x) = (1/l)(1 + 12 e x / l^2)."""
    f = lambda x: (1 + 12 * e * x / l**2) / l * (1 - math.exp(-i * (l / 2 - x) / K))
    return quad(f, -l / 2, l / 2)[0]


def dp_min_hand(p: Params, psi: float, n: int = 5, a_max_g: float = 0.24) -> float:
    """Section 5's conditions at gamma = 0, summed-traction form, written out by hand."""
    G, Ap, ks = p.G, p.Ap, p.k_s
    c, s = abs(math.cos(psi)), math.sin(psi)
    ma = p.m * a_max_g * p.g
    conds = [
        G / ((p.mu + p.mu_delta / ks) * Ap),  # no slip down the wall
        (2 * G * p.H * c / p.B + 6 * (n - 1) / ((n + 1) * p.l) * G * p.H * abs(s)) / Ap,  # tip
        (ma + G * s) / ((p.mu - p.mu_f - p.mu_delta / ks) * Ap),  # traction
        (ma - G * s) / ((p.mu + p.mu_f + p.mu_delta / ks) * Ap),  # braking
        G * c / ((p.mu_t + p.mu_delta_t / ks) * Ap),  # steering
    ]
    return max(conds)


# --- 0. statics and the contact law ----------------------------------------------------

def test_static_loads_match_section_2():
    p = Params()
    dp = 3000.0
    for psi in (SIDE, UP, 0.7, math.pi):
        t = Plant.steady(p, dp, psi=psi).truth()
        Fp = dp * p.Ap
        n1 = Fp / 2 - p.G * p.H * math.cos(psi) / p.B
        n2 = Fp / 2 + p.G * p.H * math.cos(psi) / p.B
        assert t.fn1_n == pytest.approx(n1, rel=1e-12)
        assert t.fn2_n == pytest.approx(n2, rel=1e-12)
        assert t.fnq_n == pytest.approx(Fp / p.k_s, rel=1e-12)
    # heading sideways (facing +X) the left track is the upper one and carries less
    t = Plant.steady(p, dp, psi=SIDE).truth()
    assert t.fn1_n < t.fn2_n
    # parked heading up, the accelerometer reads +g along x (specific force a - g)
    plant = Plant.steady(p, dp, psi=UP)
    run(plant, 0.0, 0.0, 1.0)
    t = plant.truth()
    assert t.ax_mps2 == pytest.approx(p.g, abs=1e-3) and abs(t.ay_mps2) < 1e-6


@pytest.mark.parametrize("i", [0.005, 0.03, 0.1, 0.5, -0.05, -0.3])
def test_wong_law_limit_of_many_elements(i):
    # a floor (gamma = -90 deg): no in-plane weight, so the load is uniform along the tracks
    p = Params(gamma_deg=-90.0, contact_points=200)
    plant = Plant.steady(p, 2000.0, psi=0.3)
    w = 10.0
    plant.state[IOM1] = plant.state[IOM2] = w
    plant.state[IVX] = p.r * w * (1 - i)
    plant.evaluate()
    t = plant.truth()
    for F, N in ((t.f1_n, t.fn1_n), (t.f2_n, t.fn2_n)):
        assert F == pytest.approx(p.mu * N * wong(i, p.l, p.K_shear), rel=2e-4)
    # rolling resistance opposes the belt's motion
    assert t.r1_n == pytest.approx(p.mu_f * t.fn1_n, rel=1e-4)


# --- 1. parked ------------------------------------------------------------------------

@pytest.mark.parametrize("psi", [UP, SIDE, DOWN])
def test_parked_at_safe_pressure_holds(psi):
    p = Params()
    dp = 2.0 * dp_min_hand(p, psi)
    plant = Plant.steady(p, dp, x=0.2, y=0.3, psi=psi)
    x0, y0 = plant.state[0], plant.state[1]
    run(plant, 0.0, 0.0, 10.0)
    t = plant.truth()
    moved = math.hypot(t.x_m - x0, t.y_m - y0)
    print(f"\nparked psi={math.degrees(psi):.0f} dp={dp:.0f} Pa: moved {moved * 1e3:.3f} mm, "
          f"dpsi {math.degrees(t.psi_rad - psi):.2e} deg")
    assert moved < 1e-3
    assert abs(t.psi_rad - psi) < 1e-3
    assert plant.events == {}
    assert t.dp_pa == pytest.approx(dp, rel=1e-3)  # it creeps a little through the leak field


# --- 2. sliding -------------------------------------------------------------------------

@pytest.mark.parametrize("psi", [UP, SIDE])
def test_slides_below_slip_threshold(psi):
    p = Params()
    dp_slip = p.G / ((p.mu + p.mu_delta / p.k_s) * p.Ap)
    assert dp_slip == pytest.approx(1157, abs=1)
    dp = 0.75 * dp_slip
    plant = Plant.steady(p, dp, psi=psi)
    run(plant, 0.0, 0.0, 1.5)
    t = plant.truth()
    ev = plant.events
    print(f"\nslide psi={math.degrees(psi):.0f}: Y {t.y_m:.3f} m, events {ev}")
    assert t.y_m < -0.1
    assert "slid" in ev and "tipped" not in ev and "detached" not in ev
    # sliding fast, friction is saturated: a = g - (mu Fp + mu_delta Fp / k_s) / m, with the
    # lateral coefficients when the robot slides sideways (the paper's dp_slip uses mu only)
    Fp = dp * p.Ap
    mu, mud = (p.mu, p.mu_delta) if psi == UP else (p.mu_t, p.mu_delta_t)
    a_hand = p.g - (mu * Fp + mud * Fp / p.k_s) / p.m
    # 'slid' once the slide has covered SLIDE_DISTANCE_M: 0.5 a t^2 = D, plus the few tens of
    # ms the tracks' shear takes to let go
    assert ev["slid"] == pytest.approx(math.sqrt(2.0 * SLIDE_DISTANCE_M / a_hand), abs=0.04)
    # the stopped tracks skid against the wall as the body slides: a slipping track too
    assert ev["track_slip"] == pytest.approx(SLIP_TIME_S + 0.05, abs=0.05)
    plant.step(0, 0, plant.fan_hold_rpm, 1)
    o = plant.truth()
    # wall-frame acceleration of the centre (only gravity's part is along Y)
    ay_wall = -(o.ax_mps2 * math.sin(psi) + o.ay_mps2 * math.cos(psi) - p.g)
    print(f"  sliding acceleration {ay_wall:.4f} m/s^2, hand {a_hand:.4f}")
    assert ay_wall == pytest.approx(a_hand, rel=0.01)


# --- 3. driving straight up -------------------------------------------------------------

@pytest.mark.parametrize("H", [0.0, None])
def test_driving_up_steady_slip_and_traction(H):
    p = Params() if H is None else Params(H=H)
    dp = 4000.0
    w = 5.0
    plant = Plant.steady(p, dp, psi=UP)
    run(plant, w, w, 4.0)
    t = plant.truth()
    i = 1 - t.vx_mps / (p.r * w)
    Fp = dp * p.Ap
    N = Fp / 2
    Fq = Fp / p.k_s
    # force balance along x: tracks pull weight, rolling resistance and seal drag
    need = p.G + 2 * p.mu_f * N + p.mu_delta * Fq
    e = -p.H * p.G / (2 * N)  # load centre of each track (heading up the rear is heavier)
    law = (lambda ii: wong(ii, p.l, p.K_shear)) if p.H == 0 else \
        (lambda ii: wong_linear(ii, p.l, p.K_shear, e))
    i_hand = brentq(lambda ii: 2 * p.mu * N * law(ii) - need, 1e-6, 0.99)
    print(f"\ndrive up H={p.H}: slip {i:.5f} (hand {i_hand:.5f}), F1 {t.f1_n:.3f} N, "
          f"Wong {p.mu * t.fn1_n * law(i):.3f} N, sum F {t.f1_n + t.f2_n:.3f} vs "
          f"R+seal+G {t.r1_n + t.r2_n - t.seal_fx_n + p.G:.3f} N (hand {need:.3f})")
    assert t.fn1_n == pytest.approx(N, rel=1e-9) and t.fn2_n == pytest.approx(N, rel=1e-9)
    assert t.f1_n == pytest.approx(t.f2_n, rel=1e-9)
    assert t.f1_n == pytest.approx(p.mu * t.fn1_n * law(i), rel=0.01)
    assert t.f1_n + t.f2_n == pytest.approx(t.r1_n + t.r2_n - t.seal_fx_n + p.G, rel=1e-4)
    assert t.f1_n + t.f2_n == pytest.approx(need, rel=0.01)
    assert i == pytest.approx(i_hand, rel=0.02)
    assert t.sat1 < 1.0 and plant.events == {}


# --- 4. turning in place on a floor --------------------------------------------------------

def seal_yaw_moment_hand(p: Params, Fq: float) -> float:
    """Coulomb seal ring turning about its centre: M = (Fq / P) ∮ (mu_dt x^2 + mu_d y^2)/rho ds
    over the centre line of the edge (continuous integral, not the plant's elements)."""
    a, b = (p.l1 + p.d) / 2, (p.l2 + p.d) / 2
    P = 4 * (a + b)
    f = lambda x, y: (p.mu_delta_t * x * x + p.mu_delta * y * y) / math.hypot(x, y)
    sides = 2 * quad(lambda y: f(a, y), -b, b)[0] + 2 * quad(lambda x: f(x, b), -a, a)[0]
    return Fq / P * sides


def track_yaw_moment_hand(p: Params, N: float, y: float, omega: float, vx: float, vy: float,
                          wz: float) -> float:
    """Yaw moment of one uniformly loaded track's lateral friction, the 2-D shear law of
    the plant integrated continuously (scipy): j = |s| d / V, f = -n (1 - e^(-j/K)) mu_t s_y/|s|."""
    u = p.r * omega

    def fy(x):
        sx, sy = vx - y * wz - u, vy + x * wz
        s = math.hypot(sx, sy)
        d = p.l / 2 - x if omega >= 0 else p.l / 2 + x
        j = s * d / abs(u)
        return -(N / p.l) * p.mu_t * (1 - math.exp(-j / p.K_shear)) * sy / s if s > 0 else 0.0

    return quad(lambda x: x * fy(x), -p.l / 2, p.l / 2, points=[0.0], limit=200)[0]


def turn_in_place(p: Params, dp: float, w: float):
    plant = Plant.steady(p, dp, psi=0.4)
    run(plant, -w, w, 3.0)
    t = plant.truth()
    Fp = dp * p.Ap
    N = (Fp + p.G) / 2  # floor: the weight presses the tracks, equally (no in-plane weight)
    assert t.fn1_n == pytest.approx(N, rel=1e-9) and t.fn2_n == pytest.approx(N, rel=1e-9)
    assert t.psi_dot_rps > 0.3 and abs(t.vx_mps) < 1e-6 and abs(t.vy_mps) < 1e-6  # s0 = 0
    Mr_hand = p.mu_t * 2 * N * (p.l**2 / 4 - 0.0**2) / p.l  # paper's M_r with s0 = 0
    Ms_hand = seal_yaw_moment_hand(p, Fp / p.k_s)
    M_drive = p.B / 2 * (t.f2_n - t.r2_n - t.f1_n + t.r1_n)
    M_lat = -(t.mz_lat1_nm + t.mz_lat2_nm)
    return t, N, Mr_hand, Ms_hand, M_drive, M_lat


def test_turning_in_place_coulomb_limit():
    """With a stiff shear law (K small) and longitudinal grip far above lateral (little
    longitudinal slip), the plant's turning resistance is the paper's Coulomb M_r."""
    p = Params(gamma_deg=-90.0, mu=2.0, mu_t=0.2, K_shear=0.001)
    t, N, Mr_hand, Ms_hand, M_drive, M_lat = turn_in_place(p, 1500.0, 6.0)
    print(f"\nturn (Coulomb limit): yaw rate {t.psi_dot_rps:.4f} rad/s; M_r plant {M_lat:.4f} "
          f"hand {Mr_hand:.4f}; seal {-t.seal_mz_nm:.4f} hand {Ms_hand:.4f}; drive "
          f"{M_drive:.4f} vs {Mr_hand + Ms_hand:.4f} N m")
    assert M_lat == pytest.approx(Mr_hand, rel=0.01)
    assert -t.seal_mz_nm == pytest.approx(Ms_hand, rel=0.01)
    assert M_drive == pytest.approx(Mr_hand + Ms_hand, rel=0.01)


def test_turning_in_place_default_wall():
    """Table 2 values. Read isotropically (K_shear_lat = K_shear, Wong's 2-D theory), shear
    build-up near the centre and the longitudinal slip the tracks need to drive the turn
    (the friction is along the slip) make the lateral resistance ~16 % smaller than the
    Coulomb M_r, and the plant matches the continuous 2-D law. With the default near-Coulomb
    lateral modulus the plant comes within ~6 % of the paper's Coulomb M_r."""
    p_iso = Params(gamma_deg=-90.0, K_shear_lat=0.01)
    t, N, Mr_hand, Ms_hand, M_drive, M_lat = turn_in_place(p_iso, 1500.0, 6.0)
    M2 = sum(track_yaw_moment_hand(p_iso, N, y, w, t.vx_mps, t.vy_mps, t.psi_dot_rps)
             for y, w in ((p_iso.B / 2, t.omega1_rps), (-p_iso.B / 2, t.omega2_rps)))
    print(f"\nturn (Table 2, isotropic K): yaw rate {t.psi_dot_rps:.4f} rad/s; M_r plant {M_lat:.4f}, "
          f"2-D law {-M2:.4f}, Coulomb {Mr_hand:.4f} (ratio {M_lat / Mr_hand:.3f}); seal "
          f"{-t.seal_mz_nm:.4f} hand {Ms_hand:.4f}; drive {M_drive:.4f} N m")
    assert M_lat == pytest.approx(-M2, rel=0.01)
    assert 0.75 < M_lat / Mr_hand < 0.95
    assert -t.seal_mz_nm == pytest.approx(Ms_hand, rel=0.01)
    # steady yaw: the driving moment balances track and seal resistance
    assert M_drive == pytest.approx(-(t.mz_lat1_nm + t.mz_lat2_nm + t.seal_mz_nm), rel=1e-4)

    t, N, Mr_hand, Ms_hand, M_drive, M_lat = turn_in_place(Params(gamma_deg=-90.0), 1500.0, 6.0)
    print(f"turn (default K_shear_lat): M_r plant {M_lat:.4f}, Coulomb {Mr_hand:.4f} "
          f"(ratio {M_lat / Mr_hand:.3f})")
    assert 0.9 < M_lat / Mr_hand < 1.0
    assert M_drive == pytest.approx(-(t.mz_lat1_nm + t.mz_lat2_nm + t.seal_mz_nm), rel=1e-4)


# --- 5. tipping and detaching -------------------------------------------------------------

def test_tips_sideways_upper_track_lifts():
    p = Params()
    dp_tip = 2 * p.G * p.H / (p.B * p.Ap)  # F_N1 = 0 heading sideways
    plant = Plant.steady(p, 0.7 * dp_tip, psi=SIDE)
    t = plant.truth()
    assert t.fn1_n == 0.0 and t.fn2_n > 0.0
    assert plant.events == {"tipped": 0.0}
    # just above the threshold: nothing tips
    plant = Plant.steady(p, 1.05 * dp_tip, psi=SIDE)
    assert "tipped" not in plant.events


def test_pitches_over_heading_up():
    p = Params()
    dp_pitch = 2 * p.H * p.G / (p.l * p.Ap)  # load centre at the rear end: Fp = 2 H G / l
    assert "tipped" in Plant.steady(p, 0.9 * dp_pitch, psi=UP).events
    assert "tipped" not in Plant.steady(p, 1.1 * dp_pitch, psi=UP).events


def test_detaches_from_ceiling():
    p = Params(gamma_deg=90.0)
    dp_det = p.G / p.Ap
    plant = Plant.steady(p, 0.9 * dp_det, psi=UP)
    run(plant, 0, 0, 0.1)
    assert "detached" in plant.events and plant.events["detached"] == 0.0
    plant = Plant.steady(p, 1.1 * dp_det, psi=UP)
    run(plant, 0, 0, 1.0)
    assert plant.events == {}
    # driving there the seal drag (mu_delta Fp / k_s ~ 3 N) exceeds the tracks' grip
    # (mu (Fp - G) ~ 1.5 N): the tracks spin, the robot does not follow
    run(plant, 2, 2, 1.0)
    assert "track_slip" in plant.events and "slid" not in plant.events  # spinning in place
    assert abs(plant.state[IVX]) < 0.01


# --- 6. integration -----------------------------------------------------------------------

def test_dt_convergence_driving():
    """Halving dt changes a 5 s driving trajectory (a curve across a vertical wall with a
    speed change) by less than 1 mm."""
    ends = []
    for rate in (1000.0, 2000.0):
        p = Params(plant_rate_hz=rate)
        plant = Plant.steady(p, 3300.0, psi=SIDE)
        run(plant, 4.0, 6.0, 2.5)
        run(plant, 8.0, 7.0, 2.5)
        t = plant.truth()
        ends.append((t.x_m, t.y_m, t.psi_rad))
    d = math.hypot(ends[0][0] - ends[1][0], ends[0][1] - ends[1][1])
    print(f"\ndt convergence: end ({ends[0][0]:.4f}, {ends[0][1]:.4f}) m, diff {d * 1e3:.4f} mm, "
          f"dpsi {math.degrees(ends[0][2] - ends[1][2]):.2e} deg")
    assert math.hypot(ends[0][0], ends[0][1]) > 0.5
    assert d < 1e-3


def test_actuator_limits():
    p = Params()
    plant = Plant.steady(p, 3000.0, psi=UP)
    plant.step(100.0, -100.0, 1e6, 1)
    # acceleration limited on the first step
    assert plant.state[IOM1] == pytest.approx(p.motor_alpha_max_rps2 / p.plant_rate_hz)
    run(plant, 100.0, -100.0, 2.0, fan=1e6)
    t = plant.truth()
    assert t.omega1_rps == pytest.approx(p.motor_omega_max_rps, rel=1e-6)
    assert t.omega2_rps == pytest.approx(-p.motor_omega_max_rps, rel=1e-6)
    assert t.fan_rpm == pytest.approx(p.fan_max_rpm, rel=1e-3)
    assert plant.state[IVY] == plant.state[IVY] and plant.state[IWZ] == plant.state[IWZ]


@pytest.mark.parametrize("gamma_deg", [-90.0, 0.0])
def test_no_chatter_under_random_commands(gamma_deg):
    """Random sprocket steps from rest: the body acceleration stays of the order the motors
    allow (alpha_max r ~ 1.1 m/s^2 plus turning), with no step-to-step friction chatter."""
    p = Params(gamma_deg=gamma_deg)
    rng = np.random.default_rng(1)
    plant = Plant.steady(p, 3500.0, psi=1.0)
    g_in_plane = p.g * math.cos(p.gamma)
    worst = 0.0
    for k in range(500):
        if k % 50 == 0:
            w1, w2 = rng.uniform(-15, 15, 2)
        for _ in range(10):
            plant.step(w1, w2, plant.fan_hold_rpm, 1)
            t = plant.truth()
            # remove gravity from the specific force: kinematic acceleration
            ax = t.ax_mps2 - g_in_plane * math.sin(t.psi_rad)
            ay = t.ay_mps2 - g_in_plane * math.cos(t.psi_rad)
            worst = max(worst, math.hypot(ax, ay))
    print(f"\nrandom commands gamma={gamma_deg}: max |a| {worst:.3f} m/s^2, events {plant.events}")
    assert worst < 3.0
    assert all(math.isfinite(v) for v in plant.state)


def test_cached_kernel_matches_its_source():
    """numba's disk cache keys _kernel on sitl/plant_kernel.py alone, yet _kernel inlines
    code and constants of sitl/plant_contact.py and sitl/plant_layout.py: after a change
    there, a kernel loaded from the cache would still run the old code. Its Python source,
    run here, calls the helpers compiled from the files as they are; both must agree to
    rounding (fastmath reorders the compiled sums)."""
    from sitl import plant_kernel

    p = Params(gamma_deg=20.0, H=0.2)
    compiled, source = (Plant.steady(p, 1500.0, psi=0.7) for _ in range(2))
    args = (6.0, -3.0, 1.1 * compiled.fan_hold_rpm, 300)
    compiled.step(*args)
    plant_kernel._kernel.py_func(source.state, source._aux, source._out, source._pv,
                                 source._xt, source._seal, *args, source.dt_s)
    hint = ("the cached kernel disagrees with its source: delete "
            "sitl/__pycache__/plant_kernel.*.nbi and .nbc")
    np.testing.assert_allclose(source.state, compiled.state, rtol=1e-9, atol=1e-12, err_msg=hint)
    np.testing.assert_allclose(source.out, compiled.out, rtol=1e-7, atol=1e-9, err_msg=hint)
    assert source.events == compiled.events, hint


@pytest.mark.parametrize("psi", [UP, SIDE])
def test_fan_failed_on_a_vertical_wall_detaches_and_falls_no_faster_than_free_fall(psi):
    """Issue 12: with the fan off the chamber empties; the robot slides, then the wall no
    longer carries it ('detached' below DETACH_LOAD_FRAC of its weight) and it falls as a
    free body: its speed never exceeds g t."""
    from sitl.plant import DETACH_LOAD_FRAC

    p = Params()
    plant = Plant.steady(p, 2.0 * 2200.0, psi=psi)
    sub = int(p.plant_rate_hz / 100)
    vmax_excess = 0.0
    for k in range(500):  # 5 s at 100 Hz, fan commanded off
        plant.step(0.0, 0.0, 0.0, sub)
        tr = plant.truth()
        vmax_excess = max(vmax_excess, math.hypot(tr.vx_mps, tr.vy_mps) - p.g * tr.t_s)
    ev = plant.events
    assert "detached" in ev and ev["detached"] < 2.0, ev
    assert "slid" in ev and ev["slid"] < ev["detached"]
    assert vmax_excess < 0.05
    # detached: the normal load is below the declared share of the weight
    assert plant.truth().dp_pa * p.Ap < DETACH_LOAD_FRAC * p.G


def test_a_spinning_track_does_not_end_a_run():
    from sitl import scenario
    from sitl.runner import run as fly

    s = scenario.load("paper_straight")
    # a seal five times as draggy as believed: the tracks spin first (4.8 s), the body slides
    # later (5.7 s); the run went on past the spinning track and ended at the slide
    m = fly(s, s.make_params().replace(estimator="truth"), keep_series=False,
            plant={"mu_delta": 1.5}).metrics
    assert m["track_slip"] and m["slid"] and not m["completed"]
    assert m["track_slip_t_s"] + 0.5 < m["slid_t_s"]
