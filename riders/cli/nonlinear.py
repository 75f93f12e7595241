"""``bikegym-nonlinear`` (``eval/nonlinear.py``): linear vs nonlinear bicycle after one seat-post pulse; the study is :mod:`riders.studies.nonlinear`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from riders.cli import numbers
from riders.cli.numbers import MAX_IMPULSE, count, real
from riders.cli.outputs import add_force, check_output_file, matplotlib_png
from riders.studies.nonlinear import divergence, figure, identification_bias, table

IMPULSE = real(0.0, MAX_IMPULSE, "N s")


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
    parser.add_argument(
        "--impulse", type=IMPULSE, default=20.0, help="pulse impulse [N s], at most 1000 (default 20)"
    )
    parser.add_argument(
        "--duration",
        type=real(0.0, 10.0, "s"),
        default=0.25,
        help="pulse duration [s], at most 10 (default 0.25)",
    )
    parser.add_argument(
        "--seconds", type=numbers.duration, default=4.0, help="ride length [s], at most 3600 (default 4)"
    )
    parser.add_argument("--table", action="store_true", help="also print the Table 3 peaks (Markdown)")
    parser.add_argument(
        "--large",
        type=IMPULSE,
        default=40.0,
        help="second impulse of the table [N s], at most 1000 (default 40)",
    )
    parser.add_argument("--no-figure", action="store_true", help="do not write the figure")
    parser.add_argument(
        "--divergence", type=count(0), default=0, metavar="SEEDS",
        help="also ride the Table 3 riders under the default random pulses, SEEDS episodes per run "
        "(default 0: not)",
    )  # fmt: skip
    parser.add_argument(
        "--episode",
        type=numbers.duration,
        default=60.0,
        help="episode length of --divergence [s], at most 3600 (default 60)",
    )
    parser.add_argument(
        "--bias", type=count(0), default=0, metavar="SEEDS",
        help="also identify the Table 3 riders simulated on both models, SEEDS runs each (default 0: not)",
    )  # fmt: skip
    add_force(parser)
    args = parser.parse_args(argv)
    if not args.no_figure:
        try:  # before the work; never over a file that is not this command's figure
            check_output_file(args.out, "--out", matplotlib_png, "a figure", args.force)
        except ValueError as exc:
            parser.error(str(exc))
    try:
        if not args.no_figure:
            figure(args.out, args.impulse, args.duration, args.seconds)
        if args.table:
            print(table((args.impulse, args.large), args.duration, args.seconds))
    except (
        ValueError,
        ArithmeticError,
    ) as exc:  # a pulse the env refuses (above 100 kN), the model out of range
        what = f"--impulse {args.impulse:g} N s over --duration {args.duration:g} s"
        print(f"error: {what}: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    if args.divergence:
        print(divergence(args.divergence, args.episode))
    if args.bias:
        print(identification_bias(args.bias))
    return 0


if __name__ == "__main__":
    sys.exit(main())
