"""Where the project's build products live.

Everything is found relative to the repository root, so the harness works from
any working directory and from a fresh clone after ``make flash-sim``.
"""
from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BUILD = Path(os.environ.get("TRIGGER_CHAIN_BUILD") or ROOT / "build")    # set but empty: the default
FIRMWARE = BUILD / "firmware"
BENCH_BINARY = BUILD / "simbench" / "simbench"
#: where `make flash-sim` keeps its bench's socket, log and state file
SIM_STATE_DIR = Path(os.environ.get("TRIGGER_CHAIN_SIM_DIR", BUILD / "sim"))
SIM_STATE_FILE = SIM_STATE_DIR / "bench.json"

#: chip name -> default image; the four rims share one image and tell their
#: wheel from the strap pins the board drives (PG1:PG0).
DEFAULT_IMAGES = {
    "gateway": FIRMWARE / "gateway.elf",
    "transmitter": FIRMWARE / "transmitter.elf",
    "rim_fl": FIRMWARE / "rim.elf",
    "rim_fr": FIRMWARE / "rim.elf",
    "rim_rl": FIRMWARE / "rim.elf",
    "rim_rr": FIRMWARE / "rim.elf",
}

CHIPS = tuple(DEFAULT_IMAGES)
RIMS = ("rim_fl", "rim_fr", "rim_rl", "rim_rr")


def test_image(name: str) -> Path:
    """A test image built from firmware/test/<name>/."""
    return FIRMWARE / "test" / f"{name}.elf"


def build_id() -> str:
    """The build id the firmware was compiled with (firmware/Makefile writes it)."""
    return (FIRMWARE / "build_id.txt").read_text().strip()
