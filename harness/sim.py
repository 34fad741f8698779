"""The background bench of ``make flash-sim``: start, stop, status.

The bench listens on a Unix socket; its PID, socket, log and images are kept
in build/sim/bench.json so that later commands (and ``Bench.attach()``) find it.

``start(live=...)`` adds the live pacer (harness/live.py): a second background
process, ``python -m harness live``, that owns the bench's clock, runs it paced to
the wall clock at the chosen time scale and bridges its CAN bus to a python-can
bus (SocketCAN vcan0 by default). Its stats (lag, frames) are in build/sim/live.json.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from . import paths
from .bench import Bench, BenchError, gdb_args, gdb_command_line, parse_gdb_ports
from .live import check_time_scale, read_stats

SOCKET_PATH_MAX = 100       # sockaddr_un.sun_path is 108 bytes on Linux
START_WAIT_S = 10.0         # wall clock: how long a start may take before we give up
STOP_WAIT_S = 5.0


def _socket_path() -> Path:
    p = paths.SIM_STATE_DIR / "bench.sock"
    if len(str(p)) <= SOCKET_PATH_MAX:
        return p
    # a deep checkout: fall back to a private directory under /tmp
    d = Path(tempfile.gettempdir()) / f"simbench-{os.getuid()}"
    d.mkdir(mode=0o700, exist_ok=True)
    return d / "bench.sock"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def state() -> dict | None:
    try:
        st = json.loads(paths.SIM_STATE_FILE.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None
    return st if _alive(int(st.get("pid", 0))) else None


def stop(quiet: bool = False) -> bool:
    st = state()
    if st is None:
        paths.SIM_STATE_FILE.unlink(missing_ok=True)
        if not quiet:
            print("no bench running")
        return False
    pid = int(st["pid"])
    live_pid = int(st["live"]["pid"]) if st.get("live") else None
    if live_pid:
        _terminate(live_pid)            # the pacer first: it holds the bench's clock
    _terminate(pid)
    paths.SIM_STATE_FILE.unlink(missing_ok=True)
    if not quiet:
        print(f"bench stopped (pid {pid}" + (f", live pacer pid {live_pid})" if live_pid else ")"))
    return True


def _terminate(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGTERM)
    except ProcessLookupError:
        return
    deadline = time.monotonic() + STOP_WAIT_S
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    if _alive(pid):
        os.kill(pid, signal.SIGKILL)


def check_live_bus(interface: str, channel: str, bitrate: int | None = None) -> None:
    """Open and close the bus once, so that a wrong interface is a one-line error
    before anything is started."""
    from .mirror import open_bus
    kw = {"bitrate": bitrate} if bitrate else {}
    open_bus(interface, channel, purpose="bridge the bench to", **kw).shutdown()


def start(images: dict | None = None, quantum_cyc: int | None = None, pty: bool = True, *,
          live: bool = False, can_interface: str = "socketcan", can_channel: str = "vcan0",
          can_bitrate: int | None = None, time_scale: float = 1.0, step_ms: float | None = None,
          gdb: dict | None = None) -> dict:
    if live:
        time_scale = check_time_scale(time_scale)
        if step_ms is not None and not 0.05 <= step_ms <= 100:
            raise BenchError(f"step {step_ms!r} ms is out of range [0.05, 100]")
        check_live_bus(can_interface, can_channel, can_bitrate)
    if not paths.BENCH_BINARY.exists():
        raise BenchError(f"the bench is not built: {paths.BENCH_BINARY} is missing (run `make simbench`)")
    chosen = dict(paths.DEFAULT_IMAGES)
    chosen.update({k: Path(v) for k, v in (images or {}).items()})
    for chip, image in chosen.items():
        if not Path(image).exists():
            raise BenchError(f"{chip}: image not found: {image} (run `make firmware`)")
    # check first, replace after: the same bench, started on pipes for a moment, refuses
    # a wrong MCU, a file that is not an ELF or a quantum out of range with its own FATAL
    # line, and the running bench is left alone
    check_images(chosen, quantum_cyc)
    if state() is not None:
        stop(quiet=True)
        print("replaced the running bench")
    paths.SIM_STATE_DIR.mkdir(parents=True, exist_ok=True)
    sock = _socket_path()
    log = paths.SIM_STATE_DIR / "bench.log"
    argv = [str(paths.BENCH_BINARY), "--socket", str(sock), "--log", str(log)]
    for chip, image in chosen.items():
        argv += [f"--{chip.replace('_', '-')}", str(image)]
    if quantum_cyc is not None:
        argv += ["--quantum-cyc", str(quantum_cyc)]
    if pty:
        argv.append("--pty")
    argv += gdb_args(gdb)       # each such chip waits for avr-gdb at its reset vector
    log_start = log.stat().st_size if log.exists() else 0
    with open(log, "ab") as logf:
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=logf, stderr=logf,
                                start_new_session=True)
    deadline = time.monotonic() + START_WAIT_S
    info = None
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise BenchError("the bench did not start: " + _start_failure(log, log_start))
        if sock.exists():
            try:
                with Bench.attach(sock, keep_events=False) as b:
                    info = dict(b.info)
                    info["chips_detail"] = b.chips()
                    idle_rims(b)
                break
            except BenchError:
                pass
        time.sleep(0.05)
    if info is None:
        proc.kill()
        raise BenchError(f"the bench did not answer on {sock} within {START_WAIT_S:.0f} s")
    st = {"pid": proc.pid, "socket": str(sock), "log": str(log),
          "images": {k: str(v) for k, v in chosen.items()},
          "ptys": {c["chip"]: c.get("pty0") for c in info["chips_detail"] if c.get("pty0")},
          "gdb": parse_gdb_ports(str(info.get("gdb", ""))),
          "started": time.strftime("%Y-%m-%dT%H:%M:%S")}
    if live:
        try:
            st["live"] = _start_pacer(sock, can_interface, can_channel, can_bitrate, time_scale, step_ms)
        except BenchError:
            _terminate(proc.pid)
            raise
    paths.SIM_STATE_FILE.write_text(json.dumps(st, indent=2) + "\n")
    return st


def idle_rims(bench: Bench) -> None:
    """The idle bench's rims read plausible pressures: the scenario defaults, the seed's rim
    (2.2 bar tyre, 0.6 bar chamber, gauge), so that its self test and GW_RimStatus show a
    ready vehicle; a client (a scenario run) sets its own from then on."""
    from .cosim import ADC_CH_CHAMBER, ADC_CH_TYRE, adc_pin_mv
    from .scenario import SCHEMA
    rim = SCHEMA["rim"]
    for chip in paths.RIMS:
        bench.set_adc(chip, ADC_CH_TYRE, adc_pin_mv(rim["tyre_pressure_bar"].default))
        bench.set_adc(chip, ADC_CH_CHAMBER, adc_pin_mv(rim["chamber_pressure_bar"].default))


def check_images(images: dict, quantum_cyc: int | None) -> None:
    """Start the bench on pipes with these images and quantum, and stop it: a BenchError
    with the bench's own reason when it refuses them."""
    if quantum_cyc is not None and quantum_cyc < 1:
        raise BenchError(f"--quantum-cyc {quantum_cyc}: the quantum is a positive number of cycles "
                         "(1..1000000; default 256, docs/protocol.md)")
    Bench(images, quantum_cyc=quantum_cyc, keep_events=False).close()


def _start_failure(log: Path, offset: int) -> str:
    """The reason in the log written since offset: the bench's FATAL line, else the last lines."""
    import re
    with open(log, "rb") as f:
        f.seek(offset)
        lines = f.read().decode(errors="replace").strip().splitlines()
    for line in lines:
        m = re.search(r'FATAL msg=("(?:[^"\\]|\\.)*")', line)
        if m:
            return json.loads(m.group(1))
    return " | ".join(lines[-3:])


LIVE_STATS_FILE = paths.SIM_STATE_DIR / "live.json"
LIVE_LOG_FILE = paths.SIM_STATE_DIR / "live.log"


def _start_pacer(sock: Path, interface: str, channel: str, bitrate: int | None, time_scale: float,
                 step_ms: float | None) -> dict:
    LIVE_STATS_FILE.unlink(missing_ok=True)
    argv = [sys.executable, "-m", "harness", "live", "--socket", str(sock), "--can-interface", interface,
            "--can-channel", channel, "--time-scale", repr(time_scale), "--stats", str(LIVE_STATS_FILE)]
    if bitrate:
        argv += ["--can-bitrate", str(bitrate)]
    if step_ms:
        argv += ["--step-ms", repr(step_ms)]
    with open(LIVE_LOG_FILE, "ab") as logf:
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=logf, stderr=logf,
                                start_new_session=True, cwd=str(paths.ROOT))
    # Python starts slowly on an emulated CPU (the guest of make test-live)
    deadline = time.monotonic() + 6 * START_WAIT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            tail = LIVE_LOG_FILE.read_text(errors="replace").strip().splitlines()[-1:]
            raise BenchError("the live pacer did not start: " + " | ".join(tail))
        if read_stats(LIVE_STATS_FILE):
            break
        time.sleep(0.05)
    else:
        proc.kill()
        raise BenchError(f"the live pacer wrote no stats within {6 * START_WAIT_S:.0f} s")
    return {"pid": proc.pid, "interface": interface, "channel": channel, "bitrate": bitrate,
            "time_scale": time_scale, "stats": str(LIVE_STATS_FILE), "log": str(LIVE_LOG_FILE)}


def live_stats() -> dict | None:
    """The running live pacer's stats (LiveStats as a dict), or None."""
    st = state()
    return read_stats(st["live"]["stats"]) if st and st.get("live") else None


def describe(st: dict) -> str:
    lines = [f"bench running: pid {st['pid']}",
             f"  socket  {st['socket']}   (python: harness.bench.Bench.attach())",
             f"  log     {st['log']}",
             "  stop    make stop-sim"]
    lv = st.get("live")
    if lv:
        lines.insert(1, f"  live    paced at time scale {lv['time_scale']:g}, CAN bridged to "
                        f"{lv['interface']}:{lv['channel']} (pacer pid {lv['pid']}; lag in {lv['stats']},"
                        f" log {lv['log']})")
    else:
        lines.insert(1, "  virtual time: it advances only when a client runs it")
    for chip, pty in st.get("ptys", {}).items():
        lines.append(f"  {chip:<12} USART0 on {pty}")
    for chip, port in st.get("gdb", {}).items():
        lines.append(f"  {chip:<12} halted for avr-gdb on 127.0.0.1:{port}: "
                     f"{gdb_command_line(port, st['images'][chip])}")
    return "\n".join(lines)
