"""tools/mutation/run.py: a machine without universalmutator gets one line naming
what is missing and how to install it, not a traceback (the guide: missing tools)."""
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_a_missing_universalmutator_is_one_line(tmp_path):
    # the tool looks for mutate beside the interpreter: an interpreter in a
    # directory without it is a machine where `make mutation` never ran
    py = tmp_path / "python3"
    py.symlink_to(sys.executable)
    r = subprocess.run([str(py), str(ROOT / "tools/mutation/run.py"), "firmware/common/ccm.c"],
                       capture_output=True, text=True, cwd=ROOT,
                       env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "mutate" in lines[0] and "make mutation" in lines[0]
