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

:func:`constraints_of` reduces a training config (as a plain dict, the rider file's
``meta["config"]``) to the constraints dict that the rider file stores as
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
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bikegym.conventions import OBS_NAMES, SPEED_INDEX, delay_steps

# OBS_NAMES (the env's observation names, in order) and delay_steps (a delay in whole control
# periods) are bikegym.conventions', re-exported here
__all__ = [
    "OBS_NAMES",
    "HUMAN_SENSED",
    "constraints_of",
    "check_constraints",
    "sensing_arrays",
    "sense",
    "delay_steps",
]

#: What a person senses: roll and steer angles and rates, heading, lateral position, speed
#: (the front contact's position ``y_Q`` is left out).
HUMAN_SENSED = tuple(name for name in OBS_NAMES if name != "y_Q")


def _plain(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return x


def constraints_of(config: Mapping[str, Any]) -> dict[str, Any]:
    """The constraints of a training config given as a plain dict (``config_to_dict``).

    Returns
    -------
    dict
        ``neuromuscular`` (``{"wc", "zeta"}`` or None), ``observe_lag``, ``delay`` [s],
        ``observe_delay``, ``sensed`` (names), ``coarse`` (name -> resolution),
        ``sensor_noise`` (8 standard deviations), ``max_torque`` [N m], ``torque_scale`` [N m],
        ``effort_reward`` (weight), ``lqr_cost`` (the section or None), ``torque_rate_cost``
        (weight), ``gain_schedule`` (degree or None), ``policy_copy``; JSON-able.
    """
    opt = dict(config.get("options") or {})
    env = dict(config.get("env") or {})
    kwargs = dict(env.get("kwargs") or {})
    nm = bool(opt.get("neuromuscular", False))
    noise = opt.get("sensor_noise", 0.0)
    noise = (
        [float(noise)] * len(OBS_NAMES) if not isinstance(noise, (list, tuple)) else [float(s) for s in noise]
    )
    if len(noise) == 1:
        noise = noise * len(OBS_NAMES)
    sensed = opt.get("sensed")
    return _plain(
        {
            "neuromuscular": {"wc": float(opt["wc"]), "zeta": float(opt["zeta"])} if nm else None,
            "observe_lag": bool(nm and opt.get("observe_lag", True)),
            "delay": float(opt.get("delay", 0.0)),
            "observe_delay": bool(float(opt.get("delay", 0.0)) > 0 and opt.get("observe_delay", True)),
            "sensed": list(OBS_NAMES if sensed is None else sensed),
            "coarse": {str(k): float(v) for k, v in sorted(dict(opt.get("coarse") or {}).items())},
            "sensor_noise": noise,
            "max_torque": float(kwargs.get("max_torque", 50.0)),
            "torque_scale": float(opt.get("torque_scale", 50.0)),
            "effort_reward": float(kwargs.get("effort_reward", 0.1)),
            "lqr_cost": opt.get("lqr_cost"),
            "torque_rate_cost": float(opt.get("torque_rate_cost", 0.0)),
            "gain_schedule": None if opt.get("gain_schedule") is None else int(opt["gain_schedule"]),
            "policy_copy": bool(opt.get("policy_copy", True)),
        }
    )


#: Constraints added after rider files were first written, with the value a file without them had.
LATER_CONSTRAINTS: dict[str, Any] = {"torque_rate_cost": 0.0, "gain_schedule": None, "policy_copy": True}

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
