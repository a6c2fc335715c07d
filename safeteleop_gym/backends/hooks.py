"""What the environment needs to fly hardware and replays: registry entries, link loss, recording.

- :data:`HARDWARE_BACKENDS`: ``name -> "module:Class"`` entries for the env's backend registry
  (each class accepts the env's ``world``, ``sensors``, ``dt``, ``max_speed``, ``render_mode``).
- :func:`check_link`: after each ``read_frame``, whether the backend has lost its link (a
  backend without the notion never has); on loss it commands a hold. The environment then
  truncates the episode with ``info["link_lost"] = True`` (DESIGN section 2).
- :func:`wrap_recorder`: ``record=PATH`` as the outermost wrapper (it must see the shield's
  decisions, so it goes outside :class:`shields.ShieldWrapper`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

HARDWARE_BACKENDS: dict[str, str] = {
    "mavlink": "safeteleop_gym.backends.mavlink:MavlinkBackend",
    "replay": "safeteleop_gym.backends.replay:ReplayBackend",
    "crazyflie": "safeteleop_gym.backends.crazyflie:CrazyflieBackend",
}


def check_link(backend: Any) -> bool:
    """True if ``backend`` reports a lost link (``backend.link_lost``); a hold is then commanded.

    The MAVLink and Crazyflie backends already hold by themselves once the loss is latched; the
    explicit zero set-point also covers a link that comes back before the episode is reset.
    """
    lost = bool(getattr(backend, "link_lost", False))
    if lost:
        try:
            backend.send_command(np.zeros(4))
        except Exception:  # a dead link may refuse even that; the backend's own hold stands
            pass
    return lost


def wrap_recorder(env: gym.Env, record: str | Path | None) -> gym.Env:
    """``env`` inside a :class:`~safeteleop_gym.backends.flight_log.FlightRecorder` writing ``record``
    (unchanged when ``record`` is None)."""
    if record is None:
        return env
    from safeteleop_gym.backends.flight_log import FlightRecorder

    return FlightRecorder(env, record)
