"""The verdict of one run: the scenario's ``[expect]``, the oracle's window for
the decision, and a latency limit (docs/sweeps.md "Judging").

The window (issue 6, docs/decision.md): over the frames the sensor actually
sent and the gateway could trust (valid, not a ghost, before the sensor goes
stale or the target leaves, the ego forward at or above the gateway's speed
threshold), the first instant at which the oracle's minimum gap under maximal
braking is at most +0.3 m opens it, the first at which it is at most -0.3 m
closes it. A trigger must come no earlier than the opening and no later than
the closing plus one sensor period plus 15 ms; without an opening, no trigger.

``decision_window`` is the one place that computes the window: where the
oracle grows a window helper of its own (the decision-timing issue), this
function calls it.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

from .. import oracle, paths

#: the gateway's plausibility threshold, read from the firmware's header
_GW_LOGIC_H = paths.ROOT / "firmware" / "gateway" / "gw_logic.h"
GATEWAY_MIN_SPEED_KMH = float(re.search(r"#define\s+GW_MIN_SPEED_KMH\s+(\d+)u",
                                        _GW_LOGIC_H.read_text()).group(1))
GHOST_TOLERANCE_M = 1.0       # a frame this far from the truth is a ghost, not the target
OUTCOMES = ("triggered", "not_triggered", "missed", "false", "failed")


@dataclass(frozen=True)
class Window:
    open_s: float | None      # the first frame with minimum gap <= +band
    close_s: float | None     # the first frame with minimum gap <= -band
    frames: int               # frames considered
    oracle_calls: int         # frames integrated (the others were far from the band)


def decision_window(sim, sc, band_m: float) -> Window:
    """The oracle's window over the frames ``sim`` (a finished harness.cosim.CoSim) sent."""
    horizon = min(x for x in (sc["obstacle"]["leave_lane_s"], sc["sensor"]["stop_at_s"],
                              sc["sensor"]["invalid_from_s"], sc.duration_s) if x is not None)
    scene = sim.plant.scene
    if scene.collision is not None:
        horizon = min(horizon, scene.collision.t_s)
    cal = oracle.Calibration()
    t_plus = t_minus = None
    frames = calls = 0
    for t_sent, smp in sim.sensor_samples:
        if t_sent >= horizon or not smp.valid or sc["ego"]["reverse"]:
            continue
        st = scene.state_at(min(smp.t_measured_s, scene.t_s))
        if abs(smp.distance_m - st.gap_m) > GHOST_TOLERANCE_M or st.ego.speed_kmh < GATEWAY_MIN_SPEED_KMH:
            continue
        frames += 1
        v, gap = st.ego.speed_mps, st.gap_m
        # the ego's stopping distance under maximal braking is at most this, and the
        # obstacle never reverses: far beyond it the minimum gap is above the band
        if gap - (v * (cal.t_dead_s + cal.t_ramp_s) + v * v / (2 * cal.d_max_mps2)) > band_m:
            continue
        calls += 1
        r = oracle.min_gap(v, max(0.0, -st.ego.accel_mps2), gap, st.obstacle.speed_mps,
                           max(0.0, -st.obstacle.accel_mps2), cal)
        if t_plus is None and r.min_gap_m <= band_m:
            t_plus = t_sent
        if r.min_gap_m <= -band_m:
            t_minus = t_sent
            break
    return Window(t_plus, t_minus, frames, calls)


def verdict(summary: dict, sc, window: Window | None, judge: dict) -> dict:
    """Outcome (one of OUTCOMES but 'failed'), pass/fail and the reasons, for a
    run's summary (harness.cosim's keys)."""
    reasons = []
    trig, t = summary["triggered"], summary["trigger_time_s"]
    early = late = missed = False
    out: dict = {"window_open_s": None, "window_close_s": None, "trigger_limit_s": None}
    if window is not None:
        out["window_open_s"], out["window_close_s"] = window.open_s, window.close_s
        limit = None
        if window.close_s is not None:
            limit = window.close_s + sc["sensor"]["period_s"] + judge["slack_s"]
            out["trigger_limit_s"] = round(limit, 6)
        if trig and window.open_s is None:
            early = True
            reasons.append(f"triggered at {t} s although the minimum gap never fell to +{judge['band_m']} m")
        elif trig and t < window.open_s:
            early = True
            reasons.append(f"triggered at {t} s, before the window opened at {window.open_s} s")
        if window.close_s is not None and not trig:
            missed = True
            reasons.append(f"no trigger although the minimum gap fell to -{judge['band_m']} m at "
                           f"{window.close_s} s")
        elif trig and limit is not None and t > limit:
            late = True
            reasons.append(f"triggered at {t} s, after the limit {round(limit, 6)} s")
    expect = sc["expect"]["triggered"]
    if expect is not None and trig != expect:
        reasons.append(f"expect.triggered = {str(expect).lower()}, but it {'did' if trig else 'did not'} trigger")
        if trig:
            early = True
        else:
            missed = True
    lim = judge.get("latency_limit_ms")
    slowest = max(summary["latency_ms"].values()) if summary["latency_ms"] else None
    out["latency_max_ms"] = slowest
    if lim is not None and trig:
        if len(summary["latency_ms"]) < len(summary["pressure_bar"]):
            reasons.append(f"only {len(summary['latency_ms'])} of {len(summary['pressure_bar'])} valves opened")
        elif slowest > lim:
            reasons.append(f"latency {slowest} ms over the limit {lim} ms")
    if early and trig:
        outcome = "false"
    elif missed or late:
        outcome = "missed"
    else:
        outcome = "triggered" if trig else "not_triggered"
    out.update(outcome=outcome, passed=not reasons, reasons="; ".join(reasons))
    return out
