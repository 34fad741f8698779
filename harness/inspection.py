"""DBC-driven inspection of a CAN bus or a log: ``python -m harness inspect``.

For every message of the DBC it shows the decoded signals with their units, the
measured cycle time against the DBC's ``GenMsgCycleTime`` (and the deviation),
the alive-counter and CRC failures of E2E-protected messages (AUTOSAR profile 2,
with the DataIDList of the DBC's ``E2EDataIDs`` attribute), frames that do not
decode, identifiers the DBC does not know, and the bus load (real bit-stuffed
frame lengths over the elapsed time). A live table in a terminal, plain text
when piped.

Below the table, the gateway's supervision as its own frames report it: how
many GW_Status frames gave each value of GW_State, GW_SensorTiming and
GW_SensorInconsistent (and when each first appeared), and the rejection
counters of the last GW_RejectCounters that are not zero: why a trigger did
not come is readable from a log.
"""
from __future__ import annotations

import contextlib
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import can
import cantools
from cantools.autosar.end_to_end import compute_profile2_crc

from .canframe import frame_bits
from .dbc import DBC_PATH, E2E_COUNTER_MODULO, data_ids

DEFAULT_DBC = DBC_PATH
DEFAULT_BITRATE = 500_000
RECV_STEP_S = 0.05             # how often the live table refreshes (bus time)
# The gateway's own report of its inputs (docs/can_database.md): tallied per value.
SUPERVISED = ("GW_State", "GW_SensorTiming", "GW_SensorInconsistent")
COUNTERS_MESSAGE = "GW_RejectCounters"


def cycle_time_s(msg) -> float | None:
    ms = msg.cycle_time
    return ms / 1000.0 if ms else None


@dataclass
class MessageStats:
    name: str
    expected_cycle_s: float | None
    data_ids: list[int] | None
    count: int = 0
    first_t: float | None = None
    last_t: float | None = None
    _n_int: int = 0
    _mean: float = 0.0
    _m2: float = 0.0
    max_interval_s: float = 0.0
    counter_errors: int = 0
    crc_errors: int = 0
    decode_errors: int = 0
    last_counter: int | None = None
    signals: dict = field(default_factory=dict)

    def interval(self, dt: float) -> None:
        self._n_int += 1
        d = dt - self._mean
        self._mean += d / self._n_int
        self._m2 += d * (dt - self._mean)
        self.max_interval_s = max(self.max_interval_s, dt)

    @property
    def mean_cycle_s(self) -> float | None:
        return self._mean if self._n_int else None

    @property
    def jitter_s(self) -> float | None:
        return math.sqrt(self._m2 / (self._n_int - 1)) if self._n_int > 1 else None

    @property
    def deviation(self) -> float | None:
        """Relative deviation of the measured mean cycle from the DBC's."""
        if self.mean_cycle_s is None or not self.expected_cycle_s:
            return None
        return self.mean_cycle_s / self.expected_cycle_s - 1.0


class Inspector:
    def __init__(self, db: cantools.database.Database, bitrate: int = DEFAULT_BITRATE):
        self.db = db
        self.bitrate = bitrate
        self.by_id: dict[tuple[int, bool], MessageStats] = {}
        self._msgs = {}
        for m in db.messages:
            key = (m.frame_id, m.is_extended_frame)
            self._msgs[key] = m
            self.by_id[key] = MessageStats(m.name, cycle_time_s(m), data_ids(m))
        self.unknown: dict[tuple[int, bool], int] = {}
        # signal -> value -> [frames, first time]
        self.supervision: dict[str, dict[str, list]] = {}
        self.counters: dict[str, int] = {}
        self.frames = 0
        self.bits = 0
        self.t_first: float | None = None
        self.t_last: float | None = None
        self.interrupted = False           # Ctrl-C ended the watch: the figures are of the frames so far

    def feed(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            return
        self.frames += 1
        t = msg.timestamp
        self.t_first = t if self.t_first is None else self.t_first
        self.t_last = t
        data = bytes(msg.data)
        try:
            self.bits += frame_bits(msg.arbitration_id, b"" if msg.is_remote_frame else data[: msg.dlc],
                                    extended=msg.is_extended_id, remote=msg.is_remote_frame,
                                    dlc=msg.dlc)
        except ValueError:
            pass
        key = (msg.arbitration_id, msg.is_extended_id)
        st = self.by_id.get(key)
        if st is None:
            self.unknown[key] = self.unknown.get(key, 0) + 1
            return
        if st.last_t is not None:
            st.interval(t - st.last_t)
        st.first_t = t if st.first_t is None else st.first_t
        st.last_t = t
        st.count += 1
        dbmsg = self._msgs[key]
        try:
            st.signals = dbmsg.decode(data, decode_choices=True, scaling=True)
        except Exception:            # cantools raises several types for bad frames
            st.decode_errors += 1
        else:
            self._supervise(dbmsg, st.signals, t)
        if st.data_ids and len(data) >= 2:
            counter = data[1] & 0x0F
            crc = compute_profile2_crc(data, st.data_ids[counter])
            if crc != data[0]:
                st.crc_errors += 1
            if st.last_counter is not None and counter != (st.last_counter + 1) % E2E_COUNTER_MODULO:
                st.counter_errors += 1
            st.last_counter = counter

    def _supervise(self, dbmsg, signals: dict, t: float) -> None:
        for name in SUPERVISED:
            if name in signals:
                tally = self.supervision.setdefault(name, {}).setdefault(str(signals[name]), [0, t])
                tally[0] += 1
        if dbmsg.name == COUNTERS_MESSAGE:
            self.counters = {k: int(v) for k, v in signals.items()}

    def supervision_lines(self) -> list[str]:
        out = []
        for name in SUPERVISED:
            values = self.supervision.get(name)
            if values:
                parts = [f"{v} {n} (from {t0:.3f} s)" for v, (n, t0) in
                         sorted(values.items(), key=lambda kv: kv[1][1])]
                out.append(f"{name}: " + ", ".join(parts))
        nonzero = {k: v for k, v in self.counters.items() if v}
        if self.counters:
            out.append(f"{COUNTERS_MESSAGE} (last): "
                       + (", ".join(f"{k}={v}" for k, v in nonzero.items()) if nonzero else "all 0"))
        return out

    @property
    def elapsed_s(self) -> float:
        if self.t_first is None or self.t_last is None:
            return 0.0
        return self.t_last - self.t_first

    @property
    def bus_load(self) -> float | None:
        if self.elapsed_s <= 0:
            return None
        return self.bits / (self.elapsed_s * self.bitrate)

    # -- presentation -----------------------------------------------------------

    def rows(self):
        for key, st in sorted(self.by_id.items()):
            m = self._msgs[key]
            sigs = []
            for s in m.signals:
                if s.name in st.signals:
                    v = st.signals[s.name]
                    v = f"{v:.4g}" if isinstance(v, float) else str(v)
                    sigs.append(f"{s.name}={v}{(' ' + s.unit) if s.unit else ''}")
            yield {
                "id": f"0x{key[0]:03x}" if not key[1] else f"0x{key[0]:08x}",
                "name": st.name,
                "count": st.count,
                "cycle_ms": None if st.mean_cycle_s is None else st.mean_cycle_s * 1e3,
                "expected_ms": None if st.expected_cycle_s is None else st.expected_cycle_s * 1e3,
                "deviation_pct": None if st.deviation is None else st.deviation * 100,
                "jitter_ms": None if st.jitter_s is None else st.jitter_s * 1e3,
                "counter_errors": st.counter_errors if st.data_ids else None,
                "crc_errors": st.crc_errors if st.data_ids else None,
                "decode_errors": st.decode_errors,
                "signals": ", ".join(sigs),
            }

    def text(self) -> str:
        def f(v, fmt):
            return "-" if v is None else format(v, fmt)
        out = [f"{'id':>10} {'message':<22} {'count':>6} {'cycle ms':>9} {'dbc ms':>7} "
               f"{'dev %':>6} {'jit ms':>7} {'cnt err':>7} {'crc err':>7}  signals"]
        for r in self.rows():
            out.append(f"{r['id']:>10} {r['name']:<22} {r['count']:>6} {f(r['cycle_ms'], '.2f'):>9} "
                       f"{f(r['expected_ms'], '.0f'):>7} {f(r['deviation_pct'], '+.1f'):>6} "
                       f"{f(r['jitter_ms'], '.3f'):>7} {f(r['counter_errors'], 'd'):>7} "
                       f"{f(r['crc_errors'], 'd'):>7}  {r['signals']}")
        for (fid, ext), n in sorted(self.unknown.items()):
            out.append(f"{('0x%08x' if ext else '0x%03x') % fid:>10} {'(not in the DBC)':<22} {n:>6}")
        load = self.bus_load
        out.append(f"frames {self.frames}, {self.elapsed_s:.3f} s, bus load "
                   f"{'-' if load is None else f'{load * 100:.1f} %'} at {self.bitrate} bit/s")
        out.extend(self.supervision_lines())
        if self.interrupted:
            out.append("interrupted (Ctrl-C): the figures are those of the frames so far")
        return "\n".join(out)

    def table(self):
        from rich.table import Table
        load = "-" if self.bus_load is None else f"{self.bus_load * 100:.1f} %"
        t = Table(title=f"{self.frames} frames, {self.elapsed_s:.3f} s, bus load {load}")
        for col in ("id", "message", "count", "cycle ms", "dbc ms", "dev %", "cnt err", "crc err", "signals"):
            t.add_column(col, justify="left" if col in ("message", "signals") else "right")
        for r in self.rows():
            dev = r["deviation_pct"]
            t.add_row(r["id"], r["name"], str(r["count"]),
                      "-" if r["cycle_ms"] is None else f"{r['cycle_ms']:.2f}",
                      "-" if r["expected_ms"] is None else f"{r['expected_ms']:.0f}",
                      "-" if dev is None else f"{dev:+.1f}",
                      "-" if r["counter_errors"] is None else str(r["counter_errors"]),
                      "-" if r["crc_errors"] is None else str(r["crc_errors"]),
                      r["signals"])
        lines = self.supervision_lines()
        if lines:
            t.caption = "\n".join(lines)
        return t


def load_dbc(path: str | Path) -> cantools.database.Database:
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"DBC not found: {p}")
    try:
        db = cantools.database.load_file(str(p), strict=True)
    except Exception as exc:       # cantools: several parse error types
        raise ValueError(f"{p}: not a valid DBC: {exc}") from None
    return db


def inspect_log(db, path: str | Path, bitrate: int = DEFAULT_BITRATE) -> Inspector:
    from .buslog import read_log
    ins = Inspector(db, bitrate)
    for msg in read_log(path):          # LogError: the file, the line, the reason
        ins.feed(msg)
    return ins


def inspect_bus(db, bus: can.BusABC, seconds: float, *, bitrate: int = DEFAULT_BITRATE,
                live: bool = False) -> Inspector:
    """Read `bus` for `seconds` (0: until Ctrl-C): virtual seconds on simbench, wall-clock
    ones elsewhere. Ctrl-C ends the watch early; the Inspector says so (``interrupted``)."""
    ins = Inspector(db, bitrate)
    bench = getattr(bus, "bench", None)
    clock = (lambda: bench.t_s) if bench is not None else time.monotonic
    t_end = clock() + seconds if seconds else math.inf     # 0: until Ctrl-C
    if live:
        from rich.live import Live
        ctx = Live(ins.table(), refresh_per_second=4)
    else:
        ctx = contextlib.nullcontext()
    try:
        with ctx as lv:
            while clock() < t_end:
                msg = bus.recv(timeout=min(RECV_STEP_S, max(0.0, t_end - clock())))
                if msg is not None:
                    ins.feed(msg)
                if lv is not None:
                    lv.update(ins.table())
    except KeyboardInterrupt:
        ins.interrupted = True
    return ins


def output(ins: Inspector, stream=sys.stdout) -> None:
    print(ins.text(), file=stream)
