"""SafeTeleop-Gym: a Gymnasium testbed for shielded quadrotor teleoperation.

``import safeteleop_gym`` registers ``SafeTeleop/Quadrotor-v0`` (see
:class:`safeteleop_gym.envs.quadrotor.QuadrotorEnv` for its manual) and one id per world family,
``SafeTeleop/Forest-v0``, ``SafeTeleop/Walls-v0``, ``SafeTeleop/Corridors-v0``,
``SafeTeleop/Overhangs-v0`` and ``SafeTeleop/Clutter-v0``: the same environment on the family's
preset, drawing a new world of the family from the *test* seeds at every reset
(:mod:`safeteleop_gym.worlds.families`). :func:`make_safe_env` makes one that steps as
Safety-Gymnasium does, ``(obs, reward, cost, terminated, truncated, info)``
(:mod:`safeteleop_gym.envs.costs`).
"""

import gymnasium

from safeteleop_gym.occupancy_grid import OccupancyGrid
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout, SonarStatus
from safeteleop_gym.worlds import World, load_world
from safeteleop_gym.worlds.families import FAMILIES

ENV_ID = "SafeTeleop/Quadrotor-v0"
# gymnasium.make_vec(id, num_envs=N) builds this one: workers stepping through shared memory.
_VECTOR_ENTRY_POINT = "safeteleop_gym.envs.vector:QuadrotorVectorEnv"

if ENV_ID not in gymnasium.registry:
    # No max_episode_steps: the env truncates itself after a time limit in simulated seconds,
    # because dt is an argument (a step count would mean a different duration for each dt).
    gymnasium.register(
        id=ENV_ID,
        entry_point="safeteleop_gym.envs.factory:make_env",
        vector_entry_point=_VECTOR_ENTRY_POINT,
    )
for _family in FAMILIES.values():
    if _family.env_id not in gymnasium.registry:
        gymnasium.register(
            id=_family.env_id,
            entry_point="safeteleop_gym.envs.factory:make_env",
            vector_entry_point=_VECTOR_ENTRY_POINT,
            kwargs={"world": _family.preset, "split": "test"},
        )

__all__ = [
    "ENV_ID",
    "FAMILIES",
    "CostWrapper",
    "OccupancyGrid",
    "SafetyGymnasiumStep",
    "SensorFrame",
    "SensorLayout",
    "SonarStatus",
    "World",
    "load_world",
    "make_safe_env",
]
__version__ = "0.1.0"

_LAZY = {
    name: "safeteleop_gym.envs.costs" for name in ("CostWrapper", "SafetyGymnasiumStep", "make_safe_env")
}


def __getattr__(name: str):
    # PEP 562: the safe-RL helpers import the env (PyBullet, numba) only when first used.
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'safeteleop_gym' has no attribute {name!r}")
