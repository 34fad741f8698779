"""The six-chip bench, driven from Python.

    from harness.bench import Bench
    with Bench() as bench:                 # starts simbench with the default images
        bench.run(seconds=0.1)             # advances virtual time
        bench.uart_lines("gateway")        # [(t_cyc, "gateway AT90CAN128 build ..."), ...]

A ``Bench`` starts its own simulator process and always stops it; ``Bench.attach()``
talks to the one ``make flash-sim`` started. Time is virtual: the bench advances
only inside ``run``; a 16 MHz cycle ("t_cyc") is its unit. The wire protocol is
described in docs/protocol.md.
"""
from __future__ import annotations

import fcntl
import json
import os
import re
import select
import socket
import subprocess
import tempfile
import time
from collections import deque
from pathlib import Path
from typing import Iterable, Mapping

from . import paths
from .ieee802154 import CHAIN_PSDU_RATE

F_CPU_HZ = 16_000_000
PIPE_BYTES = 1 << 20        # the bench's output pipe (Linux's unprivileged maximum by default)
# A pipelined client writes its queue after this many commands, without waiting
# (Pipeline._feed): ~8 KiB, a few ms of the bench's work on a soak's load
FEED_COMMANDS = 256

#: the kinds of event the bench emits (docs/protocol.md, the event tables)
EVENT_KINDS = ("uart", "pin", "pwm", "spi", "input", "warn", "crash", "halt", "power", "reset", "eeprom",
               "frame", "rx", "error", "state", "overload")
#: event sources that are not chips: the CAN bus and the air
BUS_SOURCES = ("can", "air")
#: I/O ports per MCU and their widths: AT90CAN128 datasheet 1.1 "Pin Configurations" (ports A-F,
#: PG4..PG0), ATmega128RFA1 datasheet 1.1 "Pin-out" (ports B, D-F, PG5..PG0)
MCU_PORTS = {"at90can128": {"A": 8, "B": 8, "C": 8, "D": 8, "E": 8, "F": 8, "G": 5},
             "atmega128rfa1": {"B": 8, "D": 8, "E": 8, "F": 8, "G": 6}}
CHIP_MCU = {"gateway": "at90can128"}          # the others: ATmega128RFA1


def chip_pins(chip: str) -> list[str]:
    """The pin names of chip's MCU, e.g. ['B0', ..., 'G5']."""
    ports = MCU_PORTS[CHIP_MCU.get(chip, "atmega128rfa1")]
    return [f"{port}{bit}" for port, width in ports.items() for bit in range(width)]


def check_kinds(kinds) -> set[str]:
    """The event kinds asked for, each one the bench emits (else a BenchError listing them)."""
    out = set(kinds)
    bad = sorted(out - set(EVENT_KINDS))
    if bad:
        raise BenchError(f"unknown event kind{'s' if len(bad) > 1 else ''} {', '.join(map(repr, bad))}: "
                         f"the bench emits {', '.join(EVENT_KINDS)}")
    return out


_FIELD = re.compile(r'(\w+)=("(?:[^"\\]|\\.)*"|\S+)')


class BenchError(RuntimeError):
    """The bench could not start or refused a command."""


class ChipError(BenchError):
    """A chip crashed, executed an invalid opcode, or halted for good."""

    def __init__(self, chip: str, status: str, message: str, t_cyc: int):
        self.chip, self.status, self.message, self.t_cyc = chip, status, message, t_cyc
        super().__init__(f"{chip}: {status} at t={t_cyc / F_CPU_HZ:.6f} s: {message}")


def _parse_ok(text: str) -> dict[str, object]:
    """An OK reply's fields: parse_fields, faster for the replies without a
    quoted or an empty value (every reply a campaign sends: seq=, t_cyc=)."""
    if '"' in text or "= " in text or text.endswith("="):
        return parse_fields(text)
    return dict(kv.split("=", 1) for kv in text.split() if "=" in kv)


def parse_fields(text: str) -> dict[str, object]:
    """``k=v k="quoted"`` -> dict; quoted values are JSON strings, bare ones stay text."""
    out: dict[str, object] = {}
    for key, value in _FIELD.findall(text):
        out[key] = json.loads(value) if value.startswith('"') else value
    return out


class Event:
    """One line of the bench's trace.

    ``fields`` is parsed from the line on first use: a run keeps every event
    (12 000 in a ccrs_50 run) and most are never looked into (cost only,
    docs/sweeps.md "Throughput"). A line with a quoted value is parsed at once,
    so a malformed one fails where it is read, as before. Equal and hashed by
    (t_cyc, chip, kind, line), immutable like the frozen dataclass it was."""

    __slots__ = ("t_cyc", "chip", "kind", "_fields", "line", "_rest")

    def __init__(self, t_cyc: int, chip: str, kind: str, fields: dict | None = None, line: str = "",
                 _rest: str | None = None):
        set_ = object.__setattr__
        set_(self, "t_cyc", t_cyc)
        set_(self, "chip", chip)
        set_(self, "kind", kind)
        set_(self, "_fields", fields)
        set_(self, "line", line)
        set_(self, "_rest", _rest)

    @property
    def fields(self) -> dict:
        f = self._fields
        if f is None:
            f = parse_fields(self._rest or "")
            object.__setattr__(self, "_fields", f)
        return f

    def __setattr__(self, name, value):
        raise AttributeError(f"Event is immutable: cannot set {name!r}")

    def __eq__(self, other):
        if other.__class__ is not self.__class__:
            return NotImplemented
        return (self.t_cyc, self.chip, self.kind, self.line) == (other.t_cyc, other.chip, other.kind, other.line)

    def __hash__(self):
        return hash((self.t_cyc, self.chip, self.kind, self.line))

    def __repr__(self):
        return f"Event(t_cyc={self.t_cyc!r}, chip={self.chip!r}, kind={self.kind!r}, fields={self.fields!r})"

    def __reduce__(self):
        return (Event, (self.t_cyc, self.chip, self.kind, self.fields, self.line))

    @property
    def t_s(self) -> float:
        return self.t_cyc / F_CPU_HZ

    @classmethod
    def parse(cls, line: str) -> "Event":
        # "E <t_cyc> <chip> <kind> <fields>"
        parts = line.split(" ", 4)
        if len(parts) < 4 or parts[0] != "E":
            raise BenchError(f"malformed event line from the bench: {line!r}")
        rest = parts[4] if len(parts) == 5 else ""
        if '"' in rest:
            return cls(int(parts[1]), parts[2], parts[3], parse_fields(rest), line)
        return cls(int(parts[1]), parts[2], parts[3], None, line, rest)


def gdb_args(gdb: Mapping[str, int] | None) -> list[str]:
    """simbench's --gdb options for {chip: port} (port 0: any free one); a chip
    that does not exist or a port out of range is a BenchError."""
    out = []
    for chip, port in (gdb or {}).items():
        if chip not in paths.CHIPS:
            raise BenchError(f"gdb: unknown chip {chip!r}: chips are {', '.join(paths.CHIPS)}")
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise BenchError(f"gdb: {chip}'s port {port!r} is not a TCP port (0..65535, 0: any free one)")
        out += ["--gdb", f"{chip}={port}"]
    return out


GDB_BASE_PORT = 1234       # simavr's and avr-gdb's habit; chip i of the board gets 1234 + i


def parse_gdb_option(values: Iterable[str]) -> dict[str, int]:
    """--gdb CHIP[=PORT] (repeated, or comma-separated) -> {chip: port}; without a
    port, 1234 + the chip's place in the board (gateway 1234 ... rim_rr 1239)."""
    out: dict[str, int] = {}
    for value in values or []:
        for item in filter(None, str(value).split(",")):
            chip, sep, port = item.partition("=")
            if chip not in paths.CHIPS:
                raise BenchError(f"--gdb {item}: unknown chip {chip!r}: chips are {', '.join(paths.CHIPS)}")
            if sep and not port.isdigit():
                raise BenchError(f"--gdb {item}: the port is a number 0..65535 (0: any free one)")
            out[chip] = int(port) if sep else GDB_BASE_PORT + paths.CHIPS.index(chip)
    return out


def parse_gdb_ports(text: str) -> dict[str, int]:
    """hello's gdb=rim_fl:1234,gateway:1235 -> {chip: port}"""
    out = {}
    for item in filter(None, text.split(",")):
        chip, _, port = item.partition(":")
        out[chip] = int(port)
    return out


def gdb_command_line(port: int, image: str | os.PathLike = "") -> str:
    return f"avr-gdb -ex 'target remote :{port}' {image}".rstrip()


def seconds_to_cycles(seconds: float) -> int:
    return round(seconds * F_CPU_HZ)


def run_cycles(seconds: float | None, cycles: int | None, stop: str | None) -> int:
    """A run's length in cycles, from seconds or cycles (one of them), its stop checked."""
    if (seconds is None) == (cycles is None):
        raise ValueError("give either seconds or cycles")
    if stop not in (None, "can"):
        raise ValueError("stop: None or 'can'")
    n = cycles if cycles is not None else seconds_to_cycles(seconds)
    if n < 0:
        raise ValueError("time does not run backwards")
    return n


class _Channel:
    """Line I/O on file descriptors: a child's pipes or a Unix socket."""

    def __init__(self, rfd: int, wfd: int, closer=None):
        self._rfd, self._wfd, self._closer = rfd, wfd, closer
        self._lines: deque[bytes] = deque()     # complete lines read ahead
        self._partial = b""                     # the start of the next line

    def send(self, line: str) -> None:
        data = (line + "\n").encode()
        while data:
            n = os.write(self._wfd, data)
            data = data[n:]

    def _take(self, chunk: bytes) -> None:
        parts = (self._partial + chunk).split(b"\n")
        self._partial = parts.pop()
        self._lines.extend(parts)

    def fill(self) -> bool:
        """One read of what the other side wrote (blocks until there is some);
        False at end of stream."""
        chunk = os.read(self._rfd, 1 << 16)
        if not chunk:
            return False
        self._take(chunk)
        return True

    def readline(self, timeout: float | None = None) -> str | None:
        """The next line; None at end of stream; "" when timeout (wall seconds) passed."""
        while not self._lines:
            if timeout is not None:
                ready, _, _ = select.select([self._rfd], [], [], timeout)
                if not ready:
                    return ""
            if not self.fill():
                return None
        return self._lines.popleft().decode("ascii", "replace")

    def take_line(self) -> str | None:
        """A line already read ahead, or None (never reads)."""
        return self._lines.popleft().decode("ascii", "replace") if self._lines else None

    def pending(self) -> bool:
        return bool(self._lines)

    def close(self) -> None:
        if self._closer:
            self._closer()


class _Pending:
    """A command sent, its reply being read (Bench._consume)."""

    __slots__ = ("line", "on_event", "raw_event", "infos", "cut", "fields", "error")

    def __init__(self, line: str, on_event=None, raw_event=None):
        self.line, self.on_event, self.raw_event = line, on_event, raw_event
        self.infos: list = []
        self.cut: str | None = None
        self.fields: dict | None = None
        self.error: BenchError | None = None


class Reply:
    """The reply to a pipelined command, known once it was read (send(), wait(), flush()):
    ``fields`` (the OK's or ERR's key=value), ``error`` (the BenchError or
    ChipError of an ERR, else None), ``events`` (its events, parsed, when the
    bench keeps or dispatches events) and ``value`` (the command's result as the
    plain method returns it: a seq for can_send, the events for run)."""

    __slots__ = ("_p", "_events", "_kind")

    def __init__(self, pending: _Pending, kind: str):
        self._p, self._kind = pending, kind
        self._events: list[Event] = []

    @property
    def done(self) -> bool:
        return self._p.fields is not None

    @property
    def fields(self) -> dict:
        if self._p.fields is None:
            raise BenchError(f"{self._p.line.split()[0]!r}: its reply was not read yet (Pipeline.wait or flush)")
        return self._p.fields

    @property
    def error(self) -> BenchError | None:
        return self._p.error

    @property
    def events(self) -> list[Event]:
        return self._events

    @property
    def value(self):
        if self.error is not None:
            raise self.error
        if self._kind == "seq":
            return int(self.fields["seq"])
        if self._kind == "events":
            return self._events
        return self.fields


class Pipeline:
    """Bench commands written ahead of their replies (``Bench.pipeline()``), a
    sliding window: each method queues a command and returns its ``Reply``;
    ``send()`` writes the queue and reads the replies that have come, waiting
    only while ``window`` or more commands are unanswered, so the caller builds
    the next commands while the bench executes these; ``wait(reply)`` reads up to
    that reply; ``flush()`` (also at the end of a ``with`` block) reads every
    reply. The replies are matched to the commands in order (the bench executes
    them in arrival order), and the bench's state (t_cyc, last_stop, events,
    listeners) is updated as by the plain methods. An ERR does not stop the
    stream (the bench has executed the commands after it already): flush()
    raises the first error once every reply is read. ``window=1`` is the plain
    client: each reply read before the next command is written."""

    def __init__(self, bench: "Bench", *, window: int = 512, raw_event=None):
        if window < 1:
            raise ValueError("window: at least one command")
        self.bench = bench
        self.window = window
        self.raw_event = raw_event
        self._queue: list[tuple[_Pending, Reply]] = []
        self._inflight: deque[_Pending] = deque()     # written, reply not read yet
        self._out = b""                                # written to the bench: not yet taken
        self._error: BenchError | None = None          # the first ERR not raised yet
        self.commands = 0           # commands answered so far
        self.batches = 0            # writes of a queue (send() with commands queued)
        self.wait_s = 0.0           # wall s spent waiting for the bench (its replies, or room in its pipe)

    def command(self, line: str, *, kind: str = "fields", on_event=None) -> Reply:
        reply_ref: list[Reply] = []
        collect = None
        if (kind == "events" and self.bench.keep_events) or on_event is not None:
            def collect(ev: Event) -> None:
                reply_ref[0]._events.append(ev)
                if on_event:
                    on_event(ev)
        p = _Pending(line, collect, self.raw_event)
        reply = Reply(p, kind)
        reply_ref.append(reply)
        self._queue.append((p, reply))
        if len(self._queue) >= min(self.window, FEED_COMMANDS):
            if len(self._inflight) + len(self._queue) >= self.window:
                self.send()                         # waits while window or more are unanswered
            else:
                self._feed()
        return reply

    def _feed(self) -> None:
        """Write the queue as far as the bench's input pipe takes it and read
        the lines that have come, never waiting: the bench gets work while the
        caller builds the rest of a window, and its output is read before it
        fills the pipe (a bench blocked on a full pipe, or with nothing to
        read, stands still; issue 13 point 10)."""
        if self.bench._pipeline not in (None, self):
            self.send()                             # another pipeline's replies come first
            return
        self.bench._pipeline = self
        self._take_queue()
        self.bench._pump(self, None, block=False)

    def _take_queue(self) -> None:
        self._out += "".join(p.line + "\n" for p, _ in self._queue).encode()
        self._inflight.extend(p for p, _ in self._queue)
        self._queue = []

    @property
    def in_flight(self) -> int:
        """Commands written whose replies were not read yet."""
        return len(self._inflight)

    def send(self) -> None:
        """Write what is queued and read the replies that have come; waits only
        while ``window`` or more commands are unanswered."""
        if self._queue:
            if self.bench._pipeline not in (None, self):
                self.bench._drain_pipeline()      # another pipeline's replies come first
            self.bench._pipeline = self
            self._take_queue()
            self.batches += 1
        if self._inflight:
            self.bench._pump(self, lambda: len(self._inflight) < self.window, block=True)
            self.bench._pump(self, None, block=False)

    def discard(self) -> int:
        """Drop the commands queued and not written yet (a caller that stops
        early); returns how many. Their replies never come."""
        n, self._queue = len(self._queue), []
        return n

    def wait(self, reply: Reply) -> None:
        """Read the replies up to and including reply's (none after it)."""
        self.send()
        if not reply.done:
            self.bench._pump(self, lambda: reply.done, block=True)

    def flush(self) -> list[Reply]:
        """Send what is queued, read every reply; raises the first error of the
        commands since the last flush (after reading every reply). Returns the
        replies that were queued."""
        replies = [r for _, r in self._queue]
        self.send()
        if self._inflight:
            self.bench._pump(self, lambda: not self._inflight, block=True)
        if self.bench._pipeline is self:
            self.bench._pipeline = None
        err, self._error = self._error, None
        if err is not None:
            raise err
        return replies

    def _answered(self, p: _Pending) -> None:
        """p's reply was read (Bench._pump)."""
        self.commands += 1
        if p.error is not None:
            if self._error is None:
                self._error = p.error
        elif p.line.startswith("run"):
            self.bench.last_stop = p.fields.get("stopped", "time")
            self.bench.last_gdb_paused_s = float(p.fields.get("gdb_paused_s", 0.0))

    # the Bench methods that a campaign pipelines, with the same arguments

    def run(self, seconds: float | None = None, *, cycles: int | None = None, stop: str | None = None,
            on_event=None) -> Reply:
        n = run_cycles(seconds, cycles, stop)
        return self.command(f"run {n}" + (f" stop={stop}" if stop else ""), kind="events", on_event=on_event)

    def run_until(self, *, t_cyc: int, on_event=None) -> Reply:
        return self.command(f"run_until {int(t_cyc)}", kind="events", on_event=on_event)

    def can_send(self, arbitration_id: int, data: bytes = b"", *, extended: bool = False,
                 remote: bool = False, dlc: int | None = None, node: str = "harness") -> Reply:
        return self.command(can_tx_line(arbitration_id, data, extended=extended, remote=remote,
                                        dlc=dlc, node=node), kind="seq")

    def can_inject(self, what: str, value=None, *, node: str | None = None) -> Reply:
        return self.command(can_inject_line(what, value, node=node))

    def air_send(self, psdu: bytes, channel: int, *, src: str = "transmitter",
                 rate: int = CHAIN_PSDU_RATE) -> Reply:
        return self.command(f"air_tx {channel} {bytes(psdu).hex()} src={src} rate={rate}")

    def power_cut(self, chip: str, off_s: float = 0.001) -> Reply:
        return self.command(f"power_cut {chip} {max(1, seconds_to_cycles(off_s))}")

    def reset(self, chip: str) -> Reply:
        return self.command(f"reset {chip}")

    def __enter__(self) -> "Pipeline":
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is None:
            self.flush()


def can_tx_line(arbitration_id: int, data: bytes = b"", *, extended: bool = False, remote: bool = False,
                dlc: int | None = None, node: str = "harness") -> str:
    """The can_tx command of docs/protocol.md."""
    flags = ("x" if extended else "") + ("r" if remote else "")
    line = f"can_tx {arbitration_id:x} {flags or '-'} {bytes(data).hex() or '-'} node={node}"
    if dlc is not None:
        line += f" dlc={dlc}"
    return line


def can_inject_line(what: str, value=None, *, node: str | None = None) -> str:
    arg = what if value is None else (
        f"{what}={value:x}" if what == "babble" and isinstance(value, int) else f"{what}={value}")
    return f"can_inject {arg}" + (f" node={node}" if node else "")


class Bench:
    """A running bench: advance virtual time, set inputs, collect events.

    ``images`` maps chip names to ELF files; chips not named get the project's
    default images (``make firmware``). Use as a context manager.
    """

    def __init__(
        self,
        images: Mapping[str, str | os.PathLike] | None = None,
        *,
        quantum_cyc: int | None = None,
        pty: bool = False,
        binary: str | os.PathLike | None = None,
        extra_args: Iterable[str] = (),
        keep_events: bool = True,
        gdb: Mapping[str, int] | None = None,
    ):
        chosen = dict(paths.DEFAULT_IMAGES)
        for chip, image in (images or {}).items():
            if chip not in chosen:
                raise BenchError(f"unknown chip {chip!r}: chips are {', '.join(paths.CHIPS)}")
            chosen[chip] = Path(image)
        self.images = chosen
        binary = Path(binary or paths.BENCH_BINARY)
        if not binary.exists():
            raise BenchError(f"the bench is not built: {binary} is missing (run `make simbench`)")
        argv = [str(binary)]
        for chip, image in chosen.items():
            argv += [f"--{chip.replace('_', '-')}", str(image)]
        if quantum_cyc is not None:
            argv += ["--quantum-cyc", str(quantum_cyc)]
        if pty:
            argv.append("--pty")
        argv += gdb_args(gdb)
        argv += list(extra_args)
        # HARNESS_COVERAGE_DIR: the bench writes its coverage bitmaps when it ends,
        # and close() ORs them into that directory per image (docs/coverage.md)
        self._coverage_dump = None
        cov_dir = os.environ.get("HARNESS_COVERAGE_DIR")
        if cov_dir and "--no-coverage" not in argv:
            dumps = Path(cov_dir) / ".dumps"
            dumps.mkdir(parents=True, exist_ok=True)
            fd, name = tempfile.mkstemp(dir=dumps, prefix=f"{os.getpid()}-", suffix=".dump")
            os.close(fd)
            self._coverage_dump = Path(name)
            argv += ["--coverage-out", name]
        # The bench's stderr (its log) goes to a file, never to a pipe: a pipe that
        # nobody reads during the runs fills at 64 KiB and then blocks the bench
        # (issue 13 point 8: a campaign's resets hung it that way). Its own process
        # group: a Ctrl-C in the terminal reaches Python only, which then closes the
        # bench in order (the bench ends at the end of its stdin in any case).
        self._stderr = tempfile.TemporaryFile(prefix="simbench-", suffix=".log")
        self._proc = subprocess.Popen(
            argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._stderr, process_group=0
        )
        self._chan = _Channel(self._proc.stdout.fileno(), self._proc.stdin.fileno(), self._close_pipes)
        # room for the bench to run ahead while a pipelined client builds its next
        # batch (a soak batch's events are ~40 KiB; the default pipe holds 64 KiB)
        # and for the commands a pipelined client writes ahead (a window of a soak is
        # ~120 KiB; the default pipe would hold about half of it)
        for pipe in (self._proc.stdout, self._proc.stdin):
            try:
                fcntl.fcntl(pipe.fileno(), fcntl.F_SETPIPE_SZ, PIPE_BYTES)
            except (OSError, AttributeError):
                pass                # not Linux, or above /proc/sys/fs/pipe-max-size: the default
        self._init_common(keep_events)
        first = self._chan.readline()
        if first is None or not first.startswith("READY"):
            self._proc.wait()
            err = self.stderr_text()
            msg = first or err
            m = re.search(r'FATAL msg=("(?:[^"\\]|\\.)*")', msg or "")
            raise BenchError(json.loads(m.group(1)) if m else f"the bench did not start: {msg.strip()}")
        self.info = parse_fields(first[len("READY "):])

    @property
    def gdb_ports(self) -> dict[str, int]:
        """{chip: TCP port} of the chips with a gdb server (127.0.0.1)."""
        return parse_gdb_ports(str(self.info.get("gdb", "")))

    def gdb_command(self, chip: str) -> str:
        """The avr-gdb line to type for chip's server (docs/debugging.md)."""
        ports = self.gdb_ports
        if chip not in ports:
            raise BenchError(f"{chip} has no gdb server on this bench (Bench(gdb={{{chip!r}: 0}}))")
        image = self.images.get(chip, "") if hasattr(self, "images") else ""
        return gdb_command_line(ports[chip], image)

    def gdb_attach(self, chip: str, port: int = 0) -> int:
        """Start a gdb server for chip on the running bench (it does not halt the
        chip); returns its port."""
        port = int(self.command(f"gdb {chip} {int(port)}")["port"])
        ports = self.gdb_ports
        ports[chip] = port
        self.info["gdb"] = ",".join(f"{c}:{p}" for c, p in ports.items())
        return port

    @classmethod
    def attach(cls, socket_path: str | os.PathLike | None = None, keep_events: bool = True) -> "Bench":
        """Talk to the bench that ``make flash-sim`` started (or the one at socket_path)."""
        if socket_path is None:
            try:
                state = json.loads(paths.SIM_STATE_FILE.read_text())
            except FileNotFoundError:
                raise BenchError("no bench is running: start one with `make flash-sim`") from None
            socket_path = state["socket"]
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            sock.connect(str(socket_path))
        except OSError as exc:
            raise BenchError(f"cannot reach the bench at {socket_path}: {exc.strerror}") from None
        self = cls.__new__(cls)
        self._proc = None
        self._stderr = None
        self._sock = sock
        self._chan = _Channel(sock.fileno(), sock.fileno(), sock.close)
        self._init_common(keep_events)
        self.info = self.command("hello")
        return self

    def _close_pipes(self) -> None:
        for f in (self._proc.stdin, self._proc.stdout):
            try:
                f.close()
            except OSError:
                pass

    def _init_common(self, keep_events: bool) -> None:
        self.events: list[Event] = []
        self.keep_events = keep_events
        self.t_cyc = 0
        self.last_stop = "time"
        self.last_gdb_paused_s = 0.0
        self._closed = False
        self._listeners: list = []
        self._pipeline: Pipeline | None = None      # the one with commands in flight

    def add_listener(self, fn) -> None:
        """Call fn(event) for every event from now on, whoever runs the bench
        (the python-can interface and bus loggers hook in here)."""
        self._listeners.append(fn)

    def remove_listener(self, fn) -> None:
        if fn in self._listeners:
            self._listeners.remove(fn)

    # -- protocol -------------------------------------------------------------

    def command(self, line: str, on_event=None) -> dict:
        """Send one command; events before the reply are collected (and passed to
        on_event). Returns the reply's fields; raises BenchError/ChipError on ERR."""
        if self._closed:
            raise BenchError("the bench is closed")
        if self._pipeline is not None:
            self._drain_pipeline()
        self._chan.send(line)
        pending = _Pending(line, on_event)
        while not self._consume(pending, self._chan.readline()):
            pass
        if pending.error is not None:
            raise pending.error
        return pending.fields

    #: a batch of commands() above this many bytes goes one by one (a batch is written
    #: whole before its replies are read: it must fit the bench's input pipe)
    BATCH_MAX_BYTES = 16 << 10

    def commands(self, lines: list[str], on_event=None) -> list[dict]:
        """Several commands in one write, their replies then read in order, each as
        command() reads it (the bench executes them in arrival order: the trace and
        the times are those of the same commands one by one); the first ERR is raised
        once every reply is read. Fewer system calls than a command at a time and
        than a Pipeline for a few short commands (a co-simulation step: its frames,
        ADC values and run; cost only)."""
        if self._closed:
            raise BenchError("the bench is closed")
        if sum(len(x) + 1 for x in lines) > self.BATCH_MAX_BYTES:
            return [self.command(x, on_event) for x in lines]
        if self._pipeline is not None:
            self._drain_pipeline()
        self._chan.send("\n".join(lines))
        out, error = [], None
        for line in lines:
            pending = _Pending(line, on_event)
            while not self._consume(pending, self._chan.readline()):
                pass
            if pending.error is not None and error is None:
                error = pending.error
            elif line.startswith("run"):
                self.last_stop = pending.fields.get("stopped", "time")
                self.last_gdb_paused_s = float(pending.fields.get("gdb_paused_s", 0.0))
            out.append(pending.fields)
        if error is not None:
            raise error
        return out

    def _drain_pipeline(self) -> None:
        """A pipeline's commands go out and are answered before the next command
        of another client path (the stream stays in step); its first error waits
        for its own flush()."""
        pipe = self._pipeline
        pipe.send()
        if pipe._inflight:
            self._pump(pipe, lambda: not pipe._inflight, block=True)
        self._pipeline = None

    def _consume(self, p: "_Pending", reply: str | None) -> bool:
        """One line from the bench towards the reply of command p: True once the
        reply is complete (p.fields, or p.error for an ERR of that command);
        raises BenchError when the bench ended or broke the protocol."""
        line = p.line
        if reply is None:
            raise BenchError(f"the bench exited during {line.split()[0]!r}{self._stderr_tail()}")
        if reply.startswith("ERR stalled=") or (p.cut and reply.startswith("ERR")):
            # the watchdog's report (simbench/watchdog.c): the bench ends
            raise BenchError(str(parse_fields(reply[3:]).get("msg", reply)))
        if p.cut:
            raise BenchError(f"malformed line from the bench: {p.cut!r}")
        if reply.startswith("E "):
            if p.raw_event is not None:
                p.raw_event(reply)
            if self.keep_events or self._listeners or p.on_event:
                try:
                    ev = self._dispatch(reply)
                except BenchError:
                    p.cut = reply     # a line the watchdog's report may have cut short
                    return False
                if p.on_event:
                    p.on_event(ev)
            return False
        if reply == "":
            return False        # the end of a line cut short by the watchdog's report
        if reply.startswith("I "):
            p.infos.append(parse_fields(reply[2:]))
            return False
        if reply.startswith("OK"):
            fields = _parse_ok(reply[2:])
            if p.infos:
                fields["items"] = p.infos
            if "t_cyc" in fields and line.startswith("run"):
                self.t_cyc = int(fields["t_cyc"])
            p.fields = fields
            return True
        if reply.startswith("ERR"):
            fields = parse_fields(reply[3:])
            p.fields = fields
            if "chip" in fields:
                self.t_cyc = int(fields.get("t_cyc", self.t_cyc))
                p.error = ChipError(fields["chip"], fields.get("status", "crash"),
                                    fields.get("msg", ""), self.t_cyc)
            else:
                p.error = BenchError(str(fields.get("msg", reply)))
            return True
        raise BenchError(f"unexpected line from the bench: {reply!r}")

    def pipeline(self, *, raw_event=None, window: int = 512) -> "Pipeline":
        """A batched client on this bench: commands are queued and written in
        batches, several before their replies are read, and the replies are
        matched to them in order (the bench executes commands in arrival order,
        so the trace and the virtual times are those of the same commands sent
        one by one). ``raw_event(line)``, when given, gets every event line
        unparsed (the fast path of a long campaign: with ``keep_events=False``
        and no listeners nothing is parsed). See ``Pipeline``."""
        return Pipeline(self, raw_event=raw_event, window=window)

    def _pump(self, pipe: "Pipeline", until, *, block: bool) -> None:
        """Write pipe's unwritten commands as the bench takes them and read its
        lines, matching the replies to pipe's commands in flight, in order:
        until until() holds (checked after each reply; lines after it stay read
        ahead, unconsumed), or with block=False until nothing is ready. The
        writes are non-blocking and interleaved with the reads: the bench blocks
        while its replies go unread, so writing everything first could fill both
        pipes (a deadlock)."""
        if self._closed:
            raise BenchError("the bench is closed")
        chan = self._chan
        inflight = pipe._inflight
        os.set_blocking(chan._wfd, False)
        try:
            while True:
                while inflight:
                    reply = chan.take_line()
                    if reply is None:
                        break
                    p = inflight[0]
                    if self._consume(p, reply):
                        inflight.popleft()
                        pipe._answered(p)
                        if until is not None and until():
                            return
                if until is not None and until():
                    return
                if not inflight and not pipe._out:
                    return
                timeout = None if block else 0
                w0 = time.monotonic() if block else 0.0
                readable, writable, _ = select.select([chan._rfd] if inflight else [],
                                                      [chan._wfd] if pipe._out else [], [], timeout)
                if block:
                    pipe.wait_s += time.monotonic() - w0
                if writable:
                    try:
                        n = os.write(chan._wfd, pipe._out[:1 << 16])
                    except BlockingIOError:
                        n = 0
                    pipe._out = pipe._out[n:]
                if readable and not chan.fill():
                    self._consume(inflight[0], None)        # raises: the bench ended
                if not block and not readable and not writable:
                    return
        finally:
            os.set_blocking(chan._wfd, True)

    def _dispatch(self, line: str) -> Event:
        ev = Event.parse(line)
        if self.keep_events:
            self.events.append(ev)
        for fn in self._listeners:
            fn(ev)
        return ev

    def poll(self, timeout_s: float) -> list[Event]:
        """Events that other clients' runs produced (a client attached to the
        bench of `make flash-sim` that does not own the clock): waits at most
        timeout_s wall seconds for the first, then takes what has arrived."""
        if self._pipeline is not None:
            self._drain_pipeline()
        out: list[Event] = []
        line = self._chan.readline(timeout_s)
        while line:
            if line.startswith("E "):
                out.append(self._dispatch(line))
                self.t_cyc = max(self.t_cyc, out[-1].t_cyc)
            line = self._chan.readline(0)
        if line is None:
            raise BenchError("the bench closed the connection")
        return out

    # -- the clock: who may run the bench -----------------------------------------

    def clock(self) -> dict:
        """{'owner': 'none' or a client number, 'you': this client's number}"""
        return self.command("clock")

    def own_clock(self) -> None:
        """Only this client runs the bench until it releases the clock or leaves."""
        self.command("clock own")

    def release_clock(self) -> None:
        self.command("clock release")

    def process_cpu_s(self) -> float | None:
        """CPU seconds (user + system) the bench's process has used so far (Linux
        /proc); None for an attached bench or where it cannot be read."""
        if self._proc is None:
            return None
        try:
            with open(f"/proc/{self._proc.pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            return None
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    @property
    def attached(self) -> bool:
        return self._proc is None

    def stderr_text(self) -> str:
        """What the bench this object started wrote on its stderr so far (its log:
        simavr's messages up to --log-level); "" for an attached bench."""
        if self._stderr is None:
            return ""
        try:
            fd = self._stderr.fileno()
            return os.pread(fd, os.fstat(fd).st_size, 0).decode(errors="replace")
        except (ValueError, OSError):
            return ""

    def _stderr_tail(self) -> str:
        if self._proc is None:
            return ""
        try:
            self._proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            return ""
        tail = self.stderr_text().strip().splitlines()[-5:]
        return (": " + " | ".join(tail)) if tail else ""

    # -- time -----------------------------------------------------------------

    @property
    def t_s(self) -> float:
        return self.t_cyc / F_CPU_HZ

    def run(self, seconds: float | None = None, *, cycles: int | None = None, on_event=None,
            stop: str | None = None) -> list[Event]:
        """Advance virtual time by seconds or cycles; returns the new events.

        ``stop="can"`` ends the run early, at the end of the quantum in which the
        first CAN ``frame`` event was emitted; ``self.last_stop`` says "can" or
        "time" afterwards."""
        n = run_cycles(seconds, cycles, stop)
        new: list[Event] = []

        def collect(ev: Event) -> None:
            new.append(ev)
            if on_event:
                on_event(ev)

        reply = self.command(f"run {n}" + (f" stop={stop}" if stop else ""), collect)
        self.last_stop = reply.get("stopped", "time")
        # wall seconds the run waited while a chip was halted in avr-gdb
        self.last_gdb_paused_s = float(reply.get("gdb_paused_s", 0.0))
        return new

    def run_until(self, t_s: float | None = None, *, t_cyc: int | None = None, on_event=None) -> list[Event]:
        target = t_cyc if t_cyc is not None else seconds_to_cycles(t_s)
        return self.run(cycles=max(0, target - self.t_cyc), on_event=on_event)

    def run_until_uart(self, chip: str, pattern: str, *, within_s: float, step_s: float = 0.001,
                       port: int = 0) -> Event:
        """Run until chip prints a line matching the regex pattern, at most within_s virtual seconds."""
        rx = re.compile(pattern)
        deadline = self.t_cyc + seconds_to_cycles(within_s)
        seen = len(self.events)
        while True:
            for ev in self.events[seen:]:
                if (ev.kind == "uart" and ev.chip == chip and int(ev.fields.get("port", 0)) == port
                        and rx.search(str(ev.fields.get("text", "")))):
                    return ev
            seen = len(self.events)
            if self.t_cyc >= deadline:
                raise BenchError(f"{chip} printed no line matching {pattern!r} within {within_s} s")
            self.run(cycles=min(seconds_to_cycles(step_s), deadline - self.t_cyc))

    # -- inputs ---------------------------------------------------------------

    def set_pin(self, chip: str, pin: str, level: int) -> None:
        self.command(f"pin {chip} {pin} {1 if level else 0}")

    def set_adc(self, chip: str, channel: int, millivolts: int) -> None:
        self.command(f"adc {chip} {channel} {int(millivolts)}")

    def uart_send(self, chip: str, data: bytes, port: int = 0) -> None:
        self.command(f"uart {chip} {port} {data.hex()}")

    # -- CAN bus (docs/protocol.md, docs/can.md) -----------------------------------

    def can_send(self, arbitration_id: int, data: bytes = b"", *, extended: bool = False,
                 remote: bool = False, dlc: int | None = None, node: str = "harness") -> int:
        """Queue a frame from harness node ``node`` (FIFO per node); returns its seq."""
        return int(self.command(can_tx_line(arbitration_id, data, extended=extended, remote=remote,
                                            dlc=dlc, node=node))["seq"])

    def can_config(self, **kw) -> dict:
        """can_cfg: bitrate=, harness_ack=, load=, load_id=, seed=; returns the settings."""
        parts = []
        for key, value in kw.items():
            if isinstance(value, bool):
                value = int(value)
            if key == "load_id":
                value = f"0x{int(value):x}"
            parts.append(f"{key}={value}")
        return self.command(" ".join(["can_cfg", *parts]))

    def can_inject(self, what: str, value=None, *, node: str | None = None) -> None:
        """can_inject error_frame | bit_errors=n node=gateway | babble=<id>|off | bus_off."""
        self.command(can_inject_line(what, value, node=node))

    def can_status(self, node: str | None = None) -> dict:
        """Bus counters, or one node's fault-confinement state (state, tec, rec, pending)."""
        return self.command("can_status" + (f" node={node}" if node else ""))

    def can_frames(self) -> list[Event]:
        """The CAN ``frame`` events so far (ids, data, src, t0 = SOF, stamped at the end of EOF)."""
        return [e for e in self.events if e.chip == "can" and e.kind == "frame"]

    def subscribe(self, *kinds: str) -> None:
        self.command("sub " + (",".join(kinds) if kinds else "none"))

    # -- the air, power cuts, resets (docs/protocol.md "The air") --------------------

    def air_config(self, **kw) -> dict:
        """air_cfg: seed=, loss=, ber=, jam_ch=, jam_duty=; returns the settings."""
        return self.command(" ".join(["air_cfg", *(f"{k}={v}" for k, v in kw.items())]))

    def air_link(self, src: str, dst: str, **kw) -> dict:
        """air_link <src> <dst>: loss=<0..1>, rssi_dbm=<x> for frames from src heard at dst."""
        return self.command(" ".join(["air_link", src, dst, *(f"{k}={v}" for k, v in kw.items())]))

    def power_cut(self, chip: str, off_s: float = 0.001) -> dict:
        """Cut the chip's power now; it comes back with a power-on reset after off_s."""
        return self.command(f"power_cut {chip} {max(1, seconds_to_cycles(off_s))}")

    def reset(self, chip: str) -> dict:
        """External reset (RESET pin) of the chip, now."""
        return self.command(f"reset {chip}")

    def air_send(self, psdu: bytes, channel: int, *, src: str = "transmitter",
                 rate: int = CHAIN_PSDU_RATE) -> dict:
        """A frame from a radio that is not one of the chips (an attacker, a replay),
        standing where ``src`` stands; ``psdu`` includes the FCS. On the air 16 us from now,
        its PSDU at ``rate`` (TRX_CTRL_2.OQPSK_DATA_RATE: the chain's 1000 kb/s unless told;
        0 = IEEE 802.15.4's 250 kb/s)."""
        return self.command(f"air_tx {channel} {bytes(psdu).hex()} src={src} rate={rate}")

    def air_frames(self) -> list[Event]:
        """The frames that went over the air (``air frame`` events), in time order."""
        return [e for e in self.events if e.chip == "air" and e.kind == "frame"]

    def stats(self) -> dict:
        return self.command("stats")

    def chips(self) -> list[dict]:
        return self.command("chips").get("items", [])

    @property
    def chip_names(self) -> tuple[str, ...]:
        chips = self.info.get("chips") if isinstance(getattr(self, "info", None), dict) else None
        return tuple(str(chips).split(",")) if chips else tuple(getattr(self, "images", paths.CHIPS))

    def _check_chip(self, chip: str, *, sources: bool = False) -> None:
        valid = self.chip_names + (BUS_SOURCES if sources else ())
        if chip not in valid:
            raise BenchError(f"unknown chip {chip!r}: {'sources' if sources else 'chips'} are {', '.join(valid)}")

    def _check_pin(self, chip: str, pin: str) -> str:
        """'B5', 'PB5' or 'pb5' -> 'B5', a pin of chip's MCU (else a BenchError listing them)."""
        self._check_chip(chip)
        p = pin[1:] if len(pin) == 3 and pin[0] in "Pp" else pin
        p = p.upper()
        valid = chip_pins(chip)
        if p not in valid:
            ports = MCU_PORTS[CHIP_MCU.get(chip, "atmega128rfa1")]
            raise BenchError(f"{chip} has no pin {pin!r}: its {CHIP_MCU.get(chip, 'atmega128rfa1').upper()} has "
                             + ", ".join(f"{port}0-{port}{w - 1}" for port, w in ports.items()))
        return p

    def select(self, kind: str | None = None, chip: str | None = None) -> list[Event]:
        if kind is not None:
            check_kinds([kind])
        if chip is not None:
            self._check_chip(chip, sources=True)
        return [e for e in self.events if (kind is None or e.kind == kind) and (chip is None or e.chip == chip)]

    def uart_lines(self, chip: str, port: int = 0) -> list[tuple[int, str]]:
        self._check_chip(chip)
        if port not in (0, 1):
            raise BenchError(f"USART port {port!r}: the chips have USART0 and USART1 (0 or 1)")
        return [(e.t_cyc, str(e.fields["text"])) for e in self.select("uart", chip)
                if int(e.fields.get("port", 0)) == port]

    def pin_edges(self, chip: str, pin: str) -> list[tuple[int, int | str]]:
        pin = self._check_pin(chip, pin)
        out = []
        for e in self.select("pin", chip):
            if e.fields.get("pin") == pin:
                lv = e.fields["level"]
                out.append((e.t_cyc, "z" if lv == "z" else int(lv)))
        return out

    def trace(self) -> str:
        """The trace as the bench wrote it, one event per line."""
        return "".join(e.line + "\n" for e in self.events)

    # -- lifetime -------------------------------------------------------------

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._proc is not None:
            try:
                self._chan.send("quit")
            except OSError:
                pass
            self._chan.close()
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
            if self._stderr is not None:
                self._stderr.close()
            self._merge_coverage()
        else:
            self._chan.close()

    def _merge_coverage(self) -> None:
        dump, self._coverage_dump = getattr(self, "_coverage_dump", None), None
        if dump is None:
            return
        from .coverage import merge_into, read_bitmaps
        try:
            if dump.stat().st_size:         # empty: the bench ended before writing (killed, crashed)
                merge_into(dump.parent.parent, read_bitmaps(dump))
        finally:
            dump.unlink(missing_ok=True)

    def coverage_dump(self, path: str | os.PathLike) -> dict:
        """Write the bench's coverage bitmaps to path now (docs/coverage.md); returns
        the words executed per chip so far."""
        return self.command(f"coverage dump {os.path.abspath(path)}")

    def __enter__(self) -> "Bench":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
