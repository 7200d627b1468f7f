"""The viewer: per-frame arrays, the meshcat scene, the offline HTML export, a headless screenshot, and
that no meshcat server outlives its viewer."""

from __future__ import annotations

import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest

import shoulder
from shoulder import viewer as V
from shoulder.analysis.pressure import pressure_for_results
from shoulder.analysis.stability import stability_for_results

RATE_HZ = 10.0  # 31 frames: the scene is the same at any rate


@pytest.fixture(scope="module")
def coarse_motion(model):
    return shoulder.abduction(start_deg=13.0, stop_deg=109.0, duration_s=3.0, rate_hz=RATE_HZ, model=model)


@pytest.fixture(scope="module")
def clearance(model, coarse_motion):
    return shoulder.solve(model, coarse_motion, shoulder.GH.CLEARANCE)


@pytest.fixture(scope="module")
def ideal(model, coarse_motion):
    return shoulder.solve(model, coarse_motion, shoulder.GH.IDEAL)


@pytest.fixture(scope="module")
def scene(model, clearance):
    return V.scene_frames(model, clearance)


@pytest.fixture(scope="module")
def pressure_scene(model, clearance):
    return V.scene_frames(model, clearance, pressure=True)


# Every port and server process a viewer of this module used; checked at the end of the module.
_USED: dict = {"ports": set(), "pids": set()}


def _remember(viewer):
    for url in (viewer.url, viewer.zmq_url):
        _USED["ports"].add(urlparse(url).port)
    if viewer.server_pid:
        _USED["pids"].add(viewer.server_pid)


def _listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


def _alive(pid: int) -> bool:
    import psutil

    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


@pytest.fixture(scope="module", autouse=True)
def no_server_left():
    yield
    V.server._close_all()
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and any(_alive(p) for p in _USED["pids"]):
        time.sleep(0.1)
    assert not [p for p in _USED["pids"] if _alive(p)], "a meshcat server process outlived the tests"
    left = [p for p in _USED["ports"] if _listening(p)]
    import psutil
    who = [(c.laddr.port, c.pid) for c in psutil.net_connections("inet") if c.status == "LISTEN" and c.laddr.port in left]
    assert not left, f"a meshcat port is still listening after the tests: {who}"


# ----------------------------------------------------------------------------------------------
# Pure layer


def test_activation_colour_scale_is_fixed():
    np.testing.assert_array_equal(V.activation_colour([0.0, 1.0, 0.5, -1.0, 2.0]), [[0, 0, 1], [1, 0, 0], [0.5, 0, 0.5], [0, 0, 1], [1, 0, 0]])


def test_frame_indices_keep_ends():
    np.testing.assert_array_equal(V.frame_indices(5, None), np.arange(5))
    idx = V.frame_indices(301, 120)
    assert len(idx) == 120 and idx[0] == 0 and idx[-1] == 300 and np.all(np.diff(idx) > 0)
    with pytest.raises(ValueError, match="at least 2"):
        V.frame_indices(10, 1)


def test_scene_frames_shapes(model, clearance, scene):
    nf, nb = len(clearance.t), len(model.bundles)
    assert scene.n_frames == nf and scene.label == "clearance"
    assert set(scene.bones) == {"thorax_ribs", "thorax_spine", "clavicle", "scapula", "humerus", "ulna", "radius"}
    for poses in scene.bones.values():
        assert poses.position.shape == (nf, 3) and poses.quaternion.shape == (nf, 4) and poses.scale.shape == (nf, 3)
        np.testing.assert_allclose(np.linalg.norm(poses.quaternion, axis=1), 1.0, atol=1e-12)
    # the thorax is the world: fixed
    np.testing.assert_allclose(scene.bones["thorax_ribs"].position, 0.0, atol=1e-15)
    assert len(scene.vertices) == nb
    assert all(v.shape[0] == nf and v.shape[2] == 3 and np.all(np.isfinite(v)) for v in scene.vertices)
    assert scene.colours.shape == (nf, nb, 3)
    np.testing.assert_allclose(scene.colours, V.activation_colour(clearance.activations))


def test_polylines_start_and_end_at_origin_and_insertion(model, clearance, scene):
    ms = model.muscle_set
    data = model.create_data()
    from shoulder.muscles import path_state

    k = 17
    state = path_state(model, data, clearance.q[k])
    for b in range(ms.n_bundles):
        segs = np.flatnonzero(ms.segment_bundle == b)
        first, last = ms.segment_start[segs[0]], ms.segment_start[segs[-1]] + 1
        np.testing.assert_allclose(scene.vertices[b][k, 0], state.points[first], atol=1e-12)
        np.testing.assert_allclose(scene.vertices[b][k, -1], state.points[last], atol=1e-12)
        # the polyline's length is the path's, to 1 %: arcs are sampled by chords, and the ellipsoid's is
        # the chord projected onto the surface, not the geodesic
        length = np.sum(np.linalg.norm(np.diff(scene.vertices[b][k], axis=0), axis=1))
        assert length == pytest.approx(state.length[b], rel=0.01)


def test_sphere_arc_is_a_great_circle():
    r = 0.02
    t1, t2 = np.array([[r, 0.0, 0.0]]), np.array([[0.0, r, 0.0]])
    a = np.array([[r, -0.05, 0.0]])  # arriving at t1 along +y: the arc turns about +z
    arc = V.wrap_arcs("sphere", a, t1, t2, np.array([r]), np.array([True]), 5)[0]
    np.testing.assert_allclose(np.linalg.norm(arc, axis=1), r, rtol=1e-12)
    np.testing.assert_allclose(arc[:, 2], 0.0, atol=1e-15)
    np.testing.assert_allclose(np.arctan2(arc[:, 1], arc[:, 0]), np.pi / 2 * np.arange(1, 6) / 6, atol=1e-12)


def test_cylinder_arc_is_a_helix_in_the_sense_of_travel():
    r = 0.01
    t1, t2 = np.array([[r, 0.0, 0.0]]), np.array([[0.0, r, 0.03]])
    a = np.array([[r, 0.05, -0.01]])  # arriving along −y: the long way round, clockwise
    arc = V.wrap_arcs("cylinder", a, t1, t2, np.array([r]), np.array([True]), 3)[0]
    np.testing.assert_allclose(np.hypot(arc[:, 0], arc[:, 1]), r, rtol=1e-12)
    phi = np.unwrap(np.arctan2(arc[:, 1], arc[:, 0]))
    np.testing.assert_allclose(phi, -1.5 * np.pi * np.arange(1, 4) / 4, atol=1e-12)
    np.testing.assert_allclose(arc[:, 2], 0.03 * np.arange(1, 4) / 4, atol=1e-15)


def test_ellipsoid_arc_lies_on_the_surface_and_unwrapped_rows_collapse():
    radii = np.array([[0.1, 0.2, 0.15]])
    t1, t2 = np.array([[0.1, 0.0, 0.0]]), np.array([[0.0, 0.2, 0.0]])
    arc = V.wrap_arcs("ellipsoid", np.zeros((1, 3)), t1, t2, radii, np.array([True]), 4)[0]
    np.testing.assert_allclose(np.sum((arc / radii) ** 2, axis=1), 1.0, rtol=1e-12)
    flat = V.wrap_arcs("ellipsoid", np.zeros((1, 3)), t1, t1, radii, np.array([False]), 4)[0]
    np.testing.assert_array_equal(flat, np.repeat(t1, 4, axis=0))


def test_glenoid_arrow_and_inset(model, clearance, scene):
    contact = clearance.options.law
    assert scene.glenoid_radius_m == pytest.approx(contact.head_radius_m + contact.clearance_m)
    # the head centre is the glenoid centre plus the solved translation (scapula axes)
    data = model.create_data()
    import pinocchio as pin

    k = 25
    pin.forwardKinematics(model.pin_model, data.pin_data, clearance.q[k])
    R_s = data.pin_data.oMi[model.pin_model.parents[model.pin_model.getJointId("gh")]].rotation
    np.testing.assert_allclose(scene.head_centre[k] - scene.glenoid.position[k], R_s @ clearance.translation_body_m[k], atol=1e-12)
    # the arrow: at the head centre, along the force, its length proportional to the magnitude
    f = clearance.gh_force_N["magnitude"].to_numpy()
    np.testing.assert_allclose(scene.arrow.position, scene.head_centre)
    np.testing.assert_allclose(scene.arrow.scale[:, 1], 4e-4 * f, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(scene.force_N, axis=1), f, rtol=1e-12)
    R = np.array([pin.Quaternion(*np.roll(q, 1)).toRotationMatrix() for q in scene.arrow.quaternion])  # wxyz in
    np.testing.assert_allclose(R[:, :, 1] * f[:, None], scene.force_N, atol=1e-9)
    # the inset: the translation in the scapula ISB frame, magnified
    np.testing.assert_allclose(scene.inset_path, 1e-2 * clearance.translation_mm.to_numpy(), rtol=1e-12)
    assert scene.inset_radius_m == pytest.approx(10 * contact.clearance_m)
    big = V.scene_frames(model, clearance, magnification=50.0, max_frames=5)
    assert big.n_frames == 5
    np.testing.assert_allclose(big.inset_path, 5e-2 * clearance.translation_mm.to_numpy()[big.frames], rtol=1e-12)


def test_segment_poses_reproduce_the_segments():
    v = np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, 2.0], [0.0, -1.0, 2.0], [0.0, -1.0, 2.0]]])
    p = V.segment_poses(v)
    np.testing.assert_allclose(p.scale[0, :, 1], [2.0, 1.0, 1e-6])
    import pinocchio as pin

    for j in range(2):
        x, y, z, w = p.quaternion[0, j]
        R = pin.Quaternion(w, x, y, z).toRotationMatrix()
        np.testing.assert_allclose(p.position[0, j] + 0.5 * p.scale[0, j, 1] * R[:, 1], v[0, j + 1], atol=1e-12)


def test_bad_inputs_say_what_to_do(model, clearance):
    with pytest.raises(ValueError, match="magnification"):
        V.scene_frames(model, clearance, magnification=0.0)
    skeleton = shoulder.load_model(muscles=None)
    with pytest.raises(ValueError, match="muscles="):
        V.scene_frames(skeleton, clearance)


def test_elevation_is_the_motions(scene):
    # the abduction of the tests runs from 13° to 109° of humerothoracic elevation
    assert scene.elevation_deg[0] == pytest.approx(13.0, abs=1e-6) and scene.elevation_deg[-1] == pytest.approx(109.0, abs=1e-6)
    assert np.all(np.diff(scene.elevation_deg) > 0)


def test_closeup_is_the_glenoid_face_on(model, clearance, ideal, scene):
    c, cap = scene.closeup, V.default_geometry(clearance).cap
    G = cap.frame
    A_s = np.asarray(model.isb_frames["scapula"].rotation)
    f_isb = clearance.gh_force_body_N @ A_s
    # the trace: the head centre's translation (scapula ISB, mm) along the cap's anterior and superior axes
    np.testing.assert_allclose(c.trace_mm, clearance.translation_mm.to_numpy() @ G[:, :2], atol=1e-12)
    assert c.clearance_mm == pytest.approx(1e3 * clearance.options.law.clearance_m) and c.magnification == 10.0
    # the contact point: the reaction's line through O meets the sphere at −R f/|f|; the rest of it is the compression
    u = -f_isb / np.linalg.norm(f_isb, axis=1, keepdims=True)
    np.testing.assert_allclose(c.contact_mm, 1e3 * cap.sphere_radius_m * u @ G[:, :2], atol=1e-12)
    np.testing.assert_allclose(c.force_N, f_isb @ G, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(c.force_N, axis=1), clearance.gh_force_N["magnitude"], rtol=1e-12)
    # on the cap exactly where the stability analysis says the reaction stays on it
    np.testing.assert_array_equal(c.on_cap, stability_for_results(model, clearance)["on_cap"].to_numpy())
    # the rim at its true size: the cap's height (superior) and width (anterior) across
    assert np.ptp(c.rim_mm[:, 1]) == pytest.approx(1e3 * cap.height_m, rel=1e-3)
    assert np.ptp(c.rim_mm[:, 0]) == pytest.approx(1e3 * cap.width_m, rel=1e-3)
    assert c.tiles_mm is None  # no pressure asked
    still = V.scene_frames(model, ideal, max_frames=5).closeup
    assert still.clearance_mm == 0.0
    np.testing.assert_allclose(still.trace_mm, 0.0, atol=1e-12)


def test_closeup_pressure_is_the_pressure_frames(pressure_scene):
    c, P = pressure_scene.closeup, pressure_scene.pressure
    G = P.cap.frame
    np.testing.assert_allclose(c.tiles_mm, 1e3 * (P.tiles @ G)[..., :2], atol=1e-12)
    np.testing.assert_array_equal(c.tile_colours, P.colours)
    on = P.has_field
    np.testing.assert_allclose(c.centroid_mm[on], 1e3 * (P.centroid[on] @ G)[:, :2], atol=1e-12)
    assert np.isnan(c.centroid_mm[~on]).all()


def test_decimated_bones_keep_their_shape():
    from shoulder import _resources
    from shoulder.viewer import meshes as M

    counts = {}
    for name in ("thorax_ribs", "thorax_spine", "scapula", "humerus"):
        path = _resources.meshes_dir() / f"{name}.stl"
        whole = M.weld(M.read_stl(path))
        shown, n_file = M.display_mesh(path, name)
        counts[name] = (n_file, shown.n_faces)
        cell = M.DISPLAY_CELL_M.get(name)
        if cell is None:
            assert shown.n_faces == whole.n_faces  # the shoulder's own bones are kept whole
            continue
        assert shown.n_faces < 0.65 * n_file
        # every shown vertex is the mean of original vertices in one cell: within a cell's diagonal of one of them
        from scipy.spatial import cKDTree

        dist, _ = cKDTree(whole.vertices).query(shown.vertices)
        assert dist.max() < np.sqrt(3) * cell
        np.testing.assert_allclose(shown.vertices.min(axis=0), whole.vertices.min(axis=0), atol=cell)
        np.testing.assert_allclose(shown.vertices.max(axis=0), whole.vertices.max(axis=0), atol=cell)
        area = lambda m: 0.5 * np.linalg.norm(np.cross(*(m.vertices[m.faces[:, k]] - m.vertices[m.faces[:, 0]] for k in (1, 2))), axis=1).sum()  # noqa: E731
        assert area(shown) == pytest.approx(area(whole), rel=0.25)  # thin ribs lose some area, never most of it
        np.testing.assert_allclose(np.linalg.norm(shown.normals, axis=1), 1.0, atol=1e-9)
    assert counts == {"thorax_ribs": (5442, 3333), "thorax_spine": (10738, 3110), "scapula": (1536, 1536), "humerus": (674, 674)}


def test_cluster_decimate_of_a_cube():
    from shoulder.viewer import meshes as M

    # a cube of 1 m split into 2 triangles per face: a 2 m cell merges it into one vertex, a 0.1 m cell keeps it
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    cube = M.weld(corners[faces])
    assert cube.n_faces == 12 and len(cube.vertices) == 8
    assert M.cluster_decimate(cube, 0.1).n_faces == 12
    assert M.cluster_decimate(cube, 2.0).n_faces == 0
    # area-weighted normals, unit, out of the cube into each corner's octant (their tilt depends on the triangulation)
    np.testing.assert_allclose(np.linalg.norm(cube.normals, axis=1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(np.sign(cube.normals), np.sign(cube.vertices - 0.5))
    with pytest.raises(ValueError, match="cell_m"):
        M.cluster_decimate(cube, 0.0)


# ----------------------------------------------------------------------------------------------
# Contact pressure on the glenoid (pure)


def test_pressure_colour_scale_is_fixed():
    stops = [[0, 0, 1], [0, 1, 1], [0, 1, 0], [1, 1, 0], [1, 0, 0]]
    np.testing.assert_allclose(V.pressure_colour([0.0, 2.5, 5.0, 7.5, 10.0]), stops, atol=1e-15)
    np.testing.assert_allclose(V.pressure_colour([-1.0, 1.25, 30.0]), [[0, 0, 1], [0, 0.5, 1], [1, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(V.pressure_colour([1.0, 2.0], pressure_max_MPa=4.0), V.pressure_colour([2.5, 5.0]), atol=1e-15)
    np.testing.assert_array_equal(V.pressure_colour([np.nan]), [V.NO_FIELD_COLOUR])  # no field: grey
    with pytest.raises(ValueError, match="pressure_max_MPa"):
        V.pressure_colour(1.0, pressure_max_MPa=0.0)


def test_pressure_is_off_by_default(scene):
    assert scene.pressure is None
    assert not any(k.startswith("pressure") for k in V.scene_paths(scene))


def test_pressure_frames_follow_the_results(model, clearance, pressure_scene):
    from shoulder.joint.cartilage import cap_mesh, contact_pressure

    P, nf = pressure_scene.pressure, pressure_scene.n_frames
    nt = len(P.tiles)
    assert nt == 8 * 24 and P.tiles.shape == (nt, 4, 3) and P.tile_centres.shape == (nt, 3)
    assert P.pressure_MPa.shape == (nf, nt) and P.colours.shape == (nf, nt, 3) and P.has_field.shape == (nf,)
    table = pressure_for_results(model, clearance)  # the per-frame table: frames with a field are the carried ones
    np.testing.assert_array_equal(P.has_field, table["carried"].to_numpy(bool))
    assert P.has_field.any() and not P.has_field.all()  # this abduction starts with the head off the cap
    np.testing.assert_allclose(P.peak_MPa[P.has_field], table["peak_MPa"].to_numpy()[P.has_field], rtol=1e-9)
    # the tiles show the pressure at their centres for the solved head position: recompute one frame
    k = int(np.flatnonzero(P.has_field)[0])
    cap = P.cap
    A_s = np.asarray(model.isb_frames["scapula"].rotation)
    fine = contact_pressure(cap_mesh(cap), head_radius_m=clearance.options.law.head_radius_m, force_N=A_s.T @ clearance.gh_force_body_N[k])
    tiles = contact_pressure(cap_mesh(cap, rings=8, sectors=24), head_radius_m=clearance.options.law.head_radius_m, displacement_m=fine.displacement_m)
    np.testing.assert_allclose(P.pressure_MPa[k], 1e-6 * tiles.pressure_Pa, rtol=1e-9, atol=1e-12)
    assert P.pressure_MPa[k].max() > 0.0
    # frames without a field: NaN pressure, grey tiles, magenta rim, hidden marker
    off = ~P.has_field
    assert np.isnan(P.pressure_MPa[off]).all()
    np.testing.assert_array_equal(P.colours[off], np.broadcast_to(V.NO_FIELD_COLOUR, P.colours[off].shape))
    np.testing.assert_array_equal(P.rim_colours[off], np.broadcast_to(V.NO_FIELD_RIM_COLOUR, P.rim_colours[off].shape))
    np.testing.assert_array_equal(P.rim_colours[~off], np.broadcast_to(V.RIM_COLOUR, P.rim_colours[~off].shape))
    assert np.all(P.marker.scale[off] < 1e-5) and np.all(P.marker.scale[~off] == 1.0)


def test_pressure_colours_use_the_fixed_scale(model, clearance, pressure_scene):
    P = pressure_scene.pressure
    on = P.has_field
    assert P.pressure_max_MPa == 10.0
    np.testing.assert_allclose(P.colours[on], V.pressure_colour(P.pressure_MPa[on], 10.0), atol=1e-15)
    # the scale does not adapt to the data: another top rescales, fewer frames leave each frame's colours alone
    five = V.scene_frames(model, clearance, pressure=True, pressure_max_MPa=5.0).pressure
    np.testing.assert_allclose(five.colours[on], V.pressure_colour(2.0 * P.pressure_MPa[on]), atol=1e-12)
    few = V.scene_frames(model, clearance, pressure=True, max_frames=4)
    np.testing.assert_allclose(few.pressure.colours, P.colours[few.frames], atol=1e-12)
    with pytest.raises(ValueError, match="pressure_max_MPa"):
        V.scene_frames(model, clearance, pressure=True, pressure_max_MPa=-1.0)


def test_centroid_path_lies_on_the_cap(model, clearance, pressure_scene):
    P = pressure_scene.pressure
    cap, R = P.cap, P.cap.sphere_radius_m
    on = P.has_field
    assert len(P.path) == on.sum()
    np.testing.assert_array_equal(P.path, P.centroid[on])
    np.testing.assert_allclose(np.linalg.norm(P.path, axis=1), R, rtol=1e-12)  # on the sphere
    assert np.all(cap.contains(P.path))  # inside the rim
    # along the centroid of the per-frame table (which lies inside the sphere, a mean of its points)
    G = 1e-3 * pressure_for_results(model, clearance)[["centroid_x_mm", "centroid_y_mm", "centroid_z_mm"]].to_numpy()[on]
    np.testing.assert_allclose(P.path, R * G / np.linalg.norm(G, axis=1, keepdims=True), atol=1e-12)
    # the marker sits on the centroid where there is one, on the sphere everywhere
    np.testing.assert_allclose(P.marker.position[on], P.centroid[on])
    np.testing.assert_allclose(np.linalg.norm(P.marker.position, axis=1), R, rtol=1e-12)
    # the tiles and the rim lie on the cap too
    np.testing.assert_allclose(np.linalg.norm(P.tiles, axis=-1), R, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(P.rim, axis=-1), R, rtol=1e-12)
    theta, phi = cap.polar(P.rim)
    np.testing.assert_allclose(theta, cap.rim_angle(phi), atol=1e-9)


def test_pressure_cap_is_fixed_to_the_scapula(model, clearance, pressure_scene):
    import pinocchio as pin

    P = pressure_scene.pressure
    np.testing.assert_allclose(P.pose.position, pressure_scene.glenoid.position, atol=1e-15)  # at O
    data = model.create_data()
    A_s = np.asarray(model.isb_frames["scapula"].rotation)
    scapula = model.pin_model.parents[model.pin_model.getJointId("gh")]
    for k in (0, 20):
        pin.forwardKinematics(model.pin_model, data.pin_data, clearance.q[k])
        x, y, z, w = P.pose.quaternion[k]
        np.testing.assert_allclose(pin.Quaternion(w, x, y, z).toRotationMatrix(), data.pin_data.oMi[scapula].rotation @ A_s, atol=1e-12)


# ----------------------------------------------------------------------------------------------
# Meshcat commands and the HTML export


def _decode_page(text: str) -> tuple[dict, bytes]:
    (payload,) = re.findall(r'start\("([A-Za-z0-9+/=]+)"\)', text)
    return V.html.decode(payload)


def _page_commands(text: str) -> list[dict]:
    import umsgpack

    manifest, data = _decode_page(text)
    return [umsgpack.unpackb(V.html.array(data, spec).tobytes()) for spec in manifest["commands"]]


def _check_page(text: str, scenes: list) -> None:
    """The page draws one skeleton (the first scene's objects) and, per scene, its frames (float32, colours to 1/255)."""
    manifest, data = _decode_page(text)
    get = lambda spec: V.html.array(data, spec).astype(float)  # noqa: E731
    commands = _page_commands(text)
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    first = scenes[0]
    paths = V.scene_paths(first, inset=False)
    for role, path in paths.items():
        if role.startswith("bundle/"):
            b = first.bundles.index(role.removeprefix("bundle/"))
            assert sum(o.startswith(path + "/") for o in objects) == first.vertices[b].shape[1] - 1, role
        elif role not in ("arrow", "pressure", "pressure/tiles"):
            assert path in objects, role
    assert not any(o.startswith(f"{V.ROOT}/{sc.label}/") for sc in scenes[1:] for o in objects)  # one skeleton
    assert [L["label"] for L in manifest["laws"]] == [sc.label for sc in scenes]
    for L, sc in zip(manifest["laws"], scenes):
        np.testing.assert_allclose(get(L["time_s"]), sc.time_s, rtol=1e-6)
        np.testing.assert_allclose(get(L["elevation_deg"]), sc.elevation_deg, rtol=1e-6)
        poses = {path: get(spec).reshape(sc.n_frames, 10) for path, spec in L["poses"]}
        for name in sc.bones:
            p = poses[paths[f"bone/{name}"]]
            np.testing.assert_allclose(p[:, :3], sc.bones[name].position, atol=1e-6)
            np.testing.assert_allclose(p[:, 3:7], sc.bones[name].quaternion, atol=1e-6)
        np.testing.assert_allclose(poses[paths["arrow"]][:, 7:], sc.arrow.scale, rtol=1e-6)
        vertices = get(L["bundles"]["vertices"]).reshape(sc.n_frames, -1, 3)
        np.testing.assert_allclose(vertices, np.concatenate(sc.vertices, axis=1), atol=1e-6)
        np.testing.assert_allclose(get(L["bundles"]["colours"]).reshape(sc.colours.shape) / 255, sc.colours, atol=0.5 / 255)
        c = L["closeup"]
        np.testing.assert_allclose(get(c["trace_mm"]).reshape(-1, 2), sc.closeup.trace_mm, atol=1e-5)
        np.testing.assert_allclose(get(c["contact_mm"]).reshape(-1, 2), sc.closeup.contact_mm, atol=1e-5)
        if sc.pressure is not None:
            tiles = {path: get(spec).reshape(-1, 3) / 255 for path, spec in L["colours"]}
            for k in (0, len(sc.pressure.tiles) - 1):
                np.testing.assert_allclose(tiles[f"{paths['pressure/tiles']}/{k}"], sc.pressure.colours[:, k], atol=0.5 / 255)


def _check_scene(commands: list[dict], scenes: list) -> None:
    objects = {c["path"].removesuffix("/<object>") for c in commands if c["type"] == "set_object"}
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    clips = {a["path"]: a["clip"] for a in animation["animations"]}
    for sc in scenes:
        paths = V.scene_paths(sc)
        for role, path in paths.items():
            if role in ("inset", "arrow", "pressure"):
                assert any(o.startswith(path + "/") for o in objects), role
            elif role == "pressure/tiles":
                tiles = [o for o in objects if o.startswith(path + "/")]
                assert len(tiles) == len(sc.pressure.tiles)
                for t in tiles:
                    (track,) = clips[t]["tracks"]
                    assert track["name"] == "tile.material.color"
                    assert len(np.frombuffer(track["times"].data, np.float32)) == sc.n_frames
                    assert len(np.frombuffer(track["values"].data, np.float32)) == 3 * sc.n_frames
            elif role.startswith("bundle/"):
                tubes = [o for o in objects if o.startswith(path + "/")]
                b = sc.bundles.index(role.removeprefix("bundle/"))
                assert len(tubes) == sc.vertices[b].shape[1] - 1, role
                for t in tubes:
                    assert len(clips[t]["tracks"]) == 4
                    for track in clips[t]["tracks"]:
                        times = np.frombuffer(track["times"].data, np.float32)
                        assert len(times) == sc.n_frames
            else:
                assert path in objects, role
        animated = ["pressure", "pressure/rim", "pressure/centroid"] if sc.pressure is not None else []
        for role in [*(f"bone/{n}" for n in sc.bones), "glenoid", "arrow", "inset/marker", *animated]:
            for track in clips[paths[role]]["tracks"]:
                assert len(np.frombuffer(track["times"].data, np.float32)) == sc.n_frames, role


def test_scene_commands_hold_every_object_with_its_frames(model, clearance, ideal):
    scenes = V.scenes_of(model, clearance, ideal)
    assert [s.label for s in scenes] == ["clearance", "ideal"]
    commands = V.scene_commands(scenes)
    _check_scene(commands, scenes)
    hidden = [c for c in commands if c["type"] == "set_property" and c["property"] == "visible" and c["value"] is False]
    assert f"{V.ROOT}/ideal" in {c["path"] for c in hidden}  # toggled (the default): the compared scene starts hidden
    _check_scene(V.scene_commands(scenes, layout=V.Layout.SIDE_BY_SIDE), scenes)
    twice = V.scenes_of(model, clearance, [clearance])
    assert [s.label for s in twice] == ["clearance", "clearance_2"]


# The page's only URLs are XML namespace names, which are never fetched.
NAMESPACES = {"http://www.w3.org/1999/xhtml", "http://www.w3.org/2000/svg"}


def _self_contained(text: str) -> None:
    urls = set(re.findall(r"https?://[^\s\"'<>)]+", text))
    assert urls <= NAMESPACES, urls
    assert not re.search(r"<(script|link|img|iframe)[^>]+(src|href)=", text)


def test_html_export_is_self_contained(model, clearance, ideal, tmp_path):
    path = V.to_html(model, clearance, tmp_path / "viewer.html", compare=ideal)
    text = path.read_text()
    assert "MeshCat.Viewer" in text and "handle_command_bytearray" in text and "DecompressionStream" in text
    _self_contained(text)
    _check_page(text, V.scenes_of(model, clearance, ideal))


def test_pressure_objects_in_the_scene(model, clearance, ideal, pressure_scene):
    commands = V.scene_commands([pressure_scene])
    _check_scene(commands, [pressure_scene])
    paths = V.scene_paths(pressure_scene)
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    clips = {a["path"]: a["clip"] for a in animation["animations"]}
    # the rim's colour marks the frames without a field; the marker follows the centroid (drawn just in front)
    rim = {t["name"]: np.frombuffer(t["values"].data, np.float32) for t in clips[paths["pressure/rim"]]["tracks"]}
    np.testing.assert_allclose(rim["rim.material.color"].reshape(-1, 3), pressure_scene.pressure.rim_colours, atol=1e-7)
    marker = {t["name"]: np.frombuffer(t["values"].data, np.float32) for t in clips[paths["pressure/centroid"]]["tracks"]}
    R = pressure_scene.pressure.cap.sphere_radius_m
    np.testing.assert_allclose(marker[".position"].reshape(-1, 3), (1 - V.PRESSURE_LIFT_M / R) * pressure_scene.pressure.marker.position, atol=1e-7)
    # without pressure=True the scene has none of these objects
    plain = V.scene_commands(V.scenes_of(model, clearance, ideal))
    assert not any("/pressure" in c.get("path", "") for c in plain)


def test_html_with_pressure_is_self_contained(model, clearance, ideal, tmp_path):
    path = V.to_html(model, clearance, tmp_path / "pressure.html", compare=ideal, pressure=True, pressure_max_MPa=8.0)
    text = path.read_text()
    _self_contained(text)
    assert "glenoid pressure 0" in text and "8 MPa" in text  # the legend's scale
    scenes = V.scenes_of(model, clearance, ideal, pressure=True, pressure_max_MPa=8.0)
    assert all(sc.pressure is not None and sc.pressure.pressure_max_MPa == 8.0 for sc in scenes)
    _check_page(text, scenes)
    plain = V.to_html(model, clearance, tmp_path / "plain.html", compare=ideal).read_text()
    assert "glenoid pressure" not in plain
    assert len(text) - len(plain) < 500_000  # two scenes of 31 frames: the pressure adds well under 0.25 MB each


def test_default_abduction_page_is_at_most_6_MB(model, tmp_path):
    """The page `make demo` writes: both laws of the 100 Hz abduction at 120 frames, with the pressure (17 MB before)."""
    from shoulder.studies import abduction

    study = abduction(model=model)
    path = V.write_page(model, {"clearance": study.clearance, "ideal": study.ideal}, tmp_path / "viewer.html", pressure=True)
    size = path.stat().st_size
    assert size < 6e6, f"{size / 1e6:.2f} MB"
    manifest, _ = _decode_page(path.read_text())
    assert [L["label"] for L in manifest["laws"]] == ["clearance", "ideal"]
    assert manifest["faces"]["thorax_spine"] == [10738, 3110]
    with pytest.raises(ValueError, match="one skeleton"):
        V.html.payload([V.scene_frames(model, study.ideal, max_frames=3), V.scene_frames(model, study.clearance, max_frames=3, pressure=True)])


def _chromium() -> str:
    """A headless-capable Chromium: $SHOULDER_CHROMIUM, else the first on the PATH."""
    import os

    for name in (os.environ.get("SHOULDER_CHROMIUM"), "chromium", "chromium-browser", "google-chrome", "chrome"):
        exe = name and shutil.which(name)
        if exe:
            return exe
    pytest.skip(
        "no Chromium on this machine for the viewer's browser tests: install it "
        "(Debian/Ubuntu: apt-get install -y chromium) or point SHOULDER_CHROMIUM at one"
    )


def _headless(url: str, mode: list[str], done, size=(900, 700), budget_ms=5000, attempts=4, timeout_s=25.0) -> str:
    """Run headless Chromium on ``url`` with ``mode`` (``--screenshot=...`` or ``--dump-dom``); its stdout.

    Headless Chromium (SwiftShader WebGL) hangs in about one start in five on these machines,
    whatever the page and flags (measured: 2 of 6 runs with the default flags, 2 of 10 with
    --no-zygote; a successful run takes 4-8 s). So each attempt runs in its own process group,
    killed whole after ``timeout_s``, and up to ``attempts`` are made until ``done(stdout)``: a
    spurious failure is then about 0.2⁴ = 0.2 % likely, while a page that never renders still fails.
    """
    import os
    import signal

    errors = []
    for _ in range(attempts):
        with tempfile.TemporaryDirectory() as profile:
            args = [
                _chromium(), "--headless", "--no-sandbox", "--no-zygote", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
                "--disable-extensions", "--hide-scrollbars", f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
                f"--virtual-time-budget={budget_ms}", *mode, url,
            ]  # fmt: skip
            proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
            try:
                out, err = proc.communicate(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.communicate()
                errors.append(f"timed out after {timeout_s:g} s")
                continue
            if done(out.decode()):
                return out.decode()
            errors.append(f"exit {proc.returncode}: {err.decode()[-500:]}")
    raise AssertionError(f"headless Chromium did not finish in {attempts} attempts: {errors}")


def _screenshot(html: Path, png: Path, size=(900, 700), budget_ms=5000, query: str = "") -> np.ndarray:
    """A headless Chromium screenshot of ``html`` (with the URL query ``query``), as an (h, w, 3) int array."""
    from PIL import Image

    png.unlink(missing_ok=True)
    _headless(html.as_uri() + query, [f"--screenshot={png}"], lambda out: png.is_file(), size=size, budget_ms=budget_ms)
    with Image.open(png) as im:
        return np.asarray(im.convert("RGB"), dtype=int)


def _page_dom(html: Path, query: str = "", budget_ms=5000) -> str:
    """The page's DOM after its scripts ran (``data-ready`` set on the body once the scene is shown)."""
    return _headless(html.as_uri() + query, ["--dump-dom"], lambda out: 'data-ready="1"' in out, size=SHOT_SIZE, budget_ms=budget_ms)


SHOT_SIZE = (1200, 800)
PANE_LEFT_PX = 352  # page.html: the 3-D pane starts right of the close-up's column
BAR_TOP_PX = 690  # the controls' bar covers the bottom 110 px


def test_screenshot_shows_the_shoulder_and_the_closeup(model, clearance, ideal, tmp_path):
    """The page as a person sees it: the shoulder fills the 3-D view, the glenoid close-up shows its rim, trace and pressure.

    Bones are beige (red > blue); idle muscles blue, the background a light grey (red ≈ green ≈ blue).
    Set SHOULDER_SAVE_SCREENSHOT=docs/img/viewer.png to keep the picture (docs/viewer.md shows it).
    """
    import os

    from PIL import Image

    k = int(np.flatnonzero(V.scene_frames(model, clearance, pressure=True).pressure.has_field)[3])  # a frame with a pressure field
    html = V.to_html(model, clearance, tmp_path / "viewer.html", compare=ideal, pressure=True)
    png = tmp_path / "viewer.png"
    img = _screenshot(html, png, size=SHOT_SIZE, budget_ms=8000, query=f"?frame={k}")
    h, w, _ = img.shape
    r, g, b = (img[..., c] for c in range(3))
    bone = (r > b + 12) & (r > 120) & (r - g < 40)
    drawn = (img.max(axis=2) - img.min(axis=2)) > 25  # bones, muscles, the glenoid: anything not grey
    # The 3-D view: the shoulder fills a good part of it, and most of all its middle, where the glenoid is.
    pane = drawn[:BAR_TOP_PX, PANE_LEFT_PX:]
    ph, pw = pane.shape
    middle = bone[ph // 4 : 3 * ph // 4, PANE_LEFT_PX + pw // 4 : PANE_LEFT_PX + 3 * pw // 4]
    assert pane.mean() > 0.12, f"only {100 * pane.mean():.1f} % of the 3-D view is drawn"
    assert middle.mean() > 0.15, f"only {100 * middle.mean():.1f} % of the middle of the 3-D view shows bone"
    # The close-up: a white square at the top left with the dark rim, the pressure colours and the red trace.
    face = img[40:370, 16:346]
    fr, fg, fb = (face[..., c] for c in range(3))
    rim = face.max(axis=2) < 90
    pressure = (fb > 150) & (fr < 80)  # the low end of the scale, blue to cyan: the cap under load
    trace = (fr > 150) & (fg < 60) & (fb < 60)
    assert (face.min(axis=2) > 235).mean() > 0.3, "no close-up panel at the top left"
    assert rim.sum() > 300, f"the close-up shows no rim ({rim.sum()} dark pixels)"
    assert pressure.mean() > 0.15, f"the close-up shows no pressure ({100 * pressure.mean():.1f} % of it blue-cyan)"
    assert trace.sum() > 40, f"the close-up shows no head-centre trace ({trace.sum()} red pixels)"
    keep = os.environ.get("SHOULDER_SAVE_SCREENSHOT")
    if keep:
        with Image.open(png) as im:
            im.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(keep, optimize=True)


def test_page_player_shows_the_chosen_frame_and_law(model, clearance, ideal, tmp_path):
    """The page's own JavaScript, run by Chromium: the readout, the close-up's caption and the law switch."""
    import html as htmllib

    html = V.to_html(model, clearance, tmp_path / "viewer.html", compare=ideal)
    scenes = V.scenes_of(model, clearance, ideal)
    k = 25
    text = lambda dom, id: htmllib.unescape(re.search(f'id="{id}"[^>]*>([^<]*)<', dom).group(1))  # noqa: E731
    for sc, law in zip(scenes, ("clearance", "ideal")):
        dom = _page_dom(html, f"?frame={k}&law={law}")
        assert text(dom, "readout") == f"t = {sc.time_s[k]:.2f} s · elevation {sc.elevation_deg[k]:.1f}° · frame {k + 1}/{sc.n_frames}"
        caption = text(dom, "closeup-caption")
        f = np.linalg.norm(sc.closeup.force_N[k])
        d = np.linalg.norm(sc.closeup.trace_mm[k])
        assert caption.startswith(f"GH force {f:.0f} N (compression {sc.closeup.force_N[k, 2]:.0f} N")
        assert f"head centre {d:.2f} mm from the glenoid centre" in caption
    assert "head centre 0.00 mm" in caption  # the ideal joint's head stays at the glenoid centre


# ----------------------------------------------------------------------------------------------
# The live viewer and its server


def test_view_builds_the_scene_and_closes_its_server(model, clearance, ideal):
    with V.view(model, clearance, compare=ideal, pressure=True) as viewer:
        _remember(viewer)
        assert _alive(viewer.server_pid)
        assert _listening(urlparse(viewer.url).port)
        assert viewer.n_frames == len(clearance.t)
        assert "clearance/bone/humerus" in viewer.paths and "ideal/inset/marker" in viewer.paths
        assert "clearance/pressure/tiles" in viewer.paths and viewer.scenes[1].pressure is not None
        page = viewer.static_html()  # the server's own export: every object and the animation
        assert "MeshCat.Viewer" in page and page.count("fetch(") > 1000
    assert viewer.closed
    viewer.close()  # twice is fine
    assert not _alive(viewer.server_pid)
    assert not _listening(urlparse(viewer.url).port)


def test_server_stops_on_error_and_when_its_process_dies(model, clearance, tmp_path):
    with pytest.raises(ValueError):
        V.view(model, clearance, magnification=-1.0)  # fails before a server starts
    # A process killed without cleanup (no atexit) still takes its server down with it.
    script = tmp_path / "killed.py"
    script.write_text(
        "import os, signal, shoulder\n"
        "from shoulder import viewer as V\n"
        "m = shoulder.load_model()\n"
        "mo = shoulder.abduction(rate_hz=2, model=m)\n"
        "r = shoulder.solve(m, mo, shoulder.GH.IDEAL)\n"
        "v = V.view(m, r)\n"
        "print(v.server_pid, v.url, v.zmq_url, flush=True)\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    run = subprocess.run([sys.executable, "-W", "ignore", str(script)], capture_output=True, timeout=120, text=True)
    pid, url, zmq_url = run.stdout.split()[-3:]
    _USED["pids"].add(int(pid))
    _USED["ports"].update({urlparse(url).port, urlparse(zmq_url).port})
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and _alive(int(pid)):
        time.sleep(0.1)
    assert not _alive(int(pid)), "the server outlived the killed process"
