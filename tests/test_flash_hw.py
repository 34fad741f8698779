"""`make flash-hw` (docs/hil.md): the avrdude command it builds, checked with its
DRY_RUN, and its errors. Real boards cannot be programmed here; what can be
checked is that the command writes the simulator's images (the .hex for the
flash, the ELF's .eeprom section, with the gateway's key) to the right MCU, and
that the fuses it would write mean what the datasheets say."""
from __future__ import annotations

import shlex
import subprocess

import pytest

from harness import paths

SPIEN, JTAGEN, CKDIV8 = 0x20, 0x40, 0x80     # high fuse bits 5, 6; low fuse bit 7 (0 = programmed)


def make(*args: str) -> subprocess.CompletedProcess:
    # flash-hw builds the firmware first: with the images' own build id, so that a tree
    # whose `git describe` changed since (a commit or an edit while the suite runs) is not
    # rebuilt under the tests that run the images beside this one (as conftest does)
    return subprocess.run(["make", "-s", "--no-print-directory", "-C", str(paths.ROOT), "flash-hw",
                           f"BUILD_ID={paths.build_id()}", *args],
                          capture_output=True, text=True, timeout=600)


def avrdude_argv(out: str) -> list[str]:
    line = [ln for ln in out.splitlines() if ln.startswith("avrdude ")]
    assert len(line) == 1, out
    return shlex.split(line[0])


def ops(argv: list[str]) -> dict[str, tuple[str, str]]:
    """-U memory:w:value:format -> {memory: (value, format)}"""
    out = {}
    for i, a in enumerate(argv):
        if a == "-U":
            mem, op, *value, fmt = argv[i + 1].split(":")
            assert op == "w", argv[i + 1]
            out[mem] = (":".join(value), fmt)
    return out


def intel_hex(path) -> dict[int, int]:
    mem = {}
    for line in open(path):
        n, addr, kind = int(line[1:3], 16), int(line[3:7], 16), int(line[7:9], 16)
        raw = bytes.fromhex(line[1:].strip())
        assert sum(raw) & 0xFF == 0, f"bad checksum in {path}: {line}"
        if kind == 0:
            for i in range(n):
                mem[addr + i] = raw[4 + i]
    return mem


@pytest.mark.slow     # long end to end: make test-slow (make test keeps its 5 minutes)
def test_gateway_dry_run_writes_the_simulators_images_to_an_at90can128():
    r = make("BOARD=gateway", "DRY_RUN=1")
    assert r.returncode == 0, r.stdout + r.stderr
    argv = avrdude_argv(r.stdout)
    assert argv[argv.index("-p") + 1] == "at90can128"
    assert argv[argv.index("-c") + 1] == "avrispmkII" and argv[argv.index("-P") + 1] == "usb"
    u = ops(argv)
    assert set(u) == {"flash", "eeprom"}                       # no fuses unless FUSES=1
    assert u["flash"] == (str(paths.FIRMWARE / "gateway.hex"), "i")
    eep = intel_hex(u["eeprom"][0])
    # docs/can_database.md, gateway EEPROM map: 0x020 key record 'K', version 1, the bench key
    assert bytes(eep[a] for a in range(0x20, 0x32)) == b"K\x01bench-gateway-01"


def test_rim_with_fuses_and_a_jtag_programmer():
    r = make("BOARD=rim", "DRY_RUN=1", "FUSES=1", "PROGRAMMER=jtag3isp", "PORT=usb:1234", "BITCLOCK=4")
    assert r.returncode == 0, r.stdout + r.stderr
    argv = avrdude_argv(r.stdout)
    assert argv[argv.index("-p") + 1] == "m128rfa1" and argv[argv.index("-B") + 1] == "4"
    assert argv[argv.index("-c") + 1] == "jtag3isp" and argv[argv.index("-P") + 1] == "usb:1234"
    u = ops(argv)
    assert u["flash"][0] == str(paths.FIRMWARE / "rim.hex")
    lfuse, hfuse = int(u["lfuse"][0], 16), int(u["hfuse"][0], 16)
    # ATmega128RFA1 datasheet, clock sources: CKSEL3..0 = 0110, the transceiver's 16 MHz crystal
    assert lfuse & 0x0F == 0b0110 and lfuse & CKDIV8          # CKDIV8 unprogrammed: 16 MHz, not 2
    assert not hfuse & SPIEN                                   # SPI programming stays enabled


def test_gateway_fuses_select_the_crystal_and_keep_spi_programming():
    r = make("BOARD=gateway", "DRY_RUN=1", "FUSES=1")
    u = ops(avrdude_argv(r.stdout))
    lfuse, hfuse = int(u["lfuse"][0], 16), int(u["hfuse"][0], 16)
    # AT90CAN128 datasheet: CKSEL3..0 = 1111, external crystal 8-16 MHz
    assert lfuse & 0x0F == 0b1111 and lfuse & CKDIV8
    assert not hfuse & SPIEN and hfuse & JTAGEN               # JTAG off: PF4-PF7 are port pins


@pytest.mark.parametrize("args,message", [
    (("BOARD=gateway", "PORT=/dev/ttyNOSUCHPROGRAMMER"), "no programmer at PORT=/dev/ttyNOSUCHPROGRAMMER"),
    (("BOARD=", "DRY_RUN=1"), "BOARD=gateway, transmitter or rim"),
    (("BOARD=wheel", "DRY_RUN=1"), "got 'wheel'"),
    (("BOARD=gateway", "AVRDUDE=/nonexistent/avrdude"), "/nonexistent/avrdude is missing"),
])
def test_errors_are_one_clear_line(args, message):
    r = make(*args)
    assert r.returncode != 0
    mine = [ln for ln in r.stdout.splitlines() if ln.startswith("make flash-hw:")]
    assert len(mine) == 1 and message in mine[0], r.stdout
