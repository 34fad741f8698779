"""Closed-loop examples of the decision on measured time (issue 12): short
scenarios (bench + plant, harness/cosim.py) that start a few hundred ms before
the collision becomes inevitable, with the sensor's period, jitter, dropout
and noise and the CAN load drawn at random, each judged against the oracle's
window over the frames as they were on the bus (oracle.trigger_window).

``tests/test_closed_loop_timing.py`` runs a small hypothesis sample of them;
the campaign outside the suite:

    .venv/bin/python -m harness.timing_campaign -n 1000 --seed 1 --out campaign.jsonl

prints the distribution of the trigger time minus the window's start (median,
p99, max, in ms and in sensor periods) and the missed and false triggers.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass

import numpy as np

from . import cosim, dbc, oracle, scenario

KMH = 1 / 3.6
SNS, ESC = dbc.message("SNS_Object"), dbc.message("ESC_VehicleDynamics")
SENSOR_TIMEOUT_S = SNS.dbc.attributes["TimeoutCycles"].value * SNS.cycle_time / 1000
EARLY_SHARE = 0.5                 # rx_check.h: a frame sooner than half the cycle is dropped
# From the deciding frame's end on the bus to the TRIGGER on the SPI: the
# criterion (<= 1.33 ms, docs/decision.md) stretched by the CAN interrupts of
# up to 80 % load, and the frames the main loop drains before it; 5 ms is
# three times what the benchmark measures at 50 % load (1.5 ms).
PROCESSING_BUDGET_S = 0.005
LEAD_S = (0.3, 0.5)               # the window starts this long after the scenario (boot: ~0.1 s)
TAIL_S = 0.6                      # simulated past the lead


@dataclass(frozen=True)
class Example:
    speed_kmh: float
    obstacle: str                 # stationary, slower, braking
    obstacle_speed_kmh: float
    obstacle_decel_mps2: float
    ego_brake_mps2: float         # 0: the ego does not brake
    period_s: float
    jitter_s: float
    dropout: float
    noise_m: float
    load: float
    lead_s: float
    seed: int


def clamp_jitter(period_s: float, jitter_s: float) -> float:
    """Jitter up to 20 % of the period, and no interval beyond the DBC's
    timeout (such a frame is Late by design, outside the decision) nor below
    the early share (a frame that early is not part of the sequence)."""
    return max(0.0, min(jitter_s, 0.2 * period_s, (SENSOR_TIMEOUT_S - period_s) / 2 - 1e-4,
                        (period_s - EARLY_SHARE * SNS.cycle_time / 1000) / 2 - 1e-4))


def gap_for(ex: Example) -> float:
    """The initial gap at which the window starts lead_s in, for an ego at
    constant speed: what ego and obstacle close in lead_s, plus the gap c the
    criterion needs then (its minimum gap is gap - c for the speeds at that
    instant). An ego that brakes comes later into it, or never."""
    v, v_o, d_o, t = ex.speed_kmh * KMH, ex.obstacle_speed_kmh * KMH, ex.obstacle_decel_mps2, ex.lead_s
    t_o = min(t, v_o / d_o) if d_o > 0 else t
    x_o = v_o * t_o - 0.5 * d_o * t_o * t_o
    c = -oracle.min_gap(v, 0.0, 0.0, max(0.0, v_o - d_o * t), d_o).min_gap_m
    return max(1.0, v * t - x_o + c)


def scenario_of(ex: Example) -> scenario.Scenario:
    brake = f"brake_start_s = 0.0\nbrake_decel_mps2 = {ex.ego_brake_mps2}" if ex.ego_brake_mps2 > 0 else ""
    obst_brake = (f"brake_start_s = 0.0\nbrake_decel_mps2 = {ex.obstacle_decel_mps2}"
                  if ex.obstacle == "braking" else "")
    text = f"""
name = "timing_example"
duration_s = {ex.lead_s + TAIL_S}
[ego]
speed_kmh = {ex.speed_kmh}
{brake}
[obstacle]
gap_m = {gap_for(ex)}
speed_kmh = {ex.obstacle_speed_kmh}
{obst_brake}
[sensor]
period_s = {ex.period_s}
jitter_s = {ex.jitter_s}
dropout = {ex.dropout}
distance_noise_m = {ex.noise_m}
seed = {ex.seed}
[can]
background_load = {ex.load}
"""
    return scenario.parse(text, "timing_example.toml")


def bus_frames(sim) -> list[oracle.SensorFrame]:
    """The sensor frames as the gateway got them: each SNS_Object frame (its
    end on the bus) with the last ESC_VehicleDynamics that ended before it,
    extrapolated by its acceleration over its age (the gateway's pairing,
    docs/decision.md), decoded by cantools."""
    esc = None
    out = []
    for e in sim.bench.can_frames():
        src = e.fields.get("src")
        if src not in (cosim.SENSOR_NODE, cosim.ESC_NODE):
            continue
        data = bytes.fromhex(str(e.fields["data"]))
        if src == cosim.ESC_NODE:
            esc = (e.t_s, ESC.decode(data, decode_choices=False))
            continue
        s = SNS.decode(data, decode_choices=False)
        if esc is None or esc[1]["ESC_DriveDirection"] != 1:
            out.append(oracle.SensorFrame(e.t_s, False))
            continue
        t_esc, d = esc
        v = max(0.0, d["ESC_VehicleSpeed"] + d["ESC_LongAccel"] * (e.t_s - t_esc))
        out.append(oracle.SensorFrame(e.t_s, s["SNS_ObjValid"] == 1 and s["SNS_ObjQuality"] >= 30, v,
                                      d["ESC_LongAccel"], s["SNS_ObjDistance"], s["SNS_ObjRelSpeed"],
                                      s["SNS_ObjRelAccel"]))
    return out


def run_example(ex: Example) -> dict:
    """Run one example closed loop; the verdict against the oracle's window."""
    sc = scenario_of(ex)
    sim = cosim.CoSim(sc)
    try:
        sim.run()
        a = cosim.analyse(sim)
        w = oracle.trigger_window(bus_frames(sim))
    finally:
        sim.close()
    t = a["trigger_time_s"]
    res = {"example": asdict(ex), "triggered": a["triggered"], "trigger_s": t,
           "window": [w.t_start_s, w.t_end_s, w.t_latest_s], "verdict": "ok"}
    if t is not None and (w.t_start_s is None or t < w.t_start_s):
        res["verdict"] = "false"            # before the window, or without one
    elif w.t_latest_s is not None and w.t_latest_s + PROCESSING_BUDGET_S <= sc.duration_s:
        if t is None or t > w.t_latest_s + PROCESSING_BUDGET_S:
            res["verdict"] = "missed"       # none, or later than the window allows
    if t is not None and w.t_start_s is not None:
        res["delay_ms"] = (t - w.t_start_s) * 1000
        res["delay_periods"] = (t - w.t_start_s) / ex.period_s
    return res


def draw(rng: np.random.Generator, seed: int) -> Example:
    v = float(rng.uniform(10, 160))
    kind = str(rng.choice(["stationary", "slower", "braking"]))
    v_o = 0.0 if kind == "stationary" else float(rng.uniform(0.2, 0.8 if kind == "slower" else 1.0)) * v
    d_o = float(rng.uniform(2.0, 8.0)) if kind == "braking" else 0.0
    period = float(rng.uniform(0.010, SENSOR_TIMEOUT_S))
    return Example(v, kind, v_o, d_o, float(rng.uniform(3.0, 9.0)) if rng.random() < 0.3 else 0.0, period,
                   clamp_jitter(period, float(rng.uniform(0, 0.2)) * period), float(rng.uniform(0, 0.3)),
                   float(rng.uniform(0, 0.1)), float(rng.uniform(0, 0.8)), float(rng.uniform(*LEAD_S)), seed)


def summary(results: list[dict]) -> str:
    d_ms = np.array([r["delay_ms"] for r in results if "delay_ms" in r])
    d_p = np.array([r["delay_periods"] for r in results if "delay_periods" in r])
    bad = {k: sum(r["verdict"] == k for r in results) for k in ("missed", "false")}
    lines = [f"{len(results)} examples, {int(sum(r['triggered'] for r in results))} triggered, "
             f"missed {bad['missed']}, false {bad['false']}"]
    if len(d_ms):
        lines.append("trigger - window start: median {:.2f} ms, p99 {:.2f} ms, max {:.2f} ms; "
                     "median {:.2f}, p99 {:.2f}, max {:.2f} sensor periods".format(
                         np.median(d_ms), np.percentile(d_ms, 99), d_ms.max(),
                         np.median(d_p), np.percentile(d_p, 99), d_p.max()))
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m harness.timing_campaign", description=__doc__.split("\n\n")[0])
    ap.add_argument("-n", type=int, default=100, help="examples")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", help="JSON lines, one per example (appended as they finish)")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    results = []
    out = open(args.out, "a") if args.out else None
    try:
        for k in range(args.n):
            r = run_example(draw(rng, int(rng.integers(0, 2**31 - 1))))
            results.append(r)
            if out:
                out.write(json.dumps(r) + "\n")
                out.flush()
            if r["verdict"] != "ok":
                print(f"example {k}: {r['verdict']}: {json.dumps(r)}", file=sys.stderr)
    except KeyboardInterrupt:
        print(f"interrupted after {len(results)} examples: the figures below are partial", file=sys.stderr)
    finally:
        if out:
            out.close()
    print(summary(results))
    return 0 if all(r["verdict"] == "ok" for r in results) and results else 1


if __name__ == "__main__":
    sys.exit(main())
