#!/usr/bin/env python
"""Reproduce Schwab et al. (2013) and validate its method: a thin wrapper of :mod:`riders.cli.reproduce` (installed as ``bikegym-reproduce``)."""

import sys

from riders.cli.reproduce import main

if __name__ == "__main__":
    sys.exit(main())
