"""Sensor suites and their models: sonar cones, altimeter, IMU attitude, optical flow.

``sensors=`` takes a registered suite (:func:`sensor_names`; add one with :func:`register_sensors`)
or a dict of the schema in :mod:`safeteleop_gym.sensors.presets`.
"""

from safeteleop_gym.sensors.presets import SensorConfig, load_sensors, validate_sensors
from safeteleop_gym.sensors.registry import register_sensors, sensor_names
from safeteleop_gym.sensors.sonar import SonarArray, cone_pattern

__all__ = [
    "SensorConfig",
    "SonarArray",
    "cone_pattern",
    "load_sensors",
    "register_sensors",
    "sensor_names",
    "validate_sensors",
]
