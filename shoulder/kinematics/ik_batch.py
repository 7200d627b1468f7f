"""Inverse kinematics of many frames at once: the same Gauss-Newton/KKT steps as :mod:`shoulder.ik`, as arrays.

``solve_ik(..., method="batch")``: every ``stride``-th frame (a key frame) is solved in order,
each warm-started from the last key frame (:meth:`shoulder.kinematics.ik._Solver.solve_frame`); the frames
between two key frames start from the geodesic interpolation of their configurations
(``pin.interpolate``) and are then solved together: each step linearises every unfinished frame
(one Pinocchio ``computeJointJacobians`` per frame) and solves all their KKT systems as one
batch of array operations, which is where the per-frame time of the sequential loop goes. A frame
is finished, as in the sequential solve, when its step is below ``step_tol`` or shrinks tenfold
below 30 ``step_tol``, and it then gets the same second-order correction of the constraint. A frame
whose step would cross a hinge's range, or that does not converge, is solved again by the
sequential method from its key frame's solution. The results agree with the sequential solve to
the step tolerance (``tests/test_ik.py``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = ["solve_frames_batched"]


def _linearise_all(solver, qs, Wm, sy):
    """Batched :meth:`shoulder.kinematics.ik._Solver.linearise`: r (m, 3k), J (m, 3k, nf), φ (m, 2), G (m, 2, nf)."""
    pm, pd = solver.pm, solver.pd
    m = len(qs)
    H = np.empty((m, len(solver.joints), 4, 4))
    Jw = np.empty((m, 6, pm.nv))
    for i, q in enumerate(qs):
        pin.computeJointJacobians(pm, pd, q)
        oMi = pd.oMi
        for a, jj in enumerate(solver.joints):
            H[i, a] = oMi[jj].homogeneous
        Jw[i] = pd.J
    P = (H[:, solver.jidx, :3] @ solver.local4[None, :, :, None])[..., 0]  # (m, T, 3)
    rows = np.broadcast_to(solver._rows0, (m, *solver._rows0.shape)).copy()
    rows[:, :, solver._ra, solver._rb] = P[:, :, solver._rc] * solver._rs
    JT = Jw[:, None] @ solver.T_joint[None]  # (m, J, 6, nf)
    Jp = rows @ JT[:, solver.jidx]  # (m, T, 3, nf)
    nm, k, nf = solver.nt - 2, solver.k, solver.nf
    r = (Wm @ P[:, :nm] - sy).reshape(m, 3 * k)
    J = (Wm @ Jp[:, :nm].reshape(m, nm, -1)).reshape(m, 3 * k, nf)
    c = solver.contacts
    d = P[:, nm:] - c.centre
    dd = d * d
    rho = np.sqrt(dd.sum(axis=2))
    sigma = np.sqrt(dd @ c.inv_radii_sq)
    phi = rho * (1.0 - 1.0 / sigma)
    alpha, beta = (1.0 - 1.0 / sigma) / rho, rho / sigma**3
    grad = d * (beta[..., None] * c.inv_radii_sq + alpha[..., None])
    G = np.einsum("mka,mkaf->mkf", grad, Jp[:, nm:])
    return r, J, phi, G


def solve_frames_batched(solver, q_first, y, w, *, stride=10, max_iterations=30, step_tol=1e-4):
    """Solve frames y (n, k, 3) with weights w (n, k) from the solved frame 0 ``q_first``.

    Returns (q (n, nq), iterations (n,)). The clavicle's held axial rotation is not applied here.
    """
    pm = solver.pm
    n = len(y)
    q = np.empty((n, pm.nq))
    iterations = np.zeros(n, int)
    keys = list(range(0, n, stride)) + ([n - 1] if (n - 1) % stride else [])
    q[0] = q_first
    for a, b in zip(keys[:-1], keys[1:]):
        start = pin.integrate(pm, q[a], pin.difference(pm, q[keys[max(keys.index(a) - 1, 0)]], q[a])) if a > 0 else q[a]
        q[b], iterations[b], _ = solver.solve_frame(start, y[b], w[b])
        for i in range(a + 1, b):
            q[i] = pin.interpolate(pm, q[a], q[b], (i - a) / (b - a))
    todo = np.array([i for i in range(n) if i not in set(keys)], int)
    if not len(todo):
        return q, iterations
    s = solver.sw[None] * np.sqrt(w[todo])  # (m, k)
    Wm_all = solver.mean[None] * s[:, :, None]
    sy_all = s[:, :, None] * y[todo]
    nf = solver.nf
    damping = np.eye(nf)
    last = np.full(len(todo), np.inf)
    active = np.arange(len(todo))
    fallback = []
    bounds = solver.bounds
    for it in range(max_iterations):
        if not len(active):
            break
        idx = todo[active]
        r, J, phi, G = _linearise_all(solver, q[idx], Wm_all[active], sy_all[active])
        Jt = np.swapaxes(J, 1, 2)
        H = Jt @ J
        H += (1e-10 * (np.trace(H, axis1=1, axis2=2) / nf + 1e-6))[:, None, None] * damping
        m = len(active)
        K = np.zeros((m, nf + 2, nf + 2))
        K[:, :nf, :nf], K[:, nf:, :nf], K[:, :nf, nf:] = H, G, np.swapaxes(G, 1, 2)
        rhs = np.concatenate([-(Jt @ r[..., None])[..., 0], -phi], axis=1)
        dx = np.linalg.solve(K, rhs[..., None])[:, :nf, 0]
        big = np.abs(dx).max(axis=1)
        dx *= np.minimum(1.0, 0.3 / np.maximum(big, 1e-300))[:, None]
        steps = dx @ solver.T.T  # (m, nv)
        keep = np.ones(m, bool)
        for a_, i in enumerate(idx):
            q_new = pin.integrate(pm, q[i], steps[a_])
            if any(q_new[iq] < lo - 1e-12 or q_new[iq] > hi + 1e-12 for _, iq, lo, hi in bounds):
                fallback.append(i)  # a hinge bound: the sequential solve pins it
                keep[a_] = False
                continue
            q[i] = q_new
            iterations[i] = it + 1
            if big[a_] < step_tol or (big[a_] < 30.0 * step_tol and big[a_] < 0.1 * last[active[a_]]):
                q[i] = solver._correct(q[i], G[a_])
                keep[a_] = False
        last[active] = big
        active = active[keep]
    fallback.extend(todo[active].tolist())  # not converged
    for i in sorted(set(fallback)):
        key = max(k for k in keys if k < i)
        q[i], iterations[i], _ = solver.solve_frame(q[key], y[i], w[i])
    return q, iterations
