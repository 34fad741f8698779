"""python-can interface plugin for the simulated bench: ``can.Bus(interface="simbench")``.

Registered under the ``can.interface`` entry point, so every python-can tool
works on the simulated bus (``python -m can.logger -i simbench``, ``can.viewer``,
``can.player``, ``cantools monitor``)::

    import can
    with can.Bus(interface="simbench") as bus:      # the bench of `make flash-sim`,
        bus.send(can.Message(arbitration_id=0x123, data=b"\\x01", is_extended_id=False))
        msg = bus.recv(timeout=0.1)                  # ... or a bench of its own
        # msg.timestamp is virtual time in seconds

Which bench: ``bench=`` a :class:`harness.bench.Bench` object (shared with a test
or a scenario run); else ``socket=`` or the state file of ``make flash-sim``;
else a fresh bench with the default images, stopped when the bus shuts down.

Time is virtual. ``recv(timeout)`` advances the bench until a frame arrives or
``timeout`` virtual seconds have passed (``timeout=None``: until a frame comes);
``send()`` queues the frame on this bus's node and advances the bench until the
frame has been on the bus (or ``timeout`` virtual seconds, default
``SEND_TIMEOUT_S``): a frame nobody can take (no acknowledgement, bus-off) raises
:class:`can.CanOperationError` instead of piling up. When another client owns the
bench's clock (``python -m harness run``, the live pacing), the bus advances
nothing: ``send()`` queues, ``recv(timeout)`` waits on the wall clock for the
frames the owner's runs produce, as on a real bus.
"""
from __future__ import annotations

import collections
import itertools

import can

from . import paths
from .bench import Bench, BenchError, Event, F_CPU_HZ, seconds_to_cycles

SEND_TIMEOUT_S = 0.1          # virtual: 370 frames of 8 bytes at 500 kbit/s
RECV_BLOCK_STEP_S = 1.0       # virtual seconds per step while recv(None) waits
_node_ids = itertools.count(1)


def frame_event_to_message(ev: Event, channel: str = "simbench", is_rx: bool = True) -> can.Message:
    """A bench ``frame`` event as a python-can Message (timestamp: virtual seconds)."""
    f = ev.fields
    data = bytes.fromhex(str(f.get("data", ""))) if f.get("data", "-") not in ("", "-") else b""
    return can.Message(
        timestamp=ev.t_cyc / F_CPU_HZ,
        arbitration_id=int(str(f["id"]), 16),
        is_extended_id=str(f.get("ext", "0")) == "1",
        is_remote_frame=str(f.get("rtr", "0")) == "1",
        dlc=int(str(f.get("dlc", len(data)))),
        data=data,
        channel=channel,
        is_rx=is_rx,
    )


class SimBenchBus(can.BusABC):
    """A node on the bench's virtual CAN bus."""

    def __init__(
        self,
        channel: str | None = None,
        can_filters=None,
        *,
        bench: Bench | None = None,
        socket: str | None = None,
        receive_own_messages: bool = False,
        node: str | None = None,
        images: dict | None = None,
        owns_clock: bool | None = None,
        **kwargs,
    ):
        self.channel_info = "simbench virtual CAN bus"
        self._channel_name = channel or "simbench"
        self._own_bench = False
        if bench is None:
            if socket is None and paths.SIM_STATE_FILE.exists():
                try:
                    bench = Bench.attach(keep_events=False)
                except BenchError:
                    bench = None
            elif socket is not None:
                bench = Bench.attach(socket, keep_events=False)
            if bench is None:
                bench = Bench(images, keep_events=False)
                self._own_bench = True
        self.bench = bench
        self.node = node or f"pycan{next(_node_ids)}"
        self.receive_own_messages = receive_own_messages
        # This bus advances virtual time only when no other client owns the
        # bench's clock (a scenario run, the live pacing); None: ask the bench.
        self._owns_clock = owns_clock
        self._rx: collections.deque[can.Message] = collections.deque()
        self._sent_seen = 0
        self._listener = self._on_event
        self.bench.add_listener(self._listener)
        super().__init__(channel=self._channel_name, can_filters=can_filters, **kwargs)

    # -- events from the bench, whoever ran it -------------------------------

    def _on_event(self, ev: Event) -> None:
        if ev.chip != "can" or ev.kind != "frame":
            return
        own = ev.fields.get("src") == self.node
        if own:
            self._sent_seen += 1
            if not self.receive_own_messages:
                return
        self._rx.append(frame_event_to_message(ev, self._channel_name, is_rx=not own))

    # -- python-can API ----------------------------------------------------------

    def _recv_internal(self, timeout: float | None):
        if self._rx:
            return self._rx.popleft(), False
        if not self.owns_clock:
            # somebody else advances time; their events reach us as they come
            # (the timeout is then wall-clock time, as on a real bus)
            self.bench.poll(0.0 if timeout is None else timeout)
            return (self._rx.popleft(), False) if self._rx else (None, False)
        if timeout is None:
            while not self._rx:
                self.bench.run(RECV_BLOCK_STEP_S, stop="can")
        else:
            end = self.bench.t_cyc + seconds_to_cycles(max(0.0, timeout))
            while not self._rx and self.bench.t_cyc < end:
                self.bench.run(cycles=end - self.bench.t_cyc, stop="can")
        return (self._rx.popleft(), False) if self._rx else (None, False)

    @property
    def owns_clock(self) -> bool:
        if self._owns_clock is not None:
            return self._owns_clock
        if not self.bench.attached:
            return True          # a bench of this process: nobody else can run it
        st = self.bench.clock()
        return st["owner"] in ("none", st["you"])

    def recv(self, timeout: float | None = None) -> can.Message | None:
        # BusABC.recv measures what is left of the timeout on the wall clock; the
        # bench's clock is virtual, so the whole wait is counted here instead.
        if not self.owns_clock:
            return super().recv(timeout)
        end = None if timeout is None else self.bench.t_cyc + seconds_to_cycles(max(0.0, timeout))
        while True:
            while self._rx:
                msg = self._rx.popleft()
                if self._matches_filters(msg):
                    return msg
            if end is None:
                self.bench.run(RECV_BLOCK_STEP_S, stop="can")
            elif self.bench.t_cyc < end:
                self.bench.run(cycles=end - self.bench.t_cyc, stop="can")
            else:
                return None

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.is_fd:
            raise can.CanOperationError("the AT90CAN128 bus is classic CAN: no CAN FD frames")
        data = bytes(msg.data[: msg.dlc]) if not msg.is_remote_frame else b""
        seen = self._sent_seen
        try:
            self.bench.can_send(msg.arbitration_id, data, extended=msg.is_extended_id,
                                remote=msg.is_remote_frame, dlc=msg.dlc, node=self.node)
        except BenchError as exc:
            raise can.CanOperationError(str(exc)) from None
        if not self.owns_clock:
            return
        end = self.bench.t_cyc + seconds_to_cycles(SEND_TIMEOUT_S if timeout is None else timeout)
        while self._sent_seen == seen and self.bench.t_cyc < end:
            self.bench.run(cycles=end - self.bench.t_cyc, stop="can")
        if self._sent_seen == seen:
            raise can.CanOperationError(
                f"frame 0x{msg.arbitration_id:x} not transmitted within "
                f"{SEND_TIMEOUT_S if timeout is None else timeout} virtual s (no acknowledgement?)")

    def shutdown(self) -> None:
        self.bench.remove_listener(self._listener)
        if self._own_bench:
            self.bench.close()
        super().shutdown()

    @staticmethod
    def _detect_available_configs():
        return [{"interface": "simbench", "channel": "simbench"}]


def check_context(context: str) -> dict:
    """The settings of a python-can config context (a section of ~/.canrc, ~/can.conf,
    /etc/can.conf or ~/.can), or a BenchError that says which files were read and
    which contexts they have; python-can itself only says 'Unknown interface type "None"'."""
    import configparser
    import os

    from can.util import CONFIG_FILES

    from .bench import BenchError

    cfg = configparser.ConfigParser()
    files = [os.path.expanduser(p) for p in CONFIG_FILES]
    try:
        read = cfg.read(files)
    except configparser.Error as exc:
        raise BenchError(f"a python-can config file does not parse: {exc}") from None
    if cfg.has_section(context):
        settings = dict(cfg.items(context))
        if "interface" not in settings and "bustype" not in settings:
            raise BenchError(f"python-can config context {context!r} ({', '.join(read)}) names no interface")
        return settings
    have = f"; their contexts: {', '.join(cfg.sections())}" if cfg.sections() else ""
    where = f"read {', '.join(read)}{have}" if read else f"none of {', '.join(files)} exists"
    raise BenchError(f"python-can config context {context!r} not found ({where})")
