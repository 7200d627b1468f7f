"""Kinematics: the scapulothoracic constraint, motions from angles, ISB angles, the shoulder rhythm."""

from shoulder.kinematics.angles import humerothoracic_angles_deg, isb_angles_deg
from shoulder.kinematics.motion import (
    ANGLE_NAMES,
    Motion,
    check_joint_ranges,
    joint_angles,
    motion_from_angles,
)
from shoulder.kinematics.rhythm import (
    abduction,
    girdle_rhythm,
    quintic_time_law,
    reference_postures,
)
from shoulder.kinematics.scapulothoracic import (
    scapulothoracic_bias,
    scapulothoracic_jacobian,
    scapulothoracic_residual,
)

__all__ = [
    "ANGLE_NAMES", "Motion", "abduction", "check_joint_ranges", "girdle_rhythm", "humerothoracic_angles_deg",
    "isb_angles_deg", "joint_angles", "motion_from_angles", "quintic_time_law", "reference_postures", "scapulothoracic_bias",
    "scapulothoracic_jacobian", "scapulothoracic_residual",
]  # fmt: skip
