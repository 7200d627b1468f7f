"""The muscles: DAS4's 138 shoulder and elbow elements as the Delft set, and their merge into Quental's.

``urdf/muscles_delft.json`` has one bundle per DAS4 ``Schutte1993Muscle_Deprecated`` element (28 muscles),
with its parameters, fixed path points in the ISB-oriented link frames, and the wrap objects it uses, each
wrap assigned once to a path segment. ``urdf/muscles_quental.json`` merges 135 of these elements into the
21 muscles and 69 bundles of Quental et al. (2016) by the rule :data:`QUENTAL_RULE` (largest-remainder
apportionment over runs of merge-compatible elements, in exact rational arithmetic). In both sets the end
points of a wrapped segment that DAS4 puts inside their own obstacle are lifted just outside it
(:func:`lift_end_points`). See docs/muscles.md for the rules and their tables.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from fractions import Fraction
from pathlib import Path

import numpy as np

from das4.osim import DataFileError, Osim, rot_xyz_body_fixed, source_info
from das4.skeleton import LINKS, M, ellipsoid_distance, link_of_body
from das4.writers import num, vec_list

#: DAS4 muscle heads of the shoulder and elbow, in file order, with their element counts.
SHOULDER_HEADS = (
    ("trap_scap", 11), ("trap_clav", 2), ("lev_scap", 2), ("pect_min", 4), ("rhomboid", 5),
    ("serr_ant", 12), ("delt_scap", 11), ("delt_clav", 4), ("coracobr", 3), ("infra", 6),
    ("ter_min", 3), ("ter_maj", 4), ("supra", 4), ("subscap", 11), ("bic_l", 1), ("bic_b", 2),
    ("tric_long", 4), ("lat_dorsi", 6), ("pect_maj_t", 6), ("pect_maj_c", 2),
)
ELBOW_HEADS = (
    ("tric_med", 5), ("tric_lat", 5), ("anconeus", 5), ("brachialis", 7), ("brachiorad", 3),
    ("pron_teres", 2), ("supinator", 5), ("pron_quad", 3),
)
MUSCLE_HEADS = dict(SHOULDER_HEADS + ELBOW_HEADS)
MUSCLE_ELEMENT_TAG = "Schutte1993Muscle_Deprecated"
N_MUSCLE_ELEMENTS = 138

#: Wrap objects that the 138 elements use: name -> (type, link).
WRAP_OBJECTS = {
    "deltoid": ("sphere", "humerus"),
    "inf_sup_sub": ("sphere", "humerus"),
    "infra_cyl": ("cylinder", "humerus"),
    "ter_min_cyl": ("cylinder", "humerus"),
    "ter_lat_pec": ("cylinder", "humerus"),
    "elbow": ("cylinder", "ulna"),
    "elbow_circ": ("cylinder", "ulna"),
    "pron_q_cyl": ("cylinder", "ulna"),
    "bic_radius_cyl": ("cylinder", "radius"),
    "sup_cyl": ("cylinder", "radius"),
    "pron_t_cyl": ("cylinder", "radius"),
    "serr_ant": ("ellipsoid", "thorax"),
}
WRAP_TAGS = {"WrapSphere": "sphere", "WrapCylinder": "cylinder", "WrapEllipsoid": "ellipsoid"}
QUADRANT_SIDES = {
    "all": None,
    **{f"{s}{a}": {"axis": i, "sign": -1 if s == "-" else 1} for i, a in enumerate("xyz") for s in ("", "+", "-")},
}

#: Quental et al. (2016): 21 muscles in 69 bundles; muscle -> DAS4 heads.
QUENTAL_MUSCLES = (
    ("trapezius", ("trap_scap", "trap_clav")),
    ("levator_scapulae", ("lev_scap",)),
    ("rhomboids", ("rhomboid",)),
    ("pectoralis_minor", ("pect_min",)),
    ("serratus_anterior", ("serr_ant",)),
    ("deltoid", ("delt_scap", "delt_clav")),
    ("supraspinatus", ("supra",)),
    ("infraspinatus", ("infra",)),
    ("subscapularis", ("subscap",)),
    ("teres_minor", ("ter_min",)),
    ("teres_major", ("ter_maj",)),
    ("pectoralis_major", ("pect_maj_t", "pect_maj_c")),
    ("latissimus_dorsi", ("lat_dorsi",)),
    ("coracobrachialis", ("coracobr",)),
    ("biceps", ("bic_l", "bic_b")),
    ("triceps", ("tric_long", "tric_med", "tric_lat")),
    ("brachialis", ("brachialis",)),
    ("brachioradialis", ("brachiorad",)),
    ("pronator_teres", ("pron_teres",)),
    ("supinator", ("supinator",)),
    ("anconeus", ("anconeus",)),
)
QUENTAL_N_BUNDLES = 69
QUENTAL_LEFT_OUT = ("pron_quad",)
QUENTAL_CITATION = (
    "Quental C, Folgado J, Ambrosio J, Monteiro J. A new shoulder model with a biologically inspired "
    "glenohumeral joint. Medical Engineering & Physics 38(9):969-977, 2016"
)

DELFT_RULE = (
    "One bundle per DAS4 Schutte1993Muscle_Deprecated element of the shoulder and elbow (138 elements); "
    "the muscle of a bundle is its head, the element name without its trailing number and underscore "
    "(28 muscles). Values and path points are the file's; points are in the ISB-oriented link frames "
    "(v = M @ v_file). Each wrap of an element, in PathWrapSet order, is assigned to the first path segment "
    "(segment i joins points i and i+1) whose two points lie on different bodies and that no earlier wrap "
    "of the element took, within the PathWrap's range if it has one; the assignment is fixed and "
    "pose-independent (OpenSim instead tests every segment at run time)."
)
QUENTAL_RULE = (
    "Quental et al. (2016): 21 muscles in 69 bundles, built from the 135 Delft elements of 27 heads "
    "(pron_quad, not among the 21 muscles, is left out). Each head is cut, in file order, into maximal runs "
    "of consecutive merge-compatible elements (same number of points, same body for each point, same wraps "
    "and wrap segments); this splits subscap (subscap_1..3 have a third, humeral point; subscap_4..11 have "
    "two points) and pron_teres (humeral and ulnar origins), every other head is one run. The 69 bundles are "
    "apportioned to these 29 runs in proportion to their element counts by the largest-remainder (Hamilton) "
    "method in exact rational arithmetic, every run getting at least one bundle (runs whose quota is below "
    "one get one and the rest is re-apportioned among the others until consistent), ties broken by file "
    "order. Each run is split, in file order, into that many contiguous groups whose sizes differ by at most "
    "one, larger groups first. A group is merged into one bundle: points averaged point by point in their "
    "link frames, maximum isometric forces summed, optimal fibre length, tendon slack length and pennation "
    "averaged with the elements' forces as weights, wraps kept. Bundles are named <head>_<k>, k = 1, 2, ... "
    "within the head."
)


def element_head(name: str) -> str:
    """DAS4 element name without its trailing number and underscore (``trap_scap10`` -> ``trap_scap``)."""
    return re.sub(r"\d+$", "", name).rstrip("_")


def _wrap_index(osim: Osim) -> dict[str, list[tuple[str, ET.Element]]]:
    index: dict[str, list[tuple[str, ET.Element]]] = {}
    for bname, b in osim.bodies.items():
        ws = b.find("WrapObjectSet/objects")
        for w in ws if ws is not None else ():
            index.setdefault(w.get("name"), []).append((bname, w))
    return index


def convert_wrap_object(osim: Osim, index: dict, name: str) -> dict:
    """A wrap object in its link frame: type, translation, rotation (wrap frame -> ISB link frame), sizes."""
    kind, link = WRAP_OBJECTS[name]
    found = index.get(name, [])
    if len(found) != 1:
        raise DataFileError(f"{osim.path}: wrap object '{name}' found {len(found)} times, expected once")
    body, w = found[0]
    where = f"wrap object '{name}'"
    if WRAP_TAGS.get(w.tag) != kind:
        raise DataFileError(f"{osim.path}: {where} is a <{w.tag}>, expected a {kind}")
    if body != LINKS[link]:
        raise DataFileError(f"{osim.path}: {where} is on body '{body}', expected '{LINKS[link]}'")
    if (w.findtext("active") or "true").strip() != "true":
        raise DataFileError(f"{osim.path}: {where} is not active")
    quadrant = (w.findtext("quadrant") or "all").strip()
    if quadrant not in QUADRANT_SIDES:
        raise DataFileError(f"{osim.path}: {where} has quadrant '{quadrant}', not one of {list(QUADRANT_SIDES)}")
    R = M @ rot_xyz_body_fixed(osim.floats(w, "xyz_body_rotation", where, 3))
    t = M @ osim.floats(w, "translation", where, 3)
    out = {
        "type": kind,
        "body": link,
        "translation": vec_list(t),
        "rotation": [vec_list(row) for row in R],
        "side": QUADRANT_SIDES[quadrant],
    }
    if kind in ("sphere", "cylinder"):
        r = float(osim.floats(w, "radius", where, 1)[0])
        if not r > 0:
            raise DataFileError(f"{osim.path}: {where} has a non-positive radius {r}")
        out["radius"] = num(r)
    if kind == "cylinder":
        length = float(osim.floats(w, "length", where, 1)[0])
        if not length > 0:
            raise DataFileError(f"{osim.path}: {where} has a non-positive length {length}")
        out["length"] = num(length)
    if kind == "ellipsoid":
        radii = osim.floats(w, "dimensions", where, 3)
        if not np.all(radii > 0):
            raise DataFileError(f"{osim.path}: {where} has non-positive radii {radii.tolist()}")
        out["radii"] = vec_list(radii)
    return out


def assign_wrap_segments(bodies: list[str], wraps: list[dict], where: str) -> list[int]:
    """Segment of each wrap: the first free segment, in path order, joining two different bodies."""
    taken: set[int] = set()
    out = []
    for w in wraps:
        lo, hi = 0, len(bodies) - 2
        if w["range"] is not None:
            lo, hi = w["range"][0] - 1, w["range"][1] - 2  # 1-based points a..b: segments a-1 .. b-2
        for i in range(lo, hi + 1):
            if i not in taken and bodies[i] != bodies[i + 1]:
                taken.add(i)
                out.append(i)
                break
        else:
            raise DataFileError(f"{where}: no free segment between two bodies for wrap '{w['object']}'")
    return out


def read_muscle_element(osim: Osim, name: str, e: ET.Element, wrap_names) -> dict:
    where = f"{osim.path}: muscle element '{name}'"
    values = {}
    for tag in ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length", "pennation_angle_at_optimal"):
        values[tag] = float(osim.floats(e, tag, f"muscle element '{name}'", 1)[0])
    for tag in ("max_isometric_force", "optimal_fiber_length"):
        if not values[tag] > 0:
            raise DataFileError(f"{where}: {tag} {values[tag]:g} is not positive")
    if not values["tendon_slack_length"] >= 0:
        raise DataFileError(f"{where}: tendon_slack_length {values['tendon_slack_length']:g} is negative")
    if not 0 <= values["pennation_angle_at_optimal"] < math.pi / 2:
        raise DataFileError(f"{where}: pennation_angle_at_optimal {values['pennation_angle_at_optimal']:g} "
                            "is not in [0, pi/2)")
    gp = e.find("GeometryPath")
    pps = gp.find("PathPointSet/objects") if gp is not None else None
    if pps is None:
        raise DataFileError(f"{where}: no GeometryPath/PathPointSet")
    bodies, positions = [], []
    for p in pps:
        if p.tag != "PathPoint":
            raise DataFileError(f"{where}: path point '{p.get('name')}' is a <{p.tag}>; only fixed PathPoints "
                                "are supported")
        sock = osim.text(p, "socket_parent_frame", f"muscle element '{name}' point '{p.get('name')}'").strip()
        body = sock[len("/bodyset/"):] if sock.startswith("/bodyset/") else sock
        try:
            link = link_of_body(body)
        except KeyError:
            raise DataFileError(f"{where}: path point '{p.get('name')}' is on unknown body '{sock}'") from None
        bodies.append(link)
        positions.append(M @ osim.floats(p, "location", f"muscle element '{name}' point '{p.get('name')}'", 3))
    if len(bodies) < 2:
        raise DataFileError(f"{where}: {len(bodies)} path points, expected at least 2")
    wraps = []
    pws = gp.find("PathWrapSet/objects")
    for w in pws if pws is not None else ():
        obj = (w.findtext("wrap_object") or "").strip()
        if obj not in wrap_names:
            raise DataFileError(f"{where}: wrap object '{obj}' not found among {sorted(wrap_names)}")
        rng = None
        if w.findtext("range") is not None:
            a, b = (int(float(x)) for x in w.findtext("range").split())
            if (a, b) != (-1, -1):
                if not 1 <= a < b <= len(bodies):
                    raise DataFileError(f"{where}: wrap '{obj}' has range {a} {b} outside the {len(bodies)} points")
                rng = (a, b)
        method = w.findtext("method")
        wraps.append({"object": obj, "method": method.strip() if method else None, "range": rng})
    segments = assign_wrap_segments(bodies, wraps, where)
    return {
        "name": name,
        "head": element_head(name),
        "force": values["max_isometric_force"],
        "lopt": values["optimal_fiber_length"],
        "lts": values["tendon_slack_length"],
        "pennation": values["pennation_angle_at_optimal"],
        "bodies": bodies,
        "positions": positions,
        "wraps": [(w["object"], s) for w, s in zip(wraps, segments)],
        "methods": [(w["object"], w["method"]) for w in wraps],
    }


def muscle_elements(osim: Osim, wrap_names) -> list[dict]:
    """The 138 shoulder and elbow elements, in file order."""
    fs = osim.model.find("ForceSet/objects")
    if fs is None:
        raise DataFileError(f"{osim.path}: no <ForceSet>/<objects> in the model")
    out = []
    for e in fs:
        name = e.get("name") or ""
        if e.tag != MUSCLE_ELEMENT_TAG or element_head(name) not in MUSCLE_HEADS:
            continue
        out.append(read_muscle_element(osim, name, e, wrap_names))
    counts: dict[str, int] = {}
    for el in out:
        counts[el["head"]] = counts.get(el["head"], 0) + 1
    if counts != MUSCLE_HEADS or len(out) != N_MUSCLE_ELEMENTS:
        raise DataFileError(
            f"{osim.path}: shoulder and elbow {MUSCLE_ELEMENT_TAG} elements per head {counts}, "
            f"expected {MUSCLE_HEADS} ({N_MUSCLE_ELEMENTS} elements)"
        )
    order = [el["head"] for el in out]
    for h in MUSCLE_HEADS:
        idx = [i for i, x in enumerate(order) if x == h]
        if idx != list(range(idx[0], idx[0] + len(idx))):
            raise DataFileError(f"{osim.path}: the elements of muscle head '{h}' are not consecutive in the ForceSet")
    return out


def hamilton(total: int, sizes: list[int]) -> list[int]:
    """Largest-remainder apportionment of ``total`` seats, at least one each; ties go to the earlier index.

    Exact rational arithmetic. Units whose quota is below one get one seat, and the remaining seats are
    re-apportioned among the others, until no remaining quota is below one.
    """
    n = len(sizes)
    if total < n:
        raise ValueError(f"cannot give {n} units at least one of {total} seats")
    fixed: set[int] = set()
    while True:
        free = [i for i in range(n) if i not in fixed]
        seats = total - len(fixed)
        pop = sum(sizes[i] for i in free)
        quota = {i: Fraction(seats * sizes[i], pop) for i in free}
        low = [i for i in free if quota[i] < 1]
        if not low:
            break
        fixed.update(low)
    alloc = [1] * n
    for i in free:
        alloc[i] = math.floor(quota[i])
    left = seats - sum(alloc[i] for i in free)
    for i in sorted(free, key=lambda i: (-(quota[i] - alloc[i]), i))[:left]:
        alloc[i] += 1
    assert sum(alloc) == total
    return alloc


def split_sizes(n: int, k: int) -> list[int]:
    """Sizes of k contiguous groups of n items, differing by at most one, larger groups first."""
    q, r = divmod(n, k)
    return [q + 1] * r + [q] * (k - r)


def _favg(values, weights) -> float:
    """Weighted mean in exact arithmetic, rounded once (independent of summation order and platform)."""
    num_ = sum(Fraction(v) * Fraction(w) for v, w in zip(values, weights))
    return float(num_ / sum(Fraction(w) for w in weights))


def bundle_dict(name: str, muscle: str, head: str, group: list[dict]) -> dict:
    forces = [el["force"] for el in group]
    ones = [1] * len(group)
    points = []
    for k, link in enumerate(group[0]["bodies"]):
        points.append({
            "body": link,
            "position": vec_list([_favg([el["positions"][k][c] for el in group], ones) for c in range(3)]),
        })
    return {
        "name": name,
        "muscle": muscle,
        "head": head,
        "elements": [el["name"] for el in group],
        "max_isometric_force_N": num(float(sum(Fraction(f) for f in forces))),
        "optimal_fibre_length_m": num(_favg([el["lopt"] for el in group], forces)),
        "tendon_slack_length_m": num(_favg([el["lts"] for el in group], forces)),
        "pennation_rad": num(_favg([el["pennation"] for el in group], forces)),
        "points": points,
        "wraps": [{"object": o, "segment": s} for o, s in group[0]["wraps"]],
    }


def merge_key(el: dict) -> tuple:
    return (tuple(el["bodies"]), tuple(el["wraps"]))


def quental_groups(elements: list[dict], path: Path) -> list[tuple[str, str, list[dict]]]:
    """(bundle name, muscle, group of elements) of the Quental set, in muscle order."""
    muscle_of = {h: m for m, heads in QUENTAL_MUSCLES for h in heads}
    heads = [h for h in MUSCLE_HEADS if h not in QUENTAL_LEFT_OUT]  # file order
    if set(heads) != set(muscle_of):
        raise DataFileError(f"{path}: the Quental muscles do not cover the heads {heads}")
    runs: list[tuple[str, list[dict]]] = []  # (head, elements), file order
    for h in heads:
        els = [el for el in elements if el["head"] == h]
        for el in els:
            if runs and runs[-1][0] == h and merge_key(runs[-1][1][-1]) == merge_key(el):
                runs[-1][1].append(el)
            else:
                runs.append((h, [el]))
    alloc = hamilton(QUENTAL_N_BUNDLES, [len(els) for _, els in runs])
    groups_of: dict[str, list[list[dict]]] = {h: [] for h in heads}
    for (h, els), k in zip(runs, alloc):
        start = 0
        for size in split_sizes(len(els), k):
            group = els[start:start + size]
            start += size
            if len({merge_key(el) for el in group}) != 1:  # cannot happen by construction; guard
                raise DataFileError(f"{path}: head '{h}': elements {[el['name'] for el in group]} cannot be merged")
            groups_of[h].append(group)
    out = []
    for muscle, mheads in QUENTAL_MUSCLES:
        for h in mheads:
            for k, group in enumerate(groups_of[h], start=1):
                out.append((f"{h}_{k}", muscle, group))
    if len(out) != QUENTAL_N_BUNDLES:
        raise DataFileError(f"{path}: {len(out)} Quental bundles, expected {QUENTAL_N_BUNDLES}")
    return out


def wrap_methods(osim: Osim, elements: list[dict]) -> dict[str, str | None]:
    methods: dict[str, set] = {}
    for el in elements:
        for obj, method in el["methods"]:
            methods.setdefault(obj, set()).add(method)
    out = {}
    for obj, ms in methods.items():
        if len(ms) != 1:
            raise DataFileError(f"{osim.path}: wrap object '{obj}' is used with several methods {sorted(map(str, ms))}")
        out[obj] = ms.pop()
    return out


def wrap_depth(obj: dict, p: np.ndarray) -> tuple[float, bool]:
    """Signed distance (m) of a point (link frame) to a wrap object's surface, negative inside; and for a
    cylinder whether the point lies within its length (always True for the others)."""
    R = np.array(obj["rotation"])
    q = R.T @ (np.asarray(p, float) - np.array(obj["translation"]))
    if obj["type"] == "sphere":
        return float(np.linalg.norm(q)) - obj["radius"], True
    if obj["type"] == "cylinder":
        return float(math.hypot(q[0], q[1])) - obj["radius"], abs(q[2]) <= obj["length"] / 2
    return ellipsoid_distance(q, np.zeros(3), np.array(obj["radii"]))[1], True


#: How far outside its wrapping surface a lifted end point is put (m).
LIFT_MARGIN_M = 0.0005


def lift_end_points(bundles: list[dict], wrap_objects: dict) -> list[dict]:
    """Move the end points of wrapped segments that lie inside their own obstacle onto its surface.

    DAS4 puts the ulnar insertions of 12 triceps elements inside the `elbow` cylinder they wrap over
    (up to 12 mm) and three supinator insertions inside `sup_cyl`. A cord cannot wrap over an obstacle
    from a point inside it (OpenSim then skips the wrap), so each such point is moved radially, in the
    obstacle's frame, to LIFT_MARGIN_M outside its surface: where the tendon leaves the bone. Applied to
    the finished bundles of each set (the Quental set's averaged points included). Returns what was
    moved, for the docs. Modifies ``bundles`` in place.
    """
    moved = []
    for b in bundles:
        for w in b["wraps"]:
            obj = wrap_objects[w["object"]]
            for k in (w["segment"], w["segment"] + 1):
                point = b["points"][k]
                if point["body"] != obj["body"]:
                    continue
                old = np.asarray(point["position"], float)
                depth, _ = wrap_depth(obj, old)
                if depth >= 0:
                    continue
                R, t = np.array(obj["rotation"]), np.array(obj["translation"])
                q = R.T @ (old - t)
                if obj["type"] == "sphere":
                    q = q * (obj["radius"] + LIFT_MARGIN_M) / np.linalg.norm(q)
                elif obj["type"] == "cylinder":
                    scale = (obj["radius"] + LIFT_MARGIN_M) / math.hypot(q[0], q[1])
                    q = np.array([q[0] * scale, q[1] * scale, q[2]])
                else:
                    q = q / np.linalg.norm(q / np.array(obj["radii"]))
                    q = q * (1.0 + LIFT_MARGIN_M / np.linalg.norm(q))
                new = R @ q + t
                moved.append({"element": b["name"], "point": k, "object": w["object"],
                              "depth_mm": -depth * 1000, "shift_mm": float(np.linalg.norm(new - old)) * 1000})
                point["position"] = vec_list(new)
    return moved


def points_inside_wraps(bundles: list[dict], wrap_objects: dict) -> list[dict]:
    """Path points that lie inside a wrap object of their own link (any of the converted objects)."""
    out = []
    for b in bundles:
        for k, pt in enumerate(b["points"]):
            for oname, obj in wrap_objects.items():
                if obj["body"] != pt["body"]:
                    continue
                d, within = wrap_depth(obj, pt["position"])
                if d < 0:
                    out.append({"bundle": b["name"], "point": k, "body": pt["body"], "object": oname,
                                "depth_mm": -d * 1000, "within_length": within,
                                "own": oname in [w["object"] for w in b["wraps"]]})
    return out


def muscle_sets(osim: Osim, sha256: str) -> tuple[dict, dict, dict]:
    """The Delft and Quental muscle documents, and a summary for printing."""
    index = _wrap_index(osim)
    wrap_objects = {name: convert_wrap_object(osim, index, name) for name in WRAP_OBJECTS}
    elements = muscle_elements(osim, wrap_objects)
    methods = wrap_methods(osim, elements)
    unused = sorted(set(WRAP_OBJECTS) - set(methods))
    if unused:
        raise DataFileError(f"{osim.path}: wrap objects {unused} are not used by any shoulder or elbow element")
    for name, obj in wrap_objects.items():
        obj["das4_method"] = methods[name]

    delft_bundles = [bundle_dict(el["name"], el["head"], el["head"], [el]) for el in elements]
    inside = points_inside_wraps(delft_bundles, wrap_objects)  # as in the DAS4 file, before lifting
    lifted = lift_end_points(delft_bundles, wrap_objects)
    muscles = []
    for b in delft_bundles:
        if not muscles or muscles[-1]["name"] != b["muscle"]:
            muscles.append({"name": b["muscle"], "bundles": []})
        muscles[-1]["bundles"].append(b["name"])
    delft = {
        "format_version": 1,
        "set": "delft",
        "source": source_info(sha256),
        "rule": DELFT_RULE,
        "wrap_objects": wrap_objects,
        "muscles": muscles,
        "bundles": delft_bundles,
    }

    q_bundles = [bundle_dict(name, muscle, group[0]["head"], group)
                 for name, muscle, group in quental_groups(elements, osim.path)]
    lift_end_points(q_bundles, wrap_objects)
    q_used = {w["object"] for b in q_bundles for w in b["wraps"]}
    quental = {
        "format_version": 1,
        "set": "quental",
        "source": source_info(sha256),
        "rule": QUENTAL_RULE,
        "wrap_objects": {k: v for k, v in wrap_objects.items() if k in q_used},
        "muscles": [{"name": m, "bundles": [b["name"] for b in q_bundles if b["muscle"] == m]}
                    for m, _ in QUENTAL_MUSCLES],
        "bundles": q_bundles,
    }
    summary = {
        "nontrivial_wraps": [(b["name"], w["object"], w["segment"], [p["body"] for p in b["points"]])
                             for b in delft_bundles for w in b["wraps"] if w["segment"] != 0],
        "inside": inside,
        "lifted": lifted,
        "non_uniform_heads": sorted({el["head"] for el in elements
                                     if merge_key(el) != merge_key(next(e for e in elements
                                                                        if e["head"] == el["head"]))}),
    }
    return delft, quental, summary


def quental_table(doc: dict) -> str:
    """Markdown tables of a Quental muscle document: muscles, heads and bundle counts; bundles and elements."""
    heads_of = dict(QUENTAL_MUSCLES)
    by_head: dict[str, list[dict]] = {}
    for b in doc["bundles"]:
        by_head.setdefault(b["head"], []).append(b)
    L = ["| muscle | DAS4 heads (elements) | bundles |", "|---|---|---|"]
    total_e = total_b = 0
    for m in doc["muscles"]:
        parts = []
        for h in heads_of[m["name"]]:
            n_el = sum(len(b["elements"]) for b in by_head[h])
            parts.append(f"{h} ({n_el}) -> {len(by_head[h])}")
            total_e += n_el
        total_b += len(m["bundles"])
        L.append(f"| {m['name']} | {', '.join(parts)} | {len(m['bundles'])} |")
    L.append(f"| **total: {len(doc['muscles'])} muscles** | {total_e} elements | {total_b} |")
    L.append("")
    L.append("| muscle | head | bundle | DAS4 elements merged |")
    L.append("|---|---|---|---|")
    for b in doc["bundles"]:
        L.append(f"| {b['muscle']} | {b['head']} | {b['name']} | {', '.join(b['elements'])} |")
    return "\n".join(L) + "\n"
