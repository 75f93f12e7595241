#!/usr/bin/env python
"""The paper's riders on the 1 m belt per Table 3 run: a thin wrapper of :mod:`riders.cli.belt` (installed as ``bikegym-belt``)."""

import sys

from riders.cli.belt import main

if __name__ == "__main__":
    sys.exit(main())
