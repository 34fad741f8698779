"""Vehicle longitudinal dynamics: checked against closed-form kinematics (derived here,
not taken from plant code), seed Eq. 2.1, and the seed's braking tables 5.1-5.4."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from plant.vehicle import (BRAKING_TESTS_CSV, COMPACT_CAR, G_MPS2, OBSTACLE, PressureFrictionModel, Scene,
                           Vehicle, VehicleParams, fit_braking_tests)

KMH = 1 / 3.6
NO_RES = VehicleParams(mass_kg=1400.0, drag_area_m2=0.62, rolling_resistance=0.012, resistances=False)


def stop_distance(v0, a, tau, td):
    """Independent derivation: dead time t_d at v0; ramp a(t) = a t/tau gives
    v(tau) = v0 - a tau/2 and s_ramp = v0 tau - a tau^2/6; then v(tau)^2/(2a)."""
    v1 = v0 - a * tau / 2
    assert v1 > 0
    return v0 * td + (v0 * tau - a * tau ** 2 / 6) + v1 ** 2 / (2 * a)


def run_stop(v_kmh, a, tau=0.0, td=0.0, params=NO_RES, mu=1.2):
    ego = Vehicle(v_kmh, params=params, mu=mu)
    ego.brake(0.0, a, ramp_s=tau, dead_s=td)
    sc = Scene(ego)
    t_stop = sc.run_until_standstill()
    return sc, t_stop


@pytest.mark.parametrize("v_kmh,a", [(50, 9.0), (100, 8.0), (130, 6.0)])
def test_constant_deceleration_is_v2_over_2a(v_kmh, a):
    sc, t_stop = run_stop(v_kmh, a)
    v0 = v_kmh * KMH
    assert sc.state_at().ego.position_m == pytest.approx(v0 ** 2 / (2 * a), rel=1e-9)
    assert t_stop == pytest.approx(v0 / a, rel=1e-9)


@settings(max_examples=25, deadline=None)
@given(v_kmh=st.floats(30, 150), a=st.floats(3.0, 10.0), tau=st.floats(0.0, 0.5), td=st.floats(0.0, 0.2))
def test_build_up_and_dead_time_against_closed_form(v_kmh, a, tau, td):
    sc, t_stop = run_stop(v_kmh, a, tau, td)
    v0 = v_kmh * KMH
    assert sc.state_at().ego.position_m == pytest.approx(stop_distance(v0, a, tau, td), rel=1e-8, abs=1e-8)
    # stop time: t_d + tau + v(tau)/a
    assert t_stop == pytest.approx(td + tau + (v0 - a * tau / 2) / a, rel=1e-8)


def test_build_up_costs_about_half_the_ramp():
    """scenarios.md: a linear build-up over tau_s costs about tau_s/2 of braking time."""
    v0, a, tau = 80 * KMH, 9.0, 0.3
    sc0, _ = run_stop(80, a)
    sc1, _ = run_stop(80, a, tau)
    extra = sc1.state_at().ego.position_m - sc0.state_at().ego.position_m
    assert extra == pytest.approx(v0 * tau / 2 - a * tau ** 2 / 24, rel=1e-8)


def test_state_is_queryable_in_the_past_and_matches_kinematics():
    v0, a, tau = 100 * KMH, 8.0, 0.25
    ego = Vehicle(100, params=NO_RES)
    ego.brake(0.1, a, ramp_s=tau)
    sc = Scene(ego)
    for _ in range(300):
        sc.step(0.01)
    for t in (0.05, 0.2, 0.35, 1.0, 2.5):
        s = sc.state_at(t)
        if t < 0.1:
            x, v, acc = v0 * t, v0, 0.0
        elif t < 0.1 + tau:
            u = t - 0.1
            x = v0 * 0.1 + v0 * u - a * u ** 3 / (6 * tau)
            v, acc = v0 - a * u ** 2 / (2 * tau), -a * u / tau
        else:
            u = t - 0.1 - tau
            v1 = v0 - a * tau / 2
            x = v0 * 0.1 + v0 * tau - a * tau ** 2 / 6 + v1 * u - a * u ** 2 / 2
            v, acc = v1 - a * u, -a
        assert s.ego.position_m == pytest.approx(x, rel=1e-8)
        assert s.ego.speed_mps == pytest.approx(v, rel=1e-8)
        assert s.ego.accel_mps2 == pytest.approx(acc, rel=1e-8, abs=1e-9)
    with pytest.raises(ValueError):
        sc.state_at(sc.t_s + 0.1)
    with pytest.raises(ValueError):
        ego.brake_demand.add(type(ego.brake_demand.commands[0])(0.0, 5.0, 0.1))  # out of order


def test_friction_cap():
    mu = 0.8
    sc, _ = run_stop(100, 12.0, mu=mu)      # asks for more than the road gives
    v0 = 100 * KMH
    assert sc.state_at().ego.position_m == pytest.approx(v0 ** 2 / (2 * mu * G_MPS2), rel=1e-9)
    assert sc.state_at(1.0).ego.accel_mps2 == pytest.approx(-mu * G_MPS2, rel=1e-12)


def test_eq_2_1_maximum_deceleration_terms():
    """Seed Eq. 2.1: x'' = mu g + mu F_aero/m + F_delay/m (F_aero: downforce; F_delay: drag
    and rolling resistance)."""
    p = VehicleParams(mass_kg=1500.0, drag_area_m2=0.7, rolling_resistance=0.013, downforce_area_m2=0.2,
                      air_density_kgpm3=1.2)
    mu, v = 0.9, 30.0
    ego = Vehicle(v * 3.6, params=p, mu=mu)
    ego.brake(0.0, 50.0)                     # far above the limit
    f_aero = 0.5 * 1.2 * 0.2 * v ** 2
    f_delay = 0.5 * 1.2 * 0.7 * v ** 2 + 0.013 * 1500.0 * G_MPS2
    expected = mu * G_MPS2 + mu * f_aero / 1500.0 + f_delay / 1500.0
    assert -ego.accel_mps2(0.0, v) == pytest.approx(expected, rel=1e-12)


def test_coast_down_lengthens_as_eq_2_1_says():
    """Coasting (no propulsion, no brake): dv/dt = -(c v^2 + r), c = rho cwA/(2m), r = f_R g;
    stop distance ln(1 + c v0^2/r)/(2c), stop time atan(v0 sqrt(c/r))/sqrt(c r)."""
    p = COMPACT_CAR
    ego = Vehicle(100, params=p, hold_speed=False)
    sc = Scene(ego)
    t_stop = sc.run_until_standstill(t_max_s=2000.0)
    c = p.air_density_kgpm3 * p.drag_area_m2 / (2 * p.mass_kg)
    r = p.rolling_resistance * G_MPS2
    v0 = 100 * KMH
    assert sc.state_at().ego.position_m == pytest.approx(math.log(1 + c * v0 ** 2 / r) / (2 * c), rel=1e-7)
    assert t_stop == pytest.approx(math.atan(v0 * math.sqrt(c / r)) / math.sqrt(c * r), rel=1e-7)
    # drag only (no rolling resistance) is a 1/(1 + c v0 t) law
    p2 = VehicleParams(mass_kg=1400.0, drag_area_m2=0.62, rolling_resistance=0.0)
    ego2 = Vehicle(100, params=p2, hold_speed=False)
    sc2 = Scene(ego2)
    sc2.advance_to(30.0)
    c2 = p2.air_density_kgpm3 * 0.62 / (2 * 1400.0)
    assert sc2.state_at(30.0).ego.speed_mps == pytest.approx(v0 / (1 + c2 * v0 * 30.0), rel=1e-8)
    assert sc2.state_at(30.0).ego.position_m == pytest.approx(math.log(1 + c2 * v0 * 30.0) / c2, rel=1e-8)


def test_resistances_shorten_a_stop_and_can_be_switched_off():
    """With brake deceleration a and resistances: ln(1 + c v0^2/(a + r))/(2c) < v0^2/(2a)."""
    a, v0 = 8.0, 100 * KMH
    with_res, _ = run_stop(100, a, params=COMPACT_CAR)
    without, _ = run_stop(100, a, params=NO_RES)
    p = COMPACT_CAR
    c = p.air_density_kgpm3 * p.drag_area_m2 / (2 * p.mass_kg)
    r = p.rolling_resistance * G_MPS2
    assert with_res.state_at().ego.position_m == pytest.approx(math.log(1 + c * v0 ** 2 / (a + r)) / (2 * c),
                                                               rel=1e-7)
    assert without.state_at().ego.position_m == pytest.approx(v0 ** 2 / (2 * a), rel=1e-9)


def test_hold_speed_until_the_brake_command():
    ego = Vehicle(80, params=COMPACT_CAR)
    sc = Scene(ego)
    sc.advance_to(5.0)
    assert sc.state_at(5.0).ego.speed_kmh == pytest.approx(80.0, rel=1e-12)
    assert sc.state_at(5.0).ego.position_m == pytest.approx(80 * KMH * 5.0, rel=1e-10)


def test_obstacle_step_brakes_to_standstill_and_never_reverses():
    obs = Vehicle.obstacle(50)
    ego = Vehicle(10, params=NO_RES)
    sc = Scene(ego, obs, gap_m=100.0)
    obs.brake(1.0, 6.0)                      # step
    sc.advance_to(10.0)
    v0 = 50 * KMH
    t_stop = 1.0 + v0 / 6.0
    assert sc.standstill_s[1] == pytest.approx(t_stop, rel=1e-9)
    x_stop = 100.0 + v0 * 1.0 + v0 ** 2 / 12.0
    for t in (t_stop + 0.01, 6.0, 10.0):
        s = sc.state_at(t).obstacle
        assert s.speed_mps == 0.0 and s.accel_mps2 == 0.0
        assert s.position_m == pytest.approx(x_stop, rel=1e-10)
    assert sc.state_at(1.5).obstacle.accel_mps2 == pytest.approx(-6.0)


@pytest.mark.parametrize("dt", [0.5, 0.01, 0.001])
def test_collision_with_stationary_target_is_exact_whatever_the_step(dt):
    v = 50 * KMH
    sc = Scene(Vehicle(50, params=COMPACT_CAR), Vehicle.obstacle(0), gap_m=20.0)
    col = None
    while col is None and sc.t_s < 5:
        col = sc.step(dt)
    assert col is not None and sc.ended
    assert col.t_s == pytest.approx(20.0 / v, rel=1e-10)
    assert col.closing_speed_mps == pytest.approx(v, rel=1e-10)
    assert sc.t_s == col.t_s                 # the scene ends at the contact
    assert sc.state_at().gap_m == pytest.approx(0.0, abs=1e-8)


def test_collision_while_braking_closed_form():
    """Ego brakes with a step a from t = 0 onto a stationary target g ahead:
    v0 t - a t^2/2 = g -> t = (v0 - sqrt(v0^2 - 2 a g))/a, closing speed sqrt(v0^2 - 2 a g)."""
    v0, a, g = 80 * KMH, 8.0, 25.0
    ego = Vehicle(80, params=NO_RES)
    ego.brake(0.0, a)
    sc = Scene(ego, Vehicle.obstacle(0), gap_m=g)
    col = sc.advance_to(10.0)
    assert col.t_s == pytest.approx((v0 - math.sqrt(v0 ** 2 - 2 * a * g)) / a, rel=1e-9)
    assert col.closing_speed_mps == pytest.approx(math.sqrt(v0 ** 2 - 2 * a * g), rel=1e-9)


def test_ccrb_collision_against_closed_form():
    """CCRb: both at 50 km/h, 12 m, target brakes at -6 m/s^2, ego does not brake:
    6 t^2/2 = 12 -> t = 2 s (target still moving), closing speed 6 t = 12 m/s."""
    sc = Scene(Vehicle(50, params=COMPACT_CAR), Vehicle.obstacle(50), gap_m=12.0)
    sc.obstacle.brake(0.0, 6.0)
    col = sc.advance_to(5.0)
    assert col.t_s == pytest.approx(2.0, rel=1e-10)
    assert col.closing_speed_mps == pytest.approx(12.0, rel=1e-9)


def test_near_miss_is_not_a_collision():
    """Ego stops 1 cm short: no event, although the step grid is coarse."""
    v0, a = 50 * KMH, 8.0
    g = v0 ** 2 / (2 * a) + 0.01
    ego = Vehicle(50, params=NO_RES)
    ego.brake(0.0, a)
    sc = Scene(ego, Vehicle.obstacle(0), gap_m=g)
    for _ in range(10):
        assert sc.step(1.0) is None
    assert sc.state_at().gap_m == pytest.approx(0.01, abs=1e-8)


# --------------------------------------------------------------------------- tyre pressure
#: seed Tables 5.2-5.4 as printed (averages and standard deviations, m), the reference
SEED_TABLES = {
    ("5.2", "summer"): {2.2: (39.9, 0.4), 1.5: (38.7, 0.3)},
    ("5.2", "winter"): {2.2: (45.3, 0.6), 1.5: (43.7, 0.7)},
    ("5.3", "summer"): {2.2: (40.9, 0.5), 1.5: (40.1, 0.5)},
    ("5.3", "winter"): {2.2: (46.6, 0.4), 1.5: (46.0, 1.1)},
    ("5.4", "summer"): {2.2: (39.8, 0.2), 1.5: (39.1, 0.3)},
    ("5.4", "winter"): {2.2: (45.6, 0.9), 1.5: (43.4, 0.5)},
}


def test_data_copy_matches_the_shared_reference():
    ref = Path(__file__).resolve().parents[2] / "shared" / "reference" / "braking_tests.csv"
    if not ref.exists():
        ref = Path("/work/shared/reference/braking_tests.csv")
    if not ref.exists():
        pytest.skip("shared reference not available")
    assert BRAKING_TESTS_CSV.read_text() == ref.read_text()


def test_fit_reproduces_tables_5_2_to_5_4_within_uncertainty():
    fit = fit_braking_tests()
    assert len(fit.groups) == 6
    for g in fit.groups:
        ref = SEED_TABLES[(g.table, g.tyre)]
        for p, (mean_m, sd_m) in ref.items():
            assert g.measured_mean_m[p] == pytest.approx(mean_m, abs=0.051)     # the CSV is the tables
            # the printed SD is the population SD (divides by n, not n - 1)
            runs = [float(r["value"]) for r in csv.DictReader(open(BRAKING_TESTS_CSV))
                    if r["table"] == g.table and r["tyre"] == g.tyre and float(r["pressure_bar_gauge"]) == p]
            assert np.std(runs, ddof=0) == pytest.approx(sd_m, abs=0.051)
            assert g.measured_sd_m[p] == pytest.approx(np.std(runs, ddof=1), rel=1e-12)
            # modelled vs printed average: within 2 standard uncertainties (+ print rounding)
            assert abs(g.model_m[p] - mean_m) <= 2 * g.model_u_m[p] + 0.05, (g.car, g.tyre, p)


def test_fitted_effect_is_small_and_lower_pressure_is_shorter():
    fit = fit_braking_tests()
    lo, hi = fit.k_re_ci95_per_bar
    assert 0 < lo < fit.k_re_per_bar < hi
    # the modelled distance gain from 2.2 to 1.5 bar is 1-5 % in every group
    for g in fit.groups:
        gain = 1 - g.model_m[1.5] / g.model_m[2.2]
        assert 0.01 <= gain <= 0.05
    # and in the data: every group is shorter at 1.5 bar, by 1-5 % of its 2.2 bar mean
    for (_t, _tyre), ref in SEED_TABLES.items():
        assert 0.01 <= 1 - ref[1.5][0] / ref[2.2][0] <= 0.05
    # the groups disagree beyond their run-to-run spread: hence the random-effect SE
    assert fit.k_re_se_per_bar > fit.k_fixed_se_per_bar
    # mu at 2.2 bar: summer tyres grip better than winter tyres on the dry track
    for table in ("5.2", "5.3", "5.4"):
        mu = {g.tyre: g.mu_ref for g in fit.groups if g.table == table}
        assert mu["summer"] > mu["winter"]


def test_no_abs_table_5_1_shows_no_trend():
    """Table 5.1 (robot, 100 N, no ABS): no pressure trend beyond the run-to-run spread.
    Independent check: the slope of the eight printed averages over pressure, compared
    with the SE a slope has from a run-to-run sd of ~0.8 m (3 runs per level)."""
    fit = fit_braking_tests()
    assert fit.no_abs_slope_p > 0.05
    assert abs(fit.no_abs_slope_m_per_bar) < 2 * fit.no_abs_slope_se_m_per_bar
    p = np.arange(1.0, 2.41, 0.2)
    avg = np.array([83.2, 86.0, 84.7, 86.6, 83.7, 84.0, 83.9, 86.7])    # seed Table 5.1
    slope = np.polyfit(p, avg, 1)[0]
    se_slope_from_spread = 0.8 / math.sqrt(3) / math.sqrt(((p - p.mean()) ** 2).sum())
    assert abs(slope) < 2 * math.hypot(se_slope_from_spread, fit.no_abs_slope_se_m_per_bar)
    # a 1-5 % change over the 1.4 bar range would be 0.8-4.2 m; the fitted slope's CI
    # cannot exclude zero, and the levels' scatter (ANOVA) is not ordered by pressure
    rows = [r for r in csv.DictReader(open(BRAKING_TESTS_CSV)) if r["table"] == "5.1"]
    assert len(rows) == 24


def test_pressure_model_in_the_simulation():
    """A lower tyre pressure scales mu by exp(-k (p - 2.2)): with the friction cap active,
    no resistances and no ramp, the distance scales by exp(+k (p - 2.2))."""
    model = PressureFrictionModel(k_per_bar=0.04)
    d = {}
    for p in (2.2, 1.5):
        ego = Vehicle(100, params=NO_RES, mu=0.9, pressure_model=model, tyre_pressure_bar_gauge=p)
        ego.brake(0.0, 30.0)
        sc = Scene(ego)
        sc.run_until_standstill()
        d[p] = sc.state_at().ego.position_m
    assert d[1.5] / d[2.2] == pytest.approx(math.exp(-0.04 * 0.7), rel=1e-9)
    # the pressure may change during the stop (a function of time, e.g. the rim model)
    ego = Vehicle(100, params=NO_RES, mu=0.9, pressure_model=model,
                  tyre_pressure_bar_gauge=lambda t: 2.2 if t < 1.0 else 1.5)
    ego.brake(0.0, 30.0)
    sc = Scene(ego)
    sc.advance_to(1.5)
    assert sc.state_at(0.5).ego.accel_mps2 == pytest.approx(-0.9 * G_MPS2)
    assert sc.state_at(1.2).ego.accel_mps2 == pytest.approx(-0.9 * G_MPS2 * math.exp(0.04 * 0.7))


def test_full_braking_follows_the_friction_limit():
    ego = Vehicle(100, params=NO_RES, mu=1.0)
    ego.brake_full(0.0, ramp_s=0.2)
    sc = Scene(ego)
    sc.run_until_standstill()
    v0 = 100 * KMH
    assert sc.state_at().ego.position_m == pytest.approx(stop_distance(v0, G_MPS2, 0.2, 0.0), rel=1e-8)


# --------------------------------------------------------------------------- solver calls
def test_small_steps_cost_no_extra_solver_calls_and_give_the_same_result():
    """The scene solves ahead to the next kink or event; 1 ms steps commit that solution
    (issue 15: one solve_ivp per plant step was most of a run's wall time). Same results
    as one call to the end, to the tolerance the tests above use (1e-9 relative)."""
    def scene():
        ego = Vehicle(80, params=COMPACT_CAR)
        ego.brake(0.5, 9.0, ramp_s=0.2)
        return Scene(ego, Vehicle.obstacle(0), gap_m=60.0)
    one, stepped = scene(), scene()
    one.advance_to(6.0)
    for k in range(1, 6001):
        stepped.advance_to(k * 0.001)
    # kinks at 0.5 (propulsion off, ramp start) and the end of the ramp, then standstill
    # (a 80 km/h car stops in 60 m at 9 m/s^2): 3-4 calls, not 6000
    assert stepped.solver_calls <= 4
    assert stepped.standstill_s[0] == pytest.approx(one.standstill_s[0], rel=1e-9)
    for t in (0.3, 0.6, 1.5, 2.9):
        assert stepped.state_at(t).ego.position_m == pytest.approx(one.state_at(t).ego.position_m, rel=1e-9)
        assert stepped.state_at(t).ego.speed_mps == pytest.approx(one.state_at(t).ego.speed_mps, rel=1e-9)


class _SteppedSource:
    """A pressure source known only as far as it was told (as the co-simulation's rims)."""

    def __init__(self):
        self.p, self.t_change, self.version = 2.2, math.inf, 0

    def __call__(self, t):
        return 2.2 if t < self.t_change else self.p

    def known_until_s(self, t):
        return math.inf


def test_a_changed_pressure_source_cuts_the_look_ahead():
    """A source whose version changes (a rim triggered) makes the scene drop what it had
    solved beyond the present and solve again from there (closed form: two constant
    decelerations)."""
    model = PressureFrictionModel(k_per_bar=0.04)

    def scene(src):
        ego = Vehicle(100, params=NO_RES, mu=0.9, pressure_model=model, tyre_pressure_bar_gauge=src)
        ego.brake(0.0, 30.0)
        return Scene(ego)
    late = _SteppedSource()
    sc = scene(late)
    sc.advance_to(0.5)                       # solved ahead with 2.2 bar throughout
    late.p, late.t_change, late.version = 1.5, 0.5, 1
    sc.advance_to(1.5)
    a1, a2 = 0.9 * G_MPS2, 0.9 * G_MPS2 * math.exp(0.04 * 0.7)
    v0 = 100 * KMH
    assert sc.state_at(1.2).ego.accel_mps2 == pytest.approx(-a2, rel=1e-12)
    # closed form: a1 for 0.5 s, then a2 for 1 s
    x = v0 * 1.5 - a1 * 0.5 ** 2 / 2 - a1 * 0.5 * 1.0 - a2 * 1.0 ** 2 / 2
    assert sc.state_at(1.5).ego.position_m == pytest.approx(x, rel=1e-9)


def test_stored_pressure_fit_is_the_fit():
    """plant/data/pressure_friction_fit.json (read by every run instead of refitting) holds
    what fit_braking_tests() gives from the same inputs."""
    from plant.vehicle import PRESSURE_FIT_JSON, _fit_inputs_key, fitted_pressure_model
    data = json.loads(PRESSURE_FIT_JSON.read_text())
    assert data["inputs_sha256"] == _fit_inputs_key(), "stale: run python -m plant.report"
    fit = fit_braking_tests()
    assert data["k_per_bar"] == pytest.approx(fit.k_re_per_bar, rel=1e-9)
    assert data["k_se_per_bar"] == pytest.approx(fit.k_re_se_per_bar, rel=1e-9)
    assert fitted_pressure_model().k_per_bar == data["k_per_bar"]
