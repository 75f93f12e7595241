"""The PPO rider's file, ``rider.npz``: its format, saving, loading and validation (NumPy only).

A trained run (``train/ppo.py``) exports its policy to a small NumPy file that holds everything
the rider (:class:`riders.ppo.PPORider`) needs and nothing Stable-Baselines3-specific:

=================  ==============================================================================
entry              what
=================  ==============================================================================
``meta``           JSON: format name and version (:data:`FORMAT`, :data:`FORMAT_VERSION`), the
                   training control period ``dt`` [s], ``torque_scale`` [N m], the activation, the
                   observation-normalisation settings, the neuromuscular-lag setting, the training
                   steps, the training config and its human constraints
                   (:mod:`riders.ppo.constraints`)
``obs_mean``       (8,) or (10,): offsets of the policy inputs (SB3 ``VecNormalize.obs_rms`` mean, or
                   the fixed ``normalize.obs_offset``); 10 with ``observe_lag``, plus one per
                   observed pending command with ``observe_delay``
``obs_var``        same shape: their variances (``obs_scale^2 - epsilon`` for fixed scales)
``w0, b0, ...``    weights (out, in) and biases of the policy MLP's hidden layers, then its output
                   layer (SB3 ``mlp_extractor.policy_net`` and ``action_net``)
``log_std``        (1,) log standard deviation of the Gaussian policy (for stochastic actions)
=================  ==============================================================================

The file is read without pickle (an object array is refused), and :func:`check_rider_file`
refuses a file whose entries are inconsistent, naming the file and the entry.

Bounds
------
A file from elsewhere declares sizes that the rider allocates (layers, a delay line) and
numbers it computes with; each is bounded before anything is allocated, far beyond any trained
rider: at most :data:`MAX_LAYERS` layers (the shipped riders have 3), a control period of
:data:`MIN_DT`-:data:`MAX_DT` s, a delay of at most :data:`MAX_DELAY` s and
:data:`MAX_DELAY_STEPS` control periods, a neuromuscular lag with ``wc`` at most
:data:`MAX_WC` rad/s and ``zeta`` at most :data:`MAX_ZETA`, weights, biases and input offsets
of magnitude below :data:`MAX_WEIGHT` (trained ones are below 10), ``|log_std|`` at most
:data:`MAX_LOG_STD`, input scales ``sqrt(obs_var + epsilon)`` of at least
:data:`MIN_INPUT_SCALE`, so that the policy's output stays finite; and a JSON ``meta`` nested
at most :data:`MAX_META_DEPTH` deep.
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

from bikegym.files import atomic_path, pop_json_entry, read_npz
from riders.base import OBS_DIM
from riders.ppo.constraints import MAX_GAIN_SCHEDULE, check_constraints, delay_steps, sensing_arrays

__all__ = [
    "RIDER_FILE",
    "FORMAT",
    "FORMAT_VERSION",
    "MAX_TORQUE_SCALE",
    "MAX_LAYERS",
    "MAX_DELAY",
    "MAX_DELAY_STEPS",
    "MAX_WEIGHT",
    "ACTIVATION_FUNCTIONS",
    "with_header",
    "check_rider_file",
    "save_rider_file",
    "load_rider_file",
]

#: Name of the rider file in a run folder.
RIDER_FILE = "rider.npz"
#: Format name in ``meta["format"]``.
FORMAT = "bikegym-ppo-rider"
#: Current format version.
FORMAT_VERSION = 1
#: Largest ``torque_scale`` [N m] a rider file may declare (a human steers with a few N m; the
#: env's default ``max_torque`` is 50 N m).
MAX_TORQUE_SCALE = 1000.0
#: Most layers of the policy MLP (hidden layers and the output layer).
MAX_LAYERS = 16
#: Range of the training control period ``dt`` [s].
MIN_DT, MAX_DT = 1e-3, 1.0
#: Longest rider delay [s] (constraint ``delay``) and most control periods of it.
MAX_DELAY, MAX_DELAY_STEPS = 1.0, 1000
#: Largest neuromuscular-lag frequency [rad/s] and damping ratio (the defaults: 13.6, 0.707).
MAX_WC, MAX_ZETA = 1e4, 100.0
#: Largest magnitude of a weight, a bias or an input offset (obs_mean).
MAX_WEIGHT = 1e6
#: Largest ``|log_std|`` (the stochastic action's standard deviation exp(log_std)).
MAX_LOG_STD = 20.0
#: Smallest input scale ``sqrt(obs_var + epsilon)`` (the inputs are divided by it).
MIN_INPUT_SCALE = 1e-6
#: Deepest nesting of the JSON ``meta``.
MAX_META_DEPTH = 32
#: Largest sensor-noise standard deviation or coarse resolution of the constraints.
MAX_SENSING = 1e6

#: The hidden layers' activations by their ``meta["activation"]`` name.
ACTIVATION_FUNCTIONS: Mapping[str, Callable[[NDArray[np.float64]], NDArray[np.float64]]] = {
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


def with_header(meta: Mapping[str, Any]) -> dict[str, Any]:
    """``meta`` with the format name and version first (a value ``meta`` gives itself is kept)."""
    return {"format": FORMAT, "version": FORMAT_VERSION, **dict(meta)}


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
        ``activation``, ``n_layers``, ``clip_obs``, ``epsilon``, ``neuromuscular``); the format
        name and version are added
    arrays : mapping
        ``obs_mean``, ``obs_var``, ``w0, b0, ..., w{n-1}, b{n-1}``, ``log_std``

    Raises
    ------
    ValueError
        if ``meta`` and ``arrays`` do not make a valid rider file (:func:`check_rider_file`);
        nothing is written then.
    """
    meta = with_header(meta)
    out = {k: np.asarray(v) for k, v in arrays.items()}
    out["meta"] = np.array(json.dumps(meta, sort_keys=True))
    check_rider_file(meta, out, str(path))
    path = Path(path)
    _atomic_save_npz(path, out)
    return path


def _is_number(value: Any) -> bool:
    """A finite real number (not a bool; an int beyond the floats, 10**400, is not finite)."""
    if not isinstance(value, int | float) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _depth(value: Any, limit: int) -> int:
    """The nesting depth of a JSON value, counted up to ``limit + 1`` (no recursion)."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if depth > limit:
            return depth
        deepest = max(deepest, depth)
        if isinstance(item, Mapping):
            stack.extend((v, depth + 1) for v in item.values())
        elif isinstance(item, list | tuple):
            stack.extend((v, depth + 1) for v in item)
    return deepest


def check_rider_file(meta: Mapping[str, Any], arrays: Mapping[str, NDArray], where: str) -> None:
    """Check a rider file's ``meta`` and arrays (module docstring).

    Parameters
    ----------
    meta : mapping
        the file's metadata, with its format name and version
    arrays : mapping
        the file's arrays (NumPy arrays)
    where : str
        the file (or the call) to name in the message

    Raises
    ------
    ValueError
        naming ``where`` and the first entry that is missing, of the wrong type or shape, or
        inconsistent with another (e.g. stored constraints that differ from the file's own
        training config).
    """

    def bad(msg: str) -> ValueError:
        return ValueError(f"{where} is not a valid PPO rider file: {msg}")

    def shown(value: Any) -> str:
        text = repr(value)
        return text if len(text) <= 80 else f"{text[:60]}... ({type(value).__name__})"

    def number(key: str, ok: Any, expected: str) -> float:
        value = meta[key]
        if not _is_number(value) or not ok(value):
            raise bad(f"meta {key!r} must be {expected}, got {shown(value)}")
        return float(value)

    if _depth(meta, MAX_META_DEPTH) > MAX_META_DEPTH:
        raise bad(f"meta is nested more than {MAX_META_DEPTH} levels deep")
    if meta.get("format") != FORMAT:
        raise bad(f"meta format is {meta.get('format')!r}, expected {FORMAT!r}")
    if meta.get("version") != FORMAT_VERSION or isinstance(meta.get("version"), bool):
        raise bad(f"format version {meta.get('version')!r} is not supported (expected {FORMAT_VERSION})")
    missing = [k for k in _REQUIRED_META if k not in meta]
    if missing:
        raise bad(f"meta lacks {missing}")
    activation = meta["activation"]
    if not isinstance(activation, str) or activation not in ACTIVATION_FUNCTIONS:
        raise bad(f"meta 'activation' {activation!r} is not one of {sorted(ACTIVATION_FUNCTIONS)}")
    n = meta["n_layers"]
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise bad(f"meta 'n_layers' must be a positive integer, got {shown(n)}")
    if n > MAX_LAYERS:
        raise bad(f"meta 'n_layers' must be at most {MAX_LAYERS} (layers of the policy MLP), got {shown(n)}")
    dt = number("dt", lambda x: x > 0, "a positive control period [s]")
    if not MIN_DT <= dt <= MAX_DT:
        raise bad(f"meta 'dt' must be a control period of {MIN_DT:g}-{MAX_DT:g} s, got {shown(meta['dt'])}")
    number("torque_scale", lambda x: 0 < x <= MAX_TORQUE_SCALE, f"a torque in (0, {MAX_TORQUE_SCALE:g}] N m")
    number("clip_obs", lambda x: x > 0, "a positive bound of the normalised inputs")
    number("epsilon", lambda x: x >= 0, "a non-negative variance offset")
    nm = meta["neuromuscular"]
    if nm is not None:
        if not isinstance(nm, Mapping) or not {"wc", "zeta"} <= set(nm):
            raise bad(f"meta 'neuromuscular' must be null or {{'wc': ..., 'zeta': ...}}, got {nm!r}")
        for key, unit, top in (
            ("wc", "a positive frequency [rad/s]", MAX_WC),
            ("zeta", "a positive damping ratio", MAX_ZETA),
        ):
            value = nm[key]
            if not _is_number(value) or value <= 0:
                raise bad(f"meta 'neuromuscular' {key!r} must be {unit}, got {shown(value)}")
            if value > top:
                raise bad(
                    f"meta 'neuromuscular' {key!r} must be {unit} of at most {top:g}, got {shown(value)}"
                )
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
    config = meta.get("config")
    if config is not None and not isinstance(config, dict):
        raise bad(f"meta config must be a JSON object (the training config), got {shown(config)}")
    if constraints is not None:
        if not isinstance(constraints, dict):
            raise bad("meta constraints must be a JSON object")
        if isinstance(config, dict):
            for section in ("env", "options", "normalize", "ppo"):
                value = config.get(section)
                if value is not None and not isinstance(value, dict):
                    raise bad(f"meta config {section!r} must be a JSON object, got {shown(value)}")
            try:
                check_constraints(
                    constraints,
                    config,
                    f"{where} is not a valid PPO rider file",
                    "its own training config",
                )
            except (TypeError, AttributeError, KeyError, OverflowError, ValueError) as exc:
                if isinstance(exc, ValueError) and str(exc).startswith(where):
                    raise  # the constraints differ from the config's: check_constraints's own message
                raise bad(
                    f"meta config cannot be read as a training config ({type(exc).__name__}: {exc})"
                ) from None
        nm = constraints.get("neuromuscular")
        if bool(nm) != bool(meta["neuromuscular"]) or bool(constraints.get("observe_lag")) != observe_lag:
            raise bad("meta constraints disagree with meta neuromuscular / observe_lag")
        delay = constraints.get("delay", 0.0)
        if not _is_number(delay) or not 0 <= delay <= MAX_DELAY:
            raise bad(f"meta constraints delay must be a delay of 0-{MAX_DELAY:g} s, got {shown(delay)}")
        for key in ("sensor_noise", "coarse"):
            value = constraints.get(key)
            values = list(value.values()) if isinstance(value, dict) else value
            if values is not None and (
                not isinstance(values, list)
                or not all(_is_number(x) and 0 <= x <= MAX_SENSING for x in values)
            ):
                raise bad(
                    f"meta constraints {key} must hold numbers in [0, {MAX_SENSING:g}], got {shown(value)}"
                )
        try:
            sensing_arrays(constraints)
            nd = delay_steps(float(delay), dt)
        except (TypeError, ValueError) as exc:
            raise bad(f"meta constraints: {exc}") from None
        if nd > MAX_DELAY_STEPS:
            raise bad(
                f"meta constraints delay {delay!r} s is {nd} control periods of {dt:g} s, more than "
                f"{MAX_DELAY_STEPS}"
            )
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
        mt: Any = constraints.get("max_torque")
        if not (_is_number(mt) and mt > 0):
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
    for k in names:
        if k in ("obs_var", "log_std"):
            continue
        top = float(np.max(np.abs(arrays[k]), initial=0.0))
        if not top < MAX_WEIGHT:
            raise bad(
                f"array {k!r} holds a value of magnitude {top:.3g}, not below {MAX_WEIGHT:g} (trained ones are below 10)"
            )
    if not np.all(np.abs(arrays["log_std"]) <= MAX_LOG_STD):
        raise bad(f"array 'log_std' must be within +-{MAX_LOG_STD:g}, got {arrays['log_std'].tolist()}")
    if not np.all(arrays["obs_var"] >= 0):
        raise bad("array 'obs_var' holds negative values")
    if not np.all(arrays["obs_var"] + meta["epsilon"] > 0):
        raise bad("obs_var + epsilon must be positive (it divides the inputs)")
    if not np.all(np.sqrt(arrays["obs_var"].astype(np.float64) + meta["epsilon"]) >= MIN_INPUT_SCALE):
        raise bad(
            f"the input scales sqrt(obs_var + epsilon) must be at least {MIN_INPUT_SCALE:g} (they divide the inputs)"
        )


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
    check_rider_file(meta, arrays, repr(str(path)))
    return meta, arrays
