#!/usr/bin/env python
"""Train a PPO rider on bikegym/Treadmill-v0: a thin wrapper of :mod:`riders.cli.train_ppo` (installed as ``bikegym-train-ppo``)."""

import sys

from riders.cli.train_ppo import main

if __name__ == "__main__":
    sys.exit(main())
