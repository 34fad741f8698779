"""The black-box rig: the system seen only through its CAN bus and its UARTs.

The same test code drives three benches (tests/test_blackbox.py, ``pytest --bench``):

* ``SimRig``  - a fresh bench of its own in virtual time; the bus is python-can's
  ``simbench`` interface, the UARTs the bench's ptys (pyserial);
* ``LiveRig`` - the live bench of ``make flash-sim`` (``python -m harness sim start
  --live``) over SocketCAN (or any python-can bus), its UARTs' ptys;
* ``LiveRig`` with ``kind="hil"`` - real boards on a real CAN adapter and serial ports.

Times are virtual seconds on the rig's own clock (``now_s``; 0 at the rig's start):
in sim the bench's time; live and on hardware the interface's timestamps
(``msg.timestamp``, wall seconds) times the time scale. ``uncertainty_s()`` says how
far an instant measured so may be from the system's own time: the timestamps'
resolution, plus (live) the pacer's step and the largest lag it reported.
"""
from __future__ import annotations

import collections
import time
from dataclasses import dataclass, field
from pathlib import Path

import can
import serial
from cryptography.hazmat.primitives import cmac
from cryptography.hazmat.primitives.ciphers import algorithms

from . import canframe, dbc, paths
from .bench import Bench, BenchError

CHIPS_WITH_UART = ("gateway", "transmitter", "rim_fl", "rim_fr", "rim_rl", "rim_rr")
UART_BAUD = 250_000                 # firmware/common/uart.h
DEFAULT_BITRATE = 500_000           # docs/can.md: the bus of the DBC
TESTER_NODE = "tester"
CMD = dbc.message("TST_Command")
BENCH_KEY = b"bench-gateway-01"     # the images' EEPROM key (docs/can_database.md)
SOCKETCAN_STAMP_RESOLUTION_S = 1e-6  # SO_TIMESTAMP: struct timeval, microseconds


def frame_time_s(msg: can.Message, bitrate: int = DEFAULT_BITRATE) -> float:
    """How long the frame occupies the wire (SOF to the end of EOF), stuff bits included."""
    data = b"" if msg.is_remote_frame else bytes(msg.data)
    return canframe.frame_bits(msg.arbitration_id, data, extended=msg.is_extended_id,
                               remote=msg.is_remote_frame, dlc=msg.dlc, intermission=False) / bitrate


def command_frame(counter: int, code: int, param: int, fv: int, key: bytes = BENCH_KEY) -> bytes:
    """TST_Command with E2E and its truncated AES-128-CMAC (docs/can_database.md)."""
    from cantools.autosar.end_to_end import compute_profile2_crc
    data = bytearray(dbc.encode(CMD, counter, CMD_Code=code, CMD_Param=param, CMD_Freshness=fv & 0xFF,
                                CMD_MAC=0))
    c = cmac.CMAC(algorithms.AES(key))
    c.update(CMD.frame_id.to_bytes(2, "big") + bytes(data[1:4]) + fv.to_bytes(4, "big"))
    data[5:8] = c.finalize()[:3]
    data[0] = compute_profile2_crc(bytes(data), dbc.data_ids(CMD)[data[1] & 0x0F])
    return bytes(data)


@dataclass
class Seen:
    """A frame on the bus, with its time on the rig's clock (virtual seconds)."""
    t_s: float
    msg: can.Message
    own: bool                       # sent by this rig (its echo)


class _Uarts:
    """Everything the boards printed since the rig opened their ports."""

    def __init__(self, ports: dict[str, str], baud: int = UART_BAUD):
        self.ports = {}
        self.text: dict[str, str] = {chip: "" for chip in ports}
        for chip, port in ports.items():
            try:
                self.ports[chip] = serial.Serial(port, baudrate=baud, timeout=0)
            except (serial.SerialException, OSError) as exc:
                self.close()
                raise BenchError(f"cannot open the UART of {chip} at {port}: {exc}") from None
        self.drain()                        # what a pty kept from before this rig is not this test's
        self.text = {chip: "" for chip in ports}

    def drain(self) -> None:
        for chip, p in self.ports.items():
            while True:
                data = p.read(4096)
                if not data:
                    break
                self.text[chip] += data.decode("ascii", "replace")

    def close(self) -> None:
        for p in self.ports.values():
            p.close()
        self.ports = {}


class Rig:
    kind = "?"
    time_scale = 1.0
    stamp_resolution_s = 0.0
    settle_s = 0.15                  # listen before acting: GW_Status (10 ms), GW_RimStatusXX (100 ms)

    def __init__(self, bus: can.BusABC, uart_ports: dict[str, str], bitrate: int = DEFAULT_BITRATE):
        self.bus = bus
        self.bitrate = bitrate
        self.seen: list[Seen] = []
        try:
            self.uarts = _Uarts(uart_ports)
        except BenchError:
            bus.shutdown()
            raise
        self._counters: dict[int, int] = {}
        self._unechoed: collections.deque = collections.deque()

    # -- what a test uses ------------------------------------------------------------

    def now_s(self) -> float:
        raise NotImplementedError

    def t_of(self, msg: can.Message) -> float:
        raise NotImplementedError

    def _recv(self, timeout_s: float) -> can.Message | None:
        raise NotImplementedError

    def wait_until(self, t_s: float) -> None:
        """Listen to the bus (and the UARTs) until t_s on the rig's clock."""
        while True:
            left = t_s - self.now_s()
            if left <= 0:
                break
            msg = self._recv(left)
            if msg is None:
                if self.now_s() >= t_s or self.kind == "sim":
                    break
                continue
            if msg.is_error_frame:
                continue
            self.seen.append(Seen(self.t_of(msg), msg, own=self._is_echo(msg)))
        self.uarts.drain()

    def wait(self, seconds: float) -> None:
        self.wait_until(self.now_s() + seconds)

    def send(self, arbitration_id: int, data: bytes) -> None:
        self._unechoed.append((arbitration_id, bytes(data)))
        self.bus.send(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False))

    def _is_echo(self, msg: can.Message) -> bool:
        # Not msg.is_rx: SocketCAN flags every frame made on this host (MSG_DONTROUTE),
        # so on vcan the live bench's frames would look like ours. The echoes of
        # our own frames come back in the order they were sent.
        if self._unechoed and self._unechoed[0] == (msg.arbitration_id, bytes(msg.data)):
            self._unechoed.popleft()
            return True
        return False

    def next_counter(self, msg, consume: bool = True) -> int:
        """The message's next E2E alive counter (consume=False: peek, for a frame
        the receiver must reject before its counter check)."""
        c = self._counters.get(msg.frame_id, 0)
        if consume:
            self._counters[msg.frame_id] = c + 1
        return c

    def frames(self, msg, since_s: float = -1e9, own: bool | None = False) -> list[Seen]:
        """The frames of one DBC message seen since since_s (own: False = from the
        system, True = this rig's echoes, None = both)."""
        return [s for s in self.seen if s.msg.arbitration_id == msg.frame_id and s.t_s >= since_s
                and (own is None or s.own == own)]

    def uart(self, chip: str) -> str:
        self.uarts.drain()
        return self.uarts.text.get(chip, "")

    @property
    def has_uarts(self) -> bool:
        return bool(self.uarts.ports)

    def uncertainty_s(self) -> float:
        """How far an instant on the rig's clock may be from the system's (virtual s)."""
        return self.stamp_resolution_s * self.time_scale

    # -- the tester's authenticated command (re-arming after a latched trigger) ---------

    def fv_next(self) -> int:
        raise NotImplementedError

    def command(self, code: int, param: int = 0) -> None:
        fv = self.fv_next()
        # The alive counter follows the FV (one step per command): kept with it across
        # runs, since TST_Command has no time-out after which the gateway re-synchronises.
        self.send(CMD.frame_id, command_frame(fv % dbc.E2E_COUNTER_MODULO, code, param, fv))

    def close(self) -> None:
        self.uarts.close()
        self.bus.shutdown()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def describe(self) -> str:
        return f"{self.kind} bench"


class SimRig(Rig):
    """A fresh six-chip bench in virtual time, seen through python-can and its ptys."""

    kind = "sim"
    stamp_resolution_s = 1 / 16e6          # one cycle of the 16 MHz clock
    settle_s = 0.5                         # a fresh bench: the boot, the rims' first status relayed

    def __init__(self, bench: Bench | None = None):
        self._own_bench = bench is None
        self.bench = bench or Bench(pty=True, keep_events=False)
        ptys = {c["chip"]: c["pty0"] for c in self.bench.chips() if c.get("pty0")}
        bus = can.Bus(interface="simbench", bench=self.bench, receive_own_messages=True, node=TESTER_NODE)
        super().__init__(bus, ptys)
        self._t0 = self.bench.t_s
        self._fv = 0

    def now_s(self) -> float:
        return self.bench.t_s - self._t0

    def t_of(self, msg: can.Message) -> float:
        return msg.timestamp - self._t0

    def _recv(self, timeout_s: float):
        return self.bus.recv(timeout=timeout_s)

    def fv_next(self) -> int:
        self._fv += 1                          # a fresh image: the gateway's FV store is erased
        return self._fv

    def close(self) -> None:
        super().close()
        if self._own_bench:
            self.bench.close()


class LiveRig(Rig):
    """A bus with wall-clock timestamps: the live bench (kind "live") or real boards ("hil")."""

    def __init__(self, kind: str, bus: can.BusABC, uart_ports: dict[str, str], *, time_scale: float = 1.0,
                 bitrate: int = DEFAULT_BITRATE, fv_file: str | Path | None = None,
                 stamp_resolution_s: float = SOCKETCAN_STAMP_RESOLUTION_S, pacer_stats: str | None = None):
        self.kind = kind
        self.time_scale = time_scale
        self.stamp_resolution_s = stamp_resolution_s
        self.pacer_stats = pacer_stats
        self.fv_file = Path(fv_file) if fv_file else None
        super().__init__(bus, uart_ports, bitrate)
        self._t0 = time.time()          # socketcan stamps frames with the wall clock (SO_TIMESTAMP)

    def now_s(self) -> float:
        return (time.time() - self._t0) * self.time_scale

    def t_of(self, msg: can.Message) -> float:
        return (msg.timestamp - self._t0) * self.time_scale

    def _recv(self, timeout_s: float):
        return self.bus.recv(timeout=timeout_s / self.time_scale)

    def pacer(self) -> dict | None:
        from .live import read_stats
        return read_stats(self.pacer_stats) if self.pacer_stats else None

    def uncertainty_s(self) -> float:
        u = self.stamp_resolution_s * self.time_scale
        st = self.pacer()
        if st:
            # a frame from outside waits up to one pacing step; the pacer may lag, and
            # time it gave up (re-anchoring) stretches the wall clock against the bench's
            from .live import lag_since
            lag_s, slipped_s = lag_since(st, self._t0)
            u += (st["step_wall_s"] + lag_s + slipped_s) * self.time_scale
        return u

    def fv_next(self) -> int:
        """The tester's freshness value, kept across runs like a tester's NVM
        (the gateway keeps the last one it accepted in its EEPROM)."""
        if self.fv_file is None:
            raise BenchError("no freshness-value file for the tester's commands")
        from .tester import next_fv          # the same store as `python -m harness tester`
        return next_fv(self.fv_file)

    def describe(self) -> str:
        return (f"{self.kind} bench on {self.bus.channel_info} at time scale {self.time_scale:g}"
                + (f", UARTs {', '.join(self.uarts.ports)}" if self.uarts.ports else ", no UARTs"))


def open_bus(interface: str | None, channel: str | None, bitrate: int | None, context: str | None) -> can.BusABC:
    """A python-can bus that hears its own frames (with their timestamps), or a one-line error."""
    kw: dict = {"receive_own_messages": True}
    if context:
        kw["config_context"] = context      # python-can >= 4.2 (the old 'context' is deprecated)
    else:
        kw["interface"] = interface or "socketcan"
        kw["channel"] = channel or "vcan0"
        if bitrate:
            kw["bitrate"] = bitrate
    from .mirror import open_bus as _open
    if context:
        try:
            return can.Bus(**kw)
        except (can.CanError, OSError, ValueError, ImportError) as exc:
            raise BenchError(f"cannot open the CAN bus of context {context!r}: {exc}") from None
    kw.pop("interface"), kw.pop("channel")
    return _open(interface or "socketcan", channel or "vcan0", purpose="open the CAN bus", **kw)


@dataclass
class LiveBenchInfo:
    ptys: dict = field(default_factory=dict)
    time_scale: float | None = None
    stats: str | None = None
    fv_file: Path | None = None
    channel: str | None = None


def live_bench_info() -> LiveBenchInfo:
    """What the live bench of ``make flash-sim`` is: its ptys, time scale, pacer stats."""
    from . import sim
    st = sim.state()
    if not st or not st.get("live"):
        return LiveBenchInfo()
    lv = st["live"]
    # the gateway's last accepted FV lives in this bench's EEPROM: one file per bench run
    fv = paths.SIM_STATE_DIR / f"tester_fv-{st['pid']}.json"
    return LiveBenchInfo(st.get("ptys", {}), float(lv["time_scale"]), lv["stats"], fv, lv["channel"])
