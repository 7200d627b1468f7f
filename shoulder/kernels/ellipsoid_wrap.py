"""Wrapping over an ellipsoid (the thorax): the numpy reference of the compiled ``ellipsoid.c``.

The cord wraps where the segment PS enters the ellipsoid; the wrapped path is straight to T1, a
geodesic on the surface to T2, straight to S, found by damped Newton over a Chebyshev curve
(:func:`wrap_ellipsoid`; docs/wrapping.md). The common parts of every wrap are in :mod:`.wrapping`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from shoulder.kernels.wrap_common import SURFACE_TOL, T_CLAMP, WrapResult, _per_row, _plane_basis, _rows

# ----------------------------------------------------------------------------- ellipsoid


@lru_cache(maxsize=8)
def _chebyshev(n_nodes):
    """Chebyshev–Lobatto nodes t on [0, 1] (t[0] = 0, t[-1] = 1), d/dt matrix and Clenshaw–Curtis weights."""
    N = n_nodes - 1
    k = np.arange(n_nodes)
    x = np.cos(np.pi * k / N)
    c = np.where((k == 0) | (k == N), 2.0, 1.0) * (-1.0) ** k
    X = x[:, None] - x[None, :]
    D = np.outer(c, 1.0 / c) / (X + np.eye(n_nodes))
    D -= np.diag(D.sum(axis=1))
    theta = np.pi * k / N
    w = np.zeros(n_nodes)
    v = np.ones(N - 1)
    inner = theta[1:-1]
    if N % 2 == 0:
        w[0] = w[N] = 1.0 / (N**2 - 1)
        for j in range(1, N // 2):
            v -= 2.0 * np.cos(2 * j * inner) / (4 * j**2 - 1)
        v -= np.cos(N * inner) / (N**2 - 1)
    else:
        w[0] = w[N] = 1.0 / N**2
        for j in range(1, (N - 1) // 2 + 1):
            v -= 2.0 * np.cos(2 * j * inner) / (4 * j**2 - 1)
    w[1:-1] = 2.0 * v / N
    t = (1.0 - x) / 2.0  # x = 1 − 2t: d/dt = −2 d/dx, dt = −dx/2
    for a in (t, w):
        a.setflags(write=False)
    Dt = -2.0 * D
    Dt.setflags(write=False)
    wt = w / 2.0
    wt.setflags(write=False)
    return t, Dt, wt


# The surface curve, on the unit sphere D⁻¹ makes of the ellipsoid, in the frame (e1, e2, e3) of the
# plane section (e1 = P̂', S' in the (e1, e2) half-plane): w(λ, β) = (cos β cos λ, cos β sin λ, sin β),
# λ linear in t from λ1 to λ2, β the polynomial through β_0 … β_{N−1} at the Chebyshev nodes. At node q
# the velocity is V = M (d w_λ + b w_β), d = λ2 − λ1, b = (D β)_q, M = D [e1 e2 e3]; the arc is Σ c_q |V_q|.
# The local unknowns of node q are u = (λ_q, β_q, d, b_q), linear in y = (λ1, λ2, β_0 … β_{N−1}). The
# frame vectors below are the derivatives of V in u, written in the basis
# (cβ cλ, cβ sλ, sβ cλ, sβ sλ, cβ, sβ) with coefficients 1, d or b (the derivatives of w of order 3 reduce
# to lower ones: w_λλλ = w_λββ = −w_λ, w_ββ = −w, w_βββ = −w_β).
_BASIS = ("cc", "cs", "sc", "ss", "c", "s")
_W = {  # frame vectors as {basis: (x, y, z) coefficients}
    "w": {"cc": (1, 0, 0), "cs": (0, 1, 0), "s": (0, 0, 1)},
    "wl": {"cs": (-1, 0, 0), "cc": (0, 1, 0)},
    "wb": {"sc": (-1, 0, 0), "ss": (0, -1, 0), "c": (0, 0, 1)},
    "wll": {"cc": (-1, 0, 0), "cs": (0, -1, 0)},
    "wlb": {"ss": (1, 0, 0), "sc": (0, -1, 0)},
    "wllb": {"sc": (1, 0, 0), "ss": (0, 1, 0)},
}
_STACK = (  # S_k = Σ (coefficient ∈ {1, d, b}, sign, frame vector)
    (("d", 1, "wl"), ("b", 1, "wb")),  # 0: V
    (("d", 1, "wll"), ("b", 1, "wlb")),  # 1: V_λ
    (("d", 1, "wlb"), ("b", -1, "w")),  # 2: V_β
    (("1", 1, "wl"),),  # 3: V_d
    (("1", 1, "wb"),),  # 4: V_b
    (("d", -1, "wl"), ("b", 1, "wllb")),  # 5: V_λλ
    (("d", 1, "wllb"), ("b", -1, "wl")),  # 6: V_λβ
    (("1", 1, "wll"),),  # 7: V_λd
    (("1", 1, "wlb"),),  # 8: V_λb = V_βd
    (("1", -1, "w"),),  # 9: V_βb = −w; V_ββ = −V; V_dd = V_db = V_bb = 0
)
# Second derivatives V̂·V_ab of the local 4×4 Hessian, as (index into V̂·S_k, sign); (a, b) ∈ (λ, β, d, b).
_IDX = np.array([[5, 6, 7, 8], [6, 0, 8, 9], [7, 8, 0, 0], [8, 9, 0, 0]])
_SGN = np.array([[1.0, 1, 1, 1], [1, -1, 1, 1], [1, 1, 0, 0], [1, 1, 0, 0]])


@lru_cache(maxsize=8)
def _ellipsoid_tables(n_nodes):
    """Constant tables of the N-node curve: y → u map, gradient and Hessian assembly, frame coefficients."""
    N = n_nodes
    t, Dt, c = _chebyshev(N)
    A = np.zeros((N + 2, N, 5))  # u_q = (λ_q, β_q, 1, d, b_q) = y @ A (+ 1 in slot 2)
    A[0, :, 0], A[1, :, 0] = 1.0 - t, t
    A[2 + np.arange(N), np.arange(N), 1] = 1.0
    A[0, :, 3], A[1, :, 3] = -1.0, 1.0
    A[2:, :, 4] = Dt.T
    one = np.zeros((N, 5))
    one[:, 2] = 1.0
    A4 = A[:, :, [0, 1, 3, 4]]  # (N+2, N, 4): the active local unknowns
    Kg = np.einsum("iqa,q->qai", A4, c).reshape(4 * N, N + 2)
    K = np.einsum("iqa,jqb,q->qabij", A4, A4, c).reshape(16 * N, (N + 2) ** 2)
    C = np.zeros((3, 6, 10, 3))  # (coefficient 1/d/b, basis, stack, frame component)
    for k, terms in enumerate(_STACK):
        for coef, sign, name in terms:
            for basis, vec in _W[name].items():
                C[{"1": 0, "d": 1, "b": 2}[coef], _BASIS.index(basis), k] += sign * np.array(vec, float)
    J0 = np.zeros((N + 2, N))  # dy/dz but for the four entries of the ends
    J0[3 : N + 1, 2:N] = np.eye(N - 2)
    out = (A.reshape(N + 2, 5 * N), one.reshape(5 * N), Kg, K, C.reshape(180, 3), J0, c)
    for a in out:
        a.setflags(write=False)
    return out


@dataclass(frozen=True)
class EllipsoidState:
    """Opaque warm start of :func:`wrap_ellipsoid`: the optimisation variables per row.

    ``z`` (n, n_nodes): (μ, ν, β_1 … β_{N−2}) of the rows that wrapped, NaN for the others;
    ``hinv`` (n, n_nodes, n_nodes): the inverse Hessian there, used as the first iteration matrix.
    Pass the ``state`` of one call as ``initial`` to the next call for the same rows.
    """

    z: np.ndarray
    hinv: np.ndarray


class _Ellipsoid:
    """Length, gradient and Hessian of the wrapped path in z = (μ, ν, β_1 … β_{N−2}), for the wrapping rows.

    T1 is kept on P's horizon (w·P' = 1, angle μ round it) and T2 on S's (angle ν), so the straight parts
    are tangent and never cut the ellipsoid: λ1 = atan(tan α_p cos μ), β_0 = asin(sin α_p sin μ), and
    λ2 = φ − atan(tan α_s cos ν), β_{N−1} = asin(sin α_s sin ν). The straight part from P has squared
    length |Q0 + cos μ Q1 + sin μ Q2|², a quadratic form in (1, cos μ, sin μ); the same for S.
    """

    def __init__(self, M, alpha, phi, frozen, n_nodes):
        N = self.N = n_nodes
        self.A, self.one, self.Kg, self.K, C, self.J0, self.c = _ellipsoid_tables(N)
        n = len(M)
        self.phi = phi
        self.CM = (C @ np.swapaxes(M, 1, 2)[:, None]).reshape(n, 18, 30)  # frame stack → physical
        sa, ca = np.sin(alpha), np.cos(alpha)
        self.sa, self.ta, self.sca, self.scca, self.sa2 = sa, sa / ca, sa * ca, sa * ca * ca, 2.0 * sa * sa
        cphi, sphi = np.cos(phi)[:, None, None], np.sin(phi)[:, None, None]
        # Per end, in the frame: (own direction, toward the other end in the plane, e3), scaled by (cos α − σ, sin α, sin α).
        ends = np.empty((n, 2, 3, 3))
        ends[:, 0] = np.eye(3)
        ends[:, 1] = cphi * _END_C + sphi * _END_S + _END_1
        Q = (ends @ np.swapaxes(M, 1, 2)[:, None]) * np.stack([ca - 1.0 / ca, sa, sa], axis=-1)[..., None]
        self.G = Q @ np.swapaxes(Q, -1, -2)  # Gram (n, 2, 3, 3) of (Q0, Q1, Q2)
        self.frozen = frozen
        self.any_frozen = bool(frozen.any())
        self.keep = ~(frozen[:, :, None] | frozen[:, None, :])
        self.fdiag = frozen[:, :, None] * np.eye(N)
        self.jrows = (np.array([0, 2, 1, N + 1]), np.array([0, 0, 1, 1]))

    def evaluate(self, z, order):
        """At z (n, N): length, arc, T1, T2; with order ≥ 1 also the gradient (n, N), with 2 the Hessian (n, N, N)."""
        N, n = self.N, len(z)
        trig = np.cos(z[:, :2, None] * (0.0, 1.0, 1.0) + (0.0, -np.pi / 2, 0.0))  # (n, 2, [1, sin, cos])
        so, co = trig[..., 1], trig[..., 2]
        ssa = self.sa * so
        y = np.empty((n, N + 2))
        y[:, :2] = np.arctan(self.ta * co)
        y[:, 1] = self.phi - y[:, 1]
        y[:, 3 : N + 1] = z[:, 2:]
        y[:, [2, N + 1]] = np.arcsin(ssa)
        U = (y @ self.A + self.one).reshape(n, N, 5)  # (λ_q, β_q, 1, d, b_q)
        sc = np.sin(U[..., :2, None] + (0.0, np.pi / 2))  # (n, N, [λ, β], [sin, cos])
        B = np.empty((n, N, 6))
        B[..., :4] = (sc[..., 1, ::-1, None] * sc[..., 0, None, ::-1]).reshape(n, N, 4)
        B[..., 4:] = sc[..., 1, ::-1]
        Bp = (U[..., 2:, None] * B[..., None, :]).reshape(n, N, 18)
        S = (Bp @ self.CM).reshape(n, N, 10, 3)  # the physical stack at the nodes
        # The straight parts: E(ω) = m G m, m = (1, cos ω, sin ω); e = √E.
        m = trig[..., [0, 2, 1]]
        Gm = (self.G @ m[..., None])[..., 0]  # (n, 2, 3)
        e = np.sqrt(np.maximum(np.einsum("...i,...i->...", m, Gm), 1e-300))
        T1, T2 = -S[:, 0, 9], -S[:, N - 1, 9]
        if order == 0:
            arc = np.sqrt(np.einsum("...i,...i->...", S[..., 0, :], S[..., 0, :])) @ self.c
            return e[:, 0] + arc + e[:, 1], arc, T1, T2
        if order == 1:
            R = (S[..., :5, :] @ S[..., 0, :, None])[..., 0]  # (n, N, 5): S_k · V
        else:
            R = S @ np.swapaxes(S[..., :5, :], -1, -2)  # (n, N, 10, 5): S_k · S_l
            R, Rfull = R[..., 0], R
        speed = np.sqrt(R[..., 0])
        arc = speed @ self.c
        inv = 1.0 / speed
        r = R * inv[..., None]  # V̂·S_k
        g4 = r[..., 1:5]
        gy = g4.reshape(n, 4 * N) @ self.Kg
        rho2 = 1.0 - ssa * ssa
        inv_rho2 = 1.0 / rho2
        inv_rho = np.sqrt(inv_rho2)
        d1 = np.empty((n, 2, 2))  # [end][dλ/dω, dβ/dω]
        d1[..., 0] = -self.sca * so * inv_rho2
        d1[:, 1, 0] *= -1.0
        d1[..., 1] = self.sa * co * inv_rho
        dm = trig * (0.0, -1.0, 1.0)  # dm/dω = (0, −sin, cos)
        e1 = np.einsum("...i,...i->...", dm, Gm) / e
        g = np.empty((n, N))
        g[:, :2] = np.einsum("nek,nek->ne", gy[:, self.jrows[0]].reshape(n, 2, 2), d1) + e1
        g[:, 2:] = gy[:, 3 : N + 1]
        if self.any_frozen:
            g[self.frozen] = 0.0
        length = e[:, 0] + arc + e[:, 1]
        if order == 1:
            return length, arc, T1, T2, g, None
        H4 = (Rfull[..., 1:5, 1:5] - g4[..., :, None] * g4[..., None, :]) * inv[..., None, None] + r[..., _IDX] * _SGN
        Hy = (H4.reshape(n, 16 * N) @ self.K).reshape(n, N + 2, N + 2)
        d2 = np.empty((n, 2, 2))
        d2[..., 0] = -self.sca * co * (rho2 + self.sa2 * so * so) * inv_rho2 * inv_rho2
        d2[:, 1, 0] *= -1.0
        d2[..., 1] = -self.scca * so * inv_rho2 * inv_rho
        e2 = (-np.einsum("...i,...i->...", m, Gm) + np.einsum("...i,...i->...", m[..., :1], Gm[..., :1])
              + np.einsum("...i,...ij,...j->...", dm, self.G, dm) - e1 * e1) / e
        J = np.repeat(self.J0[None], n, axis=0)
        J[:, self.jrows[0], self.jrows[1]] = d1.reshape(n, 4)
        H = np.swapaxes(J, 1, 2) @ Hy @ J
        H[:, [0, 1], [0, 1]] += np.einsum("nek,nek->ne", gy[:, self.jrows[0]].reshape(n, 2, 2), d2) + e2
        if self.any_frozen:
            H = H * self.keep + self.fdiag
        return length, arc, T1, T2, g, H


_END_C = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, 0]])
_END_S = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, 0]])
_END_1 = np.array([[0.0, 0, 0], [0, 0, 0], [0, 0, 1]])

WARM_MAX_STEP = 0.1
"""A warm-started row whose first Newton step exceeds this (rad) restarts from the cold start."""

STALE_RATIO = 0.1
"""A row iterating on a previous call's Hessian gets a fresh one when its step shrinks by less than this."""


def _inverse_hessian(H):
    """H⁻¹ per row, H made positive definite (|eigenvalues|) where it is not."""
    try:
        np.linalg.cholesky(H)
        return np.linalg.inv(H)
    except np.linalg.LinAlgError:
        ev, V = np.linalg.eigh(H)
        ev = np.maximum(np.abs(ev), 1e-8 * np.max(np.abs(ev), axis=1, keepdims=True) + 1e-300)
        return (V / ev[:, None, :]) @ np.swapaxes(V, 1, 2)


def _solve(geo, z, Hinv, warm, tol_angle, max_iter):
    """Newton from z; returns (length, arc, T1, T2, z, H⁻¹) at the first iterate whose step is below tol_angle.

    Warm rows start on the Hessian inverse of the previous call (a chord method, contracting like the
    change of the Hessian) and get a fresh Hessian where that contracts by less than STALE_RATIO per
    step; cold rows use a fresh Hessian every step. Steps larger than 0.01 rad are backtracked (Armijo).
    """
    n = len(z)
    fresh = ~warm
    done = np.zeros(n, bool)
    prev = np.full(n, np.inf)
    for it in range(max_iter + 1):
        L, arc, T1, T2, g, H = geo.evaluate(z, 2 if fresh.any() else 1)
        if it == max_iter:
            break
        if fresh.any():
            Hinv[fresh] = _inverse_hessian(H[fresh]) if not fresh.all() else _inverse_hessian(H)
        dz = -(Hinv @ g[..., None])[..., 0]
        if geo.any_frozen:
            dz[geo.frozen] = 0.0
        size = np.max(np.abs(dz), axis=1)
        done |= size < tol_angle
        if done.all():
            break
        if it == 0 and warm.any():
            far = warm & ~done & ~(size <= WARM_MAX_STEP)  # NaN steps included
            if far.any():  # back to the cold start, with a fresh Hessian; these rows lose one iteration
                z[far], dz[far], size[far] = 0.0, 0.0, 0.0
                fresh |= far
        # The chord step is good to about (step)²·(change of the Hessian): beyond 1e-4 rad, or where it
        # contracts by less than STALE_RATIO, the next steps take a fresh Hessian.
        fresh |= ~(size <= (1e-4 if it == 0 else STALE_RATIO * prev))
        prev = size
        dz[done] = 0.0
        dz *= np.minimum(1.0, 0.3 / np.maximum(size, 1e-300))[:, None]
        big = size > 1e-2
        if big.any():  # Armijo backtracking where the step is not small
            slope = np.einsum("ij,ij->i", g, dz)
            alpha = np.ones(n)
            for _ in range(8):
                Lt = geo.evaluate(z + alpha[:, None] * dz, 0)[0]
                bad = big & ~(Lt <= L + 1e-4 * alpha * slope + 1e-15)
                if not bad.any():
                    break
                alpha[bad] *= 0.5
            else:
                alpha[bad] = 0.0
            dz *= alpha[:, None]
        z = z + dz
    return L, arc, T1, T2, z, Hinv


def wrap_ellipsoid(
    p,
    s,
    radii,
    *,
    tol=1e-10,
    surface_tol=SURFACE_TOL,
    n_nodes=9,
    max_iter=40,
    initial=None,
) -> WrapResult:
    """Shortest path from P to S outside an ellipsoid centred at the origin (numerical).

    The cord wraps where the segment PS enters the ellipsoid (exact, closed form: the
    map D⁻¹, D = diag(radii), sends the ellipsoid to the unit sphere and segments to
    segments). The wrapped path is straight to T1, a geodesic on the surface to T2,
    straight to S. The surface curve is a Chebyshev polynomial in latitude against a
    linear longitude on the unit sphere mapped by D, its length a Clenshaw–Curtis sum,
    and the total length is minimised by damped Newton (analytic gradient and Hessian)
    over the tangent points and the curve, for all rows at once, starting from the
    plane section through P, S and the centre, or from ``initial`` (docs/wrapping.md).

    Parameters
    ----------
    p, s : array_like, shape (n, 3)
        End points, m, in the ellipsoid's frame.
    radii : array_like, shape (n, 3) or (3,)
        Semi-axes along x, y, z, m.
    tol : float
        Newton stops at the first iterate whose Newton step moves no surface point more
        than about ``tol`` (m); that iterate is returned. The tangent points are then
        within about ``tol`` of the converged ones and the length within about
        1e-20 m (the length is stationary).
    surface_tol : float
        End points within this radial distance of the surface (m) count as on it: the
        path starts (ends) on the surface at their radial projection, T1 = P (T2 = S)
        to within that distance. Only beyond it is a row flagged ``inside``.
    n_nodes : int
        Chebyshev nodes of the surface curve (≥ 3).
    max_iter : int
        Newton iterations at most.
    initial : EllipsoidState, optional
        The ``state`` of a previous call for the same rows (a nearby pose): Newton
        starts there, typically converging in 1–2 iterations. Rows that did not wrap
        then, or whose first step exceeds :data:`WARM_MAX_STEP`, start cold. The
        result does not depend on it beyond ``tol``.

    Returns
    -------
    WrapResult
        With ``state`` an :class:`EllipsoidState` for the next call.

    Notes
    -----
    Accuracy: against a dense polyline reference the length agrees to about 1e-8 m on
    the thorax ellipsoid of DAS4 with the default 9 nodes (6e-9 m against 41 nodes);
    cost about 0.5–1 ms warm, 2–3 ms cold for a dozen rows (numpy call overhead; see
    docs/wrapping.md). Equal radii give the
    sphere's closed form to 1e-9 m. Where P, S and the centre are collinear the start
    plane is taken to contain the coordinate axis least aligned with P; the result is
    then a geodesic but not necessarily the shorter of the two ways round.
    """
    p, s = _rows(p, s)
    n = len(p)
    a = np.asarray(radii, float)
    if a.shape == (3,) and np.isfinite(a).all() and a.min() > 0.0:
        a = a[None, :]
    else:
        a = _per_row(a, n, "radii", width=3)
    if n_nodes < 3:
        raise ValueError(f"n_nodes must be at least 3; got {n_nodes}")
    if initial is not None and initial.z.shape != (n, n_nodes):
        raise ValueError(f"initial is the state of {initial.z.shape[0]} rows and {initial.z.shape[1]} nodes; this call has {n} rows and {n_nodes} nodes")
    sec = _section(p, s, a, surface_tol)
    # Straight rows: T1 = T2 = the point of PS nearest the centre in the metric |D⁻¹x|.
    pm, sm = sec["pm"], sec["sm"]
    d = sm - pm
    dd = np.einsum("ij,ij->i", d, d)
    t = np.clip(-np.einsum("ij,ij->i", pm, d) / np.where(dd > 0.0, dd, 1.0), T_CLAMP, 1.0 - T_CLAMP)
    nearest = p + t[:, None] * (s - p)
    length = np.linalg.norm(s - p, axis=1)
    z_out = np.full((n, n_nodes), np.nan)
    h_out = np.full((n, n_nodes, n_nodes), np.nan)
    wraps, inside = sec["wraps"], sec["inside"]
    T1, T2, A = nearest, nearest.copy(), np.zeros(n)
    if wraps.any():
        w = np.flatnonzero(wraps)
        length[w], A[w], T1[w], T2[w], z_out[w], h_out[w] = _wrapped_rows(p, s, a, sec, w, n_nodes, tol, surface_tol, max_iter, initial)
    return WrapResult(length, T1, T2, A, wraps, inside, EllipsoidState(z_out, h_out))


def _section(p, s, a, surface_tol) -> dict:
    """The unit-sphere picture of the rows: the plane section through P, S and the centre, its frame (e1, e2, e3),
    the angle φ from P to S in it, the tangent angles α, the radial distances to the surface, and the wrap test
    (the 2-D circle test of :func:`_wrap_circle` with r = 1)."""
    pm, sm = p / a, s / a  # the unit-sphere picture
    sigma_p, sigma_s = np.sqrt(np.einsum("ij,ij->i", pm, pm)), np.sqrt(np.einsum("ij,ij->i", sm, sm))
    rp, rs = np.sqrt(np.einsum("ij,ij->i", p, p)), np.sqrt(np.einsum("ij,ij->i", s, s))
    phi_p = rp - rp / np.maximum(sigma_p, 1e-300)  # radial distance to the surface
    phi_s = rs - rs / np.maximum(sigma_s, 1e-300)
    inside = (phi_p < -surface_tol) | (phi_s < -surface_tol) | (sigma_p < 0.5) | (sigma_s < 0.5)  # (ρ = 0: φ = 0)
    e1 = pm / np.where(sigma_p > 0.0, sigma_p, 1.0)[:, None]
    s1 = np.einsum("ij,ij->i", sm, e1)
    s_perp = sm - s1[:, None] * e1
    s2 = np.sqrt(np.einsum("ij,ij->i", s_perp, s_perp))
    collinear = s2 <= 1e-12 * np.maximum(sigma_s, 1e-300)
    if collinear.any():
        e1, e2, e3 = _plane_basis(pm, sm, np.zeros_like(pm))
        s2 = np.einsum("ij,ij->i", sm, e2)
    else:
        e2 = s_perp / s2[:, None]
        e3 = e1[:, [1, 2, 0]] * e2[:, [2, 0, 1]] - e1[:, [2, 0, 1]] * e2[:, [1, 2, 0]]
    phi = np.arctan2(s2, s1)
    phi = np.where(phi <= -np.pi, np.pi, phi)
    alpha_p = np.arccos(np.clip(1.0 / np.where(sigma_p > 0.0, sigma_p, 1.0), 0.0, 1.0))
    alpha_s = np.arccos(np.clip(1.0 / np.where(sigma_s > 0.0, sigma_s, 1.0), 0.0, 1.0))
    wraps = (np.abs(phi) - alpha_p - alpha_s > 0.0) & ~inside
    return {"pm": pm, "sm": sm, "phi_p": phi_p, "phi_s": phi_s, "inside": inside, "e1": e1, "e2": e2, "e3": e3,
            "phi": phi, "alpha_p": alpha_p, "alpha_s": alpha_s, "wraps": wraps}  # fmt: skip


def _wrapped_rows(p, s, a, sec, w, n_nodes, tol, surface_tol, max_iter, initial):
    """Length, arc, T1, T2 and the Newton state (z, H⁻¹) of the wrapping rows ``w``."""
    aw = a[w] if len(a) == len(p) else a
    on = np.stack([np.abs(sec["phi_p"][w]) <= surface_tol, np.abs(sec["phi_s"][w]) <= surface_tol], axis=1)
    alpha = np.stack([sec["alpha_p"][w], sec["alpha_s"][w]], axis=1)
    if on.any():
        alpha[on] = 0.0
    frozen = np.zeros((len(w), n_nodes), bool)
    frozen[:, :2] = on
    M = aw[:, :, None] * np.stack([sec["e1"][w], sec["e2"][w], sec["e3"][w]], axis=-1)
    geo = _Ellipsoid(M, alpha, sec["phi"][w], frozen, n_nodes)
    z = np.zeros((len(w), n_nodes))
    Hinv = np.empty((len(w), n_nodes, n_nodes))
    warm = np.zeros(len(w), bool)
    if initial is not None:
        zw = initial.z[w]
        warm = np.isfinite(zw).all(axis=1) & np.isfinite(initial.hinv[w]).all(axis=(1, 2))
        z[warm] = zw[warm]
        Hinv[warm] = initial.hinv[w][warm]
        if on.any():
            z[frozen] = 0.0
    length_w, arc_w, t1_w, t2_w, z, Hinv = _solve(geo, z, Hinv, warm, tol / np.max(aw), max_iter)
    # The straight parts again, directly (the quadratic form loses digits near the surface).
    pw, sw = p[w], s[w]
    length_w = np.sqrt(np.einsum("ij,ij->i", t1_w - pw, t1_w - pw)) + arc_w + np.sqrt(np.einsum("ij,ij->i", sw - t2_w, sw - t2_w))
    return length_w, arc_w, t1_w, t2_w, z, Hinv
