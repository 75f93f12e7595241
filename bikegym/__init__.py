"""bikegym: the linear Whipple bicycle on a narrow treadmill, for studying how people balance bicycles.

Built on Schwab, de Lange, Happee & Moore (2013), "Rider control identification in bicycling
using lateral force perturbation tests". See ``docs/conventions.md`` for state order, units and
signs.
"""

from .bicycle import MODE_NAMES, STATE_NAMES, Bicycle, BicycleParameters, canonical_matrices
from .kinematics import augmented_state_space, heading_coefficient
from .linear import zoh

__version__ = "0.1.0"

__all__ = [
    "Bicycle",
    "BicycleParameters",
    "canonical_matrices",
    "augmented_state_space",
    "heading_coefficient",
    "zoh",
    "MODE_NAMES",
    "STATE_NAMES",
]
