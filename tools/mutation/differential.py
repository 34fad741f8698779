#!/usr/bin/env python3
"""Differential check of decision.c's surviving mutants (docs/mutation.md
"Differential check"): the original and each mutant built with the host
library's flags, every public function run on the same seeded sample of states
and calibrations, and the outputs compared. A survivor whose verdicts differ
somewhere is a gap in the tests (the state is printed, for a test); one whose
outputs agree to float rounding over the whole sample backs an argument of
equivalence (it proves nothing alone).

    .venv/bin/python tools/mutation/differential.py [--states N] [--seed S] [MUTANT.c ...]

Without mutants: the survivors of the last `make mutation` of decision.c
(build/mutation/decision.notkilled.txt, the mutant files beside it).
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "firmware" / "common" / "decision.c"
DRIVER = Path(__file__).with_name("decision_diff.c")
MUT = ROOT / "build" / "mutation"
# firmware/Makefile HOST_CFLAGS, as an executable
CFLAGS = ["-std=gnu11", "-O2", "-Wall", "-Wextra", "-fno-fast-math", "-ffp-contract=off",
          f"-I{ROOT / 'firmware' / 'common'}"]
OUT_COLS = ("min_gap_m", "t_min_s", "inevitable", "ttc_s", "d_req_mps2", "bound_m_corner_m",
            "bound_inevitable", "bound_v_min_mps")
VERDICTS = ("inevitable", "bound_inevitable")
GAP_TOL_M = 1e-3        # what a test of the criterion asserts against the oracle is 1 cm


def states(n: int, seed: int) -> np.ndarray:
    """(n, 8) float32: v, a0, gap, v_obst, d_obst, d_max, t_dead, t_ramp over the
    decision's domain (decision.h) and beyond the gateway's gate (speeds from 0),
    with the edges drawn often: standing, creeping, not braking, an obstacle at the
    ego's speed, no dead time."""
    rng = np.random.default_rng(seed)
    v = rng.uniform(0, 70, n)
    slow = rng.random(n) < 0.25
    v[slow] = rng.uniform(0, 3, slow.sum())
    v[rng.random(n) < 0.03] = 0.0
    a0 = rng.uniform(0, 12, n)
    a0[rng.random(n) < 0.3] = 0.0
    d_max = rng.uniform(1, 12, n)
    gap = rng.uniform(-1, 1, n) * np.where(rng.random(n) < 0.5, 5, 150)
    v_obst = v * rng.uniform(0, 1.2, n)
    v_obst[rng.random(n) < 0.3] = 0.0
    same = rng.random(n) < 0.05
    v_obst[same] = v[same]
    d_obst = rng.uniform(0, 12, n)
    d_obst[rng.random(n) < 0.4] = 0.0
    t_dead = rng.uniform(0, 0.5, n)
    t_dead[rng.random(n) < 0.1] = 0.0
    t_ramp = rng.uniform(0.02, 1.0, n)
    return np.stack([v, a0, gap, v_obst, d_obst, d_max, t_dead, t_ramp], axis=1).astype(np.float32)


def build(src: Path, exe: Path) -> str | None:
    r = subprocess.run(["gcc", *CFLAGS, "-o", str(exe), str(DRIVER), str(src), "-lm"],
                       capture_output=True, text=True)
    return None if r.returncode == 0 else r.stderr.strip().splitlines()[0]


def run(exe: Path, inp: Path, out: Path) -> np.ndarray:
    subprocess.run([str(exe), str(inp), str(out)], check=True, timeout=600)
    return np.fromfile(out, dtype=np.float32).reshape(-1, len(OUT_COLS))


def compare(ref: np.ndarray, mut: np.ndarray) -> dict:
    res = {}
    for k, name in enumerate(OUT_COLS):
        a, b = ref[:, k], mut[:, k]
        both = np.isfinite(a) & np.isfinite(b)
        same_kind = (np.isfinite(a) == np.isfinite(b)) & ((np.isnan(a) == np.isnan(b)))
        d = np.abs(a[both] - b[both])
        res[name] = {"max_abs": float(d.max()) if d.size else 0.0,
                     "differ": int((d > 0).sum()), "kind_differ": int((~same_kind).sum())}
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mutants", nargs="*", type=Path)
    ap.add_argument("--states", type=int, default=200_000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    mutants = args.mutants
    if not mutants:
        listing = MUT / "decision.notkilled.txt"
        if not listing.exists():
            print(f"differential: no mutants given and no {listing} (run `make mutation` first)", file=sys.stderr)
            return 2
        mutants = [MUT / "mutants" / "decision" / m for m in listing.read_text().split()]
    missing = [m for m in mutants if not m.exists()]
    if missing:
        print(f"differential: {missing[0]}: no such mutant file", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        inp = t / "states.bin"
        x = states(args.states, args.seed)
        x.tofile(inp)
        err = build(SRC, t / "orig")
        if err:
            print(f"differential: {SRC}: does not build: {err}", file=sys.stderr)
            return 2
        ref = run(t / "orig", inp, t / "orig.out")
        src_lines = SRC.read_text().splitlines()
        print(f"{len(x)} states (seed {args.seed}); per mutant: the line changed, then for each output "
              f"the states where it differs and the largest difference")
        for m in mutants:
            mlines = m.read_text().splitlines()
            changed = [i for i, (p, q) in enumerate(zip(src_lines, mlines)) if p != q]
            where = f"line {changed[0] + 1}: {mlines[changed[0]].strip()}" if changed else "(no line changed)"
            err = build(m, t / "mut")
            if err:
                print(f"{m.name}: does not build: {err}")
                continue
            c = compare(ref, run(t / "mut", inp, t / "mut.out"))
            verdicts = sum(c[v]["differ"] + c[v]["kind_differ"] for v in VERDICTS)
            gap = c["min_gap_m"]
            flag = "VERDICTS DIFFER" if verdicts else (
                "gap differs > 1 mm" if gap["max_abs"] > GAP_TOL_M or gap["kind_differ"] else "agrees")
            print(f"{m.name}: {where}\n  {flag}: " + ", ".join(
                f"{k} {v['differ'] + v['kind_differ']} (max {v['max_abs']:.3g})" for k, v in c.items()
                if v["differ"] or v["kind_differ"]))
            if verdicts:
                k = OUT_COLS.index("inevitable")
                mut = run(t / "mut", inp, t / "mut.out")
                idx = np.flatnonzero((ref[:, k] != mut[:, k]) | (ref[:, 6] != mut[:, 6]))[:3]
                for i in idx:
                    print("    state (v, a0, gap, v_obst, d_obst, d_max, t_dead, t_ramp) = "
                          + ", ".join(f"{float(f):.6g}" for f in x[i]) + f": original {ref[i].tolist()}, mutant {mut[i].tolist()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
