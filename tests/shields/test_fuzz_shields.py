"""Fuzzing every shield with random sensor frames and pilot actions.

Frames are valid by the contract (statuses, NaN only where allowed) but otherwise anything:
every sonar status, ranges at and between their limits, no altitude, extreme tilts, any yaw,
no velocity estimate or a wild one, time gaps. Pilot actions include extremes and NaN/inf.
Whatever comes in, the decision's applied action is finite, in [-1, 1]^4, and its fields are
of the contract; a non-finite pilot action is a recorded fault (hover, or evasive when a
threat is imminent), never a NaN to the vehicle.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import shields
from safeteleop_gym import SensorFrame, SonarStatus
from safeteleop_gym.backends.base import GroundTruth
from safeteleop_gym.occupancy_grid import CLASS_LETTERS
from safeteleop_gym.sensors.presets import load_sensors
from safeteleop_gym.shield_info import THREAT_LEVELS as LEVELS
from safeteleop_gym.worlds import load_world
from shields.base import observe_truth

FUZZ = settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SUITES = ("paper-sim", "paper-real", "multiranger")
LAYOUTS = {name: load_sensors(name)[0] for name in SUITES}
ROOM = load_world("room")
DT = 0.05

finite_or_extreme = st.one_of(st.floats(-1.5, 1.5), st.sampled_from([1.0, -1.0, 0.0, 1e30, -1e30, 5e-324]))
pilot_actions = st.one_of(
    st.lists(finite_or_extreme, min_size=4, max_size=4),
    st.lists(
        st.one_of(finite_or_extreme, st.sampled_from([math.nan, math.inf, -math.inf])), min_size=4, max_size=4
    ),
)


@st.composite
def frames(draw, layout, t: float) -> SensorFrame:
    n = layout.n
    status = np.array(draw(st.lists(st.sampled_from([0, 0, 1, 2]), min_size=n, max_size=n)), dtype=np.int8)
    unit = st.one_of(st.floats(0, 1), st.sampled_from([0.0, 1.0]))
    u = np.array(draw(st.lists(unit, min_size=n, max_size=n)))
    r = layout.min_range + u * (layout.max_range - layout.min_range)
    r = np.where(status == SonarStatus.NO_ECHO, layout.max_range, r)
    r = np.where(status == SonarStatus.INVALID, np.nan, r)
    altitude = draw(st.one_of(st.just(math.nan), st.floats(0.0, 12.0)))
    tilt = st.one_of(st.floats(-0.8, 0.8), st.sampled_from([-1.5, 1.5, 0.0]))
    yaw = draw(st.floats(-math.pi, math.pi, exclude_max=True))
    velocity = draw(st.one_of(st.just([math.nan] * 3), st.lists(st.floats(-20, 20), min_size=3, max_size=3)))
    return SensorFrame(
        t=t,
        sonar_range=r,
        sonar_status=status,
        altitude=altitude,
        attitude=(draw(tilt), draw(tilt), yaw),
        velocity=velocity,
        layout=layout,
    )


def make(name: str, layout):
    if name == "oracle":
        return shields.make_shield(name, layout, world=ROOM)
    if name == "fastslam":
        return shields.make_shield(name, layout, seed=0)
    return shields.make_shield(name, layout)


def truth(draw) -> GroundTruth:
    p = [draw(st.floats(float(a), float(b))) for a, b in zip(ROOM.bounds_min, ROOM.bounds_max, strict=True)]
    v = draw(st.lists(st.floats(-6, 6), min_size=3, max_size=3))
    return GroundTruth(
        position=np.array(p),
        velocity=np.array(v),
        attitude=np.zeros(3),
        collision=False,
        min_clearance=0.5,
        out_of_bounds=False,
    )


def check(decision, pilot) -> None:
    a = np.asarray(decision.applied_action)
    assert a.shape == (4,) and np.all(np.isfinite(a)), a
    assert np.all(np.abs(a) <= 1.0), a
    assert decision.level in LEVELS and decision.cell in CLASS_LETTERS.values()
    assert not math.isnan(decision.ttc) and decision.ttc >= 0
    assert not math.isnan(decision.distance) and decision.distance >= 0
    if not np.all(np.isfinite(pilot)):  # a recorded fault; hover, or back away from a threat
        assert decision.fault is not None, pilot
        assert np.all(a[:3] == 0) or decision.level == "evasive", (pilot, a, decision.level)
    info = decision.as_info()
    assert info["applied_action"].dtype == np.float32


@pytest.mark.parametrize("suite", SUITES)
@pytest.mark.parametrize("name", shields.shield_names())
@FUZZ
@given(data=st.data())
def test_random_frames_into_every_shield(name, suite, data):
    layout = LAYOUTS[suite]
    shield = make(name, layout)
    t = 0.0
    observe_truth(shield, truth(data.draw))
    shield.reset(data.draw(frames(layout, t)))
    for _ in range(data.draw(st.integers(1, 25))):
        t += DT if data.draw(st.integers(0, 9)) else data.draw(st.sampled_from([0.0, 1.0, 30.0]))
        frame = data.draw(frames(layout, t))
        pilot = data.draw(pilot_actions)
        observe_truth(shield, truth(data.draw))
        check(shield.step(frame, pilot), np.asarray(pilot, dtype=np.float64))
