"""Checks of a frame's solution (balance, bounds), the reserve diagnosis of an infeasible frame, EMG targets."""

from __future__ import annotations

import dataclasses

import numpy as np

from shoulder.errors import InfeasibleFrame, SolverError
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


def reserve_diagnosis(model, terms, options, gh_block, gh_bias, gh_cost):
    """The reserves a heavily penalised problem needs at this frame (nv,), or None if it fails too."""
    probe = dataclasses.replace(options, reserves=True, reserve_weight=1e4)
    qp = model_solver(model, probe)
    x, residual, _ = qp.solve(terms, gh_block=gh_block, gh_bias=gh_bias, gh_cost=gh_cost)
    if not np.max(np.abs(residual)) <= probe.residual_tolerance_Nm:
        return None
    return x[qp.lay.reserves] / np.sqrt(probe.reserve_weight)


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


