"""The ideal GH law: the three GH reaction components are free multipliers; one QP per frame.

The kinematics, paths and Hill forces of a segment's frames are computed at once, then each
frame's QP is solved, warm-started from the last. With ``Options.rim_cone`` the reaction is
kept inside the glenoid rim's polyhedral cone (rows on the GH multipliers).
"""

from __future__ import annotations

import numpy as np

from shoulder.errors import InfeasibleFrame
from shoulder.joint.glenoid import rim_cone_rows
from shoulder.loadsharing.checks import (
    BOUND_TOLERANCE,
    check_balance,
    check_bounds,
    reserve_diagnosis,
)
from shoulder.loadsharing.options import Options
from shoulder.loadsharing.terms import terms_of
from shoulder.model.model import Model
from shoulder.muscles import lengths_jacobian_and_lines
from shoulder.muscles.hill import force_parts


def solve_ideal(study, frames, bar=None) -> None:
    """The frames of an ideal-law study: kinematics, paths and Hill forces of the frames at once, then one QP each."""
    model, data, motion, options, solver = study.model, study.data, study.motion, study.options, study.solver
    lay, nb, c = solver.lay, len(model.bundles), len(frames)
    (J_st, R_conoid, _, lines), tau, wrenches = study.kinematics(frames, dynamics=True)
    buffers = study.ideal_buffers
    if buffers is None or len(buffers[0]) < c:
        # Allocated once per study (for its longest segment) and reused by every segment: fresh megabytes
        # each time would cost page faults.
        size, W_shape = c, (nb, len(study.setup.body_joints), 6)
        buffers = study.ideal_buffers = (
            np.zeros((size, nb)), np.zeros((size, nb, model.nv)), np.zeros((size, *W_shape)),
            np.zeros((size, solver.nv, lay.n)), np.zeros((size, lay.n)),
        )
    L, R, W, A, X = (buffer[:c] for buffer in buffers)
    for i, k in enumerate(frames):
        L[i], R[i], W[i] = lengths_jacobian_and_lines(model, data, study.q[k])
    velocities = motion.v[frames.start : frames.stop]
    active, passive = force_parts(model.muscle_set.hill, L, (R @ velocities[:, :, None])[:, :, 0])
    eye3, zero3, tol = np.eye(3), np.zeros(3), options.residual_tolerance_Nm
    b = tau + (passive[:, None, :] @ R)[:, 0]
    solver.assemble(R, active, J_st, R_conoid, eye3, out=A)
    cones = [None] * c
    infos = []
    qp, plain = solver.qp, study.emg is None and not solver.n_cone
    for i, k in enumerate(frames):
        if plain and solver.initialised:
            # Only A and b change (solve_arrays' common case, without its bookkeeping).
            qp.update(A=A[i], b=b[i])
            qp.solve()
            results = qp.results
            x = X[i]
            x[:] = results.x
            info = results.info
        else:
            if solver.n_cone:
                cones[i] = _rim_cone(model, options, study.R_gh[k])
            # Ideal joint: the GH force is free (humerus axes), a tiny cost keeps H positive definite.
            solver.set_cost(1e-10, None if study.emg is None else study.emg[k])
            x, info = solver.solve_arrays(A[i], b[i], cone=cones[i], out=X[i])
        residual = A[i] @ x - b[i]
        worst = np.abs(residual).max()
        if not worst <= tol:  # also a NaN
            _checks(study, frames, X, cones, infos)  # an earlier frame's failure comes first
            check_balance(model, motion, k, residual, info, options, "ideal", lambda: reserve_diagnosis(
                model, terms_of(tau[i], L[i], R[i], active[i], passive[i], J_st[i], R_conoid[i]), options, eye3, zero3, 1e-10))
        study.residual[k] = worst
        infos.append((info.iter, info.status))
        if bar is not None:
            bar.update(1)
    solver.record_last(A[-1], b[-1])
    _checks(study, frames, X, cones, infos)
    sl = slice(frames.start, frames.stop)
    study.qp_iterations[sl] = [it for it, _ in infos]
    study.statuses[sl] = [status.name for _, status in infos]
    study.activations[sl] = act = X[:, lay.a]
    study.forces[sl] = F = act * active + passive
    study.thorax[sl] = X[:, lay.st]
    if options.conoid:
        study.conoid[sl] = X[:, lay.conoid.start]
    if options.reserves:
        study.reserves[sl] = X[:, lay.reserves] / np.sqrt(options.reserve_weight)
    study.gh_force[sl] = np.einsum("cij,cj->ci", study.R_gh[sl], X[:, lay.gh])
    study.external(frames, np.einsum("cn,cnbk->cbk", F, W), lines, wrenches)

def _checks(study, frames, X, cones, infos) -> None:
    """The bound and rim-cone checks of the frames solved so far (``infos``), in frame order, done on all at once."""
    solver, motion, count = study.solver, study.motion, len(infos)
    lay = solver.lay
    lo, hi = solver.bounds
    excess = np.maximum(lo - X[:count], X[:count] - hi).max(axis=1, initial=-np.inf)
    bad = np.flatnonzero(~(excess <= BOUND_TOLERANCE))
    if not bad.size and not solver.n_cone:
        return
    for i in range(bad[0] + 1 if bad.size else count):
        k, status = frames[i], infos[i][1].name
        if bad.size and i == bad[0]:
            check_bounds(solver, X[i], motion, k, "ideal", status)
        if cones[i] is not None:
            C, l = cones[i]
            y = X[i, lay.gh]
            if np.min(C @ y - l) < -1e-6 * max(1.0, np.linalg.norm(y)):
                raise InfeasibleFrame(
                    f"frame {k} (t = {motion.t[k]:.4g} s), ideal with the rim cone: no activations in [0, 1] keep the GH "
                    f"reaction inside the glenoid rim (ProxSuite status {status}); a larger cap, a smaller "
                    "rim_cone_max_ratio margin or fewer external loads would help"
                )


def _rim_cone(model: Model, options: Options, R_gh) -> tuple[np.ndarray, np.ndarray]:
    """The rim cone's rows (C_gh, l) on the ideal GH reaction of a frame (shoulder.joint.glenoid)."""
    C, l, _ = rim_cone_rows(
        options.rim_cone, R_gh, np.asarray(model.isb_frames["scapula"].rotation),
        facets=options.rim_cone_facets, max_ratio=options.rim_cone_max_ratio,
    )
    return C, l
