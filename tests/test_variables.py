"""The one rule set for FMI variable names and values (softfmu/variables.py)."""

from __future__ import annotations

import pytest

from softfmu import SSPError
from softfmu.variables import INT32_MAX, INT32_MIN, convert, split_index


def test_split_index() -> None:
    assert split_index("q[3]") == ("q", 3)
    assert split_index("noise_seed") == ("noise_seed", None)
    assert split_index("q[a]") == ("q[a]", None)
    assert split_index("q[]") == ("q[]", None)
    assert split_index("[3]") == ("[3]", None)


@pytest.mark.parametrize(
    ("value", "typ", "expected"),
    [
        (1, "Real", 1.0),
        ("1e-3", "Real", 1e-3),
        (3.0, "Integer", 3),
        ("7", "Integer", 7),
        (INT32_MAX, "Integer", INT32_MAX),
        (INT32_MIN, "Integer", INT32_MIN),
        (True, "Boolean", True),
        ("FALSE", "Boolean", False),
        ("1", "Boolean", True),
        (0, "Boolean", False),
        (5, "String", "5"),
    ],
)
def test_values_that_convert(value: object, typ: str, expected: object) -> None:
    out = convert(value, typ, "x")
    assert out == expected and type(out) is type(expected)


@pytest.mark.parametrize(
    ("value", "typ", "text"),
    [
        (True, "Real", "is not a valid Real (a number)"),
        ("abc", "Real", "is not a valid Real"),
        (False, "Integer", "is not a valid Integer"),
        (2.5, "Integer", "is not a valid Integer (an integral number)"),
        (INT32_MAX + 1, "Integer", "outside the range of an FMI Integer"),
        (INT32_MIN - 1, "Integer", "outside the range of an FMI Integer"),
        ("yes", "Boolean", "is not a valid Boolean (true, false, 1 or 0)"),
        (2, "Boolean", "is not a valid Boolean"),
        (1, "Enumeration", "The type 'Enumeration' is not one of"),
    ],
)
def test_values_that_are_refused_with_the_rule(value: object, typ: str, text: str) -> None:
    with pytest.raises(SSPError, match=r"^plant\.m\[1\]: ") as info:
        convert(value, typ, "plant.m[1]")
    assert text in str(info.value)
