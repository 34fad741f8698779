"""A jammer on the chain's channel (issue 13, point 3).

The chain: gw_trigger -> transmitter -> rims as in test_trigger_chain.py; T is the end
of the TRIGGER's SPI frame. The jammer is the bench's (air.c: channel 25 busy in 320 us
slots, each with probability jam_duty, at -40 dBm; a frame overlapping a busy slot is
lost). What the chain does (docs/radio_protocol.md 3): transmitter and rims sample the
primary's energy every 1 ms (PHY_RSSI above the CCA mode-1 threshold with no frame
being received), call it jammed at 6 busy samples of 16, and move to the second
channel agreed in advance (radio_alt_channel: 25 -> 15); a burst that went into the
jam is sent again there; unicast retries go on over the whole decision window, every
third attempt on the other channel. The gateway reports it in GW_Status.GW_AirJammed.

Figures: before this change a 50 % jammer from T - 20 ms to T + 300 ms kept every valve
closed while the jam lasted (seeds 2, 4, 5: first valve 83-325 ms, after the jam) and
100 % for 80 ms from T took 70-117 ms. Required here: 50 %: every valve from the first
burst on the second channel (< NO_LOSS_VALVE_MAX_MS, the no-fault figure of
test_trigger_chain.py); 100 % from T: detection (6 samples, 6 ms) + the new burst
(seal 0.6 ms + 1.1 ms on air) + margin: < FULL_JAM_VALVE_MAX_MS.
"""
from __future__ import annotations

import cantools
import pytest

from harness import paths
from harness.bench import Bench, F_CPU_HZ
from tests.test_rim_reboot import SEND_AT_S, ms, trigger_end

JAM_CH = 25
SETTLE_S = 0.6
NO_LOSS_VALVE_MAX_MS = 4.0
FULL_JAM_VALVE_MAX_MS = 15.0
LAG_CYC_FALLBACK = None
GW_STATUS_ID = 0x0A0


def jam_case(duty: float, start_ms: float, stop_ms: float, seed: int = 1,
             settle_s: float = SETTLE_S) -> dict:
    """The jammer on from T + start_ms to T + stop_ms; each wheel's first valve edge
    after T in ms (None: never)."""
    with Bench({"gateway": paths.test_image("gw_trigger")}) as b:
        b.air_config(seed=seed)
        t_send = round(SEND_AT_S * F_CPU_HZ)
        lag = 23120                 # UART command -> T (test_rim_reboot's lag_cyc), checked below
        t_on = t_send + lag + round(start_ms * F_CPU_HZ / 1e3)
        t_off = t_send + lag + round(stop_ms * F_CPU_HZ / 1e3)
        if t_on < t_send:
            b.run_until(t_cyc=t_on)
            b.air_config(jam_ch=JAM_CH, jam_duty=duty)
        b.run_until(t_cyc=t_send)
        n0 = len(b.events)
        b.uart_send("gateway", b"trigger\n")
        if t_on >= t_send:
            b.run_until(t_cyc=t_on)
            b.air_config(jam_ch=JAM_CH, jam_duty=duty)
        b.run_until(t_cyc=t_off)
        b.air_config(jam_ch=0)
        b.run(settle_s)
        t_trig = trigger_end(b, n0)
        assert abs(t_trig - (t_send + lag)) < F_CPU_HZ // 10_000, "T moved: update the lag"
        out = {}
        for r in paths.RIMS:
            rises = [t for t, lv in b.pin_edges(r, "B5") if lv == 1 and t > t_trig]
            out[r] = ms(rises[0] - t_trig) if rises else None
        out["jam_lines"] = [l for c in ("transmitter", *paths.RIMS) for _, l in b.uart_lines(c)
                            if l.startswith("air jammed")]
        return out


@pytest.mark.parametrize("seed", [2, 4, 5])
def test_half_duty_jam_around_the_trigger(seed):
    r = jam_case(0.5, -20, 300, seed=seed)
    print(f"\n50 % jam T-20..T+300 ms, seed {seed}: {r}")
    assert all(r[w] is not None and r[w] < NO_LOSS_VALVE_MAX_MS for w in paths.RIMS), r
    assert len(r["jam_lines"]) >= 5, r                          # all five radios saw it


def test_full_jam_from_the_trigger_for_80_ms():
    r = jam_case(1.0, 0, 80)
    print(f"\n100 % jam T..T+80 ms: {r}")
    assert all(r[w] is not None and r[w] < FULL_JAM_VALVE_MAX_MS for w in paths.RIMS), r


def test_jammed_air_is_reported_on_gw_status():
    """The project's gateway image: GW_AirJammed is 0 on clear air, 1 within
    REPORT_MAX_S of a jammer's start (detection 6 ms + the rims relay every 100 ms),
    0 again within CLEAR_MAX_S of its end (250 ms recent + a look at the primary every
    100 ms + the relay)."""
    db = cantools.database.load_file(str(paths.ROOT / "dbc" / "trigger_chain.dbc"))
    REPORT_MAX_S, CLEAR_MAX_S, JAM_S = 0.25, 0.6, 0.5

    def jammed_flags(b, t_a, t_b):
        out = []
        for e in b.can_frames():
            if int(str(e.fields.get("id", "0")), 16) == GW_STATUS_ID and t_a <= e.t_cyc < t_b:
                data = bytes.fromhex(str(e.fields["data"]))
                out.append((e.t_cyc, db.decode_message(GW_STATUS_ID, data, decode_choices=False)["GW_AirJammed"]))
        return out

    with Bench() as b:
        b.run(0.6)
        t_on = b.t_cyc
        b.air_config(jam_ch=JAM_CH, jam_duty=1)
        b.run(JAM_S)
        t_off = b.t_cyc
        b.air_config(jam_ch=0)
        b.run(CLEAR_MAX_S + 0.1)
        before = jammed_flags(b, 0, t_on)
        during = jammed_flags(b, t_on, t_off)
        after = jammed_flags(b, t_off, b.t_cyc)
        assert before and all(v == 0 for _, v in before[-20:]), before[-20:]
        first = next(t for t, v in during if v == 1)
        assert ms(first - t_on) <= REPORT_MAX_S * 1e3, ms(first - t_on)
        assert all(v == 1 for t, v in during if t > first)
        cleared = next(t for t, v in after if v == 0)
        assert ms(cleared - t_off) <= CLEAR_MAX_S * 1e3
        assert all(v == 0 for t, v in after if t > cleared)
        print(f"\nGW_AirJammed: set {ms(first - t_on):.1f} ms after the jammer's start, "
              f"cleared {ms(cleared - t_off):.1f} ms after its end")
