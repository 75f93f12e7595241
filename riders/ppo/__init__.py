"""The learned (PPO) rider at ride time: NumPy only, no torch or Stable-Baselines3.

* :mod:`riders.ppo.rider` -- :class:`PPORider` and the pre-trained riders;
* :mod:`riders.ppo.rider_file` -- its rider file (``rider.npz``: the format, saving, loading and
  validation);
* :mod:`riders.ppo.constraints` -- what the rider senses, its delay, its gain schedule: the
  human constraints a rider file records and the training config sets, with their defaults, and
  the reading of a training config file's constraints.

Training (:mod:`riders.rl`, the ``[rl]`` extra) imports this package, never the reverse.
"""

from riders.ppo.constraints import (
    HUMAN_SENSED,
    check_constraints,
    constraints_of,
    delay_steps,
    sense,
    sensing_arrays,
)
from riders.ppo.rider import PRETRAINED_DIR, PRETRAINED_VARIANTS, PPORider
from riders.ppo.rider_file import FORMAT, FORMAT_VERSION, RIDER_FILE, load_rider_file, save_rider_file

__all__ = [
    "PPORider",
    "RIDER_FILE",
    "FORMAT",
    "FORMAT_VERSION",
    "PRETRAINED_DIR",
    "PRETRAINED_VARIANTS",
    "save_rider_file",
    "load_rider_file",
    "HUMAN_SENSED",
    "constraints_of",
    "check_constraints",
    "sensing_arrays",
    "sense",
    "delay_steps",
]
