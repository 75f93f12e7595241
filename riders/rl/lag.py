"""Moved: the neuromuscular lag is :mod:`riders.neuromuscular` (one block for every rider).

These names stay importable from here for code written against the former location.
"""

from riders.neuromuscular import NeuromuscularLag, lag_matrices

__all__ = ["lag_matrices", "NeuromuscularLag"]
