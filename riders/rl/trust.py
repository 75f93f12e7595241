"""The trust boundary of the learned rider's files: what loads without running code, what does not.

* The NumPy rider file ``rider.npz`` (:mod:`riders.ppo`) is the format to share: it is read with
  :func:`bikegym.files.read_npz`, which never unpickles (an object array is refused) and checks
  every field, so a rider file from anyone is safe to load with :meth:`riders.PPORider.load`.
* An SB3 run folder (``model.zip``, ``vecnormalize.pkl``) is **trusted-only**: Stable-Baselines3's
  ``PPO.load`` and ``VecNormalize.load`` unpickle them, and a crafted file runs any code it holds
  when it is loaded. Only :func:`riders.rl.export.export_run` and ``train/ppo.py --resume`` load
  them, for run folders you made yourself; each says so with an :class:`UnpicklingWarning`.
  (:mod:`riders.rl.zoo` exports a zoo run's model without unpickling.)
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterable

__all__ = ["UnpicklingWarning", "warn_unpickling"]


class UnpicklingWarning(UserWarning):
    """Files of an SB3 run folder are being unpickled: load only run folders you trust."""


def warn_unpickling(folder: str | os.PathLike, files: Iterable[str], stacklevel: int = 3) -> None:
    """Warn that ``files`` of the SB3 run ``folder`` are about to be unpickled (trusted folders only)."""
    names = ", ".join(files)
    warnings.warn(
        f"unpickling {names} of the SB3 run folder {os.fspath(folder)!r}: this runs any code a crafted "
        "file holds, so load only run folders you made yourself or trust; share riders as rider.npz "
        "(riders.PPORider.load), which loads without pickle",
        UnpicklingWarning,
        stacklevel=stacklevel,
    )
