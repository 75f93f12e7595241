"""Optuna search of the PPO rider's hyperparameters (thin CLI over :func:`riders.rl.tune.main`).

Examples
--------
::

    python train/tune.py --config train/ppo.yaml --trials 20 --storage runs/tune/study.log --out runs/tune \\
        -s total_timesteps=500000
    # a second worker, here or on another machine sharing the file system:
    python train/tune.py --config train/ppo.yaml --trials 20 --storage runs/tune/study.log --out runs/tune \\
        -s total_timesteps=500000 --seed 1

The search space is ``train/ppo_search.yaml`` (beside the config); see ``docs/ppo.md``.
"""

from __future__ import annotations

import sys

from riders.rl.tune import main

if __name__ == "__main__":
    sys.exit(main())
