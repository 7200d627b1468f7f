"""The compiled cartilage pressure (shoulder/kernels/csrc/pressure.c) against the numpy reference of shoulder.analysis.pressure.

Both run the same algorithm: the elastic foundation of ``_evaluate``, and the force match of
``contact_pressure`` (the bracket at 90 % strain, the 1-D safeguarded Newton, then ``_newton``),
with the same constants and stopping rules. Only the order of the sums differs (numpy's BLAS
blocks them; the kernel sums node by node), so the two must agree to rounding: the same
outcome (carried, or the same error message), the same iteration count, the head position to
~1e-16 m. The tolerances below leave a margin of some 100× over what they measure.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import shoulder
from shoulder import loadsharing as ls
from shoulder.analysis import pressure as AP
from shoulder.joint import cartilage as P
from shoulder.errors import GeometryError, InfeasibleFrame
from shoulder.joint.glenoid import NATIVE, GlenoidCap, JointGeometry, stability
from shoulder.kernels import native

LAWS = list(P.LayerLaw)
R_HEAD = NATIVE.contact.head_radius_m
CLEARANCE = NATIVE.cap.sphere_radius_m - R_HEAD


@pytest.fixture(scope="module")
def mesh():
    return P.cap_mesh(NATIVE.cap)


@pytest.fixture(scope="module")
def odd_mesh():
    """35 nodes: a last pruning block of three nodes."""
    return P.cap_mesh(NATIVE.cap, rings=5, sectors=7)


@pytest.fixture(scope="module")
def tiny_mesh():
    """3 nodes: a single pruning block, shorter than a full one."""
    return P.cap_mesh(NATIVE.cap, rings=1, sectors=3)


@pytest.fixture(scope="module")
def clearance_solve(model):
    """The GH reactions of a clearance abduction (10 Hz) in the scapula's ISB frame, and the geometry of pressure_for_results."""
    motion = shoulder.abduction(model=model, duration_s=3.0, rate_hz=10.0)
    # The unbounded socket: its reactions leave the cap at the start of the abduction (the rim in the solve
    # would keep every frame on it), so both kinds of outcome are covered.
    results = ls.solve(model, motion, ls.GH.CLEARANCE, ls.Options(stability=False))
    contact = results.options.law
    c = NATIVE.cap
    cap = GlenoidCap.for_contact(contact, height_m=c.height_m, width_m=c.width_m, version_rad=c.version_rad, inclination_rad=c.inclination_rad)
    geometry = JointGeometry(name="native rim on the results' sphere", contact=contact, cap=cap)
    forces = np.asarray(results.gh_force_body_N, float) @ np.asarray(model.isb_frames["scapula"].rotation)
    return results, geometry, forces


def _positions(rng, n):
    """Head centres from no overlap through partial overlap to strains beyond the 0.9 cap, off-centre too."""
    depth = rng.uniform(-0.5, 1.6, n) * P.CartilageLayers().thickness_m  # overlap at the deepest point, m
    tilt = rng.normal(size=(n, 3)) * rng.uniform(0.0, 4e-3, (n, 1))
    return -(CLEARANCE + depth)[:, None] * NATIVE.cap.axis + tilt


def _forces_on_cap(cap, rng, n, *, low=1.5, high=3.8):
    """Forces of the glenoid on the humerus pointing into the cap, 10^low to 10^high N (log-uniform)."""
    out = []
    while len(out) < n:
        d = rng.normal(size=3)
        F = -d / np.linalg.norm(d) * 10 ** rng.uniform(low, high)
        if stability(cap, F).ratio[0] < 1.0:
            out.append(F)
    return np.array(out)


def _outcome(fn, mesh, layers, F, head_radius_m=R_HEAD, **kwargs):
    """(the Pressure, None) of a force match, or (None, the GeometryError's message)."""
    try:
        return fn(mesh, layers, head_radius_m=head_radius_m, force_N=F, **kwargs), None
    except GeometryError as err:
        return None, str(err)


def _kind(message):
    return "off cap" if "beyond the rim" in message else "strain" if "% strain" in message else "stalled" if "did not match" in message else message


def _assert_same_match(a, b, F):
    """A compiled and a reference Pressure of the same force match."""
    assert a.iterations == b.iterations
    np.testing.assert_allclose(a.displacement_m, b.displacement_m, rtol=0, atol=1e-14)  # measured ≤ 1e-16 m
    scale = b.peak_Pa
    np.testing.assert_allclose(a.pressure_Pa, b.pressure_Pa, rtol=0, atol=1e-11 * scale)
    assert np.array_equal(a.pressure_Pa > 0, b.pressure_Pa > 0)
    np.testing.assert_allclose(a.force_N, b.force_N, rtol=0, atol=1e-11 * np.linalg.norm(F))
    np.testing.assert_allclose(a.centroid_m, b.centroid_m, rtol=0, atol=1e-14)
    np.testing.assert_allclose(a.centroid_plane_m, b.centroid_plane_m, rtol=0, atol=1e-14)
    assert a.peak_Pa == pytest.approx(b.peak_Pa, rel=1e-11)
    assert a.area_m2 == pytest.approx(b.area_m2, rel=1e-12)
    assert a.approach_m == pytest.approx(b.approach_m, rel=0, abs=1e-14)
    assert a.edge_loaded == b.edge_loaded
    assert np.linalg.norm(a.force_N - F) <= 1e-5 * np.linalg.norm(F)


# ----------------------------------------------------------------------------- the foundation at one position


@pytest.mark.parametrize("law", LAWS)
def test_compiled_evaluate_agrees_with_the_reference(law, mesh, odd_mesh, tiny_mesh, rng):
    layers = P.CartilageLayers(law=law)
    seen = {"none": 0, "partial": 0, "capped": 0}
    for m in (mesh, odd_mesh, tiny_mesh):
        for H in _positions(rng, 150):
            p0, f0, J0 = P.foundation(m, layers, R_HEAD, H)
            p1, f1, J1 = P.foundation_compiled(m, layers, R_HEAD, H)
            assert np.array_equal(p0 > 0, p1 > 0)
            strain = (R_HEAD - np.linalg.norm(m.points_m - H, axis=1)) / layers.thickness_m
            seen["none" if not np.any(p0 > 0) else "capped" if strain.max() > 0.9 else "partial"] += 1
            if not np.any(p0 > 0):
                assert not np.any(p1) and not np.any(f1) and not np.any(J1)
                continue
            np.testing.assert_allclose(p1, p0, rtol=0, atol=1e-12 * p0.max())  # (the linear law: equal to the bit, here)
            np.testing.assert_allclose(f1, f0, rtol=0, atol=1e-12 * np.linalg.norm(f0))
            np.testing.assert_allclose(J1, J0, rtol=0, atol=1e-12 * np.abs(J0).max())
    assert min(seen.values()) >= 20, seen  # every regime is covered


@pytest.mark.parametrize("law", LAWS)
def test_compiled_jacobian_is_the_derivative_of_the_force(law, mesh):
    """Central differences of the compiled force, below the 0.9 strain cap (where p' is the derivative)."""
    layers = P.CartilageLayers(law=law)
    step = 1e-9
    for depth, tilt in ((0.05, (1e-3, 0.0, 0.0)), (0.3, (0.0, -2e-3, 5e-4)), (0.6, (-1e-3, 1e-3, 0.0))):
        H = -(CLEARANCE + depth * layers.thickness_m) * NATIVE.cap.axis + np.array(tilt)
        _, _, J = P.foundation_compiled(mesh, layers, R_HEAD, H)
        numeric = np.column_stack([
            (P.foundation_compiled(mesh, layers, R_HEAD, H + step * e)[1] - P.foundation_compiled(mesh, layers, R_HEAD, H - step * e)[1]) / (2 * step)
            for e in np.eye(3)
        ])  # fmt: skip
        np.testing.assert_allclose(J, numeric, rtol=0, atol=2e-5 * np.abs(J).max())


def test_wrappers_check_their_arguments(mesh):
    nodes = P._compiled(mesh).nodes
    with pytest.raises(ValueError, match=r"H must be \(3,\)"):
        native.pressure_evaluate(nodes, R_HEAD, 3.2e-3, 0, 21e6, 0.0, np.zeros(2))
    with pytest.raises(ValueError, match="law must be one of the codes"):
        native.pressure_evaluate(nodes, R_HEAD, 3.2e-3, 7, 21e6, 0.0, np.zeros(3))
    with pytest.raises(ValueError, match=r"F must be \(3,\)"):
        native.pressure_match(nodes, R_HEAD, 3.2e-3, 0, 21e6, 0.0, CLEARANCE, np.zeros(4), 1e-5, 60)
    with pytest.raises(ValueError, match=r"p must be \(1728,\)"):
        native.pressure_summary(nodes, np.zeros(5))
    with pytest.raises(ValueError, match=r"\(m, 3\)"):
        native.PressureMesh(mesh.points_m[:, :2], mesh.normals, mesh.areas_m2, mesh.outer)


def test_summary_is_the_reference_record(mesh, rng):
    layers = P.CartilageLayers()
    for H in _positions(rng, 30):
        p, force, _ = P.foundation(mesh, layers, R_HEAD, H)
        a = P._record_compiled(mesh, R_HEAD, H.copy(), p, force, 0)
        b = P._record(mesh, layers, R_HEAD, H, p, force, 0)
        assert a.peak_Pa == b.peak_Pa and a.edge_loaded == b.edge_loaded
        assert a.area_m2 == pytest.approx(b.area_m2, rel=1e-13, abs=0)
        np.testing.assert_allclose(a.centroid_m, b.centroid_m, rtol=0, atol=1e-15)
        np.testing.assert_allclose(a.centroid_plane_m, b.centroid_plane_m, rtol=0, atol=1e-15)
        assert a.approach_m == b.approach_m


# ----------------------------------------------------------------------------- the force match


@pytest.mark.parametrize("law", LAWS)
def test_compiled_match_agrees_on_every_frame_of_a_clearance_solve(law, clearance_solve):
    _, geometry, forces = clearance_solve
    mesh = P.cap_mesh(geometry.cap)
    layers = P.CartilageLayers(law=law)
    outcomes = set()
    for F in forces:
        a, err_a = _outcome(P.contact_pressure, mesh, layers, F, geometry.contact.head_radius_m)
        b, err_b = _outcome(P.reference_contact_pressure, mesh, layers, F, geometry.contact.head_radius_m)
        assert err_a == err_b  # the same message for the same case, or both None
        outcomes.add("carried" if b is not None else _kind(err_b))
        if b is not None:
            _assert_same_match(a, b, F)
    # The abduction has frames the cartilage carries and frames off the cap; forces the Newton iteration
    # cannot match ("stalled") are covered, for every law, by test_compiled_match_agrees_on_random_forces_on_the_cap.
    assert {"carried", "off cap"} <= outcomes


@pytest.mark.parametrize("law", LAWS)
def test_compiled_match_agrees_on_random_forces_on_the_cap(law, mesh, rng):
    """Forces of 30 N to 6 kN into the cap, and some just beyond what 90 % strain carries in their direction."""
    layers = P.CartilageLayers(law=law)
    beyond = []
    for F in _forces_on_cap(NATIVE.cap, rng, 6):
        u = -F / np.linalg.norm(F)
        top = np.linalg.norm(P.foundation(mesh, layers, R_HEAD, u * (CLEARANCE + 0.9 * layers.thickness_m))[1])
        beyond.append(-u * top * rng.uniform(1.0001, 3.0))
    outcomes = {"carried": 0, "strain": 0, "stalled": 0}
    for F in np.concatenate([_forces_on_cap(NATIVE.cap, rng, 60, high=3.8), beyond]):
        a, err_a = _outcome(P.contact_pressure, mesh, layers, F)
        b, err_b = _outcome(P.reference_contact_pressure, mesh, layers, F)
        assert err_a == err_b
        outcomes["carried" if b is not None else _kind(err_b)] += 1
        if b is not None:
            _assert_same_match(a, b, F)
    assert min(outcomes.values()) >= 2 and len(outcomes) == 3, outcomes


@pytest.mark.parametrize("law", LAWS)
def test_compiled_match_on_an_odd_mesh_and_other_tolerances(law, odd_mesh, rng):
    layers = P.CartilageLayers(law=law)
    for F in _forces_on_cap(NATIVE.cap, rng, 15, high=3.5):
        for tolerance, max_iterations in ((1e-5, 60), (1e-9, 12), (1e-3, 3)):
            a, err_a = _outcome(P.contact_pressure, odd_mesh, layers, F, tolerance=tolerance, max_iterations=max_iterations)
            b, err_b = _outcome(P.reference_contact_pressure, odd_mesh, layers, F, tolerance=tolerance, max_iterations=max_iterations)
            assert err_a == err_b
            if b is not None:
                assert a.iterations == b.iterations
                np.testing.assert_allclose(a.displacement_m, b.displacement_m, rtol=0, atol=1e-14)


def test_position_mode_and_zero_force_agree(mesh, rng):
    layers = P.CartilageLayers(law=P.LayerLaw.NEO_HOOKEAN)
    for H in _positions(rng, 10):
        a = P.contact_pressure(mesh, layers, head_radius_m=R_HEAD, displacement_m=H)
        b = P.reference_contact_pressure(mesh, layers, head_radius_m=R_HEAD, displacement_m=H)
        assert a.iterations == b.iterations == 0
        np.testing.assert_array_equal(a.displacement_m, b.displacement_m)
        np.testing.assert_allclose(a.pressure_Pa, b.pressure_Pa, rtol=0, atol=1e-12 * max(b.peak_Pa, 1.0))
        np.testing.assert_allclose(a.centroid_m, b.centroid_m, rtol=0, atol=1e-15)
    zero = P.contact_pressure(mesh, layers, head_radius_m=R_HEAD, force_N=np.zeros(3))
    assert zero.peak_Pa == 0 and zero.iterations == 0 and not zero.edge_loaded


def test_errors_before_the_match_are_unchanged(mesh):
    for fn in (P.contact_pressure, P.reference_contact_pressure):
        with pytest.raises(GeometryError, match="must be below the glenoid sphere"):
            fn(mesh, None, head_radius_m=NATIVE.cap.sphere_radius_m, force_N=[0, 0, 100.0])
        with pytest.raises(ValueError, match="exactly one"):
            fn(mesh, None, head_radius_m=R_HEAD)


# ----------------------------------------------------------------------------- the table


def _reference_rows(geometry, forces, layers, mesh, label, off_cap):
    """The per-frame loop _pressure_rows had before the compiled kernel: one stability and one contact_pressure per frame."""
    rows = {k: [] for k in P.pressure_rows(geometry, np.zeros((0, 3)), layers, mesh)}
    for k, F in enumerate(forces):
        magnitude = float(np.linalg.norm(F))
        ratio = float(stability(geometry.cap, F).ratio[0]) if magnitude > 0 else 0.0
        try:
            res = P.reference_contact_pressure(mesh, layers, head_radius_m=geometry.contact.head_radius_m, force_N=F)
        except GeometryError as err:
            if off_cap is P.OffCap.RAISE:
                raise InfeasibleFrame(f"{label(k)}: {err}") from None
            for key in rows:
                rows[key].append(np.nan)
            rows["force_N"][-1], rows["stability_ratio"][-1] = magnitude, ratio
            rows["on_cap"][-1], rows["carried"][-1], rows["edge_loaded"][-1] = bool(ratio <= 1.0), False, True
            continue
        values = (
            1e-6 * res.peak_Pa, 1e6 * res.area_m2, 1e3 * res.centroid_plane_m[0], 1e3 * res.centroid_plane_m[1],
            *(1e3 * res.centroid_m), 1e3 * res.approach_m if magnitude > 0 else 0.0, res.edge_loaded, magnitude,
            100.0 * float(np.linalg.norm(res.force_N - F)) / magnitude if magnitude > 0 else 0.0, ratio, True, True,
        )  # fmt: skip
        for key, value in zip(rows, values, strict=True):
            rows[key].append(value)
    return rows


def _assert_same_table(table, expected):
    for column in ("on_cap", "carried", "edge_loaded"):
        np.testing.assert_array_equal(table[column].to_numpy(), expected[column].to_numpy(), err_msg=column)
    # |F| and the stability ratio are computed for all frames at once in the table ((n, 3) @ (3, 3), norms of
    # rows) and one frame at a time in the reference: BLAS sums the three products in another order (or with
    # FMA) depending on the shape and the CPU, so they differ by a few ulp (measured 6.7e-16 relative in the
    # ratio, 1 ulp of tan θ / tan α through arctan2 and tan). 1e-14 is some 50 ulp: any real difference in
    # the geometry (a wrong frame, azimuth or rim angle) is many orders of magnitude larger.
    for column in ("force_N", "stability_ratio"):
        np.testing.assert_allclose(table[column].to_numpy(), expected[column].to_numpy(), rtol=1e-14, atol=0, err_msg=column)
    rest = [c for c in table.columns if c != "force_error_pct"]
    np.testing.assert_allclose(table[rest].to_numpy(float), expected[rest].to_numpy(float), rtol=1e-10, atol=1e-12)
    # the residual of the match, |Σ p A (−u) − F| / |F| ≈ 1e-8: the force sums agree to 1e-13 of |F|
    np.testing.assert_allclose(table["force_error_pct"], expected["force_error_pct"], rtol=0, atol=1e-9)


def test_pressure_for_results_is_the_reference_table(model, clearance_solve):
    results, geometry, forces = clearance_solve
    table = AP.pressure_for_results(model, results)
    mesh = P.cap_mesh(geometry.cap)
    label = lambda k: f"frame {k} (t = {results.t[k]:.4g} s)"  # noqa: E731
    expected = AP.pressure_table(_reference_rows(geometry, forces, None, mesh, label, P.OffCap.REPORT), index=table.index)
    assert list(table.columns) == list(expected.columns) and (table.dtypes == expected.dtypes).all()
    _assert_same_table(table, expected)
    assert 0 < table["carried"].sum() < len(table)
    with pytest.raises(InfeasibleFrame) as compiled:
        AP.pressure_for_results(model, results, off_cap=P.OffCap.RAISE)
    with pytest.raises(InfeasibleFrame) as reference:
        _reference_rows(geometry, forces, None, mesh, label, P.OffCap.RAISE)
    assert str(compiled.value) == str(reference.value)


def test_pressure_for_forces_with_irregular_forces_and_another_mesh():
    """Zero and non-finite forces, and a mesh of another cap than the geometry's, take the general path: as before."""
    other = P.cap_mesh(dataclasses.replace(NATIVE.cap, height_m=0.03), rings=12, sectors=36)
    forces = [[0, 0, 300.0], [0, 0, 0], [np.nan, 0, 100.0], [20.0, -40.0, 400.0], [300.0, 0, 50.0]]
    for mesh in (other, P.cap_mesh(NATIVE.cap, rings=12, sectors=36)):
        table = AP.pressure_table(P.pressure_rows(NATIVE, np.array(forces), None, mesh, off_cap=P.OffCap.REPORT))
        _assert_same_table(table, AP.pressure_table(_reference_rows(NATIVE, np.array(forces), None, mesh, lambda k: f"force {k}", P.OffCap.REPORT)))
        assert table["carried"].tolist() == [True, True, False, True, False] and table["peak_MPa"][1] == 0.0
        carried = AP.pressure_for_forces(NATIVE, forces[:2] + forces[3:4], mesh=mesh)
        _assert_same_table(carried, table.iloc[[0, 1, 3]].reset_index(drop=True))
        with pytest.raises(InfeasibleFrame, match=r"^force 2: force 0 is \[nan, 0.0, 100.0\] N: a contact point needs"):
            P.pressure_rows(NATIVE, np.array(forces), None, mesh)
