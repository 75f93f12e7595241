"""bikegym.checks: one set of rules for user-given numbers, flags and bicycles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bikegym import Bicycle
from bikegym.bicycle import as_bicycle
from bikegym.checks import (
    NotANumberError,
    check_speed,
    flag,
    integer,
    non_negative_number,
    number_in_range,
    positive_number,
    real_number,
)


@pytest.mark.parametrize("value", [3, 3.5, np.float32(3.5), np.float64(-2.0), np.int64(4), np.array(2.5)])
def test_real_numbers_are_floats(value):
    x = real_number(value, "gain")
    assert type(x) is float and x == float(value)


@pytest.mark.parametrize(
    "value", [True, False, np.bool_(True), "4", b"4", 1 + 2j, None, [1.0], np.array([1.0]), object()]
)
def test_non_numbers_are_refused_as_type_and_value_errors(value):
    with pytest.raises(NotANumberError, match=r"speed must be a finite real number \[m/s\], got") as info:
        real_number(value, "speed", "m/s")
    assert isinstance(info.value, TypeError) and isinstance(info.value, ValueError)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, np.float64("nan")])
def test_non_finite_numbers_are_value_errors(value):
    with pytest.raises(ValueError, match="dt must be a finite real number") as info:
        real_number(value, "dt")
    assert not isinstance(info.value, TypeError)


def test_sign_and_range_checks_name_value_and_unit():
    assert positive_number(0.5, "dt", "s") == 0.5
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match=r"dt must be a positive finite number \[s\]"):
            positive_number(bad, "dt", "s")
    assert non_negative_number(0, "noise") == 0.0
    with pytest.raises(ValueError, match="non-negative"):
        non_negative_number(-1e-12, "noise")
    assert number_in_range(100, "vaf", "%", high=100) == 100.0
    with pytest.raises(ValueError, match=r"vaf must be between -inf and 100 \[%\], got 100.5"):
        number_in_range(100.5, "vaf", "%", high=100)
    with pytest.raises(ValueError, match="between 1 and 2"):
        positive_number(3.0, "x", minimum=1.0, maximum=2.0)
    with pytest.raises(ValueError, match="positive"):
        check_speed(-4.0)


def test_integers():
    assert integer(3, "taps") == 3 and integer(3.0, "taps") == 3 and integer(np.int32(3), "taps") == 3
    for bad in (True, "3", 3.5, math.inf):
        with pytest.raises(ValueError, match="taps must be an integer"):
            integer(bad, "taps")
    with pytest.raises(ValueError, match="at least 1"):
        integer(0, "taps", minimum=1)


def test_flags_are_bools_only():
    assert flag(True, "record") is True and flag(np.bool_(False), "record") is False
    for bad in ("no", "False", 0, 1, None):
        with pytest.raises(TypeError, match="record must be True or False"):
            flag(bad, "record")


def test_bicycle_arguments():
    assert as_bicycle(None).name == Bicycle.schwab2013().name
    assert as_bicycle("benchmark").name == "benchmark"
    bike = Bicycle.benchmark()
    assert as_bicycle(bike) is bike
    with pytest.raises(TypeError, match="bicycle must be a bikegym.Bicycle"):
        as_bicycle(42)
    with pytest.raises(ValueError, match="unknown bicycle"):
        as_bicycle("penny-farthing")
