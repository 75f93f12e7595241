"""Throughput of the treadmill envs, against Pendulum-v1 measured in the same process.

Prints steps per second of

* the single env through ``gym.make("bikegym/Treadmill-v0")`` and ``gym.make("Pendulum-v1")``,
  both stepped the same way (actions drawn beforehand from each action space, ``reset`` when
  an episode ends, all wrappers of ``gym.make`` in place); goal: the treadmill at least as fast;
* the batched env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``) as total
  env-steps per second at N = 1, 64, 1024, 8192, autoresets included; goal: at N = 1024 at least
  50 times the single env.

Each env is stepped for about ``--seconds`` in chunks of about 20 ms (after a warm-up), the
envs taking turns so that they see the same load. A figure is the best chunk's rate (the least
disturbed by other processes on a shared machine), with the median in brackets. The ratios are
the point; absolute rates depend on the machine.

By default the random steer torques span the whole action space (+-50 N m), so bicycles fall
within about a second and autoresets are frequent; ``--torque 2`` bounds them to +-2 N m.
``--speed 2 7`` draws each episode's speed on [2, 7] m/s (both treadmill envs), so that
resets also look up or discretise that speed's model.

Usage::

    python benchmarks/bench_env.py [--seconds 3] [--sizes 1 64 1024 8192] [--torque 2] [--speed 2 7]
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import bikegym  # noqa: F401  (registers bikegym/Treadmill-v0)
from bikegym.progress import progress_bar
from bikegym.threads import single_threaded_blas

ENV_ID = "bikegym/Treadmill-v0"
CHUNK_S = 0.02  # target length of one timed chunk [s]


def _actions(space: gym.spaces.Box, n: int, bound: float | None, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    high = space.high if bound is None else np.minimum(space.high, bound)
    return rng.uniform(-high, high, size=(n, *space.shape)).astype(space.dtype)


class Stepper:
    """Steps one env (single or batched) in timed chunks; ``rates`` holds steps/s per chunk."""

    def __init__(self, name: str, make: Callable[[], object], vector: bool, bound: float | None) -> None:
        self.name, self.vector = name, vector
        self.env = make()
        self.env.reset(seed=0)
        space = self.env.single_action_space if vector else self.env.action_space
        self.num_envs = self.env.num_envs if vector else 1
        self.actions = _actions(space, 4096 * self.num_envs if not vector else 64 * self.num_envs, bound)
        if vector:
            self.actions = self.actions.reshape(-1, self.num_envs, *space.shape)
        self.i = 0
        self.chunk = 1
        self.rates: list[float] = []
        self._run(self.chunk)  # warm-up, and calibrate the chunk to about CHUNK_S
        while True:
            start = time.perf_counter()
            self._run(self.chunk)
            if time.perf_counter() - start >= CHUNK_S or self.chunk >= 2**20:
                break
            self.chunk *= 2

    def _run(self, steps: int) -> None:
        env, actions, n = self.env, self.actions, len(self.actions)
        i = self.i
        if self.vector:
            for _ in range(steps):
                env.step(actions[i])
                i = (i + 1) % n
        else:
            for _ in range(steps):
                _, _, terminated, truncated, _ = env.step(actions[i])
                if terminated or truncated:
                    env.reset()
                i = (i + 1) % n
        self.i = i

    def timed_chunk(self) -> None:
        start = time.perf_counter()
        self._run(self.chunk)
        self.rates.append(self.chunk * self.num_envs / (time.perf_counter() - start))

    @property
    def best(self) -> float:
        return max(self.rates)

    @property
    def median(self) -> float:
        return float(np.median(self.rates))


def main(argv: list[str] | None = None) -> dict[str, tuple[float, float]]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="stepping time per env [s]")
    parser.add_argument(
        "--sizes", type=int, nargs="+", default=[1, 64, 1024, 8192], help="vector env sizes N"
    )
    parser.add_argument(
        "--torque", type=float, default=None, help="bound of the random steer torques [N m] (default: +-50)"
    )
    parser.add_argument(
        "--speed",
        type=float,
        nargs="+",
        default=None,
        metavar="V",
        help="forward speed [m/s] of both treadmill envs, or LOW HIGH to draw one per reset "
        "(default: the env's 4.3)",
    )
    args = parser.parse_args(argv)
    if args.speed is not None and len(args.speed) not in (1, 2):
        parser.error(f"--speed takes one speed or LOW HIGH, got {args.speed}")
    kwargs = (
        {} if args.speed is None else {"speed": args.speed[0] if len(args.speed) == 1 else tuple(args.speed)}
    )
    single_threaded_blas()  # small matrices only (the discretisation at resets)

    steppers = [
        Stepper("Pendulum-v1 (gym.make)", lambda: gym.make("Pendulum-v1"), False, None),
        Stepper(f"{ENV_ID} (gym.make)", lambda: gym.make(ENV_ID, **kwargs), False, args.torque),
    ]
    for size in args.sizes:
        make = lambda size=size: gym.make_vec(  # noqa: E731
            ENV_ID, num_envs=size, vectorization_mode="vector_entry_point", **kwargs
        )
        steppers.append(Stepper(f"TreadmillVectorEnv N={size}", make, True, args.torque))
    rounds = max(1, int(args.seconds / CHUNK_S))
    for _ in progress_bar(range(rounds), desc="timing (envs take turns)"):
        for stepper in steppers:
            stepper.timed_chunk()

    pendulum, single = steppers[0], steppers[1]
    torque = "+-50 N m (the action space)" if args.torque is None else f"+-{args.torque:g} N m"
    print(f"\nmachine: {platform.machine()}, numpy {np.__version__}, gymnasium {gym.__version__}")
    speed = "4.3 m/s" if args.speed is None else " to ".join(f"{v:g}" for v in args.speed) + " m/s"
    print(f"random steer torques: {torque}; speed {speed}; best chunk of {rounds} (median in brackets)")
    print(f"{'env':<36} {'steps/s':>12} {'(median)':>12} {'ratio':>8}")
    for stepper in steppers:
        if stepper is pendulum:
            ratio, goal = "1.00", "  reference"
        elif stepper is single:
            ratio, goal = f"{stepper.best / pendulum.best:.2f}", "  vs Pendulum-v1, goal >= 1"
        else:
            ratio = f"{stepper.best / single.best:.1f}"
            goal = "  vs single env, goal >= 50" if stepper.name.endswith("N=1024") else "  vs single env"
        print(f"{stepper.name:<36} {stepper.best:>12,.0f} {f'({stepper.median:,.0f})':>12} {ratio:>8}{goal}")
    return {s.name: (s.best, s.median) for s in steppers}


if __name__ == "__main__":
    main()
