"""The simbench hang of issue 13 point 8, and the progress watchdog.

A radio attack campaign (38 243 commands) hung the bench in its last ``run``, after
``reset rim_rl``: the bench was blocked in write(2) on its stderr, a 64 KiB pipe that
``Bench`` never read, which 215 resets and power cuts had filled with simavr's trace
lines (six per reset, 280 bytes: "atmega128rfa1 reset", "UART: 0 configured to ...").
Two faults: simbench logged every simavr message whatever its level, and the client
gave its log a pipe. The watchdog (harness/simbench/watchdog.c) makes a bench that
stops making progress say so, with the reason, instead of hanging its client.
"""
from __future__ import annotations

import fcntl
import os
import subprocess
from pathlib import Path

from harness import paths
from harness.bench import Bench, BenchError, parse_fields

DATA = Path(__file__).parent / "data"
TAIL = DATA / "bench-hang-after-rim-reset.tail.cmds"
PIPE_BUF_DEFAULT = 65536            # Linux pipe capacity (pipe(7)): where the campaign hung
F_SETPIPE_SZ = 1031                 # fcntl.h
SMALLEST_PIPE = 4096                # one page, the least F_SETPIPE_SZ gives
SIMAVR_LOG_TRACE = 4                # simavr's LOG_TRACE (sim_avr.h)
RESET_RUN_CYC = 1000                # a short run between resets
STALL_EXIT_STATUS = 3               # watchdog.c
WATCHDOG_WINDOW_S = 1               # the bench's own parameter, not a test timeout


def commands(path: Path):
    for line in path.read_text().splitlines():
        if line and not line.startswith("#"):
            t_cyc, _, cmd = line.partition(" ")
            yield int(t_cyc), cmd


def test_replay_of_the_campaign_tail_completes_and_logs_nothing_per_reset():
    cmds = list(commands(TAIL))
    assert sum(c.startswith(("reset ", "power_cut ")) for _, c in cmds) == 14
    with Bench() as b:
        logged_at_start = None
        expected_t = 0
        for _, cmd in cmds:
            if logged_at_start is None and cmd.startswith(("reset ", "power_cut ")):
                # every chip has booted once (its once-per-chip notes are out)
                logged_at_start = len(b.stderr_text())
            reply = b.command(cmd)
            if cmd.startswith("run "):
                expected_t += int(cmd.split()[1])
                assert int(reply["t_cyc"]) == expected_t
        # the last run, the one that hung: rim_rl was reset and boots again
        last_reset = max(i for i, (_, c) in enumerate(cmds) if c == "reset rim_rl")
        assert cmds[-1][1] == "run 425736" and last_reset == len(cmds) - 2
        t_reset = expected_t - 425736
        boots = [t for t, text in b.uart_lines("rim_rl") if t >= t_reset and text.startswith("rim ")]
        assert boots, "rim_rl did not boot after its last reset"
        # at the default level (warnings) a reset writes nothing to the log: it
        # wrote 280 bytes each, and the campaign's 215 filled the pipe (once-per-chip
        # notes of the first boot are not per reset)
        assert len(b.stderr_text()) == logged_at_start, b.stderr_text()[logged_at_start:][:500]


def test_a_bench_logging_past_a_pipes_capacity_does_not_block_its_client():
    # simavr's trace level: each reset writes its lines to the bench's stderr
    with Bench(extra_args=["--log-level", str(SIMAVR_LOG_TRACE)]) as b:
        n = 0
        while len(b.stderr_text()) <= PIPE_BUF_DEFAULT:
            b.reset("rim_fl")
            b.run(cycles=RESET_RUN_CYC)
            n += 1
        assert "atmega128rfa1 reset" in b.stderr_text()
        b.run(cycles=RESET_RUN_CYC)
        assert b.t_cyc == (n + 1) * RESET_RUN_CYC


def test_watchdog_reports_a_bench_blocked_on_a_log_nobody_reads():
    """The campaign's hang, made quick: the bench's stderr a one-page pipe that is
    never read, simavr's traces on. The bench itself reports, on the protocol,
    that it makes no progress and why, and exits."""
    r, w = os.pipe()
    fcntl.fcntl(w, F_SETPIPE_SZ, SMALLEST_PIPE)
    argv = [str(paths.BENCH_BINARY), "--log-level", str(SIMAVR_LOG_TRACE),
            "--watchdog-s", str(WATCHDOG_WINDOW_S)]
    for chip, image in paths.DEFAULT_IMAGES.items():
        argv += [f"--{chip.replace('_', '-')}", str(image)]
    proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=w)
    os.close(w)
    try:
        assert proc.stdout.readline().startswith(b"READY")
        stalled = None
        sent = 0
        while stalled is None:
            proc.stdin.write(f"reset rim_fl\nrun {RESET_RUN_CYC}\n".encode())
            proc.stdin.flush()
            sent += 2
            for _ in range(2):
                line = proc.stdout.readline().decode()
                while line.startswith("E "):
                    line = proc.stdout.readline().decode()
                if line.startswith("ERR"):
                    stalled = line
                    break
                assert line.startswith("OK"), line
        fields = parse_fields(stalled[3:])
        assert fields["stalled"] == "1"
        assert fields["activity"] == "log_write"
        msg = fields["msg"]
        assert "no progress" in msg and "blocked writing its log (stderr)" in msg, msg
        assert "'reset rim_fl'" in msg or f"'run {RESET_RUN_CYC}'" in msg, msg
        # the report's virtual time is where the bench stood
        assert int(fields["t_cyc"]) % RESET_RUN_CYC == 0
        assert proc.wait() == STALL_EXIT_STATUS
        assert proc.stdout.read() == b""
    finally:
        proc.kill()
        proc.wait()
        os.close(r)


def test_bench_client_raises_the_watchdogs_reason(tmp_path):
    """Bench turns the report into a one-line BenchError: here the bench's --log is
    a FIFO whose reader has stopped reading."""
    fifo = tmp_path / "bench.log"
    os.mkfifo(fifo)
    r = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)     # a reader that never reads
    fcntl.fcntl(r, F_SETPIPE_SZ, SMALLEST_PIPE)
    try:
        with Bench(extra_args=["--log", str(fifo), "--log-level", str(SIMAVR_LOG_TRACE),
                               "--watchdog-s", str(WATCHDOG_WINDOW_S)]) as b:
            try:
                while True:
                    b.reset("rim_fl")
                    b.run(cycles=RESET_RUN_CYC)
            except BenchError as exc:
                err = str(exc)
        assert "\n" not in err
        assert f"blocked writing its log ({fifo})" in err, err
        assert "no progress" in err, err
    finally:
        os.close(r)
