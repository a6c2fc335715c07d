"""Spacing tests share one bounded budget per world; the bounding-circle shortcut changes no answer."""

from __future__ import annotations

import copy

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safeteleop_gym.errors import WorldGenerationError
from safeteleop_gym.worlds import footprints as fp
from safeteleop_gym.worlds import load_world
from safeteleop_gym.worlds.procedural import MAX_WORK, Placement
from safeteleop_gym.worlds.registry import world_spec
from safeteleop_gym.worlds.world import Box, Cylinder

coord = st.floats(-10, 10)
size = st.floats(0.05, 3.0)


@st.composite
def footprints(draw):
    if draw(st.booleans()):
        return fp.cylinder_footprint(Cylinder([draw(coord), draw(coord), 1.0], draw(size), 2.0))[0]
    box = Box([draw(coord), draw(coord), 1.0], [draw(size), draw(size), 1.0], draw(st.floats(-3.2, 3.2)))
    return fp.box_footprint(box)[0]


@settings(max_examples=200, deadline=None)
@given(placed=st.lists(footprints(), max_size=8), new=footprints(), gap=st.floats(0.0, 4.0))
def test_the_shortcut_gives_the_exact_answer(placed, new, gap):
    brute = all(fp.footprint_distance(new, other) >= gap for other in placed)
    assert Placement([(f, None) for f in placed], "hint").clear(new, gap) == brute


@pytest.mark.parametrize(("count", "attempts"), [(50, 10_000), (1000, 100_000)])
def test_crowded_clutter_runs_out_of_its_budget_with_a_clear_error(count, attempts):
    """The attack: 50+50 obstacles at max_attempts=1e4 took 142 s per reset, 1000+1000 at 1e5 more."""
    spec = copy.deepcopy(world_spec("clutter"))
    proc = spec["procedural"]
    proc["boxes"]["count"], proc["cylinders"]["count"], proc["max_attempts"] = count, count, attempts
    with pytest.raises(
        WorldGenerationError, match=rf"spacing tests ran out of their budget \({MAX_WORK} units\)"
    ):
        load_world(spec).realize(0)
