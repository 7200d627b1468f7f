"""The glenoid rim inside every solve (Options.stability): both laws, the reference socket, the rim rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import qpsolvers
import scipy.sparse

import shoulder
from shoulder.errors import InfeasibleFrame
from shoulder.joint.glenoid import (
    NATIVE,
    PRESETS,
    GlenoidCap,
    rim_cone_facets_for,
    rim_cone_rows,
    rim_cone_shortfall,
    stability,
)
from shoulder.loadsharing import GH, Options, frame_terms, solve
from shoulder.loadsharing.qp import model_solver
from shoulder.math.rotations import quaternion_to_matrix

REFERENCE = Path(__file__).parent / "data" / "socket_reference.npz"


@pytest.fixture(scope="module")
def full_motion(model):
    return shoulder.abduction(model=model)


@pytest.fixture(scope="module", params=[GH.IDEAL, GH.CLEARANCE], ids=["ideal", "clearance"])
def default_run(request, model, full_motion):
    return solve(model, full_motion, request.param)


def test_circular_rim_shortfall_is_the_regular_polygons():
    """An inscribed regular N-gon reaches cos(π/N) of a circle's radius: the closed form."""
    cap = GlenoidCap(height_m=0.03, width_m=0.03)
    for n in (8, 16, 25):
        assert rim_cone_shortfall(cap, n) == pytest.approx(1.0 - np.cos(np.pi / n), rel=1e-9)


@pytest.mark.parametrize("joint", PRESETS, ids=lambda j: j.name)
def test_enough_facets_keep_the_cone_within_two_percent(joint):
    """Every direction at 98 % of the rim's stability is inside the polyhedral cone of rim_cone_facets_for;
    with one facet fewer the shortfall is above 2 %."""
    cap = joint.cap
    n = rim_cone_facets_for(cap, 0.02)
    assert rim_cone_shortfall(cap, n) <= 0.02 < rim_cone_shortfall(cap, n - 1)
    C, _, _ = rim_cone_rows(cap, facets=n)
    phi = np.linspace(0.0, 2.0 * np.pi, 5001)
    alpha = np.arctan(0.98 * np.tan(cap.rim_angle(phi)))  # ratio 0.98, brute force over the azimuth
    u = np.column_stack([np.sin(alpha) * np.cos(phi), np.sin(alpha) * np.sin(phi), -np.cos(alpha)]) @ cap.frame.T
    assert np.min((-u) @ C.T) >= -1e-12  # the forces −u: inside every facet
    assert rim_cone_shortfall(NATIVE.cap, rim_cone_facets_for(NATIVE.cap)) <= 0.02


@pytest.mark.parametrize("gh", [GH.IDEAL, GH.CLEARANCE], ids=["ideal", "clearance"])
def test_stability_off_gives_back_the_unbounded_socket(model, full_motion, gh):
    """Options(stability=False) reproduces the stored run of the code before the rim rows (commit d43bc1e)."""
    ref = np.load(REFERENCE)
    res = solve(model, full_motion, gh, Options(stability=False, joint=NATIVE))
    np.testing.assert_allclose(res.forces_N, ref[f"{gh.value}_forces_N"], atol=1e-6)
    np.testing.assert_allclose(res.gh_force_body_N, ref[f"{gh.value}_gh_force_body_N"], atol=1e-6)
    np.testing.assert_allclose(res.translation_body_m, ref[f"{gh.value}_translation_body_m"], atol=1e-10)
    assert res.stability_ratio.max() > 1.5  # the socket's reaction points past the superior rim (issue 13: 1.7)
    assert np.all(res.binding_facet == -1)


def test_default_abduction_keeps_the_reaction_on_the_cap(model, default_run):
    """Stability on by default: ratio ≤ 1 at every frame with no reserves, balanced; the rim binds where
    the socket's reaction left it, and the bound frames sit on the polygon (ratio ≥ 1 − shortfall)."""
    res = default_run
    assert res.options.stability and not res.options.reserves
    assert res.residual_Nm.max() <= 1e-6
    assert res.stability_ratio.max() <= 1.0 + 1e-6
    bound = res.binding_facet >= 0
    assert bound.sum() > 100
    short = rim_cone_shortfall(res.options.geometry.cap, res.options.facets)
    assert np.all(res.stability_ratio[bound] >= 1.0 - short - 1e-6)
    ref = np.load(REFERENCE)[f"{res.gh.value}_gh_force_body_N"]
    A_s = np.asarray(model.isb_frames["scapula"].rotation)
    off = ~stability(res.options.geometry.cap, ref @ A_s).on_cap
    assert np.all(bound[off])  # every frame whose socket reaction was off the cap now binds
    # The contact point lies on the cap; the table has it in mm.
    cap = res.options.geometry.cap
    assert np.all(cap.contains(res.contact_point_isb_m * (1 - 1e-9)) | bound)
    table = res.rim
    assert list(table.columns) == ["stability_ratio", "contact_anterior_mm", "contact_superior_mm", "contact_lateral_mm",
                                   "azimuth_deg", "binding_facet"]
    np.testing.assert_allclose(np.linalg.norm(table.iloc[:, 1:4].to_numpy(), axis=1), 1e3 * cap.sphere_radius_m)
    # Where it binds, it binds superiorly (azimuth near 90°): the deltoid's upward pull (issue 13).
    assert np.all(np.abs(table["azimuth_deg"].to_numpy()[bound] - 90.0) < 30.0)


def test_rim_rows_agree_with_clarabel(model, full_motion):
    """A bound frame's ideal QP with the rim rows through qpsolvers' Clarabel: the same activations."""
    opt = Options()
    qp = model_solver(model, opt, cone=True)
    data = model.create_data()
    gh = model.joints["gh"]
    for k in (10, 120):
        R_gh = quaternion_to_matrix(full_motion.q[k : k + 1, gh.idx_q + 3 : gh.idx_q + 7])[0]
        terms = frame_terms(model, data, full_motion.q[k], full_motion.v[k], full_motion.a[k])
        x, residual, _ = qp.solve(terms, gh_block=R_gh.T, gh_bias=np.zeros(3), gh_cost=1e-10)
        assert np.abs(residual).max() < 1e-8
        H, g, A, b, lo, hi = qp.last
        G = np.zeros((qp.n_cone, len(x)))
        G[:, qp.lay.gh] = -qp.cone_rows  # C y ≥ 0 as −C y ≤ 0
        sparse = scipy.sparse.csc_matrix
        other = qpsolvers.solve_qp(
            sparse(H), g, G=sparse(G), h=np.zeros(qp.n_cone), A=sparse(A), b=b,
            lb=np.where(lo < -1e19, -np.inf, lo), ub=np.where(hi > 1e19, np.inf, hi), solver="clarabel",
            tol_feas=1e-12, tol_gap_abs=1e-12, tol_gap_rel=1e-12,
        )
        assert other is not None
        np.testing.assert_allclose(x[qp.lay.a], other[qp.lay.a], atol=1e-6)
        assert qp.cone_slack(x).min() < 1e-6 * np.linalg.norm(x[qp.lay.gh])  # the rim binds at these frames


@pytest.mark.parametrize("gh", [GH.IDEAL, GH.CLEARANCE], ids=["ideal", "clearance"])
def test_a_cone_no_muscles_can_hold_is_an_infeasible_frame_naming_the_direction(model, gh):
    """Narrowed to a stability ratio of 0.05, no muscle set holds the head: the error names the frame and
    the rim it leaves by; with reserves the frame is solved and the reserves say what is missing."""
    sub = shoulder.abduction(start_deg=40.0, stop_deg=50.0, duration_s=0.2, rate_hz=10.0, model=model)
    narrow = Options(rim_cone_max_ratio=0.05)
    with pytest.raises(InfeasibleFrame) as err:
        solve(model, sub, gh, narrow)
    message = str(err.value)
    assert message.startswith("frame 0 (t = 0 s)")
    assert "superior rim" in message
    res = solve(model, sub, gh, Options(rim_cone_max_ratio=0.05, reserves=True))
    assert res.residual_Nm.max() <= 1e-6
    assert res.stability_ratio.max() <= 0.05 * (1 + 1e-4) + 1e-9
    assert np.abs(res.reserves).max() > 1e-2  # what the muscles cannot give (the reserves cost 1e4 per unit²)
