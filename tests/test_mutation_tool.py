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


def test_the_scratch_build_never_writes_the_real_build_id(tmp_path, monkeypatch):
    """The scratch tree borrows the real build's images by symbolic link, but not
    its build_id.txt: the kill commands build with BUILD_ID=mutation, and the
    firmware Makefile rewrites build_id.txt when it differs, which through a link
    was the real build's (the next `make` then rebuilt every image, under a test
    suite running beside make mutation: its ELFs were half-written)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("mutation_run", ROOT / "tools/mutation/run.py")
    run = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(run)
    real = tmp_path / "build"
    (real / "firmware" / "gen").mkdir(parents=True)
    (real / "firmware" / "trigger_chain.dbc").write_text("")
    (real / "firmware" / "gateway.elf").write_text("elf")
    (real / "firmware" / "build_id.txt").write_text("abc1234\n")
    (real / "simbench").mkdir()
    out = tmp_path / "mutation"
    monkeypatch.setattr(run, "REAL_BUILD", real)
    monkeypatch.setattr(run, "TREE", out / "tree")
    monkeypatch.setattr(run, "SCRATCH_BUILD", out / "tree-build")
    run.setup_tree()
    scratch_id = out / "tree-build" / "firmware" / "build_id.txt"
    assert not scratch_id.is_symlink()
    assert scratch_id.read_text().strip() == run.MUTATION_BUILD_ID   # make has nothing to rewrite
    assert (out / "tree-build" / "firmware" / "gateway.elf").resolve() == real / "firmware" / "gateway.elf"
    scratch_id.write_text("whatever make writes\n")
    assert (real / "firmware" / "build_id.txt").read_text() == "abc1234\n"
