"""Rim pneumatics against the figures of docs/plant.md (seed 4.3, ISO 6358-1) and closed forms.

Convention: the interface is bar gauge (relative to 1.01325 bar); Eq. 4.4 holds in either
convention as long as both inputs use the same one (case B gives its chamber in absolute
pressure, converted here by hand)."""
from __future__ import annotations

import math

import pytest
from hypothesis import given, settings, strategies as st

from plant.pneumatics import (BurstDisc, Valve, Wheel, equalisation_pressure, nozzle_sonic_conductance_m3_per_s_pa,
                              seed_valve_sonic_conductance_m3_per_s_pa)

P_ATM_BAR = 1.01325          # standard atmosphere (the zero of gauge pressure)
GAMMA = 1.4

CASES = {  # pneumatics.md: tyre 11 l at 2.2 bar gauge, chamber 3 l; result bar gauge
    "A": (0.6, 1.857),                        # chamber 0.6 bar gauge
    "B": (0.6 - P_ATM_BAR, 1.640),            # chamber 0.6 bar absolute
    "C": (0.0, 1.729),                        # chamber atmospheric
}


@pytest.mark.parametrize("case", CASES)
def test_eq_4_4_cases(case):
    chamber_gauge, expected = CASES[case]
    gauge = equalisation_pressure(2.2, 11.0, chamber_gauge, 3.0)
    assert round(gauge, 3) == expected
    absolute = equalisation_pressure(2.2 + P_ATM_BAR, 11.0, chamber_gauge + P_ATM_BAR, 3.0)
    assert absolute - P_ATM_BAR == pytest.approx(gauge, abs=1e-12)   # same in both conventions


def test_seed_statement_1_7_bar_is_case_c():
    """The seed says 2.2 -> 1.7 bar with a 0.6 bar chamber: only case C rounds to 1.7."""
    assert round(equalisation_pressure(2.2, 11, 0.0, 3), 1) == 1.7
    assert round(equalisation_pressure(2.2, 11, 0.6, 3), 1) != 1.7


@pytest.mark.parametrize("thermo", ["isothermal", "adiabatic"])
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("actuator", ["valve", "disc"])
def test_simulation_ends_at_eq_4_4(thermo, case, actuator):
    chamber_gauge, expected = CASES[case]
    act = Valve(b=0.4) if actuator == "valve" else BurstDisc(area_m2=150e-6)
    w = Wheel(act, thermo=thermo, chamber_bar_gauge=chamber_gauge)
    w.trigger(0.0)
    w.advance_to(60.0)
    s = w.state_at()
    assert round(s.tyre_bar_gauge, 3) == expected
    assert s.chamber_bar_gauge == pytest.approx(s.tyre_bar_gauge, abs=1e-6)


def test_seed_valve_conductance_and_area():
    """90 l/min ANR at 8 bar gauge -> C = 0.166 dm^3/(s bar), A_eff = 0.84 mm^2, d_eff = 1.0 mm."""
    c = seed_valve_sonic_conductance_m3_per_s_pa()
    assert c * 1e3 * 1e5 == pytest.approx(0.166, abs=0.0005)
    # independent: choked flow of an ideal nozzle, qm = A p sqrt(gamma/(R T)) (2/(gamma+1))^3
    R, T = 287.05287, 293.15
    flux = math.sqrt(GAMMA / (R * T)) * (2 / (GAMMA + 1)) ** ((GAMMA + 1) / (2 * (GAMMA - 1)))
    area = c * 1.185 / flux
    assert area * 1e6 == pytest.approx(0.84, abs=0.01)
    assert 2 * math.sqrt(area / math.pi) * 1e3 == pytest.approx(1.0, abs=0.05)
    assert nozzle_sonic_conductance_m3_per_s_pa(area) == pytest.approx(c, rel=1e-12)


# pneumatics.md, case A with the seed's valve, b = 0.3-0.5 (reference rounded to 0.1 s)
VALVE_TIMES = {
    "isothermal": {0.5: (3.8, 4.1), 0.9: (8.2, 9.2), 0.99: (10.5, 12.0)},
    "adiabatic": {0.5: (2.7, 3.0), 0.9: (5.9, 6.6), 0.99: (7.6, 8.6)},
}
ROUNDING_S = 0.05


@pytest.mark.parametrize("thermo", ["isothermal", "adiabatic"])
def test_valve_equalisation_times_case_a(thermo):
    times = {}
    for b in (0.3, 0.4, 0.5):
        w = Wheel(Valve(b=b, delay_s=0.0), thermo=thermo, chamber_bar_gauge=0.6)
        w.trigger(0.0)
        w.advance_to(30.0)
        times[b] = w.equalisation_times_s
        for frac, (lo, hi) in VALVE_TIMES[thermo].items():
            assert lo - ROUNDING_S <= times[b][frac] <= hi + ROUNDING_S, (b, frac, times[b][frac])
    # the range's ends are the ends of b: larger b, faster (more of the exchange is choked)
    for frac in (0.5, 0.9, 0.99):
        assert times[0.3][frac] > times[0.4][frac] > times[0.5][frac]
        assert times[0.3][frac] == pytest.approx(VALVE_TIMES[thermo][frac][1], abs=ROUNDING_S)
        assert times[0.5][frac] == pytest.approx(VALVE_TIMES[thermo][frac][0], abs=ROUNDING_S)


def test_times_scale_as_one_over_c_and_the_delay_adds():
    w1 = Wheel(Valve(delay_s=0.0), chamber_bar_gauge=0.6)
    w2 = Wheel(Valve(sonic_conductance_m3_per_s_pa=2 * seed_valve_sonic_conductance_m3_per_s_pa(), delay_s=0.0),
               chamber_bar_gauge=0.6)
    w3 = Wheel(Valve(delay_s=0.010), chamber_bar_gauge=0.6)
    for w in (w1, w2, w3):
        w.trigger(1.0)
        w.advance_to(30.0)
    for f in (0.5, 0.9, 0.99):
        assert (w2.equalisation_times_s[f] - 1.0) == pytest.approx((w1.equalisation_times_s[f] - 1.0) / 2, rel=1e-5)
        assert w3.equalisation_times_s[f] == pytest.approx(w1.equalisation_times_s[f] + 0.010, rel=1e-6)
    # nothing happens before the valve has switched
    assert w3.tyre_pressure_bar_gauge(1.0099) == pytest.approx(2.2, abs=1e-12)
    assert w3.t_open_s == pytest.approx(1.010)
    assert w3.tyre_pressure_bar_gauge(1.5) < 2.2


@pytest.mark.parametrize("target_s,area_lo_mm2,area_hi_mm2", [(0.050, 97.0, 220.0), (0.200, 24.0, 55.0)])
def test_burst_disc_areas_from_pneumatics_md(target_s, area_lo_mm2, area_hi_mm2):
    """The upper area reaches 90 % within the target for every model; the lower area is the
    adiabatic (fastest) limit: it just reaches 90 % at the target (within 2 %)."""
    def t90(area_mm2, thermo, cd=1.0):
        w = Wheel(BurstDisc(area_m2=area_mm2 * 1e-6 / cd, cd=cd, delay_s=0.0), thermo=thermo,
                  chamber_bar_gauge=0.6)
        w.trigger(0.0)
        w.advance_to(2.0)
        return w.equalisation_times_s[0.9]

    for thermo in ("isothermal", "adiabatic"):
        assert t90(area_hi_mm2, thermo) <= target_s
        assert t90(area_hi_mm2, thermo, cd=0.6) == pytest.approx(t90(area_hi_mm2, thermo), rel=1e-6)
    assert t90(area_lo_mm2, "adiabatic") == pytest.approx(target_s, rel=0.02)
    assert t90(area_lo_mm2, "isothermal") > target_s
    # and the diameters: d = 11-17 mm at Cd = 1 for 50 ms
    if target_s == 0.050:
        for d_mm in (11.0, 17.0):
            assert math.pi * d_mm ** 2 / 4 == pytest.approx({11.0: area_lo_mm2, 17.0: area_hi_mm2}[d_mm], rel=0.05)


def test_burst_disc_delay_and_once_only():
    disc = BurstDisc(diameter_m=0.014, cd=0.6, delay_s=0.002)
    w = Wheel(disc, thermo="adiabatic", chamber_bar_gauge=0.6)
    assert w.trigger(0.1) == pytest.approx(0.102)
    assert w.trigger(0.2) == pytest.approx(0.102)          # already burst
    w.advance_to(0.3)
    assert w.tyre_pressure_bar_gauge(0.1019) == 2.2
    with pytest.raises(TypeError):
        w.close(0.3)


@settings(max_examples=15, deadline=None)
@given(p1=st.floats(1.5, 3.5), p2=st.floats(-0.8, 1.2), v1=st.floats(5, 30), v2=st.floats(1, 10),
       thermo=st.sampled_from(["isothermal", "adiabatic"]))
def test_conservation(p1, p2, v1, v2, thermo):
    w = Wheel(Valve(delay_s=0.0, b=0.35), thermo=thermo, tyre_volume_l=v1, chamber_volume_l=v2,
              tyre_bar_gauge=p1, chamber_bar_gauge=p2)
    m0, e0 = w.total_mass_kg(), w.internal_energy_j()
    w.trigger(0.0)
    w.advance_to(60.0)
    for t in (0.0, 0.3, 1.0, 3.0, 10.0, 60.0):
        assert w.total_mass_kg(t) == pytest.approx(m0, rel=1e-8)
        # isothermal: Sum pV = m R T conserved too; adiabatic: Sum pV/(gamma-1) = U
        assert w.internal_energy_j(t) == pytest.approx(e0, rel=1e-7)
    s = w.state_at()
    assert s.tyre_bar_gauge == pytest.approx(equalisation_pressure(p1, v1, p2, v2), abs=1e-5)


def test_adiabatic_tyre_gas_expands_isentropically():
    """The gas left in the tyre expands reversibly: T1 = T0 (p1/p1_0)^((gamma-1)/gamma);
    the chamber gas is heated (mixing and compression)."""
    w = Wheel(BurstDisc(area_m2=150e-6), thermo="adiabatic", chamber_bar_gauge=0.6)
    w.trigger(0.0)
    w.advance_to(1.0)
    for t in (0.01, 0.03, 1.0):
        s = w.state_at(t)
        ratio = (s.tyre_bar_gauge + P_ATM_BAR) / (2.2 + P_ATM_BAR)
        assert s.tyre_temperature_k == pytest.approx(293.15 * ratio ** ((GAMMA - 1) / GAMMA), rel=1e-6)
    end = w.state_at()
    assert end.tyre_temperature_k < 293.15 < end.chamber_temperature_k
    iso = Wheel(BurstDisc(area_m2=150e-6), thermo="isothermal", chamber_bar_gauge=0.6)
    iso.trigger(0.0)
    iso.advance_to(1.0)
    assert iso.state_at().tyre_temperature_k == 293.15


def test_valve_close_freezes_the_exchange_and_queries():
    w = Wheel(Valve(delay_s=0.005), chamber_bar_gauge=0.0)
    w.trigger(0.0)
    w.close(2.0)
    w.advance_to(5.0)
    p_closed = w.tyre_pressure_bar_gauge(2.005)
    assert w.tyre_pressure_bar_gauge(4.0) == pytest.approx(p_closed, abs=1e-12)
    assert 1.729 < p_closed < 2.2
    assert not w.state_at(3.0).link_open and w.state_at(1.0).link_open
    # dense output between steps is continuous with the step ends
    assert w.tyre_pressure_bar_gauge(1.0) > w.tyre_pressure_bar_gauge(1.5) > p_closed
    with pytest.raises(ValueError):
        w.state_at(5.1)
    with pytest.raises(ValueError):
        w.trigger(4.0)


def test_co_simulation_steps_match_one_long_run():
    w1 = Wheel(Valve(), thermo="adiabatic", chamber_bar_gauge=0.6)
    w2 = Wheel(Valve(), thermo="adiabatic", chamber_bar_gauge=0.6)
    w1.trigger(0.1)
    w2.trigger(0.1)
    w1.advance_to(3.0)
    for _ in range(3000):
        w2.step(0.001)
    for t in (0.5, 1.0, 2.999):
        assert w2.tyre_pressure_bar_gauge(t) == pytest.approx(w1.tyre_pressure_bar_gauge(t), abs=1e-6)
