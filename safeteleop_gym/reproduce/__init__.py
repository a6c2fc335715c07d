"""Reproduce Mendes & Ventura, "Safe Teleoperation of a Quadrotor Using FastSLAM": Fig. 6-12 and Table I.

``safeteleop reproduce --out DIR`` (:mod:`.cli`) runs every experiment with the paper's parameters
and writes ``DIR/paper_results.json`` and ``DIR/fig6.png`` ... ``fig13.png``, ``table1_sweep.png``;
``docs/paper-reproduction.md`` puts the results beside the paper's.

=================== ============================================================================
:mod:`.scenario1`   Fig. 6-7: full speed at a wall beyond sonar range (``paper-wall``)
:mod:`.scenario2`   Fig. 8-9: approach, follow, separate, re-approach (``paper-wall-follow``)
:mod:`.real_world`  Fig. 10-12: FastSLAM on ``paper-real`` readings at hand-placed poses, random walk
:mod:`.table1`      Table I: five stages of the decision block, over drawn poses (and hand-placed)
:mod:`.hand_placed` sensor frames at poses placed by hand (motors off), from the simulator's models
:mod:`.figures`     the figures
=================== ============================================================================
"""

from __future__ import annotations

PAPER: dict = {
    "scenario1": {"collision": False, "stop_distance_m": 1.3, "time_wall_found_s": 7.0},
    "scenario2": {"collision": False, "second_stop_farther_than_first": True},
    "real_world": {"runs": 10, "sigma_x": 0.3, "sigma_y": 0.3, "sigma_z": 0.0, "num_particles": 10},
    "table1": {
        "d_reactive": [3.0, None, None, 2.0, None],
        "d_mapping": [3.25, 2.34, 1.38, 2.28, 1.11],
        "class": ["U", "U", "U", "O", "O"],
        "decision": ["User", "User", "Override", "User", "Override"],
    },
}
"""What the paper reports (section III, IV and Table I), for side-by-side comparison."""

EXPERIMENTS = ("scenario1", "scenario2", "real_world", "table1", "table1_hand_placed")

__all__ = ["EXPERIMENTS", "PAPER"]
