#!/usr/bin/env python
"""Reproduce Schwab et al. (2013) and validate its method: writes OUT/index.md with PNG figures.

Uses only built-in defaults (no data, no training).

examples:

    python eval/reproduce.py --out report/          # the full report
    python eval/reproduce.py --out /tmp/r --quick   # a half-minute smoke version
    python eval/reproduce.py --executor dask://scheduler:8786   # the cases on a Dask cluster

Every simulated case (identification runs, rider comparisons) is stored in a result cache
(--cache, default ``$BIKEGYM_CACHE`` or ``~/.cache/bikegym``) under a hash of its inputs and of
the code it ran: a second report with nothing changed reads them back; a changed setting or
source file recomputes only the cases it touches. Before each section it prints an ETA (the
section's time in the last report written with this cache).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from riders.experiments import add_arguments, runner_from_args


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
        "--seed", type=int, default=2013, help="base seed of every random draw (default: 2013)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_arguments(parser)
    args = parser.parse_args(argv)
    runner = runner_from_args(args, parser, progress=not args.no_progress)

    from bikegym.threads import single_threaded_blas
    from riders.report import build_report

    single_threaded_blas()

    start = time.perf_counter()
    mode = "quick" if args.quick else "full"
    history = _load_timings(runner)
    timings: dict[str, float] = {}
    clock = [start]

    def begin(i: int, n: int, make) -> None:
        clock[0] = time.perf_counter()
        last = history.get(mode, {}).get(make.__name__)
        eta = (
            f"ETA {last:.0f} s (its time in the last report with this cache)"
            if last is not None
            else "ETA unknown (first report with this cache)"
        )
        print(
            f"[{clock[0] - start:6.1f} s] section {i + 1}/{n}: {make.__name__.replace('_', ' ')}; {eta}",
            flush=True,
        )

    def announce(section) -> None:
        now = time.perf_counter()
        print(f"[{now - start:6.1f} s] {section.title}: done in {now - clock[0]:.1f} s", flush=True)
        for line in section.summary:
            print(f"    {line}", flush=True)

    def timed_begin(i, n, make) -> None:
        if i > 0:
            timings[names[i - 1]] = time.perf_counter() - clock[0]
        begin(i, n, make)

    from riders.report import sections

    names = [make.__name__ for make in sections()]
    print(f"cases run on {runner.describe()}", flush=True)
    try:
        with runner:
            build_report(
                args.out, quick=args.quick, seed=args.seed, progress=not args.no_progress,
                on_section=announce, runner=runner, on_start=timed_begin,
            )  # fmt: skip
    except ValueError as exc:  # a bad executor or cache found while running (e.g. no scheduler)
        print(f"reproduce: error: {exc}", file=sys.stderr)
        return 2
    timings[names[-1]] = time.perf_counter() - clock[0]
    _save_timings(runner, history, mode, timings)
    cached = (
        f"; {runner.reused} cases read from the cache, {runner.computed} computed" if runner.cache else ""
    )
    print(f"wrote {os.path.join(args.out, 'index.md')} in {time.perf_counter() - start:.1f} s{cached}")
    return 0


def _timings_path(runner):
    return None if runner.cache is None else runner.cache.root / "report-timings.json"


def _load_timings(runner) -> dict:
    import json

    path = _timings_path(runner)
    try:
        data = json.loads(path.read_text()) if path is not None and path.exists() else {}
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _save_timings(runner, history: dict, mode: str, timings: dict) -> None:
    import json

    from bikegym.files import write_text_atomic

    path = _timings_path(runner)
    if path is not None:
        history = dict(history)
        history[mode] = {k: round(v, 2) for k, v in timings.items()}
        try:
            write_text_atomic(path, json.dumps(history, indent=1))
        except OSError:
            pass


if __name__ == "__main__":
    sys.exit(main())
