"""The skeleton: links, joints, inertia, markers, the scapulothoracic data, and the URDF.

Reads the DAS4 bodies and joints through :class:`das4.osim.Osim` and re-expresses them in the link frames
of ``shoulder``: each link keeps the origin of its DAS4 body frame, with ISB-oriented axes (x anterior, y up,
z lateral), ``v = M @ v_file`` with ``M = [[0, 0, -1], [0, 1, 0], [1, 0, 0]]``. DAS4's three-joint Euler
chains become one spherical (sc, ac) or free-flyer (gh) joint, the elbow and forearm hinges stay revolute,
the 18 hand bodies are lumped into the radius, and a reference subject is derived from de Leva (1996).
:func:`urdf_text` writes ``urdf/shoulder.urdf``; :func:`model_document` is ``urdf/shoulder.json``, what a URDF
cannot hold. See docs/data.md for every choice.
"""

from __future__ import annotations

import numpy as np

from das4.osim import OSIM_NAME, DataFileError, Osim, rot_axis, rot_xyz_body_fixed, source_info
from das4.writers import fmt, fmt_vec, num, vec_list

#: File axes (x lateral, y up, z posterior) to ISB axes (x anterior, y up, z lateral).
M = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])

#: URDF link name -> DAS4 body name, in tree order.
LINKS = {
    "thorax": "thorax",
    "clavicle": "clavicle_r",
    "scapula": "scapula_r",
    "humerus": "humerus_r",
    "ulna": "ulna_r",
    "radius": "radius_r",
}
#: Massless bodies of DAS4's Euler-angle chains, dropped.
EULER_CHAIN_BODIES = ("clavicle_1", "clavicle_2", "scapula_1", "scapula_2", "humerus_1", "humerus_2")

#: Spherical joints: name -> (parent link, child link, DAS4 joints in chain order,
#: ISB sequence, pinocchio type for the loader).
BALL_JOINTS = {
    "sc": ("thorax", "clavicle", ("sc1", "sc2", "sc3"), "YXZ", "spherical"),
    "ac": ("clavicle", "scapula", ("ac1", "ac2", "ac3"), "YXZ", "spherical"),
    "gh": ("scapula", "humerus", ("gh1", "gh2", "gh3"), "YXY", "free_flyer"),
}
#: File axes that the three DAS4 rotations of each chain must use.
BALL_FILE_AXES = {
    "sc": ((0, 1, 0), (0, 0, 1), (1, 0, 0)),
    "ac": ((0, 1, 0), (0, 0, 1), (1, 0, 0)),
    "gh": ((0, 1, 0), (0, 0, 1), (0, 1, 0)),
}
#: Hinges: name -> (parent link, child link, DAS4 joint).
HINGES = {
    "hu": ("humerus", "ulna", "hu"),
    "ru": ("ulna", "radius", "ur"),
}
HINGE_LIMIT_EFFORT = 1000.0
HINGE_LIMIT_VELOCITY = 1000.0

MARKERS = ("IJ", "C7", "T8", "PX", "SC", "AC", "AA", "TS", "AI", "GH", "EL", "EM", "US", "RS")

#: DAS3 points, in the DAS4 file frames (m). Chadwick et al. 2014.
DAS3_CONTACT_FILE = {"TS": (-0.1274, -0.0228, -0.0346), "AI": (-0.1257, -0.1223, -0.0275)}
DAS3_CONOID_FILE = {"clavicle": (0.1365, 0.0206, 0.0136), "scapula": (-0.0536, -0.0009, -0.0266)}

#: de Leva 1996, male: stature and upper-arm length (mm), segment mass fractions.
DE_LEVA_STATURE_MM = 1741.0
DE_LEVA_UPPER_ARM_MM = 281.7
DE_LEVA_MASS_FRACTIONS = {"upper_arm": 0.0271, "forearm": 0.0162, "hand": 0.0061}
DE_LEVA_CITATION = (
    "de Leva P. Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters. "
    "J Biomech 29(9):1223-1230, 1996"
)


# --------------------------------------------------------------------------- links, joints and inertia


def link_of_body(body: str) -> str:
    for link, b in LINKS.items():
        if b == body:
            return link
    raise KeyError(body)


def check_offset_frames(osim: Osim, joint: str, parent_body: str, child_body: str) -> np.ndarray:
    """Return the joint centre in the parent body; the frames must be untilted, the child's at its origin."""
    fr = osim.joint_frames(joint)
    p, c = fr["parent"], fr["child"]
    if p["body"] != parent_body or c["body"] != child_body:
        raise DataFileError(
            f"{osim.path}: joint '{joint}' connects '{p['body']}' -> '{c['body']}', "
            f"expected '{parent_body}' -> '{child_body}'"
        )
    for role, f in fr.items():
        if np.any(f["orientation"] != 0.0):
            raise DataFileError(
                f"{osim.path}: joint '{joint}' {role} frame '{f['name']}' has orientation "
                f"{f['orientation'].tolist()}; the importer needs 0 0 0"
            )
    if np.any(c["translation"] != 0.0):
        raise DataFileError(
            f"{osim.path}: joint '{joint}' child frame '{c['name']}' has translation "
            f"{c['translation'].tolist()}; the importer needs 0 0 0"
        )
    return p["translation"]


def ball_joint(osim: Osim, name: str) -> dict:
    parent, child, chain, sequence, kind = BALL_JOINTS[name]
    stem = LINKS[child][: -len("_r")]
    bodies = [LINKS[parent], f"{stem}_1", f"{stem}_2", LINKS[child]]
    centre = None
    coord_names, ranges, defaults = [], [], []
    for k, jname in enumerate(chain):
        offset = check_offset_frames(osim, jname, bodies[k], bodies[k + 1])
        if k == 0:
            centre = offset
        elif np.any(offset != 0.0):
            raise DataFileError(
                f"{osim.path}: joint '{jname}' parent frame translation {offset.tolist()}; "
                "an Euler-chain joint after the first must be at the origin"
            )
        cname, axis = osim.single_rotation(jname)
        if not np.allclose(axis, BALL_FILE_AXES[name][k], atol=0, rtol=0):
            raise DataFileError(
                f"{osim.path}: joint '{jname}' rotates about {axis.tolist()}, expected {BALL_FILE_AXES[name][k]}"
            )
        c = osim.coordinates(jname)[cname]
        coord_names.append(cname)
        ranges.append(c["range"])
        defaults.append(c["default"])
    # File chain R_y(a) R_z(b) R_{x or y}(c) becomes R_Y(a) R_X(-b) R_{Z or Y}(c) under M.
    isb_ranges = [
        [ranges[0][0], ranges[0][1]],
        [-ranges[1][1], -ranges[1][0]],
        [ranges[2][0], ranges[2][1]],
    ]
    isb_defaults = [defaults[0], -defaults[1], defaults[2]]
    return {
        "parent": parent,
        "child": child,
        "type": kind,
        "sequence": sequence,
        "das4_coordinates": coord_names,
        "range_rad": [vec_list(r) for r in isb_ranges],
        "default_rad": vec_list(isb_defaults),
        "_centre_file": centre,
        "_file_defaults": defaults,
    }


def hinge_joint(osim: Osim, name: str) -> dict:
    parent, child, das4 = HINGES[name]
    offset = check_offset_frames(osim, das4, LINKS[parent], LINKS[child])
    cname, axis = osim.single_rotation(das4)
    c = osim.coordinates(das4)[cname]
    axis_isb = M @ axis
    return {
        "parent": parent,
        "child": child,
        "type": "revolute",
        "axis": vec_list(axis_isb),
        "range_rad": vec_list(c["range"]),
        "default_rad": num(c["default"]),
        "das4_coordinate": cname,
        "_origin_file": offset,
    }


def hand_subtree(osim: Osim, root_body: str) -> list[tuple[str, str]]:
    """(joint, child body) pairs of the tree below root_body, parents before children."""
    children: dict[str, list[tuple[str, str]]] = {}
    for jname in sorted(osim.joints):
        j = osim.joints[jname]
        if j.find("frames") is None or j.findtext("socket_parent_frame") is None:
            continue
        if any(
            (f.findtext("socket_parent") or "").strip() == "/ground" for f in j.find("frames")
        ):
            continue  # the thorax's joint to the ground
        fr = osim.joint_frames(jname)
        children.setdefault(fr["parent"]["body"], []).append((jname, fr["child"]["body"]))
    order, stack = [], [root_body]
    while stack:
        b = stack.pop(0)
        for jname, child in children.get(b, []):
            order.append((jname, child))
            stack.append(child)
    return order


def lumped_hand(osim: Osim) -> dict:
    """Mass properties of the radius with the hand lumped in, in the radius file frame.

    The hand's joints are evaluated at their default coordinate values.
    """
    pose = {"radius_r": (np.eye(3), np.zeros(3))}
    hand_bodies = []
    for jname, child in hand_subtree(osim, "radius_r"):
        fr = osim.joint_frames(jname)
        Rp, tp = pose[fr["parent"]["body"]]
        R_pf = rot_xyz_body_fixed(fr["parent"]["orientation"])
        t_pf = fr["parent"]["translation"]
        R_cb = rot_xyz_body_fixed(fr["child"]["orientation"])
        t_cb = fr["child"]["translation"]
        R_fm, t_fm = osim.custom_joint_transform(jname)
        # X_parent_child = X_PF * X_FM * inverse(X_BM)
        R = R_pf @ R_fm @ R_cb.T
        t = t_pf + R_pf @ t_fm - R @ t_cb
        pose[child] = (Rp @ R, tp + Rp @ t)
        hand_bodies.append(child)
    if not hand_bodies:
        raise DataFileError(f"{osim.path}: no hand bodies found below 'radius_r'")

    items = []
    sign_fixed = []
    for name in ["radius_r"] + hand_bodies:
        m, c, inertia = osim.mass_properties(name)
        if name != "radius_r" and np.any(np.linalg.eigvalsh(inertia) < 0):
            # The DAS4 hand bodies list a negative Izz (and no products of inertia):
            # take the magnitudes of the principal moments.
            if np.any(inertia != np.diag(np.diag(inertia))):
                raise DataFileError(f"{osim.path}: body '{name}' has a non-physical, non-diagonal inertia")
            inertia = np.abs(inertia)
            sign_fixed.append(name)
        R, t = pose[name]
        items.append((m, R @ c + t, R @ inertia @ R.T))
    mass = sum(m for m, _, _ in items)
    com = sum(m * p for m, p, _ in items) / mass
    inertia = np.zeros((3, 3))
    for m, p, i_c in items:
        d = p - com
        inertia += i_c + m * (float(d @ d) * np.eye(3) - np.outer(d, d))
    hand_mass = sum(m for m, _, _ in items[1:])
    return {
        "mass": mass,
        "com": com,
        "inertia": inertia,
        "hand_bodies": hand_bodies,
        "hand_mass": hand_mass,
        "inertia_sign_fixed": sign_fixed,
    }


def physical_inertia(inertia: np.ndarray) -> tuple[np.ndarray, bool]:
    """Make an inertia tensor satisfy the triangle inequality with the least change.

    In the principal frame, moments a <= b <= c of a real body satisfy a + b >= c. When
    they do not, the smallest moment is raised to c - b; the principal axes and the two
    larger moments are kept. Returns the tensor and whether it was changed.
    """
    eig, vecs = np.linalg.eigh(inertia)
    a, b, c = eig
    if a + b >= c:
        return inertia, False
    eig = np.array([c - b, b, c])
    fixed = vecs @ np.diag(eig) @ vecs.T
    return 0.5 * (fixed + fixed.T), True


def link_inertials(osim: Osim) -> dict[str, dict]:
    """Mass (kg), COM (m) and inertia about the COM (kg m^2) of each link, ISB-oriented frame.

    An inertia that violates the triangle inequality (the DAS4 clavicle) is corrected by
    :func:`physical_inertia`; such links have ``"corrected": True``.
    """
    for b in EULER_CHAIN_BODIES:
        m, c, inertia = osim.mass_properties(b)
        if m != 0.0 or np.any(inertia != 0.0):
            raise DataFileError(f"{osim.path}: body '{b}' of an Euler chain has mass {m}; expected a massless frame")
    out = {}
    for link, body in LINKS.items():
        if link == "radius":
            h = lumped_hand(osim)
            m, c, inertia = h["mass"], h["com"], h["inertia"]
        else:
            m, c, inertia = osim.mass_properties(body)
        inertia, changed = physical_inertia(inertia)
        out[link] = {"mass": m, "com": M @ c, "inertia": M @ inertia @ M.T, "corrected": changed}
    return out


# --------------------------------------------------------------------------- geometry checks


def ellipsoid_distance(p: np.ndarray, centre: np.ndarray, radii: np.ndarray) -> tuple[float, float]:
    """Algebraic value sum(((p-c)/r)^2) - 1 and signed Euclidean distance to an axis-aligned ellipsoid."""
    q = np.abs(np.asarray(p, float) - centre)
    r = np.asarray(radii, float)
    f = float(np.sum((q / r) ** 2) - 1.0)
    # Closest point x_i = r_i^2 q_i / (r_i^2 + s); find s with sum((r_i q_i / (r_i^2 + s))^2) = 1.

    def g(s: float) -> float:
        return float(np.sum((r * q / (r**2 + s)) ** 2) - 1.0)

    lo, hi = -float(np.min(r) ** 2) * (1 - 1e-12), 1.0
    if f < 0:
        hi = 0.0
    else:
        lo = 0.0
        while g(hi) > 0:
            hi *= 2
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if g(mid) > 0:
            lo = mid
        else:
            hi = mid
    s = 0.5 * (lo + hi)
    x = r**2 * q / (r**2 + s)
    d = float(np.linalg.norm(q - x))
    return f, d if f >= 0 else -d


def default_scapula_in_thorax(osim: Osim, joints: dict) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and origin of the scapula (file frames) in the thorax at DAS4's default coordinates."""
    sc, ac = joints["sc"], joints["ac"]
    R_sc = rot_axis((0, 1, 0), sc["_file_defaults"][0]) @ rot_axis((0, 0, 1), sc["_file_defaults"][1]) \
        @ rot_axis((1, 0, 0), sc["_file_defaults"][2])
    R_ac = rot_axis((0, 1, 0), ac["_file_defaults"][0]) @ rot_axis((0, 0, 1), ac["_file_defaults"][1]) \
        @ rot_axis((1, 0, 0), ac["_file_defaults"][2])
    R = R_sc @ R_ac
    p = sc["_centre_file"] + R_sc @ ac["_centre_file"]
    return R, p


def default_pose_distances(osim: Osim, joints: dict) -> dict[str, tuple[float, float]]:
    """Scapulothoracic check at DAS4's default pose: (algebraic value, signed distance in m) to the thorax
    ellipsoid of the DAS3 contact points and of the DAS4 TS and AI markers."""
    e_centre, e_dims = osim.wrap_ellipsoid("thorax", "serr_ant")
    R_s, p_s = default_scapula_in_thorax(osim, joints)
    distances = {}
    points = {f"{k} contact (DAS3)": np.array(v) for k, v in DAS3_CONTACT_FILE.items()}
    for mk in ("TS", "AI"):
        points[f"{mk} marker (DAS4)"] = osim.marker_location(mk)[1]
    for label, p in points.items():
        distances[label] = ellipsoid_distance(R_s @ p + p_s, e_centre, e_dims)
    return distances


# --------------------------------------------------------------------------- the model's documents


def model_joints(osim: Osim) -> dict[str, dict]:
    """The five joints (sc, ac, gh, hu, ru), in tree order; keys starting with ``_`` stay out of the JSON."""
    joints: dict[str, dict] = {}
    for name in BALL_JOINTS:
        joints[name] = ball_joint(osim, name)
    for name in HINGES:
        joints[name] = hinge_joint(osim, name)
    return joints


def marker_positions(osim: Osim) -> dict[str, dict]:
    """The markers of :data:`MARKERS`: link and position (m, ISB-oriented link frame)."""
    markers = {}
    for mk in MARKERS:
        body, loc = osim.marker_location(mk)
        try:
            link = link_of_body(body)
        except KeyError:
            raise DataFileError(f"{osim.path}: marker '{mk}' is on body '{body}', not one of {list(LINKS.values())}")
        markers[mk] = {"body": link, "position": vec_list(M @ loc)}
    return markers


def reference_subject(osim: Osim, joints: dict, hand: dict) -> dict[str, float]:
    """The DAS4 subject's height (m) and mass (kg) from de Leva (1996).

    Height from the upper-arm length (GH centre, the humerus origin, to the HU joint centre), mass from the
    arm's mass (humerus, ulna, radius and the lumped hand) over the male segment mass fractions.
    """
    upper_arm = float(np.linalg.norm(joints["hu"]["_origin_file"]))  # GH centre is the humerus origin
    arm_mass = sum(osim.mass_properties(b)[0] for b in ("humerus_r", "ulna_r", "radius_r")) + hand["hand_mass"]
    height = upper_arm * DE_LEVA_STATURE_MM / DE_LEVA_UPPER_ARM_MM
    body_mass = arm_mass / sum(DE_LEVA_MASS_FRACTIONS.values())
    return {"upper_arm_m": upper_arm, "arm_mass": arm_mass, "height_m": height, "body_mass": body_mass}


def scapulothoracic_section(osim: Osim) -> dict:
    """The thorax ellipsoid (DAS4 WrapEllipsoid serr_ant) and the scapular contact points (DAS3)."""
    e_centre, e_dims = osim.wrap_ellipsoid("thorax", "serr_ant")
    contact = {k: M @ np.array(v) for k, v in DAS3_CONTACT_FILE.items()}
    return {
        "ellipsoid": {
            "body": "thorax",
            "centre": vec_list(M @ e_centre),
            "radii": vec_list([e_dims[2], e_dims[1], e_dims[0]]),
            "source": "DAS4 WrapEllipsoid serr_ant",
        },
        "contact_points": {
            "TS": {"body": "scapula", "position": vec_list(contact["TS"])},
            "AI": {"body": "scapula", "position": vec_list(contact["AI"])},
            "source": (
                "DAS3, Chadwick et al. 2014 (contact points; the DAS4 TS and AI markers lie "
                "3.5-4 cm dorsal to the bone)"
            ),
        },
    }


def model_document(osim: Osim, sha256: str, joints: dict, markers: dict, hand: dict, subject: dict) -> dict:
    """``urdf/shoulder.json``: markers, scapulothoracic data, conoid points, joint conventions, hand, subject."""
    return {
        "format_version": 1,
        "source": source_info(sha256),
        "frame_convention": (
            "Each link frame has the origin of its DAS4 body frame; its axes are ISB-oriented "
            "(x anterior, y up, z lateral for the right arm). A vector given in the DAS4 file "
            "(x lateral, y up, z posterior) maps as v = M @ v_file with "
            "M = [[0, 0, -1], [0, 1, 0], [1, 0, 0]] (det +1); inertia I = M I_file M^T. "
            "Lengths in m, angles in rad."
        ),
        "bodies": list(LINKS),
        "markers": markers,
        "scapulothoracic": scapulothoracic_section(osim),
        "conoid": {
            "clavicle": vec_list(M @ np.array(DAS3_CONOID_FILE["clavicle"])),
            "scapula": vec_list(M @ np.array(DAS3_CONOID_FILE["scapula"])),
            "source": "DAS3",
        },
        "joints": {name: {k: v for k, v in j.items() if not k.startswith("_")} for name, j in joints.items()},
        "hand": {
            "lumped_into": "radius",
            "bodies": hand["hand_bodies"],
            "mass_kg": num(hand["hand_mass"]),
            "note": (
                "The DAS4 hand bodies below radius_r, placed at the default coordinate values "
                "(spline joint functions interpolated linearly between knots), are merged into the "
                "radius link: total mass, combined centre of mass, inertia about it by the "
                "parallel-axis theorem. The file gives these bodies a negative Izz; its magnitude "
                "is used."
            ),
        },
        "reference_subject": {
            "height_m": num(subject["height_m"]),
            "mass_kg": num(subject["body_mass"]),
            "method": (
                "height = |GH joint centre - HU joint centre| * 1741 / 281.7; mass = (humerus + ulna + "
                "radius + hand mass) / (0.0271 + 0.0162 + 0.0061); male values of " + DE_LEVA_CITATION
            ),
        },
    }


def urdf_text(inertials: dict, joints: dict, sha256: str, visuals: dict[str, list[str]]) -> str:
    """``urdf/shoulder.urdf``: the six links with their inertia and visual meshes, the five joints.

    ``visuals`` maps a link to the names of its meshes (``../meshes/<name>.stl``), in order.
    """
    L = []
    L.append('<?xml version="1.0"?>')
    L.append(f"<!-- Generated by tools/import_das4.py from {OSIM_NAME} (sha256 {sha256}). Do not edit by hand. -->")
    L.append("<!-- DAS4 arm model, github.com/AbdnBiomechEng/arm-model commit 2ca450f, MIT licence. -->")
    L.append("<!-- Body frames: DAS4 origins, ISB-oriented axes (x anterior, y up, z lateral). SI units. -->")
    L.append('<robot name="shoulder">')
    for link in LINKS:
        ine = inertials[link]
        I = ine["inertia"]
        L.append(f'  <link name="{link}">')
        L.append("    <inertial>")
        L.append(f'      <origin xyz="{fmt_vec(ine["com"])}" rpy="0 0 0"/>')
        L.append(f'      <mass value="{fmt(ine["mass"])}"/>')
        L.append(
            f'      <inertia ixx="{fmt(I[0, 0])}" ixy="{fmt(I[0, 1])}" ixz="{fmt(I[0, 2])}" '
            f'iyy="{fmt(I[1, 1])}" iyz="{fmt(I[1, 2])}" izz="{fmt(I[2, 2])}"/>'
        )
        L.append("    </inertial>")
        for mname in visuals.get(link, []):
            L.append(f'    <visual name="{mname}">')
            L.append('      <origin xyz="0 0 0" rpy="0 0 0"/>')
            L.append(f'      <geometry><mesh filename="../meshes/{mname}.stl"/></geometry>')
            L.append("    </visual>")
        L.append("  </link>")
    for name, j in joints.items():
        if j["type"] == "revolute":
            L.append(f'  <joint name="{name}" type="revolute">')
            L.append(f'    <origin xyz="{fmt_vec(M @ j["_origin_file"])}" rpy="0 0 0"/>')
        else:
            L.append(f'  <joint name="{name}" type="floating">')
            L.append(f'    <origin xyz="{fmt_vec(M @ j["_centre_file"])}" rpy="0 0 0"/>')
        L.append(f'    <parent link="{j["parent"]}"/>')
        L.append(f'    <child link="{j["child"]}"/>')
        if j["type"] == "revolute":
            lo, hi = j["range_rad"]
            L.append(f'    <axis xyz="{fmt_vec(j["axis"])}"/>')
            L.append(
                f'    <limit lower="{fmt(lo)}" upper="{fmt(hi)}" '
                f'effort="{fmt(HINGE_LIMIT_EFFORT)}" velocity="{fmt(HINGE_LIMIT_VELOCITY)}"/>'
            )
        L.append("  </joint>")
    L.append("</robot>")
    return "\n".join(L) + "\n"
