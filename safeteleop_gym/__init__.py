"""SafeTeleop-Gym: a Gymnasium testbed for shielded quadrotor teleoperation."""

from safeteleop_gym.occupancy_grid import OccupancyGrid
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout, SonarStatus

__all__ = ["OccupancyGrid", "SensorFrame", "SensorLayout", "SonarStatus"]
__version__ = "0.1.0"
