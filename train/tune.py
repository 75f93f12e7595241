#!/usr/bin/env python
"""Optuna search of the PPO rider's config: a thin wrapper of :mod:`riders.rl.tune` (installed as ``bikegym-tune-ppo``)."""

import sys

from riders.rl.tune import main

if __name__ == "__main__":
    sys.exit(main())
