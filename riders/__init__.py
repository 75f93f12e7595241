"""riders: rider models as policies for the bikegym treadmill, and the identification method.

Every rider answers Stable-Baselines3's ``predict(observation, state, episode_start,
deterministic)``; see :mod:`riders.base`. Names are imported lazily so that ``import riders``
stays light and the PPO rider needs torch only when it is used.

``riders.paper`` and ``riders.identification`` are modules; every other public name is the
function, class or constant of the same name in the module listed in ``_LAZY`` (for example
``riders.closed_loop`` is the function :func:`riders.loop.closed_loop`). No public name is also
the name of a submodule, so importing a submodule never rebinds a public name.
"""

from __future__ import annotations

import importlib
from typing import Any

# public name -> module that defines it (the object is ``getattr(module, name)``)
_LAZY = {
    "Rider": "riders.base",
    "rollout": "riders.base",
    "GAIN_NAMES": "riders.controller",
    "rider_state_space": "riders.controller",
    "neuromuscular_state_space": "riders.controller",
    "closed_loop": "riders.loop",
    "closed_loop_eigenvalues": "riders.loop",
    "IdentifiedRider": "riders.identified",
    "ScheduledRider": "riders.schedule",
    "LQRRider": "riders.lqr",
    "lqr_gains": "riders.lqr",
    "inverse_lqr": "riders.lqr",
    "PPORider": "riders.ppo",
}
# public names that are submodules themselves
_MODULES = ("paper", "identification")

__all__ = sorted([*_LAZY, *_MODULES])


def __getattr__(name: str) -> Any:
    if name in _MODULES:
        value = importlib.import_module(f"riders.{name}")
    elif name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
    else:
        raise AttributeError(f"module 'riders' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
