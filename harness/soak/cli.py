"""``python -m harness soak [--quick] [--seed S] [--json OUT] [--can-frames N] [--air-frames N]``."""
from __future__ import annotations

import sys
from dataclasses import replace

EPILOG = ("examples:\n  python -m harness soak --quick --json soak.json     (4000 hostile CAN frames, CI)\n"
          "  nice -n 19 python -m harness soak --seed 7 --json full.json     (10^7 CAN, 10^5 air frames)\n"
          "  python -m harness soak --quick --plant-false-opening     (the self check: must exit 1)\n"
          "exit status: 0 every invariant held, 1 one broke (each named on stderr and in the JSON's "
          "violations), 2 bad arguments or no bench, 130 interrupted (the JSON so far is marked partial)")


def add_parser(sub) -> None:
    import argparse
    so = sub.add_parser("soak", help="the whole bench under hostile CAN and air traffic, faults, resets; "
                                     "judged by the safety invariants (docs/soak.md)",
                        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    so.add_argument("--quick", action="store_true", help="the CI preset (default: the full run)")
    so.add_argument("--seed", type=int, default=None, help="the schedule's seed (default 1)")
    so.add_argument("--json", metavar="OUT", help="write the result here (also what was done at a Ctrl-C, "
                                                  "marked partial)")
    so.add_argument("--can-frames", type=int, default=None, metavar="N", help="hostile CAN frames to send")
    so.add_argument("--air-frames", type=int, default=None, metavar="N", help="hostile air frames to send")
    so.add_argument("--per-segment", type=int, default=None, metavar="N",
                    help="hostile CAN frames per 10 ms (default 20 quick, 30 full: ~40-60 %% bus load)")
    so.add_argument("--client", choices=["pipelined", "plain"], default="pipelined",
                    help="plain: one command, then its reply (the Bench's methods); for comparison")
    so.add_argument("--plant-false-opening", action="store_true",
                    help="send, half-way, one trigger built with the vehicle's key: the soak must catch it")


def _positive(name: str, v: int | None) -> None:
    if v is not None and v < 1:
        raise ValueError(f"{name} {v}: give a positive number")


def main(args) -> int:
    from . import run

    for name, v in (("--can-frames", args.can_frames), ("--per-segment", args.per_segment)):
        _positive(name, v)
    if args.air_frames is not None and args.air_frames < 0:
        raise ValueError(f"--air-frames {args.air_frames}: give 0 or more")
    if args.json:
        from ..runs import check_output_file
        check_output_file(args.json, "--json")
    cfg = run.QUICK if args.quick else run.FULL
    changes = {k: v for k, v in (("seed", args.seed), ("can_frames", args.can_frames),
                                 ("air_frames", args.air_frames), ("can_per_segment", args.per_segment))
               if v is not None}
    cfg = replace(cfg, plant_false_opening=args.plant_false_opening, **changes)
    soak = run.Soak(cfg, progress=lambda line: print(line, file=sys.stderr, flush=True),
                    window=1 if args.client == "plain" else run.WINDOW)
    result = soak.run()
    result["client"] = args.client
    if args.json:
        run.write_json(args.json, result)
    g = result["gw_status"]
    print(f"soak: {result['can_hostile_frames']} hostile CAN frames ({result['can_frames_per_wall_s']} per wall s, "
          f"{result['can_frames_per_bench_cpu_s']} per bench-CPU s), "
          f"{result['air_hostile_frames']} air frames, {result['virtual_s']:.1f} virtual s in "
          f"{result['wall_s']:.1f} wall s; GW_Status gap max {g['gap_max_clean_ms']} ms, p99 "
          f"{g['gap_p99_clean_ms']} ms outside fault windows; {result['bus_off_count']} bus-offs; "
          f"{result['false_openings_count']} false openings")
    for v in result["violations"]:
        print(f"soak: invariant broken: {v}", file=sys.stderr)
    if result["partial"]:
        print(f"soak: partial: {result['partial_reason']}" + (f"; the result so far is in {args.json}"
                                                              if args.json else ""), file=sys.stderr)
        return 130 if "Ctrl-C" in (result["partial_reason"] or "") else 1
    return 1 if result["violations"] else 0
