"""The README's and docs' examples run as written (issue 14, point 15): every ```python
block, and every `python -m harness ...` / tshark line of the ```sh blocks that needs no
real CAN bus, no root and no more than a few seconds; the docs cite no file a user of the
repository does not have; the facts they repeat agree with the code."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from harness import paths, scenario

DOCS = [paths.ROOT / "README.md", *sorted((paths.ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"```(\w*)\n(.*?)```", re.S)
#: sh lines not run here, and why
SKIP = {
    "make ": "make targets: the suite itself builds with them",
    "candump": "needs SocketCAN", "socketcan": "needs a real or virtual CAN interface",
    "can0": "needs a CAN interface", "vcan": "needs vcan0 (root)", "--context": "needs ~/.canrc",
    "can.logger": "runs until Ctrl-C", "pytest": "the suite itself", "tools/guest": "the guest kernel",
    "--bench": "the suite itself", "--live": "needs vcan0",
    "run plant/scenarios/ ": "the whole library: tests/test_cosim.py runs every scenario",
    "run plant/scenarios/  ": "the whole library",
    "harness sweep": "writes build/sweeps/<name> (a second run needs --resume); tests/test_sweep.py lists "
                     "the shipped sweeps and runs sweeps of its own",
}


def blocks(lang: str):
    for doc in DOCS:
        for m in BLOCK.finditer(doc.read_text()):
            if m.group(1) == lang:
                yield doc, m.group(2)


def sh_lines():
    for doc, body in blocks("sh"):
        for line in body.splitlines():
            cmd = re.split(r"\s+#", line)[0].strip()
            if not (cmd.startswith("python -m harness") or "tshark" in cmd):
                continue
            if any(k in cmd + " " for k in SKIP):
                continue
            yield doc, cmd


#: python blocks that read what an earlier command of the doc wrote, and who tests that
PY_SKIP = {"build/sweeps/": "reads a sweep's output (tests/test_sweep.py reads the rows' parquet)"}
PY_BLOCKS = [pytest.param(d, code, id=f"{d.name}:{i}",
                          marks=[pytest.mark.skip(reason=why) for k, why in PY_SKIP.items() if k in code])
             for i, (d, code) in enumerate(blocks("python"))]


@pytest.mark.parametrize("doc,code", PY_BLOCKS)
def test_python_blocks_run(doc, code, tmp_path):
    env = dict(os.environ, TRIGGER_CHAIN_SIM_DIR=str(tmp_path / "sim"))
    r = subprocess.run([sys.executable, "-c", code], cwd=paths.ROOT, env=env, capture_output=True, text=True)
    assert r.returncode == 0, f"{doc.name}: {r.stderr[-600:]}"


@pytest.mark.slow     # long end to end: make test-slow (make test keeps its 5 minutes)
def test_sh_examples_run(tmp_path):
    """In a fresh folder (plant/ linked in), with the bench of make flash-sim running as
    the README says, in the order the docs give them."""
    (tmp_path / "plant").symlink_to(paths.ROOT / "plant")
    env = dict(os.environ, TRIGGER_CHAIN_SIM_DIR=str(tmp_path / "sim"),
               PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}")
    lines = list(sh_lines())
    assert len(lines) >= 6
    start = subprocess.run([sys.executable, "-m", "harness", "sim", "start", "--no-pty"], env=env,
                           capture_output=True, text=True)
    assert start.returncode == 0, start.stderr
    try:
        # the rims report within a second (README): as a user who has read the README would
        subprocess.run([sys.executable, "-c", "from harness.bench import Bench\n"
                        "with Bench.attach() as b: b.run(1.2)"], env=env, check=True)
        for doc, cmd in lines:
            if "tshark" in cmd and not shutil_which("tshark"):
                continue
            r = subprocess.run(["bash", "-c", cmd], cwd=tmp_path, env=env, capture_output=True, text=True)
            assert r.returncode == 0, f"{doc.name}: {cmd}: {r.stderr[-600:]}"
    finally:
        subprocess.run([sys.executable, "-m", "harness", "sim", "stop", "--quiet"], env=env)
    assert (tmp_path / "out" / "summary.json").exists() and (tmp_path / "air.pcap").exists()


def shutil_which(name):
    import shutil
    return shutil.which(name)


def test_docs_cite_nothing_outside_the_repository():
    for doc in DOCS:
        text = doc.read_text()
        assert "../shared" not in text and "shared/seed" not in text and "shared/reference" not in text, doc.name
        for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
            if "://" in target:
                continue
            assert (doc.parent / target).exists(), f"{doc.name}: link to {target}"


def test_the_readme_lists_every_doc():
    readme = (paths.ROOT / "README.md").read_text()
    for doc in (paths.ROOT / "docs").glob("*.md"):
        assert f"(docs/{doc.name})" in readme, doc.name


def test_the_disc_delay_default_is_one_figure():
    from plant.pneumatics import BURST_DISC_DELAY_S
    assert scenario.SCHEMA["rim"]["disc_delay_s"].default == BURST_DISC_DELAY_S == 0.002
    assert "| `disc_delay_s` | float | 0.002 |" in (paths.ROOT / "docs" / "scenarios.md").read_text()
    assert "| burst disc delay | 2 ms" in (paths.ROOT / "docs" / "plant.md").read_text()


def test_every_summary_key_is_documented():
    from test_cosim import KEYS
    text = (paths.ROOT / "docs" / "scenarios.md").read_text()
    section = text[text.index("## The summary"):]
    for key in KEYS | {"complete", "verdict"}:
        assert f"`{key}`" in section, key
    for reason in ("not_listening", "other_channel", "too_weak", "lost", "bit_errors", "collision", "jammed"):
        assert f"`{reason}`" in section, reason
