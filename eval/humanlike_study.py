#!/usr/bin/env python
"""Measure trained PPO riders as models of a person: a thin wrapper of :mod:`riders.cli.humanlike_study` (installed as ``bikegym-humanlike-study``)."""

import sys

from riders.cli.humanlike_study import main

if __name__ == "__main__":
    sys.exit(main())
