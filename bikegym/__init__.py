"""bikegym: the linear Whipple bicycle on a narrow treadmill, for studying how people balance bicycles.

Built on Schwab, de Lange, Happee & Moore (2013), "Rider control identification in bicycling
using lateral force perturbation tests". See ``docs/conventions.md`` for state order, units and
signs, and :mod:`bikegym.conventions` for the names and orders of every vector in code.
``STATE_NAMES`` is an alias of :data:`bikegym.conventions.BICYCLE_STATE_NAMES` (the linear
bicycle's state) and ``MODE_NAMES`` of :data:`bikegym.conventions.BICYCLE_MODE_NAMES`.
"""

from gymnasium.envs.registration import register as _register
from gymnasium.envs.registration import registry as _registry

from bikegym.bicycle import MODE_NAMES, STATE_NAMES, Bicycle, BicycleParameters, canonical_matrices
from bikegym.kinematics import augmented_state_space, heading_coefficient
from bikegym.linear import zoh
from bikegym.logs import RunLog

__version__ = "0.2.0"

# Gymnasium registration; the entry points are strings, so bikegym.envs is imported only by make.
if "bikegym/Treadmill-v0" not in _registry:
    _register(
        id="bikegym/Treadmill-v0",
        entry_point="bikegym.envs.treadmill:TreadmillEnv",
        vector_entry_point="bikegym.envs.vector:TreadmillVectorEnv",
        max_episode_steps=12000,  # 60 s at the default dt = 0.005 s
    )

__all__ = [
    "Bicycle",
    "BicycleParameters",
    "canonical_matrices",
    "augmented_state_space",
    "heading_coefficient",
    "zoh",
    "RunLog",
    "MODE_NAMES",
    "STATE_NAMES",
]
