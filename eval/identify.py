#!/usr/bin/env python
"""Identify the rider of one perturbation run: a thin wrapper of :mod:`riders.cli.identify` (installed as ``bikegym-identify``)."""

import sys

from riders.cli.identify import main

if __name__ == "__main__":
    sys.exit(main())
