"""The compiled ellipsoid wrap (shoulder.kernels.native.wrap_ellipsoid) against the numpy reference.

Both run the same algorithm (docs/wrapping.md, "The ellipsoid"): the same wrap test and
straight rows, the same unknowns and objective, Newton with the same safeguards and the
same stopping rule. So they must agree to the Newton tolerance (1e-10 m) on every row,
and, before convergence, iterate by iterate.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from shoulder.kernels import native
from shoulder.kernels import wrapping as ref
from shoulder.kernels.wrapping import EllipsoidState

THORAX = np.array([0.0944, 0.2079, 0.147])
"""DAS4's thoracic wall (x anterior, y up, z lateral), m."""

ATOL = 1e-10


def _on_wall(lon, lat):
    """Points of the thorax ellipsoid at longitude lon (from +x toward +z) and latitude lat (toward +y)."""
    u = np.column_stack([np.cos(lat) * np.cos(lon), np.sin(lat), np.cos(lat) * np.sin(lon)])
    return THORAX * u


def _cords(rng, n):
    """Serratus-like cords: P behind the wall (the scapula's medial border, lifted off it), S in front
    laterally, on the ribs or just off them; the cord runs round the side of the thorax."""
    p = _on_wall(rng.uniform(2.0, 2.9, n), rng.uniform(-0.35, 0.35, n)) * rng.uniform(1.03, 1.3, (n, 1))
    s = _on_wall(rng.uniform(0.5, 1.3, n), rng.uniform(-0.45, 0.25, n)) * rng.uniform(1.0, 1.1, (n, 1))
    return p, s


def _rot_x(angle):
    return Rotation.from_rotvec([angle, 0.0, 0.0]).as_matrix()


def _assert_agree(a, b, atol=ATOL, state=True):
    """Same flags; lengths, tangent points and arcs to atol; straight rows equal to rounding; NaN state where straight."""
    np.testing.assert_array_equal(a.wraps, b.wraps)
    np.testing.assert_array_equal(a.inside, b.inside)
    for x, y in ((a.length, b.length), (a.t1, b.t1), (a.t2, b.t2), (a.arc, b.arc)):
        np.testing.assert_allclose(x, y, atol=atol, rtol=0)
    st = ~a.wraps
    for x, y in ((a.length, b.length), (a.t1, b.t1), (a.t2, b.t2)):
        np.testing.assert_allclose(x[st], y[st], atol=1e-15, rtol=0)
    assert np.all(a.arc[st] == 0.0) and np.all(b.arc[st] == 0.0)
    if not state:
        return
    for sa, sb in ((a.state.z, b.state.z), (a.state.hinv, b.state.hinv)):
        np.testing.assert_array_equal(np.isnan(sa), np.isnan(sb))
        assert np.all(np.isnan(sa[st])) and np.all(np.isfinite(sa[a.wraps]))


def _raw_call(p, s, radii, *, tol=1e-10, max_iter=40, n_nodes=9):
    """The C function itself (to read its return value: rows that hit max_iter)."""
    n = len(p)
    p, s = np.ascontiguousarray(p, float), np.ascontiguousarray(s, float)
    a = np.ascontiguousarray(np.broadcast_to(radii, (n, 3)), float)
    z = np.full((n, n_nodes), np.nan)
    hinv = np.full((n, n_nodes, n_nodes), np.nan)
    out = [np.empty(n), np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.empty(n, np.uint8), np.empty(n, np.uint8)]
    ptr = native._ptr
    failed = native.library().sh_wrap_ellipsoid(
        n, ptr(p), ptr(s), ptr(a), tol, ref.SURFACE_TOL, n_nodes, max_iter, ptr(z), ptr(hinv), *map(ptr, out)
    )
    return failed, out[0], out[4].astype(bool)


# ----------------------------------------------------------------------------- cold: the reference's results


@pytest.mark.parametrize("radii_kind", ["thorax", "per_row"])
def test_random_rows_agree_with_reference(rng, radii_kind):
    n = 600
    p = rng.uniform(-0.3, 0.3, (n, 3))
    s = rng.uniform(-0.3, 0.3, (n, 3))
    radii = THORAX if radii_kind == "thorax" else rng.uniform(0.04, 0.2, (n, 3))
    nat = native.wrap_ellipsoid(p, s, radii)
    _assert_agree(nat, ref.wrap_ellipsoid(p, s, radii))
    counts = nat.wraps.sum(), (~nat.wraps & ~nat.inside).sum(), nat.inside.sum()
    assert counts[0] > 100 and counts[1] > 50 and counts[2] > 20, counts  # wrapping, straight, inside


@pytest.mark.parametrize("n_nodes", [3, 5, 9, 16, 32])
def test_thorax_cords_agree_with_reference(rng, n_nodes):
    p, s = _cords(rng, 60)
    nat = native.wrap_ellipsoid(p, s, THORAX, n_nodes=n_nodes)
    cold = ref.wrap_ellipsoid(p, s, THORAX, n_nodes=n_nodes)
    assert nat.wraps.sum() >= 54
    _assert_agree(nat, cold)
    w = nat.wraps
    np.testing.assert_allclose(nat.state.z[w], cold.state.z[w], atol=1e-8, rtol=0)
    # The tangent points are on the surface and the straight parts tangent to it.
    for t, end in ((nat.t1[w], p[w]), (nat.t2[w], s[w])):
        np.testing.assert_allclose(np.linalg.norm(t / THORAX, axis=1), 1.0, atol=1e-12)
        normal = t / THORAX**2
        u = (end - t) / np.linalg.norm(end - t, axis=1, keepdims=True)
        np.testing.assert_allclose(np.einsum("ij,ij->i", u, normal / np.linalg.norm(normal, axis=1, keepdims=True)), 0.0, atol=1e-9)


@pytest.mark.parametrize("max_iter", [0, 1, 2, 3])
def test_iterates_match_the_reference_before_convergence(rng, max_iter):
    """Stopped early, both return the same iterate: the plane section (0), then the same Newton steps."""
    p, s = _cords(rng, 20)
    nat = native.wrap_ellipsoid(p, s, THORAX, max_iter=max_iter)
    rf = ref.wrap_ellipsoid(p, s, THORAX, max_iter=max_iter)
    _assert_agree(nat, rf, atol=1e-12, state=max_iter > 0)
    np.testing.assert_allclose(nat.state.z[nat.wraps], rf.state.z[rf.wraps], atol=1e-11, rtol=0)
    if max_iter == 0:  # no Newton step, no Hessian: z is the cold start and there is no iteration matrix
        assert np.all(nat.state.z[nat.wraps] == 0.0) and np.isnan(nat.state.hinv).all()


def test_return_value_counts_rows_that_hit_max_iter(rng):
    p, s = _cords(rng, 10)
    p = np.vstack([p, [[0.3, 0.0, 0.0]]])  # and a straight row, never counted
    s = np.vstack([s, [[0.3, 0.1, 0.0]]])
    failed, length, wraps = _raw_call(p, s, THORAX)
    assert failed == 0 and wraps.sum() == 10 and not wraps[-1]
    np.testing.assert_allclose(length, native.wrap_ellipsoid(p, s, THORAX).length, atol=0, rtol=0)
    assert _raw_call(p, s, THORAX, max_iter=1)[0] == 10  # the cold start needs several steps
    assert _raw_call(p, s, THORAX, tol=0.0)[0] == 10  # a step is never below 0


def test_batch_equals_single_rows_exactly(rng):
    """Rows are independent (each with its own radii and tolerance tol / max(radii of the row))."""
    n = 40
    p = rng.uniform(-0.2, 0.2, (n, 3))
    s = rng.uniform(-0.2, 0.2, (n, 3))
    radii = rng.uniform(0.04, 0.12, (n, 3))
    batch = native.wrap_ellipsoid(p, s, radii)
    assert batch.wraps.sum() > 5
    for i in range(n):
        one = native.wrap_ellipsoid(p[i], s[i], radii[i])
        for x, y in ((batch.length, one.length), (batch.t1, one.t1), (batch.t2, one.t2), (batch.arc, one.arc)):
            np.testing.assert_array_equal(x[i : i + 1], y)
        np.testing.assert_array_equal(batch.state.z[i : i + 1], one.state.z)
        np.testing.assert_array_equal(batch.state.hinv[i : i + 1], one.state.hinv)


def test_concurrent_calls_give_the_serial_results(rng):
    """No shared mutable state: calls from several threads at once (cffi releases the GIL during a call) change nothing."""
    p, s = _cords(rng, 64)
    chunks = [slice(i, i + 8) for i in range(0, 64, 8)]
    serial = [native.wrap_ellipsoid(p[c], s[c], THORAX) for c in chunks]
    with ThreadPoolExecutor(max_workers=4) as pool:
        for _ in range(5):
            parallel = list(pool.map(lambda c: native.wrap_ellipsoid(p[c], s[c], THORAX), chunks))
            for a, b in zip(serial, parallel, strict=True):
                np.testing.assert_array_equal(a.length, b.length)
                np.testing.assert_array_equal(a.t1, b.t1)
                np.testing.assert_array_equal(a.state.hinv, b.state.hinv)


# ----------------------------------------------------------------------------- special rows


def test_ends_on_the_surface(rng):
    """Insertions on the ribs: ends on the surface, or within surface_tol inside it, are on it (T = the end)."""
    p, s = _cords(rng, 6)
    s = s / np.linalg.norm(s / THORAX, axis=1, keepdims=True)  # S on the surface
    s[1] *= 1.0 - 5e-7 / np.linalg.norm(s[1])  # 0.5 µm inside: still on it
    s[2] *= 1.0 + 5e-7 / np.linalg.norm(s[2])  # 0.5 µm outside: on it
    s[3] *= 1.0 - 1e-3 / np.linalg.norm(s[3])  # 1 mm inside: flagged
    p[4] = p[4] / np.linalg.norm(p[4] / THORAX)  # both ends on the surface
    s[5] *= 1.0 + 1e-5 / np.linalg.norm(s[5])  # 10 µm outside: off it (a short tangent part)
    nat = native.wrap_ellipsoid(p, s, THORAX)
    _assert_agree(nat, ref.wrap_ellipsoid(p, s, THORAX))
    np.testing.assert_array_equal(nat.inside, [False, False, False, True, False, False])
    np.testing.assert_array_equal(nat.wraps, [True, True, True, False, True, True])
    on = [0, 1, 2, 4]
    np.testing.assert_allclose(nat.t2[on], s[on], atol=1e-6)
    np.testing.assert_allclose(nat.t1[4], p[4], atol=1e-6)
    assert np.all(nat.state.z[on, 1] == 0.0) and nat.state.z[4, 0] == 0.0  # the frozen angle ν (μ)
    assert 0.0 < np.linalg.norm(s[5] - nat.t2[5]) < 0.01
    # A warm start from the state off the surface (ν free) lands on the cold result with ν = 0.
    lifted = s * 1.02
    warm = native.wrap_ellipsoid(p, s, THORAX, initial=native.wrap_ellipsoid(p, lifted, THORAX).state)
    _assert_agree(warm, nat)


def test_inside_rows_are_straight():
    p = np.array([[0.0, 0.0, 0.0], [0.05, 0.1, 0.0], [-0.2, 0.0, 0.1], [0.02, 0.0, 0.0], [0.2, 0.0, 0.0]])
    s = np.array([[0.2, 0.1, 0.0], [-0.2, 0.0, 0.1], [0.0, 0.1, 0.05], [0.03, 0.01, 0.0], [-0.3, 0.0, 0.0]])
    nat = native.wrap_ellipsoid(p, s, THORAX)
    _assert_agree(nat, ref.wrap_ellipsoid(p, s, THORAX))
    np.testing.assert_array_equal(nat.inside, [True, True, True, True, False])
    np.testing.assert_array_equal(nat.wraps, [False, False, False, False, True])
    np.testing.assert_allclose(nat.length[:4], np.linalg.norm(s - p, axis=1)[:4], rtol=1e-15)
    for f in (nat.length, nat.t1, nat.t2, nat.arc):
        assert np.all(np.isfinite(f))


def test_straight_rows_take_the_nearest_point_in_the_mapped_metric():
    p = np.array([[0.2, 0.25, 0.0], [0.3, 0.0, 0.0], [0.1, 0.1, 0.1]])
    s = np.array([[-0.2, 0.25, 0.05], [0.4, 0.0, 0.0], [0.1, 0.1, 0.1]])  # passes above; away from it; P == S
    nat = native.wrap_ellipsoid(p, s, THORAX)
    assert not nat.wraps.any() and not nat.inside.any()
    pm, sm = p / THORAX, s / THORAX
    d = sm - pm
    t = np.clip(-np.einsum("ij,ij->i", pm, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), ref.T_CLAMP, 1 - ref.T_CLAMP)
    np.testing.assert_allclose(nat.t1, p + t[:, None] * (s - p), atol=1e-16)
    np.testing.assert_array_equal(nat.t1, nat.t2)
    assert 0.0 < t[0] < 1.0 and t[1] == ref.T_CLAMP
    np.testing.assert_allclose(nat.length, [np.hypot(0.4, 0.05), 0.1, 0.0], atol=1e-16)


def test_collinear_with_the_centre():
    """P, the centre and S on a line: the start plane holds the coordinate axis least aligned with P."""
    p = np.array([[0.15, 0.05, 0.0], [0.0, 0.25, -0.1], [0.12, 0.0, 0.0], [0.15, 0.05, 0.0]])
    s = np.array([-2.0, -0.75, -1.0, 2.0])[:, None] * p  # the last on P's side: straight
    nat = native.wrap_ellipsoid(p, s, THORAX)
    _assert_agree(nat, ref.wrap_ellipsoid(p, s, THORAX))
    np.testing.assert_array_equal(nat.wraps, [True, True, True, False])
    # Equal radii: a great half-circle's worth of wrap, as the sphere's closed form.
    r = 0.05
    sph = native.wrap_ellipsoid(p, s, [r, r, r])
    closed = ref.wrap_sphere(p, s, r)
    np.testing.assert_array_equal(sph.wraps, closed.wraps)
    np.testing.assert_allclose(sph.length, closed.length, atol=1e-12, rtol=0)
    dp, ds = np.linalg.norm(p[0]), np.linalg.norm(s[0])
    expected = np.sqrt(dp**2 - r**2) + np.sqrt(ds**2 - r**2) + r * (np.pi - np.arccos(r / dp) - np.arccos(r / ds))
    np.testing.assert_allclose(sph.length[0], expected, rtol=1e-14)


def test_equal_radii_give_the_sphere(rng):
    """With equal radii the geodesic is a great circle, exactly in the discrete family (β ≡ 0)."""
    p = rng.uniform(-0.15, 0.15, (300, 3))
    s = rng.uniform(-0.15, 0.15, (300, 3))
    nat = native.wrap_ellipsoid(p, s, [0.05, 0.05, 0.05])
    sph = ref.wrap_sphere(p, s, 0.05)
    assert sph.wraps.sum() > 40
    np.testing.assert_array_equal(nat.wraps, sph.wraps)
    np.testing.assert_array_equal(nat.inside, sph.inside)
    np.testing.assert_allclose(nat.length, sph.length, atol=1e-12, rtol=0)
    np.testing.assert_allclose(nat.arc, sph.arc, atol=1e-12, rtol=0)
    w = sph.wraps
    np.testing.assert_allclose(nat.t1[w], sph.t1[w], atol=1e-11)
    np.testing.assert_allclose(nat.t2[w], sph.t2[w], atol=1e-11)


# ----------------------------------------------------------------------------- warm starts


@pytest.mark.parametrize("h", [0.0, 1e-5, 1e-3, 1e-2, 0.05, 0.3])
def test_warm_start_agrees_with_cold(rng, h):
    """From the state of a nearby pose (S turned by h about x): the cold result; the reference's warm one."""
    p, s = _cords(rng, 30)
    before = native.wrap_ellipsoid(p, s, THORAX)
    s_new = s @ _rot_x(h).T
    warm = native.wrap_ellipsoid(p, s_new, THORAX, initial=before.state)
    cold_ref = ref.wrap_ellipsoid(p, s_new, THORAX)
    assert warm.wraps.sum() >= 10
    _assert_agree(warm, cold_ref)
    _assert_agree(warm, native.wrap_ellipsoid(p, s_new, THORAX))
    _assert_agree(warm, ref.wrap_ellipsoid(p, s_new, THORAX, initial=before.state))
    w = warm.wraps & before.wraps
    np.testing.assert_allclose(warm.state.z[w], cold_ref.state.z[w], atol=1e-9, rtol=0)
    hinv = warm.state.hinv[warm.wraps]
    np.testing.assert_allclose(hinv, np.swapaxes(hinv, 1, 2), atol=1e-9 * np.abs(hinv).max())
    if h == 0.0:  # the same pose: the state comes back unchanged (the first step is below the tolerance)
        np.testing.assert_array_equal(warm.state.z, before.state.z)
        np.testing.assert_array_equal(warm.state.hinv, before.state.hinv)


def test_states_are_interchangeable_with_the_reference(rng):
    p, s = _cords(rng, 12)
    s_new = s @ _rot_x(3e-3).T
    from_ref = native.wrap_ellipsoid(p, s_new, THORAX, initial=ref.wrap_ellipsoid(p, s, THORAX).state)
    from_nat = ref.wrap_ellipsoid(p, s_new, THORAX, initial=native.wrap_ellipsoid(p, s, THORAX).state)
    _assert_agree(from_ref, from_nat)


def test_warm_start_from_rows_that_did_not_wrap(rng):
    p, s = _cords(rng, 8)
    straight = native.wrap_ellipsoid(p, p * 1.01, THORAX)  # short cords off the wall
    assert not straight.wraps.any() and np.isnan(straight.state.z).all() and np.isnan(straight.state.hinv).all()
    warm = native.wrap_ellipsoid(p, s, THORAX, initial=straight.state)
    cold = native.wrap_ellipsoid(p, s, THORAX)
    for x, y in ((warm.length, cold.length), (warm.t1, cold.t1), (warm.state.z, cold.state.z), (warm.state.hinv, cold.state.hinv)):
        np.testing.assert_array_equal(x, y)  # the cold start, exactly
    # A state with one NaN entry is no warm start either.
    partial = EllipsoidState(cold.state.z.copy(), cold.state.hinv.copy())
    partial.hinv[:, 3, 4] = np.nan
    again = native.wrap_ellipsoid(p, s @ _rot_x(0.02).T, THORAX, initial=partial)
    np.testing.assert_array_equal(again.length, native.wrap_ellipsoid(p, s @ _rot_x(0.02).T, THORAX).length)


def test_warm_sweep_through_lift_off():
    """Frame by frame with warm starts, out past lift-off and back: the cold results, a C¹ length."""
    p = np.array([-0.11, 0.02, 0.06])
    u = np.linspace(0.0, 1.0, 281)[:, None]
    s = np.array([0.05, 0.0, 0.16]) + u * np.array([0.0, 0.0, 0.14])
    s = np.concatenate([s, s[::-1]])
    cold = ref.wrap_ellipsoid(np.broadcast_to(p, s.shape), s, THORAX)
    assert cold.wraps[0] and not cold.wraps[280] and cold.wraps[-1]
    state, lengths = None, []
    for i in range(len(s)):
        res = native.wrap_ellipsoid(p[None], s[i : i + 1], THORAX, initial=state)
        state = res.state
        lengths.append(res.length[0])
        assert res.wraps[0] == cold.wraps[i]
        np.testing.assert_allclose(res.length[0], cold.length[i], atol=ATOL, rtol=0)
        np.testing.assert_allclose(res.t1[0], cold.t1[i], atol=ATOL, rtol=0)
        np.testing.assert_allclose(res.t2[0], cold.t2[i], atol=ATOL, rtol=0)
        if not res.wraps[0]:  # the straight length: the kernel's sum of squares and this one, to a few ulp
            d = (s[i] - p).tolist()
            assert res.length[0] == pytest.approx(math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), rel=4 * np.finfo(float).eps, abs=0)
            assert res.arc[0] == 0.0
            assert np.isnan(state.z).all() and np.isnan(state.hinv).all()
    step = 0.14 / 280
    for half in (np.array(lengths[:281]), np.array(lengths[281:])):
        first = np.diff(half)
        assert np.max(np.abs(first)) <= 1.0001 * step  # a cord: Lipschitz 1
        assert np.max(np.abs(np.diff(first))) <= 0.02 * step  # no kink at lift-off


def test_warm_finite_differences_are_smooth(rng):
    """Finite differences of the length under warm starts: no solver noise beyond ~1e-13 m."""
    p, s = _cords(rng, 8)
    base = native.wrap_ellipsoid(p, s, THORAX)
    h = 1e-5
    warm = [native.wrap_ellipsoid(p, s @ _rot_x(x).T, THORAX, initial=base.state).length for x in (-h, h)]
    cold = [ref.wrap_ellipsoid(p, s @ _rot_x(x).T, THORAX).length for x in (-h, h)]
    for w_, c_ in zip(warm, cold, strict=True):
        np.testing.assert_allclose(w_, c_, atol=1e-13, rtol=0)
    np.testing.assert_allclose((warm[1] - warm[0]) / (2 * h), (cold[1] - cold[0]) / (2 * h), atol=2e-8, rtol=0)
    # Along a path of small frame steps, each warm from the previous: the second differences
    # (≈ L'' (5e-5 rad)², about 5e-10 m) are those of the cold reference, and smooth.
    angles = np.linspace(0.0, 2e-3, 41)
    state, lengths = base.state, []
    for x in angles:
        res = native.wrap_ellipsoid(p, s @ _rot_x(x).T, THORAX, initial=state)
        state = res.state
        lengths.append(res.length)
    second = np.diff(np.array(lengths), 2, axis=0)
    second_ref = np.diff(np.array([ref.wrap_ellipsoid(p, s @ _rot_x(x).T, THORAX).length for x in angles]), 2, axis=0)
    assert np.abs(second).max() > 1e-10
    np.testing.assert_allclose(second, second_ref, atol=1e-14, rtol=0)
    assert np.all(np.abs(np.diff(second, axis=0)) < 1e-13)  # third differences: L''' h³ ≈ 3e-14


# ----------------------------------------------------------------------------- arguments


def test_bad_arguments_raise(rng):
    p, s = _cords(rng, 2)
    with pytest.raises(ValueError, match="n_nodes"):
        native.wrap_ellipsoid(p, s, THORAX, n_nodes=2)
    with pytest.raises(ValueError, match="n_nodes"):
        native.wrap_ellipsoid(p, s, THORAX, n_nodes=33)
    state = native.wrap_ellipsoid(p, s, THORAX).state
    with pytest.raises(ValueError, match="initial"):
        native.wrap_ellipsoid(p[:1], s[:1], THORAX, initial=state)
    with pytest.raises(ValueError, match="initial"):
        native.wrap_ellipsoid(p, s, THORAX, n_nodes=11, initial=state)
    with pytest.raises(ValueError, match="radii"):
        native.wrap_ellipsoid(p, s, [0.1, -0.2, 0.1])
    with pytest.raises(ValueError, match="radii"):
        native.wrap_ellipsoid(p, s, [0.1, 0.2])
    with pytest.raises(ValueError, match="radii"):
        native.wrap_ellipsoid(p, s, [0.1, np.nan, 0.1])
    with pytest.raises(ValueError, match="shape"):
        native.wrap_ellipsoid(p, s[:1], THORAX)
    with pytest.raises(ValueError, match="shape"):
        native.wrap_ellipsoid(p[:, :2], s[:, :2], THORAX)
