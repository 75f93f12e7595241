"""The PPO rider: a policy trained with Stable-Baselines3, ridden in the plain env with NumPy alone.

A trained run (``train/ppo.py``) exports its policy to a small NumPy file, ``rider.npz``, that
holds everything the rider needs and nothing SB3-specific:

=================  ==============================================================================
entry              what
=================  ==============================================================================
``meta``           JSON: format name and version, the training control period ``dt`` [s],
                   ``torque_scale`` [N m], the activation, the observation-normalisation settings,
                   the neuromuscular-lag setting, the training steps, and the training config
``obs_mean``       (8,) or (10,): offsets of the policy inputs (SB3 ``VecNormalize.obs_rms`` mean, or
                   the fixed ``normalize.obs_offset``); 10 with ``observe_lag`` (below)
``obs_var``        same shape: their variances (``obs_scale^2 - epsilon`` for fixed scales)
``w0, b0, ...``    weights (out, in) and biases of the policy MLP's hidden layers, then its output
                   layer (SB3 ``mlp_extractor.policy_net`` and ``action_net``)
``log_std``        (1,) log standard deviation of the Gaussian policy (for stochastic actions)
=================  ==============================================================================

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
The policy acts once per training period ``dt_train`` (default 0.02 s). The rider can ride an env
whose control period ``dt`` divides ``dt_train`` (e.g. the env's default 0.005 s): it then
evaluates the policy on every ``n = dt_train / dt``-th observation of an episode (the first one
included) and holds its command for ``n`` steps; the lag, if any, is discretised at ``dt``. Give
the env's period as ``dt`` to :meth:`PPORider.load` / :meth:`PPORider.pretrained` (or call
:meth:`PPORider.with_dt`); a period that does not divide ``dt_train`` is refused.

Neither torch nor Stable-Baselines3 is needed to load or ride (exporting a model is
:func:`riders.rl.export.export_rider`, which needs them).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bikegym.conventions import OBS_DIM, delay_steps, whole_periods
from bikegym.files import atomic_path, pop_json_entry, read_npz
from riders.base import Rider, needs_fresh_rows
from riders.neuromuscular import NeuromuscularLag
from riders.ppo.constraints import (
    MAX_GAIN_SCHEDULE,
    check_constraints,
    is_identity,
    schedule_features,
    sense,
    sensing_arrays,
)

__all__ = [
    "RIDER_FILE",
    "FORMAT",
    "FORMAT_VERSION",
    "PRETRAINED_DIR",
    "PPORider",
    "save_rider_file",
    "load_rider_file",
]

#: Name of the rider file in a run folder.
RIDER_FILE = "rider.npz"
#: Format name in ``meta["format"]``.
FORMAT = "bikegym-ppo-rider"
#: Current format version.
FORMAT_VERSION = 1
#: The committed pre-trained rider.
PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
#: Named pre-trained riders besides the default (sub-folders of :data:`PRETRAINED_DIR`).
PRETRAINED_VARIANTS = ("humanlike",)

_ACTIVATIONS: dict[str, Callable[[NDArray[np.float64]], NDArray[np.float64]]] = {
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, 0.0),
    "elu": lambda x: np.where(x > 0, x, np.expm1(np.minimum(x, 0.0))),
}
_REQUIRED_META = (
    "format",
    "version",
    "dt",
    "torque_scale",
    "activation",
    "n_layers",
    "clip_obs",
    "epsilon",
    "neuromuscular",
)


def _atomic_save_npz(path: Path, arrays: Mapping[str, NDArray]) -> None:
    named: dict[str, Any] = dict(arrays)  # savez's own keyword arguments are typed apart
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **named)


def save_rider_file(
    path: str | os.PathLike, meta: Mapping[str, Any], arrays: Mapping[str, ArrayLike]
) -> Path:
    """Write a rider file (module docstring) atomically; returns its path.

    Parameters
    ----------
    path : path-like
        the ``.npz`` file to write
    meta : mapping
        JSON-able metadata with at least the keys the loader requires (``dt``, ``torque_scale``,
        ``activation``, ``n_layers``, ``clip_obs``, ``epsilon``, ``neuromuscular``)
    arrays : mapping
        ``obs_mean``, ``obs_var``, ``w0, b0, ..., w{n-1}, b{n-1}``, ``log_std``
    """
    meta = {"format": FORMAT, "version": FORMAT_VERSION, **dict(meta)}
    out = {k: np.asarray(v) for k, v in arrays.items()}
    out["meta"] = np.array(json.dumps(meta, sort_keys=True))
    _validate(meta, out, str(path))
    path = Path(path)
    _atomic_save_npz(path, out)
    return path


#: Largest ``torque_scale`` [N m] a rider file may declare (a human steers with a few N m; the
#: env's default ``max_torque`` is 50 N m).
MAX_TORQUE_SCALE = 1000.0


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _validate(meta: Mapping[str, Any], arrays: Mapping[str, NDArray], where: str) -> None:
    """Check a rider file's ``meta`` and arrays; every error names ``where`` and the field."""

    def bad(msg: str) -> ValueError:
        return ValueError(f"{where} is not a valid PPO rider file: {msg}")

    def number(key: str, ok: Any, expected: str) -> float:
        value = meta[key]
        if not _is_number(value) or not math.isfinite(value) or not ok(value):
            raise bad(f"meta {key!r} must be {expected}, got {value!r}")
        return float(value)

    if meta.get("format") != FORMAT:
        raise bad(f"meta format is {meta.get('format')!r}, expected {FORMAT!r}")
    if meta.get("version") != FORMAT_VERSION or isinstance(meta.get("version"), bool):
        raise bad(f"format version {meta.get('version')!r} is not supported (expected {FORMAT_VERSION})")
    missing = [k for k in _REQUIRED_META if k not in meta]
    if missing:
        raise bad(f"meta lacks {missing}")
    activation = meta["activation"]
    if not isinstance(activation, str) or activation not in _ACTIVATIONS:
        raise bad(f"meta 'activation' {activation!r} is not one of {sorted(_ACTIVATIONS)}")
    n = meta["n_layers"]
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise bad(f"meta 'n_layers' must be a positive integer, got {n!r}")
    number("dt", lambda x: x > 0, "a positive control period [s]")
    number("torque_scale", lambda x: 0 < x <= MAX_TORQUE_SCALE, f"a torque in (0, {MAX_TORQUE_SCALE:g}] N m")
    number("clip_obs", lambda x: x > 0, "a positive bound of the normalised inputs")
    number("epsilon", lambda x: x >= 0, "a non-negative variance offset")
    nm = meta["neuromuscular"]
    if nm is not None:
        if not isinstance(nm, Mapping) or not {"wc", "zeta"} <= set(nm):
            raise bad(f"meta 'neuromuscular' must be null or {{'wc': ..., 'zeta': ...}}, got {nm!r}")
        for key, unit in (("wc", "a positive frequency [rad/s]"), ("zeta", "a positive damping ratio")):
            value = nm[key]
            if not _is_number(value) or not math.isfinite(value) or value <= 0:
                raise bad(f"meta 'neuromuscular' {key!r} must be {unit}, got {value!r}")
    observe_lag = meta.get("observe_lag", False)
    if not isinstance(observe_lag, bool):
        raise bad(f"meta 'observe_lag' must be true or false, got {observe_lag!r}")
    if observe_lag and not nm:
        raise bad("observe_lag needs the neuromuscular lag (meta neuromuscular is null)")
    names = ["obs_mean", "obs_var", "log_std"] + [f"{p}{i}" for i in range(n) for p in ("w", "b")]
    missing = [k for k in names if k not in arrays]
    if missing:
        raise bad(f"arrays {missing} are missing")
    for k in names:
        kind = arrays[k].dtype.kind
        if kind not in "fiu":
            what = {"c": "complex numbers", "b": "booleans", "U": "strings", "S": "bytes", "O": "objects"}
            raise bad(
                f"array {k!r} must hold real numbers, got {what.get(kind, 'dtype')} ({arrays[k].dtype})"
            )
    constraints = meta.get("constraints")
    n_pending = 0
    schedule = None
    if constraints is not None:
        if not isinstance(constraints, dict):
            raise bad("meta constraints must be a JSON object")
        if isinstance(meta.get("config"), dict):
            check_constraints(
                constraints,
                meta["config"],
                f"{where} is not a valid PPO rider file",
                "its own training config",
            )
        nm = constraints.get("neuromuscular")
        if bool(nm) != bool(meta["neuromuscular"]) or bool(constraints.get("observe_lag")) != observe_lag:
            raise bad("meta constraints disagree with meta neuromuscular / observe_lag")
        try:
            sensing_arrays(constraints)
            nd = delay_steps(float(constraints.get("delay", 0.0)), float(meta["dt"]))
        except (TypeError, ValueError) as exc:
            raise bad(f"meta constraints: {exc}") from None
        n_pending = nd if constraints.get("observe_delay") else 0
        schedule = constraints.get("gain_schedule")
        if schedule is not None and (
            isinstance(schedule, bool)
            or not isinstance(schedule, int)
            or not 0 <= schedule <= MAX_GAIN_SCHEDULE
        ):
            raise bad(
                f"meta constraints gain_schedule must be null or a degree 0-{MAX_GAIN_SCHEDULE}, got {schedule!r}"
            )
        mt = constraints.get("max_torque")
        if not (isinstance(mt, (int, float)) and math.isfinite(mt) and mt > 0):
            raise bad(f"meta constraints max_torque must be a positive torque [N m], got {mt!r}")
    dim = OBS_DIM + (2 if observe_lag else 0) + n_pending
    if arrays["obs_mean"].shape != (dim,) or arrays["obs_var"].shape != (dim,):
        raise bad(
            f"obs_mean and obs_var must have shape ({dim},), got {arrays['obs_mean'].shape}, {arrays['obs_var'].shape}"
        )
    width = dim * (1 if schedule is None else schedule + 1)  # the schedule's features
    for i in range(n):
        w, b = arrays[f"w{i}"], arrays[f"b{i}"]
        if w.ndim != 2 or w.shape[1] != width or b.shape != (w.shape[0],):
            raise bad(f"layer {i}: weight {w.shape} and bias {b.shape} do not take an input of width {width}")
        width = w.shape[0]
    if width != 1:
        raise bad(f"the output layer must have 1 output (the normalised steer torque), got {width}")
    if arrays["log_std"].shape != (1,):
        raise bad(f"log_std must have shape (1,), got {arrays['log_std'].shape}")
    for k in names:
        if not np.all(np.isfinite(arrays[k])):
            raise bad(f"array {k!r} holds non-finite values")
    if not np.all(arrays["obs_var"] >= 0):
        raise bad("array 'obs_var' holds negative values")
    if not np.all(arrays["obs_var"] + meta["epsilon"] > 0):
        raise bad("obs_var + epsilon must be positive (it divides the inputs)")


def load_rider_file(path: str | os.PathLike) -> tuple[dict[str, Any], dict[str, NDArray]]:
    """Read and validate a rider file: ``(meta, arrays)``.

    Raises
    ------
    FileNotFoundError
        if ``path`` does not exist.
    ValueError
        if it is not a readable ``.npz`` rider file or its contents are inconsistent (the
        message names the file and what is wrong).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"PPO rider file {str(path)!r} does not exist")
    # without pickle: an object array is refused (bikegym.files.read_npz)
    arrays = read_npz(path, what="a valid PPO rider file")
    meta = pop_json_entry(arrays, "meta", repr(str(path)), "a valid PPO rider file")
    if not isinstance(meta, dict):
        raise ValueError(f"{str(path)!r} is not a valid PPO rider file: its meta is not a JSON object")
    _validate(meta, arrays, repr(str(path)))
    return meta, arrays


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
    """A training config as a plain dict, and how to name it in messages."""
    import dataclasses

    from riders.rl.config import config_to_dict, load_config

    if dataclasses.is_dataclass(type(config)):  # a TrainConfig
        return config_to_dict(config), "the given config"
    if isinstance(config, Mapping):
        return dict(config), "the given config"
    return config_to_dict(load_config(config)), f"the config {str(config)!r}"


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
        (default: the training period)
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
    >>> rider = PPORider.pretrained(dt=0.005)  # doctest: +SKIP
    >>> env = gym.make("bikegym/Treadmill-v0", speed=4.3)  # doctest: +SKIP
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
        meta = {"format": FORMAT, "version": FORMAT_VERSION, **dict(meta)}
        _validate(meta, values, "PPORider(meta, arrays)")
        self.meta = meta
        self.name = name
        self.train_dt = float(meta["dt"])
        self.dt: float = self.train_dt if dt is None else float(dt)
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
        self._act_fn = _ACTIVATIONS[meta["activation"]]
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
            control period [s] of the env to ride (see the class docstring)

        Raises
        ------
        FileNotFoundError
            if the folder has no rider file or the file does not exist.
        config : TrainConfig, mapping or path-like, optional
            a training config (a YAML file keyed by env id, a ``TrainConfig`` or its plain dict)
            whose human constraints the rider file must have (:mod:`riders.ppo.constraints`)
        ValueError
            if the file is corrupt or inconsistent, its constraints differ from ``config``'s, or
            ``dt`` does not divide the training period.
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
