"""``bikegym-nonlinear`` (``eval/nonlinear.py``): linear vs nonlinear bicycle after one seat-post pulse; the study is :mod:`riders.studies.nonlinear`."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from riders.studies.nonlinear import divergence, figure, identification_bias, table


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="bikegym-nonlinear", description="Linear vs nonlinear bicycle after one seat-post pulse."
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("out/nonlinear_pulse.png"),
        help="figure path (default: out/nonlinear_pulse.png; its folder is created)",
    )
    parser.add_argument("--impulse", type=float, default=20.0, help="pulse impulse [N s] (default 20)")
    parser.add_argument("--duration", type=float, default=0.25, help="pulse duration [s] (default 0.25)")
    parser.add_argument("--seconds", type=float, default=4.0, help="ride length [s] (default 4)")
    parser.add_argument("--table", action="store_true", help="also print the Table 3 peaks (Markdown)")
    parser.add_argument(
        "--large", type=float, default=40.0, help="second impulse of the table [N s] (default 40)"
    )
    parser.add_argument("--no-figure", action="store_true", help="do not write the figure")
    parser.add_argument(
        "--divergence", type=int, default=0, metavar="SEEDS",
        help="also ride the Table 3 riders under the default random pulses, SEEDS episodes per run "
        "(default 0: not)",
    )  # fmt: skip
    parser.add_argument(
        "--episode", type=float, default=60.0, help="episode length of --divergence [s] (default 60)"
    )
    parser.add_argument(
        "--bias", type=int, default=0, metavar="SEEDS",
        help="also identify the Table 3 riders simulated on both models, SEEDS runs each (default 0: not)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    for name in ("divergence", "bias"):
        if getattr(args, name) < 0:
            parser.error(f"--{name} must be a non-negative number of seeds, got {getattr(args, name)}")
    for name in ("impulse", "duration", "seconds", "large", "episode"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            parser.error(f"--{name} must be a positive number, got {value!r}")
    if not args.no_figure:
        figure(args.out, args.impulse, args.duration, args.seconds)
    if args.table:
        print(table((args.impulse, args.large), args.duration, args.seconds))
    if args.divergence:
        print(divergence(args.divergence, args.episode))
    if args.bias:
        print(identification_bias(args.bias))
    return 0


if __name__ == "__main__":
    sys.exit(main())
