"""The ideal GH law: the three GH reaction components are free multipliers; one QP per frame.

The kinematics, paths and Hill forces of a segment's frames are computed at once, then each
frame's QP is solved, warm-started from the last. With ``Options.stability`` (the default) the
reaction is kept inside the glenoid rim's polyhedral cone: rows C f ≥ 0 on the GH multipliers,
which are then the force in the scapula's body axes (so that C is the same at every frame) rather
than in the humerus's.
"""

from __future__ import annotations

import numpy as np

from shoulder.errors import InfeasibleFrame
from shoulder.loadsharing.checks import (
    BOUND_TOLERANCE,
    RIM_TOLERANCE,
    rim_failure,
    check_balance,
    check_bounds,
    reserve_diagnosis,
)
from shoulder.loadsharing.terms import terms_of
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
    zero3, tol = np.zeros(3), options.residual_tolerance_Nm
    b = tau + (passive[:, None, :] @ R)[:, 0]
    # The GH multipliers: the force in the humerus's axes (the unbounded socket), or with the rim rows in the
    # scapula's body axes, whose GH-row block is then R_ghᵀ.
    blocks = study.R_gh[frames.start : frames.stop].transpose(0, 2, 1) if solver.n_cone else np.broadcast_to(np.eye(3), (c, 3, 3))
    solver.assemble(R, active, J_st, R_conoid, blocks, out=A)
    infos = []
    qp, plain = solver.qp, study.emg is None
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
            # Ideal joint: the GH force is free, a tiny cost keeps H positive definite.
            solver.set_cost(1e-10, None if study.emg is None else study.emg[k])
            x, info = solver.solve_arrays(A[i], b[i], out=X[i])
        residual = A[i] @ x - b[i]
        worst = np.abs(residual).max()
        if not worst <= tol:  # also a NaN
            _checks(study, frames, X, infos)  # an earlier frame's failure comes first
            terms = terms_of(tau[i], L[i], R[i], active[i], passive[i], J_st[i], R_conoid[i])
            cone = (solver.cone_rows, np.zeros(solver.n_cone), lambda y: y) if solver.n_cone else None
            check_balance(model, motion, k, residual, info, options, "ideal",
                          lambda: reserve_diagnosis(model, terms, options, blocks[i], zero3, 1e-10, cone=cone))
        study.residual[k] = worst
        infos.append((info.iter, info.status))
        if bar is not None:
            bar.update(1)
    solver.record_last(A[-1], b[-1])
    _checks(study, frames, X, infos)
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
    study.gh_force[sl] = X[:, lay.gh] if solver.n_cone else np.einsum("cij,cj->ci", study.R_gh[sl], X[:, lay.gh])
    study.external(frames, np.einsum("cn,cnbk->cbk", F, W), lines, wrenches)

def _checks(study, frames, X, infos) -> None:
    """The bound and rim checks of the frames solved so far (``infos``), in frame order, done on all at once."""
    solver, motion, count = study.solver, study.motion, len(infos)
    lay = solver.lay
    lo, hi = solver.bounds
    excess = np.maximum(lo - X[:count], X[:count] - hi).max(axis=1, initial=-np.inf)
    bad = np.flatnonzero(~(excess <= BOUND_TOLERANCE))
    if solver.n_cone:
        y = X[:count, lay.gh]
        slack = (y @ solver.cone_rows.T).min(axis=1)
        off = np.flatnonzero(~(slack >= -RIM_TOLERANCE * np.maximum(1.0, np.linalg.norm(y, axis=1))))
        if off.size and (not bad.size or off[0] < bad[0]):
            i = int(off[0])
            raise InfeasibleFrame(rim_failure(study.model, study.options, motion, frames[i], y[i], infos[i][1].name, "ideal"))
    if bad.size:
        check_bounds(solver, X[bad[0]], motion, frames[bad[0]], "ideal", infos[bad[0]][1].name)
