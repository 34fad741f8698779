"""Optional pseudo-terminals: each USART readable with pyserial."""
from __future__ import annotations

import serial

from harness.bench import Bench


def test_pty_carries_the_banner():
    with Bench(pty=True) as b:
        ptys = {c["chip"]: c.get("pty0") for c in b.chips()}
        assert all(p and p.startswith("/dev/pts/") for p in ptys.values())
        port = serial.Serial(ptys["gateway"], timeout=0)
        try:
            b.run(0.01)
            data = port.read(4096)
            # the pty's reader may come before the bench's last write has reached it (one
            # make test run read '...auth fv=0\nsecoc'): more of the boot's virtual time,
            # read again, until a line ends what was read (bounded in runs, not in wall time)
            for _ in range(50):
                if data.endswith(b"\n"):
                    break
                b.run(0.001)
                data += port.read(4096)
        finally:
            port.close()
        assert data.startswith(b"gateway AT90CAN128 build ")
        assert data.endswith(b"\n")
