"""Surface slope of a height grid from central differences (the tile report's statistic).

The planning slope (thesis eq. 3.2, the steepest way to one of the 8 neighbours) is
:func:`mission.features.slope_map_deg`; this one is the tilt of the local tangent plane, which a
tile report and the sensed-versus-true comparison quote as "the slope of the tile".
"""

from __future__ import annotations

import numpy as np


def gradient_slope_deg(height: np.ndarray, dx: float, dy: float | None = None) -> np.ndarray:
    """Surface slope in degrees per cell from central differences (one-sided at the edges).

    ``dx``/``dy`` are the true cell sides in metres (x along columns, y along rows).
    """
    gy, gx = np.gradient(np.asarray(height, dtype=np.float64), dx if dy is None else dy, dx)
    return np.degrees(np.arctan(np.hypot(gx, gy)))
