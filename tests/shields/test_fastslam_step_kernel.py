"""The fastslam shield's step after the update in one kernel (``window_and_decide``) against its
Python twin (``use_kernel = False``: ``map_classes`` then ``DecisionBlock.decide``), on flights."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import safeteleop_gym
from shields.base import _FIELD_NAMES
from shields.fastslam_shield import FastSLAMShield


def _same(a, b) -> None:
    for name in _FIELD_NAMES:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), name
        elif isinstance(x, float):
            same_sign = math.copysign(1, x) == math.copysign(1, y)
            assert (math.isnan(x) and math.isnan(y)) or (x == y and same_sign), name
        else:
            assert x == y, name


@pytest.mark.parametrize(("world", "seed"), [("room", 3), ("forest", 4), ("clutter", 5)])
def test_kernel_step_equals_the_python_step(world, seed):
    env = gym.make(safeteleop_gym.ENV_ID, world=world, task="goal", shield="fastslam", split="train")
    try:
        wrapper = env
        while not hasattr(wrapper, "shield"):
            wrapper = wrapper.env
        fast = wrapper.shield
        ran = []
        kernel_step = fast._kernel_step

        def counted(*args):
            d = kernel_step(*args)
            ran.append(d is not None)
            return d

        fast._kernel_step = counted
        twin = FastSLAMShield(fast.layout, fast.config)
        twin.use_kernel = False
        twin.block.use_kernel = False
        rng = np.random.default_rng(seed)
        env.reset(seed=seed)
        twin.seed(seed)
        twin.reset(wrapper._frame)
        fast_grid = None
        action = rng.uniform(-1, 1, 4)
        for i in range(150):
            if i % 15 == 0:
                action = rng.uniform(-1.2, 1.2, 4)
            frame = wrapper._frame
            b = twin.step(frame, action)
            _, _, term, trunc, _ = env.step(action)
            _same(fast.last_decision, b)
            fast_grid = fast.last_grid
            assert fast_grid.data.tobytes() == twin.last_grid.data.tobytes()
            assert fast_grid.origin.tobytes() == twin.last_grid.origin.tobytes()
            assert fast._control.tobytes() == twin._control.tobytes()
            if term or trunc:
                break
        assert sum(ran) >= 0.9 * len(ran) > 0
    finally:
        env.close()
