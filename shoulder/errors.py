"""Exceptions raised by shoulder.

Every error a user can cause (a bad file, an impossible motion, a pose the model
cannot take) is a subclass of :class:`ShoulderError`, and its message names the
file, column or frame at fault and says what would fix it.
"""

from __future__ import annotations


class ShoulderError(Exception):
    """Base class of every error raised by shoulder on purpose."""


class GeometryError(ShoulderError, ValueError):
    """Degenerate or invalid geometric input (coincident landmarks, a non-rotation matrix, ...)."""


class DataFileError(ShoulderError, ValueError):
    """A model data file (URDF, its JSON companion, a mesh) is missing or malformed."""


class MotionError(ShoulderError, ValueError):
    """A motion is malformed: NaN, non-increasing time, a missing column, wrong units."""


class JointRangeError(MotionError):
    """A joint angle of a motion lies outside that joint's range."""


class MarkerMapError(MotionError):
    """A marker map is malformed, or does not fit the model or the marker file (names the file and label)."""


class UndeterminedCoordinateWarning(UserWarning):
    """Inverse kinematics holds coordinates that no mapped marker determines (names them and their values)."""


class ConstraintError(ShoulderError, RuntimeError):
    """A pose cannot satisfy the model's constraints (the scapula cannot reach the thorax)."""


class InfeasibleFrame(ShoulderError, RuntimeError):
    """No activations in [0, 1] balance a frame, or a GH contact iteration does not converge.

    The message names the frame, its time, the coordinate with the largest residual and the residual.
    """


class SolverError(ShoulderError, RuntimeError):
    """The QP solver failed on a frame that is not shown to be infeasible (names the frame and the status)."""


class HillError(ShoulderError, ValueError):
    """Invalid Hill-muscle parameters or inputs (a non-positive force, a NaN length, ...)."""


class NativeFallbackWarning(UserWarning):
    """The compiled kernels cannot be built or loaded, so their numpy twins run (same results, slower).

    Issued once per process, by :func:`shoulder.kernels.native.available`; the message gives the reason and what to install.
    """
