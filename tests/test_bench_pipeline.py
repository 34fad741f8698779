"""Bench.pipeline(): commands written before their replies are read give the
same replies, the same trace and the same virtual times as the same commands
sent one by one (the bench executes them in arrival order), at any window; the
sliding window's send() does not wait for the bench, wait(reply) reads up to
that reply and no further; an ERR in a batch is raised after every reply was
read, and the stream stays in step (also across a plain command, and a command
line too long); a batch far larger than the pipes' buffers does not deadlock."""
from __future__ import annotations

import pytest

from harness.bench import Bench, BenchError
from harness.soak import traffic

SCRIPT = [
    ("run", 0.3),
    ("can", 0x123, b"\x01\x02"), ("can", 0x7FF, b""), ("can", 0x1ABCDE, b"\xff" * 8, {"extended": True}),
    ("run", 0.002),
    ("inject", "error_frame"),
    ("can", 0x0A5, bytes(8), {"node": "attacker"}),
    ("run", 0.003),
    ("air", traffic.forged_air(7, bytes(16))),
    ("run", 0.002),
    ("cmd", "pin rim_fl G0 1"),
    ("reset", "rim_rl"),
    ("power_cut", "rim_fr", 0.0005),
    ("cmd", "can_status node=gateway"),
    ("run", 0.02),
    ("cmd", "stats"),
]


def play(b: Bench, target) -> list:
    """SCRIPT on target (the bench's plain methods, or a pipeline): the replies."""
    out = []
    for step in SCRIPT:
        kind, *args = step
        if kind == "run":
            out.append(target.run(args[0]))
        elif kind == "can":
            out.append(target.can_send(args[0], args[1], **(args[2] if len(args) > 2 else {})))
        elif kind == "inject":
            out.append(target.can_inject(args[0]))
        elif kind == "air":
            out.append(target.air_send(args[0], traffic.CHANNEL))
        elif kind == "reset":
            out.append(target.reset(args[0]))
        elif kind == "power_cut":
            out.append(target.power_cut(args[0], args[1]))
        else:
            out.append(target.command(args[0]))
    return out


def normal(reply):
    """A reply as comparable data: events by their lines; stats without its wall-clock fields."""
    if isinstance(reply, list):
        return [e.line for e in reply]
    if reply is None:
        return {}               # the plain can_inject returns nothing: its reply is an OK without fields
    if isinstance(reply, dict):
        return {k: v for k, v in reply.items() if k not in ("wall_run_s", "vt_per_wall")}
    return reply


def test_pipelined_commands_give_the_replies_trace_and_times_of_plain_ones():
    with Bench() as plain:
        want = [normal(r) for r in play(plain, plain)]
        want_trace, want_t = plain.trace(), plain.t_cyc
    with Bench() as b:
        with b.pipeline(window=1000) as p:
            replies = play(b, p)
        got = [normal(r.value) for r in replies]
        assert p.batches == 1                   # all of it written before a reply was read
        assert got == want
        assert b.trace() == want_trace and b.t_cyc == want_t
    assert any("power what=cut" in line for line in want_trace.splitlines())    # the script did something
    assert sum(1 for line in want_trace.splitlines() if " can frame " in line and "src=harness" in line) == 3


@pytest.fixture(scope="module")
def plain_run():
    with Bench() as plain:
        want = [normal(r) for r in play(plain, plain)]
        return want, plain.trace(), plain.t_cyc


@pytest.mark.parametrize("window", [1, 3])
def test_a_sliding_window_gives_the_replies_trace_and_times_of_plain_commands(plain_run, window):
    want, want_trace, want_t = plain_run
    with Bench() as b:
        p = b.pipeline(window=window)
        replies = []
        for r in play(b, p):
            replies.append(r)
            assert p.in_flight < window            # send() waited only for the window
            if window == 1:
                assert r.done                      # window 1: the plain client
        p.flush()
        assert [normal(r.value) for r in replies] == want
        assert b.trace() == want_trace and b.t_cyc == want_t
        assert p.batches == -(-len(SCRIPT) // window)      # a write per window, the rest at flush


def test_send_does_not_wait_and_wait_reads_up_to_its_reply_only():
    lines = []
    with Bench(keep_events=False) as b:
        p = b.pipeline(raw_event=lines.append)
        p.can_send(0x123, bytes(8))
        first = p.run(0.002)
        p.can_send(0x124, bytes(8))
        # second's reply must not have come when send() reads what has: a run of 2
        # virtual s costs the bench ~0.1 CPU s, against microseconds here (with a
        # 2 ms run both replies were sometimes read by send() already: 1 in 6)
        second = p.run(2.0)
        p.send()
        assert p.in_flight <= 4
        p.wait(first)
        assert first.done and not second.done          # read up to first's reply, no further
        t_first = int(first.fields["t_cyc"])
        assert lines and all(int(line.split()[1]) < t_first for line in lines)
        assert [line for line in lines if " can frame id=0x123 " in line]
        assert not [line for line in lines if " can frame id=0x124 " in line]
        p.flush()
        assert second.done and b.t_cyc == t_first + 32_000_000
        assert [line for line in lines if " can frame id=0x124 " in line]


def test_a_plain_command_waits_for_the_commands_in_flight():
    with Bench(keep_events=False) as b:
        p = b.pipeline()
        seq = p.can_send(0x100, b"")
        run = p.run(0.001)
        p.send()
        assert b.can_send(0x101, b"") == 2         # after the pipelined frame: seq 1 went first
        assert seq.value == 1 and run.done and b.t_cyc == 16000
        assert p.in_flight == 0 and p.flush() == []


def test_a_command_line_too_long_gets_one_reply_and_the_stream_stays_in_step():
    # longer than the bench's line (8 KiB) and than one read (64 KiB): one ERR
    # for the whole line, not one per chunk (which put every later reply one behind)
    with Bench() as b:
        for n in (9000, 200_000):
            with pytest.raises(BenchError, match="command line too long"):
                b.command("can_status " + "x" * n)
            assert b.command("hello")["proto"] == "1"


def test_an_error_in_a_batch_is_raised_after_all_replies_and_the_stream_stays_in_step():
    with Bench() as b:
        p = b.pipeline()
        first = p.can_send(0x100, b"\x01")
        bad = p.command("pin rim_fl Z9 1")         # no such pin
        after = p.run(0.001)
        last = p.can_send(0x101, b"\x02")
        with pytest.raises(BenchError, match="pin"):
            p.flush()
        assert first.value == 1 and last.value == 2 and after.error is None
        assert isinstance(bad.error, BenchError)
        assert b.t_cyc == 16000
        assert b.can_send(0x102, b"") == 3         # the next plain command gets its own reply


def test_a_batch_larger_than_the_pipes_does_not_deadlock():
    # 9000 commands (~250 kB) and their replies and events (~1 MB) in one batch: writing
    # all before reading would fill both pipes (64 KiB each)
    with Bench(keep_events=False) as b:
        lines = []
        with b.pipeline(window=10**9, raw_event=lines.append) as p:
            seqs = []
            for k in range(3000):
                seqs.append(p.can_send(0x200 + k % 0x500, bytes(8)))
                p.run(cycles=4400)
                p.command("can_status")
        assert [s.value for s in seqs] == list(range(1, 3001))
        assert p.batches == 1 and p.commands == 9000
        assert sum(" can frame " in line and "src=harness" in line for line in lines) == 3000
