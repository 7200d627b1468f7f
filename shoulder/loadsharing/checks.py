"""Checks of a frame's solution (balance, bounds), the reserve diagnosis of an infeasible frame, EMG targets."""

from __future__ import annotations

import dataclasses

import numpy as np

from shoulder.errors import InfeasibleFrame, SolverError
from shoulder.joint.glenoid import rim_direction, stability
from shoulder.kinematics import Motion
from shoulder.loadsharing.qp import StaticOptimisation, model_solver
from shoulder.model.model import Model


def check_balance(model, motion, k, residual, info, options, what, diagnose=None):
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
    note = ""
    if isinstance(missing, tuple):  # (reserves, what the rim says)
        missing, note = missing
    if missing is None:
        raise SolverError(
            f"{where}: ProxSuite stopped after {info.iter} iterations with status {info.status.name} and an "
            f"equilibrium residual of {residual[worst]:.3g} on {model.v_names[worst]}, and a re-solve with "
            "reserve actuators failed too: the QP is badly conditioned or the motion is far from feasible"
        )
    worst = int(np.argmax(np.abs(missing)))
    if note:  # the rim is what fails
        raise InfeasibleFrame(
            f"{where}: no activations in [0, 1] balance the motion with the GH reaction inside the glenoid rim; {note} "
            f"(ProxSuite status {info.status.name}). With reserve actuators (Options(reserves=True)) the largest is on "
            f"{model.v_names[worst]}, {missing[worst]:+.3g} N·m (or N); Options(stability=False) solves the unbounded socket."
        )
    raise InfeasibleFrame(
        f"{where}: no activations in [0, 1] balance the motion; the coordinate that fails is "
        f"{model.v_names[worst]}: it needs {missing[worst]:+.3g} (N·m, or N on a translation) beyond what the "
        f"muscles can give (ProxSuite status {info.status.name}). Enable reserve actuators "
        "(Options(reserves=True)) to go on, or check the motion and the loads."
    )


BOUND_TOLERANCE = 1e-6


def check_bounds(qp: "StaticOptimisation", x, motion, k, what, status=None):
    """A result outside its bounds (beyond the solver's tolerance) is a solver failure, whatever its residual."""
    if qp.within_bounds(x, BOUND_TOLERANCE):
        return
    excess, worst = qp.bound_excess(x)
    if not excess <= BOUND_TOLERANCE:  # also a NaN
        status = qp.qp.results.info.status.name if status is None else status
        raise SolverError(
            f"frame {k} (t = {motion.t[k]:.4g} s), {what}: the QP's solution leaves its bounds by {excess:.3g} "
            f"(variable {worst}; ProxSuite status {status})"
        )


def reserve_diagnosis(model, terms, options, gh_block, gh_bias, gh_cost, cone=None):
    """The reserves a heavily penalised problem needs at this frame (nv,), or None if it fails too.

    ``cone`` = (C_gh, l, force): the rim rows C_gh y ≥ l of the frame's QP on its GH variables y, and the
    map from y to the GH force in the scapula's body axes. The probe keeps them; it then returns (reserves,
    where on the rim its GH force presses) so that the message can name the direction.
    """
    probe = dataclasses.replace(options, reserves=True, reserve_weight=1e4)
    qp = model_solver(model, probe, cone=cone is not None)
    if cone is not None:
        qp.set_cone(cone[0], cone[1])
    x, residual, _ = qp.solve(terms, gh_block=gh_block, gh_bias=gh_bias, gh_cost=gh_cost)
    if not np.max(np.abs(residual)) <= probe.residual_tolerance_Nm:
        # (ProxSuite can call a far-from-feasible frame with the rim rows primal infeasible, reserves and all:
        # the probe without them still says which coordinate fails.)
        return None if cone is None else reserve_diagnosis(model, terms, options, gh_block, gh_bias, gh_cost)
    missing = x[qp.lay.reserves] / np.sqrt(probe.reserve_weight)
    if cone is None:
        return missing
    # Without the rim: if the muscles then balance the frame, the rim is what they cannot meet, and the
    # unbounded reaction says where the head would leave.
    free = model_solver(model, dataclasses.replace(options, reserves=False))
    x, residual, _ = free.solve(terms, gh_block=gh_block, gh_bias=gh_bias, gh_cost=gh_cost)
    if np.max(np.abs(residual)) <= options.residual_tolerance_Nm:
        return missing, "the muscles balance it only with the GH reaction off the cap: without the rim, " + rim_text(
            model, options, cone[2](x[free.lay.gh]))
    return missing, ""


RIM_TOLERANCE = 1e-6
"""Relative slack (of |f|, N) below which a rim row counts as violated (or, in the results, as binding: ``BINDING``)."""


def rim_text(model, options, force_body) -> str:
    """Where a GH force on the humerus (3,) N, scapula body axes, presses on the rim of the solve's cap."""
    f_isb = np.asarray(model.isb_frames["scapula"].rotation).T @ np.asarray(force_body, float)
    if not np.linalg.norm(f_isb) > 0:
        return "the GH reaction is zero"
    s = stability(options.geometry.cap, f_isb)
    phi = float(s.azimuth_rad[0])
    return (f"the GH reaction points toward the {rim_direction(phi)} rim (azimuth {np.rad2deg(phi):.0f}°, "
            f"stability ratio {float(s.ratio[0]):.3g})")


def rim_failure(model, options, motion, k, force_body, status, what) -> str:
    """The message of a frame whose GH reaction the muscles cannot keep on the cap."""
    return (
        f"frame {k} (t = {motion.t[k]:.4g} s), {what} with the glenoid rim: no activations in [0, 1] keep the GH "
        f"reaction inside the rim of the {options.geometry.name} glenoid; {rim_text(model, options, force_body)} "
        f"(ProxSuite status {status}). Options(reserves=True) reports what is missing; Options(stability=False) "
        "solves the unbounded socket"
    )


def emg_targets(model: Model, motion: Motion, emg):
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


