"""The oracle's numerical integration against closed-form kinematics.

The closed forms here are written for this test only: piecewise polynomials of
the ego's and the obstacle's motion and the roots of the relative speed,
evaluated exactly. The oracle (harness.oracle) integrates the same definition
numerically; the two must agree far inside the decision's +-0.3 m band.
"""
from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

from harness.oracle import Calibration, min_gap

AGREE_M = 1e-6


def closed_form_min_gap(v, a0, d, vo, Do, cal=Calibration()):
    a0 = min(a0, cal.d_max_mps2)
    k = cal.d_max_mps2 / cal.t_ramp_s
    t1 = cal.t_dead_s
    t2 = t1 + (cal.d_max_mps2 - a0) / k
    # ego: pieces (t_start, t_end, polynomial of position in absolute t)
    pieces = []
    x, vel, t = 0.0, v, 0.0
    segs = [(0.0, t1, 0.0, a0), (t1, t2, k, a0), (t2, math.inf, 0.0, cal.d_max_mps2)]
    t_stop = None
    for ts, te, jerk, acc_at_start in segs:
        if te <= ts:
            continue
        # on [ts, te): decel a(t) = acc_at_start + jerk (t - ts)
        tau = np.polynomial.Polynomial([0, 1])
        a_poly = acc_at_start + jerk * tau
        v_poly = vel - a_poly.integ()
        x_poly = x + v_poly.integ()
        # does the ego stop in this piece?
        roots = [r.real for r in v_poly.roots() if abs(r.imag) < 1e-12 and r.real >= -1e-12]
        span = te - ts
        stop = min([r for r in roots if r <= span + 1e-12], default=None) if vel > 0 else 0.0
        if stop is not None:
            pieces.append((ts, ts + stop, x_poly, v_poly))
            t_stop = ts + stop
            break
        pieces.append((ts, te, x_poly, v_poly))
        x, vel = x_poly(span), v_poly(span)
    t_os = vo / Do if Do > 0 else math.inf

    def x_obst(t):
        tt = min(t, t_os)
        return vo * tt - 0.5 * Do * tt * tt

    def v_obst(t):
        return max(0.0, vo - Do * t) if Do > 0 else vo

    def gap(t):
        for ts, te, xp, _ in pieces:
            if ts - 1e-15 <= t <= te + 1e-12:
                return d + x_obst(t) - xp(t - ts)
        raise AssertionError(t)

    cands = [0.0, t_stop]
    tau = np.polynomial.Polynomial([0, 1])
    for ts, te, xp, vp in pieces:
        # relative speed zero, v_e = v_o, before and after the obstacle's stop
        obst_moving = vo - Do * (tau + ts)
        obst_stopped = np.polynomial.Polynomial([0.0])
        for lo, hi, v_o_poly in ((ts, min(te, t_os), obst_moving), (max(ts, t_os), te, obst_stopped)):
            if hi <= lo:
                continue
            for r in (vp - v_o_poly).roots():
                if abs(r.imag) < 1e-9 and lo - ts - 1e-12 <= r.real <= hi - ts + 1e-12:
                    cands.append(ts + r.real)
    return min(gap(min(max(c, 0.0), t_stop)) for c in cands)


@pytest.mark.parametrize("state", [
    (50 / 3.6, 0.0, 20.0, 0.0, 0.0),          # CCRs 50 km/h, stationary target
    (80 / 3.6, 2.0, 30.0, 20 / 3.6, 0.0),     # CCRm 80/20
    (50 / 3.6, 0.0, 12.0, 50 / 3.6, 6.0),     # CCRb 12 m, -6 m/s^2
    (100 / 3.6, 9.0, 5.0, 0.0, 0.0),          # already at D_max
    (30 / 3.6, 0.0, 100.0, 10.0, 9.5),        # the obstacle stops first
])
def test_library_states_agree_with_closed_forms(state):
    r = min_gap(*state)
    assert r.min_gap_m == pytest.approx(closed_form_min_gap(*state), abs=AGREE_M)


def test_stationary_obstacle_by_hand():
    """v = 20 m/s, a0 = 0: 0.05 s dead time (1 m), then a 0.2 s ramp to 9 m/s^2
    (v drops by 0.9 m/s while covering 20*0.2 - 9/0.2*0.2^3/6 = 3.94 m), then
    19.1^2 / (2*9) = 20.2672 m: 25.2072 m in all."""
    stop = 1.0 + (20 * 0.2 - 45 * 0.2 ** 3 / 6) + 19.1 ** 2 / 18
    r = min_gap(20.0, 0.0, 30.0, 0.0, 0.0)
    assert r.min_gap_m == pytest.approx(30.0 - stop, abs=AGREE_M)
    assert not r.collision
    r2 = min_gap(20.0, 0.0, 20.0, 0.0, 0.0)
    assert r2.collision and r2.min_gap_m == pytest.approx(20.0 - stop, abs=AGREE_M)


@settings(max_examples=200, deadline=None)
@given(v=st.floats(0, 200 / 3.6), a0=st.floats(0, 9.0), d=st.floats(0, 200),
       vo=st.floats(0, 200 / 3.6), Do=st.floats(0, 10.0))
@example(v=2.2250738585e-313, a0=0.0, d=0.0, vo=0.0, Do=0.0)   # found by hypothesis: a subnormal speed
@example(v=2.1735543334046062e-122, a0=1.0, d=2.2250738585e-313, vo=0.0, Do=0.0)   # ... and a subnormal gap
def test_random_states_agree_with_closed_forms(v, a0, d, vo, Do):
    r = min_gap(v, a0, d, vo, Do)
    assert r.min_gap_m == pytest.approx(closed_form_min_gap(v, a0, d, vo, Do), abs=1e-5)
    # the oracle takes a subnormal input (below 2.2e-308) as the zero it is
    # physically (harness/oracle.py): a speed of 1e-313 m/s closes no gap of 0 m,
    # and a gap of 1e-313 m is a gap of 0 m that any forward speed closes
    v, vo, d = (x if abs(x) >= sys.float_info.min else 0.0 for x in (v, vo, d))
    assert r.collision == (r.min_gap_m < 0 or (d == 0 and v > vo))
    if r.collision:
        assert r.t_collision_s <= r.t_min_s + 1e-9


def test_bad_states_are_refused():
    with pytest.raises(ValueError, match="never reverses"):
        min_gap(10, 0, 10, -1, 0)
    with pytest.raises(ValueError, match="decelerations"):
        min_gap(10, -1, 10, 0, 0)


def test_subnormal_inputs_count_as_zero():
    """hypothesis found v = a0 = 9 - 2e-15, obstacle speed and deceleration
    1.1e-308 (subnormal): scipy's event location then missed the obstacle's stop
    and the oracle gave up. Such values are zero for any physics."""
    tiny = 1.1125369292536007e-308
    v = 8.999999999999998
    assert min_gap(v, v, 0.0, tiny, tiny).min_gap_m == pytest.approx(
        min_gap(v, v, 0.0, 0.0, 0.0).min_gap_m, abs=1e-9)
