"""Elastic-foundation pressure on the glenoid: the integral, symmetry, mesh convergence, the laws."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from shoulder.joint.cartilage import (
    CartilageLayers,
    LayerLaw,
    cap_mesh,
    contact_pressure,
)
from shoulder.analysis.stability import cartilage_stability_limit
from shoulder.analysis.pressure import pressure_for_forces
from shoulder.errors import GeometryError
from shoulder.joint.glenoid import NATIVE, GlenoidCap
from shoulder.analysis.stability import stability_test

R_HEAD = NATIVE.contact.head_radius_m


def test_mesh_area_converges_to_the_cap_area():
    cap = GlenoidCap()
    # The cap's area by a fine 1-D quadrature in φ of ∫ R² (1 − cos α(φ)) dφ.
    phi = np.linspace(0, 2 * np.pi, 200001)
    exact = np.trapezoid(cap.sphere_radius_m**2 * (1 - np.cos(cap.rim_angle(phi))), phi)
    errors = [abs(cap_mesh(cap, rings=r, sectors=3 * r).areas_m2.sum() - exact) / exact for r in (8, 16, 32)]
    assert errors[-1] < 1e-3
    assert errors[1] < errors[0] / 3 and errors[2] < errors[1] / 3


def test_mesh_points_lie_on_the_sphere_inside_the_rim():
    cap = NATIVE.cap
    m = cap_mesh(cap, rings=8, sectors=24)
    np.testing.assert_allclose(np.linalg.norm(m.points_m, axis=1), cap.sphere_radius_m, rtol=1e-14)
    assert np.all(cap.contains(m.points_m))


@pytest.mark.parametrize("law", list(LayerLaw))
def test_integrated_pressure_equals_the_force_and_centred_load_is_on_the_axis(law):
    layers = CartilageLayers(law=law)
    mesh = cap_mesh(NATIVE.cap, rings=24, sectors=72)
    F = 600.0 * NATIVE.cap.axis
    p = contact_pressure(mesh, layers, head_radius_m=R_HEAD, force_N=F)
    integral = -(p.pressure_Pa * mesh.areas_m2) @ mesh.normals
    assert np.linalg.norm(integral - F) / 600.0 < 5e-3  # the 0.5 %; the solve holds 1e-5
    np.testing.assert_allclose(p.centroid_plane_m, 0.0, atol=1e-9)
    assert p.peak_Pa > 0 and p.area_m2 > 0


def test_off_centre_force_is_matched_and_centroid_moves_toward_the_load():
    mesh = cap_mesh(NATIVE.cap, rings=24, sectors=72)
    st = stability_test(500.0, 150.0, (0.0, -1.0, 0.0), cartilage=False)  # push the head inferiorly
    p = contact_pressure(mesh, None, head_radius_m=R_HEAD, force_N=-st.resultant_N)
    assert np.linalg.norm(p.force_N + st.resultant_N) < 1e-4 * np.linalg.norm(st.resultant_N)
    assert p.centroid_plane_m[1] < -1e-3  # inferior
    assert abs(p.centroid_plane_m[0]) < 2e-4


def test_position_mode_gives_the_overlap_law_at_the_deepest_point():
    layers = CartilageLayers()
    mesh = cap_mesh(NATIVE.cap, rings=24, sectors=72)
    d = -(NATIVE.contact.clearance_m + 0.3e-3) * NATIVE.cap.axis
    p = contact_pressure(mesh, layers, head_radius_m=R_HEAD, displacement_m=d)
    assert p.approach_m == pytest.approx(0.3e-3, rel=1e-12)
    # the peak is near M δ/h at the deepest point (the central element is slightly off it)
    assert p.peak_Pa == pytest.approx(layers.confined_modulus_Pa * 0.3e-3 / layers.thickness_m, rel=2e-3)
    none = contact_pressure(mesh, layers, head_radius_m=R_HEAD, displacement_m=np.zeros(3))
    assert none.peak_Pa == 0 and none.area_m2 == 0


def test_mesh_refinement_converges():
    F = 873.0 * NATIVE.cap.axis
    peaks, areas = [], []
    for r in (8, 16, 32, 64):
        p = contact_pressure(cap_mesh(NATIVE.cap, rings=r, sectors=3 * r), None, head_radius_m=R_HEAD, force_N=F)
        peaks.append(p.peak_Pa)
        areas.append(p.area_m2)
    assert abs(peaks[-1] - peaks[-2]) / peaks[-1] < 2e-3
    assert abs(peaks[-1] - peaks[-2]) < abs(peaks[-2] - peaks[-3])
    assert abs(areas[-1] - areas[-2]) / areas[-1] < 1e-2


def test_layer_laws_small_strain_and_derivative():
    base = CartilageLayers()
    assert base.confined_modulus_Pa == pytest.approx(10e6 * 0.6 / (1.4 * 0.2))
    assert base.c10_Pa == pytest.approx(base.youngs_modulus_Pa / (4 * (1 + base.poisson_ratio)), rel=3e-3)  # paper 001 eq. 2.3 (rounded to 1.79)
    e = np.array([1e-7])
    for law, modulus in ((LayerLaw.LINEAR, base.confined_modulus_Pa), (LayerLaw.NEO_HOOKEAN, 6 * base.c10_Pa), (LayerLaw.EXPONENTIAL, 2 * base.alpha_Pa * base.beta)):
        layers = dataclasses.replace(base, law=law)
        p, dp = layers.pressure(e)
        assert p[0] / e[0] == pytest.approx(modulus, rel=1e-5)
        strains = np.linspace(0.01, 0.8, 40)
        h = 1e-7
        p1, dp1 = layers.pressure(strains)
        numeric = (layers.pressure(strains + h)[0] - layers.pressure(strains - h)[0]) / (2 * h)
        np.testing.assert_allclose(dp1, numeric, rtol=1e-6)
        assert np.all(np.diff(p1) > 0)  # monotone in compression
    p, _ = base.pressure(np.array([-0.1, 0.0]))
    assert np.all(p == 0)


def test_force_beyond_the_rim_raises():
    mesh = cap_mesh(NATIVE.cap, rings=8, sectors=24)
    st = stability_test(100.0, 400.0, (-1.0, 0.0, 0.0), cartilage=False)
    with pytest.raises(GeometryError, match="leaves the glenoid"):
        contact_pressure(mesh, None, head_radius_m=R_HEAD, force_N=-st.resultant_N)
    with pytest.raises(ValueError, match="exactly one"):
        contact_pressure(mesh, None, head_radius_m=R_HEAD)


def test_cartilage_limit_is_below_the_rigid_one_and_tends_to_it_when_stiff():
    mesh = cap_mesh(NATIVE.cap, rings=16, sectors=48)
    rigid = stability_test(750.0, 0.0, (-1.0, 0.0, 0.0), cartilage=False).limit_N
    soft = cartilage_stability_limit(NATIVE, 750.0, (-1.0, 0.0, 0.0), mesh=mesh, tolerance_N=5.0)
    stiff = cartilage_stability_limit(NATIVE, 750.0, (-1.0, 0.0, 0.0), CartilageLayers(youngs_modulus_Pa=1e10), mesh=mesh, tolerance_N=5.0)
    assert soft < stiff <= rigid
    assert stiff > 0.9 * rigid


def test_pressure_table_columns():
    table = pressure_for_forces(NATIVE, [[0, 0, 300.0], [20.0, -40.0, 400.0]], rings=12, sectors=36)
    for column in ("peak_MPa", "area_mm2", "centroid_anterior_mm", "centroid_superior_mm", "force_error_pct"):
        assert column in table
    assert table["force_error_pct"].max() < 0.5
