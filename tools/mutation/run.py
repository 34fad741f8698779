#!/usr/bin/env python3
"""Mutation testing of the safety C (docs/mutation.md): universalmutator
generates the mutants of each file, this script drops the ones that cannot be
told apart from the original by construction, samples the rest (seeded), and
has universalmutator's analyze_mutants run each file's kill command (the host
build of the same sources, its host tests, its fuzz target on the corpus) in
a scratch copy of the tree, so the work tree is never mutated.

    .venv/bin/python tools/mutation/run.py [--sample N] [--seed S] [FILE ...]

Writes build/mutation/report.md and report.json: per file the mutants
generated, the ones dropped and why, the sample's kills, and every survivor
with its line, original and mutated. A survivor listed in
tools/mutation/equivalent.tsv (file, line text, mutated text, reason) is
counted as equivalent, not as a miss; the score is killed / (tested -
equivalent).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import random
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
OUT = ROOT / "build" / "mutation"
TREE = OUT / "tree"                 # the scratch copy the mutants are put into
SCRATCH_BUILD = OUT / "tree-build"  # its build directory (TRIGGER_CHAIN_BUILD)
REAL_BUILD = ROOT / "build"

PYTEST = (f"{BIN}/python -m pytest -x -q -p no:cacheprovider -p hypothesis_profile "
          "--hypothesis-profile=mutation -o addopts= ")
MUTATION_BUILD_ID = "mutation"
MAKE_TRIG = (f"make -s -C firmware {{b}}/firmware/host/libtrigger_logic.so BUILD={{b}}/firmware BUILD_ID={MUTATION_BUILD_ID} "
             f"VENV_PY={BIN}/python >/dev/null")
MAKE_GW = (f"make -s -C firmware gateway-host BUILD={{b}}/firmware BUILD_ID={MUTATION_BUILD_ID} "
           f"VENV_PY={BIN}/python >/dev/null")


def fuzz_check(target: str) -> str:
    """The fuzz target rebuilt from the mutated source, run on a copy of its
    repository corpus for a fixed number of executions (-runs, seeded)."""
    return (f"make -s -C fuzz BUILD={{b}}/fuzz GEN={{b}}/firmware/gen {{b}}/fuzz/fuzz_{target} >/dev/null && "
            f"rm -rf {{b}}/fuzzwork/{target} && mkdir -p {{b}}/fuzzwork && cp -r fuzz/corpus/{target} {{b}}/fuzzwork/{target} && "
            f"{{b}}/fuzz/fuzz_{target} -runs=3000 -seed=1 {{b}}/fuzzwork/{target} >/dev/null 2>&1")


# file -> the cheapest honest kill command: the host tests that load it, then
# the fuzz target(s) that compile it (docs/mutation.md says why these). One
# pytest process per command, its tests in order of cost (pytest runs the
# arguments in the order given and -x stops at the first failure), so most
# mutants die in the first seconds; the long hypothesis runs come last.
TRIG_TESTS = "tests/test_mutation_trigger.py tests/test_rim_logic.py"
# test_gateway_selftest.py's host tests of the criterion (the others start benches of
# the real images, which a host mutant does not reach)
KAT_TESTS = " ".join(f"tests/test_gateway_selftest.py::{t}" for t in (
    "test_the_known_answers_are_the_oracle_s", "test_the_known_answers_cover_the_seed_s_cases_and_the_build_up",
    "test_the_host_build_passes_its_known_answers_and_the_budget_is_checked"))
FILES = {
    "firmware/common/ccm.c": [MAKE_TRIG, PYTEST + TRIG_TESTS, fuzz_check("rim")],
    "firmware/common/eeprom_counter.c": [MAKE_TRIG, PYTEST + TRIG_TESTS, fuzz_check("rim"),
                                         fuzz_check("gateway_auth")],
    "firmware/common/trigger_link.c": [MAKE_TRIG, PYTEST + TRIG_TESTS, fuzz_check("spi_link")],
    "firmware/rim/rim_logic.c": [MAKE_TRIG, PYTEST + TRIG_TESTS, fuzz_check("rim")],
    "firmware/gateway/gw_logic.c": [MAKE_GW, PYTEST + "tests/test_mutation_gateway.py tests/test_gateway_timing.py",
                                    fuzz_check("gateway_rx")],
    "firmware/gateway/rx_check.c": [MAKE_GW, PYTEST + "tests/test_gateway_rx_check.py tests/test_mutation_rx_check.py "
                                    "tests/test_mutation_gateway.py tests/test_gateway_timing.py",
                                    fuzz_check("gateway_rx")],
    "firmware/common/decision.c": [MAKE_GW, PYTEST + "tests/test_mutation_decision.py " + KAT_TESTS +
                                   " tests/test_mutation_gateway.py tests/test_decision_host.py",
                                   fuzz_check("gateway_rx")],
}

# the host builds' flags (firmware/Makefile HOST_CFLAGS): a mutant the build
# rejects (-Werror: an unused variable, a comparison that is always true) is
# dropped as invalid here, not counted as killed by the kill command's make
# the default sample per file: the two files the decision and the inputs rest on
# get 60 (a 95 % Wilson interval of about +-5 points at a 95 % score), the others 30
SAMPLE_DEFAULT = {"firmware/common/decision.c": 60, "firmware/gateway/rx_check.c": 60}
SAMPLE_OTHERS = 30

CC_FLAGS = ["-std=gnu11", "-O2", "-fno-fast-math", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror"]


def strip_comments(text: str) -> str:
    """The C text without comments and with runs of blanks folded: two files
    equal under this differ only in comments or layout."""
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("/*", i):
            j = text.find("*/", i + 2)
            i = n if j < 0 else j + 2
            out.append(" ")
        elif text.startswith("//", i):
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif c in "\"'":
            j = i + 1
            while j < n and text[j] != c:
                j += 2 if text[j] == "\\" else 1
            out.append(text[i:j + 1])
            i = j + 1
        else:
            out.append(c)
            i += 1
    return re.sub(r"\s+", " ", "".join(out)).strip()


def compile_object(src: Path, rel: str) -> bytes | None:
    """gcc -O2 -c of a mutant in the scratch tree (its includes), the object's
    code and data sections: None when it does not compile."""
    inc = [f"-I{TREE / 'firmware' / d}" for d in ("common", "gateway", "rim")]
    inc.append(f"-I{SCRATCH_BUILD / 'firmware' / 'gen'}")
    obj = OUT / "tce.o"
    r = subprocess.run(["gcc", *CC_FLAGS, *inc, "-c", "-o", str(obj), str(src)], capture_output=True)
    if r.returncode != 0:
        if os.environ.get("MUTATION_VERBOSE"):
            print(src, r.stderr.decode()[-400:], file=sys.stderr)
        return None
    dump = subprocess.run(["objcopy", "-O", "binary", "--only-section=.text*", "--only-section=.data*",
                           "--only-section=.rodata*", "--only-section=.bss*", str(obj), str(OUT / "tce.bin")],
                          capture_output=True)
    syms = subprocess.run(["nm", "-S", str(obj)], capture_output=True, text=True).stdout
    if dump.returncode != 0:
        return None
    return hashlib.sha256((OUT / "tce.bin").read_bytes() + syms.encode()).digest()


def setup_tree() -> None:
    """A copy of the sources the kill commands use, and a build directory that
    borrows the real build's images and generated C (read only)."""
    if TREE.exists():
        shutil.rmtree(TREE)
    TREE.mkdir(parents=True)
    for d in ("firmware", "tests", "harness", "fuzz", "plant", "dbc"):
        shutil.copytree(ROOT / d, TREE / d, symlinks=True, copy_function=shutil.copy2,
                        ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy2(ROOT / "pyproject.toml", TREE / "pyproject.toml")
    shutil.copy2(ROOT / "tools" / "mutation" / "hypothesis_profile.py", TREE / "hypothesis_profile.py")
    if SCRATCH_BUILD.exists():
        shutil.rmtree(SCRATCH_BUILD)
    fw = SCRATCH_BUILD / "firmware"
    fw.mkdir(parents=True)
    (SCRATCH_BUILD / "simbench").symlink_to(REAL_BUILD / "simbench")
    for p in (REAL_BUILD / "firmware").iterdir():
        if p.suffix in (".elf", ".hex") or p.name == "test":
            (fw / p.name).symlink_to(p)
    # its own build id, the one the kill commands pass (BUILD_ID=mutation): the
    # firmware Makefile rewrites build_id.txt when they differ, and through a
    # link that was the real build's, which every later make then rebuilt
    (fw / "build_id.txt").write_text(f"{MUTATION_BUILD_ID}\n")
    shutil.copytree(REAL_BUILD / "firmware" / "gen", fw / "gen", copy_function=shutil.copy2)
    # the build's copy of the DBC, older than the generated C: make regenerates nothing
    shutil.copy2(REAL_BUILD / "firmware" / "trigger_chain.dbc", fw / "trigger_chain.dbc")


def mutants_of(rel: str) -> tuple[Path, list[dict]]:
    """universalmutator's mutants of the file, each with the line it changes."""
    mdir = OUT / "mutants" / Path(rel).stem
    if mdir.exists():
        shutil.rmtree(mdir)
    mdir.mkdir(parents=True)
    subprocess.run([str(BIN / "mutate"), str(TREE / rel), "c", "--mutantDir", str(mdir) + "/"],
                   capture_output=True, text=True, cwd=OUT, check=True)
    original = (TREE / rel).read_text().splitlines()
    out = []
    for p in sorted(mdir.glob("*.mutant.*.c"), key=lambda p: int(p.name.split(".")[-2])):
        mutated = p.read_text().splitlines()
        at = next((i for i, (a, b) in enumerate(zip(original, mutated)) if a != b),
                  min(len(original), len(mutated)))
        tail = len(mutated) - len(original)
        out.append({"line": at + 1, "from": original[at].strip() if at < len(original) else "",
                    "prev": next((l.strip() for l in reversed(original[:at]) if l.strip()), ""),
                    "to": " ".join(l.strip() for l in mutated[at:at + 1 + max(tail, 0)]) if at < len(mutated) else "",
                    "path": str(p)})
    return mdir, out


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def load_equivalent() -> list[tuple[str, str, str, str]]:
    f = ROOT / "tools" / "mutation" / "equivalent.tsv"
    rows = []
    if f.exists():
        for ln in f.read_text().splitlines():
            if ln.strip() and not ln.startswith("#"):
                parts = ln.split("\t")
                if len(parts) >= 4:
                    rows.append(tuple(p.strip() for p in parts[:5]) + (("",) if len(parts) < 5 else ()))
    return rows


def equivalent_matches(row: tuple, rel: str, m: dict) -> bool:
    """A row of equivalent.tsv names this survivor: the file, the line and its
    mutation, and where the row gives one (a line whose text recurs in the
    file, e.g. `return -1.0f;`), the nearest non-blank line before it."""
    return (row[0] == rel and row[1] == m["from"] and row[2] == m["to"]
            and (not row[4] or row[4] == m.get("prev")))


def run_file(rel: str, sample: int, seed: int, timeout: float, resume: bool = False) -> dict:
    src = TREE / rel
    original = src.read_text()
    plain = strip_comments(original)
    mdir, muts = mutants_of(rel)
    base_obj = compile_object(src, rel)
    assert base_obj is not None, f"{rel}: the original does not compile on the host"
    rng = random.Random(f"{seed}:{rel}")
    order = list(range(len(muts)))
    rng.shuffle(order)
    stats = dict(generated=len(muts), comment_only=0, invalid=0, tce_equivalent=0, duplicate=0)
    seen: set[bytes] = set()
    chosen = []
    for i in order:
        if len(chosen) >= sample:
            break
        m = muts[i]
        # only the mutants the sample reaches are read (a pass over all of
        # rx_check.c's 3000 costs a minute of CPU in this Python loop)
        if strip_comments(Path(m["path"]).read_text()) == plain:
            stats["comment_only"] += 1
            continue
        h = compile_object(Path(m["path"]), rel)
        if h is None:
            stats["invalid"] += 1
        elif h == base_obj:
            stats["tce_equivalent"] += 1
        elif h in seen:
            stats["duplicate"] += 1
        else:
            seen.add(h)
            chosen.append(i)
    inspected = stats["comment_only"] + stats["invalid"] + stats["tce_equivalent"] + stats["duplicate"] + len(chosen)
    listfile = OUT / f"{Path(rel).stem}.sample.txt"
    listfile.write_text("".join(Path(muts[i]["path"]).name + "\n" for i in chosen))
    b = str(SCRATCH_BUILD)
    cmd = " && ".join(c.format(b=b) for c in FILES[rel])
    env_cmd = f"cd {TREE} && TRIGGER_CHAIN_BUILD={b} PYTHONDONTWRITEBYTECODE=1 sh -c '{cmd}'"
    prefix = str(OUT / Path(rel).stem)
    resume = resume and Path(prefix + ".killed.txt").exists()
    if not resume:
        for f in (prefix + ".killed.txt", prefix + ".notkilled.txt"):
            Path(f).unlink(missing_ok=True)
    sane = subprocess.run(env_cmd, shell=True, capture_output=True, text=True)
    if sane.returncode != 0:
        raise SystemExit(f"mutation: {rel}: the kill command fails on the unmutated source, so it would "
                         f"'kill' every mutant:\n{sane.stdout[-1500:]}{sane.stderr[-1500:]}")
    t0, c0 = time.monotonic(), os.times()
    subprocess.run([str(BIN / "analyze_mutants"), str(src), env_cmd, "--mutantDir", str(mdir) + "/",
                    "--fromFile", str(listfile), "--noShuffle", "--timeout", str(timeout),
                    "--prefix", prefix, *(["--resume"] if resume else [])], cwd=OUT, capture_output=True, text=True)
    c1 = os.times()
    wall_s, cpu_s = time.monotonic() - t0, (c1.children_user - c0.children_user) + (c1.children_system - c0.children_system)
    src.write_text(original)        # analyze_mutants restores it; make sure
    killed = set(Path(prefix + ".killed.txt").read_text().split()) if Path(prefix + ".killed.txt").exists() else set()
    notkilled = set(Path(prefix + ".notkilled.txt").read_text().split()) \
        if Path(prefix + ".notkilled.txt").exists() else set()
    equivalent_rows = load_equivalent()
    survivors = []
    for i in chosen:
        name = Path(muts[i]["path"]).name
        if name in notkilled:
            m = muts[i]
            why = next((r[3] for r in equivalent_rows
                        if equivalent_matches(r, rel, m)), None)
            survivors.append({"mutant": name, "line": m["line"], "from": m["from"], "to": m["to"], "prev": m["prev"],
                              "equivalent": why})
    tested = len([i for i in chosen if Path(muts[i]["path"]).name in killed | notkilled])
    n_killed = len([i for i in chosen if Path(muts[i]["path"]).name in killed])
    n_equiv = len([s for s in survivors if s["equivalent"]])
    denom = tested - n_equiv
    lo, hi = wilson(n_killed, denom)
    return dict(file=rel, source_sha256=hashlib.sha256(original.encode()).hexdigest(), **stats, inspected=inspected, tested=tested, killed=n_killed,
                equivalent=n_equiv, score=(n_killed / denom if denom else None), ci95=[lo, hi],
                survivors=survivors, command=FILES[rel],
                wall_s_per_mutant=round(wall_s / max(1, len(chosen)), 1),
                cpu_s_per_mutant=round(cpu_s / max(1, len(chosen)), 1))


def retest(r: dict, timeout: float) -> dict:
    """The previous run's survivors of one file again, against the tests as
    they are now (new tests that kill them); the sample stays the same."""
    rel = r["file"]
    src = TREE / rel
    original = src.read_text()
    if hashlib.sha256(original.encode()).hexdigest() != r["source_sha256"]:
        raise SystemExit(f"mutation: {rel} changed since the run being retested: run it afresh")
    equivalent_rows = load_equivalent()

    def why(s):
        return next((e[3] for e in equivalent_rows if equivalent_matches(e, rel, s)), None)

    lines = original.splitlines()
    for s in r["survivors"]:       # a report written before the context was recorded
        s.setdefault("prev", next((l.strip() for l in reversed(lines[:s["line"] - 1]) if l.strip()), ""))
    r = dict(r, survivors=[dict(s, equivalent=why(s)) for s in r["survivors"]])
    r["equivalent"] = len([s for s in r["survivors"] if s["equivalent"]])
    denom = r["tested"] - r["equivalent"]
    r["score"] = r["killed"] / denom if denom else None
    r["ci95"] = list(wilson(r["killed"], denom))
    open_ = [s for s in r["survivors"] if not s["equivalent"]]
    if not open_:
        return r
    mdir = OUT / "mutants" / Path(rel).stem
    listfile = OUT / f"{Path(rel).stem}.retest.txt"
    listfile.write_text("".join(s["mutant"] + "\n" for s in open_))
    b = str(SCRATCH_BUILD)
    cmd = " && ".join(c.format(b=b) for c in FILES[rel])
    env_cmd = f"cd {TREE} && TRIGGER_CHAIN_BUILD={b} PYTHONDONTWRITEBYTECODE=1 sh -c '{cmd}'"
    sane = subprocess.run(env_cmd, shell=True, capture_output=True, text=True)
    if sane.returncode != 0:
        raise SystemExit(f"mutation: {rel}: the kill command fails on the unmutated source:\n"
                         f"{sane.stdout[-1500:]}{sane.stderr[-1500:]}")
    prefix = str(OUT / (Path(rel).stem + ".retest"))
    for f in (prefix + ".killed.txt", prefix + ".notkilled.txt"):
        Path(f).unlink(missing_ok=True)
    subprocess.run([str(BIN / "analyze_mutants"), str(src), env_cmd, "--mutantDir", str(mdir) + "/",
                    "--fromFile", str(listfile), "--noShuffle", "--timeout", str(timeout),
                    "--prefix", prefix], cwd=OUT, capture_output=True, text=True)
    src.write_text(original)
    killed = set(Path(prefix + ".killed.txt").read_text().split()) if Path(prefix + ".killed.txt").exists() else set()
    r["killed_on_retest"] = sorted(killed) + r.get("killed_on_retest", [])
    r["killed"] += len(killed)
    r["survivors"] = [s for s in r["survivors"] if s["mutant"] not in killed]
    r["equivalent"] = len([s for s in r["survivors"] if s["equivalent"]])
    denom = r["tested"] - r["equivalent"]
    r["score"] = r["killed"] / denom if denom else None
    r["ci95"] = list(wilson(r["killed"], denom))
    return r


def report(results: list[dict], args) -> str:
    lines = ["# Mutation testing report (tools/mutation/run.py)", "",
             f"universalmutator mutants, a seeded random sample per file (column tested; seed {args.seed}); "
             "score = killed / (tested - argued equivalent), 95 % Wilson interval.", "",
             "| file | generated | comment-only | inspected: invalid / TCE-equal / duplicate | tested | killed "
             "| equivalent | score | 95 % | CPU s / mutant |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        s = "-" if r["score"] is None else f"{100 * r['score']:.1f} %"
        lines.append(f"| {r['file']} | {r['generated']} | {r['comment_only']} | {r['invalid']} / "
                     f"{r['tce_equivalent']} / {r['duplicate']} | {r['tested']} | {r['killed']} | "
                     f"{r['equivalent']} | {s} | {100 * r['ci95'][0]:.0f}-{100 * r['ci95'][1]:.0f} % | "
                     f"{r.get('cpu_s_per_mutant', '-')} |")
    lines.append("")
    for r in results:
        if r["survivors"]:
            lines.append(f"## Survivors in {r['file']}")
            for s in r["survivors"]:
                tag = f" — equivalent: {s['equivalent']}" if s["equivalent"] else " — **not killed**"
                lines.append(f"- {s['mutant']} line {s['line']}: `{s['from']}` → `{s['to']}`{tag}")
            lines.append("")
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("files", nargs="*", help=f"files to mutate (default: {' '.join(FILES)})")
    ap.add_argument("--sample", type=int, default=None,
                    help="mutants tested per file (default 60 of decision.c and rx_check.c, "
                         f"{SAMPLE_OTHERS} of the others)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=900,
                    help="seconds after which a mutant's kill command counts as hung, i.e. killed "
                         "(an infinite loop); default 900")
    ap.add_argument("--resume", action="store_true",
                    help="keep the verdicts of an interrupted run of the same sample (analyze_mutants --resume)")
    ap.add_argument("--retest", action="store_true",
                    help="run the survivors of the last run (build/mutation/report.json) again against "
                         "the tests as they are now")
    args = ap.parse_args()
    missing = [t for t in ("mutate", "analyze_mutants") if not (BIN / t).exists()]
    if missing:
        print(f"mutation: {', '.join(missing)} not in {BIN} (universalmutator): "
              "`make mutation` installs it (pyproject's `mutation` extra)", file=sys.stderr)
        return 2
    if args.retest:
        prev = json.loads((OUT / "report.json").read_text())
        setup_tree()
        results = []
        for r in prev:
            if args.files and r["file"] not in args.files:
                results.append(r)
                continue
            print(f"mutation: {r['file']}: retesting {len(r['survivors'])} survivors ...", flush=True)
            results.append(retest(r, args.timeout))
            (OUT / "report.json").write_text(json.dumps(results, indent=1))
            (OUT / "report.md").write_text(report(results, args))
        print(f"mutation: report in {OUT / 'report.md'}")
        return 0
    files = args.files or list(FILES)
    for f in files:
        if f not in FILES:
            print(f"mutation: {f}: not one of the files this tool knows ({', '.join(FILES)})", file=sys.stderr)
            return 2
    if not (REAL_BUILD / "firmware" / "gen").is_dir():
        print("mutation: build/firmware/gen missing: run `make firmware simbench` first", file=sys.stderr)
        return 2
    OUT.mkdir(parents=True, exist_ok=True)
    setup_tree()
    # a run of some files replaces their rows of the last report and keeps the others
    prev = json.loads((OUT / "report.json").read_text()) if (OUT / "report.json").exists() else []
    results = [r for r in prev if r["file"] not in files and r["file"] in FILES]
    for f in files:
        print(f"mutation: {f} ...", flush=True)
        n = args.sample if args.sample is not None else SAMPLE_DEFAULT.get(f, SAMPLE_OTHERS)
        r = run_file(f, n, args.seed, args.timeout, args.resume)
        results.append(r)
        print(f"mutation: {f}: {r['killed']}/{r['tested']} killed, {r['equivalent']} argued equivalent, "
              f"{len(r['survivors']) - r['equivalent']} not killed; {r['cpu_s_per_mutant']} CPU s "
              f"({r['wall_s_per_mutant']} wall s) a mutant", flush=True)
        (OUT / "report.json").write_text(json.dumps(results, indent=1))
        (OUT / "report.md").write_text(report(results, args))
    print(f"mutation: report in {OUT / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
