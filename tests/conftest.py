"""Fixtures shared by the test suite: the paper's sensor layout and sensor frames built on it,
and the comparison of a kernel path with its Python twin.

The suite mirrors the packages (``tests/safeteleop_gym/...``, ``tests/shields/...``,
``tests/agents/...``); test modules have unique names, so no directory needs an ``__init__``.
"""

from __future__ import annotations

import contextlib
import math
import signal
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np
import pytest

from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout, SonarStatus
from safeteleop_gym.sensors import load_sensors
from shields.base import _FIELD_NAMES

REPO_ROOT = Path(__file__).resolve().parents[1]


class Hang(AssertionError):
    """A case ran past its time limit (see :func:`within`)."""


@contextlib.contextmanager
def within(seconds: float, what: str = "the case") -> Iterator[None]:
    """Fail with :class:`Hang` if the block runs longer than ``seconds`` of wall-clock time.

    A SIGALRM timer interrupts Python code wherever it is, so a hang is a failure naming the
    case instead of a stuck suite (the main thread only; pytest-xdist runs tests there).
    """

    def expire(signum, frame):
        raise Hang(f"{what} took more than {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository's root directory."""
    return REPO_ROOT


@pytest.fixture(scope="session")
def paper_layout() -> SensorLayout:
    """The ``paper-sim`` sonars: front, left, back, right (30 deg, 5 m), up, down."""
    return load_sensors("paper-sim")[0]


def frame_on(
    layout: SensorLayout,
    ranges: Sequence[float] | None = None,
    status: Sequence[int] | None = None,
    *,
    t: float = 0.0,
    altitude: float = 1.5,
    attitude: Sequence[float] = (0.0, 0.0, 0.0),
    velocity: Sequence[float] = (0.0, 0.0, 0.0),
) -> SensorFrame:
    """A frame on ``layout``: every sonar NO_ECHO at its max range unless given; INVALID reads NaN."""
    status = [SonarStatus.NO_ECHO] * layout.n if status is None else list(status)
    ranges = list(layout.max_range) if ranges is None else list(ranges)
    r = [x if s != SonarStatus.INVALID else math.nan for x, s in zip(ranges, status, strict=True)]
    return SensorFrame(t, r, status, altitude, attitude, velocity, layout)


@pytest.fixture
def make_frame(paper_layout: SensorLayout) -> Callable[..., SensorFrame]:
    """:func:`frame_on` the paper layout: ``make_frame(ranges=None, status=None, t=0.0, ...)``."""

    def make(*args, **kwargs) -> SensorFrame:
        return frame_on(paper_layout, *args, **kwargs)

    return make


@pytest.fixture
def rng() -> np.random.Generator:
    """A generator seeded the same for every test."""
    return np.random.default_rng(0)


# --- a kernel path against its Python twin ---------------------------------------------------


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
