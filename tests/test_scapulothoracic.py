"""The scapulothoracic constraint: closed-form cases and finite-difference checks of every derivative."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_configuration

from shoulder import (
    scapulothoracic_bias,
    scapulothoracic_jacobian,
    scapulothoracic_residual,
)
from shoulder.kinematics.scapulothoracic import (
    contact_positions,
    ellipsoid_radial_distance,
)


def test_radial_distance_of_a_sphere_is_the_distance_to_its_surface(rng):
    centre, r = np.array([0.1, -0.2, 0.05]), 0.12
    p = centre + rng.normal(size=(50, 3)) * 0.1
    phi, grad, _ = ellipsoid_radial_distance(p, centre, [r, r, r])
    dist = np.linalg.norm(p - centre, axis=1)
    np.testing.assert_allclose(phi, dist - r, atol=1e-15)
    np.testing.assert_allclose(grad, (p - centre) / dist[:, None], atol=1e-14)


def test_radial_distance_along_an_axis_is_the_gap_to_that_semi_axis():
    radii = np.array([0.0944, 0.2079, 0.147])
    for axis in range(3):
        for sign in (1.0, -1.0):
            p = np.zeros(3)
            p[axis] = sign * (radii[axis] + 0.004)
            phi, _, _ = ellipsoid_radial_distance(p, np.zeros(3), radii)
            assert phi == pytest.approx(0.004, abs=1e-15)


def test_radial_distance_vanishes_on_the_surface_and_has_the_right_sign(rng):
    radii = np.array([0.0944, 0.2079, 0.147])
    u = rng.normal(size=(100, 3))
    on = u / np.linalg.norm(u / radii, axis=1)[:, None]  # points of the surface
    np.testing.assert_allclose(ellipsoid_radial_distance(on, np.zeros(3), radii)[0], 0.0, atol=1e-16)
    assert np.all(ellipsoid_radial_distance(1.01 * on, np.zeros(3), radii)[0] > 0)
    assert np.all(ellipsoid_radial_distance(0.99 * on, np.zeros(3), radii)[0] < 0)


def test_gradient_and_hessian_match_central_differences(rng):
    radii, centre = np.array([0.0944, 0.2079, 0.147]), np.array([-0.06, -0.15, 0.0])
    p = centre + rng.normal(size=(20, 3)) * 0.12
    phi, grad, hess = ellipsoid_radial_distance(p, centre, radii)
    h = 1e-6  # central differences: truncation ~h²·|φ'''| ~ 1e-10, rounding ~1e-16/h ~ 1e-10
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        fp, gp, _ = ellipsoid_radial_distance(p + e, centre, radii)
        fm, gm, _ = ellipsoid_radial_distance(p - e, centre, radii)
        np.testing.assert_allclose((fp - fm) / (2 * h), grad[:, k], atol=1e-8)
        np.testing.assert_allclose((gp - gm) / (2 * h), hess[:, :, k], atol=1e-6)
    np.testing.assert_allclose(hess, np.swapaxes(hess, 1, 2), atol=1e-12)


def test_residual_is_in_metres_on_the_model(model, data):
    """At the neutral pose the contact points are cm from the thorax: a sanity scale for metres."""
    r = scapulothoracic_residual(model, data, model.neutral())
    assert r.shape == (2,)
    assert np.all(np.abs(r) < 0.05)
    p = contact_positions(model, data, model.neutral())
    phi, _, _ = ellipsoid_radial_distance(p, model.thorax.centre, model.thorax.radii)
    np.testing.assert_array_equal(r, phi)


@pytest.mark.parametrize("seed", range(5))
def test_jacobian_matches_finite_differences_through_integrate(model, data, seed):
    rng = np.random.default_rng(seed)
    q = random_configuration(model, rng)
    J = scapulothoracic_jacobian(model, data, q)
    assert J.shape == (2, model.nv)
    h = 1e-6  # truncation ~h² (lever arms ~0.2 m) and rounding ~1e-16/h: both well under 1e-8
    fd = np.empty_like(J)
    for k in range(model.nv):
        dv = np.zeros(model.nv)
        dv[k] = h
        plus = scapulothoracic_residual(model, data, pin.integrate(model.pin_model, q, dv))
        minus = scapulothoracic_residual(model, data, pin.integrate(model.pin_model, q, -dv))
        fd[:, k] = (plus - minus) / (2 * h)
    np.testing.assert_allclose(J, fd, atol=1e-8)
    # Only the girdle moves the scapula: GH, HU and RU columns are zero.
    np.testing.assert_array_equal(J[:, model.joints["gh"].idx_v :], 0.0)


@pytest.mark.parametrize("seed", range(5))
def test_bias_matches_the_derivative_of_jacobian_times_velocity(model, data, seed):
    """Along q(t) = q ⊕ t·v (constant tangent velocity), d(J v)/dt = J̇·v."""
    rng = np.random.default_rng(100 + seed)
    q = random_configuration(model, rng)
    v = rng.normal(size=model.nv) * 2.0
    b = scapulothoracic_bias(model, data, q, v)
    h = 1e-6
    Jp = scapulothoracic_jacobian(model, data, pin.integrate(model.pin_model, q, h * v))
    Jm = scapulothoracic_jacobian(model, data, pin.integrate(model.pin_model, q, -h * v))
    np.testing.assert_allclose(b, (Jp - Jm) @ v / (2 * h), atol=1e-7 * max(1.0, np.abs(b).max()))


def test_bias_is_the_second_derivative_of_the_residual(model, data, rng):
    """d²φ/dt² along q ⊕ t·v equals J̇·v (a = 0): an independent check through the residual itself."""
    q = random_configuration(model, rng)
    v = rng.normal(size=model.nv)
    h = 1e-4  # second difference: truncation ~h²·|φ''''| ~ 1e-8, rounding ~1e-16/h² ~ 1e-8
    f = [scapulothoracic_residual(model, data, pin.integrate(model.pin_model, q, s * h * v)) for s in (-1, 0, 1)]
    np.testing.assert_allclose(scapulothoracic_bias(model, data, q, v), (f[0] - 2 * f[1] + f[2]) / h**2, atol=1e-6)


def test_gradient_alone_equals_the_full_evaluation(rng):
    """Load sharing computes only ∇φ (ellipsoid_gradient): the same as ellipsoid_radial_distance's, to rounding."""
    from shoulder.kinematics.scapulothoracic import ellipsoid_gradient

    radii, centre = np.array([0.0944, 0.2079, 0.147]), np.array([-0.06, -0.15, 0.0])
    p = centre + rng.normal(size=(50, 3)) * 0.12
    _, grad, _ = ellipsoid_radial_distance(p, centre, radii)
    np.testing.assert_allclose(ellipsoid_gradient(p, centre, 1.0 / radii**2), grad, rtol=1e-13, atol=1e-15)


def test_jacobian_rows_equal_pinocchios_frame_jacobians(model, data, rng):
    """The rows are built from the joints' WORLD Jacobians and placements (n̂ᵀ J_v + (p × n̂)ᵀ J_ω on the point's
    support), without frame look-ups; they must equal ∇φᵀ J_p with Pinocchio's own frame Jacobians."""
    from shoulder.kinematics.scapulothoracic import CONTACTS, cross, jacobian_rows

    pm, pd = model.pin_model, data.pin_data
    a, b = rng.normal(size=(6, 3)), rng.normal(size=(6, 3))
    np.testing.assert_array_equal(cross(a, b), np.cross(a, b))
    for _ in range(5):
        q = random_configuration(model, rng)
        pin.computeJointJacobians(pm, pd, q)
        pin.updateFramePlacements(pm, pd)
        expected = []
        for c in CONTACTS:
            fid = model.frame_id(f"{c}_contact")
            J_p = pin.getFrameJacobian(pm, pd, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
            _, grad, _ = ellipsoid_radial_distance(pd.oMf[fid].translation, model.thorax.centre, model.thorax.radii)
            expected.append(grad @ J_p)
        np.testing.assert_allclose(jacobian_rows(model, data), expected, atol=1e-14)
        np.testing.assert_allclose(scapulothoracic_jacobian(model, data, q), expected, atol=1e-14)
