"""The 2.4 GHz air between the five ATmega128RFA1: air time, CSMA-CA statistics,
collisions, loss, bit errors, channels, determinism.

Figures from IEEE 802.15.4-2006 (O-QPSK 2.4 GHz: 16 us a symbol, SHR 5 bytes + PHR
1 byte before the PSDU, aUnitBackoffPeriod 20 symbols, CCA 8 symbols, unslotted
CSMA-CA 7.5.1.4) and the radio timing of docs/radio_protocol.md.
"""
from __future__ import annotations

import hashlib
from collections import Counter

import pytest
from scipy import stats

from test_trx24 import (CMD_PLL_ON, CMD_RX_ON, CMD_TX_ARET_ON, CSMA_BE, IMAGE, PHY_CC_CCA,
                        PHY_RSSI, PLL_ON, RFA1, RX_ON, SYMBOL, TRXFBST, TX_ARET_ON, US, Poke,
                        frame, load_tx, new_bench, setup_aack, setup_aret)

BACKOFF = 20 * SYMBOL
CCA = 8 * SYMBOL
TX_START = 16 * US
TRIGGER_OFFSET_CYC = 2        # regpoke_rfa1: OUT PINB, LDI, then the STS of TX_START


def rx_events(bench, dst=None):
    return [e for e in bench.events if e.chip == "air" and e.kind == "rx"
            and (dst is None or e.fields["dst"] == dst)]


@pytest.fixture
def bench():
    with new_bench() as b:
        yield b


@pytest.mark.parametrize("n", [5, 10, 18, 64, 127])
def test_air_time_is_psdu_plus_six_bytes(bench, n):
    tx, rx = Poke(bench, "transmitter"), Poke(bench, "rim_rl")
    tx.goto(CMD_PLL_ON, PLL_ON)
    rx.goto(CMD_RX_ON, RX_ON)
    psdu = frame(1, payload=bytes(n - 11)) if n >= 11 else bytes(range(n))
    assert len(psdu) == n
    load_tx(tx, psdu)
    tx.cmd("t")
    bench.run(0.006)
    f = bench.air_frames()[-1]
    assert int(f.fields["len"]) == n
    assert f.t_cyc - int(f.fields["t0"]) == (n + 6) * 32 * US
    got = [e for e in rx_events(bench, "rim_rl")][-1]
    assert got.fields["ok"] == "1" and got.t_cyc == f.t_cyc
    assert rx.r(0x17B) == n


def test_first_backoff_is_uniform_over_2_pow_be(bench):
    """IEEE 802.15.4-2006 7.5.1.4: the first delay is random(2^macMinBE - 1)
    unit backoff periods; then CCA (8 symbols), then the frame (16 us later)."""
    tx = Poke(bench, "transmitter")
    setup_aret(tx)                                        # reset CSMA_BE: minBE 3
    load_tx(tx, frame(1))                                 # broadcast, no ACK request
    n = 400
    tx.cmd(f"c {n:x} 0", within_s=3.0)
    trig = tx.edges("B4")
    t0s = [int(f.fields["t0"]) for f in bench.air_frames()]
    assert len(trig) == len(t0s) == n
    units = []
    for t, t0 in zip(trig, t0s):
        d = t0 - (t + TRIGGER_OFFSET_CYC) - CCA - TX_START
        k = round(d / BACKOFF)
        assert abs(d - k * BACKOFF) <= 4
        units.append(k)
    counts = Counter(units)
    assert set(counts) <= set(range(8))
    observed = [counts.get(k, 0) for k in range(8)]
    assert stats.chisquare(observed).pvalue > 0.001, observed


def test_backoff_exponent_grows_after_a_busy_cca():
    """BE = min(BE + 1, macMaxBE) after each busy CCA: with a jammer on half the
    backoff slots, later delays reach beyond 2^minBE - 1 periods."""
    with new_bench() as b:
        b.air_config(jam_ch=11, jam_duty=0.5, seed=3)
        tx = Poke(b, "transmitter")
        setup_aret(tx, csma_be=0x51)                      # minBE 1, maxBE 5
        load_tx(tx, frame(1))
        tx.cmd("c 40 0", within_s=2.0)
        delays = [int(f.fields["t0"]) - t for f, t in zip(b.air_frames(), tx.edges("B4"))]
        # with BE stuck at 1 no delay could exceed 1 period + the CCAs and TX start
        assert max(delays) > 4 * (BACKOFF + CCA)


def test_collision_destroys_both_frames_at_the_receivers(bench):
    a, c = Poke(bench, "rim_fl"), Poke(bench, "rim_fr")
    rx = Poke(bench, "transmitter")
    for p in (a, c):
        p.goto(CMD_PLL_ON, PLL_ON)
        load_tx(p, frame(p is a and 1 or 2, payload=bytes(20)))
    rx.goto(CMD_RX_ON, RX_ON)
    for p in (a, c):
        bench.uart_send(p.chip, b"t\n")                   # same time at both
    bench.run(0.003)
    fr = bench.air_frames()[-2:]
    assert {f.fields["src"] for f in fr} == {"rim_fl", "rim_fr"}
    assert int(fr[1].fields["t0"]) < fr[0].t_cyc          # they overlap
    at_tx = [e for e in rx_events(bench, "transmitter")][-2:]
    assert [e.fields["reason"] for e in at_tx] == ["collision", "collision"]
    assert not rx.r(PHY_RSSI) & 0x80                      # the one it locked on: bad FCS


def test_channel_state_loss_weak_and_bit_errors(bench):
    tx = Poke(bench, "transmitter")
    fl, fr, rl, rr = (Poke(bench, c) for c in RFA1[1:])
    tx.goto(CMD_PLL_ON, PLL_ON)
    fl.goto(CMD_RX_ON, RX_ON)
    fr.w(PHY_CC_CCA, (1 << 5) | 12)                       # channel 12
    fr.goto(CMD_RX_ON, RX_ON)
    rl.goto(CMD_RX_ON, RX_ON)
    # rim_rr stays in TRX_OFF
    bench.air_link("transmitter", "rim_rl", loss=1)
    load_tx(tx, frame(1, payload=bytes(30)))
    tx.cmd("t")
    bench.run(0.003)
    reasons = {e.fields["dst"]: e.fields["reason"] for e in rx_events(bench)}
    assert reasons == {"rim_fl": "ok", "rim_fr": "channel", "rim_rl": "loss", "rim_rr": "state"}
    bench.air_link("transmitter", "rim_rl", loss=0, rssi_dbm=-105)
    bench.air_link("transmitter", "rim_fl", rssi_dbm=-60)
    tx.goto(CMD_PLL_ON, PLL_ON)
    tx.cmd("t")
    bench.run(0.003)
    last = {e.fields["dst"]: e.fields["reason"] for e in rx_events(bench)[-4:]}
    assert last["rim_rl"] == "weak" and last["rim_fl"] == "ok"
    assert fl.r(0x147) == 30                              # ED: -60 dBm - (-90 dBm)
    bench.air_config(ber=0.05)                            # 328 bits: P(no error) 5e-8
    tx.cmd("t")
    bench.run(0.003)
    e = rx_events(bench, "rim_fl")[-1]
    assert e.fields["reason"] == "crc" and int(e.fields["bit_errors"]) > 0
    assert not fl.r(PHY_RSSI) & 0x80                      # RX_CRC_VALID = 0 in the buffer


def test_frame_loss_rate_follows_the_configured_probability(bench):
    bench.air_config(loss=0.3, seed=11)
    tx, rx = Poke(bench, "transmitter"), Poke(bench, "rim_fl")
    rx.goto(CMD_RX_ON, RX_ON)
    setup_aret(tx, csma_be=0x00)
    load_tx(tx, frame(1))
    n = 300
    tx.cmd(f"c {n:x} 0", within_s=2.0)
    outcomes = Counter(e.fields["reason"] for e in rx_events(bench, "rim_fl"))
    assert outcomes["ok"] + outcomes["loss"] == n
    assert stats.binomtest(outcomes["loss"], n, 0.3).pvalue > 0.001, outcomes


def exchange_trace(quantum_cyc: int, seed: int = 5) -> str:
    with new_bench(quantum_cyc=quantum_cyc) as b:
        b.air_config(seed=seed, ber=0.0005)
        tx, rx = Poke(b, "transmitter"), Poke(b, "rim_fl")
        setup_aack(rx, 0x0042)
        setup_aret(tx)
        load_tx(tx, frame(0x33, dst=0x0042, ack=True, payload=bytes(40)))
        tx.cmd("c 20 7", within_s=1.0)
        assert len(b.air_frames()) >= 20
        return b.trace()


def test_trace_with_radio_traffic_does_not_depend_on_the_quantum():
    """ACKs go from a rim back to the transmitter, earlier in the lockstep order:
    with radios on the quantum is capped so that every frame is registered before
    any other chip reaches its first bit (air.c), so the traces are identical."""
    ref = hashlib.sha256(exchange_trace(256).encode()).hexdigest()
    for q in (16, 4096, 65536):
        assert hashlib.sha256(exchange_trace(q).encode()).hexdigest() == ref, q


def test_same_seed_same_trace_other_seed_other_outcome():
    a, b = exchange_trace(256, seed=1), exchange_trace(256, seed=1)
    assert a == b
    c = exchange_trace(256, seed=2)
    assert c != a
