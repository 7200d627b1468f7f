"""Solving a motion: :func:`solve` and the state of one solve, :class:`Study`.

At every frame the generalised forces must balance (Pinocchio's tangent space, nv rows):

    τ_ID(q, v, a, loads) = −Rᵀ F(a) + J_STᵀ λ_ST − R_cᵀ T + Q_GH (+ reserves),

with R the bundles' length Jacobian, F(a) = a ∘ F_active + F_passive the Hill forces
(affine in the activations a), J_ST the scapulothoracic constraint Jacobian and λ_ST
its normal forces, R_c and T the conoid ligament's length Jacobian and tension, and
Q_GH the glenohumeral term, which acts only on the free-flyer's three translational
rows: the force f on the humerus, in the humerus's axes. The ideal law
(:mod:`.ideal`) makes f three free multipliers; the clearance law (:mod:`.clearance`)
makes it the Hertz force of the head's displacement, solved by a sequence of QPs.

Each QP minimises Σ w_i a_i² (or Σ (a_i − â_i)² where EMG â is given) + small terms,
subject to the nv equalities, 0 ≤ a ≤ 1, T ≥ 0 and, for a unilateral thorax contact,
λ_ST ≥ 0 (:mod:`.qp`). A study sizes its dense ProxSuite QPs once (one for the ideal
law; the clearance law has a second for its Hertz sequence) and warm-starts them from
frame to frame and iteration to iteration.

The motion is solved in independent segments (:mod:`.parallel`), each from a fresh start,
so that forked workers can solve them at once with the same results (``Options.workers``).
The joint reactions (:mod:`.reactions`) come from Pinocchio's RNEA at each frame's final
configuration, for all frames at once after the frame loop.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from shoulder.errors import ShoulderError
from shoulder.kinematics import Motion
from shoulder.loadsharing.checks import emg_targets
from shoulder.loadsharing.clearance import solve_clearance
from shoulder.loadsharing.ideal import solve_ideal
from shoulder.loadsharing.loads import held_mass_force
from shoulder.loadsharing.options import GH, Options
from shoulder.loadsharing.parallel import (
    Progress,
    Worker,
    progress_bar,
    segments,
    worker_count,
)
from shoulder.loadsharing.qp import model_solver, rim_rows
from shoulder.loadsharing.reactions import external_wrenches, reactions
from shoulder.loadsharing.checks import RIM_TOLERANCE
from shoulder.loadsharing.results import Results, rim_state
from shoulder.loadsharing.terms import (
    constraint_rows,
    load_torques,
    load_wrenches,
    model_setup,
)
from shoulder.math.rotations import quaternion_to_matrix
from shoulder.model.model import Model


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
    study = Study(model, motion, gh, options)
    planned = segments(motion.n_frames)
    workers = worker_count(options, len(planned))
    if not planned:
        return study.results()
    # Contiguous groups: this process solves the first, so its failure is the earliest frame's.
    groups = [[planned[i] for i in g] for g in np.array_split(np.arange(len(planned)), workers) if g.size]
    bar = progress_bar(motion.n_frames, f"{gh.value} GH") if options.progress else None
    children = []
    try:
        for group in groups[1:]:  # (one at a time: a failed start still stops those started)
            children.append(Worker(study, group))
        progress = None if bar is None else Progress(bar, children)
        study.run(groups[0], progress)
        for child in children:
            child.collect(study, progress)
    finally:
        for child in children:
            child.stop()
        if bar is not None:
            bar.close()
    return study.results()


class Study:
    """The state of one :func:`solve`: its QPs, its outputs and what the joint reactions need per frame."""

    def __init__(self, model: Model, motion: Motion, gh: GH, options: Options):
        self.model, self.motion, self.gh, self.options = model, motion, gh, options
        self.data = None  # each segment's own workspace (:meth:`run`)
        self.setup = setup = model_setup(model)
        loads = tuple(options.loads) + ((held_mass_force(model, options.hand_mass_kg),) if options.hand_mass_kg else ())
        self.loads = setup.loads(model, loads)
        self.emg = emg_targets(model, motion, options.emg)
        self.solver = model_solver(model, options, cone=True)
        # The Hertz sequence has its own QP: its GH variables are Δd (mm), not a force, and sharing one
        # warm start between the two kinds of problem slowed both down (up to 1171 iterations). Its rim rows
        # change with K_c at every iteration (:mod:`.clearance`).
        self.hertz = model_solver(model, options, cone=True) if gh is GH.CLEARANCE else None
        self.rim = rim_rows(model, options) if options.stability else None  # C f ≥ 0, f in scapula body axes
        n, nb, nv = motion.n_frames, len(model.bundles), model.nv
        self.activations, self.forces = np.zeros((n, nb)), np.zeros((n, nb))
        self.gh_force, self.translation = np.zeros((n, 3)), np.zeros((n, 3))
        self.thorax, self.conoid = np.zeros((n, 2)), np.zeros(n)
        self.reserves, self.residual = np.zeros((n, nv)), np.zeros(n)
        self.iterations, self.qp_iterations = np.zeros(n, int), np.zeros(n, int)
        self.statuses = [""] * n
        self.q = np.array(motion.q, float)
        gh = model.joints["gh"]
        self.gh_q = slice(gh.idx_q, gh.idx_q + 3)  # the head's translation in q
        self.R_gh = quaternion_to_matrix(motion.q[:, gh.idx_q + 3 : gh.idx_q + 7])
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
        self.ideal_buffers = None  # the ideal law's per-segment arrays (:func:`~shoulder.loadsharing.ideal.solve_ideal`)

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
            (solve_ideal if self.gh is GH.IDEAL else solve_clearance)(self, frames, bar)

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

    def kinematics(self, frames, *, dynamics: bool):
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
        rows = constraint_rows(setup, self.placements[sl], self.jacobians[sl])
        wrenches = load_wrenches(setup, self.loads, self.placements[sl]) if self.loads else None
        if dynamics and self.loads:
            tau -= load_torques(setup, self.loads, wrenches, self.jacobians[sl])
        return rows, tau, wrenches

    def capture(self, k):
        """After the last evaluation of frame k (its final configuration): Jacobians, placements, RNEA's joint forces."""
        pm, pd = self.model.pin_model, self.data.pin_data
        self.joint_forces[k] = [f.vector for f in pd.f.tolist()[1:]]  # of the last RNEA, at this configuration
        pin.computeJointJacobians(pm, pd, self.q[k])
        self.jacobians[k] = pd.J
        self.placements[k] = [M.homogeneous for M in pd.oMi.tolist()[1:]]

    def external(self, frames, forces_W, lines, wrenches):
        """The solved external forces on each body of the frames, into ``self.ext`` (:func:`~shoulder.loadsharing.reactions.external_wrenches`)."""
        sl = slice(frames.start, frames.stop)
        external_wrenches(self.setup, forces_W, self.thorax[sl], self.conoid[sl], lines, wrenches, out=self.ext[sl])

    def results(self) -> Results:
        """The study's :class:`Results`, with the joint reactions of every frame computed at once."""
        setup, solver = self.setup, self.solver
        forces, moments, tau = reactions(setup, self.ext, self.jacobians, self.placements, self.joint_forces)
        tau -= self.reserves
        # What RNEA leaves on the GH translational rows must be the GH force on the humerus (humerus axes).
        tau[:, solver.gh_rows] -= np.einsum("nji,nj->ni", self.R_gh, self.gh_force)
        A_s = np.asarray(self.model.isb_frames["scapula"].rotation)
        # The rows on an ISB force: C_body A_s (f_body = A_s f_isb); a row binds within 1e-4 |f| (the clearance
        # law's rows hold at its converged Δd, to about K_c · 1e-7 m).
        C_isb = None if self.rim is None else self.rim @ A_s
        ratio, point, facet = rim_state(self.options.geometry.cap, C_isb, self.gh_force @ A_s, 100.0 * RIM_TOLERANCE)
        return Results(
            model=self.model, motion=self.motion, gh=self.gh, options=self.options, status=tuple(self.statuses),
            activations=self.activations, forces_N=self.forces, gh_force_body_N=self.gh_force,
            translation_body_m=self.translation, thorax_forces_N=self.thorax, conoid_N=self.conoid,
            reserves=self.reserves, residual_Nm=self.residual, iterations=self.iterations,
            qp_iterations=self.qp_iterations, q=self.q, reaction_forces_N=forces, reaction_moments_Nm=moments,
            rnea_residual=np.abs(tau).max(axis=1), stability_ratio=ratio, contact_point_isb_m=point, binding_facet=facet,
        )

