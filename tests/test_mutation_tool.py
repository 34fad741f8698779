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


def _differential(tmp_path, mutate):
    src = (ROOT / "firmware/common/decision.c").read_text()
    m = tmp_path / "decision.mutant.c"
    m.write_text(mutate(src))
    return subprocess.run([sys.executable, str(ROOT / "tools/mutation/differential.py"), "--states", "20000", str(m)],
                          capture_output=True, text=True, cwd=ROOT)


def test_the_differential_check_sees_a_changed_verdict(tmp_path):
    # a touching gap (0) counted as a collision: the criterion's definition is < 0
    r = _differential(tmp_path, lambda s: s.replace("out->inevitable = best_gap < 0.0f;",
                                                    "out->inevitable = best_gap < 0.5f;"))
    assert r.returncode == 0, r.stderr
    assert "VERDICTS DIFFER" in r.stdout and "state (v, a0" in r.stdout, r.stdout


def test_the_differential_check_passes_a_mutant_that_only_costs_time(tmp_path):
    # the calibration's memo never hit: the same divisions, every call
    r = _differential(tmp_path, lambda s: s.replace("memo_d_max = cal->d_max_mps2;", "/*memo*/"))
    assert r.returncode == 0, r.stderr
    assert "agrees" in r.stdout and "DIFFER" not in r.stdout, r.stdout
