"""BLAS threading for small-matrix work.

Everything in bikegym and riders works on matrices of size 2 to ~20, where a multi-threaded BLAS
only adds synchronisation; with several processes on a small machine (the report's workers, a
vector-env benchmark beside a training run, pytest-xdist) its spinning threads oversubscribe the
cores and slow small solves by 10x (measured: one inverse LQR took 18 s with 2 OpenBLAS threads
per process under load, 1.9 s with one). The entry points in ``eval/``, ``train/`` and
``benchmarks/`` and the test suite therefore call :func:`single_threaded_blas` once at start;
importing the library changes nothing.
"""

from __future__ import annotations

__all__ = ["single_threaded_blas"]

_LIMITER = None


def single_threaded_blas() -> None:
    """Limit the BLAS/OpenMP thread pools of this process to one thread (idempotent)."""
    global _LIMITER
    if _LIMITER is None:
        from threadpoolctl import threadpool_limits

        _LIMITER = threadpool_limits(limits=1)
