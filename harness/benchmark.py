"""``python -m harness benchmark [--json OUT] [--quick]`` (also ``make bench``).

Measures, in one run on this machine (docs/performance.md says how and why):

1. the bench's speed, virtual seconds per wall second, with 1, 3 and 6 chips,
   with the project's images (idle chips sleep) and with busy-loop images, at
   the default quantum; chips not measured run an image that halts at once
   (the bench never steps a halted chip again, so they cost nothing);
2. the baseline: a fixed amount of busy work under the plain ``simavr`` command
   of the installed package and, in the same run, under the bench with one
   busy chip; the ratio of the bench's speed to simavr's;
3. closed-loop throughput: library scenarios per wall minute, and the share of
   wall time spent in the bench, in the plant and in the harness;
4. the trigger latency distribution (issues 6 and 16): CCRs 50 km/h with 50 % CAN
   load at no, 10 % and 30 % radio loss over many runs, the sensor's phase varied
   from run to run; median, 99th percentile and maximum per wheel and of the
   slowest wheel, the stages, and the floor computed from the frame lengths, the
   SPI clock and the AES block time, with the median's ratio to it;
5. sweep throughput (docs/sweeps.md): ccrs_50 runs (closed loop plus baseline,
   the sensor's phase varied) per wall minute on the embedded Dask cluster with
   1 and 2 workers, the scaling efficiency, and the same runs each as a fresh
   ``python -m harness run`` process (what a worker's reuse saves).
6. the wheel model (plant/chassis.py) alone: the wall time of a 6 s scenario that
   brakes for its last 2 s, and per simulated second of braking (issue 17).

Wall-clock figures depend on the machine and its load; they are reported, not
asserted (the test suite checks virtual-time figures only), together with the
machine (CPU model, cores, kernel) and its load average at the start and the end.
Every figure is one key with its unit in the name (UNITS).
"""
from __future__ import annotations

import datetime
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

from . import cosim, paths, scenario
from .bench import Bench, ChipError, F_CPU_HZ

PARK = {"gateway": paths.test_image("sleep_cli"),
        **{c: paths.test_image("park_atmega128rfa1") for c in paths.CHIPS[1:]}}
BUSY = {"gateway": paths.test_image("busy_at90can128"),
        **{c: paths.test_image("busy_atmega128rfa1") for c in paths.CHIPS[1:]}}
BUSY_FIXED = paths.test_image("busy_fixed_atmega128rfa1")
ACTIVE = {1: paths.CHIPS[:1], 3: paths.CHIPS[:3], 6: paths.CHIPS}
SIMAVR_MCU = "atmega128rfa1"


def _images(n: int, busy: bool) -> dict:
    imgs = dict(PARK)
    for chip in ACTIVE[n]:
        imgs[chip] = BUSY[chip] if busy else paths.DEFAULT_IMAGES[chip]
    return imgs


def _settle(b: Bench) -> None:
    """Run until every parked chip has halted (each halt is reported once)."""
    for _ in range(len(paths.CHIPS) + 1):
        try:
            b.run(0.005)
            return
        except ChipError:
            continue


def bench_speed(n: int, busy: bool, seconds: float) -> dict:
    with Bench(_images(n, busy), keep_events=False) as b:
        b.subscribe()
        _settle(b)
        w = time.perf_counter()
        b.run(seconds)
        wall = time.perf_counter() - w
        st = b.stats()
    return {"virtual_s_per_wall_s": round(seconds / wall, 3), "quantum_cyc": int(st["quantum_cyc"])}


#: the campaign of issue 13: 2.6e7 CAN frames over 9457 virtual s
CLIENT_FRAMES_PER_VIRTUAL_S = 2750
CLIENT_SUBSCRIBE = "uart,pin,pwm,reset,frame,state,power"      # the soak's (harness/soak/run.py)


def client_stream(frames: int) -> dict:
    """The Bench client at the campaign's density: hostile-looking CAN frames
    (random 11-bit ids above GW_Status's, 8 random bytes) at 2750 per virtual
    second, each one can_tx and one run, through Bench.pipeline() with the soak's
    window and subscription, the event lines taken raw; wall s from the first
    command to the last reply, and the CPU s of this process and of the bench;
    on Linux also the bench's wall share spent waiting for a CPU (the load) and
    blocked (on the client: nothing to read, or its output pipe full)."""
    import random
    import resource

    from .soak.run import WINDOW

    def cpu() -> float:
        r = resource.getrusage(resource.RUSAGE_SELF)
        return r.ru_utime + r.ru_stime
    def sched(pid: int) -> tuple[float, float] | None:
        """(s on a CPU, s waiting for one) of a process (Linux /proc/PID/schedstat)"""
        try:
            on_cpu, waiting = open(f"/proc/{pid}/schedstat").read().split()[:2]
        except (OSError, ValueError):
            return None
        return int(on_cpu) / 1e9, int(waiting) / 1e9
    rng = random.Random(1)
    gap = round(F_CPU_HZ / CLIENT_FRAMES_PER_VIRTUAL_S)
    with Bench(keep_events=False) as b:
        b.subscribe(*CLIENT_SUBSCRIBE.split(","))
        b.run(0.5)                                      # booted
        seen = [0]

        def count(line: str) -> None:
            seen[0] += " can frame " in line and " src=attacker " in line
        s0 = sched(b._proc.pid)
        t0, c0, bc0 = time.perf_counter(), cpu(), b.process_cpu_s()
        with b.pipeline(window=WINDOW, raw_event=count) as p:
            for _ in range(frames):
                p.can_send(rng.randrange(0x0A1, 0x800), rng.randbytes(8), node="attacker")
                p.run(cycles=gap)
        wall, client, bench = time.perf_counter() - t0, cpu() - c0, b.process_cpu_s() - bc0
        s1 = sched(b._proc.pid)
    # the bench's wall time: executing, waiting for a CPU (the machine's load) or
    # blocked (nothing to read from the client, or its output pipe full)
    shares = {}
    if s0 and s1:
        runq = s1[1] - s0[1]
        shares = {"client_bench_runqueue_wall_share": round(runq / wall, 3),
                  "client_bench_blocked_wall_share": round(max(0.0, wall - (s1[0] - s0[0]) - runq) / wall, 3)}
    return {"client_frames_count": frames,
            "client_frames_on_bus_count": seen[0],
            "client_frames_per_wall_s": round(frames / wall, 1),
            "client_virtual_s_per_wall_s": round(frames * gap / F_CPU_HZ / wall, 3),
            "client_frames_per_client_cpu_s": round(frames / max(client, 1e-9), 1),
            "client_frames_per_bench_cpu_s": round(frames / max(bench, 1e-9), 1),
            "client_wait_for_bench_wall_share": round(p.wait_s / wall, 3), **shares}


def simavr_baseline() -> dict:
    """The same fixed work under plain simavr and under the bench (one busy chip)."""
    simavr = shutil.which("simavr")
    if simavr is None:
        return {"simavr_error": "the simavr command is not installed"}
    w = time.perf_counter()
    subprocess.run([simavr, "-m", SIMAVR_MCU, "-f", str(F_CPU_HZ), str(BUSY_FIXED)],
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False, timeout=600)
    wall_simavr = time.perf_counter() - w
    imgs = dict(PARK)
    imgs["transmitter"] = BUSY_FIXED
    with Bench(imgs, keep_events=False) as b:
        b.subscribe("halt")
        _settle(b)
        w = time.perf_counter()
        halted_at = None
        while halted_at is None:
            try:
                b.run(1.0)
            except ChipError as e:
                if e.chip == "transmitter":
                    halted_at = e.t_cyc
        wall_bench = time.perf_counter() - w
    virtual = halted_at / F_CPU_HZ
    return {"simavr_work_virtual_s": round(virtual, 3),
            "simavr_1chip_virtual_s_per_wall_s": round(virtual / wall_simavr, 3),
            "bench_1chip_busy_fixed_virtual_s_per_wall_s": round(virtual / wall_bench, 3),
            "simavr_1chip_ratio": round(wall_simavr / wall_bench, 3)}


def throughput(names: list[str]) -> dict:
    wall = {"bench": 0.0, "plant": 0.0}
    t0 = time.perf_counter()
    for name in names:
        keep = []
        cosim.run(scenario.load(scenario.LIBRARY / f"{name}.toml"), keep=keep)
        for k in wall:
            wall[k] += keep[0].wall_s[k]
    total = time.perf_counter() - t0
    return {"scenarios_per_wall_min": round(60 * len(names) / total, 2),
            "wall_share_bench": round(wall["bench"] / total, 3),
            "wall_share_plant": round(wall["plant"] / total, 3),
            "wall_share_harness": round(1 - (wall["bench"] + wall["plant"]) / total, 3),
            "scenarios": len(names)}


def wheel_model_cost() -> dict:
    """The wheel model alone (plant/chassis.py, no bench): a 6 s ccrs-like run (50 km/h,
    braking from 4 s, stationary target 80 m ahead, 10 ms calls as the co-simulation makes)
    and the wall time per simulated second of braking (the part that is stepped)."""
    from plant.chassis import WheeledScene, WheeledVehicle
    from plant.vehicle import Vehicle, fitted_pressure_model

    ego = WheeledVehicle(50.0, pressure_model=fitted_pressure_model())
    ego.brake(4.0, 15.0, 0.15)
    sc = WheeledScene(ego, Vehicle.obstacle(0.0), gap_m=80.0)
    w = time.perf_counter()
    for k in range(1, 601):
        sc.advance_to(k * 0.01)
    wall = time.perf_counter() - w
    braking = (sc.standstill_s[0] or sc.t[-1]) - 4.0
    return {"wheel_model_6s_scenario_wall_s": round(wall, 4),
            "wheel_model_per_braking_virtual_s_wall_s": round(wall / braking, 4),
            "wheel_model_steps_count": sc.steps}


def machine() -> dict:
    """What the figures were measured on; wall figures mean little without it."""
    cpu = ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"machine_host": platform.node(), "machine_arch": platform.machine(),
            "machine_cpu_model": cpu or platform.processor() or "unknown",
            "machine_cpu_cores_count": os.cpu_count(), "machine_kernel": platform.release(),
            "python_version": platform.python_version()}


def _loadavg(when: str) -> dict:
    # the kernel's load average: runnable (and uninterruptible) tasks
    one, five, fifteen = os.getloadavg()
    return {f"machine_load_avg_1min_at_{when}_tasks": round(one, 2),
            f"machine_load_avg_5min_at_{when}_tasks": round(five, 2),
            f"machine_load_avg_15min_at_{when}_tasks": round(fifteen, 2)}


def _pct(xs: list[float], p: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, max(0, round(p * len(xs)) - 1))]


#: the latency runs start this much later in ccrs_50 (the gap shortened by the distance the
#: ego covers meanwhile, the braking moved as much earlier): the trigger then comes at about
#: 0.29 s instead of 3.09 s, after the chips' boot and their counter reservations (0.1 s),
#: with the same speeds and the same decision; LATENCY_DURATION_S leaves the unicast phase
#: room (a rim that missed every copy is reached 17-30 ms later, docs/radio_protocol.md 3)
LATENCY_SKIP_S = 2.8
LATENCY_DURATION_S = 0.6
#: the floor's figures (latency_floor): IEEE 802.15.4-2006 O-QPSK at 2.4 GHz, 62.5 ksymbol/s,
#: 2 symbols per octet (32 us an octet) for the PHY's SHR + PHR (4 preamble, 1 SFD, 1 PHR);
#: the PSDU at the chain's 1000 kb/s High Data Rate Mode (8 us an octet; ATmega128RFA1
#: datasheet "High Data Rate Modes", firmware/common/trx.h TRX_PSDU_RATE);
#: the gateway's SPI at fosc/4 (AT90CAN128 datasheet, "SPI": 4 MHz at 16 MHz); one AES-128
#: block on the TRX24's engine (ATmega128RFA1 datasheet, "Security Module (AES)": 24 us)
OCTET_US = 32.0
PHY_OVERHEAD_OCTETS = 6
PSDU_RATE_KBPS = 1000
PSDU_OCTET_US = 8 * 1000 / PSDU_RATE_KBPS
SPI_CLOCK_HZ = 4_000_000
SPI_TRIGGER_FRAME_BYTES = 8          # START, LEN, CMD, SEQ, event, mask, CRC-16 (docs/radio_protocol.md 1)
AES_BLOCK_US = 24.0
#: a wheel later than this after the deciding frame missed every burst copy (the eight copies
#: end by 4.5 ms; the unicast phase begins when the four confirmation slots are over, 13 ms
#: after the burst, docs/radio_protocol.md 3)
UNICAST_PHASE_MIN_MS = 10.0
AES_BLOCK_BYTES = 16
TRIGGER_HEADER_OCTETS = 14           # FCF, seq, PAN, dst, src, security control, frame counter
TRIGGER_PAYLOAD_OCTETS = 4
MIC_OCTETS = 8
FCS_OCTETS = 2


def latency_floor() -> dict:
    """What no firmware can beat on this chain: the TRIGGER's SPI frame at the SPI clock, the
    secured trigger frame on air, and the rim's MIC check (CCM*: B0, the authentication
    blocks of l(a) || a, and A0 for the MIC's key stream) at the AES engine's block time.
    No interrupt entry, no decision, no frame-buffer copy: those are the firmware's share."""
    psdu = TRIGGER_HEADER_OCTETS + TRIGGER_PAYLOAD_OCTETS + MIC_OCTETS + FCS_OCTETS
    a_len = TRIGGER_HEADER_OCTETS + TRIGGER_PAYLOAD_OCTETS
    blocks = 1 + -(-(2 + a_len) // AES_BLOCK_BYTES) + 1
    spi_ms = SPI_TRIGGER_FRAME_BYTES * 8 / SPI_CLOCK_HZ * 1e3
    air_ms = (PHY_OVERHEAD_OCTETS * OCTET_US + psdu * PSDU_OCTET_US) / 1e3
    aes_ms = blocks * AES_BLOCK_US / 1e3
    return {"floor_trigger_psdu_count": psdu, "floor_spi_trigger_ms": round(spi_ms, 4),
            "floor_air_time_ms": round(air_ms, 4), "floor_mic_aes_blocks_count": blocks,
            "floor_mic_check_ms": round(aes_ms, 4), "floor_total_ms": round(spi_ms + air_ms + aes_ms, 4)}


#: the latency sample's gap shift wraps after this many sensor periods of closing
#: (5 x 10 ms x 13.9 m/s = 0.69 m: test_latency's 8 runs at 7 x 13.7 mm steps are within it)
LATENCY_PHASE_SPAN_PERIODS = 5


def latency_scenario(k: int, load: float = 0.5, loss: float = 0.0) -> scenario.Scenario:
    """Run k of the latency sample: ccrs_50 from LATENCY_SKIP_S on, the sensor's phase
    against the load moved by 13.7 mm of initial gap per run, radio seed k + 1. The shift
    wraps after LATENCY_PHASE_SPAN_PERIODS sensor periods of closing (the phase repeats with
    each period): unwrapped, 1000 runs moved the gap by 13.7 m and the trigger of run 305 on
    past the run's end (the full preset counted 695 runs without all four valves)."""
    base = scenario.load(scenario.LIBRARY / "ccrs_50.toml")
    closing_mps = (base["ego"]["speed_kmh"] - base["obstacle"]["speed_kmh"]) / 3.6
    span_m = LATENCY_PHASE_SPAN_PERIODS * closing_mps * base["sensor"]["period_s"]
    v = {s: dict(d) for s, d in base.values.items()}
    v[""]["duration_s"] = LATENCY_DURATION_S
    v["can"]["background_load"] = load
    v["radio"]["frame_loss"] = loss
    v["radio"]["seed"] = k + 1
    v["ego"]["brake_start_s"] = base["ego"]["brake_start_s"] - LATENCY_SKIP_S
    v["obstacle"]["gap_m"] = (base["obstacle"]["gap_m"] - base["ego"]["speed_kmh"] / 3.6 * LATENCY_SKIP_S
                              + (k * 0.0137) % span_m)    # the sensor's phase
    return scenario.Scenario(base.path, v)


def latency(runs: int, load: float = 0.5, loss: float = 0.0) -> dict:
    per_wheel = {w: [] for w in cosim.WHEELS}
    stages: dict[str, list[float]] = {}
    slowest, missing = [], 0
    for k in range(runs):
        s = cosim.run(latency_scenario(k, load, loss))
        lat = s["latency_ms"]
        for name, x in s["stages_ms"].items():
            stages.setdefault("rx_end_to_valve" if name.startswith("rx_end_to_valve") else name, []).append(x)
        if len(lat) < 4:
            missing += 1
            continue
        for w, x in lat.items():
            per_wheel[w].append(x)
        slowest.append(max(lat.values()))
    out = {"runs": runs, "background_load": load, "frame_loss": loss, "runs_without_all_four": missing,
           "latency_rims_after_burst_count": sum(x > UNICAST_PHASE_MIN_MS for xs in per_wheel.values() for x in xs)}
    if slowest:
        out["latency_slowest_wheel_median_ms"] = round(statistics.median(slowest), 4)
        out["latency_slowest_wheel_p99_ms"] = round(_pct(slowest, 0.99), 4)
        out["latency_slowest_wheel_max_ms"] = round(max(slowest), 4)
        floor = latency_floor()["floor_total_ms"]
        out["latency_slowest_wheel_median_to_floor_ratio"] = round(statistics.median(slowest) / floor, 3)
        for w, xs in per_wheel.items():
            out[f"latency_{w}_median_ms"] = round(statistics.median(xs), 4)
            out[f"latency_{w}_p99_ms"] = round(_pct(xs, 0.99), 4)
            out[f"latency_{w}_max_ms"] = round(max(xs), 4)
    for name, xs in stages.items():
        out[f"latency_stage_{name}_median_ms"] = round(statistics.median(xs), 4)
        out[f"latency_stage_{name}_max_ms"] = round(max(xs), 4)
    return out


def sweep_throughput(runs: int, workers: int) -> dict:
    """``runs`` ccrs_50 runs as a sweep on an embedded cluster of ``workers``:
    runs per wall minute from the first submission to the last row (the
    cluster's start is not in it; each worker's first run, with its imports, is)."""
    import io
    import tempfile

    from .sweep import engine, spec
    text = (f'name = "benchmark"\nbase = "ccrs_50"\n[axes]\n'
            f'obstacle.gap_m = {{from = 55.56, to = {55.56 + (runs - 1) * 0.0137!r}, step = 0.0137}}\n')
    sw = spec.parse(text, "<benchmark sweep>")
    with tempfile.TemporaryDirectory(prefix="sweep-benchmark-") as d:
        s = engine.run(sw, Path(d), workers=workers, tty=False, stream=io.StringIO())
    return {"runs": len(sw.runs), "runs_per_wall_min": s["runs_per_wall_min"], "failed": s["counts"]["failed"],
            "cpu_s_per_run": s["cpu_s_per_run"], "bench_cpu_s_per_run": s["bench_cpu_s_per_run"]}


def fresh_process_throughput(runs: int) -> dict:
    """The same runs, each a new ``python -m harness run`` process: nothing reused."""
    import tempfile
    t0 = time.perf_counter()
    base = (scenario.LIBRARY / "ccrs_50.toml").read_text()
    with tempfile.TemporaryDirectory(prefix="sweep-benchmark-") as d:
        for k in range(runs):
            f = Path(d) / f"r{k}.toml"
            f.write_text(base.replace("gap_m = 55.56", f"gap_m = {55.56 + k * 0.0137!r}"))
            subprocess.run([sys.executable, "-m", "harness", "run", str(f)], check=True,
                           stdout=subprocess.DEVNULL, cwd=paths.ROOT)
    return {"runs_per_wall_min": round(60 * runs / (time.perf_counter() - t0), 2)}


#: what a run measures: bench seconds (project images, busy images) per speed
#: figure, the simavr baseline or not, the closed-loop scenarios (None: the
#: whole library), latency runs per radio loss setting, and the loss settings (the first,
#: no loss, under the keys latency_*, the others under latency_loss<percent>_*)
PRESETS = {
    "full": {"speed_s": (5.0, 2.0), "simavr": True, "scenarios": None, "latency_runs": 1000,
             "latency_losses": (0.0, 0.1, 0.3), "sweep_runs": 24, "fresh_runs": 6, "client_frames": 100_000},
    "quick": {"speed_s": (0.5, 0.2), "simavr": False, "scenarios": ["ccrs_50", "nt_ghost_frame"],
              "latency_runs": 3, "latency_losses": (0.0, 0.1, 0.3), "sweep_runs": 4, "fresh_runs": 2,
              "client_frames": 10_000},
}

#: the unit suffixes a figure's key ends with (tests/test_benchmark.py checks)
UNITS = ("_virtual_s_per_wall_s", "_per_wall_min", "_virtual_s", "_wall_s", "_cpu_s", "_ms", "_cyc",
         "_ratio", "_share", "_count", "_tasks")


def run(quick: bool = False, progress=print, preset: dict | None = None) -> dict:
    p = preset or PRESETS["quick" if quick else "full"]
    t0 = time.perf_counter()
    out = {"date_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
           "quick": quick, **machine(), **_loadavg("start")}
    try:
        out["firmware_build_id"] = paths.build_id()
    except OSError:
        out["firmware_build_id"] = "unknown"
    for n in (1, 3, 6):
        progress(f"bench speed, {n} chip(s)")
        sp = bench_speed(n, False, p["speed_s"][0])
        out[f"bench_{n}chip_project_images_virtual_s_per_wall_s"] = sp["virtual_s_per_wall_s"]
        out[f"bench_{n}chip_busy_images_virtual_s_per_wall_s"] = bench_speed(n, True, p["speed_s"][1])["virtual_s_per_wall_s"]
        out["quantum_cyc"] = sp["quantum_cyc"]
    if p.get("client_frames"):
        progress(f"the Bench client at the campaign's density, {p['client_frames']} CAN frames")
        out.update(client_stream(p["client_frames"]))
    if p["simavr"]:
        progress("baseline: plain simavr")
        out.update(simavr_baseline())
    progress("closed-loop throughput")
    names = p["scenarios"] or [q.stem for q in scenario.library()]
    tp = throughput(names)
    out["scenarios_per_wall_min"] = tp["scenarios_per_wall_min"]
    out["throughput_scenarios_count"] = tp["scenarios"]
    for part in ("bench", "plant", "harness"):
        out[f"throughput_{part}_wall_share"] = tp[f"wall_share_{part}"]
    progress("wheel model")
    out.update(wheel_model_cost())
    out.update(latency_figures(p["latency_runs"], p.get("latency_losses", (0.0,)), progress))
    if p.get("sweep_runs"):
        rate = {}
        for n in (1, 2):
            progress(f"sweep throughput, {n} worker(s)")
            st = sweep_throughput(p["sweep_runs"], n)
            rate[n] = st["runs_per_wall_min"]
            out[f"sweep_{n}worker{'s' if n > 1 else ''}_runs_per_wall_min"] = rate[n]
            out[f"sweep_{n}worker{'s' if n > 1 else ''}_failed_runs_count"] = st["failed"]
            # CPU seconds a run costs (its worker process and its simbench): robust on a busy machine
            out[f"sweep_{n}worker{'s' if n > 1 else ''}_run_cpu_s"] = st["cpu_s_per_run"]
            out[f"sweep_{n}worker{'s' if n > 1 else ''}_run_bench_cpu_s"] = st["bench_cpu_s_per_run"]
        out["sweep_runs_count"] = p["sweep_runs"]
        out["sweep_scaling_efficiency_ratio"] = round(rate[2] / (2 * rate[1]), 3)
        progress("the same runs as fresh processes")
        out["sweep_fresh_process_runs_per_wall_min"] = fresh_process_throughput(p["fresh_runs"])["runs_per_wall_min"]
        out["sweep_fresh_process_runs_count"] = p["fresh_runs"]
    out.update(_loadavg("end"))
    out["benchmark_wall_s"] = round(time.perf_counter() - t0, 1)
    return out


def latency_figures(runs: int, losses=(0.0,), progress=print) -> dict:
    """The floor, then the latency sample at each loss setting."""
    out = dict(latency_floor())
    for loss in losses:
        progress(f"trigger latency, {loss:.0%} radio loss, {runs} runs")
        prefix = "latency_" if loss == 0 else f"latency_loss{round(100 * loss)}_"
        out.update(_latency_keys(prefix, latency(runs, loss=loss)))
    return out


def _latency_keys(prefix: str, lat: dict) -> dict:
    """latency()'s figures under prefix, the run's settings with their units."""
    out = {f"{prefix}runs_count": lat["runs"],
           f"{prefix}runs_without_all_four_count": lat["runs_without_all_four"],
           f"{prefix}can_background_load_share": lat["background_load"],
           f"{prefix}radio_frame_loss_share": lat["frame_loss"]}
    for k, v in lat.items():
        if k.startswith("latency_"):
            key = prefix + k[len("latency_"):]
            out[key if key.endswith(UNITS) else key + "_ms"] = v
    return out


def main(json_out: str | None, quick: bool) -> int:
    import sys
    res = run(quick, progress=lambda m: print(f"benchmark: {m}", file=sys.stderr))
    text = json.dumps(res, indent=2)
    if json_out:
        with open(json_out, "w") as f:
            f.write(text + "\n")
    print(text)
    return 0
