"""The AT90CAN128 CAN controller model (harness/simbench/can.c) at register level.

The test image firmware/test/regpoke/ pokes registers on command over USART0;
the harness's virtual nodes are the other end of the bus (harness/simbench/
canbus.c). Every expectation comes from the AT90CAN32/64/128 datasheet (Atmel
7679, chapter 19 "CAN - Controller Area Network") or from ISO 11898-1; section
numbers are given where a rule is used. Cycle figures are 16 MHz cycles; at
500 kbit/s a bit is 32 cycles.
"""
from __future__ import annotations

import pytest

from harness import paths
from harness.bench import Bench

IMAGE = paths.test_image("regpoke")
BIT = 32                    # cycles per bit at 500 kbit/s

# register addresses (datasheet 19.11 / iocan128.h)
CANGCON, CANGSTA, CANGIT, CANGIE = 0xD8, 0xD9, 0xDA, 0xDB
CANEN2, CANEN1, CANIE2, CANIE1, CANSIT2, CANSIT1 = 0xDC, 0xDD, 0xDE, 0xDF, 0xE0, 0xE1
CANBT1, CANBT2, CANBT3, CANTCON, CANTIML, CANTIMH = 0xE2, 0xE3, 0xE4, 0xE5, 0xE6, 0xE7
CANTTCL, CANTTCH, CANTEC, CANREC, CANHPMOB, CANPAGE = 0xE8, 0xE9, 0xEA, 0xEB, 0xEC, 0xED
CANSTMOB, CANCDMOB = 0xEE, 0xEF
CANIDT4, CANIDT3, CANIDT2, CANIDT1 = 0xF0, 0xF1, 0xF2, 0xF3
CANIDM4, CANIDM3, CANIDM2, CANIDM1 = 0xF4, 0xF5, 0xF6, 0xF7
CANSTML, CANSTMH, CANMSG = 0xF8, 0xF9, 0xFA

# bits
ABRQ, OVRQ, TTC, SYNTTC, LISTEN, TEST, ENASTB, SWRES = (1 << b for b in range(7, -1, -1))
TXBSY, RXBSY, ENFG, BOFF, ERRP = 1 << 4, 1 << 3, 1 << 2, 1 << 1, 1 << 0
CANIT, BOFFIT, OVRTIM, BXOK, SERG, CERG, FERG, AERG = (1 << b for b in range(7, -1, -1))
ENIT, ENBOFF, ENRX, ENTX, ENERR, ENBX, ENERG, ENOVRT = (1 << b for b in range(7, -1, -1))
DLCW, TXOK, RXOK, BERR, SERR, CERR, FERR, AERR = (1 << b for b in range(7, -1, -1))
CONMOB_TX, CONMOB_RX, CONMOB_FB = 0x40, 0x80, 0xC0
RPLV, IDE = 1 << 5, 1 << 4
AINC = 1 << 3

# 500 kbit/s at 16 MHz, the datasheet's bit-timing table: TQ = 2/16 MHz,
# 16 TQ per bit (SYNC 1 + PRS 7 + PHS1 4 + PHS2 4)
BT_500K = (0x02, 0x0C, 0x37)
BT_250K = (0x06, 0x0C, 0x37)   # BRP = 3: the same 16 TQ of 250 ns


class Regpoke:
    """Register access to the gateway through the regpoke image."""

    def __init__(self, bench: Bench):
        self.b = bench
        bench.run_until_uart("gateway", r"^regpoke ready$", within_s=0.05)

    def _cmd(self, line: str, pattern: str):
        self.b.uart_send("gateway", (line + "\n").encode())
        return self.b.run_until_uart("gateway", pattern, within_s=0.05, step_s=0.0001)

    def w(self, addr: int, val: int) -> int:
        """Write; returns the cycle of the store (PA0 toggles right after it)."""
        n = len(self.b.events)
        self._cmd(f"w {addr:x} {val:x}", r"^ok$")
        marks = [e for e in self.b.events[n:]
                 if e.kind == "pin" and e.chip == "gateway" and e.fields["pin"] == "A0"]
        return marks[-1].t_cyc

    def s(self, addr: int, values) -> None:
        self._cmd(f"s {addr:x} " + " ".join(f"{v:x}" for v in values), r"^ok$")

    def r(self, addr: int) -> int:
        ev = self._cmd(f"r {addr:x}", rf"^r {addr:04x} ")
        return int(ev.fields["text"].split()[2], 16)

    def q(self, addr: int, n: int) -> list[int]:
        ev = self._cmd(f"q {addr:x} {n:x}", rf"^q {addr:04x}")
        return [int(v, 16) for v in ev.fields["text"].split()[2:]]

    def m(self, addr: int, n: int) -> list[int]:
        ev = self._cmd(f"m {addr:x} {n:x}", rf"^m {addr:04x}")
        return [int(v, 16) for v in ev.fields["text"].split()[2:]]

    # -- helpers built on the datasheet's register layout (19.11) --

    def enable(self, bt=BT_500K, gie=0) -> int:
        """Bit timing, interrupts, ENASTB; returns the cycle of the ENASTB write."""
        for a, v in zip((CANBT1, CANBT2, CANBT3), bt):
            self.w(a, v)
        if gie:
            self.w(CANGIE, gie)
        t = self.w(CANGCON, ENASTB)
        assert self.r(CANGSTA) & ENFG
        return t

    def page(self, mob: int, indx: int = 0, ainc: bool = False) -> None:
        self.w(CANPAGE, mob << 4 | (AINC if ainc else 0) | indx)

    def tags(self, base: int, can_id: int, ext: bool, rtr: bool, low: int = 0) -> None:
        """IDT (base CANIDT4) or IDM (base CANIDM4) in the datasheet's layout."""
        if ext:
            regs = [can_id >> 21 & 0xFF, can_id >> 13 & 0xFF, can_id >> 5 & 0xFF, can_id << 3 & 0xF8]
        else:
            regs = [can_id >> 3 & 0xFF, (can_id & 7) << 5, 0, 0]
        regs[3] |= (4 if rtr else 0) | low
        for k, v in enumerate(regs):            # CANxx1 is base + 3
            self.w(base + 3 - k, v)

    def mob_tx(self, mob: int, can_id: int, data: bytes = b"", ext=False, rtr=False, dlc=None):
        self.page(mob)
        self.tags(CANIDT4, can_id, ext, rtr)
        if data:
            self.s(CANMSG, data)
        self.w(CANSTMOB, 0)
        self.w(CANCDMOB, CONMOB_TX | (IDE if ext else 0) | (len(data) if dlc is None else dlc))

    def mob_rx(self, mob: int, can_id: int, mask: int, ext=False, rtr=False, rtrmsk=False,
               idemsk=True, dlc=8, conmob=CONMOB_RX, rplv=False):
        self.page(mob)
        self.tags(CANIDT4, can_id, ext, rtr)
        self.tags(CANIDM4, mask, ext, rtrmsk, low=1 if idemsk else 0)
        self.w(CANSTMOB, 0)
        self.w(CANCDMOB, conmob | (RPLV if rplv else 0) | (IDE if ext else 0) | dlc)

    def mob_state(self, mob: int) -> dict:
        self.page(mob)
        st, cd, t4, t3, t2, t1, m4, m3, m2, m1, sl, sh = self.m(CANSTMOB, 12)
        ext = bool(cd & IDE)
        can_id = (t1 << 21 | t2 << 13 | t3 << 5 | t4 >> 3) if ext else (t1 << 3 | t2 >> 5)
        return {"st": st, "cd": cd, "id": can_id, "ext": ext, "rtr": bool(t4 & 4),
                "dlc": cd & 15, "stm": sh << 8 | sl}

    def wait_isr(self, kind="canit", count=1, within_s=0.02):
        """Until the ISR's report lines (printed by the main loop: 2 ms of UART at
        250 kBd each) number count."""
        deadline = self.b.t_s + within_s
        while len(self.isr_lines(kind)) < count:
            assert self.b.t_s < deadline, f"no {kind} report within {within_s} s"
            self.b.run(seconds=0.0005)

    def isr_lines(self, kind="canit"):
        return [t for _, t in self.b.uart_lines("gateway") if t.startswith(f"i {kind}")]


@pytest.fixture
def gw():
    if not IMAGE.exists():
        pytest.fail(f"test image not built: {IMAGE}")
    with Bench({"gateway": IMAGE}) as b:
        yield Regpoke(b)


def frames(b, src=None):
    return [e for e in b.can_frames() if src is None or e.fields["src"] == src]


def fields(line: str) -> dict:
    return dict(kv.split("=", 1) for kv in line.split()[2:])


# ---------------------------------------------------------------------------


def test_reset_values_and_read_only_registers(gw):
    # 19.11: CANGCON, CANGSTA, CANGIT, CANGIE, CANEN, CANSIT, CANBT, CANTCON,
    # CANTIM, CANTEC, CANREC reset to 0; CANHPMOB reads HPMOB = 0xF with no interrupt
    assert gw.m(CANGCON, 20) == [0] * 20
    assert gw.r(CANHPMOB) == 0xF0
    # CANEN, CANSIT, CANTEC, CANREC and CANGSTA are read-only
    for a in (CANGSTA, CANEN2, CANEN1, CANSIT2, CANSIT1, CANTEC, CANREC, CANTIML):
        gw.w(a, 0xFF)
        assert gw.r(a) == 0
    # CANHPMOB: only CGP3:0 are writable
    gw.w(CANHPMOB, 0xA5)
    assert gw.r(CANHPMOB) == 0xF5


def test_rx_11bit_mask_rtr_ide_and_dlcw(gw):
    gw.enable()
    # 19.5.1.3 Rx data frame: IDT 0x120, IDMSK 0x7F0 (IDT3..0 don't care),
    # RTRMSK = 1 with RTRTAG = 0 (data only), IDEMSK = 1 (standard only), DLC 8
    gw.mob_rx(0, 0x120, 0x7F0, rtrmsk=True, idemsk=True, dlc=8)
    b = gw.b
    b.can_send(0x135, b"\x01")                       # outside the mask
    b.can_send(0x12A, remote=True, dlc=3)            # remote: RTRMSK rejects it
    b.can_send(0x120 << 18 | 0x5, b"\x02", extended=True)   # 29-bit: IDEMSK rejects it
    b.run(seconds=0.002)
    st = gw.mob_state(0)
    assert st["st"] == 0 and gw.r(CANEN2) & 1, "no matching frame yet: MOb still enabled"
    b.can_send(0x12A, b"\xa1\xb2\xc3")
    b.run(seconds=0.001)
    st = gw.mob_state(0)
    # RXOK, and DLCW: "the incoming message does not have the DLC expected";
    # DLC, IDT and RTRTAG updated from the frame; CANEN bit cleared
    assert st["st"] == RXOK | DLCW
    assert (st["id"], st["dlc"], st["rtr"], st["ext"]) == (0x12A, 3, False, False)
    assert st["cd"] & 0xC0 == CONMOB_RX, "CONMOB is not cleared by the reception"
    assert gw.r(CANEN2) & 1 == 0
    gw.page(0)
    assert gw.q(CANMSG, 3) == [0xA1, 0xB2, 0xC3]
    # every frame was acknowledged by the harness: all four went out once
    assert len(frames(b)) == 4


def test_rx_29bit_mask_and_rtr(gw):
    gw.enable()
    # MOb 2: 29-bit IDT 0x1234500, IDMSK 0x1FFFFF00: the low byte is don't care
    gw.mob_rx(2, 0x1234500, 0x1FFFFF00, ext=True, rtrmsk=True, idemsk=True, dlc=4)
    # MOb 3: remote frames only (RTRTAG = 1, RTRMSK = 1), 11-bit 0x2F0, exact
    gw.mob_rx(3, 0x2F0, 0x7FF, rtr=True, rtrmsk=True, dlc=0)
    b = gw.b
    b.can_send(0x1334567, b"\x00" * 4, extended=True)     # differs above the mask
    b.can_send(0x2F0, b"\x11")                            # data frame for MOb 3: rejected
    b.run(seconds=0.001)
    assert gw.mob_state(2)["st"] == 0 and gw.mob_state(3)["st"] == 0
    b.can_send(0x12345AB, b"\x10\x20\x30\x40", extended=True)
    b.can_send(0x2F0, remote=True, dlc=0)
    b.run(seconds=0.001)
    s2, s3 = gw.mob_state(2), gw.mob_state(3)
    assert s2["st"] == RXOK and (s2["id"], s2["ext"], s2["dlc"]) == (0x12345AB, True, 4)
    assert s3["st"] == RXOK and s3["rtr"] and s3["id"] == 0x2F0


def test_lowest_mob_number_wins_not_lowest_identifier(gw):
    # 19.5 "priority is given to the lower one [MOb] in case of multi matching";
    # 19.5.1.2 "the CAN channel scans all the MObs in Tx configuration, finds the
    # MOb having the highest priority": MOb 1 (id 0x300) goes before MOb 3
    # (id 0x080) although 0x080 would win an arbitration on the wire
    for a, v in zip((CANBT1, CANBT2, CANBT3), BT_500K):
        gw.w(a, v)
    gw.mob_tx(3, 0x080, b"\x03")
    gw.mob_tx(1, 0x300, b"\x01")
    assert gw.r(CANEN2) == 0b1010           # enabled while the controller is in standby
    gw.w(CANGCON, ENASTB)
    gw.b.run(seconds=0.001)
    got = [(int(e.fields["id"], 16), int(e.fields["mob"])) for e in frames(gw.b, "gateway")]
    assert got == [(0x300, 1), (0x080, 3)]
    assert gw.r(CANEN2) == 0


def test_txok_interrupt_gating_and_hpmob(gw):
    gw.enable()
    # TXOK without ENTX: the flag is set, CANSIT stays 0, no interrupt
    gw.w(CANIE2, 1 << 4)
    gw.w(CANGIE, ENIT)
    gw.mob_tx(4, 0x321, b"\xde\xad")
    gw.b.run(seconds=0.0005)
    assert gw.mob_state(4)["st"] == TXOK
    assert gw.r(CANSIT2) == 0 and (gw.r(CANGIT) & CANIT) == 0 and not gw.isr_lines()
    # ENTX: CANSIT2 bit 4 = IEMOB4 && TXOK && ENTX; CANIT; the vector fires
    gw.w(CANGIE, ENIT | ENTX)
    gw.wait_isr()
    lines = gw.isr_lines()
    assert len(lines) == 1
    f = fields(lines[0])
    assert int(f["sit2"], 16) == 1 << 4 and int(f["sit1"], 16) == 0
    assert int(f["git"], 16) & CANIT
    assert int(f["hp"], 16) >> 4 == 4                # HPMOB = 4
    # two MObs flagged: CANHPMOB names the lower number
    gw.w(CANIE2, 0xFF)
    gw.mob_tx(6, 0x322, b"\x01")
    gw.mob_tx(2, 0x323, b"\x02")
    gw.b.run(seconds=0.001)
    assert gw.r(CANSIT2) == (1 << 2) | (1 << 4) | (1 << 6)
    assert gw.r(CANHPMOB) >> 4 == 2
    # clearing a MOb's TXOK (read-modify-write of CANSTMOB) takes it off CANSIT
    gw.page(2)
    gw.w(CANSTMOB, 0)
    assert gw.r(CANSIT2) == (1 << 4) | (1 << 6) and gw.r(CANHPMOB) >> 4 == 4
    # the frame on the wire: the MOb's identifier and data
    f4 = frames(gw.b, "gateway")[0].fields
    assert (f4["id"], f4["dlc"], f4["data"], f4["mob"]) == ("0x321", "2", "dead", "4")


def test_canmsg_auto_increment_and_ainc(gw):
    # 19.5.5: INDX is incremented after every CANMSG access unless AINC is set;
    # roll-over after index 7
    gw.page(5, indx=6)
    gw.s(CANMSG, [0x10, 0x11, 0x12, 0x13])     # indices 6, 7, 0, 1
    assert gw.r(CANPAGE) == 5 << 4 | 2
    gw.page(5, indx=0)
    assert gw.q(CANMSG, 8) == [0x12, 0x13, 0, 0, 0, 0, 0x10, 0x11]
    gw.page(5, indx=6, ainc=True)
    assert gw.q(CANMSG, 3) == [0x10, 0x10, 0x10]
    assert gw.r(CANPAGE) == 5 << 4 | AINC | 6


def test_frame_buffer_mode_bxok(gw):
    gw.enable(gie=ENIT | ENBX)
    # 19.5.1.5: MObs 5 and 9 in frame buffer receive mode take any 11-bit frame;
    # BXOK once all of them have received
    gw.mob_rx(5, 0, 0, conmob=CONMOB_FB, idemsk=False)
    gw.mob_rx(9, 0, 0, conmob=CONMOB_FB, idemsk=False)
    gw.b.can_send(0x101, b"\x01")
    gw.b.run(seconds=0.0005)
    assert gw.mob_state(5)["st"] & RXOK and gw.mob_state(9)["st"] == 0
    assert (gw.r(CANGIT) & BXOK) == 0 and not gw.isr_lines()
    gw.b.can_send(0x102, b"\x02\x03")
    gw.b.run(seconds=0.0005)
    assert gw.mob_state(9)["id"] == 0x102
    gw.wait_isr()
    lines = gw.isr_lines()
    assert len(lines) == 1 and int(fields(lines[0])["git"], 16) & (CANIT | BXOK) == CANIT | BXOK
    gw.w(CANGIT, BXOK)                       # write 1 to clear
    assert (gw.r(CANGIT) & BXOK) == 0


def test_automatic_reply(gw):
    gw.enable()
    # 19.5.1.4: CONMOB = 10, RTRTAG = 1, RPLV = 1; the data of the reply ready
    gw.page(7)
    gw.s(CANMSG, [0xAA, 0xBB])
    gw.mob_rx(7, 0x555, 0x7FF, rtr=True, rtrmsk=True, dlc=2, rplv=True)
    gw.b.can_send(0x555, remote=True, dlc=2)
    gw.b.run(seconds=0.001)
    fr = [(e.fields["src"], e.fields["id"], e.fields["rtr"], e.fields["data"]) for e in frames(gw.b)]
    assert fr == [("harness", "0x555", "1", ""), ("gateway", "0x555", "0", "aabb")]
    st = gw.mob_state(7)
    # RTRTAG and RPLV reset by the match, no RXOK, TXOK after the reply
    assert st["st"] == TXOK and not st["rtr"] and not st["cd"] & RPLV


def test_timestamps_and_timer_overflow(gw):
    # 19.6: CANTIM counts clk_IO/(8*(CANTCON+1)) from 0 when ENFG rises, which
    # is 11 recessive bits after ENASTB on an idle bus; CANSTM captures CANTIM
    # at RXOK (receiver: frame valid at the last but one EOF bit, ISO 11898-1)
    # and at TXOK (transmitter: end of EOF)
    t_write = gw.enable(gie=ENOVRT)
    t_en = t_write + 11 * BIT
    gw.mob_rx(0, 0x100, 0x7FF, dlc=1)
    gw.b.can_send(0x100, b"\x42")
    gw.mob_tx(1, 0x200, b"\x43")
    gw.b.run(seconds=0.001)
    rx = [e for e in frames(gw.b) if e.fields["src"] == "harness"][0]
    tx = frames(gw.b, "gateway")[0]
    rx_valid = int(rx.fields["t0"]) + (int(rx.fields["bits"]) - 1) * BIT
    assert rx.t_cyc == int(rx.fields["t0"]) + int(rx.fields["bits"]) * BIT
    stm_rx, stm_tx = gw.mob_state(0)["stm"], gw.mob_state(1)["stm"]
    # PA0 marks the write a few instructions (<= 16 cycles) after the store, and
    # CANSTM is a whole tick: CANSTM - expected lies in [-1, 16/8]
    assert -1 <= stm_rx - (rx_valid - t_en) / 8 <= 2
    assert -1 <= stm_tx - (tx.t_cyc - t_en) / 8 <= 2
    # OVRTIM after 65536 ticks of 8 cycles; OVRIT vector, PA7 toggled in it
    gw.b.run_until_uart("gateway", r"^i ovrit", within_s=0.05)
    t_ovf = t_en + 65536 * 8
    pa7 = [e.t_cyc for e in gw.b.events
           if e.kind == "pin" and e.fields.get("pin") == "A7" and e.t_cyc > t_en]
    assert pa7 and 0 <= pa7[0] - t_ovf <= 40, "vector entry plus the ISR's first instructions"
    # "entering in CAN timer overrun interrupt handler also reset this flag"
    assert (int(fields(gw.isr_lines("ovrit")[0])["git"], 16) & OVRTIM) == 0


def test_the_gateways_prescaler_of_10_us(gw):
    # The gateway's driver sets CANTCON = 19 (firmware/gateway/can.h): 19.6.1
    # T_clkCANTIM = T_clkIO x 8 x (19 + 1) = 160 cycles = 10 us; CANSTM at RXOK
    # in those ticks; OVRTIM after 65536 of them, 655.36 ms after ENFG.
    gw.w(CANTCON, 19)
    t_write = gw.enable(gie=ENOVRT)
    t_en = t_write + 11 * BIT
    gw.mob_rx(0, 0x100, 0x7FF, dlc=1)
    gw.b.run(seconds=0.0123)
    gw.b.can_send(0x100, b"\x42")
    gw.b.run(seconds=0.001)
    rx = [e for e in frames(gw.b) if e.fields["src"] == "harness"][0]
    rx_valid = int(rx.fields["t0"]) + (int(rx.fields["bits"]) - 1) * BIT
    assert gw.mob_state(0)["stm"] == (rx_valid - t_en) // 160
    gw.b.run_until_uart("gateway", r"^i ovrit", within_s=0.7)
    pa7 = [e.t_cyc for e in gw.b.events
           if e.kind == "pin" and e.fields.get("pin") == "A7" and e.t_cyc > t_en]
    assert pa7 and 0 <= pa7[0] - (t_en + 65536 * 160) <= 40


def test_bit_rate_mismatch_is_no_communication(gw):
    # the gateway at 250 kbit/s on a 500 kbit/s bus: far beyond any oscillator
    # tolerance (ISO 11898-1 df <= 1.58 %)
    gw.enable(bt=BT_250K)
    gw.mob_rx(0, 0, 0, idemsk=False)
    gw.mob_tx(1, 0x111, b"\x01")
    gw.b.run(seconds=0.02)
    assert not frames(gw.b, "gateway"), "its frames fail"
    assert (gw.mob_state(0)["st"] & RXOK) == 0, "it receives nothing"
    # its transmissions only ever end in errors: TEC counts 8 per attempt up to bus off
    # after each bus-off recovery it tries again: the same cycle over and over
    st = [e.fields["state"] for e in gw.b.select("state") if e.fields["node"] == "gateway"]
    assert len(st) >= 3 and st == (["error_passive", "bus_off", "error_active"] * 10)[:len(st)]
    assert gw.r(CANGIT) & BOFFIT


def test_rec_counting_of_a_mismatched_receiver(gw):
    # a receiver that sees only errors: REC += 1 per error, + 8 for the dominant
    # bit after its own active flag (ISO 11898-1 rules 1 and 2); error passive
    # at REC > 127; then its passive flags no longer disturb the others
    gw.enable(bt=BT_250K)
    for k in range(20):
        gw.b.can_send(0x010 + k, b"\x55", node="ecu")
    gw.b.run(seconds=0.02)
    recs = [int(e.fields["rec"]) for e in gw.b.select("error") if e.fields["src"] == "gateway"]
    assert recs[:15] == [9 * (k + 1) for k in range(15)]
    assert gw.r(CANGSTA) & ERRP and not gw.r(CANGSTA) & BOFF
    assert len(frames(gw.b)) == 20, "every frame arrives at the ECUs in the end"


def test_tec_error_passive_bus_off_and_recovery(gw):
    gw.enable(gie=ENIT | ENBOFF)
    gw.b.can_inject("bit_errors", 40, node="gateway")
    gw.mob_tx(0, 0x0AA, b"\x01")
    gw.b.run(seconds=0.01)
    errs = [e for e in gw.b.select("error") if e.fields["src"] == "gateway"]
    tecs = [int(e.fields["tec"]) for e in errs]
    # rule 3: +8 per error flag; error passive at TEC > 127, bus off at > 255
    assert tecs[:32] == [8 * (k + 1) for k in range(32)]
    # the 8 bit errors left count from 0 again after the recovery
    assert tecs[32:] == [8 * (k + 1) for k in range(8)]
    states = [(e.fields["state"], int(e.fields["tec"])) for e in gw.b.select("state")]
    assert states[:2] == [("error_passive", 128), ("bus_off", 256)]
    assert gw.mob_state(0)["st"] & BERR
    gw.wait_isr()
    line = gw.isr_lines()[0]
    assert int(fields(line)["git"], 16) & (CANIT | BOFFIT) == CANIT | BOFFIT
    # recovery: 128 occurrences of 11 consecutive recessive bits, counters 0
    t_boff = [e.t_cyc for e in gw.b.select("state") if e.fields["state"] == "bus_off"][0]
    rec = [e.t_cyc for e in gw.b.select("state") if e.fields["state"] == "error_active"]
    assert rec, "recovered"
    # the recessive run starts after the error flag (6..12 bits, superposed)
    assert (6 + 128 * 11) * BIT <= rec[0] - t_boff <= (12 + 128 * 11) * BIT
    # then the frame goes out: TEC 64 - 1 (rule 7: -1 per successful transmission)
    assert [e.fields["mob"] for e in frames(gw.b, "gateway")] == ["0"]
    assert gw.r(CANTEC) == 63 and gw.mob_state(0)["st"] & TXOK


def test_listening_mode_no_ack_no_transmit(gw):
    gw.enable()
    gw.w(CANGCON, ENASTB | LISTEN)
    gw.b.can_config(harness_ack=0)
    gw.mob_rx(0, 0, 0, idemsk=False)
    gw.mob_tx(1, 0x123, b"\x01")
    gw.b.can_send(0x200, b"\x02")
    gw.b.run(seconds=0.002)
    # no ACK from the gateway: the ECU's frame keeps failing with ACK errors
    errs = [e for e in gw.b.select("error") if e.fields["src"] == "harness"]
    assert errs and all(e.fields["kind"] == "ack" for e in errs)
    assert not frames(gw.b, "gateway") and gw.r(CANEN2) & 2, "no transmission: MOb 1 still waits"
    assert gw.r(CANTEC) == 0


def test_standby_and_software_reset(gw):
    t_write = gw.enable()
    gw.mob_rx(0, 0, 0, idemsk=False)
    gw.w(CANGCON, 0)                     # standby: ENFG falls (bus idle)
    assert (gw.r(CANGSTA) & ENFG) == 0
    tim = gw.m(CANTIML, 2)
    gw.b.can_config(harness_ack=0)
    gw.b.can_send(0x300, b"\x01")
    gw.b.run(seconds=0.001)
    assert gw.m(CANTIML, 2) == tim, "CANTIM stops while disabled"
    assert gw.mob_state(0)["st"] == 0 and gw.b.select("error"), "no reception, no ACK"
    gw.b.can_config(harness_ack=1)
    gw.b.run(seconds=0.001)
    t2 = gw.w(CANGCON, ENASTB)
    assert gw.r(CANGSTA) & ENFG
    gw.b.can_send(0x301, b"\x02")
    gw.b.run(seconds=0.001)
    assert gw.mob_state(0)["st"] & RXOK
    # SWRES: the general registers as after a reset, MOb contents kept
    gw.w(CANGIE, 0xFF)
    gw.w(CANGCON, SWRES)
    assert gw.m(CANGCON, 4) == [0, 0, 0, 0]
    assert gw.mob_state(0)["id"] == 0x301
    assert t2 > t_write
