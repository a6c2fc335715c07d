"""The Gymnasium environment: ``QuadrotorEnv``, its observation layout and its tasks."""

from safeteleop_gym.envs.observation import OBS_NAMES, ObservationLayout
from safeteleop_gym.envs.quadrotor import QuadrotorEnv
from safeteleop_gym.envs.tasks import TASKS

__all__ = ["OBS_NAMES", "TASKS", "ObservationLayout", "QuadrotorEnv"]
