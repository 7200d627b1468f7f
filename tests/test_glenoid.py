"""The glenoid cap: closed-form geometry, the rim cone, the stability test and the presets."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import shoulder
from shoulder.errors import GeometryError
from shoulder.joint import HertzContact
from shoulder.joint.glenoid import (
    ANATOMICAL_TSA,
    NATIVE,
    OSTEOARTHRITIC,
    PRESETS,
    GlenoidCap,
    JointGeometry,
    rim_cone_generators,
    rim_cone_rows,
    stability,
)
from shoulder.analysis.stability import stability_test  # fmt: skip


def test_rim_angles_in_closed_form():
    cap = GlenoidCap.from_mm_deg(sphere_radius_mm=26.7, height_mm=37.5, width_mm=27.8)
    # anterior (φ = 0) and superior (φ = π/2): sin α = half extent / R
    assert cap.rim_angle(0.0) == pytest.approx(np.arcsin(13.9 / 26.7), abs=1e-14)
    assert cap.rim_angle(np.pi / 2) == pytest.approx(np.arcsin(18.75 / 26.7), abs=1e-14)
    assert cap.rim_angle(np.pi) == pytest.approx(cap.rim_angle(0.0), abs=1e-14)
    # on the ellipse: (ρ cos φ / b)² + (ρ sin φ / a)² = 1 at any azimuth
    phi = np.linspace(-np.pi, np.pi, 37)
    rho = cap.rim_radius_m(phi)
    b, a = cap.semi_axes_m
    np.testing.assert_allclose((rho * np.cos(phi) / b) ** 2 + (rho * np.sin(phi) / a) ** 2, 1.0, atol=1e-14)
    assert cap.depth_m(0.0) == pytest.approx(cap.sphere_radius_m * (1 - np.sqrt(1 - (13.9 / 26.7) ** 2)), abs=1e-15)


def test_frame_is_a_rotation_and_version_turns_the_axis_anteriorly():
    cap = GlenoidCap.from_mm_deg(version_deg=10.0, inclination_deg=5.0)
    G = cap.frame
    np.testing.assert_allclose(G.T @ G, np.eye(3), atol=1e-15)
    assert np.linalg.det(G) == pytest.approx(1.0)
    n = cap.axis
    assert n[0] == pytest.approx(np.cos(np.deg2rad(5)) * np.sin(np.deg2rad(10)))  # anteversion: + anterior
    assert n[1] == pytest.approx(np.sin(np.deg2rad(5)))  # superior inclination
    neutral = GlenoidCap.from_mm_deg(version_deg=0.0, inclination_deg=0.0)
    np.testing.assert_allclose(neutral.axis, [0, 0, 1], atol=1e-15)


def test_stability_ratio_is_one_on_the_rim_and_zero_on_the_axis():
    cap = NATIVE.cap
    g = rim_cone_generators(cap, 24)
    s = stability(cap, 100.0 * g)
    np.testing.assert_allclose(s.ratio, 1.0, atol=1e-12)
    centred = stability(cap, 500.0 * cap.axis)
    assert centred.ratio[0] == pytest.approx(0.0, abs=1e-12) and centred.on_cap[0]
    pulling = stability(cap, -500.0 * cap.axis)
    assert pulling.ratio[0] == np.inf and not pulling.on_cap[0]
    np.testing.assert_allclose(np.linalg.norm(centred.contact_point_m, axis=1), cap.sphere_radius_m)


def test_stability_ratio_is_invariant_under_rotation_of_the_cap_with_the_force():
    cap = GlenoidCap()
    f = np.array([[40.0, -120.0, 300.0]])
    s0 = stability(cap, f)
    turned = dataclasses.replace(cap, version_rad=cap.version_rad + 0.2)
    R = turned.frame @ cap.frame.T
    s1 = stability(turned, f @ R.T)
    assert s1.ratio[0] == pytest.approx(s0.ratio[0], rel=1e-12)


@pytest.mark.parametrize("direction", [(0.0, -1.0, 0.0), (-1.0, 0.0, 0.0), (0.3, 0.7, 0.1)])
def test_stability_limit_is_normal_times_tan_rim_angle(direction):
    cap = NATIVE.cap
    res = stability_test(750.0, 430.0, direction, cap=cap, cartilage=False)
    assert res.limit_N == pytest.approx(750.0 * np.tan(res.rim_angle_rad), rel=1e-14)
    # just inside and just outside the limit
    assert stability_test(750.0, 0.999 * res.limit_N, direction, cap=cap, cartilage=False).stable
    assert not stability_test(750.0, 1.001 * res.limit_N, direction, cap=cap, cartilage=False).stable
    # the resultant meets the sphere exactly on the rim at the limit
    at = stability_test(750.0, res.limit_N, direction, cap=cap, cartilage=False)
    assert stability(cap, -at.resultant_N).ratio[0] == pytest.approx(1.0, rel=1e-12)


def test_stability_test_entry_point_paper_001(model):
    down = shoulder.analysis.stability.stability_test(normal_N=750.0, transverse_N=430.0, direction=(0, -1, 0))
    back = shoulder.analysis.stability.stability_test(normal_N=750.0, transverse_N=430.0, direction=(-1, 0, 0))
    # Paper 001 (T3): stable when the transverse load is vertical (downward), unstable horizontally
    # (backward); with its cartilage layers the surrogate gives the same verdicts.
    assert down.stable
    assert not back.stable
    assert down.limit_N > back.limit_N  # the glenoid is taller than wide
    rigid = shoulder.analysis.stability.stability_test(normal_N=750.0, transverse_N=430.0, direction=(-1, 0, 0), cartilage=False)
    assert rigid.stable and rigid.limit_N > back.limit_N  # the rigid cap alone would hold it
    with pytest.raises(ValueError, match="along the glenoid axis"):
        stability_test(direction=NATIVE.cap.axis)


def test_polyhedral_cone_is_inscribed_and_converges():
    cap = NATIVE.cap
    C, lo, hi = rim_cone_rows(cap, facets=16)
    assert C.shape == (17, 3) and np.all(lo == 0) and np.all(np.isinf(hi))
    g = rim_cone_generators(cap, 16)
    assert np.all(C @ g.T >= -1e-12)  # generators are in the cone (on its facets)
    assert np.all(C @ cap.axis > 0)
    # inscribed: any force on the polyhedral cone's boundary is on the cap
    mid = g + np.roll(g, -1, axis=0)
    assert np.all(stability(cap, mid).ratio < 1.0)
    # a force just beyond the rim is excluded
    rigid_limit = stability_test(1.0, 0.0, (0, -1, 0), cap=cap, cartilage=False).limit_N
    outside = stability_test(1.0, 1.01 * rigid_limit, (0, -1, 0), cap=cap, cartilage=False)
    assert np.min(C @ (-outside.resultant_N)) < 0
    # the worst ratio on the facets' midlines goes to 1 as facets grow (about 1/m²)
    worst = []
    for m in (8, 16, 32, 64):
        gm = rim_cone_generators(cap, m)
        worst.append(1 - stability(cap, gm + np.roll(gm, -1, axis=0)).ratio.min())
    assert worst[-1] < 5e-3 and all(b < a / 2.5 for a, b in zip(worst, worst[1:]))


def test_cone_rows_map_the_humerus_axes():
    cap = NATIVE.cap
    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R_gh = q * np.sign(np.linalg.det(q))
    A_s = np.eye(3)
    C_hum, _, _ = rim_cone_rows(cap, R_gh, A_s)
    C_isb, _, _ = rim_cone_rows(cap)
    y = rng.normal(size=3)
    np.testing.assert_allclose(C_hum @ y, C_isb @ (A_s.T @ R_gh @ y), atol=1e-12)


def test_presets_are_frozen_deterministic_and_consistent():
    assert [p.name for p in PRESETS] == ["native", "anatomical TSA", "osteoarthritic"]
    for p in PRESETS:
        assert p.cap.sphere_radius_m == pytest.approx(p.contact.head_radius_m + p.contact.clearance_m, abs=1e-15)
        with pytest.raises(dataclasses.FrozenInstanceError):
            p.cap.width_m = 0.03  # type: ignore[misc]
    assert NATIVE.contact == HertzContact()  # paper 000
    assert ANATOMICAL_TSA.contact.clearance_m == pytest.approx(0.005)
    assert OSTEOARTHRITIC.cap.version_rad < NATIVE.cap.version_rad  # retroverted
    assert OSTEOARTHRITIC.contact.head_radius_m > NATIVE.contact.head_radius_m  # flattened head
    again = shoulder.joint.glenoid.JointGeometry(NATIVE.name, HertzContact(), GlenoidCap.for_contact(HertzContact()), NATIVE.source)
    assert again == NATIVE and hash(again) == hash(NATIVE)


def test_bad_geometry_names_the_field():
    with pytest.raises(GeometryError, match="half of each extent"):
        GlenoidCap(sphere_radius_m=0.015)
    with pytest.raises(GeometryError, match="width_m"):
        GlenoidCap(width_m=-1.0)
    with pytest.raises(GeometryError, match="for_contact"):
        JointGeometry("x", HertzContact(), GlenoidCap(sphere_radius_m=0.03))
    with pytest.raises(GeometryError, match="non-zero"):
        stability(NATIVE.cap, np.zeros(3))
