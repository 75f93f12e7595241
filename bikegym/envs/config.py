"""Settings of the treadmill experiment, validated once, and the random draws at each reset.

Both :class:`~bikegym.envs.treadmill.TreadmillEnv` and
:class:`~bikegym.envs.vector.TreadmillVectorEnv` take the same keyword arguments, build a
:class:`TreadmillConfig` from them, and start every (sub-)episode with :func:`draw_episode`
on that (sub-)env's generator, so a sub-env and a single env seeded alike draw the same numbers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..bicycle import Bicycle
from .dynamics import PHYSICS_DT
from .perturbations import PulseDistribution, PulseTrack, validate_pulses
from .rewards import DEFAULT_WEIGHTS, REWARD_TERMS

__all__ = [
    "OBS_NAMES",
    "OBS_UNITS",
    "TreadmillConfig",
    "EpisodeStart",
    "draw_episode",
    "check_speed",
    "check_options",
    "reset_pulses",
    "noise_chunk",
    "max_episode_steps",
    "NOISE_CHUNK",
]

#: Order of the observation vector.
OBS_NAMES = ("phi", "delta", "phi_dot", "delta_dot", "psi", "y_P", "y_Q", "v")
#: Unit of each observation component.
OBS_UNITS = ("rad", "rad", "rad/s", "rad/s", "rad", "m", "m", "m/s")
#: Rows of standard normals drawn at a time for the sensor noise (both envs draw alike).
NOISE_CHUNK = 128
#: Keys accepted in ``reset(options=...)`` (``reset_mask`` is Gymnasium's vector-env key).
RESET_OPTIONS = ("speed", "pulses", "reset_mask")


def max_episode_steps(dt: float, duration: float = 60.0) -> int:
    """Steps of ``dt`` [s] in an episode of ``duration`` [s]: pass it to ``gym.make`` with ``dt``.

    >>> max_episode_steps(0.02)
    3000
    """
    if not (math.isfinite(dt) and dt > 0 and math.isfinite(duration) and duration > 0):
        raise ValueError(f"dt and duration must be positive [s], got dt={dt!r}, duration={duration!r}")
    return int(round(duration / dt))


def check_speed(speed: object, name: str = "speed") -> float:
    """A forward speed [m/s] as a positive finite float, else ``ValueError``."""
    try:
        v = float(speed)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number of m/s, got {speed!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive finite forward speed [m/s], got {speed!r}")
    return v


def _positive(name: str, value: object, unit: str, allow_zero: bool = False) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number [{unit}], got {value!r}") from None
    if not math.isfinite(x) or x < 0 or (x == 0 and not allow_zero):
        expected = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{name} must be {expected} and finite [{unit}], got {value!r}")
    return x


def _speed_range(speed: object) -> tuple[float, float]:
    if isinstance(speed, Sequence | np.ndarray) and not isinstance(speed, str) and np.ndim(speed) > 0:
        if len(speed) != 2:
            raise ValueError(f"speed must be a number or a range (low, high) [m/s], got {speed!r}")
        lo, hi = check_speed(speed[0], "speed low"), check_speed(speed[1], "speed high")
        if hi < lo:
            raise ValueError(f"speed range must have low <= high, got {speed!r}")
        return lo, hi
    v = check_speed(speed)
    return v, v


def _pulse_setting(pulses: object) -> PulseDistribution | NDArray | None:
    if pulses is None:
        return None
    if isinstance(pulses, str):
        if pulses != "random":
            raise ValueError(
                f"pulses must be 'random', None or a list of (start_s, duration_s, peak_N), got {pulses!r}"
            )
        return None  # replaced by the distribution in TreadmillConfig
    return validate_pulses(pulses)


@dataclass(frozen=True, eq=False)
class TreadmillConfig:
    """The validated settings of a treadmill env (see :class:`~bikegym.envs.TreadmillEnv`)."""

    bicycle: Bicycle
    speed_range: tuple[float, float]  # [m/s]; low == high for a fixed speed
    dt: float  # control period [s]
    n_sub: int  # physics steps per control step
    belt_width: float  # [m]
    max_torque: float  # [N m]
    max_roll: float  # [rad]
    terminate_off_belt: bool
    pulses: PulseDistribution | NDArray | None  # random, fixed schedule, or none
    initial_noise: float  # [rad, rad/s]
    obs_noise: NDArray  # shape (8,), standard deviations in the units of OBS_UNITS
    weights: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_WEIGHTS))
    physics_dt: float = PHYSICS_DT

    @classmethod
    def from_kwargs(
        cls,
        bicycle: Bicycle | str | None = None,
        speed: float | tuple[float, float] = 4.3,
        dt: float = PHYSICS_DT,
        belt_width: float = 1.0,
        max_torque: float = 50.0,
        max_roll: float = math.radians(45.0),
        terminate_off_belt: bool = True,
        pulses: str | Sequence | None = "random",
        pulse_peak: tuple[float, float] = (150.0, 280.0),
        pulse_duration: tuple[float, float] = (0.15, 0.25),
        pulse_interval: tuple[float, float] = (5.0, 10.0),
        initial_noise: float = 0.0,
        obs_noise: float | Sequence[float] = 0.0,
        alive_reward: float = DEFAULT_WEIGHTS["alive_reward"],
        lateral_reward: float = DEFAULT_WEIGHTS["lateral_reward"],
        heading_reward: float = DEFAULT_WEIGHTS["heading_reward"],
        effort_reward: float = DEFAULT_WEIGHTS["effort_reward"],
    ) -> TreadmillConfig:
        """Validate the env's keyword arguments; every bad value raises ``ValueError`` naming it."""
        if bicycle is None:
            bicycle = Bicycle.schwab2013()
        elif isinstance(bicycle, str):
            bicycle = Bicycle.from_name(bicycle)
        elif not isinstance(bicycle, Bicycle):
            raise TypeError(
                f"bicycle must be a bikegym.Bicycle or a bicycle name, got {type(bicycle).__name__}"
            )
        dt = _positive("dt", dt, "s")
        n_sub = int(round(dt / PHYSICS_DT))
        if n_sub < 1 or abs(n_sub * PHYSICS_DT - dt) > 1e-9 * dt:
            raise ValueError(
                f"dt must be a positive integer multiple of the physics step {PHYSICS_DT} s, got {dt!r} s"
            )
        dt = n_sub * PHYSICS_DT
        max_roll = _positive("max_roll", max_roll, "rad")
        if max_roll > math.pi / 2:
            raise ValueError(f"max_roll must be at most pi/2 rad, got {max_roll!r}")
        if not isinstance(terminate_off_belt, bool | np.bool_):
            raise TypeError(f"terminate_off_belt must be a bool, got {terminate_off_belt!r}")
        setting = _pulse_setting(pulses)
        if isinstance(pulses, str):
            setting = PulseDistribution(peak=pulse_peak, duration=pulse_duration, interval=pulse_interval)
            if setting.duration[0] < PHYSICS_DT:
                raise ValueError(
                    f"pulse duration low must be at least the physics step {PHYSICS_DT} s, got {pulse_duration!r}"
                )
        try:
            noise = np.asarray(obs_noise, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"obs_noise must be a number or {len(OBS_NAMES)} numbers, got {obs_noise!r}"
            ) from None
        if noise.ndim == 0:
            noise = np.full(len(OBS_NAMES), float(noise))
        if noise.shape != (len(OBS_NAMES),) or not np.all(np.isfinite(noise)) or np.any(noise < 0):
            raise ValueError(
                f"obs_noise must be a non-negative standard deviation or {len(OBS_NAMES)} of them "
                f"(one per observation {OBS_NAMES}), got {obs_noise!r}"
            )
        noise = np.array(noise)
        noise.setflags(write=False)
        weights = {}
        for name, value in zip(
            REWARD_TERMS, (alive_reward, lateral_reward, heading_reward, effort_reward), strict=True
        ):
            try:
                weights[name] = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be a number, got {value!r}") from None
            if not math.isfinite(weights[name]):
                raise ValueError(f"{name} must be finite, got {value!r}")
        return cls(
            bicycle=bicycle,
            speed_range=_speed_range(speed),
            dt=dt,
            n_sub=n_sub,
            belt_width=_positive("belt_width", belt_width, "m"),
            max_torque=_positive("max_torque", max_torque, "N m"),
            max_roll=max_roll,
            terminate_off_belt=bool(terminate_off_belt),
            pulses=setting,
            initial_noise=_positive("initial_noise", initial_noise, "rad, rad/s", allow_zero=True),
            obs_noise=noise,
            weights=weights,
        )

    @property
    def noisy(self) -> bool:
        """Whether the observation carries sensor noise."""
        return bool(np.any(self.obs_noise > 0))


class EpisodeStart(NamedTuple):
    """What :func:`draw_episode` draws for one (sub-)episode."""

    speed: float  # [m/s]
    x0: tuple[float, ...]  # initial augmented state
    noise_seed: int  # seeds the episode's sensor-noise generator
    track: PulseTrack | None  # its pulses (None if not asked for)


def check_options(options: Mapping[str, Any] | None) -> Mapping[str, Any]:
    """``options`` of ``reset`` with unknown keys rejected."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(f"options must be a dict, got {type(options).__name__}")
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}: expected some of {list(RESET_OPTIONS[:2])}")
    return options


def draw_episode(
    rng: np.random.Generator,
    config: TreadmillConfig,
    speed: float | None = None,
    pulses: NDArray | None | str = "config",
    track: bool = True,
) -> EpisodeStart:
    """Draw the start of an episode from ``rng`` in a fixed order.

    1. the speed, uniform on ``config.speed_range``: ``low + (high - low) * rng.random()``
       (no draw if fixed or given as ``speed``);
    2. if ``config.initial_noise > 0``: ``phi, delta, phi_dot, delta_dot`` uniform on
       ``[-initial_noise, initial_noise]`` (``psi = y_P = 0``);
    3. one 64-bit integer (``rng.bit_generator.random_raw()``) seeding the episode's
       sensor-noise generator (always drawn, so that noise settings do not change the rest);
    Random pulses are drawn later, as the episode reaches them (:class:`~.perturbations.PulseTrack`).

    Parameters
    ----------
    rng : numpy.random.Generator
    config : TreadmillConfig
    speed : float, optional
        a validated speed [m/s] from ``options``
    pulses : ndarray (P, 3) or None, optional
        a validated schedule from ``options`` (``None`` for no pulses); default the config's
    track : bool
        make the episode's :class:`~.perturbations.PulseTrack` (it draws nothing when made, so
        an env may leave it out and make it when the episode first needs it)
    """
    if speed is None:
        lo, hi = config.speed_range
        speed = lo if lo == hi else lo + (hi - lo) * rng.random()
    if config.initial_noise > 0:
        a = config.initial_noise
        x0 = tuple(float(u) for u in rng.uniform(-a, a, size=4)) + (0.0, 0.0)
    else:
        x0 = (0.0,) * 6
    noise_seed = int(rng.bit_generator.random_raw())
    if not track:
        return EpisodeStart(speed, x0, noise_seed, None)
    source = config.pulses if isinstance(pulses, str) else pulses
    if source is None:
        source = np.zeros((0, 3))
    return EpisodeStart(speed, x0, noise_seed, PulseTrack(source, config.physics_dt))


def reset_pulses(options: Mapping[str, Any]) -> NDArray | str:
    """The validated pulse schedule from reset ``options``, or ``"config"`` when not given.

    ``options["pulses"]`` is a list of ``(start_s, duration_s, peak_N)``; ``[]`` or ``None``
    means no perturbation in this episode.
    """
    if "pulses" not in options:
        return "config"
    if options["pulses"] is None:
        return np.zeros((0, 3))
    return validate_pulses(options["pulses"])


def noise_chunk(rng: np.random.Generator) -> NDArray:
    """The next :data:`NOISE_CHUNK` rows of standard normal sensor noise, shape (NOISE_CHUNK, 8)."""
    return rng.standard_normal((NOISE_CHUNK, len(OBS_NAMES)))
