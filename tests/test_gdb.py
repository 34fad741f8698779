"""avr-gdb on a chip of the running bench (issue 18, docs/debugging.md).

avr-gdb runs in batch mode against a bench whose rim_fl has a gdb server; the
bench is paused in lockstep while rim_fl is halted, so continuing gives exactly
the trace of the same run without gdb (virtual time is the one time).
"""
from __future__ import annotations

import shutil
import socket
import subprocess

import pytest

from harness import paths
from harness.bench import Bench, BenchError, ChipError

pytestmark = pytest.mark.skipif(shutil.which("avr-gdb") is None,
                                reason="avr-gdb is missing: make deps installs gdb-avr")

BOOT_S = 0.5                    # as test_trigger_chain: the rims have reported their floors
SETTLE_S = 0.3                  # the trigger's valve edges are long over
RIM_ELF = str(paths.DEFAULT_IMAGES["rim_fl"])
GW_ELF = str(paths.DEFAULT_IMAGES["gateway"])
TRXFBST = 0x180                 # ATmega128RFA1 frame buffer start (datasheet 8266, 9.3 / iom128rfa1.h)
CANSTMOB = 0xEE                 # AT90CAN128 MOb status, of the MOb CANPAGE selects (7679, 19.11)
SRAM_BASE = 0x800000            # avr-gdb's data space


def gdb(port: int, elf: str, *commands: str) -> subprocess.Popen:
    argv = ["avr-gdb", "-batch", "-nx", "-ex", "set confirm off", "-ex", f"target remote :{port}"]
    for c in commands:
        argv += ["-ex", c]
    return subprocess.Popen(argv + [elf], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def trigger_run(gdb_chip: str | None = None, elf: str = RIM_ELF, *commands: str):
    """The trigger of test_trigger_chain; with gdb_chip, avr-gdb drives that
    chip's server with commands (the chip waits for it at its reset vector)."""
    with Bench({"gateway": paths.test_image("gw_trigger")},
               gdb={gdb_chip: 0} if gdb_chip else None) as b:
        g = gdb(b.gdb_ports[gdb_chip], elf, *commands) if gdb_chip else None
        b.run(BOOT_S)
        b.uart_send("gateway", b"trigger\n")
        b.run(SETTLE_S)
        trace, edges = b.trace(), b.pin_edges("rim_fl", "B5")
    # after the bench has gone: an avr-gdb still waiting for a stop is told so
    out = g.communicate()[0] if g else ""
    assert "internal-error" not in out, out
    return trace, edges, out


@pytest.fixture(scope="module")
def baseline():
    return trigger_run()


def rise(edges):
    return [t for t, lv in edges if lv == 1][0]


def test_breakpoint_on_valve_open_backtrace_step_continue_same_trace(baseline):
    trace0, edges0, _ = baseline
    trace, edges, out = trigger_run(
        "rim_fl", RIM_ELF,
        "break valve_open", "continue", "bt", "info registers pc", "stepi", "p/x $pc",
        "x/2xb $sp", "delete")
    assert "Breakpoint 1, valve_open () at common/valve.c" in out, out
    assert "#0  valve_open () at common/valve.c" in out, out
    assert "in on_frame" in out and "rim/main.c" in out, out        # the trigger handler called it
    assert "0x1f0e <valve_open>" in out or "<valve_open>" in out, out
    # the valve opens when it would have, and everything else too
    assert rise(edges) == rise(edges0)
    assert trace == trace0


def test_watchpoint_on_ram_the_valve_state(baseline):
    trace0, edges0, _ = baseline
    # valve.c's static state: VALVE_CLOSED (0) -> VALVE_PULL_IN (1, valve.h), the
    # rims' default solenoid, written by valve_open
    trace, edges, out = trigger_run(
        "rim_fl", RIM_ELF,
        "break valve_open", "continue", "delete", "watch state", "continue", "p state",
        "delete")
    assert "Hardware watchpoint 2: state" in out, out
    assert "Old value = 0 '\\000'" in out and "New value = 1 '\\001'" in out, out
    assert "valve_open () at common/valve.c" in out, out
    assert trace == trace0 and rise(edges) == rise(edges0)


def test_watchpoint_on_the_trx24_frame_buffer(baseline):
    """A register the bench models above simavr's I/O table (memhook.c): the
    firmware's first read of the received frame's first byte."""
    trace0, _, _ = baseline
    trace, _, out = trigger_run(
        "rim_fl", RIM_ELF,
        f"rwatch *(volatile unsigned char *){SRAM_BASE + TRXFBST:#x}", "continue", "bt 1", "delete")
    assert f"Hardware read watchpoint 1: *(volatile unsigned char *){SRAM_BASE + TRXFBST:#x}" in out, out
    assert "Value = " in out, out
    assert trace == trace0


def test_watchpoint_on_a_can_mob_register():
    """The gateway's CAN controller (can.c): the MOb status register behind
    CANPAGE, first touched when the firmware sets its MObs up."""
    def run(with_gdb):
        with Bench(gdb={"gateway": 0} if with_gdb else None) as b:
            g = gdb(b.gdb_ports["gateway"], GW_ELF,
                    f"awatch *(volatile unsigned char *){SRAM_BASE + CANSTMOB:#x}", "continue",
                    "bt 1", "delete") if with_gdb else None
            b.run(0.05)
            trace = b.trace()
        return trace, g.communicate()[0] if g else ""
    trace0, _ = run(False)
    trace, out = run(True)
    assert f"Hardware access (read/write) watchpoint 1: *(volatile unsigned char *){SRAM_BASE + CANSTMOB:#x}" in out, out
    assert trace == trace0


def test_gdb_errors_are_one_line():
    with pytest.raises(BenchError) as exc:
        Bench(gdb={"rim_xx": 0})
    assert "unknown chip 'rim_xx'" in str(exc.value) and "\n" not in str(exc.value)

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        with pytest.raises(BenchError) as exc:
            Bench(gdb={"rim_fl": port})
        msg = str(exc.value)
        assert f"gdb port {port} for rim_fl is in use" in msg and "\n" not in msg, msg

    with Bench({"gateway": paths.test_image("sleep_cli")}) as b:
        with pytest.raises(ChipError):
            b.run(0.05)
        with pytest.raises(BenchError) as exc:
            b.gdb_attach("gateway")
        msg = str(exc.value)
        assert "gateway has halted" in msg and "cannot attach" in msg and "\n" not in msg, msg
        assert b.gdb_attach("rim_fl") > 0     # a chip that runs: fine, and it is not halted
        b.run(0.001)


PAUSE_WALL_S = 1.0              # how long the avr-gdb below keeps rim_fl halted (its `shell sleep`)
LIVE_TIME_SCALE = 0.25
LIVE_VIRTUAL_S = 0.2


def test_live_pacer_re_anchors_after_a_halt_in_gdb():
    """A chip halted in avr-gdb holds virtual time: the bench reports the wall
    time it waited (run's gdb_paused_s) and the live pacer moves its schedule on
    by it, instead of counting a lag it would then give up (slip) or burst to
    catch up."""
    import can

    from harness.live import LiveBridge, RESYNC_S
    assert PAUSE_WALL_S > RESYNC_S
    with Bench(keep_events=False, gdb={"rim_fl": 0}) as bench, \
            can.Bus(interface="virtual", channel="gdb-live") as bus:
        # halted at reset until avr-gdb continues; then a halt in the main loop
        g = gdb(bench.gdb_ports["rim_fl"], RIM_ELF, "break valve_poll",
                "continue", "delete", f"shell sleep {PAUSE_WALL_S}")
        st = LiveBridge(bench, bus, time_scale=LIVE_TIME_SCALE).run(virtual_s=LIVE_VIRTUAL_S)
    out = g.communicate()[0]
    assert "Breakpoint 1, valve_poll" in out, out
    assert st.gdb_paused_s >= PAUSE_WALL_S, st
    # the pause was not taken for a lag: without the re-anchoring the schedule
    # would slip by all of it (a loaded host may still slip a little by itself)
    assert st.slipped_s < PAUSE_WALL_S, st


def test_trace_cli_with_gdb_prints_the_line_and_the_same_trace():
    import re
    import sys
    cmd = [sys.executable, "-m", "harness", "trace", "--seconds", "0.02"]
    plain = subprocess.run(cmd, capture_output=True, text=True, cwd=str(paths.ROOT), check=True).stdout
    p = subprocess.Popen(cmd + ["--gdb", "rim_fl=0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, cwd=str(paths.ROOT))
    line = p.stderr.readline()
    m = re.match(r"rim_fl waits for avr-gdb: avr-gdb -ex 'target remote :(\d+)' (\S+rim\.elf)$", line.strip())
    assert m, line
    g = gdb(int(m.group(1)), m.group(2), "p $pc", "continue")
    out, err = p.communicate()
    assert p.returncode == 0, err
    g_out = g.communicate()[0]
    assert "<__vectors>" in g_out, g_out        # halted at the reset vector
    assert out == plain and out.count("\n") > 10


def test_gdb_on_a_chip_that_halts_shows_where_and_says_why():
    elf = str(paths.test_image("sleep_cli"))
    with Bench({"gateway": elf}, gdb={"gateway": 0}) as b:
        g = gdb(b.gdb_ports["gateway"], elf, "continue", "p $pc", "continue")
        with pytest.raises(ChipError) as exc:
            b.run(0.05)
        assert exc.value.status == "halt"
        out = g.communicate()[0]      # the idle bench answers avr-gdb
    # the stop at the halting sleep, then the one-line reason on continue
    assert "in main () at test/sleep_cli/main.c" in out and "sleep_cpu();" in out, out
    assert ("bench: gateway has halted: sleep with interrupts disabled: the core can never wake up; "
            "it does not run on") in out, out
