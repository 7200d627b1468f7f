"""Shoulder rhythm and the frontal-plane abduction of Quental et al. (2016).

The clavicle and scapula follow the humerus by a rhythm fitted to the bone-pin
measurements of Ludewig et al. (2009) for elevation in the frontal plane. Their
table (``RHYTHM_TABLE``) is in Y-X-Z Euler angles of the segment relative to the
thorax, and its stored signs are already those of the ISB conventions
(Wu et al. 2005) for a right shoulder, as this reasoning about each axis shows
(x anterior, y up, z lateral; a positive rotation turns by the right-hand rule):

* Y, protraction: +Y turns the segment's lateral z axis toward anterior, which is
  protraction. The scapula's +31° is its internal rotation; the clavicle's -31° to
  -44° is retraction.
* X: +X turns the lateral z axis downward. For the clavicle -14° to -20° is
  elevation; for the scapula -16° to -46° is upward rotation (the acromion rises).
* Z: +Z turns the segment's y axis backward. For the scapula -10° is anterior tilt
  and +4° posterior tilt; for the clavicle +3° to +25° is posterior axial rotation.

These match the magnitudes and trends that paper describes (``docs/motion.md``).
Each angle is fitted by least squares as a polynomial in humerothoracic elevation
(degree 1 by default: four rows, and the abduction extrapolates below 30°).

References
----------
Ludewig PM, Phadke V, Braman JP, Hassett DR, Cieminski CJ, LaPrade RF. Motion of
the shoulder complex during multiplanar humeral elevation. J Bone Joint Surg Am
91(2):378-389, 2009.
Wu G, van der Helm FCT, Veeger HEJ, et al. ISB recommendation on definitions of
joint coordinate systems of various joints for the reporting of human joint
motion - Part II: shoulder, elbow, wrist and hand. J Biomech 38(5):981-992, 2005.
Quental C, Folgado J, Ambrósio J, Monteiro J. A new shoulder model with a
biologically inspired glenohumeral joint. Med Eng Phys 38(9):969-977, 2016.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from shoulder.kinematics.motion import ANGLE_NAMES, Motion, motion_from_angles
from shoulder.model import Model, load_model

RHYTHM_TABLE_ELEVATION_DEG = np.array([30.0, 60.0, 90.0, 120.0])
RHYTHM_TABLE_DEG = {
    # Ludewig et al. 2009, frontal-plane elevation; columns in ANGLE_NAMES order.
    "clavicle_y": [-31.3, -37.3, -40.6, -44.0],
    "clavicle_x": [-14.3, -16.8, -18.1, -19.5],
    "clavicle_z": [3.1, 8.6, 15.8, 24.8],
    "scapula_y": [31.2, 30.5, 30.8, 30.6],
    "scapula_x": [-15.6, -26.5, -36.5, -46.4],
    "scapula_z": [-10.2, -6.1, -2.1, 3.8],
}
"""The girdle angles of the rhythm, degrees, at the elevations of ``RHYTHM_TABLE_ELEVATION_DEG``."""


@lru_cache(maxsize=8)
def rhythm_polynomials(degree: int = 1) -> dict[str, np.polynomial.Polynomial]:
    """Least-squares polynomial (in elevation, rad → rad) of each girdle angle of the rhythm."""
    if degree not in (1, 2, 3):
        raise ValueError(f"degree={degree!r}: the rhythm table has four rows, so the degree must be 1, 2 or 3")
    x = np.deg2rad(RHYTHM_TABLE_ELEVATION_DEG)
    return {
        name: np.polynomial.Polynomial.fit(x, np.deg2rad(values), degree).convert()
        for name, values in RHYTHM_TABLE_DEG.items()
    }


def girdle_rhythm(elevation, elevation_rate=None, elevation_acceleration=None, *, degree: int = 1):
    """Girdle angles, rates and accelerations following humerothoracic elevation.

    Parameters
    ----------
    elevation : array_like, shape (n,)
        Humerothoracic elevation, rad (positive when raising the arm).
    elevation_rate, elevation_acceleration : array_like, shape (n,), optional
        Its time derivatives (rad/s, rad/s²); zero where omitted.
    degree : int
        Degree of the fitted polynomials.

    Returns
    -------
    angles, rates, accelerations : ndarray, shape (n, 6)
        The clavicle and scapula columns of :data:`shoulder.kinematics.motion.ANGLE_NAMES`.
    """
    e = np.atleast_1d(np.asarray(elevation, float))
    de = np.zeros_like(e) if elevation_rate is None else np.asarray(elevation_rate, float)
    dde = np.zeros_like(e) if elevation_acceleration is None else np.asarray(elevation_acceleration, float)
    polys = rhythm_polynomials(degree)
    cols = list(RHYTHM_TABLE_DEG)
    p = np.stack([polys[c](e) for c in cols], 1)
    d1 = np.stack([polys[c].deriv(1)(e) for c in cols], 1)
    d2 = np.stack([polys[c].deriv(2)(e) for c in cols], 1)
    return p, d1 * de[:, None], d2 * (de**2)[:, None] + d1 * dde[:, None]


def quintic_time_law(t, duration_s: float):
    """s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ for τ = t/T, and its first two time derivatives.

    Zero velocity and acceleration at both ends.
    """
    tau = np.asarray(t, float) / duration_s
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / duration_s
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / duration_s**2
    return s, ds, dds


@lru_cache(maxsize=1)
def _default_model() -> Model:
    return load_model()


def arm_posture(elevation, plane_deg, axial_rotation_deg, elbow_flexion_deg, forearm_pronation_deg, *, rhythm_degree: int = 1) -> np.ndarray:
    """The angles (n, 11) of :data:`ANGLE_NAMES` of arm postures: humerothoracic ``elevation`` (n,) rad with the girdle
    following :func:`girdle_rhythm`, the humerus's plane of elevation and axial rotation, elbow flexion and forearm
    pronation (degrees, scalars or (n,))."""
    e = np.atleast_1d(np.asarray(elevation, float))
    angles = np.zeros((len(e), len(ANGLE_NAMES)))
    angles[:, :6] = girdle_rhythm(e, degree=rhythm_degree)[0]
    angles[:, ANGLE_NAMES.index("humerus_y")] = np.deg2rad(plane_deg)
    angles[:, ANGLE_NAMES.index("humerus_x")] = -e  # ISB: elevation is a negative X rotation
    angles[:, ANGLE_NAMES.index("humerus_yy")] = np.deg2rad(axial_rotation_deg)
    angles[:, ANGLE_NAMES.index("elbow_flexion")] = np.deg2rad(elbow_flexion_deg)
    angles[:, ANGLE_NAMES.index("forearm_pronation")] = np.deg2rad(forearm_pronation_deg)
    return angles


def abduction(
    start_deg: float = 13.0,
    stop_deg: float = 109.0,
    duration_s: float = 3.0,
    rate_hz: float = 100.0,
    *,
    model: Model | None = None,
    plane_deg: float = 0.0,
    axial_rotation_deg: float = 0.0,
    elbow_flexion_deg: float = 0.0,
    forearm_pronation_deg: float = 90.0,
    rhythm_degree: int = 1,
) -> Motion:
    """Humerothoracic elevation in the frontal plane (the motion of Quental et al. 2016).

    The elevation goes from ``start_deg`` to ``stop_deg`` by a quintic time law
    (zero velocity and acceleration at both ends), sampled at ``rate_hz`` over
    ``duration_s`` (both ends included). The clavicle and scapula follow
    :func:`girdle_rhythm`; the scapula is then put on the thorax (its protraction and tilt
    are solved, see :mod:`shoulder.kinematics.motion`). The humerus's orientation relative to
    the thorax is exactly the one asked: plane of elevation ``plane_deg`` (0 is the
    frontal plane), elevation, axial rotation ``axial_rotation_deg``. The elbow is
    extended (``elbow_flexion_deg`` = 0) and the forearm neutral
    (``forearm_pronation_deg`` = 90, midway between DAS4's supinated 0 and pronated
    range end).

    Returns
    -------
    Motion
    """
    for name, value in (("duration_s", duration_s), ("rate_hz", rate_hz)):
        if not np.isfinite(value) or value <= 0:
            raise ValueError(f"{name}={value!r}: must be a positive number")
    for name, value in (("start_deg", start_deg), ("stop_deg", stop_deg)):
        if not np.isfinite(value) or not 0.0 <= value <= 180.0:
            raise ValueError(f"{name}={value!r}: humerothoracic elevation must lie between 0 and 180 degrees")
    model = _default_model() if model is None else model
    n = int(round(duration_s * rate_hz)) + 1
    t = np.linspace(0.0, duration_s, n)
    s, ds, dds = quintic_time_law(t, duration_s)
    span = np.deg2rad(stop_deg - start_deg)
    e = np.deg2rad(start_deg) + span * s
    de, dde = span * ds, span * dds

    angles = arm_posture(e, plane_deg, axial_rotation_deg, elbow_flexion_deg, forearm_pronation_deg, rhythm_degree=rhythm_degree)
    rates, accelerations = np.zeros_like(angles), np.zeros_like(angles)
    _, rates[:, :6], accelerations[:, :6] = girdle_rhythm(e, de, dde, degree=rhythm_degree)
    hx = ANGLE_NAMES.index("humerus_x")
    rates[:, hx], accelerations[:, hx] = -de, -dde  # ISB: elevation is a negative X rotation
    source = f"shoulder.abduction(start_deg={start_deg}, stop_deg={stop_deg}, duration_s={duration_s}, rate_hz={rate_hz})"
    return motion_from_angles(model, t, angles, rates, accelerations, source=source)


REFERENCE_ELEVATIONS_DEG = tuple(float(e) for e in np.arange(10.0, 121.0, 10.0))
REFERENCE_PLANES_DEG = (0.0, 30.0, 60.0, 90.0)
REFERENCE_AXIAL_ROTATIONS_DEG = (-30.0, 0.0, 30.0)
REFERENCE_ELBOW_FLEXIONS_DEG = (0.0,)


def reference_postures(
    model: Model,
    *,
    elevations_deg=REFERENCE_ELEVATIONS_DEG,
    planes_deg=REFERENCE_PLANES_DEG,
    axial_rotations_deg=REFERENCE_AXIAL_ROTATIONS_DEG,
    elbow_flexions_deg=REFERENCE_ELBOW_FLEXIONS_DEG,
    forearm_pronation_deg: float = 90.0,
) -> Motion:
    """Static postures spanning the shoulder's range of motion, one frame each (for the muscle calibration).

    Every combination of humerothoracic elevation (10° to 120°, the range of the rhythm's
    bone-pin data, Ludewig et al. 2009, extended toward the arm at the side), plane of elevation
    (0° frontal to 90° sagittal, every 30°) and axial rotation (±30°); the elbow extended and the
    forearm in mid pronation, the arm posture of the data set. The girdle follows
    :func:`girdle_rhythm` and the scapula is put on the thorax. Frames are 1 s apart: the rates
    they imply mean nothing (the postures are static).

    The elbow is not flexed by default: with a rigid tendon, a 0-135° elbow range centres the
    elbow flexors' fibres at mid-flexion and leaves them at 1.5-1.65 optimal lengths at full
    extension, where the short head of biceps alone then carries 766 N of passive force
    throughout an unloaded abduction (measured; docs/muscles.md, "Calibration").
    """
    grid = np.array(np.meshgrid(elevations_deg, planes_deg, axial_rotations_deg, elbow_flexions_deg, indexing="ij")).reshape(4, -1).T
    angles = arm_posture(np.deg2rad(grid[:, 0]), grid[:, 1], grid[:, 2], grid[:, 3], forearm_pronation_deg)
    zeros = np.zeros_like(angles)
    source = (
        f"shoulder.kinematics.reference_postures: elevation {min(elevations_deg):g}-{max(elevations_deg):g} deg, "
        f"planes {', '.join(f'{p:g}' for p in planes_deg)} deg, axial rotation {', '.join(f'{a:g}' for a in axial_rotations_deg)} deg, "
        f"elbow flexion {', '.join(f'{f:g}' for f in elbow_flexions_deg)} deg ({len(grid)} postures)"
    )
    return motion_from_angles(model, np.arange(len(grid), dtype=float), angles, zeros, zeros, source=source)
