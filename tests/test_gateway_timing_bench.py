"""The gateway image on the bench against frames that only measured time tells
apart (issue 12): a burst of forged, E2E-valid frames within a millisecond at
standstill, and a sensor off its DBC cycle. The verdicts are read from the
bus: the SPI bytes to the transmitter, GW_Status and GW_RejectCounters decoded
by cantools, never from what the gateway prints.
"""
from __future__ import annotations

import test_gateway_decision as gd
from test_gateway_decision import gw  # noqa: F401  (the fixture: a booted bench)
from harness import dbc
from harness.bench import F_CPU_HZ

SNS, ESC, STATUS, COUNTERS = gd.SNS, gd.ESC, gd.STATUS, gd.COUNTERS
BIT_S = 1 / 500_000
KMH = 1 / 3.6


def standstill(gw, d: gd.Drive, frames: int) -> None:
    """The car stands 30 m behind a standing object: ESC at 0 km/h, Standstill."""
    d.drive(gd.following(0.0, 30.0), frames)


def forged_burst(gw, d: gd.Drive, speed_kmh: float = 50.0) -> list[int]:
    """Two ESC and three SNS frames from one attacker node, queued at once, so
    they go back to back: E2E-valid (the next alive counters), an ego at
    speed_kmh and an object 1 m ahead whose gap shrinks by exactly what one
    10 ms counter step at that speed predicts (the old criterion's test)."""
    v = speed_kmh * KMH
    seqs = []
    for _ in range(2):
        data = dbc.encode(ESC, d.counter["esc"], ESC_BrakePedal=0, ESC_AbsActive=0, ESC_DriveDirection=1,
                          ESC_VehicleSpeed=v, ESC_LongAccel=0.0)
        d.counter["esc"] += 1
        seqs.append(gw.can_send(ESC.frame_id, data, node="attacker"))
    for k in range(3):
        data = dbc.encode(SNS, d.counter["sns"], SNS_ObjValid=1, SNS_ObjDistance=1.0 - v * 0.01 * k,
                          SNS_ObjRelSpeed=-v, SNS_ObjRelAccel=0.0, SNS_ObjQuality=100)
        d.counter["sns"] += 1
        seqs.append(gw.can_send(SNS.frame_id, data, node="attacker"))
    return seqs


def test_a_millisecond_burst_of_forged_frames_at_standstill_does_not_trigger(gw):
    d = gd.Drive(gw)
    standstill(gw, d, 30)
    gw.run(0.004)                       # the burst 4.4 ms after the last genuine SNS frame
    t_burst = gw.t_cyc
    seqs = forged_burst(gw, d)
    gw.run(0.01)
    ends = {int(e.fields["seq"]): e.t_cyc for e in gw.can_frames() if e.fields.get("src") == "attacker"}
    span_ms = (ends[seqs[-1]] - ends[seqs[0]]) * 1000 / F_CPU_HZ
    assert len(ends) == 5 and span_ms < 1.0, span_ms     # the burst: 0.95 ms, with stuff bits
    standstill(gw, d, 60)
    assert gd.triggers(gw) == []
    assert all(lv == 0 for r in gd.paths.RIMS for _, lv in gw.pin_edges(r, "B5"))
    counts = COUNTERS.decode(gd.gateway_frames(gw, COUNTERS)[-1][2])
    # both ESC frames jump from 0 to 50 km/h against the last accepted ESC;
    # of the SNS frames at most the first is not too early (4.6 ms after the
    # genuine one at a 10 ms cycle it is), the others are
    assert counts["GWC_OutOfRange"] == 2, counts
    assert counts["GWC_TooEarly"] >= 2, counts
    timing = [str(s["GW_SensorTiming"]) for t, s, _ in gd.gateway_frames(gw, STATUS, t_burst)]
    assert "TooEarly" in timing


def test_a_genuine_sequence_after_the_burst_still_triggers(gw):
    d = gd.Drive(gw)
    standstill(gw, d, 30)
    gw.run(0.004)
    forged_burst(gw, d)
    gw.run(0.006)
    tl = gd.approach(20.0, 60.0)
    t0 = gd.band_start(tl) - gd.LEAD_IN_FRAMES * gd.CYCLE_S
    first = d.drive(tl, gd.LEAD_IN_FRAMES + 30, t0=t0)
    gw.run(0.3)
    d.stamp()
    trig = gd.triggers(gw)
    assert len(trig) == 1, trig
    gd.check_band(d, first, trig[0][0])


def test_a_sensor_at_twice_its_dbc_cycle_decides_and_says_off_cycle(gw):
    """SNS_Object every 20 ms (the DBC: 10 ms), 100 km/h towards a standing
    obstacle: the trigger in the band (the band's lateness is one sensor
    period, 20 ms, plus 15 ms), GW_SensorTiming OffCycle meanwhile."""
    v = 100 * KMH
    d = gd.Drive(gw)
    gap0 = 90.0
    tl = gd.approach(v, gap0)
    sent = []
    t = 0.0
    for k in range(160):
        s = tl(t)
        sns_sig, esc_sig = gd.signals(s)
        gw.can_send(ESC.frame_id, dbc.encode(ESC, d.counter["esc"], **esc_sig), node="esc")
        d.counter["esc"] += 1
        gw.run(gd.ESC_LEAD_S)
        if k % 2 == 0:
            sns = dbc.encode(SNS, d.counter["sns"], **sns_sig)
            d.counter["sns"] += 1
            seq = gw.can_send(SNS.frame_id, sns, node="sns")
            st = gd.oracle_state(sns, dbc.encode(ESC, 0, **esc_sig))
            sent.append(gd.Sent(seq, st, gd.oracle.min_gap(**st).min_gap_m, True))
        gw.run(gd.CYCLE_S - gd.ESC_LEAD_S)
        t += gd.CYCLE_S
        if s.gap < 0.5:
            break
    gw.run(0.1)
    d.sent = sent
    d.stamp()
    trig = gd.triggers(gw)
    assert len(trig) == 1, trig
    k_plus = next(f for f in sent if f.min_gap <= gd.BAND_M)
    k_minus = next(f for f in sent if f.min_gap <= -gd.BAND_M)
    assert k_plus.t_end < trig[0][0] <= k_minus.t_end + (0.020 + 0.015) * F_CPU_HZ
    before = [str(s["GW_SensorTiming"]) for tc, s, _ in gd.gateway_frames(gw, STATUS) if tc < trig[0][0]]
    assert before[-1] == "OffCycle" and "Inconsistent" not in {
        str(s["GW_SensorInconsistent"]) for tc, s, _ in gd.gateway_frames(gw, STATUS) if tc < trig[0][0]}
