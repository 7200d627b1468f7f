"""The model: what a study never changes (skeleton, muscle set with its calibration), and its workspace Data.

:mod:`.model` holds the records (:class:`Model`, :class:`Data`, :class:`Subject`, ...),
:mod:`.skeleton` builds the Pinocchio tree, :mod:`.muscle_set` and :mod:`.hill_parameters`
read the muscles as data, and :mod:`.loading` assembles them: :func:`load_model`.
"""

from shoulder.model.hill_parameters import HillParameters
from shoulder.model.loading import load_model
from shoulder.model.model import (
    BODIES,
    GRAVITY_M_S2,
    JOINT_RANGE_MARGIN_RAD,
    LANDMARKS,
    PAPER_SUBJECT_HEIGHT_M,
    PAPER_SUBJECT_MASS_KG,
    Data,
    Ellipsoid,
    Joint,
    Model,
    Point,
    Subject,
)
from shoulder.model.muscle_set import MUSCLE_SETS, Calibration, MuscleSet
from shoulder.model.skeleton import HAND_OFFSET_M

__all__ = [
    "BODIES", "GRAVITY_M_S2", "HAND_OFFSET_M", "JOINT_RANGE_MARGIN_RAD", "LANDMARKS", "MUSCLE_SETS",
    "PAPER_SUBJECT_HEIGHT_M", "PAPER_SUBJECT_MASS_KG", "Calibration", "Data", "Ellipsoid", "HillParameters", "Joint",
    "Model", "MuscleSet", "Point", "Subject", "load_model",
]  # fmt: skip
