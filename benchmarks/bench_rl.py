"""Benchmark of the learned rider's training: data collection speed, and env steps to the goal.

1. **Collection throughput.** Env steps per second of SB3 PPO's ``collect_rollouts`` (policy
   forward pass, env step, rollout buffer) with the training config's policy and wrappers, for
   the batched env behind :class:`riders.rl.adapter.SB3VecEnvAdapter` against SB3's
   ``DummyVecEnv`` of the same number of single envs (``gym.make`` + the same action scaling and
   observation scaling as single-env wrappers), both under ``VecMonitor`` + ``VecNormalize``, in
   the same process, alternating, best of ``--repeats``. Goal: a ratio of at least 3.
2. **Env steps to the goal.** From a training run's ``evaluations.csv`` (default: the committed
   pre-trained rider's): the first evaluation at which the periodic survival (``eval.episodes``
   per speed at 2.2, 3.2, 4.3, 6.1, 7.3 m/s) reached 99 %, and the held-out result in
   ``heldout.json`` if present. Goal: at most 2 million env steps.

Run: ``python benchmarks/bench_rl.py [--num-envs 64] [--rollouts 5] [--run riders/ppo/pretrained]``.
Wall-clock numbers depend on the machine and its load; only the ratio of the two collectors,
measured side by side, is meaningful across machines.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _single_env_stack(config):
    """A ``DummyVecEnv`` of single envs wrapped like the batched training env."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    import bikegym  # noqa: F401  (registers the env)
    from bikegym.envs import max_episode_steps

    env_cfg, opt, nrm = config.env, config.options, config.normalize
    offset = np.asarray(nrm.obs_offset or [0.0] * 8)
    scale = np.asarray(nrm.obs_scale) if nrm.obs_scale is not None else None

    def make():
        env = gym.make(
            "bikegym/Treadmill-v0",
            speed=tuple(env_cfg.speed),
            dt=env_cfg.dt,
            obs_noise=opt.sensor_noise,
            max_episode_steps=max_episode_steps(env_cfg.dt, env_cfg.duration),
            **env_cfg.kwargs,
        )
        if scale is not None:
            box = gym.spaces.Box(-np.inf, np.inf, (8,), np.float32)
            env = gym.wrappers.TransformObservation(
                env, lambda o: ((o - offset) / scale).astype(np.float32), box
            )
        unit = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        return gym.wrappers.TransformAction(env, lambda a: opt.torque_scale * np.clip(a, -1.0, 1.0), unit)

    return DummyVecEnv([make for _ in range(env_cfg.num_envs)])


def _wrap(config, venv):
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    nrm = config.normalize
    return VecNormalize(
        VecMonitor(venv),
        norm_obs=nrm.obs,
        norm_reward=nrm.reward,
        clip_obs=nrm.clip_obs,
        clip_reward=nrm.clip_reward,
        gamma=config.ppo.gamma,
    )


def load_rider_weights(model, rider_file: Path) -> None:
    """Copy a rider file's policy MLP into the SB3 model's policy (same architecture)."""
    import torch

    from riders.ppo import load_rider_file

    _, arrays = load_rider_file(rider_file)
    policy = model.policy
    linears = [m for m in policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)] + [
        policy.action_net
    ]
    with torch.no_grad():
        for i, lin in enumerate(linears):
            lin.weight.copy_(torch.as_tensor(arrays[f"w{i}"]))
            lin.bias.copy_(torch.as_tensor(arrays[f"b{i}"]))
        policy.log_std.copy_(torch.as_tensor(arrays["log_std"]))


def collection_rate(config, which: str, rollouts: int, rider_file: Path | None = None) -> float:
    """Env steps per second of ``collect_rollouts`` for the ``"batched"`` or ``"dummy"`` env.

    With ``rider_file`` the policy is that trained rider's (episodes last, resets are rare);
    without it a fresh policy (it falls within seconds, so sub-envs reset often).
    """
    from riders.rl.adapter import SB3VecEnvAdapter
    from riders.rl.training import make_model, make_vector_env

    venv = SB3VecEnvAdapter(make_vector_env(config)) if which == "batched" else _single_env_stack(config)
    env = _wrap(config, venv)
    env.seed(config.seed)
    model = make_model(config, env)
    if rider_file is not None:
        load_rider_weights(model, rider_file)
    total, callback = model._setup_learn(10**9, None, True, "bench", False)
    callback.on_training_start(locals(), globals())
    model.collect_rollouts(env, callback, model.rollout_buffer, model.n_steps)  # warm-up (imports, caches)
    t0 = time.perf_counter()
    for _ in range(rollouts):
        model.collect_rollouts(env, callback, model.rollout_buffer, model.n_steps)
    elapsed = time.perf_counter() - t0
    env.close()
    return rollouts * model.n_steps * env.num_envs / elapsed


def steps_to_goal(run: Path, goal: float = 0.99) -> dict:
    """First periodic evaluation of ``run`` at or above ``goal`` survival, and the held-out result."""
    out: dict = {"run": str(run)}
    path = run / "evaluations.csv"
    if not path.is_file():
        out["error"] = f"{path} not found"
        return out
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out["evaluations"] = len(rows)
    hit = next((r for r in rows if float(r["survival"]) >= goal), None)
    out["steps_to_goal"] = int(hit["timesteps"]) if hit else None
    out["wall_to_goal_s"] = float(hit["wall_s"]) if hit else None
    out["final_steps"] = int(rows[-1]["timesteps"]) if rows else None
    held = run / "heldout.json"
    if held.is_file():
        out["heldout"] = json.loads(held.read_text())
    training = run / "training.json"
    if training.is_file():
        out["training"] = json.loads(training.read_text())
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--config", default=str(ROOT / "train" / "ppo.yaml"))
    parser.add_argument("--num-envs", type=int, default=None, help="sub-envs (default: the config's)")
    parser.add_argument("--rollouts", type=int, default=5, help="timed rollouts per collector and repeat")
    parser.add_argument(
        "--repeats", type=int, default=2, help="alternating repeats; the best of each is kept"
    )
    parser.add_argument(
        "--run", default=str(ROOT / "riders" / "pretrained"), help="run folder for the steps-to-goal figure"
    )
    args = parser.parse_args(argv)

    import torch

    from bikegym.threads import single_threaded_blas
    from riders.rl.config import load_config

    single_threaded_blas()  # as the training command: small matrices, shared CPU
    torch.set_num_threads(1)
    overrides = [f"env.num_envs={args.num_envs}"] if args.num_envs else []
    config = load_config(args.config, overrides=overrides)
    if config.ppo.batch_size > config.env.num_envs * config.ppo.n_steps:
        config = load_config(
            args.config, overrides=[*overrides, f"ppo.batch_size={config.env.num_envs * config.ppo.n_steps}"]
        )
    n = config.env.num_envs
    rider_file = Path(args.run) / "rider.npz"
    policies = {"fresh policy (frequent resets)": None}
    if rider_file.is_file():
        policies["trained policy (long episodes)"] = rider_file
    print(
        f"PPO data collection, {n} envs x {config.ppo.n_steps} steps per rollout, dt = {config.env.dt} s, "
        f"{args.rollouts} rollouts, best of {args.repeats}:"
    )
    for label, policy in policies.items():
        rates: dict[str, list[float]] = {"batched": [], "dummy": []}
        for _ in range(args.repeats):
            for which in ("batched", "dummy"):
                rates[which].append(collection_rate(config, which, args.rollouts, policy))
        best = {k: max(v) for k, v in rates.items()}
        ratio = best["batched"] / best["dummy"]
        print(f"  {label}:")
        print(f"    batched TreadmillVectorEnv + SB3VecEnvAdapter: {best['batched']:10.0f} env steps/s")
        print(f"    SB3 DummyVecEnv of {n} single envs:            {best['dummy']:10.0f} env steps/s")
        print(f"    ratio: {ratio:.1f}x (goal: at least 3x) -> {'met' if ratio >= 3 else 'NOT met'}")

    goal = steps_to_goal(Path(args.run))
    print(f"\nenv steps to 99 % periodic survival in {goal['run']}:")
    if "error" in goal:
        print(f"  {goal['error']}")
    else:
        steps = goal["steps_to_goal"]
        print(
            f"  {steps if steps is not None else 'not reached'} env steps (of {goal['final_steps']} trained; goal: at most 2000000)"
            + (f", {goal['wall_to_goal_s']:.0f} s of training wall time" if steps is not None else "")
        )
        if "heldout" in goal:
            h = goal["heldout"]
            per = ", ".join(f"{r['speed']:g} m/s: {100 * r['survival']:.0f} %" for r in h["summary"])
            print(f"  held-out ({h['summary'][0]['episodes']} episodes per speed): {per}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
