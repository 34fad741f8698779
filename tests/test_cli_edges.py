"""The CLI at its edges (issue 14, point 8): a python-can config context that is not there
is named with the files read; a reader that goes away (`trace | head`) ends it quietly."""
from __future__ import annotations

import os
import subprocess
import sys

from harness import paths


def cli(*args, env=None):
    return subprocess.run([sys.executable, "-W", "error::DeprecationWarning", "-m", "harness", *args],
                          cwd=paths.ROOT, capture_output=True, text=True, env=env)


def test_an_unknown_context_names_the_files_read(tmp_path):
    env = dict(os.environ, HOME=str(tmp_path))
    (tmp_path / ".canrc").write_text("[hil]\ninterface = virtual\nchannel = ctx-test\n")
    for cmd in (["inspect", "--context", "nosuch"], ["tester", "arm", "--context", "nosuch"]):
        r = cli(*cmd, env=env)
        assert r.returncode == 2 and "Unknown interface" not in r.stderr and "Warning" not in r.stderr
        assert r.stderr == (f"error: python-can config context 'nosuch' not found (read {tmp_path}/.canrc; "
                            "their contexts: hil)\n")
    r = cli("inspect", "--context", "hil", "--seconds", "0.05", "--plain", env=env)   # the context works
    assert r.returncode == 0 and r.stderr == "" and r.stdout.splitlines()[-1].startswith("frames 0,")


def test_a_closed_pipe_ends_the_trace_quietly():
    p = subprocess.Popen([sys.executable, "-m", "harness", "trace", "--seconds", "60"], cwd=paths.ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert p.stdout.readline().startswith(b"E ")
    p.stdout.close()                          # `| head -1`
    err = p.stderr.read()
    assert p.wait() == 0 and err == b""
