#!/usr/bin/env python
"""Validate the identification on simulated experiments with known riders.

Runs the perturbation experiment in the treadmill env with each rider (the 15 Table 3 riders at
their speeds, the Table 2 full models, the speed-scheduled rider between the paper's speeds, the
Table 5 LQR riders, a delayed rider; optionally a PPO rider), adds a remnant calibrated to a
steer FIR VAF like the paper's, identifies each 90 s run and compares the identified gains with
the true ones. Prints a table and a summary; --json writes every record. Exit status 1 if a
run failed, 2 on bad input.

examples:
  python eval/validate.py --cases table3 --seeds 0 1 2 --json validation.json
  python eval/validate.py --cases table3 --seeds 0 --workers 2      # the 15 Table 3 runs
  python eval/validate.py --noise-free --cases table3
"""

from __future__ import annotations

import argparse
import json
import os
import sys

KINDS = ("table3", "table2", "scheduled", "lqr", "delay", "ppo")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--cases",
        nargs="+",
        default=["table3", "table2", "scheduled", "lqr", "delay"],
        help=f"case groups from {KINDS} or case names (e.g. table3-252); default: all but ppo",
    )
    parser.add_argument(
        "--ppo",
        default=None,
        help="PPO rider file or run folder ('pretrained' for the shipped one; default: none, needed by "
        "--cases ppo)",
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="seeds (default: 0 1 2)")
    parser.add_argument("--duration", type=float, default=90.0, help="run length [s] (default: 90)")
    parser.add_argument(
        "--fir-vaf",
        type=float,
        default=70.0,
        help="steer FIR VAF [%%] the remnant is calibrated to, in (1, 100] (default: 70)",
    )
    parser.add_argument(
        "--noise-free", action="store_true", help="no remnant (default: a remnant for --fir-vaf)"
    )
    parser.add_argument(
        "--criterion",
        choices=("fir", "paper"),
        default=None,
        help="gray-box criterion: FIR-consistent or eq. 19 as printed (default: fir)",
    )
    parser.add_argument(
        "--workers", type=int, default=os.cpu_count() or 1, help="worker processes (default: all cores)"
    )
    parser.add_argument("--json", metavar="OUT", default=None, help="write the report as JSON (atomically)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    from bikegym.threads import single_threaded_blas

    single_threaded_blas()  # many tiny matrix operations: BLAS threads only cost time
    if args.workers < 1:
        parser.error(f"--workers must be at least 1, got {args.workers}")
    if not 1 < args.fir_vaf <= 100:
        hint = (
            f" (a fraction? give {100 * args.fir_vaf:g} for {args.fir_vaf:g})"
            if 0 < args.fir_vaf <= 1
            else ""
        )
        parser.error(f"--fir-vaf must be a VAF in (1, 100] %, got {args.fir_vaf:g}{hint}")

    from riders.identification import IdentificationSettings, write_json
    from riders.identification.validation import paper_cases, validate_runs

    ppo = args.ppo if ("ppo" in args.cases or args.ppo) else None
    if "ppo" in args.cases and ppo is None:
        parser.error("--cases ppo needs --ppo PATH (or --ppo pretrained)")
    every = paper_cases(ppo_path=ppo)
    groups = {
        "table3": [c for c in every if c.kind == "table3" and not c.delay],
        "table2": [c for c in every if c.kind == "table2"],
        "scheduled": [c for c in every if c.kind == "scheduled"],
        "lqr": [c for c in every if c.kind == "lqr"],
        "delay": [c for c in every if c.delay],
        "ppo": [c for c in every if c.kind == "ppo"],
    }
    by_name = {c.name: c for c in every}
    cases = []
    for item in args.cases:
        if item in groups:
            cases += groups[item]
        elif item in by_name:
            cases.append(by_name[item])
        else:
            parser.error(f"unknown case {item!r}: expected a group {KINDS} or one of {sorted(by_name)}")
    settings = (
        IdentificationSettings()
        if args.criterion is None
        else IdentificationSettings(criterion=args.criterion)
    )
    try:
        report = validate_runs(
            cases,
            seeds=args.seeds,
            settings=settings,
            duration=args.duration,
            target_fir_vaf=None if args.noise_free else args.fir_vaf / 100.0,
            remnant_rms=0.0 if args.noise_free else None,
            processes=args.workers,
            progress=not args.no_progress,
        )
    except (ValueError, RuntimeError) as exc:
        print(f"validate.py: error: {exc}", file=sys.stderr)
        return 2
    print(report.table())
    print()
    print(json.dumps(report.summary(), indent=2))
    print(f"\n{len(report.records)} runs in {report.wall_time:.1f} s wall time with {args.workers} worker(s)")
    if args.json:
        print(f"wrote {write_json(report.to_json(), args.json)}")
    return 1 if report.errors() else 0


if __name__ == "__main__":
    sys.exit(main())
