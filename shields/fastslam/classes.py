"""Cell classes of the paper's eq. 6, as int8 values equal to the sign of the log-odds.

``P(occ) < 0.5`` (log-odds < 0) is FREE, ``= 0.5`` (log-odds 0, never observed) is UNKNOWN,
``> 0.5`` is OCCUPIED; so ``np.sign(log_odds).astype(np.int8)`` classifies a map.
"""

from __future__ import annotations

import numpy as np

FREE: np.int8 = np.int8(-1)
UNKNOWN: np.int8 = np.int8(0)
OCCUPIED: np.int8 = np.int8(1)

CLASS_LETTERS = {int(FREE): "F", int(UNKNOWN): "U", int(OCCUPIED): "O"}
