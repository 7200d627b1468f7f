"""The immutable shoulder model and its per-evaluation workspace.

A :class:`Model` is what a study never changes: the Pinocchio skeleton (thorax,
clavicle, scapula, humerus, ulna, radius), the bony landmarks, the thorax
ellipsoid with the scapular contact points, the joints' conventions and ranges,
and the subject it was scaled to. A :class:`Data` is a workspace made from it by
:meth:`Model.create_data`, as Pinocchio pairs ``pin.Model`` and ``pin.Data``.

Frames
------
Every body frame has ISB-oriented axes (x anterior, y up, z lateral, right arm)
with the origins of the DAS4 data set (see ``docs/data.md``); the world frame is
the thorax frame, gravity points along its -y axis. The anatomical ISB frames of
Wu et al. (2005), built from the landmarks, are extra model frames named
``thorax_isb``, ``clavicle_isb``, ``scapula_isb`` and ``humerus_isb``.

Joints
------
``sc`` and ``ac`` are spherical (nq 4, nv 3), ``gh`` is a free-flyer (nq 7, nv 6)
whose parent frame is the centre of the glenoid sphere and whose child frame is
the centre of the humeral head, so its translation is the head displacement d of
Quental et al. (2016); ``hu`` and ``ru`` are revolute. nq = 17, nv = 14.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np
import pinocchio as pin

from shoulder._util import frozen
from shoulder.model.muscle_set import Calibration, MuscleSet

BODIES = ("thorax", "clavicle", "scapula", "humerus", "ulna", "radius")
"""The six bodies, in tree order."""

GRAVITY_M_S2 = 9.81
"""Gravitational acceleration, along the thorax's -y axis."""

PAPER_SUBJECT_MASS_KG = 75.0
PAPER_SUBJECT_HEIGHT_M = 1.79
"""The subject of Quental et al. (2016): male, 25 years, 179 cm, 75 kg."""

LANDMARKS = ("IJ", "C7", "T8", "PX", "SC", "AC", "AA", "TS", "AI", "GH", "EL", "EM")
"""The bony landmarks every model carries (ISB, Wu et al. 2005), as points and as frames of the same name."""

JOINT_RANGE_MARGIN_RAD = np.deg2rad(10.0)
"""How far beyond DAS4's coordinate ranges a joint may go before a motion is rejected.

DAS4's ranges bound the simulations of its authors rather than anatomy: its SC
axial rotation, for one, starts at exactly 0° (its resting value is 33°), while
the Ludewig et al. (2009) rhythm, extrapolated to 13° of elevation, asks for
-3.8° there. The range check is there to catch wrong input (units, conventions),
so each DAS4 bound is widened by this margin (``docs/motion.md``).
"""


@dataclass(frozen=True)
class Subject:
    """Body mass and stature of a subject."""

    mass_kg: float
    height_m: float


@dataclass(frozen=True)
class Point:
    """A point fixed in a body: ``position`` (3,) in metres, in that body's frame."""

    body: str
    position: np.ndarray


@dataclass(frozen=True)
class Ellipsoid:
    """An ellipsoid with axes along its body's axes: ``centre`` (3,) and ``radii`` (3,), metres."""

    body: str
    centre: np.ndarray
    radii: np.ndarray


@dataclass(frozen=True)
class Joint:
    """A joint's conventions.

    ``sequence`` is the ISB Euler sequence of the joint's relative rotation (child
    body frame in parent body frame), ``None`` for a revolute joint.
    ``range_rad`` (k, 2) bounds those angles
    (k = 3, or 1 for a revolute joint): DAS4's ranges widened by
    :data:`JOINT_RANGE_MARGIN_RAD` at each end. ``idx_q``/``idx_v`` and
    ``nq``/``nv`` locate the joint in q and v.
    """

    name: str
    parent: str
    child: str
    kind: str
    sequence: str | None
    range_rad: np.ndarray
    default_rad: np.ndarray
    idx_q: int
    idx_v: int
    nq: int
    nv: int


def support_mask(pm: pin.Model, joint: int) -> np.ndarray:
    """(nv,) 1.0 on the velocity coordinates of ``joint`` and of the joints between it and the root."""
    mask = np.zeros(pm.nv)
    for j in pm.supports[joint]:
        if j > 0:
            mask[pm.joints[j].idx_v : pm.joints[j].idx_v + pm.joints[j].nv] = 1.0
    return mask


@dataclass(frozen=True, eq=False)
class Model:
    """The shoulder model: treat it and its ``pin_model`` as read-only.

    Build it with :func:`load_model`; get a workspace with :meth:`create_data`.
    """

    pin_model: pin.Model
    subject: Subject
    reference_subject: Subject
    length_scale: float
    mass_scale: float
    joints: Mapping[str, Joint]
    landmarks: Mapping[str, Point]
    thorax: Ellipsoid
    contact_points: Mapping[str, Point]
    conoid: Mapping[str, Point]
    isb_frames: Mapping[str, pin.SE3]
    urdf_path: Path
    data_path: Path
    data_hash: str
    source: Mapping[str, str] = field(default_factory=dict)
    muscle_set: MuscleSet | None = None
    p_radius_hand: np.ndarray = field(default_factory=lambda: frozen(np.zeros(3)))
    markers: Mapping[str, Point] = field(default_factory=lambda: MappingProxyType({}))
    """Markers added by the user (:func:`shoulder.model.markers.with_markers`), positions scaled to the subject."""

    @cached_property
    def body_joint_ids(self) -> tuple[int, ...]:
        """Pinocchio joint index of each body of :data:`BODIES` (0 for the thorax)."""
        return tuple(self.pin_model.frames[self.frame_id(b)].parentJoint for b in BODIES)

    @cached_property
    def body_support_mask(self) -> np.ndarray:
        """(nbody, nv): 1 where a velocity coordinate moves the body of :data:`BODIES`, else 0.

        Pinocchio's ``data.J`` after ``computeJointJacobians`` times row b of this mask is body b's
        WORLD Jacobian (what ``getJointJacobian(..., WORLD)`` returns), for all bodies at once.
        """
        mask = np.array([support_mask(self.pin_model, j) for j in self.body_joint_ids])
        mask.setflags(write=False)
        return mask

    @property
    def calibration(self) -> Calibration | None:
        """How the muscle set's fibre and tendon lengths were calibrated (None: DAS4's values, or no muscles)."""
        return None if self.muscle_set is None else self.muscle_set.calibration

    @property
    def bundles(self) -> tuple[str, ...]:
        """Names of the muscle bundles, in the order of every per-bundle array."""
        return () if self.muscle_set is None else self.muscle_set.bundles

    @property
    def muscles(self) -> tuple[str, ...]:
        """Names of the muscles."""
        return () if self.muscle_set is None else self.muscle_set.muscles

    @property
    def bundle_muscle(self) -> tuple[str, ...]:
        """The muscle of each bundle."""
        return () if self.muscle_set is None else self.muscle_set.bundle_muscle

    def muscle_totals(self, per_bundle) -> np.ndarray:
        """Per-muscle sums (..., n_muscles) of per-bundle values (..., nb), such as forces in N."""
        return self.muscle_set.muscle_totals(per_bundle)

    @property
    def nq(self) -> int:
        """Size of a configuration q (17)."""
        return self.pin_model.nq

    @property
    def nv(self) -> int:
        """Size of a velocity v, i.e. the number of degrees of freedom (14)."""
        return self.pin_model.nv

    def create_data(self) -> "Data":
        """A new workspace for this model."""
        return Data(self)

    def frame_id(self, name: str) -> int:
        """Pinocchio frame index of ``name``; raises KeyError with the known names."""
        if not self.pin_model.existFrame(name):
            known = ", ".join(f.name for f in self.pin_model.frames)
            raise KeyError(f"no frame {name!r} in the model; frames are: {known}")
        return self.pin_model.getFrameId(name)

    def neutral(self) -> np.ndarray:
        """The configuration with every body frame parallel to the thorax and d = 0, (nq,)."""
        return pin.neutral(self.pin_model)

    @cached_property
    def q_names(self) -> tuple[str, ...]:
        """Names of the nq configuration coordinates."""
        parts = {
            "spherical": ("qx", "qy", "qz", "qw"),
            "free_flyer": ("x", "y", "z", "qx", "qy", "qz", "qw"),
            "revolute": ("angle",),
        }
        return tuple(f"{j.name}_{p}" for j in self.joints.values() for p in parts[j.kind])

    @cached_property
    def v_names(self) -> tuple[str, ...]:
        """Names of the nv velocity coordinates (angular ones about the child body's axes)."""
        parts = {
            "spherical": ("wx", "wy", "wz"),
            "free_flyer": ("vx", "vy", "vz", "wx", "wy", "wz"),
            "revolute": ("angle",),
        }
        return tuple(f"{j.name}_{p}" for j in self.joints.values() for p in parts[j.kind])


class Data:
    """Per-evaluation workspace of a :class:`Model`: Pinocchio's ``pin.Data`` and buffers."""

    def __init__(self, model: Model):
        self.pin_data = model.pin_model.createData()
        self.model_hash = model.data_hash  # which model this workspace belongs to
        self.wrap_state: dict = {}  # warm starts of the reference (numpy) wrapping, from the last evaluation
        self.paths = None  # the compiled paths' buffers and warm starts (shoulder.kernels.native.PathWorkspace), made on first use
