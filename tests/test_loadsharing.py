"""Load sharing: closed-form toys, equilibrium, Hertz at convergence, KKT, two solvers, limits, errors."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers
import scipy.sparse

import shoulder
from shoulder.errors import InfeasibleFrame
from shoulder.joint import HertzContact
from shoulder.math.rotations import quaternion_to_matrix
from shoulder.loadsharing import (
    GH,
    FrameTerms,
    Options,
    StaticOptimisation,
    ThoraxContact,
    frame_terms,
    solve,
)


def _toy_terms(tau, r, F0):
    """One hinge (nv = 1) and muscles of moment arms r (m) and strengths F0 (N): R = −r."""
    nb = len(r)
    return FrameTerms(
        tau=np.array([tau]),
        length=np.full(nb, 0.1),
        R=-np.asarray(r, float)[:, None],
        active=np.asarray(F0, float),
        passive=np.zeros(nb),
        J_st=np.zeros((0, 1)),
        R_conoid=np.zeros(1),
        conoid_length=0.0,
    )


def test_planar_toy_interior_optimum_is_the_closed_form():
    """min Σa² s.t. Σ r_i F0_i a_i = τ: a_i = τ r_i F0_i / Σ (r_j F0_j)²."""
    r, F0, tau = np.array([0.02, 0.035, 0.05]), np.array([500.0, 300.0, 200.0]), 6.0
    opt = Options(conoid=False)
    qp = StaticOptimisation(3, 1, opt, n_contacts=0)
    x, residual, _ = qp.solve(_toy_terms(tau, r, F0))
    expected = tau * r * F0 / np.sum((r * F0) ** 2)
    np.testing.assert_allclose(x[qp.lay.a], expected, atol=1e-9)
    assert abs(residual[0]) < 1e-9


def test_planar_toy_with_a_saturated_muscle():
    """When the interior optimum would exceed a = 1, that muscle saturates and the others share the rest."""
    r, F0 = np.array([0.05, 0.01, 0.01]), np.array([200.0, 300.0, 300.0])
    tau = 13.0  # interior optimum gives a_0 = 1.10; saturated, the others share 3 N·m: a = 0.5 each
    assert tau * r[0] * F0[0] / np.sum((r * F0) ** 2) > 1.0
    qp = StaticOptimisation(3, 1, Options(conoid=False), n_contacts=0)
    x, _, _ = qp.solve(_toy_terms(tau, r, F0))
    rest = tau - r[0] * F0[0]
    expected = np.array([1.0, *(rest * r[1:] * F0[1:] / np.sum((r[1:] * F0[1:]) ** 2))])
    np.testing.assert_allclose(x[qp.lay.a], expected, atol=1e-8)


@pytest.fixture(scope="module")
def motion(model):
    return shoulder.abduction(duration_s=3.0, rate_hz=10.0, model=model)


@pytest.fixture(scope="module")
def ideal(model, motion):
    return solve(model, motion, GH.IDEAL)


@pytest.fixture(scope="module")
def clearance(model, motion):
    return solve(model, motion, GH.CLEARANCE)


def test_ideal_balances_every_frame(ideal):
    """Not the QP's own residual (solve raises above it): RNEA run with every solved force applied to the bodies,
    an independent computation of the same equilibrium, leaves nothing but the GH force."""
    assert ideal.rnea_residual.max() <= 1e-6
    assert np.all(ideal.activations >= -1e-7) and np.all(ideal.activations <= 1 + 1e-7)  # bounds to solver tolerance
    assert np.all(ideal.thorax_forces_N >= -1e-9)  # unilateral by default
    assert np.all(ideal.conoid_N >= -1e-9)


def test_clearance_balances_every_frame(clearance):
    """As for the ideal law: RNEA with the solved forces (and the Hertz force at the solved head position) balances."""
    assert clearance.rnea_residual.max() <= 1e-6
    assert np.all(clearance.iterations >= 2)


def test_clearance_state_satisfies_hertz_exactly(clearance):
    law = clearance.options.law
    d, f = clearance.translation_body_m, clearance.gh_force_body_N
    dist, mag = np.linalg.norm(d, axis=1), np.linalg.norm(f, axis=1)
    np.testing.assert_allclose(dist, law.clearance_m + (mag / law.stiffness) ** (1.0 / law.exponent), rtol=0, atol=1e-15)
    cos = np.einsum("ij,ij->i", d, f) / (dist * mag)
    np.testing.assert_allclose(cos, -1.0, atol=1e-12)  # the force on the humerus points back to the glenoid centre


def test_contact_table_reports_the_penetration(clearance):
    c = clearance.contact
    law = clearance.options.law
    np.testing.assert_allclose(c["force_N"], law.stiffness * (1e-3 * c["penetration_mm"]) ** law.exponent, rtol=1e-9)
    assert np.all(c["penetration_mm"] > 0) and np.all(clearance.solver["status"] == "PROXQP_SOLVED")


def test_gh_translation_is_where_pinocchio_puts_the_head(clearance, model):
    """The reported translation is the head centre's position relative to the glenoid centre, in the scapula's
    axes, as Pinocchio's forward kinematics of the solved configurations places the two."""
    import pinocchio as pin

    pm, pd = model.pin_model, model.create_data().pin_data
    j = pm.getJointId("gh")
    for k in range(0, clearance.motion.n_frames, 7):
        pin.forwardKinematics(pm, pd, clearance.q[k])
        socket = pd.oMi[pm.parents[j]] * pm.jointPlacements[j]  # the glenoid centre, in the scapula's axes
        d = socket.rotation.T @ (pd.oMi[j].translation - socket.translation)
        np.testing.assert_allclose(d, clearance.translation_body_m[k], rtol=0, atol=1e-15)
        assert 1e-3 < np.linalg.norm(d) < 5e-3  # the head has moved (clearance 1.7 mm plus the Hertz approach)


def test_two_laws_give_similar_forces(model, ideal, clearance):
    """Quental et al. (2016): the 6-DOF model's muscle and joint reaction forces are similar to the ideal joint's.

    Measured on the default abduction: the clearance law's GH force is up to 13.5 % below the ideal
    law's (53° of elevation; 6 % with the calibration over the paper's own abduction). The head's
    2-3 mm translation shortens the anterior muscles that the calibration over the shoulder's range
    leaves stretched in frontal abduction (clavicular deltoid, coracobrachialis, clavicular pectoralis
    at 1.2-1.4 optimal lengths), and their passive tension falls (185 N to 138 N at that frame), so
    less abductor force is needed. The test holds both: the forces are within 15 %, and where they
    differ by more than 6 % the clearance law's passive tension is the lower."""
    from shoulder.muscles.hill import force_parts

    gi, gc = ideal.gh_force_N["magnitude"].to_numpy(), clearance.gh_force_N["magnitude"].to_numpy()
    assert np.all(np.abs(gc - gi) <= 0.15 * gi)
    data = model.create_data()
    for k in np.flatnonzero(np.abs(gc - gi) > 0.06 * gi)[::10]:
        passive = [force_parts(model.muscle_set.hill, shoulder.bundle_lengths(model, data, r.q[k]), np.zeros(len(model.bundles)))[1].sum() for r in (ideal, clearance)]
        assert passive[1] < passive[0]


def test_kkt_conditions_of_the_last_qp(model, motion):
    """Stationarity, primal feasibility and the signs of the bound multipliers of a frame's QP."""
    opt = Options()
    from shoulder.loadsharing.qp import model_solver

    qp = model_solver(model, opt)
    data = model.create_data()
    k = 20
    terms = frame_terms(model, data, motion.q[k], motion.v[k], motion.a[k])
    x, residual, _ = qp.solve(terms, gh_block=np.eye(3), gh_bias=np.zeros(3), gh_cost=1e-10)
    H, g, A, b, lo, hi = qp.last
    y, z = np.array(qp.qp.results.y), np.array(qp.qp.results.z)
    assert np.abs(A @ x - b).max() < 1e-8
    np.testing.assert_allclose(H @ x + g + A.T @ y + z, 0.0, atol=1e-6)
    at_lo, at_hi = np.isclose(x, lo, atol=1e-9), np.isclose(x, hi, atol=1e-9)
    free = ~(at_lo | at_hi)
    assert np.all(z[at_lo] <= 1e-6) and np.all(z[at_hi] >= -1e-6)
    np.testing.assert_allclose(z[free], 0.0, atol=1e-6)
    assert at_lo.any()  # some muscles are off: the bounds matter


def test_proxsuite_and_clarabel_agree(model, motion):
    """The same QP through qpsolvers with another solver: activations agree to 1e-6."""
    from shoulder.loadsharing.qp import model_solver

    qp = model_solver(model, Options())
    data = model.create_data()
    for k in (3, 15, 27):
        terms = frame_terms(model, data, motion.q[k], motion.v[k], motion.a[k])
        x, _, _ = qp.solve(terms, gh_block=np.eye(3), gh_bias=np.zeros(3), gh_cost=1e-10)
        H, g, A, b, lo, hi = qp.last
        finite_lo, finite_hi = np.where(lo < -1e19, -np.inf, lo), np.where(hi > 1e19, np.inf, hi)
        sparse = scipy.sparse.csc_matrix
        other = qpsolvers.solve_qp(
            sparse(H), g, A=sparse(A), b=b, lb=finite_lo, ub=finite_hi, solver="clarabel",
            tol_feas=1e-12, tol_gap_abs=1e-12, tol_gap_rel=1e-12,
        )
        assert other is not None
        np.testing.assert_allclose(x[qp.lay.a], other[qp.lay.a], atol=1e-6)


def test_stiff_tight_joint_tends_to_the_ideal_one(model, motion, ideal):
    """As K grows and c shrinks, the clearance solution tends to the ideal one: forces within 1 %."""
    sub = shoulder.abduction(duration_s=3.0, rate_hz=2.0, model=model)
    stiff = Options(contact=HertzContact(clearance_m=1e-5, stiffness=500.0 * 1000.0**1.5 * 1e3))
    ref = solve(model, sub, GH.IDEAL, stiff)  # the same rim, on the stiff law's sphere
    res = solve(model, sub, GH.CLEARANCE, stiff)
    gi, gc = ref.gh_force_N["magnitude"].to_numpy(), res.gh_force_N["magnitude"].to_numpy()
    np.testing.assert_allclose(gc, gi, rtol=0.01)
    assert np.abs(res.translation_body_m).max() < 2e-4


def test_bilateral_contact_can_pull(model, motion):
    res = solve(model, motion, GH.IDEAL, Options(thorax_contact=ThoraxContact.BILATERAL))
    assert res.residual.max() <= 1e-6
    # The unilateral optimum is feasible for the bilateral problem, so the bilateral cost is not larger.
    uni = solve(model, motion, GH.IDEAL)
    assert np.all(np.sum(res.activations**2, axis=1) <= np.sum(uni.activations**2, axis=1) + 1e-8)


def test_emg_tracking_pulls_activations_to_the_target(model, motion, ideal):
    target = np.full(motion.n_frames, 0.3)
    res = solve(model, motion, GH.IDEAL, Options(emg={"deltoid": target}))
    cols = [i for i, m in enumerate(model.bundle_muscle) if m == "deltoid"]
    before = np.abs(ideal.activations[:, cols] - 0.3).mean()
    after = np.abs(res.activations[:, cols] - 0.3).mean()
    assert after < 0.5 * before
    with pytest.raises(ValueError, match="not a muscle of this model"):
        solve(model, motion, GH.IDEAL, Options(emg={"quadriceps": target}))


def test_an_unbalanceable_frame_is_named(model):
    """60 kg in the hand at 80° of abduction: the GH abductors cannot hold it, and the error says so."""
    heavy = shoulder.abduction(start_deg=80.0, stop_deg=90.0, duration_s=0.2, rate_hz=10.0, model=model)
    with pytest.raises(InfeasibleFrame) as err:
        solve(model, heavy, GH.IDEAL, Options(hand_mass_kg=60.0))
    message = str(err.value)
    assert message.startswith("frame 0 (t = 0 s), ideal: no activations in [0, 1] balance the motion")
    named = message.split("the coordinate that fails is ")[1].split(":")[0]
    assert named.startswith("gh_w")  # a GH rotation, not a translation (those the joint reaction balances)
    res = solve(model, heavy, GH.IDEAL, Options(hand_mass_kg=60.0, reserves=True))
    assert res.residual.max() <= 1e-6
    assert model.v_names[int(np.argmax(np.abs(res.reserves[0])))] == named
    assert np.abs(res.reserves).max() > 50.0  # the reserves carry what the muscles cannot


def test_results_tables(ideal, model, tmp_path):
    assert list(ideal.translation_mm.columns) == ["anterior", "superior", "lateral"]
    assert list(ideal.gh_force_N.columns) == ["anterior", "superior", "lateral", "magnitude"]
    assert list(ideal.muscle_forces_N.columns) == list(model.bundles)
    assert ideal.residual.index.name == "time_s"
    np.testing.assert_allclose(ideal.translation_mm.to_numpy(), 0.0)  # the ideal joint does not translate


@pytest.mark.parametrize("law", ["ideal", "clearance"])
def test_rnea_with_every_solved_force_applied_balances(law, request):
    """An independent check of the QP's equalities: Pinocchio's RNEA with the bundle tensions along their
    paths, the thorax and conoid forces and the loads applied leaves nothing but the GH force."""
    res = request.getfixturevalue(law)
    assert res.rnea_residual.max() <= 1e-6


def test_spherical_joints_transmit_no_moment(ideal):
    """SC and AC are ball joints: their reaction is a force through the joint centre."""
    for joint in ("sc", "ac"):
        table = ideal.joint_reaction_N(joint)
        assert np.abs(table[["Mx_Nm", "My_Nm", "Mz_Nm"]].to_numpy()).max() <= 1e-6
        assert np.linalg.norm(table[["Fx_N", "Fy_N", "Fz_N"]].to_numpy(), axis=1).min() > 1.0


def test_export_writes_every_table(ideal, tmp_path):
    """Every table of a solve goes into the law's folder and reads back (Parquet to rounding; CSV exists)."""
    import pandas as pd

    from shoulder.io.results_folder import law_tables, write_results
    from shoulder.io.results_layout import law_kind

    csv = write_results(tmp_path / "csv", ideal, plots=False)
    parquet = write_results(tmp_path / "parquet", ideal, plots=False, format="parquet")
    for name, table in law_tables(ideal).items():
        back = pd.read_parquet(parquet / "ideal" / law_kind(name) / f"{name}.parquet")
        pd.testing.assert_frame_equal(back, table, check_exact=False, rtol=1e-12)
        assert (csv / "ideal" / law_kind(name) / f"{name}.csv").stat().st_size > 0


def test_joint_reactions_balance_each_distal_subtree(model):
    """Static frames (the motion's ends, v = a = 0): the reaction at a joint, read in the proximal ISB
    frame, balances every other force on the bodies distal to it (muscles, thorax contact, conoid,
    gravity, a mass in the hand). Written from the forces alone, independently of RNEA's internals."""
    import pinocchio as pin

    from shoulder.kinematics.scapulothoracic import CONTACTS, ellipsoid_radial_distance
    from shoulder.loadsharing.loads import load_application
    from shoulder.model import BODIES, GRAVITY_M_S2
    from shoulder.muscles import body_wrenches

    motion = shoulder.abduction(duration_s=3.0, rate_hz=5.0, model=model)
    res = solve(model, motion, GH.IDEAL, Options(hand_mass_kg=0.5))
    pm, data = model.pin_model, model.create_data()
    pd = data.pin_data
    g = np.array([0.0, -GRAVITY_M_S2, 0.0])
    joint_of = dict(zip(BODIES, model.body_joint_ids))
    subtree = {"sc": BODIES[1:], "ac": BODIES[2:], "hu": BODIES[4:], "ru": BODIES[5:]}
    proximal = {"sc": "thorax_isb", "ac": "clavicle_isb", "hu": "humerus_isb", "ru": "ulna"}
    for k in (0, motion.n_frames - 1):
        assert np.abs(motion.v[k]).max() < 1e-12 and np.abs(motion.a[k]).max() < 1e-12
        q = motion.q[k]
        terms = frame_terms(model, data, q, motion.v[k], motion.a[k])
        pin.framesForwardKinematics(pm, pd, q)
        ext = dict(zip(BODIES, body_wrenches(terms.W, res.forces_N[k])))

        def add(body, p, f):
            ext[body] = ext[body] + np.concatenate([f, np.cross(p, f)])

        for i, c in enumerate(CONTACTS):
            p = pd.oMf[model.frame_id(f"{c}_contact")].translation
            _, grad, _ = ellipsoid_radial_distance(p, model.thorax.centre, model.thorax.radii)
            add("scapula", p, res.thorax_forces_N[k, i] * grad / np.linalg.norm(grad))  # normal force in N
        p_c, p_s = (pd.oMf[model.frame_id(f"conoid_{b}")].translation for b in ("clavicle", "scapula"))
        u = (p_s - p_c) / np.linalg.norm(p_s - p_c)
        add("clavicle", p_c, res.conoid_N[k] * u)
        add("scapula", p_s, -res.conoid_N[k] * u)
        jid, p_local = load_application(model, shoulder.loadsharing.loads.held_mass_force(model, 0.5))
        add("radius", pd.oMi[jid].act(p_local), 0.5 * g)
        for body in BODIES[1:]:
            inertia = pm.inertias[joint_of[body]]
            add(body, pd.oMi[joint_of[body]].act(inertia.lever), inertia.mass * g)
        for i, joint in enumerate(("sc", "ac", "hu", "ru")):
            total = sum(ext[b] for b in subtree[joint])
            centre = pd.oMi[pm.getJointId(joint)].translation
            force = -total[:3]
            moment = -total[3:] - np.cross(centre, force)  # about the joint centre
            R_p = pd.oMf[model.frame_id(proximal[joint])].rotation
            np.testing.assert_allclose(R_p.T @ force, res.reaction_forces_N[k, i], atol=1e-6)
            np.testing.assert_allclose(R_p.T @ moment, res.reaction_moments_Nm[k, i], atol=1e-6)


def test_thorax_multipliers_are_normal_forces_in_newtons(model, ideal, motion):
    """J_STᵀ λ equals the generalised force of forces λ·n̂ (unit normals) at the contact points."""
    import pinocchio as pin

    from shoulder.kinematics.scapulothoracic import CONTACTS, ellipsoid_radial_distance

    data = model.create_data()
    pm, pd = model.pin_model, data.pin_data
    k = 12
    terms = frame_terms(model, data, motion.q[k], motion.v[k], motion.a[k])
    lam = ideal.thorax_forces_N[k]
    pin.computeJointJacobians(pm, pd, motion.q[k])
    pin.updateFramePlacements(pm, pd)
    expected = np.zeros(model.nv)
    for i, c in enumerate(CONTACTS):
        fid = model.frame_id(f"{c}_contact")
        _, grad, _ = ellipsoid_radial_distance(pd.oMf[fid].translation, model.thorax.centre, model.thorax.radii)
        J_p = pin.getFrameJacobian(pm, pd, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
        expected += J_p.T @ (lam[i] * grad / np.linalg.norm(grad))
    np.testing.assert_allclose(terms.J_st.T @ lam, expected, atol=1e-9)
    assert lam.max() > 10.0  # the thorax does carry the scapula


# --- what the fast paths must not change ----------------------------------------------------------------


def test_every_hertz_start_converges_to_the_same_state(model, motion, clearance):
    """The Hertz iteration may start from the frame's ideal solution (the issue's start, one QP more per frame)
    or from the previous frames' head positions (the default extrapolates them): where it starts changes how
    many QPs it takes, not where it ends, beyond the convergence tolerances (|Δd| < 1e-7 m, 1e-6 N·m)."""
    from shoulder.loadsharing import HertzStart

    assert clearance.options.hertz_start is HertzStart.EXTRAPOLATED
    law = clearance.options.law
    for start in (HertzStart.IDEAL, HertzStart.PREVIOUS):
        res = solve(model, motion, GH.CLEARANCE, Options(hertz_start=start))
        assert res.residual.max() <= 1e-6 and res.rnea_residual.max() <= 1e-6
        if start is HertzStart.IDEAL:
            assert np.all(res.iterations >= 2)  # from the ideal solution, never converged after one QP
        dist, mag = np.linalg.norm(res.translation_body_m, axis=1), np.linalg.norm(res.gh_force_body_N, axis=1)
        np.testing.assert_allclose(dist, law.clearance_m + (mag / law.stiffness) ** (1.0 / law.exponent), rtol=0, atol=1e-15)
        np.testing.assert_allclose(res.translation_body_m, clearance.translation_body_m, rtol=0, atol=1e-8)
        np.testing.assert_allclose(res.activations, clearance.activations, rtol=0, atol=1e-5)
        np.testing.assert_allclose(res.gh_force_body_N, clearance.gh_force_body_N, rtol=1e-5)
    # The first frame always starts from the ideal solution: one more QP there than a warm frame needs.
    assert clearance.iterations[0] >= 2


def test_segments_cover_the_motion_in_even_counts_of_equal_parts():
    from shoulder.loadsharing.parallel import SEGMENT_FRAMES, segments

    for n in (1, 2, 31, SEGMENT_FRAMES, SEGMENT_FRAMES + 1, 301, 3001):
        parts = segments(n)
        assert [k for part in parts for k in part] == list(range(n))
        assert max(map(len, parts)) <= SEGMENT_FRAMES
        assert max(map(len, parts)) - min(map(len, parts)) <= 1
        assert len(parts) == 1 or len(parts) % 2 == 0
    assert len(segments(SEGMENT_FRAMES)) == 1 and len(segments(SEGMENT_FRAMES + 1)) == 2


_COMPARED = ("activations", "forces_N", "gh_force_body_N", "translation_body_m", "thorax_forces_N", "conoid_N",
             "reaction_forces_N", "reaction_moments_Nm", "residual_Nm")


@pytest.fixture()
def short_segments(monkeypatch):
    """Segments of at most 8 frames: the 31-frame motion is solved in 4 (8, 8, 7, 8)."""
    from shoulder.loadsharing import parallel

    monkeypatch.setattr(parallel, "SEGMENT_FRAMES", 8)
    assert [len(p) for p in parallel.segments(31)] == [8, 8, 7, 8]


@pytest.mark.parametrize("law", [GH.IDEAL, GH.CLEARANCE])
def test_results_do_not_depend_on_the_number_of_workers(model, motion, law, short_segments):
    """Each segment starts afresh (its QPs and the ellipsoid wraps' warm start), so forked workers (2, or 3 for 4
    segments: uneven shares) solve what one process solves, but for the rounding by which ProxSuite's results
    vary with the memory layout of a process (about 1e-16 in the activations), which the Hertz iteration can
    carry to about 1e-12. (A warm start of the wraps carried from segment to segment gave 1.5e-11 in the
    activations and 3e-9 N in the forces: these tolerances catch it.)"""
    import multiprocessing

    for stability in (False, True):
        one = solve(model, motion, law, Options(workers=1, stability=stability))
        for workers in (2, 3):
            many = solve(model, motion, law, Options(workers=workers, stability=stability))
            np.testing.assert_array_equal(many.iterations, one.iterations)
            if not stability:
                # (With the rim's inequality rows, ProxSuite's own iteration counts vary by a few with that
                # rounding: measured 38 against 39 and 68 against 74 at the two frames where the rim starts to bind.)
                np.testing.assert_array_equal(many.qp_iterations, one.qp_iterations)
            assert many.status == one.status
            tol = 1e-12 if law is GH.IDEAL else 1e-11
            if stability and law is GH.CLEARANCE:
                # The different ProxSuite paths end within its tolerance on the rim rows (eps_abs 1e-10):
                # measured 4.9e-11 N in one bundle's force at the frame where the rim starts to bind.
                tol = 1e-9
            for name in _COMPARED:
                if name == "residual_Nm":
                    continue
                np.testing.assert_allclose(getattr(many, name), getattr(one, name), rtol=tol, atol=tol, err_msg=f"{name}, {workers} workers")
            # The residual is what is left of generalised forces of up to |f_GH| (hundreds of N, on the GH rows) at
            # the last iterate: the activations' tolerance times that scale is the rounding it may carry (1.5e-11 N·m
            # seen at 6.4e-7 N·m, 2.3e-5 relative), so it is compared at that scale, not relative to its own value.
            scale = float(np.abs(one.gh_force_body_N).max())
            np.testing.assert_allclose(many.residual_Nm, one.residual_Nm, rtol=0, atol=tol * scale, err_msg=f"residual, {workers} workers")
    assert not multiprocessing.active_children()


def test_segments_restart_but_converge_to_the_same_state(model, motion, ideal, clearance, short_segments):
    """Four segments instead of one: each restarts its QPs (and the Hertz iteration from the ideal solution),
    which changes the path to the solution, not the solution: the ideal law to within what two QP solvers
    agree to (activations to 1e-6; measured 7e-8), the clearance law to its own tolerance (|Δd| < 1e-7 m, as
    in the Hertz-start test above)."""
    from shoulder.loadsharing import segments

    res = solve(model, motion, GH.IDEAL)
    np.testing.assert_allclose(res.activations, ideal.activations, rtol=0, atol=1e-6)
    for name in ("gh_force_body_N", "thorax_forces_N", "reaction_forces_N"):
        np.testing.assert_allclose(getattr(res, name), getattr(ideal, name), rtol=1e-6, atol=1e-3, err_msg=name)
    res = solve(model, motion, GH.CLEARANCE)
    starts = [p.start for p in segments(motion.n_frames)]
    assert (res.iterations[starts] >= 2).all()  # each segment's first frame starts from the ideal solution
    np.testing.assert_allclose(res.translation_body_m, clearance.translation_body_m, rtol=0, atol=1e-8)
    np.testing.assert_allclose(res.activations, clearance.activations, rtol=0, atol=1e-5)
    np.testing.assert_allclose(res.gh_force_body_N, clearance.gh_force_body_N, rtol=1e-5)
    assert res.residual.max() <= 1e-6


def test_a_workers_failure_names_its_frame(model, motion, short_segments):
    """A frame in the last segment (solved by a forked worker) that cannot be balanced: the error raised in
    the worker reaches the caller, the same as when one process solves everything."""
    import dataclasses

    a = motion.a.copy()
    a[27] *= 1e4  # accelerations of ~1e4 rad/s²: no muscle can give that
    bad = dataclasses.replace(motion, a=a)
    messages = []
    for workers in (1, 2):
        with pytest.raises(InfeasibleFrame) as err:
            # (The unbounded socket: with the rim rows a forked worker's ProxSuite solve of this frame, 1e4
            # times the accelerations, ran for over 100 s in a measured run; an open defect, docs/loadsharing.md.)
            solve(model, bad, GH.IDEAL, Options(workers=workers, stability=False))
        messages.append(str(err.value))
    assert messages[0].startswith(f"frame 27 (t = {motion.t[27]:.4g} s), ideal:")
    assert messages[1] == messages[0]
    import multiprocessing

    assert not multiprocessing.active_children()  # the worker that raised is gone


def test_a_worker_that_dies_is_an_error_not_a_hang(model, motion, short_segments, monkeypatch):
    import os

    from shoulder.errors import ShoulderError
    from shoulder.loadsharing import parallel

    monkeypatch.setattr(parallel, "work", lambda *args: os._exit(3))
    with pytest.raises(ShoulderError, match=r"worker for frames 16-30 died \(exit code 3\)"):
        solve(model, motion, GH.IDEAL, Options(workers=2))
    import multiprocessing

    assert not multiprocessing.active_children()


def test_progress_bar_counts_every_workers_frames(model, motion, short_segments, monkeypatch):
    from shoulder.loadsharing import study

    class Bar:
        def __init__(self, total, label):
            self.total, self.n, self.closed = total, 0, False

        def update(self, n):
            assert n > 0
            self.n += n

        def close(self):
            self.closed = True

    bars = []
    monkeypatch.setattr(study, "progress_bar", lambda total, label: bars.append(Bar(total, label)) or bars[-1])
    solve(model, motion, GH.IDEAL, Options(workers=2, progress=True))
    assert bars[0].n == bars[0].total == motion.n_frames and bars[0].closed


def test_workers_must_be_a_positive_count(model, motion):
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="Options.workers"):
            solve(model, motion, GH.IDEAL, Options(workers=bad))
    assert solve(model, motion, GH.IDEAL, Options(workers=np.int64(2))).residual.max() <= 1e-6


def test_a_motion_without_frames_gives_empty_results(model, motion):
    import dataclasses

    empty = dataclasses.replace(motion, t=motion.t[:0], q=motion.q[:0], v=motion.v[:0], a=motion.a[:0])
    res = solve(model, empty, GH.CLEARANCE)
    assert res.activations.shape == (0, len(model.bundles)) and res.translation_mm.empty


def test_joint_reactions_function_agrees_with_the_study(model, motion, clearance):
    """Results' reactions are computed for all frames at once after the loop; the public one-frame function
    must give the same numbers, and its generalised force must vanish off the GH rows."""
    from shoulder.loadsharing import joint_reactions

    data = model.create_data()
    gh = model.joints["gh"]
    for k in (0, 11, 30):
        q, v, a = clearance.q[k], motion.v[k], motion.a[k]
        terms = frame_terms(model, data, q, v, a)
        f, m, tau = joint_reactions(model, data, q, v, a, terms, clearance.forces_N[k], clearance.thorax_forces_N[k], clearance.conoid_N[k])
        np.testing.assert_allclose(f, clearance.reaction_forces_N[k], atol=1e-6)
        np.testing.assert_allclose(m, clearance.reaction_moments_Nm[k], atol=1e-6)
        off_gh = np.ones(model.nv, bool)
        off_gh[gh.idx_v : gh.idx_v + 3] = False
        assert np.abs(tau[off_gh]).max() <= 1e-6


def test_emg_targets_reach_the_qp_every_frame(model, motion):
    """H and g are passed to ProxSuite only when they change: with EMG targets, g changes every frame (and
    H, with volume weights, differs from the default once), and every frame must still be the optimum of its
    own QP, solved cold by a fresh solver."""
    from shoulder.loadsharing import Weighting
    from shoulder.loadsharing.qp import model_solver

    target = 0.2 + 0.2 * np.sin(np.linspace(0.0, 3.0, motion.n_frames))
    opt = Options(emg={"deltoid": target, "supraspinatus": target[::-1].copy()}, weighting=Weighting.VOLUME)
    res = solve(model, motion, GH.IDEAL, opt)
    emg = np.full((motion.n_frames, len(model.bundles)), np.nan)
    for muscle, values in opt.emg.items():
        emg[:, [i for i, m in enumerate(model.bundle_muscle) if m == muscle]] = values[:, None]
    data = model.create_data()
    for k in (0, 4, 13, 30):
        qp = model_solver(model, opt, cone=True)  # with the rim rows, on the GH force in scapula body axes
        terms = frame_terms(model, data, motion.q[k], motion.v[k], motion.a[k])
        R_gh = quaternion_to_matrix(motion.q[k : k + 1, model.joints["gh"].idx_q + 3 : model.joints["gh"].idx_q + 7])[0]
        x, _, _ = qp.solve(terms, gh_block=R_gh.T, gh_bias=np.zeros(3), gh_cost=1e-10, emg_target=emg[k])
        np.testing.assert_allclose(res.activations[k], x[qp.lay.a], atol=1e-6)


def test_contact_stiffness_is_the_derivative_of_the_force(rng):
    """K_c of HertzContact.force (written with floats, not 3-vector numpy operations) against central differences."""
    law = HertzContact()
    h = 1e-9  # |d| ~ 2 mm: truncation h²|f'''| ~ 1e-18·1e13 and rounding ε|f|/h ~ 1e-7·500: ≤ 1e-4 N/m of ~1e6
    for _ in range(20):
        u = rng.normal(size=3)
        d = u / np.linalg.norm(u) * rng.uniform(law.clearance_m + 2e-5, law.clearance_m + 1e-3)
        f, K_c = law.force(d)
        np.testing.assert_allclose(np.linalg.norm(f), law.stiffness * (np.linalg.norm(d) - law.clearance_m) ** law.exponent, rtol=1e-12)
        np.testing.assert_allclose(f @ d, -np.linalg.norm(f) * np.linalg.norm(d), rtol=1e-12)  # towards the centre
        fd = np.column_stack([(law.force(d + e)[0] - law.force(d - e)[0]) / (2 * h) for e in h * np.eye(3)])
        np.testing.assert_allclose(K_c, fd, rtol=1e-6, atol=1e-3 * np.abs(K_c).max() * 1e-3)
    f, K_c = law.force(np.array([law.clearance_m * 0.5, 0.0, 0.0]))
    assert not f.any() and not K_c.any()  # no contact inside the clearance


def test_reserves_never_stand_in_for_the_gh_contact(model, motion):
    """Reserves stand in for missing muscle: with the clearance law none acts on the head's translation rows, so
    the Hertz contact carries the whole GH force (the head stays in contact), and the reserves are reported."""
    res = solve(model, motion, GH.CLEARANCE, Options(reserves=True))
    gh = model.joints["gh"]
    assert np.all(res.reserves[:, gh.idx_v : gh.idx_v + 3] == 0.0)
    law = res.options.law
    d = np.linalg.norm(res.translation_body_m, axis=1)
    np.testing.assert_allclose(d, law.clearance_m + (np.linalg.norm(res.gh_force_body_N, axis=1) / law.stiffness) ** (1 / law.exponent), atol=1e-15)
    assert np.abs(res.reserves).max() < 1e-3  # a feasible motion needs next to none
    assert list(res.tables()["reserves"].columns) == list(model.v_names)
