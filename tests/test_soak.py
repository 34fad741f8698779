"""python -m harness soak (harness/soak/): the quick preset holds every invariant;
a planted false opening (one trigger built with the vehicle's key, which an
attacker does not hold) is caught, named, and makes the exit status 1; a Ctrl-C
leaves the JSON so far, marked partial; the monitor's accounting on lines whose
answer is known."""
from __future__ import annotations

import json

import pytest

from harness.__main__ import main
from harness.bench import F_CPU_HZ
from harness.soak import run as soak_run
from harness.soak.monitor import Monitor


def test_the_quick_preset_holds_every_invariant(tmp_path, capsys):
    out = tmp_path / "soak.json"
    assert main(["soak", "--quick", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["ok"] and not r["partial"] and r["violations"] == []
    assert r["can_hostile_frames"] == 4000 == sum(r["can_frames_sent"].values())
    assert all(r["can_frames_sent"][c] > 0 for c in ("random", "absurd", "replayed", "corrupted", "too_early",
                                                      "forged_command", "replayed_command"))
    assert r["frames_on_bus"]["attacker"] == 4000            # every hostile frame went out
    assert r["air_hostile_frames"] >= 150
    assert r["false_openings_count"] == 0 and r["crashes_halts_count"] == 0 and r["unexpected_resets"] == []
    g = r["gw_status"]
    assert g["frames"] >= r["virtual_s"] * 1000 / g["cycle_ms"] * 0.9
    assert g["gap_max_clean_ms"] <= g["timeout_ms"]
    counters = r["reject_counters"]
    assert counters["bad_crc"] > 0 and counters["unknown_id"] > 0 and counters["out_of_range"] > 0
    assert "GW_Status gap max" in capsys.readouterr().out
    c = r["client_figures"]
    assert c["bench_cpu_s"] > 0 and c["client_cpu_s"] > 0 and c["batches"] >= r["segments"] // 8
    assert r["virtual_s_per_wall_s"] > 0
    assert r["can_frames_per_bench_cpu_s"] == pytest.approx(4000 / c["bench_cpu_s"], rel=1e-3)


def test_the_plain_client_runs_the_same_schedule_and_sees_the_same_trace():
    # the sliding window (batch k built while the bench runs k-1, replays from the air
    # up to the end of k-2) against one command then its reply: the same commands,
    # so the same events, figures and verdict
    from dataclasses import replace
    cfg = replace(soak_run.QUICK, can_frames=800, air_frames=80)
    results, lines = [], []
    for window in (1, soak_run.WINDOW):
        s = soak_run.Soak(cfg, window=window)
        feed = s.mon.feed
        seen = []
        s.mon.feed = lambda line, feed=feed, seen=seen: (seen.append(line), feed(line))
        results.append(s.run())
        lines.append(seen)
        assert s.air.captured                 # genuine frames were there to replay
    plain, piped = ({k: v for k, v in r.items() if k not in ("wall_s", "can_frames_per_wall_s",
                                                            "virtual_s_per_wall_s", "client_figures",
                                                            "can_frames_per_bench_cpu_s")}
                    for r in results)
    assert lines[0] == lines[1] and plain == piped and piped["ok"]
    assert results[0]["client_figures"]["batches"] == results[0]["client_figures"]["commands"]


def test_a_planted_false_opening_is_caught_and_named(tmp_path, capsys):
    out = tmp_path / "soak.json"
    assert main(["soak", "--quick", "--can-frames", "1000", "--plant-false-opening", "--json", str(out)]) == 1
    r = json.loads(out.read_text())
    assert not r["ok"] and r["false_openings_count"] == 4           # all four rims opened
    assert r["violations"][0].startswith("false opening")
    assert "invariant broken: false opening" in capsys.readouterr().err


def test_a_ctrl_c_writes_the_json_so_far_marked_partial(tmp_path, monkeypatch):
    segment = soak_run.Soak._segment
    calls = []

    def interrupted(self, p):
        calls.append(1)
        if len(calls) == 30:
            raise KeyboardInterrupt
        segment(self, p)
    monkeypatch.setattr(soak_run.Soak, "_segment", interrupted)
    out = tmp_path / "soak.json"
    assert main(["soak", "--quick", "--json", str(out)]) == 130
    r = json.loads(out.read_text())
    assert r["partial"] and "Ctrl-C" in r["partial_reason"] and not r["ok"]
    assert r["segments"] == 24          # three flushed batches of 8 segments; the fourth was cut short
    assert 0 < r["can_hostile_frames"] < 30 * 20


def test_bad_sizes_are_one_line_errors(capsys):
    assert main(["soak", "--can-frames", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--can-frames 0" in err


T = F_CPU_HZ // 1000        # cycles per ms


def status(t_ms: float) -> str:
    return f"E {int(t_ms * T)} can frame id=0x0a0 ext=0 rtr=0 dlc=8 data=00 src=gateway t0=0 bits=117 mob=6"


def test_the_monitor_separates_gaps_in_fault_windows_and_finds_openings_and_unexpected_resets():
    m = Monitor()
    for t in (10, 20, 30, 75, 85, 140):
        m.feed(status(t))
    m.fault(40 * T, 41 * T)             # an error frame inside the 30 -> 75 gap
    m.feed(f"E {100 * T} rim_fr pin pin=B5 level=1")
    m.feed(f"E {101 * T} rim_fr pwm pin=B5 period_cyc=800 high_cyc=320 top=799 ocr=319 prescale=1 com=2")
    m.feed(f"E {102 * T} rim_fr reset cause=watchdog")
    m.feed(f"E {103 * T} rim_rl reset cause=external")
    all_gaps, clean = m.status_gaps()
    assert all_gaps == pytest.approx([10, 10, 45, 10, 55]) and clean == pytest.approx([10, 10, 10, 55])
    s = m.summary({"rim_rl": {"external": 1}})
    assert s["false_openings_count"] == 1 and s["false_openings"][0]["chip"] == "rim_fr"   # one drive, one opening
    assert s["unexpected_resets"] == [{"chip": "rim_fr", "cause": "watchdog", "count": 1}]
    assert s["gw_status"]["clean_gaps_over_timeout"] == 1 and s["gw_status"]["gap_max_clean_ms"] == 55
    r = {**s, "errors": []}
    v = soak_run.violations(r)
    assert [x.split(":")[0] for x in v] == ["false opening", "unexpected reset", "GW_Status gap"]
