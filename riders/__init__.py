"""riders: rider models as policies for the bikegym treadmill, and the identification method.

Every rider answers Stable-Baselines3's ``predict(observation, state, episode_start,
deterministic)`` (:class:`Rider`); :func:`rollout` runs one in the single env and returns its
log, and :func:`evaluate_rider` scores batches of seeded episodes in the vector env. The
learned rider (:class:`PPORider`) rides with NumPy alone; training it needs the ``[rl]`` extra
(:mod:`riders.rl`).

The packages, each one layer, importing only the layers below it (``docs/architecture.md``):
:mod:`riders.cli` (commands) -> :mod:`riders.report` -> :mod:`riders.studies` ->
:mod:`riders.rl` (training) -> :mod:`riders.identification` and :mod:`riders.ppo` -> the rider
models (the modules of this package) -> :mod:`riders.experiments` (the case runner) -> :mod:`bikegym`.
"""

from bikegym.conventions import GAIN_NAMES
from riders import identification, paper
from riders.base import LinearRider, Rider, rollout
from riders.controller import neuromuscular_state_space, rider_state_space
from riders.evaluation import EvalResult, evaluate_episodes, evaluate_rider
from riders.identified import IdentifiedRider
from riders.loop import closed_loop, closed_loop_eigenvalues
from riders.lqr import LQRRider, inverse_lqr, lqr_gains
from riders.ppo import PPORider
from riders.schedule import ScheduledRider

__all__ = [
    "Rider",
    "LinearRider",
    "rollout",
    "EvalResult",
    "evaluate_rider",
    "evaluate_episodes",
    "GAIN_NAMES",
    "rider_state_space",
    "neuromuscular_state_space",
    "closed_loop",
    "closed_loop_eigenvalues",
    "IdentifiedRider",
    "ScheduledRider",
    "LQRRider",
    "lqr_gains",
    "inverse_lqr",
    "PPORider",
    "paper",
    "identification",
]
