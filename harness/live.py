"""Live mode: the bench paced to the wall clock, its CAN bus bridged to a python-can bus.

    from harness.bench import Bench
    from harness.live import LiveBridge
    from harness.mirror import open_bus
    with Bench() as bench, open_bus("socketcan", "vcan0") as bus:
        LiveBridge(bench, bus, time_scale=0.1).run(wall_s=10.0)

The pacer owns the bench's clock and advances it in steps of ``step_wall_s``
wall seconds (virtual: ``step_wall_s * time_scale``). Each frame the simulated
nodes put on the bus is sent to the python-can bus when the wall clock reaches
its virtual end-of-frame time; each frame read from the python-can bus is
queued on the bench's bus (node ``live``) at once, so it goes on the simulated
wire within one step. Frames of node ``live`` are not sent back (no echo loop;
python-can's socketcan does not receive its own frames by default either).

When the bench (or this process) cannot keep up, the pacer is behind: it says
so in one line when an episode starts and when it ends (with its maximum lag),
counts the episodes and keeps the maximum lag. Behind by more than
``resync_s`` it stops trying to catch up (that would burst frames onto the bus)
and re-anchors its schedule; the time given up is counted as ``slipped_s``.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import can

from .bench import Bench, BenchError, Event, F_CPU_HZ
from .can_interface import frame_event_to_message

NODE = "live"                  # the bench node that carries frames from the outside bus
STEP_WALL_S = 0.001            # pacing granularity on the wall clock
BEHIND_THRESHOLD_S = 0.005     # wall lag that counts as behind (scheduler jitter stays under it)
RESYNC_S = 0.2                 # wall lag beyond which the schedule is re-anchored
STATS_EVERY_S = 0.5            # wall: how often the stats file is rewritten
LAG_HISTORY_S = 600
MIN_TIME_SCALE, MAX_TIME_SCALE = 1e-3, 10.0


def check_time_scale(time_scale: float) -> float:
    try:
        ts = float(time_scale)
    except (TypeError, ValueError):
        raise BenchError(f"time scale {time_scale!r} is not a number") from None
    if not (math.isfinite(ts) and MIN_TIME_SCALE <= ts <= MAX_TIME_SCALE):
        raise BenchError(f"time scale {time_scale!r} is out of range [{MIN_TIME_SCALE}, {MAX_TIME_SCALE}] "
                         f"(virtual seconds per wall second)")
    return ts


@dataclass
class LiveStats:
    time_scale: float
    step_wall_s: float
    behind_threshold_s: float = BEHIND_THRESHOLD_S   # wall lag that counts as behind (at least two steps)
    t_virtual_s: float = 0.0
    wall_s: float = 0.0
    frames_to_bus: int = 0
    frames_from_bus: int = 0
    frames_dropped: int = 0        # outside frames the bench cannot carry (CAN FD, error frames)
    send_errors: int = 0           # python-can refused a frame (full TX queue)
    behind_episodes: int = 0
    behind_now: bool = False
    lag_s: float = 0.0             # wall seconds behind the schedule, now
    max_lag_s: float = 0.0         # ... the most so far (wall seconds)
    slipped_s: float = 0.0         # wall seconds given up by re-anchoring
    gdb_paused_s: float = 0.0      # wall seconds a chip was halted in avr-gdb (re-anchored, no lag)
    running: bool = True
    # [unix second, max lag in it, slipped in it] for the last LAG_HISTORY_S seconds:
    # a client measuring over a window takes the lag of that window, not of the run
    lag_by_second: list = field(default_factory=list)

    @property
    def max_lag_virtual_s(self) -> float:
        return self.max_lag_s * self.time_scale


class LiveBridge:
    """Paces ``bench`` at ``time_scale`` virtual seconds per wall second and
    bridges its CAN bus to ``bus`` both ways."""

    def __init__(self, bench: Bench, bus: can.BusABC, *, time_scale: float = 1.0,
                 step_wall_s: float = STEP_WALL_S, behind_threshold_s: float = BEHIND_THRESHOLD_S,
                 resync_s: float = RESYNC_S, stats_file: str | os.PathLike | None = None,
                 log=None):
        self.bench, self.bus = bench, bus
        self.time_scale = check_time_scale(time_scale)
        if not step_wall_s > 0:
            raise BenchError(f"step {step_wall_s!r} s must be positive")
        self.step_cyc = max(1, round(step_wall_s * self.time_scale * F_CPU_HZ))
        # a lag within two steps is the scheduler's jitter, not a pace the bench cannot keep
        self.behind_threshold_s = max(behind_threshold_s, 2 * step_wall_s)
        self.resync_s = resync_s
        self.stats = LiveStats(self.time_scale, step_wall_s, self.behind_threshold_s)
        self.stats_file = Path(stats_file) if stats_file else None
        self._log = log or (lambda line: print(line, file=sys.stderr, flush=True))
        self._episode_max_s = 0.0
        self._pending: list[Event] = []
        self._t_stats = 0.0

    # -- the schedule: virtual cycle -> wall instant ---------------------------------

    def _due(self, t_cyc: int) -> float:
        return self._wall0 + (t_cyc - self._cyc0) / F_CPU_HZ / self.time_scale

    def _on_event(self, ev: Event) -> None:
        if ev.chip == "can" and ev.kind == "frame" and ev.fields.get("src") != NODE:
            self._pending.append(ev)

    def _inject(self, msg: can.Message) -> None:
        if msg.is_error_frame or msg.is_fd:
            self.stats.frames_dropped += 1      # the AT90CAN128's bus is classic CAN
            return
        data = b"" if msg.is_remote_frame else bytes(msg.data[: msg.dlc])
        self.bench.can_send(msg.arbitration_id, data, extended=msg.is_extended_id,
                            remote=msg.is_remote_frame, dlc=msg.dlc, node=NODE)
        self.stats.frames_from_bus += 1

    def _wait_until(self, t_wall: float) -> None:
        """Serve the outside bus until the wall clock reaches t_wall (then drain it)."""
        while True:
            left = t_wall - time.monotonic()
            msg = self.bus.recv(timeout=max(0.0, left))
            if msg is not None:
                self._inject(msg)
            elif left <= 0:
                return

    def _send(self, ev: Event) -> None:
        try:
            self.bus.send(frame_event_to_message(ev, str(self.bus.channel_info), is_rx=False))
            self.stats.frames_to_bus += 1
        except can.CanError:
            self.stats.send_errors += 1         # a full TX queue must not stop the pacing

    def _account(self, now: float) -> None:
        st = self.stats
        lag = max(0.0, now - self._due(self.bench.t_cyc))
        st.lag_s = lag
        st.max_lag_s = max(st.max_lag_s, lag)
        sec = int(time.time())
        if not st.lag_by_second or st.lag_by_second[-1][0] != sec:
            st.lag_by_second.append([sec, 0.0, 0.0])
            del st.lag_by_second[:-LAG_HISTORY_S]
        bucket = st.lag_by_second[-1]
        bucket[1] = max(bucket[1], lag)
        t_v = self.bench.t_s
        if lag > self.behind_threshold_s and not st.behind_now:
            st.behind_now = True
            st.behind_episodes += 1
            self._episode_max_s = lag
            self._log(f"live: behind pace by {lag * 1e3:.1f} ms (wall) at t={t_v:.3f} s virtual, "
                      f"time scale {self.time_scale:g} (episode {st.behind_episodes})")
        elif st.behind_now:
            self._episode_max_s = max(self._episode_max_s, lag)
            if lag < self.behind_threshold_s / 2:
                st.behind_now = False
                self._log(f"live: back on pace at t={t_v:.3f} s virtual; that episode lagged at most "
                          f"{self._episode_max_s * 1e3:.1f} ms (wall)")
        if lag > self.resync_s:
            # catching up would send a burst of frames; give the time up instead
            st.slipped_s += lag
            bucket[2] += lag
            self._wall0 += lag
            self._log(f"live: {lag * 1e3:.0f} ms behind: schedule re-anchored at t={t_v:.3f} s virtual "
                      f"(slipped {st.slipped_s:.3f} s in all)")

    def write_stats(self) -> None:
        st = self.stats
        st.t_virtual_s = round(self.bench.t_s, 6)
        st.wall_s = round(time.monotonic() - self._wall_start, 3)
        if self.stats_file is not None:
            tmp = self.stats_file.with_suffix(".tmp")
            tmp.write_text(json.dumps(dict(asdict(st), max_lag_virtual_s=st.max_lag_virtual_s)) + "\n")
            tmp.replace(self.stats_file)

    def run(self, wall_s: float | None = None, virtual_s: float | None = None, should_stop=None) -> LiveStats:
        """Pace until wall_s wall seconds or virtual_s virtual seconds have passed,
        or should_stop() is true (None for all: until interrupted)."""
        b = self.bench
        if b.attached:
            b.own_clock()
        b.add_listener(self._on_event)
        self._wall_start = self._wall0 = time.monotonic()
        self._cyc0 = b.t_cyc
        end_cyc = None if virtual_s is None else b.t_cyc + round(virtual_s * F_CPU_HZ)
        first = True
        try:
            while True:
                now = time.monotonic()
                if wall_s is not None and now - self._wall_start >= wall_s:
                    break
                if end_cyc is not None and b.t_cyc >= end_cyc:
                    break
                if should_stop is not None and should_stop():
                    break
                b.run(cycles=self.step_cyc if end_cyc is None else min(self.step_cyc, end_cyc - b.t_cyc))
                if b.last_gdb_paused_s:
                    # a chip was halted in avr-gdb: virtual time stood still, so
                    # the schedule moves on by the pause (docs/debugging.md)
                    self._wall0 += b.last_gdb_paused_s
                    self.stats.gdb_paused_s += b.last_gdb_paused_s
                    self._log(f"live: halted in avr-gdb for {b.last_gdb_paused_s:.3f} s (wall); schedule "
                              f"re-anchored at t={b.t_s:.3f} s virtual")
                if first:
                    # the first run pays the bench's warm-up (page faults, caches): not a lag
                    first = False
                    self._wall0 = time.monotonic() - (b.t_cyc - self._cyc0) / F_CPU_HZ / self.time_scale
                for ev in self._pending:        # each at its own instant, in bus order
                    self._wait_until(self._due(ev.t_cyc))
                    self._send(ev)
                self._pending.clear()
                self._account(time.monotonic())
                self._wait_until(self._due(b.t_cyc))
                if now - self._t_stats >= STATS_EVERY_S:
                    self._t_stats = now
                    self.write_stats()
        finally:
            b.remove_listener(self._on_event)
            self.stats.running = False
            self.write_stats()
            if b.attached and not b._closed:
                try:
                    b.release_clock()
                except BenchError:
                    pass
        return self.stats

    def summary(self) -> str:
        st = self.stats
        return (f"live: {st.t_virtual_s:.3f} s virtual in {st.wall_s:.3f} s wall at time scale "
                f"{st.time_scale:g}; frames to bus {st.frames_to_bus}, from bus {st.frames_from_bus}; "
                f"behind {st.behind_episodes} time(s), max lag {st.max_lag_s * 1e3:.1f} ms wall "
                f"({st.max_lag_virtual_s * 1e3:.2f} ms virtual), slipped {st.slipped_s:.3f} s")


def lag_since(stats: dict, since_unix_s: float) -> tuple[float, float]:
    """(max lag, slipped time), wall seconds, since that instant (time.time())."""
    rows = [r for r in stats.get("lag_by_second", []) if r[0] >= int(since_unix_s)]
    if not rows:
        return stats.get("max_lag_s", 0.0), stats.get("slipped_s", 0.0)
    return max(r[1] for r in rows), sum(r[2] for r in rows)


def read_stats(path: str | os.PathLike) -> dict | None:
    try:
        return json.loads(Path(path).read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None
