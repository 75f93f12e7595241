"""riders: rider models as policies for the bikegym treadmill, and the identification method.

Every rider answers Stable-Baselines3's ``predict(observation, state, episode_start,
deterministic)``; see :mod:`riders.base`. Names are imported lazily so that ``import riders``
stays light and the PPO rider needs torch only when it is used.
"""

from __future__ import annotations

import importlib
from typing import Any

# public name -> module that defines it
_LAZY = {
    "Rider": "riders.base",
    "rollout": "riders.base",
    "GAIN_NAMES": "riders.controller",
    "rider_state_space": "riders.controller",
    "neuromuscular_state_space": "riders.controller",
    "closed_loop": "riders.closed_loop",
    "closed_loop_eigenvalues": "riders.closed_loop",
    "IdentifiedRider": "riders.identified",
    "ScheduledRider": "riders.schedule",
    "LQRRider": "riders.lqr",
    "lqr_gains": "riders.lqr",
    "inverse_lqr": "riders.lqr",
    "PPORider": "riders.ppo",
    "paper": "riders.paper",
    "identification": "riders.identification",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'riders' has no attribute {name!r}")
    module = importlib.import_module(_LAZY[name])
    value = module if module.__name__.endswith("." + name) else getattr(module, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
