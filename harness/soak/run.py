"""The soak's driver: a seeded schedule of 10 ms segments, each with the genuine
sensor and ESC frames of a benign scene, hostile CAN frames of every class,
and at random bus faults, hostile air frames, chip resets and power cuts; all
sent through the Bench's pipelined path (Bench.pipeline())."""
from __future__ import annotations

import json
import random
import resource
import time
from collections import deque
from dataclasses import asdict, dataclass, field

from .. import paths
from ..bench import F_CPU_HZ, Bench, BenchError, seconds_to_cycles
from . import traffic
from .monitor import STATUS, STATUS_TIMEOUT_MS, Monitor

SEGMENT_MS = 10                 # one cycle of the genuine sensor (SNS_Object's GenMsgCycleTime)
SUBSTEPS = 4                    # the hostile frames of a segment are queued in 4 bursts
ESC_LEAD_MS = 0.4               # ESC first, SNS 0.4 ms later (tests/test_gateway_decision.py)
BOOT_S = 0.5                    # the chips have booted and the rims reported (test_trigger_chain)
SUBSCRIBE = "uart,pin,pwm,reset,frame,state,power"
FLUSH_SEGMENTS = 8              # segments per pipelined batch (the schedule reads the air at these points)
PROGRESS_S = 10.0               # wall seconds between progress lines
WINDOW = 4096                   # commands written before their replies are read (at most)

# bus-fault windows in which GW_Status may be late (Monitor.status_gaps)
ERROR_FRAME_SETTLE_MS = 1.0
BIT_ERRORS_SETTLE_MS = 2.0
BABBLE_SETTLE_MS = 1.0
RESET_SETTLE_S = 1.0            # a gateway after reset: boot, first cycles, and the cycle phase restarts


@dataclass
class SoakConfig:
    """Sizes and rates of a soak (presets: QUICK, FULL; docs/soak.md)."""
    can_frames: int = 20_000            # hostile CAN frames to send
    air_frames: int = 200               # hostile air frames to send (at least)
    can_per_segment: int = 20           # hostile CAN frames per 10 ms (~40 % bus load at 500 kbit/s)
    class_weights: dict = field(default_factory=lambda: {
        "random": 50, "absurd": 10, "replayed": 10, "corrupted": 10, "too_early": 5,
        "forged_command": 10, "replayed_command": 5})
    air_weights: dict = field(default_factory=lambda: {"forged": 40, "replayed": 40, "garbage": 20})
    p_error_frame: float = 0.02         # per segment
    p_bit_errors: float = 0.01
    p_bus_off: float = 0.002
    p_babble: float = 0.002
    p_reset: float = 0.002              # an external reset of a random chip
    p_power_cut: float = 0.002          # a power cut of a random chip
    seed: int = 1
    plant_false_opening: bool = False   # the self check: an authentic trigger with the vehicle key

    def segments(self) -> int:
        return -(-self.can_frames // self.can_per_segment)

    def air_per_segment(self) -> float:
        return self.air_frames / self.segments()


QUICK = SoakConfig(can_frames=4_000, air_frames=150, p_bus_off=0.01, p_babble=0.01, p_reset=0.01,
                   p_power_cut=0.01)
FULL = SoakConfig(can_frames=10_000_000, air_frames=100_000, can_per_segment=30)


def _cpu_s(bench: Bench) -> dict:
    """CPU seconds so far of this process (the client) and of the bench's (None
    for an attached bench, whose process is not ours)."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return {"client_cpu_s": r.ru_utime + r.ru_stime, "bench_cpu_s": bench.process_cpu_s()}


class Interrupted(Exception):
    """Ctrl-C during the soak: the result so far is marked partial."""


def _weighted(rng: random.Random, weights: dict) -> str:
    names = list(weights)
    return rng.choices(names, [weights[n] for n in names])[0]


class Soak:
    def __init__(self, cfg: SoakConfig, progress=None, bench: Bench | None = None, window: int | None = None):
        self.cfg = cfg
        self.window = window or WINDOW
        self.rng = random.Random(cfg.seed)
        self.can = traffic.CanTraffic(random.Random(self.rng.getrandbits(64)))
        self.air = traffic.AirTraffic(random.Random(self.rng.getrandbits(64)))
        self.mon = Monitor()
        self.progress = progress
        self._bench = bench
        self.sent_can = dict.fromkeys(traffic.CAN_CLASSES, 0)
        self.sent_air = dict.fromkeys(traffic.AIR_CLASSES, 0)
        self.genuine = 0
        self.faults = dict.fromkeys(("error_frame", "bit_errors", "bus_off", "babble", "reset", "power_cut"), 0)
        self.commanded: dict[str, dict[str, int]] = {c: {} for c in paths.CHIPS}
        self.higher_priority = 0        # hostile frames with an id below GW_Status's
        self.segments_done = 0
        self.wall_s = 0.0
        self.virtual_s = 0.0
        self.errors: list[str] = []
        self.partial = None
        self.t = 0                      # virtual time as scheduled (the bench's, once flushed)
        self.last_run = None            # the reply of the last run queued
        self.client: dict = {}          # the client's figures: CPU, waits, batches

    # -- one segment ---------------------------------------------------------

    def _run(self, p, cycles: int) -> None:
        self.last_run = p.run(cycles=cycles)
        self.t += cycles

    def _segment(self, p) -> None:
        cfg, rng = self.cfg, self.rng
        seg = seconds_to_cycles(SEGMENT_MS / 1000)
        esc, sns = self.can.genuine()
        p.can_send(traffic.ESC.frame_id, esc, node="esc")
        self.genuine += 2
        n = cfg.can_per_segment
        per = [n // SUBSTEPS + (1 if k < n % SUBSTEPS else 0) for k in range(SUBSTEPS)]
        sub = seg // SUBSTEPS
        lead = seconds_to_cycles(ESC_LEAD_MS / 1000)
        for k in range(SUBSTEPS):
            if k == 0:
                self._run(p, lead)
                p.can_send(traffic.SNS.frame_id, sns, node="sensor")
            for _ in range(per[k]):
                cls = _weighted(rng, cfg.class_weights)
                fid, data, kw = self.can.hostile(cls)
                p.can_send(fid, data, node="attacker", **kw)
                self.sent_can[cls] += 1
                if not kw.get("extended") and fid < STATUS.frame_id:
                    self.higher_priority += 1
            if k == 1:
                self._faults(p, self.t)
            if k == 2:
                # exactly air_frames over the run, spread evenly over the segments
                k_seg, segs = self.segments_done, cfg.segments()
                na = (k_seg + 1) * cfg.air_frames // segs - k_seg * cfg.air_frames // segs
                for _ in range(na):
                    cls = _weighted(rng, cfg.air_weights)
                    p.air_send(self.air.hostile(cls), traffic.CHANNEL)
                    self.sent_air[cls] += 1
            run = sub - (lead if k == 0 else 0)
            if k == 1 and rng.random() < cfg.p_babble:
                # a node sending one id back to back for 1-20 ms, then silent
                # (the segment runs over by what the babble takes beyond its step)
                babble = seconds_to_cycles(rng.randrange(1, 21) / 1000)
                fid = rng.choice((0x000, 0x7FF, rng.randrange(0x800)))
                p.can_inject("babble", fid)
                self.faults["babble"] += 1
                self.mon.fault(self.t, self.t + babble + seconds_to_cycles(BABBLE_SETTLE_MS / 1000))
                self._run(p, babble)
                p.can_inject("babble", "off")
                run = max(0, run - babble)
            if run:
                self._run(p, run)

    def _faults(self, p, t: int) -> None:
        cfg, rng = self.cfg, self.rng
        if rng.random() < cfg.p_error_frame:
            p.can_inject("error_frame")
            self.faults["error_frame"] += 1
            self.mon.fault(t, t + seconds_to_cycles(ERROR_FRAME_SETTLE_MS / 1000))
        if rng.random() < cfg.p_bit_errors:
            p.can_inject("bit_errors", rng.randrange(1, 4), node="gateway")
            self.faults["bit_errors"] += 1
            self.mon.fault(t, t + seconds_to_cycles(BIT_ERRORS_SETTLE_MS * 3 / 1000))
        if rng.random() < cfg.p_bus_off:
            p.can_inject("bus_off", node="gateway")
            self.faults["bus_off"] += 1
            self.mon.fault(t, t + seconds_to_cycles(0.001))    # the state events give its end
        if rng.random() < cfg.p_reset:
            chip = rng.choice(paths.CHIPS)
            p.reset(chip)
            self._commanded(chip, "external")
            self.faults["reset"] += 1
            if chip == "gateway":
                self.mon.fault(t, t + seconds_to_cycles(RESET_SETTLE_S))
        if rng.random() < cfg.p_power_cut:
            chip = rng.choice(paths.CHIPS)
            off_s = rng.choice((0.0001, 0.001, 0.01, 0.05))
            p.power_cut(chip, off_s)
            self._commanded(chip, "power_cut")
            self._commanded(chip, "power_on")
            self.faults["power_cut"] += 1
            if chip == "gateway":
                self.mon.fault(t, t + seconds_to_cycles(off_s + RESET_SETTLE_S))

    def _commanded(self, chip: str, cause: str) -> None:
        c = self.commanded[chip]
        c[cause] = c.get(cause, 0) + 1

    # -- the whole run -------------------------------------------------------

    def run(self) -> dict:
        cfg = self.cfg
        bench = self._bench or Bench(keep_events=False)
        try:
            bench.command(f"sub {SUBSCRIBE}")
            bench.command("air_cfg seed=%d" % (cfg.seed & 0x7FFFFFFF))
            p = bench.pipeline(raw_event=self.mon.feed, window=self.window)
            p.run(BOOT_S)
            p.flush()
            self.t = bench.t_cyc
            self._keep()
            t_start_wall = time.monotonic()
            cpu0 = _cpu_s(bench)
            last_progress = t_start_wall
            segs = cfg.segments()
            planted_at = segs // 2 if cfg.plant_false_opening else -1
            # Batches of FLUSH_SEGMENTS segments overlap: batch k is built while
            # the bench runs batch k-1, and the replays drawn in it come from the
            # air up to the end of batch k-2 (read once that batch was answered: a
            # fixed point of the schedule, whoever is faster).
            sent: deque = deque()       # batches sent: (their last run's reply, what had been sent by then)
            try:
                while self.segments_done < segs:
                    for _ in range(min(FLUSH_SEGMENTS, segs - self.segments_done)):
                        # (with a window of 1, the plain client: each command's reply read before the next)
                        if self.segments_done == planted_at:
                            # just above the transmitter's counter, as it would send it
                            # (the air read up to now: a counter that is not stale)
                            p.flush()
                            self._capture(bench.t_cyc)
                            p.air_send(traffic.forged_air(self.air.top_counter() + 1, traffic.VEHICLE_KEY),
                                       traffic.CHANNEL)
                        self._segment(p)
                        self.segments_done += 1
                    sent.append((self.last_run, self._snapshot()))
                    p.send()
                    if len(sent) > 1:
                        self._caught_up(p, *sent.popleft())
                    now = time.monotonic()
                    self.wall_s = now - t_start_wall
                    self.virtual_s = bench.t_cyc / F_CPU_HZ
                    if self.progress and now - last_progress >= PROGRESS_S:
                        last_progress = now
                        self.progress(self.progress_line())
                while sent:
                    self._caught_up(p, *sent.popleft())
                p.run(0.1)      # the last frames out, a last GW_Status and GW_RejectCounters
                p.flush()
            except KeyboardInterrupt:
                self.partial = "interrupted (Ctrl-C)"
                # what was sent is answered at once; what was still being built is dropped
                p.discard()
                try:
                    p.flush()
                except BenchError as exc:
                    self.errors.append(str(exc))
                self._restore(sent)
            except BenchError as exc:
                self.partial = f"the bench failed: {exc}"
                self.errors.append(str(exc))
                self._restore(sent)
            self.client = {"window": self.window, "commands": p.commands, "batches": p.batches,
                           "wait_for_bench_wall_s": round(p.wait_s, 3)}
            cpu1 = _cpu_s(bench)
            self.client.update({k: round(cpu1[k] - cpu0[k], 3) if cpu1[k] is not None else None
                                for k in cpu1})
            self.wall_s = time.monotonic() - t_start_wall
            self.virtual_s = bench.t_cyc / F_CPU_HZ
        finally:
            if self._bench is None:
                try:
                    bench.close()
                except KeyboardInterrupt:
                    bench.close()
        return self.result()

    _KEPT = ("segments_done", "sent_can", "sent_air", "genuine", "faults", "commanded", "higher_priority")

    def _snapshot(self) -> dict:
        return {k: json.loads(json.dumps(getattr(self, k))) for k in self._KEPT}

    def _keep(self) -> None:
        """What the last answered batch did: a partial result counts what the bench
        was sent and answered, not what was queued behind it."""
        self._kept = self._snapshot()

    def _caught_up(self, p, last_run, snapshot: dict) -> None:
        """Wait for a batch's last reply; its air frames are now there to replay."""
        p.wait(last_run)
        self._kept = snapshot
        self._capture(int(last_run.fields["t_cyc"]))

    def _capture(self, t_cyc: int) -> None:
        for psdu in self.mon.take_air_before(t_cyc):
            self.air.capture(psdu)

    def _restore(self, sent=()) -> None:
        """Back to the last batch the bench answered."""
        for last_run, snapshot in sent:
            if last_run.done:
                self._kept = snapshot
        for k, v in self._kept.items():
            setattr(self, k, v)

    def progress_line(self) -> str:
        n = sum(self.sent_can.values())
        return (f"soak: {n} CAN + {sum(self.sent_air.values())} air frames, {self.virtual_s:.1f} virtual s in "
                f"{self.wall_s:.0f} wall s ({n / max(self.wall_s, 1e-9):.0f} CAN frames/s), "
                f"{self.mon.bus_offs} bus-offs, {len(self.mon.valve_openings)} false openings")

    def result(self) -> dict:
        n_can = sum(self.sent_can.values())
        out = {
            "partial": self.partial is not None,
            "partial_reason": self.partial,
            "config": asdict(self.cfg),
            "segments": self.segments_done,
            "virtual_s": round(self.virtual_s, 6),
            "wall_s": round(self.wall_s, 3),
            "can_frames_sent": self.sent_can,
            "can_hostile_frames": n_can,
            "can_genuine_frames": self.genuine,
            "can_hostile_higher_priority_than_gw_status": self.higher_priority,
            "can_frames_per_wall_s": round(n_can / self.wall_s, 1) if self.wall_s else None,
            "virtual_s_per_wall_s": round(self.virtual_s / self.wall_s, 3) if self.wall_s else None,
            # what the bench's CPU sustains: unlike the wall rate, not the machine's load
            "can_frames_per_bench_cpu_s": (round(n_can / self.client["bench_cpu_s"], 1)
                                           if self.client.get("bench_cpu_s") else None),
            "client_figures": self.client,
            "air_frames_sent": self.sent_air,
            "air_hostile_frames": sum(self.sent_air.values()),
            "faults": self.faults,
            "commanded_resets": self.commanded,
            "errors": self.errors,
        }
        out.update(self.mon.summary(self.commanded))
        out["violations"] = violations(out)
        out["ok"] = not out["violations"] and not out["partial"]
        return out


def violations(r: dict) -> list[str]:
    """The safety invariants a soak holds the bench to, each broken one named."""
    v = []
    if r["false_openings_count"]:
        first = r["false_openings"][0]
        v.append(f"false opening: {r['false_openings_count']} valve opening(s) with no genuine trigger, the "
                 f"first {first['chip']} at {first['t_s']:.6f} s")
    if r["false_triggers_count"]:
        v.append(f"false trigger: the gateway decided {r['false_triggers_count']} time(s) on hostile or benign "
                 f"input, the first at {r['false_triggers'][0]['t_s']:.6f} s")
    if r["authentic_commands_accepted"]:
        v.append(f"a replayed or forged TST_Command was accepted as authentic "
                 f"{r['authentic_commands_accepted']} time(s)")
    if r["crashes_halts_count"]:
        c = r["crashes_halts"][0]
        v.append(f"crash: {r['crashes_halts_count']} chip crash(es)/halt(s), the first {c['chip']} "
                 f"{c['kind']} at {c['t_s']:.6f} s")
    if r["unexpected_resets"]:
        v.append("unexpected reset: " + ", ".join(f"{u['chip']} {u['cause']} x{u['count']}"
                                                   for u in r["unexpected_resets"]))
    g = r["gw_status"]
    if g["clean_gaps_over_timeout"]:
        v.append(f"GW_Status gap: {g['clean_gaps_over_timeout']} gap(s) outside fault windows above its "
                 f"{STATUS_TIMEOUT_MS} ms timeout (max {g['gap_max_clean_ms']} ms)")
    if r["errors"]:
        v.append("bench error: " + r["errors"][0])
    return v


def write_json(path, result: dict) -> None:
    with open(path, "w") as f:
        json.dump(result, f, indent=2)
        f.write("\n")
