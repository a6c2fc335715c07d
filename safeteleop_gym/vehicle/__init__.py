"""The simulated quadrotor: parameters with their sources and the rigid body with its controller.

``QuadrotorParams`` (``params.py``) holds every constant and the braking model a shield can use;
``Quadrotor`` (``quadrotor.py``) steps the numba kernel (``_kernels.py``, checked against the numpy
``_reference.py``).
"""

from safeteleop_gym.vehicle.params import QuadrotorParams
from safeteleop_gym.vehicle.quadrotor import Quadrotor

__all__ = ["Quadrotor", "QuadrotorParams"]
