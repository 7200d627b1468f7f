"""Reading the DAS4 OpenSim file: the parts of ``das4_v4.osim`` that the importer uses.

:class:`Osim` gives read-only access to bodies, joints (offset frames, coordinates, the CustomJoint's
SpatialTransform and its functions), markers, meshes and wrap ellipsoids, in the file's frames and units
(m, kg, rad). Every missing or unexpected element raises :class:`DataFileError` naming the file and the
element. Nothing here maps frames or writes files.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

OSIM_NAME = "das4_v4.osim"


class DataFileError(Exception):
    """The DAS4 source data lacks, or has an unexpected form of, an element the importer needs."""


def source_info(sha256: str) -> dict:
    """Where the osim file comes from, as written into every output document."""
    return {
        "file": OSIM_NAME,
        "sha256": sha256,
        "repository": "AbdnBiomechEng/arm-model",
        "commit": "2ca450f",
        "licence": "MIT",
    }


# --------------------------------------------------------------------------- rotations and inertia


def rot_axis(axis, angle: float) -> np.ndarray:
    """Rotation matrix about a unit axis (Rodrigues)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def rot_xyz_body_fixed(angles) -> np.ndarray:
    """OpenSim's ``orientation``: body-fixed x-y-z rotations, R = Rx(a) Ry(b) Rz(c)."""
    a, b, c = (float(t) for t in angles)
    return rot_axis((1, 0, 0), a) @ rot_axis((0, 1, 0), b) @ rot_axis((0, 0, 1), c)


def inertia_matrix(v6) -> np.ndarray:
    """OpenSim's [Ixx Iyy Izz Ixy Ixz Iyz] to a symmetric 3x3 matrix."""
    ixx, iyy, izz, ixy, ixz, iyz = v6
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)


# --------------------------------------------------------------------------- osim access


class Osim:
    """Read-only access to the parts of an OpenSim 4 model file that the importer uses."""

    def __init__(self, path: Path):
        self.path = Path(path)
        if not self.path.is_file():
            raise DataFileError(f"{self.path}: file not found")
        try:
            self.root = ET.parse(self.path).getroot()
        except ET.ParseError as exc:
            raise DataFileError(f"{self.path}: not a readable XML file ({exc})") from exc
        self.model = self.root.find("Model")
        if self.model is None:
            raise DataFileError(f"{self.path}: no <Model> element")
        self.parents = {child: parent for parent in self.root.iter() for child in parent}
        self.bodies = self._named_set("BodySet", "Body")
        self.joints = self._named_set("JointSet", None)
        self.markers = self._named_set("MarkerSet", "Marker")

    def _named_set(self, set_tag: str, tag: str | None) -> dict[str, ET.Element]:
        s = self.model.find(set_tag)
        if s is None or s.find("objects") is None:
            raise DataFileError(f"{self.path}: no <{set_tag}>/<objects> in the model")
        out = {}
        for e in s.find("objects"):
            if tag is None or e.tag == tag:
                out[e.get("name")] = e
        return out

    # elements ---------------------------------------------------------------
    def body(self, name: str) -> ET.Element:
        try:
            return self.bodies[name]
        except KeyError:
            raise DataFileError(f"{self.path}: body '{name}' not found in BodySet") from None

    def joint(self, name: str) -> ET.Element:
        try:
            return self.joints[name]
        except KeyError:
            raise DataFileError(f"{self.path}: joint '{name}' not found in JointSet") from None

    def marker(self, name: str) -> ET.Element:
        try:
            return self.markers[name]
        except KeyError:
            raise DataFileError(f"{self.path}: marker '{name}' not found in MarkerSet") from None

    # values -----------------------------------------------------------------
    def text(self, elem: ET.Element, tag: str, where: str) -> str:
        t = elem.findtext(tag)
        if t is None:
            raise DataFileError(f"{self.path}: {where} has no <{tag}>")
        return t

    def floats(self, elem: ET.Element, tag: str, where: str, n: int | None = None) -> np.ndarray:
        t = self.text(elem, tag, where)
        try:
            v = np.array([float(x) for x in t.split()], dtype=float)
        except ValueError:
            raise DataFileError(f"{self.path}: {where} <{tag}> is not numeric: {t!r}") from None
        if n is not None and v.size != n:
            raise DataFileError(f"{self.path}: {where} <{tag}> has {v.size} values, expected {n}")
        return v

    def mass_properties(self, name: str) -> tuple[float, np.ndarray, np.ndarray]:
        """Mass (kg), COM (m) and inertia about the COM (kg m^2), file frame."""
        b = self.body(name)
        where = f"body '{name}'"
        mass = float(self.floats(b, "mass", where, 1)[0])
        com = self.floats(b, "mass_center", where, 3)
        inertia = inertia_matrix(self.floats(b, "inertia", where, 6))
        return mass, com, inertia

    # joints -----------------------------------------------------------------
    def joint_frames(self, name: str) -> dict[str, dict]:
        """The joint's parent and child offset frames: body, translation, orientation."""
        j = self.joint(name)
        where = f"joint '{name}'"
        frames = {}
        fs = j.find("frames")
        if fs is None:
            raise DataFileError(f"{self.path}: {where} has no <frames>")
        by_name = {f.get("name"): f for f in fs}
        for role in ("parent", "child"):
            fname = self.text(j, f"socket_{role}_frame", where)
            f = by_name.get(fname)
            if f is None:
                raise DataFileError(f"{self.path}: {where}: {role} frame '{fname}' not found in <frames>")
            sock = self.text(f, "socket_parent", f"{where} frame '{fname}'")
            if not sock.startswith("/bodyset/"):
                raise DataFileError(
                    f"{self.path}: {where} frame '{fname}' is attached to '{sock}', expected /bodyset/<body>"
                )
            frames[role] = {
                "name": fname,
                "body": sock[len("/bodyset/"):],
                "translation": self.floats(f, "translation", f"{where} frame '{fname}'", 3),
                "orientation": self.floats(f, "orientation", f"{where} frame '{fname}'", 3),
            }
        return frames

    def coordinates(self, name: str) -> dict[str, dict]:
        j = self.joint(name)
        out = {}
        cs = j.find("coordinates")
        for c in cs if cs is not None else ():
            where = f"joint '{name}' coordinate '{c.get('name')}'"
            out[c.get("name")] = {
                "default": float(self.floats(c, "default_value", where, 1)[0]),
                "range": self.floats(c, "range", where, 2),
            }
        return out

    def transform_axes(self, name: str) -> list[dict]:
        """The six TransformAxis of a CustomJoint, in file order (rotation1..3, translation1..3)."""
        j = self.joint(name)
        where = f"joint '{name}'"
        if j.tag != "CustomJoint":
            raise DataFileError(f"{self.path}: {where} is a {j.tag}, expected a CustomJoint")
        st = j.find("SpatialTransform")
        if st is None:
            raise DataFileError(f"{self.path}: {where} has no <SpatialTransform>")
        out = []
        for ta in st.findall("TransformAxis"):
            tw = f"{where} TransformAxis '{ta.get('name')}'"
            coords = (ta.findtext("coordinates") or "").split()
            funcs = [e for e in ta if e.tag not in ("coordinates", "axis")]
            if len(funcs) != 1:
                raise DataFileError(f"{self.path}: {tw} has {len(funcs)} functions, expected 1")
            out.append({
                "name": ta.get("name"),
                "where": tw,
                "coordinates": coords,
                "axis": self.floats(ta, "axis", tw, 3),
                "function": funcs[0],
            })
        names = [t["name"] for t in out]
        expected = ["rotation1", "rotation2", "rotation3", "translation1", "translation2", "translation3"]
        if names != expected:
            raise DataFileError(f"{self.path}: {where} has TransformAxis {names}, expected {expected}")
        return out

    def evaluate(self, func: ET.Element, x: float | None, where: str) -> float:
        """Value of an OpenSim function at x (None: no coordinate; only a Constant is allowed)."""
        tag = func.tag
        if tag == "Constant":
            return float(self.floats(func, "value", where, 1)[0])
        if x is None:
            raise DataFileError(f"{self.path}: {where}: a {tag} without a coordinate cannot be evaluated")
        if tag == "LinearFunction":
            a, b = self.floats(func, "coefficients", where, 2)
            return float(a * x + b)
        if tag in ("SimmSpline", "PiecewiseLinearFunction"):
            # Linear interpolation between the knots (exact for PiecewiseLinearFunction;
            # an approximation of the natural cubic SimmSpline between knots).
            xs = self.floats(func, "x", where)
            ys = self.floats(func, "y", where)
            if xs.size != ys.size or xs.size < 2 or np.any(np.diff(xs) <= 0):
                raise DataFileError(f"{self.path}: {where}: {tag} needs increasing x and matching y")
            return float(np.interp(x, xs, ys))
        raise DataFileError(f"{self.path}: {where}: function type <{tag}> is not supported")

    def custom_joint_transform(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Rotation and translation of the child frame in the parent frame at default coordinates.

        OpenSim's CustomJoint: three rotations about their axes applied in order, each
        in the frame produced by the previous ones (body-fixed), then translations along
        the three translation axes expressed in the parent offset frame.
        """
        coords = self.coordinates(name)
        R = np.eye(3)
        t = np.zeros(3)
        for ta in self.transform_axes(name):
            if len(ta["coordinates"]) > 1:
                raise DataFileError(f"{self.path}: {ta['where']} depends on several coordinates")
            x = None
            if ta["coordinates"]:
                cname = ta["coordinates"][0]
                if cname not in coords:
                    raise DataFileError(f"{self.path}: {ta['where']}: coordinate '{cname}' not in the joint")
                x = coords[cname]["default"]
            value = self.evaluate(ta["function"], x, ta["where"])
            if ta["name"].startswith("rotation"):
                if value != 0.0:
                    R = R @ rot_axis(ta["axis"], value)
            else:
                if value != 0.0:
                    t = t + value * ta["axis"] / np.linalg.norm(ta["axis"])
        return R, t

    def single_rotation(self, name: str) -> tuple[str, np.ndarray]:
        """The joint's only rotational DOF: (coordinate name, unit axis in the file frame).

        Every other TransformAxis must be a zero Constant, and the active one the
        identity LinearFunction (slope 1, intercept 0).
        """
        active = []
        for ta in self.transform_axes(name):
            f = ta["function"]
            if f.tag == "Constant" and self.evaluate(f, None, ta["where"]) == 0.0:
                continue
            if ta["name"].startswith("translation") or f.tag != "LinearFunction":
                raise DataFileError(
                    f"{self.path}: {ta['where']}: expected a zero Constant, found <{f.tag}>"
                )
            coef = self.floats(f, "coefficients", ta["where"], 2)
            if not (coef[0] == 1.0 and coef[1] == 0.0) or len(ta["coordinates"]) != 1:
                raise DataFileError(
                    f"{self.path}: {ta['where']}: expected the identity LinearFunction of one coordinate"
                )
            active.append((ta["coordinates"][0], ta["axis"] / np.linalg.norm(ta["axis"])))
        if len(active) != 1:
            raise DataFileError(
                f"{self.path}: joint '{name}' has {len(active)} active rotations, expected exactly 1"
            )
        return active[0]

    # geometry ---------------------------------------------------------------
    def mesh_placement(self, body: str, mesh_file: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rotation, translation and scale of a body's mesh (mesh frame -> body frame)."""
        b = self.body(body)
        for mesh in b.iter("Mesh"):
            if (mesh.findtext("mesh_file") or "").strip() != mesh_file:
                continue
            where = f"body '{body}' mesh '{mesh.get('name')}'"
            scale = self.floats(mesh, "scale_factors", where, 3)
            sock = (mesh.findtext("socket_frame") or "..").strip()
            if sock != "..":
                raise DataFileError(f"{self.path}: {where}: socket_frame '{sock}' not supported (expected '..')")
            # '..' is the frame owning <attached_geometry>: the body or one of its offset frames.
            owner = self.parents[self.parents[mesh]]
            if owner is b:
                return np.eye(3), np.zeros(3), scale
            if owner.tag != "PhysicalOffsetFrame":
                raise DataFileError(f"{self.path}: {where} is attached to a <{owner.tag}>")
            fw = f"body '{body}' frame '{owner.get('name')}'"
            if (owner.findtext("socket_parent") or "").strip() != "..":
                raise DataFileError(f"{self.path}: {fw}: only frames attached to their body are supported")
            R = rot_xyz_body_fixed(self.floats(owner, "orientation", fw, 3))
            t = self.floats(owner, "translation", fw, 3)
            return R, t, scale
        raise DataFileError(f"{self.path}: mesh '{mesh_file}' not found in body '{body}'")

    def wrap_ellipsoid(self, body: str, name: str) -> tuple[np.ndarray, np.ndarray]:
        b = self.body(body)
        for w in b.iter("WrapEllipsoid"):
            if w.get("name") == name:
                where = f"body '{body}' WrapEllipsoid '{name}'"
                rot = self.floats(w, "xyz_body_rotation", where, 3)
                if np.any(rot != 0.0):
                    raise DataFileError(f"{self.path}: {where} is rotated ({rot}); expected axis-aligned")
                return self.floats(w, "translation", where, 3), self.floats(w, "dimensions", where, 3)
        raise DataFileError(f"{self.path}: WrapEllipsoid '{name}' not found in body '{body}'")

    def marker_location(self, name: str) -> tuple[str, np.ndarray]:
        mk = self.marker(name)
        where = f"marker '{name}'"
        sock = self.text(mk, "socket_parent_frame", where).strip()
        if not sock.startswith("/bodyset/"):
            raise DataFileError(f"{self.path}: {where} is attached to '{sock}', expected /bodyset/<body>")
        return sock[len("/bodyset/"):], self.floats(mk, "location", where, 3)
