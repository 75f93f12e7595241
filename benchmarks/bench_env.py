"""Throughput of the treadmill envs, against Pendulum-v1 measured in the same process.

Prints steps per second of

* the single env through ``gym.make("bikegym/Treadmill-v0")`` and ``gym.make("Pendulum-v1")``,
  both stepped the same way (actions drawn beforehand from each action space, ``reset`` when
  an episode ends, all wrappers of ``gym.make`` in place); goal: the treadmill at least as fast;
* the batched env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``) as total
  env-steps per second at N = 1, 64, 1024, 8192, autoresets included; goal: at N = 1024 at least
  50 times the single env.

Each figure is the best of ``--repeats`` timed runs of about ``--seconds`` each (the best is the
least disturbed by other load). Timings vary between machines; the ratios are the point.

Usage::

    python benchmarks/bench_env.py [--seconds 1.0] [--repeats 3] [--sizes 1 64 1024 8192]
        [--torque 5.0]
"""

from __future__ import annotations

import argparse
import platform
import time

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import bikegym  # noqa: F401  (registers bikegym/Treadmill-v0)

ENV_ID = "bikegym/Treadmill-v0"


def _actions(space: gym.spaces.Box, n: int, scale: float | None, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    high = space.high if scale is None else np.minimum(space.high, scale)
    return rng.uniform(-high, high, size=(n, *space.shape)).astype(space.dtype)


def single_steps_per_second(env: gym.Env, seconds: float, scale: float | None) -> float:
    """Steps/s of ``env`` stepped with random actions, reset at each episode end."""
    env.reset(seed=0)
    n = 2000
    while True:  # calibrate the number of steps to about `seconds`
        actions = _actions(env.action_space, n, scale)
        start = time.perf_counter()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        elapsed = time.perf_counter() - start
        if elapsed >= seconds or n >= 10_000_000:
            return n / elapsed
        n = int(n * max(2.0, 1.2 * seconds / max(elapsed, 1e-6)))


def vector_steps_per_second(num_envs: int, seconds: float, scale: float | None) -> float:
    """Total env-steps/s of the batched env with ``num_envs`` sub-envs (autoresets included)."""
    envs = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    n = 20
    while True:
        actions = _actions(envs.single_action_space, n * num_envs, scale).reshape(n, num_envs, 1)
        start = time.perf_counter()
        for a in actions:
            envs.step(a)
        elapsed = time.perf_counter() - start
        if elapsed >= seconds or n >= 1_000_000:
            envs.close()
            return n * num_envs / elapsed
        n = int(n * max(2.0, 1.2 * seconds / max(elapsed, 1e-6)))


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="length of each timed run [s]")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per figure (best is kept)")
    parser.add_argument(
        "--sizes", type=int, nargs="+", default=[1, 64, 1024, 8192], help="vector env sizes N"
    )
    parser.add_argument(
        "--torque",
        type=float,
        default=None,
        help="bound of the random steer torques [N m] (default: the whole action space, +-50 N m)",
    )
    args = parser.parse_args(argv)

    results: dict[str, float] = {}
    best = {"Pendulum-v1": 0.0, ENV_ID: 0.0}
    for _ in tqdm(range(args.repeats), desc="single envs"):
        for env_id in best:  # interleaved, so that both see the same load
            env = gym.make(env_id)
            scale = args.torque if env_id == ENV_ID else None
            best[env_id] = max(best[env_id], single_steps_per_second(env, args.seconds, scale))
            env.close()
    results.update(best)
    for size in tqdm(args.sizes, desc="vector env"):
        results[f"N={size}"] = max(
            vector_steps_per_second(size, args.seconds, args.torque) for _ in range(args.repeats)
        )

    single = results[ENV_ID]
    print(
        f"\nmachine: {platform.processor() or platform.machine()}, numpy {np.__version__}, gymnasium {gym.__version__}"
    )
    print(f"{'env':<34} {'steps/s':>14} {'ratio':>10}")
    print(f"{'Pendulum-v1 (gym.make)':<34} {results['Pendulum-v1']:>14,.0f} {'1.00 (ref)':>10}")
    ratio = single / results["Pendulum-v1"]
    print(f"{ENV_ID + ' (gym.make)':<34} {single:>14,.0f} {ratio:>9.2f}x  goal >= 1x Pendulum")
    for size in args.sizes:
        value = results[f"N={size}"]
        goal = "  goal >= 50x single" if size == 1024 else ""
        print(f"{f'TreadmillVectorEnv N={size}':<34} {value:>14,.0f} {value / single:>9.1f}x{goal}")
    return results


if __name__ == "__main__":
    main()
