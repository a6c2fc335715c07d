"""What the environment needs to fly hardware and replays: registry entries, link loss, recording.

- :data:`HARDWARE_BACKENDS`: ``name -> "module:Class"`` entries for the env's backend registry
  (each class accepts the env's ``world``, ``sensors``, ``dt``, ``max_speed``, ``render_mode``).
- :func:`check_link`: after each ``read_frame``, whether the backend has lost its link (a
  backend without the notion never has); on loss it commands a hold. The environment then
  truncates the episode with ``info["link_lost"] = True`` (DESIGN section 2).
- :class:`LinkMonitor`: the same as a wrapper, for an env that does not check by itself.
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


class LinkMonitor(gym.Wrapper):
    """Truncate an episode on link loss, with ``info["link_lost"]`` on every reset and step.

    Wrap the bare env (inside any shield wrapper, so the shield's ``info`` carries the key too).
    """

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        info["link_lost"] = bool(info.get("link_lost", False))
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        lost = bool(info.get("link_lost", False)) or check_link(self.env.unwrapped.backend)
        info["link_lost"] = lost
        return obs, reward, terminated, bool(truncated or (lost and not terminated)), info


def wrap_recorder(env: gym.Env, record: str | Path | None) -> gym.Env:
    """``env`` inside a :class:`~safeteleop_gym.backends.flight_log.FlightRecorder` writing ``record``
    (unchanged when ``record`` is None)."""
    if record is None:
        return env
    from safeteleop_gym.backends.flight_log import FlightRecorder

    return FlightRecorder(env, record)
