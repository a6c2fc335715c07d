"""Sensor suites and their models: sonar cones, altimeter, IMU attitude, optical flow."""

from safeteleop_gym.sensors.presets import PRESETS, SensorConfig, load_sensors, validate_sensors
from safeteleop_gym.sensors.sonar import SonarArray, cone_pattern

__all__ = ["PRESETS", "SensorConfig", "SonarArray", "cone_pattern", "load_sensors", "validate_sensors"]
