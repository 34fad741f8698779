"""The gateway's decision on the bench: SNS_Object and ESC_VehicleDynamics frames
from a kinematic timeline computed here, the gateway image deciding, the real
transmitter and rims opening their valves.

Everything is judged against the oracle (harness/oracle.py, numerical
integration, no code shared with the firmware) and the DBC: the state the
oracle gets is decoded with cantools from the very frames sent, with the sign
conventions the DBC's comments give (SNS_ObjRelSpeed and SNS_ObjRelAccel are
object minus ego; ESC_LongAccel is negative when braking). The gateway's
behaviour is read from the bus (SPI bytes to the transmitter, its CAN frames)
and the rims' PB5, never from what it prints.

Acceptance band of a trigger (issue): after the end of the first sensor frame at
which the oracle's minimum gap is at most +0.3 m, and no later than the end of
the first at which it is at most -0.3 m plus one sensor period (the gateway
confirms with a second frame) plus 15 ms.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import pytest
from cantools.autosar.end_to_end import compute_profile2_crc
from cryptography.hazmat.primitives import cmac
from cryptography.hazmat.primitives.ciphers import algorithms

from harness import dbc, oracle, paths
from harness.bench import F_CPU_HZ, Bench

SNS, ESC, CMD = dbc.message("SNS_Object"), dbc.message("ESC_VehicleDynamics"), dbc.message("TST_Command")
STATUS, ACK, COUNTERS = dbc.message("GW_Status"), dbc.message("GW_TriggerAck"), dbc.message("GW_RejectCounters")
CYCLE_S = SNS.cycle_time / 1000
BAND_M = 0.3
LATE_S = CYCLE_S + 0.015
BOOT_S = 0.5                # the rims' boot status frames have reached the transmitter (test_trigger_chain)
ESC_LEAD_S = 0.0004         # ESC first, the sensor frame 0.4 ms later: both describe the same instant
LEAD_IN_FRAMES = 25         # frames before the band: inputs valid and consistent well before
TRIGGER_HEAD = (0x7E, 0x04, 0x54)   # START, LEN = CMD + SEQ + event + mask, CMD 'T' (radio_protocol.md)
ARM, DISARM, SELF_TEST, SET_CAL = 1, 2, 4, 5
BENCH_KEY = b"bench-gateway-01"     # the gateway image's EEPROM key (firmware/gateway/gw_auth.c)


def command_frame(counter: int, code: int, param: int, fv: int, key: bytes = BENCH_KEY) -> bytes:
    """TST_Command with E2E and its MAC (docs/can_database.md): the first 3 bytes
    of AES-128-CMAC over the identifier, payload bytes 1-3 and the full 32-bit
    freshness value fv, big-endian; the frame carries fv's low 8 bits."""
    data = bytearray(dbc.encode(CMD, counter, CMD_Code=code, CMD_Param=param, CMD_Freshness=fv & 0xFF,
                                CMD_MAC=0))
    c = cmac.CMAC(algorithms.AES(key))
    c.update(CMD.frame_id.to_bytes(2, "big") + bytes(data[1:4]) + fv.to_bytes(4, "big"))
    data[5:8] = c.finalize()[:3]
    data[0] = compute_profile2_crc(bytes(data), dbc.data_ids(CMD)[data[1] & 0x0F])
    return bytes(data)
MIN_SPEED_MPS = 10 / 3.6


@dataclass(frozen=True)
class Sample:
    """The truth at one instant: ego speed and acceleration (signed, negative
    braking), gap, obstacle speed and acceleration (signed)."""
    v: float
    a: float
    gap: float
    v_o: float
    a_o: float


def approach(v: float, gap0: float):
    """Ego at constant speed towards a standing obstacle."""
    return lambda t: Sample(v, 0.0, gap0 - v * t, 0.0, 0.0)


def braking_obstacle(v: float, gap0: float, decel: float):
    """Both at v; the obstacle brakes at decel from t = 0, the ego does not."""
    def at(t):
        t_stop = v / decel
        tt = min(t, t_stop)
        x_o = gap0 + v * tt - 0.5 * decel * tt * tt
        return Sample(v, 0.0, x_o - v * t, max(0.0, v - decel * t), -decel if t < t_stop else 0.0)
    return at


def braking_ego(v0: float, decel: float, final_gap: float):
    """The ego brakes at decel towards a standing obstacle and stops final_gap short."""
    gap0 = v0 * v0 / (2 * decel) + final_gap

    def at(t):
        tt = min(t, v0 / decel)
        return Sample(max(0.0, v0 - decel * t), -decel if t < v0 / decel else 0.0,
                      gap0 - (v0 * tt - 0.5 * decel * tt * tt), 0.0, 0.0)
    return at


def following(v: float, gap: float):
    return lambda t: Sample(v, 0.0, gap, v, 0.0)


def signals(s: Sample) -> tuple[dict, dict]:
    sns = dict(SNS_ObjValid=1, SNS_ObjDistance=max(0.0, s.gap), SNS_ObjRelSpeed=s.v_o - s.v,
               SNS_ObjRelAccel=s.a_o - s.a, SNS_ObjQuality=90)
    esc = dict(ESC_BrakePedal=0, ESC_AbsActive=0, ESC_DriveDirection=1 if s.v > 0 else 0,
               ESC_VehicleSpeed=s.v, ESC_LongAccel=s.a)
    return sns, esc


def oracle_state(sns: bytes, esc: bytes) -> dict:
    """The decision state from the frames as sent, by the DBC's conventions."""
    o, e = SNS.decode(sns, decode_choices=False), ESC.decode(esc, decode_choices=False)
    v = e["ESC_VehicleSpeed"]
    return dict(v_mps=v, a0_mps2=max(0.0, -e["ESC_LongAccel"]), gap_m=o["SNS_ObjDistance"],
                v_obst_mps=max(0.0, v + o["SNS_ObjRelSpeed"]),
                d_obst_mps2=max(0.0, -(e["ESC_LongAccel"] + o["SNS_ObjRelAccel"])))


@dataclass
class Sent:
    seq: int | None             # bench seq of the SNS frame (None: not sent)
    state: dict
    min_gap: float
    good: bool                  # a frame the gateway must accept
    t_end: int | None = None    # end of its EOF, cycles


class Drive:
    """The sensor and the ESC as harness nodes, one frame each per cycle."""

    def __init__(self, bench: Bench, cal: oracle.Calibration = oracle.Calibration()):
        self.b = bench
        self.cal = cal
        self.counter = {"sns": 0, "esc": 0, "tst": 0}
        self.sent: list[Sent] = []

    def _send(self, node: str, msg, data: bytes) -> int:
        return self.b.can_send(msg.frame_id, data, node=node)

    def step(self, s: Sample, *, sensor: str = "good") -> None:
        """One cycle. sensor: good, none (silent), bad_crc, repeated (counter)."""
        sns_sig, esc_sig = signals(s)
        esc = dbc.encode(ESC, self.counter["esc"], **esc_sig)
        self.counter["esc"] += 1
        self._send("esc", ESC, esc)
        self.b.run(ESC_LEAD_S)
        seq = None
        good = sensor == "good"
        if sensor != "none":
            c = self.counter["sns"] - (1 if sensor == "repeated" else 0)
            sns = dbc.encode(SNS, c, **sns_sig)
            if sensor == "bad_crc":
                sns = bytes([sns[0] ^ 0x5A]) + sns[1:]
            if sensor != "repeated":
                self.counter["sns"] += 1
            seq = self._send("sns", SNS, sns)
            st = oracle_state(sns, esc)
            mg = oracle.min_gap(**st, cal=self.cal).min_gap_m if st["v_mps"] > 0 else st["gap_m"]
            self.sent.append(Sent(seq, st, mg, good))
        self.b.run(CYCLE_S - ESC_LEAD_S)

    def command(self, code: int, param: int = 0) -> None:
        self.counter["tst"] += 1
        data = command_frame(self.counter["tst"], code, param, fv=self.counter["tst"])
        self._send("tst", CMD, data)
        # one CMAC on the AT90CAN128 takes ~1.4 ms (software AES)
        self.b.run(0.003)

    def drive(self, timeline, frames: int, *, t0: float = 0.0, sensor=lambda k: "good") -> int:
        """frames cycles of the timeline from t0; returns the index of the first."""
        first = len(self.sent)
        for k in range(frames):
            self.step(timeline(t0 + k * CYCLE_S), sensor=sensor(k))
        return first

    def stamp(self) -> None:
        ends = {int(e.fields["seq"]): e.t_cyc for e in self.b.can_frames() if e.fields.get("src") == "sns"}
        for f in self.sent:
            if f.seq is not None:
                f.t_end = ends.get(f.seq)


def band_start(timeline, cal=oracle.Calibration(), horizon_s: float = 5.0) -> float:
    """Time of the first frame whose oracle minimum gap is at most +BAND_M."""
    for k in range(int(horizon_s / CYCLE_S)):
        s = timeline(k * CYCLE_S)
        st = oracle_state(*(dbc.encode(m, 0, **sig) for m, sig in zip((SNS, ESC), signals(s))))
        if st["v_mps"] > 0 and oracle.min_gap(**st, cal=cal).min_gap_m <= BAND_M:
            return k * CYCLE_S
    raise AssertionError("the timeline never enters the band")


def triggers(bench: Bench, since: int = 0) -> list[tuple[int, int, int]]:
    """TRIGGER frames on the SPI: (t0 of the first byte, end of the last, event)."""
    spi = [e for e in bench.select("spi", "gateway") if e.t_cyc >= since]
    mosi = [int(str(e.fields["mosi"]), 16) for e in spi]
    out = []
    for i in range(len(mosi) - 7):
        if tuple(mosi[i:i + 3]) == TRIGGER_HEAD:
            out.append((int(spi[i].fields["t0"]), spi[i + 7].t_cyc, mosi[i + 4]))
    return out


def gateway_frames(bench: Bench, msg, since: int = 0, *, sof: bool = False) -> list[tuple[int, dict, bytes]]:
    """The gateway's frames of msg that end at or after since (sof: that start after it)."""
    out = []
    for e in bench.can_frames():
        t = int(e.fields["t0"]) if sof else e.t_cyc
        if e.fields.get("src") == "gateway" and int(str(e.fields["id"]), 16) == msg.frame_id and t >= since:
            data = bytes.fromhex(str(e.fields["data"]))
            out.append((e.t_cyc, msg.decode(data), data))
    return out


def valve_edges(bench: Bench, since: int) -> dict[str, int | None]:
    out = {}
    for r in paths.RIMS:
        rises = [t for t, lv in bench.pin_edges(r, "B5") if lv == 1 and t >= since]
        out[r] = rises[0] if rises else None
    return out


def ms(cyc: int) -> float:
    return cyc * 1000 / F_CPU_HZ


def check_band(d: Drive, first: int, t_trigger: int) -> Sent:
    """The trigger lies in the band of the frames from index first; returns the deciding frame."""
    frames = [f for f in d.sent[first:] if f.good]
    k_plus = next(f for f in frames if f.min_gap <= BAND_M)
    k_minus = next(f for f in frames if f.min_gap <= -BAND_M)
    assert t_trigger > k_plus.t_end, "triggered before the oracle's band"
    assert t_trigger <= k_minus.t_end + LATE_S * F_CPU_HZ, \
        f"late: {ms(t_trigger - k_minus.t_end):.2f} ms after the first frame at -{BAND_M} m"
    return max((f for f in d.sent if f.t_end is not None and f.t_end < t_trigger), key=lambda f: f.t_end)


@pytest.fixture
def gw():
    with Bench() as b:
        b.run(BOOT_S)
        yield b


@pytest.mark.parametrize("name,timeline", [
    ("standing obstacle 72 km/h", approach(20.0, 60.0)),
    ("braking obstacle 90 km/h, 6 m/s2", braking_obstacle(25.0, 20.0, 6.0)),
])
def test_trigger_in_the_band_reaches_the_valves(gw, name, timeline):
    d = Drive(gw)
    t0 = max(0.0, band_start(timeline) - LEAD_IN_FRAMES * CYCLE_S)
    first = d.drive(timeline, LEAD_IN_FRAMES + 30, t0=t0)
    gw.run(0.3)
    d.stamp()
    trig = triggers(gw)
    assert len(trig) == 1, trig                     # latched: once, whatever came after
    t_spi, t_spi_end, event = trig[0]
    assert event == 1
    deciding = check_band(d, first, t_spi)

    # latency: end of the deciding frame -> first SPI byte -> each valve
    edges = valve_edges(gw, t_spi)
    assert all(v is not None for v in edges.values()), edges
    lat_spi = ms(t_spi - deciding.t_end)
    lat_valves = {r: round(ms(t - deciding.t_end), 3) for r, t in edges.items()}
    print(f"\n{name}: end of deciding SNS_Object -> SPI trigger {lat_spi:.3f} ms; -> PB5 {lat_valves}")
    assert lat_spi < 3.0                            # criterion <= 1.44 ms (docs/decision.md) + checks
    assert max(lat_valves.values()) < lat_spi + 6.0     # radio_protocol.md: <= 5.91 ms even with loss

    # GW_Status: Triggered, decision and values of the deciding state (DBC, not the firmware)
    # a frame on the bus when the TRIGGER ended was loaded before the decision (a CAN
    # frame is not aborted): the ones that start after it
    after = [s for t, s, _ in gateway_frames(gw, STATUS, t_spi_end, sof=True)]
    assert after
    s = after[0]
    assert (str(s["GW_State"]), str(s["GW_Decision"]), str(s["GW_Armed"])) == \
        ("Triggered", "CollisionInevitable", "Disarmed")
    assert str(s["GW_TriggerReason"]) in ("TtcBelowThreshold", "DecelAboveLimit", "TtcAndDecel")
    assert all(str(x["GW_State"]) == "Triggered" for x in after)
    st = deciding.state
    ttc = st["gap_m"] / (st["v_mps"] - st["v_obst_mps"])
    candidates = [f.state for f in d.sent if f.t_end is not None and f.t_end < t_spi_end + F_CPU_HZ // 100]
    ttcs = [x["gap_m"] / (x["v_mps"] - x["v_obst_mps"]) for x in candidates[-3:]]
    assert min(abs(s["GW_TTC"] - t) for t in ttcs) <= 0.002, (s["GW_TTC"], ttcs)
    if st["d_obst_mps2"] == 0 and st["v_obst_mps"] == 0:       # standing obstacle: v^2 / (2 d)
        dreqs = [x["v_mps"] ** 2 / (2 * x["gap_m"]) for x in candidates[-3:]]
        assert min(abs(s["GW_DReq"] - x) for x in dreqs) <= 0.02, (s["GW_DReq"], dreqs)
    assert ttc > 0

    # GW_TriggerAck: E2E, all four wheels from the delivery report, the event, a latency
    acks = gateway_frames(gw, ACK, t_spi)
    assert acks
    ids = dbc.data_ids(ACK)
    assert all(dbc.e2e_ok(ACK, p) for _, _, p in acks) and ids
    counters = [p[1] & 0x0F for _, _, p in acks]
    assert all((b - a) % 16 == 1 for a, b in zip(counters, counters[1:]))
    last = acks[-1][1]
    assert all(str(last[f"ACK_Wheel{w}"]) == "Acknowledged" for w in ("FL", "FR", "RL", "RR")), last
    assert last["ACK_TriggerSeq"] == event and last["ACK_RadioRetries"] == 0
    assert last["ACK_SpiRepeats"] == 0, last        # no fault: the first TRIGGER was taken
    # a rim confirms after its valve opened, and the report is read within the gateway's time-out
    assert ms(max(edges.values()) - t_spi) < last["ACK_Latency"] < 300, (last["ACK_Latency"], edges)
    print(f"{name}: GW_TriggerAck latency {last['ACK_Latency']:.2f} ms, {len(acks)} frame(s)")


def test_never_triggers_when_the_minimum_gap_stays_above_the_band(gw):
    d = Drive(gw)
    d.drive(braking_ego(20.0, 6.0, 1.0), 360)         # stops 1 m short, then stands
    d.drive(following(25.0, 12.0), 50)
    assert min(f.min_gap for f in d.sent) > BAND_M     # the premise, by the oracle
    gw.run(0.05)
    assert triggers(gw) == []
    assert all(lv == 0 for r in paths.RIMS for _, lv in gw.pin_edges(r, "B5"))


def test_a_single_ghost_frame_does_not_trigger(gw):
    d = Drive(gw)
    tl = following(22.0, 15.0)
    d.drive(tl, 20)
    d.step(Sample(22.0, 0.0, 0.5, 2.0, 0.0))          # one frame: an object 0.5 m ahead, 20 m/s slower
    assert d.sent[-1].min_gap < -BAND_M               # on its own it is inevitable
    d.drive(tl, 20, t0=0.21)
    assert str(gateway_frames(gw, STATUS)[-1][1]["GW_State"]) == "Monitoring"
    gw.run(0.05)
    assert triggers(gw) == []


def test_stale_sensor_data_does_not_trigger(gw):
    """The sensor falls silent at the first frame in the band (the gateway may
    find it inevitable, but has no second frame) while the ESC goes on and the
    real gap shrinks deep into the inevitable: nothing is decided from the stale
    object, the status degrades. When the sensor comes back the decision
    resumes (re-synchronisation, then two confirmed frames)."""
    d = Drive(gw)
    tl = approach(20.0, 60.0)
    t0 = band_start(tl) - LEAD_IN_FRAMES * CYCLE_S
    first = d.drive(tl, LEAD_IN_FRAMES + 30, t0=t0,
                    sensor=lambda k: "good" if k <= LEAD_IN_FRAMES else "none")
    d.stamp()
    last = d.sent[-1]
    assert last.min_gap <= BAND_M and all(f.min_gap > BAND_M for f in d.sent[first:-1])
    assert triggers(gw) == []
    s = gateway_frames(gw, STATUS)[-1][1]
    assert (str(s["GW_State"]), str(s["GW_SensorValid"]), str(s["GW_Decision"])) == \
        ("Degraded", "Invalid", "None")
    assert str(s["GW_TTC"]) == "NotAvailable"
    # back, deep in the inevitable: the first frame re-synchronises, then two confirmed frames
    t_back = gw.t_cyc
    resumed = d.drive(tl, 6, t0=t0 + (LEAD_IN_FRAMES + 30) * CYCLE_S)
    assert d.sent[resumed].min_gap < -BAND_M
    gw.run(0.02)
    d.stamp()
    trig = triggers(gw)
    assert len(trig) == 1 and trig[0][0] > d.sent[resumed + 1].t_end
    assert trig[0][0] <= d.sent[resumed + 2].t_end + LATE_S * F_CPU_HZ
    assert t_back < trig[0][0]


@pytest.mark.parametrize("fault", ["bad_crc", "repeated"])
def test_rejected_frames_do_not_trigger(gw, fault):
    """From the first frame in the band on, every sensor frame has a bad CRC, or
    repeats the alive counter: none is acted on."""
    d = Drive(gw)
    tl = approach(20.0, 60.0)
    t0 = band_start(tl) - LEAD_IN_FRAMES * CYCLE_S
    first = d.drive(tl, LEAD_IN_FRAMES + 30, t0=t0, sensor=lambda k: "good" if k < LEAD_IN_FRAMES else fault)
    assert min(f.min_gap for f in d.sent[first:]) < -BAND_M
    counts = COUNTERS.decode(gateway_frames(gw, COUNTERS)[-1][2])
    if fault == "bad_crc":
        assert counts["GWC_BadCrc"] >= 20
    else:
        # A repeated counter is a bad counter, except the first frame after each
        # timeout: the E2E receiver starts again from it (NODATA, INITIAL,
        # docs/can_database.md), and that timeout is counted instead.
        assert counts["GWC_BadCounter"] + counts["GWC_Timeout"] >= 20, counts
        assert counts["GWC_BadCounter"] >= 2 * counts["GWC_Timeout"] - 4, counts
    assert triggers(gw) == []
    s = gateway_frames(gw, STATUS)[-1][1]
    assert (str(s["GW_State"]), str(s["GW_SensorValid"])) == ("Degraded", "Invalid")


def test_latched_until_the_rearm_command(gw):
    """A second inevitable event after the trigger: no second trigger; the
    re-arm command (TST_Command Arm) opens the latch, and a third event
    triggers again (event 2), in its band."""
    d = Drive(gw)
    tl = approach(20.0, 60.0)
    t0 = band_start(tl) - LEAD_IN_FRAMES * CYCLE_S
    for _ in range(2):
        d.drive(tl, LEAD_IN_FRAMES + 20, t0=t0)
    gw.run(0.05)
    assert [e for _, _, e in triggers(gw)] == [1]
    s = gateway_frames(gw, STATUS)[-1][1]
    assert (str(s["GW_State"]), str(s["GW_Armed"])) == ("Triggered", "Disarmed")

    d.drive(following(20.0, 40.0), 3)
    d.command(ARM)
    d.drive(following(20.0, 40.0), 3)
    s = gateway_frames(gw, STATUS)[-1][1]
    assert (str(s["GW_State"]), str(s["GW_Armed"])) == ("Monitoring", "Armed")
    t_rearm = gw.t_cyc
    third = d.drive(tl, LEAD_IN_FRAMES + 20, t0=t0)
    gw.run(0.05)
    d.stamp()
    again = triggers(gw, t_rearm)
    assert [e for _, _, e in again] == [2]
    check_band(d, third, again[0][0])


def test_disarmed_does_not_trigger(gw):
    d = Drive(gw)
    d.command(DISARM)
    tl = approach(20.0, 60.0)
    d.drive(tl, LEAD_IN_FRAMES + 20, t0=band_start(tl) - LEAD_IN_FRAMES * CYCLE_S)
    assert triggers(gw) == []
    s = gateway_frames(gw, STATUS)[-1][1]
    assert (str(s["GW_State"]), str(s["GW_Decision"])) == ("Disarmed", "CollisionInevitable")


def test_no_trigger_when_reversing_or_below_10_kmh(gw):
    d = Drive(gw)
    d.drive(approach(2.5, 0.5), 10)                    # 9 km/h, 0.5 m to a wall
    assert min(f.min_gap for f in d.sent) < -BAND_M
    assert triggers(gw) == []
    # reversing: ESC_DriveDirection = Reverse, otherwise an inevitable state
    for k in range(10):
        s = Sample(20.0, 0.0, 5.0 - 0.2 * k, 0.0, 0.0)
        sns_sig, esc_sig = signals(s)
        esc_sig["ESC_DriveDirection"] = 2
        gw.can_send(ESC.frame_id, dbc.encode(ESC, d.counter["esc"], **esc_sig), node="esc")
        d.counter["esc"] += 1
        gw.run(ESC_LEAD_S)
        gw.can_send(SNS.frame_id, dbc.encode(SNS, d.counter["sns"], **sns_sig), node="sns")
        d.counter["sns"] += 1
        gw.run(CYCLE_S - ESC_LEAD_S)
    assert triggers(gw) == []


@pytest.mark.slow     # long end to end: make test-slow (make test keeps its 5 minutes)
def test_calibration_by_command_is_used_and_kept_in_eeprom(gw):
    """D_max = 6 m/s^2 (SetCalibration, item 1, 24 x 0.25): the band moves to the
    oracle's with that calibration; the value survives a reset of the gateway
    (EEPROM), which also re-arms it (a new ignition cycle)."""
    cal6 = oracle.Calibration(d_max_mps2=6.0)
    d = Drive(gw, cal6)
    d.command(SET_CAL, (1 << 6) | 24)
    gw.run(0.2)                                         # the EEPROM write, in the background
    gw.reset("gateway")
    gw.run(0.05)
    tl = approach(20.0, 80.0)
    t0 = band_start(tl, cal6) - LEAD_IN_FRAMES * CYCLE_S
    assert band_start(tl, cal6) < band_start(tl) - 0.3     # the calibrations differ by far more than the band
    first = d.drive(tl, LEAD_IN_FRAMES + 30, t0=t0)
    gw.run(0.02)
    d.stamp()
    trig = triggers(gw)
    assert len(trig) == 1
    check_band(d, first, trig[0][0])


def test_a_dead_transmitter_is_a_fault():
    """A transmitter that never answers on the SPI (an image with SPI off): the
    gateway's 10 ms link check fails and GW_State says Fault."""
    with Bench({"transmitter": paths.test_image("busy_atmega128rfa1")}) as b:
        b.run(0.1)
        Drive(b).drive(following(20.0, 30.0), 10)
        states = [str(s["GW_State"]) for _, s, _ in gateway_frames(b, STATUS)]
        assert states[-5:] == ["Fault"] * 5, states
