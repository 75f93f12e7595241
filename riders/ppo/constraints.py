"""Human constraints of a learned rider: what a rider file records and how the rider senses (NumPy).

A PPO rider can be trained under constraints that make its problem more like a person's
(``docs/ppo.md``, "Human constraints"). Each is an option of the training config
(:mod:`riders.rl.config`) and a wrapper of the training env (:mod:`riders.rl.wrappers`):

======================  ===============================  ==========================================
constraint              config key                       what it does
======================  ===============================  ==========================================
neuromuscular lag       ``options.neuromuscular``        the command reaches the handlebar through
                                                         ``G_nm`` (``wc``, ``zeta``)
sensing + transport     ``options.delay`` [s]            the command of step ``k`` is applied at
delay                                                    step ``k + delay / dt`` (a whole number of
                                                         control periods); ``observe_delay``: the
                                                         policy sees the pending commands
limited observation     ``options.sensed``,              unsensed components are zero; ``coarse``
                        ``options.coarse``               components are rounded to a resolution
                                                         (``q round(x / q)``)
sensor noise            ``options.sensor_noise``         the env's Gaussian observation noise
effort cost             ``env.kwargs.effort_reward``     the env's ``-(T / max_torque)^2`` term
Table 4 cost            ``options.lqr_cost``             ``x'Qx + u'Ru`` of Table 4's weights (a
                                                         run's, or ``schedule: true``: at each
                                                         episode's speed)
torque-rate cost        ``options.torque_rate_cost``     ``-(dT/dt / (torque_scale / s))^2`` on the
                                                         handlebar torque (a torque-change cost)
torque bound            ``env.kwargs.max_torque``        the env's action bound [N m]
gain-scheduled linear   ``options.gain_schedule``        the policy is linear in its inputs with
feedback                                                 gains polynomial in the speed
                                                         (:func:`schedule_features`), not an MLP
copy for the critic     ``options.policy_copy: false``   the policy's weights on the observed lag
only                                                     state and pending commands held at 0; the
                                                         value net still reads them
======================  ===============================  ==========================================

The defaults of these keys are defined here, once (:data:`OPTION_DEFAULTS`,
:data:`LQR_COST_DEFAULTS`, :data:`ENV_KWARG_DEFAULTS`): the training config takes them from here.
:func:`constraints_of` reduces a training config (as a plain dict, the rider file's
``meta["config"]``, or a config file's section read by :func:`read_config_section` without the
training package) to the constraints dict that the rider file stores as
``meta["constraints"]``; :func:`check_constraints` refuses a file whose stored constraints do not
match its own config, or a given config (:meth:`riders.PPORider.load` with ``config=``).
:func:`sense` is the observation a rider with limited observation gets, the same function in
the training wrapper and in :class:`riders.PPORider`.

Sensor noise, the effort cost, the Table 4 cost and the torque-rate cost shape training only:
the rider rides the env it is given (noise-free by default) and does not add noise itself. The lag, the delay, the
limited observation, the gain schedule and the torque bound are part of the rider and applied
whenever it rides.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from bikegym.conventions import OBS_NAMES, SPEED_INDEX, delay_steps
from bikegym.envs import ENV_DEFAULTS
from bikegym.envs.treadmill import ENV_ID
from riders.neuromuscular import WC_DEFAULT, ZETA_DEFAULT

# OBS_NAMES (the env's observation names, in order) and delay_steps (a delay in whole control
# periods) are bikegym.conventions', re-exported here
__all__ = [
    "read_yaml",
    "OBS_NAMES",
    "HUMAN_SENSED",
    "OPTION_DEFAULTS",
    "LQR_COST_DEFAULTS",
    "ENV_KWARG_DEFAULTS",
    "LATER_CONSTRAINTS",
    "MAX_GAIN_SCHEDULE",
    "constraints_of",
    "read_config_section",
    "check_constraints",
    "sensing_arrays",
    "sense",
    "delay_steps",
    "schedule_features",
    "is_identity",
]

#: What a person senses: roll and steer angles and rates, heading, lateral position, speed
#: (the front contact's position ``y_Q`` is left out).
HUMAN_SENSED = tuple(name for name in OBS_NAMES if name != "y_Q")

#: The default of each key of a training config's ``options``: the constraint (or the setting
#: that a constraint is made of) that a config which does not set it has. The one source of
#: these defaults: :class:`riders.rl.config.OptionsSection` takes its field defaults from here.
OPTION_DEFAULTS: Mapping[str, Any] = MappingProxyType(
    {
        "torque_scale": 50.0,  # steer torque [N m] of a policy action of 1
        "neuromuscular": False,  # the command reaches the handlebar through G_nm
        "observe_lag": True,  # with the lag: the policy inputs include its state [N m, N m/s]
        "wc": WC_DEFAULT,  # the lag's cut-off [rad/s] (riders.neuromuscular)
        "zeta": ZETA_DEFAULT,  # the lag's damping ratio [-] (riders.neuromuscular)
        "sensor_noise": 0.0,  # observation noise std [obs units], one value or 8
        "lqr_cost": None,  # null: the env's named reward terms; else LQR_COST_DEFAULTS filled in
        "delay": 0.0,  # sensing + transport delay [s]
        "observe_delay": True,  # with a delay: the policy inputs include the pending commands [N m]
        "sensed": None,  # observation names the rider senses; null: all of OBS_NAMES
        "coarse": MappingProxyType({}),  # name -> resolution [obs units]; empty: all exact
        "policy_copy": True,  # the policy reads the observed lag state and pending commands
        "gain_schedule": None,  # null: an MLP policy; d: linear, gains polynomial of degree d in speed
        "torque_rate_cost": 0.0,  # weight of the torque-rate cost [-]
    }
)

#: The defaults of an ``options.lqr_cost`` section's keys (:class:`riders.rl.config.LQRCostSection`
#: takes its field defaults from here; a section must give one of ``Q``, ``run_id`` or ``schedule``).
LQR_COST_DEFAULTS: Mapping[str, Any] = MappingProxyType(
    {
        "Q": None,  # 5 diagonal weights or 5 x 5 [1/unit^2]
        "R": 1.0,  # [1/(N m)^2]
        "run_id": None,  # a run of Table 4
        "schedule": False,  # Table 4's weights at each episode's speed
        "keep_env_reward": False,  # add the cost to the env's named reward terms
        "scale": 1.0,  # the reward per second is -(x'Qx + u'Ru) / scale + alive_bonus
        "alive_bonus": 1.0,  # [1/s]
        "fall_penalty": 0.0,  # paid once on termination
    }
)

#: The defaults of the env keyword arguments (``env.kwargs``) that are constraints: the torque
#: bound [N m] and the effort weight, the env's own (:data:`bikegym.envs.ENV_DEFAULTS`).
ENV_KWARG_DEFAULTS: Mapping[str, Any] = MappingProxyType(
    {key: ENV_DEFAULTS[key] for key in ("max_torque", "effort_reward")}
)


def _plain(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return x


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _lqr_cost(section: Any) -> dict[str, Any] | None:
    """An ``options.lqr_cost`` section with its defaults filled in (its numbers as floats)."""
    if section is None:
        return None
    if not isinstance(section, Mapping):
        raise ValueError(f"options.lqr_cost must be null or a mapping, got {section!r}")
    out = {**LQR_COST_DEFAULTS, **section}
    return {
        k: float(v) if isinstance(LQR_COST_DEFAULTS.get(k), float) and _number(v) else v
        for k, v in out.items()
    }


def constraints_of(config: Mapping[str, Any]) -> dict[str, Any]:
    """The constraints of a training config given as a plain dict.

    Parameters
    ----------
    config : mapping
        a training config as a plain dict: ``riders.rl.config.config_to_dict`` of a
        ``TrainConfig`` (every key set), a rider file's ``meta["config"]``, or one env's section
        of a config file (:func:`read_config_section`); a key it does not set has its default
        (:data:`OPTION_DEFAULTS`, :data:`LQR_COST_DEFAULTS`, :data:`ENV_KWARG_DEFAULTS`), so
        all three give the same constraints.

    Returns
    -------
    dict
        ``neuromuscular`` (``{"wc", "zeta"}`` or None), ``observe_lag``, ``delay`` [s],
        ``observe_delay``, ``sensed`` (names), ``coarse`` (name -> resolution),
        ``sensor_noise`` (8 standard deviations), ``max_torque`` [N m], ``torque_scale`` [N m],
        ``effort_reward`` (weight), ``lqr_cost`` (the section or None), ``torque_rate_cost``
        (weight), ``gain_schedule`` (degree or None), ``policy_copy``; JSON-able.
    """
    opt = {**OPTION_DEFAULTS, **dict(config.get("options") or {})}
    env = dict(config.get("env") or {})
    kwargs = {**ENV_KWARG_DEFAULTS, **dict(env.get("kwargs") or {})}
    nm = bool(opt["neuromuscular"])
    noise = opt["sensor_noise"]
    noise = (
        [float(noise)] * len(OBS_NAMES) if not isinstance(noise, (list, tuple)) else [float(s) for s in noise]
    )
    if len(noise) == 1:
        noise = noise * len(OBS_NAMES)
    sensed = opt["sensed"]
    delay = float(opt["delay"])
    return _plain(
        {
            "neuromuscular": {"wc": float(opt["wc"]), "zeta": float(opt["zeta"])} if nm else None,
            "observe_lag": bool(nm and opt["observe_lag"]),
            "delay": delay,
            "observe_delay": bool(delay > 0 and opt["observe_delay"]),
            "sensed": list(OBS_NAMES if sensed is None else sensed),
            "coarse": {str(k): float(v) for k, v in sorted(dict(opt["coarse"] or {}).items())},
            "sensor_noise": noise,
            "max_torque": float(kwargs["max_torque"]),
            "torque_scale": float(opt["torque_scale"]),
            "effort_reward": float(kwargs["effort_reward"]),
            "lqr_cost": _lqr_cost(opt["lqr_cost"]),
            "torque_rate_cost": float(opt["torque_rate_cost"]),
            "gain_schedule": None if opt["gain_schedule"] is None else int(opt["gain_schedule"]),
            "policy_copy": bool(opt["policy_copy"]),
        }
    )


def read_yaml(path: str | os.PathLike, what: str) -> Any:
    """The plain data of the YAML file ``path`` (``yaml.safe_load``: no code from the file runs).

    ``what`` names the file in the errors (e.g. ``"config file"``).

    Raises
    ------
    FileNotFoundError
        if ``path`` is not a file.
    ValueError
        if it is not valid YAML.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} {str(path)!r} does not exist")
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"{what} {str(path)!r} is not valid YAML: {exc}") from None


def read_config_section(path: str | os.PathLike, env_id: str = ENV_ID) -> dict[str, Any]:
    """One env's section of a training config file (YAML keyed by env id), as a plain dict.

    The file is read with ``yaml.safe_load``: plain data, no code from the file runs. The
    section is not validated here; :func:`constraints_of` reads its constraints (the training's
    :func:`riders.rl.config.load_config` reads the same section and checks every key).

    Parameters
    ----------
    path : path-like
        the YAML file (e.g. ``train/ppo.yaml``)
    env_id : str
        the top-level key to read

    Raises
    ------
    FileNotFoundError
        if ``path`` does not exist.
    ValueError
        if the file is not valid YAML, has no section ``env_id``, or that section is not a mapping.
    """
    path = Path(path)
    raw = read_yaml(path, "config file")
    if not isinstance(raw, Mapping) or env_id not in raw:
        keys = list(raw) if isinstance(raw, Mapping) else []
        raise ValueError(
            f"config file {str(path)!r} has no section for env id {env_id!r} (top-level keys: {keys})"
        )
    section = raw[env_id] or {}
    if not isinstance(section, Mapping):
        raise ValueError(
            f"config file {str(path)!r}: the section {env_id!r} must be a mapping, got {section!r}"
        )
    return dict(section)


#: Constraints added after rider files were first written, with the value a file without them had.
#: (Their defaults: a file without them was trained without the torque-rate cost and the gain
#: schedule, its policy reading every observed command.)
LATER_CONSTRAINTS: Mapping[str, Any] = MappingProxyType(
    {key: OPTION_DEFAULTS[key] for key in ("torque_rate_cost", "gain_schedule", "policy_copy")}
)

#: Highest polynomial degree of ``options.gain_schedule`` (checked in configs and rider files).
MAX_GAIN_SCHEDULE = 4

# SPEED_INDEX (bikegym.conventions') is the speed's index in the observation, and so in the
# normalised policy inputs


def schedule_features(h: ArrayLike, degree: int) -> NDArray[np.float64]:
    """The inputs of a gain-scheduled linear policy: ``[h, s h, s^2 h, ..., s^degree h]``.

    ``h`` (n, d) are the normalised policy inputs and ``s = h[:, 7]`` the normalised speed, so a
    linear layer on these features is ``u = b + sum_i K_i(s) h_i`` with each gain ``K_i`` a
    polynomial of degree ``degree`` in the speed (option ``gain_schedule``; the speed's own
    column gives a torque offset polynomial in the speed). Shape (n, d (degree + 1)).
    """
    h = np.asarray(h, dtype=np.float64)
    s = h[:, SPEED_INDEX : SPEED_INDEX + 1]
    parts, p = [h], h
    for _ in range(int(degree)):
        p = p * s
        parts.append(p)
    return np.concatenate(parts, axis=1)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        return set(a) == set(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=0.0)
    return a == b


def check_constraints(stored: Mapping[str, Any], config: Mapping[str, Any], where: str, against: str) -> None:
    """Raise ``ValueError`` naming every constraint of ``stored`` that differs from ``config``'s.

    Parameters
    ----------
    stored : mapping
        a rider file's ``meta["constraints"]``
    config : mapping
        a training config as a plain dict
    where, against : str
        the file and the config, for the message
    """
    expected = constraints_of(config)
    # a file written before a constraint existed had its value
    stored = {**LATER_CONSTRAINTS, **_plain(dict(stored))}
    diff = [
        f"{k} = {stored.get(k)!r} (the config gives {expected[k]!r})"
        for k in expected
        if not _same(stored.get(k), expected[k])
    ]
    extra = sorted(set(stored) - set(expected))
    if diff or extra:
        what = "; ".join(diff + [f"unknown constraint {k!r}" for k in extra])
        raise ValueError(f"{where}: its constraints do not match {against}: {what}")


def sensing_arrays(constraints: Mapping[str, Any]) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """``(mask, quantum)`` of the observation, shape (8,) each: sensed components and resolutions (0: exact)."""
    sensed = list(constraints.get("sensed") or OBS_NAMES)
    coarse = dict(constraints.get("coarse") or {})
    unknown = [n for n in list(sensed) + list(coarse) if n not in OBS_NAMES]
    if unknown:
        raise ValueError(f"unknown observation names {unknown}: expected names from {list(OBS_NAMES)}")
    mask = np.array([n in sensed for n in OBS_NAMES])
    quantum = np.array([float(coarse.get(n, 0.0)) for n in OBS_NAMES])
    if not np.all(np.isfinite(quantum)) or np.any(quantum < 0):
        raise ValueError(f"coarse resolutions must be non-negative, got {coarse!r}")
    return mask, quantum


def sense(obs: ArrayLike, mask: NDArray[np.bool_], quantum: NDArray[np.float64]) -> NDArray[np.float64]:
    """The observation as sensed: unsensed components 0, coarse ones ``q round(x / q)`` (shape kept)."""
    o = np.asarray(obs, dtype=np.float64)
    coarse = quantum > 0
    if coarse.any():
        o = o.copy()
        o[..., coarse] = quantum[coarse] * np.round(o[..., coarse] / quantum[coarse])
    return np.where(mask, o, 0.0)


def is_identity(
    mask: Sequence[bool] | NDArray[np.bool_], quantum: Sequence[float] | NDArray[np.float64]
) -> bool:
    """Whether sensing leaves the observation unchanged."""
    return bool(np.all(mask)) and not bool(np.any(np.asarray(quantum) > 0))
