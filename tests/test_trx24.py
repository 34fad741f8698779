"""The ATmega128RFA1 transceiver (TRX24) at register level.

Every RFA1 runs firmware/test/regpoke_rfa1, which pokes registers on command and
toggles PF<n> in the vector of IRQ_STATUS bit n (PD4 after a register store, PB4
before a TX start, PD5 in AES_READY). Expected figures come from the ATmega128RFA1
datasheet (Atmel 8266, chapter 9; /work/shared/reference/timing.md), IEEE
802.15.4-2006 and FIPS-197 / NIST SP 800-38A, never from the bench's own output.
"""
from __future__ import annotations

import binascii
import re

import pytest

from harness import paths
from harness.bench import Bench, F_CPU_HZ
from harness.ieee802154 import CHAIN_PSDU_RATE, IEEE_802154_PSDU_RATE

US = F_CPU_HZ // 1_000_000            # cycles per microsecond
SYMBOL = 16 * US                      # IEEE 802.15.4 O-QPSK 2.4 GHz: 16 us
# A vector's pin toggle comes after the interrupt response (4-5 cycles), the
# instruction in progress and the ISR prologue (regpoke_rfa1 pushes the
# call-clobbered registers before its PINx store): a few microseconds at most.
ISR_LATENCY_MAX = 4 * US

RFA1 = paths.CHIPS[1:]
IMAGE = paths.test_image("regpoke_rfa1")

# registers (iom128rfa1.h)
TRXPR, AES_CTRL, AES_STATUS, AES_STATE, AES_KEY = 0x139, 0x13C, 0x13D, 0x13E, 0x13F
TRX_STATUS, TRX_STATE, TRX_CTRL_1, PHY_RSSI, PHY_CC_CCA = 0x141, 0x142, 0x144, 0x146, 0x148
IRQ_MASK, IRQ_STATUS, PART_NUM, VERSION_NUM, MAN_ID_0 = 0x14E, 0x14F, 0x15C, 0x15D, 0x15E
SHORT_ADDR_0, PAN_ID_0, XAH_CTRL_0, CSMA_SEED_1, CSMA_BE = 0x160, 0x162, 0x16C, 0x16E, 0x16F
TST_RX_LENGTH, TRXFBST = 0x17B, 0x180
P_ON, BUSY_RX, BUSY_TX, RX_ON, TRX_OFF, PLL_ON, SLEEP = 0, 1, 2, 6, 8, 9, 15
BUSY_RX_AACK, BUSY_TX_ARET, RX_AACK_ON, TX_ARET_ON, IN_TRANSITION = 0x11, 0x12, 0x16, 0x19, 0x1F
CMD_TX_START, CMD_FORCE_TRX_OFF, CMD_RX_ON, CMD_TRX_OFF, CMD_PLL_ON = 2, 3, 6, 8, 9
CMD_RX_AACK_ON, CMD_TX_ARET_ON = 0x16, 0x19
PLL_LOCK, RX_START, RX_END, CCA_ED_DONE, AMI, TX_END, AWAKE = 0, 2, 3, 4, 5, 6, 7
TRAC = {"SUCCESS": 0, "SUCCESS_DATA_PENDING": 1, "CHANNEL_ACCESS_FAILURE": 3, "NO_ACK": 5,
        "INVALID": 7}

REPLY = re.compile(r"^(ok|err|[rmqE] |c done|p done)")


def crc16_802154(data: bytes) -> int:
    """IEEE 802.15.4 FCS: CRC-16 ITU-T x^16+x^12+x^5+1, bits sent LSB first, from
    binascii's MSB-first CCITT CRC over bit-reversed octets (an independent route)."""
    rev8 = lambda b: int(f"{b:08b}"[::-1], 2)
    c = binascii.crc_hqx(bytes(rev8(b) for b in data), 0)
    return int(f"{c:016b}"[::-1], 2)


def test_reference_crc_is_crc16_kermit():
    assert crc16_802154(b"123456789") == 0x2189      # CRC-16/KERMIT check value


class Poke:
    """Drive one chip's regpoke_rfa1 over its USART."""

    def __init__(self, bench: Bench, chip: str):
        self.b, self.chip = bench, chip

    def cmd(self, line: str, within_s: float = 0.05) -> str:
        self.b.uart_send(self.chip, (line + "\n").encode())
        ev = self.b.run_until_uart(self.chip, REPLY.pattern, within_s=within_s)
        text = str(ev.fields["text"])
        assert text != "err", line
        return text

    def w(self, addr: int, *vals: int) -> None:
        self.cmd(f"w {addr:x} " + " ".join(f"{v:x}" for v in vals))

    def s(self, addr: int, vals) -> None:
        self.cmd(f"s {addr:x} " + " ".join(f"{v:x}" for v in vals))

    def fb(self, addr: int, vals) -> None:
        self.cmd(f"f {addr:x} " + " ".join(f"{v:x}" for v in vals))

    def r(self, addr: int) -> int:
        return int(self.cmd(f"r {addr:x}").split()[2], 16)

    def m(self, addr: int, n: int) -> bytes:
        return bytes(int(x, 16) for x in self.cmd(f"m {addr:x} {n:x}").split()[2:])

    def q(self, addr: int, n: int) -> bytes:
        return bytes(int(x, 16) for x in self.cmd(f"q {addr:x} {n:x}").split()[2:])

    def state(self) -> int:
        return self.r(TRX_STATUS) & 0x1F

    def goto(self, cmd: int, state: int) -> None:
        self.w(TRX_STATE, cmd)
        self.b.run(0.0003)
        assert self.state() == state

    def edges(self, pin: str) -> list[int]:
        """Toggles of a marker pin (not the boot-time switch from input to output)."""
        out, prev = [], "z"
        for e in self.b.select("pin", self.chip):
            if e.fields["pin"] != pin:
                continue
            if prev != "z" and e.fields["level"] != "z":
                out.append(e.t_cyc)
            prev = e.fields["level"]
        return out

    def irq_lines(self) -> list[dict]:
        out = []
        for _, text in self.b.uart_lines(self.chip):
            m = re.match(r"i v=(\d) st=(\w\w) trac=(\d) trx=(\w\w)", text)
            if m:
                out.append({"bit": int(m[1]), "st": int(m[2], 16), "trac": int(m[3]),
                            "trx": int(m[4], 16)})
        return out


def new_bench(**kw) -> Bench:
    b = Bench({c: IMAGE for c in RFA1}, **kw)
    b.run(0.001)
    return b


@pytest.fixture
def bench():
    with new_bench() as b:
        yield b


def frame(seq: int, dst: int = 0xFFFF, pan: int = 0x1234, payload: bytes = b"\xaa",
          ack: bool = False, ftype: int = 1, src: int = 0x0001) -> bytes:
    """Data frame, short addresses, PAN ID compression (IEEE 802.15.4-2006 7.2.1);
    the last two bytes are the FCS placeholder that TX_AUTO_CRC_ON replaces."""
    fcf = ftype | (ack << 5) | (1 << 6) | (2 << 10) | (2 << 14)
    mhr = bytes([fcf & 0xFF, fcf >> 8, seq, pan & 0xFF, pan >> 8, dst & 0xFF, dst >> 8,
                 src & 0xFF, src >> 8])
    return mhr + payload + b"\0\0"


def load_tx(p: Poke, psdu: bytes) -> None:
    p.fb(TRXFBST, bytes([len(psdu)]) + psdu)


# --------------------------------------------------------------------------- state machine

def test_identity_and_reset_values(bench):
    p = Poke(bench, "transmitter")
    assert p.r(PART_NUM) == 0x83 and p.r(VERSION_NUM) == 0x04 and p.r(MAN_ID_0) == 0x1F
    assert p.state() == TRX_OFF
    assert p.r(PHY_CC_CCA) & 0x1F == 11          # channel 11 after reset
    assert p.r(CSMA_BE) == 0x53                  # macMaxBE 5, macMinBE 3
    assert p.r(XAH_CTRL_0) >> 4 == 3             # macMaxFrameRetries 3
    assert (p.r(XAH_CTRL_0) >> 1) & 7 == 4       # macMaxCSMABackoffs 4


def test_transition_times_and_pll_lock_irq(bench):
    p = Poke(bench, "transmitter")
    p.w(IRQ_MASK, 0xFF)
    p.w(TRX_STATE, CMD_PLL_ON)
    bench.run(0.0005)
    t_cmd = p.edges("D4")[-1]
    t_lock = p.edges("F0")[-1]
    assert 110 * US <= t_lock - t_cmd <= 110 * US + ISR_LATENCY_MAX     # TRX_OFF -> PLL_ON
    assert p.state() == PLL_ON
    lock = [i for i in p.irq_lines() if i["bit"] == PLL_LOCK][-1]
    assert lock["st"] & (1 << PLL_LOCK) == 0     # executing the vector cleared the flag
    p.goto(CMD_RX_ON, RX_ON)
    p.goto(CMD_TRX_OFF, TRX_OFF)
    # SLEEP by SLPTR in TRX_OFF, wake-up 240 us after SLPTR falls (AWAKE)
    p.w(TRXPR, 0x02)
    assert p.state() == SLEEP
    p.w(TRXPR, 0x00)
    bench.run(0.0005)
    dt = p.edges("F7")[-1] - p.edges("D4")[-1]
    assert 240 * US <= dt <= 240 * US + ISR_LATENCY_MAX
    assert p.state() == TRX_OFF


def test_masked_irq_sets_the_flag_and_write_one_clears(bench):
    p = Poke(bench, "transmitter")
    p.w(IRQ_MASK, 0x00)
    p.goto(CMD_PLL_ON, PLL_ON)
    assert p.r(IRQ_STATUS) & (1 << PLL_LOCK)
    assert not p.edges("F0")                     # no vector while masked
    p.w(IRQ_STATUS, 1 << PLL_LOCK)
    assert p.r(IRQ_STATUS) & (1 << PLL_LOCK) == 0


def test_basic_tx_rx_timing_fcs_and_buffer(bench):
    tx, rx = Poke(bench, "transmitter"), Poke(bench, "rim_fl")
    for p in (tx, rx):
        p.w(IRQ_MASK, 0xFF)
    tx.goto(CMD_PLL_ON, PLL_ON)
    rx.goto(CMD_RX_ON, RX_ON)
    psdu = frame(7, payload=bytes(range(20)))
    load_tx(tx, psdu)
    tx.cmd("t")
    bench.run(0.003)
    t_trig = tx.edges("B4")[-1]
    air = bench.air_frames()[-1]
    n = len(psdu)
    t0, t_end = int(air.fields["t0"]), air.t_cyc
    assert 16 * US <= t0 - t_trig <= 16 * US + 4        # PLL_ON -> BUSY_TX 16 us
    assert t_end - t0 == (n + 6) * 32 * US                # SHR 5 + PHR 1 + PSDU bytes
    fcs = crc16_802154(psdu[:-2])
    on_air = bytes.fromhex(str(air.fields["psdu"]))
    assert on_air == psdu[:-2] + bytes([fcs & 0xFF, fcs >> 8])
    # receiver: RX_START after SHR + PHR, RX_END at the end, same ISR both times
    t_rs, t_re = rx.edges("F2")[-1], rx.edges("F3")[-1]
    assert abs((t_re - t_rs) - n * 32 * US) <= 8
    assert 0 <= t_rs - (t0 + 192 * US) <= ISR_LATENCY_MAX
    # transmitter: TX_END at the end of the frame, PLL_ON 32 us later
    assert 0 <= tx.edges("F6")[-1] - t_end <= ISR_LATENCY_MAX
    assert tx.state() == PLL_ON
    assert rx.r(TST_RX_LENGTH) == n
    assert rx.m(TRXFBST, n) == on_air
    assert rx.r(PHY_RSSI) & 0x80                          # RX_CRC_VALID
    assert rx.r(TRXFBST + n) == 255                       # LQI after the PSDU
    assert rx.state() == RX_ON


# High Data Rate Modes (ATmega128RFA1 datasheet 8266 "High Data Rate Modes";
# ATmega2564RFR2 42073A 9.8.2, Table 9-27): SHR and PHR at 250 kb/s, the PSDU at
# TRX_CTRL_2.OQPSK_DATA_RATE's rate, 8 bits per octet; sensitivity by rate.
TRX_CTRL_2 = 0x14C
PSDU_RATE_KBPS = {0: 250, 1: 500, 2: 1000, 3: 2000}
HDR_SENSITIVITY_DBM = {0: -100, 1: -96, 2: -94, 3: -86}
SHR_PHR_US = 6 * 8 / 250 * 1000         # 4 preamble + SFD + PHR octets at 250 kb/s: 192 us


def hdr_frame(bench, rate_tx: int, rate_rx: int, rssi_dbm: float | None = None):
    tx, rx = Poke(bench, "transmitter"), Poke(bench, "rim_fl")
    for p in (tx, rx):
        p.w(IRQ_MASK, 0xFF)
    tx.w(TRX_CTRL_2, 0x7C | rate_tx)                       # reserved bits 6:2 read 0
    rx.w(TRX_CTRL_2, rate_rx)
    if rssi_dbm is not None:
        bench.air_link("transmitter", "rim_fl", rssi_dbm=rssi_dbm)
    tx.goto(CMD_PLL_ON, PLL_ON)
    rx.goto(CMD_RX_ON, RX_ON)
    psdu = frame(9, payload=bytes(range(17)))               # the trigger's 28 octets
    load_tx(tx, psdu)
    tx.cmd("t")
    bench.run(0.003)
    return tx, rx, psdu, bench.air_frames()[-1]


@pytest.mark.parametrize("rate", [1, 2, 3])
def test_high_data_rate_air_time_and_reception(bench, rate):
    tx, rx, psdu, air = hdr_frame(bench, rate, rate)
    assert tx.r(TRX_CTRL_2) == rate
    n = len(psdu)
    t0, t_end = int(air.fields["t0"]), air.t_cyc
    psdu_us = n * 8 / PSDU_RATE_KBPS[rate] * 1000
    assert t_end - t0 == round((SHR_PHR_US + psdu_us) * US)  # 28 octets: 416 us at 1000 kb/s
    t_rs, t_re = rx.edges("F2")[-1], rx.edges("F3")[-1]
    assert 0 <= t_rs - (t0 + 192 * US) <= ISR_LATENCY_MAX  # the PHR at 250 kb/s as ever
    assert abs((t_re - t_rs) - psdu_us * US) <= 8
    assert rx.r(PHY_RSSI) & 0x80 and rx.r(TST_RX_LENGTH) == n


def test_high_data_rate_needs_the_receivers_rate_and_its_sensitivity(bench):
    # a receiver at 250 kb/s synchronises on the SHR and reads the PHR of a
    # 1000 kb/s frame, but its PSDU fails the FCS
    _, rx, psdu, _ = hdr_frame(bench, 2, 0)
    assert rx.edges("F2") and rx.edges("F3")
    assert not rx.r(PHY_RSSI) & 0x80
    rx_ev = [e for e in bench.select("rx") if e.fields["dst"] == "rim_fl"][-1]
    assert rx_ev.fields["reason"] == "crc"


@pytest.mark.parametrize("rate,rssi,ok", [(3, HDR_SENSITIVITY_DBM[3] - 1, False),
                                          (3, HDR_SENSITIVITY_DBM[3] + 1, True),
                                          (0, HDR_SENSITIVITY_DBM[3] - 1, True)])
def test_high_data_rate_sensitivity(bench, rate, rssi, ok):
    _, rx, _, _ = hdr_frame(bench, rate, rate, rssi_dbm=rssi)
    assert bool(rx.r(PHY_RSSI) & 0x80) == ok


def test_busy_states_while_on_air(bench):
    tx, rx = Poke(bench, "transmitter"), Poke(bench, "rim_fl")
    tx.goto(CMD_PLL_ON, PLL_ON)
    rx.goto(CMD_RX_ON, RX_ON)
    load_tx(tx, frame(1, payload=bytes(100)))             # 3.7 ms on air
    tx.cmd("t")
    assert tx.state() == BUSY_TX
    assert rx.state() == BUSY_RX
    bench.run(0.005)
    assert tx.state() == PLL_ON and rx.state() == RX_ON


# --------------------------------------------------------------------------- extended mode

def setup_aack(p: Poke, short: int, pan: int = 0x1234, set_pd: bool = False) -> None:
    p.w(IRQ_MASK, 0xFF)
    p.w(SHORT_ADDR_0, short & 0xFF, )
    p.w(SHORT_ADDR_0 + 1, short >> 8)
    p.w(PAN_ID_0, pan & 0xFF)
    p.w(PAN_ID_0 + 1, pan >> 8)
    if set_pd:
        p.w(CSMA_SEED_1, p.r(CSMA_SEED_1) | 0x20)
    p.goto(CMD_PLL_ON, PLL_ON)
    p.goto(CMD_RX_AACK_ON, RX_AACK_ON)


def setup_aret(p: Poke, csma_be: int | None = None, xah: int | None = None) -> None:
    p.w(IRQ_MASK, 0xFF)
    if csma_be is not None:
        p.w(CSMA_BE, csma_be)
    if xah is not None:
        p.w(XAH_CTRL_0, xah)
    p.goto(CMD_PLL_ON, PLL_ON)
    p.goto(CMD_TX_ARET_ON, TX_ARET_ON)


def tx_end_trac(p: Poke) -> int:
    return [i for i in p.irq_lines() if i["bit"] == TX_END][-1]["trac"]


def test_aret_ack_12_symbols_after_the_frame_and_success(bench):
    tx, rx = Poke(bench, "transmitter"), Poke(bench, "rim_fl")
    setup_aack(rx, 0x0042)
    setup_aret(tx)
    psdu = frame(0x5A, dst=0x0042, ack=True, payload=b"hello")
    load_tx(tx, psdu)
    tx.cmd("t")
    assert tx.r(TRX_STATE) >> 5 == TRAC["INVALID"]       # while the transaction runs
    bench.run(0.01)
    frames = bench.air_frames()
    data, ack = frames[-2], frames[-1]
    assert data.fields["src"] == "transmitter" and ack.fields["src"] == "rim_fl"
    assert int(ack.fields["t0"]) - data.t_cyc == 12 * SYMBOL      # aTurnaroundTime
    ack_psdu = bytes.fromhex(str(ack.fields["psdu"]))
    assert len(ack_psdu) == 5 and ack.t_cyc - int(ack.fields["t0"]) == 352 * US
    assert ack_psdu[0] & 7 == 2 and ack_psdu[2] == 0x5A           # ACK frame, same seq
    assert crc16_802154(ack_psdu[:3]) == ack_psdu[3] | ack_psdu[4] << 8
    assert tx_end_trac(tx) == TRAC["SUCCESS"]
    assert tx.state() == TX_ARET_ON
    # the receiver: RX_END with TRAC SUCCESS, AMI after the MAC header (9 bytes)
    t_rs, t_ami = rx.edges("F2")[-1], rx.edges("F5")[-1]
    assert abs((t_ami - t_rs) - 9 * 32 * US) <= 8
    assert rx.m(TRXFBST, len(psdu))[:-2] == psdu[:-2]


def test_aret_success_data_pending(bench):
    tx, rx = Poke(bench, "transmitter"), Poke(bench, "rim_fl")
    setup_aack(rx, 0x0042, set_pd=True)
    setup_aret(tx)
    # MAC command frame (type 3), command 0x04 data request, ACK requested
    load_tx(tx, frame(3, dst=0x0042, ack=True, ftype=3, payload=b"\x04"))
    tx.cmd("t")
    bench.run(0.01)
    assert bytes.fromhex(str(bench.air_frames()[-1].fields["psdu"]))[0] & 0x10  # frame pending
    assert tx_end_trac(tx) == TRAC["SUCCESS_DATA_PENDING"]


def test_aret_no_ack_after_max_frame_retries(bench):
    tx, rx = Poke(bench, "transmitter"), Poke(bench, "rim_fl")
    setup_aack(rx, 0x0042)
    setup_aret(tx, xah=(2 << 4) | (4 << 1))              # MAX_FRAME_RETRIES 2
    load_tx(tx, frame(9, dst=0x0099, ack=True))          # nobody has 0x0099
    tx.cmd("t")
    bench.run(0.03)
    sent = [f for f in bench.air_frames() if f.fields["src"] == "transmitter"]
    assert len(sent) == 1 + 2                            # first try + 2 retries
    assert not [f for f in bench.air_frames() if f.fields["src"] == "rim_fl"]
    # each retry waits macAckWaitDuration (54 symbols) after the frame, then CSMA-CA
    for a, b in zip(sent, sent[1:]):
        assert int(b.fields["t0"]) - a.t_cyc >= 54 * SYMBOL + 8 * SYMBOL + 16 * US
    assert tx_end_trac(tx) == TRAC["NO_ACK"]


def test_aret_channel_access_failure_under_a_jammer(bench):
    bench.air_config(jam_ch=11, jam_duty=1)
    tx = Poke(bench, "transmitter")
    setup_aret(tx, csma_be=0x00)                          # BE 0: no backoff delay
    load_tx(tx, frame(1))
    tx.cmd("t")
    bench.run(0.01)
    assert not bench.air_frames()
    assert tx_end_trac(tx) == TRAC["CHANNEL_ACCESS_FAILURE"]
    # macMaxCSMABackoffs 4: five CCAs of 8 symbols, no backoff with BE 0
    dt = tx.edges("F6")[-1] - tx.edges("B4")[-1]
    assert 5 * 8 * SYMBOL <= dt <= 5 * 8 * SYMBOL + ISR_LATENCY_MAX


def test_aack_filter_and_no_ack_for_broadcast_or_other_pan(bench):
    tx, rx = Poke(bench, "transmitter"), Poke(bench, "rim_fl")
    setup_aack(rx, 0x0042)
    setup_aret(tx)
    for psdu in (frame(1, dst=0xFFFF, ack=True),          # broadcast: never acknowledged
                 frame(2, dst=0x0042, pan=0x9999, ack=True),   # another PAN: filtered
                 frame(3, dst=0x0043, ack=True)):              # another address
        load_tx(tx, psdu)
        tx.cmd("t")
        bench.run(0.025)                                  # 4 attempts with CSMA-CA
    assert not [f for f in bench.air_frames() if f.fields["src"] == "rim_fl"]
    # TX_ARET retries every frame with the ACK request bit (no ACK comes back):
    # 4 copies each; only the broadcast copies pass the filter (RX_END)
    sent = [bytes.fromhex(str(f.fields["psdu"]))[2] for f in bench.air_frames()]
    assert sent == [1] * 4 + [2] * 4 + [3] * 4
    ends = [i for i in rx.irq_lines() if i["bit"] == RX_END]
    assert len(ends) == 4


def test_manual_cca_and_ed(bench):
    p = Poke(bench, "rim_fl")
    p.w(IRQ_MASK, 0xFF)
    p.goto(CMD_PLL_ON, PLL_ON)
    p.goto(CMD_RX_ON, RX_ON)
    p.w(PHY_CC_CCA, 0x80 | (1 << 5) | 11)                # CCA mode 1, channel 11
    bench.run(0.0005)
    assert 0 <= p.edges("F4")[-1] - p.edges("D4")[-1] - 8 * SYMBOL <= ISR_LATENCY_MAX
    st = p.r(TRX_STATUS)
    assert st & 0x80 and st & 0x40                        # CCA_DONE, idle
    bench.air_config(jam_ch=11, jam_duty=1)
    p.w(PHY_CC_CCA, 0x80 | (1 << 5) | 11)
    bench.run(0.0005)
    st = p.r(TRX_STATUS)
    assert st & 0x80 and not st & 0x40                    # busy
    # ED: a -40 dBm jammer is 50 dB above RSSI_BASE_VAL (-90 dBm)
    p.w(0x147, 0)
    bench.run(0.0005)
    assert p.r(0x147) == 50


# --------------------------------------------------------------------------- AES

FIPS_KEY = bytes.fromhex("000102030405060708090a0b0c0d0e0f")
FIPS_PT = bytes.fromhex("00112233445566778899aabbccddeeff")
FIPS_CT = bytes.fromhex("69c4e0d86a7b0430d8cdb78070b4c55a")        # FIPS-197 C.1
FIPS_LAST_ROUND_KEY = bytes.fromhex("13111d7fe3944a17f307a78b4d2b30c5")  # C.1 round[10].k_sch


def aes_run(p: Poke, ctrl: int, key: bytes | None, block: bytes) -> bytes:
    p.r(AES_CTRL)                                         # re-initialise the buffer pointers
    if key is not None:
        p.s(AES_KEY, key)
    p.s(AES_STATE, block)
    p.w(AES_CTRL, ctrl | 0x80)                            # AES_REQUEST
    p.b.run(0.0002)
    assert p.r(AES_STATUS) & 0x01                          # AES_DONE
    return p.q(AES_STATE, 16)


def test_aes_ecb_fips197_and_decryption_key_readback(bench):
    p = Poke(bench, "transmitter")
    assert aes_run(p, 0x04, FIPS_KEY, FIPS_PT) == FIPS_CT   # AES_IM: AES_READY vector
    t = p.edges("D5")[-1] - p.edges("D4")[-1]
    assert 24 * US <= t <= 24 * US + ISR_LATENCY_MAX
    assert p.q(AES_KEY, 16) == FIPS_LAST_ROUND_KEY        # the decryption key
    # the key written stays in use for the next run
    assert aes_run(p, 0x00, None, FIPS_PT) == FIPS_CT
    # ECB decryption with the last round key as its key
    assert aes_run(p, 0x08, FIPS_LAST_ROUND_KEY, FIPS_CT) == FIPS_PT
    assert p.q(AES_KEY, 16) == FIPS_KEY


def test_aes_cbc_sp800_38a():
    key = bytes.fromhex("2b7e151628aed2a6abf7158809cf4f3c")
    iv = bytes.fromhex("000102030405060708090a0b0c0d0e0f")
    pts = [bytes.fromhex("6bc1bee22e409f96e93d7e117393172a"),
           bytes.fromhex("ae2d8a571e03ac9c9eb76fac45af8e51"),
           bytes.fromhex("30c81c46a35ce411e5fbc1191a0a52ef")]
    cts = [bytes.fromhex("7649abac8119b246cee98e9b12e9197d"),
           bytes.fromhex("5086cb9b507219ee95db113a917678b2"),
           bytes.fromhex("73bed6b8e3c1743b7116e69e22229516")]   # SP 800-38A F.2.1
    with new_bench() as b:
        p = Poke(b, "rim_rr")
        # the first block: ECB of P1 xor IV (the datasheet's procedure), then CBC
        out = [aes_run(p, 0x00, key, bytes(x ^ y for x, y in zip(pts[0], iv)))]
        for pt in pts[1:]:
            out.append(aes_run(p, 0x20, None, pt))
        assert out == cts


def test_aack_rx_start_for_every_frame_ami_on_address_match_rx_end_only_when_valid(bench):
    """Datasheet 9.4 (RX_AACK_ON, Extended Operating Mode): RX_START is issued once the
    SHR and PHR of a frame are received, before any filtering; AMI when the MAC header
    matched the address filter; RX_END only for a frame that passed the filter with a
    valid FCS. PHY_RSSI.RX_CRC_VALID tells the FCS of the last frame. The rim counts
    the frames its filter dropped from exactly this (firmware/common/trx.h)."""
    rx = Poke(bench, "rim_fl")
    setup_aack(rx, 0x0042)

    def fcs(body: bytes, good: bool = True) -> bytes:
        c = crc16_802154(body) ^ (0 if good else 0x5A5A)
        return body + bytes([c & 0xFF, c >> 8])

    cases = [  # (PSDU, the IRQ bits expected, RX_CRC_VALID)
        (fcs(frame(1, dst=0x0042)[:-2]), [RX_START, AMI, RX_END], 1),          # for us
        (fcs(frame(2, dst=0x0043)[:-2]), [RX_START], 1),                       # another address
        (fcs(frame(3, dst=0x0042, pan=0x9999)[:-2]), [RX_START], 1),           # another PAN
        (fcs(frame(4, dst=0x0042)[:-2], good=False), [RX_START, AMI], 0),      # bad FCS
        (fcs(frame(5, dst=0x0042, ftype=2)[:-2]), [RX_START], 1),              # ACK type: never passes
    ]
    for psdu, bits, crc_valid in cases:
        n = len(rx.irq_lines())
        bench.air_send(psdu, 11, rate=IEEE_802154_PSDU_RATE)     # the regpoke radios: 250 kb/s
        bench.run(0.004)
        assert [i["bit"] for i in rx.irq_lines()[n:]] == bits, psdu.hex()
        assert rx.state() == RX_AACK_ON
        assert (rx.r(PHY_RSSI) >> 7) == crc_valid


def test_the_harness_names_the_firmwares_data_rate():
    """air_send's default rate is the one every radio of the chain sets (trx.h)."""
    trx_h = (paths.ROOT / "firmware" / "common" / "trx.h").read_text()
    rate_name = re.search(r"#define TRX_PSDU_RATE\s+(\w+)", trx_h).group(1)
    value = re.search(rf"#define {rate_name}\s+0x([0-9A-Fa-f]+)u", trx_h).group(1)
    assert int(value, 16) == CHAIN_PSDU_RATE


def test_pll_on_during_busy_rx_aack_waits_for_the_frame_and_its_ack(bench):
    """ATmega128RFA1 datasheet 9.4.2.2 (State Control): RX_AACK is left by PLL_ON, and
    "if the radio transceiver is within a frame receive or acknowledgment procedure
    (BUSY_RX_AACK) the state change is executed after finishing"; only FORCE_PLL_ON /
    FORCE_TRX_OFF cancel it. A PLL_ON stored (PD4's toggle) while a frame to this radio
    is on air: the frame is received (RX_END, the PSDU in the buffer), its ACK goes out
    12 symbols after it, and then the radio is in PLL_ON."""
    tx, rx = Poke(bench, "transmitter"), Poke(bench, "rim_fl")
    setup_aack(rx, 0x0042)
    setup_aret(tx)
    psdu = frame(0x33, dst=0x0042, ack=True, payload=bytes(range(100)))   # 3.7 ms on air
    load_tx(tx, psdu)
    tx.cmd("t")
    rx.w(TRX_STATE, CMD_PLL_ON)
    bench.run(0.01)
    data = [f for f in bench.air_frames() if f.fields["src"] == "transmitter"][0]
    t_store = rx.edges("D4")[-1]
    assert int(data.fields["t0"]) + 192 * US < t_store < data.t_cyc      # after the PHR, before the end
    ack = bench.air_frames()[1]
    assert ack.fields["src"] == "rim_fl" and int(ack.fields["t0"]) - data.t_cyc == 12 * SYMBOL
    assert [i for i in rx.irq_lines() if i["bit"] == RX_END]
    assert rx.r(TST_RX_LENGTH) == len(psdu) and rx.m(TRXFBST, 32) == psdu[:32]
    assert tx_end_trac(tx) == TRAC["SUCCESS"]
    assert rx.state() == PLL_ON


def test_force_pll_on_cancels_a_busy_rx_aack_frame(bench):
    """The same frame, FORCE_PLL_ON (TRX_CMD 0x04) instead: the reception is cancelled,
    no RX_END, no ACK (the sender's single attempt ends NO_ACK), PLL_ON."""
    tx, rx = Poke(bench, "transmitter"), Poke(bench, "rim_fl")
    setup_aack(rx, 0x0042)
    setup_aret(tx, xah=0x0E)                              # one attempt: no frame retries, no CSMA
    psdu = frame(0x34, dst=0x0042, ack=True, payload=bytes(range(100)))
    load_tx(tx, psdu)
    tx.cmd("t")
    rx.w(TRX_STATE, 0x04)                                 # FORCE_PLL_ON
    bench.run(0.01)
    data = [f for f in bench.air_frames() if f.fields["src"] == "transmitter"][-1]
    assert int(data.fields["t0"]) + 192 * US < rx.edges("D4")[-1] < data.t_cyc
    assert not [f for f in bench.air_frames() if f.fields["src"] == "rim_fl"]
    assert not [i for i in rx.irq_lines() if i["bit"] == RX_END]
    assert tx_end_trac(tx) == TRAC["NO_ACK"]
    assert rx.state() == PLL_ON
