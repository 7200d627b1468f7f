"""Tests of shoulder.math.landmarks: ISB segment frames and the sphere fit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from shoulder.errors import GeometryError
from shoulder.math.landmarks import (
    SphereFit,
    clavicle_frame,
    fit_sphere,
    humerus_frame,
    scapula_frame,
    thorax_frame,
)

# Landmarks of the subject listed in appendix A.3 ("Coordinate System") of paper 001,
# "Musculoskeletal Model of the Glenohumeral Joint": millimetres, in the MRI frame.
# Read off the listing, whose PDF-to-text spacing is broken (e.g. "7 4 . 1 129" is 74.1129).
A3 = {
    "C7": np.array([70.5729, -35.7244, 150.764]),
    "T8": np.array([78.9481, -29.5985, -40.6273]),
    "IJ": np.array([74.1129, -74.806, 68.9446]),
    "PX": np.array([82.5171, -133.113, -76.9724]),
    "ACc": np.array([-79.3788, -17.6388, 128.459]),  # acromioclaviculare, clavicle side
    "SC": np.array([53.2266, -68.0611, 61.4247]),
    "Osg": np.array([-69.6059, -7.9796, 81.5891]),  # glenoid centre (not used by ISB frames)
    "TS1": np.array([-4.5294, 61.6920, 78.4544]),
    "TS2": np.array([0.3576, 58.2558, 90.1397]),
    "TS3": np.array([-11.2639, 57.7059, 87.3115]),
    "ACs": np.array([-86.1877, -16.8160, 127.6564]),  # acromioclaviculare, scapula side
    "AI": np.array([-2.9947, 5.415945053100586, -44.7686]),
    "AA": np.array([-1.0332, 5.805282592773438, 10.55161]),
    "Oh": np.array([-86.3699, -25.1763, 85.8332]),  # glenohumeral rotation centre (GH)
    "EL": np.array([-127.285, -54.8861, -208.496]),
    "EM": np.array([-80.2709, -11.761, -203.232]),
    "EMP": np.array([-101.298, -17.604, -119.178]),  # the script's "epicondyle midpoint"
}
A3["TS"] = (A3["TS1"] + A3["TS2"] + A3["TS3"]) / 3  # as in the script


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def assert_rotation(R, atol=1e-12):
    I = np.broadcast_to(np.eye(3), R.shape)
    np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, I, atol=atol)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=atol)


@pytest.fixture(scope="module")
def frames():
    d = A3
    thorax = thorax_frame(d["IJ"], d["C7"], d["PX"], d["T8"])
    clavicle = clavicle_frame(d["SC"], d["ACc"], thorax[0][:, 1])
    scapula = scapula_frame(d["AA"], d["TS"], d["AI"])
    humerus = humerus_frame(d["Oh"], d["EL"], d["EM"])
    return {"thorax": thorax, "clavicle": clavicle, "scapula": scapula, "humerus": humerus}


# --------------------------------------------------------------------------- appendix A.3


def test_a3_frames_are_rotations_with_the_right_origins(frames):
    for R, _origin in frames.values():
        assert R.shape == (3, 3)
        assert_rotation(R)
    np.testing.assert_array_equal(frames["thorax"][1], A3["IJ"])
    np.testing.assert_array_equal(frames["clavicle"][1], A3["SC"])
    np.testing.assert_array_equal(frames["scapula"][1], A3["AA"])
    np.testing.assert_array_equal(frames["humerus"][1], A3["Oh"])


def test_a3_thorax_axes_point_as_isb_says(frames):
    R, _ = frames["thorax"]
    X, Y, Z = R.T
    assert X @ (A3["IJ"] - A3["C7"]) > 0  # forward
    assert Y @ (A3["IJ"] - A3["PX"]) > 0  # upward
    assert Y @ (A3["C7"] - A3["T8"]) > 0
    # Y lies in the plane IJ, C7, PX-T8 midpoint, Z is its normal
    mid = (A3["PX"] + A3["T8"]) / 2
    for p in (A3["IJ"], A3["C7"], mid):
        assert abs(Z @ (p - A3["IJ"])) < 1e-9


def test_a3_is_a_right_shoulder(frames):
    # ISB thorax Z points to the subject's right. All shoulder landmarks of A.3 lie on the
    # +Z side of the sternum, and the lateral epicondyle lies on the +Z side of the medial
    # one: a RIGHT shoulder. (In the MRI frame the subject's right is -x, forward -y, up +z:
    # the DICOM LPS patient frame, which is right-handed.)
    Z = frames["thorax"][0][:, 2]
    for name in ("ACc", "ACs", "Osg", "Oh", "EL", "EM"):
        assert Z @ (A3[name] - A3["IJ"]) > 50.0, name
    assert Z @ (A3["EL"] - A3["EM"]) > 0
    np.testing.assert_allclose(frames["thorax"][0], [[0, 0, -1], [-1, 0, 0], [0, 1, 0]], atol=0.16)


def test_a3_clavicle_axes(frames):
    Rt = frames["thorax"][0]
    R, _ = frames["clavicle"]
    X, Y, Z = R.T
    np.testing.assert_allclose(Z, unit(A3["ACc"] - A3["SC"]), atol=1e-15)
    assert abs(X @ Rt[:, 1]) < 1e-12  # X is perpendicular to thorax Y
    assert X @ Rt[:, 0] > 0.9  # forward
    assert Y @ Rt[:, 1] > 0.8  # upward


def test_a3_humerus_axes(frames):
    Rt = frames["thorax"][0]
    R, _ = frames["humerus"]
    X, Y, Z = R.T
    assert Z @ (A3["EL"] - A3["EM"]) > 0  # lateral
    assert Y @ Rt[:, 1] > 0.95  # the resting arm hangs along the thorax
    assert Y @ (A3["Oh"] - A3["EL"]) > 0  # proximal
    assert X @ Rt[:, 0] > 0  # forward


def test_a3_against_the_scripts_own_cross_products(frames):
    """Re-do the Matlab script of A.3 with plain numpy; it uses the same definitions."""
    d = A3
    # thorax: the script only needs yt
    yt = ((d["C7"] + d["IJ"]) - (d["PX"] + d["T8"])) / 2
    np.testing.assert_allclose(frames["thorax"][0][:, 1], unit(yt), atol=1e-15)
    # clavicle
    zc = d["ACc"] - d["SC"]
    xc = np.cross(yt, zc)
    yc = np.cross(zc, xc)
    np.testing.assert_allclose(frames["clavicle"][0], np.column_stack([unit(xc), unit(yc), unit(zc)]), atol=1e-15)
    # the clavicle frame does not care about the length of thorax_y
    np.testing.assert_allclose(clavicle_frame(d["SC"], d["ACc"], yt)[0], frames["clavicle"][0], atol=1e-15)
    # scapula
    zs = d["AA"] - d["TS"]
    xs = np.cross(zs, d["AI"] - d["TS"])
    ys = np.cross(zs, xs)
    np.testing.assert_allclose(frames["scapula"][0], np.column_stack([unit(xs), unit(ys), unit(zs)]), atol=1e-15)
    # humerus, with the EL-EM midpoint of ISB in place of the script's EMP (see below)
    yh = d["Oh"] - (d["EL"] + d["EM"]) / 2
    xh = np.cross(yh, d["EL"] - d["EM"])
    zh = np.cross(xh, yh)
    np.testing.assert_allclose(frames["humerus"][0], np.column_stack([unit(xh), unit(yh), unit(zh)]), atol=1e-15)


def test_a3_script_epicondyle_midpoint_is_not_the_midpoint(frames):
    # The script's EMP ("Epicondyle midpoint") lies 87 mm proximal of the midpoint of its
    # own EL and EM, so its humerus Y axis differs from ISB's by about 3.8 degrees.
    mid = (A3["EL"] + A3["EM"]) / 2
    assert 85.0 < np.linalg.norm(A3["EMP"] - mid) < 90.0
    script = humerus_frame(A3["Oh"], A3["EL"] + (A3["EMP"] - mid), A3["EM"] + (A3["EMP"] - mid))[0]
    angle = np.degrees(np.arccos(script[:, 1] @ frames["humerus"][0][:, 1]))
    assert 3.5 < angle < 4.0


def test_a3_scapula_landmarks_are_anomalous(frames):
    # The A.3 "AA" is not at the acromial angle: it lies on the medial border, between TS and
    # AI (13 degrees off the TS-AI line) and no more lateral than TS, whereas the scapular AC
    # (ACs) is ~80 mm more lateral. The ISB construction on these points therefore gives a
    # scapula X axis pointing to the subject's LEFT, with a small backward component.
    Rt = frames["thorax"][0]
    Xs = frames["scapula"][0][:, 0]
    lateral = Rt[:, 2]
    assert abs(lateral @ (A3["AA"] - A3["TS"])) < 5.0
    assert lateral @ (A3["ACs"] - A3["AA"]) > 70.0
    assert Xs @ lateral < -0.9
    assert Xs @ Rt[:, 0] < 0


def test_a3_scapula_with_the_acromial_end_in_place_of_aa_points_as_isb_says(frames):
    """With the scapular AC point (the acromion's lateral end) standing in for the misprinted AA,
    the ISB construction gives a scapula whose X points forward and Z laterally, as for a right shoulder."""
    R, origin = scapula_frame(A3["ACs"], A3["TS"], A3["AI"])
    Rt = frames["thorax"][0]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    assert R[:, 0] @ Rt[:, 0] > 0  # forward
    assert R[:, 2] @ Rt[:, 2] > 0  # lateral
    assert R[:, 1] @ Rt[:, 1] > 0  # up
    np.testing.assert_array_equal(origin, A3["ACs"])


# --------------------------------------------------------------------------- synthetic frames


def canonical():
    """Landmarks (in ISB thorax-like coordinates) whose frames are exactly the identity."""
    return {
        "thorax": dict(IJ=[0.0, 0.0, 0.0], C7=[-1.0, 0.0, 0.0], PX=[0.0, -2.0, 0.0], T8=[-1.0, -2.0, 0.0]),
        "clavicle": dict(SC=[0.0, 0.0, 0.0], AC=[0.0, 0.0, 0.15], thorax_y=[0.0, 3.0, 0.0]),
        "scapula": dict(AA=[0.0, 0.0, 0.0], TS=[0.0, 0.0, -0.1], AI=[0.0, -0.12, -0.1]),
        "humerus": dict(GH=[0.0, 0.0, 0.0], EL=[0.0, -0.3, 0.03], EM=[0.0, -0.3, -0.03]),
    }


FUNCS = {"thorax": thorax_frame, "clavicle": clavicle_frame, "scapula": scapula_frame, "humerus": humerus_frame}


@pytest.mark.parametrize("segment", list(FUNCS))
def test_canonical_landmarks_give_identity(segment):
    R, origin = FUNCS[segment](**canonical()[segment])
    np.testing.assert_allclose(R, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(origin, 0.0, atol=0)


@pytest.mark.parametrize("segment", list(FUNCS))
def test_frames_are_equivariant_and_batched(segment):
    # Move the canonical landmarks rigidly by a batch (4, 5) of rotations Q and translations t:
    # the frame must be R = Q, origin = t (thorax_y is a direction: rotate, do not translate).
    rng = np.random.default_rng(10)
    Q = Rotation.random(20, random_state=rng).as_matrix().reshape(4, 5, 3, 3)
    t = rng.normal(scale=0.5, size=(4, 5, 3))
    moved = {}
    for name, p in canonical()[segment].items():
        p = np.einsum("...ij,j->...i", Q, np.asarray(p))
        moved[name] = p if name == "thorax_y" else p + t
    R, origin = FUNCS[segment](**moved)
    assert R.shape == (4, 5, 3, 3) and origin.shape == (4, 5, 3)
    np.testing.assert_allclose(R, Q, atol=1e-13)
    np.testing.assert_allclose(origin, t, atol=1e-15)


def test_textbook_right_scapula_x_points_forward():
    # A plausible right scapula in thorax coordinates (mm; X forward, Y up, Z right).
    R, _ = scapula_frame(AA=[-90.0, 10.0, 180.0], TS=[-100.0, 0.0, 70.0], AI=[-90.0, -130.0, 90.0])
    assert R[0, 0] > 0.9 and R[1, 1] > 0.9 and R[2, 2] > 0.9


def test_broadcasting_a_single_landmark_against_a_batch():
    d = A3
    IJ = d["IJ"] + np.zeros((7, 3))
    R, origin = thorax_frame(IJ, d["C7"], d["PX"], d["T8"])
    assert R.shape == (7, 3, 3) and origin.shape == (7, 3)


# --------------------------------------------------------------------------- degenerate input


def test_degenerate_thorax():
    d = A3
    with pytest.raises(GeometryError, match="IJ and C7 coincide"):
        thorax_frame(d["IJ"], d["IJ"], d["PX"], d["T8"])
    with pytest.raises(GeometryError, match="IJ-C7 midpoint and the PX-T8 midpoint coincide"):
        thorax_frame(d["IJ"], d["C7"], d["IJ"], d["C7"])
    # PX and T8 placed on the IJ-C7 line (symmetrically, so the midpoints differ)
    u = d["IJ"] - d["C7"]
    with pytest.raises(GeometryError, match="IJ, C7 and the PX-T8 midpoint are collinear"):
        thorax_frame(d["IJ"], d["C7"], d["C7"] - 2 * u, d["C7"] - 3 * u)
    PX = np.broadcast_to(d["PX"], (3, 2, 3)).copy()
    PX[2, 1, 0] = np.nan
    with pytest.raises(GeometryError, match=r"landmark PX contains NaN.*batch index \(2, 1\)"):
        thorax_frame(d["IJ"], d["C7"], PX, d["T8"])
    with pytest.raises(GeometryError, match=r"landmark T8 must have shape"):
        thorax_frame(d["IJ"], d["C7"], d["PX"], d["T8"][:2])


def test_degenerate_clavicle():
    d = A3
    with pytest.raises(GeometryError, match="SC and AC coincide"):
        clavicle_frame(d["SC"], d["SC"], [0, 0, 1.0])
    with pytest.raises(GeometryError, match="thorax_y is the zero vector"):
        clavicle_frame(d["SC"], d["ACc"], [0, 0, 0.0])
    SC = np.zeros((4, 3))
    AC = np.tile([0.0, 0.0, 1.0], (4, 1))
    AC[1] = [0.0, 1.0, 0.0]  # the SC-AC line along thorax Y in batch element 1
    with pytest.raises(GeometryError, match=r"SC, AC\) is parallel to thorax_y at batch index \(1,\)"):
        clavicle_frame(SC, AC, [0.0, 1.0, 0.0])


def test_degenerate_scapula():
    d = A3
    with pytest.raises(GeometryError, match="TS and AA coincide"):
        scapula_frame(d["TS"], d["TS"], d["AI"])
    with pytest.raises(GeometryError, match="TS and AI coincide"):
        scapula_frame(d["AA"], d["TS"], d["TS"])
    with pytest.raises(GeometryError, match="AI, AA and TS are collinear"):
        scapula_frame(d["AA"], d["TS"], 2 * d["AA"] - d["TS"])
    with pytest.raises(GeometryError, match="landmark AI contains NaN"):
        scapula_frame(d["AA"], d["TS"], [np.nan, 0, 0])


def test_degenerate_humerus():
    d = A3
    mid = (d["EL"] + d["EM"]) / 2
    with pytest.raises(GeometryError, match="GH and the EL-EM midpoint coincide"):
        humerus_frame(mid, d["EL"], d["EM"])
    with pytest.raises(GeometryError, match="EL and EM coincide"):
        humerus_frame(d["Oh"], d["EL"], d["EL"])
    with pytest.raises(GeometryError, match="EL, EM and GH are collinear"):
        humerus_frame(d["Oh"], d["Oh"] + 2 * (d["EL"] - d["Oh"]), d["Oh"] + 3 * (d["EL"] - d["Oh"]))
    with pytest.raises(GeometryError, match="landmark GH contains NaN"):
        humerus_frame([np.inf, 0, 0], d["EL"], d["EM"])


def test_nearly_degenerate_but_valid_input_is_accepted():
    # 1 micrometre out of line over 100 mm (sine 1e-5) is thin but well defined
    R, _ = scapula_frame(AA=[0.0, 0.0, 100.0], TS=[0.0, 0.0, 0.0], AI=[0.0, -1e-3, 200.0])
    assert_rotation(R)


# --------------------------------------------------------------------------- sphere fit


def cap_points(n, radius, half_angle, centre, rng):
    """n points uniformly spread (by area) over a spherical cap around a random axis."""
    cos_t = rng.uniform(np.cos(half_angle), 1.0, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    sin_t = np.sqrt(1 - cos_t**2)
    local = np.column_stack([sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t])
    Q = Rotation.random(random_state=rng).as_matrix()
    return centre + radius * local @ Q.T


GH_CENTRE = np.array([-86.3699, -25.1763, 85.8332])  # mm, the A.3 GH centre, far from the origin


def test_fit_sphere_exact_on_a_60_degree_cap():
    rng = np.random.default_rng(11)
    P = cap_points(40, 25.0, np.radians(30.0), GH_CENTRE, rng)  # 60 degrees of arc across
    fit = fit_sphere(P)
    assert isinstance(fit, SphereFit)
    np.testing.assert_allclose(fit.centre, GH_CENTRE, atol=1e-9)
    np.testing.assert_allclose(fit.radius, 25.0, atol=1e-9)
    assert fit.residuals.shape == (40,)
    np.testing.assert_allclose(fit.residuals, 0.0, atol=1e-9)
    assert fit.rms < 1e-9
    # minimal case: four points not in a plane
    fit4 = fit_sphere(P[:4])
    np.testing.assert_allclose(fit4.centre, GH_CENTRE, atol=1e-8)


def test_fit_sphere_with_noise_is_sub_millimetre():
    # 20 noise realisations of 0.1 mm on a 60-degree cap of radius 25 mm, fitted in one batch.
    rng = np.random.default_rng(12)
    P = cap_points(300, 25.0, np.radians(30.0), GH_CENTRE, rng)
    P_noisy = P + rng.normal(scale=0.1, size=(20,) + P.shape)
    fit = fit_sphere(P_noisy)
    err = np.linalg.norm(fit.centre - GH_CENTRE, axis=-1)
    assert (err < 1.0).all() and err.mean() < 0.5
    assert (np.abs(fit.radius - 25.0) < 1.0).all()
    assert ((0.05 < fit.rms) & (fit.rms < 0.15)).all()  # about the noise level
    # The algebraic fit on a narrow cap is biased towards a smaller sphere (here by ~0.2 mm).
    assert -0.5 < np.mean(fit.radius - 25.0) < 0.0

    one = P_noisy[0]
    # the scaled SVD solution equals the script's unscaled least squares (A \ b)
    A = np.column_stack([one, np.ones(len(one))])
    coef = np.linalg.lstsq(A, -(one**2).sum(axis=1), rcond=None)[0]
    centre = -coef[:3] / 2
    np.testing.assert_allclose(fit.centre[0], centre, atol=1e-8)
    np.testing.assert_allclose(fit.radius[0], np.sqrt(centre @ centre - coef[3]), atol=1e-8)
    # and the geometric least-squares fit (scipy) is within the algebraic fit's bias of it
    geo = least_squares(lambda x: np.linalg.norm(one - x[:3], axis=1) - x[3], np.r_[fit.centre[0], fit.radius[0]])
    assert np.linalg.norm(geo.x[:3] - fit.centre[0]) < 0.5


def test_fit_sphere_residual_sign_and_batch():
    rng = np.random.default_rng(13)
    centres = rng.normal(scale=100.0, size=(2, 3, 3))
    radii = rng.uniform(10.0, 30.0, (2, 3))
    P = np.stack([
        np.stack([cap_points(50, radii[a, b], np.radians(60.0), centres[a, b], rng) for b in range(3)])
        for a in range(2)
    ])
    fit = fit_sphere(P)
    assert fit.centre.shape == (2, 3, 3) and fit.radius.shape == (2, 3)
    assert fit.residuals.shape == (2, 3, 50) and fit.rms.shape == (2, 3)
    np.testing.assert_allclose(fit.centre, centres, atol=1e-9)
    np.testing.assert_allclose(fit.radius, radii, atol=1e-9)
    # residual = radius - distance: a point pushed outwards has a negative residual
    Q = P[0, 0].copy()
    Q[0] = centres[0, 0] + 1.5 * (Q[0] - centres[0, 0])
    assert fit_sphere(Q).residuals[0] < 0


def test_fit_sphere_result_is_frozen():
    P = cap_points(10, 1.0, 1.0, np.zeros(3), np.random.default_rng(14))
    fit = fit_sphere(P)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fit.radius = 2.0


def test_fit_sphere_errors():
    rng = np.random.default_rng(15)
    P = cap_points(20, 25.0, 0.5, GH_CENTRE, rng)
    with pytest.raises(GeometryError, match="at least four points, got 3"):
        fit_sphere(P[:3])
    bad = np.stack([P, P])
    bad[1, 5, 2] = np.nan
    with pytest.raises(GeometryError, match=r"NaN.*batch index \(1,\)"):
        fit_sphere(bad)
    with pytest.raises(GeometryError, match=r"shape \(\.\.\., n, 3\)"):
        fit_sphere(P[:, :2])
    # points on a circle (coplanar): infinitely many spheres
    phi = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    circle = GH_CENTRE + 25.0 * np.column_stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)])
    with pytest.raises(GeometryError, match="coplanar.*spread over a cap"):
        fit_sphere(circle)
    # near-coplanar: a plane with 1e-10 relative out-of-plane jitter
    plane = GH_CENTRE + np.column_stack([rng.uniform(-20, 20, (30, 2)), 2e-9 * rng.normal(size=30)])
    with pytest.raises(GeometryError, match="coplanar"):
        fit_sphere(plane)
    # collinear and coincident points
    with pytest.raises(GeometryError, match="coplanar"):
        fit_sphere(GH_CENTRE + np.outer(np.arange(6.0), [1.0, 2.0, 3.0]))
    with pytest.raises(GeometryError, match="all points coincide"):
        fit_sphere(np.tile(GH_CENTRE, (6, 1)))
