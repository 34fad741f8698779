"""The verdict of one run: the scenario's ``[expect]``, the oracle's window for
the decision, and a latency limit (docs/sweeps.md "Judging").

The window is issue 12's (harness/oracle.py ``trigger_window``, docs/decision.md)
over the frames the gateway got (harness/timing_campaign.py ``bus_frames``: each
SNS_Object frame with the ESC frame it is paired with, as decoded from the
bus): it opens at the first frame whose minimum gap under maximal braking is at
most +0.3 m, closes at the first at most -0.3 m, and the trigger is due by the
frame that completes the gateway's confirmation at -0.3 m plus the processing
budget. Without an opening, no trigger.
"""
from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

from .. import cosim, oracle, timing_campaign

OUTCOMES = ("triggered", "not_triggered", "missed", "false", "failed")


@dataclass(frozen=True)
class Window:
    open_s: float | None      # the first frame with minimum gap <= +band
    close_s: float | None     # the first frame with minimum gap <= -band
    due_s: float | None       # the frame that completes the confirmation at <= -band
    frames: int               # frames considered


class BusFrames:
    """``timing_campaign.bus_frames`` of a running sim, each frame decoded once:
    ``update(sim)`` decodes the CAN frames that came since the last call (a
    sweep's stop check asks for the window every 50 ms of virtual time once the
    valves are open; cost only). The chunk is decoded by bus_frames itself,
    behind the last ESC frame before it, so its SNS frames pair as in one pass."""

    def __init__(self):
        self.frames: list = []
        self._seen = 0              # bench events looked at
        self._last_esc = None       # the last ESC frame event so far

    def update(self, sim) -> list:
        events = sim.bench.events
        new = [e for e in events[self._seen:] if e.chip == "can" and e.kind == "frame"]
        self._seen = len(events)
        if new:
            chunk = ([self._last_esc] if self._last_esc is not None else []) + new
            part = SimpleNamespace(bench=SimpleNamespace(can_frames=lambda: chunk))
            self.frames += timing_campaign.bus_frames(part)
            for e in reversed(new):
                if e.fields.get("src") == cosim.ESC_NODE:
                    self._last_esc = e
                    break
        return self.frames


def decision_window(sim, sc, band_m: float, frames: BusFrames | None = None) -> Window:
    """The oracle's window over the frames ``sim`` (a harness.cosim.CoSim) put on the
    bus so far; ``frames``: a BusFrames that keeps what it decoded for the next call."""
    frames = frames.update(sim) if frames is not None else timing_campaign.bus_frames(sim)
    w = oracle.trigger_window(frames, band_m=band_m)
    return Window(w.t_start_s, w.t_end_s, w.t_latest_s, len(frames))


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
        if window.due_s is not None and window.due_s + judge["slack_s"] <= sc.duration_s:
            limit = window.due_s + judge["slack_s"]
            out["trigger_limit_s"] = round(limit, 6)
        if trig and window.open_s is None:
            early = True
            reasons.append(f"triggered at {t} s although the minimum gap never fell to +{judge['band_m']} m")
        elif trig and t < window.open_s:
            early = True
            reasons.append(f"triggered at {t} s, before the window opened at {window.open_s} s")
        if limit is not None and not trig:
            missed = True
            reasons.append(f"no trigger although the minimum gap fell to -{judge['band_m']} m at "
                           f"{window.close_s} s (due by {round(limit, 6)} s)")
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
