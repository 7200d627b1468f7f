"""The glenoid fitted to a mesh: synthetic caps with known geometry, invariances, the bundled DAS4 scapula."""

from __future__ import annotations

import numpy as np
import pytest

import shoulder
from shoulder.errors import DataFileError, GeometryError
from shoulder.joint.fit import (
    GlenoidFitOptions,
    fit_bundled_glenoid,
    fit_glenoid,
    read_stl,
)
from shoulder.joint.glenoid import GlenoidCap
from shoulder.joint.hertz import HertzContact


def _rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    return q if np.linalg.det(q) > 0 else -q


def synthetic_glenoid(*, radius, half_height, half_width, rings=6, azimuths=72, neck_rings=3, lid=False):
    """A glenoid cap in its own frame (x anterior, y superior, z the axis; sphere centre at 0).

    The cap is the part of the sphere |p| = radius with z < 0 inside the elliptic rim
    (x / half_width)² + (y / half_height)² ≤ 1 seen along z, meshed by a Delaunay triangulation
    of rings of points (ring k of ``rings`` has about ``azimuths`` k / ``rings`` points, so that
    the triangles are of similar size). A neck leaves the rim outward and 60-70° medially,
    folding away from the cap as the bony rim does. With ``lid`` the cap has only its rim's
    vertices, joined by a fan from one of them, as the DAS4 glenoid is meshed.
    Returns vertices (n, 3), faces (m, 3) wound out of the bone (toward +z on the cap), the
    number of cap faces (the first ones) and the rim's vertex indices.
    """
    from scipy.spatial import Delaunay

    def on_sphere(s, count):
        phi = 2 * np.pi * np.arange(count) / count
        x, y = s * half_width * np.cos(phi), s * half_height * np.sin(phi)
        return np.column_stack([x, y, -np.sqrt(radius**2 - x**2 - y**2)])

    if lid:  # a strip zigzagging from the superior to the inferior tip (azimuths divisible by 4)
        cap = on_sphere(1.0, azimuths)
        top, half = azimuths // 4, azimuths // 2
        right = [(top - j) % azimuths for j in range(half + 1)]
        left = [(top + j) % azimuths for j in range(half + 1)]
        tri = [(left[0], left[1], right[1])]
        for j in range(1, half - 1):
            tri += [(left[j], left[j + 1], right[j + 1]), (left[j], right[j + 1], right[j])]
        tri = np.array(tri + [(left[half - 1], left[half], right[half - 1])])
    else:
        cap = np.vstack([[0.0, 0.0, -radius]] + [on_sphere(k / rings, max(6, round(azimuths * k / rings))) for k in range(1, rings + 1)])
        tri = Delaunay(cap[:, :2] / [half_width, half_height]).simplices
    a, b, c = (cap[tri[:, k], :2] for k in range(3))
    clockwise = (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0] < 0
    tri[clockwise] = tri[clockwise][:, ::-1]
    faces = [tuple(t) for t in tri]
    n_cap, first = len(faces), len(cap) - azimuths
    rim = np.arange(first, len(cap))
    rim_points = cap[rim]
    points = [cap]
    for j in range(1, neck_rings + 1):
        ring = rim_points * [1 + 0.12 * j, 1 + 0.12 * j, 1.0]
        ring[:, 2] = rim_points[:, 2] - 4e-3 * j
        points.append(ring)
        a0 = first if j == 1 else len(cap) + (j - 2) * azimuths
        b0 = len(cap) + (j - 1) * azimuths
        for k in range(azimuths):
            k1 = (k + 1) % azimuths
            faces += [(a0 + k, b0 + k, b0 + k1), (a0 + k, b0 + k1, a0 + k1)]
    return np.vstack(points), np.array(faces), n_cap, rim


def sphere_covariance(points, centre, radius, sigma):
    """Linearised covariance (4, 4) of (centre, radius) of the radial least-squares sphere, noise σ."""
    d = points - centre
    L = np.linalg.norm(d, axis=1)
    J = np.column_stack([-d / L[:, None], -np.ones(len(points))])
    return sigma**2 * np.linalg.inv(J.T @ J)


def place(rng, local, *, version_deg, inclination_deg, centre_isb):
    """Points of the glenoid frame in the ISB frame (cap orientation as GlenoidCap's), then in a random mesh frame."""
    G = GlenoidCap.from_mm_deg(version_deg=version_deg, inclination_deg=inclination_deg).frame
    p_isb = centre_isb + local @ G.T
    R, o = _rotation(rng), rng.uniform(-0.2, 0.2, 3)
    return o + p_isb @ R.T, (R, o), G


@pytest.mark.parametrize("lid, azimuths, sigma", [(False, 72, 1e-4), (True, 36, 2e-5)])
def test_synthetic_cap_gives_back_its_geometry_within_the_noise(rng, lid, azimuths, sigma):
    """Noise σ on every vertex: each fitted quantity within about 4 of its standard deviations.

    The dense cap has vertices inside the rim; the lid has only the rim's, the way the DAS4
    glenoid is meshed, so that its sphere rests on the rim's saddle alone.
    """
    radius, a, b = 0.035, 0.01875, 0.0139
    local, faces, n_cap, rim = synthetic_glenoid(radius=radius, half_height=a, half_width=b, azimuths=azimuths, lid=lid)
    O = np.array([0.07, -0.014, 0.02])
    mesh, frame, G = place(rng, local, version_deg=-7.0, inclination_deg=5.0, centre_isb=O)
    noisy = mesh + rng.normal(scale=sigma, size=mesh.shape)
    guess = frame[1] + frame[0] @ (O + G @ [0.002, -0.001, -0.003])
    fit = fit_glenoid(noisy, faces, frame, guess)

    # the selection is the cap exactly, its boundary the rim
    np.testing.assert_array_equal(fit.face_indices, np.arange(n_cap))
    assert sorted(np.flatnonzero(np.isin(np.arange(len(local)), fit.vertex_indices))) == sorted(np.unique(faces[:n_cap]))
    assert len(fit.rim_points_m) == len(rim)
    # sphere within 4 standard deviations of its linearised covariance at the true geometry
    cap_points = O + local[np.unique(faces[:n_cap])] @ G.T
    sd = np.sqrt(np.diag(sphere_covariance(cap_points, O, radius, sigma)))
    assert abs(fit.sphere_radius_m - radius) < 4 * sd[3]
    assert np.all(np.abs(fit.centre_m - O) < 4 * sd[:3])
    assert fit.sphere_radius_se_m == pytest.approx(sd[3], rel=0.3)
    # rms residual: sigma, within 4 standard deviations of a chi distribution
    n = fit.n_vertices
    assert fit.fit_rms_mm == pytest.approx(1e3 * sigma * np.sqrt((n - 4) / n), abs=4e3 * sigma / np.sqrt(2 * n))
    # axis: the rim plane's normal, tilt sd ≈ σ / (b sqrt(k/2)) for k rim points
    tilt = 4 * sigma / (b * np.sqrt(len(rim) / 2))
    assert np.arccos(min(1.0, fit.axis @ G[:, 2])) < tilt
    assert fit.version_rad == pytest.approx(np.deg2rad(-7.0), abs=tilt / np.cos(np.deg2rad(5.0)))
    assert fit.inclination_rad == pytest.approx(np.deg2rad(5.0), abs=tilt)
    # extents: the extreme rim vertices (at φ = 0, ±π/2, π) up to the noise of two points and the sampling
    extent_tol = 4 * np.sqrt(2) * sigma + a * (1 - np.cos(2 * np.pi / len(rim)))
    assert fit.height_m == pytest.approx(2 * a, abs=extent_tol)
    assert fit.width_m == pytest.approx(2 * b, abs=extent_tol)
    # the ellipse: semi-axes a (along e_si) and b, centred on the axis
    np.testing.assert_allclose(fit.ellipse.semi_axes_m, [a, b], atol=extent_tol)
    assert abs(np.sin(fit.ellipse.orientation_rad)) < 0.02
    assert abs(fit.ellipse.major_axis @ G[:, 1]) > 0.999
    axis_offset = fit.ellipse.centre_m - O
    assert np.linalg.norm(axis_offset - (axis_offset @ G[:, 2]) * G[:, 2]) < extent_tol
    # the bone surface's centre is the cap's pole, R below the sphere's centre
    np.testing.assert_allclose(fit.surface_centre_m, O - radius * G[:, 2], atol=4 * sd[3] + 4 * sd[:3].max())


def test_a_rotated_ellipse_and_the_closed_form_extents(rng):
    """A rim turned by ψ in the glenoid plane: the ellipse's orientation is ψ, the extents those of its bounding box."""
    radius, a, b, psi = 0.04, 0.019, 0.014, np.deg2rad(15.0)
    local, faces, n_cap, rim = synthetic_glenoid(radius=radius, half_height=a, half_width=b, azimuths=180)
    turn = np.array([[np.cos(psi), np.sin(psi), 0], [-np.sin(psi), np.cos(psi), 0], [0, 0, 1]])  # major axis toward anterior
    O = np.zeros(3)
    mesh, frame, G = place(rng, local @ turn.T, version_deg=3.0, inclination_deg=-2.0, centre_isb=O)
    fit = fit_glenoid(mesh, faces, frame, frame[1] + frame[0] @ (O + 0.002 * G[:, 2]))
    assert fit.ellipse.orientation_rad == pytest.approx(psi, abs=1e-6)
    np.testing.assert_allclose(fit.ellipse.semi_axes_m, [a, b], rtol=1e-6)
    sampling = 1 - np.cos(2 * np.pi / 180)
    assert fit.height_m == pytest.approx(2 * np.hypot(a * np.cos(psi), b * np.sin(psi)), rel=sampling)
    assert fit.width_m == pytest.approx(2 * np.hypot(a * np.sin(psi), b * np.cos(psi)), rel=sampling)
    assert fit.sphere_radius_m == pytest.approx(radius, rel=1e-9)
    assert fit.fit_rms_mm < 1e-9


@pytest.fixture(scope="module")
def skeleton():
    return shoulder.load_model(muscles=None)


@pytest.fixture(scope="module")
def bundled(skeleton):
    return fit_bundled_glenoid(skeleton)


def test_the_fit_does_not_depend_on_the_mesh_frame(skeleton, bundled, rng):
    """Moving the mesh, its ISB frame and the guess together by a rigid motion leaves the fit unchanged."""
    vertices, faces = read_stl(shoulder._resources.meshes_dir() / "scapula.stl")
    vertices = vertices * skeleton.length_scale
    pm = skeleton.pin_model
    guess = np.asarray(pm.jointPlacements[pm.getJointId("gh")].translation)
    isb = skeleton.isb_frames["scapula"]
    R, t = _rotation(rng), rng.uniform(-1.0, 1.0, 3)
    moved = fit_glenoid(vertices @ R.T + t, faces, (R @ isb.rotation, R @ isb.translation + t), R @ guess + t)
    np.testing.assert_array_equal(moved.face_indices, bundled.face_indices)
    for name in ("centre_m", "axis", "surface_centre_m", "rim_points_m"):
        np.testing.assert_allclose(getattr(moved, name), getattr(bundled, name), atol=1e-9)
    for name in ("sphere_radius_m", "height_m", "width_m", "version_rad", "inclination_rad"):
        assert getattr(moved, name) == pytest.approx(getattr(bundled, name), abs=1e-9)
    # a closed mesh wound inward is turned round
    inward = fit_glenoid(vertices, faces[:, ::-1], isb, guess)
    np.testing.assert_array_equal(inward.face_indices, bundled.face_indices)
    assert inward.sphere_radius_m == pytest.approx(bundled.sphere_radius_m, abs=1e-12)


def test_the_fit_scales_with_the_subject(skeleton, bundled):
    small = shoulder.load_model(muscles=None, height_m=1.60)
    fit = fit_bundled_glenoid(small)
    ratio = small.length_scale / skeleton.length_scale
    for name in ("sphere_radius_m", "height_m", "width_m"):
        assert getattr(fit, name) == pytest.approx(ratio * getattr(bundled, name), rel=1e-9)
    assert fit.version_rad == pytest.approx(bundled.version_rad, abs=1e-9)
    assert fit.inclination_rad == pytest.approx(bundled.inclination_rad, abs=1e-9)
    assert fit.fit_rms_mm == pytest.approx(ratio * bundled.fit_rms_mm, rel=1e-9)


def bone_ts(model) -> np.ndarray:
    """The trigonum spinae on the bone: the mesh vertex nearest the DAS4 TS marker (40 mm ventral to it), ISB frame."""
    vertices, _ = read_stl(shoulder._resources.meshes_dir() / "scapula.stl")
    isb = model.isb_frames["scapula"]
    P = (vertices * model.length_scale - isb.translation) @ isb.rotation
    ts = (model.landmarks["TS"].position - isb.translation) @ isb.rotation
    return P[np.argmin(np.linalg.norm(P - ts, axis=1))]


def test_bundled_glenoid_is_a_well_fitted_cap(bundled):
    # The sphere describes the selected bone to better than 1 mm rms: a seventh of the mesh's median
    # edge (7 mm) and half the glenoid cartilage (2.0 mm, Forcades Pujol 2014, paper 001) it stands under.
    assert bundled.fit_rms_mm < 1.0
    assert bundled.n_vertices >= 20
    assert len(bundled.rim_points_m) >= 20
    # the rim lies on the lateral face: the axis leaves the bone laterally
    assert bundled.axis[2] > 0.9
    assert bundled.depth_m > 0.0


def test_bundled_selection_does_not_hang_on_a_threshold(skeleton, bundled):
    """The patch is bounded by a crease: on this mesh every dihedral inside the patch is below
    27.3° and every one across its boundary above 43.6°, and the patch's triangles are within
    32.1° of the sphere's normal. Thresholds anywhere in those gaps (the corners of crease
    30-42°, normal 33-44° are run) give the same patch; the defaults, 35° and 40°, sit inside."""
    for crease, normal in ((30.0, 33.0), (30.0, 44.0), (42.0, 33.0), (42.0, 44.0)):
        fit = fit_bundled_glenoid(skeleton, options=GlenoidFitOptions(crease_deg=crease, max_normal_deg=normal))
        np.testing.assert_array_equal(fit.face_indices, bundled.face_indices)


def test_bundled_glenoid_lies_in_published_anatomical_bands(skeleton, bundled):
    """Bands from anatomical studies; the DAS4 scapula is one male specimen, so a population band, not a mean.

    Height and width: Chen Y et al., Morphological classification and measurement of the
    glenoid cavity using three-dimensional reconstruction in a Chinese population, Folia
    Morphol 82(2):325-331, 2023 (501 scapulae): height 35.1 ± 4.1 mm, lower anterior-posterior
    diameter 26.0 ± 3.4 mm; mean ± 2 SD. (Churchill et al. 2001, men: 37.5 and 27.8 mm, lie inside.)
    Version against the scapular axis (spine root to glenoid centre): "Study of the variability of
    scapular inclination and the glenoid version", BMC Musculoskelet Disord 2016,
    doi:10.1186/s12891-016-1381-4 (104 CT scans), at the glenoid's centre: range −16.7° to +11.6°.
    Inclination against the same axis: superior in the means of Churchill et al. 2001 (4.2°) and
    of "CT-based and morphological comparison of glenoid inclination and version angles ...",
    BMC Musculoskelet Disord 2021, doi:10.1186/s12891-021-04660-4 (8.4°); the upper bound, twice
    the larger mean, is ours.
    """
    assert 35.1 - 2 * 4.1 <= 1e3 * bundled.height_m <= 35.1 + 2 * 4.1
    assert 26.0 - 2 * 3.4 <= 1e3 * bundled.width_m <= 26.0 + 2 * 3.4
    version, inclination = (np.rad2deg(x) for x in bundled.angles_from(bone_ts(skeleton)))
    assert -16.7 <= version <= 11.6
    assert 0.0 < inclination < 2 * 8.4
    # the bone's sphere is flatter than the articular one (head + clearance): Zumstein V et al.,
    # The glenohumeral joint - a mismatching system?, J Orthop Surg Res 9:34, 2014 (glenoid
    # bone radius larger than the cartilage's)
    contact = HertzContact()
    assert bundled.sphere_radius_m > contact.head_radius_m + contact.clearance_m


def test_the_cap_of_the_fit_keeps_its_rim_and_axis(bundled):
    contact = HertzContact.from_mm(head_radius_mm=24.0, clearance_mm=2.0, stiffness_N_per_mm_n=500.0, exponent=1.5)
    cap = bundled.to_cap(contact)
    assert cap.sphere_radius_m == pytest.approx(0.026, abs=1e-15)
    assert (cap.height_m, cap.width_m) == (bundled.height_m, bundled.width_m)
    np.testing.assert_allclose(cap.axis, bundled.axis, atol=1e-14)
    np.testing.assert_allclose(cap.frame, bundled.frame, atol=1e-14)
    O = bundled.cap_centre_m(contact, cartilage_thickness_m=0.002)
    np.testing.assert_allclose(O - bundled.surface_centre_m, 0.028 * bundled.axis, atol=1e-15)
    # the default: paper 000's law
    assert bundled.to_cap().sphere_radius_m == pytest.approx(0.0267, abs=1e-15)


def test_bad_input_names_what_is_wrong(tmp_path, bundled):
    ascii_stl = tmp_path / "ascii.stl"
    ascii_stl.write_text("solid x\nendsolid x\n")
    with pytest.raises(DataFileError, match="not a binary STL"):
        read_stl(ascii_stl)
    with pytest.raises(DataFileError, match="not found"):
        read_stl(tmp_path / "missing.stl")
    local, faces, _, _ = synthetic_glenoid(radius=0.035, half_height=0.018, half_width=0.014)
    frame = (np.eye(3), np.zeros(3))
    with pytest.raises(GeometryError, match="outside"):
        fit_glenoid(local, faces + len(local), frame, np.zeros(3))
    with pytest.raises(GeometryError, match="rotation"):
        fit_glenoid(local, faces, (2 * np.eye(3), np.zeros(3)), np.zeros(3))
    with pytest.raises(GeometryError, match="faces centre_guess"):
        fit_glenoid(local, faces, frame, [0.0, 0.0, -1.0])
    with pytest.raises(ValueError, match="crease_deg"):
        GlenoidFitOptions(crease_deg=95.0)
