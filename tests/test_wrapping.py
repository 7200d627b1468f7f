"""Wrapping over a sphere, a cylinder and an ellipsoid: closed forms, invariances, continuity, optimality.

Each case runs on both implementations, the numpy reference and the compiled kernels.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from shoulder.kernels import native, wrapping
from shoulder.kernels.wrapping import wrap_cylinder, wrap_ellipsoid, wrap_sphere

IMPLEMENTATIONS = {"reference": wrapping, "compiled": native}


@pytest.fixture(params=sorted(IMPLEMENTATIONS), autouse=True)
def implementation(request, monkeypatch):
    """Every test here runs twice: on the numpy reference (shoulder.kernels.wrapping) and on the compiled kernels (shoulder.kernels.native)."""
    for name in ("wrap_sphere", "wrap_cylinder", "wrap_ellipsoid"):
        monkeypatch.setitem(globals(), name, getattr(IMPLEMENTATIONS[request.param], name))
    return request.param

THORAX = np.array([0.0944, 0.2079, 0.147])
"""DAS4's thoracic-wall ellipsoid in our axes (x anterior, y up, z lateral), m."""
EPS = np.finfo(float).eps
"""Two computations of one length (a norm of rows, BLAS's dot, the C kernel's sum) agree to a few EPS, not bit for bit."""


def _rot_z(phi):
    return Rotation.from_rotvec(np.array([0.0, 0.0, phi])).as_matrix()


def _polar(d, angle, z=0.0):
    return np.array([d * np.cos(angle), d * np.sin(angle), z])


def _fields(res):
    return (res.length, res.t1, res.t2, res.arc, res.wraps, res.inside)


def _assert_same(a, b, atol=1e-12):
    for x, y in zip(_fields(a), _fields(b), strict=True):
        np.testing.assert_allclose(x, y, atol=atol, rtol=0)


# ----------------------------------------------------------------------------- closed forms


@pytest.mark.parametrize("gap", [np.pi, 150 * np.pi / 180])
def test_cylinder_planar_closed_form(gap):
    r, d = 0.03, 0.08
    res = wrap_cylinder([_polar(d, 0.0)], [_polar(d, gap)], r)
    theta = gap - 2.0 * np.arccos(r / d)
    assert res.wraps[0] and not res.inside[0]
    np.testing.assert_allclose(res.arc, [r * theta], rtol=1e-13)
    np.testing.assert_allclose(res.length, [2.0 * np.sqrt(d**2 - r**2) + r * theta], rtol=1e-13)


def test_cylinder_helix_closed_form():
    r, d, gap, rise = 0.03, 0.08, 2.5, 0.07
    res = wrap_cylinder([_polar(d, 0.0, -0.02)], [_polar(d, gap, -0.02 + rise)], r)
    theta = gap - 2.0 * np.arccos(r / d)
    planar = 2.0 * np.sqrt(d**2 - r**2) + r * theta
    np.testing.assert_allclose(res.length, [np.hypot(planar, rise)], rtol=1e-13)
    np.testing.assert_allclose(res.arc, [np.hypot(r * theta, rise * r * theta / planar)], rtol=1e-13)
    # The unrolled path is one straight line: equal slope dz/ds on the three parts.
    t1, t2 = res.t1[0], res.t2[0]
    slope = rise / planar
    np.testing.assert_allclose(t1[2] - (-0.02), slope * np.sqrt(d**2 - r**2), rtol=1e-12)
    np.testing.assert_allclose(t2[2] - t1[2], slope * r * theta, rtol=1e-12)


@pytest.mark.parametrize("rise", [0.0, 0.05])
def test_cylinder_moment_arm_is_radius(rise):
    """Turning S about the axis by dφ lengthens a wrapped planar cord by r dφ."""
    r, h = 0.025, 1e-6
    p = _polar(0.09, 0.0, 0.0)
    s = _polar(0.07, 2.6, rise)
    rows = np.stack([_rot_z(x) @ s for x in (-h, h)])
    res = wrap_cylinder(np.stack([p, p]), rows, r)
    assert res.wraps.all()
    planar = (res.length**2 - rise**2) ** 0.5
    np.testing.assert_allclose((planar[1] - planar[0]) / (2 * h), r, rtol=1e-7)


def test_sphere_great_circle_symmetric():
    r, d, half = 0.04, 0.1, 1.2
    p, s = _polar(d, -half), _polar(d, half)
    res = wrap_sphere([p], [s], r)
    theta = 2 * half - 2 * np.arccos(r / d)
    np.testing.assert_allclose(res.length, [2 * np.sqrt(d**2 - r**2) + r * theta], rtol=1e-13)
    np.testing.assert_allclose(res.t1[0], r * _polar(1.0, -half + np.arccos(r / d)), atol=1e-15)
    np.testing.assert_allclose(res.t2[0], r * _polar(1.0, half - np.arccos(r / d)), atol=1e-15)


def test_sphere_equals_cylinder_in_a_plane_through_the_centre(rng):
    """P, S in a plane through the centre normal to z: the sphere and the cylinder are the same circle."""
    r = 0.03
    a = rng.uniform(0, 2 * np.pi, (50, 2))
    d = rng.uniform(0.031, 0.2, (50, 2))
    p = np.stack([_polar(x, y) for x, y in zip(d[:, 0], a[:, 0])])
    s = np.stack([_polar(x, y) for x, y in zip(d[:, 1], a[:, 1])])
    sph, cyl = wrap_sphere(p, s, r), wrap_cylinder(p, s, r)
    assert sph.wraps.any() and (~sph.wraps).any()
    _assert_same(sph, cyl, atol=1e-14)


def test_no_wrap_returns_straight_length():
    p, s = np.array([[0.1, 0.05, 0.0]]), np.array([[-0.1, 0.06, 0.01]])
    for res in (wrap_sphere(p, s, 0.04), wrap_cylinder(p, s, 0.04), wrap_ellipsoid(p, s, [0.04, 0.04, 0.04])):
        assert not res.wraps[0]
        # |S − P| two ways (a row norm here, BLAS's dot below): equal to a few ulp, not bit for bit.
        assert res.length[0] == pytest.approx(np.linalg.norm(s - p), rel=4 * EPS, abs=0)
        assert res.arc[0] == 0.0
        # T strictly between P and S, on the segment: u1 = u2 = (S − P)/|S − P|.
        u = (s - p)[0] / np.linalg.norm(s - p)
        for t in (res.t1[0], res.t2[0]):
            np.testing.assert_allclose((t - p[0]) / np.linalg.norm(t - p[0]), u, atol=1e-12)
            np.testing.assert_allclose((s[0] - t) / np.linalg.norm(s[0] - t), u, atol=1e-12)


# ----------------------------------------------------------------------------- invariance


def test_cylinder_invariant_under_rotation_about_axis(rng):
    n = 40
    p = rng.uniform(-0.15, 0.15, (n, 3))
    s = rng.uniform(-0.15, 0.15, (n, 3))
    ref = wrap_cylinder(p, s, 0.04)
    assert ref.wraps.sum() > 5
    for phi in rng.uniform(0, 2 * np.pi, 5):
        R = _rot_z(phi)
        res = wrap_cylinder(p @ R.T, s @ R.T, 0.04)
        np.testing.assert_allclose(res.length, ref.length, atol=1e-14)
        np.testing.assert_allclose(res.arc, ref.arc, atol=1e-14)
        np.testing.assert_allclose(res.t1, ref.t1 @ R.T, atol=1e-14)
        np.testing.assert_allclose(res.t2, ref.t2 @ R.T, atol=1e-14)


def test_sphere_invariant_under_rotation_about_centre(rng):
    n = 40
    p = rng.uniform(-0.15, 0.15, (n, 3))
    s = rng.uniform(-0.15, 0.15, (n, 3))
    ref = wrap_sphere(p, s, 0.05)
    assert ref.wraps.sum() > 5
    for R in Rotation.random(5, random_state=7).as_matrix():
        res = wrap_sphere(p @ R.T, s @ R.T, 0.05)
        np.testing.assert_allclose(res.length, ref.length, atol=1e-14)
        np.testing.assert_allclose(res.arc, ref.arc, atol=1e-14)
        np.testing.assert_allclose(res.t1[ref.wraps], (ref.t1 @ R.T)[ref.wraps], atol=1e-13)
        np.testing.assert_allclose(res.t2[ref.wraps], (ref.t2 @ R.T)[ref.wraps], atol=1e-13)


# ----------------------------------------------------------------------------- continuity


def _assert_c1(length, step):
    """Lipschitz 1 (a cord) and no kink: second differences are o(step)."""
    first = np.diff(length)
    assert np.max(np.abs(first)) <= 1.0001 * step
    assert np.max(np.abs(np.diff(first))) <= 0.02 * step


def _sweep(wrap, p, s0, s1, steps=1000, **kw):
    u = np.linspace(0.0, 1.0, steps + 1)[:, None]
    s = s0 + u * (s1 - s0)
    res = wrap(np.broadcast_to(p, s.shape), s, **kw)
    return res, np.linalg.norm(s1 - s0) / steps


@pytest.mark.parametrize("wrap", [wrap_sphere, wrap_cylinder])
def test_lift_off_is_c1(wrap):
    """S slides along y; the segment becomes tangent to the obstacle halfway."""
    r = 0.04
    p = np.array([0.1, 0.0, 0.01])
    x_s = -0.1
    res, step = _sweep(lambda a, b: wrap(a, b, r), p, np.array([x_s, 0.0, 0.02]), np.array([x_s, 0.1, 0.02]))
    assert res.wraps[0] and not res.wraps[-1]
    _assert_c1(res.length, step)


def test_ellipsoid_lift_off_is_c1():
    p = np.array([-0.11, 0.02, 0.06])
    res, step = _sweep(
        lambda a, b: wrap_ellipsoid(a, b, THORAX), p, np.array([0.05, 0.0, 0.16]), np.array([0.05, 0.0, 0.30]), steps=400
    )
    assert res.wraps[0] and not res.wraps[-1]
    _assert_c1(res.length, step)


def test_cylinder_side_lift_off_is_c1():
    """Side −x (DAS4's): the cord wraps round the −x side and lifts off it continuously."""
    r = 0.04
    p = np.array([-0.02, 0.12, 0.0])
    side = dict(side_axis=np.zeros(1001, int), side_sign=-np.ones(1001))
    res, step = _sweep(lambda a, b: wrap_cylinder(a, b, r, **side), p, np.array([0.2, -0.1, 0.03]), np.array([-0.25, -0.1, 0.03]))
    assert res.wraps[0] and not res.wraps[-1]
    assert np.all(res.t1[res.wraps, 0] < 0.0)  # every tangent point on the allowed side
    _assert_c1(res.length, step)
    free = wrap_cylinder(np.broadcast_to(p, (2, 3)), np.array([[0.2, -0.1, 0.03], [0.15, -0.1, 0.03]]), r)
    assert np.all(free.length < res.length[:2])  # without a side the cord took the shorter, +x, way


def test_cylinder_side_jumps_when_an_end_crosses_the_wall():
    """The wall of side −x is the ray from the cylinder along +x: S crossing it makes the cord go round."""
    r = 0.04
    p = np.array([[0.2, 0.1, 0.0]] * 2)
    s = np.array([[0.2, 1e-9, 0.0], [0.2, -1e-9, 0.0]])
    res = wrap_cylinder(p, s, r, side_axis=[0, 0], side_sign=[-1, -1])
    assert not res.wraps[0] and res.wraps[1]
    np.testing.assert_allclose(res.length[0], 0.1, rtol=1e-7)
    d = np.hypot(0.2, 0.1)
    around = np.sqrt(d**2 - r**2) + np.sqrt(0.2**2 - r**2) + r * (2 * np.pi - np.arctan2(0.1, 0.2) - np.arccos(r / d) - np.arccos(r / 0.2))
    np.testing.assert_allclose(res.length[1], around, rtol=1e-7)


def test_sphere_side_goes_round_the_chosen_side():
    r = 0.04
    p, s = np.array([[0.0, 0.1, 0.0]]), np.array([[0.0, -0.1, 0.0]])  # through the centre: plane by the side
    for sign in (1, -1):
        res = wrap_sphere(p, s, r, side_axis=[0], side_sign=[sign])
        assert res.wraps[0] and np.sign(res.t1[0, 0]) == sign and np.sign(res.t2[0, 0]) == sign
    # An unobstructed cord that crosses the wall (the ray along −x) wraps round +x.
    p, s = np.array([[-0.1, 0.05, 0.0]]), np.array([[-0.1, -0.05, 0.0]])
    assert not wrap_sphere(p, s, r).wraps[0]
    res = wrap_sphere(p, s, r, side_axis=[0], side_sign=[1])
    assert res.wraps[0] and res.length[0] > 0.2


# ----------------------------------------------------------------------------- optimality


def _ellipsoid_normal(x, radii):
    n = x / radii**2
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _serratus_like(rng, n):
    """Random P (posteromedial, off the wall) and S (anterolateral, near or on it) that wrap."""
    p_dir = np.column_stack([-rng.uniform(0.7, 1.0, n), rng.uniform(-0.4, 0.4, n), rng.uniform(0.1, 0.7, n)])
    s_dir = np.column_stack([rng.uniform(-0.1, 0.6, n), rng.uniform(-0.5, 0.3, n), rng.uniform(0.6, 1.0, n)])
    p_dir /= np.linalg.norm(p_dir, axis=1, keepdims=True)
    s_dir /= np.linalg.norm(s_dir, axis=1, keepdims=True)
    return THORAX * p_dir * rng.uniform(1.02, 1.3, (n, 1)), THORAX * s_dir * rng.uniform(1.0, 1.1, (n, 1))


def _surface_checks(res, p, s, normal, level):
    """T1, T2 on the surface; the straight parts tangent to it and outside it."""
    w = res.wraps
    np.testing.assert_allclose(level(res.t1[w]), 1.0, atol=1e-9)
    np.testing.assert_allclose(level(res.t2[w]), 1.0, atol=1e-9)
    u1 = res.t1[w] - p[w]
    u2 = s[w] - res.t2[w]
    u1 /= np.linalg.norm(u1, axis=1, keepdims=True)
    u2 /= np.linalg.norm(u2, axis=1, keepdims=True)
    np.testing.assert_allclose(np.einsum("ij,ij->i", u1, normal(res.t1[w])), 0.0, atol=1e-6)
    np.testing.assert_allclose(np.einsum("ij,ij->i", u2, normal(res.t2[w])), 0.0, atol=1e-6)
    f = np.linspace(0.0, 1.0, 101)[:, None, None]
    for a, b in ((p[w], res.t1[w]), (res.t2[w], s[w])):
        assert np.all(level(a + f * (b - a)) >= 1.0 - 1e-9)


def test_tangency_sphere_cylinder(rng):
    p = rng.uniform(-0.15, 0.15, (200, 3))
    s = rng.uniform(-0.15, 0.15, (200, 3))
    r = 0.04
    for wrap, keep in ((wrap_sphere, slice(None)), (wrap_cylinder, slice(0, 2))):
        res = wrap(p, s, r)
        sel = ~res.inside
        sub = type(res)(*(f[sel] for f in _fields(res)))

        def normal(x, keep=keep):
            n = np.zeros_like(x)
            n[..., keep] = x[..., keep]
            return n / np.linalg.norm(n, axis=-1, keepdims=True)

        _surface_checks(sub, p[sel], s[sel], normal, lambda x, keep=keep: np.linalg.norm(x[..., keep], axis=-1) / r)
        assert sub.wraps.sum() > 20


def test_tangency_ellipsoid_and_arc_on_surface(rng):
    p, s = _serratus_like(rng, 12)
    res = wrap_ellipsoid(p, s, THORAX)
    assert res.wraps.all() and not res.inside.any()
    level = lambda x: np.linalg.norm(x / THORAX, axis=-1)  # noqa: E731
    _surface_checks(res, p, s, lambda x: _ellipsoid_normal(x, THORAX), level)


def _reference_length(p, s, radii, m, t1, t2):
    """Shortest polyline P → x_0 … x_m → S with x_k on the ellipsoid (scipy L-BFGS-B).

    Vertices at equal steps of longitude λ on the unit sphere D⁻¹ makes of the ellipsoid,
    each with a free latitude β; the straight parts are constrained not to cut the
    ellipsoid (SLSQP). Started from the tangent points t1, t2 joined by a straight line
    in (λ, β).
    """
    pm, sm = p / radii, s / radii
    e1 = pm / np.linalg.norm(pm)
    e3 = np.cross(pm, sm)
    e3 /= np.linalg.norm(e3)
    e2 = np.cross(e3, e1)
    M = radii[:, None] * np.column_stack([e1, e2, e3])
    k = np.arange(m + 1) / m
    (l1, b1), (l2, b2) = ((np.arctan2(w[1], w[0]), np.arcsin(w[2])) for w in np.linalg.solve(M, np.column_stack([t1, t2])).T)

    def fun(z):
        lam = z[0] + k * (z[1] - z[0])
        beta = z[2:]
        cl, sl, cb, sb = np.cos(lam), np.sin(lam), np.cos(beta), np.sin(beta)
        x = np.column_stack([cb * cl, cb * sl, sb]) @ M.T
        x_l = np.column_stack([-cb * sl, cb * cl, 0 * cb]) @ M.T
        x_b = np.column_stack([-sb * cl, -sb * sl, cb]) @ M.T
        pts = np.vstack([p, x, s])
        d = np.diff(pts, axis=0)
        ln = np.linalg.norm(d, axis=1)
        u = d / ln[:, None]
        g_x = u[:-1] - u[1:]  # dL/dx_k
        g_l, g_b = np.sum(g_x * x_l, axis=1), np.sum(g_x * x_b, axis=1)
        return ln.sum(), np.concatenate([[np.sum(g_l * (1 - k)), np.sum(g_l * k)], g_b])

    z0 = np.concatenate([[l1, l2], b1 + k * (b2 - b1)])
    def ends(z):  # the straight parts may not cut the ellipsoid: (P − x_0)·∇ ≥ 0, (S − x_m)·∇ ≥ 0
        out = []
        for end, lam, beta in ((p, z[0], z[2]), (s, z[1], z[-1])):
            x = M @ np.array([np.cos(beta) * np.cos(lam), np.cos(beta) * np.sin(lam), np.sin(beta)])
            out.append((end - x) @ (x / radii**2))
        return np.array(out)

    out = minimize(fun, z0, jac=True, method="SLSQP", constraints=[dict(type="ineq", fun=ends)], options=dict(maxiter=2000, ftol=1e-15))
    assert out.success, out.message
    return out.fun


@pytest.mark.slow
def test_ellipsoid_against_dense_polyline(rng):
    p, s = _serratus_like(rng, 5)
    res = wrap_ellipsoid(p, s, THORAX)
    for i in range(len(p)):
        coarse, fine = (_reference_length(p[i], s[i], THORAX, m, res.t1[i], res.t2[i]) for m in (60, 120))
        reference = fine + (fine - coarse) / 3.0  # chords err by O(1/m²): Richardson
        assert abs(fine - coarse) < 1e-4
        assert abs(res.length[i] - reference) < 1e-6, (i, res.length[i], reference)  # the brief asks 1e-4


def test_ellipsoid_converges_in_nodes(rng):
    p, s = _serratus_like(rng, 12)
    dense = wrap_ellipsoid(p, s, THORAX, n_nodes=31)
    np.testing.assert_allclose(wrap_ellipsoid(p, s, THORAX).length, dense.length, atol=1e-6, rtol=0)


def test_ellipsoid_with_equal_radii_is_the_sphere(rng):
    p = rng.uniform(-0.15, 0.15, (60, 3))
    s = rng.uniform(-0.15, 0.15, (60, 3))
    sph = wrap_sphere(p, s, 0.05)
    ell = wrap_ellipsoid(p, s, [0.05, 0.05, 0.05])
    assert sph.wraps.sum() > 5
    np.testing.assert_array_equal(ell.wraps, sph.wraps)
    np.testing.assert_array_equal(ell.inside, sph.inside)
    np.testing.assert_allclose(ell.length, sph.length, atol=1e-9, rtol=0)
    np.testing.assert_allclose(ell.t1[sph.wraps], sph.t1[sph.wraps], atol=1e-8)
    np.testing.assert_allclose(ell.t2[sph.wraps], sph.t2[sph.wraps], atol=1e-8)


def test_ellipsoid_end_on_the_surface(rng):
    """An insertion on the ribs: S on the surface (or 1e-7 m inside) is not inside, and T2 = S."""
    p, s = _serratus_like(rng, 4)
    s = s / np.linalg.norm(s / THORAX, axis=1, keepdims=True)
    s[1] *= 1 - 1e-7 / np.linalg.norm(s[1])
    s[2] *= 1 - 1e-3 / np.linalg.norm(s[2])  # 1 mm inside: flagged
    res = wrap_ellipsoid(p, s, THORAX)
    np.testing.assert_array_equal(res.inside, [False, False, True, False])
    np.testing.assert_array_equal(res.wraps, [True, True, False, True])
    np.testing.assert_allclose(res.t2[res.wraps], s[res.wraps], atol=2e-7)
    assert np.all(np.isfinite(res.length))


# ----------------------------------------------------------------------------- vectorisation, degenerate rows


def test_batch_equals_rows_with_mixed_parameters(rng):
    n = 30
    p = rng.uniform(-0.15, 0.15, (n, 3))
    s = rng.uniform(-0.15, 0.15, (n, 3))
    r = rng.uniform(0.02, 0.06, n)
    axis = rng.integers(-1, 2, n)
    sign = rng.choice([-1.0, 1.0], n)
    radii = rng.uniform(0.03, 0.08, (n, 3))
    calls = [
        (wrap_sphere, lambda i: (r[i], dict(side_axis=axis[i], side_sign=sign[i])), (r, dict(side_axis=axis, side_sign=sign))),
        (wrap_cylinder, lambda i: (r[i], dict(side_axis=axis[i], side_sign=sign[i])), (r, dict(side_axis=axis, side_sign=sign))),
        (wrap_ellipsoid, lambda i: (radii[i], {}), (radii, {})),
    ]
    for wrap, row_args, batch_args in calls:
        batch = wrap(p, s, batch_args[0], **batch_args[1])
        assert batch.wraps.any()
        for i in range(n):
            ri, kw = row_args(i)
            one = wrap(p[i : i + 1], s[i : i + 1], ri, **kw)
            for x, y in zip(_fields(batch), _fields(one), strict=True):
                np.testing.assert_allclose(x[i : i + 1], y, atol=1e-10, rtol=0)


def test_degenerate_rows_are_finite_and_flagged():
    r = 0.05
    p = np.array([[0.0, 0.01, 0.0], [0.1, 0.1, 0.1], [0.1, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.0, 0.0]])
    s = np.array([[0.2, 0.0, 0.0], [0.1, 0.1, 0.1], [-0.1, 0.0, 0.0], [-0.2, 0.0, 0.0], [0.0, 0.0, 0.0]])
    inside = [True, False, False, False, True]
    for res, s_used in ((wrap_sphere(p, s, r), s), (wrap_ellipsoid(p, s, [r, r, r]), s), (wrap_cylinder(p, s + [0, 0, 0.1], r), s + [0, 0, 0.1])):
        for f in _fields(res):
            assert np.all(np.isfinite(f))
        np.testing.assert_array_equal(res.inside, inside)
        np.testing.assert_array_equal(res.wraps, [False, False, True, True, False])
        assert res.length[1] == pytest.approx(np.linalg.norm(s_used[1] - p[1]), rel=4 * EPS, abs=0)  # 0 for P == S
    collinear = wrap_sphere(p[2:4], s[2:4], r)
    np.testing.assert_allclose(collinear.length[0], 2 * np.sqrt(0.1**2 - r**2) + r * (np.pi - 2 * np.arccos(r / 0.1)))


def test_bad_arguments_raise():
    p, s = np.zeros((2, 3)) + 0.1, np.zeros((2, 3)) - 0.1
    with pytest.raises(ValueError, match="side_axis"):
        wrap_cylinder(p, s, 0.05, side_axis=[2, 0], side_sign=[1, 1])
    with pytest.raises(ValueError, match="side_sign"):
        wrap_sphere(p, s, 0.05, side_axis=[0, 0])
    with pytest.raises(ValueError, match="radius"):
        wrap_sphere(p, s, [0.05, -1.0])
    with pytest.raises(ValueError, match="shape"):
        wrap_sphere(p, s[:1], 0.05)


# ----------------------------------------------------------------------------- ellipsoid warm start


def _rot_x(h):
    return Rotation.from_rotvec(np.array([h, 0.0, 0.0])).as_matrix()


def _assert_agree(a, b, atol=1e-10):
    np.testing.assert_array_equal(a.wraps, b.wraps)
    np.testing.assert_array_equal(a.inside, b.inside)
    for x, y in ((a.length, b.length), (a.t1, b.t1), (a.t2, b.t2), (a.arc, b.arc)):
        np.testing.assert_allclose(x, y, atol=atol, rtol=0)


def test_closed_forms_carry_no_state():
    p, s = np.array([[0.1, 0.0, 0.0]]), np.array([[-0.1, 0.01, 0.0]])
    assert wrap_sphere(p, s, 0.05).state is None and wrap_cylinder(p, s, 0.05).state is None


@pytest.mark.parametrize("h", [0.0, 1e-5, 1e-3, 2e-2, 0.3])
def test_ellipsoid_warm_start_agrees_with_cold(rng, h):
    """From the previous pose's state (same pose, a finite-difference step, a frame step, a far pose)."""
    p, s = _serratus_like(rng, 12)
    before = wrap_ellipsoid(p, s, THORAX)
    s_new = s @ _rot_x(h).T
    cold = wrap_ellipsoid(p, s_new, THORAX)
    warm = wrap_ellipsoid(p, s_new, THORAX, initial=before.state)
    assert cold.wraps.any()
    _assert_agree(warm, cold)
    np.testing.assert_allclose(warm.state.z[warm.wraps], cold.state.z[cold.wraps], atol=1e-9, rtol=0)


def test_ellipsoid_warm_start_from_rows_that_did_not_wrap(rng):
    p, s = _serratus_like(rng, 6)
    straight = wrap_ellipsoid(p, p * 1.01, THORAX)  # short cords off the wall: no row wraps
    assert not straight.wraps.any() and np.isnan(straight.state.z).all()
    _assert_agree(wrap_ellipsoid(p, s, THORAX, initial=straight.state), wrap_ellipsoid(p, s, THORAX))
    with pytest.raises(ValueError, match="initial"):
        wrap_ellipsoid(p[:3], s[:3], THORAX, initial=straight.state)


def test_ellipsoid_warm_finite_differences_are_smooth(rng):
    """Central differences with a step of 1e-5 rad: warm and cold agree to the noise of 1e-13 m in length."""
    p, s = _serratus_like(rng, 6)
    h = 1e-5
    base = wrap_ellipsoid(p, s, THORAX)
    cold = [wrap_ellipsoid(p, s @ _rot_x(x).T, THORAX).length for x in (-h, h)]
    warm = [wrap_ellipsoid(p, s @ _rot_x(x).T, THORAX, initial=base.state).length for x in (-h, h)]
    for c, w in zip(cold, warm, strict=True):
        np.testing.assert_allclose(w, c, atol=1e-13, rtol=0)
    np.testing.assert_allclose((warm[1] - warm[0]) / (2 * h), (cold[1] - cold[0]) / (2 * h), atol=2e-8, rtol=0)


def test_ellipsoid_warm_sweep_through_lift_off():
    """Frame after frame with warm starts, out past lift-off and back: the cold results, straight rows exactly straight."""
    p = np.array([-0.11, 0.02, 0.06])
    u = np.linspace(0.0, 1.0, 201)[:, None]
    s = np.array([0.05, 0.0, 0.16]) + u * np.array([0.0, 0.0, 0.14])
    s = np.concatenate([s, s[::-1]])  # out and back: lifts off, then wraps again
    cold = wrap_ellipsoid(np.broadcast_to(p, s.shape), s, THORAX)
    assert cold.wraps[0] and not cold.wraps[200] and cold.wraps[-1]
    state, lengths = None, []
    for i in range(len(s)):
        res = wrap_ellipsoid(p[None], s[i : i + 1], THORAX, initial=state)
        state = res.state
        lengths.append(res.length[0])
        assert res.wraps[0] == cold.wraps[i]
        if res.wraps[0]:
            np.testing.assert_allclose(res.length, cold.length[i], atol=1e-10, rtol=0)
            np.testing.assert_allclose(res.t1[0], cold.t1[i], atol=1e-10)
            np.testing.assert_allclose(res.t2[0], cold.t2[i], atol=1e-10)
        else:  # the straight result, to rounding (one row here, the whole batch in `cold`: a few ulp at most)
            assert res.length[0] == pytest.approx(np.linalg.norm(s[i] - p), rel=4 * EPS, abs=0)
            assert res.length[0] == pytest.approx(cold.length[i], rel=4 * EPS, abs=0) and res.arc[0] == 0.0
            np.testing.assert_allclose(res.t1[0], cold.t1[i], rtol=4 * EPS, atol=4 * EPS * np.abs(cold.t1[i]).max())
            assert np.isnan(state.z).all()
    _assert_c1(np.array(lengths[:201]), 0.14 / 200)
    _assert_c1(np.array(lengths[201:]), 0.14 / 200)
