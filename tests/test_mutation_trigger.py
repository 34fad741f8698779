"""Host tests that kill mutants the other host tests let live (docs/mutation.md):
the trigger protocol's pure logic (libtrigger_logic.so, the same sources as the
rim's image) against figures from IEEE 802.15.4 and independent Python
(`cryptography`'s AES), each named after the behaviour it pins down.
"""
from __future__ import annotations

import ctypes

import pytest

from test_rim_logic import lib  # noqa: F401  (the session fixture: the host library)

crypto = pytest.importorskip("cryptography.hazmat.primitives.ciphers")
from cryptography.hazmat.primitives.ciphers import Cipher, algorithms, modes  # noqa: E402

CCM_OK, CCM_BAD_PARAM, CCM_MIC_MISMATCH = 0, 1, 3
# IEEE 802.15.4-2006 7.6.2.2.1 Table 95: the security levels' MIC lengths
MIC_LENGTHS = (0, 4, 8, 16)
KEY = bytes(range(16))
NONCE = bytes(range(0x20, 0x2D))


def ctr_keystream(key: bytes, nonce: bytes, n: int) -> bytes:
    """CCM* encryption (802.15.4-2006 B.4.1.2; RFC 3610 2.3): A_i = flags (L - 1 = 1)
    | nonce | i as 2 bytes, i from 1; the keystream is E(A_1) | E(A_2) | ..."""
    enc = Cipher(algorithms.AES(key), modes.ECB()).encryptor()
    out = b""
    i = 1
    while len(out) < n:
        out += enc.update(bytes([1]) + nonce + i.to_bytes(2, "big"))
        i += 1
    return out[:n]


@pytest.mark.parametrize("mic", range(0, 18))
def test_only_the_standard_mic_lengths_are_accepted(lib, mic):  # noqa: F811
    lib.h_aes_set_key(KEY)
    m = ctypes.create_string_buffer(b"payload", 7)
    tag = ctypes.create_string_buffer(16)
    want = CCM_OK if mic in MIC_LENGTHS else CCM_BAD_PARAM
    assert lib.h_ccm_seal(NONCE, b"hdr", 3, m, 7, True, mic, tag) == want
    assert lib.h_ccm_open(NONCE, b"hdr", 3, m, 7, True, mic, tag) == want


@pytest.mark.parametrize("n", [1, 15, 16, 17, 33])
def test_encryption_only_is_the_ctr_keystream(lib, n):  # noqa: F811
    # security level 4 (ENC, MIC length 0): m XOR E(A_1) E(A_2) ..., no tag
    lib.h_aes_set_key(KEY)
    plain = bytes((7 * i + 3) & 0xFF for i in range(n))
    m = ctypes.create_string_buffer(plain, n)
    tag = ctypes.create_string_buffer(b"\xAA" * 16, 16)
    assert lib.h_ccm_seal(NONCE, b"", 0, m, n, True, 0, tag) == CCM_OK
    ks = ctr_keystream(KEY, NONCE, n)
    assert m.raw[:n] == bytes(a ^ b for a, b in zip(plain, ks))
    assert tag.raw == b"\xAA" * 16                  # no MIC written
    assert lib.h_ccm_open(NONCE, b"", 0, m, n, True, 0, tag) == CCM_OK
    assert m.raw[:n] == plain


# ---- rim_logic.c: the reject classes of GW_RimStatus, the EEPROM handshake ----------------

from test_rim_logic import RIM_FIRE, RIM_STALE, REJECTS, RV, Rim, frame, trigger, vehicle_record  # noqa: E402

# rim_logic.h RIM_REJ_CLASS_*: which verdicts each class of the rim's status adds up
REJ_CLASS = {0: ("BAD_MIC", "AES_FAULT"), 1: ("REPLAY", "NO_COUNTER", "BEYOND_CEILING"),
             2: ("WRONG_PAN", "WRONG_DST", "UNKNOWN_SRC"),
             3: ("OVERSIZED", "TRUNCATED", "BAD_FCS", "BAD_FORMAT", "BAD_SEC_LEVEL", "BAD_PAYLOAD")}


def test_each_reject_class_is_the_sum_of_its_verdicts(lib):  # noqa: F811
    rim = Rim(lib, wheel=0)
    # a different number of frames per verdict, so that a class that mixes up or
    # multiplies its terms shows
    plan = {"wrong_pan": 3, "foreign_dst": 2, "unknown_src": 1, "wrong_key": 2, "truncated": 1,
            "bad_fcs": 2, "level_5": 1, "bad_type": 1}
    sent: dict[str, int] = {}
    for name, n in plan.items():
        build, verdict = REJECTS[name]
        for _ in range(n):
            assert rim.rx(build())[1] == verdict
        key = next(k for k, v in RV.items() if v == verdict)
        sent[key] = sent.get(key, 0) + n
    good = frame(trigger(), 100)                   # above the authentic bad-payload frame (50)
    assert rim.rx(good)[1] == RV["OK"]
    for _ in range(2):
        assert rim.rx(good)[1] == RV["REPLAY"]
    sent["REPLAY"] = 2
    for cls, verdicts in REJ_CLASS.items():
        assert lib.h_rim_rej_class(cls) == sum(sent.get(v, 0) for v in verdicts), cls


MARK_AREA, MARKS = 0x070, 16            # rim_logic.h RIM_BOOT_MARK_EE_ADDR, RIM_BOOT_MARKS
CTR_AREA = 0x040


class OwnRim:
    """A rim_logic instance of the test's own (the library's functions on a
    buffer), to ask rim_logic_eeprom_idle(), which host_api.c does not wrap."""

    def __init__(self, lib, wheel=0):  # noqa: F811
        lib.rim_logic_init.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_uint8, ctypes.c_uint16]
        lib.rim_logic_poll.argtypes = [ctypes.c_void_p]
        lib.rim_logic_eeprom_idle.argtypes = [ctypes.c_void_p]
        lib.rim_logic_eeprom_idle.restype = ctypes.c_bool
        self.lib = lib
        self.buf = ctypes.create_string_buffer(4096)        # larger than struct rim_logic
        lib.rim_logic_init(self.buf, vehicle_record(), wheel, CTR_AREA)

    def poll(self):
        self.lib.rim_logic_poll(self.buf)

    def idle(self) -> bool:
        return self.lib.rim_logic_eeprom_idle(self.buf)


@pytest.mark.parametrize("earlier_marks", [0, 1, 5])
def test_eeprom_idle_means_the_rim_writes_nothing(lib, earlier_marks):  # noqa: F811
    """rim_logic.h: eeprom_idle() - neither the mark, the reservation nor the erase
    uses the EEPROM, so the caller's own store may write. Polled one at a time from
    boot (with marks of earlier boots in the area) until everything has landed: no
    poll that starts idle writes a byte, and at the end the rim is idle."""
    lib.h_ee_fill(0xFF)
    lib.h_ee_power_on()
    lib.h_ee_set_busy_polls(3)
    lib.h_ee_write_raw(MARK_AREA, bytes(earlier_marks), earlier_marks)
    rim = OwnRim(lib)
    idle_polls = 0
    for _ in range(2000):
        was_idle, writes = rim.idle(), lib.h_ee_writes()
        rim.poll()
        if was_idle:
            idle_polls += 1
            assert lib.h_ee_writes() == writes, "a poll that started idle wrote the EEPROM"
    assert rim.idle()
    assert idle_polls > 1000                        # it settled long before the end
    marks = ctypes.create_string_buffer(MARKS)
    lib.h_ee_read_raw(MARK_AREA, marks, MARKS)
    assert marks.raw == b"\xff" * MARKS             # the marks were erased again


def test_a_settled_rim_stays_idle_while_the_callers_store_writes(lib):  # noqa: F811
    """The caller's own store (rim/main.c writes it only while eeprom_idle()) keeps
    the EEPROM busy; the settled rim must not take that for work of its own."""
    lib.h_ee_fill(0xFF)
    lib.h_ee_power_on()
    lib.h_ee_set_busy_polls(3)
    lib.h_ee_write_raw(MARK_AREA, bytes(1), 1)      # a mark of an earlier boot
    rim = OwnRim(lib)
    for _ in range(2000):
        rim.poll()
    assert rim.idle()
    assert lib.h_ectr_load(0x200) == 1              # ECTR_BLANK: an erased area of the caller's
    assert lib.h_ectr_begin(7)
    while lib.h_ectr_writing():
        lib.h_ectr_run(1)                           # one byte of the caller's store ...
        rim.poll()                                  # ... and the rim's main-loop poll
        assert rim.idle()


def test_with_every_mark_used_the_reservation_starts_at_boot_even_on_a_busy_eeprom(lib):  # noqa: F811
    """All RIM_BOOT_MARKS used (16 boots each cut short): the rim has no boot window
    and waits for its reservation (rim_logic.h), so it starts it in its first poll,
    also when the EEPROM is still finishing a byte write begun before the reset (a
    write in progress completes across a reset: ATmega128RFA1 datasheet, EEPROM
    section, "Preventing EEPROM Corruption")."""
    lib.h_ee_fill(0xFF)
    lib.h_ee_power_on()
    lib.h_ee_set_busy_polls(3)
    lib.h_ee_write_raw(MARK_AREA, bytes(MARKS), MARKS)
    assert lib.h_ectr_load(0x200) == 1
    assert lib.h_ectr_begin(7)
    lib.h_ectr_run(1)                               # a byte write in progress: busy for 3 polls
    rim = Rim(lib, wheel=0, fresh=False, settle=False)
    assert rim.load == 1                            # ECTR_BLANK: a fresh counter store
    assert lib.h_rim_writing()                      # the reservation is under way


def test_a_reloaded_store_continues_its_sequence(lib):  # noqa: F811
    """eeprom_counter.h: each update goes to the older of the two slots with the
    newer slot's sequence + 1, and a load takes the slot of the higher sequence.
    After a reset the store is loaded afresh (the AVR's .bss is zeroed; here a
    blank store at another address is loaded in between, which zeroes the host
    library's struct the same way): the first update after the reload must
    continue the loaded sequence, or the next reload finds the older slot and the
    value goes back (for a replay floor: a window for replays). (A mutant that did
    not load the sequence survived: every test reloaded in the same process.)"""
    lib.h_ee_fill(0xFF)
    lib.h_ee_power_on()
    assert lib.h_ectr_load(0x200) == 1                  # ECTR_BLANK
    for v in (10, 20, 30):                              # slots 0, 1, 0: sequences 1, 2, 3
        assert lib.h_ectr_begin(v)
        lib.h_ectr_run(1000)
    assert lib.h_ectr_load(0x300) == 1                  # the reset: another, blank store
    assert lib.h_ectr_load(0x200) == 0 and lib.h_ectr_committed() == 30     # ECTR_LOADED
    assert lib.h_ectr_begin(40)
    lib.h_ectr_run(1000)
    assert lib.h_ectr_load(0x300) == 1
    assert lib.h_ectr_load(0x200) == 0 and lib.h_ectr_committed() == 40


# ---- the SPI link's master side (gateway/gw_link.c over common/trigger_link.c) ----
TL_CMD_TRIGGER, TL_CMD_READ_DLV = 0x54, 0x52         # trigger_link.h: 'T', 'R'
TL_OVERHEAD, TL_DLV_PAYLOAD = 6, 18                   # START LEN CMD SEQ CRC CRC; the report's payload
TL_RESP_MISO_OFFSET = 3                               # trigger_link.h


def _link(lib, seq0: int, *, echo: bool, miso: bytes = b""):
    lib.h_tl_master_init(seq0)
    lib.h_tl_slave(echo, miso, len(miso))


def _mosi(lib) -> bytes:
    buf = ctypes.create_string_buffer(64)
    n = lib.h_tl_last_mosi(buf)                 # (before buf.raw is read)
    return buf.raw[:n]


def _frame_head(lib, frame: bytes) -> tuple[int, int, int]:
    c, s, pl = ctypes.c_uint8(), ctypes.c_uint8(), ctypes.c_uint8()
    assert lib.h_tl_decode(frame, len(frame), ctypes.byref(c), ctypes.byref(s), ctypes.byref(pl))
    return c.value, s.value, pl.value


def test_a_trigger_s_echo_is_checked_byte_by_byte(lib):  # noqa: F811
    """trigger_link.h: the slave answers each byte of the TRIGGER with the byte
    before it XOR 0xFF; the gateway calls the frame taken only if every byte
    after the first is that echo (gw_link.c repeats it otherwise). (Mutants that
    inverted the byte test, or took any byte above the echo, survived: no host
    test had a master and a slave.)"""
    ok = ctypes.c_bool()
    _link(lib, 0, echo=True)
    lib.h_tl_send_trigger_echo(1, 0x0F, ctypes.byref(ok))
    assert ok.value
    for level in (0x00, 0xFF):                        # a slave off the bus: MISO low, or pulled up
        _link(lib, 0, echo=False, miso=bytes([level]) * 16)
        lib.h_tl_send_trigger_echo(1, 0x0F, ctypes.byref(ok))
        assert not ok.value, hex(level)


def test_a_repeated_trigger_is_the_same_frame(lib):  # noqa: F811
    """gw_link.h: a TRIGGER is repeated unchanged (same SEQ, event, wheels), which
    is what lets the transmitter take a repeat as the delivery it runs. (A mutant
    that passed event and SEQ swapped to the frame survived.)"""
    ok = ctypes.c_bool()
    _link(lib, 40, echo=True)
    seq = lib.h_tl_send_trigger_echo(3, 0x0F, ctypes.byref(ok))
    first = _mosi(lib)
    assert _frame_head(lib, first)[:2] == (TL_CMD_TRIGGER, seq) and seq == 41
    assert lib.h_tl_repeat_trigger(seq, 3, 0x0F)
    assert _mosi(lib) == first


def test_a_report_read_is_a_fresh_request_then_zeros(lib):  # noqa: F811
    """trigger_link.h: a read is the request frame (its own SEQ, the link's next)
    and then zero bytes while the slave's response comes back on MISO from byte
    TL_RESP_MISO_OFFSET. (Mutants that left the bytes after the request unset, or
    counted the SEQ down, survived.)"""
    ok = ctypes.c_bool()
    _link(lib, 6, echo=True)
    lib.h_tl_send_trigger_echo(1, 0x0F, ctypes.byref(ok))    # leaves its frames on the stack
    _link(lib, 7, echo=False, miso=bytes([0xA5] * 40))
    ev, conf = ctypes.c_uint8(), ctypes.c_uint8()
    assert not lib.h_tl_read_delivery(ctypes.byref(ev), ctypes.byref(conf))   # no valid response
    mosi = _mosi(lib)
    assert len(mosi) == TL_RESP_MISO_OFFSET + TL_OVERHEAD + TL_DLV_PAYLOAD
    assert _frame_head(lib, mosi[:TL_OVERHEAD]) == (TL_CMD_READ_DLV, 8, 0)
    assert mosi[TL_OVERHEAD:] == bytes(len(mosi) - TL_OVERHEAD)


def test_a_delivery_report_of_another_length_is_refused(lib):  # noqa: F811
    """trigger_link.h: the delivery report's payload is TL_DLV_PAYLOAD (18) bytes;
    a CRC-valid frame of another length is not one (the fuzz target spi_link
    feeds such frames; a mutant that refused only shorter ones survived)."""
    assert lib.h_tl_delivery_decode(bytes(TL_DLV_PAYLOAD), TL_DLV_PAYLOAD)
    assert not lib.h_tl_delivery_decode(bytes(TL_DLV_PAYLOAD + 1), TL_DLV_PAYLOAD + 1)
    assert not lib.h_tl_delivery_decode(bytes(TL_DLV_PAYLOAD), TL_DLV_PAYLOAD - 1)


def test_a_stale_frame_tells_its_trigger_or_none(lib):  # noqa: F811
    """rim_logic.h: on RIM_REJECTED_STALE (authentic, at or below the floor) the
    trigger holds the stale trigger, which the rim answers with a REJECT notice
    carrying its floor (the transmitter's resync after a rim reset), or a wheel
    mask of 0 when the stale frame was no trigger (nothing to answer). (Mutants
    that inverted the trigger's decode there, or left a mask of 1 for a frame
    that is none, survived: no test looked at the stale frame's trigger.)"""
    lib.h_rim_last_mask.restype = ctypes.c_uint8
    rim = Rim(lib, wheel=0)
    fire = frame(trigger(event=2, mask=0x0F), 10)
    assert rim.rx(fire) == (RIM_FIRE, RV["OK"])
    assert rim.rx(fire) == (RIM_STALE, RV["REPLAY"])
    assert lib.h_rim_last_mask() == 0x0F
    assert rim.rx(frame(bytes([0x7F, 0, 0, 0]), 5)) == (RIM_STALE, RV["REPLAY"])   # no known payload type
    assert lib.h_rim_last_mask() == 0


@pytest.mark.parametrize("earlier_marks", [0, 1, 2, 15])
def test_each_boot_programs_the_first_erased_mark(lib, earlier_marks):  # noqa: F811
    """rim_logic.h: a boot that finds k marks of earlier boots cut short (each one a
    boot window the floor must skip) programs the first erased byte, so that the next
    boot finds k + 1. A mutant that always programmed byte 0 left one mark after any
    number of cut boots: the boot after them would start its floor k - 1 windows too low,
    below counters it may have accepted (a replay window)."""
    lib.h_ee_fill(0xFF)
    lib.h_ee_power_on()
    lib.h_ee_set_busy_polls(3)
    lib.h_ee_write_raw(MARK_AREA, bytes(earlier_marks), earlier_marks)
    rim = OwnRim(lib)
    before = lib.h_ee_writes()
    for _ in range(100):
        rim.poll()
        if lib.h_ee_writes() > before:
            break
    assert lib.h_ee_writes() == before + 1                  # the mark: this boot's first write
    marks = ctypes.create_string_buffer(MARKS)
    lib.h_ee_read_raw(MARK_AREA, marks, MARKS)
    assert marks.raw == b"\x00" * (earlier_marks + 1) + b"\xff" * (MARKS - earlier_marks - 1)


def test_with_every_mark_used_the_marks_are_freed_once_the_reservation_covers_them(lib):  # noqa: F811
    """rim_logic.h: with all RIM_BOOT_MARKS used the rim has no boot window; its floor
    starts above every window the marks stand for, and once the reservation written at
    boot lies above that floor the marks are erased for the boots to come. Polled from
    boot until idle: the reservation lands first, then the 16 marks are erased (a mutant
    that erased only while the reservation was not above the floor never freed them:
    every later boot without a window)."""
    lib.h_ee_fill(0xFF)
    lib.h_ee_power_on()
    lib.h_ee_set_busy_polls(3)
    lib.h_ee_write_raw(MARK_AREA, bytes(MARKS), MARKS)
    rim = OwnRim(lib)
    marks = ctypes.create_string_buffer(MARKS)
    erased_at = reserved_at = None
    for k in range(3000):
        rim.poll()
        lib.h_ee_read_raw(MARK_AREA, marks, MARKS)
        if erased_at is None and b"\xff" in marks.raw:
            erased_at = k
        if reserved_at is None and lib.h_ectr_load(CTR_AREA) == 0:      # ECTR_LOADED: it landed
            reserved_at = k
        if rim.idle() and k > 100:
            break
    assert marks.raw == b"\xff" * MARKS
    assert reserved_at is not None and erased_at is not None and reserved_at < erased_at
