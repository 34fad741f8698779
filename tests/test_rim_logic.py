"""Host tests of the trigger protocol's pure logic (firmware/common, rim/rim_logic.c).

The C code is built for the PC (`make -C firmware host` -> libtrigger_logic.so,
with a software AES standing in for the TRX24 engine) and checked against
independent Python: `cryptography`'s AES and AESCCM, binascii's CRC, and a frame
builder written here from docs/radio_protocol.md. Every rejection path of the
rim must leave the valve shut; the EEPROM counter must survive a power cut at
every byte of an update.
"""
from __future__ import annotations

import binascii
import ctypes
import os
import struct
import subprocess

import pytest
from hypothesis import given, settings, strategies as st

from harness import paths
from harness.ieee802154 import crc16_kermit

crypto = pytest.importorskip("cryptography.hazmat.primitives.ciphers.aead")
from cryptography.hazmat.primitives.ciphers import Cipher, algorithms, modes  # noqa: E402

AESCCM = crypto.AESCCM
LIB_PATH = paths.FIRMWARE / "host" / "libtrigger_logic.so"

# docs/radio_protocol.md
SEC_LEVEL = 2
MIC_LEN = 8
FCF = 0x9849
FCF_ACK = 0x0020
TX_SHORT = 0x0001
RIM_SHORT_BASE = 0x0010
BROADCAST = 0xFFFF
PT_TRIGGER = 0x01
MAX_PSDU = 127
HDR = 14
FCS = 2
# radio_proto.h verdicts
RV = dict(OK=0, OVERSIZED=1, TRUNCATED=2, BAD_FCS=3, BAD_FORMAT=4, BAD_SEC_LEVEL=5,
          WRONG_PAN=6, WRONG_DST=7, UNKNOWN_SRC=8, BAD_MIC=9, REPLAY=10, BAD_PAYLOAD=11,
          AES_FAULT=12, NO_COUNTER=13, BEYOND_CEILING=14, OVERHEARD=15)
RIM_NONE, RIM_FIRE, RIM_STALE = 0, 1, 2
ECTR_LOADED, ECTR_BLANK, ECTR_CORRUPT = 0, 1, 2
CTR_AREA = 0x040
RX_BLOCK, RX_LOW_WATER = 4096, 2048
BOOT_WINDOW, EE_BUSY_POLLS = 64, 3      # rim_logic.h RIM_BOOT_WINDOW; host_api.c "3.4 ms"

# The bench vehicle record (firmware/common/vehicle_cfg.c)
KEY = b"bench-vehicle-01"
EUI_BASE = bytes([0x00, 0x01, 0x4B, 0x43, 0x54, 0x00, 0x00, 0x02])
PAN = 0xCA5E
CHANNEL = 25


def vehicle_record(key=KEY, eui=EUI_BASE, pan=PAN, channel=CHANNEL, valve=0) -> bytes:
    rec = bytes([0x54, 1, channel, valve, pan & 0xFF, pan >> 8]) + eui + key
    crc = binascii.crc_hqx(rec, 0xFFFF)
    return rec + bytes([crc >> 8, crc & 0xFF])


def ext_addr(node_id: int, base=EUI_BASE) -> bytes:
    return bytes([node_id]) + base[1:]


def nonce(ext: bytes, counter: int, level: int = SEC_LEVEL) -> bytes:
    return ext[::-1] + struct.pack(">I", counter) + bytes([level])


def frame(payload: bytes, counter: int, *, dst=BROADCAST, src=TX_SHORT, pan=PAN, seq=0,
          ack=False, key=KEY, sender=ext_addr(0x00), level=SEC_LEVEL, fcf=None,
          sec_ctrl=None) -> bytes:
    """A secured frame built independently of the firmware (PSDU with FCS)."""
    f = (FCF | (FCF_ACK if ack else 0)) if fcf is None else fcf
    hdr = struct.pack("<HBHHHBI", f, seq, pan, dst, src,
                      level if sec_ctrl is None else sec_ctrl, counter)
    mic = AESCCM(key, tag_length=MIC_LEN).encrypt(nonce(sender, counter, level), b"", hdr + payload)
    body = hdr + payload + mic
    return body + struct.pack("<H", crc16_kermit(body))


def trigger(event=1, mask=0x0F, copies=3, index=0) -> bytes:
    return bytes([PT_TRIGGER, event, mask, (copies << 4) | index])


@pytest.fixture(scope="session")
def lib(run_make):
    # make is incremental: always bring the library up to date (under the build
    # tree's lock: the xdist workers share build/)
    run_make("-C", str(paths.ROOT / "firmware"), "-s", f"BUILD={paths.FIRMWARE}", "host",
             stdout=subprocess.DEVNULL)
    L = ctypes.CDLL(str(LIB_PATH))
    u8p = ctypes.c_char_p
    L.h_crc16_ccitt_false.restype = ctypes.c_uint16
    L.h_crc16_kermit.restype = ctypes.c_uint16
    L.h_ectr_committed.restype = ctypes.c_uint32
    L.h_rim_highest.restype = ctypes.c_uint32
    L.h_rim_committed.restype = ctypes.c_uint32
    L.h_rim_rej.restype = ctypes.c_uint16
    L.h_rim_rej_class.restype = ctypes.c_uint8
    L.h_ectr_valid.restype = ctypes.c_bool
    L.h_ectr_writing.restype = ctypes.c_bool
    L.h_ectr_begin.restype = ctypes.c_bool
    L.h_ectr_begin.argtypes = [ctypes.c_uint32]
    L.h_ectr_keep_ahead.argtypes = [ctypes.c_uint32] * 3
    L.h_ectr_keep_ahead.restype = ctypes.c_bool
    L.h_rim_writing.restype = ctypes.c_bool
    L.h_ee_set_cut.argtypes = [ctypes.c_long, ctypes.c_int]
    L.h_ee_writes.restype = ctypes.c_long
    L.h_ee_dead.restype = ctypes.c_bool
    L.h_adc_code_to_mbar.restype = ctypes.c_uint16
    L.h_adc_code_to_sensor_mv.restype = ctypes.c_uint16
    L.h_radio_seal.restype = ctypes.c_uint8
    L.h_radio_seal.argtypes = [u8p, ctypes.c_bool, ctypes.c_uint8, ctypes.c_uint16, ctypes.c_uint16,
                               ctypes.c_uint16, ctypes.c_uint32, u8p, ctypes.c_uint8, u8p]
    L.h_radio_nonce.argtypes = [u8p, ctypes.c_uint32, ctypes.c_uint8, u8p]
    L.h_tl_encode.restype = ctypes.c_uint8
    L.h_tl_master_init.argtypes = [ctypes.c_uint8]
    L.h_tl_slave.argtypes = [ctypes.c_bool, ctypes.c_char_p, ctypes.c_uint8]
    L.h_tl_last_mosi.restype = ctypes.c_uint8
    L.h_tl_send_trigger_echo.restype = ctypes.c_uint8
    L.h_tl_send_trigger_echo.argtypes = [ctypes.c_uint8, ctypes.c_uint8, ctypes.c_void_p]
    L.h_tl_repeat_trigger.restype = ctypes.c_bool
    L.h_tl_repeat_trigger.argtypes = [ctypes.c_uint8] * 3
    L.h_tl_read_delivery.restype = ctypes.c_bool
    L.h_tl_delivery_decode.restype = ctypes.c_bool
    L.h_tl_delivery_decode.argtypes = [ctypes.c_char_p, ctypes.c_uint8]
    return L


class Rim:
    """One rim's logic over the simulated EEPROM."""

    def __init__(self, lib, wheel=0, record=None, fresh=True, settle=True):
        self.lib, self.wheel = lib, wheel
        self.record = record or vehicle_record()
        if fresh:
            lib.h_ee_fill(0xFF)
            lib.h_ee_power_on()
        self.load = lib.h_rim_init(self.record, wheel)
        if settle:
            self.settle()       # the boot reservation lands (27 ms on the chip)

    def reset(self):
        """A reset: RAM is lost, the EEPROM is what it is."""
        self.lib.h_ee_power_on()
        self.load = self.lib.h_rim_init(self.record, self.wheel)

    def settle(self, polls=10_000):
        self.lib.h_rim_poll(polls)

    def rx(self, psdu: bytes, crc_ok: bool | None = None):
        if crc_ok is None:
            crc_ok = len(psdu) >= 2 and crc16_kermit(psdu[:-2]) == struct.unpack("<H", psdu[-2:])[0]
        verdict, event = ctypes.c_int(), ctypes.c_uint8()
        buf = ctypes.create_string_buffer(psdu, max(len(psdu), 1))
        action = self.lib.h_rim_frame(buf, len(psdu) & 0xFF if len(psdu) < 256 else 255,
                                      crc_ok, ctypes.byref(verdict), ctypes.byref(event))
        return action, verdict.value

    @property
    def highest(self):
        return self.lib.h_rim_highest()


# ---- CRC, AES, CCM* ----------------------------------------------------------

def test_crc_check_values(lib):
    assert lib.h_crc16_ccitt_false(b"123456789", 9) == 0x29B1
    assert lib.h_crc16_kermit(b"123456789", 9) == 0x2189


@given(st.binary(min_size=0, max_size=127))
def test_crcs_match_python(lib, data):
    assert lib.h_crc16_ccitt_false(data, len(data)) == binascii.crc_hqx(data, 0xFFFF)
    assert lib.h_crc16_kermit(data, len(data)) == crc16_kermit(data)


def test_soft_aes_fips197_vector(lib):
    out = ctypes.create_string_buffer(16)
    lib.h_aes_set_key(bytes(range(16)))
    lib.h_aes_encrypt(bytes.fromhex("00112233445566778899aabbccddeeff"), out)
    assert out.raw.hex() == "69c4e0d86a7b0430d8cdb78070b4c55a"


@settings(max_examples=50)
@given(st.binary(min_size=16, max_size=16), st.binary(min_size=16, max_size=16))
def test_soft_aes_matches_cryptography(lib, key, block):
    out = ctypes.create_string_buffer(16)
    lib.h_aes_set_key(key)
    lib.h_aes_encrypt(block, out)
    enc = Cipher(algorithms.AES(key), modes.ECB()).encryptor()
    assert out.raw == enc.update(block) + enc.finalize()


@settings(max_examples=200)
@given(key=st.binary(min_size=16, max_size=16), n=st.binary(min_size=13, max_size=13),
       a=st.binary(max_size=60), m=st.binary(max_size=60), mic=st.sampled_from([4, 8, 16]),
       enc=st.booleans())
def test_ccm_star_matches_aesccm(lib, key, n, a, m, mic, enc):
    if not enc:                     # levels 1-3: everything is a, m empty
        a, m = a + m, b""
    lib.h_aes_set_key(key)
    mbuf = ctypes.create_string_buffer(m, max(len(m), 1))
    tag = ctypes.create_string_buffer(16)
    assert lib.h_ccm_seal(n, a, len(a), mbuf, len(m), enc, mic, tag) == 0
    ref = AESCCM(key, tag_length=mic).encrypt(n, m, a)
    assert mbuf.raw[:len(m)] + tag.raw[:mic] == ref
    # and open it again; a flipped tag bit must fail
    assert lib.h_ccm_open(n, a, len(a), mbuf, len(m), enc, mic, tag) == 0
    assert mbuf.raw[:len(m)] == m
    bad = bytearray(tag.raw)
    bad[0] ^= 1
    mbuf2 = ctypes.create_string_buffer(ref[:len(m)], max(len(m), 1))
    assert lib.h_ccm_open(n, a, len(a), mbuf2, len(m), enc, mic, bytes(bad)) == 3


def test_ccm_rejects_plain_m_without_encryption(lib):
    tag = ctypes.create_string_buffer(16)
    assert lib.h_ccm_seal(bytes(13), b"a", 1, ctypes.create_string_buffer(b"m"), 1, False, 8, tag) == 1


def test_nonce_layout(lib):
    out = ctypes.create_string_buffer(13)
    lib.h_radio_nonce(ext_addr(0x00), 0x01020304, 2, out)
    assert out.raw == nonce(ext_addr(0x00), 0x01020304)
    assert out.raw[:8] == bytes([0x02, 0, 0, 0x54, 0x43, 0x4B, 0x01, 0x00])


def test_firmware_seal_equals_independent_frame(lib):
    lib.h_aes_set_key(KEY)
    buf = ctypes.create_string_buffer(128)
    p = trigger(7, 0x0F, 3, 1)
    n = lib.h_radio_seal(buf, False, 5, PAN, BROADCAST, TX_SHORT, 1000, p, len(p), ext_addr(0))
    assert buf.raw[:n] == frame(p, 1000, seq=5)
    assert n == HDR + len(p) + MIC_LEN + FCS == 28


# ---- the rim's decision ------------------------------------------------------

def test_authentic_trigger_fires_and_advances_the_floor(lib):
    rim = Rim(lib, wheel=2)
    assert rim.load == ECTR_BLANK
    assert rim.rx(frame(trigger(mask=0b0100), 5)) == (RIM_FIRE, RV["OK"])
    assert rim.highest == 5
    assert rim.rx(frame(trigger(mask=0b0100), 5)) == (RIM_STALE, RV["REPLAY"])
    assert rim.rx(frame(trigger(mask=0b0100), 4)) == (RIM_STALE, RV["REPLAY"])
    # authentic, not for this wheel: no action, but its counter is consumed
    assert rim.rx(frame(trigger(mask=0b1011), 6)) == (RIM_NONE, RV["OK"])
    assert rim.rx(frame(trigger(mask=0b0100), 6)) == (RIM_STALE, RV["REPLAY"])


def test_unicast_to_own_short_address(lib):
    rim = Rim(lib, wheel=1)
    assert rim.rx(frame(trigger(mask=0b0010, copies=0), 9, dst=RIM_SHORT_BASE + 1, ack=True))[0] == RIM_FIRE


def _valid():
    return frame(trigger(), 50)


REJECTS = {
    "oversized": (lambda: _valid() + bytes(128 - len(_valid())), RV["OVERSIZED"]),
    "truncated": (lambda: _valid()[:HDR + MIC_LEN + FCS], RV["TRUNCATED"]),
    "bad_fcs": (lambda: _valid()[:-1] + bytes([_valid()[-1] ^ 0x55]), RV["BAD_FCS"]),
    "ack_frame_type": (lambda: frame(trigger(), 50, fcf=(FCF & ~7) | 2), RV["BAD_FORMAT"]),
    "not_secured": (lambda: frame(trigger(), 50, fcf=FCF & ~0x0008), RV["BAD_FORMAT"]),
    "version_2003": (lambda: frame(trigger(), 50, fcf=FCF & ~0x3000), RV["BAD_FORMAT"]),
    "long_dst_mode": (lambda: frame(trigger(), 50, fcf=FCF | 0x0C00), RV["BAD_FORMAT"]),
    "key_id_mode_1": (lambda: frame(trigger(), 50, sec_ctrl=SEC_LEVEL | 0x08), RV["BAD_FORMAT"]),
    "level_5": (lambda: frame(trigger(), 50, level=5), RV["BAD_SEC_LEVEL"]),
    "level_0": (lambda: frame(trigger(), 50, level=0), RV["BAD_SEC_LEVEL"]),
    "wrong_pan": (lambda: frame(trigger(), 50, pan=0x1234), RV["WRONG_PAN"]),
    "other_rim": (lambda: frame(trigger(), 50, dst=RIM_SHORT_BASE + 3), RV["OVERHEARD"]),
    "to_transmitter": (lambda: frame(trigger(), 50, dst=TX_SHORT), RV["OVERHEARD"]),
    "foreign_dst": (lambda: frame(trigger(), 50, dst=0x1234), RV["WRONG_DST"]),
    "unknown_src": (lambda: frame(trigger(), 50, src=0x0002), RV["UNKNOWN_SRC"]),
    "wrong_key": (lambda: frame(trigger(), 50, key=b"another-vehicle!"), RV["BAD_MIC"]),
    "wrong_sender_ext": (lambda: frame(trigger(), 50, sender=ext_addr(0x10)), RV["BAD_MIC"]),
    "bad_type": (lambda: frame(bytes([0x10, 1, 15, 0x30]), 50), RV["BAD_PAYLOAD"]),
    "long_payload": (lambda: frame(trigger() + b"\x00", 50), RV["BAD_PAYLOAD"]),
    "mask_out_of_range": (lambda: frame(bytes([1, 1, 0x1F, 0x30]), 50), RV["BAD_PAYLOAD"]),
    "copy_index_beyond": (lambda: frame(bytes([1, 1, 0x0F, 0x33]), 50), RV["BAD_PAYLOAD"]),
}


@pytest.mark.parametrize("name", sorted(REJECTS))
def test_every_rejection_path_keeps_the_valve_shut(lib, name):
    build, expected = REJECTS[name]
    rim = Rim(lib, wheel=0)
    action, verdict = rim.rx(build())
    assert verdict == expected
    assert action != RIM_FIRE
    assert lib.h_rim_rej(expected) == 1
    if expected != RV["BAD_PAYLOAD"]:
        assert rim.highest == 0         # only authentic frames move the floor


@pytest.mark.parametrize("cut", range(HDR + MIC_LEN + FCS))
def test_every_truncation_is_refused(lib, cut):
    rim = Rim(lib)
    f = _valid()
    assert rim.rx(f[:cut], crc_ok=True)[0] != RIM_FIRE


@settings(max_examples=300)
@given(pos=st.integers(0, 25), bit=st.integers(0, 7))    # 26, 27: the FCS itself
def test_any_flipped_bit_is_refused(lib, pos, bit):
    """A bit flip anywhere, with the FCS recomputed (an attacker can do that)."""
    rim = Rim(lib)
    f = bytearray(_valid())
    f[pos] ^= 1 << bit
    body = bytes(f[:-2])
    forged = body + struct.pack("<H", crc16_kermit(body))
    action, verdict = rim.rx(forged)
    assert action != RIM_FIRE
    assert verdict != RV["OK"]


# ---- hypothesis: sequences of hostile frames, resets and power cuts -----------

hostile = st.one_of(
    st.tuples(st.just("replay"), st.integers(0, 10)),
    st.tuples(st.just("old"), st.integers(1, 300)),
    st.tuples(st.just("forge"), st.integers(0, 2**32 - 2)),
    st.tuples(st.just("misaddr"), st.integers(0, 2)),
    st.tuples(st.just("trunc"), st.integers(0, 27)),
    st.tuples(st.just("reset"), st.integers(-1, 20)),      # power cut after n EEPROM bytes
    st.tuples(st.just("legit"), st.integers(1, 400)),       # the transmitter moves on
)


@settings(max_examples=150, deadline=None)
@given(st.lists(hostile, min_size=1, max_size=25))
def test_hostile_sequences_never_open_the_valve(lib, steps):
    """Only a legitimate, fresh, authentic trigger may fire; everything an attacker
    can do with recorded frames, guessed MICs or a power cut fires nothing."""
    rim = Rim(lib, wheel=0)
    sent: list[tuple[int, bytes]] = []   # frames the attacker has recorded
    tx_counter = 0
    accepted = set()
    for kind, arg in steps:
        if kind == "legit":
            tx_counter = max(tx_counter, rim.highest) + arg   # it follows rx_floor
            f = frame(trigger(event=tx_counter & 0xFF, mask=0x01), tx_counter)
            action, verdict = rim.rx(f)
            if verdict == RV["BEYOND_CEILING"]:               # just booted: retry later
                assert action != RIM_FIRE
                sent.append((tx_counter, f))
                rim.settle()
                action, verdict = rim.rx(f)
            assert (action, verdict) == (RIM_FIRE, RV["OK"])
            assert tx_counter not in accepted
            accepted.add(tx_counter)
            sent.append((tx_counter, f))
        elif kind == "replay" and sent:
            c, f = sent[arg % len(sent)]
            assert rim.rx(f)[0] != RIM_FIRE
        elif kind == "old":
            f = frame(trigger(mask=0x01), max(0, tx_counter - arg), key=b"attacker-guess!!")
            assert rim.rx(f)[0] != RIM_FIRE
        elif kind == "forge":
            f = bytearray(frame(trigger(mask=0x01), arg))
            f[-3] ^= 0x01                                    # MIC byte
            body = bytes(f[:-2])
            assert rim.rx(body + struct.pack("<H", crc16_kermit(body)))[0] != RIM_FIRE
        elif kind == "misaddr":
            c = tx_counter + 1
            f = [frame(trigger(mask=0x01), c, pan=0x0BAD),
                 frame(trigger(mask=0x01), c, dst=RIM_SHORT_BASE + 2),
                 frame(trigger(mask=0x01), c, src=0x0BAD)][arg]
            assert rim.rx(f)[0] != RIM_FIRE
        elif kind == "trunc" and sent:
            assert rim.rx(sent[-1][1][:arg], crc_ok=True)[0] != RIM_FIRE
        elif kind == "reset":
            if arg >= 0:                                     # power cut mid-write
                lib.h_ee_set_cut(lib.h_ee_writes() + arg, 0x5A)
                rim.settle(200)
            before = max(accepted, default=0)
            rim.reset()
            assert rim.load != ECTR_CORRUPT
            assert rim.highest >= before                     # the floor never goes back
        rim.settle(5)
    # and at the end, every recorded frame is still refused
    for c, f in sent:
        assert rim.rx(f)[0] != RIM_FIRE


def test_just_booted_rim_accepts_its_boot_window_once_the_mark_lands(lib):
    """Issue 13: a reset rim first programs one boot mark (one EEPROM byte, "3.4 ms":
    EE_BUSY_POLLS polls here) and may then accept the BOOT_WINDOW counters above its
    floor, while its reservation (8 bytes) is still being written; a counter beyond
    the window waits for the reservation."""
    rim = Rim(lib, settle=False)
    assert not lib.h_rim_writing()                      # the mark first, not the record
    f = frame(trigger(), 1)
    assert rim.rx(f) == (RIM_NONE, RV["BEYOND_CEILING"])
    rim.settle(EE_BUSY_POLLS + 1)                       # the mark has landed
    assert lib.h_rim_writing()                          # the reservation is on its way
    assert rim.rx(f) == (RIM_FIRE, RV["OK"])
    beyond = frame(trigger(), 1 + BOOT_WINDOW)
    assert rim.rx(beyond) == (RIM_NONE, RV["BEYOND_CEILING"])
    rim.settle()
    assert rim.rx(beyond) == (RIM_FIRE, RV["OK"])
    # marks erased after the reservation: the next boot's floor is the reservation
    rim.reset()
    assert rim.highest == lib.h_rim_committed()


@settings(max_examples=40, deadline=None)       # ~3 s of CPU in the suite; 150 examples passed when written
@given(st.lists(st.tuples(st.integers(0, 40), st.sampled_from([-1, 0x00, 0x5A, 0xFE, 0xFF]),
                          st.integers(0, 60), st.integers(1, 5)), min_size=1, max_size=8))
def test_boot_marks_never_accept_a_counter_twice(lib, boots):
    """Power cuts at any EEPROM write of the boot sequence (mark, reservation, the marks'
    erase; the byte hit left as it was or torn to a value), each boot followed by a few
    polls and fresh counters just above the floor, the way the transmitter resyncs:
    after every boot every frame accepted before is refused again."""
    rim = Rim(lib)
    accepted: list[bytes] = []
    tx = 0
    for cut, torn, polls, fresh in boots:
        lib.h_ee_power_on()                             # power on (after a cut) ...
        lib.h_ee_set_cut(cut, torn)                     # ... and off again at write #cut
        rim.load = lib.h_rim_init(rim.record, rim.wheel)    # the boot (its mark write may be cut)
        for f in accepted:
            assert rim.rx(f)[0] != RIM_FIRE
        for _ in range(polls):
            if lib.h_ee_dead():
                break                                   # the chip is off: it accepts nothing
            rim.settle(1)
            if lib.h_ee_dead():
                break                                   # the chip is off: it accepts nothing
            tx = max(tx, rim.highest) + 1
            for _ in range(fresh):
                f = frame(trigger(mask=1), tx)
                if rim.rx(f) == (RIM_FIRE, RV["OK"]):
                    accepted.append(f)
                tx += 1
        lib.h_ee_power_on()
        rim.reset()
        rim.settle()
        for f in accepted:
            assert rim.rx(f)[0] != RIM_FIRE


def test_counter_jump_beyond_the_ceiling_moves_it(lib):
    rim = Rim(lib)
    f = frame(trigger(), RX_BLOCK + 10)
    assert rim.rx(f) == (RIM_NONE, RV["BEYOND_CEILING"])
    rim.settle()
    assert lib.h_rim_committed() == RX_BLOCK + 10 + RX_BLOCK
    assert rim.rx(f) == (RIM_FIRE, RV["OK"])


def test_floor_is_reserved_ahead_without_writes_on_the_trigger_path(lib):
    rim = Rim(lib)
    assert rim.lib.h_rim_committed() == RX_BLOCK        # reserved at boot
    writes = lib.h_ee_writes()
    for c in range(1, RX_BLOCK - RX_LOW_WATER + 1):
        assert rim.rx(frame(trigger(mask=1), c))[0] == RIM_FIRE
        assert not lib.h_rim_writing()                  # no EEPROM traffic yet
    assert lib.h_ee_writes() == writes
    rim.rx(frame(trigger(mask=1), RX_BLOCK - RX_LOW_WATER + 1))
    rim.settle(1)
    assert lib.h_rim_writing()                          # renewal in the background
    rim.settle()
    assert lib.h_rim_committed() == RX_BLOCK - RX_LOW_WATER + 1 + RX_BLOCK
    rim.reset()
    assert rim.highest == RX_BLOCK - RX_LOW_WATER + 1 + RX_BLOCK


def test_corrupt_counter_store_fails_safe(lib):
    lib.h_ee_fill(0xFF)
    lib.h_ee_write_raw(CTR_AREA, bytes(16), 16)          # zeros: both CRCs wrong
    rim = Rim(lib, fresh=False)
    assert rim.load == ECTR_CORRUPT
    assert rim.rx(frame(trigger(), 10)) == (RIM_NONE, RV["NO_COUNTER"])


def test_invalid_vehicle_record_is_refused(lib):
    rec = bytearray(vehicle_record())
    rec[20] ^= 1
    assert lib.h_rim_init(bytes(rec), 0) == -1


# ---- the EEPROM counter slots ------------------------------------------------

def _store_with(lib, value):
    lib.h_ee_fill(0xFF)
    lib.h_ee_power_on()
    assert lib.h_ectr_load(CTR_AREA) == ECTR_BLANK
    assert lib.h_ectr_begin(value)
    lib.h_ectr_run(1000)
    assert lib.h_ectr_load(CTR_AREA) == ECTR_LOADED
    assert lib.h_ectr_committed() == value


#: eeprom_counter.h: the commit byte's mark; an update's byte writes into an erased
#: slot (7 data bytes, then the mark) and into one that held a value (its mark
#: cleared first)
ECTR_COMMIT_MARK = 0x5A
UPDATE_WRITES_BLANK_SLOT, UPDATE_WRITES_USED_SLOT = 8, 9


def test_an_update_writes_its_slot_unmarked_and_the_mark_last(lib):
    """The write order eeprom_counter.h states, byte by byte: the first two updates of a
    blank store fill an erased slot each (8 writes); the third rewrites slot 0, whose
    commit byte goes back to erased before any data byte changes, and gets the mark last."""
    lib.h_ee_fill(0xFF)
    lib.h_ee_power_on()
    assert lib.h_ectr_load(CTR_AREA) == ECTR_BLANK
    counts = []
    for v in (100, 200, 300):
        if v == 300:        # a reset: what the slots' commit bytes say comes from the EEPROM
            assert lib.h_ectr_load(CTR_AREA) == ECTR_LOADED and lib.h_ectr_committed() == 200
        before = lib.h_ee_writes()
        assert lib.h_ectr_begin(v)
        lib.h_ectr_run(1000)
        counts.append(lib.h_ee_writes() - before)
    assert counts == [UPDATE_WRITES_BLANK_SLOT, UPDATE_WRITES_BLANK_SLOT, UPDATE_WRITES_USED_SLOT]
    slot0 = ctypes.create_string_buffer(8)
    lib.h_ee_read_raw(CTR_AREA, slot0, 8)
    # value 300 LE | CRC-16/CCITT-FALSE over value and seq (3) | seq | mark
    body = struct.pack("<I", 300) + bytes([3])
    assert slot0.raw == body[:4] + struct.pack("<H", binascii.crc_hqx(body, 0xFFFF)) + bytes([3, ECTR_COMMIT_MARK])
    # cut the fourth update (into slot 1) after its first write: only the mark is cleared
    lib.h_ee_set_cut(lib.h_ee_writes() + 1, -1)
    assert lib.h_ectr_begin(400)
    lib.h_ectr_run(1000)
    lib.h_ee_power_on()
    slot1 = ctypes.create_string_buffer(8)
    lib.h_ee_read_raw(CTR_AREA + 8, slot1, 8)
    assert slot1.raw[7] == 0xFF and slot1.raw[:4] == struct.pack("<I", 200)
    assert lib.h_ectr_load(CTR_AREA) == ECTR_LOADED and lib.h_ectr_committed() == 300


@pytest.mark.parametrize("torn", [-1, 0x00, 0xFF, ECTR_COMMIT_MARK, 0xA5])
@pytest.mark.parametrize("cut", range(0, 10))
@pytest.mark.parametrize("generation", [1, 2, 3])
def test_power_cut_at_every_byte_of_an_update(lib, cut, torn, generation):
    """Cut after `cut` byte writes of the update (byte `cut` torn to `torn`);
    after power-on the store holds the old or the new value, never another, and the
    new one once all the update's writes are done."""
    old = 1000
    _store_with(lib, old)
    for g in range(1, generation):          # age the slots so both are in use
        assert lib.h_ectr_begin(old + g)
        lib.h_ectr_run(1000)
    old = old + generation - 1
    lib.h_ectr_load(CTR_AREA)
    assert lib.h_ectr_committed() == old
    new = old + 0x01010101                  # every byte differs
    lib.h_ee_set_cut(lib.h_ee_writes() + cut, torn)
    assert lib.h_ectr_begin(new)
    lib.h_ectr_run(1000)
    lib.h_ee_power_on()
    assert lib.h_ectr_load(CTR_AREA) == ECTR_LOADED
    got = lib.h_ectr_committed()
    assert got in (old, new), (cut, torn, got)
    writes = UPDATE_WRITES_BLANK_SLOT if generation == 1 else UPDATE_WRITES_USED_SLOT
    if cut >= writes:
        assert got == new


@pytest.mark.parametrize("prior", [0, 1, 2])
def test_two_torn_updates_in_a_row_at_every_byte(lib, prior):
    """Every pair of cut positions, with the torn bytes set to the values that could
    fake a slot (erased, cleared, the commit mark, the two of the bug below): from a
    blank store, one value or two, two cut updates in a row load only a value that
    was written, never below the last complete update."""
    for k1 in range(UPDATE_WRITES_USED_SLOT + 1):
        for k2 in range(UPDATE_WRITES_USED_SLOT + 1):
            for t1, t2 in ((0xFF, 0x00), (ECTR_COMMIT_MARK, ECTR_COMMIT_MARK), (121, 46), (0x00, ECTR_COMMIT_MARK)):
                lib.h_ee_fill(0xFF)
                lib.h_ee_power_on()
                lib.h_ectr_load(CTR_AREA)
                written, floor = {0}, 0
                for v in range(1, prior + 1):
                    assert lib.h_ectr_begin(v * 1000)
                    lib.h_ectr_run(1000)
                    written.add(v * 1000)
                    floor = v * 1000
                for target, cut, torn in ((272272, k1, t1), (1255125, k2, t2)):
                    lib.h_ee_set_cut(lib.h_ee_writes() + cut, torn)
                    assert lib.h_ectr_begin(target) or lib.h_ectr_committed() == 0
                    lib.h_ectr_run(1000)
                    lib.h_ee_power_on()
                    written.add(target)
                    assert lib.h_ectr_load(CTR_AREA) in (ECTR_LOADED, ECTR_BLANK), (k1, k2, t1, t2)
                    got = lib.h_ectr_committed()
                    assert got in written and got >= floor, (prior, k1, k2, t1, t2, got)
                    floor = got


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.integers(1, 5000), st.integers(-1, 9), st.integers(-1, 255)),
                min_size=1, max_size=30))
def test_counter_never_goes_backwards_across_cuts(lib, updates):
    lib.h_ee_fill(0xFF)
    lib.h_ee_power_on()
    lib.h_ectr_load(CTR_AREA)
    value = 0
    for step, cut, torn in updates:
        target = value + step
        if cut >= 0:
            lib.h_ee_set_cut(lib.h_ee_writes() + cut, torn)
        assert lib.h_ectr_begin(target)
        lib.h_ectr_run(1000)
        lib.h_ee_power_on()
        # a cut first update leaves the factory state (value 0): still no step back
        assert lib.h_ectr_load(CTR_AREA) in (ECTR_LOADED, ECTR_BLANK)
        got = lib.h_ectr_committed()
        assert got in (value, target)
        value = got


def test_two_torn_updates_never_load_a_value_never_written(lib):
    """Found by the property test above (hypothesis, make test of 2026-12-17): from a
    blank store, an update of 272 cut at its 8th byte write (that byte torn to 121),
    then one of 1255 cut at its 3rd (torn to 46). With the old layout (value | CRC |
    16-bit sequence, no commit byte) slot 0 then held E7 04 2E 00 | F4 8D | 01 79:
    the new value's first two bytes, a torn third, the first update's CRC and
    sequence; CRC-16/CCITT-FALSE(E7 04 2E 00 01 79) = 0x8DF4 = CRC(10 01 00 00 01 00),
    so the slot passed and 3,015,911 loaded, a value never written (for a replay
    floor: a replay window). The commit byte (eeprom_counter.h) is erased while any
    byte of its slot is written, so no CRC collision can make a torn slot valid."""
    lib.h_ee_fill(0xFF)
    lib.h_ee_power_on()
    assert lib.h_ectr_load(CTR_AREA) == ECTR_BLANK
    for target, cut, torn in ((272, 7, 121), (1255, 2, 46)):
        lib.h_ee_set_cut(lib.h_ee_writes() + cut, torn)
        assert lib.h_ectr_begin(target)
        lib.h_ectr_run(1000)
        lib.h_ee_power_on()
        assert lib.h_ectr_load(CTR_AREA) in (ECTR_LOADED, ECTR_BLANK)
        assert lib.h_ectr_committed() in (0, target)


def test_keep_ahead_clamps_at_the_end_of_the_counter_space(lib):
    _store_with(lib, 0xFFFFFF00)
    assert lib.h_ectr_keep_ahead(0xFFFFFF80, 128, 256)
    lib.h_ectr_run(1000)
    assert lib.h_ectr_committed() == 0xFFFFFFFE
    assert not lib.h_ectr_keep_ahead(0xFFFFFFF0, 128, 256)


# ---- SPI link codec ------------------------------------------------------------

@given(cmd=st.integers(0, 255), seq=st.integers(0, 255), payload=st.binary(max_size=48))
def test_spi_frames_roundtrip_and_match_the_documented_crc(lib, cmd, seq, payload):
    buf = ctypes.create_string_buffer(64)
    n = lib.h_tl_encode(buf, cmd, seq, payload, len(payload))
    body = bytes([len(payload) + 2, cmd, seq]) + payload
    crc = binascii.crc_hqx(body, 0xFFFF)
    assert buf.raw[:n] == bytes([0x7E]) + body + bytes([crc >> 8, crc & 0xFF])
    c, s, pl = ctypes.c_uint8(), ctypes.c_uint8(), ctypes.c_uint8()
    assert lib.h_tl_decode(buf.raw[:n] + bytes(5), n + 5, ctypes.byref(c), ctypes.byref(s), ctypes.byref(pl))
    assert (c.value, s.value, pl.value) == (cmd, seq, len(payload))
    for i in range(n):
        bad = bytearray(buf.raw[:n])
        bad[i] ^= 0x10
        assert not lib.h_tl_decode(bytes(bad), n, ctypes.byref(c), ctypes.byref(s), ctypes.byref(pl))


# ---- ADC transfer function -------------------------------------------------------

@pytest.mark.parametrize("p_bar", [0.5, 1.0, 2.2, 3.0, 5.0, 9.5])
def test_adc_transfer_function(lib, p_bar):
    v_sensor = 0.5 + 4.0 * p_bar / 10.0
    code = int(v_sensor / 3 / 1.6 * 1024)
    got = lib.h_adc_code_to_mbar(code)
    lsb_mbar = 1.6 / 1024 * 3 / 4.0 * 10000         # ~11.7 mbar per code
    assert abs(got - p_bar * 1000) <= 2 * lsb_mbar     # two truncations


@pytest.mark.parametrize("code", [0, 10, 52, 1014, 1023])
def test_adc_open_or_shorted_sensor_is_a_fault(lib, code):
    assert lib.h_adc_code_to_mbar(code) == 0xFFFF
