"""Tests of tools/import_das4.py (the package tools/das4) and of the files it wrote (urdf/, meshes/).

The tests that re-run the importer need the DAS4 source data in ``../shared`` (or
``$SHOULDER_SHARED_DIR``); the others check the committed files alone.
"""

from __future__ import annotations

import importlib.util
import json
import os
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO / "tools") not in sys.path:
    sys.path.insert(0, str(REPO / "tools"))  # the importer's package, tools/das4, as tools/import_das4.py does

from das4 import cli, meshes, muscles, skeleton, writers  # noqa: E402  (after the path above)
from das4.build import build  # noqa: E402
from das4.osim import DataFileError, Osim  # noqa: E402

URDF = REPO / "urdf" / "shoulder.urdf"
JSON = REPO / "urdf" / "shoulder.json"
DELFT = REPO / "urdf" / "muscles_delft.json"
QUENTAL = REPO / "urdf" / "muscles_quental.json"
MUSCLES_DOC = REPO / "docs" / "muscles.md"
MESH_DIR = REPO / "meshes"
MESH_NAMES = ("thorax_ribs", "thorax_spine", "clavicle", "scapula", "humerus", "ulna", "radius")
M = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])


def _shared_dir() -> Path:
    env = os.environ.get("SHOULDER_SHARED_DIR")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "shared"


def _load_importer():
    """The command, tools/import_das4.py, loaded as a module (it puts tools/ on the module path)."""
    spec = importlib.util.spec_from_file_location("import_das4", REPO / "tools" / "import_das4.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def importer():
    return _load_importer()


@pytest.fixture(scope="module")
def source() -> Path:
    src = _shared_dir() / "data" / "das4-arm-model"
    if not (src / "das4_v4.osim").is_file():
        pytest.skip(
            "../shared/data/das4-arm-model not found: the importer test needs the DAS4 source data "
            "(set SHOULDER_SHARED_DIR)"
        )
    return src


@pytest.fixture(scope="module")
def meta() -> dict:
    return json.loads(JSON.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def urdf_root() -> ET.Element:
    return ET.parse(URDF).getroot()


def read_stl(path: Path) -> np.ndarray:
    """Triangles (n, 3, 3) of a binary STL file."""
    data = path.read_bytes()
    n = int.from_bytes(data[80:84], "little")
    rec = np.frombuffer(data[84:], dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")], count=n)
    return rec["v"].astype(float)


def link_inertial(urdf_root: ET.Element, link: str) -> tuple[float, np.ndarray, np.ndarray]:
    el = urdf_root.find(f"link[@name='{link}']/inertial")
    mass = float(el.find("mass").get("value"))
    com = np.array(el.find("origin").get("xyz").split(), dtype=float)
    a = {k: float(v) for k, v in el.find("inertia").attrib.items()}
    inertia = np.array(
        [[a["ixx"], a["ixy"], a["ixz"]], [a["ixy"], a["iyy"], a["iyz"]], [a["ixz"], a["iyz"], a["izz"]]]
    )
    return mass, com, inertia


def joint_origin(urdf_root: ET.Element, joint: str) -> np.ndarray:
    return np.array(urdf_root.find(f"joint[@name='{joint}']/origin").get("xyz").split(), dtype=float)


def rot(axis, angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=float)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


X, Y, Z = (1, 0, 0), (0, 1, 0), (0, 0, 1)


# --------------------------------------------------------------------------- regeneration


def test_importer_reproduces_committed_files(importer, source, tmp_path):
    assert importer.main(["--source", str(source), "--out", str(tmp_path), "--quiet"]) == 0
    written = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*") if p.is_file())
    expected = ["urdf/shoulder.json", "urdf/shoulder.urdf", "urdf/muscles_delft.json", "urdf/muscles_quental.json"]
    expected += [f"meshes/{n}.stl" for n in sorted(MESH_NAMES)]
    assert written == sorted(expected)
    for rel in written:
        committed = REPO / rel
        assert committed.is_file(), f"{rel} is written by the importer but not committed"
        assert (tmp_path / rel).read_bytes() == committed.read_bytes(), (
            f"{rel} differs from the committed file: re-run python tools/import_das4.py"
        )


def test_missing_body_names_file_and_body(importer, source, tmp_path):
    tree = ET.parse(source / "das4_v4.osim")
    objects = tree.getroot().find("Model/BodySet/objects")
    objects.remove(objects.find("Body[@name='scapula_r']"))
    broken = tmp_path / "das4_v4.osim"
    tree.write(broken)
    with pytest.raises(DataFileError, match="scapula_r") as info:
        importer.main(["--source", str(tmp_path), "--out", str(tmp_path / "out"), "--quiet"])
    assert str(broken) in str(info.value)
    assert not (tmp_path / "out").exists()


def test_missing_marker_names_it(source, tmp_path):
    tree = ET.parse(source / "das4_v4.osim")
    objects = tree.getroot().find("Model/MarkerSet/objects")
    objects.remove(objects.find("Marker[@name='TS']"))
    tree.write(tmp_path / "das4_v4.osim")
    with pytest.raises(DataFileError, match="marker 'TS' not found"):
        build(tmp_path)


# --------------------------------------------------------------------------- frame mapping


@pytest.mark.parametrize("last_axis", ["x", "y"])
def test_euler_chain_conjugation(last_axis):
    """File chain Ry(a) Rz(b) R_last(c) equals R_Y(a) R_X(-b) R_{Z|Y}(c) in ISB axes."""
    rng = np.random.default_rng(20240611)
    file_last, isb_last = (X, Z) if last_axis == "x" else (Y, Y)
    for a, b, c in rng.uniform(-np.pi, np.pi, size=(200, 3)):
        R_file = rot(Y, a) @ rot(Z, b) @ rot(file_last, c)
        R_isb = rot(Y, a) @ rot(X, -b) @ rot(isb_last, c)
        np.testing.assert_allclose(M @ R_file @ M.T, R_isb, atol=1e-12)
    assert np.isclose(np.linalg.det(M), 1.0)


def test_joint_ranges_follow_the_mapping(source, meta):
    osim = Osim(source / "das4_v4.osim")
    for name, chain in (("sc", ("sc1", "sc2", "sc3")), ("ac", ("ac1", "ac2", "ac3")), ("gh", ("gh1", "gh2", "gh3"))):
        j = meta["joints"][name]
        file_ranges = []
        for jn, cn in zip(chain, j["das4_coordinates"]):
            file_ranges.append(osim.coordinates(jn)[cn]["range"])
        np.testing.assert_allclose(j["range_rad"][0], file_ranges[0])
        np.testing.assert_allclose(j["range_rad"][1], [-file_ranges[1][1], -file_ranges[1][0]])
        np.testing.assert_allclose(j["range_rad"][2], file_ranges[2])
        for lo, hi in j["range_rad"]:
            assert lo <= hi


def test_default_pose_matches_file_chain(source, meta):
    """Pinocchio with the JSON's ISB default angles places the scapula where DAS4's chain does."""
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(str(URDF))
    data = model.createData()
    q = pin.neutral(model)
    seq_axes = {"YXZ": (Y, X, Z), "YXY": (Y, X, Y)}
    for name in ("sc", "ac", "gh"):
        j = meta["joints"][name]
        R = np.eye(3)
        for axis, angle in zip(seq_axes[j["sequence"]], j["default_rad"]):
            R = R @ rot(axis, angle)
        idx = model.getJointId(name)
        q[model.idx_qs[idx] + 3 : model.idx_qs[idx] + 7] = pin.Quaternion(R).coeffs()
    pin.forwardKinematics(model, data, q)
    osim = Osim(source / "das4_v4.osim")
    R_file, p_file = np.eye(3), np.zeros(3)
    for jn in ("sc1", "sc2", "sc3", "ac1", "ac2", "ac3", "gh1", "gh2", "gh3"):
        fr = osim.joint_frames(jn)
        R_j, _ = osim.custom_joint_transform(jn)
        p_file = p_file + R_file @ fr["parent"]["translation"]
        R_file = R_file @ R_j
    oMh = data.oMi[model.getJointId("gh")]
    np.testing.assert_allclose(oMh.rotation, M @ R_file @ M.T, atol=1e-9)
    np.testing.assert_allclose(oMh.translation, M @ p_file, atol=1e-9)


# --------------------------------------------------------------------------- committed files


def test_urdf_validates_with_yourdfpy():
    yourdfpy = pytest.importorskip("yourdfpy")
    robot = yourdfpy.URDF.load(str(URDF), build_scene_graph=False, load_meshes=False)
    assert robot.validate()
    assert [link.name for link in robot.robot.links] == ["thorax", "clavicle", "scapula", "humerus", "ulna", "radius"]
    with_meshes = yourdfpy.URDF.load(str(URDF), build_scene_graph=True, load_meshes=True)
    assert len(with_meshes.scene.geometry) == len(MESH_NAMES)


def test_pinocchio_loads_the_urdf():
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(str(URDF))
    assert (model.nq, model.nv) == (23, 20)
    kinds = {model.names[i]: model.joints[i].shortname() for i in range(1, model.njoints)}
    assert kinds == {
        "sc": "JointModelFreeFlyer",
        "ac": "JointModelFreeFlyer",
        "gh": "JointModelFreeFlyer",
        "hu": "JointModelRevoluteUnaligned",
        "ru": "JointModelRevoluteUnaligned",
    }
    for name in ("hu", "ru"):
        idx = model.idx_qs[model.getJointId(name)]
        assert model.lowerPositionLimit[idx] < model.upperPositionLimit[idx]


@pytest.mark.parametrize("name", MESH_NAMES)
def test_mesh_is_binary_stl(name):
    data = (MESH_DIR / f"{name}.stl").read_bytes()
    n = int.from_bytes(data[80:84], "little")
    assert n > 0
    assert len(data) == 84 + 50 * n
    assert not data[:5].lower().startswith(b"solid")
    assert len(data) <= 1_000_000  # small enough to ship; none is decimated
    tri = read_stl(MESH_DIR / f"{name}.stl")
    assert np.all(np.isfinite(tri))


def test_urdf_meshes_are_committed(urdf_root):
    names = sorted(m.get("filename") for m in urdf_root.iter("mesh"))
    assert names == sorted(f"../meshes/{n}.stl" for n in MESH_NAMES)


@pytest.mark.parametrize("link", ["thorax", "clavicle", "scapula", "humerus", "ulna", "radius"])
def test_inertia_is_physical(urdf_root, link):
    mass, _, inertia = link_inertial(urdf_root, link)
    assert mass > 0
    np.testing.assert_array_equal(inertia, inertia.T)
    eig = np.linalg.eigvalsh(inertia)
    assert np.all(eig > 0)
    a, b, c = eig
    assert a + b >= c * (1 - 1e-9)


def test_arm_mass_matches_osim(urdf_root, source, meta):
    osim = ET.parse(source / "das4_v4.osim").getroot()
    masses = {b.get("name"): float(b.findtext("mass")) for b in osim.find("Model/BodySet/objects")}
    # Everything but thorax, clavicle and scapula belongs to the arm (the Euler-chain bodies are massless).
    arm = sum(m for n, m in masses.items() if n not in ("thorax", "clavicle_r", "scapula_r"))
    urdf_arm = sum(link_inertial(urdf_root, link)[0] for link in ("humerus", "ulna", "radius"))
    assert urdf_arm == pytest.approx(arm, rel=1e-9)
    hand = sum(masses[b] for b in meta["hand"]["bodies"])
    assert meta["hand"]["mass_kg"] == pytest.approx(hand, rel=1e-9)
    assert link_inertial(urdf_root, "radius")[0] == pytest.approx(masses["radius_r"] + hand, rel=1e-9)


def test_json_structure(meta):
    assert meta["format_version"] == 1
    assert meta["bodies"] == ["thorax", "clavicle", "scapula", "humerus", "ulna", "radius"]
    assert set(meta["markers"]) == {"IJ", "C7", "T8", "PX", "SC", "AC", "AA", "TS", "AI", "GH", "EL", "EM", "US", "RS"}
    assert meta["source"]["commit"] == "2ca450f"
    assert {j: meta["joints"][j]["type"] for j in meta["joints"]} == {
        "sc": "spherical", "ac": "spherical", "gh": "free_flyer", "hu": "revolute", "ru": "revolute"
    }
    np.testing.assert_allclose(
        meta["scapulothoracic"]["contact_points"]["TS"]["position"], M @ [-0.1274, -0.0228, -0.0346]
    )
    np.testing.assert_allclose(meta["conoid"]["scapula"], M @ [-0.0536, -0.0009, -0.0266])
    ell = meta["scapulothoracic"]["ellipsoid"]
    np.testing.assert_allclose(ell["radii"], [0.0944, 0.2079, 0.147])
    np.testing.assert_allclose(ell["centre"], [-0.0591, -0.1486, 0.0])
    ref = meta["reference_subject"]
    assert 1.6 < ref["height_m"] < 2.0 and 55 < ref["mass_kg"] < 95


def test_reference_subject_formula(urdf_root, meta):
    upper_arm = np.linalg.norm(joint_origin(urdf_root, "hu"))
    arm = sum(link_inertial(urdf_root, link)[0] for link in ("humerus", "ulna", "radius"))
    ref = meta["reference_subject"]
    assert ref["height_m"] == pytest.approx(upper_arm * 1741 / 281.7, rel=1e-8)
    assert ref["mass_kg"] == pytest.approx(arm / (0.0271 + 0.0162 + 0.0061), rel=1e-8)


def test_hinge_axes_match_urdf(urdf_root, meta):
    for name in ("hu", "ru"):
        axis = np.array(urdf_root.find(f"joint[@name='{name}']/axis").get("xyz").split(), dtype=float)
        assert np.linalg.norm(axis) == pytest.approx(1.0, abs=1e-9)
        np.testing.assert_allclose(axis, meta["joints"][name]["axis"])
    # The elbow hinge is near the ISB z axis (lateral), pronation-supination near y (the forearm's long axis).
    assert abs(meta["joints"]["hu"]["axis"][2]) > 0.99
    assert abs(meta["joints"]["ru"]["axis"][1]) > 0.99


def test_landmarks_in_isb_axes(urdf_root, meta):
    mk = {k: np.array(v["position"]) for k, v in meta["markers"].items()}
    assert mk["C7"][0] < mk["IJ"][0]  # C7 posterior of IJ
    assert mk["IJ"][1] > mk["PX"][1]  # IJ above PX
    assert mk["EL"][2] > mk["EM"][2]  # lateral epicondyle lateral of the medial one
    np.testing.assert_allclose(mk["GH"], 0.0, atol=1e-12)  # GH at the humerus origin
    # At the zero pose every frame is parallel to the thorax: add offsets.
    sc = joint_origin(urdf_root, "sc")
    ac = joint_origin(urdf_root, "ac")
    sc_marker = sc + mk["SC"]
    ac_marker = sc + ac + mk["AC"]
    assert ac_marker[2] > sc_marker[2] + 0.1  # AC about 15-20 cm lateral of SC
    assert meta["markers"]["SC"]["body"] == "clavicle" and meta["markers"]["AC"]["body"] == "scapula"


# Largest distance (m) from a marker to the nearest vertex of its body's mesh. The DAS4 scapular
# markers AA, TS and AI sit 3.5-4 cm dorsal of the bone (see docs/data.md); the styloid markers
# are skin points, within 2.5 cm.
MARKER_NEAR_MESH = {
    "humerus": {"EL": 0.02, "EM": 0.02},
    "clavicle": {"SC": 0.02},
    "scapula": {"AC": 0.02},
    "ulna": {"US": 0.025},
    "radius": {"RS": 0.025},
    "thorax_ribs": {"IJ": 0.01, "PX": 0.03},
    "thorax_spine": {"C7": 0.04, "T8": 0.04},
}


@pytest.mark.parametrize("mesh", sorted(MARKER_NEAR_MESH))
def test_meshes_lie_near_their_markers(meta, mesh):
    verts = read_stl(MESH_DIR / f"{mesh}.stl").reshape(-1, 3)
    for marker, tol in MARKER_NEAR_MESH[mesh].items():
        d = np.min(np.linalg.norm(verts - meta["markers"][marker]["position"], axis=1))
        assert d < tol, f"marker {marker} is {d * 1000:.1f} mm from the {mesh} mesh"


def test_humerus_mesh_contains_gh_and_reaches_elbow(urdf_root):
    verts = read_stl(MESH_DIR / "humerus.stl").reshape(-1, 3)
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    assert np.all(lo < -0.01) and np.all(hi[[0, 2]] > 0.01) and hi[1] > 0.01  # GH centre well inside
    assert 0.28 < hi[1] - lo[1] < 0.35  # a humerus about 0.3 m long: vertex units are metres
    hu = joint_origin(urdf_root, "hu")
    assert lo[1] < hu[1] < lo[1] + 0.03


def test_scapular_markers_dorsal_and_contacts_on_bone(meta):
    verts = read_stl(MESH_DIR / "scapula.stl").reshape(-1, 3)
    for name in ("TS", "AI"):
        marker = np.array(meta["markers"][name]["position"])
        contact = np.array(meta["scapulothoracic"]["contact_points"][name]["position"])
        d_marker = np.min(np.linalg.norm(verts - marker, axis=1))
        d_contact = np.min(np.linalg.norm(verts - contact, axis=1))
        assert 0.03 < d_marker < 0.05
        assert d_contact < 0.03
        assert contact[0] > marker[0] + 0.05  # contact points ventral (anterior) of the dorsal markers
    for body in ("clavicle", "scapula"):
        verts = read_stl(MESH_DIR / f"{body}.stl").reshape(-1, 3)
        assert np.min(np.linalg.norm(verts - meta["conoid"][body], axis=1)) < 0.01


# --------------------------------------------------------------------------- importer helpers


def test_physical_inertia_fixes_only_what_is_wrong():
    good = np.diag([1.0, 2.0, 2.5])
    same, changed = skeleton.physical_inertia(good)
    assert not changed and same is good
    rng = np.random.default_rng(7)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    bad = Q @ np.diag([0.1, 1.0, 2.0]) @ Q.T
    fixed, changed = skeleton.physical_inertia(bad)
    assert changed
    np.testing.assert_allclose(np.linalg.eigvalsh(fixed), [1.0, 1.0, 2.0], atol=1e-12)
    np.testing.assert_array_equal(fixed, fixed.T)


def test_ellipsoid_distance_closed_form():
    centre, radii = np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.5, 0.5])
    f, d = skeleton.ellipsoid_distance(centre + [0.6, 0.0, 0.0], centre, radii)
    assert f == pytest.approx(0.44) and d == pytest.approx(0.1)
    f, d = skeleton.ellipsoid_distance(centre + [0.0, 0.0, -0.2], centre, radii)
    assert f == pytest.approx(-0.84) and d == pytest.approx(-0.3)
    # On the short axis of an ellipsoid the closest point is the axis' end.
    f, d = skeleton.ellipsoid_distance([0.0, 0.0, 0.25], np.zeros(3), np.array([0.3, 0.4, 0.2]))
    assert d == pytest.approx(0.05)


def test_vtp_polygons_are_fanned(tmp_path):
    vtp = tmp_path / "quad.vtp"
    vtp.write_text(
        '<?xml version="1.0"?><VTKFile type="PolyData"><PolyData>'
        '<Piece NumberOfPoints="5" NumberOfPolys="2"><Points>'
        '<DataArray type="Float32" NumberOfComponents="3" format="ascii">'
        "0 0 0 1 0 0 1 1 0 0 1 0 2 0 0</DataArray></Points><Polys>"
        '<DataArray type="Int32" Name="connectivity" format="ascii">0 1 2 3 1 4 2</DataArray>'
        '<DataArray type="Int32" Name="offsets" format="ascii">4 7</DataArray>'
        "</Polys></Piece></PolyData></VTKFile>"
    )
    verts, tris = meshes.read_vtp(vtp)
    assert verts.shape == (5, 3)
    assert tris.tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 2]]
    data = writers.stl_bytes(verts, tris)
    assert len(data) == 84 + 50 * 3
    normals = np.frombuffer(data[84:], dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])["n"]
    np.testing.assert_allclose(normals, [[0, 0, 1]] * 3)


def test_default_source_follows_env(monkeypatch, tmp_path):
    monkeypatch.setenv("SHOULDER_SHARED_DIR", str(tmp_path))
    assert cli.default_source() == tmp_path / "data" / "das4-arm-model"
    with pytest.raises(DataFileError, match="das4_v4.osim: file not found"):
        build(cli.default_source())


# --------------------------------------------------------------------------- muscles


@pytest.fixture(scope="module")
def delft() -> dict:
    return json.loads(DELFT.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def quental() -> dict:
    return json.loads(QUENTAL.read_text(encoding="utf-8"))


QUENTAL_COUNTS = {
    "trapezius": 7, "levator_scapulae": 1, "rhomboids": 3, "pectoralis_minor": 2, "serratus_anterior": 6,
    "deltoid": 8, "supraspinatus": 2, "infraspinatus": 3, "subscapularis": 6, "teres_minor": 2,
    "teres_major": 2, "pectoralis_major": 4, "latissimus_dorsi": 3, "coracobrachialis": 2, "biceps": 2,
    "triceps": 6, "brachialis": 3, "brachioradialis": 1, "pronator_teres": 2, "supinator": 2, "anconeus": 2,
}


def test_muscle_sets_structure(delft, quental, meta):
    for doc, name in ((delft, "delft"), (quental, "quental")):
        assert doc["format_version"] == 1 and doc["set"] == name
        assert doc["source"] == meta["source"]
        names = [b["name"] for b in doc["bundles"]]
        assert len(set(names)) == len(names)
        assert [n for m in doc["muscles"] for n in m["bundles"]] == names
        for b in doc["bundles"]:
            assert b["max_isometric_force_N"] > 0 and b["optimal_fibre_length_m"] > 0
            assert len(b["points"]) >= 2 and all(p["body"] in meta["bodies"] for p in b["points"])
            for w in b["wraps"]:
                assert w["object"] in doc["wrap_objects"]
                i = w["segment"]
                assert b["points"][i]["body"] != b["points"][i + 1]["body"]
    assert len(delft["bundles"]) == 138 and len(delft["muscles"]) == 28
    assert all(b["elements"] == [b["name"]] and b["muscle"] == b["head"] for b in delft["bundles"])
    assert len(delft["wrap_objects"]) == 12
    assert {m["name"]: len(m["bundles"]) for m in quental["muscles"]} == QUENTAL_COUNTS
    assert len(quental["bundles"]) == 69 and len(quental["muscles"]) == 21
    assert "pron_q_cyl" not in quental["wrap_objects"] and len(quental["wrap_objects"]) == 11


def test_every_delft_element_in_one_quental_bundle(delft, quental):
    merged = [e for b in quental["bundles"] for e in b["elements"]]
    assert len(merged) == len(set(merged)) == 135
    left_out = {b["name"] for b in delft["bundles"]} - set(merged)
    assert left_out == {"pron_quad_1", "pron_quad_2", "pron_quad_3"}
    assert set(merged) <= {b["name"] for b in delft["bundles"]}


def test_quental_bundles_recomputed_from_delft(delft, quental):
    """Merged values from the Delft file: forces summed, lengths force-weighted, points averaged."""
    by_name = {b["name"]: b for b in delft["bundles"]}
    checked_heads = set()
    for q in quental["bundles"]:
        els = [by_name[e] for e in q["elements"]]
        # Merged elements are compatible: same bodies per point and same wraps.
        for e in els:
            assert e["head"] == q["head"]
            assert [p["body"] for p in e["points"]] == [p["body"] for p in q["points"]]
            assert e["wraps"] == q["wraps"]
        if q["head"] not in ("delt_scap", "subscap", "rhomboid", "pect_maj_t", "serr_ant"):
            continue
        checked_heads.add(q["head"])
        f = np.array([e["max_isometric_force_N"] for e in els])
        assert q["max_isometric_force_N"] == pytest.approx(f.sum(), rel=1e-9)
        for key in ("optimal_fibre_length_m", "tendon_slack_length_m", "pennation_rad"):
            expected = float(np.dot(f, [e[key] for e in els]) / f.sum())
            assert q[key] == pytest.approx(expected, rel=1e-9, abs=1e-12), (q["name"], key)
        for k, p in enumerate(q["points"]):
            mean = np.mean([e["points"][k]["position"] for e in els], axis=0)
            lifted_from = [
                w for w in q["wraps"]
                if k in (w["segment"], w["segment"] + 1)
                and q["points"][k]["body"] == quental["wrap_objects"][w["object"]]["body"]
                and muscles.wrap_depth(quental["wrap_objects"][w["object"]], mean)[0] < 0
            ]
            if lifted_from:  # the average fell inside the obstacle: it was lifted to its surface
                obj = quental["wrap_objects"][lifted_from[0]["object"]]
                depth, _ = muscles.wrap_depth(obj, np.array(p["position"]))
                # radially to the margin: exactly for spheres and cylinders; for the ellipsoid along the
                # centre ray, so its normal distance is at most the margin
                assert 0.0 < depth <= muscles.LIFT_MARGIN_M + 1e-9, (q["name"], k, depth)
                continue
            np.testing.assert_allclose(p["position"], mean, rtol=1e-9, atol=1e-12)
    assert len(checked_heads) == 5


@pytest.mark.parametrize("set_name", ["delft", "quental"])
def test_wrapped_end_points_lie_outside_their_obstacle(set_name, delft, quental):
    """The lift: every end point of a wrapped segment on the obstacle's body is at least 0.5 mm outside it,
    and the DAS4 triceps insertions that were inside the elbow cylinder now sit exactly 0.5 mm outside."""
    doc = {"delft": delft, "quental": quental}[set_name]
    lifted = 0
    for b in doc["bundles"]:
        for w in b["wraps"]:
            obj = doc["wrap_objects"][w["object"]]
            for k in (w["segment"], w["segment"] + 1):
                if b["points"][k]["body"] != obj["body"]:
                    continue
                depth, _ = muscles.wrap_depth(obj, np.array(b["points"][k]["position"]))
                assert depth >= 0.0, (b["name"], k, depth)  # nothing inside; lifted points sit at the margin
                lifted += abs(depth - muscles.LIFT_MARGIN_M) < 1e-9
    assert lifted >= (15 if set_name == "delft" else 5)


def test_quental_groups_are_contiguous_and_balanced(delft, quental):
    order = [b["name"] for b in delft["bundles"]]
    by_head: dict[str, list[list[str]]] = {}
    for q in quental["bundles"]:
        idx = [order.index(e) for e in q["elements"]]
        assert idx == list(range(idx[0], idx[0] + len(idx)))
        by_head.setdefault(q["head"], []).append(q["elements"])
    for head, groups in by_head.items():
        assert [g[0] for g in groups] == sorted((g[0] for g in groups), key=order.index)
        sizes = [len(g) for g in groups]
        assert max(sizes) - min(sizes) <= 1, head
        assert [q["name"] for q in quental["bundles"] if q["head"] == head] == [
            f"{head}_{k}" for k in range(1, len(groups) + 1)
        ]


def test_wrap_object_frames(delft):
    for name, w in delft["wrap_objects"].items():
        R = np.array(w["rotation"])
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9, err_msg=name)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-9)
        assert {"sphere": "radius", "cylinder": "radius", "ellipsoid": "radii"}[w["type"]] in w
    assert delft["wrap_objects"]["elbow"]["side"] == {"axis": 1, "sign": 1}
    assert delft["wrap_objects"]["infra_cyl"]["side"] == {"axis": 0, "sign": -1}
    assert delft["wrap_objects"]["deltoid"]["side"] is None
    assert delft["wrap_objects"]["serr_ant"]["das4_method"] == "hybrid"
    # The thorax ellipsoid is the one of shoulder.json: radii along the wrap frame's axes, frame rotated by M.
    ell = delft["wrap_objects"]["serr_ant"]
    np.testing.assert_array_equal(ell["rotation"], M)
    np.testing.assert_allclose(np.abs(M @ ell["radii"]), [0.0944, 0.2079, 0.147])


def test_elbow_cylinders_parallel_to_the_hinge(delft, meta):
    hu = np.array(meta["joints"]["hu"]["axis"])
    for name in ("elbow", "elbow_circ"):
        w = delft["wrap_objects"][name]
        assert w["body"] == "ulna"
        axis = np.array(w["rotation"])[:, 2]  # a cylinder's axis is its frame's z
        assert abs(axis @ hu) > 0.9, name


def test_wrap_segments(delft):
    segments = {(b["name"], w["object"]): w["segment"] for b in delft["bundles"] for w in b["wraps"]}
    assert {k: v for k, v in segments.items() if v != 0} == {("bic_l", "bic_radius_cyl"): 1}
    assert segments[("bic_l", "inf_sup_sub")] == 0


def test_assign_wrap_segments():
    w = [{"object": "a", "range": None}, {"object": "b", "range": None}]
    assert muscles.assign_wrap_segments(["scapula", "humerus", "humerus", "radius"], w, "x") == [0, 2]
    ranged = [{"object": "a", "range": (2, 4)}]
    assert muscles.assign_wrap_segments(["scapula", "humerus", "humerus", "radius"], ranged, "x") == [2]
    with pytest.raises(DataFileError, match="wrap 'b'"):
        muscles.assign_wrap_segments(["scapula", "humerus"], w, "x")


def test_hamilton_apportionment():
    assert muscles.hamilton(5, [1, 10, 10]) == [1, 2, 2]  # quota below one: one seat, the rest re-apportioned
    assert muscles.hamilton(3, [2, 2]) == [2, 1]  # an exact tie goes to the earlier unit
    assert muscles.hamilton(10, [5, 3, 2]) == [5, 3, 2]
    assert muscles.split_sizes(11, 6) == [2, 2, 2, 2, 2, 1]
    assert muscles.split_sizes(3, 2) == [2, 1]
    assert muscles.element_head("trap_scap10") == "trap_scap" and muscles.element_head("bic_l") == "bic_l"
    assert muscles.element_head("pect_maj_t_6") == "pect_maj_t"


def _docs_block(text: str) -> str:
    start = "<!-- BEGIN quental table: python tools/import_das4.py --print-table -->\n"
    end = "<!-- END quental table -->"
    assert start in text and end in text, "docs/muscles.md lacks the generated table markers"
    return text.split(start, 1)[1].split(end, 1)[0]


def test_docs_table_matches_importer(quental):
    assert _docs_block(MUSCLES_DOC.read_text(encoding="utf-8")) == muscles.quental_table(quental)


def test_print_table_option(importer, source, quental, capsys, tmp_path):
    assert importer.main(["--source", str(source), "--out", str(tmp_path / "out"), "--print-table"]) == 0
    assert capsys.readouterr().out == muscles.quental_table(quental)
    assert not (tmp_path / "out").exists()


def _modified_osim(source: Path, tmp_path: Path, element: str, edit) -> Path:
    tree = ET.parse(source / "das4_v4.osim")
    found = [e for e in tree.getroot().find("Model/ForceSet/objects") if e.get("name") == element]
    assert len(found) == 1
    edit(found[0])
    tree.write(tmp_path / "das4_v4.osim")
    return tmp_path / "das4_v4.osim"


def test_negative_force_names_the_element(source, tmp_path):
    def edit(e):
        e.find("max_isometric_force").text = "-446"

    broken = _modified_osim(source, tmp_path, "delt_scap_3", edit)
    with pytest.raises(DataFileError, match="delt_scap_3.*max_isometric_force -446 is not positive") as info:
        build(tmp_path)
    assert str(broken) in str(info.value)


def test_moving_path_point_is_refused(source, tmp_path):
    def edit(e):
        e.find("GeometryPath/PathPointSet/objects")[0].tag = "MovingPathPoint"

    _modified_osim(source, tmp_path, "infra_2", edit)
    with pytest.raises(DataFileError, match="infra_2.*MovingPathPoint"):
        build(tmp_path)


def test_unknown_wrap_object_and_body_are_refused(source, tmp_path):
    def edit(e):
        e.find("GeometryPath/PathWrapSet/objects/PathWrap/wrap_object").text = "no_such_cylinder"

    _modified_osim(source, tmp_path, "supra_1", edit)
    with pytest.raises(DataFileError, match="supra_1.*no_such_cylinder"):
        build(tmp_path)

    def edit_body(e):
        e.find("GeometryPath/PathPointSet/objects/PathPoint/socket_parent_frame").text = "/bodyset/palm"

    _modified_osim(source, tmp_path, "supra_2", edit_body)
    with pytest.raises(DataFileError, match="supra_2.*unknown body '/bodyset/palm'"):
        build(tmp_path)


def test_non_positive_wrap_radius_is_refused(source, tmp_path):
    tree = ET.parse(source / "das4_v4.osim")
    cyl = [w for w in tree.getroot().iter("WrapCylinder") if w.get("name") == "sup_cyl"]
    assert len(cyl) == 1
    cyl[0].find("radius").text = "0"
    tree.write(tmp_path / "das4_v4.osim")
    with pytest.raises(DataFileError, match="wrap object 'sup_cyl' has a non-positive radius"):
        build(tmp_path)
