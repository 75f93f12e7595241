#!/usr/bin/env python
"""Optuna search of the PPO rider's config: a thin wrapper of :mod:`riders.cli.tune_ppo` (installed as ``bikegym-tune-ppo``)."""

import sys

from riders.cli.tune_ppo import main

if __name__ == "__main__":
    sys.exit(main())
