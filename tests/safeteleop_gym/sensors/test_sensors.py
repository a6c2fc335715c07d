"""Sensor suites and models, without PyBullet: presets, validation, cones, readings, inertial sensors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from safeteleop_gym import SonarStatus
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.sensors import SonarArray, cone_pattern, load_sensors, validate_sensors
from safeteleop_gym.sensors.inertial import Altimeter, AttitudeSensor, FlowSensor
from safeteleop_gym.sensors.registry import sensor_spec
from safeteleop_gym.sensors.sonar import frame_of

# --- cones ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("rays", [1, 7, 13, 19])
def test_cone_pattern_covers_the_cone_from_the_boresight_to_its_edge(rays):
    fov = math.radians(30.0)
    d = cone_pattern(fov, rays)
    assert d.shape == (rays, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    angles = np.arccos(np.clip(d[:, 0], -1, 1))
    assert angles[0] == 0.0  # the boresight comes first
    assert angles.max() == pytest.approx(fov / 2 if rays > 1 else 0.0)
    if rays > 1:  # the edge ring is spread all around: its mean direction is the boresight
        edge = d[np.isclose(angles, fov / 2)]
        np.testing.assert_allclose(edge[:, 1:].mean(axis=0), 0.0, atol=1e-12)


def test_cone_pattern_rejects_other_counts_and_angles():
    with pytest.raises(ValueError, match="rays"):
        cone_pattern(0.5, 5)
    with pytest.raises(ValueError, match="fov"):
        cone_pattern(4.0, 7)


@pytest.mark.parametrize("direction", [[1, 0, 0], [0, 0, 1], [0, 0, -1], [0.3, -0.5, 0.8]])
def test_frame_of_is_a_rotation_taking_x_to_the_direction(direction):
    R = frame_of(np.array(direction, dtype=float))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 0], np.array(direction) / np.linalg.norm(direction))


# --- presets and validation ----------------------------------------------------------------------


def test_paper_sim_preset_is_the_papers_simulated_vehicle():
    layout, config = load_sensors("paper-sim")
    assert layout.names == ("front", "left", "back", "right", "up", "down")
    np.testing.assert_allclose(np.degrees(layout.fov), 30.0)
    np.testing.assert_allclose(layout.max_range, 5.0)
    assert layout.has_altimeter and config.altimeter is not None and config.flow is None
    np.testing.assert_allclose(layout.directions[:4, 2], 0.0)  # four sideways
    np.testing.assert_allclose(layout.directions[4:], [[0, 0, 1], [0, 0, -1]])


def test_paper_real_preset_has_four_sonars_of_three_metres_and_no_altimeter():
    layout, config = load_sensors("paper-real")
    assert layout.n == 4 and not layout.has_altimeter and config.altimeter is None
    np.testing.assert_allclose(layout.max_range, 3.0)
    np.testing.assert_allclose(np.degrees(layout.fov), 30.0)
    assert np.all(config.dropout > 0) and np.all(config.specular_cos > -1)


def test_multiranger_preset_has_five_rangers_a_down_range_and_flow():
    layout, config = load_sensors("multiranger")
    assert set(layout.names) == {"front", "back", "left", "right", "up"}
    np.testing.assert_allclose(layout.max_range, 4.0)
    assert config.altimeter is not None and config.altimeter.max_range == 4.0 and config.flow is not None


def test_validated_spec_round_trips():
    spec = validate_sensors("paper-real")
    layout, config = load_sensors(spec)
    assert validate_sensors(spec) == spec
    assert layout.names == load_sensors("paper-real")[0].names
    assert "preset" not in spec and "defaults" not in spec


def test_preset_overrides_update_defaults_and_replace_other_fields():
    _, config = load_sensors({"preset": "paper-sim", "defaults": {"dropout": 0.25}, "altimeter": None})
    np.testing.assert_allclose(config.dropout, 0.25)
    assert config.altimeter is None
    np.testing.assert_allclose(config.noise_std, 0.02)  # the preset's other defaults stay


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        (
            {"preset": "paper-sim", "defaults": {"fov_deg": 200}},
            r"^sensors\.defaults\.fov_deg: must be <= 179",
        ),
        (
            {"preset": "paper-sim", "defaults": {"rays": 5}},
            r"^sensors\.defaults\.rays: must be one of 1, 7, 13, 19",
        ),
        ({"preset": "paper-sim", "defaults": {"dropout": 1.5}}, r"^sensors\.defaults\.dropout: must be <= 1"),
        ({"preset": "paper-sim", "defaults": {"fovv": 1}}, r"^sensors\.defaults\.fovv: unknown field"),
        ({"sonars": [{"direction": [1, 0, 0]}]}, r"^sensors\.sonars\[0\]\.position: required field missing"),
        (
            {
                "sonars": [
                    {"direction": [1, 0, 0], "position": [0, 0, 0]},
                    {"direction": [0, 0], "position": [0, 0, 0]},
                ]
            },
            r"^sensors\.sonars\[1\]\.direction: must be 3 numbers",
        ),
        (
            {"sonars": [{"direction": [0, 0, 0], "position": [0, 0, 0]}]},
            r"^sensors\.sonars\[0\]\.direction: must not be the zero vector",
        ),
        (
            {"sonars": [{"direction": [1, 0, 0], "position": [0, 0, 0], "min_range": 3, "max_range": 2}]},
            r"^sensors\.sonars\[0\]\.max_range: must exceed min_range",
        ),
        (
            {"sonars": [{"direction": [1, 0, 0], "position": [0, 0, 0], "noise_std": "0.1"}]},
            r"^sensors\.sonars\[0\]\.noise_std: must be a finite number",
        ),
        ({"sonars": []}, r"^sensors\.sonars: must be a non-empty list"),
        (
            {"preset": "paper-sim", "altimeter": {"max_range": -1}},
            r"^sensors\.altimeter\.max_range: must be > 0",
        ),
        (
            {"preset": "paper-sim", "imu": {"attitude_noise_deg": [1, -1, 1]}},
            r"^sensors\.imu\.attitude_noise_deg\[1\]",
        ),
        ({"preset": "paper-sim", "flow": {"noise_std": -0.1}}, r"^sensors\.flow\.noise_std: must be >= 0"),
        ({"preset": "paper-sim", "lidar": {}}, r"^sensors\.lidar: unknown field"),
        ({"preset": "nope"}, r"^sensors\.preset: unknown sensor suite 'nope'; known: paper-sim"),
        ("nope", r"^sensors: unknown sensor suite 'nope'"),
    ],
)
def test_sensor_dict_validation_names_the_field(spec, message):
    with pytest.raises(ConfigError, match=message):
        load_sensors(spec)


def test_duplicate_sonar_names_are_rejected():
    s = {"direction": [1, 0, 0], "position": [0, 0, 0], "name": "a"}
    with pytest.raises(ConfigError, match=r"sensors\.sonars\[1\]\.name: duplicate name 'a'"):
        load_sensors({"sonars": [s, dict(s)]})


def test_presets_are_not_mutated_by_loading():
    before = repr(sensor_spec("paper-sim"))
    load_sensors(
        {"preset": "paper-sim", "defaults": {"dropout": 0.5}, "imu": {"attitude_noise_deg": [5, 5, 5]}}
    )
    assert repr(sensor_spec("paper-sim")) == before


# --- sonar reading model ---------------------------------------------------------------------------


def _array(**defaults):
    spec = {"preset": "paper-sim", "defaults": {"noise_std": 0.0, **defaults}}
    layout, config = load_sensors(spec)
    return SonarArray(layout, config), layout


def _fractions(array: SonarArray, per_ray: dict[int, float] | None = None) -> np.ndarray:
    f = np.ones(array.num_rays)
    for k, v in (per_ray or {}).items():
        f[k] = v
    return f


def test_nearest_echo_wins_within_a_cone():
    array, layout = _array()
    r0 = array.first_ray[0]  # the front sonar's rays
    f = _fractions(array, {r0 + 3: 0.6, r0 + 7: 0.3, r0 + 12: 0.9})
    array.update(0.0, np.ones(layout.n, bool), f, np.random.default_rng(0))
    assert array.status[0] == SonarStatus.VALID
    assert array.range[0] == pytest.approx(0.3 * 5.0)
    assert np.all(array.status[1:] == SonarStatus.NO_ECHO)  # nothing in the other cones
    np.testing.assert_allclose(array.range[1:], layout.max_range[1:])


def test_echo_inside_the_blind_zone_reads_min_range():
    array, layout = _array()
    f = _fractions(array, {0: 0.01})  # 5 cm, min_range 20 cm
    array.update(0.0, np.ones(layout.n, bool), f, np.random.default_rng(0))
    assert array.status[0] == SonarStatus.VALID and array.range[0] == pytest.approx(0.2)


def test_dropout_reads_invalid_and_nan():
    array, layout = _array(dropout=1.0)
    f = _fractions(array, {0: 0.5})
    array.update(0.0, np.ones(layout.n, bool), f, np.random.default_rng(0))
    assert np.all(array.status == SonarStatus.INVALID)
    assert np.all(np.isnan(array.range))


def test_partial_dropout_rate_matches_its_probability():
    array, layout = _array(dropout=0.3)
    rng = np.random.default_rng(1)
    lost = 0
    for _ in range(500):
        array.update(0.0, np.ones(layout.n, bool), _fractions(array, {0: 0.5}), rng)
        lost += int(np.sum(array.status == SonarStatus.INVALID))
    assert lost / (500 * layout.n) == pytest.approx(0.3, abs=0.03)


def test_range_noise_has_the_configured_spread():
    array, layout = _array(noise_std=0.05)
    rng = np.random.default_rng(2)
    readings = []
    for _ in range(2000):
        array.update(0.0, np.ones(layout.n, bool), _fractions(array, {0: 0.5}), rng)
        readings.append(array.range[0])
    readings = np.array(readings)
    assert readings.mean() == pytest.approx(2.5, abs=0.005)
    assert readings.std() == pytest.approx(0.05, rel=0.1)


def test_specular_loss_drops_oblique_echoes_only():
    array, layout = _array(specular_deg=45.0)
    f = _fractions(array, {0: 0.5})
    cos = np.ones(array.num_rays)
    cos[0] = math.cos(math.radians(60))  # too oblique: the echo goes away
    array.update(0.0, np.ones(layout.n, bool), f, np.random.default_rng(0), cos)
    assert array.status[0] == SonarStatus.NO_ECHO
    cos[0] = math.cos(math.radians(30))
    array.update(0.05, np.ones(layout.n, bool), f, np.random.default_rng(0), cos)
    assert array.status[0] == SonarStatus.VALID
    with pytest.raises(ValueError, match="cos_incidence"):
        array.update(0.1, np.ones(layout.n, bool), f, np.random.default_rng(0))


def test_slow_sonar_holds_its_reading_between_updates():
    array, layout = _array(rate_hz=10.0)
    array.reset()
    dt = 0.05
    rng = np.random.default_rng(0)
    seen = []
    for k in range(6):
        t = k * dt
        due = array.due(t)
        seen.append(bool(due.all()))
        array.update(t, due, _fractions(array, {0: 0.1 * (k + 1)}), rng)
        # the held reading is that of the last due frame
        last_due = k - (k % 2)
        assert array.range[0] == pytest.approx(0.1 * (last_due + 1) * 5.0)
    assert seen == [True, False, True, False, True, False]


def test_reset_forgets_readings():
    array, layout = _array()
    array.update(0.0, np.ones(layout.n, bool), _fractions(array), np.random.default_rng(0))
    array.reset()
    assert np.all(array.status == SonarStatus.INVALID) and np.all(array.due(0.0))


def test_rays_world_follow_the_vehicle_pose():
    array, layout = _array()
    yaw = math.pi / 2
    R = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    p = np.array([1.0, 2.0, 3.0])
    starts, ends = array.rays_world(p, R)
    front = array.first_ray[0]
    np.testing.assert_allclose(starts[front], p + R @ layout.positions[0])
    np.testing.assert_allclose(ends[front] - starts[front], [0.0, 5.0, 0.0], atol=1e-12)  # front looks +y


# --- inertial sensors ------------------------------------------------------------------------------


def _altimeter(**kw):
    _, config = load_sensors({"preset": "paper-sim", "altimeter": {"noise_std": 0.0, **kw}})
    return Altimeter(config.altimeter)


def test_altimeter_is_tilt_compensated():
    alt = _altimeter()
    alt.update(0.0, 2.0, math.cos(0.3), np.random.default_rng(0))
    assert alt.altitude == pytest.approx(2.0 * math.cos(0.3))


def test_altimeter_reads_nan_without_an_echo_or_on_dropout():
    alt = _altimeter()
    alt.update(0.0, math.inf, 1.0, np.random.default_rng(0))
    assert math.isnan(alt.altitude)
    lossy = _altimeter(dropout=1.0)
    lossy.update(0.0, 1.0, 1.0, np.random.default_rng(0))
    assert math.isnan(lossy.altitude)


def test_altimeter_holds_between_updates():
    alt = _altimeter(rate_hz=10.0)
    assert alt.due(0.0)
    alt.update(0.0, 1.0, 1.0, np.random.default_rng(0))
    assert not alt.due(0.05) and alt.due(0.1)


def test_imu_noise_and_yaw_wrap():
    imu = AttitudeSensor(np.radians([1.0, 1.0, 2.0]))
    rng = np.random.default_rng(3)
    samples = np.array([imu.read(np.array([0.0, 0.0, 0.0]), rng) for _ in range(3000)])
    np.testing.assert_allclose(samples.std(axis=0), np.radians([1.0, 1.0, 2.0]), rtol=0.1)
    wrapped = AttitudeSensor(np.zeros(3)).read(np.array([0.0, 0.0, 3.5]), rng)
    assert wrapped[2] == pytest.approx(3.5 - 2 * math.pi)


def test_flow_reads_velocity_below_its_height_and_nan_above():
    _, config = load_sensors("multiranger")
    flow = FlowSensor(config.flow)
    rng = np.random.default_rng(4)
    v = np.array([1.0, -2.0, 0.5])
    est = np.array([flow.read(v, 1.5, rng) for _ in range(2000)])
    np.testing.assert_allclose(est.mean(axis=0), v, atol=0.01)
    assert np.all(np.isnan(flow.read(v, 6.0, rng)))
