"""Host tests that kill mutants the other host tests let live (docs/mutation.md):
the gateway's decision logic (gw_logic.c in libgateway_logic.so, the same
source as the gateway's image) on the tester's commands and GW_State, which
only bench tests and the fuzz target reached before. Expected values come from
the DBC (command codes, GW_State's value table) and docs/can_database.md
(the SetCalibration parameter, the calibration ranges of gw_cal.h).
"""
from __future__ import annotations

import ctypes

import pytest

from harness import dbc
from test_gateway_timing import ESC, ESC_DRIVE, SNS, SNS_OBJ, Rx, lib  # noqa: F401

CMD = dbc.message("TST_Command")
STATE = {str(v): int(k) for k, v in dbc.message("GW_Status").get_signal_by_name("GW_State").choices.items()}
CODE = {str(v): int(k) for k, v in CMD.get_signal_by_name("CMD_Code").choices.items()}
NONE, STORE_CAL, RESET_COUNTERS, SELF_TEST = range(4)        # enum gw_cmd_action (gw_logic.h)
CH_DYNAMICS = 1
CONFIRM_FRAMES = 2                      # gw_logic.h GW_CONFIRM_FRAMES
# docs/can_database.md, SetCalibration: bits 7-6 item, bits 5-0 value
CAL_DEFAULTS, CAL_D_MAX, CAL_T_DEAD, CAL_T_RAMP = range(4)
DEFAULT_CAL = (900, 50, 200)            # D_max 9 m/s^2 [0.01 m/s^2], t_d 50 ms, t_r 200 ms (gw_cal.h)


class Gw:
    """rx_check and gw_logic wired as main.c does: commands through the
    acceptance checks, then to gw_logic_on_command()."""

    def __init__(self, lib):  # noqa: F811
        L = lib
        L.gw_logic_on_command.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_bool]
        L.gw_logic_on_command.restype = ctypes.c_uint8
        L.gw_logic_trigger_possible.argtypes = [ctypes.c_void_p]
        L.gw_logic_trigger_possible.restype = ctypes.c_bool
        L.gw_logic_set_link_fault.argtypes = [ctypes.c_void_p, ctypes.c_bool]
        L.gw_logic_set_link_fault.restype = None
        self.lib = L
        self.rx = Rx(L)
        cal = ctypes.create_string_buffer(16)
        L.gw_cal_defaults(cal)
        self.logic = ctypes.create_string_buffer(L.gw_logic_state_size())
        L.gw_logic_init(self.logic, cal, 0)
        self.cmd_counter = 0

    def command(self, t_ms: float, code: int, param: int = 0, authentic: bool = True) -> int:
        res = self.rx.send(CMD, t_ms, counter=self.cmd_counter, CMD_Code=code, CMD_Param=param)
        self.cmd_counter += 1
        assert res in (0, 1), f"TST_Command rejected by rx_check ({res})"
        return self.lib.gw_logic_on_command(self.logic, self.rx.buf, authentic)

    def tick(self, t_ms: float) -> int:
        self.rx.poll(t_ms)
        self.lib.gw_logic_tick(self.logic, self.rx.buf, round(t_ms))
        return self.lib.gw_logic_status(self.logic).contents.state

    def cal(self) -> tuple[int, int, int]:
        c = (ctypes.c_uint16 * 3).from_buffer(self.logic)       # struct gw_logic starts with gw_cal
        return tuple(c)

    def feed(self, t0_ms: float, n: int, esc=ESC_DRIVE) -> None:
        """n cycles of valid sensor and dynamics frames, 10 ms apart, ticked."""
        for k in range(n):
            t = t0_ms + 10.0 * k
            assert self.rx.send(ESC, t, **esc) in (0, 1)
            assert self.rx.send(SNS, t + 1, **SNS_OBJ) in (0, 1)
            self.tick(t + 2)


def test_an_unauthentic_command_is_never_acted_on(lib):  # noqa: F811
    g = Gw(lib)
    g.feed(0, 5)
    for k, (code, param) in enumerate(((CODE["Disarm"], 0), (CODE["ResetCounters"], 0), (CODE["SelfTest"], 0),
                                       (CODE["SetCalibration"], CAL_D_MAX << 6 | 10))):
        t = 50.0 + 20.0 * k
        assert g.command(t + 5, code, param, authentic=False) == NONE
        g.feed(t, 2)                                # the inputs stay fresh
        assert g.tick(t + 15) == STATE["Monitoring"]
        assert g.cal() == DEFAULT_CAL


def test_each_authentic_command_has_its_action(lib):  # noqa: F811
    g = Gw(lib)
    g.feed(0, 5)
    assert g.command(45, CODE["ResetCounters"]) == RESET_COUNTERS
    assert g.command(46, CODE["SelfTest"]) == SELF_TEST
    g.feed(50, 1)
    assert g.tick(53) == STATE["Monitoring"]
    assert g.command(55, CODE["Disarm"]) == NONE
    g.feed(60, 1)
    assert g.tick(63) == STATE["Disarmed"]
    assert g.command(65, CODE["Arm"]) == NONE
    g.feed(70, 1)
    assert g.tick(73) == STATE["Monitoring"]


@pytest.mark.parametrize("item, value, want", [
    (CAL_D_MAX, 10, (250, 50, 200)),            # 10 x 0.25 m/s^2
    (CAL_D_MAX, 60, (1500, 50, 200)),           # 15 m/s^2, the range's top
    (CAL_D_MAX, 63, None),                      # 15.75 m/s^2: out of range, refused
    (CAL_D_MAX, 3, None),                       # 0.75 m/s^2 < 1 m/s^2: refused
    (CAL_D_MAX, 4, (100, 50, 200)),             # 1 m/s^2, the range's bottom
    (CAL_T_DEAD, 0, (900, 0, 200)),             # 0 ms dead time
    (CAL_T_DEAD, 20, (900, 100, 200)),          # 20 x 5 ms
    (CAL_T_RAMP, 1, (900, 50, 10)),             # 10 ms, the range's bottom
    (CAL_T_RAMP, 0, None),                      # 0 ms ramp: refused
    (CAL_T_RAMP, 63, (900, 50, 630)),           # 63 x 10 ms
])
def test_set_calibration_scales_and_range_checks_each_item(lib, item, value, want):  # noqa: F811
    g = Gw(lib)
    got = g.command(0, CODE["SetCalibration"], item << 6 | value)
    assert got == (NONE if want is None else STORE_CAL)
    assert g.cal() == (DEFAULT_CAL if want is None else want)


def test_set_calibration_defaults_restores_them(lib):  # noqa: F811
    g = Gw(lib)
    assert g.command(0, CODE["SetCalibration"], CAL_T_DEAD << 6 | 30) == STORE_CAL
    assert g.cal() == (900, 150, 200)
    assert g.command(10, CODE["SetCalibration"], CAL_DEFAULTS << 6) == STORE_CAL
    assert g.cal() == DEFAULT_CAL


def test_gw_state_init_then_degraded_then_monitoring_and_fault(lib):  # noqa: F811
    g = Gw(lib)
    timeout_ms = SNS.dbc.attributes["TimeoutCycles"].value * SNS.cycle_time
    assert g.tick(timeout_ms) == STATE["Init"]                  # no input yet, within the timeout
    assert g.tick(timeout_ms + 1) == STATE["Degraded"]          # still none after it
    g.feed(timeout_ms + 10, 5)
    assert g.tick(timeout_ms + 60) == STATE["Monitoring"]
    g.lib.gw_logic_set_link_fault(g.logic, True)
    assert g.tick(timeout_ms + 61) == STATE["Fault"]
    g.lib.gw_logic_set_link_fault(g.logic, False)
    assert g.tick(timeout_ms + 62) == STATE["Monitoring"]


@pytest.mark.parametrize("direction, speed_kmh, want", [
    (1, 10.0, True), (1, 9.9, False), (1, 50.0, True),    # forward: from 10 km/h (gw_logic.h)
    (0, 50.0, False), (2, 50.0, False), (3, 50.0, False),  # standstill, reverse, unknown
])
def test_a_trigger_is_possible_only_driving_forward_from_10_kmh(lib, direction, speed_kmh, want):  # noqa: F811
    g = Gw(lib)
    for k in range(3):
        assert g.rx.send(ESC, 10.0 * k, ESC_DriveDirection=direction, ESC_VehicleSpeed=speed_kmh / 3.6,
                         ESC_LongAccel=0.0) in (0, 1)
    assert g.lib.rx_check_valid(g.rx.buf, CH_DYNAMICS)
    assert g.lib.gw_logic_trigger_possible(g.rx.buf) == want


def test_gw_decision_is_likely_before_the_confirmation_and_inevitable_at_it(lib):  # noqa: F811
    """GW_Status's GW_Decision (DBC: None, CollisionLikely, CollisionInevitable): the
    first inevitable frame is only likely (gw_logic.h: GW_CONFIRM_FRAMES consistent
    inevitable frames in a row confirm), the confirming one, which triggers, inevitable.
    100 km/h towards a standing obstacle, a sensor frame every 10 ms."""
    from test_gateway_timing import Chain
    c = Chain(lib)
    v = 100 / 3.6
    gap0 = v * v / 18 + v * 0.3 + 3.0
    decisions = []
    for k in range(300):
        t = 10.0 * k
        c.esc(t, ESC_DriveDirection=1, ESC_VehicleSpeed=v, ESC_LongAccel=0.0)
        c.sns(t + 0.4, SNS_ObjValid=1, SNS_ObjDistance=gap0 - v * t / 1000, SNS_ObjRelSpeed=-v,
              SNS_ObjRelAccel=0.0, SNS_ObjQuality=90)
        decisions.append(str(c.status()["GW_Decision"]))
        c.tick(t + 1)
        if c.fired:
            break
    assert len(c.fired) == 1
    assert decisions[0] == "None"
    first = decisions.index("CollisionLikely")
    assert set(decisions[:first]) == {"None"}
    assert decisions[first:] == ["CollisionLikely"] * (CONFIRM_FRAMES - 1) + ["CollisionInevitable"]


@pytest.mark.parametrize("dv, consistent", [(0.70, True), (0.71, False), (-0.70, True), (-0.71, False)])
def test_the_relative_speed_may_change_by_its_bound_and_no_more(lib, dv, consistent):  # noqa: F811
    """gw_logic.h: the relative speed may change by GW_REL_ACCEL_MAX_MPS2 (20 m/s^2)
    times the measured interval plus GW_REL_SPEED_TOLERANCE_MPS (0.5 m/s): over 10 ms,
    0.20 + 0.50 = 0.70 m/s passes, 0.71 m/s does not (the gap continues consistently
    either way). Inevitable frames, so the verdict tells: the second frame is
    unconfirmed (consistent, the first of two) or inconsistent."""
    from test_gateway_timing import V_INCONSISTENT, V_UNCONFIRMED, Chain
    c = Chain(lib)
    v, rel0 = 25.0, -25.0
    for k in range(3):                                  # the dynamics become valid
        c.esc(10.0 * k, ESC_DriveDirection=1, ESC_VehicleSpeed=v, ESC_LongAccel=0.0)
    c.sns(20.4, SNS_ObjValid=1, SNS_ObjDistance=10.0, SNS_ObjRelSpeed=rel0, SNS_ObjRelAccel=0.0,
          SNS_ObjQuality=90)
    c.esc(30.0, ESC_DriveDirection=1, ESC_VehicleSpeed=v, ESC_LongAccel=0.0)
    rel1 = rel0 + dv
    gap1 = 10.0 + round((rel0 + rel1) / 2 * 0.010, 2)
    assert c.sns(30.4, SNS_ObjValid=1, SNS_ObjDistance=gap1, SNS_ObjRelSpeed=rel1, SNS_ObjRelAccel=0.0,
                 SNS_ObjQuality=90) in (0, 1)
    assert c.verdicts[-1] == (V_UNCONFIRMED if consistent else V_INCONSISTENT)


def test_a_trigger_without_closing_speed_is_for_deceleration_alone(lib):  # noqa: F811
    """The lead vehicle at the ego's 25 m/s, 6 m ahead, braking at 12 m/s^2 (more than
    the default D_max of 9 m/s^2): inevitable although the gap is not closing yet.
    GW_TTC is NotAvailable (no closing speed), so the reason is DecelAboveLimit alone,
    not TtcAndDecel (DBC GW_TriggerReason; gw_logic.c: time counts only for a TTC)."""
    from test_gateway_timing import Chain
    c = Chain(lib)
    for k in range(6):
        t = 10.0 * k
        c.esc(t, ESC_DriveDirection=1, ESC_VehicleSpeed=25.0, ESC_LongAccel=0.0)
        c.sns(t + 0.4, SNS_ObjValid=1, SNS_ObjDistance=6.0, SNS_ObjRelSpeed=0.0, SNS_ObjRelAccel=-12.0,
              SNS_ObjQuality=90)
        c.tick(t + 1)
        if c.fired:
            break
    assert len(c.fired) == 1
    st = c.status()
    assert str(st["GW_TTC"]) == "NotAvailable"
    assert str(st["GW_TriggerReason"]) == "DecelAboveLimit"
    c.tick(t + 2)       # latched: GW_State says Triggered until a re-arm (DBC GW_State; a
    assert str(c.status()["GW_State"]) == "Triggered"    # mutant that never said it survived)


def test_an_esc_frame_newer_than_the_sensor_frame_is_taken_as_it_is(lib):  # noqa: F811
    """The ESC frame stamped 0.5 ms after the sensor frame (the sensor's drained
    later): its age is clamped at 0, so the state's ego speed is the ESC's own,
    not extrapolated backwards by the ESC's acceleration."""
    from test_gateway_timing import Chain
    c = Chain(lib)
    for k in range(6):
        c.esc(10.0 * k, ESC_DriveDirection=1, ESC_VehicleSpeed=20.0 + 0.02 * k, ESC_LongAccel=2.0)
        c.sns(10.0 * k - 0.5, SNS_ObjValid=1, SNS_ObjDistance=80.0, SNS_ObjRelSpeed=0.0, SNS_ObjRelAccel=0.0,
              SNS_ObjQuality=90)
    state = ctypes.cast(c.logic, ctypes.POINTER(ctypes.c_float))
    offset_floats = (8 + 12) // 4       # struct gw_cal (3 x u16 + pad), decision_cal_t (test_gateway_timing)
    assert abs(state[offset_floats] - (20.0 + 0.02 * 5)) < 1e-4


@pytest.mark.parametrize("rel_mps, want_mps2", [
    (-20.0, 20.0 ** 2 / (2 * 40.0)),    # a standing obstacle 40 m ahead at 20 m/s: v^2 / (2 d) = 5 m/s^2
    (-2.0, 2.0 ** 2 / (2 * 40.0)),      # closing slowly: 0.05 m/s^2
    (+5.0, 0.0),                         # one pulling away: no deceleration is required
])
def test_gw_dreq_is_the_required_deceleration_or_zero(lib, rel_mps, want_mps2):  # noqa: F811
    """GW_Status GW_DReq (DBC: 0.01 m/s^2, the deceleration that stops the closing
    within the gap, docs/decision.md): v_rel^2 / (2 gap) while closing, 0 while the
    gap opens; GW_TTC (0.01 s) gap / closing speed, NotAvailable without one.
    (Mutants that sent 0 for a positive requirement, 0.1 m/s^2 for none, 0 below
    0.1 m/s^2, or the TTC divided by its scale, survived: only bench tests read
    GW_DReq and GW_TTC.)"""
    from test_gateway_timing import Chain
    c = Chain(lib)
    for k in range(3):
        t = 10.0 * k
        c.esc(t, ESC_DriveDirection=1, ESC_VehicleSpeed=20.0, ESC_LongAccel=0.0)
        c.sns(t + 0.4, SNS_ObjValid=1, SNS_ObjDistance=40.0, SNS_ObjRelSpeed=rel_mps, SNS_ObjRelAccel=0.0,
              SNS_ObjQuality=90)
        c.tick(t + 1)
    st = c.status()
    assert float(st["GW_DReq"]) == pytest.approx(want_mps2, abs=0.011)
    if rel_mps < 0:
        assert float(st["GW_TTC"]) == pytest.approx(40.0 / -rel_mps, abs=0.02)
    else:
        assert str(st["GW_TTC"]) == "NotAvailable"


def raw(st: dict, name: str) -> int:
    """A signal's raw value (cantools gives a NamedSignalValue for one with a value table)."""
    v = st[name]
    return int(getattr(v, "value", v))


class CommandedChain:
    """test_gateway_timing's Chain with the tester's commands (authentic) and
    gw_logic_prepare_due(), as main.c calls it after each sensor frame."""

    def __init__(self, lib):  # noqa: F811
        from test_gateway_timing import Chain
        self.c = Chain(lib)
        self.lib = lib
        lib.gw_logic_on_command.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_bool]
        lib.gw_logic_on_command.restype = ctypes.c_uint8
        lib.gw_logic_prepare_due.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint8)]
        lib.gw_logic_prepare_due.restype = ctypes.c_bool
        self.cmd_counter = 0

    def command(self, t_ms: float, code: int) -> None:
        assert self.c.rx.send(CMD, t_ms, counter=self.cmd_counter, CMD_Code=code, CMD_Param=0) in (0, 1)
        self.cmd_counter += 1
        self.lib.gw_logic_on_command(self.c.logic, self.c.rx.buf, True)

    def prepare_due(self) -> bool:
        ev = ctypes.c_uint8(0)
        return bool(self.lib.gw_logic_prepare_due(self.c.logic, ctypes.byref(ev)))


def test_gw_armed_is_1_only_while_armed_and_not_latched(lib):  # noqa: F811
    """DBC GW_Status GW_Armed: the trigger can fire, i.e. armed (a new ignition cycle
    arms, Disarm disarms, Arm re-arms) and not latched by an earlier trigger. A mutant
    that said armed || not latched reported 1 while disarmed."""
    g = CommandedChain(lib)
    c = g.c
    armed = []
    for k in range(6):                                  # inputs valid, monitoring
        t = 10.0 * k
        c.esc(t, ESC_DriveDirection=1, ESC_VehicleSpeed=20.0, ESC_LongAccel=0.0)
        c.sns(t + 0.4, **SNS_OBJ)
        c.tick(t + 1)
    armed.append(raw(c.status(), "GW_Armed"))
    g.command(61.0, CODE["Disarm"])
    c.esc(70.0, ESC_DriveDirection=1, ESC_VehicleSpeed=20.0, ESC_LongAccel=0.0)
    c.sns(70.4, **SNS_OBJ)
    c.tick(71.0)
    armed.append(raw(c.status(), "GW_Armed"))
    assert str(c.status()["GW_State"]) == "Disarmed"
    g.command(75.0, CODE["Arm"])
    c.tick(76.0)
    armed.append(raw(c.status(), "GW_Armed"))
    assert armed == [1, 0, 1]


def test_the_inconsistency_flag_clears_when_the_sensor_times_out(lib):  # noqa: F811
    """gw_logic.h: GW_SensorInconsistent after GW_INCONSISTENT_PERSIST (3) object frames
    in a row that do not continue their predecessor (here the gap jumps 2 m in 10 ms at
    zero relative speed, beyond GW_GAP_TOLERANCE_M); it describes the sensor's present
    trace, so when SNS_Object times out (3 cycles, DBC TimeoutCycles) the flag is 0 (a
    mutant kept it set until the next object frame)."""
    c = CommandedChain(lib).c
    flags = []
    for k in range(5):
        t = 10.0 * k
        c.esc(t, ESC_DriveDirection=1, ESC_VehicleSpeed=20.0, ESC_LongAccel=0.0)
        c.sns(t + 0.4, SNS_ObjValid=1, SNS_ObjDistance=40.0 + 2.0 * (k % 2), SNS_ObjRelSpeed=0.0,
              SNS_ObjRelAccel=0.0, SNS_ObjQuality=90)
        c.tick(t + 1)
        flags.append(raw(c.status(), "GW_SensorInconsistent"))
    assert flags == [0, 0, 0, 1, 1]                     # frames 2-4 mismatch: the third sets it
    for k in range(5, 10):                              # the sensor goes silent, the ESC not
        t = 10.0 * k
        c.esc(t, ESC_DriveDirection=1, ESC_VehicleSpeed=20.0, ESC_LongAccel=0.0)
        c.tick(t + 1)
    st = c.status()
    assert raw(st, "GW_SensorValid") == 0 and raw(st, "GW_SensorInconsistent") == 0


def test_no_prepare_while_a_trigger_is_latched(lib):  # noqa: F811
    """A PREPARE (gw_link_prepare) makes the transmitter seal a burst and stop polling
    for PREPARE_HOLD_MS; after a trigger has latched, no new event can fire until a
    re-arm, so an unconfirmed inevitable frame must not ask for one (a mutant that left
    out the latch test did). 100 km/h towards a standing obstacle: the trigger, then a
    frame whose gap jumps 3 m closer (inconsistent: the run starts over), then one that
    continues it (consistent, inevitable, unconfirmed); after an Arm it asks again."""
    g = CommandedChain(lib)
    c = g.c
    v = 100 / 3.6
    gap0 = v * v / 18 + v * 0.3 + 3.0
    t = 0.0
    for k in range(300):
        t = 10.0 * k
        c.esc(t, ESC_DriveDirection=1, ESC_VehicleSpeed=v, ESC_LongAccel=0.0)
        c.sns(t + 0.4, SNS_ObjValid=1, SNS_ObjDistance=gap0 - v * t / 1000, SNS_ObjRelSpeed=-v,
              SNS_ObjRelAccel=0.0, SNS_ObjQuality=90)
        c.tick(t + 1)
        if c.fired:
            break
    assert len(c.fired) == 1
    from test_gateway_timing import V_INCONSISTENT, V_UNCONFIRMED
    jump = 3.0
    for j, verdict in ((1, V_INCONSISTENT), (2, V_UNCONFIRMED)):
        tj = t + 10.0 * j
        c.esc(tj, ESC_DriveDirection=1, ESC_VehicleSpeed=v, ESC_LongAccel=0.0)
        c.sns(tj + 0.4, SNS_ObjValid=1, SNS_ObjDistance=gap0 - v * tj / 1000 - jump, SNS_ObjRelSpeed=-v,
              SNS_ObjRelAccel=0.0, SNS_ObjQuality=90)
        assert c.verdicts[-1] == verdict
    assert not g.prepare_due()
    g.command(t + 25.0, CODE["Arm"])
    tj = t + 30.0
    c.esc(tj, ESC_DriveDirection=1, ESC_VehicleSpeed=v, ESC_LongAccel=0.0)
    c.sns(tj + 0.4, SNS_ObjValid=1, SNS_ObjDistance=gap0 - v * tj / 1000 - jump, SNS_ObjRelSpeed=-v,
          SNS_ObjRelAccel=0.0, SNS_ObjQuality=90)
    assert c.verdicts[-1] == V_UNCONFIRMED and g.prepare_due()     # re-armed: the run began anew


def member_offset(so_path, struct: str, member: str) -> int:
    """The byte offset of struct's member in the host library, from its DWARF (the
    library is built with -g): for state the library has no accessor for."""
    from elftools.elf.elffile import ELFFile
    with open(so_path, "rb") as f:
        dw = ELFFile(f).get_dwarf_info()
        for cu in dw.iter_CUs():
            for die in cu.iter_DIEs():
                if die.tag != "DW_TAG_structure_type" or "DW_AT_name" not in die.attributes:
                    continue
                if die.attributes["DW_AT_name"].value.decode() != struct:
                    continue
                for child in die.iter_children():
                    name = child.attributes.get("DW_AT_name")
                    if name and name.value.decode() == member:
                        return int(child.attributes["DW_AT_data_member_location"].value)
    raise LookupError(f"{struct}.{member} not in {so_path}")


@pytest.mark.parametrize("step_m, flagged", [(0.60, False), (0.61, True)])
def test_the_gap_may_miss_its_prediction_by_the_tolerance_and_no_more(lib, step_m, flagged):  # noqa: F811
    """gw_logic.h GW_GAP_TOLERANCE_M = 0.6 m: at zero relative speed a gap that steps
    by 0.60 m from frame to frame continues its predecessor, one that steps by 0.61 m
    does not, and after GW_INCONSISTENT_PERSIST (3) such frames GW_SensorInconsistent
    says so (a mutant that rounded the tolerance up to 0.61 m survived)."""
    c = CommandedChain(lib).c
    for k in range(6):
        t = 10.0 * k
        c.esc(t, ESC_DriveDirection=1, ESC_VehicleSpeed=20.0, ESC_LongAccel=0.0)
        c.sns(t + 0.4, SNS_ObjValid=1, SNS_ObjDistance=40.0 + step_m * (k % 2), SNS_ObjRelSpeed=0.0,
              SNS_ObjRelAccel=0.0, SNS_ObjQuality=90)
        c.tick(t + 1)
    assert raw(c.status(), "GW_SensorInconsistent") == int(flagged)


@pytest.mark.parametrize("accel_mps2, a0_mps2", [(-0.01, 0.01), (-0.02, 0.02), (0.01, 0.0), (0.0, 0.0)])
def test_the_states_deceleration_is_the_escs_from_its_first_step(lib, accel_mps2, a0_mps2):  # noqa: F811
    """decision.h: a0 is the ego's present deceleration, >= 0: ESC_LongAccel's negative
    values (DBC resolution 0.01 m/s^2) from the first step, 0 for an accelerating ego
    (a mutant that took -0.01 m/s^2 as 0 survived). The ESC frame 0.5 ms after the
    sensor frame: its age is 0, no extrapolation."""
    from test_gateway_timing import Chain
    c = Chain(lib)
    for k in range(4):
        c.esc(10.0 * k, ESC_DriveDirection=1, ESC_VehicleSpeed=20.0, ESC_LongAccel=accel_mps2)
        c.sns(10.0 * k - 0.5, SNS_ObjValid=1, SNS_ObjDistance=80.0, SNS_ObjRelSpeed=0.0, SNS_ObjRelAccel=0.0,
              SNS_ObjQuality=90)
    state = ctypes.cast(c.logic, ctypes.POINTER(ctypes.c_float))
    offset_floats = (8 + 12) // 4       # struct gw_cal (3 x u16 + pad), decision_cal_t; v, then a0
    assert state[offset_floats + 1] == pytest.approx(a0_mps2, abs=1e-6)


def test_the_criterion_reruns_only_after_a_bound_decided_frame(lib, gateway_host_lib):  # noqa: F811
    """gw_logic.c: when the integer bound decides a frame inevitable, the float criterion
    runs after it (gw_logic_finish) for the report, and bound_disagree counts the frames
    where it does not confirm the bound (main.c prints it). Frames the criterion itself
    judged were never bound-decided: normal driving, 80 m behind a car at the same speed,
    leaves bound_disagree at 0 (a mutant that ran the criterion after every frame counted
    each of them)."""
    from test_gateway_timing import Chain
    c = Chain(lib)
    for k in range(20):
        t = 10.0 * k
        c.esc(t, ESC_DriveDirection=1, ESC_VehicleSpeed=20.0, ESC_LongAccel=0.0)
        c.sns(t + 0.4, SNS_ObjValid=1, SNS_ObjDistance=80.0, SNS_ObjRelSpeed=0.0, SNS_ObjRelAccel=0.0,
              SNS_ObjQuality=90)
        c.tick(t + 1)
    off = member_offset(gateway_host_lib, "gw_logic", "bound_disagree")
    assert c.logic.raw[off] == 0
