#!/usr/bin/env python
"""Reproduce Schwab et al. (2013) and validate its method: writes OUT/index.md with PNG figures.

Uses only built-in defaults (no data, no training).

examples:

    python eval/reproduce.py --out report/          # the full report (< 10 min on 2 cores)
    python eval/reproduce.py --out /tmp/r --quick   # a sub-minute smoke version
"""

from __future__ import annotations

import argparse
import os
import sys
import time


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--out", default="report", help="output folder (replaced atomically; default: report)"
    )
    parser.add_argument(
        "--quick", action="store_true", help="shrink every simulation for a sub-minute smoke run"
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="processes for the identification (default: 2)",
    )
    parser.add_argument(
        "--seed", type=int, default=2013, help="base seed of every random draw (default: 2013)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error(f"--workers must be at least 1, got {args.workers}")

    from bikegym.threads import single_threaded_blas
    from riders.report import build_report

    single_threaded_blas()

    start = time.perf_counter()

    def announce(section) -> None:
        print(f"[{time.perf_counter() - start:6.1f} s] {section.title}", flush=True)
        for line in section.summary:
            print(f"    {line}", flush=True)

    build_report(
        args.out, quick=args.quick, workers=args.workers, seed=args.seed,
        progress=not args.no_progress, on_section=announce,
    )  # fmt: skip
    print(f"wrote {os.path.join(args.out, 'index.md')} in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
