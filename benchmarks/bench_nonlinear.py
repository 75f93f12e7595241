"""Throughput of the treadmill envs on the nonlinear bicycle, against the linear env and Pendulum-v1.

Prints steps per second, measured in one process with the envs taking turns (see
``bench_env.py`` for the method: best of ~20 ms chunks, median in brackets), of

* ``Pendulum-v1`` and the linear single env (``gym.make("bikegym/Treadmill-v0")``): the references;
* the nonlinear single env (``model="nonlinear"``), numba kernels and pure NumPy; goal >= 10 k steps/s;
* the nonlinear vector env at N = 64 and 1024 (numba) and N = 1024 (pure NumPy), in env-steps/s;
  goal at N = 1024: >= 100 k env-steps/s on one core.

The numba kernels are compiled (or loaded from the on-disk cache) before timing. Random steer
torques are bounded to ``--torque`` (default 2 N m), so episodes last and resets stay rare.

Usage::

    python benchmarks/bench_nonlinear.py [--seconds 3] [--torque 2]
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import bikegym  # noqa: F401  (registers bikegym/Treadmill-v0)
import bikegym.envs.physics as physics
from bikegym.nonlinear import kernels, numba_available
from bikegym.progress import progress_bar
from bikegym.threads import single_threaded_blas

sys.path.insert(0, str(Path(__file__).parent))
from bench_env import CHUNK_S, ENV_ID, Stepper  # noqa: E402


def _make(backend: str, size: int | None):
    def make():
        physics.BACKEND = backend  # read when the env is made
        try:
            if size is None:
                return gym.make(ENV_ID, model="nonlinear")
            return gym.make_vec(
                ENV_ID, num_envs=size, vectorization_mode="vector_entry_point", model="nonlinear"
            )
        finally:
            physics.BACKEND = "auto"

    return make


def main(argv: list[str] | None = None) -> dict[str, tuple[float, float]]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="stepping time per env [s]")
    parser.add_argument("--torque", type=float, default=2.0, help="bound of the random steer torques [N m]")
    args = parser.parse_args(argv)
    single_threaded_blas()
    fast = numba_available()
    if fast:
        kernels("numba")  # compile or load before timing
    bound = args.torque
    steppers = [
        Stepper("Pendulum-v1 (gym.make)", lambda: gym.make("Pendulum-v1"), False, None),
        Stepper("linear single env (gym.make)", lambda: gym.make(ENV_ID), False, bound),
    ]
    if fast:
        steppers.append(Stepper("nonlinear single, numba", _make("numba", None), False, bound))
    steppers.append(Stepper("nonlinear single, NumPy", _make("numpy", None), False, bound))
    if fast:
        for size in (64, 1024):
            steppers.append(Stepper(f"nonlinear vector N={size}, numba", _make("numba", size), True, bound))
    steppers.append(Stepper("nonlinear vector N=1024, NumPy", _make("numpy", 1024), True, bound))
    rounds = max(1, int(args.seconds / CHUNK_S))
    for _ in progress_bar(range(rounds), desc="timing (envs take turns)"):
        for stepper in steppers:
            stepper.timed_chunk()
    pendulum, linear = steppers[0], steppers[1]
    print(
        f"\nmachine: {platform.machine()}, numpy {np.__version__}, numba {'yes' if fast else 'not installed'}"
    )
    print(f"random steer torques +-{bound:g} N m; speed 4.3 m/s; best chunk of {rounds} (median in brackets)")
    print(f"{'env':<34} {'steps/s':>12} {'(median)':>12} {'/linear':>8} {'/Pendulum':>10}")
    for s in steppers:
        goal = ""
        if s.name.startswith("nonlinear single"):
            goal = "  goal >= 10,000"
        elif s.name.startswith("nonlinear vector N=1024"):
            goal = "  goal >= 100,000"
        print(
            f"{s.name:<34} {s.best:>12,.0f} {f'({s.median:,.0f})':>12} {s.best / linear.best:>8.2f} "
            f"{s.best / pendulum.best:>10.2f}{goal}"
        )
    return {s.name: (s.best, s.median) for s in steppers}


if __name__ == "__main__":
    main()
