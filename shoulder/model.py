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

import dataclasses
import functools
import hashlib
import json
import weakref
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Mapping

import numpy as np
import pinocchio as pin

from . import _resources
from .errors import DataFileError
from .landmarks import clavicle_frame, humerus_frame, scapula_frame, thorax_frame

if TYPE_CHECKING:
    from .calibration import Calibration
    from .muscles import MuscleSet

BODIES = ("thorax", "clavicle", "scapula", "humerus", "ulna", "radius")
"""The six bodies, in tree order."""

GRAVITY_M_S2 = 9.81
"""Gravitational acceleration, along the thorax's -y axis."""

PAPER_SUBJECT_MASS_KG = 75.0
PAPER_SUBJECT_HEIGHT_M = 1.79
"""The subject of Quental et al. (2016): male, 25 years, 179 cm, 75 kg."""

_JOINT_KINDS = {"spherical", "free_flyer", "revolute"}
_LANDMARKS = ("IJ", "C7", "T8", "PX", "SC", "AC", "AA", "TS", "AI", "GH", "EL", "EM")
_GH_TRANSLATION_BOUND_M = 0.05  # finite bounds so that pin.randomConfiguration works

JOINT_RANGE_MARGIN_RAD = np.deg2rad(10.0)
"""How far beyond DAS4's coordinate ranges a joint may go before a motion is rejected.

DAS4's ranges bound the simulations of its authors rather than anatomy: its SC
axial rotation, for one, starts at exactly 0° (its resting value is 33°), while
the Ludewig et al. (2009) rhythm, extrapolated to 13° of elevation, asks for
-3.8° there. The range check is there to catch wrong input (units, conventions),
so each DAS4 bound is widened by this margin (``docs/motion.md``).
"""


def _frozen(a) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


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


def per_model(build):
    """Decorate ``build(key) -> value`` so that it runs once per key object (a Model, a MuscleSet) and the
    value is kept while the key lives: look-ups that a study repeats every frame are done once."""
    cache = weakref.WeakKeyDictionary()

    @functools.wraps(build)
    def get(key):
        value = cache.get(key)
        if value is None:
            value = cache[key] = build(key)
        return value

    return get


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
    muscle_set: "MuscleSet | None" = None
    p_radius_hand: np.ndarray = field(default_factory=lambda: _frozen(np.zeros(3)))
    calibration: "Calibration | None" = None
    markers: Mapping[str, Point] = field(default_factory=lambda: MappingProxyType({}))
    """Markers added by the user (``shoulder.markerset.with_markers``), positions scaled to the subject."""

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
        self.paths = None  # the compiled paths' buffers and warm starts (shoulder.native.PathWorkspace), made on first use


def load_model(
    *,
    mass_kg: float = PAPER_SUBJECT_MASS_KG,
    height_m: float = PAPER_SUBJECT_HEIGHT_M,
    muscles: str | Path | None = "quental",
    calibrate: bool = True,
    urdf: str | Path | None = None,
    data: str | Path | None = None,
    subject: str | Path | None = None,
) -> Model:
    """Load the bundled shoulder model, scaled to a subject.

    Parameters
    ----------
    mass_kg, height_m
        The subject's body mass (kg) and stature (m). The default is the subject of
        Quental et al. (2016). Lengths scale by ``height_m / H_ref`` and masses by
        ``mass_kg / M_ref``, where (M_ref, H_ref) is the DAS4 subject estimated in
        ``docs/data.md``; inertias scale by mass times length squared. Every length
        scales alike: joint centres, centres of mass, landmarks, the thorax
        ellipsoid and the scapular contact points.
    muscles
        The muscle set: ``"quental"`` (21 muscles in 69 bundles, as in Quental et
        al. 2016; the default), ``"delft"`` (every DAS4 shoulder and elbow element,
        138), the path of a muscle-set file, or ``None`` for the skeleton alone.
        See ``docs/muscles.md``.
    calibrate
        Recompute the bundles' tendon slack lengths (and, where needed, optimal
        fibre lengths) so that each fibre is at its optimal length in the middle of
        its range over the paper's abduction (:mod:`shoulder.calibration`). With
        ``False`` DAS4's values are used as they are.
    urdf, data
        Other model files than the bundled ``urdf/shoulder.urdf`` and
        ``urdf/shoulder.json``.
    subject
        A subject file written by ``shoulder scale`` (:mod:`shoulder.scaling`): its
        ``mass_kg`` and ``height_m`` replace the two arguments.

    Returns
    -------
    Model

    References
    ----------
    Quental C, Folgado J, Ambrósio J, Monteiro J. A new shoulder model with a
    biologically inspired glenohumeral joint. Med Eng Phys 38(9):969-977, 2016.
    """
    if subject is not None:
        from .subject_file import read_subject_file

        mass_kg, height_m = read_subject_file(subject)
    for name, value, lo, hi in (("mass_kg", mass_kg, 20.0, 250.0), ("height_m", height_m, 1.0, 2.5)):
        if not np.isfinite(value) or not lo <= value <= hi:
            raise ValueError(f"{name}={value!r} is outside the range this model can be scaled to ({lo} to {hi})")
    urdf_file = Path(urdf) if urdf is not None else _resources.urdf_path()
    data_file = Path(data) if data is not None else _resources.model_data_path()
    raw = _read_model_data(data_file)
    reference = Subject(
        mass_kg=float(raw["reference_subject"]["mass_kg"]),
        height_m=float(raw["reference_subject"]["height_m"]),
    )
    subject = Subject(mass_kg=float(mass_kg), height_m=float(height_m))
    s_len = subject.height_m / reference.height_m
    s_mass = subject.mass_kg / reference.mass_kg

    pin_model, joints = _build_pin_model(urdf_file, data_file, raw["joints"], s_len, s_mass)

    def point(entry, what) -> Point:
        body = entry["body"]
        if body not in BODIES:
            raise DataFileError(f"{data_file}: {what} is fixed in unknown body {body!r}")
        return Point(body=body, position=_frozen(np.asarray(entry["position"], float) * s_len))

    landmarks = {name: point(raw["markers"][name], f"marker {name!r}") for name in _LANDMARKS}
    st = raw["scapulothoracic"]
    if st["ellipsoid"].get("body") != "thorax":
        raise DataFileError(f"{data_file}: the scapulothoracic ellipsoid must be fixed in the thorax, not {st['ellipsoid'].get('body')!r}")
    thorax = Ellipsoid(
        body=st["ellipsoid"]["body"],
        centre=_frozen(np.asarray(st["ellipsoid"]["centre"], float) * s_len),
        radii=_frozen(np.asarray(st["ellipsoid"]["radii"], float) * s_len),
    )
    contacts = {name: point(st["contact_points"][name], f"contact point {name!r}") for name in ("TS", "AI")}
    conoid = {
        body: Point(body=body, position=_frozen(np.asarray(raw["conoid"][body], float) * s_len))
        for body in ("clavicle", "scapula")
    }

    frames = {f"{n}": p for n, p in landmarks.items()}
    frames.update({f"{n}_contact": p for n, p in contacts.items()})
    frames.update({f"conoid_{b}": p for b, p in conoid.items()})
    for name, p in frames.items():
        _add_point_frame(pin_model, name, p.body, pin.SE3(np.eye(3), p.position))
    hand = _hand_point(pin_model, raw, data_file, s_len)
    _add_point_frame(pin_model, "hand", "radius", pin.SE3(np.eye(3), hand))
    isb = _isb_frames(pin_model, landmarks)
    for body, placement in isb.items():
        _add_point_frame(pin_model, f"{body}_isb", body, placement)

    muscle_file = None
    if muscles is not None:
        from .muscles import MUSCLE_SETS

        if isinstance(muscles, str) and muscles in MUSCLE_SETS:
            muscle_file = _resources.muscle_set_path(muscles)
        elif isinstance(muscles, (str, Path)) and Path(muscles).suffix == ".json":
            muscle_file = Path(muscles)
        else:
            raise ValueError(f"muscles={muscles!r}: choose one of {', '.join(map(repr, MUSCLE_SETS))}, a muscle-set .json file, or None")

    digest = hashlib.sha256()
    for path in (urdf_file, data_file, *([muscle_file] if muscle_file else [])):
        digest.update(path.read_bytes())
    digest.update(f"mass_kg={subject.mass_kg!r};height_m={subject.height_m!r}".encode())

    model = Model(
        pin_model=pin_model,
        subject=subject,
        reference_subject=reference,
        length_scale=s_len,
        mass_scale=s_mass,
        joints=MappingProxyType(joints),
        landmarks=MappingProxyType(landmarks),
        thorax=thorax,
        contact_points=MappingProxyType(contacts),
        conoid=MappingProxyType(conoid),
        isb_frames=MappingProxyType(isb),
        urdf_path=urdf_file,
        data_path=data_file,
        data_hash=digest.hexdigest(),
        source=MappingProxyType({k: str(v) for k, v in raw.get("source", {}).items()}),
        p_radius_hand=_frozen(hand),
    )
    if muscle_file is None:
        return model
    from .muscles import read_muscle_set

    muscle_set = read_muscle_set(muscle_file, bodies=BODIES, length_scale=s_len)
    model = dataclasses.replace(model, muscle_set=muscle_set)
    if not calibrate:
        return model
    from .calibration import calibrate as run_calibration

    calibration = run_calibration(model)
    muscle_set = dataclasses.replace(muscle_set, hill=calibration.hill)
    return dataclasses.replace(model, muscle_set=muscle_set, calibration=calibration)


def _read_model_data(path: Path) -> dict:
    try:
        raw = json.loads(path.read_text())
    except FileNotFoundError:
        raise DataFileError(f"{path}: model data file not found; regenerate it with `python tools/import_das4.py`") from None
    except json.JSONDecodeError as exc:
        raise DataFileError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno}); regenerate it with `python tools/import_das4.py`") from None
    for key in ("bodies", "markers", "scapulothoracic", "conoid", "joints", "reference_subject"):
        if key not in raw:
            raise DataFileError(f"{path}: the key {key!r} is missing; regenerate the file with `python tools/import_das4.py`")
    missing = [b for b in BODIES if b not in raw["bodies"]]
    if missing:
        raise DataFileError(f"{path}: body {missing[0]!r} is missing from 'bodies' (the model needs {', '.join(BODIES)})")
    missing = [m for m in _LANDMARKS if m not in raw["markers"]]
    if missing:
        raise DataFileError(f"{path}: landmark {missing[0]!r} is missing from 'markers'")
    return raw


def _build_pin_model(urdf_file: Path, data_file: Path, joint_data: dict, s_len: float, s_mass: float):
    """Rebuild the URDF's tree with spherical SC and AC joints, scaled to the subject.

    URDF has no spherical joint type, so the file declares sc, ac and gh ``floating``;
    here sc and ac become ``JointModelSpherical`` (nq 4, nv 3) and gh stays a free-flyer.
    """
    if not urdf_file.is_file():
        raise DataFileError(f"{urdf_file}: URDF file not found; regenerate it with `python tools/import_das4.py`")
    try:
        src = pin.buildModelFromUrdf(str(urdf_file))
    except (RuntimeError, ValueError) as exc:
        raise DataFileError(f"{urdf_file}: Pinocchio cannot read it ({exc})") from None
    links = {f.name for f in src.frames if f.type == pin.FrameType.BODY}
    missing = [b for b in BODIES if b not in links]
    if missing:
        raise DataFileError(f"{urdf_file}: link {missing[0]!r} is missing (the model needs {', '.join(BODIES)})")

    model = pin.Model()
    model.name = "shoulder"
    model.gravity = pin.Motion(np.array([0.0, -GRAVITY_M_S2, 0.0]), np.zeros(3))
    model.addBodyFrame("thorax", 0, pin.SE3.Identity(), 0)
    joint_map = {0: 0}
    joints: dict[str, Joint] = {}
    for jid in range(1, src.njoints):
        name = src.names[jid]
        info = joint_data.get(name)
        if info is None:
            raise DataFileError(f"{data_file}: joint {name!r} of {urdf_file.name} has no entry in 'joints'")
        kind = info["type"]
        if kind not in _JOINT_KINDS:
            raise DataFileError(f"{data_file}: joint {name!r} has unknown type {kind!r} (one of {sorted(_JOINT_KINDS)})")
        if kind == "spherical":
            jmodel = pin.JointModelSpherical()
        elif kind == "free_flyer":
            jmodel = pin.JointModelFreeFlyer()
        else:
            jmodel = src.joints[jid]
            if jmodel.nv != 1:
                raise DataFileError(f"{urdf_file}: joint {name!r} should be revolute (1 DOF), not {jmodel.shortname()}")
        placement = pin.SE3(src.jointPlacements[jid].rotation, src.jointPlacements[jid].translation * s_len)
        new_id = model.addJoint(joint_map[src.parents[jid]], jmodel, placement, name)
        joint_map[jid] = new_id
        inertia = src.inertias[jid]
        model.appendBodyToJoint(
            new_id,
            pin.Inertia(inertia.mass * s_mass, inertia.lever * s_len, inertia.inertia * (s_mass * s_len**2)),
            pin.SE3.Identity(),
        )
        child = info["child"]
        model.addBodyFrame(child, new_id, pin.SE3.Identity(), model.getFrameId(info["parent"]))
        range_rad = np.atleast_2d(np.asarray(info["range_rad"], float)) + [-JOINT_RANGE_MARGIN_RAD, JOINT_RANGE_MARGIN_RAD]
        default = np.atleast_1d(np.asarray(info["default_rad"], float))
        jm = model.joints[new_id]
        joints[name] = Joint(
            name=name,
            parent=info["parent"],
            child=child,
            kind=kind,
            sequence=info.get("sequence"),
            range_rad=_frozen(range_rad),
            default_rad=_frozen(default),
            idx_q=jm.idx_q,
            idx_v=jm.idx_v,
            nq=jm.nq,
            nv=jm.nv,
        )
    lower, upper = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    for j in joints.values():
        if j.kind == "spherical":
            lower[j.idx_q : j.idx_q + 4], upper[j.idx_q : j.idx_q + 4] = -1.0, 1.0
        elif j.kind == "free_flyer":
            lower[j.idx_q : j.idx_q + 3], upper[j.idx_q : j.idx_q + 3] = -_GH_TRANSLATION_BOUND_M, _GH_TRANSLATION_BOUND_M
            lower[j.idx_q + 3 : j.idx_q + 7], upper[j.idx_q + 3 : j.idx_q + 7] = -1.0, 1.0
        else:
            lower[j.idx_q], upper[j.idx_q] = j.range_rad[0]
    model.lowerPositionLimit, model.upperPositionLimit = lower, upper
    return model, joints


HAND_OFFSET_M = 0.08
"""Distance from the styloids' midpoint to where a held mass acts, along the forearm (m, before scaling)."""


def _hand_point(model: pin.Model, raw: dict, data_file: Path, s_len: float) -> np.ndarray:
    """Mid-palm point in the radius frame: the styloids' midpoint, moved 8 cm (scaled) along the
    forearm, then projected onto the pronation-supination (ru) axis (see dynamics.hand_point)."""
    for name in ("RS", "US"):
        if name not in raw["markers"]:
            raise DataFileError(f"{data_file}: marker {name!r} (a wrist styloid) is missing from 'markers'")
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))

    def world(name):
        m = raw["markers"][name]
        jid = model.frames[model.getFrameId(m["body"])].parentJoint
        return data.oMi[jid].act(np.asarray(m["position"], float) * s_len)

    wrist = 0.5 * (world("RS") + world("US"))
    elbow = data.oMi[model.getJointId("hu")].translation
    axis = (wrist - elbow) / np.linalg.norm(wrist - elbow)
    palm = wrist + HAND_OFFSET_M * s_len * axis
    ru = data.oMi[model.getJointId("ru")]
    ps_axis = ru.rotation @ np.asarray(model.joints[model.getJointId("ru")].extract().axis, float)
    ps_axis /= np.linalg.norm(ps_axis)
    on_axis = ru.translation + ((palm - ru.translation) @ ps_axis) * ps_axis
    return ru.actInv(on_axis)


def _add_point_frame(model: pin.Model, name: str, body: str, placement: pin.SE3) -> int:
    body_frame = model.frames[model.getFrameId(body)]
    return model.addFrame(
        pin.Frame(name, body_frame.parentJoint, model.getFrameId(body), body_frame.placement * placement, pin.FrameType.OP_FRAME)
    )


def _isb_frames(model: pin.Model, landmarks: Mapping[str, Point]) -> dict[str, pin.SE3]:
    """Body-fixed anatomical frames of Wu et al. (2005) from the landmarks.

    The clavicle's frame needs the thorax's y axis and the AC landmark (on the
    scapula): both are taken in the neutral configuration, where every body frame
    is parallel to the thorax, so the clavicle's frame is fixed in the clavicle.
    """
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))

    def world(name: str) -> np.ndarray:
        p = landmarks[name]
        return data.oMf[model.getFrameId(name)].translation if model.existFrame(name) else p.position

    lm = {name: world(name) for name in landmarks}
    R_t, o_t = thorax_frame(lm["IJ"], lm["C7"], lm["PX"], lm["T8"])
    R_c, o_c = clavicle_frame(lm["SC"], lm["AC"], R_t[:, 1])
    p = {name: pt.position for name, pt in landmarks.items()}
    R_s, o_s = scapula_frame(p["AA"], p["TS"], p["AI"])
    R_h, o_h = humerus_frame(p["GH"], p["EL"], p["EM"])
    # Thorax and clavicle landmarks were taken in world coordinates at the neutral pose,
    # where the clavicle frame is a pure translation of the world frame.
    clavicle_origin = data.oMf[model.getFrameId("clavicle")].translation
    return {
        "thorax": pin.SE3(R_t, o_t),
        "clavicle": pin.SE3(R_c, o_c - clavicle_origin),
        "scapula": pin.SE3(R_s, o_s),
        "humerus": pin.SE3(R_h, o_h),
    }
