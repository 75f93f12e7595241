#!/usr/bin/env python
"""Validate the identification on simulated experiments with known riders: a thin wrapper of :mod:`riders.cli.validate` (installed as ``bikegym-validate``)."""

import sys

from riders.cli.validate import main

if __name__ == "__main__":
    sys.exit(main())
