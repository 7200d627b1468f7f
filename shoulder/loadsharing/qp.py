"""The QP of one frame, sized once per study and warm-started: :class:`StaticOptimisation`."""

from __future__ import annotations

import numpy as np
from proxsuite import proxqp

from shoulder.joint.glenoid import rim_cone_rows
from shoulder.loadsharing.options import Options, ThoraxContact, Weighting
from shoulder.loadsharing.terms import FrameTerms
from shoulder.model.model import Model

BIG = 1e20
"""The bound ProxSuite is given where a variable has none."""


class Layout:
    """Where each group of variables sits in the QP's x."""

    def __init__(self, nb: int, nv: int, options: Options, *, n_contacts: int, gh: bool):
        self.a = slice(0, nb)
        self.st = slice(nb, nb + n_contacts)
        k = self.st.stop
        self.conoid = slice(k, k + (1 if options.conoid else 0))
        k = self.conoid.stop
        self.gh = slice(k, k + (3 if gh else 0))
        k = self.gh.stop
        self.reserves = slice(k, k + (nv if options.reserves else 0))
        self.n = self.reserves.stop


class StaticOptimisation:
    """The QP of one frame, for a whole study: one dense ProxSuite problem sized once, warm-started.

    Independent of the shoulder model, so that it can be checked on small problems with known
    optima: ``nb`` bundles, ``nv`` equilibrium rows, ``n_contacts`` constraint forces (the
    scapulothoracic contacts), an optional conoid tension, and, when ``gh_rows`` is given, three
    GH variables acting on those rows.

    Variables x = [a (nb) | λ_contacts | T_conoid | GH (3) | reserves (nv)]; the equalities are

        −Rᵀ diag(F_active) a + J_cᵀ λ − R_conoid T + [GH rows] (B y + f0) + r = τ + Rᵀ F_passive.

    The matrices are kept in buffers allocated once: H is diagonal and changes only with the EMG
    targets' pattern (or the GH cost), g only with EMG targets, the bounds never; A and b change
    every frame. Each solve passes ProxSuite only what changed.
    """

    def __init__(self, nb: int, nv: int, options: Options, *, weights=None, n_contacts: int = 2, gh_rows: slice | None = None, n_cone: int = 0):
        self.options, self.nv = options, nv
        lay = self.lay = Layout(nb, nv, options, n_contacts=n_contacts, gh=gh_rows is not None)
        self.gh_rows = gh_rows
        self.n_cone = n_cone  # inequality rows C_gh y ≥ l on the GH variables (the rim cone, :meth:`set_cone`)
        self.weights = np.ones(nb) if weights is None else np.asarray(weights, float)
        # H is diagonal: ProxSuite then skips the dense products with it.
        self.qp = proxqp.dense.QP(lay.n, nv, n_cone, True, proxqp.dense.HessianType.Diagonal)
        settings = self.qp.settings
        settings.eps_abs = options.qp_eps_abs
        # A small relative part lets the dual residual scale with large costs (heavily penalised
        # reserves carrying hundreds of N·m); on an ordinary frame it adds ~1e-11 to eps_abs.
        settings.eps_rel = options.qp_eps_rel
        settings.default_rho = options.qp_rho
        settings.max_iter = 10_000
        settings.verbose = False
        # The first solve starts from the equality-constrained solution (10-50 % fewer iterations than from
        # zero); every later one from the previous result (:meth:`solve_arrays`).
        settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        self.initialised = False
        n = lay.n
        self._A = np.zeros((nv, n))
        self._b = np.zeros(nv)
        self._g = np.zeros(n)
        self._h = np.full(n, np.nan)
        self._H = np.zeros((n, n))
        self._lo = np.full(n, -BIG)
        self._hi = np.full(n, BIG)
        self._lo[lay.a], self._hi[lay.a] = 0.0, 1.0
        if options.thorax_contact is ThoraxContact.UNILATERAL:
            self._lo[lay.st] = 0.0
        self._lo[lay.conoid] = 0.0
        lower = np.flatnonzero(self._lo == 0.0)
        if lower.size and np.array_equal(lower, np.arange(lower.size)):
            lower = slice(0, lower.size)
        self._bounded = (lower, lay.a)  # where lo = 0 and where hi = 1 (every other bound is ±1e20)
        if options.reserves:
            # Scaled so that each variable has unit cost: reserve = ρ / sqrt(weight) (keeps H well conditioned).
            self._A[:, lay.reserves] = np.eye(nv) / np.sqrt(options.reserve_weight)
            if gh_rows is not None:
                # No reserve on the head's translation: reserves stand in for missing muscle, and on those rows
                # they would replace the joint's own force (the Hertz contact let go of, the head floating free).
                self._A[gh_rows, lay.reserves] = 0.0
        self._gh_full = False  # whether the GH variables' column was last set on every row
        self._h_key = None  # (GH cost, EMG pattern) that self._h was built for
        self._g_zero = True
        self._changed_H = self._changed_g = True
        self._C = np.zeros((n_cone, n)) if n_cone else None
        self._u_in = np.full(n_cone, BIG) if n_cone else None
        self._l_in = np.zeros(n_cone) if n_cone else None
        self._changed_C = self._changed_l = False
        self.last = None  # (H, g, A, b, lo, hi) of the last solve, for cross-checks with other solvers

    def matrices(self, terms: FrameTerms, *, gh_block=None, gh_bias=None, gh_cost=1e-10, emg_target=None):
        """(H, g, A, b, lo, hi) of the QP: minimise ½ xᵀHx + gᵀx s.t. A x = b, lo ≤ x ≤ hi.

        The arrays are the solver's buffers: valid until the next call of :meth:`matrices`,
        :meth:`load` or :meth:`solve`; copy them to keep them.
        """
        lay, A, b = self.lay, self._A, self._b
        np.multiply(terms.R.T, -terms.active, out=A[:, : lay.a.stop])
        np.dot(terms.passive, terms.R, out=b)
        b += terms.tau
        return self.load(None, terms.J_st, terms.R_conoid, None, gh_block=gh_block, gh_bias=gh_bias, gh_cost=gh_cost, emg_target=emg_target)

    def set_frame(self, J_st, R_conoid, *, gh_cost=1e-10, emg_target=None) -> None:
        """The parts of A, H and g that a Hertz iteration does not change: the constraint columns and the costs."""
        lay, A = self.lay, self._A
        A[:, lay.st] = J_st.T
        if self.options.conoid:
            np.negative(R_conoid, out=A[:, lay.conoid.start])
        self.set_cost(gh_cost, emg_target)

    def set_muscles(self, terms: FrameTerms, gh_bias) -> None:
        """The parts of A and b that a Hertz iteration changes, but the GH block (:meth:`set_gh_block`)."""
        A, b = self._A, self._b
        np.multiply(terms.R.T, -terms.active, out=A[:, : self.lay.a.stop])
        np.dot(terms.passive, terms.R, out=b)
        b += terms.tau
        b[self.gh_rows] -= gh_bias

    def load(self, muscle_block, J_st, R_conoid, b, *, gh_block=None, gh_bias=None, gh_cost=1e-10, emg_target=None):
        """:meth:`matrices` from its parts: −Rᵀ diag(F_active) (nv, nb), J_st, R_conoid and τ + Rᵀ F_passive
        (a None muscle block or b: already in the buffers)."""
        lay, A = self.lay, self._A
        if muscle_block is not None:
            A[:, : lay.a.stop] = muscle_block
        A[:, lay.st] = J_st.T
        if self.options.conoid:
            np.negative(R_conoid, out=A[:, lay.conoid.start])
        if b is not None:
            self._b[:] = b
        if self.gh_rows is not None:
            self.set_gh_block(gh_block)
            self._b[self.gh_rows] -= gh_bias
        self.set_cost(gh_cost, emg_target)
        return self._H, self._g, A, self._b, self._lo, self._hi

    def assemble(self, R, active, J_st, R_conoid, gh_block, out=None):
        """A (n, nv, nx) of n frames at once (lengths Jacobians R (n, nb, nv), active forces (n, nb), ...),
        as :meth:`load` builds it frame by frame; b is τ + Rᵀ F_passive (the ideal law has no GH bias)."""
        lay = self.lay
        nb = lay.a.stop
        A = np.empty((len(R), *self._A.shape)) if out is None else out
        np.multiply(R.transpose(0, 2, 1), -active[:, None, :], out=A[:, :, :nb])
        A[:, :, lay.st] = J_st.transpose(0, 2, 1)
        if self.options.conoid:
            np.negative(R_conoid, out=A[:, :, lay.conoid.start])
        A[:, :, lay.gh] = 0.0
        if self.gh_rows is not None:
            A[:, self.gh_rows, lay.gh] = gh_block
        A[:, :, lay.reserves] = self._A[:, lay.reserves]
        return A

    def set_cost(self, gh_cost=1e-10, emg_target=None) -> None:
        """H and g for a GH cost and EMG targets (NaN where none); marked changed only when they change."""
        lay, opt = self.lay, self.options
        measured = None if emg_target is None else ~np.isnan(emg_target)
        key = (gh_cost, None if measured is None else measured.tobytes())
        if key != self._h_key:
            h = self._h
            h[:] = 1e-10
            h[lay.a] = 2.0 * self.weights
            if measured is not None:
                h[lay.a][measured] = 2.0
            h[lay.conoid] = 2.0 * opt.conoid_weight
            h[lay.gh] = gh_cost
            h[lay.reserves] = 2.0
            self._H[np.diag_indices(lay.n)] = h
            self._h_key, self._changed_H = key, True
        if measured is not None:
            self._g[lay.a] = np.where(measured, -2.0 * np.nan_to_num(emg_target), 0.0)
            self._g_zero, self._changed_g = False, True
        elif not self._g_zero:
            self._g[:] = 0.0
            self._g_zero, self._changed_g = True, True

    def solve(self, terms: FrameTerms, **kwargs):
        """Solve one QP; returns (x, equality residual A x − b, ProxSuite info)."""
        self.matrices(terms, **kwargs)
        return self.solve_built()

    def solve_built(self):
        """:meth:`solve` with the buffers already filled by :meth:`matrices`."""
        x, info = self.solve_arrays(self._A, self._b)
        return x, self._A @ x - self._b, info

    def set_cone(self, C_gh=None, l=None) -> None:
        """The inequality rows C_gh · y ≥ l on the GH variables y: C_gh (n_cone, 3) and/or l (n_cone,).

        What is given is passed to ProxSuite at the next solve; what is not stays as it was.
        """
        if C_gh is not None:
            self._C[:, self.lay.gh] = C_gh
            self._changed_C = True
        if l is not None:
            self._l_in[:] = l
            self._changed_l = True

    @property
    def cone_rows(self) -> np.ndarray:
        """C_gh (n_cone, 3): the rim rows on the GH variables."""
        return self._C[:, self.lay.gh]

    def cone_slack(self, x) -> np.ndarray:
        """C x − l (n_cone,): the rim rows' slack at x (negative: violated)."""
        return self._C[:, self.lay.gh] @ x[self.lay.gh] - self._l_in

    def restart(self) -> None:
        """Forget the warm start: the next solve initialises the same ProxSuite problem afresh."""
        self.initialised = False
        self.qp.settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS

    def solve_arrays(self, A, b, *, out=None):
        """Solve the QP with these A and b (and the buffers' H, g, bounds and rim rows); returns (x, ProxSuite info).

        ``x`` is written into ``out`` when given.
        """
        H, g, lo, hi = self._H, self._g, self._lo, self._hi
        qp = self.qp
        first = not self.initialised
        if first:
            qp.init(H, g, A, b, self._C, self._l_in, self._u_in, lo, hi)
            self.initialised = True
        elif self._changed_H or self._changed_g or self._changed_C or self._changed_l:
            # Only what changed: passing H (or C) makes ProxSuite re-scale it; A changes every frame.
            changed = {"A": A, "b": b}
            if self._changed_H:
                changed["H"] = H
            if self._changed_g:
                changed["g"] = g
            if self._changed_C:
                changed["C"] = self._C
            if self._changed_l:
                changed["l"] = self._l_in
            qp.update(**changed)
        else:
            qp.update(A=A, b=b)
        self._changed_H = self._changed_g = self._changed_C = self._changed_l = False
        qp.solve()
        if first:
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        # Bounds hold to the solver's tolerance (about 1e-10). The activations are not clipped onto
        # [0, 1]: clipping a saturated strong muscle would break the equilibrium by up to 1e-5 N·m.
        if out is None:
            x = np.array(qp.results.x)
        else:
            out[:] = qp.results.x
            x = out
        self.last = (H, g, A.copy() if A is self._A else A, b.copy() if b is self._b else b, lo, hi)
        return x, qp.results.info

    def solve_chord(self, x_ref):
        """Solve with the A of the last :meth:`solve_arrays` kept (ProxSuite reuses its factorisation) and
        b − (A_now − A_kept) x_ref, which makes the kept A exact at x_ref; returns (x, A_now x − b_now, info).

        The rim rows' C is kept too (only a new l, :meth:`set_cone`, is passed): their C_gh acts on Δd,
        which x_ref has at 0, so the kept rows are exact there as well."""
        if self._changed_H or self._changed_g or self._changed_C:
            return self.solve_built()
        A_kept = self.last[2]
        b = self._b - (self._A - A_kept) @ x_ref
        qp = self.qp
        if self._changed_l:
            qp.update(b=b, l=self._l_in)
            self._changed_l = False
        else:
            qp.update(b=b)
        qp.solve()
        x = np.array(qp.results.x)
        self.last = (self._H, self._g, A_kept, b, self._lo, self._hi)
        return x, self._A @ x - self._b, qp.results.info

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) (n,): the variables' bounds (±1e20 where there is none)."""
        return self._lo, self._hi

    def record_last(self, A, b) -> None:
        """Record A and b as the last solve's (the ideal law solves a segment's frames from its own arrays)."""
        self.last = (self._H, self._g, A, b, self._lo, self._hi)

    def residual(self, x):
        """A x − b with the current buffers."""
        return self._A @ x - self._b

    def set_gh_block(self, block) -> None:
        """Replace the GH variables' block of the built A: (3, 3) on the GH rows, or (nv, 3) on every row."""
        if np.shape(block)[0] == self.nv:
            self._A[:, self.lay.gh] = block
            self._gh_full = True
        else:
            if self._gh_full:  # the other rows held a full column before
                self._A[:, self.lay.gh] = 0.0
                self._gh_full = False
            self._A[self.gh_rows, self.lay.gh] = block

    def bound_excess(self, x) -> tuple[float, int]:
        """The largest excursion of x beyond its bounds, and the variable."""
        excess = np.maximum(self._lo - x, x - self._hi)
        worst = int(np.argmax(excess))
        return float(excess[worst]), worst

    def within_bounds(self, x, tolerance) -> bool:
        """Whether x keeps its bounds within ``tolerance`` (False for a NaN).

        The finite bounds are 0 below (activations, unilateral contacts, conoid: a leading run of
        variables when the contact is unilateral) and 1 above (activations): two reductions.
        """
        lower, upper = self._bounded
        return bool(x[lower].min(initial=np.inf) >= -tolerance and x[upper].max(initial=-np.inf) <= 1.0 + tolerance)


def model_solver(model: Model, options: Options, *, cone: bool = False) -> StaticOptimisation:
    """The QP of a model's frames: its bundles, velocity rows and GH rows, the cost weights of ``options``,
    and with ``cone`` and ``options.stability`` room for the rim rows (``options.facets`` + 1), set to those
    of a GH force in the scapula's body axes (:func:`rim_rows`)."""
    hill = model.muscle_set.hill
    weights = None
    if options.weighting is Weighting.VOLUME:
        w = hill.max_isometric_force_N * hill.optimal_fibre_length_m
        weights = w / w.mean()
    gh = model.joints["gh"]
    rows = rim_rows(model, options) if cone and options.stability else None
    qp = StaticOptimisation(len(model.bundles), model.nv, options, weights=weights, gh_rows=slice(gh.idx_v, gh.idx_v + 3),
                            n_cone=0 if rows is None else len(rows))
    if rows is not None:
        qp.set_cone(rows, np.zeros(len(rows)))
    return qp


def rim_rows(model: Model, options: Options) -> np.ndarray:
    """C (facets + 1, 3): C f ≥ 0 keeps a GH force f on the humerus (scapula body axes) inside the rim cone of
    ``options.geometry.cap`` (:func:`~shoulder.joint.glenoid.rim_cone_rows`: the facets, then n·f ≥ 0)."""
    C, _, _ = rim_cone_rows(options.geometry.cap, None, np.asarray(model.isb_frames["scapula"].rotation),
                            facets=options.facets, max_ratio=options.rim_cone_max_ratio)
    return C

