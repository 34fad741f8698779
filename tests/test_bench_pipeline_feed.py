"""Bench.pipeline() feeds the bench while the caller builds a window (issue 13
point 10): after FEED_COMMANDS queued commands they are written without waiting,
so a bench with a window's worth of work to come never stands still waiting for
the caller's next send(); no more than ``window`` commands are ever unanswered;
the replies are those of the plain methods."""
from __future__ import annotations

from harness import bench as bench_mod
from harness.bench import Bench, F_CPU_HZ

RUN_CYC = 1000


def test_queued_commands_reach_the_bench_before_send_and_stay_within_the_window():
    window = 3 * bench_mod.FEED_COMMANDS + 17
    most = 0
    with Bench(keep_events=False) as b:
        b.run(0.01)
        t0 = b.t_cyc
        p = b.pipeline(window=window)
        replies = []
        for i in range(bench_mod.FEED_COMMANDS):
            replies.append(p.run(cycles=RUN_CYC))
        # written at the FEED_COMMANDS-th command, with no send(): the bench has them
        assert p.in_flight + p.commands == bench_mod.FEED_COMMANDS and p.batches == 0
        for i in range(10 * window):
            replies.append(p.run(cycles=RUN_CYC))
            most = max(most, p.in_flight)
        p.flush()
        n = len(replies)
        assert most <= window
        assert [int(r.fields["t_cyc"]) for r in replies] == [t0 + RUN_CYC * (k + 1) for k in range(n)]
        assert b.t_cyc == t0 + n * RUN_CYC
    assert n * RUN_CYC / F_CPU_HZ > 0.5                   # long enough to wrap the window many times


def test_a_window_below_the_feed_size_waits_as_before():
    with Bench(keep_events=False) as b:
        b.run(0.01)
        p = b.pipeline(window=4)
        for _ in range(40):
            p.run(cycles=RUN_CYC)
            assert p.in_flight < 4                        # send() waited at the window
        p.flush()
        assert p.in_flight == 0
