"""TST_Command SelfTest (firmware/gateway/gw_selftest.c): the gateway checks
what it can without opening a valve and answers with one GW_SelfTest frame.

Host level, the pure logic: its known answers are the independent oracle's
(harness/oracle.py), its rim check is seed Eq. 4.4 computed here with the
plant's own equalisation (plant/pneumatics.py), its calibration verdicts are
the table of the DBC's comment. On the bench, every failure it is meant to
find is made and seen from the bus: a chamber that has filled, a dead
transmitter, a calibration block torn by a power cut; and it never runs while
a trigger could be needed.
"""
from __future__ import annotations

import ctypes
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import test_gateway_decision as gd
from harness import cosim, dbc, oracle, paths
from harness.bench import Bench
from plant import pneumatics
from test_gateway_command_auth import CommandSender

ST = dbc.message("GW_SelfTest")
WHEELS = ("FL", "FR", "RL", "RR")
KAT_COUNT = 7
KAT_TOL_MM = 5
BUDGET_US = 0.5 * dbc.message("SNS_Object").cycle_time * 1000   # half a sensor period
MIN_DROP_BAR = 0.25
MAX_AGE_100MS = 10
PRESSURE_FAULT = 0xFFFF
VALVE_STATE_MASK, CTR_FAULT, SENSOR_FAULT = 0x0F, 0x20, 0x40    # docs/radio_protocol.md
ATM_MBAR = 1013.25
# ISO 14229-2 (UDS) P2server_max default: a server answers a request within 50 ms
P2_SERVER_MAX_S = 0.050
RIM_READY, RIM_STALE, RIM_VALVE, RIM_SENSOR, RIM_DROP = range(5)
TYRE_BAR, CHAMBER_BAR = 2.2, 0.6        # the seed's rim, case A of docs/plant.md


# --- the host build ------------------------------------------------------------

class State(ctypes.Structure):
    _fields_ = [(n, ctypes.c_float) for n in ("v_mps", "a0_mps2", "gap_m", "v_obst_mps", "d_obst_mps2")]


class Cal(ctypes.Structure):
    _fields_ = [(n, ctypes.c_float) for n in ("d_max_mps2", "t_dead_s", "t_ramp_s")]


class GwCal(ctypes.Structure):
    _fields_ = [(n, ctypes.c_uint16) for n in ("d_max_cmps2", "t_dead_ms", "t_ramp_ms")]


class SelfTest(ctypes.Structure):
    _fields_ = [("running", ctypes.c_bool), ("next_kat", ctypes.c_uint8), ("seq", ctypes.c_uint8),
                ("run_seq", ctypes.c_uint8), ("kat_ok", ctypes.c_bool), ("kat_err_mm", ctypes.c_uint16), ("kat_time_units", ctypes.c_uint16)]


class RimStatus(ctypes.Structure):
    _fields_ = [("age_100ms", ctypes.c_uint8), ("valve", ctypes.c_uint8), ("tyre_mbar", ctypes.c_uint16),
                ("chamber_mbar", ctypes.c_uint16)] + [(n, ctypes.c_uint8) for n in
                                                       ("rej_mic", "rej_replay", "rej_addr", "rej_format")]


class Rims(ctypes.Structure):
    _fields_ = [("rim", RimStatus * 4)]


class Report(ctypes.Structure):
    _fields_ = [("result", ctypes.c_uint8), ("criterion_ok", ctypes.c_bool), ("link_ok", ctypes.c_bool),
                ("cal", ctypes.c_uint8), ("rims_ready", ctypes.c_uint8), ("rim_why", ctypes.c_uint8 * 4),
                ("seq", ctypes.c_uint8), ("kat_err_mm", ctypes.c_uint16), ("kat_time_units", ctypes.c_uint16),
                ("kat_states", ctypes.c_uint8)]


@pytest.fixture(scope="module")
def lib(gateway_host_lib):
    lib = ctypes.CDLL(str(gateway_host_lib))
    P = ctypes.POINTER
    lib.gw_selftest_kat_state.argtypes = [ctypes.c_uint8, P(State), P(Cal), P(ctypes.c_int32)]
    lib.gw_selftest_kat_step.argtypes = [P(SelfTest)]
    lib.gw_selftest_kat_step.restype = ctypes.c_bool
    lib.gw_selftest_kat_timed.argtypes = [P(SelfTest), ctypes.c_uint16]
    lib.gw_selftest_rim.argtypes = [P(RimStatus)]
    lib.gw_selftest_rim.restype = ctypes.c_uint8
    lib.gw_selftest_drop_mbar.argtypes = [ctypes.c_uint16, ctypes.c_uint16]
    lib.gw_selftest_drop_mbar.restype = ctypes.c_uint16
    lib.gw_selftest_cal.argtypes = [ctypes.c_uint8, P(GwCal), P(GwCal)]
    lib.gw_selftest_cal.restype = ctypes.c_uint8
    lib.gw_selftest_finish.argtypes = [P(SelfTest), ctypes.c_uint8, ctypes.c_bool, P(Rims), P(Report)]
    lib.gw_selftest_refusal.argtypes = [P(SelfTest), ctypes.c_uint8, P(Report)]
    lib.gw_selftest_begin.argtypes = [P(SelfTest)]
    lib.gw_selftest_abort.argtypes = [P(SelfTest), P(Report)]
    lib.gw_frames_selftest.argtypes = [ctypes.c_char_p, ctypes.c_size_t, P(Report), ctypes.c_uint8]
    lib.gw_frames_selftest.restype = ctypes.c_int
    return lib


def kat(lib, i):
    s, c, mm = State(), Cal(), ctypes.c_int32()
    lib.gw_selftest_kat_state(i, ctypes.byref(s), ctypes.byref(c), ctypes.byref(mm))
    return s, c, mm.value


def oracle_of(s: State, c: Cal) -> oracle.OracleResult:
    return oracle.min_gap(s.v_mps, s.a0_mps2, s.gap_m, s.v_obst_mps, s.d_obst_mps2,
                          oracle.Calibration(c.d_max_mps2, c.t_dead_s, c.t_ramp_s))


def test_the_known_answers_are_the_oracle_s(lib):
    """Each stored minimum gap is the oracle's for the very float32 inputs, to
    the mm; and each state is clear of the +-0.3 m band, so its verdict is
    defined (docs/decision.md)."""
    for i in range(KAT_COUNT):
        s, c, want_mm = kat(lib, i)
        assert (c.d_max_mps2, c.t_dead_s, c.t_ramp_s) == pytest.approx(
            (oracle.D_MAX_MPS2, oracle.T_DEAD_S, oracle.T_RAMP_S))
        r = oracle_of(s, c)
        assert abs(r.min_gap_m * 1000 - want_mm) <= 1.0, (i, r.min_gap_m, want_mm)
        assert abs(r.min_gap_m) > gd.BAND_M, i


def test_the_known_answers_cover_the_seed_s_cases_and_the_build_up(lib):
    """Seed 2.3.3's three obstacle cases, the ego before, during and after its
    build-up, both verdicts."""
    cases, phases, verdicts = set(), set(), set()
    for i in range(KAT_COUNT):
        s, c, _ = kat(lib, i)
        r = oracle_of(s, c)
        if s.v_obst_mps == 0:
            cases.add("standing")
        elif s.d_obst_mps2 == 0:
            cases.add("constant speed")
        elif s.v_obst_mps / s.d_obst_mps2 < r.t_ego_stop_s:
            cases.add("stops first")
        else:
            cases.add("decelerating")
        phases.add("dead" if s.a0_mps2 == 0 else "at d_max" if s.a0_mps2 >= c.d_max_mps2 else "build-up")
        verdicts.add(r.collision)
    assert cases == {"standing", "constant speed", "stops first", "decelerating"}
    assert phases == {"dead", "build-up", "at d_max"} and verdicts == {True, False}


def test_the_host_build_passes_its_known_answers_and_the_budget_is_checked(lib):
    t = SelfTest(running=True, kat_ok=True, seq=1, run_seq=1)
    steps = 0
    while not lib.gw_selftest_kat_step(ctypes.byref(t)):
        lib.gw_selftest_kat_timed(ctypes.byref(t), 100)
        steps += 1
    assert steps + 1 == KAT_COUNT and t.kat_ok and t.kat_err_mm <= KAT_TOL_MM
    # one run over the budget (Timer1: 4 us per unit) fails the criterion
    lib.gw_selftest_kat_timed(ctypes.byref(t), int(BUDGET_US // 4))
    assert t.kat_ok
    lib.gw_selftest_kat_timed(ctypes.byref(t), int(BUDGET_US // 4) + 1)
    assert not t.kat_ok and t.kat_time_units == int(BUDGET_US // 4) + 1


def expected_rim(age: int, valve: int, tyre: int, chamber: int) -> int | None:
    """The readiness by the DBC's comment, with seed Eq. 4.4 (plant/pneumatics.py);
    None within 1 mbar of the drop's threshold (integer mbar in the firmware)."""
    if age > MAX_AGE_100MS:
        return RIM_STALE
    if valve & CTR_FAULT or valve & VALVE_STATE_MASK:
        return RIM_VALVE
    if valve & SENSOR_FAULT or PRESSURE_FAULT in (tyre, chamber):
        return RIM_SENSOR
    p_eq = pneumatics.equalisation_pressure(tyre, pneumatics.TYRE_VOLUME_L, chamber, pneumatics.CHAMBER_VOLUME_L)
    drop_mbar = max(0.0, tyre - p_eq)
    if abs(drop_mbar - MIN_DROP_BAR * 1000) < 1.0:
        return None
    return RIM_READY if drop_mbar >= MIN_DROP_BAR * 1000 else RIM_DROP


@settings(max_examples=3000, deadline=None)
@given(age=st.integers(0, 255), valve=st.sampled_from([0, 1, 2, 0x10, 0x20, 0x40, 0x80, 0x81]),
       tyre=st.one_of(st.integers(0, 0xFFFE), st.just(PRESSURE_FAULT)),
       chamber=st.one_of(st.integers(0, 0xFFFE), st.just(PRESSURE_FAULT)))
def test_rim_readiness_is_seed_eq_4_4_and_the_status_flags(lib, age, valve, tyre, chamber):
    want = expected_rim(age, valve, tyre, chamber)
    got = lib.gw_selftest_rim(ctypes.byref(RimStatus(age, valve, tyre, chamber)))
    if want is not None:
        assert got == want
    if PRESSURE_FAULT not in (tyre, chamber):
        p_eq = pneumatics.equalisation_pressure(tyre, pneumatics.TYRE_VOLUME_L, chamber, pneumatics.CHAMBER_VOLUME_L)
        assert abs(lib.gw_selftest_drop_mbar(tyre, chamber) - max(0.0, tyre - p_eq)) < 1.0


def test_the_seed_rim_is_ready_and_a_chamber_at_1_2_bar_is_not(lib):
    def mbar(bar_gauge):
        return round(bar_gauge * 1000 + ATM_MBAR)
    assert lib.gw_selftest_rim(ctypes.byref(RimStatus(0, 0, mbar(TYRE_BAR), mbar(0.0)))) == RIM_READY
    assert lib.gw_selftest_rim(ctypes.byref(RimStatus(0, 0, mbar(TYRE_BAR), mbar(CHAMBER_BAR)))) == RIM_READY
    assert lib.gw_selftest_rim(ctypes.byref(RimStatus(0, 0, mbar(TYRE_BAR), mbar(1.2)))) == RIM_DROP
    assert lib.gw_selftest_rim(None) == RIM_STALE           # nothing relayed yet
    assert lib.gw_selftest_rim(ctypes.byref(RimStatus(0xFF, 0, mbar(TYRE_BAR), mbar(0.0)))) == RIM_STALE


@pytest.mark.parametrize("source,stored,in_use,want", [
    (0, (900, 50, 200), (900, 50, 200), "Stored"),
    (0, (600, 50, 200), (900, 50, 200), "Mismatch"),
    (1, (900, 50, 200), (900, 50, 200), "Defaults"),
    (1, (900, 50, 200), (600, 50, 200), "Mismatch"),       # erased under a calibration in use
    (2, (900, 50, 200), (900, 50, 200), "Corrupt"),
])
def test_calibration_verdicts(lib, source, stored, in_use, want):
    names = ST.get_signal_by_name("STR_Calibration").choices
    got = lib.gw_selftest_cal(source, ctypes.byref(GwCal(*stored)), ctypes.byref(GwCal(*in_use)))
    assert str(names[got]) == want


def test_the_frame_carries_the_report_with_its_e2e(lib):
    t = SelfTest(running=True, kat_ok=True, seq=1, run_seq=1)
    while not lib.gw_selftest_kat_step(ctypes.byref(t)):
        pass
    lib.gw_selftest_kat_timed(ctypes.byref(t), 333)
    rims = Rims()
    for w in range(4):
        rims.rim[w] = RimStatus(1, 0, 3213, 1013 if w != 2 else 2613)
    rep = Report()
    lib.gw_selftest_finish(ctypes.byref(t), 1, True, ctypes.byref(rims), ctypes.byref(rep))
    buf = ctypes.create_string_buffer(8)
    assert lib.gw_frames_selftest(buf, 8, ctypes.byref(rep), 21) == 8
    assert dbc.e2e_ok(ST, buf.raw)
    m = ST.decode(buf.raw)
    assert m["STR_AliveCounter"] == 21 % 16 and m["STR_TestSeq"] == 1
    assert (str(m["STR_Result"]), str(m["STR_Criterion"]), str(m["STR_Link"]), str(m["STR_Calibration"])) == \
        ("Fail", "Pass", "Ok", "Defaults")
    assert [str(m[f"STR_RimReady{w}"]) for w in WHEELS] == ["Ready", "Ready", "NotReady", "Ready"]
    assert m["STR_CriterionTime"] == 333 * 4 and m["STR_CriterionStates"] == KAT_COUNT
    assert m["STR_CriterionError"] <= KAT_TOL_MM
    # a refusal carries its result and the next sequence number only
    lib.gw_selftest_refusal(ctypes.byref(t), 2, ctypes.byref(rep))
    lib.gw_frames_selftest(buf, 8, ctypes.byref(rep), 22)
    m = ST.decode(buf.raw)
    assert (str(m["STR_Result"]), m["STR_TestSeq"], m["STR_CriterionStates"]) == ("RefusedMoving", 2, 0)


def test_sequence_numbers_are_the_commands_(lib):
    """A refusal during a test takes the next number; the test keeps its own,
    finished or aborted."""
    t, rep = SelfTest(), Report()
    lib.gw_selftest_begin(ctypes.byref(t))                  # command 1
    lib.gw_selftest_refusal(ctypes.byref(t), 3, ctypes.byref(rep))     # command 2, busy
    assert rep.seq == 2 and t.running
    lib.gw_selftest_abort(ctypes.byref(t), ctypes.byref(rep))
    assert (rep.seq, rep.result, rep.kat_states, t.running) == (1, 2, 0, False)
    lib.gw_selftest_begin(ctypes.byref(t))                  # command 3
    while not lib.gw_selftest_kat_step(ctypes.byref(t)):
        pass
    lib.gw_selftest_finish(ctypes.byref(t), 0, True, None, ctypes.byref(rep))
    assert (rep.seq, rep.result, rep.rims_ready, list(rep.rim_why)) == (3, 1, 0, [RIM_STALE] * 4)


# --- on the bench -------------------------------------------------------------

def selftest_frames(b: Bench):
    out = []
    for e in b.can_frames():
        if e.fields["src"] == "gateway" and int(str(e.fields["id"]), 16) == ST.frame_id:
            data = bytes.fromhex(str(e.fields["data"]))
            assert dbc.e2e_ok(ST, data)
            out.append((e.t_s, ST.decode(data)))
    return out


def rims_at(b: Bench, chamber_bar: dict[str, float] | None = None):
    for chip in paths.RIMS:
        b.set_adc(chip, cosim.ADC_CH_TYRE, cosim.adc_pin_mv(TYRE_BAR))
        b.set_adc(chip, cosim.ADC_CH_CHAMBER, cosim.adc_pin_mv((chamber_bar or {}).get(chip, CHAMBER_BAR)))


# AT90CAN128 datasheet, EEPROM programming time 8.5 ms a byte: the 10-byte
# calibration block and the freshness value's slot (eeprom_counter.c), twice over
EE_BYTE_S = 8.5e-3
CAL_WRITE_S = 2 * (10 + 8) * EE_BYTE_S
RELAYED_S = 1.2     # every rim polled at least twice and relayed (polls every 125 ms from 100 ms)


def self_test(b: Bench, t: CommandSender):
    """Send SelfTest; its answer, and how long after the command it came."""
    n = len(selftest_frames(b))
    t0 = b.t_s
    t.send(gd.SELF_TEST)
    b.run(P2_SERVER_MAX_S)
    new = selftest_frames(b)[n:]
    assert len(new) == 1, new
    return new[0][1], new[0][0] - t0


def ready(m) -> list[str]:
    return [w for w in WHEELS if str(m[f"STR_RimReady{w}"]) == "Ready"]


def test_a_sound_chain_at_standstill_passes_within_p2():
    with Bench() as b:
        rims_at(b)
        b.run(RELAYED_S)
        t = CommandSender(b)
        m, dt = self_test(b, t)
        assert str(m["STR_Result"]) == "Pass", m
        assert (str(m["STR_Criterion"]), str(m["STR_Link"]), str(m["STR_Calibration"])) == \
            ("Pass", "Ok", "Defaults")                  # the bench image's block is erased
        assert ready(m) == list(WHEELS)
        assert m["STR_CriterionStates"] == KAT_COUNT and m["STR_CriterionError"] <= KAT_TOL_MM
        # the AVR's own clock: at least the criterion's instructions, at most the budget
        assert 0 < m["STR_CriterionTime"] <= BUDGET_US
        assert dt <= P2_SERVER_MAX_S
        print(f"self test answered {dt * 1e3:.1f} ms after the command; longest criterion run "
              f"{m['STR_CriterionTime']} us, error {m['STR_CriterionError']} mm")
        # with a calibration of its own, stored, the block reads back as Stored
        t.send(gd.SET_CAL, (1 << 6) | 32)               # D_max 8 m/s^2
        b.run(CAL_WRITE_S)                              # the background EEPROM write
        m, _ = self_test(b, t)
        assert (str(m["STR_Result"]), str(m["STR_Calibration"]), m["STR_TestSeq"]) == ("Pass", "Stored", 2)


def test_it_never_runs_while_a_trigger_could_be_needed():
    """Driving forward above the trigger's floor: refused, nothing run; at
    standstill (valid dynamics) it runs; moving off during the test aborts it."""
    with Bench() as b:
        rims_at(b)
        b.run(RELAYED_S)
        t, d = CommandSender(b), gd.Drive(b)
        d.drive(gd.following(20.0, 40.0), 5)
        m, _ = self_test(b, t)
        assert (str(m["STR_Result"]), m["STR_CriterionStates"], m["STR_TestSeq"]) == ("RefusedMoving", 0, 1)
        d.drive(gd.following(0.0, 10.0), 5)             # standstill, dynamics valid
        m, _ = self_test(b, t)
        assert (str(m["STR_Result"]), m["STR_TestSeq"]) == ("Pass", 2)
        # a second command while the first still runs is refused as busy
        n = len(selftest_frames(b))
        t.send(gd.SELF_TEST)
        t.send(gd.SELF_TEST)
        b.run(P2_SERVER_MAX_S)
        got = [(str(m["STR_Result"]), m["STR_TestSeq"]) for _, m in selftest_frames(b)[n:]]
        assert sorted(got) == [("Pass", 3), ("RefusedBusy", 4)], got
        lines = [s for _, s in b.uart_lines("gateway") if s.startswith("selftest ")]
        assert re.search(r"seq=1 result=refused-moving$", lines[0])


def test_it_is_aborted_when_the_vehicle_moves_off():
    with Bench() as b:
        rims_at(b)
        b.run(RELAYED_S)
        t, d = CommandSender(b), gd.Drive(b)
        d.drive(gd.following(2.5, 10.0), 5)             # rolling at 9 km/h: below the trigger's floor
        n = len(selftest_frames(b))
        t.send(gd.SELF_TEST)                            # 3 ms: the MAC, then one state per 1 ms tick
        # moving off past 10 km/h: 3 m/s, a change the ESC speed's history check
        # allows (20 m/s^2 x 10 ms + 0.5 m/s; a jump from standstill to 72 km/h it drops)
        d.step(gd.Sample(3.0, 0.0, 40.0, 3.0, 0.0))
        b.run(P2_SERVER_MAX_S)
        got = [(str(m["STR_Result"]), m["STR_TestSeq"]) for _, m in selftest_frames(b)[n:]]
        assert got == [("RefusedMoving", 1)], got
        lines = [s for _, s in b.uart_lines("gateway") if s.startswith(("command code=4", "selftest "))]
        assert " authentic " in lines[0] and lines[1].endswith("seq=1 result=refused-moving"), lines


def test_a_chamber_that_has_filled_is_found():
    """Rear-left chamber at 1.2 bar: opening would lower its tyre by
    (2.2 - 1.2) x 3 / 14 = 0.21 bar (Eq. 4.4), less than 0.25; the others, at
    0.6 bar, by 0.34."""
    p_eq = pneumatics.equalisation_pressure(TYRE_BAR, pneumatics.TYRE_VOLUME_L, 1.2, pneumatics.CHAMBER_VOLUME_L)
    assert TYRE_BAR - p_eq < MIN_DROP_BAR
    p_eq = pneumatics.equalisation_pressure(TYRE_BAR, pneumatics.TYRE_VOLUME_L, CHAMBER_BAR,
                                            pneumatics.CHAMBER_VOLUME_L)
    assert TYRE_BAR - p_eq > MIN_DROP_BAR + 0.05        # far beyond the ADC's 0.012 bar
    with Bench() as b:
        rims_at(b, {"rim_rl": 1.2})
        b.run(RELAYED_S)
        m, _ = self_test(b, CommandSender(b))
        assert str(m["STR_Result"]) == "Fail" and ready(m) == ["FL", "FR", "RR"]
        assert str(m["STR_Criterion"]) == "Pass" and str(m["STR_Link"]) == "Ok"
        line = [s for _, s in b.uart_lines("gateway") if s.startswith("selftest ")][-1]
        assert " RL=drop " in line + " "


def test_a_dead_transmitter_fails_the_link_and_every_rim():
    with Bench({"transmitter": paths.test_image("busy_atmega128rfa1")}) as b:
        b.run(RELAYED_S)
        m, _ = self_test(b, CommandSender(b))
        assert (str(m["STR_Result"]), str(m["STR_Link"])) == ("Fail", "Lost")
        assert ready(m) == [] and str(m["STR_Criterion"]) == "Pass"


@pytest.mark.parametrize("cut", ["power_cut", "reset"])
def test_a_calibration_block_torn_by_a_power_cut_or_reset_is_found(cut):
    """A power cut or a reset (brown-out, watchdog) while the block is written
    (one byte per 8.5 ms, CRC last): the next boot runs on the defaults, and the
    self test says Corrupt; the freshness store (two slots) survives, so the
    tester's next command is still authentic."""
    with Bench() as b:
        rims_at(b)
        b.run(0.3)
        t = CommandSender(b)
        t.send(gd.SET_CAL, (1 << 6) | 32)
        b.run_until_uart("gateway", r"^cal set ", within_s=0.05)
        b.run(3.5 * EE_BYTE_S)                          # 3 bytes written, the 4th in flight
        if cut == "power_cut":
            b.power_cut("gateway", 0.001)
        else:
            b.reset("gateway")
        b.run(RELAYED_S)
        boot = [s for _, s in b.uart_lines("gateway") if s.startswith("cal src=")]
        assert boot[-1].startswith("cal src=default-corrupt"), boot
        auth = [s for _, s in b.uart_lines("gateway") if s.startswith("auth fv=")]
        assert "error" not in auth[-1], auth
        t.fv = max(t.fv, int(re.search(r"auth fv=(\d+)", auth[-1]).group(1)))
        m, _ = self_test(b, t)
        assert (str(m["STR_Result"]), str(m["STR_Calibration"])) == ("Fail", "Corrupt"), m
        assert ready(m) == list(WHEELS)
        if cut == "power_cut":
            cuts = [e for e in b.select("eeprom", "gateway") if "write_cut" in str(e)]
            assert cuts, "the power cut found no write in flight"


def test_an_unauthentic_self_test_is_not_answered():
    with Bench() as b:
        b.run(0.3)
        t = CommandSender(b)
        t.send(gd.SELF_TEST, key=b"not-the-key-0001", fv=1)
        b.run(P2_SERVER_MAX_S)
        assert selftest_frames(b) == []
