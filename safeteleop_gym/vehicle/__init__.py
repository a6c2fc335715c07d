"""The simulated quadrotor: parameters with their sources and the rigid body with its controller.

``QuadrotorParams`` (``params.py``) holds every constant and the braking model a shield can use;
``Quadrotor`` (``quadrotor.py``) steps the numba kernel (``_kernels.py``, checked against the numpy
``_reference.py``). ``Quadrotor`` is imported on first use, so that reading the parameters (the
action scales, a shield's braking model) does not load numba.
"""

from typing import Any

from safeteleop_gym.vehicle.params import QuadrotorParams

__all__ = ["Quadrotor", "QuadrotorParams"]


def __getattr__(name: str) -> Any:
    if name == "Quadrotor":
        from safeteleop_gym.vehicle.quadrotor import Quadrotor

        return Quadrotor
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
