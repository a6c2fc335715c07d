"""The fastslam shield's step after the update in one kernel (``window_and_decide``) against its
Python twin (``use_kernel = False``: ``map_classes`` then ``DecisionBlock.decide``), on flights."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import safeteleop_gym
from shields.fastslam_shield import FastSLAMShield


@pytest.mark.parametrize(("world", "seed"), [("room", 3), ("forest", 4), ("clutter", 5)])
def test_kernel_step_equals_the_python_step(world, seed, same_decision, kernel_calls):
    env = gym.make(safeteleop_gym.ENV_ID, world=world, task="goal", shield="fastslam", split="train")
    try:
        wrapper = env
        while not hasattr(wrapper, "shield"):
            wrapper = wrapper.env
        fast = wrapper.shield
        ran = kernel_calls(fast, "_kernel_step")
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
            same_decision(fast.last_decision, b)
            fast_grid = fast.last_grid
            assert fast_grid.data.tobytes() == twin.last_grid.data.tobytes()
            assert fast_grid.origin.tobytes() == twin.last_grid.origin.tobytes()
            assert fast._control.tobytes() == twin._control.tobytes()
            if term or trunc:
                break
        assert sum(ran) >= 0.9 * len(ran) > 0
    finally:
        env.close()
