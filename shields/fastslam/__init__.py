"""The paper's 3D occupancy-grid FastSLAM (Mendes & Ventura, section II.A, eq. 1-9).

``FastSLAM`` is the filter; ``FREE``/``UNKNOWN``/``OCCUPIED`` are the int8 cell classes of eq. 6
(the sign of a cell's log-odds) that :meth:`FastSLAM.map_classes` returns; they are defined with
:class:`~safeteleop_gym.OccupancyGrid` in :mod:`safeteleop_gym.occupancy_grid` and repeated here
for the maps' users. ``FloorEchoFilter`` (:mod:`.floor_echo`) is the input filter the shield puts
in front of the filter.
"""

from safeteleop_gym.occupancy_grid import CLASS_LETTERS, FREE, OCCUPIED, UNKNOWN
from shields.fastslam.config import FastSLAMParams
from shields.fastslam.filter import FastSLAM

__all__ = ["CLASS_LETTERS", "FREE", "OCCUPIED", "UNKNOWN", "FastSLAM", "FastSLAMParams"]
