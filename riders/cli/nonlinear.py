"""Linear vs nonlinear bicycle after one seat-post pulse, with the paper's identified riders.

Writes a figure (default ``docs/nonlinear_pulse.png``): roll, steer, heading and front-contact
lateral position of the treadmill env on the linear model and on the nonlinear model of the
same (Table 6) parameters, both ridden by the paper's identified rider of runs 248, 252 and
255 (2.15, 4.25, 7.32 m/s), after a half-sine pulse of ``--impulse`` N s (default 20 N s, the
size of run 105's measured pulses) lasting ``--duration`` s. With ``--table`` it also prints,
for every run of Table 3, the peak of each signal on both models at ``--impulse`` and at
``--large`` N s (default 40 N s, near the largest pulse of the old default distribution), as
a Markdown table.

Usage::

    python eval/nonlinear.py [--out docs/nonlinear_pulse.png] [--impulse 20] [--table]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from bikegym import Bicycle, BicycleParameters
from bikegym.envs import TreadmillEnv
from bikegym.nonlinear import ConstraintError
from riders import IdentifiedRider
from riders.paper import RUN_IDS

SIGNALS = (
    ("phi", "roll [rad]"),
    ("delta", "steer [rad]"),
    ("psi", "heading [rad]"),
    ("y_Q", "front contact y [m]"),
)
FIGURE_RUNS = (248, 252, 255)
START = 0.5  # pulse start [s]


def ride(run: int, model: str, impulse: float, duration: float, seconds: float) -> dict[str, np.ndarray]:
    """One ride of run ``run``'s rider after one pulse; the info signals per control step."""
    params = BicycleParameters.schwab2013()
    rider = IdentifiedRider.from_paper(run)
    peak = impulse * math.pi / (2.0 * duration)  # a half sine of this peak carries the impulse
    bicycle = params if model == "nonlinear" else Bicycle.from_parameters(params, name="schwab2013-table6")
    env = TreadmillEnv(
        bicycle=bicycle, model=model, speed=rider.speed, pulses=[(START, duration, peak)],
        terminate_off_belt=False,
    )  # fmt: skip
    obs, info = env.reset(seed=0)
    out: dict[str, list[float]] = {"t": [0.0], **{k: [info[k]] for k, _ in SIGNALS}, "fallen": [False]}
    state = None
    for step in range(int(round(seconds / env.dt))):
        action, state = rider.predict(obs, state, episode_start=np.array([step == 0]))
        obs, _, terminated, _, info = env.step(action)
        out["t"].append(info["t"])
        for k, _ in SIGNALS:
            out[k].append(info[k])
        out["fallen"].append(bool(info["fallen"]))
        if terminated:
            break
    return {k: np.array(v) for k, v in out.items()}


def figure(path: Path, impulse: float, duration: float, seconds: float) -> None:
    import matplotlib

    matplotlib.use("Agg")  # a script: no display needed
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(SIGNALS), len(FIGURE_RUNS), figsize=(11, 8.5), sharex=True, squeeze=False)
    for j, run in enumerate(FIGURE_RUNS):
        lin = ride(run, "linear", impulse, duration, seconds)
        non = ride(run, "nonlinear", impulse, duration, seconds)
        speed = IdentifiedRider.from_paper(run).speed
        for i, (key, label) in enumerate(SIGNALS):
            ax = axes[i, j]
            ax.axvspan(START, START + duration, color="0.9", lw=0)
            ax.plot(lin["t"], lin[key], color="C0", lw=1.4, label="linear")
            ax.plot(non["t"], non[key], color="C3", lw=1.2, ls="--", label="nonlinear")
            if j == 0:
                ax.set_ylabel(label)
            if i == 0:
                ax.set_title(f"run {run}, {speed:.2f} m/s")
            if i == len(SIGNALS) - 1:
                ax.set_xlabel("time [s]")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle(
        f"Identified riders of Table 3 after a {impulse:g} N s seat-post pulse ({duration:g} s half sine, grey): "
        "linear vs nonlinear Whipple bicycle, Table 6 parameters",
        fontsize=10,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    print(f"wrote {path}")


def table(impulses: tuple[float, ...], duration: float, seconds: float) -> str:
    head = "| run | v [m/s] | impulse [N s] | peak roll lin / nonlin [rad] | peak steer | peak heading | peak y_Q [m] |"
    lines = [head, "|---|---|---|---|---|---|---|"]
    for run in RUN_IDS:
        speed = IdentifiedRider.from_paper(run).speed
        for impulse in impulses:
            cells = []
            rides = []
            for model in ("linear", "nonlinear"):
                try:
                    rides.append(ride(run, model, impulse, duration, seconds))
                except ConstraintError:
                    rides.append(None)
            for key, _ in SIGNALS:
                a, b = (np.abs(r[key]).max() if r is not None else math.nan for r in rides)
                fell = [r is not None and r["fallen"].any() for r in rides]
                mark = ["*" if f else "" for f in fell]
                cells.append(f"{a:.3f}{mark[0]} / {b:.3f}{mark[1]}")
            lines.append(f"| {run} | {speed:.2f} | {impulse:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("docs/nonlinear_pulse.png"),
        help="figure path (default: docs/nonlinear_pulse.png)",
    )
    parser.add_argument("--impulse", type=float, default=20.0, help="pulse impulse [N s] (default 20)")
    parser.add_argument("--duration", type=float, default=0.25, help="pulse duration [s] (default 0.25)")
    parser.add_argument("--seconds", type=float, default=4.0, help="ride length [s] (default 4)")
    parser.add_argument("--table", action="store_true", help="also print the Table 3 peaks (Markdown)")
    parser.add_argument(
        "--large", type=float, default=40.0, help="second impulse of the table [N s] (default 40)"
    )
    args = parser.parse_args(argv)
    for name in ("impulse", "duration", "seconds", "large"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            parser.error(f"--{name} must be a positive number, got {value!r}")
    figure(args.out, args.impulse, args.duration, args.seconds)
    if args.table:
        print(table((args.impulse, args.large), args.duration, args.seconds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
