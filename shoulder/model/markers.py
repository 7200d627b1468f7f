"""Named markers fixed on the model's bodies: the ISB landmarks, midpoints and centres, and the user's.

A model marker is the mean of one or more points, each fixed in a body:

* the bony landmarks of the data file (``urdf/shoulder.json``, from DAS4; Chadwick et al. 2014):
  IJ, C7, T8, PX (thorax), SC (clavicle), AC, AA, TS, AI (scapula), GH, EL, EM (humerus), US
  (ulna) and RS (radius);
* the midpoints laboratories record: ``IJ_C7_mid`` and ``PX_T8_mid`` (thorax), ``EL_EM_mid``
  (the elbow centre, humerus) and ``RS_US_mid`` (the wrist centre). RS lies on the radius and US
  on the ulna, so ``RS_US_mid`` is the mean of two points on two bodies and moves with
  pronation by half as much as RS does;
* markers the user adds with :func:`with_markers` (clusters, skin markers).

Every position is in metres in its body's frame and scaled with the subject
(``Model.length_scale``), as the landmarks are.

References
----------
Chadwick EK, Blana D, Kirsch RF, van den Bogert AJ. Real-time simulation of three-dimensional
shoulder girdle and arm dynamics. IEEE Trans Biomed Eng 61(7):1947-1956, 2014.
Wu G, van der Helm FCT, Veeger HEJ, et al. ISB recommendation on definitions of joint coordinate
systems of various joints for the reporting of human joint motion. Part II: shoulder, elbow, wrist
and hand. J Biomech 38(5):981-992, 2005.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

import numpy as np
import pinocchio as pin

from shoulder._util import per_model
from shoulder.errors import DataFileError
from shoulder.model.model import BODIES, Model, Point

__all__ = ["MIDPOINTS", "ModelMarker", "marker_positions", "model_markers", "with_markers"]

STYLOIDS = ("RS", "US")
"""The wrist landmarks read from the data file besides ``Model.landmarks``."""

MIDPOINTS = {"IJ_C7_mid": ("IJ", "C7"), "PX_T8_mid": ("PX", "T8"), "EL_EM_mid": ("EL", "EM"), "RS_US_mid": ("RS", "US")}
"""The built-in midpoint markers and the two landmarks each is the mean of."""


@dataclass(frozen=True)
class ModelMarker:
    """A model marker: the mean of ``points``, each a :class:`shoulder.model.model.Point` (body, position in m)."""

    name: str
    points: tuple[Point, ...]

    @property
    def bodies(self) -> tuple[str, ...]:
        """The bodies that carry it."""
        return tuple(dict.fromkeys(p.body for p in self.points))


def _frozen(a) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


def _styloids(model: Model) -> dict[str, Point]:
    try:
        raw = json.loads(model.data_path.read_text())["markers"]
    except (OSError, KeyError, json.JSONDecodeError) as exc:
        raise DataFileError(f"{model.data_path}: cannot read the wrist landmarks RS and US ({exc})") from None
    out = {}
    for name in STYLOIDS:
        if name not in raw:
            raise DataFileError(f"{model.data_path}: marker {name!r} (a wrist styloid) is missing from 'markers'")
        out[name] = Point(body=raw[name]["body"], position=_frozen(np.asarray(raw[name]["position"], float) * model.length_scale))
    return out


@per_model
def model_markers(model: Model) -> Mapping[str, ModelMarker]:
    """Every marker of ``model`` by name: landmarks, RS and US, the midpoints, then the user's."""
    single = {**dict(model.landmarks), **_styloids(model)}
    out = {name: ModelMarker(name, (p,)) for name, p in single.items()}
    for name, (a, b) in MIDPOINTS.items():
        pa, pb = single[a], single[b]
        if pa.body == pb.body:
            out[name] = ModelMarker(name, (Point(pa.body, _frozen(0.5 * (pa.position + pb.position))),))
        else:
            out[name] = ModelMarker(name, (pa, pb))
    for name, p in model.markers.items():
        out[name] = ModelMarker(name, (p,))
    return MappingProxyType(out)


def with_markers(model: Model, markers: Mapping[str, tuple[str, tuple[float, float, float]]], *, scale: bool = True) -> Model:
    """A copy of ``model`` that also carries the user's markers.

    Parameters
    ----------
    model : Model
    markers : mapping of str to (body, (x, y, z))
        Each marker's body (one of :data:`shoulder.model.model.BODIES`) and position in that body's
        frame, metres. With ``scale=True`` (the default) the position is that of the unscaled
        DAS4 model (the frames of ``urdf/shoulder.json``) and is multiplied by
        ``model.length_scale``, like the landmarks; with ``scale=False`` it is the subject's already.

    Returns
    -------
    Model
        The same model with ``markers`` extended; the built-in names cannot be redefined.

    Raises
    ------
    ValueError
        An unknown body, a position that is not three finite numbers, or a built-in name.
    """
    builtin = set(model_markers(dataclasses.replace(model, markers=MappingProxyType({}))))
    added = dict(model.markers)
    for name, spec in markers.items():
        if not isinstance(name, str) or not name:
            raise ValueError(f"marker name {name!r}: must be a non-empty string")
        if name in builtin:
            raise ValueError(f"marker {name!r} is a built-in model marker; give the new one another name")
        try:
            body, position = spec
            position = np.asarray(position, float)
        except (TypeError, ValueError):
            raise ValueError(f"marker {name!r}: give (body, (x, y, z)), not {spec!r}") from None
        if body not in BODIES:
            raise ValueError(f"marker {name!r}: unknown body {body!r}; the bodies are {', '.join(BODIES)}")
        if position.shape != (3,) or not np.isfinite(position).all():
            raise ValueError(f"marker {name!r}: the position must be three finite numbers (m), not {spec[1]!r}")
        added[name] = Point(body=body, position=_frozen(position * (model.length_scale if scale else 1.0)))
    return dataclasses.replace(model, markers=MappingProxyType(added))


class MarkerTerms:
    """The points of a list of markers, arranged for vectorised kinematics.

    ``joint`` (T,) the Pinocchio joint each point is fixed to, ``local`` (T, 3) the point in that
    joint's frame, ``owner`` (T,) which marker it belongs to, ``weight`` (T,) its share of the mean,
    ``masks`` (T, nv) its joint's support. ``mean`` (k, T) sums the points into the markers.
    """

    def __init__(self, model: Model, names):
        table = model_markers(model)
        pm = model.pin_model
        joint, local, owner, share = [], [], [], []
        for k, name in enumerate(names):
            m = table[name]
            for p in m.points:
                frame = pm.frames[model.frame_id(p.body)]
                joint.append(int(frame.parentJoint))
                local.append(frame.placement.act(np.asarray(p.position, float)))
                owner.append(k)
                share.append(1.0 / len(m.points))
        self.names = tuple(names)
        self.joint = np.array(joint, int)
        self.local = np.array(local, float).reshape(-1, 3)
        self.owner = np.array(owner, int)
        self.weight = np.array(share)
        self.mean = np.zeros((len(names), len(joint)))
        self.mean[self.owner, np.arange(len(joint))] = self.weight
        self.joints = tuple(sorted(set(joint)))
        self._index = np.searchsorted(self.joints, self.joint)
        from shoulder.model.model import support_mask

        self.masks = np.array([support_mask(pm, j) if j > 0 else np.zeros(pm.nv) for j in joint]).reshape(-1, pm.nv)

    def world_points(self, pd) -> np.ndarray:
        """World positions (T, 3) of the points from ``pd``'s joint placements (after forward kinematics)."""
        R = np.array([pd.oMi[j].rotation for j in self.joints])[self._index]
        o = np.array([pd.oMi[j].translation for j in self.joints])[self._index]
        return np.einsum("tij,tj->ti", R, self.local) + o

    def positions(self, pd) -> np.ndarray:
        """World positions (k, 3) of the markers."""
        return self.mean @ self.world_points(pd)

    def jacobian(self, pd, points=None) -> np.ndarray:
        """(k, 3, nv) Jacobians of the markers' world positions, from ``pd.J`` (``computeJointJacobians``)."""
        p = self.world_points(pd) if points is None else points
        J = np.asarray(pd.J)
        lin, ang = J[:3], J[3:]
        # v_p = v_O + ω × p = J_lin v − p × (J_ang v)
        px = np.zeros((len(p), 3, 3))
        px[:, 0, 1], px[:, 0, 2], px[:, 1, 2] = -p[:, 2], p[:, 1], -p[:, 0]
        px[:, 1, 0], px[:, 2, 0], px[:, 2, 1] = p[:, 2], -p[:, 1], p[:, 0]
        Jp = (lin[None] - px @ ang[None]) * self.masks[:, None, :]
        return np.einsum("kt,tiv->kiv", self.mean, Jp)


def marker_positions(model: Model, q, names=None) -> dict[str, np.ndarray]:
    """World (thorax-frame) positions (n, 3), m, of model markers along configurations q (n, nq).

    ``names`` defaults to every marker of :func:`model_markers`.
    """
    qs = np.atleast_2d(np.asarray(q, float))
    names = tuple(model_markers(model)) if names is None else tuple(names)
    terms = MarkerTerms(model, names)
    pm = model.pin_model
    pd = pm.createData()
    out = np.empty((len(qs), len(names), 3))
    for k, qk in enumerate(qs):
        pin.forwardKinematics(pm, pd, qk)
        out[k] = terms.positions(pd)
    return {name: out[:, i] for i, name in enumerate(names)}
