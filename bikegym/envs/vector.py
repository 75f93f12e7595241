"""N treadmill bicycles stepped at once with NumPy: the batched twin of the single env."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from ..bicycle import Bicycle
from .config import (
    NOISE_CHUNK,
    OBS_NAMES,
    TreadmillConfig,
    check_options,
    check_speed,
    draw_episode,
    noise_chunk,
)
from .dynamics import ModelCache, front_contact, transition
from .perturbations import PulseTrack, validate_pulses
from .render import render_frame
from .rewards import episode_end, reward_terms, weighted_reward

__all__ = ["TreadmillVectorEnv"]

_MASK_KEYS: dict[str, str] = {}  # info key -> the key of its mask, "_" + key
# "NextStep", "next_step", "NEXT_STEP", ... -> AutoresetMode
_MODES = {m.value.lower(): m for m in AutoresetMode}


def _is_schedule(value: object) -> bool:
    """Whether ``value`` looks like a list of pulses (rather than one pulse)."""
    if isinstance(value, np.ndarray):
        return value.ndim == 2 or (value.ndim == 1 and value.size == 0)
    if isinstance(value, str) or not isinstance(value, Sequence):
        return False
    return all(isinstance(p, Sequence | np.ndarray) and not isinstance(p, str) for p in value)


class TreadmillVectorEnv(VectorEnv):
    """``num_envs`` treadmill bicycles in one NumPy env (the batched :class:`TreadmillEnv`).

    Takes the keyword arguments of :class:`~bikegym.envs.TreadmillEnv` (except ``record``)
    plus ``num_envs``, ``max_episode_steps`` (its own step counter, default 12000 = 60 s at
    ``dt = 0.005`` s) and ``autoreset_mode``. Each sub-env has its own speed, initial state,
    perturbation schedule and random generator; the physics is the same
    :func:`bikegym.envs.dynamics.transition` as the single env's, applied to arrays of N, and
    Python loops run over physics steps, never over sub-envs (a sub-env's reset and the draw of
    its next pulse are per-env, and rare).

    **Reproducibility.** ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i`` (as Gymnasium's
    ``SyncVectorEnv``), ``reset(seed=[s0, s1, ...])`` with ``s_i``; sub-env ``i`` then produces
    bit for bit the observations, rewards, flags and info of ``TreadmillEnv`` reset with that
    seed and the same arguments, also across autoresets (which reset it without a seed, as a
    user of the single env would).

    **Autoreset** (``metadata["autoreset_mode"]``):

    * ``NEXT_STEP`` (default, Gymnasium's default): the step after a sub-env ended resets it and
      returns its first observation, reward 0 and both flags False; its action is ignored.
    * ``SAME_STEP``: a sub-env that ends is reset in the same step; the returned observation is
      the new episode's first, and the last one of the ended episode is in
      ``info["final_obs"]`` (object array, ``None`` for the others) with its info in
      ``info["final_info"]`` (masks ``info["_final_obs"]``, ``info["_final_info"]``). This is
      the semantics of Stable-Baselines3's ``VecEnv``.
    * ``DISABLED``: nothing is reset automatically; use ``reset(options={"reset_mask": m})``.

    **Info** holds the single env's keys as arrays of shape (N,) (``reward_terms`` a dict of
    them), each with a boolean mask ``"_<key>"`` of the sub-envs it applies to, exactly as
    ``SyncVectorEnv`` batches them.

    **Reset options**: ``speed`` (a number, or N of them), ``pulses`` (one schedule for all, or a
    list of N schedules), ``reset_mask`` (bool array (N,): reset only those).

    Example
    -------
    >>> import gymnasium as gym, numpy as np, bikegym
    >>> envs = gym.make_vec("bikegym/Treadmill-v0", num_envs=4, vectorization_mode="vector_entry_point",
    ...                     speed=(2.0, 7.0))
    >>> obs, info = envs.reset(seed=0)
    >>> obs.shape
    (4, 8)
    >>> obs, reward, terminated, truncated, info = envs.step(np.zeros((4, 1), np.float32))
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 200, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int | None = 12000,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        bicycle: Bicycle | str | None = None,
        **kwargs: Any,
    ) -> None:
        if "record" in kwargs:
            if kwargs.pop("record"):
                raise ValueError("record=True is only supported by the single env TreadmillEnv")
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, int | np.integer)
            or max_episode_steps < 1
        ):
            raise ValueError(
                f"max_episode_steps must be a positive integer or None, got {max_episode_steps!r}"
            )
        if isinstance(autoreset_mode, str) and not isinstance(autoreset_mode, AutoresetMode):
            key = autoreset_mode.replace("_", "").lower()
            if key not in _MODES:
                names = [m.value for m in AutoresetMode]
                raise ValueError(f"autoreset_mode must be one of {names}, got {autoreset_mode!r}")
            autoreset_mode = _MODES[key]
        if not isinstance(autoreset_mode, AutoresetMode):
            raise ValueError(
                f"autoreset_mode must be a gymnasium.vector.AutoresetMode, got {autoreset_mode!r}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.config = cfg = TreadmillConfig.from_kwargs(bicycle=bicycle, **kwargs)
        self.num_envs = n = int(num_envs)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.autoreset_mode = autoreset_mode
        self.metadata = {
            **self.metadata,
            "autoreset_mode": autoreset_mode,
            "render_fps": int(round(1.0 / cfg.dt)),
        }
        self.render_mode = render_mode
        self.bicycle = cfg.bicycle
        self.dt = cfg.dt
        self.physics_dt = cfg.physics_dt
        self.single_action_space = spaces.Box(-cfg.max_torque, cfg.max_torque, shape=(1,), dtype=np.float32)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, shape=(len(OBS_NAMES),), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, n)
        self.observation_space = batch_space(self.single_observation_space, n)
        self._models = ModelCache(cfg.bicycle, cfg.physics_dt)
        self._k_delta, self._k_psi = front_contact(cfg.bicycle)
        self._noise_std = cfg.obs_noise if cfg.noisy else None
        # per-sub-env state, filled by reset
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._tracks: list[PulseTrack | None] = [None] * n
        self._noise_rngs: list[np.random.Generator | None] = [None] * n
        self._seeded = False
        self._A = np.zeros((6, 6, n))
        self._bT = np.zeros((6, n))
        self._bw = np.zeros((6, n))
        self._A_rows = [[self._A[i, j] for j in range(6)] for i in range(6)]
        self._bT_rows = [self._bT[i] for i in range(6)]
        self._bw_rows = [self._bw[i] for i in range(6)]
        self._x = [np.zeros(n) for _ in range(6)]
        self._v = np.zeros(n)
        self._k = np.zeros(n, dtype=np.int64)
        self._steps = np.zeros(n, dtype=np.int64)
        self._pk0 = np.zeros(n, dtype=np.int64)
        self._pend = np.zeros(n, dtype=np.int64)
        width = 2 + (
            math.ceil(cfg.pulses.duration[1] / cfg.physics_dt) if hasattr(cfg.pulses, "duration") else 1
        )
        self._pbuf = np.zeros((n, width))
        self._noise = np.zeros((n, NOISE_CHUNK, len(OBS_NAMES))) if self._noise_std is not None else None
        self._noise_i = np.zeros(n, dtype=np.int64)
        self._w_last = np.zeros(n)
        self._T_last = np.zeros(n)
        self._obs = np.zeros((n, len(OBS_NAMES)), dtype=np.float32)
        self._done = np.zeros(n, dtype=bool)
        self._all = np.arange(n)

    # -- seeding and reset ----------------------------------------------------------------------
    def _seeds(self, seed: int | Sequence[int | None] | None) -> list[int | None]:
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(n)]
        if isinstance(seed, Sequence | np.ndarray) and not isinstance(seed, str) and len(seed) == n:
            return [None if s is None else int(s) for s in seed]
        raise ValueError(f"seed must be None, an int, or a list of {n} ints (one per sub-env), got {seed!r}")

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset all sub-envs, or those of ``options["reset_mask"]``; see the class docstring."""
        n = self.num_envs
        opts = check_options(options)
        seeds = self._seeds(seed)
        if "reset_mask" in opts:
            mask = np.asarray(opts["reset_mask"])
            if mask.shape != (n,) or mask.dtype != np.bool_:
                raise ValueError(
                    f"options['reset_mask'] must be a bool array of shape ({n},), got {opts['reset_mask']!r}"
                )
            if not mask.any():
                raise ValueError("options['reset_mask'] must select at least one sub-env")
            if not self._seeded and not mask.all():
                raise ValueError("the first reset must reset every sub-env (no reset_mask)")
        else:
            mask = np.ones(n, dtype=bool)
        idx = np.flatnonzero(mask)
        speeds = self._option_speeds(opts)
        pulses = self._option_pulses(opts)
        super().reset(
            seed=seed if isinstance(seed, int | np.integer) and not isinstance(seed, bool) else None
        )
        for i in idx:
            if seeds[i] is not None:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
            elif self._rngs[i] is None:
                self._rngs[i] = seeding.np_random(None)[0]
        self._seeded = True
        self._reset_envs(idx, speeds, pulses)
        self._done[idx] = False
        self._obs = self._obs.copy()
        self._obs[idx] = self._observe(idx)
        info = self._batch(self._state_info(), mask)
        return self._obs.copy(), info

    def _option_speeds(self, opts: Mapping[str, Any]) -> NDArray | None:
        if "speed" not in opts:
            return None
        value = opts["speed"]
        if np.ndim(value) == 0:
            return np.full(self.num_envs, check_speed(value, "options['speed']"))
        arr = np.asarray(value, dtype=object).ravel()
        if arr.shape != (self.num_envs,):
            raise ValueError(f"options['speed'] must be a number or {self.num_envs} of them, got {value!r}")
        return np.array([check_speed(s, f"options['speed'][{i}]") for i, s in enumerate(arr)])

    def _option_pulses(self, opts: Mapping[str, Any]) -> list | None:
        if "pulses" not in opts:
            return None
        value = opts["pulses"]
        if value is None:
            return [np.zeros((0, 3))] * self.num_envs
        per_env = (
            isinstance(value, Sequence)
            and not isinstance(value, str)
            and len(value) == self.num_envs
            and len(value) > 0
            and all(_is_schedule(v) for v in value)
        )
        if per_env:
            return [validate_pulses(v) for v in value]
        return [validate_pulses(value)] * self.num_envs

    def _reset_envs(
        self,
        idx: NDArray,
        speeds: NDArray | None = None,
        pulses: list | None = None,
        write_state: bool = True,
    ) -> NDArray:
        """Start new episodes in sub-envs ``idx``: the draws of :func:`draw_episode`, per env.

        Returns the initial states, shape (len(idx), 6); they are written into the state only
        with ``write_state`` (a NEXT_STEP autoreset writes them after the physics step).
        """
        cfg = self.config
        rngs, tracks = self._rngs, self._tracks
        index = idx.tolist()
        starts = [
            draw_episode(
                rngs[i],  # type: ignore[arg-type]
                cfg,
                None if speeds is None else float(speeds[i]),
                "config" if pulses is None else pulses[i],
            )
            for i in index
        ]
        for i, start in zip(index, starts, strict=True):
            tracks[i] = start.track
        self._pk0[idx] = [start.track.k0 for start in starts]
        self._pend[idx] = [start.track.k_end for start in starts]
        if self._noise is not None:
            for i, start in zip(index, starts, strict=True):
                rng = np.random.default_rng(start.noise_seed)
                self._noise_rngs[i] = rng
                self._noise[i] = noise_chunk(rng)
            self._noise_i[idx] = 0
        new_speeds = np.array([start.speed for start in starts])
        changed = new_speeds != self._v[idx]
        if changed.any():  # discretise (or look up) only speeds that changed
            where = idx[changed]
            Ad, BT, Bw = self._models.get(new_speeds[changed])
            self._A[:, :, where] = Ad.transpose(1, 2, 0)
            self._bT[:, where] = BT.T
            self._bw[:, where] = Bw.T
            self._v = self._v.copy()
            self._v[where] = new_speeds[changed]
        if cfg.initial_noise > 0:
            x0 = np.array([start.x0 for start in starts], dtype=float).reshape(len(index), 6)
        else:
            x0 = np.zeros((len(index), 6))
        self._k[idx] = 0
        self._steps[idx] = 0
        if write_state:
            xs = []
            for j in range(6):
                xj = self._x[j].copy()
                xj[idx] = x0[:, j]
                xs.append(xj)
            self._x = xs
            self._w_last = self._w_last.copy()
            self._T_last = self._T_last.copy()
            self._w_last[idx] = 0.0
            self._T_last[idx] = 0.0
        return x0

    def _load_pulse(self, i: int) -> None:
        track = self._tracks[i]
        self._pk0[i], self._pend[i] = track.k0, track.k_end  # type: ignore[union-attr]

    def _begin_pulse(self, i: int) -> None:
        values = self._tracks[i].values  # type: ignore[union-attr]
        if len(values) > self._pbuf.shape[1]:
            grown = np.zeros((self.num_envs, len(values)))
            grown[:, : self._pbuf.shape[1]] = self._pbuf
            self._pbuf = grown
        self._pbuf[i, : len(values)] = values

    # -- step -----------------------------------------------------------------------------------
    def _check_actions(self, actions: object) -> NDArray[np.float64]:
        a = actions if isinstance(actions, np.ndarray) else np.asarray(actions)
        if a.shape != (self.num_envs, 1):
            raise ValueError(
                f"actions must have shape ({self.num_envs}, 1): one steer torque T_delta [N m] per "
                f"sub-env; got shape {a.shape}"
            )
        if a.dtype.kind not in "fiu":
            raise TypeError(f"actions must be real numbers (steer torques [N m]), got dtype {a.dtype}")
        T = a[:, 0].astype(np.float64)
        if not np.isfinite(T).all():
            bad = int(np.flatnonzero(~np.isfinite(T))[0])
            raise ValueError(f"actions must be finite (steer torques [N m]); sub-env {bad} got {T[bad]!r}")
        return T

    def step(
        self, actions: NDArray[np.float32]
    ) -> tuple[
        NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]
    ]:
        """Step every sub-env by ``dt`` with torques ``actions``, shape (N, 1) [N m]."""
        if not self._seeded:
            raise RuntimeError("TreadmillVectorEnv: call reset() before step()")
        requested = self._check_actions(actions)
        cfg = self.config
        mode = self.autoreset_mode
        waiting = self._done if mode == AutoresetMode.NEXT_STEP else np.zeros(self.num_envs, dtype=bool)
        if mode == AutoresetMode.DISABLED and self._done.any():
            raise RuntimeError(
                f"sub-envs {np.flatnonzero(self._done).tolist()} have ended; with autoreset_mode DISABLED "
                "reset them with reset(options={'reset_mask': ...}) before stepping"
            )
        resetting = np.flatnonzero(waiting)
        any_waiting = len(resetting) > 0
        if any_waiting:
            x0 = self._reset_envs(resetting, write_state=False)
        active = ~waiting
        bound = cfg.max_torque
        T = np.minimum(np.maximum(requested, -bound), bound)  # = clip, without its overhead
        A, bT, bw = self._A_rows, self._bT_rows, self._bw_rows
        x, k = self._x, self._k
        pk0, buf = self._pk0, self._pbuf
        w_sum = 0.0
        for _ in range(cfg.n_sub):
            need = k >= self._pend
            if any_waiting:
                need &= active
            if need.any():
                for i in np.flatnonzero(need):
                    self._tracks[i].advance(self._rngs[i])  # type: ignore[union-attr,arg-type]
                    self._load_pulse(i)
                pk0, buf = self._pk0, self._pbuf
            offset = k - pk0
            on = np.flatnonzero(offset >= 0)
            if len(on):
                for i in on[offset[on] == 0]:  # pulses beginning now: their samples
                    self._begin_pulse(i)
                buf = self._pbuf
                w = np.zeros(self.num_envs)
                w[on] = buf[on, offset[on]]
                x = transition(A, bT, bw, x, T, w)
                w_sum = w_sum + w
            else:  # no sub-env is being pushed: skip the force term (same values)
                x = transition(A, bT, bw, x, T)
            k = k + 1
        w_mean = w_sum / cfg.n_sub if isinstance(w_sum, np.ndarray) else np.zeros(self.num_envs)
        if any_waiting:  # the reset sub-envs did not step: their state is the initial one
            for j, xj in enumerate(x):
                xj[resetting] = x0[:, j]
            k[resetting] = 0
            w_mean[resetting] = 0.0
            T = T.copy()
            T[resetting] = 0.0
        self._x, self._k = x, k
        self._w_last, self._T_last = w_mean, T
        self._steps = self._steps + active
        phi, _, _, _, psi, y_P = x
        y_Q = y_P + self._k_psi * psi + self._k_delta * x[1]
        terminated, fallen, off_belt = episode_end(
            phi, y_P, y_Q, cfg.max_roll, cfg.belt_width, cfg.terminate_off_belt
        )
        if self.max_episode_steps is None:
            truncated = np.zeros(self.num_envs, dtype=bool)
        else:
            truncated = self._steps >= self.max_episode_steps
        terms = reward_terms(terminated, y_P, y_Q, psi, T, cfg.belt_width, bound)
        reward = weighted_reward(terms, cfg.weights, cfg.dt)
        if any_waiting:
            reward = np.where(active, reward, 0.0)
            terminated = terminated & active
            truncated = truncated & active
        obs = self._observe(None, y_Q)
        step_info = {
            "w": w_mean,
            "T_delta": T,
            "action_clipped": T - requested,
            "fallen": fallen,
            "off_belt": off_belt,
            "reward_terms": terms,
        }
        done = terminated | truncated
        if mode == AutoresetMode.SAME_STEP and done.any():
            ended = np.flatnonzero(done)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in ended:
                final_obs[i] = obs[i].copy()
            final_info = self._batch({**self._state_info(y_Q), **step_info}, done)
            self._reset_envs(ended)
            obs[ended] = self._observe(ended)
            info = self._batch(self._state_info(), np.ones(self.num_envs, dtype=bool))
            info.update(self._batch(step_info, ~done))
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            info["final_info"], info["_final_info"] = final_info, done.copy()
            self._done = np.zeros(self.num_envs, dtype=bool)
        else:
            info = self._batch(self._state_info(y_Q), np.ones(self.num_envs, dtype=bool))
            info.update(self._batch(step_info, active))
            self._done = done
        self._obs = obs
        return obs.copy(), np.asarray(reward, dtype=np.float64), terminated, truncated, info

    # -- observation and info ---------------------------------------------------------------------
    def _front(self) -> NDArray:
        x = self._x
        return x[5] + self._k_psi * x[4] + self._k_delta * x[1]

    def _observe(self, idx: NDArray | None = None, y_Q: NDArray | None = None) -> NDArray[np.float32]:
        """Observations of sub-envs ``idx`` (all if None), drawing their sensor noise."""
        y_Q = self._front() if y_Q is None else y_Q
        columns = [*self._x, y_Q, self._v]
        if self._noise_std is None:
            obs = np.empty((self.num_envs, len(columns)), dtype=np.float32)
            for j, column in enumerate(columns):
                obs[:, j] = column  # rounds to float32 as astype does
            return obs if idx is None else obs[idx]
        values = np.stack(columns, axis=1)
        rows = self._all if idx is None else idx
        if idx is not None:
            values = values[idx]
        refill = rows[self._noise_i[rows] == NOISE_CHUNK]
        for i in refill:
            self._noise[i] = noise_chunk(self._noise_rngs[i])  # type: ignore[index,arg-type]
        self._noise_i[refill] = 0
        z = self._noise[rows, self._noise_i[rows]]  # type: ignore[index]
        self._noise_i[rows] += 1
        return (values + self._noise_std * z).astype(np.float32)

    def _state_info(self, y_Q: NDArray | None = None) -> dict[str, NDArray]:
        x = self._x
        return {
            "phi": x[0], "delta": x[1], "phi_dot": x[2], "delta_dot": x[3], "psi": x[4], "y_P": x[5],
            "y_Q": self._front() if y_Q is None else y_Q, "v": self._v, "t": self._k * self.physics_dt,
        }  # fmt: skip

    def _batch(self, values: Mapping[str, Any], mask: NDArray[np.bool_]) -> dict[str, Any]:
        """Info entries with masks, as ``VectorEnv._add_info`` builds them from sub-env infos."""
        # The arrays given are fresh or never written in place afterwards, so they are not copied.
        if not mask.any():
            return {}
        full = bool(mask.all())
        if full:
            masks = np.ones((len(values), self.num_envs), dtype=bool)  # one mask array per key
        else:
            masks = np.repeat(mask[None, :], len(values), axis=0)
        out: dict[str, Any] = {}
        for (key, value), key_mask in zip(values.items(), masks, strict=True):
            if type(value) is dict:
                out[key] = self._batch(value, mask)
            elif full:
                out[key] = value
            else:
                out[key] = np.where(mask, value, np.zeros((), value.dtype))
            out[_MASK_KEYS.get(key) or _MASK_KEYS.setdefault(key, "_" + key)] = key_mask
        return out

    # -- public state -----------------------------------------------------------------------------
    @property
    def state(self) -> NDArray[np.float64]:
        """The sub-envs' augmented states, shape (N, 6) (a copy)."""
        return np.stack(self._x, axis=1)

    @property
    def speeds(self) -> NDArray[np.float64]:
        """Each sub-env's forward speed this episode [m/s], shape (N,) (a copy)."""
        return self._v.copy()

    @property
    def t(self) -> NDArray[np.float64]:
        """Each sub-env's time since its reset [s], shape (N,)."""
        return self._k * self.physics_dt

    def pulses(self, i: int) -> NDArray:
        """The pulses that sub-env ``i`` met so far this episode, shape (P, 3)."""
        return np.array(self._tracks[i].pulses, dtype=float).reshape(-1, 3)  # type: ignore[union-attr]

    # -- rendering --------------------------------------------------------------------------------
    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        """One RGB frame per sub-env (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            from gymnasium import logger

            logger.warn('TreadmillVectorEnv.render() without a render_mode: pass render_mode="rgb_array"')
            return None
        cfg = self.config
        y_Q = self._front()
        t = self.t
        return tuple(
            render_frame(
                phi=float(self._x[0][i]),
                delta=float(self._x[1][i]),
                psi=float(self._x[4][i]),
                y_P=float(self._x[5][i]),
                y_Q=float(y_Q[i]),
                v=float(self._v[i]),
                t=float(t[i]),
                w=float(self._w_last[i]),
                T_delta=float(self._T_last[i]),
                belt_width=cfg.belt_width,
                wheelbase=cfg.bicycle.w,
                lam=cfg.bicycle.lam,
                max_roll=cfg.max_roll,
                max_torque=cfg.max_torque,
            )  # fmt: skip
            for i in range(self.num_envs)
        )
