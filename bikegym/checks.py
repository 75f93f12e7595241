"""Checks of user-given arguments, shared by bikegym and riders: one wording, one set of rules.

Every check names the argument, the unit and what was expected, and shows the value it got::

    >>> real_number(4.25, "speed", "m/s")
    4.25
    >>> positive_number(-1.0, "speed", "m/s")
    Traceback (most recent call last):
    ...
    ValueError: speed must be a positive finite number [m/s], got -1.0

Rules
-----
* A number is a real number: a Python ``int`` or ``float``, a NumPy integer or floating scalar,
  or a 0-d array of one. ``bool`` (and ``numpy.bool_``) is *not* a number, nor is a string
  (``"4"``), a complex number or ``None``; those raise :class:`NotANumberError` (a
  ``TypeError`` that is also a ``ValueError``, so callers that treat every bad argument as a
  ``ValueError`` keep working). NaN and infinities raise ``ValueError``.
* A flag is a bool (``True``, ``False``, ``numpy.bool_``); ``"no"``, ``0`` or ``1`` are not
  flags (:func:`flag`).
* A bicycle argument is a :class:`~bikegym.bicycle.Bicycle`, a name (``"schwab2013"``,
  ``"benchmark"``) or ``None`` for the paper's bicycle (:func:`bikegym.bicycle.as_bicycle`).
* A speed is a positive finite number [m/s] (:func:`check_speed`); where asked for, at most
  a maximum, and outside :data:`bikegym.conventions.MODEL_SPEED_RANGE` (the speeds the model
  and the riders are meant for) accepted with a :class:`SpeedRangeWarning`.
"""

from __future__ import annotations

import math
import numbers
import warnings

import numpy as np

from bikegym.conventions import MODEL_SPEED_RANGE, SCHEDULE_SPEED_RANGE

__all__ = [
    "NotANumberError",
    "real_number",
    "positive_number",
    "non_negative_number",
    "number_in_range",
    "integer",
    "flag",
    "check_speed",
    "SpeedRangeWarning",
    "warn_speed_range",
]


class NotANumberError(TypeError, ValueError):
    """An argument that should be a real number is of another kind (a bool, a string, complex...).

    Both a ``TypeError`` (it is the value's type that is wrong) and a ``ValueError`` (what the
    env and the identification raise for every bad argument).
    """


def _units(unit: str | None) -> str:
    return f" [{unit}]" if unit else ""


def _finite(value: object, name: str, unit: str | None, expected: str) -> float:
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        kind = "a bool" if isinstance(value, bool | np.bool_) else type(value).__name__
        raise NotANumberError(f"{name} must be {expected}{_units(unit)}, got {value!r} ({kind})")
    try:
        x = float(value)
    except OverflowError:  # an int beyond the floats, 10**400
        x = math.inf
    if not math.isfinite(x):
        raise ValueError(f"{name} must be {expected}{_units(unit)}, got {_short(value)}")
    return x


def _short(value: object) -> str:
    """``repr(value)``, with an int of more than 30 digits shortened (10**400 has 401)."""
    text = repr(value)
    return text if len(text) <= 40 or not isinstance(value, int) else f"an integer of {len(text)} digits"


def real_number(value: object, name: str, unit: str | None = None) -> float:
    """``value`` as a finite float, else an error naming ``name`` and its ``unit``.

    Raises
    ------
    NotANumberError
        if ``value`` is not a real number (bools and strings are not numbers)
    ValueError
        if it is NaN or infinite
    """
    return _finite(value, name, unit, "a finite real number")


def positive_number(
    value: object,
    name: str,
    unit: str | None = None,
    minimum: float | None = None,
    maximum: float | None = None,
) -> float:
    """``value`` as a positive finite float, optionally ``minimum <= value <= maximum``.

    ``minimum`` guards against values that are positive but so small that what is derived from
    them overflows (e.g. ``1 / belt_width^2``); the message says the bound.
    """
    expected = "a positive finite number"
    x = _finite(value, name, unit, expected)
    if not x > 0:
        raise ValueError(f"{name} must be {expected}{_units(unit)}, got {value!r}")
    return number_in_range(x, name, unit, minimum, maximum) if (minimum, maximum) != (None, None) else x


def non_negative_number(value: object, name: str, unit: str | None = None) -> float:
    """``value`` as a finite float ``>= 0``."""
    expected = "a non-negative finite number"
    x = _finite(value, name, unit, expected)
    if not x >= 0:
        raise ValueError(f"{name} must be {expected}{_units(unit)}, got {value!r}")
    return x


def number_in_range(
    value: object,
    name: str,
    unit: str | None = None,
    low: float | None = None,
    high: float | None = None,
) -> float:
    """``value`` as a finite float with ``low <= value <= high`` (``None``: no bound on that side)."""
    x = real_number(value, name, unit)
    if (low is not None and x < low) or (high is not None and x > high):
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        raise ValueError(f"{name} must be between {lo} and {hi}{_units(unit)}, got {value!r}")
    return x


def integer(value: object, name: str, minimum: int | None = None) -> int:
    """``value`` as an ``int`` (a whole float such as ``3.0`` is accepted), at least ``minimum``.

    Bools and strings are refused (:class:`NotANumberError`).
    """
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        kind = "a bool" if isinstance(value, bool | np.bool_) else type(value).__name__
        raise NotANumberError(f"{name} must be an integer, got {value!r} ({kind})")
    if isinstance(value, numbers.Integral):
        n = int(value)
    else:
        x = float(value)
        if not (math.isfinite(x) and x == int(x)):
            raise ValueError(f"{name} must be an integer, got {value!r}")
        n = int(x)
    if minimum is not None and n < minimum:
        raise ValueError(f"{name} must be an integer of at least {minimum}, got {value!r}")
    return n


def flag(value: object, name: str) -> bool:
    """``value`` as a bool; only ``True``/``False`` (or ``numpy.bool_``) are flags.

    ``"no"``, ``"False"``, ``0`` and ``1`` are refused rather than guessed at.
    """
    if isinstance(value, bool | np.bool_):
        return bool(value)
    raise TypeError(f"{name} must be True or False, got {value!r} ({type(value).__name__})")


class SpeedRangeWarning(UserWarning):
    """A speed outside :data:`~bikegym.conventions.MODEL_SPEED_RANGE`, the range the model and the riders are meant for."""


def warn_speed_range(subject: str, stacklevel: int = 2) -> None:
    """Issue the :class:`SpeedRangeWarning` ``"<subject> outside 0.5-10 m/s, the range ..."``.

    ``stacklevel`` as :func:`warnings.warn`'s, counted from the caller of this function.
    """
    lo, hi = MODEL_SPEED_RANGE
    warnings.warn(
        f"{subject} outside {lo:g}-{hi:g} m/s, the range the bicycle model and the riders are meant "
        f"for (the paper's runs are {SCHEDULE_SPEED_RANGE[0]:g}-{SCHEDULE_SPEED_RANGE[1]:g} m/s)",
        SpeedRangeWarning,
        stacklevel=stacklevel + 1,
    )


def check_speed(
    speed: object, name: str = "speed", maximum: float | None = None, warn: bool = False
) -> float:
    """A forward speed [m/s] as a positive finite float, else an error naming ``name``.

    Parameters
    ----------
    speed : object
        the value to check
    name : str
        the argument's name, for the messages
    maximum : float, optional
        largest speed accepted [m/s] (the envs: :data:`~bikegym.conventions.MAX_SPEED`)
    warn : bool
        issue a :class:`SpeedRangeWarning` (pointing at the caller's caller) if the speed is
        outside :data:`~bikegym.conventions.MODEL_SPEED_RANGE`

    Raises
    ------
    ValueError
        if ``speed`` is not a positive finite number, or above ``maximum``
    """
    v = positive_number(speed, name, "m/s")
    lo, hi = MODEL_SPEED_RANGE
    if maximum is not None and v > maximum:
        raise ValueError(
            f"{name} must be at most {maximum:g} m/s (the linear model is meant for {lo:g}-{hi:g} m/s), got {speed!r}"
        )
    if warn and not lo <= v <= hi:
        warn_speed_range(f"{name} = {v:g} m/s is", stacklevel=3)
    return v
