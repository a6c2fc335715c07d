"""``ShieldWrapper``: a shield between the pilot's actions and a SafeTeleop env.

Each ``step(action)`` checks the action (4 finite numbers, as the env does), hands the shield the
newest sensor frame (``info["sensors"]`` of the last reset or step) and the pilot's action, steps
the env with the decision's ``applied_action``, and adds ``decision.as_info()`` as
``info["shield"]``. It is a :class:`gymnasium.Wrapper`, not an ``ActionWrapper``, because the
shield needs the sensors as well as the action.

Whatever the shield, ``gym.make`` wraps every env in one (the ``none`` shield passes the action),
so the API is the same for all: ``info["shield"]`` on every reset and step, a non-finite action
raises :class:`~safeteleop_gym.errors.ActionError` (``nonfinite_action="hover"`` asks the shield
to hover instead and record the fault), and ``render()`` is the env's image. The shield's map
view is its own call, :meth:`ShieldWrapper.live_view`.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from safeteleop_gym.action_scales import check_action
from safeteleop_gym.envs.quadrotor import QuadrotorEnv
from safeteleop_gym.errors import ConfigError
from shields.base import Decision, Shield, observe_truth, uses_ground_truth
from shields.registry import make_shield, shield_parameters

NONFINITE_ACTIONS = ("raise", "hover")
"""What :class:`ShieldWrapper` does with a non-finite action: raise ActionError, or hover."""


def env_context(base: QuadrotorEnv) -> dict[str, Any]:
    """What a shield built for ``base`` may take from it: the action scales, ``dt``, the vehicle
    (its braking model) and the world."""
    scales = base.action_scales
    context: dict[str, Any] = {
        "max_speed": scales.max_speed,
        "max_vertical_speed": scales.max_vertical_speed,
        "max_yaw_rate": scales.max_yaw_rate,
        "dt": base.dt,
        "world": base.world,
    }
    if base.backend.params is not None:
        context["vehicle"] = base.backend.params
    return context


class ShieldWrapper(gym.Wrapper):
    """Put a shield between the pilot and a SafeTeleop env.

    Parameters
    ----------
    env : gymnasium.Env
        A SafeTeleop env (a :class:`~safeteleop_gym.envs.quadrotor.QuadrotorEnv` inside its
        wrappers) whose action space is ``Box(-1, 1, (4,))``.
    shield : str or Shield
        A name of :func:`~shields.shield_names`, or a :class:`~shields.Shield` instance, used as is.
    nonfinite_action : {"raise", "hover"}
        What a step with NaN or inf in the action does: ``"raise"`` (default) an
        :class:`~safeteleop_gym.errors.ActionError`, as the env does; ``"hover"``: the shield
        receives it, hovers, and says why in ``info["shield"]["fault"]`` (for pilots that may emit
        garbage, e.g. a diverging policy, where the flight should go on).
    **params
        Parameters of the named shield. What the env knows (:func:`env_context`: its
        ``action_scales`` as ``max_speed``, ``max_vertical_speed``, ``max_yaw_rate``; ``dt``; the
        backend's vehicle; the ``world``) is filled in for each parameter the shield takes, unless
        given.

    Notes
    -----
    ``reset(seed=s)`` also reseeds the shield (its optional ``seed(s)`` hook), so one seed fixes
    the whole episode; the ``oracle`` gets the episode's world (``observe_world``) and, before each
    reset and step, the backend's ground truth (``observe_truth``).

    Raises
    ------
    TypeError
        ``env`` is not a gymnasium env, or ``shield`` is neither a name nor a Shield.
    ConfigError
        Unknown shield name or parameter, an env without a sonar layout / 4-D action box, or a
        ``nonfinite_action`` other than ``"raise"``/``"hover"``.
    ActionError
        From :meth:`step`: an action of the wrong shape, or non-finite (unless ``"hover"``).

    Examples
    --------
    >>> import gymnasium as gym, safeteleop_gym                              # doctest: +SKIP
    >>> env = ShieldWrapper(gym.make("SafeTeleop/Quadrotor-v0", world="paper-wall", task="free"),
    ...                     shield="fastslam", seed=0)                     # doctest: +SKIP
    >>> obs, info = env.reset(seed=0)                                       # doctest: +SKIP
    >>> obs, r, term, trunc, info = env.step([1.0, 0.0, 0.0, 0.0])          # doctest: +SKIP
    >>> info["shield"]["level"]                                             # doctest: +SKIP
    'none'
    """

    def __init__(
        self,
        env: gym.Env,
        shield: str | Shield = "fastslam",
        *,
        nonfinite_action: str = "raise",
        **params: Any,
    ) -> None:
        if nonfinite_action not in NONFINITE_ACTIONS:
            raise ConfigError(f"nonfinite_action: must be 'raise' or 'hover', got {nonfinite_action!r}")
        if not isinstance(env, gym.Env):
            raise TypeError(f"env: expected a gymnasium.Env, got {type(env).__name__}")
        space = env.action_space
        if not (isinstance(space, gym.spaces.Box) and space.shape == (4,)):
            raise ConfigError(f"env: expected an action space Box(-1, 1, (4,)), got {space}")
        base = env.unwrapped
        if not isinstance(base, QuadrotorEnv):
            raise ConfigError(f"env: expected a SafeTeleop env (a QuadrotorEnv), got {type(base).__name__}")
        if isinstance(shield, str):
            # Everything the env knows and the shield takes by name, unless given.
            accepted = shield_parameters(shield)
            for key, value in env_context(base).items():
                if key in accepted:
                    params.setdefault(key, value)
            shield_obj = make_shield(shield, base.layout, **params)
        elif isinstance(shield, Shield):
            if params:
                raise ConfigError(
                    f"{sorted(params)[0]}: parameters are for a shield given by name, not a Shield instance"
                )
            shield_obj = shield
        else:
            raise TypeError(f"shield: expected a shield name or a Shield, got {type(shield).__name__}")
        super().__init__(env)
        self.shield = shield_obj
        self.nonfinite_action = nonfinite_action
        self._frame = None
        self.last_decision: Decision | None = None

    # ------------------------------------------------------------------ gymnasium API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None and callable(getattr(self.shield, "seed", None)):
            self.shield.seed(int(seed))
        # Optional members of the Shield protocol (shields.base.Shield).
        if callable(getattr(self.shield, "observe_world", None)):
            self.shield.observe_world(self.env.unwrapped.world)
        self._truth()
        self._frame = info["sensors"]
        self.shield.reset(self._frame)
        self.last_decision = None
        info["shield"] = Decision(shield=self.shield.name, applied_action=np.zeros(4, np.float32)).as_info()
        return obs, info

    def step(self, action):
        if self._frame is None:
            raise gym.error.ResetNeeded("ShieldWrapper: call reset() before step()")
        if self.nonfinite_action == "raise":
            check_action(action)  # the env's own check, before the shield could turn it into hover
        decision = self.shield.step(self._frame, action)
        applied = np.asarray(decision.applied_action, dtype=np.float32)
        values = applied.tolist()
        if applied.shape != (4,) or not all(map(math.isfinite, values)):
            # Nothing non-finite reaches the vehicle, whatever a user-supplied shield returns.
            applied = np.zeros(4, dtype=np.float32)
        elif max(values) > 1.0 or min(values) < -1.0:
            applied = np.clip(applied, -1.0, 1.0)
        obs, reward, terminated, truncated, info = self.env.step(applied)
        self._frame = info["sensors"]
        self._truth()
        self.last_decision = decision
        info["shield"] = decision.as_info()
        return obs, reward, terminated, truncated, info

    def _truth(self) -> None:
        if uses_ground_truth(self.shield):
            observe_truth(self.shield, self.env.unwrapped.backend.ground_truth())

    # ------------------------------------------------------------------ rendering

    def live_view(self, size: int = 480, half_extent: float = 8.0) -> np.ndarray:
        """The top-down live view of the shield (H, W, 3) uint8 (:mod:`shields.live_view`)."""
        from shields.live_view import LiveViewState, render_live_view

        state = LiveViewState.from_shield(self.shield)
        return render_live_view(state, size=size, half_extent=half_extent)

    def render(self):
        """The env's image, whatever the shield (``render_mode="rgb_array"``: the chase camera).

        The shield's own top-down view is :meth:`live_view` (through ``gym.make``'s wrappers:
        ``env.get_wrapper_attr("live_view")()``).
        """
        return self.env.render()
