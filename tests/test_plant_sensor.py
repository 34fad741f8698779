"""Forward sensor as a sampling process: period, latency, noise statistics, dropouts, range."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from plant.sensor import ForwardSensor
from plant.vehicle import OBSTACLE, Scene, Vehicle

KMH = 1 / 3.6


def closing_scene(v_ego_kmh=50.0, v_obs_kmh=20.0, gap_m=150.0):
    ego = Vehicle(v_ego_kmh, params=OBSTACLE)       # kinematic, constant speed
    return Scene(ego, Vehicle.obstacle(v_obs_kmh), gap_m=gap_m)


def noiseless(scene, **kw):
    return ForwardSensor(scene, distance_sd_m=0.0, rel_speed_sd_mps=0.0, rel_accel_sd_mps2=0.0, **kw)


def test_period_latency_and_truth():
    sc = closing_scene()
    sen = noiseless(sc, period_s=0.02, latency_s=0.035)
    out = []
    for _ in range(200):
        sc.step(0.001)
        out += sen.poll(sc.t_s)
    t = np.array([s.t_s for s in out])
    assert np.allclose(np.diff(t), 0.02, atol=1e-12)
    assert out[0].t_s == pytest.approx(0.035)
    assert all(s.t_s <= 0.2 + 1e-12 for s in out) and t[-1] > 0.2 - 0.02
    v_rel = (20 - 50) * KMH
    for s in out:
        assert s.t_s - s.t_measured_s == pytest.approx(0.035, abs=1e-12)
        assert s.distance_m == pytest.approx(150.0 + v_rel * s.t_measured_s, abs=1e-9)   # truth then
        assert s.rel_speed_mps == pytest.approx(v_rel, abs=1e-12) and s.rel_speed_mps < 0  # closing
        assert s.rel_accel_mps2 == 0.0 and s.valid and 0 < s.quality <= 1
    assert [s.seq for s in out] == list(range(len(out)))


def test_noise_statistics_and_seed():
    sc = Scene(Vehicle(50, params=OBSTACLE), Vehicle.obstacle(50), gap_m=40.0)   # constant gap
    sc.advance_to(200.0)
    sd = (0.3, 0.2, 0.5)
    sen = ForwardSensor(sc, period_s=0.02, latency_s=0.0, distance_sd_m=sd[0], rel_speed_sd_mps=sd[1],
                        rel_accel_sd_mps2=sd[2], seed=7)
    out = sen.poll(200.0)
    n = len(out)
    assert n == 10001
    for vals, truth, s in ((np.array([o.distance_m for o in out]), 40.0, sd[0]),
                           (np.array([o.rel_speed_mps for o in out]), 0.0, sd[1]),
                           (np.array([o.rel_accel_mps2 for o in out]), 0.0, sd[2])):
        err = vals - truth
        assert abs(err.mean()) < 4 * s / math.sqrt(n)
        # sample variance: (n-1) s^2/sigma^2 ~ chi2(n-1); two-sided 99.9 %
        chi = (n - 1) * err.var(ddof=1) / s ** 2
        assert stats.chi2.ppf(0.0005, n - 1) < chi < stats.chi2.ppf(0.9995, n - 1)
        assert stats.kstest(err / s, "norm").pvalue > 0.001
    again = ForwardSensor(sc, period_s=0.02, latency_s=0.0, distance_sd_m=sd[0], rel_speed_sd_mps=sd[1],
                          rel_accel_sd_mps2=sd[2], seed=7).poll(10.0)
    assert [o.distance_m for o in again] == [o.distance_m for o in out[:len(again)]]
    other = ForwardSensor(sc, period_s=0.02, latency_s=0.0, distance_sd_m=sd[0], seed=8).poll(10.0)
    assert [o.distance_m for o in other] != [o.distance_m for o in again]


def test_dropout_rate_and_noise_independent_of_dropouts():
    sc = Scene(Vehicle(50, params=OBSTACLE), Vehicle.obstacle(50), gap_m=40.0)
    sc.advance_to(100.0)
    p = 0.2
    out = ForwardSensor(sc, period_s=0.01, latency_s=0.0, dropout_prob=p, seed=3).poll(100.0)
    n = len(out)
    dropped = sum(not s.valid for s in out)
    assert abs(dropped - n * p) < 4 * math.sqrt(n * p * (1 - p))
    for s in out:
        if not s.valid:
            assert math.isnan(s.distance_m) and s.quality == 0.0
    # the same seed without dropouts gives the same noise on the samples that survived
    clean = ForwardSensor(sc, period_s=0.01, latency_s=0.0, dropout_prob=0.0, seed=3).poll(100.0)
    kept = [(a.distance_m, b.distance_m) for a, b in zip(out, clean) if a.valid]
    assert all(a == b for a, b in kept)


def test_range_limit_and_no_target():
    sc = closing_scene(gap_m=250.0)             # closes at 30 km/h: in range after 6 s
    sen = noiseless(sc, period_s=0.1, latency_s=0.0, range_m=200.0)
    sc.advance_to(10.0)
    out = sen.poll(10.0)
    t_in = (250.0 - 200.0) / (30 * KMH)
    for s in out:
        assert s.valid == (s.t_measured_s >= t_in - 1e-9)
        if not s.valid:
            assert math.isnan(s.distance_m) and s.quality == 0.0
    lone = Scene(Vehicle(50))
    lone.advance_to(1.0)
    assert not any(s.valid for s in ForwardSensor(lone).poll(1.0))


def test_sensor_needs_the_scene_advanced_and_holds_at_a_collision():
    sc = Scene(Vehicle(50, params=OBSTACLE), Vehicle.obstacle(0), gap_m=5.0)
    sen = noiseless(sc, period_s=0.05, latency_s=0.0)
    with pytest.raises(ValueError):
        sen.poll(0.2)
    sc.advance_to(2.0)                          # ends at the collision, 0.36 s
    out = sen.poll(2.0)
    assert out[-1].distance_m == pytest.approx(0.0, abs=1e-8)
    assert out[-1].rel_speed_mps == pytest.approx(-50 * KMH)


def test_injected_faults():
    sc = Scene(Vehicle(50, params=OBSTACLE), Vehicle.obstacle(50), gap_m=40.0)
    sc.advance_to(3.0)
    sen = noiseless(sc, period_s=0.1, latency_s=0.0, ghost_at_s=[0.5], ghost_gap_m=2.0, stop_at_s=2.5,
                    invalid_from_s=2.0, lost_from_s=None)
    out = sen.poll(3.0)
    ghost = [s for s in out if s.distance_m == 2.0]
    assert len(ghost) == 1 and ghost[0].t_measured_s == pytest.approx(0.5)
    assert all(not s.valid for s in out if s.t_measured_s >= 2.0 - 1e-9)
    assert max(s.t_s for s in out) < 2.5
    lost = noiseless(sc, period_s=0.1, latency_s=0.0, lost_from_s=1.0).poll(3.0)
    assert all(s.valid == (s.t_measured_s < 1.0 - 1e-9) for s in lost)


def test_jitter_is_seeded_bounded_ordered_and_leaves_the_noise_alone():
    from plant.sensor import ForwardSensor
    from plant.vehicle import Scene, Vehicle

    def sensor(**kw):
        scene = Scene(Vehicle(50.0), Vehicle.obstacle(0.0), 100.0)
        scene.advance_to(2.0)
        return ForwardSensor(scene, period_s=0.02, latency_s=0.0, seed=4, t_first_s=0.0, **kw)

    plain = sensor().poll(1.9)
    for dist, j in (("uniform", 0.004), ("normal", 0.002)):
        a, b = sensor(jitter_s=j, jitter_dist=dist).poll(1.9), sensor(jitter_s=j, jitter_dist=dist).poll(1.9)
        assert [s.t_s for s in a] == [s.t_s for s in b]                     # seeded
        off = [s.t_s - k * 0.02 for k, s in enumerate(a)]
        span = j * (1 if dist == "uniform" else 3)
        assert off[0] >= 0 and all(abs(o) <= span + 1e-12 for o in off)
        assert max(abs(o) for o in off) > 0.5 * span                       # it does jitter
        assert all(x.t_s < y.t_s for x, y in zip(a, a[1:]))
        if dist == "uniform":                                               # about uniform: sd = j / sqrt(3)
            assert abs(np.std(off) - j / np.sqrt(3)) < 0.2 * j
        # the noise draws are the scenario's without jitter; the values differ only
        # by where the scene was measured
        assert all(abs(x.distance_m - y.distance_m) < 14 * span + 1e-9 for x, y in zip(a, plain))
    with pytest.raises(ValueError):
        sensor(jitter_s=0.011)
    with pytest.raises(ValueError):
        sensor(jitter_s=0.001, jitter_dist="triangular")
