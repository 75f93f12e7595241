#!/usr/bin/env python
"""Compare every rider on the same seeded perturbation schedules: a thin wrapper of :mod:`riders.cli.compare` (installed as ``bikegym-compare``)."""

import sys

from riders.cli.compare import main

if __name__ == "__main__":
    sys.exit(main())
