#!/usr/bin/env python
"""The env's pulses beside run 105's: a thin wrapper of :mod:`riders.cli.pulses` (installed as ``bikegym-pulses``)."""

import sys

from riders.cli.pulses import main

if __name__ == "__main__":
    sys.exit(main())
