"""Test-suite set-up: one BLAS thread per process (see :mod:`bikegym.threads`)."""

from bikegym.threads import single_threaded_blas

single_threaded_blas()
