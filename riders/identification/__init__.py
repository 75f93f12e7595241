"""Rider identification from lateral-perturbation runs (Schwab et al. 2013, "System identification").

The six steps, each its own module and function of arrays and settings:

1. :mod:`.prepare` -- read a run (:func:`load_run`) and subtract means / force drift (:func:`prepare`)
2. :mod:`.fir` -- FIR models from the force to roll and steer (:func:`estimate_fir`)
3. :mod:`.fir`, :mod:`.filtering` -- FIR simulation, zero-phase smoothing, remnant (eq. 17)
4. :mod:`.graybox` -- the bicycle closed with the rider model, fitted to the FIR steer output
5. :mod:`.reduction`, :mod:`.metrics` -- VAF, covariance and backward reduction
6. :mod:`.delay` -- the rider's delay by profiling the fit (beyond the paper)

:func:`identify` runs them all (:mod:`.pipeline`); :mod:`.plots` draws Figs. 7, 8, 10 and 12.
The method builds no rider of its own: its validation on simulated riders with known gains is a
study (:mod:`riders.studies.validation`). See ``docs/identification.md``.
"""

from riders.identification.delay import DelayProfile, profile_delay
from riders.identification.filtering import lowpass_zero_phase
from riders.identification.fir import FIRModel, FIRProjector, estimate_fir, fir_remnant, fir_simulate
from riders.identification.graybox import GrayBoxFit, GrayBoxProblem, SampledLoop, fit_graybox
from riders.identification.metrics import normalised_variance, parameter_covariance, vaf
from riders.identification.pipeline import (
    FIRResult,
    IdentificationResult,
    IdentificationSettings,
    identify,
    write_json,
)
from riders.identification.prepare import PreparedRun, Run, as_run, load_run, prepare, run_from_arrays
from riders.identification.reduction import ReductionPath, ReductionStep, backward_reduction

__all__ = [
    "Run",
    "PreparedRun",
    "load_run",
    "run_from_arrays",
    "as_run",
    "prepare",
    "FIRModel",
    "FIRProjector",
    "estimate_fir",
    "fir_simulate",
    "fir_remnant",
    "lowpass_zero_phase",
    "vaf",
    "parameter_covariance",
    "normalised_variance",
    "SampledLoop",
    "GrayBoxProblem",
    "GrayBoxFit",
    "fit_graybox",
    "ReductionPath",
    "ReductionStep",
    "backward_reduction",
    "DelayProfile",
    "profile_delay",
    "identify",
    "IdentificationSettings",
    "IdentificationResult",
    "FIRResult",
    "write_json",
]
