"""``backend="ardupilot-sitl"``: a genuine ArduCopter SITL flying the env's world.

Registered here (the backend registry reads this package's modules); built by
:class:`safeteleop_gym.backends.ardupilot.backend.ArduPilotSitlBackend`, imported only when used.
"""

from safeteleop_gym.backends.registry import register_backend

register_backend(
    "ardupilot-sitl",
    "safeteleop_gym.backends.ardupilot.backend:ArduPilotSitlBackend",
    "a genuine ArduCopter SITL in the env's world, ground truth from its physics",
)
