"""The wheel model (plant/wheel.py, plant/chassis.py) against the seed's Chapter 8, the
braking tests of Tables 5.2-5.4, and hand derivations of its symmetry and of the yaw of a
partial deployment (docs/plant.md, "Wheels, ABS and yaw")."""
from __future__ import annotations

import math

import numpy as np
import pytest

from plant.chassis import DT_S, WHEELS, AbsParams, ChassisParams, WheeledScene, WheeledVehicle
from plant.vehicle import G_MPS2, PressureFrictionModel, Vehicle, fitted_pressure_model
from plant.wheel import SEED_MU_SLIP, AbsController, quarter_car, wheel_step

KMH = 1 / 3.6


def test_mu_slip_curve_is_the_seed_fig_8_1():
    """Seed Fig. 8.1 / Ch. 8: the peak of the mu-slip curve is mu_max ~ 1.1 at s* = 0.07;
    the locked wheel at Burckhardt's dry-asphalt ratio 0.76/1.17 of the peak."""
    assert SEED_MU_SLIP.peak_slip == pytest.approx(0.07, abs=1e-4)
    assert SEED_MU_SLIP.peak_mu == pytest.approx(1.1, abs=1e-4)
    assert SEED_MU_SLIP.mu(1.0) == pytest.approx(1.1 * 0.76 / 1.17, abs=1e-4)
    s = np.linspace(0, 1, 2001)
    mu = [SEED_MU_SLIP.mu(x) for x in s]
    assert s[int(np.argmax(mu))] == pytest.approx(0.07, abs=1e-3)
    assert SEED_MU_SLIP.mu(-0.1) == -SEED_MU_SLIP.mu(0.1)


def test_wheel_settles_where_the_tyre_torque_balances_the_brake():
    """A constant brake torque M below the peak: the slip settles at the s with
    R mu(s) N = M (found here by bisection on the curve), at any step size."""
    n, r, m_b, v = 3500.0, 0.3, 900.0, 20.0
    lo, hi = 0.0, SEED_MU_SLIP.peak_slip
    for _ in range(80):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if r * SEED_MU_SLIP.mu(mid) * n < m_b else (lo, mid)
    for dt in (1e-4, 5e-4, 5e-3):
        w = v / r
        for _ in range(round(0.2 / dt)):
            w, s, fx = wheel_step(w, v, n, m_b, dt, SEED_MU_SLIP, 0.4, r)
        assert s == pytest.approx(lo, rel=1e-6)
        assert fx * r == pytest.approx(m_b, rel=1e-6)
    # a torque above the locked wheel's holds the wheel at standstill (never backwards)
    w = v / r
    for _ in range(400):
        w, s, fx = wheel_step(w, v, n, 5000.0, 5e-4, SEED_MU_SLIP, 0.4, r)
    assert w == 0.0 and s == 1.0


def _slope_after(run, t_from=0.2, v_min=10.0):
    t, v = np.array(run.t_s), np.array(run.car_speed_mps)
    sel = (t > t_from) & (v > v_min)
    return -np.polyfit(t[sel], v[sel], 1)[0] / G_MPS2


@pytest.mark.parametrize("algorithm", ["threshold", "gradient"])
def test_seed_chapter_8_abs_braking_27_to_10_mps(algorithm):
    """Seed Ch. 8, M = 360 kg, I = 0.4 kg m^2, dM = 200 Nm, dt = 0.03 s, s* = 0.05:
    27 -> 10 m/s in 'about 2 s' with both algorithms, i.e. mu_eff = 17/(g t) = 0.87.
    Band: 1.7-2.3 s (mu_eff 0.75-1.02): the seed reads the time off its Fig. 8.2 to one
    figure ("t ~ 2 sec"), and its tyre is a 2-D model with tyre inertia where ours is rigid
    (docs/plant.md). The effective friction stays below the curve's peak 1.1 (no ABS beats
    the peak), and (a) is at least as effective as (b) (seed: 'slightly more effective')."""
    run = quarter_car(27.0, 1.0, algorithm)
    t10 = run.time_to_speed_s(10.0)
    assert 1.7 <= t10 <= 2.3
    mu_eff = 17.0 / (G_MPS2 * t10)
    assert 0.75 <= mu_eff < SEED_MU_SLIP.peak_mu
    if algorithm == "gradient":
        a = quarter_car(27.0, 1.0, "threshold")
        assert a.time_to_speed_s(10.0) <= t10
        # seed: 'the wheel tends to lock about 3 or 4 times per second' (said of Fig. 8.2
        # right, algorithm b); band 2-5 per second (a count read off a plot)
        per_s = run.near_locks / run.t_s[-1]
        assert 2.0 <= per_s <= 5.0
    # halving the step changes the time by < 0.5 %: the figure is the model's, not the step's
    finer = quarter_car(27.0, 1.0, algorithm, dt_s=0.00025)
    assert finer.time_to_speed_s(10.0) == pytest.approx(t10, rel=5e-3)


def test_seed_chapter_8_slope_after_the_build_up():
    """Seed: the slope of the car speed for t > 0.2 s (algorithm a) corresponds to mu = 0.92,
    more than the 0.87 from the stopping time because the torque builds up first. Band
    0.85-1.05 (the seed's 0.92 read off a figure; our rigid tyre holds the slip closer to the
    peak, docs/plant.md); and the slope exceeds the mean from the stopping time."""
    run = quarter_car(27.0, 1.0, "threshold")
    slope = _slope_after(run)
    assert 0.85 <= slope <= 1.05
    assert slope > 17.0 / (G_MPS2 * run.time_to_speed_s(10.0))


def test_abs_steps_the_torque_only_every_period_and_by_delta():
    run = quarter_car(27.0, 10.0, "threshold")
    tq = np.array(run.torque_nm)
    steps = np.flatnonzero(np.diff(tq))
    changes = np.diff(tq)[steps]
    assert np.all(np.isclose(np.abs(changes), 200.0))
    t_changes = np.array(run.t_s)[steps + 1] - 0.0005      # the step whose start saw the update
    assert np.allclose(np.round(t_changes / 0.03) * 0.03, t_changes, atol=1e-9)
    c = AbsController("threshold")
    assert c.update(0.0, 0.0, 0.0, 150.0) == 150.0          # never above the driver's request


def _car(pressures, alg="threshold", mu=1.1, v_kmh=100.0, **kw):
    ego = WheeledVehicle(v_kmh, mu=mu, pressure_model=fitted_pressure_model(), tyre_pressure=pressures,
                         abs_params=AbsParams(alg), **kw)
    ego.brake(0.0, 100.0, 0.2)
    sc = WheeledScene(ego)
    sc.advance_to(8.0)
    return sc


def test_symmetric_deployment_gives_no_yaw():
    """Left and right wheels see the same pressure, load and torque: the yaw moment is
    exactly zero at every step, so are the yaw rate and the lateral offset."""
    for alg in ("threshold", "gradient"):
        sc = _car({"FL": 1.86, "FR": 1.86, "RL": 1.86, "RR": 1.86}, alg)
        assert max(abs(r) for r in sc.yaw_rate) < 1e-15
        assert max(abs(y) for y in sc.lateral_m) < 1e-15
        assert sc.standstill_s[0] is not None


def _hand_yaw_rate(p: ChassisParams, m_z: float, v: float) -> float:
    """docs/plant.md: steady yaw rate of the linear single-track model under a yaw
    moment M_z at speed v (delta = 0): r = M_z (1/C_f + 1/C_r) / (L (L/v + EG v)),
    EG = m/L (l_r/C_f - l_f/C_r)."""
    cf, cr, L, m = p.cornering_front_n_per_rad, p.cornering_rear_n_per_rad, p.wheelbase_m, p.body.mass_kg
    eg = m / L * (p.l_r / cf - p.l_f / cr)
    return m_z * (1 / cf + 1 / cr) / (L * (L / v + eg * v))


def test_one_failed_front_rim_yaws_as_derived_by_hand():
    """FL keeps 2.2 bar, the others vent to Eq. 4.4's 1.857 bar: the right front tyre grips
    exp(k 0.343) - 1 = 1.5 % more, so on average the car turns right (negative yaw rate).
    docs/plant.md derives (a) the mean: dF = 1.5 % of the front wheel's force, M_z = b/2 dF
    -> |r| ~ 0.09 deg/s, and (b) the peak: left and right ABS cycles fall out of step, so
    the force difference reaches one torque step dM/R = 667 N -> |r| ~ 0.9 deg/s. The
    simulation must give the sign of (a) and both magnitudes within a factor of 3."""
    p = ChassisParams()
    sc = _car({"FL": 2.2, "FR": 1.857, "RL": 1.857, "RR": 1.857})
    t, v, r = np.array(sc.t), np.array(sc.v), np.array(sc.yaw_rate)
    sel = v > 1.0
    k = fitted_pressure_model().k_per_bar
    f_front = 0.9 * G_MPS2 * p.body.mass_kg * 0.7 / 2          # ~ one front wheel's braking force
    v_mean = float(v[sel].mean())
    mean_hand = _hand_yaw_rate(p, p.track_m / 2 * f_front * (math.exp(k * 0.343) - 1), v_mean)
    mean_sim = -float(r[sel].mean())
    assert mean_sim > 0                                        # to the right
    assert mean_hand / 3 <= mean_sim <= 3 * mean_hand
    peak = int(np.argmax(np.abs(r)))
    peak_hand = _hand_yaw_rate(p, p.track_m / 2 * 200.0 / p.wheel_radius_m, float(v[peak]))
    assert peak_hand / 3 <= abs(r[peak]) <= 3 * peak_hand
    assert sc.lateral_m[-1] < 0                                # drifted to the right


def test_split_friction_turns_to_the_high_friction_side():
    """mu 1.1 on the left, 0.5 on the right: more braking on the left, a positive yaw rate."""
    sc = _car({w: 2.2 for w in WHEELS}, mu_left=1.1, mu_right=0.5)
    v, r = np.array(sc.v), np.array(sc.yaw_rate)
    assert r[v > 1.0].mean() > 0 and sc.lateral_m[-1] > 0


def test_load_transfer_moves_load_to_the_front():
    """Static split 61/39 %; under a deceleration a the front axle gains m a h / L."""
    sc = _car({w: 2.2 for w in WHEELS})
    p = sc.ego.params
    k = len(sc.t) // 2
    a_prev = -sc.a[k - 1]
    front = sc.wheels["FL"].load_n[k] * 2
    assert front == pytest.approx(p.body.mass_kg * (G_MPS2 * 0.61 + a_prev * p.cg_height_m / p.wheelbase_m),
                                  rel=1e-9)
    assert front + sc.wheels["RL"].load_n[k] * 2 == pytest.approx(p.body.mass_kg * G_MPS2, rel=1e-12)


def test_tables_5_2_to_5_4_with_the_wheel_model():
    """ABS stops from 100 km/h at 2.2 and 1.5 bar (seed Tables 5.2-5.4: 1.3-4.8 % shorter at
    1.5 bar). The seed's ABS makes the distance jump by several per cent with small changes
    of the road (its cycles fall differently), so the comparison is over an ensemble of
    roads (peak mu 1.15-1.25): the mean gain must lie in the band the point-mass test uses
    (1-5 %, test_fitted_effect_is_small_and_lower_pressure_is_shorter), widened by two
    standard errors of the ensemble."""
    d = {}
    for p in (2.2, 1.5):
        d[p] = np.array([_car({w: p for w in WHEELS}, mu=mu).state_at().ego.position_m
                         for mu in np.linspace(1.15, 1.25, 8)])
    gain = 1 - d[1.5].mean() / d[2.2].mean()
    se = math.hypot(d[1.5].std(ddof=1), d[2.2].std(ddof=1)) / math.sqrt(8) / d[2.2].mean()
    assert 0.01 - 2 * se <= gain <= 0.05 + 2 * se
    # and the distances are those of the tables' cars (39-47 m), not of another car
    assert 37.0 <= d[2.2].mean() <= 47.0


def test_cost_per_simulated_second_is_bounded_by_the_step():
    """The wheel model steps DT_S only while braking; a cruise or a standstill is one
    closed-form stretch: a 6 s scenario braking for its last 2 s takes ~ 2 / DT_S steps."""
    ego = WheeledVehicle(50.0)
    ego.brake(4.0, 100.0, 0.15)
    sc = WheeledScene(ego, Vehicle.obstacle(0.0), gap_m=80.0)
    for k in range(1, 601):
        sc.advance_to(k * 0.01)                  # the co-simulation's 10 ms calls
    assert sc.standstill_s[0] is not None
    braking_s = sc.standstill_s[0] - 4.0
    assert sc.steps <= braking_s / DT_S + 400 + 10


def test_abs_is_active_only_once_it_has_released():
    """ESC_AbsActive: the build-up of the torque is not ABS control; from the first release
    on, with the torque held below the driver's request, it is."""
    c = AbsController("threshold")
    for k in range(5):
        c.update(k * 0.03, 0.01, 1000.0, 3000.0)        # below s*: builds up
        assert not c.active
    c.update(0.15, 0.2, 1000.0, 3000.0)                # beyond s*: releases
    assert c.active and c.cycles == 1
    c.update(0.18, 0.01, 1000.0, c.torque_nm + 100.0)  # request reached again: not modulating
    assert not c.active
