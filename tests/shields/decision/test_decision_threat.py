"""Threat levels (paper Fig. 5): the stopping model, its inverse and the TTC thresholds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.vehicle import Quadrotor
from safeteleop_gym.vehicle.params import QuadrotorParams
from shields.decision.config import DecisionConfig
from shields.decision.threat_levels import StoppingModel, ThreatClassifier, ThreatLevel

VEHICLE = QuadrotorParams()
CONFIG = DecisionConfig()
CLS = CONFIG.classifier


def test_stopping_distance_is_latency_travel_plus_braking():
    m = StoppingModel(VEHICLE.braking_distance, latency=0.05, top_speed=10.0)
    for v in (0.0, 0.5, 2.0, 5.0):
        assert m.exact_distance(v) == pytest.approx(0.05 * v + VEHICLE.braking_distance(v))
        assert m.exact_distance(v) <= m.distance(v) <= m.exact_distance(v) + 1e-4  # the chord errs long


@pytest.mark.parametrize("d", [0.01, 0.3, 1.0, 2.5, 3.9, 8.0])
def test_max_speed_inverts_the_stopping_distance_from_below(d):
    m = CLS.stopping
    v = m.max_speed(d)
    assert m.distance(v) <= d + 1e-9  # never a speed the vehicle cannot stop from
    assert m.distance(v * 1.01 + 1e-3) > d  # and not needlessly slow


def test_max_speed_edges():
    m = CLS.stopping
    assert m.max_speed(0.0) == 0.0 and m.max_speed(-1.0) == 0.0 and m.max_speed(math.nan) == 0.0
    assert m.max_speed(1e9) == m.top_speed


def test_thresholds_follow_the_derivation():
    r, mg, h = CONFIG.hull_radius, CONFIG.margin, CONFIG.slow_horizon
    for v in (0.5, 1.0, 3.0, 5.0):
        d = CLS.stopping.distance(v)
        t_e, t_s, t_sl = CLS.thresholds(v)
        assert t_e == pytest.approx((r + d) / v)
        assert t_s == pytest.approx((r + mg + d) / v)
        assert t_sl == pytest.approx(t_s + h)
        assert t_e < t_s < t_sl


def test_documented_threshold_values():
    # The numbers quoted in shields/decision/threat_levels.py and docs/shield.md.
    assert CLS.stopping.distance(5.0) == pytest.approx(3.90, abs=0.005)
    assert CLS.thresholds(5.0) == pytest.approx((0.86, 0.96, 1.46), abs=0.005)
    assert CLS.thresholds(1.0) == pytest.approx((1.12, 1.62, 2.12), abs=0.005)
    assert CONFIG.unknown_threshold == pytest.approx(4.78, abs=0.005)
    assert CONFIG.visibility == pytest.approx(7.28, abs=0.005)
    assert CONFIG.square_side == pytest.approx(0.86)


@pytest.mark.parametrize("v", [0.3, 1.0, 2.0, 5.0])
def test_classify_levels_at_their_boundaries(v):
    d_e, d_s = CLS.evasive_distance(v), CLS.stop_distance(v)
    band = v * CONFIG.slow_horizon
    assert CLS.classify(d_e - 1e-6, v)[0] == ThreatLevel.EVASIVE
    assert CLS.classify(d_e + 1e-6, v)[0] == ThreatLevel.STOP
    level, k, _ = CLS.classify(d_s + 1e-6, v)
    assert level == ThreatLevel.SLOW and k == pytest.approx(0.0, abs=1e-5)
    level, k, _ = CLS.classify(d_s + band - 1e-6, v)
    assert level == ThreatLevel.SLOW and k == pytest.approx(1.0, abs=1e-5)
    assert CLS.classify(d_s + band + 1e-6, v)[0] == ThreatLevel.NONE
    level, k, ttc = CLS.classify(d_s + 0.5 * band, v)
    assert k == pytest.approx(0.5) and ttc == pytest.approx((d_s + 0.5 * band) / v)


def test_nothing_threatens_at_rest_or_without_obstacle():
    assert CLS.classify(0.1, 0.0) == (ThreatLevel.NONE, 1.0, math.inf)
    assert CLS.classify(math.inf, 5.0) == (ThreatLevel.NONE, 1.0, math.inf)


def test_allowed_speed_is_the_stop_bound():
    assert CLS.allowed_speed(math.inf) == math.inf
    assert CLS.allowed_speed(CONFIG.hull_radius + CONFIG.margin) == 0.0
    for d in (1.0, 2.0, 4.0):
        v = CLS.allowed_speed(d)
        assert CLS.stop_distance(v) <= d + 1e-9
        level, _, _ = CLS.classify(d, v)
        assert level in (ThreatLevel.NONE, ThreatLevel.SLOW)


def test_classifier_monotone_in_distance():
    v = 3.0
    ds = np.linspace(0.0, 10.0, 400)
    levels = [CLS.classify(d, v)[0] for d in ds]
    ks = [CLS.classify(d, v)[1] for d in ds]
    assert all(a >= b for a, b in zip(levels, levels[1:], strict=False))
    assert all(a <= b + 1e-12 for a, b in zip(ks, ks[1:], strict=False))


@pytest.mark.parametrize("v0", [1.0, 3.0, 5.0])
def test_simulated_vehicle_stops_within_the_model(v0):
    """The derivation rests on B(v): the simulated vehicle, cruising at v0 then told to hover,
    must stop within D(v0) (one control period of latency included)."""
    q = Quadrotor(VEHICLE)
    q.reset(position=(0.0, 0.0, 1.5))
    for _ in range(200):  # reach a steady cruise
        q.step((v0, 0.0, 0.0, 0.0), 0.05)
    x0 = float(q.position[0])
    q.step((v0, 0.0, 0.0, 0.0), CONFIG.latency)  # the command holds for one period
    for _ in range(200):
        q.step((0.0, 0.0, 0.0, 0.0), 0.05)
    travelled = float(q.position[0]) - x0
    assert abs(q.velocity[0]) < 0.05
    assert 0.5 * CLS.stopping.distance(v0) < travelled <= CLS.stopping.distance(v0)


def test_invalid_parameters_name_the_field():
    with pytest.raises(ConfigError, match="margin"):
        DecisionConfig(margin=-1.0)
    with pytest.raises(ConfigError, match="slow_horizon"):
        DecisionConfig(slow_horizon=0.0)
    with pytest.raises(ConfigError, match="cover_fraction"):
        DecisionConfig(cover_fraction=1.5)
    with pytest.raises(ConfigError, match="dt"):
        DecisionConfig(dt=math.nan)
    with pytest.raises(ConfigError, match="vehicle"):
        DecisionConfig(vehicle=object())
    with pytest.raises(ValueError, match="slow_horizon"):
        ThreatClassifier(CLS.stopping, 0.3, 0.2, -1.0)
    with pytest.raises(ValueError, match="braking_distance"):
        StoppingModel(lambda v: -v, 0.05, 5.0)
