"""An SB3 ``VecEnv`` over a batched Gymnasium vector env (SB3 does not take Gymnasium vector envs).

:class:`SB3VecEnvAdapter` exposes a :class:`gymnasium.vector.VectorEnv` in the ``SAME_STEP``
autoreset mode (e.g. :class:`bikegym.envs.TreadmillVectorEnv` or the wrappers of
:mod:`riders.rl.wrappers`) through Stable-Baselines3's ``VecEnv`` API, with SB3's semantics:

* ``step`` returns ``(obs, rewards, dones, infos)`` with ``dones = terminated | truncated``,
  rewards as float32 (like ``DummyVecEnv``), and a list of one info dict per sub-env;
* a sub-env that ends is reset in the same step: ``obs[i]`` is the new episode's first
  observation, ``infos[i]["terminal_observation"]`` the last one of the ended episode, and
  ``infos[i]["TimeLimit.truncated"]`` is ``truncated and not terminated`` (SB3's PPO bootstraps
  the value of such a time-out);
* ``seed(s)`` makes the next ``reset`` seed sub-env ``i`` with ``s + i``, and ``set_options``
  passes reset options, both used once (as SB3's ``DummyVecEnv``).

Under the same seeds, sub-env ``i`` of the adapter reproduces ``DummyVecEnv`` over single envs
seeded ``s + i`` (``tests/riders/rl/test_adapter.py``), because the vector env's sub-env reproduces the
single env.

**Infos.** Building a dict per sub-env per step costs more than the step itself for a fast
batched env, so by default the info of a sub-env that did not end holds ``TimeLimit.truncated``
only, and that of one that ended also its ``terminal_observation`` and the ended episode's
final info (``fallen``, ``off_belt``, ``t``, ... as Python scalars). Name further per-step info
keys in ``info_keys`` to have them copied for every sub-env and step.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from riders.rl.wrappers import require_same_step

__all__ = ["SB3VecEnvAdapter"]


def _scalar(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    return value


class SB3VecEnvAdapter(VecEnv):
    """Stable-Baselines3 ``VecEnv`` view of a ``SAME_STEP`` Gymnasium vector env (module docstring).

    Parameters
    ----------
    venv : gymnasium.vector.VectorEnv
        batched env with ``metadata["autoreset_mode"] == AutoresetMode.SAME_STEP``
    info_keys : sequence of str
        per-step info keys copied into every sub-env's info dict (default none)

    Examples
    --------
    >>> from bikegym.envs import TreadmillVectorEnv  # doctest: +SKIP
    >>> venv = SB3VecEnvAdapter(TreadmillVectorEnv(64, autoreset_mode="SameStep", dt=0.02))  # doctest: +SKIP
    >>> PPO("MlpPolicy", venv).learn(10_000)  # doctest: +SKIP
    """

    def __init__(self, venv: VectorEnv, info_keys: Sequence[str] = ()) -> None:
        if not isinstance(venv, VectorEnv):
            raise TypeError(f"venv must be a gymnasium.vector.VectorEnv, got {type(venv).__name__}")
        require_same_step(venv, "SB3VecEnvAdapter")
        self.venv = venv
        self.info_keys = tuple(info_keys)
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    # -- the VecEnv protocol -------------------------------------------------------------------
    def _reset_kwargs(self) -> dict[str, Any]:
        kwargs: dict[str, Any] = {}
        if any(s is not None for s in self._seeds):
            kwargs["seed"] = list(self._seeds)
        if any(self._options):
            first = self._options[0]
            if all(o == first for o in self._options):
                kwargs["options"] = dict(first)
            else:
                keys = set(first)
                if any(set(o) != keys for o in self._options):
                    raise ValueError(
                        "set_options: per-env options must all have the same keys for a batched env"
                    )
                kwargs["options"] = {k: [o[k] for o in self._options] for k in keys}
        return kwargs

    def reset(self) -> VecEnvObs:
        obs, info = self.venv.reset(**self._reset_kwargs())
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = self._infos(
            info, np.zeros(self.num_envs, dtype=bool), np.zeros(self.num_envs, dtype=bool), self.info_keys
        )
        return np.asarray(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("SB3VecEnvAdapter: step_async must be called before step_wait")
        actions = np.asarray(self._actions).reshape((self.num_envs, *(self.action_space.shape or ())))
        self._actions = None
        obs, reward, terminated, truncated, info = self.venv.step(actions)
        terminated = np.asarray(terminated, dtype=bool)
        truncated = np.asarray(truncated, dtype=bool)
        dones = terminated | truncated
        infos = self._infos(info, dones, truncated & ~terminated, self.info_keys)
        return np.asarray(obs), np.asarray(reward, dtype=np.float32), dones, infos

    def _infos(
        self, info: dict[str, Any], dones: np.ndarray, timeouts: np.ndarray, keys: Sequence[str]
    ) -> list[dict[str, Any]]:
        infos: list[dict[str, Any]] = [{"TimeLimit.truncated": bool(t)} for t in timeouts]
        for key in keys:
            if key in info:
                values, mask = info[key], info.get("_" + key, np.ones(self.num_envs, dtype=bool))
                for i in np.flatnonzero(mask):
                    infos[i][key] = _scalar(values[i])
        if dones.any():
            final_obs = info.get("final_obs")
            final_info = info.get("final_info", {})
            for i in np.flatnonzero(dones):
                if final_obs is None or final_obs[i] is None:
                    raise RuntimeError(
                        "the vector env ended a sub-env without info['final_obs'] (not SAME_STEP autoreset?)"
                    )
                infos[i]["terminal_observation"] = np.asarray(final_obs[i])
                for key, values in final_info.items():
                    if key.startswith("_") or isinstance(values, dict):
                        continue
                    mask = final_info.get("_" + key)
                    if mask is None or mask[i]:
                        infos[i][key] = _scalar(values[i])
        return infos

    def close(self) -> None:
        self.venv.close()

    # -- attributes and methods ----------------------------------------------------------------
    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        return list(indices)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The vector env's attribute (it is one env), repeated for each index.

        ``render_mode`` is the vector env's; any other attribute is looked up on the vector env
        and its wrappers (``AttributeError`` if none has it).
        """
        value = getattr(self.venv, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute on the vector env (all sub-envs share it); refuses a subset of indices."""
        if sorted(self._indices(indices)) != list(range(self.num_envs)):
            raise ValueError(
                "SB3VecEnvAdapter.set_attr: a batched env can only set an attribute for all sub-envs"
            )
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        """Call a method of the vector env once; its result is returned for each index."""
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """Whether the vector env is (vector-)wrapped by ``wrapper_class`` (single-env wrappers never are)."""
        env, found = self.venv, False
        while True:
            if isinstance(env, wrapper_class):
                found = True
                break
            inner = getattr(env, "env", None)
            if inner is None or inner is env:
                break
            env = inner
        return [found for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.venv.render()
        return [None] * self.num_envs if frames is None else [np.asarray(f) for f in frames]
