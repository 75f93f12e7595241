"""The PPO rider: a policy trained with Stable-Baselines3, ridden in the plain env with NumPy alone.

A trained run (``train/ppo.py``) exports its policy to a small NumPy file, ``rider.npz``
(:mod:`riders.ppo.rider_file`: the policy MLP's weights, its input normalisation and a JSON
``meta`` with the training control period, the torque scale, the neuromuscular-lag setting and
the human constraints), that holds everything the rider needs and nothing SB3-specific.

At each control step the rider (exactly what the training env did around the policy)

1. normalises the policy input ``o`` -- the observation [``bikegym.envs.OBS_UNITS``], followed by the
   lag state ``z`` [N m, N m/s] of :class:`riders.neuromuscular.NeuromuscularLag` at the start of the step
   when ``observe_lag`` is set in ``meta`` (the lag's state is part of the rider's own state, like
   an efference copy; without it a policy behind the lag would not see the whole state):
   ``clip((o - obs_mean) / sqrt(obs_var + epsilon), -clip_obs, clip_obs)``;
2. runs the MLP: ``a = W_out act(... act(W_0 o + b_0) ...) + b_out`` (the Gaussian's mean;
   ``deterministic=False`` adds ``exp(log_std) * N(0, 1)`` from the rider's seeded generator);
   a gain-scheduled linear rider (constraint ``gain_schedule = d``) has one layer on
   :func:`riders.ppo.constraints.schedule_features` of ``o`` instead: ``a = W_0 [o, s o, ..., s^d o] + b_0``,
   ``s`` the normalised speed;
3. clips ``a`` to ``[-1, 1]`` and scales it to the command ``u = torque_scale * a`` [N m];
4. with the neuromuscular lag (``neuromuscular`` in ``meta``), passes ``u`` through
   :class:`riders.neuromuscular.NeuromuscularLag` (reset at each episode start); the result is the
   steer torque ``T_delta`` [N m] returned by :meth:`PPORider.predict`.

Control period
--------------
The policy acts once per training period ``dt_train`` (default 0.02 s). The rider rides an env
of control period ``dt`` that divides ``dt_train``: it evaluates the policy on every
``n = dt_train / dt``-th observation of an episode (the first one included) and holds its
command for ``n`` steps; the lag and the delay, if any, are discretised at ``dt``. Like every
rider, it rides the env's default period :data:`riders.base.DEFAULT_DT` (0.005 s) unless told
otherwise, so a rider built without ``dt`` rides an env built without ``dt``; for an env of
another period give its ``dt`` to :meth:`PPORider.load` / :meth:`PPORider.pretrained` (or call
:meth:`PPORider.with_dt`). A period that does not divide ``dt_train`` is refused.

Neither torch nor Stable-Baselines3 is needed to load or ride (exporting a model is
:func:`riders.rl.export.export_rider`, which needs them).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bikegym.conventions import delay_steps, whole_periods
from riders.base import DEFAULT_DT, Rider, needs_fresh_rows
from riders.neuromuscular import NeuromuscularLag
from riders.ppo.constraints import (
    check_constraints,
    is_identity,
    read_config_section,
    schedule_features,
    sense,
    sensing_arrays,
)
from riders.ppo.rider_file import (
    ACTIVATION_FUNCTIONS,
    RIDER_FILE,
    check_rider_file,
    load_rider_file,
    save_rider_file,
    with_header,
)

__all__ = [
    "PRETRAINED_DIR",
    "PRETRAINED_VARIANTS",
    "PPORider",
]

#: The committed pre-trained rider.
PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
#: Named pre-trained riders besides the default (sub-folders of :data:`PRETRAINED_DIR`).
PRETRAINED_VARIANTS = ("humanlike",)


def _hold_steps(train_dt: float, dt: float) -> int:
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive control period [s], got {dt!r}")
    n = whole_periods(train_dt, dt)  # control periods of dt in one of training
    if n is None or n < 1:
        choices = ", ".join(f"{train_dt / k:g}" for k in (1, 2, 4))
        raise ValueError(
            f"this PPO rider was trained at a control period of {train_dt:g} s and can ride an env whose "
            f"period divides it (e.g. {choices} s); got dt = {dt!r} s"
        )
    return n


def _config_dict(config: Any) -> tuple[dict[str, Any], str]:
    """A training config as a plain dict, and how to name it in messages.

    ``config`` is a ``TrainConfig`` (:mod:`riders.rl.config`, a dataclass), a mapping (its
    plain dict) or the path of a YAML config file, read here without the training package
    (:func:`riders.ppo.constraints.read_config_section`).
    """
    if dataclasses.is_dataclass(config) and not isinstance(config, type):  # a TrainConfig
        return dataclasses.asdict(config), "the given config"
    if isinstance(config, Mapping):
        return dict(config), "the given config"
    return read_config_section(config), f"the config {str(config)!r}"


class PPORider(Rider):
    """A learned rider (module docstring): an exported PPO policy that answers ``predict``.

    Build one with :meth:`load` (a run folder or a rider file) or :meth:`pretrained`.

    Parameters
    ----------
    meta : mapping
        the rider file's metadata
    arrays : mapping
        the rider file's arrays
    dt : float, optional
        control period [s] of the env it will ride; must divide the training period ``meta["dt"]``
        (default, or ``None``: :data:`riders.base.DEFAULT_DT`, the env's default period, whatever
        the training period)
    seed : int, optional
        seeds the generator of stochastic actions (``deterministic=False``)
    name : str
        label for logs and tables

    Attributes
    ----------
    dt : float
        the control period [s] it rides at
    train_dt : float
        the control period [s] the policy was trained at
    hold : int
        env steps per policy evaluation, ``train_dt / dt``
    torque_scale : float
        command [N m] of a policy action of 1
    neuromuscular : dict or None
        ``{"wc": ..., "zeta": ...}`` if the command passes through the neuromuscular lag

    Examples
    --------
    >>> import gymnasium as gym, bikegym  # doctest: +SKIP
    >>> env = gym.make("bikegym/Treadmill-v0", speed=4.3)  # doctest: +SKIP
    >>> rider = PPORider.pretrained(dt=env.unwrapped.dt)  # doctest: +SKIP
    >>> obs, _ = env.reset(seed=0)  # doctest: +SKIP
    >>> action, _ = rider.predict(obs, episode_start=[True])  # doctest: +SKIP
    """

    def __init__(
        self,
        meta: Mapping[str, Any],
        arrays: Mapping[str, ArrayLike],
        dt: float | None = None,
        seed: int | None = None,
        name: str = "PPO",
    ) -> None:
        values: dict[str, NDArray[Any]] = {k: np.asarray(v) for k, v in arrays.items()}
        meta = with_header(meta)
        check_rider_file(meta, values, "PPORider(meta, arrays)")
        self.meta = meta
        self.name = name
        self.train_dt = float(meta["dt"])
        self.dt: float = DEFAULT_DT if dt is None else float(dt)
        self.hold = _hold_steps(self.train_dt, self.dt)
        self.torque_scale = float(meta["torque_scale"])
        nm = meta["neuromuscular"]
        self.neuromuscular = None if not nm else {"wc": float(nm["wc"]), "zeta": float(nm["zeta"])}
        self.observe_lag = bool(meta.get("observe_lag", False))
        self.constraints = dict(meta["constraints"]) if meta.get("constraints") is not None else None
        c = self.constraints or {}
        self.delay = float(c.get("delay", 0.0))
        self.delay_steps = delay_steps(self.delay, self.dt) if self.delay else 0
        self.observe_delay = bool(c.get("observe_delay", False))
        self.max_torque = float(c["max_torque"]) if "max_torque" in c else None
        self._sense_mask, self._sense_q = sensing_arrays(c)
        self.gain_schedule: int | None = c.get("gain_schedule")
        self._senses_all = is_identity(self._sense_mask, self._sense_q)
        self._pending: NDArray[np.float64] | None = None
        self._act_fn = ACTIVATION_FUNCTIONS[meta["activation"]]
        n = int(meta["n_layers"])
        self._layers = [
            (values[f"w{i}"].astype(np.float64), values[f"b{i}"].astype(np.float64)) for i in range(n)
        ]
        self._mean = values["obs_mean"].astype(np.float64)
        self._inv_std = 1.0 / np.sqrt(values["obs_var"].astype(np.float64) + float(meta["epsilon"]))
        self._clip_obs = float(meta["clip_obs"])
        self._log_std = values["log_std"].astype(np.float64)
        self._arrays = values
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self._sample = False
        self._lag: NeuromuscularLag | None = None
        self._count: NDArray[np.int64] | None = None
        self._held: NDArray[np.float64] | None = None

    # -- construction --------------------------------------------------------------------------
    @classmethod
    def load(
        cls,
        path: str | os.PathLike,
        dt: float | None = None,
        seed: int | None = None,
        name: str = "PPO",
        config: Any = None,
    ) -> PPORider:
        """Load a rider from a run folder (its ``rider.npz``) or from a rider file.

        Parameters
        ----------
        path : path-like
            a run folder written by ``train/ppo.py`` or a ``.npz`` rider file (e.g. a checkpoint's)
        dt : float, optional
            control period [s] of the env to ride (default: the env's default period,
            :data:`riders.base.DEFAULT_DT`; see the module docstring)
        seed : int, optional
            seeds the generator of stochastic actions
        name : str
            label for logs and tables
        config : TrainConfig, mapping or path-like, optional
            a training config (a YAML file keyed by env id, a ``TrainConfig`` or its plain dict)
            whose human constraints the rider file must have (:mod:`riders.ppo.constraints`);
            a file is read for its constraints only (the training,
            :func:`riders.rl.config.load_config`, validates every key)

        Raises
        ------
        FileNotFoundError
            if the folder has no rider file, the file or the config file does not exist.
        ValueError
            if the file is corrupt or inconsistent, its constraints differ from ``config``'s, the
            config file is not YAML or has no section for the env, or ``dt`` does not divide the
            training period.
        """
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(
                f"{str(path)!r} does not exist (expected a run folder or a {RIDER_FILE} rider file)"
            )
        if path.is_dir():
            file = path / RIDER_FILE
            if not file.is_file():
                raise FileNotFoundError(
                    f"run folder {str(path)!r} has no {RIDER_FILE} (a run writes it at each checkpoint and at the end "
                    f"of training; for a run you made yourself, riders.rl.export.export_run({str(path)!r}) makes one from "
                    f"model.zip, which it unpickles: never for a folder from elsewhere)"
                )
            path = file
        meta, arrays = load_rider_file(path)
        if config is not None:
            cfg, against = _config_dict(config)
            stored = meta.get("constraints")
            if stored is None:
                raise ValueError(
                    f"{str(path)!r} records no human constraints (an older rider file), so it cannot be "
                    f"checked against {against}"
                )
            check_constraints(stored, cfg, repr(str(path)), against)
        return cls(meta, arrays, dt=dt, seed=seed, name=name)

    @classmethod
    def pretrained(cls, which: str = "default", dt: float | None = None, seed: int | None = None) -> PPORider:
        """A pre-trained rider committed under ``riders/ppo/pretrained/`` (see ``docs/ppo.md``).

        Parameters
        ----------
        which : str
            ``"default"``: the shipped PPO rider (``riders/ppo/pretrained/rider.npz``);
            ``"humanlike"``: the rider trained under human constraints by ``train/humanlike.yaml``
            (``riders/ppo/pretrained/humanlike/``), checked against the config shipped beside it
        dt, seed :
            as :meth:`load`
        """
        if isinstance(which, (int, float)) and not isinstance(which, bool):  # the old pretrained(dt) call
            which, dt = "default", float(which)
        if which == "default":
            return cls.load(PRETRAINED_DIR, dt=dt, seed=seed, name="PPO (pretrained)")
        if which in PRETRAINED_VARIANTS:
            folder = PRETRAINED_DIR / which
            return cls.load(folder, dt=dt, seed=seed, name=f"PPO ({which})", config=folder / "config.yaml")
        raise ValueError(
            f"unknown pre-trained rider {which!r}: expected 'default' or one of {list(PRETRAINED_VARIANTS)}"
        )

    def with_dt(self, dt: float) -> PPORider:
        """A copy of this rider that rides an env of control period ``dt`` [s]."""
        return type(self)(self.meta, self._arrays, dt=dt, seed=self._seed, name=self.name)

    def save(self, path: str | os.PathLike) -> Path:
        """Write this rider's file (atomically) to ``path`` (a folder gets ``rider.npz``)."""
        path = Path(path)
        if path.is_dir() or not path.suffix:
            path = path / RIDER_FILE
        meta = {k: v for k, v in self.meta.items() if k not in ("format", "version")}
        return save_rider_file(path, meta, self._arrays)

    # -- the policy ----------------------------------------------------------------------------
    def normalize(self, obs: ArrayLike) -> NDArray[np.float64]:
        """Normalised policy inputs (step 1 of the module docstring), shape (n, 8) or (n, 10)."""
        z = (np.asarray(obs, dtype=np.float64) - self._mean) * self._inv_std
        return np.clip(z, -self._clip_obs, self._clip_obs)

    def policy_mean(self, obs: ArrayLike) -> NDArray[np.float64]:
        """The policy's mean action (before clipping) for raw policy inputs (n, 8) or (n, 10): shape (n,)."""
        h = self.normalize(obs)
        if self.gain_schedule is not None:
            h = schedule_features(h, self.gain_schedule)
        for w, b in self._layers[:-1]:
            h = self._act_fn(h @ w.T + b)
        w, b = self._layers[-1]
        return (h @ w.T + b)[:, 0]

    def command(self, obs: ArrayLike, deterministic: bool = True) -> NDArray[np.float64]:
        """The command ``u`` [N m], shape (n,), before any lag (steps 1-3 of the module docstring).

        ``obs`` are the policy inputs: observations (n, 8), with the lag state appended, (n, 10),
        for a rider with ``observe_lag``.
        """
        a = self.policy_mean(obs)
        if not deterministic:
            a = a + np.exp(self._log_std[0]) * self._rng.standard_normal(a.shape)
        return self.torque_scale * np.clip(a, -1.0, 1.0)

    # -- Rider interface -----------------------------------------------------------------------
    def predict(
        self,
        observation: ArrayLike,
        state: tuple[NDArray, ...] | None = None,
        episode_start: ArrayLike | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], tuple[NDArray, ...] | None]:
        """Steer torque [N m] for one observation (8,) or a batch (n, 8); see :meth:`riders.base.Rider.predict`.

        ``state`` is ``(count, held, lag)`` with shapes (n,), (n,), (n, 2): env steps since the
        episode start, the held command [N m] and the lag state. ``deterministic=False`` samples
        the Gaussian policy from the rider's seeded generator.
        """
        self._sample = not deterministic
        return super().predict(observation, state, episode_start, deterministic)

    def reset(self) -> None:
        self._lag = None
        self._count = None
        self._held = None
        self._pending = None

    def _fresh(self, n: int) -> None:
        self._count = np.zeros(n, dtype=np.int64)
        self._held = np.zeros(n)
        self._pending = np.zeros((n, self.delay_steps))
        self._lag = (
            NeuromuscularLag(n, self.dt, self.neuromuscular["wc"], self.neuromuscular["zeta"])
            if self.neuromuscular
            else None
        )

    def _act(self, obs, state, episode_start):
        n = obs.shape[0]
        nd = self.delay_steps
        if state is not None:
            size = 4 if nd else 3
            if len(state) != size:
                raise ValueError(
                    "state must be the (count, held command, lag state"
                    + (", pending commands) tuple" if nd else ") triple")
                    + " returned by predict"
                )
            count, held, z = (np.array(s) for s in state[:3])
            pending = np.array(state[3]) if nd else np.zeros((n, 0))
            if count.shape != (n,) or held.shape != (n,) or z.shape != (n, 2) or pending.shape != (n, nd):
                raise ValueError(
                    f"state must have shapes ({n},), ({n},), ({n}, 2)"
                    + (f", ({n}, {nd})" if nd else "")
                    + f"; got {count.shape}, {held.shape}, {z.shape}"
                    + (f", {pending.shape}" if nd else "")
                )
            self._fresh(n)
            self._count, self._held = count.astype(np.int64), held.astype(np.float64)
            self._pending = pending.astype(np.float64)
            if self._lag is not None:
                self._lag.z = z.astype(np.float64)
        elif self._count is None:
            self._fresh(n)
        elif needs_fresh_rows(self._count.shape[0], n, episode_start):
            self._fresh(n)
        if episode_start is not None and episode_start.any():
            self._count[episode_start] = 0
            self._held[episode_start] = 0.0
            self._pending[episode_start] = 0.0
            if self._lag is not None:
                self._lag.reset(episode_start)
        due = self._count % self.hold == 0
        if due.any():
            inputs = self.policy_inputs(obs)
            if due.all():
                self._held = self.command(inputs, deterministic=not self._sample)
            else:
                self._held[due] = self.command(inputs[due], deterministic=not self._sample)
        self._count += 1
        if nd:  # the delay line: the command of this step is applied nd steps later
            applied = self._pending[:, 0].copy()
            self._pending = np.concatenate([self._pending[:, 1:], self._held[:, None]], axis=1)
        else:
            applied = self._held.copy()
        T = self._lag.step(applied) if self._lag is not None else applied
        if self.max_torque is not None:  # the bound the training env applied
            T = np.clip(T, -self.max_torque, self.max_torque)
        z = self._lag.z.copy() if self._lag is not None else np.zeros((n, 2))
        out = (self._count.copy(), self._held.copy(), z)
        return T, (out + (self._pending.copy(),) if nd else out)

    def sensed(self, obs: ArrayLike) -> NDArray[np.float64]:
        """Observations (n, 8) as this rider senses them (limited observation; unchanged if it senses all)."""
        o = np.asarray(obs, dtype=np.float64)
        return o if self._senses_all else sense(o, self._sense_mask, self._sense_q)

    def policy_inputs(self, obs: ArrayLike) -> NDArray[np.float64]:
        """The policy's raw inputs for observations (n, 8) in the rider's current state.

        The observation as sensed (:func:`riders.ppo.constraints.sense`), then the lag state (with
        ``observe_lag``), then the pending commands at the training period, oldest first (with
        ``observe_delay``): what the training env's wrappers fed the policy.
        """
        parts = [self.sensed(obs)]
        if self.observe_lag:
            assert self._lag is not None  # observe_lag needs the lag (checked on loading)
            parts.append(self._lag.z)
        if self.delay_steps and self.observe_delay:
            assert self._pending is not None  # set up with the batch (_fresh)
            parts.append(self._pending[:, :: self.hold])
        return np.concatenate(parts, axis=1) if len(parts) > 1 else parts[0]

    def __repr__(self) -> str:
        arch = [w.shape[0] for w, _ in self._layers[:-1]]
        copy = (self.constraints or {}).get("policy_copy", True)
        seen = " (observed)" if copy else " (observed by the value net only)"
        lag = (
            ("with neuromuscular lag" + (seen if self.observe_lag else ""))
            if self.neuromuscular
            else "no lag"
        )
        return f"PPORider(name={self.name!r}, hidden={arch}, train_dt={self.train_dt:g} s, dt={self.dt:g} s, {lag})"
