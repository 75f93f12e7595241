"""``python -m riders.rl.evaluation``: the held-out survival evaluation of a PPO rider.

The evaluator itself is :mod:`riders.evaluation` (one for every rider and every comparison);
its names are re-exported here for the training code. The evaluation of the issue (100 held-out
episodes at 2.2, 3.2, 4.3, 6.1 and 7.3 m/s) is ``python -m riders.rl.evaluation --rider pretrained``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import fields
from typing import Any

import numpy as np

from riders.evaluation import (
    HELDOUT_SEED,
    HELDOUT_SPEEDS,
    EvalResult,
    episode_layout,
    evaluate_rider,
    format_summary,
)

__all__ = ["HELDOUT_SEED", "EvalResult", "evaluate_rider", "evaluate_ppo", "format_summary", "main"]

_SCALARS = ("duration", "dt", "meta")


def _load_ppo(source: str, dt: float | None):
    from riders.ppo import PPORider

    return PPORider.pretrained(dt=dt) if source == "pretrained" else PPORider.load(source, dt=dt)


def _speed_case(job: tuple[str, float, int, float, int, float | None]) -> dict[str, Any]:
    """The episodes of one speed (a pure function of the rider file and these numbers)."""
    source, v, episodes, duration, seed, dt = job
    result = evaluate_rider(_load_ppo(source, dt), [v], episodes, duration, seed, dt=dt)
    return {f.name: getattr(result, f.name) for f in fields(result)}


def evaluate_ppo(
    source: str,
    speeds: Sequence[float] = HELDOUT_SPEEDS,
    episodes: int = 100,
    duration: float = 60.0,
    seed: int = HELDOUT_SEED,
    dt: float | None = None,
    runner: Any = None,
) -> EvalResult:
    """:func:`evaluate_rider` of a PPO rider file, one case per speed through ``runner``.

    ``source`` is ``"pretrained"``, a run folder or a rider ``.npz``. Speed ``s`` gets the seeds
    ``seed + s * episodes + j`` as in :func:`evaluate_rider`, so the result equals its; each
    speed's episodes are one case of ``runner`` (:class:`riders.experiments.Runner`: executor and
    result cache, keyed by the rider file's SHA-256 and these arguments).
    """
    from riders.experiments import Runner
    from riders.identification.validation import _rider_digest

    _load_ppo(source, dt)  # a bad rider file fails here, once, with its own message
    # the same checks and seeds as evaluate_rider: speed s's episodes start at row s * episodes
    speed, seeds = episode_layout(speeds, episodes, seed)
    ep = speed.size // len(speeds)
    jobs = [
        (source, float(speed[r]), ep, float(duration), int(seeds[r]), dt) for r in range(0, speed.size, ep)
    ]
    digest = _rider_digest(source)
    inputs = [
        {"task": "riders.rl.evaluation._speed_case", "job": list(j[1:]), "rider_file": digest} for j in jobs
    ]
    own = runner is None
    runner = runner or Runner("local", workers=1, progress=False)
    try:
        parts = runner.run(_speed_case, jobs, inputs=inputs, desc="evaluate")
    finally:
        if own:
            runner.close()
    names = [f.name for f in fields(EvalResult) if f.name not in _SCALARS]
    arrays = {k: np.concatenate([np.asarray(p[k]) for p in parts]) for k in names}
    return EvalResult(**arrays, duration=float(parts[0]["duration"]), dt=float(parts[0]["dt"]),
                      meta=dict(parts[0]["meta"]))  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m riders.rl.evaluation``: the held-out survival evaluation of a PPO rider."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--rider",
        default="pretrained",
        help="'pretrained', a run folder or a rider .npz file (default: pretrained)",
    )
    parser.add_argument("--episodes", type=int, default=100, help="episodes per speed (default 100)")
    parser.add_argument(
        "--speeds",
        type=float,
        nargs="+",
        default=list(HELDOUT_SPEEDS),
        help=f"speeds [m/s] (default: {' '.join(f'{v:g}' for v in HELDOUT_SPEEDS)})",
    )
    parser.add_argument("--duration", type=float, default=60.0, help="episode length [s] (default: 60)")
    parser.add_argument(
        "--seed",
        type=int,
        default=HELDOUT_SEED,
        help=f"first episode seed (default: {HELDOUT_SEED}, held out)",
    )
    parser.add_argument(
        "--dt", type=float, default=None, help="env control period [s] (default: the rider's)"
    )
    parser.add_argument(
        "--json", default=None, help="also write the per-speed summary to this JSON file (default: none)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    from riders.experiments import add_arguments, runner_from_args

    add_arguments(parser)
    args = parser.parse_args(argv)
    runner = runner_from_args(args, parser, progress=not args.no_progress)
    from bikegym.files import check_writable

    try:
        if args.json:
            check_writable(args.json, "--json")  # before the work
        rider = _load_ppo(args.rider, args.dt)
        with runner:  # one case per speed: a local pool or a Dask cluster rides the speeds in parallel
            result = evaluate_ppo(
                args.rider, args.speeds, args.episodes, args.duration, args.seed, args.dt, runner=runner
            )
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"rider: {args.rider} ({rider!r})")
    print(format_summary(result))
    if args.json:
        from bikegym.files import write_text_atomic

        record = {
            "command": "python -m riders.rl.evaluation "
            + " ".join(argv if argv is not None else sys.argv[1:]),
            "rider": args.rider,
            "episodes_per_speed": args.episodes,
            "duration_s": args.duration,
            "first_seed": args.seed,
            "dt": result.dt,
            "survival": result.survival(),
            "summary": result.summary(),
        }
        write_text_atomic(args.json, json.dumps(record, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
