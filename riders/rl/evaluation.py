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

from riders.evaluation import HELDOUT_SEED, HELDOUT_SPEEDS, EvalResult, evaluate_rider, format_summary

__all__ = ["HELDOUT_SEED", "EvalResult", "evaluate_rider", "format_summary", "main"]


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
    args = parser.parse_args(argv)
    from riders.ppo import PPORider

    rider = (
        PPORider.pretrained(dt=args.dt)
        if args.rider == "pretrained"
        else PPORider.load(args.rider, dt=args.dt)
    )
    result = evaluate_rider(
        rider, args.speeds, args.episodes, args.duration, args.seed, dt=args.dt, progress=True
    )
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
