"""The viewer's fixed colours and colour scales (pure numpy; the same for every scene and study)."""

from __future__ import annotations

import numpy as np

BONE_COLOUR = 0xE8DCC4
GLENOID_COLOUR = 0x6FA8DC
ARROW_COLOUR = 0xFFC000
INSET_PATH_COLOUR = 0x202020
TUBE_RADIUS_M = 0.0015
PRESSURE_MAX_MPA = 10.0
"""Default top of the pressure colour scale, MPa (the finite-element peak at 90° abduction of Forcades Pujol et al. (2014) is 7.3 MPa)."""
PRESSURE_STOPS = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
"""The pressure scale's colours at 0, ¼, ½, ¾ and 1 of ``pressure_max_MPa``: blue, cyan, green, yellow, red."""
NO_FIELD_COLOUR = np.array([0.8, 0.8, 0.8])
"""Tiles of a frame without a pressure field (off the cap, or not carried): light grey, uncoloured."""
RIM_COLOUR = np.array([0.25, 0.25, 0.25])
NO_FIELD_RIM_COLOUR = np.array([1.0, 0.0, 1.0])
"""The rim outline turns magenta in a frame without a pressure field: the mark of such frames."""
CAP_BASE_COLOUR = 0xBBBBBB
CENTROID_PATH_COLOUR = 0x000000
CENTROID_MARKER_COLOUR = 0xFFFFFF
CENTROID_MARKER_RADIUS_M = 0.001
PRESSURE_LIFT_M = 3e-4
"""Drawing offsets: the base lies this far behind the tiles (bone side), the centroid path and marker this far in front."""
BACKGROUND_TOP = (0.97, 0.97, 0.96)
BACKGROUND_BOTTOM = (0.78, 0.79, 0.82)
"""The 3-D background, a light grey gradient: blue (idle) muscles and beige bones both stand out on it."""

def activation_colour(activation) -> np.ndarray:
    """The fixed colour scale of the bundles: rgb = (a, 0, 1 − a), a clipped to [0, 1]; shape (..., 3)."""
    a = np.clip(np.asarray(activation, float), 0.0, 1.0)
    return np.stack([a, np.zeros_like(a), 1.0 - a], axis=-1)


def pressure_colour(pressure_MPa, pressure_max_MPa: float = PRESSURE_MAX_MPA) -> np.ndarray:
    """The fixed pressure colour scale, shape (..., 3): 0 blue, ¼ cyan, ½ green, ¾ yellow, ``pressure_max_MPa`` red.

    Linear between the stops (:data:`PRESSURE_STOPS`); pressures are clipped to [0, ``pressure_max_MPa``];
    NaN (no field) gives :data:`NO_FIELD_COLOUR`.
    """
    if not np.isfinite(pressure_max_MPa) or pressure_max_MPa <= 0:
        raise ValueError(f"pressure_max_MPa={pressure_max_MPa!r}: must be a positive number")
    p = np.asarray(pressure_MPa, float)
    x = np.clip(np.nan_to_num(p, nan=0.0) / pressure_max_MPa, 0.0, 1.0)
    grid = np.linspace(0.0, 1.0, len(PRESSURE_STOPS))
    out = np.stack([np.interp(x, grid, PRESSURE_STOPS[:, c]) for c in range(3)], axis=-1)
    return np.where(np.isnan(p)[..., None], NO_FIELD_COLOUR, out)

