"""Writes the seed corpus of the fuzz targets (fuzz/corpus/<target>/), in the
input formats their .c files describe. The frames are encoded with cantools
from the DBC (harness.dbc), not by the firmware's code.

    .venv/bin/python fuzz/make_seeds.py

Seeds are scenarios a fuzzer would take long to find: a full approach to a
standing obstacle that the gateway must trigger on, the same at standstill,
and an approach with a Disarm/Arm command pair in it.
"""
from __future__ import annotations

import struct
from pathlib import Path

from harness import dbc

CORPUS = Path(__file__).resolve().parent / "corpus"
SNS, ESC, CMD = dbc.message("SNS_Object"), dbc.message("ESC_VehicleDynamics"), dbc.message("TST_Command")
TICKS_PER_S = 100_000               # CAN timer ticks of 10 us
CYCLE_S = 0.010
ESC_LEAD_TICKS = 40                 # the ESC frame 0.4 ms before the sensor's
SEAL = 0x03                         # ctl: the harness writes the alive counter and the CRC


def frame_event(kind: int, dt_ticks: int, payload: bytes, ctl: int = SEAL, tail: bytes = b"") -> bytes:
    return bytes([kind]) + struct.pack("<H", dt_ticks) + bytes([ctl]) + payload + tail


def approach(v_mps: float, gap0_m: float, cycles: int, *, commands: bool = False) -> bytes:
    out = bytearray([0x00])         # start time 0
    direction = 1 if v_mps > 0 else 0
    for k in range(cycles):
        t = k * CYCLE_S
        gap = max(0.0, gap0_m - v_mps * t)
        esc = dbc.encode(ESC, 0, ESC_DriveDirection=direction, ESC_VehicleSpeed=v_mps, ESC_LongAccel=0.0)
        sns = dbc.encode(SNS, 0, SNS_ObjValid=1, SNS_ObjDistance=gap, SNS_ObjRelSpeed=-v_mps,
                         SNS_ObjRelAccel=0.0, SNS_ObjQuality=90)
        out += frame_event(1, int(CYCLE_S * TICKS_PER_S) - ESC_LEAD_TICKS, esc)
        out += frame_event(0, ESC_LEAD_TICKS, sns)
        if commands and k in (10, 12):
            code = 2 if k == 10 else 1                  # Disarm, then Arm
            cmd = dbc.encode(CMD, 0, CMD_Code=code, CMD_Param=0, CMD_Freshness=k, CMD_MAC=0)
            out += frame_event(2, 100, cmd, tail=b"\x01")   # the tester's MAC was right
    return bytes(out)


def auth_session(corrupt: bytes = b"") -> bytes:
    """Commands sealed by the harness (op 0: code, param, counter, FV step),
    a replay, an old FV, a jump, background polls, power cuts mid-write."""
    out = bytearray([len(corrupt) // 2]) + corrupt
    for k in range(1, 4):
        out += bytes([0, 1, 0, k, 1])                   # Arm, FV + 1
        out += bytes([2, 40])                           # the store writes it
    out += bytes([0, 2, 0, 4, 0])                       # a replay: FV + 0
    out += bytes([0, 2, 0, 5, 0xFF])                    # an old FV: - 1
    out += bytes([0x10, 2, 0, 6, 1])                    # a jump of 256
    out += bytes([0, 5, 0x41, 7, 3])                    # SetCalibration, FV + 3
    out += bytes([3, 5, 0x00, 20])                      # cut at the 5th byte write, torn 0x00
    out += bytes([0, 1, 0, 8, 1, 3, 0, 0xA5, 0])        # accepted, cut at once (before the store)
    out += bytes([1]) + bytes(range(8))                 # a forged frame
    return bytes(out)


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (crcmod's predefined 'crc-ccitt-false' parameters)."""
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def tl_frame(cmd: int, seq: int, payload: bytes) -> bytes:
    """docs/radio_protocol.md / trigger_link.h: START LEN CMD SEQ payload CRC (big-endian)."""
    body = bytes([2 + len(payload), cmd, seq]) + payload
    c = crc16(body)
    return bytes([0x7E]) + body + bytes([c >> 8, c & 0xFF])


def spi_session() -> bytes:
    out = bytearray()
    for f in (tl_frame(0x50, 1, b"\x01\x0f"), tl_frame(0x54, 2, b"\x01\x0f"), tl_frame(0x43, 3, b"\x01\x0f"),
              tl_frame(0x52, 4, b""), bytes([0xA5, 0x01, 0xFE, 0x5A])):
        out += bytes([0, len(f)]) + f
    dlv = bytes([2, 1, 1, 4, 0x0F, 0x0F, 0, 4, 0, 10] + [0, 20] * 4)
    out += bytes([2]) + tl_frame(0x72, 2, dlv) + b"\x02\x0f"
    rims = bytes(([1, 1, 0x09, 0xC4, 0x13, 0x88, 0, 0, 0, 0] * 4) + [0])
    out += bytes([3]) + tl_frame(0x73, 9, rims) + b"\x03\x0f"
    return bytes(out)


def rim_session(wheel: int) -> bytes:
    """Sealed triggers, polls and disarms to this rim and to broadcast, a replay,
    a forged byte, a jump beyond the ceiling, reservations, power cuts."""
    out = bytearray([wheel])
    out += bytes([4, 60])                                   # the first reservation lands
    out += bytes([0, 5, 0, 1, 0x0F, 0x30, 0])               # broadcast trigger, counter + 5
    out += bytes([3])                                       # its replay
    out += bytes([1, 20, 0x01])                             # a forged byte
    out += bytes([0, 1, 1, 0, wheel, 0, 1])                 # a poll to this rim
    out += bytes([0, 1, 2, 0, 1 << wheel, 0, 1])            # a disarm
    out += bytes([0x20, 1, 0, 2, 0x0F, 0, 0])               # a trigger under a wrong key
    out += bytes([5, 3, 0x00, 40])                          # a power cut at the 4th byte write
    out += bytes([0, 1, 0, 3, 0x0F, 0, 1])                  # unicast trigger after the reboot
    out += bytes([0x10, 5, 0, 4, 0x0F, 0, 0])               # a jump of 5 x 1024 counters
    out += bytes([4, 60, 3])                                # the reservation moves; the retry
    out += bytes([2, 5, 0x41, 0x88, 0, 0x5E, 0xCA])         # a raw short frame
    return bytes(out)


def write(target: str, name: str, data: bytes) -> None:
    d = CORPUS / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data)


def main() -> None:
    write("gateway_rx", "approach_20mps", approach(20.0, 27.0, 30))
    write("gateway_rx", "standstill", approach(0.0, 5.0, 20))
    write("gateway_rx", "approach_disarm_arm", approach(15.0, 16.0, 40, commands=True))
    write("spi_link", "session", spi_session())
    for w in range(4):
        write("rim", f"session_wheel{w}", rim_session(w))
    write("gateway_auth", "session", auth_session())
    write("gateway_auth", "bad_key_crc", auth_session(bytes([18, 0x01])))
    write("gateway_auth", "corrupt_fv_store", auth_session(bytes([0x20, 0xFF, 0x26, 0x12])))


if __name__ == "__main__":
    main()
