"""Load sharing: muscle activations and joint forces from a motion, by quadratic programs.

At every frame the generalised forces must balance (Pinocchio's tangent space, nv rows):

    τ_ID(q, v, a, loads) = −Rᵀ F(a) + J_STᵀ λ_ST − R_cᵀ T + Q_GH (+ reserves),

with R the bundles' length Jacobian, F(a) = a ∘ F_active + F_passive the Hill forces
(affine in the activations a), J_ST the scapulothoracic constraint Jacobian and λ_ST
its normal forces, R_c and T the conoid ligament's length Jacobian and tension, and
Q_GH the glenohumeral term, which acts only on the free-flyer's three translational
rows: the force f on the humerus, in the humerus's axes.

* ``GH.IDEAL``: f is three free Lagrange multipliers (the translations are held at 0).
* ``GH.CLEARANCE``: f = f_Hertz(d), the contact law of :mod:`shoulder.contact`,
  linearised about the current head displacement d_k, f ≈ f_k + K_c Δd, with Δd a
  variable of the QP. The geometry (paths, R, τ_ID) is re-evaluated at d_k;
  iterations go on until |Δd| and the equilibrium residual are below tolerance. A
  segment's first frame starts from the ideal solution mapped through the inverse Hertz
  law; the others, by default, from the segment's previous head positions extrapolated
  (``Options.hertz_start``). A secant model of the geometry's answer to d joins K_c,
  and a frame's later QPs keep its first A (chord steps); docs/loadsharing.md.

Each QP minimises Σ w_i a_i² (or Σ (a_i − â_i)² where EMG â is given) + small terms,
subject to the nv equalities, 0 ≤ a ≤ 1, T ≥ 0 and, for a unilateral thorax
contact, λ_ST ≥ 0. One dense ProxSuite QP is sized once per study and warm-started
from frame to frame and iteration to iteration; its matrices live in buffers
allocated once, and only what changed is passed to ``update``.

The motion is solved in independent segments (:func:`segments`), each from a fresh start,
so that forked workers can solve them at once with the same results (``Options.workers``).

The joint reactions come from Pinocchio's RNEA at each frame's final configuration:
its joint forces without external forces, minus the solved external forces summed over
each joint's subtree (RNEA's backward pass with those forces, done for all frames at
once after the frame loop).
"""

from __future__ import annotations

import dataclasses
import enum
import gc
import operator
import os
import sys
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from proxsuite import proxqp

from .contact import HertzContact
from .dynamics import PointForce, held_mass_force, load_application
from .errors import InfeasibleFrame, ShoulderError, SolverError
from .hill import force_parts
from .model import GRAVITY_M_S2, Data, Model, per_model, support_mask
from .motion import Motion
from .muscles import lengths_jacobian_and_lines
from .scapulothoracic import contact_setup, cross, ellipsoid_gradient

_BIG = 1e20


class GH(enum.Enum):
    """The glenohumeral joint law."""

    IDEAL = "ideal"
    CLEARANCE = "clearance"


class ThoraxContact(enum.Enum):
    """Whether the scapulothoracic contact can pull (bilateral) or only press (unilateral)."""

    BILATERAL = "bilateral"
    UNILATERAL = "unilateral"


class Weighting(enum.Enum):
    """Weights of the squared activations in the cost."""

    UNIFORM = "uniform"
    VOLUME = "volume"  # w ∝ F0·L0 (muscle volume), normalised to mean 1


class HertzStart(enum.Enum):
    """Where the Hertz iteration of a frame starts (a segment's first frame always starts from the ideal solution)."""

    EXTRAPOLATED = "extrapolated"
    """From the segment's last converged head positions (up to four), extrapolated by the polynomial through them."""
    PREVIOUS = "previous"
    """From the previous frame's converged head position."""
    IDEAL = "ideal"
    """From the frame's own ideal solution mapped through the inverse Hertz law (one more QP and geometry evaluation)."""


@dataclass(frozen=True)
class Options:
    """Options of :func:`solve`. Physical parameters are SI; their names say so."""

    contact: HertzContact = field(default_factory=HertzContact)
    thorax_contact: ThoraxContact = ThoraxContact.UNILATERAL
    conoid: bool = True
    conoid_weight: float = 1e-8
    weighting: Weighting = Weighting.UNIFORM
    emg: dict | None = None
    reserves: bool = False
    reserve_weight: float = 1e4
    hand_mass_kg: float = 0.0
    loads: tuple[PointForce, ...] = ()
    tolerance_m: float = 1e-7
    residual_tolerance_Nm: float = 1e-6
    max_iterations: int = 50
    proximal_weight: float = 1e-6
    hertz_start: HertzStart = HertzStart.EXTRAPOLATED
    qp_eps_abs: float = 1e-10
    qp_eps_rel: float = 1e-12
    qp_rho: float = 1e-8
    """ProxSuite's primal proximal parameter ρ (docs/loadsharing.md, "One QP per study")."""
    rim_cone: object = None
    """A :class:`shoulder.glenoid.GlenoidCap`: with the ideal law, keep the GH reaction inside its rim's
    cone (polyhedral, ``rim_cone_facets`` facets, narrowed to ``rim_cone_max_ratio``)."""
    rim_cone_facets: int = 16
    rim_cone_max_ratio: float = 1.0
    progress: bool = False
    workers: int | None = None
    """Processes that solve the motion's segments (:func:`segments`) at once: None for every core this
    process may use (``os.sched_getaffinity``), 1 to stay in this process. Workers are forked, so only on
    Linux and never from a daemon process (a Dask worker); elsewhere the segments are solved one after the
    other. The results do not depend on it (docs/loadsharing.md, "Segments and workers")."""


@dataclass(frozen=True)
class FrameTerms:
    """Everything the QP of one frame needs, evaluated at one configuration."""

    tau: np.ndarray  # (nv,) N·m or N
    length: np.ndarray  # (nb,) m
    R: np.ndarray  # (nb, nv)
    active: np.ndarray  # (nb,) N at a = 1, passive excluded
    passive: np.ndarray  # (nb,) N
    J_st: np.ndarray  # (2, nv) Jacobian of the contact points' displacement along the thorax's unit normal
    R_conoid: np.ndarray  # (nv,)
    conoid_length: float
    W: np.ndarray | None = None  # (nb, nbody, 6) bundle force lines, for joint reactions
    J: np.ndarray | None = None  # (6, nv) Pinocchio's WORLD joint Jacobians at the configuration
    lines: np.ndarray | None = None  # (4, 6) unit force lines: TS and AI normals, conoid at the scapula and at the clavicle
    load_wrenches: np.ndarray | None = None  # (nbody, 6) the external loads on each body (world, about the origin)


class _Setup:
    """What a frame needs from a model, looked up once per model: frame look-ups cost microseconds each.

    ``joints`` are the five moving bodies' joints (sc, ac, gh, hu, ru), in the order of
    ``model.body_joint_ids[1:]``; ``col_joint`` the index in ``joints`` of the joint of each
    velocity coordinate; ``subtree`` (5, nbody) is 1 where a body is distal to a joint.
    """

    def __init__(self, model: Model):
        pm = model.pin_model
        self.contacts = contact_setup(model)
        frames = [pm.frames[model.frame_id(f"conoid_{b}")] for b in ("clavicle", "scapula")]
        self.conoid_joints = tuple(int(f.parentJoint) for f in frames)
        self.conoid_local = np.array([f.placement.translation for f in frames])
        self.body_joints = tuple(int(j) for j in model.body_joint_ids)
        self.joints = self.body_joints[1:]
        if self.joints != tuple(range(1, pm.njoints)):  # Pinocchio's per-joint vectors are read whole (tolist)
            raise ShoulderError("load sharing expects one moving body per joint, in joint order")
        self.body_of_joint = {j: b for b, j in enumerate(self.body_joints)}
        self.contact_bodies = tuple(self.body_of_joint[j] for j in self.contacts.joints)
        self.conoid_bodies = tuple(self.body_of_joint[j] for j in self.conoid_joints)
        # The points of the constraint rows: TS, AI, the conoid's scapular and clavicular ends.
        point_joints = (*self.contacts.joints, self.conoid_joints[1], self.conoid_joints[0])
        if 0 in point_joints:
            raise ShoulderError("the thorax contact points and the conoid must be fixed in moving bodies")
        self.point_joint = [self.joints.index(j) for j in point_joints]
        self.point_local = np.array([*self.contacts.local, self.conoid_local[1], self.conoid_local[0]])
        self.body_masks = model.body_support_mask
        # The rows of the conoid (scapula, clavicle) and of the contacts share one matrix product.
        self.line_masks = np.array(
            [*self.contacts.masks, support_mask(pm, self.conoid_joints[1]), support_mask(pm, self.conoid_joints[0])]
        )
        col_joint = np.full(pm.nv, -1)
        for m, j in enumerate(self.joints):
            col_joint[pm.joints[j].idx_v : pm.joints[j].idx_v + pm.joints[j].nv] = m
        if np.any(col_joint < 0):
            raise ShoulderError("every velocity coordinate must belong to the joint of one of the model's bodies")
        self.col_joint = col_joint
        self.subtree = np.array([[float(j in pm.supports[jb]) for jb in self.body_joints] for j in self.joints])
        self.reaction = tuple(self.joints.index(pm.getJointId(name)) for name in REACTION_JOINTS)
        proximal = [pm.frames[model.frame_id(PROXIMAL_FRAMES[name])] for name in REACTION_JOINTS]
        # Rotation of each proximal frame = (its joint's rotation, or I on the root) · its placement's.
        self.proximal_joint = tuple(self.joints.index(f.parentJoint) if f.parentJoint else -1 for f in proximal)
        self.proximal_local = np.array([f.placement.rotation for f in proximal])

    def loads(self, model: Model, loads) -> tuple:
        """(joint, point in its frame, force, body) of each external load."""
        out = []
        for load in loads:
            jid, p_local = load_application(model, load)
            out.append((jid, p_local, np.asarray(load.force_N, float), self.body_of_joint[jid]))
        return tuple(out)


_setup = per_model(_Setup)


def frame_terms(model: Model, data: Data, q, v, a, loads=()) -> FrameTerms:
    """Inverse dynamics, muscle geometry and forces, and constraint Jacobians at one configuration."""
    setup = _setup(model)
    return _evaluate(model, data, setup, np.asarray(q, float), np.asarray(v, float), np.asarray(a, float), setup.loads(model, loads))


def _evaluate(model: Model, data: Data, setup: _Setup, q, v, a, loads, constraints=None) -> FrameTerms:
    """:func:`frame_terms` with the model's setup and loads prepared.

    ``constraints`` = (J_st, R_conoid, conoid length, lines) computed for a configuration whose
    scapula and clavicle are placed alike (a Hertz iteration moves only the humerus and the bodies
    distal to it), so that they are not recomputed; the joint Jacobians are then computed only for
    the loads (``FrameTerms.J`` is None without them).
    """
    pm, pd = model.pin_model, data.pin_data
    tau = pin.rnea(pm, pd, q, v, a).copy()
    L, R, W = lengths_jacobian_and_lines(model, data, q)
    J = placements = None
    if constraints is None or loads:
        pin.computeJointJacobians(pm, pd, q)
        J = pd.J.copy()
        placements = np.array([M.homogeneous for M in pd.oMi.tolist()[1:]])
    if constraints is None:
        J_st, R_conoid, conoid_length, lines = _constraint_rows(setup, placements[None], J[None])
        constraints = (J_st[0], R_conoid[0], float(conoid_length[0]), lines[0])
    load_wrenches = None
    if loads:
        load_wrenches = _load_wrenches(setup, loads, placements[None])[0]
        tau -= _load_torques(setup, loads, load_wrenches[None], J[None])[0]
    active, passive = force_parts(model.muscle_set.hill, L, R @ v)
    J_st, R_conoid, conoid_length, lines = constraints
    return FrameTerms(tau, L, R, active, passive, J_st, R_conoid, conoid_length, W, J, lines, load_wrenches)


def _constraint_rows(setup: _Setup, placements, J):
    """(J_st (n, 2, nv), R_conoid (n, nv), conoid length (n,), lines (n, 4, 6)) of n configurations
    from the moving joints' placements (n, 5, 4, 4) and the WORLD joint Jacobians J (n, 6, nv).

    The rows of J_st are the contact points' rates along the thorax's unit normals: ∇φ is along the
    normal of the ellipsoid on its surface but not of unit length, so with these rows the multipliers
    λ_ST are the normal forces in newtons. ``lines`` are the unit force lines (u, p × u) of those
    normals and of the conoid (at its scapular and clavicular ends), for the joint reactions.
    """
    c = setup.contacts
    n = len(placements)
    P = placements[:, setup.point_joint]  # (n, 4, 4, 4): TS, AI, conoid at the scapula, at the clavicle
    points = (P[..., :3, :3] @ setup.point_local[:, :, None])[..., 0] + P[..., :3, 3]
    grad = ellipsoid_gradient(points[:, :2].reshape(-1, 3), c.centre, c.inv_radii_sq)
    normals = (grad / np.sqrt(grad * grad @ _ONES3)[:, None]).reshape(n, 2, 3)
    span = points[:, 2] - points[:, 3]
    length = np.sqrt(span * span @ _ONES3)
    u = span / length[:, None]
    directions = np.concatenate([normals, u[:, None], u[:, None]], axis=1)
    lines = np.concatenate([directions, cross(points.reshape(-1, 3), directions.reshape(-1, 3)).reshape(n, 4, 3)], axis=2)
    rows = lines @ J
    rows *= setup.line_masks
    return rows[:, :2], rows[:, 2] - rows[:, 3], length, lines


_ONES3 = np.ones(3)


def _load_wrenches(setup: _Setup, loads, placements) -> np.ndarray:
    """The external loads' spatial forces on each body (n, nbody, 6), world axes about the origin."""
    out = np.zeros((len(placements), len(setup.body_joints), 6))
    for jid, p_local, force, body in loads:
        if jid:
            M = placements[:, setup.joints.index(jid)]
            p = M[:, :3, :3] @ p_local + M[:, :3, 3]
        else:
            p = np.broadcast_to(p_local, (len(placements), 3))
        out[:, body, :3] += force
        out[:, body, 3:] += cross(p, np.broadcast_to(force, p.shape))
    return out


def _load_torques(setup: _Setup, loads, wrenches, J) -> np.ndarray:
    """Σ J_pᵀ f of the loads (n, nv): RNEA with the loads as external forces is RNEA without them minus this."""
    out = 0.0
    for body in sorted({load[3] for load in loads}):
        out = out + np.einsum("nk,nkv->nv", wrenches[:, body], J) * setup.body_masks[body]
    return out


class _Layout:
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
        lay = self.lay = _Layout(nb, nv, options, n_contacts=n_contacts, gh=gh_rows is not None)
        self.gh_rows = gh_rows
        self.n_cone = n_cone  # inequality rows C_gh y ≥ l on the GH variables (the rim cone)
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
        self._lo = np.full(n, -_BIG)
        self._hi = np.full(n, _BIG)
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
        self._gh_full = False  # whether the GH variables' column was last set on every row
        self._h_key = None  # (GH cost, EMG pattern) that self._h was built for
        self._g_zero = True
        self._changed_H = self._changed_g = True
        self._C = np.zeros((n_cone, n)) if n_cone else None
        self._u_in = np.full(n_cone, _BIG) if n_cone else None
        self._l_in = None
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

    def solve(self, terms: FrameTerms, *, cone=None, **kwargs):
        """Solve one QP; returns (x, equality residual A x − b, ProxSuite info).

        ``cone`` = (C_gh (m, 3), l (m,)) adds the rows C_gh · y ≥ l on the GH variables y
        (m = ``n_cone``, fixed at construction).
        """
        self.matrices(terms, **kwargs)
        return self.solve_built(cone=cone)

    def solve_built(self, *, cone=None):
        """:meth:`solve` with the buffers already filled by :meth:`matrices`."""
        x, info = self.solve_arrays(self._A, self._b, cone=cone)
        return x, self._A @ x - self._b, info

    def restart(self) -> None:
        """Forget the warm start: the next solve initialises the same ProxSuite problem afresh."""
        self.initialised = False
        self.qp.settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS

    def solve_arrays(self, A, b, *, cone=None, out=None):
        """Solve the QP with these A and b (and the buffers' H, g and bounds); returns (x, ProxSuite info).

        ``x`` is written into ``out`` when given.
        """
        H, g, lo, hi = self._H, self._g, self._lo, self._hi
        if self.n_cone:
            self._C[:, self.lay.gh], self._l_in = cone
        qp = self.qp
        first = not self.initialised
        if first:
            qp.init(H, g, A, b, self._C, self._l_in, self._u_in, lo, hi)
            self.initialised = True
        elif self._changed_H or self._changed_g or self.n_cone:
            # Only what changed: passing H (or C) makes ProxSuite re-scale it; A changes every frame.
            changed = {"A": A, "b": b}
            if self._changed_H:
                changed["H"] = H
            if self._changed_g:
                changed["g"] = g
            if self.n_cone:
                changed["C"], changed["l"] = self._C, self._l_in
            qp.update(**changed)
        else:
            qp.update(A=A, b=b)
        self._changed_H = self._changed_g = False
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
        b − (A_now − A_kept) x_ref, which makes the kept A exact at x_ref; returns (x, A_now x − b_now, info)."""
        if self._changed_H or self._changed_g or self.n_cone:
            return self.solve_built()
        A_kept = self.last[2]
        b = self._b - (self._A - A_kept) @ x_ref
        qp = self.qp
        qp.update(b=b)
        qp.solve()
        x = np.array(qp.results.x)
        self.last = (self._H, self._g, A_kept, b, self._lo, self._hi)
        return x, self._A @ x - self._b, qp.results.info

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


def _model_solver(model: Model, options: Options, *, cone: bool = False) -> StaticOptimisation:
    hill = model.muscle_set.hill
    weights = None
    if options.weighting is Weighting.VOLUME:
        w = hill.max_isometric_force_N * hill.optimal_fibre_length_m
        weights = w / w.mean()
    gh = model.joints["gh"]
    n_cone = options.rim_cone_facets + 1 if cone and options.rim_cone is not None else 0
    solver = StaticOptimisation(len(model.bundles), model.nv, options, weights=weights, gh_rows=slice(gh.idx_v, gh.idx_v + 3), n_cone=n_cone)
    solver.gh_q = slice(gh.idx_q, gh.idx_q + 3)
    solver.gh_quat = slice(gh.idx_q + 3, gh.idx_q + 7)
    return solver


_EXTRAPOLATION_POINTS = 4
"""Converged head positions the next frame's start is extrapolated from (a cubic: measured fastest, docs)."""


_EXTRAPOLATION = {k: np.array(c) for k, c in {1: (1.0,), 2: (-1.0, 2.0), 3: (1.0, -3.0, 3.0), 4: (-1.0, 4.0, -6.0, 4.0)}.items()}


def _extrapolate(history) -> np.ndarray:
    """The next value of an evenly sampled smooth sequence: the polynomial through its last points (oldest first)."""
    return _EXTRAPOLATION[len(history)] @ np.array(history)


def _rotations(quaternions) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of unit quaternions (n, 4) in Pinocchio's (x, y, z, w) order (Eigen's formula)."""
    x, y, z, w = np.asarray(quaternions, float).T
    tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    out = np.empty((len(x), 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 0, 2] = 1.0 - (tyy + tzz), txy - twz, txz + twy
    out[:, 1, 0], out[:, 1, 1], out[:, 1, 2] = txy + twz, 1.0 - (txx + tzz), tyz - twx
    out[:, 2, 0], out[:, 2, 1], out[:, 2, 2] = txz - twy, tyz + twx, 1.0 - (txx + tyy)
    return out


@dataclass
class Results:
    """Per-frame results of :func:`solve` (SI arrays; DataFrames with units in their names)."""

    model: Model
    motion: Motion
    gh: GH
    options: Options
    activations: np.ndarray  # (n, nb)
    forces_N: np.ndarray  # (n, nb)
    gh_force_body_N: np.ndarray  # (n, 3) force of the glenoid on the humerus, scapula body axes
    translation_body_m: np.ndarray  # (n, 3) head centre relative to the glenoid centre, scapula body axes
    thorax_forces_N: np.ndarray  # (n, 2) TS, AI normal forces
    conoid_N: np.ndarray  # (n,)
    reserves: np.ndarray  # (n, nv), zeros unless options.reserves
    residual_Nm: np.ndarray  # (n,) largest equilibrium residual
    iterations: np.ndarray  # (n,)
    qp_iterations: np.ndarray  # (n,)
    q: np.ndarray  # (n, nq) configurations with the solved GH translation
    reaction_forces_N: np.ndarray  # (n, 4, 3) SC, AC, HU, RU, proximal ISB frames
    reaction_moments_Nm: np.ndarray  # (n, 4, 3)
    rnea_residual: np.ndarray  # (n,) largest |τ| of RNEA with all solved forces, off the GH translation rows
    status: tuple = ()  # (n,) ProxSuite status of each frame's last QP

    @property
    def t(self) -> np.ndarray:
        return self.motion.t

    def _isb(self, vectors_body: np.ndarray) -> np.ndarray:
        A_s = np.asarray(self.model.isb_frames["scapula"].rotation)
        return vectors_body @ A_s  # rows: A_sᵀ v

    def _frame(self, values, columns):
        import pandas as pd

        return pd.DataFrame(values, index=pd.Index(self.t, name="time_s"), columns=list(columns))

    @property
    def translation_mm(self):
        """Head centre relative to the glenoid centre in the scapula's ISB frame, mm (anterior, superior, lateral)."""
        return self._frame(1e3 * self._isb(self.translation_body_m), ("anterior", "superior", "lateral"))

    @property
    def gh_force_N(self):
        """Force of the glenoid on the humerus in the scapula's ISB frame, N, with its magnitude."""
        f = self._isb(self.gh_force_body_N)
        return self._frame(np.column_stack([f, np.linalg.norm(f, axis=1)]), ("anterior", "superior", "lateral", "magnitude"))

    @property
    def contact(self):
        """The GH contact per frame: |d| and the penetration δ = |d| − c in mm, and the contact force in N.

        For the ideal law the head does not move: |d| and δ are reported as 0 and the force is the
        reaction's magnitude.
        """
        d = 1e3 * np.linalg.norm(self.translation_body_m, axis=1)
        if self.gh is GH.CLEARANCE:
            delta = d - 1e3 * self.options.contact.clearance_m
        else:
            delta = np.zeros_like(d)
        force = np.linalg.norm(self.gh_force_body_N, axis=1)
        return self._frame(np.column_stack([d, delta, force]), ("distance_mm", "penetration_mm", "force_N"))

    @property
    def pressure(self):
        """Cartilage contact pressure per frame: peak (MPa), area (mm²), centroid (shoulder.pressure)."""
        from .pressure import pressure_for_results

        return pressure_for_results(self.model, self)

    @property
    def stability(self):
        """Per frame: the GH reaction's angle to the glenoid axis against the rim's, and whether it stays on the cap."""
        from .glenoid import stability_for_results

        return stability_for_results(self.model, self)

    @property
    def solver(self):
        """Per frame: Hertz iterations, QP iterations, the last QP's status and the equilibrium residual."""
        import pandas as pd

        return pd.DataFrame(
            {
                "hertz_iterations": self.iterations,
                "qp_iterations": self.qp_iterations,
                "status": list(self.status),
                "residual_Nm": self.residual_Nm,
            },
            index=pd.Index(self.t, name="time_s"),
        )

    @property
    def gh_force_bw(self):
        """The GH force as a percentage of body weight."""
        bw = self.model.subject.mass_kg * GRAVITY_M_S2
        return 100.0 * self.gh_force_N / bw

    @property
    def muscle_forces_N(self):
        """Force of every bundle, N."""
        return self._frame(self.forces_N, self.model.bundles)

    @property
    def bundle_activations(self):
        """Activation of every bundle, in [0, 1]."""
        return self._frame(self.activations, self.model.bundles)

    @property
    def muscle_totals_N(self):
        """Force per muscle (sum of its bundles), N."""
        names = self.model.muscles
        idx = {m: [i for i, bm in enumerate(self.model.bundle_muscle) if bm == m] for m in names}
        return self._frame(np.column_stack([self.forces_N[:, idx[m]].sum(axis=1) for m in names]), names)

    @property
    def residual(self):
        """Largest equilibrium residual per frame, N·m (N on the GH translational rows)."""
        return self._frame(self.residual_Nm[:, None], ("residual_Nm",))["residual_Nm"]

    @property
    def thorax_forces(self):
        """Normal forces of the thorax on the scapula at TS and AI, N."""
        return self._frame(self.thorax_forces_N, ("TS_N", "AI_N"))

    def joint_reaction_N(self, joint: str):
        """Force and moment of the proximal on the distal body at ``joint`` (sc, ac, hu, ru).

        Force in N and moment about the joint centre in N·m, in the proximal body's ISB frame
        (x anterior, y superior, z lateral).
        """
        k = REACTION_JOINTS.index(joint)
        values = np.column_stack([self.reaction_forces_N[:, k], self.reaction_moments_Nm[:, k]])
        return self._frame(values, ("Fx_N", "Fy_N", "Fz_N", "Mx_Nm", "My_Nm", "Mz_Nm"))

    def to_html(self, path, **options):
        """Write one self-contained offline HTML page of the animated scene (shoulder.viewer.to_html).

        Needs the viewer extra (``pip install 'shoulder[viewer]'``); options as :func:`shoulder.viewer.view`.
        """
        from . import viewer

        return viewer.to_html(self.model, self, path, **options)

    def to_csv(self, folder) -> None:
        """Write the tables as CSV files into ``folder``."""
        self._write(folder, "csv")

    def to_parquet(self, folder) -> None:
        """Write the tables as Parquet files into ``folder`` (needs pyarrow: pip install shoulder[tables])."""
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise ImportError("Parquet export needs pyarrow: pip install 'shoulder[tables]'") from None
        self._write(folder, "parquet")

    def tables(self) -> dict:
        """Every table by name."""
        out = {
            "translation_mm": self.translation_mm,
            "gh_force_N": self.gh_force_N,
            "muscle_forces_N": self.muscle_forces_N,
            "activations": self.bundle_activations,
            "muscle_totals_N": self.muscle_totals_N,
            "thorax_forces_N": self.thorax_forces,
            "residual_Nm": self.residual.to_frame(),
            "contact": self.contact,
            "solver": self.solver,
        }
        out.update({f"reaction_{j}": self.joint_reaction_N(j) for j in REACTION_JOINTS})
        return out

    def _write(self, folder, kind):
        from pathlib import Path

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        for name, table in self.tables().items():
            path = folder / f"{self.gh.value}_{name}.{kind}"
            table.to_csv(path) if kind == "csv" else table.to_parquet(path)


def solve(model: Model, motion: Motion, gh: GH = GH.IDEAL, options: Options | None = None) -> Results:
    """Muscle and joint forces along a motion, for one GH law.

    Raises
    ------
    InfeasibleFrame
        A frame that no activation in [0, 1] balances (without reserves), or a Hertz
        iteration that does not converge; the message names the frame, its time, the
        coordinate with the largest residual and the residual.
    """
    options = Options() if options is None else options
    if not isinstance(gh, GH):
        raise TypeError(f"gh={gh!r}: use shoulder.GH.IDEAL or shoulder.GH.CLEARANCE")
    if model.muscle_set is None:
        raise ShoulderError("load sharing needs muscles: load the model with muscles='quental' or 'delft'")
    study = _Study(model, motion, gh, options)
    planned = segments(motion.n_frames)
    workers = _worker_count(options, len(planned))
    if not planned:
        return study.results()
    # Contiguous groups: this process solves the first, so its failure is the earliest frame's.
    groups = [[planned[i] for i in g] for g in np.array_split(np.arange(len(planned)), workers) if g.size]
    bar = _progress_bar(motion.n_frames, f"{gh.value} GH") if options.progress else None
    children = []
    try:
        for group in groups[1:]:  # (one at a time: a failed start still stops those started)
            children.append(_Worker(study, group))
        progress = None if bar is None else _Progress(bar, children)
        study.run(groups[0], progress)
        for child in children:
            child.collect(study, progress)
    finally:
        for child in children:
            child.stop()
        if bar is not None:
            bar.close()
    return study.results()


_SEGMENT_FRAMES = 128
"""The longest segment (frames); a segment's kinematics, paths and Hill forces are held in memory together."""


def segments(n_frames: int) -> list[range]:
    """The independent segments a motion of ``n_frames`` is solved in, whatever the number of workers.

    Each segment starts afresh: its QPs re-initialised and, with the clearance law, its first frame from
    the ideal solution (as the motion's first does). An even count of near-equal segments of at most ``_SEGMENT_FRAMES`` frames, so that
    two workers get equal shares.
    """
    count = -(-n_frames // _SEGMENT_FRAMES)
    count += count % 2 if count > 1 else 0
    bounds = np.linspace(0, n_frames, count + 1).round().astype(int)
    return [range(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


def _worker_count(options: Options, n_segments: int) -> int:
    import multiprocessing

    if options.workers is not None:
        try:
            wanted = operator.index(options.workers) if not isinstance(options.workers, bool) else 0
        except TypeError:
            wanted = 0
        if wanted < 1:
            raise ValueError(f"Options.workers={options.workers!r}: use a whole number ≥ 1, or None for every core")
    elif multiprocessing.parent_process() is not None:
        wanted = 1  # already a worker of some pool: its siblings have the other cores
    else:
        wanted = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if not sys.platform.startswith("linux") or multiprocessing.current_process().daemon:
        return 1
    return max(1, min(wanted, n_segments))


class _Worker:
    """A forked process that solves some segments of a study and sends back their per-frame arrays."""

    def __init__(self, study: "_Study", assigned: list[range]):
        import multiprocessing

        ctx = multiprocessing.get_context("fork")
        self.frames = [k for segment in assigned for k in segment]
        self.done = ctx.RawValue("l", 0)  # frames solved so far, for the progress bar
        self._conn, child_end = ctx.Pipe(duplex=False)
        self._process = ctx.Process(target=_work, args=(study, assigned, child_end, self.done), daemon=True)
        # The worker shares this process's pages until it writes them. Frozen, the objects made so far are
        # left out of the collector's passes, which would otherwise touch (and so copy) all of them.
        freeze = gc.get_freeze_count() == 0  # (not when the caller froze objects of its own)
        if freeze:
            gc.freeze()
        try:
            self._process.start()
        finally:
            if freeze:
                gc.unfreeze()
        child_end.close()

    def collect(self, study: "_Study", progress) -> None:
        """Wait for the segments, store their arrays into ``study``; re-raise what the worker raised."""
        while not self._conn.poll(0.1):  # (a worker that dies closes the pipe: poll is then True too)
            if progress is not None:
                progress.refresh()
        try:
            kind, payload = self._conn.recv()
        except EOFError:
            self._process.join()
            raise ShoulderError(
                f"the load-sharing worker for frames {self.frames[0]}-{self.frames[-1]} died (exit code "
                f"{self._process.exitcode}); Options(workers=1) solves every frame in this process"
            ) from None
        if kind == "error":
            raise payload
        study.store(self.frames, payload)
        if progress is not None:
            progress.refresh()

    def stop(self) -> None:
        if self._process.is_alive():
            self._process.terminate()
        self._process.join()
        self._conn.close()


def _work(study: "_Study", assigned, conn, done) -> None:
    """A worker's body: solve the segments, send ("ok", arrays) or ("error", the exception)."""
    try:
        study.run(assigned, _Counter(done))
        message = ("ok", study.take([k for segment in assigned for k in segment]))
    except BaseException as exc:  # sent to the parent, which raises it
        message = ("error", exc)
    try:
        conn.send(message)
    except Exception as exc:  # an exception that cannot be pickled
        conn.send(("error", ShoulderError(f"{type(message[1]).__name__}: {message[1]} ({exc})")))
    conn.close()


class _Counter:
    """A worker's side of the progress bar: frames solved, in shared memory."""

    def __init__(self, value):
        self.value = value

    def update(self, n: int) -> None:
        self.value.value += n


class _Progress:
    """This process's frames and the workers' counts, on one bar."""

    def __init__(self, bar, workers):
        self.bar, self.workers, self.own = bar, workers, 0

    def update(self, n: int) -> None:
        self.own += n
        self.refresh()

    def refresh(self) -> None:
        total = self.own + sum(w.done.value for w in self.workers)
        if total != self.bar.n:
            self.bar.update(total - self.bar.n)


_SECANT_MIN_STEP = 1e-9
"""Steps (m) below which the secant model is not updated: the GH-row residual it divides by |Δd| is then
mostly rounding, and dividing it by a tiny step would blow 1e-14 differences (ProxSuite's results vary at
that level with the memory layout of the process) up into different iteration paths."""

_CHORD_FRACTION = 0.3
"""A chord QP (see :meth:`StaticOptimisation.solve_chord`) is kept when its true linear residual is below this
fraction of the residual tolerance; otherwise the QP is solved again with its own A (measured: docs)."""


class _Study:
    """The state of one :func:`solve`: its QPs, its outputs and what the joint reactions need per frame."""

    def __init__(self, model: Model, motion: Motion, gh: GH, options: Options):
        self.model, self.motion, self.gh, self.options = model, motion, gh, options
        self.data = None  # each segment's own workspace (:meth:`run`)
        self.setup = setup = _setup(model)
        loads = tuple(options.loads) + ((held_mass_force(model, options.hand_mass_kg),) if options.hand_mass_kg else ())
        self.loads = setup.loads(model, loads)
        self.emg = _emg_targets(model, motion, options.emg)
        self.solver = _model_solver(model, options, cone=gh is GH.IDEAL)
        # The Hertz sequence has its own QP: its GH variables are Δd (mm), not a force, and sharing one
        # warm start between the two kinds of problem slowed both down (up to 1171 iterations).
        self.hertz = _model_solver(model, options) if gh is GH.CLEARANCE else None
        n, nb, nv = motion.n_frames, len(model.bundles), model.nv
        self.activations, self.forces = np.zeros((n, nb)), np.zeros((n, nb))
        self.gh_force, self.translation = np.zeros((n, 3)), np.zeros((n, 3))
        self.thorax, self.conoid = np.zeros((n, 2)), np.zeros(n)
        self.reserves, self.residual = np.zeros((n, nv)), np.zeros(n)
        self.iterations, self.qp_iterations = np.zeros(n, int), np.zeros(n, int)
        self.statuses = [""] * n
        self.q = np.array(motion.q, float)
        self.R_gh = _rotations(motion.q[:, self.solver.gh_quat])
        # What the joint reactions need from each frame's final configuration; they are computed at the end.
        self.ext = np.zeros((n, len(setup.body_joints), 6))
        self.jacobians = np.zeros((n, 6, nv))
        self.placements = np.zeros((n, len(setup.joints), 4, 4))
        self.joint_forces = np.zeros((n, len(setup.joints), 6))
        self.history = []  # the segment's last converged head positions, oldest first
        # A secant (Broyden) model of how the equalities' GH rows answer a head displacement at fixed x (N/m),
        # beyond the Hertz law's K_c: the muscles' geometric stiffness, their Hill forces' change with length,
        # τ's. Carried from frame to frame within a segment; it changes how fast the iteration converges, not where.
        self.secant = np.zeros((3, 3))
        self._buffers = None  # the ideal law's per-segment arrays

    _PER_FRAME = ("activations", "forces", "gh_force", "translation", "thorax", "conoid", "reserves", "residual",
                  "iterations", "qp_iterations", "q", "ext", "jacobians", "placements", "joint_forces")
    """The arrays, indexed by frame first, that a segment fills (with ``statuses``)."""

    def run(self, assigned, bar=None) -> None:
        """Solve these segments, each from a fresh start: no warm start (of the QPs or of the ellipsoid wraps),
        head positions or secant model carried in from the segment before."""
        for frames in assigned:
            self.data = self.model.create_data()
            for qp in (self.solver, self.hertz):
                if qp is not None:
                    qp.restart()
            self.history, self.secant = [], np.zeros((3, 3))
            if self.gh is GH.IDEAL:
                self.ideal(frames, bar)
            else:
                self.clearance(frames, bar)

    def take(self, frames) -> dict:
        """The per-frame arrays of these frames (what a worker sends back)."""
        out = {name: getattr(self, name)[frames] for name in self._PER_FRAME}
        out["statuses"] = [self.statuses[k] for k in frames]
        return out

    def store(self, frames, arrays: dict) -> None:
        """Put a worker's :meth:`take` of these frames in place."""
        for name in self._PER_FRAME:
            getattr(self, name)[frames] = arrays[name]
        for k, status in zip(frames, arrays["statuses"]):
            self.statuses[k] = status

    # -- per frame kinematics ------------------------------------------------------------------------------

    def _kinematics(self, frames, *, dynamics: bool):
        """Joint Jacobians and placements at the frames' configurations (and, with ``dynamics``, RNEA's τ and
        joint forces), their constraint rows and external loads. Returns (constraint rows, τ, load wrenches)."""
        model, setup, data = self.model, self.setup, self.data
        pm, pd = model.pin_model, data.pin_data
        motion = self.motion
        tau = np.zeros((len(frames), model.nv)) if dynamics else None
        for i, k in enumerate(frames):
            q = self.q[k]
            if dynamics:
                tau[i] = pin.rnea(pm, pd, q, motion.v[k], motion.a[k])
                # (tolist and one comprehension: half the time of indexing Pinocchio's vectors joint by joint)
                self.joint_forces[k] = [f.vector for f in pd.f.tolist()[1:]]
            pin.computeJointJacobians(pm, pd, q)
            self.jacobians[k] = pd.J
            self.placements[k] = [M.homogeneous for M in pd.oMi.tolist()[1:]]
        sl = slice(frames.start, frames.stop)
        rows = _constraint_rows(setup, self.placements[sl], self.jacobians[sl])
        wrenches = _load_wrenches(setup, self.loads, self.placements[sl]) if self.loads else None
        if dynamics and self.loads:
            tau -= _load_torques(setup, self.loads, wrenches, self.jacobians[sl])
        return rows, tau, wrenches

    def _capture(self, k):
        """After the last evaluation of frame k (its final configuration): Jacobians, placements, RNEA's joint forces."""
        pm, pd = self.model.pin_model, self.data.pin_data
        self.joint_forces[k] = [f.vector for f in pd.f.tolist()[1:]]  # of the last RNEA, at this configuration
        pin.computeJointJacobians(pm, pd, self.q[k])
        self.jacobians[k] = pd.J
        self.placements[k] = [M.homogeneous for M in pd.oMi.tolist()[1:]]

    def _external(self, frames, forces_W, lines, wrenches):
        """The solved external forces on each body of the frames, into ``self.ext`` (:func:`_external_wrenches`)."""
        sl = slice(frames.start, frames.stop)
        _external_wrenches(self.setup, forces_W, self.thorax[sl], self.conoid[sl], lines, wrenches, out=self.ext[sl])

    # -- the two laws ---------------------------------------------------------------------------------------

    def ideal(self, frames, bar=None):
        """The frames of an ideal-law study: kinematics, paths and Hill forces of the frames at once, then one QP each."""
        model, data, motion, options, solver = self.model, self.data, self.motion, self.options, self.solver
        lay, nb, c = solver.lay, len(model.bundles), len(frames)
        (J_st, R_conoid, _, lines), tau, wrenches = self._kinematics(frames, dynamics=True)
        buffers = self._buffers
        if buffers is None:
            # Allocated once per study and reused by every segment: fresh megabytes each time would cost page faults.
            size, W_shape = min(_SEGMENT_FRAMES, motion.n_frames), (nb, len(self.setup.body_joints), 6)
            buffers = self._buffers = (
                np.zeros((size, nb)), np.zeros((size, nb, model.nv)), np.zeros((size, *W_shape)),
                np.zeros((size, *solver._A.shape)), np.zeros((size, lay.n)),
            )
        L, R, W, A, X = (buffer[:c] for buffer in buffers)
        for i, k in enumerate(frames):
            L[i], R[i], W[i] = lengths_jacobian_and_lines(model, data, self.q[k])
        velocities = motion.v[frames.start : frames.stop]
        active, passive = force_parts(model.muscle_set.hill, L, (R @ velocities[:, :, None])[:, :, 0])
        eye3, zero3, tol = np.eye(3), np.zeros(3), options.residual_tolerance_Nm
        b = tau + (passive[:, None, :] @ R)[:, 0]
        solver.assemble(R, active, J_st, R_conoid, eye3, out=A)
        cones = [None] * c
        infos = []
        qp, plain = solver.qp, self.emg is None and not solver.n_cone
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
                    cones[i] = _rim_cone(model, options, self.R_gh[k])
                # Ideal joint: the GH force is free (humerus axes), a tiny cost keeps H positive definite.
                solver.set_cost(1e-10, None if self.emg is None else self.emg[k])
                x, info = solver.solve_arrays(A[i], b[i], cone=cones[i], out=X[i])
            residual = A[i] @ x - b[i]
            worst = np.abs(residual).max()
            if not worst <= tol:  # also a NaN
                self._ideal_checks(frames, X, cones, infos)  # an earlier frame's failure comes first
                _check(model, motion, k, residual, info, options, "ideal", lambda: _reserve_diagnosis(
                    model, _terms_of(tau[i], L[i], R[i], active[i], passive[i], J_st[i], R_conoid[i]), options, eye3, zero3, 1e-10))
            self.residual[k] = worst
            infos.append((info.iter, info.status))
            if bar is not None:
                bar.update(1)
        solver.last = (solver._H, solver._g, A[-1], b[-1], solver._lo, solver._hi)
        self._ideal_checks(frames, X, cones, infos)
        sl = slice(frames.start, frames.stop)
        self.qp_iterations[sl] = [it for it, _ in infos]
        self.statuses[sl] = [status.name for _, status in infos]
        self.activations[sl] = act = X[:, lay.a]
        self.forces[sl] = F = act * active + passive
        self.thorax[sl] = X[:, lay.st]
        if options.conoid:
            self.conoid[sl] = X[:, lay.conoid.start]
        if options.reserves:
            self.reserves[sl] = X[:, lay.reserves] / np.sqrt(options.reserve_weight)
        self.gh_force[sl] = np.einsum("cij,cj->ci", self.R_gh[sl], X[:, lay.gh])
        self._external(frames, np.einsum("cn,cnbk->cbk", F, W), lines, wrenches)

    def _ideal_checks(self, frames, X, cones, infos):
        """The bound and rim-cone checks of the frames solved so far (``infos``), in frame order, done on all at once."""
        solver, motion, count = self.solver, self.motion, len(infos)
        lay = solver.lay
        excess = np.maximum(solver._lo - X[:count], X[:count] - solver._hi).max(axis=1, initial=-np.inf)
        bad = np.flatnonzero(~(excess <= _BOUND_TOLERANCE))
        if not bad.size and not solver.n_cone:
            return
        for i in range(bad[0] + 1 if bad.size else count):
            k, status = frames[i], infos[i][1].name
            if bad.size and i == bad[0]:
                _check_bounds(solver, X[i], motion, k, "ideal", status)
            if cones[i] is not None:
                C, l = cones[i]
                y = X[i, lay.gh]
                if np.min(C @ y - l) < -1e-6 * max(1.0, np.linalg.norm(y)):
                    raise InfeasibleFrame(
                        f"frame {k} (t = {motion.t[k]:.4g} s), ideal with the rim cone: no activations in [0, 1] keep the GH "
                        f"reaction inside the glenoid rim (ProxSuite status {status}); a larger cap, a smaller "
                        "rim_cone_max_ratio margin or fewer external loads would help"
                    )

    def clearance(self, frames, bar=None):
        """The frames of a clearance-law study: per frame, the Hertz iteration of QPs and geometry evaluations."""
        model, data, motion, options, setup = self.model, self.data, self.motion, self.options, self.setup
        solver, hertz = self.solver, self.hertz
        lay, gh_rows, gh_q = solver.lay, solver.gh_rows, solver.gh_q
        contact, hertz_cost = options.contact, 2.0 * options.proximal_weight
        eye3, zero3 = np.eye(3), np.zeros(3)
        # The scapula and clavicle do not move with d: their constraint rows are those of the motion's configuration.
        (J_st, R_conoid, lengths, lines), _, _ = self._kinematics(frames, dynamics=False)
        forces_W = np.zeros((len(frames), len(setup.body_joints), 6))
        load_wrenches = np.zeros((len(frames), len(setup.body_joints), 6)) if self.loads else None
        for i, k in enumerate(frames):
            q, v, a = self.q[k], motion.v[k], motion.a[k]
            target = None if self.emg is None else self.emg[k]
            R_gh = self.R_gh[k]
            constraints = (J_st[i], R_conoid[i], float(lengths[i]), lines[i])
            qp_count = hertz_iterations = 0
            if not self.history or options.hertz_start is HertzStart.IDEAL:
                terms = _evaluate(model, data, setup, q, v, a, self.loads, constraints)
                # Ideal joint: the GH force is free (humerus axes), a tiny cost keeps H positive definite.
                solver.matrices(terms, gh_block=eye3, gh_bias=zero3, gh_cost=1e-10, emg_target=target)
                x, residual, info = solver.solve_built()
                _check(model, motion, k, residual, info, options, "ideal",
                       lambda: _reserve_diagnosis(model, terms, options, eye3, zero3, 1e-10))
                _check_bounds(solver, x, motion, k, "ideal")
                qp_count = info.iter
                d = contact.displacement_for(R_gh @ x[lay.gh])  # the ideal reaction through the inverse law
            elif options.hertz_start is HertzStart.EXTRAPOLATED:
                d = _extrapolate(self.history)
            else:
                d = self.history[-1].copy()
            x_h = step = None
            step_max = np.inf
            R_ghT = R_gh.T
            hertz.set_frame(J_st[i], R_conoid[i], gh_cost=hertz_cost, emg_target=target)
            while True:
                q[gh_q] = d
                terms = _evaluate(model, data, setup, q, v, a, self.loads, constraints)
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
                        break
                    # The QP's linear model predicted a zero residual: what it missed on the GH rows along the step
                    # is (to first order) the geometry's answer to d, which Broyden's update adds to the secant model.
                    if step_max >= _SECANT_MIN_STEP:
                        self.secant += residual[gh_rows, None] * (step / (step @ step))
                block = (R_ghT @ K_c + self.secant) * 1e-3
                hertz.set_gh_block(block)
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
                    x_h, lin_residual, info = hertz.solve_chord(x_h)
                    if not np.abs(lin_residual).max() <= _CHORD_FRACTION * options.residual_tolerance_Nm:
                        qp_count += info.iter
                        x_h, lin_residual, info = hertz.solve_built()
                else:
                    x_h, lin_residual, info = hertz.solve_built()
                hertz_iterations += 1
                _check(model, motion, k, lin_residual, info, options, f"clearance (QP {hertz_iterations})",
                       lambda: _reserve_diagnosis(model, terms, options, block, bias, hertz_cost))
                _check_bounds(hertz, x_h, motion, k, f"clearance (QP {hertz_iterations})")
                qp_count += info.iter
                step = 1e-3 * x_h[lay.gh]
                step_max = max(map(abs, step.tolist()))
                d = d + step
            self._capture(k)
            self.history = (self.history + [d])[-_EXTRAPOLATION_POINTS:]
            self.translation[k] = d
            self.gh_force[k] = f
            self.activations[k] = act = x_h[lay.a]
            self.forces[k] = F = act * terms.active + terms.passive
            self.thorax[k] = x_h[lay.st]
            if options.conoid:
                self.conoid[k] = x_h[lay.conoid.start]
            if options.reserves:
                self.reserves[k] = x_h[lay.reserves] / np.sqrt(options.reserve_weight)
            self.residual[k] = np.abs(residual).max()
            forces_W[i] = (F @ terms.W.reshape(len(F), -1)).reshape(forces_W.shape[1:])
            if load_wrenches is not None:
                load_wrenches[i] = terms.load_wrenches
            self.iterations[k] = hertz_iterations
            self.qp_iterations[k] = qp_count
            self.statuses[k] = info.status.name
            if bar is not None:
                bar.update(1)
        self._external(frames, forces_W, lines, load_wrenches)

    def results(self) -> Results:
        setup, solver = self.setup, self.solver
        forces, moments, tau = _reactions(setup, self.ext, self.jacobians, self.placements, self.joint_forces)
        tau -= self.reserves
        # What RNEA leaves on the GH translational rows must be the GH force on the humerus (humerus axes).
        tau[:, solver.gh_rows] -= np.einsum("nji,nj->ni", self.R_gh, self.gh_force)
        return Results(
            model=self.model, motion=self.motion, gh=self.gh, options=self.options, status=tuple(self.statuses),
            activations=self.activations, forces_N=self.forces, gh_force_body_N=self.gh_force,
            translation_body_m=self.translation, thorax_forces_N=self.thorax, conoid_N=self.conoid,
            reserves=self.reserves, residual_Nm=self.residual, iterations=self.iterations,
            qp_iterations=self.qp_iterations, q=self.q, reaction_forces_N=forces, reaction_moments_Nm=moments,
            rnea_residual=np.abs(tau).max(axis=1),
        )


def _terms_of(tau, L, R, active, passive, J_st, R_conoid) -> FrameTerms:
    return FrameTerms(tau, L, R, active, passive, J_st, R_conoid, 0.0)


REACTION_JOINTS = ("sc", "ac", "hu", "ru")
"""Joints whose reactions are reported (GH has its own outputs)."""

PROXIMAL_FRAMES = {"sc": "thorax_isb", "ac": "clavicle_isb", "hu": "humerus_isb", "ru": "ulna"}
"""The frame each reaction is expressed in: the proximal body's ISB frame (the ulna's body axes for RU)."""


def _external_wrenches(setup: _Setup, forces_W, thorax_N, conoid_N, lines, load_wrenches, out=None) -> np.ndarray:
    """Spatial forces (n, nbody, 6) of every solved force on each body of n frames (world axes, about the origin).

    The bundle tensions along their force lines (``forces_W`` = Σ F_i W_i, (n, nbody, 6), which pull with
    its opposite), the thorax's normal forces on the scapula (n, 2), the conoid tension (n,) on the clavicle
    and the scapula, along the frames' unit force ``lines`` (n, 4, 6), and the external loads (or None).
    """
    out = np.negative(forces_W, out=out)
    (ts, ai), (clavicle, scapula), T = setup.contact_bodies, setup.conoid_bodies, conoid_N[:, None]
    out[:, ts] += thorax_N[:, :1] * lines[:, 0]
    out[:, ai] += thorax_N[:, 1:] * lines[:, 1]
    out[:, scapula] -= T * lines[:, 2]
    out[:, clavicle] += T * lines[:, 3]
    if load_wrenches is not None:
        out += load_wrenches
    return out


def _reactions(setup: _Setup, ext, J, placements, joint_forces):
    """The joint reactions and RNEA's generalised forces of n frames at once, from their final evaluations.

    RNEA's joint force of joint j is the spatial force its parent exerts on the bodies distal to it;
    with external forces it is the one without them (``joint_forces``, local axes) minus the external
    forces on those bodies (``ext``, world axes about the origin). Its projection on the joint's
    motion subspace (the columns of the WORLD Jacobian J) is the joint's τ.

    Returns forces (n, 4, 3) and moments about the joint centres (n, 4, 3) on the distal body, in the
    proximal body's ISB frame, and the generalised forces (n, nv).
    """
    n, m = joint_forces.shape[:2]
    R, t = placements[:, :, :3, :3], placements[:, :, :3, 3]
    # (R f_lin, R f_ang) of every joint at once: the rows of F (2, 3) times Rᵀ.
    world = joint_forces.reshape(n, m, 2, 3) @ R.transpose(0, 1, 3, 2)
    f_lin = world[:, :, 0]
    moment_origin = world[:, :, 1] + cross(t.reshape(-1, 3), f_lin.reshape(-1, 3)).reshape(n, m, 3)
    total = np.concatenate([f_lin, moment_origin], axis=2) - setup.subtree @ ext
    tau = (J.transpose(0, 2, 1) * total[:, setup.col_joint]).sum(axis=2)
    rx = list(setup.reaction)
    force = total[:, rx, :3]
    moment = total[:, rx, 3:] - cross(t[:, rx].reshape(-1, 3), force.reshape(-1, 3)).reshape(force.shape)
    # The proximal frames' rotations: their joint's (I for the root) times their placement's.
    rotations = np.concatenate([np.broadcast_to(np.eye(3), (n, 1, 3, 3)), R], axis=1)
    proximal = rotations[:, [pj + 1 for pj in setup.proximal_joint]] @ setup.proximal_local
    local = np.stack([force, moment], axis=2) @ proximal  # rows: (R_pᵀ f, R_pᵀ m)
    return local[:, :, 0], local[:, :, 1], tau


def joint_reactions(model: Model, data: Data, q, v, a, terms: FrameTerms, forces_N, thorax_N, conoid_N, loads=()):
    """Reaction force and moment at SC, AC, HU, RU, and the generalised-force residual.

    RNEA is run with every solved force applied to the bodies as an external force (bundle
    tensions along their paths, the thorax's normal forces on the scapula, the conoid tension
    on the clavicle and scapula, and the external loads); RNEA's internal force of joint j
    is then what the proximal body exerts on the distal one through the joint. (Pinocchio's RNEA
    runs without external forces; they enter its backward pass, which is linear in them.)

    ``terms`` are those of this configuration (:func:`frame_terms` at q): their force lines W, and
    their contact and conoid lines when they have them. :func:`solve` does not call this function: it
    does the same for all frames at once after its frame loop.

    Returns
    -------
    forces, moments : ndarray, shape (4, 3)
        Force (N) and moment about the joint centre (N·m) on the distal body, in the proximal
        body's ISB frame (the ulna's body axes for RU, which has no ISB frame here).
    tau_residual : ndarray, shape (nv,)
        RNEA's generalised force with all of that applied: zero but on the GH translational rows
        (the GH force) and where reserves act.
    """
    pm, pd = model.pin_model, data.pin_data
    setup = _setup(model)
    q, v, a = np.asarray(q, float), np.asarray(v, float), np.asarray(a, float)
    pin.rnea(pm, pd, q, v, a)
    joint_forces = np.array([[f.vector for f in pd.f.tolist()[1:]]])
    pin.computeJointJacobians(pm, pd, q)
    J = pd.J.copy()[None]
    placements = np.array([[M.homogeneous for M in pd.oMi.tolist()[1:]]])
    lines = terms.lines if terms.lines is not None else _constraint_rows(setup, placements, J)[3][0]
    loads = setup.loads(model, loads)
    W = terms.W
    forces_W = (np.asarray(forces_N, float) @ W.reshape(len(W), -1)).reshape(1, *W.shape[1:])
    ext = _external_wrenches(
        setup, forces_W, np.asarray(thorax_N, float).reshape(1, 2), np.array([float(conoid_N)]),
        lines[None], _load_wrenches(setup, loads, placements) if loads else None,
    )
    forces, moments, tau = _reactions(setup, ext, J, placements, joint_forces)
    return forces[0], moments[0], tau[0]


def _check(model, motion, k, residual, info, options, what, diagnose=None):
    """Raise unless the QP's solution balances the frame within tolerance.

    A residual above tolerance is an infeasible frame (the reserve re-solve says which coordinate
    lacks muscle), unless that re-solve fails too, which means the solver itself failed.
    """
    if np.abs(residual).max() <= options.residual_tolerance_Nm:  # False for a NaN
        return
    worst = int(np.argmax(np.abs(residual)))
    where = f"frame {k} (t = {motion.t[k]:.4g} s), {what}"
    # An infeasible QP's residual does not say where the muscles fall short: ask a problem with
    # heavily penalised reserves which coordinate needs help, and how much.
    missing = diagnose() if diagnose is not None else None
    if missing is None:
        raise SolverError(
            f"{where}: ProxSuite stopped after {info.iter} iterations with status {info.status.name} and an "
            f"equilibrium residual of {residual[worst]:.3g} on {model.v_names[worst]}, and a re-solve with "
            "reserve actuators failed too: the QP is badly conditioned or the motion is far from feasible"
        )
    worst = int(np.argmax(np.abs(missing)))
    raise InfeasibleFrame(
        f"{where}: no activations in [0, 1] balance the motion; the coordinate that fails is "
        f"{model.v_names[worst]}: it needs {missing[worst]:+.3g} (N·m, or N on a translation) beyond what the "
        f"muscles can give (ProxSuite status {info.status.name}). Enable reserve actuators "
        "(Options(reserves=True)) to go on, or check the motion and the loads."
    )


_BOUND_TOLERANCE = 1e-6


def _rim_cone(model: Model, options: Options, R_gh) -> tuple[np.ndarray, np.ndarray]:
    """The rim cone's rows (C_gh, l) on the ideal GH reaction of a frame (shoulder.glenoid)."""
    from .glenoid import rim_cone_rows

    C, l, _ = rim_cone_rows(
        options.rim_cone, R_gh, np.asarray(model.isb_frames["scapula"].rotation),
        facets=options.rim_cone_facets, max_ratio=options.rim_cone_max_ratio,
    )
    return C, l


def _check_bounds(qp: "StaticOptimisation", x, motion, k, what, status=None):
    """A result outside its bounds (beyond the solver's tolerance) is a solver failure, whatever its residual."""
    if qp.within_bounds(x, _BOUND_TOLERANCE):
        return
    excess, worst = qp.bound_excess(x)
    if not excess <= _BOUND_TOLERANCE:  # also a NaN
        status = qp.qp.results.info.status.name if status is None else status
        raise SolverError(
            f"frame {k} (t = {motion.t[k]:.4g} s), {what}: the QP's solution leaves its bounds by {excess:.3g} "
            f"(variable {worst}; ProxSuite status {status})"
        )


def _reserve_diagnosis(model, terms, options, gh_block, gh_bias, gh_cost):
    """The reserves a heavily penalised problem needs at this frame (nv,), or None if it fails too."""
    probe = dataclasses.replace(options, reserves=True, reserve_weight=1e4)
    qp = _model_solver(model, probe)
    x, residual, _ = qp.solve(terms, gh_block=gh_block, gh_bias=gh_bias, gh_cost=gh_cost)
    if not np.max(np.abs(residual)) <= probe.residual_tolerance_Nm:
        return None
    return x[qp.lay.reserves] / np.sqrt(probe.reserve_weight)


def _emg_targets(model: Model, motion: Motion, emg):
    """Per frame and bundle target activations from per-muscle EMG; NaN where a muscle has none."""
    if not emg:
        return None
    out = np.full((motion.n_frames, len(model.bundles)), np.nan)
    for muscle, values in emg.items():
        if muscle not in model.muscles:
            raise ValueError(f"EMG given for {muscle!r}, which is not a muscle of this model ({', '.join(model.muscles)})")
        values = np.asarray(values, float)
        if values.shape != (motion.n_frames,):
            raise ValueError(f"EMG of {muscle!r} must have one value per frame ({motion.n_frames}), not shape {values.shape}")
        if np.any(~np.isfinite(values)) or np.any((values < 0) | (values > 1)):
            bad = int(np.argmax(~np.isfinite(values) | (values < 0) | (values > 1)))
            raise ValueError(f"EMG of {muscle!r} at frame {bad} is {values[bad]}; activations must be finite and in [0, 1]")
        cols = [i for i, m in enumerate(model.bundle_muscle) if m == muscle]
        out[:, cols] = values[:, None]
    return out


def _progress_bar(total, label):
    try:
        from tqdm.auto import tqdm
    except ImportError:  # tqdm is an optional extra
        return None
    return tqdm(total=total, desc=label, unit="frame", leave=False)
