#!/usr/bin/env python
"""Linear vs nonlinear bicycle after one seat-post pulse: a thin wrapper of :mod:`riders.cli.nonlinear` (installed as ``bikegym-nonlinear``)."""

import sys

from riders.cli.nonlinear import main

if __name__ == "__main__":
    sys.exit(main())
