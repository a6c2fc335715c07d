"""SafeTeleop-Gym: a Gymnasium testbed for shielded quadrotor teleoperation.

``import safeteleop_gym`` registers ``SafeTeleop/Quadrotor-v0`` (see
:class:`safeteleop_gym.envs.quadrotor.QuadrotorEnv` for its manual).
"""

import gymnasium

from safeteleop_gym.occupancy_grid import OccupancyGrid
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout, SonarStatus
from safeteleop_gym.worlds import World, load_world

ENV_ID = "SafeTeleop/Quadrotor-v0"

if ENV_ID not in gymnasium.registry:
    # No max_episode_steps: the env truncates itself after a time limit in simulated seconds,
    # because dt is an argument (a step count would mean a different duration for each dt).
    gymnasium.register(id=ENV_ID, entry_point="safeteleop_gym.envs.factory:make_env")

__all__ = ["ENV_ID", "OccupancyGrid", "SensorFrame", "SensorLayout", "SonarStatus", "World", "load_world"]
__version__ = "0.1.0"
