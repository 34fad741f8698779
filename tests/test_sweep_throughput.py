"""The cost cuts behind the sweep's throughput (docs/sweeps.md "Throughput") change
no result: each is checked against the slower path it replaced."""
from __future__ import annotations

import numpy as np
import pytest

from plant import pneumatics


def test_a_wheels_pressure_queries_are_its_states():
    """tyre/chamber_pressure_bar_gauge skip the rest of state_at (temperatures,
    masses): the same numbers, before the link opens, while it vents, after."""
    wh = pneumatics.Wheel(pneumatics.Valve(), "adiabatic")
    for k in range(1, 41):
        wh.advance_to(0.001 * k)
    wh.trigger(wh.t_s)
    for k in range(41, 160):
        wh.advance_to(0.001 * k)
    for t in np.linspace(0.0, wh.t_s, 211):
        st = wh.state_at(float(t))
        assert wh.tyre_pressure_bar_gauge(float(t)) == st.tyre_bar_gauge
        assert wh.chamber_pressure_bar_gauge(float(t)) == st.chamber_bar_gauge
    assert wh.tyre_pressure_bar_gauge() == wh.state_at().tyre_bar_gauge


def test_a_wheel_that_does_not_vent_keeps_one_segment():
    """Steps of a closed link append no segment each (a run has 1200 of them):
    the constant state is one segment, answering every instant as before."""
    wh = pneumatics.Wheel(pneumatics.Valve())
    p0 = wh.tyre_pressure_bar_gauge()
    for k in range(1, 1001):
        wh.advance_to(0.005 * k)
    assert len(wh._segs) == 1 and wh._segs[0].t1 == wh.t_s
    assert {wh.tyre_pressure_bar_gauge(t) for t in (0.0, 1.2345, 4.999, 5.0)} == {p0}
    wh.trigger(5.0)
    wh.advance_to(5.2)
    assert len(wh._segs) >= 2
    assert wh.tyre_pressure_bar_gauge(4.0) == p0 > wh.tyre_pressure_bar_gauge(5.2)


def _short_trigger_scenario():
    """CCRs 50 km/h whose window opens 0.3 s in (timing_campaign.gap_for): the
    trigger, the valves and a bit of venting in 0.45 s of virtual time."""
    from harness import scenario, timing_campaign as tc
    ex = tc.Example(50.0, "stationary", 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.3, 1)
    return scenario.parse(f'name = "short"\nduration_s = 0.45\n[ego]\nspeed_kmh = 50.0\nbrake_start_s = 0.32\n'
                          f'brake_decel_mps2 = 15.0\n[obstacle]\ngap_m = {tc.gap_for(ex)}\n', "short.toml")


def test_a_sweep_run_records_no_timeline_and_has_the_same_figures(monkeypatch):
    """The sweep's worker records no timeline (nothing in a row uses it): the
    loop's steps, and so every figure of the run, stay those of a run with it;
    the row carries the run's CPU seconds (the worker's and its simbench's)."""
    from harness import cosim, paths
    from harness.sweep import spec, worker
    sc = _short_trigger_scenario()
    keep = []
    with_tl = cosim.run(sc, keep=keep)
    assert with_tl["triggered"] and with_tl["valve_open_s"]
    assert len(keep[0].timeline.t_s) == 91          # every 5 ms, both ends
    records = []
    monkeypatch.setattr(cosim.CoSim, "_record", lambda self, t: records.append(t))
    task = {"index": 0, "key": "k", "point": {}, "toml": spec.to_toml(sc.values), "images": {},
            "judge": dict(spec.Judge().__dict__, full_bench=True), "build_id": paths.build_id()}
    row = worker.run_task(task)     # the bench to the end: the fast path is tests/test_sweep_fastpath.py's
    assert row["error"] is None and records == []
    for k in ("scenario", "wall_time_s"):
        with_tl.pop(k)
    assert {k: v for k, v in row.items() if k.startswith("out.")} == worker.flatten("out", with_tl, {})
    assert 0 < row["bench_cpu_s"] < row["cpu_s"]


def _disc():
    """harness/scenario.py's default link: a 150 mm^2 burst disc, 2 ms delay."""
    return pneumatics.BurstDisc(area_m2=150e-6, delay_s=0.002)


def test_an_open_links_flow_is_solved_ahead_once_and_matches_one_solve(monkeypatch):
    """A venting wheel advanced in 1 ms plant steps (the co-simulation's ADC steps)
    costs one solver call to its equalisation, not one per step, and gives the
    pressures and equalisation times of one independent solve_ivp over the same
    equations (to the integration's tolerance, rtol 1e-9)."""
    from scipy.integrate import solve_ivp
    calls = []
    real = pneumatics.solve_ivp
    monkeypatch.setattr(pneumatics, "solve_ivp", lambda *a, **k: calls.append(1) or real(*a, **k))
    wh = pneumatics.Wheel(_disc(), "adiabatic")      # the scenarios' default link
    wh.advance_to(0.04)
    t_open = wh.trigger(0.04)
    for k in range(41, 1201):
        wh.advance_to(0.001 * k)
    assert wh.t_equalised_s is not None and len(calls) == 1
    assert wh.pressure_known_until_s() == np.inf          # closed-form constant from here on
    ref_wh = pneumatics.Wheel(_disc(), "adiabatic")
    ref = solve_ivp(ref_wh._rhs, (t_open, wh.t_equalised_s), ref_wh._y, method="LSODA", rtol=1e-11,
                    atol=[1e-14, 1e-14, 1e-5, 1e-5], dense_output=True)
    for t in np.linspace(t_open, wh.t_equalised_s, 37):
        assert wh.tyre_pressure_bar_gauge(float(t)) == pytest.approx(pneumatics.pa_to_bar_gauge(ref.sol(t)[2]),
                                                                     abs=1e-6)
    drop = ref.y[2, 0] - wh.equalisation_pressure_pa(ref.y[:, -1])
    for f, t_f in wh.equalisation_times_s.items():
        # the reference's pressure at the recorded time has made that fraction of the drop
        done = (ref.y[2, 0] - ref.sol(t_f)[2]) / drop
        assert done == pytest.approx(f, abs=1e-5)


def test_the_pressure_ahead_is_what_the_wheel_commits_later():
    """The ego's friction reads a venting rim's pressure ahead of the rim's own time
    (tyre_pressure_ahead_bar_gauge, as far as pressure_known_until_s): the same value
    the wheel answers once it has been advanced there."""
    wh = pneumatics.Wheel(_disc())
    assert wh.pressure_known_until_s() == np.inf          # never commanded
    wh.advance_to(0.01)
    wh.trigger(0.01)
    assert wh.pressure_known_until_s() == pytest.approx(0.012)     # the disc bursts 2 ms after
    wh.advance_to(0.03)
    until = wh.pressure_known_until_s()
    assert until == np.inf
    ts = [0.031, 0.05, 0.1, 0.3, 1.0]
    ahead = [wh.tyre_pressure_ahead_bar_gauge(t) for t in ts]
    wh.advance_to(1.0)
    assert ahead == [wh.tyre_pressure_bar_gauge(t) for t in ts]


def test_an_events_fields_parsed_on_first_use_are_the_lines():
    """harness.bench.Event parses its fields when first asked (cost only): the same
    dict as parse_fields of the line's rest, equal and hashed as the line, immutable,
    picklable; a line with a quoted value is parsed at once (a malformed one fails
    where it is read)."""
    import pickle

    from harness.bench import BenchError, Event, parse_fields
    line = "E 83148 gateway spi t0=83116 mosi=0x7e miso=0x00 cyc_per_bit=4 slave=transmitter"
    ev = Event.parse(line)
    assert (ev.t_cyc, ev.chip, ev.kind, ev.line) == (83148, "gateway", "spi", line)
    assert ev._fields is None                       # not parsed yet
    assert ev.fields == parse_fields(line.split(" ", 4)[4]) == {
        "t0": "83116", "mosi": "0x7e", "miso": "0x00", "cyc_per_bit": "4", "slave": "transmitter"}
    assert ev == Event.parse(line) and hash(ev) == hash(Event.parse(line))
    assert ev != Event.parse(line.replace("0x7e", "0x7f"))
    assert pickle.loads(pickle.dumps(ev)) == ev and pickle.loads(pickle.dumps(ev)).fields == ev.fields
    with pytest.raises(AttributeError):
        ev.t_cyc = 1
    quoted = Event.parse('E 5 gateway uart port=0 text="boot \\"ok\\""')
    assert quoted._fields == {"port": "0", "text": 'boot "ok"'}
    assert Event.parse("E 7 rim_fl reset").fields == {}
    with pytest.raises(BenchError):
        Event.parse("E 7 rim_fl")


def _step_lines(k: int) -> list[str]:
    """A co-simulation step's commands (harness.cosim): frames, ADC values, its run."""
    from harness.bench import can_tx_line
    return [can_tx_line(0x100 + k, bytes([k] * 8), node="sensor"), can_tx_line(0x080, bytes(8), node="esc"),
            f"adc rim_fl 0 {800 + k}", f"run {16_000 * (1 + k % 3)}"]


def test_a_steps_commands_in_one_write_give_the_trace_and_times_of_one_by_one():
    """Bench.commands (a cosim step's frames, ADC values and run in one write):
    the same replies, trace and virtual times as the same commands one at a
    time; an ERR among them is raised once every reply is read and the stream
    stays in step (the next command's reply is its own)."""
    from harness.bench import Bench, BenchError
    with Bench() as one, Bench() as batched:
        for b in (one, batched):
            b.run(0.05)
        replies_one, replies_batched = [], []
        for k in range(12):
            replies_one += [one.command(line) for line in _step_lines(k)]
            replies_batched += batched.commands(_step_lines(k))
        assert [e.line for e in batched.events] == [e.line for e in one.events]
        assert len(one.events) > 50 and any(e.kind == "frame" and e.chip == "can" for e in one.events)
        assert batched.t_cyc == one.t_cyc == 800_000 + 16_000 * (4 * 1 + 4 * 2 + 4 * 3)
        strip = lambda r: {k: v for k, v in r.items() if k not in ("wall_run_s", "vt_per_wall")}  # noqa: E731
        assert [strip(r) for r in replies_batched] == [strip(r) for r in replies_one]
        with pytest.raises(BenchError):
            batched.commands(["adc rim_fl 0 900", "no_such_command 1", "run 16000"])
        assert batched.t_cyc == one.t_cyc + 16_000        # the run after the ERR ran
        assert batched.command("run 16000")["t_cyc"] == str(one.t_cyc + 32_000)
