"""The clearance GH law: the head is free in the glenoid, held by the Hertz contact; a sequence of QPs per frame.

The Hertz force is linearised about the current head displacement d_k, f ≈ f_k + K_c Δd,
with Δd a variable of the QP; the geometry (paths, R, τ_ID) is re-evaluated at d_k, and the
iteration goes on until |Δd| and the equilibrium residual are below tolerance. A segment's
first frame starts from the ideal solution mapped through the inverse Hertz law; the others,
by default, from the segment's previous head positions extrapolated (``Options.hertz_start``).
A secant (Broyden) model of the geometry's answer to d joins K_c, and a frame's later QPs keep
its first A (chord steps). docs/loadsharing.md has the measurements behind each choice.

With ``Options.stability`` the contact point must stay on the cap: the linearised force f_k + K_c Δd
must lie inside the rim's polyhedral cone, C (f_k + K_c Δd) ≥ 0, rows on Δd of the Hertz QP (C the
facets' inward normals and the axis, :func:`shoulder.loadsharing.qp.rim_rows`). At convergence Δd → 0
and the rows hold for the Hertz force itself (checked).
"""

from __future__ import annotations

import numpy as np

from shoulder.errors import InfeasibleFrame
from shoulder.loadsharing.checks import RIM_TOLERANCE, check_balance, check_bounds, reserve_diagnosis, rim_failure
from shoulder.loadsharing.options import HertzStart
from shoulder.loadsharing.terms import evaluate

_EXTRAPOLATION_POINTS = 4
"""Converged head positions the next frame's start is extrapolated from (a cubic: measured fastest, docs)."""

_EXTRAPOLATION = {k: np.array(c) for k, c in {1: (1.0,), 2: (-1.0, 2.0), 3: (1.0, -3.0, 3.0), 4: (-1.0, 4.0, -6.0, 4.0)}.items()}

_SECANT_MIN_STEP = 1e-9
"""Steps (m) below which the secant model is not updated: the GH-row residual it divides by |Δd| is then
mostly rounding, and dividing it by a tiny step would blow 1e-14 differences (ProxSuite's results vary at
that level with the memory layout of the process) up into different iteration paths."""

_CHORD_FRACTION = 0.3
"""A chord QP (see :meth:`StaticOptimisation.solve_chord`) is kept when its true linear residual is below this
fraction of the residual tolerance; otherwise the QP is solved again with its own A (measured: docs)."""


def _extrapolate(history) -> np.ndarray:
    """The next value of an evenly sampled smooth sequence: the polynomial through its last points (oldest first)."""
    return _EXTRAPOLATION[len(history)] @ np.array(history)


def solve_clearance(study, frames, bar=None) -> None:
    """The frames of a clearance-law study (a :class:`~shoulder.loadsharing.study.Study`): per frame, the
    Hertz iteration of QPs and geometry evaluations."""
    setup = study.setup
    # The scapula and clavicle do not move with d: their constraint rows are those of the motion's configuration.
    (J_st, R_conoid, lengths, lines), _, _ = study.kinematics(frames, dynamics=False)
    forces_W = np.zeros((len(frames), len(setup.body_joints), 6))
    load_wrenches = np.zeros((len(frames), len(setup.body_joints), 6)) if study.loads else None
    for i, k in enumerate(frames):
        target = None if study.emg is None else study.emg[k]
        constraints = (J_st[i], R_conoid[i], float(lengths[i]), lines[i])
        d, qp_count = _start(study, k, constraints, target)
        study.hertz.set_frame(J_st[i], R_conoid[i], gh_cost=2.0 * study.options.proximal_weight, emg_target=target)
        d, f, terms, x_h, residual, info, hertz_iterations, qp_more = _iterate(study, k, d, constraints)
        study.capture(k)
        study.history = (study.history + [d])[-_EXTRAPOLATION_POINTS:]
        F = _store(study, k, d, f, terms, x_h, residual)
        forces_W[i] = (F @ terms.W.reshape(len(F), -1)).reshape(forces_W.shape[1:])
        if load_wrenches is not None:
            load_wrenches[i] = terms.load_wrenches
        study.iterations[k] = hertz_iterations
        study.qp_iterations[k] = qp_count + qp_more
        study.statuses[k] = info.status.name
        if bar is not None:
            bar.update(1)
    study.external(frames, forces_W, lines, load_wrenches)


def _start(study, k, constraints, target):
    """The head displacement (3,) the Hertz iteration of frame k starts from, and the QP iterations that took."""
    model, motion, options, solver = study.model, study.motion, study.options, study.solver
    if study.history and options.hertz_start is HertzStart.EXTRAPOLATED:
        return _extrapolate(study.history), 0
    if study.history and options.hertz_start is HertzStart.PREVIOUS:
        return study.history[-1].copy(), 0
    zero3 = np.zeros(3)
    terms = evaluate(model, study.data, study.setup, study.q[k], motion.v[k], motion.a[k], study.loads, constraints)
    # Ideal joint: the GH force is free (humerus axes; with the rim rows, scapula body axes), a tiny cost keeps
    # H positive definite.
    block = study.R_gh[k].T if solver.n_cone else np.eye(3)
    solver.matrices(terms, gh_block=block, gh_bias=zero3, gh_cost=1e-10, emg_target=target)
    x, residual, info = solver.solve_built()
    cone = (solver.cone_rows, np.zeros(solver.n_cone), lambda y: y) if solver.n_cone else None
    check_balance(model, motion, k, residual, info, options, "ideal (the Hertz iteration's start)",
                  lambda: reserve_diagnosis(model, terms, options, block, zero3, 1e-10, cone=cone))
    check_bounds(solver, x, motion, k, "ideal")
    # The ideal reaction through the inverse law.
    y = x[solver.lay.gh]
    return options.law.displacement_for(y if solver.n_cone else study.R_gh[k] @ y), info.iter


def _iterate(study, k, d, constraints):
    """The Hertz iteration of frame k from the head displacement d: QPs until |Δd| and the residual are small.

    Returns (d, f, terms, x, residual, ProxSuite info, Hertz iterations, QP iterations) at convergence.
    """
    model, data, motion, options, setup, hertz = study.model, study.data, study.motion, study.options, study.setup, study.hertz
    lay, gh_rows, contact, hertz_cost = hertz.lay, hertz.gh_rows, options.law, 2.0 * options.proximal_weight
    rim, rim_binds = study.rim, False
    q, v, a = study.q[k], motion.v[k], motion.a[k]
    R_ghT = study.R_gh[k].T
    x_h = step = info = None
    step_max, qp_count, hertz_iterations = np.inf, 0, 0
    while True:
        q[study.gh_q] = d
        terms = evaluate(model, data, setup, q, v, a, study.loads, constraints)
        f, K_c = contact.force(d)
        if not any(f.tolist()):  # (a numpy reduction costs more than three floats)
            raise InfeasibleFrame(
                f"frame {k} (t = {motion.t[k]:.4g} s): the humeral head lost contact with the glenoid "
                f"(|d| = {1e3 * np.linalg.norm(d):.3f} mm ≤ clearance) after {hertz_iterations} Hertz iteration(s)"
            )
        # Variables: Δd in mm (glenoid axes); force on the humerus in humerus axes.
        bias = R_ghT @ f
        hertz.set_muscles(terms, bias)
        if x_h is not None:  # the last QP's solution, checked at the updated head position (Δd = 0)
            x_h[lay.gh] = 0.0
            residual = hertz.residual(x_h)
            if step_max < options.tolerance_m and np.abs(residual).max() < options.residual_tolerance_Nm:
                if rim is not None and not np.min(rim @ f) >= -RIM_TOLERANCE * np.linalg.norm(f):
                    raise InfeasibleFrame(rim_failure(model, options, motion, k, f, info.status.name, "clearance"))
                return d, f, terms, x_h, residual, info, hertz_iterations, qp_count
            # The QP's linear model predicted a zero residual: what it missed on the GH rows along the step
            # is (to first order) the geometry's answer to d, which Broyden's update adds to the secant model.
            # (Not while the rim binds: the update then mixes the rim row's answer into the GH rows' model, and
            # the iteration oscillated, converging to 1e-7 m only; without it the steps shrink ~25× per QP.)
            if step_max >= _SECANT_MIN_STEP and not rim_binds:
                study.secant += residual[gh_rows, None] * (step / (step @ step))
        block = (R_ghT @ K_c + study.secant) * 1e-3
        hertz.set_gh_block(block)
        cone = None
        if rim is not None:  # C (f + K_c Δd) ≥ 0, Δd in mm
            cone = (rim @ K_c * 1e-3, -(rim @ f), lambda dx, f=f, K_c=K_c: f + K_c @ (1e-3 * dx))
        if hertz_iterations == options.max_iterations:
            last = "not evaluated" if x_h is None else f"{np.max(np.abs(residual)):.3g} N·m"
            raise InfeasibleFrame(
                f"frame {k} (t = {motion.t[k]:.4g} s): the Hertz iteration did not converge in {options.max_iterations} "
                f"QPs: last |Δd| = {1e3 * step_max:.3g} mm, equilibrium residual at the last head position {last}"
            )
        if hertz_iterations:
            # Later QPs of a frame keep the first one's A (a chord step: ProxSuite then reuses its
            # factorisation) and move the difference to b about the last solution; the true linear
            # residual decides whether that was close enough, or the QP is solved again with the new A.
            if cone is not None:
                hertz.set_cone(l=cone[1])
            x_h, lin_residual, info = hertz.solve_chord(x_h)
            if not np.abs(lin_residual).max() <= _CHORD_FRACTION * options.residual_tolerance_Nm:
                qp_count += info.iter
                if cone is not None:
                    hertz.set_cone(cone[0])
                x_h, lin_residual, info = hertz.solve_built()
        else:
            if cone is not None:
                hertz.set_cone(cone[0], cone[1])
            x_h, lin_residual, info = hertz.solve_built()
        hertz_iterations += 1
        rim_binds = cone is not None and hertz.cone_slack(x_h).min() <= 1e-6 * np.linalg.norm(f)
        check_balance(model, motion, k, lin_residual, info, options, f"clearance (QP {hertz_iterations})",
                      lambda: reserve_diagnosis(model, terms, options, block, bias, hertz_cost, cone=cone))
        check_bounds(hertz, x_h, motion, k, f"clearance (QP {hertz_iterations})")
        qp_count += info.iter
        step = 1e-3 * x_h[lay.gh]
        step_max = max(map(abs, step.tolist()))
        d = d + step


def _store(study, k, d, f, terms, x_h, residual) -> np.ndarray:
    """Frame k's converged outputs into the study's arrays; returns the bundle forces (nb,) N."""
    lay, options = study.hertz.lay, study.options
    study.translation[k] = d
    study.gh_force[k] = f
    study.activations[k] = act = x_h[lay.a]
    study.forces[k] = F = act * terms.active + terms.passive
    study.thorax[k] = x_h[lay.st]
    if options.conoid:
        study.conoid[k] = x_h[lay.conoid.start]
    if options.reserves:
        study.reserves[k] = x_h[lay.reserves] / np.sqrt(options.reserve_weight)
    study.residual[k] = np.abs(residual).max()
    return F
