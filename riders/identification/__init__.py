"""Rider identification from lateral-perturbation runs (Schwab et al. 2013, "System identification").

The six steps, each its own module and function of arrays and settings:

1. :mod:`.prepare` -- read a run (:func:`load_run`) and subtract means / force drift (:func:`prepare`)
2. :mod:`.fir` -- FIR models from the force to roll and steer (:func:`estimate_fir`)
3. :mod:`.fir`, :mod:`.filtering` -- FIR simulation, zero-phase smoothing, remnant (eq. 17)
4. :mod:`.graybox` -- the bicycle closed with the rider model, fitted to the FIR steer output
5. :mod:`.reduction`, :mod:`.metrics` -- VAF, covariance and backward reduction
6. :mod:`.delay` -- the rider's delay by profiling the fit (beyond the paper)

:func:`identify` runs them all (:mod:`.pipeline`); :func:`validate_runs` checks them on simulated
experiments with known riders (:mod:`.validation`); :mod:`.figures` draws Figs. 7, 8, 10 and 12.
See ``docs/identification.md``. Names are imported lazily.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "identify": "pipeline",
    "IdentificationSettings": "pipeline",
    "IdentificationResult": "pipeline",
    "FIRResult": "pipeline",
    "write_json": "pipeline",
    "Run": "prepare",
    "PreparedRun": "prepare",
    "load_run": "prepare",
    "run_from_arrays": "prepare",
    "as_run": "prepare",
    "prepare": "prepare",
    "FIRModel": "fir",
    "FIRProjector": "fir",
    "estimate_fir": "fir",
    "fir_simulate": "fir",
    "fir_remnant": "fir",
    "lowpass_zero_phase": "filtering",
    "vaf": "metrics",
    "parameter_covariance": "metrics",
    "normalised_variance": "metrics",
    "SampledLoop": "graybox",
    "GrayBoxProblem": "graybox",
    "GrayBoxFit": "graybox",
    "fit_graybox": "graybox",
    "ReductionPath": "reduction",
    "ReductionStep": "reduction",
    "backward_reduction": "reduction",
    "DelayProfile": "delay",
    "profile_delay": "delay",
    "remnant_torque": "remnant",
    "RemnantRider": "remnant",
    "ValidationCase": "validation",
    "ValidationReport": "validation",
    "paper_cases": "validation",
    "run_case": "validation",
    "validate_runs": "validation",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'riders.identification' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
