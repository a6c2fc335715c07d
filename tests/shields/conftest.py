"""Fixtures of the shield tests: a kernel path against its Python twin."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from shields.base import _FIELD_NAMES


def _assert_same_decision(a, b) -> None:
    """Every field of two decisions equal, bit for bit (arrays by bytes, floats by sign too)."""
    for name in _FIELD_NAMES:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), name
        elif isinstance(x, float):
            same_sign = math.copysign(1, x) == math.copysign(1, y)
            assert (math.isnan(x) and math.isnan(y)) or (x == y and same_sign), name
        else:
            assert x == y, name


@pytest.fixture
def same_decision() -> Callable:
    """``same_decision(a, b)`` asserts two decisions equal field for field, bit for bit."""
    return _assert_same_decision


@pytest.fixture
def kernel_calls(monkeypatch) -> Callable[[object, str], list[bool]]:
    """``kernel_calls(obj, name)`` wraps ``obj.name`` (a kernel path that returns None to hand over
    to the Python) and returns the list of its calls: True where the kernel gave the answer."""

    def wrap(obj: object, name: str) -> list[bool]:
        ran: list[bool] = []
        inner = getattr(obj, name)

        def counted(*args):
            out = inner(*args)
            ran.append(out is not None)
            return out

        monkeypatch.setattr(obj, name, counted)
        return ran

    return wrap
